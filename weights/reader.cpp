#include "weights/reader.hpp"

#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstring>
#include <map>
#include <vector>

#include "engine/threads.hpp"
#include "weights/byte_cursor.hpp"
#include "weights/crc32c.hpp"
#include "weights/mapped_file.hpp"
#include "weights/metadata_codec.hpp"
#include "weights/utf8.hpp"

namespace grasprt::weights {

struct WeightsFile::State {
  std::shared_ptr<const void> owner;  // the mapping or the caller's bytes
  const std::byte* data = nullptr;
  uint64_t size = 0;
  std::string source;
  uint16_t minor = 0;
  uint64_t header_bytes = 0;
  Verify verify = Verify::kLazy;
  Metadata metadata;
  std::vector<TensorInfo> tensors;
  std::map<std::string, size_t, std::less<>> index;
  std::unique_ptr<std::atomic<uint8_t>[]> crc_state;  // CrcState per tensor
  bool file_mapped = false;                           // open(): data is a read-only file mapping
};

namespace {

template <typename T>
T load(const std::byte* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

Status corrupt(std::string msg) {
  return make_error(ErrorCode::kCorruptFile, std::move(msg));
}
Status out_of_range(std::string msg) {
  return make_error(ErrorCode::kOutOfRange, std::move(msg));
}

std::string hex32(uint32_t v) {
  char b[16];
  std::snprintf(b, sizeof b, "0x%08X", v);
  return b;
}

uint32_t header_crc(const std::byte* data, uint64_t header_bytes) {
  static constexpr unsigned char kZeros[4] = {0, 0, 0, 0};
  uint32_t c = crc32c(data, preamble::kHeaderCrc);
  c = crc32c_extend(c, kZeros, 4);
  return crc32c_extend(c, data + kPreambleBytes,
                       static_cast<size_t>(header_bytes - kPreambleBytes));
}

struct Preamble {
  uint16_t major = 0, minor = 0;
  uint64_t header_bytes = 0, file_bytes = 0, metadata_offset = 0, table_offset = 0;
  uint32_t metadata_count = 0, tensor_count = 0;
};

// Section 3, in the documented order of checks.
Result<Preamble> parse_preamble(const std::byte* d, uint64_t size) {
  if (size < kPreambleBytes) {
    return corrupt("truncated header: file is " + std::to_string(size) +
                   " bytes, the preamble alone is " + std::to_string(kPreambleBytes));
  }
  if (std::memcmp(d, kMagic, sizeof kMagic) != 0) {
    return corrupt("not a grasprt weights file (bad magic at byte 0)");
  }
  const auto endian = load<uint8_t>(d + preamble::kEndianness);
  if (endian != kLittleEndian) {
    return make_error(ErrorCode::kUnsupported,
                      "endianness byte " + std::to_string(endian) +
                          " at byte 12 (only 1 = little-endian is defined)");
  }
  Preamble p{};
  p.major = load<uint16_t>(d + preamble::kMajor);
  p.minor = load<uint16_t>(d + preamble::kMinor);
  if (p.major > kMajorVersion) {
    return make_error(ErrorCode::kUnsupported, "format major version " + std::to_string(p.major) +
                                                   " is newer than this reader's " +
                                                   std::to_string(kMajorVersion));
  }
  if (p.major == 0) return corrupt("format major version 0 is invalid");
  const bool newer_minor = p.minor > kMinorVersion;
  for (size_t i = preamble::kReserved; i < preamble::kHeaderBytes; ++i) {
    if (d[i] != std::byte{0}) return corrupt("reserved byte " + std::to_string(i) + " is not zero");
  }
  if (!newer_minor && load<uint32_t>(d + preamble::kFlags) != 0) {
    return corrupt("flags at byte 56 must be zero in minor version " + std::to_string(p.minor));
  }
  p.header_bytes = load<uint64_t>(d + preamble::kHeaderBytes);
  p.file_bytes = load<uint64_t>(d + preamble::kFileBytes);
  if (p.header_bytes < kPreambleBytes) {
    return corrupt("header_bytes " + std::to_string(p.header_bytes) +
                   " is below the preamble size 64");
  }
  if (p.header_bytes > kMaxHeaderBytes) {
    return out_of_range("header_bytes " + std::to_string(p.header_bytes) + " exceeds the limit " +
                        std::to_string(kMaxHeaderBytes));
  }
  if (p.file_bytes != size) {
    if (size < p.file_bytes) {
      return corrupt("truncated file: it is " + std::to_string(size) + " bytes, the header says " +
                     std::to_string(p.file_bytes));
    }
    return corrupt("file is " + std::to_string(size) + " bytes, the header says " +
                   std::to_string(p.file_bytes) + " (trailing bytes)");
  }
  if (p.header_bytes > size) {
    return corrupt("truncated header: header_bytes " + std::to_string(p.header_bytes) +
                   " exceeds the file size " + std::to_string(size));
  }
  const uint32_t stored = load<uint32_t>(d + preamble::kHeaderCrc);
  const uint32_t computed = header_crc(d, p.header_bytes);
  if (stored != computed) {
    return make_error(
        ErrorCode::kChecksumMismatch,
        "header checksum mismatch: stored " + hex32(stored) + ", computed " + hex32(computed));
  }
  p.metadata_count = load<uint32_t>(d + preamble::kMetadataCount);
  p.tensor_count = load<uint32_t>(d + preamble::kTensorCount);
  p.metadata_offset = load<uint64_t>(d + preamble::kMetadataOffset);
  p.table_offset = load<uint64_t>(d + preamble::kTableOffset);
  if (p.metadata_count > kMaxMetadataCount) {
    return out_of_range("metadata_count " + std::to_string(p.metadata_count) +
                        " exceeds the limit " + std::to_string(kMaxMetadataCount));
  }
  if (p.tensor_count > kMaxTensorCount) {
    return out_of_range("tensor_count " + std::to_string(p.tensor_count) + " exceeds the limit " +
                        std::to_string(kMaxTensorCount));
  }
  if (p.metadata_offset < kPreambleBytes || (!newer_minor && p.metadata_offset != kPreambleBytes)) {
    return corrupt("metadata_offset " + std::to_string(p.metadata_offset) + " must be 64");
  }
  if (p.metadata_offset > p.table_offset || p.table_offset > p.header_bytes) {
    return corrupt("sections out of order: metadata_offset " + std::to_string(p.metadata_offset) +
                   ", table_offset " + std::to_string(p.table_offset) + ", header_bytes " +
                   std::to_string(p.header_bytes));
  }
  return p;
}

// Smallest encoded sizes, to bound counts by the bytes present.
constexpr uint64_t kMinMetadataEntry = 2 + 1 + 1 + 8;
constexpr uint64_t kMinTensorEntry = 2 + 1 + 2 + 1 + 1 + 8 + 8 + 4;

bool is_printable_ascii(std::string_view s) {
  for (char c : s)
    if (static_cast<unsigned char>(c) < 0x21 || static_cast<unsigned char>(c) > 0x7e) return false;
  return true;
}

bool has_control_bytes(std::string_view s) {
  for (char c : s)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) return true;
  return false;
}

Status parse_metadata(const std::byte* d, const Preamble& p, Metadata* out) {
  const uint64_t bytes = p.table_offset - p.metadata_offset;
  if (p.metadata_count > bytes / kMinMetadataEntry) {
    return corrupt("metadata_count " + std::to_string(p.metadata_count) + " cannot fit in the " +
                   std::to_string(bytes) + "-byte metadata section");
  }
  const bool skip_unknown = p.minor > kMinorVersion;
  ByteCursor cur(d + p.metadata_offset, bytes, p.metadata_offset);
  for (uint32_t i = 0; i < p.metadata_count; ++i) {
    const std::string what = "metadata entry " + std::to_string(i);
    const uint64_t at = cur.position();
    uint16_t key_len = 0;
    GRASPRT_RETURN_IF_ERROR(cur.read(&key_len, what + " key length"));
    if (key_len == 0) return corrupt(what + " at byte " + std::to_string(at) + ": empty key");
    if (key_len > kMaxKeyBytes) {
      return out_of_range(what + " at byte " + std::to_string(at) + ": key of " +
                          std::to_string(key_len) + " bytes exceeds the limit " +
                          std::to_string(kMaxKeyBytes));
    }
    const std::byte* kp = nullptr;
    GRASPRT_RETURN_IF_ERROR(cur.take(key_len, &kp, what + " key"));
    std::string key(reinterpret_cast<const char*>(kp), key_len);
    if (!is_printable_ascii(key)) {
      return corrupt(what + " at byte " + std::to_string(at) + ": key is not printable ASCII");
    }
    if (out->contains(key)) return corrupt("duplicate metadata key '" + key + "'");
    uint8_t type = 0;
    uint64_t value_bytes = 0;
    GRASPRT_RETURN_IF_ERROR(cur.read(&type, "type of metadata '" + key + "'"));
    GRASPRT_RETURN_IF_ERROR(cur.read(&value_bytes, "value_bytes of metadata '" + key + "'"));
    const uint64_t vat = cur.position();
    const std::byte* vp = nullptr;
    GRASPRT_RETURN_IF_ERROR(cur.take(value_bytes, &vp, "value of metadata '" + key + "'"));
    GRASPRT_ASSIGN_OR_RETURN(std::optional<MetaValue> v,
                             decode_metadata_value(type, vp, value_bytes, vat, skip_unknown, key));
    if (v) out->set(std::move(key), std::move(*v));
  }
  if (cur.remaining() != 0) {
    return corrupt(std::to_string(cur.remaining()) + " bytes after the last metadata entry (byte " +
                   std::to_string(cur.position()) + ")");
  }
  return Status::ok();
}

Status parse_tensor_entry(ByteCursor* cur, uint32_t i, bool newer_minor, TensorInfo* t) {
  const std::string what = "tensor entry " + std::to_string(i);
  const uint64_t at = cur->position();
  uint16_t name_len = 0;
  GRASPRT_RETURN_IF_ERROR(cur->read(&name_len, what + " name length"));
  if (name_len == 0) return corrupt(what + " at byte " + std::to_string(at) + ": empty name");
  if (name_len > kMaxNameBytes) {
    return out_of_range(what + " at byte " + std::to_string(at) + ": name of " +
                        std::to_string(name_len) + " bytes exceeds the limit " +
                        std::to_string(kMaxNameBytes));
  }
  const std::byte* np = nullptr;
  GRASPRT_RETURN_IF_ERROR(cur->take(name_len, &np, what + " name"));
  t->name.assign(reinterpret_cast<const char*>(np), name_len);
  if (!is_valid_utf8(t->name) || has_control_bytes(t->name)) {
    return corrupt(what + " at byte " + std::to_string(at) + ": name is not printable UTF-8");
  }
  const std::string tn = "tensor '" + t->name + "'";
  uint16_t dtype = 0;
  uint8_t rank = 0, reserved = 0;
  GRASPRT_RETURN_IF_ERROR(cur->read(&dtype, tn + " dtype"));
  GRASPRT_RETURN_IF_ERROR(cur->read(&rank, tn + " rank"));
  GRASPRT_RETURN_IF_ERROR(cur->read(&reserved, tn + " reserved byte"));
  t->dtype = static_cast<FileDType>(dtype);
  if ((dtype == 0 || dtype > kMaxKnownDType) && !newer_minor) {
    return corrupt(tn + ": unknown dtype " + std::to_string(dtype));
  }
  if (rank > kMaxRank) {
    return out_of_range(tn + ": rank " + std::to_string(rank) + " exceeds the limit " +
                        std::to_string(kMaxRank));
  }
  if (reserved != 0) return corrupt(tn + ": reserved byte is not zero");
  int64_t dims[kMaxRank] = {};
  for (int k = 0; k < rank; ++k) {
    uint64_t dim = 0;
    GRASPRT_RETURN_IF_ERROR(cur->read(&dim, tn + " dims"));
    if (dim > kMaxDim) {
      return out_of_range(tn + ": dim " + std::to_string(k) + " = " + std::to_string(dim) +
                          " exceeds the limit 2^62");
    }
    dims[k] = static_cast<int64_t>(dim);
  }
  GRASPRT_ASSIGN_OR_RETURN(t->shape, Shape::from(dims, rank));
  GRASPRT_RETURN_IF_ERROR(cur->read(&t->offset, tn + " offset"));
  GRASPRT_RETURN_IF_ERROR(cur->read(&t->byte_length, tn + " byte_length"));
  GRASPRT_RETURN_IF_ERROR(cur->read(&t->crc32c, tn + " crc32c"));
  Result<int64_t> numel = t->shape.checked_numel();
  if (!numel)
    return out_of_range(tn + ": element count of " + t->shape.to_string() + " overflows int64");
  return Status::ok();
}

// Section 6 for tensor `t`, whose predecessor ends at `prev_end`.
Status check_placement(const std::byte* d, uint64_t size, uint64_t prev_end, const TensorInfo& t) {
  const std::string tn = "tensor '" + t.name + "'";
  if (t.offset % kAlignment != 0) {
    return corrupt(tn + ": offset " + std::to_string(t.offset) + " is not a multiple of 64");
  }
  uint64_t end = 0;
  if (__builtin_add_overflow(t.offset, t.byte_length, &end) || end > size) {
    return corrupt(tn + ": bytes [" + std::to_string(t.offset) + ", +" +
                   std::to_string(t.byte_length) + ") extend past the end of the file (" +
                   std::to_string(size) + " bytes)");
  }
  const uint64_t expected = align_up(prev_end);  // prev_end <= size < 2^63: no overflow
  if (t.offset < expected) {
    return corrupt(tn + ": offset " + std::to_string(t.offset) +
                   " overlaps the previous tensor or the header (ends at " +
                   std::to_string(prev_end) + ")");
  }
  if (t.offset > expected) {
    return corrupt(tn + ": offset " + std::to_string(t.offset) + ", expected " +
                   std::to_string(expected) + " (padding must be minimal)");
  }
  for (uint64_t k = prev_end; k < t.offset; ++k) {
    if (d[k] != std::byte{0}) {
      return corrupt("non-zero padding byte at " + std::to_string(k) + " before " + tn);
    }
  }
  if (t.known_dtype()) {
    const uint64_t numel = static_cast<uint64_t>(t.shape.numel());
    uint64_t expect_bytes = 0;
    if (__builtin_mul_overflow(numel, file_dtype_size(t.dtype), &expect_bytes)) {
      return out_of_range(tn + ": byte size of " + t.shape.to_string() + " overflows");
    }
    if (expect_bytes != t.byte_length) {
      return corrupt(tn + ": byte_length " + std::to_string(t.byte_length) + " but " +
                     file_dtype_name(t.dtype) + t.shape.to_string() + " needs " +
                     std::to_string(expect_bytes));
    }
  }
  return Status::ok();
}

Status parse_tensors(const std::byte* d, uint64_t size, const Preamble& p,
                     std::vector<TensorInfo>* tensors,
                     std::map<std::string, size_t, std::less<>>* index) {
  const uint64_t bytes = p.header_bytes - p.table_offset;
  if (p.tensor_count > bytes / kMinTensorEntry) {
    return corrupt("tensor_count " + std::to_string(p.tensor_count) + " cannot fit in the " +
                   std::to_string(bytes) + "-byte tensor table");
  }
  tensors->reserve(p.tensor_count);
  ByteCursor cur(d + p.table_offset, bytes, p.table_offset);
  uint64_t prev_end = p.header_bytes;
  for (uint32_t i = 0; i < p.tensor_count; ++i) {
    TensorInfo t;
    GRASPRT_RETURN_IF_ERROR(parse_tensor_entry(&cur, i, p.minor > kMinorVersion, &t));
    if (index->count(t.name)) return corrupt("duplicate tensor name '" + t.name + "'");
    GRASPRT_RETURN_IF_ERROR(check_placement(d, size, prev_end, t));
    prev_end = t.offset + t.byte_length;
    index->emplace(t.name, tensors->size());
    tensors->push_back(std::move(t));
  }
  if (cur.remaining() != 0) {
    return corrupt(std::to_string(cur.remaining()) + " bytes after the last tensor entry (byte " +
                   std::to_string(cur.position()) + ")");
  }
  if (prev_end != size) {
    return corrupt(std::to_string(size - prev_end) +
                   " trailing bytes after the last tensor (byte " + std::to_string(prev_end) + ")");
  }
  return Status::ok();
}

}  // namespace

Result<WeightsFile> WeightsFile::from_memory(std::shared_ptr<const void> owner, const void* data,
                                             size_t size, const OpenOptions& options,
                                             std::string source_name) {
  GRASPRT_ASSIGN_OR_RETURN(
      WeightsFile f, parse(std::move(owner), data, size, options, std::move(source_name), false));
  if (options.verify == Verify::kOnLoad) GRASPRT_RETURN_IF_ERROR(f.verify_all());
  return f;
}

Result<WeightsFile> WeightsFile::parse(std::shared_ptr<const void> owner, const void* data,
                                       size_t size, const OpenOptions& options,
                                       std::string source_name, bool file_mapped) {
  auto st = std::make_shared<State>();
  st->file_mapped = file_mapped;
  st->owner = std::move(owner);
  st->data = static_cast<const std::byte*>(data);
  st->size = size;
  st->source = std::move(source_name);
  st->verify = options.verify;
  const std::string ctx = "'" + st->source + "': ";
  auto fail = [&](Status s) { return std::move(s.with_context(ctx)); };

  Result<Preamble> pre = parse_preamble(st->data, st->size);
  if (!pre) return fail(pre.status());
  st->minor = pre->minor;
  st->header_bytes = pre->header_bytes;
  if (Status s = parse_metadata(st->data, *pre, &st->metadata); !s) return fail(s);
  if (Status s = parse_tensors(st->data, st->size, *pre, &st->tensors, &st->index); !s)
    return fail(s);
  st->crc_state = std::make_unique<std::atomic<uint8_t>[]>(st->tensors.size());
  for (size_t i = 0; i < st->tensors.size(); ++i) st->crc_state[i].store(0);

  WeightsFile f;
  f.state_ = std::move(st);
  return f;
}

// Verify::kOnLoad of a file reads it with pread into small reused buffers
// rather than through the fresh mapping: on the 2-core test VM, building the
// page tables of a fresh 100 MB mapping (MAP_POPULATE or faults, with or
// without MADV_WILLNEED / MADV_HUGEPAGE) cost ~45 ms of CPU against ~9 ms for
// the CRCs themselves, while pread from the page cache into an L2-resident
// buffer costs ~2 ms more than the CRCs (bench_weights FreshVerify/*). The
// mapping stays lazy; views fault their pages in when a model touches them.
void WeightsFile::check_crcs_by_reading(int fd) const {
  constexpr size_t kChunk = size_t{1} << 20;
  const auto n = static_cast<int64_t>(state_->tensors.size());
  parallel_for(n, [&](int64_t begin, int64_t end) {
    std::vector<std::byte> buf(kChunk);
    for (int64_t i = begin; i < end; ++i) {
      const TensorInfo& t = state_->tensors[static_cast<size_t>(i)];
      uint32_t crc = 0;
      bool read_all = true;
      for (uint64_t done = 0; done < t.byte_length && read_all;) {
        const auto want = static_cast<size_t>(std::min<uint64_t>(kChunk, t.byte_length - done));
        const ssize_t got = ::pread(fd, buf.data(), want, static_cast<off_t>(t.offset + done));
        read_all = got == static_cast<ssize_t>(want);
        if (read_all) crc = crc32c_extend(crc, buf.data(), want);
        done += want;
      }
      // A failed read leaves the tensor unchecked: verify_all() then reads it
      // through the mapping, which reports the same error any later use would.
      if (read_all) {
        state_->crc_state[static_cast<size_t>(i)].store(
            static_cast<uint8_t>(crc == t.crc32c ? CrcState::kOk : CrcState::kMismatch),
            std::memory_order_release);
      }
    }
  });
}

Result<WeightsFile> WeightsFile::open(const std::string& path, const OpenOptions& options) {
  const bool on_load = options.verify == Verify::kOnLoad;
  int fd = -1;  // the mapped file's descriptor, kept for on-load reads
  GRASPRT_ASSIGN_OR_RETURN(std::shared_ptr<const MappedFile> m,
                           MappedFile::open(path, false, on_load ? &fd : nullptr));
  const std::byte* data = m->data();
  const auto size = static_cast<size_t>(m->size());
  Result<WeightsFile> f = parse(std::move(m), data, size, options, path, true);
  if (f && on_load) f->check_crcs_by_reading(fd);
  if (fd >= 0) ::close(fd);
  if (f && on_load) GRASPRT_RETURN_IF_ERROR(f->verify_all());
  return f;
}

const std::string& WeightsFile::source() const {
  return state_->source;
}
uint16_t WeightsFile::minor_version() const {
  return state_->minor;
}
uint64_t WeightsFile::file_size() const {
  return state_->size;
}
uint64_t WeightsFile::header_bytes() const {
  return state_->header_bytes;
}
const Metadata& WeightsFile::metadata() const {
  return state_->metadata;
}
const std::vector<TensorInfo>& WeightsFile::tensors() const {
  return state_->tensors;
}

const TensorInfo* WeightsFile::find(std::string_view name) const {
  auto it = state_->index.find(name);
  return it == state_->index.end() ? nullptr : &state_->tensors[it->second];
}

Result<size_t> WeightsFile::index_of(std::string_view name) const {
  auto it = state_->index.find(name);
  if (it == state_->index.end()) {
    return make_error(ErrorCode::kNotFound,
                      "tensor '" + std::string(name) + "' not found in '" + state_->source + "'");
  }
  return it->second;
}

CrcState WeightsFile::crc_state(size_t index) const {
  return static_cast<CrcState>(state_->crc_state[index].load(std::memory_order_acquire));
}

Status WeightsFile::verify_tensor(size_t index) const {
  const TensorInfo& t = state_->tensors[index];
  auto& slot = state_->crc_state[index];
  uint8_t s = slot.load(std::memory_order_acquire);
  if (s == static_cast<uint8_t>(CrcState::kUnchecked)) {
    const uint32_t c = crc32c(state_->data + t.offset, static_cast<size_t>(t.byte_length));
    s = static_cast<uint8_t>(c == t.crc32c ? CrcState::kOk : CrcState::kMismatch);
    slot.store(s, std::memory_order_release);
  }
  if (s == static_cast<uint8_t>(CrcState::kOk)) return Status::ok();
  const uint32_t c = crc32c(state_->data + t.offset, static_cast<size_t>(t.byte_length));
  return make_error(ErrorCode::kChecksumMismatch,
                    "'" + state_->source + "': tensor '" + t.name + "' checksum mismatch: stored " +
                        hex32(t.crc32c) + ", computed " + hex32(c) + " over " +
                        std::to_string(t.byte_length) + " bytes at " + std::to_string(t.offset));
}

Status WeightsFile::verify_all() const {
  const auto n = static_cast<int64_t>(state_->tensors.size());
  parallel_for(n, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) (void)verify_tensor(static_cast<size_t>(i));
  });
  for (int64_t i = 0; i < n; ++i) GRASPRT_RETURN_IF_ERROR(verify_tensor(static_cast<size_t>(i)));
  return Status::ok();
}

