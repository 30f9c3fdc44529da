"""The training loop every model shares, and the ``rdkit-dance train`` command.

:func:`fit` runs one or more :class:`Stage` s (the tokenizer has two: top, then bottom) with
a progress bar, atomic checkpoints every N steps and at the end, exact resume (model,
optimiser, step, RNG), and DistributedDataParallel when launched under ``torchrun``::

    torchrun --nproc_per_node 4 -m rdkit_dance.cli train tokenizer --data D --out O --preset paper

Batches are a pure function of the step (``stage.batch(step)`` gives the *global* batch;
each rank takes its slice), so a resumed run sees the same data as an uninterrupted one and a
run on N ranks sees the same data as one process with the same global batch.

A model plugs in by giving :func:`fit` its ``nn.Module`` (what is checkpointed) and its stages
(a loss module, a batch function, a step count); see :func:`train_tokenizer` for the pattern.
Its module adds its command with ``register_train_cli(train_subparsers)`` and is listed in
:data:`_TRAINABLE`.
"""
from __future__ import annotations

import dataclasses
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

__all__ = ["Stage", "TrainResult", "fit", "train_tokenizer", "tokenizer_stages",
           "evaluate_tokenizer", "distributed_context",
           "register_cli", "TrainInterrupted"]

#: Modules whose ``register_train_cli(train_subparsers)`` add ``train <model>`` commands.
_TRAINABLE = ["rdkit_dance.vqvae", "rdkit_dance.style", "rdkit_dance.interpolator_train",
              "rdkit_dance.pipeline"]

STATE_FILE = "train_state.pt"


class TrainInterrupted(Exception):
    """Raise from a ``callback`` to stop training early (the last checkpoint stays)."""


@dataclass
class Stage:
    """One phase of training with its own optimiser.

    Attributes
    ----------
    name : str
    steps : int
        Optimiser steps in this stage.
    module : torch.nn.Module
        ``module(batch) -> (loss, logs)``: the loss of a (local) batch and a dict of scalar
        tensors to log. Wrapped in DDP when distributed. Its parameters with
        ``requires_grad`` after ``setup()`` are the ones optimised.
    batch : callable
        ``batch(step) -> dict of tensors``, the *global* batch of a step (first dimension
        the batch); must depend only on ``step`` (and fixed seeds), never on global RNG.
    lr : float
        Adam learning rate.
    setup : callable, optional
        Called when the stage starts or resumes (freeze parts, switch heads).
    grad_clip : float or None
        Clip the gradient norm to this.
    """

    name: str
    steps: int
    module: Any
    batch: Callable[[int], dict]
    lr: float
    setup: Callable[[], None] | None = None
    grad_clip: float | None = 1.0
    weight_decay: float = 0.0
    schedule: str = "constant"
    warmup: int = 0

    def lr_at(self, step: int) -> float:
        """Learning rate of a step: linear warm-up, then constant or cosine decay to
        10% of ``lr`` at the end of the stage (a short run ends on small steps, which is
        where most of its final precision comes from)."""
        if step < self.warmup:
            return self.lr * (step + 1) / self.warmup
        if self.schedule == "constant":
            return self.lr
        if self.schedule != "cosine":
            raise ValueError(f"unknown schedule {self.schedule!r} (use 'constant' or 'cosine')")
        u = (step - self.warmup) / max(1, self.steps - self.warmup)
        return float(self.lr * (0.1 + 0.9 * 0.5 * (1.0 + np.cos(np.pi * min(1.0, u)))))


@dataclass
class TrainResult:
    """What :func:`fit` did: ``history`` (one dict of mean logs per ``log_every`` steps, with
    ``step`` and ``stage``), ``seconds`` of training (summed over resumes), ``step`` reached."""

    history: list[dict] = field(default_factory=list)
    seconds: float = 0.0
    step: int = 0
    resumed_from: int | None = None


def distributed_context() -> tuple[int, int, Any]:
    """``(rank, world_size, device)``; starts the process group under ``torchrun``.

    ``WORLD_SIZE`` > 1 in the environment means distributed: gloo on CPU, nccl on GPU (one
    GPU per process, ``LOCAL_RANK``).
    """
    import torch
    import torch.distributed as dist
    world = int(os.environ.get("WORLD_SIZE", "1"))
    cuda = torch.cuda.is_available()
    local = int(os.environ.get("LOCAL_RANK", "0"))
    device = torch.device(f"cuda:{local}" if cuda else "cpu")
    if world > 1 and not dist.is_initialized():
        if cuda:
            torch.cuda.set_device(device)
        dist.init_process_group("nccl" if cuda else "gloo")
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size(), device
    return 0, 1, device


