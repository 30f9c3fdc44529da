"""The paper's Tables 1-3 on our corpus, by one command (SPEC section 6, issue 7).

``rdkit-dance tables --out DIR`` (or :func:`run_tables`) does everything in one process:

1. makes a sample corpus with :func:`rdkit_dance.synth.make_corpus` (music-disjoint test
   split, two dances per track),
2. trains what every row needs: the full model (:func:`rdkit_dance.pipeline.train_all`), the
   tokenizer ablations (single-level VQ-VAE; no velocity/acceleration loss terms, each with
   its own graph and interpolators), the interpolator ablations on the full tokenizer (plain
   causal attention; no style vector) and the autoregressive baseline,
3. generates several dances per test track and seed for every row,
4. scores every row against the test dances with :func:`rdkit_dance.metrics.evaluate`, the
   music beats being the test tracks' true beats (the corpus knows them exactly),
5. writes a JSON file and prints the table with mean ± std over seeds and each row's
   training budget.

Rows (paper Table 1: methods; Table 2: tokenizer; Table 3: interpolator):

==========================  ==================================================================
ground truth                new dances from the corpus's own generator on the test music (a
                            second dancer): the noise floor of every metric at this set size
ours                        Rhythm Dancer: graph walk + interpolators + VQ-VAE-2 decoder
graph + linear              graph walk, key poses linearly interpolated, no network
random key motions          key motions uniform over the graph's nodes, then the interpolators
autoregressive              a causal transformer writes the whole code sequence from music
VQ-VAE (1 level)            Table 2: single-level tokenizer (own graph and interpolators)
no vel/acc loss             Table 2: tokenizer trained with alpha = beta = 0
no joint causal attention   Table 3: interpolators with plain causal attention, no T -> B
no style vector             Table 3: interpolators without S
==========================  ==================================================================

Seeds: every model is trained once (seed 0); the spread is over *generation* seeds (graph
walk, AR sampling, the ground-truth generator's dance seed). Training several times per row
does not fit the CPU budget; say so when quoting the spread.
"""
from __future__ import annotations

import dataclasses
import json
import math
import shutil
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .skeleton import FPS
from .errors import TablesError

__all__ = ["Budget", "BUDGETS", "ROWS", "COLUMNS", "CORRECTED_COLUMNS", "run_tables", "format_results",
           "markdown_table", "load_results", "TablesError", "register_cli", "PAPER_TABLES"]

#: Metric columns, in table order.
COLUMNS = ("FID_k", "FID_g", "Dist_k", "Dist_g", "BAS", "BAS_chance", "PFC")
#: The same FID/Dist on the corrected features (``metrics.kinetic_features(corrected=True)``:
#: no acceleration slip; geometric velocities at the true 1/60 s).
CORRECTED_COLUMNS = ("FID_k_corrected", "FID_g_corrected", "Dist_k_corrected",
                     "Dist_g_corrected")

#: Row key -> label, in table order.
ROWS: dict[str, str] = {
    "gt": "ground truth",
    "ours": "ours",
    "graph_linear": "graph + linear",
    "random_keys": "random key motions",
    "autoregressive": "autoregressive",
    "vqvae_1level": "VQ-VAE (1 level)",
    "no_vel_acc": "no vel/acc loss",
    "no_joint_attention": "no joint causal attention",
    "no_style": "no style vector",
}

#: The paper's numbers on AIST++ (SPEC section 6): FID_k, FID_g, Dist_k, Dist_g, BAS.
PAPER_TABLES: dict[str, Any] = {
    "table1": {
        "Li et al.": [86.43, 20.58, 6.85, 4.93, 0.161],
        "DanceNet": [69.18, 17.76, 2.86, 2.72, 0.143],
        "DanceRevolution": [73.42, 31.01, 3.52, 2.46, 0.195],
        "FACT": [35.35, 12.40, 5.94, 5.30, 0.221],
        "Bailando": [29.26, 10.05, 7.55, 6.30, 0.233],
        "Rhythm Dancer": [28.25, 9.38, 7.53, 6.34, 0.245],
    },
    "table1_columns": ["FID_k", "FID_g", "Dist_k", "Dist_g", "BAS"],
    "table2": {"VQ-VAE": {"FID_k": 29.21, "FID_g": 10.26, "BAS": 0.238},
               "VQ-VAE-2": {"FID_k": 28.25, "FID_g": 9.38, "BAS": 0.245},
               "no velocity/acceleration loss": {"FID_k": 30.56, "FID_g": 9.98, "BAS": 0.215}},
    "table3": {"no joint causal attention": {"FID_k": 78.95, "FID_g": 17.34},
               "joint causal attention (full)": {"FID_k": 28.25, "FID_g": 9.38}},
}

RESULTS_FORMAT = 1


