"""Forward hooks that record named module outputs: the oracle side of
grasprt's dump names (`grasprt compare --dump`, docs/diffusion.md "Dumps").

    rec = Recorder(model, ["down_blocks.0.resnets.0", "...attn2.probs"])
    model(...)              # with model.attn_store = {} for '.probs' names
    rec.values()            # {name: tensor}

A name is a module path of model.named_modules(); a block that returns a
tuple (diffusers' down blocks: (hidden_states, skips)) records its first
element. 'X.probs' is the head-mean softmax probabilities (B, Nq, Nk) of
Attention module X, read from the U-Net's attention store.
Test-time oracle; run with /usr/bin/python3.
"""


class Recorder:
    def __init__(self, model, names):
        self.model, self.names, self.out = model, list(names), {}
        mods = dict(model.named_modules())
        self.handles = []
        for n in self.names:
            target = n[: -len(".probs")] if n.endswith(".probs") else n
            if target not in mods:
                raise KeyError(f"no module '{target}'")
            if n.endswith(".probs"):
                continue
            self.handles.append(mods[n].register_forward_hook(self._hook(n)))

    def _hook(self, name):
        def hook(_module, _inputs, output):
            self.out[name] = (output[0] if isinstance(output, tuple) else output).detach().clone()
        return hook

    def values(self):
        mods = dict(self.model.named_modules())
        for n in self.names:
            if n.endswith(".probs"):
                a = n[: -len(".probs")]
                p = self.model.attn_store[a].detach()
                heads = mods[a].heads
                self.out[n] = p.reshape(p.shape[0] // heads, heads, p.shape[1], p.shape[2]).mean(1)
        for h in self.handles:
            h.remove()
        return self.out
