#include "engine/workspace.hpp"

#include <algorithm>
#include <numeric>

namespace grasprt {
namespace {
size_t align_up(size_t v) {
  return (v + kTensorAlignment - 1) / kTensorAlignment * kTensorAlignment;
}
}  // namespace

Result<LargeBlock> LargeBlock::allocate(size_t bytes) {
  LargeBlock b;
  if (bytes < kLargeBlockMin) {
    GRASPRT_ASSIGN_OR_RETURN(b.buf_, AlignedBuffer::allocate(bytes));
    b.data_ = b.buf_.data();
    b.size_ = bytes;
    return b;
  }
  const size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
  if (rounded < bytes || rounded + kHugePage < rounded)
    return make_error(ErrorCode::kOutOfMemory, "allocation size overflows");
  // The slack holds a 2-MiB aligned start inside the 64-byte aligned buffer.
  GRASPRT_ASSIGN_OR_RETURN(b.buf_, AlignedBuffer::allocate(rounded + kHugePage));
  const auto at = reinterpret_cast<uintptr_t>(b.buf_.data());
  b.data_ = b.buf_.data() + ((kHugePage - at % kHugePage) % kHugePage);
  // Advice only: without THP the block is an ordinary one.
  advise_huge_pages(b.data_, rounded);
  b.size_ = bytes;
  return b;
}

Result<Tensor> Workspace::tensor(SlotId slot, const Shape& shape, DType dtype) {
  if (slot < 0 || static_cast<size_t>(slot) >= offsets_.size()) {
    return make_error(ErrorCode::kOutOfRange,
                      "workspace slot " + std::to_string(slot) + " does not exist");
  }
  const size_t need = static_cast<size_t>(shape.numel()) * dtype_size(dtype);
  if (need > sizes_[static_cast<size_t>(slot)]) {
    return make_error(ErrorCode::kOutOfRange,
                      "workspace slot '" + names_[static_cast<size_t>(slot)] + "' holds " +
                          std::to_string(sizes_[static_cast<size_t>(slot)]) + " bytes, " +
                          shape.to_string() + " needs " + std::to_string(need));
  }
  return Tensor::borrow(static_cast<void*>(ptr(slot)), shape, dtype);
}

SlotId WorkspacePlanner::request(size_t bytes, int first, int last, std::string name) {
  requests_.push_back({bytes, first, std::max(first, last), std::move(name)});
  return static_cast<SlotId>(requests_.size() - 1);
}

std::vector<size_t> WorkspacePlanner::assign(size_t* peak) const {
  std::vector<size_t> order(requests_.size());
  std::iota(order.begin(), order.end(), size_t{0});
  // Largest first, ties by declaration order: deterministic layout.
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return requests_[a].bytes > requests_[b].bytes; });
  std::vector<size_t> offsets(requests_.size(), 0);
  std::vector<size_t> placed;
  placed.reserve(requests_.size());
  // Intervals [offset, offset+size) of placed buffers live at the same time
  // as the request being placed (one vector for all: a plan of a taped U-Net
  // pass has ~1000 requests).
  std::vector<std::pair<size_t, size_t>> busy;
  *peak = 0;
  for (size_t i : order) {
    const Request& r = requests_[i];
    const size_t size = align_up(r.bytes);
    busy.clear();
    for (size_t j : placed) {
      const Request& o = requests_[j];
      if (o.first <= r.last && r.first <= o.last)
        busy.emplace_back(offsets[j], offsets[j] + align_up(o.bytes));
    }
    std::sort(busy.begin(), busy.end());
    size_t at = 0;
    for (const auto& [b, e] : busy) {
      if (at + size <= b) break;
      at = std::max(at, e);
    }
    offsets[i] = at;
    placed.push_back(i);
    *peak = std::max(*peak, at + size);
  }
  return offsets;
}

size_t WorkspacePlanner::planned_bytes() const {
  size_t peak = 0;
  assign(&peak);
  return peak;
}

size_t WorkspacePlanner::unshared_bytes() const {
  size_t s = 0;
  for (const auto& r : requests_) s += align_up(r.bytes);
  return s;
}

Result<Workspace> WorkspacePlanner::build() const {
  size_t peak = 0;
  Workspace ws;
  ws.offsets_ = assign(&peak);
  GRASPRT_ASSIGN_OR_RETURN(ws.buffer_, LargeBlock::allocate(peak));
  for (const auto& r : requests_) {
    ws.sizes_.push_back(r.bytes);
    ws.names_.push_back(r.name);
  }
  return ws;
}

ScratchArena::ScratchArena(size_t bytes) {
  auto b = LargeBlock::allocate(bytes);
  if (b.is_ok()) buffer_ = std::move(b).value();
}

Result<std::byte*> take_scratch(ScratchArena* arena, size_t need, AlignedBuffer* own,
                                const char* op) {
  if (arena != nullptr) {
    const size_t have = arena->capacity() - arena->used();
    std::byte* p = arena->take(need);  // take(0) is a valid, empty slice
    if (p == nullptr)
      return make_error(ErrorCode::kInvalidArgument,
                        std::string(op) + ": scratch arena too small: need " +
                            std::to_string(need) + " more bytes, have " + std::to_string(have));
    return p;
  }
  GRASPRT_ASSIGN_OR_RETURN(*own, AlignedBuffer::allocate(std::max<size_t>(need, 64)));
  return own->data();
}

std::byte* ScratchArena::take(size_t bytes) {
  const size_t size = align_up(bytes);
  if (size > buffer_.size() - used_) return nullptr;
  std::byte* p = buffer_.data() + used_;
  used_ += size;
  high_ = std::max(high_, used_);
  return p;
}

}  // namespace grasprt
