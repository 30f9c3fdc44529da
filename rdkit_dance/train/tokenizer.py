"""The tokenizer's training recipe (paper section 2.1): data windows, stages, evaluation.

:func:`train_tokenizer` is what ``rdkit-dance train tokenizer`` runs: a corpus folder in,
``tokenizer.pt`` + ``metrics.json`` out. It builds a fresh
:class:`~rdkit_dance.vqvae.MotionVQVAE` with :func:`tokenizer_stages` (stage 1 top, stage 2
bottom, each a :class:`~rdkit_dance.train.loop.Stage`), runs them through the shared
:func:`~rdkit_dance.train.loop.fit`, and scores the result with :func:`evaluate_tokenizer`.
:class:`MotionWindows` draws the training windows, a pure function of the step.

Not here: the network and its loss (:mod:`rdkit_dance.vqvae.network`), the loop
(:mod:`rdkit_dance.train.loop`), the command line (:mod:`rdkit_dance.cli.train`). torch and
the tokenizer are imported inside the functions, so importing this module is light.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..errors import CorpusError
from ..fileio import atomic_write
from ..skeleton import TOP_RATE
from .loop import Stage, distributed_context, fit

__all__ = ["MotionWindows", "tokenizer_stages", "evaluate_tokenizer", "train_tokenizer",
           "JOINT_GROUPS", "planned_steps", "validation_mpjpe"]

#: The SMPL-24 joints (``rdkit_dance.skeleton.JOINT_NAMES``) each reported error group averages:
#: the extremities are where a small tokenizer loses most (hands and feet were 8-11.5 cm on
#: real ballroom mocap against 6 cm overall), so they are reported on their own.
JOINT_GROUPS: dict[str, tuple[str, ...]] = {
    "torso": ("lhip", "rhip", "belly", "spine", "chest", "neck", "linshoulder",
              "rinshoulder", "head"),
    "arms": ("lshoulder", "rshoulder", "lelbow", "relbow"),
    "hands": ("lwrist", "rwrist", "lhand", "rhand"),
    "legs": ("lknee", "rknee"),
    "feet": ("lankle", "rankle", "ltoes", "rtoes"),
}


class MotionWindows:
    """Training windows of root-relative joints and root velocity from a corpus split.

    ``batcher(stage)(step)`` draws ``batch_size`` windows: a clip with probability
    proportional to its number of window starts, then a uniform start, from a generator
    seeded by ``(seed, stage, step)``: the batch of a step never depends on what ran before
    (what makes resume exact and N ranks equal one process, :func:`~rdkit_dance.train.fit`).

    Parameters
    ----------
    clips : sequence of Clip
        Corpus clips (:func:`rdkit_dance.datasets.load_corpus`); those shorter than
        ``window`` are skipped.
    window : int
        Frames per window (at ``fps``).
    batch_size : int
        Windows per batch.
    seed : int
    fps : int
        Frame rate the clips are loaded at (resampled if needed).
    augment : bool
        Turn each window about the vertical axis by a random angle and mirror it left/right
        with probability 1/2 (the same dance facing another way, or danced with the other
        foot): what makes a small corpus of real motion capture go further
        (``TokenizerConfig.augment``, docs/real-data.md). Off: batches are exactly as before.
    augment_turn : float
        With ``augment``, the turns are drawn uniformly within +-``augment_turn / 2``
        degrees; 360 (the default, batches as before this option) any angle, 0 none (the
        windows are only mirrored).
    val_fraction : float
        The last ``val_fraction`` of every clip (whole top codes, 16 frames; only where the
        rest still holds a window) is kept out of the windows and given by
        :meth:`validation` instead. Held out by time, so both partners of a take (whose
        clips cover the same seconds) have the same seconds held out. 0: every frame trains,
        batches exactly as before.

    Raises
    ------
    CorpusError
        No clip has ``window`` frames.
    """

    def __init__(self, clips: Sequence[Any], window: int, batch_size: int, seed: int,
                 fps: int, augment: bool = False, val_fraction: float = 0.0,
                 augment_turn: float = 360.0) -> None:
        import torch
        self.rel, self.vel = [], []
        self.val_rel, self.val_vel = [], []
        for c in clips:
            d = c.load_dance(fps=fps)
            rel, vel, _ = d.root_relative()
            if len(rel) < window:
                continue
            rel = torch.as_tensor(rel.reshape(len(rel), -1), dtype=torch.float32)
            vel = torch.as_tensor(vel, dtype=torch.float32)
            n_val = int(len(rel) * val_fraction) // TOP_RATE * TOP_RATE
            if n_val and len(rel) - n_val >= window:
                self.val_rel.append(rel[len(rel) - n_val:])
                self.val_vel.append(vel[len(rel) - n_val:])
                rel, vel = rel[:len(rel) - n_val], vel[:len(rel) - n_val]
            self.rel.append(rel)
            self.vel.append(vel)
        if not self.rel:
            raise CorpusError(f"no training clip has {window} frames or more (the window "
                              f"length); use longer clips or a preset with a shorter window")
        self.window, self.batch_size, self.seed = window, batch_size, seed
        self.augment = bool(augment)
        self.augment_turn = float(augment_turn)
        starts = np.array([len(r) - window + 1 for r in self.rel], dtype=np.float64)
        self.p = starts / starts.sum()
        self.n_starts = starts.astype(np.int64)

    @property
    def n_frames(self) -> int:
        """Training frames (validation frames excluded)."""
        return int(sum(len(r) for r in self.rel))

    def validation(self) -> list[tuple[Any, Any]]:
        """The held-out segments: ``[(rel (T, 3J) m, vel (T, 3) m/s), ...]``, T a multiple
        of 16; empty without ``val_fraction``."""
        return list(zip(self.val_rel, self.val_vel))

    def frames(self) -> tuple[np.ndarray, np.ndarray]:
        """Every frame of the kept clips: root-relative joints (N, 3J) metres and root
        velocity (N, 3) m/s, float32 (for the model's normalisation statistics)."""
        import torch
        return torch.cat(self.rel).numpy(), torch.cat(self.vel).numpy()

    def batcher(self, stage_id: int) -> Callable[[int], dict]:
        """``batch(step) -> {"rel": (B, window, 3J), "vel": (B, window, 3)}`` float32
        tensors for one training stage (``stage_id`` seeds it apart from the others)."""
        import torch

        def batch(step: int) -> dict:
            rng = np.random.default_rng([self.seed, stage_id, step])
            clip = rng.choice(len(self.rel), size=self.batch_size, p=self.p)
            start = (rng.random(self.batch_size) * self.n_starts[clip]).astype(np.int64)
            w = self.window
            rel = torch.stack([self.rel[c][s:s + w] for c, s in zip(clip, start)])
            vel = torch.stack([self.vel[c][s:s + w] for c, s in zip(clip, start)])
            if self.augment:  # drawn after the windows: without it, batches are unchanged
                angle = rng.uniform(0, 2 * np.pi, len(clip))
                if self.augment_turn < 360.0:  # the same draw, mapped into +-turn/2
                    angle = (angle / (2 * np.pi) - 0.5) * np.radians(self.augment_turn)
                rel, vel = _turn_and_mirror(rel, vel, angle, rng.random(len(clip)) < 0.5)
            return {"rel": rel, "vel": vel}
        return batch


def _turn_and_mirror(rel: Any, vel: Any, angle: np.ndarray, mirror: np.ndarray
                     ) -> tuple[Any, Any]:
    """Windows turned about y by ``angle`` (radians) after mirroring x -> -x with the left and
    right joints swapped where ``mirror``; rel (B, W, 3J) metres, vel (B, W, 3) m/s."""
    import torch

    from ..skeleton import LEFT_RIGHT_PAIRS
    B, W, D = rel.shape
    j = rel.reshape(B, W, D // 3, 3).clone()
    v = vel.clone()
    m = torch.from_numpy(mirror)
    if m.any():
        perm = list(range(D // 3))
        for a, b in LEFT_RIGHT_PAIRS:
            perm[a], perm[b] = b, a
        j[m] = j[m][:, :, perm]
        j[m, ..., 0] = -j[m, ..., 0]
        v[m, ..., 0] = -v[m, ..., 0]
    c = torch.from_numpy(np.cos(angle)).to(rel.dtype)[:, None, None]
    s = torch.from_numpy(np.sin(angle)).to(rel.dtype)[:, None, None]
    x, z = j[..., 0].clone(), j[..., 2].clone()
    j[..., 0], j[..., 2] = c * x + s * z, -s * x + c * z
    vx, vz = v[..., 0].clone(), v[..., 2].clone()
    v[..., 0], v[..., 2] = c[..., 0] * vx + s[..., 0] * vz, -s[..., 0] * vx + c[..., 0] * vz
    return j.reshape(B, W, D), v


def _stage_module(model: Any, stage: str) -> Any:
    import torch

    class StageLoss(torch.nn.Module):
        """One training stage of the tokenizer as a module (so DDP can wrap it)."""

        def __init__(self) -> None:
            super().__init__()
            self.model = model

        def forward(self, batch: dict):
            return self.model.loss(batch["rel"], batch["vel"], stage)

    return StageLoss()


def planned_steps(config: Any, n_frames: int) -> tuple[int, int]:
    """Steps of the two stages (top, bottom) for ``n_frames`` training frames.

    With ``config.epochs`` > 0 the work scales with the corpus: ``epochs`` passes over the
    frames in windows of ``config.window`` (``epochs * n_frames / (batch_size * window)``
    steps), at least ``min_steps`` and at most ``steps_top + steps_bottom``, split between
    the stages in the ratio of those two. Otherwise the fixed ``steps_top, steps_bottom``
    (a single-level model: ``(0, total)``).
    """
    cfg = config
    total = cfg.steps
    if cfg.epochs > 0:
        want = round(cfg.epochs * n_frames / (cfg.batch_size * cfg.window))
        total = int(min(cfg.steps, max(cfg.min_steps, want, cfg.levels)))
    if cfg.levels == 1:
        return 0, total
    if total == cfg.steps:
        return cfg.steps_top, cfg.steps_bottom
    top = min(max(1, round(total * cfg.steps_top / cfg.steps)), total - 1)
    return top, total - top


def validation_mpjpe(model: Any, segments: Sequence[tuple[Any, Any]], stage: str) -> float:
    """Mean per-joint position error (metres, root-relative, the 23 non-root joints) of one
    training stage's reconstruction of held-out segments: from the top codes alone after
    stage ``'top'``, from both after ``'bottom'`` (what early stopping watches)."""
    err, n = 0.0, 0
    for rel, vel in segments:
        _, logs = model.loss(rel[None], vel[None], stage)
        err += float(logs["mpjpe"]) * len(rel)
        n += len(rel)
    return err / max(1, n)


def tokenizer_stages(config: Any, clips: Sequence[Any], seed: int = 0) -> tuple[Any, list[Stage]]:
    """A fresh tokenizer model (statistics from ``clips``) and its training stages.

    Parameters
    ----------
    config : TokenizerConfig
    clips : sequence of Clip
        Training clips (any shorter than ``config.window`` are skipped).
    seed : int
        Seeds the weights and the batches.

    Returns
    -------
    model : MotionVQVAE
    stages : list of Stage
        ``top`` then ``bottom`` (only ``bottom`` for a single-level tokenizer); pass both to
        :func:`fit`. Their steps are :func:`planned_steps`; with ``config.val_fraction``
        each validates on the held-out tail of every clip (:func:`validation_mpjpe`) every
        ``val_every`` steps, ends on its best weights and stops after ``patience``
        validations without improvement.
    """
    import torch

    from ..vqvae import MotionVQVAE
    cfg = config
    data = MotionWindows(clips, cfg.window, cfg.batch_size, seed, cfg.fps,
                         augment=getattr(cfg, "augment", False),
                         val_fraction=getattr(cfg, "val_fraction", 0.0),
                         augment_turn=getattr(cfg, "augment_turn", 360.0))
    torch.manual_seed(seed)
    model = MotionVQVAE(cfg)
    model.set_statistics(*data.frames())
    segments = data.validation()
    stages = []
    names = ["top", "bottom"] if cfg.levels == 2 else ["bottom"]
    n_top, n_bottom = planned_steps(cfg, data.n_frames)
    n_detail = getattr(cfg, "detail_steps", 0) if getattr(cfg, "detail_layers", 0) else 0
    if n_detail:
        names.append("detail")   # the predictor of the details, on the finished codes
    for i, name in enumerate(names):
        n = {"top": n_top, "bottom": n_bottom, "detail": n_detail}[name]
        val = None
        if segments and name != "detail":
            def val(name: str = name) -> float:
                return validation_mpjpe(model, segments, name)
        stages.append(Stage(name=name, steps=n, module=_stage_module(model, name),
                            batch=data.batcher(i), lr=cfg.lr, grad_clip=cfg.grad_clip,
                            warmup=n // 20, schedule="cosine",
                            setup=lambda name=name: model.set_stage(name), validate=val,
                            validate_every=getattr(cfg, "val_every", 200),
                            patience=getattr(cfg, "patience", 0)))
    return model, stages


def evaluate_tokenizer(tokenizer: Any, clips: Sequence[Any]) -> dict:
    """Reconstruction errors of a tokenizer on some corpus clips.

    Returns
    -------
    dict
        ``mpjpe_m``: mean per-joint position error of the root-relative joints (the 23
        non-root joints), metres; ``root_velocity_error_mps``: mean Euclidean error of the
        velocity decoder's root velocity, m/s; ``joint_velocity_error_mps`` and
        ``joint_acceleration_error_mps2``: the same for the first and second time
        differences of the root-relative joints (what eq. 3's α and β terms train; m/s,
        m/s²); ``per_joint_m`` (24,) the MPJPE per joint; ``mpjpe_by_group_m`` {group: metres}
        the MPJPE of each of :data:`JOINT_GROUPS`. A tokenizer with details is scored on
        its whole reconstruction (ids and details, as :meth:`~rdkit_dance.vqvae.Tokenizer.
        reconstruct`); ``mpjpe_ids_only_m`` is then the MPJPE from the ids alone and, when
        the tokenizer fills in details itself (a table or a predictor,
        ``Tokenizer.detail_source``), ``mpjpe_filled_details_m`` from the ids and the
        details it fills in (how a generated code sequence is decoded).

    Raises
    ------
    CorpusError
        No clip is at least one top code (16 frames) long.
    """
    from ..motion import to_root_relative
    dances = [c.load_dance(fps=tokenizer.fps) for c in clips]
    dances = [d for d in dances if d.n_frames >= TOP_RATE]
    if not dances:
        raise CorpusError(f"no clip of {TOP_RATE} frames or more (one top code) to evaluate on")
    codes = tokenizer.encode_many([d.joints for d in dances], names=[d.name for d in dances],
                                  details=True)
    starts, lengths = [d.joints[0, 0] for d in dances], [d.n_frames for d in dances]
    recs = tokenizer.decode_many(codes, starts=starts, n_frames=lengths)
    err_j, err_v, err_d1, err_d2 = [], [], [], []
    fps = tokenizer.fps
    for d, (t, b, dc), rec in zip(dances, codes, recs):
        rel, vel, _ = to_root_relative(d.joints, d.fps)
        rel_hat = rec - rec[:, :1]
        err_j.append(np.linalg.norm(rel_hat - rel, axis=-1))
        d1 = np.diff(rel_hat - rel, axis=0) * fps
        err_d1.append(np.linalg.norm(d1, axis=-1)[:, 1:].ravel())
        err_d2.append(np.linalg.norm(np.diff(d1, axis=0) * fps, axis=-1)[:, 1:].ravel())
        v_hat = tokenizer.root_velocity(t, b, dc)[:d.n_frames]
        err_v.append(np.linalg.norm(v_hat - vel, axis=-1))
    ej = np.concatenate(err_j)
    from ..skeleton import JOINT_INDEX
    groups = {g: float(ej[:, [JOINT_INDEX[n] for n in names]].mean())
              for g, names in JOINT_GROUPS.items()}
    out = {"mpjpe_m": float(ej[:, 1:].mean()), "per_joint_m": ej.mean(0).round(5).tolist(),
           "mpjpe_by_group_m": groups,
           "root_velocity_error_mps": float(np.concatenate(err_v).mean()),
           "joint_velocity_error_mps": float(np.concatenate(err_d1).mean()),
           "joint_acceleration_error_mps2": float(np.concatenate(err_d2).mean())}
    if tokenizer.detail_layers:
        def mpjpe_of(decoded: list[tuple]) -> float:
            recs = tokenizer.decode_many(decoded, starts=starts, n_frames=lengths)
            errs = [np.linalg.norm((r - r[:, :1]) - to_root_relative(d.joints, d.fps)[0],
                                   axis=-1)[:, 1:] for d, r in zip(dances, recs)]
            return float(np.concatenate(errs).mean())
        out["mpjpe_ids_only_m"] = mpjpe_of([(t, b, dc[:, :0]) for t, b, dc in codes])
        if tokenizer.detail_source:
            out["mpjpe_filled_details_m"] = mpjpe_of([(t, b) for t, b, _ in codes])
    return out


def train_tokenizer(corpus_dir: str | Path, out_dir: str | Path, preset: str = "tiny",
                    seed: int = 0, steps: int | None = None, resume: bool = True,
                    checkpoint_every: int = 200, progress: bool = True,
                    callback: Callable[[int, dict], None] | None = None,
                    **overrides: Any) -> dict:
    """Train the VQ-VAE-2 tokenizer on a corpus folder (paper section 2.1; docs/tokenizer.md).

    Stage 1 trains the top part, stage 2 the bottom part with the top frozen. Writes
    ``out_dir/tokenizer.pt`` (load with :meth:`rdkit_dance.vqvae.Tokenizer.load`),
    ``out_dir/metrics.json`` and the resumable ``out_dir/train_state.pt``.

    Parameters
    ----------
    corpus_dir : path
        Corpus folder (``corpus.json``); trains on the ``train`` split, evaluates on
        ``test`` (or on ``train`` if there is no test split; ``eval_split`` says which).
    out_dir : path
    preset : {'tiny', 'mocap', 'paper'}
    seed : int
        Same seed, same tokenizer (bitwise on CPU with the same thread count).
    steps : int, optional
        Total steps over both stages, split in the preset's ratio (a single-level model
        trains all of them in its one stage); replaces a preset's corpus-scaled count
        (``epochs``, :func:`planned_steps`). A detail predictor's stage (``detail_steps``)
        comes on top, scaled by ``steps`` over the preset's steps (at least 1).
    resume : bool
        Continue from ``out_dir/train_state.pt`` if there is one.
    **overrides
        :class:`~rdkit_dance.vqvae.TokenizerConfig` fields, e.g. ``levels=1`` or
        ``alpha=0, beta=0`` (the paper's Table 2 ablations).

    Returns
    -------
    dict
        The metrics also written to ``metrics.json``: ``mpjpe_m`` (held-out, root-relative,
        metres), ``mpjpe_by_group_m``, ``train_mpjpe_m`` (the same on the training clips),
        ``root_velocity_error_mps``, ``top_usage`` / ``bottom_usage`` (fraction of
        codes used on the training clips, perplexity), ``test_top_usage`` /
        ``test_bottom_usage``, ``train_seconds``, ``history`` (loss curves), ``config``;
        with validation (``val_fraction``) also ``stages`` (per stage: steps run and
        planned, best step and validation MPJPE, whether it stopped early) and
        ``validation`` (every validation: step, stage, MPJPE in metres).

    Raises
    ------
    CorpusError
        No corpus at ``corpus_dir``, no ``train`` clips, none as long as the window, or no
        evaluation clip of one top code (16 frames); all checked before training starts.
    CheckpointError
        ``out_dir`` holds the training state of another config or a corrupt one (pass
        ``resume=False``), or the state cannot be written (a full disk).
    ResumableInterrupt
        Ctrl-C: the state was saved; calling again resumes (:func:`~rdkit_dance.train.fit`).
    ValueError
        An unknown preset or config field, or ``steps`` below the number of stages.
    """
    from ..datasets import load_corpus
    from ..vqvae import Tokenizer, TokenizerConfig

    cfg = TokenizerConfig.preset(preset, **overrides)
    if steps is not None:
        if steps < cfg.levels:
            raise ValueError(f"steps must be at least {cfg.levels}, got {steps}")
        top = round(steps * cfg.steps_top / cfg.steps)
        if cfg.levels == 2:
            top = min(max(1, top), steps - 1)
        # An explicit count is what runs: it replaces the corpus-scaled one (epochs); the
        # detail predictor's stage (if any) is scaled by the same factor.
        detail = cfg.detail_steps and max(1, round(cfg.detail_steps * steps / cfg.steps))
        cfg = dataclasses.replace(cfg, steps_top=top, steps_bottom=steps - top, epochs=0.0,
                                  detail_steps=detail)
    corpus = load_corpus(corpus_dir)
    train_clips = corpus.train
    if not train_clips:
        raise CorpusError(f"{corpus_dir}: the corpus has no clips in the 'train' split")
    eval_split = "test" if corpus.test else "train"
    eval_clips = corpus.test or train_clips
    # What the evaluation after training needs, checked before it (not after an hour).
    eval_dances = [c.load_dance(fps=cfg.fps) for c in eval_clips]
    if not any(d.n_frames >= TOP_RATE for d in eval_dances):
        longest = max(d.n_frames for d in eval_dances)
        raise CorpusError(f"{corpus_dir}: no '{eval_split}' clip has the {TOP_RATE} frames (one "
                          f"top code) the evaluation after training needs; the longest has "
                          f"{longest}: use longer {eval_split} clips")
    out_dir = Path(out_dir)
    rank, world, _ = distributed_context()

    model, stages = tokenizer_stages(cfg, train_clips, seed)
    result = fit(model, stages, out_dir, kind="tokenizer", config=cfg, seed=seed,
                 resume=resume, checkpoint_every=checkpoint_every, progress=progress,
                 callback=callback)
    tok = Tokenizer(model)
    metrics: dict[str, Any] = {"preset": preset, "levels": cfg.levels, "seed": seed,
                               "steps": (sum(v["steps"] for v in result.stages.values())
                                         if len(result.stages) == len(stages) else result.step),
                               "eval_split": eval_split,
                               "n_train_clips": len(train_clips), "n_eval_clips": len(eval_clips),
                               "world_size": world, "train_seconds": round(result.seconds, 2)}
    if rank != 0:  # rank 0 evaluates and writes; the others are done
        return metrics
    train_dances = [c.load_dance(fps=cfg.fps) for c in train_clips]
    train_joints = [d.joints for d in train_dances if d.n_frames >= TOP_RATE]
    tok.set_bottom_context(train_joints)
    if getattr(cfg, "detail_lookup", False) and cfg.detail_layers:
        tok.set_detail_table(train_joints)   # generated codes take the training details
    metrics.update(evaluate_tokenizer(tok, eval_clips))
    # Training-clip error beside the held-out one: the gap is the overfitting.
    metrics["train_mpjpe_m"] = evaluate_tokenizer(tok, train_clips)["mpjpe_m"]
    if result.stages:
        metrics["stages"] = result.stages
        metrics["validation"] = result.validation
    usage = tok.code_usage(train_joints)
    test_usage = tok.code_usage([d.joints for d in eval_dances if d.n_frames >= TOP_RATE])
    for level in ("top", "bottom"):
        if level in usage:
            metrics[f"{level}_usage"] = usage[level]
            metrics[f"test_{level}_usage"] = test_usage[level]
    metrics["history"] = result.history
    metrics["config"] = dataclasses.asdict(cfg)
    tok.save(out_dir)
    with atomic_write(out_dir / "metrics.json", "w") as fh:
        fh.write(json.dumps(metrics, indent=1))
    return metrics
