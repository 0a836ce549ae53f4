#!/usr/bin/env python3
"""Write the small ONNX test models of vln-ros and their reference outputs.

The models have exactly the inputs and outputs of the model contract (DESIGN.md, models/README.md), so
the Rust loading, checking and running code is tested on them as it would run on the real exported
checkpoints. Everything is deterministic (fixed seeds): running this twice gives identical files.

Usage: python3 models/make_test_models.py [--out models/generated] [--channels 32] [--wordnet DIR]

Needs only the PyPI packages `onnx`, `numpy` and `onnxruntime` (the reference outputs are computed by
Python onnxruntime on fixed inputs and written to reference.json), and, for the lexical text encoder,
the WordNet 3.0 database of the Debian package wordnet-base (/usr/share/wordnet).
"""

import argparse
import json
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = 17
IR_VERSION = 8  # readable by every ONNX Runtime >= 1.14

CONTEXT_LENGTH = 77
SOT_ID = 49406
EOT_ID = 49407
PAD_ID = 0
# The text encoder hashes token ids into this many table rows (a prime), which keeps the file small
# for C = 512 while distinct words still get distinct, nearly orthogonal vectors.
TEXT_TABLE_ROWS = 4099

POLICY_DEPTH_HW = (32, 32)
POLICY_LAYERS = 2
POLICY_HIDDEN = 64
NUM_ACTIONS = 4

# Token ids of a few labels, from open_clip's tokenizer (the Rust tokenizer is checked against the
# same ids in crates/vln_models/tests/data/clip_golden.json); used for the text encoder reference.
REFERENCE_LABEL_IDS = {
    "chair": [49406, 4269, 49407],
    "green chair": [49406, 1901, 4269, 49407],
    "box": [49406, 2063, 49407],
    "counter": [49406, 7352, 49407],
    "the red chair ahead": [49406, 518, 736, 4269, 3158, 49407],
}


def save(model, path):
    model.ir_version = IR_VERSION
    onnx.checker.check_model(model, full_check=True)
    onnx.save(model, path)


def l2_normalise_nodes(src, dst, axis, prefix):
    """Nodes computing dst = src / max(||src||_2 over axis, eps)."""
    return [
        helper.make_node("ReduceL2", [src], [prefix + "_norm"], axes=[axis], keepdims=1),
        helper.make_node("Max", [prefix + "_norm", prefix + "_eps"], [prefix + "_norm_safe"]),
        helper.make_node("Div", [src, prefix + "_norm_safe"], [dst]),
    ], [numpy_helper.from_array(np.array(1e-12, dtype=np.float32), prefix + "_eps")]


def visual_encoder(channels, stride, seed, in_channels=3, fixed_size=None, normalised=True):
    """image f32 [1,3,H,W] -> features f32 [1,C,H/stride,W/stride], L2-normalised per pixel.

    A strided convolution (a patch embedding, as a ViT's first layer) then a per-pixel normalisation.
    in_channels != 3 makes the wrong-contract model for the negative test; fixed_size (width, height)
    fixes H and W in the graph, as export_lseg.py's export does; normalised=False leaves out the
    per-pixel normalisation (an export that forgot LSegNet.forward's last step, for `vln models check`).
    """
    rng = np.random.default_rng(seed)
    weight = rng.normal(0.0, 1.0, size=(channels, in_channels, stride, stride)).astype(np.float32)
    bias = rng.normal(0.0, 0.1, size=(channels,)).astype(np.float32)
    norm_nodes, norm_inits = l2_normalise_nodes("conv", "features", 1, "l2")
    if fixed_size is None:
        width, height, feature_width, feature_height = "width", "height", "feature_width", "feature_height"
    else:
        width, height = fixed_size
        feature_width, feature_height = width // stride, height // stride
    if not normalised:
        norm_nodes, norm_inits = [helper.make_node("Identity", ["conv"], ["features"])], []
    nodes = [
        helper.make_node("Conv", ["image", "W", "B"], ["conv"], kernel_shape=[stride, stride],
                         strides=[stride, stride]),
    ] + norm_nodes
    graph = helper.make_graph(
        nodes,
        "visual_encoder",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, in_channels, height, width])],
        [helper.make_tensor_value_info("features", TensorProto.FLOAT, [1, channels, feature_height,
                                                                       feature_width])],
        [numpy_helper.from_array(weight, "W"), numpy_helper.from_array(bias, "B")] + norm_inits,
    )
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                             producer_name="vln-ros make_test_models.py")


def text_table(channels, seed):
    """The bag-of-words text encoder's per-token vectors (row = token id mod TEXT_TABLE_ROWS)."""
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, 1.0, size=(TEXT_TABLE_ROWS, channels)).astype(np.float32)


# Colour words of the palette encoder and the colour each stands for.
PALETTE = [("red", (200, 40, 40)), ("green", (40, 160, 60)), ("blue", (50, 60, 170)),
           ("yellow", (200, 190, 50)), ("brown", (140, 100, 60)), ("gray", (128, 128, 128))]
# Sharpness of the palette's soft nearest-colour choice, per squared chromaticity distance.
PALETTE_SHARPNESS = 4000.0


