"""The style vector S: a small genre-classifying encoder over a motion clip (SPEC section 5).

The paper (section 2.3, citing its ref. [27]) conditions the pose interpolator on a 512-d
style vector produced by "a style-embedding network on a dance clip". We build the simplest
network that earns the name: 1-D temporal convolutions over root-relative joints and their
velocities, mean- and max-pooled over time, projected to ``dim`` channels (that projection is
S), then a linear classifier over genres. Training it to classify genre makes clips of one
genre land close together, so

* :meth:`StyleEncoder.style_for_genre` gives the mean S of that genre's training clips
  (computed once at the end of training and stored in the checkpoint), and
* :meth:`StyleEncoder.style_from_clip` gives S of any reference clip ("dance like this").

Held-out genre accuracy (per window and per whole clip) goes to ``metrics.json``.

Shapes: ``joints`` (T, 24, 3) metres at 60 fps; S (dim,) float32.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch import nn

from .checkpoint import CheckpointError, load_checkpoint, load_weights, save_checkpoint
from .motion import validate_joints
from .skeleton import FPS, NUM_JOINTS
from .errors import StyleError

__all__ = ["StyleConfig", "StyleEncoder", "StyleError", "train_style", "load_style",
           "style_features", "register_train_cli"]

CHECKPOINT_KIND = "style"
#: File names inside a style folder.
MODEL_FILE = "style.pt"
METRICS_FILE = "metrics.json"

#: Input channels per frame: 24 root-relative joints and their velocities, x/y/z each.
N_FEATURES = 2 * NUM_JOINTS * 3


@dataclass(frozen=True)
class StyleConfig:
    """Shape of the style encoder and how it is trained.

    Attributes
    ----------
    channels : tuple of int
        Widths of the 1-D convolutions; every layer after the first halves the time axis.
    kernel : int
        Temporal kernel size (frames), odd.
    dim : int
        Length D of the style vector S (the paper uses 512).
    window : int
        Training window, frames at 60 fps (the receptive field sees this much motion).
    dropout : float
        Dropout before the classifier.
    genres : tuple of str
        Class names, sorted; filled in from the corpus when training starts.
    steps, batch_size, lr : int, int, float
        Optimisation: AdamW steps, clips per step, learning rate.
    """

    channels: tuple[int, ...] = (64, 96, 128)
    kernel: int = 5
    dim: int = 64
    window: int = 120
    dropout: float = 0.1
    genres: tuple[str, ...] = ()
    steps: int = 400
    batch_size: int = 32
    lr: float = 2e-3

    def __post_init__(self) -> None:
        if not self.channels or any(int(c) <= 0 for c in self.channels):
            raise ValueError(f"StyleConfig.channels must be positive widths, got {self.channels}")
        if self.kernel < 1 or self.kernel % 2 == 0:
            raise ValueError(f"StyleConfig.kernel must be odd and >= 1, got {self.kernel}")
        if self.dim <= 0:
            raise ValueError(f"StyleConfig.dim must be positive, got {self.dim}")
        if self.window < self.min_frames:
            raise ValueError(f"StyleConfig.window={self.window} is shorter than the "
                             f"{self.min_frames} frames the convolutions need")
        if len(set(self.genres)) != len(self.genres):
            raise ValueError(f"StyleConfig.genres has duplicates: {self.genres}")

    @property
    def min_frames(self) -> int:
        """Fewest frames a clip needs: one output step after all the stride-2 layers."""
        return 2 ** (len(self.channels) - 1)

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> "StyleConfig":
        """A named preset: ``'tiny'`` (CPU, seconds) or ``'paper'`` (512-d S, GPU)."""
        presets = {
            "tiny": dict(channels=(64, 96, 128), kernel=5, dim=64, window=120, steps=400,
                         batch_size=32, lr=2e-3),
            # Paper: S is 512-d (section 3.1); the encoder itself is unspecified, so it is the
            # tiny one scaled up with a 4 s window.
            "paper": dict(channels=(256, 384, 512, 512), kernel=5, dim=512, window=240,
                          steps=20000, batch_size=64, lr=3e-4),
        }
        if name not in presets:
            raise ValueError(f"unknown style preset {name!r}; choose one of {sorted(presets)}")
        return cls(**{**presets[name], **overrides})


def style_features(joints: np.ndarray, fps: float = FPS) -> np.ndarray:
    """Per-frame input of the style encoder: root-relative joints and their velocities.

    Parameters
    ----------
    joints : np.ndarray [shape=(T, 24, 3)]
        Joint positions, metres.
    fps : float
        Frame rate of ``joints`` (velocities are in m/s).

    Returns
    -------
    np.ndarray [shape=(T, 144)], float32
        ``joints - root`` (72) then its time derivative (72; the first frame repeats the
        second). Root-relative so the same move anywhere on the floor looks the same
        (SPEC section 3); velocities because genre is as much about tempo and energy as pose.
    """
    joints = np.asarray(joints, dtype=np.float64)   # float64: velocities amplify rounding
    rel = joints - joints[:, :1]
    vel = np.zeros_like(rel)
    if len(rel) > 1:
        vel[1:] = (rel[1:] - rel[:-1]) * fps
        vel[0] = vel[1]
    return np.concatenate([rel.reshape(len(rel), -1), vel.reshape(len(rel), -1)],
                          axis=1).astype(np.float32)


class StyleEncoder(nn.Module):
    """Conv-pool encoder whose pre-classifier embedding is the style vector S.

    Parameters
    ----------
    config : StyleConfig
        Its ``genres`` fixes the classifier's outputs.
    """

    def __init__(self, config: StyleConfig) -> None:
        super().__init__()
        self.config = config
        layers: list[nn.Module] = []
        c_prev = N_FEATURES
        for i, c in enumerate(config.channels):
            layers += [nn.Conv1d(c_prev, c, config.kernel, stride=1 if i == 0 else 2,
                                 padding=config.kernel // 2),
                       nn.GroupNorm(1, c), nn.GELU()]
            c_prev = c
        self.conv = nn.Sequential(*layers)
        # Mean and max over time: mean says "what the body usually does", max catches the
        # genre's signature extremes (a popping hit, a breaking kick).
        self.proj = nn.Linear(2 * c_prev, config.dim)
        self.drop = nn.Dropout(config.dropout)
        self.head = nn.Linear(config.dim, max(1, len(config.genres)))
        # Dataset statistics and genre means live in buffers, so they travel in state_dict.
        self.register_buffer("feat_mean", torch.zeros(N_FEATURES))
        self.register_buffer("feat_std", torch.ones(N_FEATURES))
        self.register_buffer("genre_styles", torch.zeros(max(1, len(config.genres)), config.dim))

    # -- network ---------------------------------------------------------------------------
    def forward_embed(self, x: torch.Tensor) -> torch.Tensor:
        """S for a batch: ``x`` (B, T, 144) raw features -> (B, dim)."""
        x = (x - self.feat_mean) / self.feat_std
        h = self.conv(x.transpose(1, 2))
        return self.proj(torch.cat([h.mean(dim=2), h.amax(dim=2)], dim=1))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(S (B, dim), genre logits (B, G))`` for features ``x`` (B, T, 144)."""
        s = self.forward_embed(x)
        return s, self.head(self.drop(torch.nn.functional.gelu(s)))

    # -- the style vector --------------------------------------------------------------------
    @property
    def genres(self) -> tuple[str, ...]:
        return self.config.genres

    @property
    def dim(self) -> int:
        return self.config.dim

    @torch.no_grad()
    def embed(self, joints: np.ndarray, fps: float = FPS) -> np.ndarray:
        """The style vector S of a clip.

        Parameters
        ----------
        joints : np.ndarray [shape=(T, 24, 3)]
            Metres, at ``fps`` (60 expected; other rates change the velocity channels).
        fps : float

        Returns
        -------
        np.ndarray [shape=(dim,)], float32

        Raises
        ------
        StyleError
            If the clip is shorter than :attr:`StyleConfig.min_frames` or not valid joints.
        """
        try:
            joints = validate_joints(joints, name="style clip")
        except ValueError as exc:
            raise StyleError(str(exc)) from None
        if len(joints) < self.config.min_frames:
            raise StyleError(f"style clip has {len(joints)} frames; the encoder needs at least "
                             f"{self.config.min_frames}")
        was = self.training
        self.eval()
        x = torch.from_numpy(style_features(joints, fps))[None].to(self.feat_mean)
        s = self.forward_embed(x)[0]
        self.train(was)
        return s.cpu().numpy().astype(np.float32)

    def style_from_clip(self, joints: np.ndarray, fps: float = FPS) -> np.ndarray:
        """S of a reference clip ("dance like this"); same as :meth:`embed`."""
        return self.embed(joints, fps)

    def style_for_genre(self, genre: str) -> np.ndarray:
        """Mean S of the genre's training clips, stored at training time.

        Raises
        ------
        StyleError
            If ``genre`` is not one the encoder was trained on (the message lists them).
        """
        if genre not in self.config.genres:
            known = ", ".join(self.config.genres) or "(none: the encoder is untrained)"
            raise StyleError(f"unknown genre {genre!r}; this style encoder knows: {known}")
        return self.genre_styles[self.config.genres.index(genre)].cpu().numpy().astype(np.float32)

    @torch.no_grad()
    def classify(self, joints: np.ndarray, fps: float = FPS) -> str:
        """The most likely genre of a clip."""
        s = torch.from_numpy(self.embed(joints, fps))[None].to(self.feat_mean)
        return self.config.genres[int(self.head(torch.nn.functional.gelu(s)).argmax())]

    # -- files -----------------------------------------------------------------------------
    def save(self, path: str | Path, extra: dict | None = None) -> Path:
        """Write the encoder (weights, statistics, genre means) atomically.

        ``path`` is a file, or a folder that gets ``style.pt``.
        """
        path = Path(path)
        if path.suffix != ".pt":
            path = path / MODEL_FILE
        return save_checkpoint(path, CHECKPOINT_KIND, self.config,
                               {"model": self.state_dict()}, extra or {})

    @classmethod
    def load(cls, path: str | Path, map_location: str = "cpu") -> "StyleEncoder":
        """Read an encoder written by :meth:`save` (a ``.pt`` file or a folder holding
        ``style.pt``).

        Raises
        ------
        CheckpointError
            Missing, corrupt, another kind, or weights that do not fit the stored config.
        """
        path = Path(path)
        if path.is_dir():
            path = path / MODEL_FILE
        config, state, _ = load_checkpoint(path, CHECKPOINT_KIND, StyleConfig, map_location)
        return load_weights(cls(config), state, path)


