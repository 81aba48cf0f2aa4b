// Workspace planning: every intermediate buffer of a model run is declared
// once, with the interval of plan steps during which it is live; the planner
// packs buffers whose intervals do not overlap into the same bytes and makes
// one 64-byte aligned allocation. Runs then take views of slots and never
// allocate. peak_bytes() is the size of that one allocation.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "engine/aligned_buffer.hpp"
#include "engine/status.hpp"
#include "engine/tensor.hpp"

namespace grasprt {

using SlotId = int32_t;

// An uninitialised 64-byte aligned block for the big, long-lived memory of a
// run (workspaces, arenas). From kLargeBlockMin bytes up it is 2-MiB aligned,
// rounded up to 2 MiB and advised for transparent huge pages
// (madvise(MADV_HUGEPAGE); nothing happens where THP is off), so its first
// touch faults once per 2 MiB instead of once per 4-KiB page. On the
// benchmark VM a 4-KiB fault of fresh memory costs ~13 us against ~0.3 us
// per 4 KiB with huge pages: the first two guided steps of a one-shot DDIM
// run paid ~55 ms of faults (docs/diffusion.md "Session 7"). size() is the
// requested size.
class LargeBlock {
 public:
  static constexpr size_t kHugePage = kHugePageBytes;
  static constexpr size_t kLargeBlockMin = size_t{1} << 20;
  LargeBlock() = default;
  // A moved-from block is empty (size 0, no data), not a dangling view.
  LargeBlock(LargeBlock&& o) noexcept
      : buf_(std::move(o.buf_)),
        data_(std::exchange(o.data_, nullptr)),
        size_(std::exchange(o.size_, 0)) {}
  LargeBlock& operator=(LargeBlock&& o) noexcept {
    buf_ = std::move(o.buf_);
    data_ = std::exchange(o.data_, nullptr);
    size_ = std::exchange(o.size_, 0);
    return *this;
  }
  // kOutOfMemory rather than throwing; one AlignedBuffer allocation.
  static Result<LargeBlock> allocate(size_t bytes);
  std::byte* data() { return data_; }
  const std::byte* data() const { return data_; }
  size_t size() const { return size_; }

 private:
  AlignedBuffer buf_;
  std::byte* data_ = nullptr;
  size_t size_ = 0;
};

class Workspace {
 public:
  Workspace() = default;
  std::byte* ptr(SlotId slot) { return buffer_.data() + offsets_[static_cast<size_t>(slot)]; }
  size_t slot_bytes(SlotId slot) const { return sizes_[static_cast<size_t>(slot)]; }
  // A borrowed view of `slot`; fails if shape x dtype exceeds the slot.
  Result<Tensor> tensor(SlotId slot, const Shape& shape, DType dtype);
  size_t peak_bytes() const { return buffer_.size(); }
  size_t slots() const { return offsets_.size(); }

 private:
  friend class WorkspacePlanner;
  LargeBlock buffer_;
  std::vector<size_t> offsets_;
  std::vector<size_t> sizes_;
  std::vector<std::string> names_;
};

class WorkspacePlanner {
 public:
  // Declares a buffer of `bytes` live from step `first` to step `last`
  // inclusive (first <= last). `name` appears in error messages and dumps.
  SlotId request(size_t bytes, int first, int last, std::string name);
  // Assigns offsets (largest first, lowest free offset that fits) and
  // allocates the single backing buffer.
  Result<Workspace> build() const;
  // Peak bytes the plan would need, without allocating.
  size_t planned_bytes() const;
  // Sum of all requests: what a plan without reuse would need.
  size_t unshared_bytes() const;

 private:
  struct Request {
    size_t bytes;
    int first, last;
    std::string name;
  };
  std::vector<size_t> assign(size_t* peak) const;
  std::vector<Request> requests_;
};

// Bump allocator over a caller-owned block, for per-call kernel scratch.
// reset() returns everything; nothing is freed individually.
class ScratchArena {
 public:
  explicit ScratchArena(size_t bytes);
  // 64-byte aligned; nullptr when the arena is exhausted.
  std::byte* take(size_t bytes);
  void reset() { used_ = 0; }
  size_t used() const { return used_; }
  size_t high_water() const { return high_; }
  size_t capacity() const { return buffer_.size(); }

 private:
  LargeBlock buffer_;
  size_t used_ = 0;
  size_t high_ = 0;
};

// Scratch for one kernel call: `need` bytes from `arena` when the caller
// planned one (no allocation), else a fresh buffer owned by `*own` (the
// unplanned path). kInvalidArgument "<op>: scratch arena too small: need N
// more bytes, have M" when the arena cannot hold it.
Result<std::byte*> take_scratch(ScratchArena* arena, size_t need, AlignedBuffer* own,
                                const char* op);

}  // namespace grasprt
