"""A tiny random-weight vision-language model pair, written in code with the `gguf` package.

The text model is a 2-layer `llama` (a SentencePiece vocabulary: every printable ASCII
character, the SentencePiece space, the 256 byte-fallback tokens and the prompt templates' word
pieces, plus a chat template);
the projector is a LLaVA-style CLIP encoder (`clip.projector_type = mlp`: patch embedding,
position embedding, pre-norm ViT blocks, then mm.0 -> GELU -> mm.2 into the text model's
embedding width), in the layout llama.cpp's mtmd loader (tools/mtmd/mtmd-model.cpp of the
llama.cpp that llama-cpp-python vendors) reads. Random weights: it proves the path, not accuracy.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: the output weight that makes '"' win wherever the grammar allows it: strings end at once, so
#: a grammar-constrained reply is short (the test stays fast); every other weight is random
QUOTE_BIAS = 20.0
#: a template that renders text parts and the media markers llama-cpp-python puts for images
CHAT_TEMPLATE = (
    "{{ bos_token }}{% for m in messages %}<|{{ m['role'] }}|>\n"
    "{% if m['content'] is string %}{{ m['content'] }}"
    "{% else %}{% for p in m['content'] %}{% if p['type'] == 'text' %}{{ p['text'] }}"
    "{% endif %}{% endfor %}{% endif %}\n{% endfor %}"
    "{% if add_generation_prompt %}<|assistant|>\n{% endif %}"
)


@dataclass(frozen=True)
class TinyVLM:
    """Sizes of the pair (defaults: 224 px images in 14 px patches = 256 image tokens)."""

    n_embd: int = 64
    n_layer: int = 2
    n_ff: int = 128
    n_head: int = 4
    n_ctx: int = 32768
    v_embd: int = 64
    v_layer: int = 2
    v_ff: int = 96
    v_head: int = 4
    image_size: int = 224
    patch: int = 14
    seed: int = 27

    @property
    def image_tokens(self) -> int:
        """Tokens one image becomes in the text model's context."""
        return (self.image_size // self.patch) ** 2


def _word_pieces(max_len: int = 8) -> list[str]:
    """Every prefix (up to `max_len` characters) of the words of the agents' prompt templates,
    as SentencePiece pieces: llama.cpp's SPM tokenizer merges characters pairwise through
    them, so a prompt costs about a token per word instead of one per character."""
    import re

    from appliance.agents.prompts import TEMPLATE_NAMES, load_template

    words = set()
    for name in TEMPLATE_NAMES:
        words.update(re.findall(r"[A-Za-z_]+", load_template(name).template))
    pieces = set()
    for word in words:
        for spaced in ("\u2581" + word, word):
            pieces.update(spaced[:n] for n in range(2, min(len(spaced), max_len) + 1))
    return sorted(pieces)


def vocabulary() -> tuple[list[str], list[float], list[int]]:
    """Tokens, scores and token types of the SentencePiece vocabulary: every printable ASCII
    character, the byte fallbacks, and the prompt templates' word pieces (longer ones score
    higher, so merges prefer them)."""
    import gguf

    tt = gguf.TokenType
    tokens = ["<unk>", "<s>", "</s>"]
    types = [tt.UNKNOWN, tt.CONTROL, tt.CONTROL]
    tokens += [f"<0x{b:02X}>" for b in range(256)]
    types += [tt.BYTE] * 256
    tokens += ["\u2581"] + [chr(c) for c in range(33, 127)]
    types += [tt.NORMAL] * 95
    scores = [0.0] * len(tokens)
    pieces = [w for w in _word_pieces() if w not in set(tokens)]
    tokens += pieces
    types += [tt.NORMAL] * len(pieces)
    scores += [float(len(w)) for w in pieces]
    return tokens, scores, [int(t) for t in types]


def _w(rng: np.random.Generator, *shape: int, scale: float = 0.05) -> np.ndarray:
    return (rng.standard_normal(shape) * scale).astype(np.float32)


def write_text_model(path: Path, size: TinyVLM = TinyVLM()) -> Path:
    """The tiny `llama` text model GGUF."""
    import gguf

    rng = np.random.default_rng(size.seed)
    tokens, scores, types = vocabulary()
    w = gguf.GGUFWriter(str(path), "llama")
    w.add_name("framewright tiny random VLM (text)")
    w.add_context_length(size.n_ctx)
    w.add_embedding_length(size.n_embd)
    w.add_block_count(size.n_layer)
    w.add_feed_forward_length(size.n_ff)
    w.add_head_count(size.n_head)
    w.add_head_count_kv(size.n_head)
    w.add_layer_norm_rms_eps(1e-5)
    w.add_rope_dimension_count(size.n_embd // size.n_head)
    w.add_vocab_size(len(tokens))
    w.add_file_type(gguf.LlamaFileType.ALL_F32)
    w.add_tokenizer_model("llama")
    w.add_token_list(tokens)
    w.add_token_scores(scores)
    w.add_token_types(types)
    w.add_bos_token_id(1)
    w.add_eos_token_id(2)
    w.add_unk_token_id(0)
    w.add_add_bos_token(True)
    w.add_add_eos_token(False)
    w.add_chat_template(CHAT_TEMPLATE)
    d, f, v = size.n_embd, size.n_ff, len(tokens)
    embd = _w(rng, v, d, scale=0.5)
    embd[:, 0] = 1.0  # one direction every token carries...
    out = _w(rng, v, d, scale=0.5)
    out[tokens.index('"'), 0] = QUOTE_BIAS  # ...makes '"' the likeliest token wherever allowed
    w.add_tensor("token_embd.weight", embd)
    w.add_tensor("output_norm.weight", np.ones(d, np.float32))
    w.add_tensor("output.weight", out)
    for i in range(size.n_layer):
        w.add_tensor(f"blk.{i}.attn_norm.weight", np.ones(d, np.float32))
        for name in ("attn_q", "attn_k", "attn_v", "attn_output"):
            w.add_tensor(f"blk.{i}.{name}.weight", _w(rng, d, d))
        w.add_tensor(f"blk.{i}.ffn_norm.weight", np.ones(d, np.float32))
        w.add_tensor(f"blk.{i}.ffn_gate.weight", _w(rng, f, d))
        w.add_tensor(f"blk.{i}.ffn_up.weight", _w(rng, f, d))
        w.add_tensor(f"blk.{i}.ffn_down.weight", _w(rng, d, f))
    _finish(w)
    return path


def write_projector(path: Path, size: TinyVLM = TinyVLM()) -> Path:
    """The tiny LLaVA-style projector GGUF (CLIP vision encoder + MLP into the text width)."""
    import gguf

    rng = np.random.default_rng(size.seed + 1)
    w = gguf.GGUFWriter(str(path), "clip")
    w.add_name("framewright tiny random VLM (projector)")
    w.add_bool("clip.has_vision_encoder", True)
    w.add_string("clip.projector_type", "mlp")
    w.add_bool("clip.use_gelu", True)
    w.add_uint32("clip.vision.image_size", size.image_size)
    w.add_uint32("clip.vision.patch_size", size.patch)
    w.add_uint32("clip.vision.embedding_length", size.v_embd)
    w.add_uint32("clip.vision.feed_forward_length", size.v_ff)
    w.add_uint32("clip.vision.projection_dim", size.n_embd)
    w.add_uint32("clip.vision.attention.head_count", size.v_head)
    w.add_float32("clip.vision.attention.layer_norm_epsilon", 1e-6)
    w.add_uint32("clip.vision.block_count", size.v_layer)
    w.add_array("clip.vision.image_mean", [0.5, 0.5, 0.5])
    w.add_array("clip.vision.image_std", [0.5, 0.5, 0.5])
    e, f, p = size.v_embd, size.v_ff, size.patch
    w.add_tensor("v.patch_embd.weight", _w(rng, e, 3, p, p))
    w.add_tensor("v.patch_embd.bias", np.zeros(e, np.float32))
    w.add_tensor("v.position_embd.weight", _w(rng, size.image_tokens, e))
    w.add_tensor("v.pre_ln.weight", np.ones(e, np.float32))
    w.add_tensor("v.pre_ln.bias", np.zeros(e, np.float32))
    for i in range(size.v_layer):
        for ln in ("ln1", "ln2"):
            w.add_tensor(f"v.blk.{i}.{ln}.weight", np.ones(e, np.float32))
            w.add_tensor(f"v.blk.{i}.{ln}.bias", np.zeros(e, np.float32))
        for name in ("attn_q", "attn_k", "attn_v", "attn_out"):
            w.add_tensor(f"v.blk.{i}.{name}.weight", _w(rng, e, e))
            w.add_tensor(f"v.blk.{i}.{name}.bias", np.zeros(e, np.float32))
        w.add_tensor(f"v.blk.{i}.ffn_up.weight", _w(rng, f, e))
        w.add_tensor(f"v.blk.{i}.ffn_up.bias", np.zeros(f, np.float32))
        w.add_tensor(f"v.blk.{i}.ffn_down.weight", _w(rng, e, f))
        w.add_tensor(f"v.blk.{i}.ffn_down.bias", np.zeros(e, np.float32))
    hidden = 2 * size.n_embd
    w.add_tensor("mm.0.weight", _w(rng, hidden, e))
    w.add_tensor("mm.0.bias", np.zeros(hidden, np.float32))
    w.add_tensor("mm.2.weight", _w(rng, size.n_embd, hidden))
    w.add_tensor("mm.2.bias", np.zeros(size.n_embd, np.float32))
    _finish(w)
    return path


def _finish(w) -> None:  # type: ignore[no-untyped-def]
    w.write_header_to_file()
    w.write_kv_data_to_file()
    w.write_tensors_to_file()
    w.close()


def write_pair(folder: Path, size: TinyVLM = TinyVLM()) -> tuple[Path, Path]:
    """Both files in `folder`: (text model, projector)."""
    folder.mkdir(parents=True, exist_ok=True)
    return (write_text_model(folder / "tiny-vlm.gguf", size),
            write_projector(folder / "tiny-vlm-mmproj.gguf", size))