def _slice(batch: dict, rank: int, world: int, device: Any) -> dict:
    out = {}
    for k, v in batch.items():
        n = len(v)
        if n % world:
            raise ValueError(f"global batch of {n} does not split over {world} processes; "
                             f"use a batch size divisible by the number of processes")
        per = n // world
        out[k] = v[rank * per:(rank + 1) * per].to(device)
    return out


def _config_diff(a: dict, b: dict) -> list[str]:
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def fit(model: Any, stages: Sequence[Stage], out_dir: str | Path, *, kind: str, config: Any,
        seed: int = 0, resume: bool = True, checkpoint_every: int = 200, log_every: int = 10,
        progress: bool = True, callback: Callable[[int, dict], None] | None = None) -> TrainResult:
    """Train ``model`` through ``stages``, checkpointing to ``out_dir/train_state.pt``.

    Parameters
    ----------
    model : torch.nn.Module
        Everything whose weights and buffers are checkpointed (the stages' modules use it).
    stages : sequence of Stage
    out_dir : path
    kind : str
        What is trained (``'tokenizer'``); the checkpoint kind is ``'train:' + kind``.
    config : dataclass
        Stored in the checkpoint; resuming with another config is an error.
    seed : int
        Seeds torch's global RNG at the start (restored from the checkpoint on resume).
    resume : bool
        Continue from ``out_dir/train_state.pt`` if it exists.
    checkpoint_every : int
        Steps between checkpoints (there is always one at the end of each stage).
    log_every : int
        Steps averaged into one ``history`` entry.
    progress : bool
        Show a tqdm bar (rank 0 only).
    callback : callable, optional
        ``callback(global_step, logs)`` after every step; raise :class:`TrainInterrupted`
        to stop early.

    Returns
    -------
    TrainResult

    Raises
    ------
    CheckpointError
        The checkpoint in ``out_dir`` is for another kind or config.
    """
    import torch
    from torch.nn.parallel import DistributedDataParallel as DDP
    from tqdm.auto import tqdm

    from .checkpoint import (CheckpointError, config_to_dict, load_checkpoint,
                             save_checkpoint)

    rank, world, device = distributed_context()
    out_dir = Path(out_dir)
    state_path = out_dir / STATE_FILE
    cfg_dict = config_to_dict(config)
    model.to(device)
    torch.manual_seed(seed)
    result = TrainResult()
    stage_idx, step_in_stage, opt_state = 0, 0, None
    if resume and state_path.exists():
        saved_cfg, state, extra = load_checkpoint(state_path, f"train:{kind}")
        diff = _config_diff(saved_cfg, cfg_dict)
        if diff or extra.get("seed") != seed:
            what = ", ".join(diff) if diff else f"seed {extra.get('seed')} vs {seed}"
            raise CheckpointError(f"{state_path}: written for another {kind} config (differs "
                                  f"in: {what}); pass resume=False (--no-resume) to start "
                                  f"over, or use another output folder")
        model.load_state_dict(state["model"])
        opt_state = state.get("optimizer")
        torch.set_rng_state(state["rng"])
        stage_idx, step_in_stage = int(extra["stage"]), int(extra["step"])
        resumed_acc = (dict(extra.get("log_acc", {})), int(extra.get("log_n", 0)))
        result.history = list(extra.get("history", []))
        result.seconds = float(extra.get("seconds", 0.0))
        result.resumed_from = int(extra["global_step"])
    offsets = np.cumsum([0] + [s.steps for s in stages])
    total = int(offsets[-1])
    result.step = int(offsets[min(stage_idx, len(stages))] + step_in_stage)

    log_acc: dict[str, float] = {}  # partial log window, kept so resumed logs are exact
    log_n = 0

    def save(stage_i: int, step_i: int, opt: Any) -> None:
        if rank == 0:
            state = {"model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
                     "rng": torch.get_rng_state()}
            if opt is not None:
                state["optimizer"] = opt.state_dict()
            save_checkpoint(state_path, f"train:{kind}", cfg_dict, state,
                            {"stage": stage_i, "step": step_i,
                             "global_step": int(offsets[stage_i] + step_i), "seed": seed,
                             "history": result.history, "seconds": result.seconds,
                             "world_size": world, "log_acc": dict(log_acc), "log_n": log_n})
        if world > 1:
            torch.distributed.barrier()

    # mininterval + refresh=False below: a notebook bar is a widget, and every refresh is a
    # kernel message; thousands of them swamp the front end (and nbval's output reader).
    bar = tqdm(total=total, initial=result.step, disable=not progress or rank != 0,
               desc=kind, dynamic_ncols=True, mininterval=1.0)
    try:
        for si in range(stage_idx, len(stages)):
            stage = stages[si]
            if stage.setup is not None:
                stage.setup()
            params = [p for p in stage.module.parameters() if p.requires_grad]
            opt = torch.optim.Adam(params, lr=stage.lr, weight_decay=stage.weight_decay)
            if si == stage_idx and opt_state is not None and step_in_stage > 0:
                opt.load_state_dict(opt_state)
            start = step_in_stage if si == stage_idx else 0
            net = stage.module
            if world > 1:
                net = DDP(stage.module, device_ids=[device] if device.type == "cuda" else None,
                          broadcast_buffers=False)
            net.train()
            bar.set_description(f"{kind}:{stage.name}")
            log_acc, log_n = {}, 0
            if si == stage_idx and result.resumed_from is not None:
                log_acc, log_n = resumed_acc
            t0 = time.perf_counter()
            for step in range(start, stage.steps):
                batch = _slice(stage.batch(step), rank, world, device)
                for group in opt.param_groups:
                    group["lr"] = stage.lr_at(step)
                loss, logs = net(batch)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                if stage.grad_clip:
                    torch.nn.utils.clip_grad_norm_(params, stage.grad_clip)
                opt.step()
                vals = torch.stack([torch.as_tensor(v, dtype=torch.float32, device=device)
                                    for v in logs.values()])
                for k, v in zip(logs, vals.tolist()):
                    log_acc[k] = log_acc.get(k, 0.0) + v
                log_n += 1
                gstep = int(offsets[si] + step + 1)
                if log_n == log_every or step + 1 == stage.steps:
                    mean = torch.tensor([log_acc[k] / log_n for k in log_acc], device=device)
                    if world > 1:
                        torch.distributed.all_reduce(mean)
                        mean /= world
                    entry = {"step": gstep, "stage": stage.name}
                    entry.update({k: round(float(v), 6) for k, v in zip(log_acc, mean.tolist())})
                    result.history.append(entry)
                    bar.set_postfix({k: f"{entry[k]:.4g}" for k in list(log_acc)[:3]},
                                    refresh=False)
                    log_acc, log_n = {}, 0
                bar.update(1)
                result.step = gstep
                now = time.perf_counter()
                result.seconds += now - t0
                t0 = now
                if step + 1 == stage.steps:
                    save(si + 1, 0, None)
                elif (step + 1) % checkpoint_every == 0:
                    save(si, step + 1, opt)
                if callback is not None:
                    callback(gstep, {k: float(v) for k, v in zip(logs, vals.tolist())})
    except TrainInterrupted:
        pass
    finally:
        bar.close()
    return result