@dataclass(frozen=True)
class Budget:
    """Corpus size, training steps and evaluation size of one run.

    Attributes
    ----------
    name : str
    n_clips : int
        Dances in the corpus (two per music track; a quarter of each style's tracks are test).
    duration : float
        Seconds per clip.
    tokenizer_steps : int
        Steps of each tokenizer (both stages together, split in the preset's ratio).
    style_steps : int
        Steps of the style encoder (shared by every row that uses a style vector).
    interpolator_steps : int
        Steps per level of each interpolator pair.
    ar_steps, ar_context : int
        Steps and context (15 Hz steps) of the autoregressive baseline.
    per_track : int
        Generated dances per test track and seed.
    n_trials : int
        Random beat sets of the BAS chance baseline.
    """

    name: str
    n_clips: int
    duration: float
    tokenizer_steps: int
    style_steps: int
    interpolator_steps: int
    ar_steps: int
    ar_context: int
    per_track: int
    n_trials: int
    dances_per_track: int = 2
    test_fraction: float = 0.25


#: ``full``: what docs/results.md reports; 844 s (14 min) measured on 2 busy CPU cores.
#: ``quick``: plumbing only (tests, notebook): every row, tiny budgets, well under a minute.
BUDGETS: dict[str, Budget] = {
    "full": Budget("full", n_clips=48, duration=12.0, tokenizer_steps=1600, style_steps=200,
                   interpolator_steps=400, ar_steps=600, ar_context=64, per_track=2,
                   n_trials=50),
    "quick": Budget("quick", n_clips=16, duration=4.0, tokenizer_steps=8, style_steps=4,
                    interpolator_steps=4, ar_steps=4, ar_context=16, per_track=1, n_trials=5),
}


# -- training ----------------------------------------------------------------------------------

def _json(path: Path) -> dict:
    return json.loads(path.read_text()) if path.is_file() else {}


def _write_bundle_manifest(folder: Path, preset: str, seed: int, what: str,
                           parts: dict) -> None:
    """Make an ablation folder a loadable bundle (:func:`rdkit_dance.pipeline.load_bundle`)."""
    from . import __version__
    from .pipeline import BUNDLE_FORMAT
    manifest = {"bundle_format": BUNDLE_FORMAT, "rdkit_dance": __version__, "preset": preset,
                "seed": seed, "made_by": "rdkit_dance.tables", "row": what, "parts": parts}
    tmp = folder / "manifest.json.tmp"
    tmp.write_text(json.dumps(manifest, indent=1, default=str))
    tmp.replace(folder / "manifest.json")


def _copy_tokenizer(src: Path, dst: Path) -> None:
    dst.mkdir(parents=True, exist_ok=True)
    for name in ("tokenizer.pt", "metrics.json"):
        if (src / name).is_file():
            shutil.copy2(src / name, dst / name)


def _part(name: str, steps: Any, train_s: Any, wall_s: float, shared: str | None = None) -> dict:
    return {"part": name, "steps": steps, "train_s": None if train_s is None else
            round(float(train_s), 1), "wall_s": round(wall_s, 1), "shared_with": shared}


