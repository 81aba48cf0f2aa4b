#pragma once

namespace grasprt {
inline constexpr const char* kVersion = "0.1.0";
}  // namespace grasprt