def palette_visual_encoder(vocab, text_seed, channels, size, stride=2):
    """image f32 [1,3,H,W] (fixed size) -> features f32 [1,C,H/stride,W/stride]: the text embedding
    (of the bag-of-words text encoder with `text_seed`) of the colour word whose colour is nearest.

    A vision-language encoder with known answers: a pixel's chromaticity r/(r+g+b), g/(..), b/(..)
    (unchanged by shading) picks the nearest PALETTE colour by a sharp softmax, and the pixel's
    feature is that word's embedding, exactly what the text encoder gives for the one-word label.
    So `where_is green` on a map it built finds the green things of the scene.
    """
    ids = {token: i for i, token in enumerate(vocab)}
    table = text_table(channels, text_seed)
    rows = [table[ids[word + "</w>"] % TEXT_TABLE_ROWS] for word, _ in PALETTE]
    embeddings = np.stack([r / np.linalg.norm(r) for r in rows]).astype(np.float32)  # [K,C]
    colours = np.array([c for _, c in PALETTE], dtype=np.float64)
    chroma = colours / colours.sum(axis=1, keepdims=True)  # [K,3]
    k = len(PALETTE)
    # logits_k = -sharpness * |x - p_k|^2 = sharpness * (2 p_k.x - |p_k|^2 - |x|^2)
    weight = (2.0 * PALETTE_SHARPNESS * chroma).reshape(k, 3, 1, 1).astype(np.float32)
    bias = (-PALETTE_SHARPNESS * (chroma ** 2).sum(axis=1)).astype(np.float32)
    width, height = size
    norm_nodes, norm_inits = l2_normalise_nodes("mixed", "features", 1, "l2")
    nodes = [
        # (x/255 - 0.5) / 0.5 + 1 = 2x/255: proportional to the 8-bit colour.
        helper.make_node("Add", ["image", "one"], ["raw"]),
        helper.make_node("AveragePool", ["raw"], ["pooled"], kernel_shape=[stride, stride],
                         strides=[stride, stride]),
        helper.make_node("ReduceSum", ["pooled", "axis_channels"], ["total"], keepdims=1),
        helper.make_node("Add", ["total", "eps"], ["total_safe"]),
        helper.make_node("Div", ["pooled", "total_safe"], ["chroma"]),
        helper.make_node("Mul", ["chroma", "chroma"], ["chroma_sq"]),
        helper.make_node("ReduceSum", ["chroma_sq", "axis_channels"], ["chroma_norm"], keepdims=1),
        helper.make_node("Mul", ["chroma_norm", "sharpness"], ["chroma_term"]),
        helper.make_node("Conv", ["chroma", "P", "PB"], ["dots"], kernel_shape=[1, 1]),
        helper.make_node("Sub", ["dots", "chroma_term"], ["logits"]),
        helper.make_node("Softmax", ["logits"], ["weights"], axis=1),
        helper.make_node("Conv", ["weights", "E"], ["mixed"], kernel_shape=[1, 1]),
    ] + norm_nodes
    inits = [
        numpy_helper.from_array(np.array(1.0, dtype=np.float32), "one"),
        numpy_helper.from_array(np.array(1e-6, dtype=np.float32), "eps"),
        numpy_helper.from_array(np.array(PALETTE_SHARPNESS, dtype=np.float32), "sharpness"),
        numpy_helper.from_array(np.array([1], dtype=np.int64), "axis_channels"),
        numpy_helper.from_array(weight, "P"),
        numpy_helper.from_array(bias, "PB"),
        numpy_helper.from_array(embeddings.T.reshape(channels, k, 1, 1).copy(), "E"),
    ] + norm_inits
    graph = helper.make_graph(
        nodes,
        "palette_visual_encoder",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, height, width])],
        [helper.make_tensor_value_info("features", TensorProto.FLOAT,
                                       [1, channels, height // stride, width // stride])],
        inits,
    )
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                             producer_name="vln-ros make_test_models.py")


def text_encoder(channels, seed):
    """token ids i64 [K,77] -> embeddings f32 [K,C], L2-normalised.

    Each token id gets a fixed pseudo-random vector (row id mod TEXT_TABLE_ROWS of a table); padding,
    start and end tokens are masked out; the vectors are summed and normalised. Phrases that share words
    therefore have close embeddings ("green chair" ~ "chair"), unrelated words are nearly orthogonal.
    """
    table = text_table(channels, seed)
    norm_nodes, norm_inits = l2_normalise_nodes("summed", "embeddings", 1, "l2")
    nodes = [
        helper.make_node("Mod", ["token_ids", "rows"], ["row_ids"]),
        helper.make_node("Gather", ["table", "row_ids"], ["vectors"], axis=0),  # [K,77,C]
        helper.make_node("Equal", ["token_ids", "pad_id"], ["is_pad"]),
        helper.make_node("Equal", ["token_ids", "sot_id"], ["is_sot"]),
        helper.make_node("Equal", ["token_ids", "eot_id"], ["is_eot"]),
        helper.make_node("Or", ["is_pad", "is_sot"], ["is_pad_or_sot"]),
        helper.make_node("Or", ["is_pad_or_sot", "is_eot"], ["is_special"]),
        helper.make_node("Not", ["is_special"], ["is_word"]),
        helper.make_node("Cast", ["is_word"], ["word_mask"], to=TensorProto.FLOAT),  # [K,77]
        helper.make_node("Unsqueeze", ["word_mask", "axis_last"], ["word_mask3"]),  # [K,77,1]
        helper.make_node("Mul", ["vectors", "word_mask3"], ["masked"]),
        helper.make_node("ReduceSum", ["masked", "axis_tokens"], ["summed"], keepdims=0),  # [K,C]
    ] + norm_nodes
    inits = [
        numpy_helper.from_array(table, "table"),
        numpy_helper.from_array(np.array(TEXT_TABLE_ROWS, dtype=np.int64), "rows"),
        numpy_helper.from_array(np.array(PAD_ID, dtype=np.int64), "pad_id"),
        numpy_helper.from_array(np.array(SOT_ID, dtype=np.int64), "sot_id"),
        numpy_helper.from_array(np.array(EOT_ID, dtype=np.int64), "eot_id"),
        numpy_helper.from_array(np.array([2], dtype=np.int64), "axis_last"),
        numpy_helper.from_array(np.array([1], dtype=np.int64), "axis_tokens"),
    ] + norm_inits
    graph = helper.make_graph(
        nodes,
        "text_encoder",
        [helper.make_tensor_value_info("token_ids", TensorProto.INT64, ["num_texts", CONTEXT_LENGTH])],
        [helper.make_tensor_value_info("embeddings", TensorProto.FLOAT, ["num_texts", channels])],
        inits,
    )
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                             producer_name="vln-ros make_test_models.py")