class _Trainer:
    """Trains each model once, in the order rows need them, and remembers what it cost."""

    def __init__(self, corpus: Path, models: Path, preset: str, budget: Budget, seed: int,
                 progress: bool, log: Callable[[str], None]) -> None:
        self.corpus, self.models, self.preset = corpus, models, preset
        self.budget, self.seed, self.progress, self.log = budget, seed, progress, log
        self.parts: dict[str, dict] = {}
        self.bundles: dict[str, Path] = {}

    def full(self) -> Path:
        if "full" in self.bundles:
            return self.bundles["full"]
        from .pipeline import train_all
        b = self.budget
        out = self.models / "full"
        self.log(f"training the full model ({b.tokenizer_steps} tokenizer, {b.style_steps} "
                 f"style, {b.interpolator_steps}/level interpolator steps)")
        t = time.perf_counter()
        train_all(self.corpus, out, preset=self.preset, seed=self.seed,
                  tokenizer_steps=b.tokenizer_steps, style_steps=b.style_steps,
                  interpolator_steps=b.interpolator_steps, progress=self.progress)
        wall = time.perf_counter() - t
        man = _json(out / "manifest.json")
        secs = man.get("training_seconds", {})
        tok = _json(out / "tokenizer" / "metrics.json")
        sty = _json(out / "interpolator" / "style" / "metrics.json")
        itp = _json(out / "interpolator" / "metrics.json")
        self.parts["tokenizer"] = _part("tokenizer (VQ-VAE-2)", tok.get("steps"),
                                        tok.get("train_seconds"), secs.get("tokenizer", wall))
        self.parts["style"] = _part("style encoder", sty.get("steps"), sty.get("train_seconds"),
                                    0.0)
        self.parts["interpolators"] = _part(
            "interpolators (top + bottom)", itp.get("steps"), itp.get("train_seconds"),
            secs.get("style_and_interpolators", 0.0))
        self.parts["tokenizer"]["tokenizer_mpjpe_m"] = tok.get("mpjpe_m")
        self.bundles["full"] = out
        return out

    @property
    def style_dir(self) -> Path:
        return self.full() / "interpolator" / "style"

    def _interpolators(self, key: str, folder: Path, tokenizer_dir: Path, **overrides: Any) -> dict:
        from .interpolator_train import train_interpolator
        b = self.budget
        t = time.perf_counter()
        style = {} if overrides.get("use_style", True) is False else {"style_dir": self.style_dir}
        m = train_interpolator(self.corpus, tokenizer_dir, folder / "interpolator",
                               preset=self.preset, seed=self.seed,
                               steps=b.interpolator_steps, progress=self.progress,
                               **style, **overrides)
        return _part(f"interpolators ({key})", m.get("steps"), m.get("train_seconds"),
                     time.perf_counter() - t)

    def tokenizer_ablation(self, key: str, **overrides: Any) -> Path:
        """Own tokenizer, graph and interpolators (the shared style encoder)."""
        if key in self.bundles:
            return self.bundles[key]
        from .datasets import load_corpus
        from .graph import build_graph_from_corpus
        from .train import train_tokenizer
        from .vqvae import Tokenizer
        self.full()
        folder = self.models / key
        self.log(f"training the {ROWS[key]} ablation ({overrides})")
        t = time.perf_counter()
        tm = train_tokenizer(self.corpus, folder / "tokenizer", preset=self.preset,
                             seed=self.seed, steps=self.budget.tokenizer_steps,
                             progress=self.progress, **overrides)
        tok_part = _part(f"tokenizer ({overrides})", tm.get("steps"), tm.get("train_seconds"),
                         time.perf_counter() - t)
        tok_part["tokenizer_mpjpe_m"] = tm.get("mpjpe_m")
        graph = build_graph_from_corpus(load_corpus(self.corpus), Tokenizer.load(folder / "tokenizer"),
                                        beats="true", split="train")
        graph.save(folder / "graph.json")
        itp_part = self._interpolators(key, folder, folder / "tokenizer")
        self.parts[f"{key}:tokenizer"] = tok_part
        self.parts[f"{key}:interpolators"] = itp_part
        _write_bundle_manifest(folder, self.preset, self.seed, key,
                               {"tokenizer_overrides": overrides})
        self.bundles[key] = folder
        return folder

    def interpolator_ablation(self, key: str, **overrides: Any) -> Path:
        """The full tokenizer and graph, own interpolators."""
        if key in self.bundles:
            return self.bundles[key]
        full = self.full()
        folder = self.models / key
        self.log(f"training the {ROWS[key]} ablation ({overrides})")
        _copy_tokenizer(full / "tokenizer", folder / "tokenizer")
        shutil.copy2(full / "graph.json", folder / "graph.json")
        self.parts[f"{key}:interpolators"] = self._interpolators(key, folder, folder / "tokenizer",
                                                                  **overrides)
        _write_bundle_manifest(folder, self.preset, self.seed, key,
                               {"interpolator_overrides": overrides})
        self.bundles[key] = folder
        return folder

    def autoregressive(self) -> Path:
        if "autoregressive" in self.bundles:
            return self.bundles["autoregressive"]
        from .baselines import train_ar
        full = self.full()
        out = self.models / "autoregressive"
        self.log(f"training the autoregressive baseline ({self.budget.ar_steps} steps)")
        t = time.perf_counter()
        m = train_ar(self.corpus, full / "tokenizer", out, preset=self.preset, seed=self.seed,
                     steps=self.budget.ar_steps, context=self.budget.ar_context,
                     progress=self.progress)
        self.parts["autoregressive"] = _part("AR transformer", m.get("steps"),
                                             m.get("train_seconds"), time.perf_counter() - t)
        self.bundles["autoregressive"] = out
        return out

    def budget_of(self, row: str) -> list[dict]:
        """The training parts a row's dances depend on (shared parts say with whom)."""
        if row == "gt":
            return []
        p = self.parts
        full = [p["tokenizer"], p["style"], p["interpolators"]]
        if row == "ours":
            return full
        if row == "graph_linear":
            return [dict(p["tokenizer"], shared_with="ours")]
        if row == "random_keys":
            return [dict(x, shared_with="ours") for x in full]
        if row == "autoregressive":
            return [dict(p["tokenizer"], shared_with="ours"), p["autoregressive"]]
        if row in ("vqvae_1level", "no_vel_acc"):
            return [p[f"{row}:tokenizer"], dict(p["style"], shared_with="ours"),
                    p[f"{row}:interpolators"]]
        tail = [] if row == "no_style" else [dict(p["style"], shared_with="ours")]
        return [dict(p["tokenizer"], shared_with="ours")] + tail + [p[f"{row}:interpolators"]]