# -- the tokenizer -----------------------------------------------------------------------------

class _MotionData:
    """Training windows of root-relative joints and root velocity from a corpus split.

    ``batch(step)`` draws ``batch_size`` windows: a clip with probability proportional to
    its number of window starts, then a uniform start, from a generator seeded by
    ``(seed, stage, step)``: the batch of a step never depends on what ran before.
    """

    def __init__(self, clips: Sequence[Any], window: int, batch_size: int, seed: int,
                 fps: int) -> None:
        import torch
        self.rel, self.vel = [], []
        for c in clips:
            d = c.load_dance(fps=fps)
            rel, vel, _ = d.root_relative()
            if len(rel) < window:
                continue
            self.rel.append(torch.as_tensor(rel.reshape(len(rel), -1), dtype=torch.float32))
            self.vel.append(torch.as_tensor(vel, dtype=torch.float32))
        if not self.rel:
            raise ValueError(f"no training clip has {window} frames or more (the window "
                             f"length); use longer clips or a preset with a shorter window")
        self.window, self.batch_size, self.seed = window, batch_size, seed
        starts = np.array([len(r) - window + 1 for r in self.rel], dtype=np.float64)
        self.p = starts / starts.sum()
        self.n_starts = starts.astype(np.int64)

    def frames(self) -> tuple[np.ndarray, np.ndarray]:
        import torch
        return torch.cat(self.rel).numpy(), torch.cat(self.vel).numpy()

    def batcher(self, stage_id: int) -> Callable[[int], dict]:
        import torch

        def batch(step: int) -> dict:
            rng = np.random.default_rng([self.seed, stage_id, step])
            clip = rng.choice(len(self.rel), size=self.batch_size, p=self.p)
            start = (rng.random(self.batch_size) * self.n_starts[clip]).astype(np.int64)
            w = self.window
            return {"rel": torch.stack([self.rel[c][s:s + w] for c, s in zip(clip, start)]),
                    "vel": torch.stack([self.vel[c][s:s + w] for c, s in zip(clip, start)])}
        return batch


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
        :func:`fit`.
    """
    import torch

    from .vqvae import MotionVQVAE
    cfg = config
    data = _MotionData(clips, cfg.window, cfg.batch_size, seed, cfg.fps)
    torch.manual_seed(seed)
    model = MotionVQVAE(cfg)
    model.set_statistics(*data.frames())
    stages = []
    names = ["top", "bottom"] if cfg.levels == 2 else ["bottom"]
    for i, name in enumerate(names):
        n = {"top": cfg.steps_top, "bottom": cfg.steps_bottom}[name] if cfg.levels == 2 \
            else cfg.steps
        stages.append(Stage(name=name, steps=n, module=_stage_module(model, name),
                            batch=data.batcher(i), lr=cfg.lr, grad_clip=cfg.grad_clip,
                            warmup=n // 20, schedule="cosine",
                            setup=lambda name=name: model.set_stage(name)))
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
        m/s²); ``per_joint_m`` (24,) the MPJPE per joint.
    """
    from .motion import to_root_relative
    dances = [c.load_dance(fps=tokenizer.fps) for c in clips]
    dances = [d for d in dances if d.n_frames >= 16]
    if not dances:
        raise ValueError("no clip of 16 frames or more to evaluate on")
    codes = tokenizer.encode_many([d.joints for d in dances], names=[d.name for d in dances])
    recs = tokenizer.decode_many(codes, starts=[d.joints[0, 0] for d in dances],
                                 n_frames=[d.n_frames for d in dances])
    err_j, err_v, err_d1, err_d2 = [], [], [], []
    fps = tokenizer.fps
    for d, (t, b), rec in zip(dances, codes, recs):
        rel, vel, _ = to_root_relative(d.joints, d.fps)
        rel_hat = rec - rec[:, :1]
        err_j.append(np.linalg.norm(rel_hat - rel, axis=-1))
        d1 = np.diff(rel_hat - rel, axis=0) * fps
        err_d1.append(np.linalg.norm(d1, axis=-1)[:, 1:].ravel())
        err_d2.append(np.linalg.norm(np.diff(d1, axis=0) * fps, axis=-1)[:, 1:].ravel())
        v_hat = tokenizer.root_velocity(t, b)[:d.n_frames]
        err_v.append(np.linalg.norm(v_hat - vel, axis=-1))
    ej = np.concatenate(err_j)
    return {"mpjpe_m": float(ej[:, 1:].mean()), "per_joint_m": ej.mean(0).round(5).tolist(),
            "root_velocity_error_mps": float(np.concatenate(err_v).mean()),
            "joint_velocity_error_mps": float(np.concatenate(err_d1).mean()),
            "joint_acceleration_error_mps2": float(np.concatenate(err_d2).mean())}


