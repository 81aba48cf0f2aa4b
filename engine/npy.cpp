#include "engine/npy.hpp"

#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

#include "engine/file_util.hpp"

namespace grasprt {
namespace {

constexpr size_t kMaxHeader = 1 << 20;

Result<DType> parse_descr(const std::string& d, const std::string& path) {
  if (d == "<f4") return DType::kF32;
  if (d == "<f8") return DType::kF64;
  if (d == "<f2") return DType::kF16;
  if (d == "<i4") return DType::kI32;
  if (d == "<i8") return DType::kI64;
  if (d == "|i1") return DType::kI8;
  if (d == "|u1") return DType::kU8;
  if (d == "|b1") return DType::kBool;
  return make_error(ErrorCode::kUnsupported, path + ": npy dtype '" + d + "' is not supported");
}

const char* descr_of(DType t) {
  switch (t) {
    case DType::kF32:
      return "<f4";
    case DType::kF64:
      return "<f8";
    case DType::kF16:
      return "<f2";
    case DType::kI32:
      return "<i4";
    case DType::kI64:
      return "<i8";
    case DType::kI8:
      return "|i1";
    case DType::kU8:
      return "|u1";
    case DType::kBool:
      return "|b1";
    case DType::kBF16:
      return nullptr;
  }
  return nullptr;
}

// Value of 'key' in the header dict, as the raw text up to the next ',' or '}'
// at depth 0 (tuples keep their parentheses).
Result<std::string> dict_value(const std::string& h, const std::string& key,
                               const std::string& path) {
  const std::string k = "'" + key + "'";
  size_t p = h.find(k);
  if (p == std::string::npos)
    return make_error(ErrorCode::kCorruptFile, path + ": npy header lacks " + k);
  p = h.find(':', p + k.size());
  if (p == std::string::npos)
    return make_error(ErrorCode::kCorruptFile, path + ": npy header malformed at " + k);
  ++p;
  while (p < h.size() && h[p] == ' ') ++p;
  size_t e = p;
  int depth = 0;
  while (e < h.size()) {
    const char c = h[e];
    if (c == '(') ++depth;
    if (c == ')') --depth;
    if (depth == 0 && (c == ',' || c == '}')) break;
    ++e;
  }
  return h.substr(p, e - p);
}

}  // namespace

Result<Tensor> read_npy(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return make_error(ErrorCode::kIo, "cannot open '" + path + "'");
  f.seekg(0, std::ios::end);
  const auto file_size = static_cast<uint64_t>(f.tellg());
  f.seekg(0);
  unsigned char pre[12] = {};
  f.read(reinterpret_cast<char*>(pre), 10);
  if (!f || std::memcmp(pre, "\x93NUMPY", 6) != 0)
    return make_error(ErrorCode::kCorruptFile, path + ": not an npy file (bad magic)");
  const int major = pre[6];
  uint64_t hlen = 0, pre_len = 10;
  if (major == 1) {
    hlen = pre[8] | (static_cast<uint64_t>(pre[9]) << 8);
  } else if (major == 2 || major == 3) {
    f.read(reinterpret_cast<char*>(pre + 10), 2);
    hlen = pre[8] | (static_cast<uint64_t>(pre[9]) << 8) | (static_cast<uint64_t>(pre[10]) << 16) |
           (static_cast<uint64_t>(pre[11]) << 24);
    pre_len = 12;
  } else {
    return make_error(ErrorCode::kUnsupported,
                      path + ": npy version " + std::to_string(major) + " not supported");
  }
  if (hlen > kMaxHeader || pre_len + hlen > file_size)
    return make_error(ErrorCode::kCorruptFile,
                      path + ": npy header length " + std::to_string(hlen) + " exceeds the file");
  std::string h(hlen, '\0');
  f.read(h.data(), static_cast<std::streamsize>(hlen));
  if (!f) return make_error(ErrorCode::kCorruptFile, path + ": truncated npy header");
  GRASPRT_ASSIGN_OR_RETURN(std::string descr, dict_value(h, "descr", path));
  GRASPRT_ASSIGN_OR_RETURN(std::string fortran, dict_value(h, "fortran_order", path));
  GRASPRT_ASSIGN_OR_RETURN(std::string shape_s, dict_value(h, "shape", path));
  if (descr.size() < 2) return make_error(ErrorCode::kCorruptFile, path + ": bad descr");
  GRASPRT_ASSIGN_OR_RETURN(DType dt, parse_descr(descr.substr(1, descr.size() - 2), path));
  if (fortran != "False")
    return make_error(ErrorCode::kUnsupported, path + ": Fortran-order npy not supported");
  std::vector<int64_t> dims;
  {
    std::string inner = shape_s;
    if (inner.size() < 2 || inner.front() != '(' || inner.back() != ')')
      return make_error(ErrorCode::kCorruptFile, path + ": bad shape " + shape_s);
    inner = inner.substr(1, inner.size() - 2);
    std::stringstream ss(inner);
    std::string item;
    while (std::getline(ss, item, ',')) {
      size_t a = item.find_first_not_of(' ');
      if (a == std::string::npos) continue;
      char* end = nullptr;
      const long long v = std::strtoll(item.c_str() + a, &end, 10);
      if (v < 0 || end == item.c_str() + a)
        return make_error(ErrorCode::kCorruptFile, path + ": bad dimension '" + item + "'");
      dims.push_back(v);
    }
  }
  GRASPRT_ASSIGN_OR_RETURN(Shape shape, Shape::from(dims.data(), static_cast<int>(dims.size())));
  GRASPRT_ASSIGN_OR_RETURN(int64_t n, shape.checked_numel());
  uint64_t bytes = 0;
  if (__builtin_mul_overflow(static_cast<uint64_t>(n), dtype_size(dt), &bytes) ||
      bytes > file_size - pre_len - hlen) {
    return make_error(ErrorCode::kCorruptFile,
                      path + ": npy data for " + shape.to_string() + " exceeds the file");
  }
  GRASPRT_ASSIGN_OR_RETURN(Tensor t, Tensor::empty(shape, dt));
  f.read(static_cast<char*>(t.raw()), static_cast<std::streamsize>(bytes));
  if (!f) return make_error(ErrorCode::kIo, path + ": read failed");
  return t;
}

Status write_npy(const std::string& path, const Tensor& t) {
  const char* descr = descr_of(t.dtype());
  if (descr == nullptr)
    return make_error(ErrorCode::kUnsupported,
                      "npy has no " + std::string(dtype_name(t.dtype())) + " dtype; convert first");
  GRASPRT_ASSIGN_OR_RETURN(Tensor c, t.clone());
  std::string shape = "(";
  for (int i = 0; i < c.rank(); ++i)
    shape += std::to_string(c.dim(i)) + (c.rank() == 1 || i + 1 < c.rank() ? "," : "");
  shape += ")";
  std::string h =
      std::string("{'descr': '") + descr + "', 'fortran_order': False, 'shape': " + shape + ", }";
  const size_t total = 10 + h.size() + 1;
  h.append((64 - total % 64) % 64, ' ');
  h += '\n';
  std::string bytes = "\x93NUMPY";
  bytes += '\x01';
  bytes += '\x00';
  bytes += static_cast<char>(h.size() & 0xff);
  bytes += static_cast<char>((h.size() >> 8) & 0xff);
  bytes += h;
  bytes.append(static_cast<const char*>(c.raw()), c.nbytes());
  return write_file_atomically(path, bytes.data(), bytes.size());
}

}  // namespace grasprt
