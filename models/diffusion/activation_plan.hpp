// Planned activation memory for model passes that repeat: the first pass for
// a given input signature (the "key": shapes, batch, guided or not) records
// every buffer request and when its last view died; end() packs those
// lifetimes with WorkspacePlanner into one block. Every later pass with the
// same key takes its buffers from that block and its kernel scratch from one
// arena sized to the recorded high-water, so it allocates nothing.
//
// Why recording works: a pass requests buffers in the same order with the
// same sizes whenever the key is the same (the models' control flow depends
// only on shapes and config). A buffer released (last view destroyed) before
// request j was made is never read after it, so request j may reuse its
// bytes in a planned pass.
//
// Buffers of a planned pass are views into the plan: they are overwritten by
// the next pass; copy out what must outlive it. A request that differs from
// the recording (size or count) is kInternal naming the request.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "engine/status.hpp"
#include "engine/tensor.hpp"
#include "engine/workspace.hpp"

namespace grasprt::diffusion {

class ActivationPlan {
 public:
  ActivationPlan();
  ActivationPlan(const ActivationPlan&) = delete;
  ActivationPlan& operator=(const ActivationPlan&) = delete;

  // Starts a pass. The pass is planned when `key` equals the key of the
  // recording end() turned into the current plan; otherwise it records. A
  // pass that failed before end() is abandoned (an unfinished recording is
  // discarded, a plan stays).
  Status begin(std::span<const int64_t> key);
  // A contiguous f32 buffer (uninitialised).
  Result<Tensor> buffer(const Shape& shape);
  // Kernel scratch for ONE kernel call (reset on every call).
  ScratchArena* scratch();
  // Ends the pass; after a recording pass this builds the plan.
  Status end();

  bool planned() const { return planned_; }
  // Bytes of the planned block plus the scratch arena (0 before a plan).
  size_t peak_bytes() const { return ws_.peak_bytes() + (plan_ready_ ? scratch_.capacity() : 0); }
  size_t activation_bytes() const { return ws_.peak_bytes(); }
  size_t scratch_bytes() const { return plan_ready_ ? scratch_.capacity() : 0; }
  // What the recorded pass would need without reuse.
  size_t unshared_bytes() const { return unshared_; }
  size_t requests() const { return sizes_.size(); }
  int64_t recordings() const { return recordings_; }

 private:
  struct Log {
    std::vector<int64_t> released_at;  // request count when the buffer's last view died
    int64_t next = 0;                  // requests made so far in the recording pass
    int64_t generation = 0;            // recording pass number (stale views write nothing)
    bool open = false;
  };
  struct Holder;
  std::vector<int64_t> key_, recording_key_;
  // The recording pass's buffers, bump-allocated from one huge-page block
  // (workspace.hpp LargeBlock) while it lasts, per-op allocations after:
  // fresh 4-KiB pages cost ~13 us a fault on the benchmark VM, and a per-op
  // recording pass faulted ~3000 of them (docs/diffusion.md "Session 7").
  // Shared with the buffers' views, which may outlive the pass.
  std::shared_ptr<LargeBlock> region_;
  size_t region_used_ = 0;
  std::vector<size_t> sizes_;
  std::vector<SlotId> slots_;
  std::shared_ptr<Log> log_;
  Workspace ws_;
  ScratchArena scratch_{0};
  size_t scratch_high_ = 0, unshared_ = 0;
  size_t next_ = 0;  // requests made so far in a planned pass
  bool in_pass_ = false, planned_ = false, plan_ready_ = false;
  int64_t recordings_ = 0;
};

}  // namespace grasprt::diffusion
