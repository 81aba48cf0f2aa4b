// NumPy .npy files (format 1.0/2.0/3.0, little-endian, C order) <-> Tensor,
// for exchanging inputs and outputs with PyTorch. Reading checks the header,
// the dtype, the shape's product and the file size before allocating.
#pragma once

#include <string>

#include "engine/status.hpp"
#include "engine/tensor.hpp"

namespace grasprt {

// Supported dtypes: f32, f64, f16, i32, i64, i8, u8, bool. Fortran order and
// big-endian data are rejected with kUnsupported.
Result<Tensor> read_npy(const std::string& path);
// Writes `t` (any strides; written in C order). Writes to a temporary file in
// the same folder and renames it, so an existing file is never left half-written.
Status write_npy(const std::string& path, const Tensor& t);

}  // namespace grasprt
