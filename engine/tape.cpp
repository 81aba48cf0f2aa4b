#include "engine/tape.hpp"

#include <algorithm>
#include <cstring>
#include <string>

namespace grasprt {
namespace {

constexpr size_t kMinChunk = size_t{1} << 20;
size_t round64(size_t b) {
  return (b + 63) & ~size_t{63};
}

void add_into(Tensor& dst, const Tensor& src) {
  const int64_t n = dst.numel();
  if (dst.dtype() == DType::kF64) {
    double* d = dst.data<double>();
    const double* s = src.data<double>();
    for (int64_t i = 0; i < n; ++i) d[i] += s[i];
  } else {
    float* d = dst.data<float>();
    const float* s = src.data<float>();
    for (int64_t i = 0; i < n; ++i) d[i] += s[i];
  }
}

}  // namespace

bool BackwardContext::wants(int i) const {
  if (i < 0 || i >= node_->n_in) return false;
  const int32_t id = node_->in[static_cast<size_t>(i)];
  return id >= 0 && tape_->needed_[static_cast<size_t>(id)] != 0;
}

Result<Tensor> BackwardContext::grad_input(int i) {
  if (!wants(i))
    return make_error(ErrorCode::kInvalidArgument,
                      std::string("tape node '") + node_->name + "': gradient of input " +
                          std::to_string(i) + " was not requested (check ctx.wants first)");
  const size_t si = static_cast<size_t>(i);
  if (pending_[si] != 0)
    return make_error(ErrorCode::kInternal, std::string("tape node '") + node_->name +
                                                "' asked twice for input " + std::to_string(i));
  const int32_t id = node_->in[si];
  if (tape_->grad_ready_[static_cast<size_t>(id)]) {
    const auto& v = tape_->vars_[static_cast<size_t>(id)];
    GRASPRT_ASSIGN_OR_RETURN(temp_[si],
                             tape_->grad_ws_.tensor(tape_->temp_slot_[si], v.shape, v.dtype));
    pending_[si] = 2;
    return temp_[si];
  }
  tape_->grad_ready_[static_cast<size_t>(id)] = 1;
  pending_[si] = 1;
  return tape_->grad_tensor(id);
}

void Tape::begin() {
  nodes_.clear();
  vars_.clear();
  saved_views_.clear();
  saved_high_ = std::max(saved_high_, saved_used_);
  // After warm-up the arena is one block big enough for the largest pass.
  if (chunks_.size() > 1 || (!chunks_.empty() && chunks_.back().size() < saved_high_)) {
    chunks_.clear();
    saved_capacity_ = 0;
    Result<LargeBlock> b = LargeBlock::allocate(std::max(kMinChunk, round64(saved_high_)));
    if (b.is_ok()) {
      saved_capacity_ = b->size();
      chunks_.push_back(std::move(b).value());
      ++allocations_;
    }
  }
  chunk_used_ = 0;
  saved_used_ = 0;
}

Var Tape::input(Tensor t) {
  const int32_t id = static_cast<int32_t>(vars_.size());
  vars_.push_back(VarInfo{t.shape(), t.dtype(), -1});
  return Var{std::move(t), id};
}

TapeNode* Tape::record(const char* name, BackwardFn vjp, std::initializer_list<const Var*> in,
                       std::initializer_list<Var*> out) {
  if (!recording_ || in.size() > kTapeMaxInputs || out.size() > kTapeMaxOutputs) return nullptr;
  bool any = false;
  for (const Var* v : in) any = any || (v != nullptr && v->tracked());
  if (!any) return nullptr;
  TapeNode& n = nodes_.emplace_back();  // value-initialised: fields at their defaults
  n.name = name;
  n.backward = vjp;
  n.n_in = static_cast<int>(in.size());
  n.n_out = static_cast<int>(out.size());
  int i = 0;
  for (const Var* v : in) n.in[static_cast<size_t>(i++)] = v != nullptr ? v->id : -1;
  i = 0;
  for (Var* v : out) {
    const int32_t id = static_cast<int32_t>(vars_.size());
    vars_.push_back(
        VarInfo{v->value.shape(), v->value.dtype(), static_cast<int32_t>(nodes_.size() - 1)});
    v->id = id;
    n.out[static_cast<size_t>(i++)] = id;
  }
  return &n;
}

Result<std::byte*> Tape::arena_take(size_t bytes) {
  const size_t b = round64(std::max<size_t>(bytes, 1));
  if (chunks_.empty() || chunk_used_ + b > chunks_.back().size()) {
    const size_t want =
        std::max({b, kMinChunk, chunks_.empty() ? size_t{0} : 2 * chunks_.back().size()});
    GRASPRT_ASSIGN_OR_RETURN(LargeBlock buf, LargeBlock::allocate(want));
    ++allocations_;
    saved_capacity_ += buf.size();
    chunks_.push_back(std::move(buf));
    chunk_used_ = 0;
  }
  std::byte* p = chunks_.back().data() + chunk_used_;
  chunk_used_ += b;
  saved_used_ += b;
  return p;
}

Status Tape::save(TapeNode* node, const Tensor& t) {
  if (borrow_saves_) return save_borrowed(node, t);
  if (node == nullptr || node->n_saved >= kTapeMaxSaved)
    return make_error(ErrorCode::kInternal, "tape: save() on a null node or more than " +
                                                std::to_string(kTapeMaxSaved) + " saved tensors");
  GRASPRT_ASSIGN_OR_RETURN(std::byte * p, arena_take(t.nbytes()));
  Tensor copy = Tensor::borrow(static_cast<void*>(p), t.shape(), t.dtype());
  GRASPRT_RETURN_IF_ERROR(copy.copy_from(t));
  node->saved[static_cast<size_t>(node->n_saved++)] = static_cast<int32_t>(saved_views_.size());
  saved_views_.push_back(std::move(copy));
  return Status::ok();
}

Status Tape::save_borrowed(TapeNode* node, const Tensor& t) {
  if (node == nullptr || node->n_saved >= kTapeMaxSaved)
    return make_error(ErrorCode::kInternal, "tape: save_borrowed() on a null node or more than " +
                                                std::to_string(kTapeMaxSaved) + " saved tensors");
  node->saved[static_cast<size_t>(node->n_saved++)] = static_cast<int32_t>(saved_views_.size());
  saved_views_.push_back(t);
  return Status::ok();
}

Result<Tensor> Tape::alloc_saved(TapeNode* node, const Shape& shape, DType dtype) {
  if (node == nullptr || node->n_saved >= kTapeMaxSaved)
    return make_error(ErrorCode::kInternal, "tape: alloc_saved() on a null node or more than " +
                                                std::to_string(kTapeMaxSaved) + " saved tensors");
  GRASPRT_ASSIGN_OR_RETURN(std::byte * p,
                           arena_take(static_cast<size_t>(shape.numel()) * dtype_size(dtype)));
  Tensor t = Tensor::borrow(static_cast<void*>(p), shape, dtype);
  node->saved[static_cast<size_t>(node->n_saved++)] = static_cast<int32_t>(saved_views_.size());
  saved_views_.push_back(t);
  return t;
}

Result<Tensor> Tape::grad_tensor(int32_t id) {
  const VarInfo& v = vars_[static_cast<size_t>(id)];
  return grad_ws_.tensor(grad_slot_[static_cast<size_t>(id)], v.shape, v.dtype);
}

// Gradient buffers: var v is live from the backward step of its last
// consumer (step s = P - node index, P = the root's producer) to the step of
// its producer; chosen inputs and leaves stay live to the end (step P + 1).
Status Tape::plan_gradients(int32_t root, const std::vector<uint8_t>& needed) {
  const int32_t P = vars_[static_cast<size_t>(root)].producer;
  const size_t nv = vars_.size();
  std::vector<int32_t>& last_use = last_use_;  // forward index of the last consumer
  last_use.assign(nv, -1);
  for (int32_t p = 0; p <= P; ++p) {
    const TapeNode& n = nodes_[static_cast<size_t>(p)];
    for (int i = 0; i < n.n_in; ++i) {
      const int32_t id = n.in[static_cast<size_t>(i)];
      if (id >= 0 && needed[static_cast<size_t>(id)])
        last_use[static_cast<size_t>(id)] = std::max(last_use[static_cast<size_t>(id)], p);
    }
  }
  auto has_grad = [&](size_t v) {
    return needed[v] && (static_cast<int32_t>(v) == root || last_use[v] >= 0);
  };
  // Identity gradients: input v of node p takes output u's buffer when p is
  // v's last consumer (its gradient starts there, when u's ends) and u's
  // gradient is not wanted afterwards. Inputs precede outputs, so owners are
  // resolved from the last var down.
  std::vector<int32_t>& owner = grad_owner_;
  owner.resize(nv);
  for (size_t v = 0; v < nv; ++v) owner[v] = static_cast<int32_t>(v);
  for (int32_t p = 0; p <= P && share_identity_grads_; ++p) {
    const TapeNode& n = nodes_[static_cast<size_t>(p)];
    const size_t u = static_cast<size_t>(n.out[0]);
    if (n.identity_grad_inputs == 0 || n.n_out < 1 || !has_grad(u) || wrt_flag_[u]) continue;
    for (int i = 0; i < n.n_in; ++i) {
      const int32_t id = n.in[static_cast<size_t>(i)];
      const size_t v = static_cast<size_t>(id);
      if ((n.identity_grad_inputs >> i & 1) == 0 || id < 0 || !needed[v] || last_use[v] != p ||
          vars_[v].shape != vars_[u].shape || vars_[v].dtype != vars_[u].dtype)
        continue;
      owner[v] = static_cast<int32_t>(u);
      break;  // one input per node can own the buffer
    }
  }
  for (size_t v = nv; v-- > 0;) owner[v] = owner[static_cast<size_t>(owner[v])];
  std::vector<size_t>& key = key_scratch_;  // members: no allocation after warm-up
  key.clear();
  size_t max_bytes = 64;
  for (size_t v = 0; v < nv; ++v) {
    const bool has = has_grad(v);
    const size_t bytes = has ? std::max<size_t>(64, static_cast<size_t>(vars_[v].shape.numel()) *
                                                        dtype_size(vars_[v].dtype))
                             : 0;
    const int first = !has ? 0 : static_cast<int32_t>(v) == root ? 0 : P - last_use[v];
    // chosen inputs (leaves or intermediates) are copied out after the last step
    const int last = !has                                      ? 0
                     : (vars_[v].producer < 0 || wrt_flag_[v]) ? P + 1
                                                               : P - vars_[v].producer;
    key.push_back(bytes);
    key.push_back(static_cast<size_t>(first));
    key.push_back(static_cast<size_t>(last + 1));  // +1 keeps "live to end" distinct
    key.push_back(static_cast<size_t>(owner[v]));
    if (has) max_bytes = std::max(max_bytes, bytes);
  }
  key.push_back(max_bytes);
  if (key == plan_key_) return Status::ok();
  WorkspacePlanner planner;
  grad_slot_.assign(nv, -1);
  // A shared buffer lives from the first step of its owner to the last of
  // the vars using it (their intervals meet end to start).
  std::vector<int> lo(nv, 0), hi(nv, -1);
  for (size_t v = 0; v < nv; ++v) {
    if (key[4 * v] == 0) continue;
    const size_t o = static_cast<size_t>(owner[v]);
    const int first = static_cast<int>(key[4 * v + 1]), last = static_cast<int>(key[4 * v + 2]) - 1;
    lo[o] = hi[o] < 0 ? first : std::min(lo[o], first);
    hi[o] = std::max(hi[o], last);
  }
  for (size_t v = 0; v < nv; ++v)
    if (key[4 * v] != 0 && owner[v] == static_cast<int32_t>(v))
      grad_slot_[v] = planner.request(key[4 * v], lo[v], hi[v], "grad");
  for (size_t v = 0; v < nv; ++v)
    if (key[4 * v] != 0) grad_slot_[v] = grad_slot_[static_cast<size_t>(owner[v])];
  for (int i = 0; i < kTapeMaxInputs; ++i)
    temp_slot_[static_cast<size_t>(i)] = planner.request(max_bytes, 0, P + 1, "grad temporary");
  GRASPRT_ASSIGN_OR_RETURN(grad_ws_, planner.build());
  ++allocations_;
  // A copy, not a swap: key_scratch_ keeps its capacity, so the next
  // backward (the first planned one) does not regrow it.
  plan_key_.assign(key.begin(), key.end());
  return Status::ok();
}

Status Tape::backward(const Var& loss, std::span<const Var> wrt, std::span<Tensor> grads) {
  if (loss.value.numel() != 1)
    return make_error(ErrorCode::kInvalidArgument,
                      "tape.backward: the loss must have one element, got shape " +
                          loss.value.shape().to_string() +
                          " (pass a seed cotangent for other outputs)");
  static const float kOneF = 1.0f;
  static const double kOneD = 1.0;
  const Tensor seed =
      loss.value.dtype() == DType::kF64
          ? Tensor::borrow(static_cast<const void*>(&kOneD), loss.value.shape(), DType::kF64)
          : Tensor::borrow(static_cast<const void*>(&kOneF), loss.value.shape(), DType::kF32);
  return backward(loss, seed, wrt, grads);
}

Status Tape::backward(const Var& out, const Tensor& seed, std::span<const Var> wrt,
                      std::span<Tensor> grads) {
  if (!out.tracked() || static_cast<size_t>(out.id) >= vars_.size())
    return make_error(ErrorCode::kInvalidArgument,
                      "tape.backward: the output is not on the tape (no tracked input reaches it)");
  if (seed.shape() != out.value.shape() || seed.dtype() != out.value.dtype())
    return make_error(ErrorCode::kShapeMismatch, "tape.backward: seed " + seed.describe() +
                                                     " does not match output " +
                                                     out.value.describe());
  if (wrt.size() != grads.size())
    return make_error(ErrorCode::kInvalidArgument,
                      "tape.backward: " + std::to_string(wrt.size()) + " inputs but " +
                          std::to_string(grads.size()) + " gradient tensors");
  const size_t nv = vars_.size();
  needed_.assign(nv, 0);
  wrt_flag_.assign(nv, 0);
  for (size_t i = 0; i < wrt.size(); ++i) {
    if (!wrt[i].tracked() || static_cast<size_t>(wrt[i].id) >= nv)
      return make_error(ErrorCode::kInvalidArgument,
                        "tape.backward: input " + std::to_string(i) +
                            " is not on the tape (create it with tape.input())");
    if (grads[i].shape() != wrt[i].value.shape() || grads[i].dtype() != wrt[i].value.dtype() ||
        !grads[i].is_contiguous())
      return make_error(ErrorCode::kShapeMismatch, "tape.backward: gradient " + std::to_string(i) +
                                                       " is " + grads[i].describe() +
                                                       ", expected " + wrt[i].value.describe() +
                                                       " contiguous");
    needed_[static_cast<size_t>(wrt[i].id)] = 1;
    wrt_flag_[static_cast<size_t>(wrt[i].id)] = 1;
  }
  const int32_t root = out.id;
  const int32_t P = vars_[static_cast<size_t>(root)].producer;
  for (int32_t p = 0; p <= P; ++p) {
    const TapeNode& n = nodes_[static_cast<size_t>(p)];
    bool any = false;
    for (int i = 0; i < n.n_in; ++i)
      any = any || (n.in[static_cast<size_t>(i)] >= 0 &&
                    needed_[static_cast<size_t>(n.in[static_cast<size_t>(i)])]);
    if (any)
      for (int k = 0; k < n.n_out; ++k)
        needed_[static_cast<size_t>(n.out[static_cast<size_t>(k)])] = 1;
  }
  grad_ready_.assign(nv, 0);
  if (needed_[static_cast<size_t>(root)]) {
    GRASPRT_RETURN_IF_ERROR(plan_gradients(root, needed_));
    GRASPRT_ASSIGN_OR_RETURN(Tensor g, grad_tensor(root));
    GRASPRT_RETURN_IF_ERROR(g.copy_from(seed));
    grad_ready_[static_cast<size_t>(root)] = 1;
  }
  for (int32_t p = P; p >= 0 && needed_[static_cast<size_t>(root)]; --p) {
    const TapeNode& n = nodes_[static_cast<size_t>(p)];
    BackwardContext ctx;
    ctx.tape_ = this;
    ctx.node_ = &n;
    bool any_out = false, any_in = false;
    for (int k = 0; k < n.n_out; ++k) {
      const int32_t id = n.out[static_cast<size_t>(k)];
      if (grad_ready_[static_cast<size_t>(id)]) {
        GRASPRT_ASSIGN_OR_RETURN(ctx.grad_out_[static_cast<size_t>(k)], grad_tensor(id));
        any_out = true;
      }
    }
    for (int i = 0; i < n.n_in; ++i) any_in = any_in || ctx.wants(i);
    if (!any_out || !any_in) continue;
    Status st = n.backward(ctx);
    if (!st.is_ok())
      return st.with_context(std::string("backward of tape node '") + n.name + "' (#" +
                             std::to_string(p) + ")");
    for (int i = 0; i < n.n_in; ++i) {
      if (ctx.pending_[static_cast<size_t>(i)] != 2) continue;
      GRASPRT_ASSIGN_OR_RETURN(Tensor g, grad_tensor(n.in[static_cast<size_t>(i)]));
      add_into(g, ctx.temp_[static_cast<size_t>(i)]);
    }
  }
  for (size_t i = 0; i < wrt.size(); ++i) {
    const int32_t id = wrt[i].id;
    if (grad_ready_[static_cast<size_t>(id)]) {
      GRASPRT_ASSIGN_OR_RETURN(Tensor g, grad_tensor(id));
      GRASPRT_RETURN_IF_ERROR(grads[i].copy_from(g));
    } else {
      std::memset(grads[i].raw(), 0, grads[i].nbytes());
    }
  }
  return Status::ok();
}

}  // namespace grasprt