Status WeightsFile::verify_on_access(size_t index) const {
  if (state_->verify == Verify::kOff) return Status::ok();
  return verify_tensor(index);
}

Result<std::span<const std::byte>> WeightsFile::bytes(std::string_view name) const {
  GRASPRT_ASSIGN_OR_RETURN(size_t i, index_of(name));
  GRASPRT_RETURN_IF_ERROR(verify_on_access(i));
  const TensorInfo& t = state_->tensors[i];
  return std::span<const std::byte>(state_->data + t.offset, static_cast<size_t>(t.byte_length));
}

Result<Tensor> WeightsFile::get(std::string_view name) const {
  GRASPRT_ASSIGN_OR_RETURN(size_t i, index_of(name));
  const TensorInfo& t = state_->tensors[i];
  const std::optional<DType> dt = to_engine_dtype(t.dtype);
  if (!dt) {
    return make_error(ErrorCode::kUnsupported, "'" + state_->source + "': tensor '" + t.name +
                                                   "' has dtype " + file_dtype_name(t.dtype) +
                                                   ", which has no engine tensor type");
  }
  GRASPRT_RETURN_IF_ERROR(verify_on_access(i));
  return Tensor::borrow(static_cast<const void*>(state_->data + t.offset), t.shape, *dt,
                        std::shared_ptr<const void>(state_));
}

