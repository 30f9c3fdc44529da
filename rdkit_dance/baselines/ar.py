"""Baseline (c): an autoregressive transformer that writes a song's codes left to right.

The "one long sequence" paradigm (DanceRevolution, Bailando's GPT) the paper argues against
(section 1): no key motions, no graph, no interpolation; a small causal transformer reads the
music features and writes the whole code sequence. One step per bottom code (15 Hz). The
input at step ``i`` is::

    emb(bottom[i-1]) + emb(top[(i-1)//4]) + emb(i mod 4) + emb(position) + emb(genre)
      + W · music features of steps i-2 .. i+2   (onset strength, beat indicator, beat phase)

and two heads read the transformer's output ``h_i``: at the first step of a top slot
(``i % 4 == 0``) the top head picks ``top[i//4]``; at every step the bottom head picks
``bottom[i]`` from ``h_i + emb(top[i//4])``, so every bottom code knows the top code above it.
It is trained by teacher forcing on the train split's codes and sampled (temperature / top-k,
seeded) over the whole song with a sliding context.

Here: :func:`music_step_features`, :class:`ARConfig` and its :data:`PRESETS`,
:class:`CodeAR`, :func:`load_ar`, :func:`sample_ar_codes`. Not here: the training
(:mod:`rdkit_dance.train.ar`) and the decoded dance (:func:`rdkit_dance.baselines.ar_dance`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from ..errors import BaselineError
from ..presets import pick_preset
from ..skeleton import BOTTOM_RATE, CODE_RATIO, FPS

__all__ = ["N_MUSIC_FEATURES", "music_step_features", "window_features", "ARConfig", "PRESETS",
           "CodeAR", "load_ar", "sample_ar_codes", "AR_KIND", "AR_FILE"]

#: Music features per 15 Hz step: onset strength, beat indicator, sin and cos of beat phase.
N_MUSIC_FEATURES = 4
#: The ``kind`` of an AR checkpoint, and its file name inside a model folder.
AR_KIND = "ar_baseline"
AR_FILE = "ar.pt"


def music_step_features(music: Any, n_steps: int, fps: float = FPS) -> np.ndarray:
    """Music features at the bottom-code rate (one step per 4 frames, 15 Hz at 60 fps).

    Parameters
    ----------
    music : rdkit_dance.audio.Music
        Its ``onset_env`` / ``onset_times`` and ``beat_frames`` (at ``fps``) are used.
    n_steps : int
        Steps to return; step ``i`` covers frames ``4i .. 4i+3``.

    Returns
    -------
    np.ndarray [shape=(n_steps, 4)], float32
        Onset strength at the step's centre divided by the song's maximum (loudness-free);
        1 if a music beat falls in the step's frames, else 0; ``sin`` and ``cos`` of the beat
        phase (0 on a beat, rising to 1 at the next; extrapolated with the median beat period
        before the first and after the last beat).
    """
    n_steps = int(n_steps)
    centre = (BOTTOM_RATE * np.arange(n_steps) + BOTTOM_RATE / 2) / fps       # seconds
    env = np.asarray(music.onset_env, dtype=np.float64)
    times = np.asarray(music.onset_times, dtype=np.float64)
    onset = np.interp(centre, times, env) if len(env) else np.zeros(n_steps)
    onset = onset / max(float(env.max()) if len(env) else 0.0, 1e-8)
    beats = np.unique(np.asarray(music.beat_frames, dtype=np.int64))
    indicator = np.zeros(n_steps)
    slot = beats // BOTTOM_RATE
    indicator[slot[(slot >= 0) & (slot < n_steps)]] = 1.0
    f = centre * fps
    if len(beats) >= 2:
        period = float(np.median(np.diff(beats)))
        ext = np.concatenate([[beats[0] - period * k for k in range(64, 0, -1)], beats,
                              [beats[-1] + period * k for k in range(1, 64)]])
        ext = np.concatenate([ext, [ext[-1] + period * (n_steps * BOTTOM_RATE / period + 1)]])
        k = np.clip(np.searchsorted(ext, f, side="right") - 1, 0, len(ext) - 2)
        phase = (f - ext[k]) / np.maximum(ext[k + 1] - ext[k], 1e-8)
        phase = np.clip(phase, 0.0, 1.0)
    else:
        phase = np.zeros(n_steps)
    return np.stack([onset, indicator, np.sin(2 * np.pi * phase), np.cos(2 * np.pi * phase)],
                    axis=1).astype(np.float32)


def window_features(feats: np.ndarray, w: int) -> np.ndarray:
    """The features of steps ``i - w .. i + w`` side by side (edges held): what step i reads.

    Parameters
    ----------
    feats : np.ndarray [shape=(n, F)]
        Per-step features (:func:`music_step_features`).
    w : int
        Steps on each side (:attr:`ARConfig.music_window`).

    Returns
    -------
    np.ndarray [shape=(n, F * (2w + 1))]
    """
    n = len(feats)
    idx = np.clip(np.arange(n)[:, None] + np.arange(-w, w + 1)[None], 0, n - 1)
    return feats[idx].reshape(n, -1)


@dataclass(frozen=True)
class ARConfig:
    """Size and training of the autoregressive baseline; stored in its checkpoint.

    Attributes
    ----------
    k_top, k_bottom : int
        Codebook sizes of the tokenizer whose codes it writes.
    genres : tuple of str
        Genres it can be told (a learned "any genre" entry is added).
    n_layer, n_head, n_embd : int
        Transformer depth, heads, channels (``tiny``: the same size as the tiny interpolators).
    dropout : float
    context : int
        Bottom steps (15 Hz) the model attends over; 64 steps = 4.3 s.
    music_window : int
        Music features of steps ``i - w .. i + w`` feed step ``i`` (a little look-ahead, as
        music-conditioned dance models have).
    steps, batch_size, lr : int, int, float
        Adam steps, windows per step, learning rate.
    """

    k_top: int = 32
    k_bottom: int = 64
    genres: tuple[str, ...] = ()
    n_layer: int = 2
    n_head: int = 4
    n_embd: int = 64
    dropout: float = 0.1
    context: int = 64
    music_window: int = 2
    steps: int = 600
    batch_size: int = 32
    lr: float = 1e-3

    def __post_init__(self) -> None:
        if self.n_embd % self.n_head:
            raise ValueError(f"ARConfig: n_embd={self.n_embd} is not divisible by "
                             f"n_head={self.n_head}")
        for f in ("k_top", "k_bottom", "n_layer", "context", "steps", "batch_size"):
            if getattr(self, f) < 1:
                raise ValueError(f"ARConfig.{f} must be positive, got {getattr(self, f)}")
        if self.music_window < 0:
            raise ValueError(f"ARConfig.music_window must be >= 0, got {self.music_window}")

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> "ARConfig":
        """A named preset from :data:`PRESETS` (``'tiny'`` or ``'paper'``) with ``overrides``
        (the codebook sizes and genres come from the tokenizer and the corpus).

        Raises
        ------
        ValueError
            Unknown preset, unknown field, or field values the config refuses.
        """
        return pick_preset(PRESETS, name, overrides, "AR")

    @property
    def music_dim(self) -> int:
        """Music inputs per step: :data:`N_MUSIC_FEATURES` for each of ``2w + 1`` steps."""
        return N_MUSIC_FEATURES * (2 * self.music_window + 1)


#: Named AR configs.
PRESETS: dict[str, ARConfig] = {
    # The tiny interpolators' size; 600 steps on windows of 64 bottom steps (4.3 s) train in
    # about a minute on 2 CPU cores (65 s for the tables' row, docs/results.md).
    "tiny": ARConfig(n_layer=2, n_head=4, n_embd=64, context=64, steps=600, batch_size=32,
                     lr=1e-3),
    # The paper-size interpolator's shape (12 layers, 512 channels, lr 3e-5), with 16 s of
    # context: a fair "one long sequence" rival at GPU scale.
    "paper": ARConfig(n_layer=12, n_head=8, n_embd=512, context=240, steps=100_000,
                      batch_size=64, lr=3e-5),
}


class _Block(nn.Module):
    """Pre-norm causal self-attention and a 4x MLP (PyTorch's fused attention)."""

    def __init__(self, c: ARConfig) -> None:
        super().__init__()
        self.ln1, self.ln2 = nn.LayerNorm(c.n_embd), nn.LayerNorm(c.n_embd)
        self.qkv = nn.Linear(c.n_embd, 3 * c.n_embd)
        self.proj = nn.Linear(c.n_embd, c.n_embd)
        self.mlp = nn.Sequential(nn.Linear(c.n_embd, 4 * c.n_embd), nn.GELU(),
                                 nn.Linear(4 * c.n_embd, c.n_embd), nn.Dropout(c.dropout))
        self.n_head, self.dropout = c.n_head, c.dropout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, L, C = x.shape
        q, k, v = self.qkv(self.ln1(x)).split(C, dim=2)
        q, k, v = (t.view(B, L, self.n_head, C // self.n_head).transpose(1, 2)
                   for t in (q, k, v))
        y = F.scaled_dot_product_attention(q, k, v, is_causal=True,
                                           dropout_p=self.dropout if self.training else 0.0)
        x = x + self.proj(y.transpose(1, 2).reshape(B, L, C))
        return x + self.mlp(self.ln2(x))


class CodeAR(nn.Module):
    """Causal transformer over bottom-code steps with a top head and a bottom head.

    ``forward(prev_bottom, prev_top, cur_top, phase, music, genre)`` with ``(B, L)`` long
    tensors (``prev_*`` use index K as "nothing before"), music ``(B, L, music_dim)`` and
    genre ``(B,)`` returns top logits ``(B, L, k_top)`` and bottom logits
    ``(B, L, k_bottom)``; the bottom logits at step i read ``cur_top[i]`` (teacher
    forcing in training, the just-sampled top code when sampling).
    """

    def __init__(self, config: ARConfig) -> None:
        super().__init__()
        c = self.config = config
        E = c.n_embd
        self.emb_bottom = nn.Embedding(c.k_bottom + 1, E)
        self.emb_top = nn.Embedding(c.k_top + 1, E)
        self.emb_phase = nn.Embedding(CODE_RATIO, E)
        self.emb_pos = nn.Embedding(c.context, E)
        self.emb_genre = nn.Embedding(len(c.genres) + 1, E)
        self.music = nn.Linear(c.music_dim, E)
        self.drop = nn.Dropout(c.dropout)
        self.blocks = nn.ModuleList(_Block(c) for _ in range(c.n_layer))
        self.ln_f = nn.LayerNorm(E)
        self.head_top = nn.Linear(E, c.k_top)
        self.emb_cur_top = nn.Embedding(c.k_top, E)
        self.head_bottom = nn.Sequential(nn.LayerNorm(E), nn.Linear(E, c.k_bottom))
        self.apply(self._init)

    @staticmethod
    def _init(m: nn.Module) -> None:
        if isinstance(m, (nn.Linear, nn.Embedding)):
            nn.init.normal_(m.weight, std=0.02)
        if isinstance(m, nn.Linear) and m.bias is not None:
            nn.init.zeros_(m.bias)

    def genre_index(self, genre: str | None) -> int:
        """Row of the genre embedding: the genre's index, or the "any genre" entry for None.

        Raises
        ------
        BaselineError
            A genre the model was not trained with.
        """
        if genre is None:
            return len(self.config.genres)
        if genre not in self.config.genres:
            raise BaselineError(f"unknown genre {genre!r}; the AR baseline knows "
                                f"{list(self.config.genres)}")
        return self.config.genres.index(genre)

    def hidden(self, prev_bottom: torch.Tensor, prev_top: torch.Tensor, phase: torch.Tensor,
               music: torch.Tensor, genre: torch.Tensor) -> torch.Tensor:
        """The transformer's output ``h`` (B, L, n_embd) for ``L <= context`` steps (inputs as
        in :meth:`forward`, without ``cur_top``)."""
        L = prev_bottom.shape[1]
        if L > self.config.context:
            raise BaselineError(f"{L} steps is longer than the context "
                                f"({self.config.context})")
        pos = torch.arange(L, device=prev_bottom.device)
        x = (self.emb_bottom(prev_bottom) + self.emb_top(prev_top) + self.emb_phase(phase)
             + self.emb_pos(pos)[None] + self.emb_genre(genre)[:, None] + self.music(music))
        x = self.drop(x)
        for b in self.blocks:
            x = b(x)
        return self.ln_f(x)

    def bottom_logits(self, h: torch.Tensor, cur_top: torch.Tensor) -> torch.Tensor:
        """Bottom-code logits from ``h`` and the top code above each step."""
        return self.head_bottom(h + self.emb_cur_top(cur_top))

    def forward(self, prev_bottom: torch.Tensor, prev_top: torch.Tensor, cur_top: torch.Tensor,
                phase: torch.Tensor, music: torch.Tensor, genre: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(top logits (B, L, k_top), bottom logits (B, L, k_bottom))``."""
        h = self.hidden(prev_bottom, prev_top, phase, music, genre)
        return self.head_top(h), self.bottom_logits(h, cur_top)

    def loss(self, b: dict) -> tuple[torch.Tensor, dict]:
        """Cross entropy of every bottom code, plus of every top code at its slot's
        first step (the only step that picks it)."""
        lt, lb = self(b["prev_bottom"], b["prev_top"], b["cur_top"], b["phase"],
                      b["music"], b["genre"])
        loss_b = F.cross_entropy(lb.reshape(-1, lb.shape[-1]), b["bottom"].reshape(-1))
        first = b["phase"] == 0
        loss_t = F.cross_entropy(lt[first], b["cur_top"][first])
        return loss_b + loss_t, {"loss": loss_b + loss_t, "bottom_ce": loss_b,
                                 "top_ce": loss_t}


def load_ar(path: str | Path) -> CodeAR:
    """Read an AR baseline saved by :func:`rdkit_dance.train.ar.train_ar` (a folder or its
    ``ar.pt``).

    Raises
    ------
    CheckpointError
        Missing or corrupt file, another kind, another version, or weights that do not fit.
    """
    from ..checkpoint import CheckpointError, load_checkpoint
    path = Path(path)
    file = path / AR_FILE if path.is_dir() else path
    config, state, _ = load_checkpoint(file, AR_KIND, ARConfig)
    model = CodeAR(config)
    try:
        model.load_state_dict(state["model"])
    except (RuntimeError, KeyError) as exc:
        first = str(exc).strip().splitlines()[0]
        raise CheckpointError(f"{file}: weights do not fit its config ({first})") from None
    return model.eval()


def _pick(logits: Any, temperature: float, top_k: int | None, gen: Any) -> int:
    """One code: argmax, or a sample of ``softmax(logits / temperature)`` over the top k."""
    if temperature <= 0:
        return int(logits.argmax())
    logits = logits / temperature
    if top_k is not None and top_k < logits.numel():
        kth = torch.topk(logits, top_k).values[-1]
        logits = torch.where(logits < kth, torch.full_like(logits, -math.inf), logits)
    return int(torch.multinomial(torch.softmax(logits, -1), 1, generator=gen))


def sample_ar_codes(model: CodeAR, music_features: np.ndarray, genre: str | None = None,
                    seed: int = 0, temperature: float = 1.0,
                    top_k: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Write a whole song's codes left to right.

    Parameters
    ----------
    model : CodeAR
    music_features : np.ndarray [shape=(n_steps, 4)]
        :func:`music_step_features` of the song.
    genre : str, optional
    seed : int
        Seeds a private :class:`torch.Generator`: same seed, same codes (CPU).
    temperature : float
        0 is greedy argmax (an AR model decoded greedily tends to settle on one pose).
    top_k : int, optional
        Sample only among the k most likely codes.

    Returns
    -------
    top_codes : np.ndarray [shape=(ceil(n_steps / 4),)], int64
    bottom_codes : np.ndarray [shape=(n_steps,)], int64
    """
    c = model.config
    feats = np.asarray(music_features, dtype=np.float32)
    if feats.ndim != 2 or feats.shape[1] != N_MUSIC_FEATURES or len(feats) < 1:
        raise BaselineError(f"music_features must be (n_steps >= 1, {N_MUSIC_FEATURES}), "
                            f"got {feats.shape}")
    n = len(feats)
    music = torch.as_tensor(window_features(feats, c.music_window))[None]
    gi = torch.tensor([model.genre_index(genre)])
    gen = torch.Generator().manual_seed(int(seed))
    prev_b = np.full(n, c.k_bottom, dtype=np.int64)
    prev_t = np.full(n, c.k_top, dtype=np.int64)
    phase = np.arange(n) % CODE_RATIO
    top = np.zeros(-(-n // CODE_RATIO), dtype=np.int64)
    bottom = np.zeros(n, dtype=np.int64)
    model.eval()
    with torch.no_grad():
        for i in range(n):
            a = max(0, i - c.context + 1)
            h = model.hidden(torch.as_tensor(prev_b[None, a:i + 1]),
                             torch.as_tensor(prev_t[None, a:i + 1]),
                             torch.as_tensor(phase[None, a:i + 1]), music[:, a:i + 1], gi)[0, -1]
            if i % CODE_RATIO == 0:
                top[i // CODE_RATIO] = _pick(model.head_top(h), temperature, top_k, gen)
            cur = torch.tensor(top[i // CODE_RATIO])
            bottom[i] = _pick(model.bottom_logits(h, cur), temperature, top_k, gen)
            if i + 1 < n:
                prev_b[i + 1] = bottom[i]
                prev_t[i + 1] = top[i // CODE_RATIO]
    return top, bottom