def load_style(path: str | Path) -> StyleEncoder:
    """Shorthand for :meth:`StyleEncoder.load`."""
    return StyleEncoder.load(path)


# -- training -------------------------------------------------------------------------------

def _load_clips(data_dir: str | Path, min_frames: int) -> tuple[list, list]:
    """(train, test) lists of ``(name, genre, joints)`` from a corpus folder."""
    from .datasets import load_corpus
    corpus = load_corpus(data_dir)
    train, test = [], []
    for clip in corpus:
        d = clip.load_dance(fps=FPS)
        if d.num_joints != NUM_JOINTS:
            raise StyleError(f"{clip.dance}: {d.num_joints} joints, the style encoder needs "
                             f"SMPL-24 ({NUM_JOINTS})")
        if d.n_frames < min_frames:
            continue
        (test if clip.split == "test" else train).append((clip.name, clip.genre, d.joints))
    if not train:
        raise StyleError(f"{data_dir}: no training clip has the {min_frames} frames the "
                         "style window needs")
    return train, test


def _sample_windows(clips: Sequence, genres: Sequence[str], window: int, n: int,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` random windows, genres balanced (each pick chooses a genre, then a clip)."""
    by_genre: dict[str, list[int]] = {}
    for i, (_, g, _) in enumerate(clips):
        by_genre.setdefault(g, []).append(i)
    present = [g for g in genres if g in by_genre]
    xs, ys = [], []
    for _ in range(n):
        g = present[rng.integers(len(present))]
        _, _, joints = clips[by_genre[g][rng.integers(len(by_genre[g]))]]
        a = int(rng.integers(len(joints) - window + 1))
        xs.append(style_features(joints[a:a + window]))
        ys.append(genres.index(g))
    return np.stack(xs), np.asarray(ys, dtype=np.int64)


def _eval_windows(clips: Sequence, window: int) -> tuple[list[np.ndarray], list[str]]:
    """Non-overlapping windows of every clip, with their genres."""
    xs, gs = [], []
    for _, g, joints in clips:
        for a in range(0, len(joints) - window + 1, window):
            xs.append(style_features(joints[a:a + window]))
            gs.append(g)
    return xs, gs


@torch.no_grad()
def _accuracy(model: StyleEncoder, clips: Sequence) -> dict[str, float]:
    """Held-out genre accuracy per window and per whole clip (chance = 1 / n_genres)."""
    model.eval()
    out: dict[str, float] = {}
    xs, gs = _eval_windows(clips, model.config.window)
    if xs:
        _, logits = model(torch.from_numpy(np.stack(xs)))
        pred = [model.genres[i] for i in logits.argmax(1).tolist()]
        out["window_accuracy"] = float(np.mean([p == g for p, g in zip(pred, gs)]))
        out["n_windows"] = len(xs)
    if clips:
        out["clip_accuracy"] = float(np.mean([model.classify(j) == g for _, g, j in clips]))
        out["n_clips"] = len(clips)
    return out


class _StyleLoss(nn.Module):
    """Genre cross entropy as a module (what :func:`rdkit_dance.train.fit` steps)."""

    def __init__(self, model: StyleEncoder) -> None:
        super().__init__()
        self.model = model

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict]:
        _, logits = self.model(batch["x"])
        loss = nn.functional.cross_entropy(logits, batch["y"])
        acc = (logits.argmax(1) == batch["y"]).float().mean()
        return loss, {"loss": loss.detach(), "acc": acc.detach()}


def train_style(data_dir: str | Path, out_dir: str | Path, preset: str = "tiny", seed: int = 0,
                steps: int | None = None, resume: bool = True, progress: bool = True,
                checkpoint_every: int = 200, callback: Any = None,
                **overrides: Any) -> StyleEncoder:
    """Train the style encoder on a corpus folder to classify genre.

    Uses the shared loop :func:`rdkit_dance.train.fit` (progress bar, atomic resumable
    ``train_state.pt``, DDP under ``torchrun``).

    Parameters
    ----------
    data_dir : str or Path
        A corpus folder (``corpus.json``); clips with ``split == 'test'`` are held out.
    out_dir : str or Path
        Gets ``style.pt`` (the encoder), ``metrics.json`` and ``train_state.pt``.
    preset : {'tiny', 'paper'}
    seed : int
        Same seed, same corpus -> same weights (on CPU).
    steps : int, optional
        Overrides the preset's step count.
    resume : bool
        Continue from ``out_dir/train_state.pt`` if it is there (an error if it was written
        for another config).
    progress : bool
        Show a tqdm progress bar.
    callback : callable, optional
        ``callback(global_step, logs)`` after every step (see :func:`rdkit_dance.train.fit`).
    **overrides
        Any other :class:`StyleConfig` field.

    Returns
    -------
    StyleEncoder
        On the CPU in eval mode, with genre means filled in. ``metrics.json`` holds held-out
        ``window_accuracy`` and ``clip_accuracy``, ``chance`` and ``train_seconds``.
    """
    from .train import Stage, distributed_context, fit
    out_dir = Path(out_dir)
    if steps is not None:
        overrides["steps"] = steps
    base = StyleConfig.preset(preset, **overrides)
    train, test = _load_clips(data_dir, base.window)
    genres = tuple(sorted({g for _, g, _ in train}))
    if len(genres) < 2:
        raise StyleError(f"{data_dir}: the style encoder needs at least 2 genres among the "
                         f"training clips, found {list(genres)}")
    config = dataclasses.replace(base, genres=genres)
    torch.manual_seed(seed)
    model = StyleEncoder(config)
    feats = np.concatenate([style_features(j) for _, _, j in train])
    model.feat_mean.copy_(torch.from_numpy(feats.mean(0)))
    # Root channels are identically zero: floor the std so they stay zero, not NaN.
    model.feat_std.copy_(torch.from_numpy(np.maximum(feats.std(0), 1e-3)))

    def batch(step: int) -> dict:
        rng = np.random.default_rng([seed, step])
        x, y = _sample_windows(train, genres, config.window, config.batch_size, rng)
        return {"x": torch.from_numpy(x), "y": torch.from_numpy(y)}

    stage = Stage(name="genre", steps=config.steps, module=_StyleLoss(model), batch=batch,
                  lr=config.lr, weight_decay=0.0)
    result = fit(model, [stage], out_dir, kind="style", config=config, seed=seed,
                 resume=resume, checkpoint_every=checkpoint_every, progress=progress,
                 callback=callback)
    model.cpu().eval()
    with torch.no_grad():
        for gi, g in enumerate(genres):
            embs = [model.embed(j) for _, gg, j in train if gg == g]
            model.genre_styles[gi] = torch.from_numpy(np.mean(embs, axis=0))
    metrics = {"preset": preset, "seed": seed, "steps": config.steps, "genres": list(genres),
               "chance": 1.0 / len(genres), "n_train_clips": len(train),
               "n_test_clips": len(test), "train_seconds": round(result.seconds, 2),
               "heldout": _accuracy(model, test), "history": result.history}
    rank, _, _ = distributed_context()
    if rank == 0:
        model.save(out_dir / MODEL_FILE, extra={"metrics": {k: v for k, v in metrics.items()
                                                            if k != "history"}})
        tmp = out_dir / (METRICS_FILE + ".tmp")
        tmp.write_text(json.dumps(metrics, indent=1))
        tmp.replace(out_dir / METRICS_FILE)
    return model


# -- command line ---------------------------------------------------------------------------

def register_train_cli(train_subparsers: Any) -> None:
    """Add ``rdkit-dance train style`` to the ``train`` command's sub-parsers."""
    p = train_subparsers.add_parser("style", help="train the style encoder (genre classifier)")
    p.add_argument("--data", required=True, help="corpus folder (corpus.json)")
    p.add_argument("--out", required=True, help="output folder (style.pt, metrics.json)")
    p.add_argument("--preset", default="tiny", choices=["tiny", "paper"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=None, help="override the preset's steps")
    p.add_argument("--no-resume", action="store_true", help="ignore a saved training state")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    # Accepted (and unused) so `train style` and `train interpolator` take the same flags.
    p.add_argument("--tokenizer", default=None, help=argparse.SUPPRESS)
    p.set_defaults(func=_cli_train_style)


def _cli_train_style(args: Any) -> int:
    model = train_style(args.data, args.out, preset=args.preset, seed=args.seed,
                        steps=args.steps, resume=not args.no_resume, progress=not args.quiet)
    m = json.loads((Path(args.out) / METRICS_FILE).read_text())
    acc = m["heldout"].get("clip_accuracy")
    print(f"style encoder ({len(model.genres)} genres, S = {model.dim}-d) -> "
          f"{Path(args.out) / MODEL_FILE}; held-out clip accuracy "
          f"{'n/a' if acc is None else f'{acc:.2f}'} (chance {m['chance']:.2f})")
    return 0
