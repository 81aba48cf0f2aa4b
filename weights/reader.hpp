// Reader of .grw weights files (docs/weights-format.md): maps the file
// read-only, checks every rule of the header, and hands out zero-copy tensor
// views whose keepalive pins the mapping.
//
// Thread safety: a WeightsFile is immutable after open except for the cached
// per-tensor CRC results, which are atomic; any number of threads may call
// its const methods. Copies share one mapping.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "engine/shape.hpp"
#include "engine/status.hpp"
#include "engine/tensor.hpp"
#include "weights/format.hpp"
#include "weights/metadata.hpp"

namespace grasprt::weights {

// When tensor CRCs are checked (the header CRC is always checked).
enum class Verify {
  kOff,     // only by verify_all() / verify_tensor()
  kLazy,    // on a tensor's first access; the result is cached
  kOnLoad,  // every tensor before open() returns
};

struct OpenOptions {
  Verify verify = Verify::kLazy;
};

struct TensorInfo {
  std::string name;
  FileDType dtype = FileDType::kInvalid;  // may be a value newer than this reader
  Shape shape;
  uint64_t offset = 0;       // absolute, multiple of 64
  uint64_t byte_length = 0;  // exact bytes at offset
  uint32_t crc32c = 0;
  bool known_dtype() const { return file_dtype_size(dtype) != 0; }
};

enum class CrcState : uint8_t { kUnchecked = 0, kOk = 1, kMismatch = 2 };

class WeightsFile {
 public:
  WeightsFile() = default;

  // Errors: kNotFound/kIo (OS), kCorruptFile, kUnsupported, kOutOfRange,
  // kChecksumMismatch; every message starts with the path.
  static Result<WeightsFile> open(const std::string& path, const OpenOptions& options = {});
  // Same checks on bytes already in memory; `owner` keeps them alive (may be
  // null if the caller guarantees they outlive every view).
  static Result<WeightsFile> from_memory(std::shared_ptr<const void> owner, const void* data,
                                         size_t size, const OpenOptions& options,
                                         std::string source_name = "<memory>");

  bool is_open() const { return state_ != nullptr; }
  const std::string& source() const;
  uint16_t minor_version() const;
  uint64_t file_size() const;
  uint64_t header_bytes() const;
  const Metadata& metadata() const;
  // In file order (ascending offset).
  const std::vector<TensorInfo>& tensors() const;
  const TensorInfo* find(std::string_view name) const;

  // A borrowed, read-only, contiguous view of the tensor `name`. kNotFound
  // (names the tensor), kUnsupported for a dtype the engine cannot view, and
  // kChecksumMismatch under Verify::kLazy when its bytes are corrupt.
  Result<Tensor> get(std::string_view name) const;
  // get() plus checks that name the tensor: shape (kShapeMismatch, expected vs
  // found) and dtype (kInvalidArgument).
  Result<Tensor> require(std::string_view name, const Shape& shape, DType dtype) const;
  // The raw bytes of any tensor, including dtypes the engine has no view for.
  Result<std::span<const std::byte>> bytes(std::string_view name) const;

  // Checks tensor `index`'s CRC now (cached). kChecksumMismatch names it.
  Status verify_tensor(size_t index) const;
  // Checks every tensor (num_threads() threads via parallel_for); the error
  // names the first failing tensor in file order.
  Status verify_all() const;
  CrcState crc_state(size_t index) const;

  // Drops this process's resident copy of the mapped file's pages
  // (madvise MADV_DONTNEED). Models pack their conv / linear weights at load
  // and their fast paths never read the file's copy again, so without this
  // the weights stay resident twice. Views stay valid: a page read later
  // faults back in from the file (page cache). No effect on from_memory()
  // files (their bytes are the caller's).
  void release_resident_pages() const;
  // The same for the pages overlapping `bytes` (e.g. one tensor's view once
  // it is packed, so a load never holds the whole file resident). Bytes
  // outside the mapping are ignored.
  void release_resident_pages(std::span<const std::byte> bytes) const;

 private:
  struct State;
  // The header checks of from_memory(), without the on-load verification.
  static Result<WeightsFile> parse(std::shared_ptr<const void> owner, const void* data, size_t size,
                                   const OpenOptions& options, std::string source_name,
                                   bool file_mapped);
  // Fills the CRC cache of every tensor by reading `fd` (Verify::kOnLoad).
  void check_crcs_by_reading(int fd) const;
  Status verify_on_access(size_t index) const;
  Result<size_t> index_of(std::string_view name) const;

  std::shared_ptr<const State> state_;
};

}  // namespace grasprt::weights
