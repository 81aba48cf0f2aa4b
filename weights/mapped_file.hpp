// A whole file mapped read-only into memory (mmap). The mapping lives as long
// as the last shared_ptr to it; tensor views into it hold one.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "engine/status.hpp"

namespace grasprt::weights {

class MappedFile {
 public:
  // kIo if the file cannot be opened, is not a regular file, or mmap fails.
  // `populate` pre-faults every page (MAP_POPULATE). With `keep_fd`, the
  // descriptor the mapping was made from is handed to the caller (who closes
  // it) so later reads see the same file even if the path is replaced.
  static Result<std::shared_ptr<const MappedFile>> open(const std::string& path, bool populate,
                                                        int* keep_fd = nullptr);
  ~MappedFile();
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;

  const std::byte* data() const { return data_; }
  uint64_t size() const { return size_; }

 private:
  MappedFile() = default;
  const std::byte* data_ = nullptr;  // null for an empty file
  uint64_t size_ = 0;
};

}  // namespace grasprt::weights
