#include "weights/atomic_file_stream.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

namespace grasprt::weights {

Result<AtomicFileStream> AtomicFileStream::create(const std::string& path) {
  AtomicFileStream s;
  s.path_ = path;
  s.tmp_ = path + ".tmp." + std::to_string(::getpid());
  s.fd_ = ::open(s.tmp_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (s.fd_ < 0) {
    return make_error(ErrorCode::kIo, "cannot create '" + s.tmp_ + "': " + std::strerror(errno));
  }
  return s;
}

AtomicFileStream::AtomicFileStream(AtomicFileStream&& other) noexcept
    : fd_(other.fd_), path_(std::move(other.path_)), tmp_(std::move(other.tmp_)) {
  other.fd_ = -1;
}

AtomicFileStream::~AtomicFileStream() {
  abandon();
}

void AtomicFileStream::abandon() {
  if (fd_ < 0) return;
  ::close(fd_);
  ::unlink(tmp_.c_str());
  fd_ = -1;
}

Status AtomicFileStream::write(const void* data, size_t size) {
  if (fd_ < 0) return make_error(ErrorCode::kInternal, "write to a closed AtomicFileStream");
  const auto* p = static_cast<const char*>(data);
  while (size > 0) {
    const ssize_t w = ::write(fd_, p, size);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      const std::string why = w < 0 ? std::strerror(errno) : "no progress";
      abandon();
      return make_error(ErrorCode::kIo, "write to '" + tmp_ + "' failed: " + why);
    }
    p += w;
    size -= static_cast<size_t>(w);
  }
  return Status::ok();
}

Status AtomicFileStream::write_zeros(size_t count) {
  static constexpr char kZeros[64] = {};
  while (count > 0) {
    const size_t n = count < sizeof kZeros ? count : sizeof kZeros;
    GRASPRT_RETURN_IF_ERROR(write(kZeros, n));
    count -= n;
  }
  return Status::ok();
}

Status AtomicFileStream::commit() {
  if (fd_ < 0) return make_error(ErrorCode::kInternal, "commit of a closed AtomicFileStream");
  if (::fsync(fd_) != 0) {
    const std::string why = std::strerror(errno);
    abandon();
    return make_error(ErrorCode::kIo, "cannot flush '" + tmp_ + "': " + why);
  }
  const int rc = ::close(fd_);
  fd_ = -1;
  if (rc != 0 || std::rename(tmp_.c_str(), path_.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp_.c_str());
    return make_error(ErrorCode::kIo, "cannot move '" + tmp_ + "' to '" + path_ + "': " + why);
  }
  return Status::ok();
}

}  // namespace grasprt::weights