# --- the lexical text encoder -------------------------------------------------------------------
# A stand-in for CLIP's text tower whose similarities behave like CLIP ViT-B/32's on short labels:
# every embedding shares a common component (CLIP puts unrelated short labels at cosine 0.6-0.9), and
# a word's remaining direction comes from WordNet (Debian package wordnet-base), so synonyms coincide
# and near kinds are close. See models/README.md, "The lexical text encoder".

LEXICAL_CHANNELS = 64  # small, so evaluation maps stay cheap
# Share of a word vector's squared norm in the common direction: single words that share no WordNet
# ancestor land near this cosine (CLIP ViT-B/32: 0.6-0.9 for short unrelated labels).
LEXICAL_SHARED = 0.68
# Weight of ancestor k of a word's synset in its WordNet vector: decay**k. Siblings (one common parent)
# then share about decay**2 of their semantic part, parent and child about decay.
LEXICAL_DECAY = 0.72
# Weight of every word token but the last (the head noun in English noun phrases) when summing.
LEXICAL_MODIFIER_WEIGHT = 0.4
WORDNET_DIR = "/usr/share/wordnet"
PHYSICAL_ENTITY = ("n", 1930)  # physical_entity.n.01: things a camera can see
# open_clip's vocabulary: 49152 - 256 - 2 merges are used (SimpleTokenizer).
CLIP_NUM_MERGES = 49152 - 256 - 2
# PLATFORM.md's reference ids, to prove the vocabulary is rebuilt as open_clip builds it.
CLIP_REFERENCE_WORD_IDS = {"chair": 4269, "box": 2063, "counter": 7352, "green": 1901}


def clip_bytes_to_unicode():
    """GPT-2's byte -> printable character map, as open_clip's bytes_to_unicode."""
    bs = list(range(ord("!"), ord("~") + 1)) + list(range(ord("¡"), ord("¬") + 1)) + \
        list(range(ord("®"), ord("ÿ") + 1))
    cs = bs[:]
    n = 0
    for b in range(256):
        if b not in bs:
            bs.append(b)
            cs.append(256 + n)
            n += 1
    return [chr(c) for c in cs]


def clip_vocabulary(vocab_gz):
    """open_clip's token list (index = token id): 256 byte tokens, the same with </w>, the merges
    joined, then the start and end tokens."""
    import gzip
    with gzip.open(vocab_gz, "rt", encoding="utf-8") as f:
        merges = f.read().split("\n")[1:CLIP_NUM_MERGES + 1]
    vocab = clip_bytes_to_unicode()
    vocab = vocab + [v + "</w>" for v in vocab]
    vocab += ["".join(m.split()) for m in merges]
    vocab += ["<|startoftext|>", "<|endoftext|>"]
    assert len(vocab) == EOT_ID + 1, len(vocab)
    ids = {token: i for i, token in enumerate(vocab)}
    for word, expected in CLIP_REFERENCE_WORD_IDS.items():
        got = ids.get(word + "</w>")
        assert got == expected, f"vocabulary rebuilt wrongly: {word!r} -> {got}, expected {expected}"
    assert vocab[SOT_ID] == "<|startoftext|>" and vocab[EOT_ID] == "<|endoftext|>"
    return vocab


class WordNet:
    """The noun and adjective parts of WordNet 3.0, read from the database files (`man 5 wndb`)."""

    def __init__(self, folder):
        for name in ("index.noun", "index.adj", "data.noun", "data.adj", "noun.exc"):
            if not os.path.isfile(os.path.join(folder, name)):
                sys.exit(f"WordNet file {folder}/{name} is missing: install the Debian package "
                         "wordnet-base (scripts/setup.sh does)")
        self.index = {"n": self._index(os.path.join(folder, "index.noun")),
                      "a": self._index(os.path.join(folder, "index.adj"))}
        self.synsets = {}
        self._data(os.path.join(folder, "data.noun"), "n")
        self._data(os.path.join(folder, "data.adj"), "a")
        self.noun_exceptions = {}
        with open(os.path.join(folder, "noun.exc"), encoding="utf-8") as f:
            for line in f:
                parts = line.split()
                if len(parts) >= 2:
                    self.noun_exceptions.setdefault(parts[0], parts[1])

    @staticmethod
    def _index(path):
        """lemma -> synset offsets, most frequent sense first.
        Line: lemma pos synset_cnt p_cnt [ptr_symbol...] sense_cnt tagsense_cnt synset_offset..."""
        out = {}
        with open(path, encoding="utf-8") as f:
            for line in f:
                if line.startswith(" "):  # the licence header
                    continue
                parts = line.split()
                synset_cnt, p_cnt = int(parts[2]), int(parts[3])
                offsets = parts[6 + p_cnt:6 + p_cnt + synset_cnt]
                out[parts[0]] = [int(o) for o in offsets]
        return out

    def _data(self, path, pos):
        """offset -> (ss_type, first lemma, [(pointer_symbol, (pos, offset))]).
        Line: offset lex_filenum ss_type w_cnt(hex) [word lex_id]... p_cnt [ptr offset pos st]... | gloss"""
        with open(path, encoding="utf-8") as f:
            for line in f:
                if line.startswith(" "):
                    continue
                parts = line.split(" | ")[0].split()
                offset, ss_type, w_cnt = int(parts[0]), parts[2], int(parts[3], 16)
                lemma = parts[4]
                at = 4 + 2 * w_cnt
                p_cnt = int(parts[at])
                pointers = []
                for i in range(p_cnt):
                    symbol, target, target_pos = parts[at + 1 + 4 * i:at + 4 + 4 * i]
                    pointers.append((symbol, ("a" if target_pos == "s" else target_pos, int(target))))
                self.synsets[(pos, offset)] = (ss_type, lemma, pointers)

    def lemma(self, word):
        """The base form WordNet indexes (its morphy rules for nouns: exceptions, then suffixes)."""
        if word in self.index["n"] or word in self.index["a"]:
            return word
        if word in self.noun_exceptions:
            return self.noun_exceptions[word]
        for suffix, ending in (("ses", "s"), ("xes", "x"), ("zes", "z"), ("ches", "ch"), ("shes", "sh"),
                               ("men", "man"), ("ies", "y"), ("s", "")):
            if word.endswith(suffix) and word[:-len(suffix)] + ending in self.index["n"]:
                return word[:-len(suffix)] + ending
        return None

    def chain(self, synset):
        """The synset, then its ancestors, nearest first. Nouns: the first hypernym (`@`, or `@i` for
        instances) at each step. Adjectives have no hypernyms: a satellite adjective goes to its head
        (`&`), a head to the noun it is an attribute of (`=`), whose hypernyms follow."""
        out = [synset]
        while len(out) < 32:
            ss_type, _, pointers = self.synsets[out[-1]]
            if out[-1][0] == "n":
                wanted = ("@", "@i")
            elif ss_type == "s":
                wanted = ("&",)
            else:
                wanted = ("=",)
            nxt = next((t for s, t in pointers if s in wanted and t in self.synsets and t not in out), None)
            if nxt is None:
                break
            out.append(nxt)
        return out

    def sense(self, word):
        """The synset a label word stands for. WordNet lists senses most frequent first; labels name
        things a camera sees, so: the first noun sense if it is a physical entity, else the first
        adjective sense (colours, sizes: "green" the colour noun is abstract), else the first physical
        noun sense ("table" the piece of furniture, not the tabular array), else the first noun sense."""
        lemma = self.lemma(word)
        if lemma is None:
            return None
        nouns = [("n", o) for o in self.index["n"].get(lemma, [])]
        adjectives = [("a", o) for o in self.index["a"].get(lemma, [])]
        physical = [s for s in nouns if PHYSICAL_ENTITY in self.chain(s)]
        if nouns and nouns[0] in physical:
            return nouns[0]
        if adjectives:
            return adjectives[0]
        if physical:
            return physical[0]
        return nouns[0] if nouns else None


