"""Training a whole bundle: every model of :func:`rdkit_dance.generate` on one corpus folder.

``rdkit-dance train all`` runs :func:`train_all`: the corpus is checked and given its beats,
then tokenizer -> transition graph -> style encoder -> interpolators, each stage resumable
from its own checkpoints, and the folder is sealed with a manifest
(:func:`rdkit_dance.bundle.write_manifest`) that :func:`rdkit_dance.load_bundle` verifies.
Generation itself (the paper's figure 1) is :mod:`rdkit_dance.pipeline`, which never trains.
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, Callable, Mapping

__all__ = ["train_all", "check_root_from_feet", "root_check_summary", "CHECK_CLIPS",
           "CHECK_SECONDS"]

#: check_root_from_feet dances at most this many training clips (spread evenly over the split),
#: each for at most this many seconds: 3.5 s on a CPU for the salsa's 22. The first 8
#: clips alone (all one dancer of the salsa's two) chose the other way.
CHECK_CLIPS, CHECK_SECONDS = 24, 30.0


def train_all(corpus_dir: str | Path, out_dir: str | Path, preset: str = "tiny", seed: int = 0,
              tokenizer_steps: int | None = None, style_steps: int | None = None,
              interpolator_steps: int | None = None, progress: bool = True,
              resume: bool = True, beat_options: Mapping[str, Any] | None = None,
              log: Callable[[str], Any] | None = None,
              tokenizer_options: Mapping[str, Any] | None = None) -> Path:
    """Train every model on a corpus folder and write a bundle (``rdkit-dance train all``).

    First the whole corpus is checked and every clip gets its beats
    (:func:`rdkit_dance.datasets.prepare_corpus`: every problem reported at once, before any
    training; clips without beat times have their music tracked once, with
    ``beat_options``, and cached in ``beats.json``, or without music take the motion's own
    beats). Then the stages, each resumable from its own checkpoints: tokenizer (paper 2.1)
    -> transition graph (key motions at those beats, train split; paper 2.2) -> style encoder
    and interpolators (paper 2.3). The manifest records versions, the preset, the data (with
    where the beats came from), how long each stage took and the held-out figures.

    Parameters
    ----------
    corpus_dir : str or Path
        The corpus folder (its ``corpus.json``); every model trains on its train split.
    out_dir : str or Path
        The bundle folder to write (created; a previous run's checkpoints there resume).
    preset : str
        Model sizes of every stage (``tiny``: CPU minutes; ``paper``: the paper's, GPU).
    seed : int
        Seed of every stage's training.
    tokenizer_steps, style_steps, interpolator_steps : int, optional
        Training steps per stage (default: the preset's). Without ``style_steps`` the style
        encoder is trained by :func:`rdkit_dance.train.train_interpolator` with the preset's
        steps.
    progress : bool
        Progress bars.
    resume : bool
        Resume each stage from its checkpoint in ``out_dir`` if there is one.
    beat_options : dict, optional
        Keyword arguments of :func:`rdkit_dance.audio.load_music` for the music that is
        tracked (:func:`rdkit_dance.cli.beats.beat_options_from_args` makes them from the
        command line's beat options).
    log : callable, optional
        Receives a line per beat-finding decision (default: none).
    tokenizer_options : dict, optional
        :class:`~rdkit_dance.vqvae.TokenizerConfig` fields over the preset's (e.g.
        ``{"augment": True}``; benchmarks/bench_real.py).

    Returns
    -------
    Path
        The bundle folder (load it with :func:`rdkit_dance.load_bundle`).

    Raises
    ------
    rdkit_dance.errors.CorpusError
        Listing every problem of the corpus, before any training.
    """
    import platform

    import torch

    from ..bundle import write_manifest
    from ..datasets import prepare_corpus
    from ..graph import build_graph_from_corpus
    from ..interpolator import GENERATION_PRESETS
    from ..vqvae import Tokenizer, TokenizerConfig
    from .interpolator import train_interpolator
    from .style_encoder import train_style
    from .tokenizer import train_tokenizer

    out = Path(out_dir)
    seconds: dict[str, float] = {}
    t = time.perf_counter()
    # The whole corpus is checked, and every clip gets its beats, before any training.
    tok_options = dict(tokenizer_options or {})
    corpus = prepare_corpus(corpus_dir, beat_options,
                            window=TokenizerConfig.preset(preset, **tok_options).window,
                            cache_dir=out, progress=progress, log=log)
    out.mkdir(parents=True, exist_ok=True)
    seconds["check_and_beats"] = time.perf_counter() - t

    # Every stage takes the checked corpus with its beats, not the folder again.
    t = time.perf_counter()
    tok_metrics = train_tokenizer(corpus, out / "tokenizer", preset=preset, seed=seed,
                                  steps=tokenizer_steps, resume=resume, progress=progress,
                                  **tok_options)
    seconds["tokenizer"] = time.perf_counter() - t

    t = time.perf_counter()
    tokenizer = Tokenizer.load(out / "tokenizer")
    graph = build_graph_from_corpus(corpus, tokenizer, beats="true", split="train")
    graph.save(out / "graph.json")
    seconds["graph"] = time.perf_counter() - t

    t = time.perf_counter()
    kw: dict[str, Any] = {} if interpolator_steps is None else {"steps": interpolator_steps}
    if len({c.genre for c in corpus.train}) < 2:
        # A style encoder learns to tell genres apart: with one genre there is nothing to
        # learn, so the interpolators go without the style vector (the Table 3 ablation).
        kw["use_style"] = False
        if log:
            log(f"one genre ({corpus.train[0].genre}): no style encoder; the interpolators "
                "are trained without a style vector")
    elif style_steps is not None:
        train_style(corpus, out / "interpolator" / "style", preset=preset, seed=seed,
                    steps=style_steps, resume=resume, progress=progress)
        kw["style_dir"] = out / "interpolator" / "style"
    interp_metrics = train_interpolator(corpus, out / "tokenizer", out / "interpolator",
                                        preset=preset, seed=seed, resume=resume,
                                        progress=progress, **kw)
    seconds["style_and_interpolators"] = time.perf_counter() - t

    generation = dict(GENERATION_PRESETS.get(preset, {}))
    manifest = {
        "torch": torch.__version__, "python": platform.python_version(), "preset": preset,
        "seed": seed,
        "data": {"corpus": str(corpus.root), "clips": len(corpus),
                 "train_clips": len(corpus.train), "test_clips": len(corpus.test),
                 "genres": corpus.genres, "info": corpus.info},
        "training_seconds": {k: round(v, 1) for k, v in seconds.items()},
        "graph": graph.summary(),
        # How generate() walks and decodes with this bundle (pipeline.generation_options).
        "generation": generation,
        "metrics": {"tokenizer": tok_metrics, "interpolator": interp_metrics},
        "command": f"rdkit-dance train all --data {corpus.root} --preset {preset} --out "
                   f"{out_dir} --seed {seed}",
    }
    # Atomic, with the sha256 and size of every model file (checked by load_bundle).
    write_manifest(out, json.loads(json.dumps(manifest, default=str)))
    if generation.get("root_from_feet"):
        # The preset asks for the root's path from the feet: kept only if, on the training
        # clips, it brings the generated dances' travel nearer the dancers'.
        t = time.perf_counter()
        check = check_root_from_feet(out, corpus, seed=seed)
        generation["root_from_feet"] = check["kept"]
        manifest["generation_checks"] = {"root_from_feet": check}
        manifest["training_seconds"]["generation_checks"] = round(time.perf_counter() - t, 1)
        write_manifest(out, json.loads(json.dumps(manifest, default=str)))
        if log:
            log(root_check_summary(check))
    return out


def root_check_summary(check: Mapping[str, Any]) -> str:
    """The line ``train all`` prints for a :func:`check_root_from_feet` result."""
    r = check["root_speed_ratio"]
    if not check["clips"]:
        return ("root path: the decoder's (no training clip could be danced to check the "
                "feet's)")
    return (f"root path: {'the feet' if check['kept'] else 'the decoder'}'s (generated dances "
            f"on {check['clips']} training clips travel at {r['decoder']:.2f} of the dancers' "
            f"speed with the decoder's path, {r['feet']:.2f} with the feet's)")


def _root_speed(joints: Any, fps: float) -> float:
    """Mean speed of the root over the floor, m/s."""
    import numpy as np
    j = np.asarray(joints, np.float64)
    return float(np.linalg.norm(np.diff(j[:, 0, [0, 2]], axis=0), axis=-1).mean() * fps)


def check_root_from_feet(bundle: Any, corpus: Any, seed: int = 0) -> dict[str, Any]:
    """Whether a bundle's dances should take the root's path from the feet
    (:func:`rdkit_dance.contact.root_from_feet`, the generation option ``root_from_feet``).

    The feet give generated dances the travel of their steps where the velocity decoder gives
    them little: danced on the CMU salsa's training clips, 0.63 of the dancers' root speed
    from the decoder and 1.12 from the feet. Where the decoder already has it (the procedural
    corpus: 0.92), the feet's path overshoots (1.36) and FID_k rises (docs/motion-cleanup.md,
    "The root from the feet"). So the choice is made on
    the data: up to :data:`CHECK_CLIPS` training clips (spread evenly over the train split)
    are each danced on their own beats
    (their first :data:`CHECK_SECONDS` seconds, ``seed``) with the decoder's path and with
    the feet's, and the feet are kept if their dances' mean root speed is nearer the clips'
    own (as a ratio: the smaller ``|log(ratio)|``). A clip ``generate`` refuses (too few
    usable beats) is left out; with no clip left, or a dancer who does not travel, the
    decoder's path stays.

    Parameters
    ----------
    bundle : Bundle, str or Path
    corpus : Corpus
        A prepared corpus (:func:`rdkit_dance.datasets.prepare_corpus`): its clips' beats.
    seed : int

    Returns
    -------
    dict
        ``kept`` (bool), ``root_speed_ratio`` (``{"decoder": r, "feet": r}``, generated
        over the clips' own), ``clips``, ``seed``.
    """
    import numpy as np

    from ..audio import Music
    from ..bundle import load_bundle
    from ..contact import root_from_feet
    from ..errors import RdkitDanceError
    from ..pipeline import generate
    from .spans import clip_beat_frames

    b = bundle if hasattr(bundle, "tokenizer") else load_bundle(bundle)
    fps = 60.0
    real, gen = [], {"decoder": [], "feet": []}
    train = list(corpus.train)
    pick = sorted(set(np.linspace(0, len(train) - 1, min(len(train), CHECK_CLIPS))
                      .round().astype(int).tolist())) if train else []
    for clip in (train[i] for i in pick):
        d = clip.load_dance(fps=fps)
        n = min(d.n_frames, int(CHECK_SECONDS * fps))
        beats = np.asarray([f for f in clip_beat_frames(clip, d, fps) if f < n], np.int64)
        if len(beats) < 2:
            continue
        try:   # danced once: the finishing after root_from_feet leaves the root's x, z alone
            raw = generate(Music.from_beat_frames(beats, n, fps), seed=seed, bundle=b,
                           generation={"root_from_feet": False}, rigid=False,
                           clean_feet=False).joints
        except RdkitDanceError:     # a clip generate() refuses (too few usable beats): skipped
            continue
        real.append(_root_speed(d.joints[:n], fps))
        gen["decoder"].append(_root_speed(raw, fps))
        gen["feet"].append(_root_speed(root_from_feet(raw, fps=fps), fps))
    if not real or min(real) <= 0:
        return {"kept": False, "root_speed_ratio": {"decoder": None, "feet": None},
                "clips": len(real), "seed": seed}
    ratio = {k: float(np.mean(v) / np.mean(real)) for k, v in gen.items()}
    kept = bool(abs(np.log(ratio["feet"])) < abs(np.log(ratio["decoder"])))
    return {"kept": kept, "root_speed_ratio": {k: round(v, 3) for k, v in ratio.items()},
            "clips": len(real), "seed": seed}
