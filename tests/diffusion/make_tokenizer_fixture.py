"""Builds the synthetic tokenizer fixtures in tests/diffusion/data/ (we have
no network for the real CLIP vocabulary): a byte-level BPE trained on a corpus
of grasp instructions (GraspControl Table I vocabulary in the five Table II
templates) plus some general English, and a word-level vocabulary.

The BPE layout copies CLIP's: 256 byte symbols, the same 256 with "</w>",
one token per merge, then <|startoftext|> and <|endoftext|>. Training is the
classic Sennrich loop on word counts (ties broken by the pair itself, so the
output is deterministic).

The general-English part is a short fixed passage plus, when present, the
GraspControl paper text (shared/seeds/000_*.txt beside the checkout), which is
how the committed fixture was made.

Usage: /usr/bin/python3 tests/diffusion/make_tokenizer_fixture.py [OUT_DIR [PAPER_TXT]]
"""
import collections
import itertools
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import clip_tokenizer_reference as ref  # noqa: E402

OBJECTS = {
    "mug": (["pour water", "wrap-grasp", "grasp"], ["wall", "handle", "body"],
            ["left", "upper-left", "upper", "front", "back", "right", "upper-right"]),
    "bottle": (["wrap-grasp", "open"], ["body", "opening"], ["left", "upper-left", "upper", "right", "upper-right"]),
    "bowl": (["pour water", "grasp", "handing"], ["wall"],
             ["left", "front-left", "front", "front-right", "back", "right", "back-right"]),
    "knife": (["cutting", "handing", "stab"], ["handle", "body"],
              ["left", "upper-left", "lower-left", "right", "upper-right", "lower-right"]),
}
TEMPLATES = [
    "Ensure that the {o} is grasped from the {p} in the {r} to perform the {t}.",
    "To carry out the {t}, please grasp the {o} from the {p} at the specified {r}.",
    "For the {t}, ensure the {o} can be picked up from the {p} within that {r}.",
    "To execute the {t}, secure the {o} by grasping it from the {p} in the given {r}.",
    "Please grasp the {o} to {t}, ensuring that it can be grasped from the {p} {r}.",
    "Please grasp the {o} to {t}, ensuring that it can be grasped from the {r} {p}.",
]
GENERAL = """A robot arm with a parallel gripper picks up household objects from a table. The camera looks at the
scene from above and the planner chooses a collision free trajectory. Grasp the cup by its handle, then place it
in the box next to the plate. Open the bottle carefully and hand the knife to the person with the blade pointing
away. The bowl is full of water, so keep it level while you move it to the sink. Objects can be small or large,
light or heavy, red, green, blue, black or white. Sketches show the outline of each object and of the gripper.
Positions are given relative to the object: top, bottom, side, centre, rim, neck, cap, tip, edge and base."""


def corpus(paper):
    lines = []
    for o, (tasks, poss, oris) in OBJECTS.items():
        for tmpl, t, p, r in itertools.product(TEMPLATES, tasks, poss, oris):
            lines.append(tmpl.format(o=o, t=t, p=p, r=r))
    lines += GENERAL.split("\n") * 20
    if paper and os.path.exists(paper):  # realistic general text: the GraspControl paper itself
        lines += open(paper, encoding="utf-8").read().split("\n")
    return lines


def train(lines, num_merges):
    enc = ref.bytes_to_unicode()
    counts = collections.Counter()
    for line in lines:
        for w in ref.PAT.findall(ref.basic_normalize(line)):
            s = "".join(enc[b] for b in w.encode("utf-8"))
            counts[tuple(s[:-1]) + (s[-1] + "</w>",)] += 1
    words = dict(counts)
    merges = []
    for _ in range(num_merges):
        pairs = collections.Counter()
        for w, c in words.items():
            for a, b in zip(w, w[1:]):
                pairs[(a, b)] += c
        if not pairs:
            break
        best = max(pairs.items(), key=lambda kv: (kv[1], kv[0]))
        if best[1] < 1:
            break
        a, b = best[0]
        merges.append(f"{a} {b}")
        new = {}
        for w, c in words.items():
            out, i = [], 0
            while i < len(w):
                if i < len(w) - 1 and w[i] == a and w[i + 1] == b:
                    out.append(a + b)
                    i += 2
                else:
                    out.append(w[i])
                    i += 1
            new[tuple(out)] = new.get(tuple(out), 0) + c
        words = new
    return merges


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")
    os.makedirs(out, exist_ok=True)
    here = os.path.dirname(os.path.abspath(__file__))
    paper = sys.argv[2] if len(sys.argv) > 2 else os.path.join(here, "..", "..", "..", "shared", "seeds",
                                                                 "000_0543b674ae933998.txt")
    lines = corpus(paper)
    merges = train(lines, 4000)
    syms = list(ref.bytes_to_unicode().values())
    vocab = syms + [s + "</w>" for s in syms] + ["".join(m.split(" ")) for m in merges] + [ref.BOS, ref.EOS]
    # Merged tokens can repeat (the same string from two merge paths): keep the first id, like CLIP's dict.
    seen, uniq = set(), []
    for v in vocab:
        if v not in seen:
            seen.add(v)
            uniq.append(v)
    with open(os.path.join(out, "bpe_vocab.txt"), "w", encoding="utf-8") as f:
        f.write("\n".join(uniq) + "\n")
    with open(os.path.join(out, "bpe_merges.txt"), "w", encoding="utf-8") as f:
        f.write("#version: 0.2\n" + "\n".join(merges) + "\n")
    # Word level: the grasp-instruction words only (small-model vocabulary).
    words = sorted({w for line in corpus(None) for w in ref.PAT.findall(ref.basic_normalize(line))})
    with open(os.path.join(out, "word_vocab.txt"), "w", encoding="utf-8") as f:
        f.write("\n".join([ref.BOS, ref.EOS] + words) + "\n")
    print(f"{len(merges)} merges, {len(uniq)} BPE tokens, {len(words) + 2} words")


if __name__ == "__main__":
    main()
