// Reverse-mode tape: records ops during a forward pass when gradients are
// requested, then runs their vector-Jacobian products (VJPs) from a scalar
// loss back to chosen inputs. Input gradients only (no weight gradients).
//
// Usage (the taped op wrappers in kernels/autodiff.hpp do the recording;
// tests/kernels/test_tape.cpp is a worked example checked against
// torch.autograd):
//
//   Tape tape;
//   tape.begin();                                // new pass; keeps capacity
//   Var z = tape.input(latent);                  // gradients may flow to z
//   Var h = ad::group_norm_silu(tape, z, gamma, beta, groups, eps, h_buf).value();
//   ...                                          // more taped ops
//   Var loss = ad::sum(tape, ..., loss_buf).value();   // numel 1
//   tape.backward(loss, {&z, 1}, {&grad_z, 1});  // grad_z: caller's tensor
//
// Design:
//  - A Var is a tensor view plus a tape id; id -1 marks a constant (weights,
//    text embeddings, anything no chosen input influences). An op whose
//    inputs are all constants is not recorded and its outputs are constants,
//    so the tape only holds the part of the graph between the inputs and the
//    loss.
//  - Forward outputs live wherever the caller put them (its own workspace);
//    a node keeps only what its VJP reads, copied into the tape's saved-tensor
//    arena with save() (or borrowed with save_borrowed() for tensors the
//    caller keeps alive, e.g. weights; set_borrow_saves() borrows them all). The arena is a bump
//    allocator: after the first pass (warm-up) it is one block of the high-water size and later
//    passes of the same graph allocate nothing.
//  - Backward memory is planned like the forward's: each gradient buffer is
//    live from the backward step of its last consumer to the step of its
//    producer; WorkspacePlanner packs them into one block, cached while the
//    graph's shape (sizes and lifetimes) stays the same.
//  - Gradients of a Var used several times are accumulated: a VJP always
//    overwrites the buffer grad_input() gives it; the tape adds temporaries.
//    Where a node's VJP is the identity for an input (a residual add), that
//    input's gradient may be the output's gradient buffer itself (see
//    set_share_identity_grads): the VJP then finds grad_input(i) sharing
//    grad_output(0)'s storage and must leave it as it is.
//  - Only nodes on a path from a chosen input to the loss run their VJP.
//  - Deterministic: nodes run in reverse recording order on the calling
//    thread; kernels inside use static chunking.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <span>
#include <vector>

#include "engine/aligned_buffer.hpp"
#include "engine/status.hpp"
#include "engine/tensor.hpp"
#include "engine/workspace.hpp"

namespace grasprt {

struct Var {
  Tensor value;
  int32_t id = -1;  // -1: constant
  bool tracked() const { return id >= 0; }
  static Var constant(Tensor t) { return Var{std::move(t), -1}; }
};

class Tape;
class BackwardContext;
// A node's VJP. Reads ctx.grad_output(k) (undefined Tensor: no gradient
// reached output k, treat it as zero), writes ctx.grad_input(i) for every i
// with ctx.wants(i).
using BackwardFn = Status (*)(BackwardContext& ctx);

inline constexpr int kTapeMaxInputs = 4;
inline constexpr int kTapeMaxOutputs = 2;
inline constexpr int kTapeMaxSaved = 8;
inline constexpr int kTapeMaxParams = 8;

struct TapeNode {
  const char* name = "";
  BackwardFn backward = nullptr;
  std::array<int32_t, kTapeMaxInputs> in{};
  std::array<int32_t, kTapeMaxOutputs> out{};
  int n_in = 0, n_out = 0, n_saved = 0;
  // Indices of the node's saved tensors in the tape's list (BackwardContext::
  // saved reads them): the node itself stays ~150 bytes. With the tensors
  // inline (8 x ~200 bytes) a U-Net pass's ~400 nodes wrote ~0.7 MB of cold
  // node memory per guided step (docs/diffusion.md "Session 6").
  std::array<int32_t, kTapeMaxSaved> saved{};
  std::array<double, kTapeMaxParams> params{};
  // Bit i: input i's gradient is output 0's gradient unchanged (add with an
  // operand of the output's shape). The tape may then give that input's
  // gradient the output's gradient buffer, so the VJP copies nothing.
  uint8_t identity_grad_inputs = 0;
};

class BackwardContext {
 public:
  const TapeNode& node() const { return *node_; }
  const Tensor& saved(int i) const;
  double param(int i) const { return node_->params[static_cast<size_t>(i)]; }
  // Shape/dtype of input i are those of grad_input(i).
  bool wants(int i) const;
  const Tensor& grad_output(int k) const { return grad_out_[static_cast<size_t>(k)]; }
  // The buffer for input i's gradient (overwrite it completely). Call once
  // per input; fails with kInvalidArgument if !wants(i).
  Result<Tensor> grad_input(int i);

 private:
  friend class Tape;
  Tape* tape_ = nullptr;
  const TapeNode* node_ = nullptr;
  std::array<Tensor, kTapeMaxOutputs> grad_out_;
  std::array<int8_t, kTapeMaxInputs> pending_{};  // 0 none, 1 direct, 2 via temporary
  std::array<Tensor, kTapeMaxInputs> temp_;
};

class Tape {
 public:
  Tape() = default;
  Tape(const Tape&) = delete;
  Tape& operator=(const Tape&) = delete;

