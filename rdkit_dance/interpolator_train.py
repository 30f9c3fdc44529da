"""Training the pose interpolators: spans between beats, batches, held-out accuracy (SPEC 5).

The network, its loss and decoding are in :mod:`rdkit_dance.interpolator`; this module turns a
corpus into what they learn from and trains them:

* :func:`code_corpus` encodes every clip with the tokenizer and takes its beats;
  :func:`spans_from_codes` cuts the spans between consecutive key frames at one code level,
  exactly as :func:`rdkit_dance.interpolator.interpolate_dance` forms them at generation;
* :func:`train_on_codes` trains the top and the bottom model (two stages of
  :func:`rdkit_dance.train.fit`: progress bar, atomic resumable checkpoints, DDP) with the
  end-weighted loss (paper eq. 6), and :func:`evaluate_spans` reports held-out token accuracy
  of the codes the network decides, next to the keys and in the middle, against copying the
  nearer key code;
* :func:`train_interpolator` is the whole recipe on a corpus folder, and
  ``rdkit-dance train interpolator`` its command line.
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

from .interpolator import (METRICS_FILE, InterpolatorConfig, InterpolatorError, PoseInterpolator,
                           decode_spans, span_loss)
from .skeleton import BOTTOM_RATE, CODE_RATIO as RATIO, TOP_RATE

__all__ = ["CodedClip", "spans_from_codes", "evaluate_spans", "train_on_codes",
           "clip_beat_frames", "code_corpus", "train_interpolator", "register_train_cli"]

# -- training data -----------------------------------------------------------------------------

@dataclass
class CodedClip:
    """A training dance as codes: what the interpolators learn from.

    Attributes
    ----------
    name, genre, split : str
    top_codes : np.ndarray [shape=(ceil(T/16),)], int
    bottom_codes : np.ndarray [shape=(ceil(T/4),)], int
    key_frames : np.ndarray [shape=(K,)], int
        Beat frames (60 fps) where key motions sit (SPEC 4).
    style : np.ndarray [shape=(style_dim,)] or None
        The clip's style vector S.
    """

    name: str
    genre: str
    split: str
    top_codes: np.ndarray
    bottom_codes: np.ndarray
    key_frames: np.ndarray
    style: np.ndarray | None = None


def spans_from_codes(top_codes: np.ndarray, bottom_codes: np.ndarray, key_frames: Sequence[int],
                     level: str, strides: Sequence[int] = (1,), max_span: int | None = None
                     ) -> list[dict]:
    """Training spans of one dance, formed exactly as :func:`interpolate_dance` forms them.

    Top level: spans between consecutive distinct key slots ``f // 16`` (and, for stride s,
    between slot k and slot k + s). Bottom level: spans between the bottom codes ``f // 4`` of
    key frames k and k + s, with T the top codes of slots ``start // 4 .. end // 4``.

    Returns
    -------
    list of dict
        ``{"codes": (N,) int64, "top": (t,) int64 or None, "offset": int, "start": int}``,
        ``start`` being the index of the first code in the dance's code sequence.
    """
    frames = np.unique(np.asarray(key_frames, dtype=np.int64))
    rate = TOP_RATE if level == "top" else BOTTOM_RATE
    codes = np.asarray(top_codes if level == "top" else bottom_codes, dtype=np.int64)
    idx = np.unique(frames // rate)
    idx = idx[idx < len(codes)]
    spans = []
    for s in strides:
        for a, b in zip(idx[:-s], idx[s:]):
            n = int(b - a + 1)
            if max_span is not None and n > max_span:
                continue
            span = {"codes": codes[a:b + 1].copy(), "offset": int(a % RATIO), "start": int(a),
                    "top": None}
            if level == "bottom":
                t = np.asarray(top_codes, dtype=np.int64)[a // RATIO:b // RATIO + 1]
                if len(t) != (a % RATIO + n - 1) // RATIO + 1:
                    continue                      # top codes shorter than the bottom ones
                span["top"] = t.copy()
            spans.append(span)
    return spans


@dataclass
class _SpanBatchSource:
    """All spans of one level, padded once, so a batch is a fancy-indexing away."""

    codes: np.ndarray       # (S, L) int64, -1 padded
    n: np.ndarray           # (S,)
    top: np.ndarray         # (S, t) int64, 0 padded
    top_len: np.ndarray     # (S,)
    offset: np.ndarray      # (S,)
    style: np.ndarray       # (S, D) float32 (D = 1 and zeros when unused)

    def __len__(self) -> int:
        return len(self.n)

    @classmethod
    def build(cls, clips: Sequence[CodedClip], level: str, strides: Sequence[int],
              max_span: int, style_dim: int) -> "_SpanBatchSource":
        rows = []
        for c in clips:
            for sp in spans_from_codes(c.top_codes, c.bottom_codes, c.key_frames, level, strides,
                                       max_span):
                rows.append((sp, c.style))
        S = len(rows)
        L = max([len(sp["codes"]) for sp, _ in rows], default=2)
        t = max([len(sp["top"]) if sp["top"] is not None else 1 for sp, _ in rows], default=1)
        src = cls(codes=np.full((S, L), -1, np.int64), n=np.zeros(S, np.int64),
                  top=np.zeros((S, t), np.int64), top_len=np.ones(S, np.int64),
                  offset=np.zeros(S, np.int64), style=np.zeros((S, style_dim), np.float32))
        for i, (sp, st) in enumerate(rows):
            n = len(sp["codes"])
            src.codes[i, :n] = sp["codes"]
            src.n[i] = n
            src.offset[i] = sp["offset"]
            if sp["top"] is not None:
                src.top[i, :len(sp["top"])] = sp["top"]
                src.top_len[i] = len(sp["top"])
            if st is not None:
                src.style[i] = st
        return src

    def batch(self, idx: np.ndarray, config: InterpolatorConfig) -> dict[str, torch.Tensor]:
        """A flat dict of tensors (first dimension the batch) for :class:`_SpanLoss`.

        ``tokens`` are the teacher-forcing inputs ``[p_start, p_end, m_0 .. m_{N-2}]``,
        ``targets`` the codes ``m_0 .. m_{N-1}`` (-1 past N).
        """
        idx = np.asarray(idx)
        n = self.n[idx]
        L = int(n.max())
        codes = self.codes[idx, :L]
        tokens = np.zeros((len(idx), L + 1), np.int64)
        tokens[:, 0] = codes[:, 0]
        tokens[:, 1] = codes[np.arange(len(idx)), n - 1]
        tokens[:, 2:] = np.maximum(codes[:, :L - 1], 0)
        tl = self.top_len[idx]
        return {"tokens": torch.from_numpy(tokens), "targets": torch.from_numpy(codes),
                "n_codes": torch.from_numpy(n), "style": torch.from_numpy(self.style[idx]),
                "top": torch.from_numpy(self.top[idx, :int(tl.max())]),
                "top_len": torch.from_numpy(tl), "offset": torch.from_numpy(self.offset[idx])}

    def batcher(self, config: InterpolatorConfig, seed: int, stage_id: int):
        """``batch(step)``: ``batch_size`` spans drawn from a generator seeded by
        ``(seed, stage, step)``, so a batch never depends on what ran before (resume)."""
        def batch(step: int) -> dict[str, torch.Tensor]:
            rng = np.random.default_rng([seed, stage_id, step])
            return self.batch(rng.integers(len(self), size=config.batch_size), config)
        return batch


def _model_inputs(model: PoseInterpolator, b: dict[str, torch.Tensor]) -> dict[str, Any]:
    """Keyword arguments of :meth:`PoseInterpolator.forward` from a flat batch."""
    cfg = model.config
    return {"style": b["style"] if cfg.use_style else None,
            "top": b["top"] if cfg.uses_top else None,
            "top_len": b["top_len"] if cfg.uses_top else None,
            "offset": b["offset"] if cfg.level == "bottom" else None}


class _SpanLoss(nn.Module):
    """One level's training loss as a module (what :func:`rdkit_dance.train.fit` steps)."""

    def __init__(self, model: PoseInterpolator) -> None:
        super().__init__()
        self.model = model

    def forward(self, b: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        logits = self.model(b["tokens"], b["n_codes"], **_model_inputs(self.model, b))[:, 1:]
        loss = span_loss(logits, b["targets"], b["n_codes"], self.model.config.alpha)
        with torch.no_grad():
            inner = torch.from_numpy(_position_groups(b["n_codes"].cpu().numpy(),
                                                      logits.shape[1])["interior"]).to(logits.device)
            hit = (logits.argmax(-1) == b["targets"]) & inner
            acc = hit.sum() / inner.sum().clamp(min=1)
        return loss, {"loss": loss.detach(), "interior_acc": acc}


def _position_groups(n: np.ndarray, L: int) -> dict[str, np.ndarray]:
    """Masks (S, L) of the positions accuracy is reported on: interior codes (the ones the
    network decides; the ends are forced), split into next-to-an-endpoint and middle; the
    next-to-an-endpoint ones also into right after p_start and right before p_end."""
    pos = np.arange(L)[None]
    interior = (pos >= 1) & (pos <= n[:, None] - 2)
    dist = np.minimum(pos, n[:, None] - 1 - pos)
    return {"interior": interior, "near_ends": interior & (dist == 1),
            "middle": interior & (dist >= 2),
            "after_start": interior & (pos == 1), "before_end": interior & (pos == n[:, None] - 2)}


def _accuracies(pred: np.ndarray, true: np.ndarray, n: np.ndarray) -> dict[str, float | None]:
    groups = _position_groups(n, true.shape[1])
    return {k: (float((pred[m] == true[m]).mean()) if m.any() else None) for k, m in groups.items()}


@torch.no_grad()
def evaluate_spans(model: PoseInterpolator, src: _SpanBatchSource, batch_size: int = 256
                   ) -> dict[str, Any]:
    """Held-out token accuracy of one level on interior positions (near the ends / middle).

    ``teacher_forced``: next-code argmax given the true previous codes; ``greedy``: codes
    decoded by :func:`decode_spans` from the key codes alone (what generation does);
    ``copy_endpoint``: the baseline that copies the nearer key code (p_start in the first
    half, p_end in the second).
    """
    if len(src) == 0:
        return {"n_spans": 0}
    was = model.training
    model.eval()
    L = int(src.n.max())
    tf = np.full((len(src), L), -1, np.int64)
    for a in range(0, len(src), batch_size):
        idx = np.arange(a, min(a + batch_size, len(src)))
        b = src.batch(idx, model.config)
        logits = model(b["tokens"], b["n_codes"], **_model_inputs(model, b))[:, 1:]
        tf[idx, :logits.shape[1]] = logits.argmax(-1).numpy()
    kw: dict[str, Any] = {}
    if model.config.use_style:
        kw["style"] = src.style
    if model.config.level == "bottom":
        kw["tops"] = [src.top[i, :src.top_len[i]] for i in range(len(src))]
        kw["offsets"] = src.offset
    greedy_list = decode_spans(model, src.codes[:, 0], src.codes[np.arange(len(src)), src.n - 1],
                               src.n, batch_size=batch_size, **kw)
    greedy = np.full((len(src), L), -1, np.int64)
    for i, g in enumerate(greedy_list):
        greedy[i, :len(g)] = g
    pos = np.arange(L)[None]
    copy = np.where(pos <= (src.n[:, None] - 1) / 2, src.codes[:, :1],
                    src.codes[np.arange(len(src)), src.n - 1][:, None])
    true = src.codes[:, :L]
    model.train(was)
    return {"n_spans": int(len(src)), "n_interior_codes": int(_position_groups(src.n, L)["interior"].sum()),
            "mean_span": float(src.n.mean()),
            "teacher_forced": _accuracies(tf, true, src.n),
            "greedy": _accuracies(greedy, true, src.n),
            "copy_endpoint": _accuracies(copy, true, src.n)}


# Batches of a level are drawn from a generator seeded by (seed, stage id, step).
_STAGE_ID = {"top": 0, "bottom": 1}


def train_on_codes(clips: Sequence[CodedClip], out_dir: str | Path,
                   top_config: InterpolatorConfig | None,
                   bottom_config: InterpolatorConfig | None,
                   seed: int = 0, strides: Sequence[int] = (1, 2), resume: bool = True,
                   progress: bool = True, checkpoint_every: int = 200,
                   extra_metrics: dict | None = None, callback: Any = None
                   ) -> tuple[PoseInterpolator | None, PoseInterpolator | None, dict]:
    """Train the top and bottom interpolators on coded clips (the part that needs no tokenizer).

    Two stages of :func:`rdkit_dance.train.fit` (progress bar, atomic resumable
    ``train_state.pt``, DDP under ``torchrun``): the top model, then the bottom model, each
    with the end-weighted loss (eq. 6). Teacher forcing: the bottom model reads the true top
    codes of its span. Writes ``top.pt``, ``bottom.pt`` and ``metrics.json`` to ``out_dir``.

    Parameters
    ----------
    clips : sequence of CodedClip
        ``split == 'test'`` clips are held out for the metrics.
    top_config, bottom_config : InterpolatorConfig or None
        Levels ``'top'`` and ``'bottom'``. One of them may be None to train the other level
        alone (the loss studies of ``benchmarks/bench_interpolator.py``); its model is then
        returned as None and not saved.
    seed : int
        Same seed, same data -> same models (on CPU).
    strides : sequence of int
        Train on spans over 1, 2, ... consecutive key frames. Stride 1 is what generation
        uses; longer spans add data and cover sparser key frames. Held-out metrics use 1.
    resume : bool
        Continue from ``out_dir/train_state.pt`` (an error if it was written for other settings).
    callback : callable, optional
        ``callback(global_step, logs)`` after every step (see :func:`rdkit_dance.train.fit`).

    Returns
    -------
    top_model, bottom_model : PoseInterpolator or None
        On the CPU, in eval mode (None for a level that was not trained).
    metrics : dict
        Also in ``metrics.json``: per level ``teacher_forced`` / ``greedy`` / ``copy_endpoint``
        held-out accuracy on ``interior`` codes, split into ``near_ends`` (next to a key) and
        ``middle``; ``train_seconds``; loss ``history``.
    """
    from .train import Stage, distributed_context, fit
    if top_config is None and bottom_config is None:
        raise InterpolatorError("train_on_codes needs top_config, bottom_config or both")
    if (top_config is not None and top_config.level != "top") or \
            (bottom_config is not None and bottom_config.level != "bottom"):
        raise InterpolatorError("top_config/bottom_config must have levels 'top'/'bottom'")
    strides = tuple(int(s) for s in strides)
    if not strides or min(strides) < 1:
        raise InterpolatorError(f"strides must be positive integers, got {strides}")
    out_dir = Path(out_dir)
    train = [c for c in clips if c.split != "test"]
    test = [c for c in clips if c.split == "test"]
    cfgs = {lv: c for lv, c in (("top", top_config), ("bottom", bottom_config)) if c is not None}
    ref = cfgs.get("bottom", top_config)     # the ablation settings metrics.json reports
    sources = {lv: _SpanBatchSource.build(train, lv, strides, c.max_span, c.style_dim)
               for lv, c in cfgs.items()}
    for lv, src in sources.items():
        if len(src) == 0:
            raise InterpolatorError(f"no {lv} training spans: the clips need at least two key "
                                    f"frames in different {cfgs[lv].rate}-frame slots")
    torch.manual_seed(seed)
    models = nn.ModuleDict({lv: PoseInterpolator(c) for lv, c in cfgs.items()})
    stages = [Stage(name=lv, steps=cfgs[lv].steps, module=_SpanLoss(models[lv]),
                    batch=sources[lv].batcher(cfgs[lv], seed, _STAGE_ID[lv]), lr=cfgs[lv].lr,
                    weight_decay=0.0, grad_clip=1.0)
              for lv in cfgs]
    run_config = {lv: dataclasses.asdict(c) for lv, c in cfgs.items()}
    run_config.update(strides=list(strides), n_spans={lv: len(s) for lv, s in sources.items()})
    result = fit(models, stages, out_dir, kind="interpolator", config=run_config, seed=seed,
                 resume=resume, checkpoint_every=checkpoint_every, progress=progress,
                 callback=callback)
    models.cpu().eval()
    rank, _, _ = distributed_context()
    metrics: dict[str, Any] = {"seed": seed, "steps": {lv: c.steps for lv, c in cfgs.items()},
                               "strides": list(strides), "alpha": ref.alpha,
                               "attention": ref.attention,
                               "use_style": ref.use_style,
                               "n_train_spans": run_config["n_spans"],
                               "train_seconds": round(result.seconds, 2)}
    metrics.update(extra_metrics or {})
    for lv, c in cfgs.items():
        held = _SpanBatchSource.build(test, lv, (1,), c.max_span, c.style_dim)
        metrics[lv] = evaluate_spans(models[lv], held)
    metrics["history"] = result.history
    if rank == 0:
        for lv in cfgs:
            models[lv].save(out_dir / f"{lv}.pt", extra={"metrics": {k: v for k, v in metrics.items()
                                                                     if k != "history"}})
        tmp = out_dir / (METRICS_FILE + ".tmp")
        tmp.write_text(json.dumps(metrics, indent=1))
        tmp.replace(out_dir / METRICS_FILE)
    return (models["top"] if "top" in cfgs else None,
            models["bottom"] if "bottom" in cfgs else None, metrics)


def clip_beat_frames(clip: Any, dance: Any, fps: float = 60.0) -> np.ndarray:
    """Beat frames of a corpus clip: the manifest's true beats when it has them (the sample
    corpus does), else the dance file's ``beat_frames``, else beat tracking of its music.

    Returns
    -------
    np.ndarray [shape=(K,)], int64
        Motion frames ``round(fps * t)`` inside the dance, increasing (SPEC 4).
    """
    extra = getattr(clip, "extra", {}) or {}
    frames = None
    for key in ("beat_frames",):
        if extra.get(key) is not None:
            frames = np.asarray(extra[key], dtype=np.float64)
    if frames is None:
        for key in ("beat_times", "true_beat_times", "beats"):
            if extra.get(key) is not None:
                frames = np.round(np.asarray(extra[key], dtype=np.float64) * fps)
                break
    if frames is None and getattr(dance, "beat_frames", None) is not None:
        frames = np.asarray(dance.beat_frames, dtype=np.float64)
    if frames is None and getattr(clip, "music", None) is not None:
        frames = np.round(_track_beats(clip.music) * fps)
    if frames is None:
        raise InterpolatorError(f"clip {clip.name!r}: no beats in the manifest or dance file and "
                                "no music to beat-track")
    frames = np.unique(frames.astype(np.int64))
    return frames[(frames >= 0) & (frames < dance.n_frames)]


def _track_beats(music: Path) -> np.ndarray:
    """Beat times (s) of a music file with the project's beat tracker (SPEC 1)."""
    from .audio import load_music
    return np.asarray(load_music(music).beat_times, dtype=np.float64)


def code_corpus(data_dir: str | Path, tokenizer: Any, style_encoder: Any = None
                ) -> list[CodedClip]:
    """Every clip of a corpus folder as codes, beats and (optionally) style vector."""
    from .datasets import load_corpus
    corpus = load_corpus(data_dir)
    dances = [c.load_dance(fps=tokenizer.fps) for c in corpus]
    keep = [(c, d) for c, d in zip(corpus, dances) if d.n_frames >= TOP_RATE]
    if not keep:
        raise InterpolatorError(f"{data_dir}: no clip has the {TOP_RATE} frames a top code needs")
    codes = tokenizer.encode_many([d.joints for _, d in keep], names=[c.name for c, _ in keep])
    out = []
    for (clip, d), (top, bottom) in zip(keep, codes):
        style = None
        if style_encoder is not None and d.n_frames >= style_encoder.config.min_frames:
            style = style_encoder.style_from_clip(d.joints, d.fps)
        elif style_encoder is not None:
            style = style_encoder.style_for_genre(clip.genre)
        out.append(CodedClip(clip.name, clip.genre, clip.split, top, bottom,
                             clip_beat_frames(clip, d, d.fps), style))
    return out


def train_interpolator(data_dir: str | Path, tokenizer_dir: str | Path, out_dir: str | Path,
                       preset: str = "tiny", seed: int = 0, style_dir: str | Path | None = None,
                       steps: int | None = None, strides: Sequence[int] = (1, 2),
                       resume: bool = True, progress: bool = True, checkpoint_every: int = 200,
                       **overrides: Any) -> dict:
    """Train both pose interpolators on a corpus folder (paper 2.3.2).

    Encodes every clip with the tokenizer, takes its beats (the manifest's true beats, else
    beat tracking), forms the spans between consecutive beats at both code levels exactly as
    :func:`interpolate_dance` does, and trains the top and the bottom model on them.

    Parameters
    ----------
    data_dir : str or Path
        Corpus folder (``corpus.json``); ``test`` clips are held out for ``metrics.json``.
    tokenizer_dir : str or Path
        A trained tokenizer (:meth:`rdkit_dance.vqvae.Tokenizer.load`).
    out_dir : str or Path
        Gets ``top.pt``, ``bottom.pt``, ``style.pt`` (the style encoder used, so the folder is
        self-contained), ``metrics.json`` and the resumable ``train_state.pt``.
    preset : {'tiny', 'paper'}
    seed : int
    style_dir : str or Path, optional
        A trained style encoder; if omitted (and the style is used) one is trained first into
        ``out_dir/style`` with the same preset and seed.
    steps : int, optional
        Steps per level (overrides the preset).
    strides : sequence of int
        See :func:`train_on_codes`.
    **overrides
        :class:`InterpolatorConfig` fields for both levels, e.g. ``alpha=0`` (plain cross
        entropy), ``attention='plain'``, ``use_style=False`` (the Table 3 ablations).

    Returns
    -------
    dict
        The metrics written to ``metrics.json``.
    """
    from .style import StyleEncoder, train_style
    from .vqvae import Tokenizer
    out_dir = Path(out_dir)
    tok = Tokenizer.load(tokenizer_dir)
    use_style = overrides.get("use_style", True)
    style_model, style_metrics = None, None
    if use_style:
        if style_dir is None:
            style_model = train_style(data_dir, out_dir / "style", preset=preset, seed=seed,
                                      resume=resume, progress=progress)
            style_dir = out_dir / "style"
        else:
            style_model = StyleEncoder.load(style_dir)
        mfile = Path(style_dir) / "metrics.json"
        if mfile.is_file():
            style_metrics = json.loads(mfile.read_text()).get("heldout")
    clips = code_corpus(data_dir, tok, style_model)
    if steps is not None:
        overrides["steps"] = steps
    style_dim = style_model.dim if style_model is not None else 1
    top_cfg = InterpolatorConfig.preset(preset, level="top", codebook_size=tok.k_top,
                                        top_codebook_size=tok.k_top, style_dim=style_dim,
                                        **overrides)
    bottom_cfg = InterpolatorConfig.preset(preset, level="bottom", codebook_size=tok.k_bottom,
                                           top_codebook_size=tok.k_top, style_dim=style_dim,
                                           **overrides)
    extra = {"preset": preset, "tokenizer": str(tokenizer_dir), "n_clips": len(clips)}
    if style_metrics is not None:
        extra["style_heldout"] = style_metrics
    _, _, metrics = train_on_codes(clips, out_dir, top_cfg, bottom_cfg, seed=seed,
                                   strides=strides, resume=resume, progress=progress,
                                   checkpoint_every=checkpoint_every, extra_metrics=extra)
    if style_model is not None:
        style_model.save(out_dir / "style.pt")
    return metrics


# -- command line ------------------------------------------------------------------------------

def register_train_cli(train_subparsers: Any) -> None:
    """Add ``rdkit-dance train interpolator`` to the ``train`` command's sub-parsers."""
    p = train_subparsers.add_parser(
        "interpolator", help="train the top and bottom pose interpolators",
        description="Train the conditional pose-interpolation networks (paper 2.3) on the "
                    "spans between consecutive beats; writes top.pt, bottom.pt, style.pt and "
                    "metrics.json.")
    p.add_argument("--data", required=True, help="corpus folder (corpus.json)")
    p.add_argument("--tokenizer", required=True, help="trained tokenizer folder")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--preset", default="tiny", choices=["tiny", "paper"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--style", default=None,
                   help="trained style encoder folder (default: train one into OUT/style)")
    p.add_argument("--steps", type=int, default=None, help="steps per level")
    p.add_argument("--alpha", type=float, default=None,
                   help="end weighting of the loss (eq. 6); 0 = plain cross entropy")
    p.add_argument("--attention", choices=["joint", "plain"], default=None,
                   help="'plain' = Table 3 ablation without T->B fusion")
    p.add_argument("--no-style", action="store_true", help="Table 3 ablation without S")
    p.add_argument("--no-resume", action="store_true", help="start over")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cli_train_interpolator)


def _cli_train_interpolator(args: argparse.Namespace) -> int:
    overrides: dict[str, Any] = {}
    if args.alpha is not None:
        overrides["alpha"] = args.alpha
    if args.attention is not None:
        overrides["attention"] = args.attention
    if args.no_style:
        overrides["use_style"] = False
    m = train_interpolator(args.data, args.tokenizer, args.out, preset=args.preset,
                           seed=args.seed, style_dir=args.style, steps=args.steps,
                           resume=not args.no_resume, progress=not args.quiet, **overrides)
    for lv in ("top", "bottom"):
        g = m[lv].get("greedy", {})
        base = m[lv].get("copy_endpoint", {})
        if g.get("interior") is not None:
            print(f"{lv}: held-out interior accuracy {g['interior']:.3f} "
                  f"(copy-endpoint baseline {base['interior']:.3f})")
    print(f"models -> {args.out} ({m['train_seconds']:.0f} s)")
    return 0
