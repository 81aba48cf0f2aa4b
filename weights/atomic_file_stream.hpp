// Streaming counterpart of engine/file_util.hpp's write_file_atomically, for
// files too big to assemble in memory: bytes go to `PATH.tmp.<pid>`, commit()
// fsyncs and renames over PATH. If commit() is not reached (error, early
// return), the destructor removes the temporary; PATH is never touched.
#pragma once

#include <cstddef>
#include <string>

#include "engine/status.hpp"

namespace grasprt::weights {

class AtomicFileStream {
 public:
  static Result<AtomicFileStream> create(const std::string& path);
  AtomicFileStream(AtomicFileStream&& other) noexcept;
  AtomicFileStream& operator=(AtomicFileStream&&) = delete;
  AtomicFileStream(const AtomicFileStream&) = delete;
  ~AtomicFileStream();

  Status write(const void* data, size_t size);
  // Writes `count` zero bytes.
  Status write_zeros(size_t count);
  Status commit();

 private:
  AtomicFileStream() = default;
  void abandon();

  int fd_ = -1;
  std::string path_;
  std::string tmp_;
};

}  // namespace grasprt::weights
