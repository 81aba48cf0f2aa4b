#include "models/diffusion/activation_plan.hpp"

#include <algorithm>
#include <limits>
#include <string>

namespace grasprt::diffusion {
namespace {
// The recording pass's kernel scratch: reserved address space, only the
// pages a kernel touches become resident; the plan keeps the high-water.
constexpr size_t kRecordingScratch = size_t{512} << 20;
constexpr int64_t kLiveToEnd = std::numeric_limits<int64_t>::max();
// The recording region: reserved address space, only the pages the recording
// touches become resident. It holds every buffer of a recording without reuse
// (what the pass would need unplanned), so it is capped: a bigger pass (e.g.
// SD-1.5's) takes the rest per op and its peak grows by at most this much.
constexpr size_t kRecordingRegion = size_t{64} << 20;
}  // namespace

struct ActivationPlan::Holder {
  AlignedBuffer buf;                   // a per-op buffer, or
  std::shared_ptr<LargeBlock> region;  // the recording region the buffer lies in
  std::shared_ptr<Log> log;
  size_t index = 0;
  int64_t generation = 0;
  ~Holder() {
    if (log->open && log->generation == generation) log->released_at[index] = log->next;
  }
};

ActivationPlan::ActivationPlan() : log_(std::make_shared<Log>()) {}

Status ActivationPlan::begin(std::span<const int64_t> key) {
  in_pass_ = true;
  next_ = 0;
  planned_ = plan_ready_ && std::equal(key.begin(), key.end(), key_.begin(), key_.end());
  if (planned_) return Status::ok();
  plan_ready_ = false;
  ws_ = Workspace();
  recording_key_.assign(key.begin(), key.end());
  sizes_.clear();
  log_->released_at.clear();
  log_->next = 0;
  ++log_->generation;
  log_->open = true;
  if (scratch_.capacity() < kRecordingScratch) scratch_ = ScratchArena(kRecordingScratch);
  region_used_ = 0;
  region_.reset();
  if (Result<LargeBlock> r = LargeBlock::allocate(kRecordingRegion); r.is_ok())
    region_ = std::make_shared<LargeBlock>(std::move(r).value());
  if (scratch_.capacity() == 0)
    return make_error(ErrorCode::kOutOfMemory, "activation plan: cannot reserve kernel scratch");
  return Status::ok();
}

Result<Tensor> ActivationPlan::buffer(const Shape& shape) {
  if (!in_pass_)
    return make_error(ErrorCode::kInternal, "activation plan: buffer() outside a pass");
  const size_t bytes = static_cast<size_t>(shape.numel()) * sizeof(float);
  if (planned_) {
    const size_t k = next_++;
    if (k >= sizes_.size() || sizes_[k] != bytes) {
      return make_error(ErrorCode::kInternal, "activation plan: request " + std::to_string(k) +
                                                  " (" + shape.to_string() +
                                                  ") differs from the recorded pass");
    }
    return ws_.tensor(slots_[k], shape, DType::kF32);
  }
  auto h = std::make_shared<Holder>();
  const size_t take = (std::max<size_t>(bytes, 64) + 63) & ~size_t{63};
  void* data = nullptr;
  if (region_ && take <= region_->size() - region_used_) {
    data = region_->data() + region_used_;
    region_used_ += take;
    h->region = region_;
  } else {
    GRASPRT_ASSIGN_OR_RETURN(h->buf, AlignedBuffer::allocate(take));
    data = h->buf.data();
  }
  h->log = log_;
  h->index = sizes_.size();
  h->generation = log_->generation;
  sizes_.push_back(bytes);
  log_->released_at.push_back(kLiveToEnd);
  ++log_->next;
  return Tensor::borrow(data, shape, DType::kF32, std::shared_ptr<const void>(std::move(h)));
}

ScratchArena* ActivationPlan::scratch() {
  scratch_.reset();
  return &scratch_;
}

Status ActivationPlan::end() {
  if (!in_pass_) return make_error(ErrorCode::kInternal, "activation plan: end() outside a pass");
  in_pass_ = false;
  if (planned_) {
    if (next_ != sizes_.size()) {
      return make_error(ErrorCode::kInternal,
                        "activation plan: the pass made " + std::to_string(next_) +
                            " requests, the recording " + std::to_string(sizes_.size()));
    }
    return Status::ok();
  }
  log_->open = false;
  region_.reset();  // views of the recording's buffers keep it while they live
  ++recordings_;
  const auto total = static_cast<int64_t>(sizes_.size());
  WorkspacePlanner planner;
  slots_.clear();
  for (size_t k = 0; k < sizes_.size(); ++k) {
    const int64_t rel = std::min(log_->released_at[k], total);
    const int last = static_cast<int>(std::max<int64_t>(static_cast<int64_t>(k), rel - 1));
    slots_.push_back(planner.request(sizes_[k], static_cast<int>(k), last, "activation"));
  }
  unshared_ = planner.unshared_bytes();
  GRASPRT_ASSIGN_OR_RETURN(ws_, planner.build());
  scratch_high_ = scratch_.high_water();
  // At least a huge-page block (LargeBlock): its first planned pass then
  // faults once, not once per 4 KiB.
  scratch_ = ScratchArena(std::max(scratch_high_, LargeBlock::kLargeBlockMin));
  key_ = recording_key_;
  plan_ready_ = true;
  return Status::ok();
}

}  // namespace grasprt::diffusion