# -- generation -------------------------------------------------------------------------------

@dataclass
class _Track:
    """A test track: its music (with tracked beats), true beats, genre and reference dances."""

    name: str
    music: Any
    genre: str
    true_beat_frames: np.ndarray
    beat_times: np.ndarray
    n_frames: int
    gt: list


def _test_tracks(corpus_dir: Path) -> list[_Track]:
    from .audio import load_music
    from .datasets import load_corpus
    corpus = load_corpus(corpus_dir)
    by_music: dict[str, list] = {}
    for c in corpus.test:
        if c.music is None:
            raise TablesError(f"{corpus_dir}: test clip {c.name!r} has no music")
        by_music.setdefault(str(c.music), []).append(c)
    tracks = []
    for path, clips in sorted(by_music.items()):
        dances = [c.load_dance(fps=FPS) for c in clips]
        n = min(d.n_frames for d in dances)
        bt = np.asarray(clips[0].extra.get("beat_times", []), dtype=np.float64)
        m = load_music(path, fps=FPS)
        if len(bt):
            frames = np.unique(np.round(bt * FPS).astype(np.int64))
        else:  # a corpus without true beats: the beat tracker's
            frames = np.asarray(m.beat_frames, dtype=np.int64)
        frames = frames[(frames >= 0) & (frames < n)]
        tracks.append(_Track(Path(path).stem, m, clips[0].genre, frames, bt, n,
                             [d.replace(beat_frames=frames) for d in dances]))
    return tracks


def _gen_seed(seed: int, track: int, k: int, per_track: int) -> int:
    return 1000 * int(seed) + per_track * track + k


def _generator(row: str, trainer: _Trainer) -> Callable[[_Track, int], Any]:
    """``make(track, seed) -> Dance`` for a row (training what it needs first)."""
    from .pipeline import generate, load_bundle
    if row == "gt":
        from .synth import synth_dance

        def make(tr: _Track, seed: int) -> Any:
            # Another dancer from the corpus's generator on the same music (a seed the corpus
            # did not use: make_corpus draws its dance seeds below 2**31).
            d, _ = synth_dance(tr.genre, tr.beat_times, tr.n_frames, seed=2 ** 31 + seed)
            return d
        return make
    if row == "autoregressive":
        from .baselines import ar_dance, load_ar
        from .vqvae import Tokenizer
        model = load_ar(trainer.autoregressive())
        tok = Tokenizer.load(trainer.full() / "tokenizer")
        return lambda tr, seed: ar_dance(tr.music, model, tok, genre=tr.genre, seed=seed)
    if row in ("ours", "graph_linear", "random_keys"):
        folder = trainer.full()
    elif row == "vqvae_1level":
        folder = trainer.tokenizer_ablation(row, levels=1)
    elif row == "no_vel_acc":
        folder = trainer.tokenizer_ablation(row, alpha=0.0, beta=0.0)
    elif row == "no_joint_attention":
        folder = trainer.interpolator_ablation(row, attention="plain")
    elif row == "no_style":
        folder = trainer.interpolator_ablation(row, use_style=False)
    else:
        raise TablesError(f"unknown row {row!r}")
    bundle = load_bundle(folder)
    if row == "graph_linear":
        from .baselines import graph_linear_dance
        return lambda tr, seed: graph_linear_dance(tr.music, bundle, genre=tr.genre, seed=seed)
    if row == "random_keys":
        from .baselines import random_keys_dance
        return lambda tr, seed: random_keys_dance(tr.music, bundle, genre=tr.genre, seed=seed)
    return lambda tr, seed: generate(tr.music, genre=tr.genre, seed=seed, bundle=bundle)


# -- evaluation -------------------------------------------------------------------------------

def _ref_features(ref: list) -> dict:
    """Kinetic and geometric features of the reference set, reference and corrected
    variants, with the masks of the features that vary over it."""
    from .metrics import geometric_features, kinetic_features
    out = {}
    for suffix, corrected in (("", False), ("_corrected", True)):
        for level, extract in (("k", kinetic_features), ("g", geometric_features)):
            f = np.stack([extract(d, corrected=corrected) for d in ref])
            out[level + suffix] = f
            out[level + suffix + "_keep"] = _varying_features(f)
    return out


