// Writer of .grw weights files (docs/weights-format.md), used by the
// converter, the sample writer and the tests.
//
// Tensors are written in insertion order, metadata in insertion order. Bytes
// are borrowed: a tensor's data must stay valid until write() returns unless
// a keepalive is given. write() streams to a temporary and renames it over the
// target, so a failed write never damages an existing file.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "engine/shape.hpp"
#include "engine/status.hpp"
#include "engine/tensor.hpp"
#include "weights/format.hpp"
#include "weights/metadata.hpp"

namespace grasprt::weights {

class Writer {
 public:
  // Keys are checked at write(): 1..255 printable ASCII bytes.
  void set_metadata(std::string key, MetaValue value) {
    metadata_.set(std::move(key), std::move(value));
  }
  const Metadata& metadata() const { return metadata_; }

  // Adds raw little-endian C-order bytes. kInvalidArgument for a bad or
  // duplicate name, a rank above 8, or a byte_length that does not match
  // dtype x shape.
  Status add_tensor(std::string name, FileDType dtype, const Shape& shape, const void* data,
                    uint64_t byte_length, std::shared_ptr<const void> keepalive = nullptr);
  // Adds an engine tensor (copied to contiguous storage first if strided);
  // its storage is kept alive by the writer.
  Status add_tensor(std::string name, const Tensor& tensor);

  size_t tensor_count() const { return tensors_.size(); }

  // Writes the file atomically (temp + fsync + rename).
  Status write(const std::string& path) const;
  // The whole file in memory (tests, fuzz seeds).
  Result<std::vector<std::byte>> to_bytes() const;

 private:
  struct Entry {
    std::string name;
    FileDType dtype;
    Shape shape;
    const std::byte* data;
    uint64_t byte_length;
    std::shared_ptr<const void> keepalive;
  };
  struct Layout {
    std::string header;             // [0, header_bytes)
    std::vector<uint64_t> offsets;  // per tensor
    uint64_t file_bytes = 0;
  };
  Result<Layout> layout() const;

  Metadata metadata_;
  std::vector<Entry> tensors_;
  std::map<std::string, size_t, std::less<>> names_;
};

}  // namespace grasprt::weights
