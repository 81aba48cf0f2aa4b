#include "engine/aligned_buffer.hpp"

#include <atomic>
#include <cstdlib>
#include <cstring>
#include <new>
#include <string>

#include <sys/mman.h>

namespace grasprt {
namespace {
std::atomic<int64_t> g_allocations{0};
}  // namespace

int64_t aligned_allocation_count() {
  return g_allocations.load(std::memory_order_relaxed);
}

void AlignedFree::operator()(void* p) const noexcept {
  std::free(p);
}

Result<AlignedBuffer> AlignedBuffer::allocate(size_t bytes) {
  AlignedBuffer b;
  if (bytes == 0) return b;
  // aligned_alloc wants a size that is a multiple of the alignment.
  const size_t rounded = (bytes + kTensorAlignment - 1) / kTensorAlignment * kTensorAlignment;
  if (rounded < bytes) return make_error(ErrorCode::kOutOfMemory, "allocation size overflows");
  void* p = std::aligned_alloc(kTensorAlignment, rounded);
  if (p == nullptr) {
    return make_error(ErrorCode::kOutOfMemory,
                      "cannot allocate " + std::to_string(bytes) + " bytes");
  }
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  b.data_.reset(static_cast<std::byte*>(p));
  b.size_ = bytes;
  return b;
}

Result<AlignedBuffer> AlignedBuffer::allocate_zeroed(size_t bytes) {
  GRASPRT_ASSIGN_OR_RETURN(AlignedBuffer b, allocate(bytes));
  if (bytes > 0) std::memset(b.data(), 0, bytes);
  return b;
}

void advise_huge_pages(void* p, size_t bytes) {
  const auto a = reinterpret_cast<uintptr_t>(p);
  const uintptr_t lo = (a + kHugePageBytes - 1) / kHugePageBytes * kHugePageBytes;
  const uintptr_t hi = (a + bytes) / kHugePageBytes * kHugePageBytes;
  if (hi > lo) (void)madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_HUGEPAGE);
}

}  // namespace grasprt