def _evaluate(pred: list, beats: list, ref: list, ref_feats: dict, n_trials: int,
              seed: int) -> tuple[dict, list]:
    """One row and seed: :func:`metrics.evaluate` (reference features), then FID and Dist
    without the features that are constant over the reference set (see
    :func:`_varying_features`), and FID/Dist on the corrected features (``*_corrected``)."""
    from .metrics import diversity, evaluate, fid, geometric_features, kinetic_features
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = evaluate(pred, ref, music_beats=beats, n_trials=n_trials, seed=seed)
        out = {c: (None if r[c] is None else float(r[c])) for c in COLUMNS}
        for level in ("k", "g"):
            out[f"FID_{level}_all"] = out[f"FID_{level}"]
            out[f"Dist_{level}_all"] = out[f"Dist_{level}"]
        for suffix, corrected in (("", False), ("_corrected", True)):
            for level, extract in (("k", kinetic_features), ("g", geometric_features)):
                keep = ref_feats[level + suffix + "_keep"]
                if not suffix and keep.all():
                    continue                      # evaluate's numbers are the ones
                p = np.stack([extract(d, corrected=corrected) for d in pred])[:, keep]
                g = ref_feats[level + suffix][:, keep]
                out[f"FID_{level}{suffix}"] = fid(p, g)
                out[f"Dist_{level}{suffix}"] = diversity(p, g)
    msgs = sorted({str(w.message) for w in caught if "constant over the ground truth"
                   not in str(w.message)})
    out.update(n_pred=r["n_pred"], n_gt=r["n_gt"])
    return out, msgs


def _varying_features(feats: np.ndarray) -> np.ndarray:
    """Mask of the features that vary over the reference set.

    A feature with the same value in every reference dance has std 0; the reference code
    divides by 1e-10 and one generated dance that differs there swamps FID and Dist (values
    of 1e8 and more, see docs/metrics.md). On our synthetic corpus this happens for some
    geometric features (five in docs/results.json's ``features_left_out``: e.g. the chest
    "moving along" the spine, which the synthetic spine never does). The table leaves such
    features out and keeps the all-feature figures in the JSON as ``FID_g_all`` /
    ``Dist_g_all``.
    """
    return np.asarray(feats).std(axis=0) > 1e-12


def _summary(per_seed: list[dict]) -> tuple[dict, dict]:
    """Mean and std (ddof 1) over seeds of every metric in the per-seed dicts."""
    keys = [k for k in per_seed[0] if k not in ("seed", "n_pred", "n_gt")] if per_seed else []
    mean, std = {}, {}
    for c in list(COLUMNS) + [k for k in keys if k not in COLUMNS]:
        v = np.array([s[c] for s in per_seed if s.get(c) is not None], dtype=np.float64)
        mean[c] = float(v.mean()) if len(v) else None
        std[c] = float(v.std(ddof=1)) if len(v) > 1 else (0.0 if len(v) else None)
    return mean, std