def seeded_unit(channels, *key):
    """A unit vector drawn from a generator seeded by `key` (stable whatever else is drawn)."""
    v = np.random.default_rng(list(key)).normal(size=channels)
    return v / np.linalg.norm(v)


def lexical_token_table(vocab, wordnet, channels, seed):
    """[49408, C] token vectors: sqrt(shared) * s + sqrt(1 - shared) * u, s the common direction, u a
    unit vector orthogonal to s. For a token `word</w>` that WordNet knows, u is the normalised sum of
    decay**k * R[ancestor k] over its synset's chain (R: a seeded random unit vector per synset); for
    any other token (word pieces without </w>, names, numbers) u is a seeded random vector, so a word
    made of several tokens is the sum of unrelated pieces and shares nothing with its synonyms."""
    shared = seeded_unit(channels, seed, 0)

    def orthogonal(v):
        v = v - np.dot(v, shared) * shared
        return v / np.linalg.norm(v)

    synset_vectors = {}

    def synset_vector(s):
        if s not in synset_vectors:
            synset_vectors[s] = seeded_unit(channels, seed, 1, 0 if s[0] == "n" else 1, s[1])
        return synset_vectors[s]

    table = np.zeros((len(vocab), channels), dtype=np.float64)
    semantic = 0
    for token_id, token in enumerate(vocab):
        synset = None
        if token.endswith("</w>") and token[:-4].isalpha():
            synset = wordnet.sense(token[:-4])
        if synset is not None:
            u = sum(LEXICAL_DECAY ** k * synset_vector(a) for k, a in enumerate(wordnet.chain(synset)))
            semantic += 1
        else:
            u = seeded_unit(channels, seed, 2, token_id)
        table[token_id] = np.sqrt(LEXICAL_SHARED) * shared + np.sqrt(1.0 - LEXICAL_SHARED) * orthogonal(u)
    return table.astype(np.float32), semantic


def lexical_text_encoder(vocab_gz, wordnet_dir, channels=LEXICAL_CHANNELS, seed=11):
    """token ids i64 [K,77] -> embeddings f32 [K,C], L2-normalised, similarities like CLIP's.

    Each token id looks up its row of `lexical_token_table`; word tokens are weighted 1 for the last
    one (the token followed by the end token: the head noun of a label such as "green chair") and
    LEXICAL_MODIFIER_WEIGHT for the others, so "green chair" != "chair green" and the head dominates;
    padding, start and end are masked; the weighted sum is normalised.
    """
    vocab = clip_vocabulary(vocab_gz)
    table, semantic = lexical_token_table(vocab, WordNet(wordnet_dir), channels, seed)
    print(f"lexical text encoder: {semantic} of {len(vocab)} tokens carry WordNet vectors", file=sys.stderr)
    norm_nodes, norm_inits = l2_normalise_nodes("summed", "embeddings", 1, "l2")
    nodes = [
        helper.make_node("Gather", ["table", "token_ids"], ["vectors"], axis=0),  # [K,77,C]
        helper.make_node("Equal", ["token_ids", "pad_id"], ["is_pad"]),
        helper.make_node("Equal", ["token_ids", "sot_id"], ["is_sot"]),
        helper.make_node("Equal", ["token_ids", "eot_id"], ["is_eot"]),
        helper.make_node("Or", ["is_pad", "is_sot"], ["is_pad_or_sot"]),
        helper.make_node("Or", ["is_pad_or_sot", "is_eot"], ["is_special"]),
        helper.make_node("Not", ["is_special"], ["is_word"]),
        helper.make_node("Cast", ["is_word"], ["word_mask"], to=TensorProto.FLOAT),  # [K,77]
        # next[:, i] = ids[:, i + 1] (0 past the end): the head token is the one whose next is the end.
        helper.make_node("Slice", ["token_ids", "one", "context", "axis_tokens"], ["ids_after"]),
        helper.make_node("Slice", ["token_ids", "zero", "one", "axis_tokens"], ["first_ids"]),
        helper.make_node("Mul", ["first_ids", "zero_i64"], ["zero_column"]),  # [K,1] of 0
        helper.make_node("Concat", ["ids_after", "zero_column"], ["next_ids"], axis=1),
        helper.make_node("Equal", ["next_ids", "eot_id"], ["before_eot"]),
        helper.make_node("Cast", ["before_eot"], ["head_mask"], to=TensorProto.FLOAT),
        # weight = word * (modifier + (1 - modifier) * head)
        helper.make_node("Mul", ["head_mask", "head_extra"], ["head_boost"]),
        helper.make_node("Add", ["head_boost", "modifier_weight"], ["token_weight"]),
        helper.make_node("Mul", ["token_weight", "word_mask"], ["weights"]),
        helper.make_node("Unsqueeze", ["weights", "axis_last"], ["weights3"]),  # [K,77,1]
        helper.make_node("Mul", ["vectors", "weights3"], ["weighted"]),
        helper.make_node("ReduceSum", ["weighted", "axis_tokens"], ["summed"], keepdims=0),  # [K,C]
    ] + norm_nodes
    inits = [
        numpy_helper.from_array(table, "table"),
        numpy_helper.from_array(np.array(PAD_ID, dtype=np.int64), "pad_id"),
        numpy_helper.from_array(np.array(SOT_ID, dtype=np.int64), "sot_id"),
        numpy_helper.from_array(np.array(EOT_ID, dtype=np.int64), "eot_id"),
        numpy_helper.from_array(np.array(0, dtype=np.int64), "zero_i64"),
        numpy_helper.from_array(np.array([0], dtype=np.int64), "zero"),
        numpy_helper.from_array(np.array([1], dtype=np.int64), "one"),
        numpy_helper.from_array(np.array([CONTEXT_LENGTH], dtype=np.int64), "context"),
        numpy_helper.from_array(np.array(LEXICAL_MODIFIER_WEIGHT, dtype=np.float32), "modifier_weight"),
        numpy_helper.from_array(np.array(1.0 - LEXICAL_MODIFIER_WEIGHT, dtype=np.float32), "head_extra"),
        numpy_helper.from_array(np.array([2], dtype=np.int64), "axis_last"),
        numpy_helper.from_array(np.array([1], dtype=np.int64), "axis_tokens"),
    ] + norm_inits
    graph = helper.make_graph(
        nodes,
        "text_encoder_lexical",
        [helper.make_tensor_value_info("token_ids", TensorProto.INT64, ["num_texts", CONTEXT_LENGTH])],
        [helper.make_tensor_value_info("embeddings", TensorProto.FLOAT, ["num_texts", channels])],
        inits,
    )
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                             producer_name="vln-ros make_test_models.py")