  // Starts a new pass: forgets nodes and variables, keeps every buffer.
  void begin();
  // While false, taped ops compute forwards only (inference).
  bool recording() const { return recording_; }
  void set_recording(bool on) { recording_ = on; }

  // A leaf whose gradient backward() may return (aliases `t`).
  Var input(Tensor t);

  // Records a node with inputs `in` and outputs `out` (Vars whose .value
  // holds the output tensors; their contents may be written after the call).
  // The returned pointer is valid until the next record().
  // If a taped op fails after recording, the pass is unusable: begin() again. If no input is
  // tracked (or the tape is not recording) nothing is recorded, outputs stay constants and the
  // result is nullptr. Otherwise each output gets a new id and the node is returned so the op can
  // save what its VJP needs.
  TapeNode* record(const char* name, BackwardFn vjp, std::initializer_list<const Var*> in,
                   std::initializer_list<Var*> out);
  // Copies `t` into the saved-tensor arena and keeps the copy on `node`; in
  // borrowing mode (set_borrow_saves) keeps a view instead, as save_borrowed.
  Status save(TapeNode* node, const Tensor& t);
  // Borrowing mode (off by default; kept across begin()): the caller promises
  // that every tensor an op saves stays alive and unchanged until backward()
  // returns (a pass whose every buffer is written once, e.g. the U-Net's
  // planned or per-op buffers: a saved view keeps its buffer out of reuse).
  // Then save() copies nothing; the gradients are the same bits either way.
  // At the 16x16 U-Net the copies were ~5 MB a guided pass, 12% of its
  // taped forward.
  void set_borrow_saves(bool on) { borrow_saves_ = on; }
  bool borrow_saves() const { return borrow_saves_; }
  // Shared identity gradients (on by default; kept across begin()): an input
  // marked in TapeNode::identity_grad_inputs whose gradient starts at that
  // node (the node is its last consumer) uses the node's output gradient
  // buffer as its own, instead of a copy of it; later contributions add into
  // it as usual. The gradients are the same bits either way (tests compare).
  void set_share_identity_grads(bool on) { share_identity_grads_ = on; }
  // Keeps a view of `t` on `node` without copying: the caller keeps the
  // memory alive and unchanged until backward() returns.
  Status save_borrowed(TapeNode* node, const Tensor& t);
  // A fresh arena tensor kept on `node`, for statistics the op's forward
  // writes for its VJP (e.g. attention's log-sum-exp).
  Result<Tensor> alloc_saved(TapeNode* node, const Shape& shape, DType dtype);

  // Backpropagates from `out` with cotangent `seed` (shape of out) or, with
  // the 1-element overload, from a scalar loss with seed 1. grads[i]
  // (caller-allocated, shape and dtype of wrt[i]) receives d loss / d wrt[i];
  // zeros where the loss does not depend on it. Errors: kInvalidArgument for
  // untracked wrt or mismatched grads, or whatever a VJP returns.
  Status backward(const Var& loss, std::span<const Var> wrt, std::span<Tensor> grads);
  Status backward(const Var& out, const Tensor& seed, std::span<const Var> wrt,
                  std::span<Tensor> grads);

  // Introspection (tests, memory reports).
  size_t nodes() const { return nodes_.size(); }
  size_t saved_bytes() const { return saved_used_; }         // this pass
  size_t saved_capacity() const { return saved_capacity_; }  // arena size
  size_t grad_workspace_bytes() const { return grad_ws_.peak_bytes(); }
  // Allocations made by the arena and the gradient planner so far; stays
  // constant once a graph has been run once (tests assert that).
  int64_t allocations() const { return allocations_; }

 private:
  friend class BackwardContext;
  struct VarInfo {
    Shape shape;
    DType dtype = DType::kF32;
    int32_t producer = -1;  // node index; -1 for an input
  };
  Result<std::byte*> arena_take(size_t bytes);
  Status plan_gradients(int32_t root, const std::vector<uint8_t>& needed);
  Result<Tensor> grad_tensor(int32_t id);

  bool recording_ = true;
  bool borrow_saves_ = false;
  bool share_identity_grads_ = true;
  std::vector<TapeNode> nodes_;
  std::vector<VarInfo> vars_;
  std::vector<Tensor> saved_views_;  // every node's saved tensors, in save order
  // saved-tensor arena
  std::vector<LargeBlock> chunks_;  // huge-page advised (workspace.hpp)
  size_t chunk_used_ = 0;           // bytes used in chunks_.back()
  size_t saved_used_ = 0, saved_high_ = 0, saved_capacity_ = 0;
  // gradient plan (cached by key)
  std::vector<size_t> plan_key_;
  std::vector<SlotId> grad_slot_;
  std::array<SlotId, kTapeMaxInputs> temp_slot_{};
  Workspace grad_ws_;
  std::vector<uint8_t> grad_ready_;
  std::vector<uint8_t> needed_;
  std::vector<uint8_t> wrt_flag_;
  std::vector<int32_t> last_use_;
  std::vector<int32_t> grad_owner_;  // var whose gradient buffer var v uses (v itself if none)
  std::vector<size_t> key_scratch_;
  int64_t allocations_ = 0;
};

inline const Tensor& BackwardContext::saved(int i) const {
  return tape_->saved_views_[static_cast<size_t>(node_->saved[static_cast<size_t>(i)])];
}

}  // namespace grasprt