def _check_request(rows: Sequence[str], seeds: Sequence[int], budget: Any) -> tuple[list, list, Budget]:
    rows = list(rows)
    unknown = [r for r in rows if r not in ROWS]
    if unknown:
        raise TablesError(f"unknown row(s) {unknown}; choose from {list(ROWS)}")
    if not rows:
        raise TablesError("no rows to compute")
    seeds = [int(s) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise TablesError(f"seeds must be distinct non-negative integers, got {seeds}")
    if isinstance(budget, str):
        if budget not in BUDGETS:
            raise TablesError(f"unknown budget {budget!r}; choose from {list(BUDGETS)} or pass "
                              "a Budget")
        budget = BUDGETS[budget]
    if not isinstance(budget, Budget):
        raise TablesError(f"budget must be a name or a Budget, got {type(budget).__name__}")
    return rows, seeds, budget


def run_tables(out_dir: str | Path, n_clips: int | None = None, seeds: Sequence[int] = (0, 1, 2),
               preset: str = "tiny", budget: str | Budget = "full",
               rows: Sequence[str] | None = None, json_path: str | Path | None = None,
               corpus_seed: int = 0, train_seed: int = 0, progress: bool = False,
               log: Callable[[str], None] | None = print, **budget_overrides: Any) -> dict:
    """Compute the paper's tables on a fresh sample corpus (see the module docstring).

    Parameters
    ----------
    out_dir : str or Path
        Work folder: ``corpus/``, ``models/<row>/`` (each a loadable bundle), ``results.json``.
        Re-running with the same folder reuses the corpus and resumes/reuses trained models.
    n_clips : int, optional
        Corpus size (dances); default the budget's. Two dances per track, a quarter of each
        style's tracks held out: 48 clips give 8 test tracks and 16 reference dances.
    seeds : sequence of int
        Generation seeds; the table shows mean ± std over them.
    preset : {'tiny', 'paper'}
        Model sizes.
    budget : {'full', 'quick'} or Budget
        Steps and sizes (:data:`BUDGETS`); keyword arguments override its fields.
    rows : sequence of str, optional
        Row keys (:data:`ROWS`) to compute; default all. Only what they need is trained.
    json_path : str or Path, optional
        Also write the result here (e.g. ``docs/results.json``).
    corpus_seed, train_seed : int
        Seeds of the corpus and of every model's training.
    progress : bool
        Progress bars while training.
    log : callable or None
        Where progress lines go (default ``print``).

    Returns
    -------
    dict
        ``rows`` (per row: ``label``, ``per_seed`` metric dicts, ``mean``, ``std``,
        ``training`` parts with steps and seconds, ``warnings``, ``error``), ``reference``
        (the test dances' own Dist/BAS/PFC), ``corpus``, ``budget``, ``paper``, ``command``.

    Raises
    ------
    TablesError
        Unknown row or budget, bad seeds, a corpus without test music.
    """
    from . import __version__
    from .datasets import load_corpus
    from .metrics import beat_align_chance, beat_align_score, diversity, pfc
    from .synth import make_corpus
    t_start = time.perf_counter()
    source = _source_version()          # the code as imported now, not after an hour's run
    say = log or (lambda s: None)
    rows, seeds, budget = _check_request(rows if rows is not None else list(ROWS), seeds, budget)
    if n_clips is not None:
        budget_overrides["n_clips"] = int(n_clips)
    if budget_overrides:
        budget = dataclasses.replace(budget, **budget_overrides)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    # 1. The corpus (reused when the same one is already there).
    corpus_dir = out / "corpus"
    want = {"seed": corpus_seed, "duration": float(budget.duration),
            "dances_per_track": budget.dances_per_track,
            "test_fraction": float(budget.test_fraction), "n_clips": budget.n_clips}
    have = _json(corpus_dir / "corpus.json")
    have = {k: have.get(k) for k in want} | {"n_clips": len(have.get("clips", []))}
    if have != want:
        say(f"making the corpus: {budget.n_clips} clips of {budget.duration:g} s")
        if corpus_dir.exists():
            shutil.rmtree(corpus_dir)
        make_corpus(corpus_dir, n_clips=budget.n_clips, seed=corpus_seed,
                    duration=budget.duration, audio_format="wav",
                    dances_per_track=budget.dances_per_track,
                    test_fraction=budget.test_fraction)
    corpus = load_corpus(corpus_dir)
    tracks = _test_tracks(corpus_dir)
    ref = [d for tr in tracks for d in tr.gt]
    if len(ref) < 2:
        raise TablesError(f"{corpus_dir}: {len(ref)} test dance(s); the metrics need at least 2 "
                          "(use more clips: every style needs 2+ tracks for a test split)")
    say(f"corpus: {len(corpus.train)} train / {len(corpus.test)} test dances, "
        f"{len(tracks)} test tracks; {budget.per_track} dance(s) per track and seed")

    # The reference set's own figures (what a "ground truth" row usually shows).
    ref_feats = _ref_features(ref)
    kg, gg = ref_feats["k"], ref_feats["g"]
    reference = {"n": len(ref),
                 "Dist_k": diversity(kg[:, ref_feats["k_keep"]], kg[:, ref_feats["k_keep"]]),
                 "Dist_g": diversity(gg[:, ref_feats["g_keep"]], gg[:, ref_feats["g_keep"]]),
                 "BAS": float(np.mean([beat_align_score(d, d.beat_frames) for d in ref])),
                 "BAS_chance": float(np.mean([beat_align_chance(d, d.beat_frames,
                                                                n_trials=budget.n_trials, seed=k)
                                              for k, d in enumerate(ref)])),
                 "PFC": float(np.mean([pfc(d) for d in ref]))}

    # 2-4. Train, generate, evaluate, row by row.
    trainer = _Trainer(corpus_dir, out / "models", preset, budget, train_seed, progress, say)
    results: dict[str, dict] = {}
    for row in rows:
        entry: dict[str, Any] = {"label": ROWS[row], "per_seed": [], "warnings": [],
                                 "error": None}
        t_row = time.perf_counter()
        try:
            make = _generator(row, trainer)
            t_gen = time.perf_counter()
            for s in seeds:
                pred, beats = [], []
                for ti, tr in enumerate(tracks):
                    for k in range(budget.per_track):
                        d = make(tr, _gen_seed(s, ti, k, budget.per_track))
                        if d.n_frames > tr.n_frames:
                            d = d.slice(0, tr.n_frames)
                        pred.append(d)
                        beats.append(tr.true_beat_frames[tr.true_beat_frames < d.n_frames - 1])
                scores, msgs = _evaluate(pred, beats, ref, ref_feats, budget.n_trials, s)
                entry["per_seed"].append({"seed": s, **scores})
                entry["warnings"].extend(m for m in msgs if m not in entry["warnings"])
            entry["generate_and_eval_s"] = round(time.perf_counter() - t_gen, 1)
            entry["mean"], entry["std"] = _summary(entry["per_seed"])
        except Exception as exc:  # one broken row must not lose the others' hour of work
            entry["error"] = f"{type(exc).__name__}: {exc}"
            say(f"  {ROWS[row]}: FAILED ({entry['error']})")
        entry["training"] = trainer.budget_of(row) if entry["error"] is None else []
        entry["row_s"] = round(time.perf_counter() - t_row, 1)
        results[row] = entry
        if entry["error"] is None:
            m = entry["mean"]
            say(f"  {ROWS[row]}: FID_k {m['FID_k']:.3g}, FID_g {m['FID_g']:.3g}, "
                f"BAS {m['BAS']:.3f} (chance {m['BAS_chance']:.3f}) [{entry['row_s']:.0f} s]")

    n_gen = len(tracks) * budget.per_track
    result = {
        "format": RESULTS_FORMAT, "rdkit_dance": __version__, "source": source,
        "command": _command(out_dir, budget, seeds, preset, rows, json_path),
        "preset": preset, "budget": dataclasses.asdict(budget), "seeds": seeds,
        "train_seed": train_seed, "corpus_seed": corpus_seed,
        "corpus": {"train_dances": len(corpus.train), "test_dances": len(corpus.test),
                   "test_tracks": [t.name for t in tracks], "reference_dances": len(ref),
                   "generated_per_seed": n_gen, "duration_s": budget.duration,
                   "music_beats": "true beats of the test tracks (60 fps frames)"},
        "features_left_out": {
            "kinetic": np.flatnonzero(~ref_feats["k_keep"]).tolist(),
            "geometric": np.flatnonzero(~ref_feats["g_keep"]).tolist(),
            "why": "constant over the reference dances (std 0): the reference code divides "
                   "them by 1e-10 and they swamp FID/Dist; the all-feature values are kept "
                   "per seed as FID_k_all, Dist_k_all, FID_g_all, Dist_g_all"},
        "reference": reference, "columns": list(COLUMNS), "rows": results,
        "paper": PAPER_TABLES, "total_s": round(time.perf_counter() - t_start, 1),
        "timing_note": "seconds measured on the machine that ran the command (2 shared CPU "
                       "cores for docs/results.json: measured under load)",
    }
    text = json.dumps(result, indent=1, default=_jsonable)
    (out / "results.json").write_text(text)
    if json_path is not None:
        jp = Path(json_path)
        jp.parent.mkdir(parents=True, exist_ok=True)
        tmp = jp.with_name(jp.name + ".tmp")
        tmp.write_text(text)
        tmp.replace(jp)
    return json.loads(text)


def _source_version() -> dict:
    """The git commit of the package that made the numbers (None outside a checkout), and
    whether its ``rdkit_dance/`` had uncommitted changes."""
    import subprocess
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                              text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "rdkit_dance"], cwd=root,
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    if head.returncode != 0:
        return {"commit": None, "dirty": None}
    return {"commit": head.stdout.strip(), "dirty": bool(dirty.stdout.strip())}


