#include "weights/writer.hpp"

#include <cstring>

#include "weights/atomic_file_stream.hpp"
#include "weights/byte_sink.hpp"
#include "weights/crc32c.hpp"
#include "weights/metadata_codec.hpp"
#include "weights/utf8.hpp"

namespace grasprt::weights {
namespace {

Status invalid(std::string msg) {
  return make_error(ErrorCode::kInvalidArgument, std::move(msg));
}

Status check_key(const std::string& key) {
  if (key.empty() || key.size() > kMaxKeyBytes) {
    return invalid("metadata key '" + key + "' must be 1.." + std::to_string(kMaxKeyBytes) +
                   " bytes");
  }
  for (char c : key) {
    if (static_cast<unsigned char>(c) < 0x21 || static_cast<unsigned char>(c) > 0x7e) {
      return invalid("metadata key '" + key + "' must be printable ASCII without spaces");
    }
  }
  return Status::ok();
}

Status check_value(const std::string& key, const MetaValue& v) {
  auto check_string = [&](const std::string& s) -> Status {
    if (s.size() > kMaxStringBytes) return invalid("metadata '" + key + "': string too long");
    if (!is_valid_utf8(s)) return invalid("metadata '" + key + "': string is not valid UTF-8");
    return Status::ok();
  };
  if (const auto* s = v.get_if<std::string>()) return check_string(*s);
  if (v.count() > kMaxArrayCount && v.type() == MetaType::kArray) {
    return invalid("metadata '" + key + "': array of " + std::to_string(v.count()) +
                   " elements exceeds the limit " + std::to_string(kMaxArrayCount));
  }
  if (const auto* a = v.get_if<std::vector<std::string>>()) {
    for (const auto& s : *a) GRASPRT_RETURN_IF_ERROR(check_string(s));
  }
  return Status::ok();
}

}  // namespace

Status Writer::add_tensor(std::string name, FileDType dtype, const Shape& shape, const void* data,
                          uint64_t byte_length, std::shared_ptr<const void> keepalive) {
  if (name.empty() || name.size() > kMaxNameBytes) {
    return invalid("tensor name '" + name + "' must be 1.." + std::to_string(kMaxNameBytes) +
                   " bytes");
  }
  if (!is_valid_utf8(name)) return invalid("tensor name '" + name + "' is not valid UTF-8");
  for (char c : name) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
      return invalid("tensor name '" + name + "' contains a control character");
    }
  }
  if (names_.count(name)) return invalid("duplicate tensor name '" + name + "'");
  const size_t esize = file_dtype_size(dtype);
  if (esize == 0) return invalid("tensor '" + name + "': unknown dtype " + file_dtype_name(dtype));
  for (int i = 0; i < shape.rank(); ++i) {
    if (shape[i] < 0 || static_cast<uint64_t>(shape[i]) > kMaxDim) {
      return invalid("tensor '" + name + "': dim " + std::to_string(shape[i]) + " out of range");
    }
  }
  Result<int64_t> numel = shape.checked_numel();
  uint64_t expect = 0;
  if (!numel || __builtin_mul_overflow(static_cast<uint64_t>(*numel), esize, &expect)) {
    return invalid("tensor '" + name + "': size of " + shape.to_string() + " overflows");
  }
  if (expect != byte_length) {
    return invalid("tensor '" + name + "': " + file_dtype_name(dtype) + shape.to_string() +
                   " needs " + std::to_string(expect) + " bytes, got " +
                   std::to_string(byte_length));
  }
  if (byte_length > 0 && data == nullptr) return invalid("tensor '" + name + "': null data");
  names_.emplace(name, tensors_.size());
  tensors_.push_back({std::move(name), dtype, shape, static_cast<const std::byte*>(data),
                      byte_length, std::move(keepalive)});
  return Status::ok();
}

Status Writer::add_tensor(std::string name, const Tensor& tensor) {
  Tensor t = tensor;
  if (!t.is_contiguous()) {
    GRASPRT_ASSIGN_OR_RETURN(t, tensor.clone());
  }
  // The Tensor copy shares (and so pins) the storage.
  auto holder = std::make_shared<Tensor>(t);
  return add_tensor(std::move(name), from_engine_dtype(t.dtype()), t.shape(), holder->raw(),
                    t.nbytes(), std::shared_ptr<const void>(holder, holder->raw()));
}

