"""Reference CLIP tokenizer (OpenAI simple_tokenizer / transformers
CLIPTokenizer without ftfy), written independently of the C++ one, for
tests/diffusion/test_tokenizer.cpp. The third-party `regex` module is not in
Debian's python3 here, so CLIP's pattern is rebuilt for `re` with explicit
\\p{L} / \\p{N} classes made from unicodedata.

Usage:
  /usr/bin/python3 tests/diffusion/clip_tokenizer_reference.py bpe VOCAB MERGES PROMPTS.json OUT.json
  /usr/bin/python3 tests/diffusion/clip_tokenizer_reference.py word VOCAB - PROMPTS.json OUT.json
VOCAB: one token per line in id order; MERGES: merges.txt. OUT.json: a list of
{"ids": [...77], "num_tokens": n, "truncated": bool, "unknown": [...]}.
"""
import json
import re
import sys
import unicodedata

BOS, EOS, MAX_LEN = "<|startoftext|>", "<|endoftext|>", 77


def bytes_to_unicode():
    bs = list(range(ord("!"), ord("~") + 1)) + list(range(ord("\xa1"), ord("\xac") + 1)) + \
        list(range(ord("\xae"), ord("\xff") + 1))
    cs = bs[:]
    n = 0
    for b in range(256):
        if b not in bs:
            bs.append(b)
            cs.append(256 + n)
            n += 1
    return dict(zip(bs, map(chr, cs)))


def _class(prefix):
    """A re character-class body for all code points whose category starts with prefix."""
    parts, start = [], None
    for cp in range(0x110001):
        ok = cp <= 0x10FFFF and unicodedata.category(chr(cp)).startswith(prefix)
        if ok and start is None:
            start = cp
        elif not ok and start is not None:
            a, b = re.escape(chr(start)), re.escape(chr(cp - 1))
            parts.append(a if start == cp - 1 else f"{a}-{b}")
            start = None
    return "".join(parts)


L, N = _class("L"), _class("N")
PAT = re.compile(rf"<\|startoftext\|>|<\|endoftext\|>|'s|'t|'re|'ve|'m|'ll|'d|[{L}]+|[{N}]|[^\s{L}{N}]+",
                 re.IGNORECASE)


def _is_cjk(cp):
    return any(a <= cp <= b for a, b in ((0x4E00, 0x9FFF), (0x3400, 0x4DBF), (0x20000, 0x2A6DF), (0x2A700, 0x2B73F),
                                         (0x2B740, 0x2B81F), (0x2B820, 0x2CEAF), (0xF900, 0xFAFF), (0x2F800, 0x2FA1F)))


def basic_normalize(text):
    """transformers BasicTokenizer(strip_accents=False, do_split_on_punc=False), no NFC."""
    out = []
    for ch in text:
        cp = ord(ch)
        if cp == 0 or cp == 0xFFFD:
            continue
        if ch not in "\t\n\r" and unicodedata.category(ch).startswith("C"):
            continue
        if ch in " \t\n\r" or unicodedata.category(ch) == "Zs":
            out.append(" ")
        elif _is_cjk(cp):
            out.append(f" {ch} ")
        else:
            out.append(ch)
    words = "".join(out).split()
    return " ".join(w.lower() for w in words)


class Bpe:
    def __init__(self, vocab, merges):
        self.encoder = {t: i for i, t in enumerate(vocab)}
        lines = [m for m in merges if m and not m.startswith("#version")]
        self.ranks = {}
        for i, m in enumerate(lines):
            self.ranks.setdefault(tuple(m.split(" ")), i)
        self.byte_encoder = bytes_to_unicode()

    def bpe(self, token):
        if token in (BOS, EOS):
            return [token]
        word = list(token[:-1]) + [token[-1] + "</w>"]
        while len(word) > 1:
            pairs = {(word[i], word[i + 1]) for i in range(len(word) - 1)}
            bigram = min(pairs, key=lambda p: self.ranks.get(p, float("inf")))
            if bigram not in self.ranks:
                break
            first, second = bigram
            new, i = [], 0
            while i < len(word):
                if i < len(word) - 1 and word[i] == first and word[i + 1] == second:
                    new.append(first + second)
                    i += 2
                else:
                    new.append(word[i])
                    i += 1
            word = new
        return word

    def word_ids(self, w):
        # grasprt cuts words at 4096 bytes (they overflow the 77-token window anyway).
        enc = "".join(self.byte_encoder[b] for b in w.encode("utf-8")[:4096])
        return [self.encoder.get(t, self.encoder[EOS]) for t in self.bpe(enc)], []


class Words:
    def __init__(self, vocab):
        self.encoder = {t: i for i, t in enumerate(vocab)}

    def word_ids(self, w):
        if w in self.encoder:
            return [self.encoder[w]], []
        return [self.encoder[EOS]], [w]


def encode(tok, prompt):
    ids, unknown = [], []
    for w in PAT.findall(basic_normalize(prompt)):
        if len(ids) > MAX_LEN - 2:  # the window is full (grasprt stops here; later words are dropped anyway)
            break
        i, u = tok.word_ids(w)
        ids += i
        unknown += u
    truncated = len(ids) > MAX_LEN - 2
    ids = [tok.encoder[BOS]] + ids[:MAX_LEN - 2] + [tok.encoder[EOS]]
    n = len(ids)
    ids += [tok.encoder[EOS]] * (MAX_LEN - n)
    return {"ids": ids, "num_tokens": n, "truncated": truncated, "unknown": unknown}


def main():
    kind, vocab_path, merges_path, prompts_path, out_path = sys.argv[1:6]
    vocab = open(vocab_path, encoding="utf-8").read().split("\n")
    if vocab and vocab[-1] == "":
        vocab.pop()
    if kind == "bpe":
        tok = Bpe(vocab, open(merges_path, encoding="utf-8").read().split("\n"))
    else:
        tok = Words(vocab)
    prompts = json.load(open(prompts_path, encoding="utf-8"))
    json.dump([encode(tok, p) for p in prompts], open(out_path, "w"))


if __name__ == "__main__":
    main()