def _jsonable(x: Any) -> Any:
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def _command(out_dir: Any, budget: Budget, seeds: list, preset: str, rows: list,
             json_path: Any) -> str:
    parts = ["rdkit-dance tables", f"--out {out_dir}"]
    if budget.name == "quick":
        parts.append("--quick")
    base = BUDGETS.get(budget.name)
    if base is not None and budget.n_clips != base.n_clips:
        parts.append(f"--clips {budget.n_clips}")
    if seeds != [0, 1, 2]:
        parts.append("--seeds " + " ".join(map(str, seeds)))
    if preset != "tiny":
        parts.append(f"--preset {preset}")
    if rows != list(ROWS):
        parts.append("--rows " + " ".join(rows))
    if json_path is not None:
        parts.append(f"--json {json_path}")
    return " ".join(parts)


# -- presenting -------------------------------------------------------------------------------

def load_results(path: str | Path) -> dict:
    """Read a results file written by :func:`run_tables` (e.g. ``docs/results.json``).

    Raises
    ------
    TablesError
        Missing file, not JSON, or not a results file of this format.
    """
    p = Path(path)
    if not p.is_file():
        raise TablesError(f"{p}: no such results file (make it with `rdkit-dance tables`)")
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise TablesError(f"{p}: not valid JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != RESULTS_FORMAT or "rows" not in data:
        raise TablesError(f"{p}: not an rdkit_dance results file (format {RESULTS_FORMAT})")
    return data


def _cell(mean: Any, std: Any, col: str) -> str:
    if mean is None:
        return "-"
    if not math.isfinite(mean):
        return str(mean)
    if abs(mean) >= 1e4:
        return f"{mean:.2e}"
    digits = 3 if col.startswith("BAS") else 2
    s = f"{mean:.{digits}f}"
    if std is not None:
        s += f" ± {std:.{digits}f}"
    return s


def _budget_text(parts: list[dict]) -> str:
    if not parts:
        return "none"
    own = [p for p in parts if not p.get("shared_with")]
    steps = []
    for p in parts:
        st = p.get("steps")
        if isinstance(st, dict):
            st = "+".join(str(v) for v in st.values())
        name = p["part"].split(" (")[0].replace("interpolators", "interp").replace(
            "tokenizer", "tok").replace("style encoder", "style").replace("AR transformer", "AR")
        steps.append(f"{name} {st}")
    secs = sum(p.get("train_s") or 0.0 for p in parts)
    own_s = sum(p.get("train_s") or 0.0 for p in own)
    shared = "" if len(own) == len(parts) else f", {own_s:.0f} s own"
    return f"{', '.join(steps)} steps; {secs:.0f} s{shared}"


def _rows(result: dict, columns: Sequence[str], budget: bool) -> tuple[list[str], list[list[str]]]:
    head = ["method"] + [c.replace("_corrected", "*") for c in columns] + \
        (["training budget"] if budget else [])
    body = []
    for r in result["rows"].values():
        if r.get("error"):
            body.append([r["label"], f"failed: {r['error']}"] + [""] * (len(head) - 2))
            continue
        cells = [r["label"]] + [_cell(r["mean"].get(c), r["std"].get(c), c) for c in columns]
        if budget:
            cells.append(_budget_text(r.get("training", [])))
        body.append(cells)
    return head, body


def format_results(result: dict, budget: bool = True,
                   columns: Sequence[str] = COLUMNS) -> str:
    """An aligned text table of :func:`run_tables`' result (mean ± std over seeds).

    ``columns=CORRECTED_COLUMNS`` shows FID/Dist on the corrected features (marked ``*``).
    """
    head, body = _rows(result, columns, budget)
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
    last = len(head) - 1 if budget else -1

    def line(cells: list[str]) -> str:
        return "  ".join(x.ljust(w) if i in (0, last) else x.rjust(w)
                         for i, (x, w) in enumerate(zip(cells, widths)))
    lines = [line(head)] + [line(b) for b in body]
    ref = result.get("reference", {})
    c = result.get("corpus", {})
    nan = float("nan")
    lines.append(f"({len(result.get('seeds', []))} seeds; {c.get('generated_per_seed')} generated "
                 f"vs {c.get('reference_dances')} reference dances per seed; reference set: "
                 f"Dist_k {ref.get('Dist_k', nan):.2f}, Dist_g {ref.get('Dist_g', nan):.2f}, "
                 f"BAS {ref.get('BAS', nan):.3f} (chance {ref.get('BAS_chance', nan):.3f}), "
                 f"PFC {ref.get('PFC', nan):.2f})")
    return "\n".join(lines)


def markdown_table(result: dict, budget: bool = True,
                   columns: Sequence[str] = COLUMNS) -> str:
    """The same table as GitHub markdown (for ``docs/results.md``)."""
    head, body = _rows(result, columns, budget)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(b) + " |" for b in body]
    return "\n".join(lines)