def point_goal_policy(seed, goal_dims=3, num_actions=NUM_ACTIONS):
    """A small recurrent policy with the DD-PPO contract.

    Inputs: depth f32 [1,H,W,1] (metres clipped to 0..10, divided by 10), pointgoal f32 [1,3]
    ([rho, cos(-phi), sin(-phi)]) or [1,2] ([rho, phi]), hidden_state f32 [1,L,D], prev_action i64
    [1,1], mask f32 [1,1] (0 on an episode's first step). Outputs: logits f32 [1,4], hidden_state_out
    f32 [1,L,D]. As in habitat-baselines, the hidden state and the previous action are multiplied by
    the mask, and the previous action is embedded as (prev + 1) * mask.
    """
    rng = np.random.default_rng(seed)
    height, width = POLICY_DEPTH_HW
    state = POLICY_LAYERS * POLICY_HIDDEN
    conv_w = rng.normal(0.0, 0.5, size=(8, 1, 4, 4)).astype(np.float32)
    conv_b = rng.normal(0.0, 0.1, size=(8,)).astype(np.float32)
    goal_w = rng.normal(0.0, 1.0, size=(goal_dims, 16)).astype(np.float32)
    action_table = rng.normal(0.0, 1.0, size=(num_actions + 1, 8)).astype(np.float32)
    x_w = rng.normal(0.0, 1.0 / np.sqrt(32), size=(32, state)).astype(np.float32)
    h_w = rng.normal(0.0, 1.2 / np.sqrt(state), size=(state, state)).astype(np.float32)
    h_b = rng.normal(0.0, 0.1, size=(state,)).astype(np.float32)
    out_w = rng.normal(0.0, 1.0 / np.sqrt(state), size=(state, num_actions)).astype(np.float32)
    out_b = rng.normal(0.0, 0.1, size=(num_actions,)).astype(np.float32)
    nodes = [
        # depth features
        helper.make_node("Transpose", ["depth"], ["depth_nchw"], perm=[0, 3, 1, 2]),
        helper.make_node("Conv", ["depth_nchw", "conv_w", "conv_b"], ["conv"], kernel_shape=[4, 4],
                         strides=[4, 4]),
        helper.make_node("Relu", ["conv"], ["conv_relu"]),
        helper.make_node("GlobalAveragePool", ["conv_relu"], ["pooled"]),
        helper.make_node("Flatten", ["pooled"], ["visual"], axis=1),  # [1,8]
        # goal
        helper.make_node("MatMul", ["pointgoal", "goal_w"], ["goal_features"]),  # [1,16]
        # previous action, embedded as (prev + 1) * mask
        helper.make_node("Cast", ["mask"], ["mask_i64"], to=TensorProto.INT64),
        helper.make_node("Add", ["prev_action", "one_i64"], ["prev_plus_one"]),
        helper.make_node("Mul", ["prev_plus_one", "mask_i64"], ["action_index"]),  # [1,1]
        helper.make_node("Gather", ["action_table", "action_index"], ["action_embedded"], axis=0),
        helper.make_node("Reshape", ["action_embedded", "shape_1_8"], ["action_features"]),  # [1,8]
        # recurrent state, reset by the mask
        helper.make_node("Reshape", ["mask", "shape_1_1_1"], ["mask3"]),
        helper.make_node("Mul", ["hidden_state", "mask3"], ["hidden_masked"]),
        helper.make_node("Reshape", ["hidden_masked", "shape_1_state"], ["hidden_flat"]),
        helper.make_node("Concat", ["visual", "goal_features", "action_features"], ["x"], axis=1),
        helper.make_node("MatMul", ["x", "x_w"], ["x_part"]),
        helper.make_node("MatMul", ["hidden_flat", "h_w"], ["h_part"]),
        helper.make_node("Add", ["x_part", "h_part"], ["pre_sum"]),
        helper.make_node("Add", ["pre_sum", "h_b"], ["pre"]),
        helper.make_node("Tanh", ["pre"], ["hidden_new_flat"]),
        helper.make_node("Reshape", ["hidden_new_flat", "shape_state"], ["hidden_state_out"]),
        helper.make_node("MatMul", ["hidden_new_flat", "out_w"], ["logits_pre"]),
        helper.make_node("Add", ["logits_pre", "out_b"], ["logits"]),
    ]
    inits = [
        numpy_helper.from_array(conv_w, "conv_w"),
        numpy_helper.from_array(conv_b, "conv_b"),
        numpy_helper.from_array(goal_w, "goal_w"),
        numpy_helper.from_array(action_table, "action_table"),
        numpy_helper.from_array(x_w, "x_w"),
        numpy_helper.from_array(h_w, "h_w"),
        numpy_helper.from_array(h_b, "h_b"),
        numpy_helper.from_array(out_w, "out_w"),
        numpy_helper.from_array(out_b, "out_b"),
        numpy_helper.from_array(np.array(1, dtype=np.int64), "one_i64"),
        numpy_helper.from_array(np.array([1, 8], dtype=np.int64), "shape_1_8"),
        numpy_helper.from_array(np.array([1, 1, 1], dtype=np.int64), "shape_1_1_1"),
        numpy_helper.from_array(np.array([1, state], dtype=np.int64), "shape_1_state"),
        numpy_helper.from_array(np.array([1, POLICY_LAYERS, POLICY_HIDDEN], dtype=np.int64),
                                "shape_state"),
    ]
    graph = helper.make_graph(
        nodes,
        "point_goal_policy",
        [
            helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, height, width, 1]),
            helper.make_tensor_value_info("pointgoal", TensorProto.FLOAT, [1, goal_dims]),
            helper.make_tensor_value_info("hidden_state", TensorProto.FLOAT,
                                          [1, POLICY_LAYERS, POLICY_HIDDEN]),
            helper.make_tensor_value_info("prev_action", TensorProto.INT64, [1, 1]),
            helper.make_tensor_value_info("mask", TensorProto.FLOAT, [1, 1]),
        ],
        [
            helper.make_tensor_value_info("logits", TensorProto.FLOAT, [1, num_actions]),
            helper.make_tensor_value_info("hidden_state_out", TensorProto.FLOAT,
                                          [1, POLICY_LAYERS, POLICY_HIDDEN]),
        ],
        inits,
    )
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                             producer_name="vln-ros make_test_models.py")


