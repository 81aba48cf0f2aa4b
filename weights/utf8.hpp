// Strict UTF-8 validation (no overlong forms, no surrogates, <= U+10FFFF), for
// every string a weights file declares.
#pragma once

#include <string_view>

namespace grasprt::weights {

bool is_valid_utf8(std::string_view s);

}  // namespace grasprt::weights