# -- command line -------------------------------------------------------------------------------

def _cmd_tables(args: Any) -> int:
    budget = "quick" if args.quick else "full"
    result = run_tables(args.out, n_clips=args.clips, seeds=args.seeds, preset=args.preset,
                        budget=budget, rows=args.rows, json_path=args.json,
                        progress=not args.quiet, log=None if args.quiet else print)
    print(format_results(result))
    print("\nFID and Dist on the corrected features (*):")
    print(format_results(result, budget=False, columns=CORRECTED_COLUMNS))
    for r in result["rows"].values():
        for w in r.get("warnings", []):
            print(f"warning ({r['label']}): {w}")
    print(f"results -> {Path(args.out) / 'results.json'}"
          + (f" and {args.json}" if args.json else "") + f" ({result['total_s']:.0f} s)")
    return 0


def register_cli(sub: Any) -> None:
    """``rdkit-dance tables``."""
    p = sub.add_parser("tables", help="the paper's tables on a fresh sample corpus",
                       description="Make a corpus, train every row's models, generate for the "
                                   "test music with several seeds and print FID_k, FID_g, "
                                   "Dist_k, Dist_g, BAS (with chance), PFC per row. About "
                                   "15 minutes on 2 CPU cores; --quick for a plumbing check.")
    p.add_argument("--out", default="rdkit_dance_tables", help="work folder (default %(default)s)")
    p.add_argument("--quick", action="store_true", help="tiny budgets (under a minute)")
    p.add_argument("--clips", type=int, default=None, help="corpus size (dances)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--preset", default="tiny", choices=["tiny", "paper"])
    p.add_argument("--rows", nargs="+", default=None, choices=list(ROWS), metavar="ROW",
                   help=f"rows to compute (default all: {' '.join(ROWS)})")
    p.add_argument("--json", default=None, help="also write the result here, e.g. "
                                                "docs/results.json")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_tables)


if __name__ == "__main__":  # pragma: no cover
    import sys

    from .cli import main
    sys.exit(main(["tables"] + sys.argv[1:]))