def train_tokenizer(data_dir: str | Path, out_dir: str | Path, preset: str = "tiny",
                    seed: int = 0, steps: int | None = None, resume: bool = True,
                    checkpoint_every: int = 200, progress: bool = True,
                    callback: Callable[[int, dict], None] | None = None,
                    **overrides: Any) -> dict:
    """Train the VQ-VAE-2 tokenizer on a corpus folder (paper section 2.1, SPEC section 3).

    Stage 1 trains the top part, stage 2 the bottom part with the top frozen. Writes
    ``out_dir/tokenizer.pt`` (load with :meth:`rdkit_dance.vqvae.Tokenizer.load`),
    ``out_dir/metrics.json`` and the resumable ``out_dir/train_state.pt``.

    Parameters
    ----------
    data_dir : path
        Corpus folder (``corpus.json``); trains on the ``train`` split, evaluates on
        ``test`` (or on ``train`` if there is no test split; ``eval_split`` says which).
    out_dir : path
    preset : {'tiny', 'paper'}
    seed : int
        Same seed, same tokenizer (bitwise on CPU with the same thread count).
    steps : int, optional
        Total steps over both stages, split in the preset's ratio (a single-level model
        trains all of them in its one stage).
    resume : bool
        Continue from ``out_dir/train_state.pt`` if there is one.
    **overrides
        :class:`~rdkit_dance.vqvae.TokenizerConfig` fields, e.g. ``levels=1`` or
        ``alpha=0, beta=0`` (the paper's Table 2 ablations).

    Returns
    -------
    dict
        The metrics also written to ``metrics.json``: ``mpjpe_m`` (held-out, root-relative,
        metres), ``root_velocity_error_mps``, ``top_usage`` / ``bottom_usage`` (fraction of
        codes used on the training clips, perplexity), ``test_top_usage`` /
        ``test_bottom_usage``, ``train_seconds``, ``history`` (loss curves), ``config``.
    """
    from .datasets import load_corpus
    from .vqvae import Tokenizer, TokenizerConfig

    cfg = TokenizerConfig.preset(preset, **overrides)
    if steps is not None:
        if steps < cfg.levels:
            raise ValueError(f"steps must be at least {cfg.levels}, got {steps}")
        top = round(steps * cfg.steps_top / cfg.steps)
        if cfg.levels == 2:
            top = min(max(1, top), steps - 1)
        cfg = dataclasses.replace(cfg, steps_top=top, steps_bottom=steps - top)
    corpus = load_corpus(data_dir)
    train_clips = corpus.train
    if not train_clips:
        raise ValueError(f"{data_dir}: the corpus has no clips in the 'train' split")
    eval_split = "test" if corpus.test else "train"
    eval_clips = corpus.test or train_clips
    out_dir = Path(out_dir)
    rank, world, _ = distributed_context()

    model, stages = tokenizer_stages(cfg, train_clips, seed)
    result = fit(model, stages, out_dir, kind="tokenizer", config=cfg, seed=seed,
                 resume=resume, checkpoint_every=checkpoint_every, progress=progress,
                 callback=callback)
    tok = Tokenizer(model)
    metrics: dict[str, Any] = {"preset": preset, "levels": cfg.levels, "seed": seed,
                               "steps": result.step, "eval_split": eval_split,
                               "n_train_clips": len(train_clips), "n_eval_clips": len(eval_clips),
                               "world_size": world, "train_seconds": round(result.seconds, 2)}
    if rank != 0:  # rank 0 evaluates and writes; the others are done
        return metrics
    train_dances = [c.load_dance(fps=cfg.fps) for c in train_clips]
    train_joints = [d.joints for d in train_dances if d.n_frames >= 16]
    tok.set_bottom_context(train_joints)
    metrics.update(evaluate_tokenizer(tok, eval_clips))
    usage = tok.code_usage(train_joints)
    eval_dances = [c.load_dance(fps=cfg.fps) for c in eval_clips]
    test_usage = tok.code_usage([d.joints for d in eval_dances if d.n_frames >= 16])
    for level in ("top", "bottom"):
        if level in usage:
            metrics[f"{level}_usage"] = usage[level]
            metrics[f"test_{level}_usage"] = test_usage[level]
    metrics["history"] = result.history
    metrics["config"] = dataclasses.asdict(cfg)
    tok.save(out_dir)
    tmp = out_dir / "metrics.json.tmp"
    tmp.write_text(json.dumps(metrics, indent=1))
    tmp.replace(out_dir / "metrics.json")
    return metrics


# -- command line ------------------------------------------------------------------------------

def register_cli(sub: Any) -> None:
    """Add ``rdkit-dance train`` with one sub-command per trainable model."""
    import importlib
    p = sub.add_parser("train", help="train a model (tokenizer, ...) on a corpus folder",
                       description="Train a model on a corpus folder. Runs under torchrun "
                                   "for several processes/GPUs.")
    train_sub = p.add_subparsers(dest="model", metavar="MODEL")
    for name in _TRAINABLE:
        importlib.import_module(name).register_train_cli(train_sub)
    p.set_defaults(func=lambda args: p.print_help() or 0)