Result<Writer::Layout> Writer::layout() const {
  if (metadata_.size() > kMaxMetadataCount) return invalid("too many metadata entries");
  if (tensors_.size() > kMaxTensorCount) return invalid("too many tensors");
  Layout l;
  std::string& h = l.header;
  h.assign(kPreambleBytes, '\0');
  for (const auto& e : metadata_.entries()) {
    GRASPRT_RETURN_IF_ERROR(check_key(e.key));
    GRASPRT_RETURN_IF_ERROR(check_value(e.key, e.value));
    encode_metadata_entry(&h, e.key, e.value);
  }
  const uint64_t table_offset = h.size();
  uint64_t table_bytes = 0;
  for (const auto& t : tensors_) table_bytes += 2 + t.name.size() + 4 + 8 * t.shape.rank() + 20;
  const uint64_t header_bytes = table_offset + table_bytes;
  if (header_bytes > kMaxHeaderBytes) {
    return invalid("header of " + std::to_string(header_bytes) + " bytes exceeds the limit");
  }
  uint64_t end = header_bytes;
  for (const auto& t : tensors_) {
    const uint64_t off = align_up(end);
    l.offsets.push_back(off);
    end = off + t.byte_length;
    put_bytes<uint16_t>(&h, static_cast<uint16_t>(t.name.size()));
    h += t.name;
    put_bytes<uint16_t>(&h, static_cast<uint16_t>(t.dtype));
    put_bytes<uint8_t>(&h, static_cast<uint8_t>(t.shape.rank()));
    put_bytes<uint8_t>(&h, 0);
    for (int k = 0; k < t.shape.rank(); ++k)
      put_bytes<uint64_t>(&h, static_cast<uint64_t>(t.shape[k]));
    put_bytes<uint64_t>(&h, off);
    put_bytes<uint64_t>(&h, t.byte_length);
    put_bytes<uint32_t>(&h, crc32c(t.data, static_cast<size_t>(t.byte_length)));
  }
  l.file_bytes = end;
  std::memcpy(h.data(), kMagic, sizeof kMagic);
  patch_bytes<uint16_t>(&h, preamble::kMajor, kMajorVersion);
  patch_bytes<uint16_t>(&h, preamble::kMinor, kMinorVersion);
  patch_bytes<uint8_t>(&h, preamble::kEndianness, kLittleEndian);
  patch_bytes<uint64_t>(&h, preamble::kHeaderBytes, header_bytes);
  patch_bytes<uint64_t>(&h, preamble::kFileBytes, l.file_bytes);
  patch_bytes<uint32_t>(&h, preamble::kMetadataCount, static_cast<uint32_t>(metadata_.size()));
  patch_bytes<uint32_t>(&h, preamble::kTensorCount, static_cast<uint32_t>(tensors_.size()));
  patch_bytes<uint64_t>(&h, preamble::kMetadataOffset, kPreambleBytes);
  patch_bytes<uint64_t>(&h, preamble::kTableOffset, table_offset);
  // CRC with its own field taken as zero (it is zero right now).
  patch_bytes<uint32_t>(&h, preamble::kHeaderCrc, crc32c(h.data(), h.size()));
  return l;
}

Status Writer::write(const std::string& path) const {
  GRASPRT_ASSIGN_OR_RETURN(Layout l, layout());
  GRASPRT_ASSIGN_OR_RETURN(AtomicFileStream out, AtomicFileStream::create(path));
  GRASPRT_RETURN_IF_ERROR(out.write(l.header.data(), l.header.size()));
  uint64_t pos = l.header.size();
  for (size_t i = 0; i < tensors_.size(); ++i) {
    GRASPRT_RETURN_IF_ERROR(out.write_zeros(static_cast<size_t>(l.offsets[i] - pos)));
    GRASPRT_RETURN_IF_ERROR(
        out.write(tensors_[i].data, static_cast<size_t>(tensors_[i].byte_length)));
    pos = l.offsets[i] + tensors_[i].byte_length;
  }
  return out.commit();
}

Result<std::vector<std::byte>> Writer::to_bytes() const {
  GRASPRT_ASSIGN_OR_RETURN(Layout l, layout());
  std::vector<std::byte> out(static_cast<size_t>(l.file_bytes));
  std::memcpy(out.data(), l.header.data(), l.header.size());
  for (size_t i = 0; i < tensors_.size(); ++i) {
    if (tensors_[i].byte_length > 0) {
      std::memcpy(out.data() + l.offsets[i], tensors_[i].data,
                  static_cast<size_t>(tensors_[i].byte_length));
    }
  }
  return out;
}

}  // namespace grasprt::weights
