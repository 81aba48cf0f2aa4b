// File helpers shared by every writer: nothing grasprt writes can leave a
// user's existing file truncated or half-written.
#pragma once

#include <cstddef>
#include <string>

#include "engine/status.hpp"

namespace grasprt {

// Writes `bytes` to `path.tmp.<pid>` in the same folder, fsyncs, then renames
// over `path`. On failure the temporary is removed and `path` is untouched.
Status write_file_atomically(const std::string& path, const void* bytes, size_t size);

}  // namespace grasprt