class GraphBuilder:
    """Small helper that names nodes and initialisers for the larger policy below."""

    def __init__(self, rng):
        self.rng = rng
        self.nodes = []
        self.inits = []
        self.count = 0

    def name(self, prefix):
        self.count += 1
        return f"{prefix}_{self.count}"

    def const(self, array, prefix="c"):
        name = self.name(prefix)
        self.inits.append(numpy_helper.from_array(np.asarray(array), name))
        return name

    def node(self, op, inputs, **attrs):
        out = self.name(op.lower())
        self.nodes.append(helper.make_node(op, inputs, [out], **attrs))
        return out

    def conv(self, x, cin, cout, k, stride=1):
        fan_in = cin * k * k
        w = self.const(self.rng.normal(0, np.sqrt(2.0 / fan_in), size=(cout, cin, k, k)).astype(np.float32), "w")
        return self.node("Conv", [x, w], kernel_shape=[k, k], strides=[stride, stride], pads=[k // 2] * 4)

    def group_norm(self, x, channels, groups):
        # GroupNorm as InstanceNormalization over [1, groups, -1], then a per-channel affine.
        shape = self.node("Shape", [x])
        grouped = self.node("Reshape", [x, self.const(np.array([1, groups, -1], dtype=np.int64))])
        normed = self.node("InstanceNormalization", [grouped, self.const(np.ones(groups, np.float32)),
                                                     self.const(np.zeros(groups, np.float32))], epsilon=1e-5)
        back = self.node("Reshape", [normed, shape])
        gamma = self.const(np.ones((1, channels, 1, 1), np.float32))
        beta = self.const(np.zeros((1, channels, 1, 1), np.float32))
        return self.node("Add", [self.node("Mul", [back, gamma]), beta])

    def relu(self, x):
        return self.node("Relu", [x])


def resnet50_point_goal_policy(seed):
    """A DD-PPO-sized policy (habitat-baselines' PointNavResNetNet shape, random weights), for timing.

    depth [1,256,256,1] -> avg-pool 2 -> ResNet-50 with GroupNorm, 32 base planes -> compression conv
    to 128 x 4 x 4 -> fc 2048 -> 512; goal [1,2] -> [rho, cos(-phi), sin(-phi)] -> 32; previous action
    embedding 32; 2-layer LSTM 512 (state [1,4,512] = h0, h1, c0, c1); logits [1,4].
    """
    rng = np.random.default_rng(seed)
    g = GraphBuilder(rng)
    size, hidden = 256, 512
    x = g.node("Transpose", ["depth"], perm=[0, 3, 1, 2])
    x = g.node("AveragePool", [x], kernel_shape=[2, 2], strides=[2, 2])
    base = 32
    x = g.relu(g.group_norm(g.conv(x, 1, base, 7, 2), base, base // 2))
    x = g.node("MaxPool", [x], kernel_shape=[3, 3], strides=[2, 2], pads=[1, 1, 1, 1])
    cin = base
    for planes, blocks, stride in ((base, 3, 1), (base * 2, 4, 2), (base * 4, 6, 2), (base * 8, 3, 2)):
        for b in range(blocks):
            s = stride if b == 0 else 1
            out = planes * 4
            y = g.relu(g.group_norm(g.conv(x, cin, planes, 1), planes, base // 2))
            y = g.relu(g.group_norm(g.conv(y, planes, planes, 3, s), planes, base // 2))
            y = g.group_norm(g.conv(y, planes, out, 1), out, base // 2)
            shortcut = x if (cin == out and s == 1) else g.group_norm(g.conv(x, cin, out, 1, s), out, base // 2)
            x = g.relu(g.node("Add", [y, shortcut]))
            cin = out
    x = g.relu(g.group_norm(g.conv(x, cin, 128, 3), 128, 1))  # [1,128,4,4]
    x = g.node("Flatten", [x], axis=1)
    fc_w = g.const(rng.normal(0, np.sqrt(2.0 / 2048), size=(2048, hidden)).astype(np.float32), "w")
    visual = g.relu(g.node("MatMul", [x, fc_w]))
    # goal: habitat's 2-D polar transform inside the graph
    rho = g.node("Slice", ["pointgoal", g.const(np.array([0], np.int64)), g.const(np.array([1], np.int64)),
                           g.const(np.array([1], np.int64))])
    phi = g.node("Slice", ["pointgoal", g.const(np.array([1], np.int64)), g.const(np.array([2], np.int64)),
                           g.const(np.array([1], np.int64))])
    neg_phi = g.node("Neg", [phi])
    goal3 = g.node("Concat", [rho, g.node("Cos", [neg_phi]), g.node("Sin", [neg_phi])], axis=1)
    goal = g.node("MatMul", [goal3, g.const(rng.normal(0, 0.5, size=(3, 32)).astype(np.float32), "w")])
    mask_i = g.node("Cast", ["mask"], to=TensorProto.INT64)
    index = g.node("Mul", [g.node("Add", ["prev_action", g.const(np.array(1, np.int64))]), mask_i])
    emb = g.node("Gather", [g.const(rng.normal(0, 1, size=(5, 32)).astype(np.float32), "w"), index], axis=0)
    emb = g.node("Reshape", [emb, g.const(np.array([1, 32], np.int64))])
    features = g.node("Concat", [visual, goal, emb], axis=1)  # [1,576]
    state = g.node("Mul", ["hidden_state", g.node("Reshape", ["mask", g.const(np.array([1, 1, 1], np.int64))])])
    state = g.node("Transpose", [state], perm=[1, 0, 2])  # [4,1,512]: h0, h1, c0, c1
    parts = []
    for layer in range(4):
        parts.append(g.node("Slice", [state, g.const(np.array([layer], np.int64)),
                                      g.const(np.array([layer + 1], np.int64)), g.const(np.array([0], np.int64))]))
    seq = g.node("Unsqueeze", [features, g.const(np.array([0], np.int64))])  # [1,1,576]
    new_h, new_c = [], []
    width = 576
    for layer in range(2):
        scale = 1.0 / np.sqrt(hidden)
        w = g.const(rng.uniform(-scale, scale, size=(1, 4 * hidden, width)).astype(np.float32), "w")
        r = g.const(rng.uniform(-scale, scale, size=(1, 4 * hidden, hidden)).astype(np.float32), "w")
        bias = g.const(rng.uniform(-scale, scale, size=(1, 8 * hidden)).astype(np.float32), "w")
        y, h, c = g.name("lstm_y"), g.name("lstm_h"), g.name("lstm_c")
        g.nodes.append(helper.make_node("LSTM", [seq, w, r, bias, "", parts[layer], parts[2 + layer]],
                                        [y, h, c], hidden_size=hidden))
        seq = g.node("Squeeze", [y, g.const(np.array([1], np.int64))])  # [1,1,512]
        new_h.append(h)
        new_c.append(c)
        width = hidden
    new_state = g.node("Concat", new_h + new_c, axis=0)  # [4,1,512]
    g.nodes.append(helper.make_node("Transpose", [new_state], ["hidden_state_out"], perm=[1, 0, 2]))
    out = g.node("Reshape", [seq, g.const(np.array([1, hidden], np.int64))])
    out_w = g.const(rng.normal(0, 0.01, size=(hidden, NUM_ACTIONS)).astype(np.float32), "w")
    g.nodes.append(helper.make_node("MatMul", [out, out_w], ["logits"]))
    graph = helper.make_graph(
        g.nodes,
        "point_goal_policy_resnet50",
        [
            helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, size, size, 1]),
            helper.make_tensor_value_info("pointgoal", TensorProto.FLOAT, [1, 2]),
            helper.make_tensor_value_info("hidden_state", TensorProto.FLOAT, [1, 4, hidden]),
            helper.make_tensor_value_info("prev_action", TensorProto.INT64, [1, 1]),
            helper.make_tensor_value_info("mask", TensorProto.FLOAT, [1, 1]),
        ],
        [
            helper.make_tensor_value_info("logits", TensorProto.FLOAT, [1, NUM_ACTIONS]),
            helper.make_tensor_value_info("hidden_state_out", TensorProto.FLOAT, [1, 4, hidden]),
        ],
        g.inits,
    )
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                             producer_name="vln-ros make_test_models.py")


def flat(array):
    return [float(x) for x in np.asarray(array, dtype=np.float64).ravel()]


def lseg_normalise(rgb_hwc_u8):
    """uint8 HWC RGB -> f32 [1,3,H,W] as LSeg: x/255, then (x - 0.5) / 0.5."""
    x = rgb_hwc_u8.astype(np.float32) / np.float32(255.0)
    x = (x - np.float32(0.5)) / np.float32(0.5)
    return np.transpose(x, (2, 0, 1))[None].astype(np.float32)


def habitat_depth(depth_m):
    """metres -> the policy input: clipped to 0..10, divided by 10, [1,H,W,1]."""
    return (np.clip(depth_m, 0.0, 10.0) / np.float32(10.0)).astype(np.float32)[None, :, :, None]


def goal_features(rho_m, phi_rad, goal_dims):
    if goal_dims == 2:
        return np.array([[rho_m, phi_rad]], dtype=np.float32)
    return np.array([[rho_m, np.cos(-phi_rad), np.sin(-phi_rad)]], dtype=np.float32)


def reference_outputs(out_dir, channels):
    import onnxruntime as ort

    def session(name):
        return ort.InferenceSession(os.path.join(out_dir, name), providers=["CPUExecutionProvider"])

    rng = np.random.default_rng(1234)
    ref = {"onnxruntime_version": ort.__version__, "channels": channels}

    # Visual encoder on a 24x40 RGB image (already at the encoder's input size: no resize).
    image_hw = (24, 40)
    rgb = rng.integers(0, 256, size=(image_hw[0], image_hw[1], 3), dtype=np.uint8)
    features = session("visual_encoder.onnx").run(None, {"image": lseg_normalise(rgb)})[0]
    ref["visual_encoder"] = {
        "rgb_height": image_hw[0], "rgb_width": image_hw[1],
        "rgb_hwc_u8": [int(v) for v in rgb.ravel()],
        "features_shape": list(features.shape), "features": flat(features),
    }

    # Text encoder on labels whose ids are fixed above.
    labels = list(REFERENCE_LABEL_IDS)
    ids = np.zeros((len(labels), CONTEXT_LENGTH), dtype=np.int64)
    for row, label in enumerate(labels):
        ids[row, :len(REFERENCE_LABEL_IDS[label])] = REFERENCE_LABEL_IDS[label]
    for name in ("text_encoder", "text_encoder_lexical"):
        embeddings = session(name + ".onnx").run(None, {"token_ids": ids})[0]
        ref[name] = {
            "labels": labels, "token_ids": [[int(v) for v in row] for row in ids],
            "embeddings_shape": list(embeddings.shape), "embeddings": flat(embeddings),
        }

    # Policy: one episode of 5 steps, the wrapper's view (metres, rho/phi) and the raw inputs fed.
    for name, goal_dims in (("point_goal_policy", 3), ("point_goal_policy_goal2", 2)):
        sess = session(name + ".onnx")
        hidden = np.zeros((1, POLICY_LAYERS, POLICY_HIDDEN), dtype=np.float32)
        prev_action = 0
        steps = []
        for step in range(5):
            depth_m = rng.uniform(0.0, 12.0, size=POLICY_DEPTH_HW).astype(np.float32)
            rho_m = float(rng.uniform(0.5, 5.0))
            phi_rad = float(rng.uniform(-np.pi, np.pi))
            mask = 0.0 if step == 0 else 1.0
            logits, hidden = sess.run(None, {
                "depth": habitat_depth(depth_m),
                "pointgoal": goal_features(rho_m, phi_rad, goal_dims),
                "hidden_state": hidden,
                "prev_action": np.array([[prev_action]], dtype=np.int64),
                "mask": np.array([[mask]], dtype=np.float32),
            })
            action = int(np.argmax(logits[0]))
            steps.append({
                "depth_m": flat(depth_m), "rho_m": rho_m, "phi_rad": phi_rad,
                "prev_action": prev_action, "mask": mask,
                "logits": flat(logits), "argmax_action": action, "hidden_out": flat(hidden),
            })
            prev_action = action
        ref[name] = {"depth_height": POLICY_DEPTH_HW[0], "depth_width": POLICY_DEPTH_HW[1],
                     "goal_dims": goal_dims, "layers": POLICY_LAYERS, "hidden": POLICY_HIDDEN,
                     "steps": steps}
    return ref


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join(here, "generated"), help="output folder")
    parser.add_argument("--channels", type=int, default=32,
                        help="feature / text-embedding dimension C of the default test encoders")
    parser.add_argument("--wordnet", default=WORDNET_DIR,
                        help="folder of the WordNet 3.0 database (Debian package wordnet-base)")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    c = args.channels
    files = {
        # The visual and text test encoders share C, so ground-truth and ONNX paths are interchangeable.
        "visual_encoder.onnx": visual_encoder(c, stride=4, seed=1),
        "text_encoder.onnx": text_encoder(c, seed=2),
        # C = 512 (as LSeg / CLIP ViT-B/32) for benchmarks.
        "visual_encoder_c512.onnx": visual_encoder(512, stride=8, seed=3),
        "text_encoder_c512.onnx": text_encoder(512, seed=4),
        # LSeg's exported contract: a fixed 480 x 480 input, 512 channels at H/2 (the DPT head's).
        "visual_encoder_lseg480.onnx": visual_encoder(512, stride=2, seed=10, fixed_size=(480, 480)),
        # The same geometry with known answers: colour words of text_encoder_c512 (PALETTE).
        "visual_encoder_palette480.onnx": palette_visual_encoder(
            clip_vocabulary(os.path.join(here, "clip", "bpe_simple_vocab_16e6.txt.gz")), text_seed=4,
            channels=512, size=(480, 480)),
        # CLIP-like similarities from WordNet (C = 64): for the LSeg-like semantics stand-in.
        "text_encoder_lexical.onnx": lexical_text_encoder(
            os.path.join(here, "clip", "bpe_simple_vocab_16e6.txt.gz"), args.wordnet),
        "point_goal_policy.onnx": point_goal_policy(seed=5, goal_dims=3),
        "point_goal_policy_goal2.onnx": point_goal_policy(seed=6, goal_dims=2),
        # DD-PPO-sized (ResNet-50 + 2-layer LSTM 512), random weights: for timing only.
        "point_goal_policy_resnet50.onnx": resnet50_point_goal_policy(seed=9),
        # Negative tests: a 1-channel image input, and a policy with 3 action logits; features
        # without the per-pixel normalisation (the contract holds, `vln models check` must see it).
        "wrong_visual_encoder.onnx": visual_encoder(c, stride=4, seed=7, in_channels=1),
        "unnormalised_visual_encoder.onnx": visual_encoder(c, stride=4, seed=12, normalised=False),
        "wrong_point_goal_policy.onnx": point_goal_policy(seed=8, num_actions=3),
    }
    for name, model in files.items():
        save(model, os.path.join(args.out, name))
    ref = reference_outputs(args.out, c)
    with open(os.path.join(args.out, "reference.json"), "w") as f:
        json.dump(ref, f)
    print(f"wrote {len(files)} models and reference.json to {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
