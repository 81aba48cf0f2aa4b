// Owning, 64-byte aligned, uninitialised byte buffer. 64 bytes = one cache
// line and one AVX-512 register, so every kernel may use aligned loads on a
// buffer's start.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>

#include "engine/status.hpp"

namespace grasprt {

inline constexpr size_t kTensorAlignment = 64;

struct AlignedFree {
  void operator()(void* p) const noexcept;
};

// Successful allocate() calls so far in this process (a relaxed atomic
// statistic, no other state): tests assert that a planned pass allocates
// nothing after warm-up.
int64_t aligned_allocation_count();

// Advises transparent huge pages (madvise(MADV_HUGEPAGE)) for the 2-MiB
// aligned pages inside [p, p + bytes): the edges keep 4-KiB pages, so nothing
// is rounded up. Advice only: a no-op where THP is off or the range holds no
// whole huge page; call it before the first touch.
void advise_huge_pages(void* p, size_t bytes);
inline constexpr size_t kHugePageBytes = size_t{2} << 20;

class AlignedBuffer {
 public:
  AlignedBuffer() = default;
  // Fails with kOutOfMemory rather than throwing.
  static Result<AlignedBuffer> allocate(size_t bytes);
  // Same, zero-filled.
  static Result<AlignedBuffer> allocate_zeroed(size_t bytes);

  std::byte* data() { return data_.get(); }
  const std::byte* data() const { return data_.get(); }
  size_t size() const { return size_; }

 private:
  std::unique_ptr<std::byte, AlignedFree> data_;
  size_t size_ = 0;
};

}  // namespace grasprt
