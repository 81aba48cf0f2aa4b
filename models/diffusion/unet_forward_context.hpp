// What one U-Net pass threads through its blocks: the tape (recording only
// when the input latent is tracked), the text context, the time embedding
// after SiLU (every ResNet block projects it), and the attention layers whose
// head-averaged probabilities are exported (the guidance loss's maps), and
// the sink of named intermediates (dump_sink.hpp).
#pragma once

#include <string>
#include <vector>

#include "engine/tape.hpp"
#include "models/diffusion/activation_plan.hpp"
#include "models/diffusion/dump_sink.hpp"

namespace grasprt::diffusion {

// Requests probabilities of the named attention modules ("...attn1" self,
// "...attn2" cross, diffusers module names). After the pass, `maps[i]`
// holds layer names[i]'s (B, Lq, Lk) mean over heads and `heads[i]` its head
// count. With stop_after_last, the pass ends right after the last requested
// layer has run (the rest of the network cannot influence the maps).
struct AttentionCapture {
  std::vector<std::string> names;
  bool stop_after_last = false;
  std::vector<Var> maps;
  std::vector<int> heads;
  int found = 0;
};

struct UNetPass {
  Tape* tape = nullptr;
  ActivationPlan* plan = nullptr;  // null: activations allocated per op
  Var context;                     // (B, L, cross_attention_dim), constant
  Var temb_silu;                   // (B, time_embed_dim) = silu(time embedding), constant
  AttentionCapture* capture = nullptr;
  DumpSink* dump = nullptr;  // null: nothing dumped (dump_sink.hpp)
  bool stopped = false;      // set once the capture's last layer has run
};

}  // namespace grasprt::diffusion