Result<Tensor> WeightsFile::require(std::string_view name, const Shape& shape, DType dtype) const {
  const TensorInfo* info = find(name);
  if (!info) return index_of(name).status();
  if (!(info->shape == shape)) {
    return make_error(ErrorCode::kShapeMismatch, "'" + state_->source + "': tensor '" + info->name +
                                                     "' has shape " + info->shape.to_string() +
                                                     ", expected " + shape.to_string());
  }
  const std::optional<DType> dt = to_engine_dtype(info->dtype);
  if (dt != dtype) {
    return make_error(ErrorCode::kInvalidArgument,
                      "'" + state_->source + "': tensor '" + info->name + "' has dtype " +
                          file_dtype_name(info->dtype) + ", expected " +
                          std::string(dtype_name(dtype)));
  }
  return get(name);
}

}  // namespace grasprt::weights

namespace grasprt::weights {

void WeightsFile::release_resident_pages() const {
  if (!state_ || !state_->file_mapped || state_->size == 0) return;
  // The mapping starts on a page boundary (mmap), so its whole length can go.
  ::madvise(const_cast<std::byte*>(state_->data), static_cast<size_t>(state_->size), MADV_DONTNEED);
}

void WeightsFile::release_resident_pages(std::span<const std::byte> bytes) const {
  if (!state_ || !state_->file_mapped || bytes.empty()) return;
  const auto base = reinterpret_cast<uintptr_t>(state_->data);
  const uintptr_t end = base + state_->size;
  uintptr_t lo = reinterpret_cast<uintptr_t>(bytes.data());
  uintptr_t hi = lo + bytes.size();
  if (lo < base || hi > end) return;
  const auto page = static_cast<uintptr_t>(::sysconf(_SC_PAGESIZE));
  lo = lo / page * page;  // >= base: the mapping is page aligned
  hi = std::min(end, (hi + page - 1) / page * page);
  ::madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_DONTNEED);
}

}  // namespace grasprt::weights
