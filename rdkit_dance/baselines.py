"""Baselines the paper's tables compare against, run on the same music (SPEC section 6).

Three ways to make a dance that each remove one idea of Rhythm Dancer (paper section 2):

* :func:`graph_linear_dance` keeps the transition graph but drops the interpolation network:
  the key motions of a graph walk are decoded to poses, put on the beats, and the joints are
  linearly interpolated between them (what "tweening" without a learned motion space does).
* :func:`random_keys_dance` keeps the interpolation network but drops the graph: the key
  motions are drawn uniformly from the graph's nodes, so consecutive key motions need not be
  a transition any dancer made.
* :class:`CodeAR` drops the two-step structure altogether: a small causal transformer reads
  the music features and writes the whole code sequence left to right, the "one long
  sequence" paradigm (DanceRevolution, Bailando's GPT) the paper argues against (section 1).

All three return :class:`~rdkit_dance.motion.Dance` s like :func:`rdkit_dance.pipeline.generate`,
are deterministic by seed, and decode codes with the same tokenizer and
:func:`~rdkit_dance.pipeline.decode_codes` / :func:`~rdkit_dance.pipeline.feet_on_floor`, so the
only difference between rows of a table is the idea removed.

The AR baseline, in detail: one step per bottom code (15 Hz). The input at step ``i`` is::

    emb(bottom[i-1]) + emb(top[(i-1)//4]) + emb(i mod 4) + emb(position) + emb(genre)
      + W · music features of steps i-2 .. i+2   (onset strength, beat indicator, beat phase)

and two heads read the transformer's output ``h_i``: at the first step of a top slot
(``i % 4 == 0``) the top head picks ``top[i//4]``; at every step the bottom head picks
``bottom[i]`` from ``h_i + emb(top[i//4])``, so every bottom code knows the top code above it.
It is trained by teacher forcing on the train split's codes and sampled (temperature / top-k,
seeded) over the whole song with a sliding context.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from .motion import Dance
from .skeleton import FPS
from .errors import BaselineError

__all__ = ["key_pose", "interpolate_poses", "graph_linear_dance", "random_keys_dance",
           "music_step_features", "ARConfig", "CodeAR", "ARSequence", "ar_sequences",
           "train_ar_on_sequences", "train_ar", "load_ar", "sample_ar_codes", "ar_dance",
           "BaselineError", "N_MUSIC_FEATURES"]

TOP_RATE, BOTTOM_RATE = 16, 4
RATIO = TOP_RATE // BOTTOM_RATE
#: Music features per 15 Hz step: onset strength, beat indicator, sin and cos of beat phase.
N_MUSIC_FEATURES = 4
AR_KIND = "ar_baseline"
AR_FILE = "ar.pt"


# -- shared helpers ----------------------------------------------------------------------------

def _music(music: Any, max_duration: float | None = None) -> Any:
    """A :class:`rdkit_dance.audio.Music` from a file, samples or an existing Music."""
    from .audio import Music, load_music
    if isinstance(music, Music):
        return music
    return load_music(music, fps=FPS, max_duration=max_duration)


def _beats_and_frames(m: Any) -> tuple[int, np.ndarray]:
    """Frames of the dance and its key frames, exactly as :func:`pipeline.generate` takes them."""
    from .audio import AudioError
    from .pipeline import beat_key_frames
    n_frames = int(round(m.duration * FPS))
    frames = beat_key_frames(m.beat_frames, n_frames)
    if len(frames) < 2:
        raise AudioError(f"{m.path or 'audio'}: {len(frames)} usable beat(s) in "
                         f"{m.duration:.1f} s; a dance needs at least two beats")
    return n_frames, frames


def _as_bundle(bundle: Any) -> Any:
    from .pipeline import Bundle, load_bundle
    return bundle if isinstance(bundle, Bundle) else load_bundle(bundle)


def _finish(joints: np.ndarray, rigid: bool) -> np.ndarray:
    """Stage 4 of :func:`pipeline.generate` after decoding: rigid SMPL-24 bones (optional),
    then feet on the floor, so every row of a table gets the same post-processing."""
    from .pipeline import feet_on_floor, rigid_bones
    return feet_on_floor(rigid_bones(joints) if rigid else joints)


def _dance(joints: np.ndarray, m: Any, frames: np.ndarray, genre: str | None, seed: int,
           baseline: str, top: np.ndarray | None = None, bottom: np.ndarray | None = None,
           **meta: Any) -> Dance:
    return Dance(joints=joints, fps=FPS, music=str(m.path) if m.path else None,
                 beat_frames=m.beat_frames, key_frames=frames, top_codes=top,
                 bottom_codes=bottom, genre=genre, seed=seed,
                 name=f"{Path(m.path).stem if m.path else 'generated'}_{baseline}",
                 meta={"baseline": baseline, "tempo": float(m.tempo), **meta})


# -- (a) graph walk + linear interpolation -----------------------------------------------------

def key_pose(tokenizer: Any, key_motion: tuple[int, int]) -> np.ndarray:
    """The pose a key motion stands for: its bottom code decoded under its top code.

    A constant code sequence is decoded (:meth:`Tokenizer.decode_code`) and the third of the
    four frames of the middle bottom code is kept, away from the convolutions' edges.

    Returns
    -------
    np.ndarray [shape=(24, 3)], float32
        Root-relative joints, metres (root at the origin).
    """
    top, bottom = int(key_motion[0]), int(key_motion[1])
    frames = tokenizer.decode_code("bottom", bottom, context=top)  # ignored by 1 level
    return np.asarray(frames[len(frames) // 2], dtype=np.float32)


def interpolate_poses(key_frames: Sequence[int], poses: np.ndarray, n_frames: int) -> np.ndarray:
    """Joints linearly interpolated between poses placed on key frames.

    Parameters
    ----------
    key_frames : sequence of int [shape=(K,)]
        Strictly increasing frames, K >= 1.
    poses : np.ndarray [shape=(K, J, 3)]
        The pose on each key frame.
    n_frames : int
        Length of the result; before the first and after the last key frame the pose holds.

    Returns
    -------
    np.ndarray [shape=(n_frames, J, 3)], float32
        Every coordinate is piecewise linear in time (bones shrink mid-way: that is the point
        of this baseline, paper 2.3: in-betweens should stay in the learned motion space).
    """
    kf = np.asarray(key_frames, dtype=np.float64)
    p = np.asarray(poses, dtype=np.float64)
    if kf.ndim != 1 or len(kf) == 0 or p.shape[0] != len(kf):
        raise BaselineError(f"need one pose per key frame: {len(kf)} frames, {p.shape[0]} poses")
    if len(kf) > 1 and np.any(np.diff(kf) <= 0):
        raise BaselineError("key_frames must be strictly increasing")
    t = np.arange(int(n_frames), dtype=np.float64)
    flat = p.reshape(len(kf), -1)
    out = np.stack([np.interp(t, kf, flat[:, c]) for c in range(flat.shape[1])], axis=1)
    return out.reshape(len(t), *p.shape[1:]).astype(np.float32)


def graph_linear_dance(music: Any, bundle: Any = None, genre: str | None = None, seed: int = 0,
                       temperature: float = 1.0, no_repeat: bool = True,
                       max_duration: float | None = None, rigid: bool = True) -> Dance:
    """Baseline (a): graph walk on the music's beats, linear interpolation, no network.

    The walk is :func:`rdkit_dance.graph.walk` with the same arguments :func:`generate` uses;
    each key motion becomes a pose (:func:`key_pose`), the poses sit on the key frames, the
    joints are linearly interpolated (:func:`interpolate_poses`); the root holds at the origin
    horizontally. As in :func:`generate`, :func:`~rdkit_dance.pipeline.rigid_bones` restores
    the bone lengths (so linear in-betweens do not shrink the limbs; ``rigid=False`` keeps the
    raw interpolation) and :func:`~rdkit_dance.pipeline.feet_on_floor` puts the feet down.

    Parameters
    ----------
    music : str, Path, np.ndarray or Music
    bundle : Bundle or folder, optional
        Only its tokenizer and graph are used.
    genre : str, optional
        Restrict the walk to this genre's key motions.
    seed, temperature, no_repeat, rigid
        As in :func:`rdkit_dance.pipeline.generate`.

    Returns
    -------
    Dance
        60 fps, with ``beat_frames``, ``key_frames``; the key motions are in ``meta``.
    """
    from .graph import tokenizer_code_vectors, walk
    bundle = _as_bundle(bundle)
    m = _music(music, max_duration)
    n_frames, frames = _beats_and_frames(m)
    bundle.graph.check_genre(genre)
    path = walk(bundle.graph, len(frames), seed=seed, temperature=temperature, genre=genre,
                no_repeat=no_repeat, code_vectors=tokenizer_code_vectors(bundle.tokenizer))
    cache: dict[tuple[int, int], np.ndarray] = {}
    for node in path.nodes:
        if node not in cache:
            cache[node] = key_pose(bundle.tokenizer, node)
    poses = np.stack([cache[n] for n in path.nodes])
    rel = interpolate_poses(frames, poses, n_frames)
    rel[:, :, [0, 2]] -= rel[:, :1, [0, 2]]    # root at x = z = 0 (it is, up to rounding)
    joints = _finish(rel, rigid)
    return _dance(joints, m, frames, genre, seed, "graph_linear",
                  key_motions=[list(n) for n in path.nodes])


# -- (b) random key motions, trained interpolators -------------------------------------------

def random_keys_dance(music: Any, bundle: Any = None, genre: str | None = None, seed: int = 0,
                      interp_temperature: float = 0.0, no_repeat: bool = True,
                      max_duration: float | None = None, rigid: bool = True) -> Dance:
    """Baseline (b): key motions drawn uniformly from the graph's nodes (no transitions),
    then :func:`generate` with every beat pinned to them (the same interpolators, decoder
    and post-processing).

    Parameters
    ----------
    music : str, Path, np.ndarray or Music
    bundle : Bundle or folder, optional
    genre : str, optional
        Draw only from key motions seen in this genre, and use its style.
    seed : int
        Fixes the draw (and the interpolator's sampling when ``interp_temperature > 0``).
    interp_temperature : float
        0 = greedy interpolation (the paper's eq. 4), as in :func:`generate`.
    no_repeat : bool
        No key motion on two consecutive beats (as the walk's default).
    rigid : bool
        Rigid SMPL-24 bones after decoding, as :func:`generate`.

    Returns
    -------
    Dance
    """
    from .pipeline import generate
    bundle = _as_bundle(bundle)
    m = _music(music, max_duration)
    _, frames = _beats_and_frames(m)
    nodes = bundle.graph.nodes_in(genre)
    rng = np.random.default_rng(seed)
    idx = [int(rng.integers(len(nodes)))]
    for _ in range(len(frames) - 1):
        if no_repeat and len(nodes) > 1:
            j = int(rng.integers(len(nodes) - 1))     # uniform over the others
            idx.append(j + (j >= idx[-1]))
        else:
            idx.append(int(rng.integers(len(nodes))))
    keys = [nodes[i] for i in idx]
    # Every beat pinned: generate's walk has nothing left to choose, the rest is generate's.
    d = generate(m, genre=genre, seed=seed, pinned=dict(enumerate(keys)), bundle=bundle,
                 no_repeat=no_repeat, interp_temperature=interp_temperature, rigid=rigid)
    return d.replace(name=f"{Path(m.path).stem if m.path else 'generated'}_random_keys",
                     meta={"baseline": "random_keys", "tempo": float(m.tempo),
                           "key_motions": [list(k) for k in keys]})


# -- (c) autoregressive transformer over codes -------------------------------------------------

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


def _windowed(feats: np.ndarray, w: int) -> np.ndarray:
    """(n, F) -> (n, F*(2w+1)): the features of steps i-w..i+w side by side (edges held)."""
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
        """``'tiny'`` (CPU, a minute or two) or ``'paper'`` (the interpolator's paper size)."""
        presets = {
            "tiny": dict(n_layer=2, n_head=4, n_embd=64, context=64, steps=600, batch_size=32,
                         lr=1e-3),
            "paper": dict(n_layer=12, n_head=8, n_embd=512, context=240, steps=100_000,
                          batch_size=64, lr=3e-5),
        }
        if name not in presets:
            raise ValueError(f"unknown AR preset {name!r}; choose one of {sorted(presets)}")
        return cls(**{**presets[name], **overrides})

    @property
    def music_dim(self) -> int:
        return N_MUSIC_FEATURES * (2 * self.music_window + 1)


class _Block(nn.Module):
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
        self.emb_phase = nn.Embedding(RATIO, E)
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
        if genre is None:
            return len(self.config.genres)
        if genre not in self.config.genres:
            raise BaselineError(f"unknown genre {genre!r}; the AR baseline knows "
                                f"{list(self.config.genres)}")
        return self.config.genres.index(genre)

    def hidden(self, prev_bottom, prev_top, phase, music, genre):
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

    def bottom_logits(self, h, cur_top):
        return self.head_bottom(h + self.emb_cur_top(cur_top))

    def forward(self, prev_bottom, prev_top, cur_top, phase, music, genre):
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


class _Loss(nn.Module):
    def __init__(self, model: CodeAR) -> None:
        super().__init__()
        self.model = model

    def forward(self, batch: dict):
        return self.model.loss(batch)


@dataclass
class ARSequence:
    """One training dance for the AR baseline: its codes, music features and genre.

    ``top (ceil(n/4),)``, ``bottom (n,)`` int codes; ``music (n, 4)`` from
    :func:`music_step_features`; ``genre`` str or None.
    """

    top: np.ndarray
    bottom: np.ndarray
    music: np.ndarray
    genre: str | None = None
    name: str = "clip"


def ar_sequences(corpus_dir: str | Path, tokenizer: Any, split: str = "train") -> list[ARSequence]:
    """Encode a corpus split for the AR baseline: codes from ``tokenizer``, music features
    from :func:`rdkit_dance.audio.load_music` of each clip's music (read once per track)."""
    from .audio import load_music
    from .datasets import load_corpus
    corpus = load_corpus(corpus_dir)
    clips = [c for c in corpus.split(split) if c.music is not None]
    if not clips:
        raise BaselineError(f"{corpus_dir}: no {split!r} clip with music to train the AR "
                            "baseline on")
    dances = [c.load_dance(fps=FPS) for c in clips]
    codes = tokenizer.encode_many([d.joints for d in dances], names=[c.name for c in clips])
    music_cache: dict[str, Any] = {}
    out = []
    for c, (top, bottom) in zip(clips, codes):
        key = str(c.music)
        if key not in music_cache:
            music_cache[key] = load_music(c.music, fps=FPS)
        out.append(ARSequence(top, bottom, music_step_features(music_cache[key], len(bottom)),
                              c.genre, c.name))
    return out


def _ar_arrays(seq: ARSequence) -> dict[str, np.ndarray]:
    """Teacher-forcing inputs of one sequence (see the module docstring)."""
    n = len(seq.bottom)
    i = np.arange(n)
    top_of = np.asarray(seq.top, dtype=np.int64)
    prev_b = np.concatenate([[-1], seq.bottom[:-1]]).astype(np.int64)
    prev_t = np.where(i == 0, -1, top_of[np.maximum(i - 1, 0) // RATIO])
    return {"bottom": np.asarray(seq.bottom, dtype=np.int64), "prev_bottom": prev_b,
            "prev_top": prev_t.astype(np.int64), "cur_top": top_of[i // RATIO],
            "phase": (i % RATIO).astype(np.int64)}


def train_ar_on_sequences(sequences: Sequence[ARSequence], out_dir: str | Path,
                          config: ARConfig, seed: int = 0, resume: bool = True,
                          progress: bool = True, checkpoint_every: int = 200) -> tuple[Any, dict]:
    """Train the AR baseline on prepared sequences; writes ``out_dir/ar.pt``.

    Batches are windows of ``config.context`` steps at uniform starts, drawn from a generator
    seeded by ``(seed, step)`` (a resumed run sees the same data). Training is
    :func:`rdkit_dance.train.fit` (resumable ``train_state.pt``, progress bar).

    Returns
    -------
    model : CodeAR
        In eval mode on the CPU.
    metrics : dict
        ``history`` (loss curves), ``train_seconds``, ``steps``, ``n_sequences``,
        ``first_loss``/``last_loss`` (mean of the first and last logged entries).
    """
    from .checkpoint import save_checkpoint
    from .train import Stage, fit
    L = config.context
    usable = [s for s in sequences if len(s.bottom) >= L]
    if not usable:
        longest = max((len(s.bottom) for s in sequences), default=0)
        raise BaselineError(f"no training sequence has {L} bottom steps (the AR context); the "
                            f"longest has {longest}: use longer clips or a smaller context")
    for s in usable:
        if s.top.max(initial=0) >= config.k_top or s.bottom.max(initial=0) >= config.k_bottom:
            raise BaselineError(f"{s.name}: codes outside the codebooks "
                                f"({config.k_top}, {config.k_bottom})")
    arrays = []
    for s in usable:
        a = _ar_arrays(s)
        a["prev_bottom"] = np.where(a["prev_bottom"] < 0, config.k_bottom, a["prev_bottom"])
        a["prev_top"] = np.where(a["prev_top"] < 0, config.k_top, a["prev_top"])
        a["music"] = _windowed(s.music, config.music_window)
        arrays.append(a)
    genre_idx = np.array([config.genres.index(s.genre) if s.genre in config.genres
                          else len(config.genres) for s in usable])
    n_starts = np.array([len(s.bottom) - L + 1 for s in usable], dtype=np.float64)
    p = n_starts / n_starts.sum()
    torch.manual_seed(seed)
    model = CodeAR(config)

    def batch(step: int) -> dict:
        rng = np.random.default_rng([seed, 17, step])
        which = rng.choice(len(usable), size=config.batch_size, p=p)
        starts = (rng.random(config.batch_size) * n_starts[which]).astype(np.int64)
        out = {}
        for k in ("bottom", "prev_bottom", "prev_top", "cur_top", "phase", "music"):
            out[k] = torch.as_tensor(np.stack([arrays[w][k][s:s + L]
                                               for w, s in zip(which, starts)]))
        out["genre"] = torch.as_tensor(genre_idx[which])
        return out

    stage = Stage(name="ar", steps=config.steps, module=_Loss(model), batch=batch, lr=config.lr,
                  warmup=config.steps // 20)
    result = fit(model, [stage], out_dir, kind=AR_KIND, config=config, seed=seed,
                 resume=resume, checkpoint_every=checkpoint_every, progress=progress)
    model.cpu().eval()
    hist = result.history
    metrics = {"steps": result.step, "train_seconds": round(result.seconds, 2),
               "n_sequences": len(usable), "history": hist,
               "first_loss": hist[0]["loss"] if hist else None,
               "last_loss": hist[-1]["loss"] if hist else None}
    from . import __version__
    save_checkpoint(Path(out_dir) / AR_FILE, AR_KIND, config,
                    {"model": {k: v.detach().cpu() for k, v in model.state_dict().items()}},
                    {"rdkit_dance": __version__, "metrics": {k: v for k, v in metrics.items()
                                                             if k != "history"}})
    (Path(out_dir) / "metrics.json").write_text(json.dumps(metrics, indent=1))
    return model, metrics


def train_ar(data_dir: str | Path, tokenizer_dir: str | Path, out_dir: str | Path,
             preset: str = "tiny", seed: int = 0, steps: int | None = None,
             resume: bool = True, progress: bool = True, **overrides: Any) -> dict:
    """Train the AR baseline on a corpus folder's train split, coded by a trained tokenizer.

    Parameters
    ----------
    data_dir : path
        Corpus folder (``corpus.json``) whose train clips have music.
    tokenizer_dir : path
        The tokenizer whose codes the model writes (the full model's, for a fair row).
    out_dir : path
        Gets ``ar.pt``, ``metrics.json`` and the resumable ``train_state.pt``.
    preset : {'tiny', 'paper'}
    seed : int
    steps : int, optional
        Overrides the preset's step count.
    **overrides
        Other :class:`ARConfig` fields.

    Returns
    -------
    dict
        The metrics of :func:`train_ar_on_sequences`.
    """
    from .datasets import load_corpus
    from .vqvae import Tokenizer
    tok = Tokenizer.load(tokenizer_dir)
    if steps is not None:
        overrides["steps"] = int(steps)
    genres = tuple(sorted({c.genre for c in load_corpus(data_dir).train}))
    cfg = ARConfig.preset(preset, k_top=tok.k_top, k_bottom=tok.k_bottom, genres=genres,
                          **overrides)
    seqs = ar_sequences(data_dir, tok, "train")
    _, metrics = train_ar_on_sequences(seqs, out_dir, cfg, seed=seed, resume=resume,
                                       progress=progress)
    return metrics


def load_ar(path: str | Path) -> Any:
    """Read an AR baseline saved by :func:`train_ar` (a folder or its ``ar.pt``).

    Raises
    ------
    CheckpointError
        Missing or corrupt file, another kind, another version, or weights that do not fit.
    """
    from .checkpoint import CheckpointError, load_checkpoint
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
    if temperature <= 0:
        return int(logits.argmax())
    logits = logits / temperature
    if top_k is not None and top_k < logits.numel():
        kth = torch.topk(logits, top_k).values[-1]
        logits = torch.where(logits < kth, torch.full_like(logits, -math.inf), logits)
    return int(torch.multinomial(torch.softmax(logits, -1), 1, generator=gen))


def sample_ar_codes(model: Any, music_features: np.ndarray, genre: str | None = None,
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
    music = torch.as_tensor(_windowed(feats, c.music_window))[None]
    gi = torch.tensor([model.genre_index(genre)])
    gen = torch.Generator().manual_seed(int(seed))
    prev_b = np.full(n, c.k_bottom, dtype=np.int64)
    prev_t = np.full(n, c.k_top, dtype=np.int64)
    phase = np.arange(n) % RATIO
    top = np.zeros(-(-n // RATIO), dtype=np.int64)
    bottom = np.zeros(n, dtype=np.int64)
    model.eval()
    with torch.no_grad():
        for i in range(n):
            a = max(0, i - c.context + 1)
            h = model.hidden(torch.as_tensor(prev_b[None, a:i + 1]),
                             torch.as_tensor(prev_t[None, a:i + 1]),
                             torch.as_tensor(phase[None, a:i + 1]), music[:, a:i + 1], gi)[0, -1]
            if i % RATIO == 0:
                top[i // RATIO] = _pick(model.head_top(h), temperature, top_k, gen)
            cur = torch.tensor(top[i // RATIO])
            bottom[i] = _pick(model.bottom_logits(h, cur), temperature, top_k, gen)
            if i + 1 < n:
                prev_b[i + 1] = bottom[i]
                prev_t[i + 1] = top[i // RATIO]
    return top, bottom


def ar_dance(music: Any, model: Any, tokenizer: Any, genre: str | None = None, seed: int = 0,
             temperature: float = 1.0, top_k: int | None = None,
             max_duration: float | None = None, rigid: bool = True) -> Dance:
    """Baseline (c): the AR transformer's codes for a whole song, decoded.

    Parameters
    ----------
    music : str, Path, np.ndarray or Music
    model : CodeAR or folder
        :func:`load_ar` is called on a path.
    tokenizer : Tokenizer or folder
        The tokenizer the model was trained on.
    genre, seed, temperature, top_k
        See :func:`sample_ar_codes`.
    rigid : bool
        Rigid SMPL-24 bones after decoding, as :func:`generate`.

    Returns
    -------
    Dance
        ``beat_frames`` are the music's; there are no key frames (nothing is placed on beats:
        whatever alignment there is, the model learnt from the music features).
    """
    from .pipeline import decode_codes
    from .vqvae import Tokenizer
    if isinstance(model, (str, Path)):
        model = load_ar(model)
    if isinstance(tokenizer, (str, Path)):
        tokenizer = Tokenizer.load(tokenizer)
    if (tokenizer.k_top, tokenizer.k_bottom) != (model.config.k_top, model.config.k_bottom):
        raise BaselineError(f"the AR model writes codes for codebooks ({model.config.k_top}, "
                            f"{model.config.k_bottom}) but the tokenizer has "
                            f"({tokenizer.k_top}, {tokenizer.k_bottom})")
    m = _music(music, max_duration)
    n_frames = int(round(m.duration * FPS))
    if n_frames < TOP_RATE:
        raise BaselineError(f"{m.path or 'audio'}: {m.duration:.2f} s is too short to dance")
    n_steps = -(-n_frames // BOTTOM_RATE)
    top, bottom = sample_ar_codes(model, music_step_features(m, n_steps), genre=genre, seed=seed,
                                  temperature=temperature, top_k=top_k)
    joints = _finish(decode_codes(tokenizer, top, bottom, n_frames), rigid)
    return _dance(joints, m, None, genre, seed, "autoregressive", top, bottom,
                  temperature=float(temperature), top_k=top_k)
