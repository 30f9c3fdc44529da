"""The ``rdkit-dance train ...`` commands: every training recipe's command line, in one place.

::

    rdkit-dance train tokenizer     --data D --out O [--preset tiny|paper] ...   (paper 2.1)
    rdkit-dance train style         --data D --out O ...                        (paper 2.3, S)
    rdkit-dance train interpolator  --data D --tokenizer T --out O ...          (paper 2.3)
    rdkit-dance train all           --data D --out BUNDLE ...                   (all of them)

Arguments are checked by the parser (:mod:`rdkit_dance.cli.args`), the whole corpus by each
command before any training (:func:`rdkit_dance.datasets.prepare_corpus`: every problem at
once); ``interpolator`` and ``all`` find beats for clips without beat times (their music
tracked once with ``--tempo-range``, ``--min-clarity``, ``--allow-no-beats`` and cached in
``beats.json``, or the motion's own beats); Ctrl-C saves the training state and says how to resume
(:func:`rdkit_dance.train.fit`).

This module imports only the standard library, :mod:`rdkit_dance.cli.args`,
:mod:`rdkit_dance.presets` and the beat options of :mod:`rdkit_dance.cli.beats`: building the
parser (``rdkit-dance --help``) never loads torch. Each command function imports its trainer
when it runs. The trainers themselves are in :mod:`rdkit_dance.train` (tokenizer, style,
interpolator) and :func:`rdkit_dance.train.train_all`.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from ..presets import PRESET_NAMES
from .args import input_dir, nonnegative_float, output_dir, positive_int, seed_arg
from .beats import add_beat_options, beat_options_from_args

__all__ = ["add_commands", "bundle_figures"]


def add_commands(sub: Any) -> None:
    """Add ``rdkit-dance train`` with one sub-command per trainable model.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The top-level sub-parsers of ``rdkit-dance``.
    """
    p = sub.add_parser("train", help="train a model (tokenizer, style, interpolator, all)",
                       description="Train a model on a corpus folder. Runs under torchrun "
                                   "for several processes/GPUs.")
    train_sub = p.add_subparsers(dest="model", metavar="MODEL")
    _add_tokenizer(train_sub)
    _add_style(train_sub)
    _add_interpolator(train_sub)
    _add_all(train_sub)
    p.set_defaults(func=lambda args: p.print_help() or 0)


#: ``--data``: a corpus folder (its corpus.json is read and checked by the recipe, first thing).
_corpus = input_dir("corpus folder")


# -- train tokenizer ---------------------------------------------------------------------------

def _add_tokenizer(train_sub: Any) -> None:
    p = train_sub.add_parser(
        "tokenizer", help="train the VQ-VAE-2 motion tokenizer on a corpus folder",
        description="Train the VQ-VAE-2 motion tokenizer (paper section 2.1) in two stages; "
                    "writes tokenizer.pt, metrics.json and a resumable train_state.pt.")
    p.add_argument("--data", required=True, type=_corpus, help="corpus folder (with corpus.json)")
    p.add_argument("--out", required=True, type=output_dir, help="output folder")
    p.add_argument("--preset", default="tiny", choices=sorted(PRESET_NAMES))
    p.add_argument("--seed", type=seed_arg, default=0)
    p.add_argument("--steps", type=positive_int, default=None,
                   help="total steps over both stages (default: the preset's)")
    p.add_argument("--levels", type=int, choices=(1, 2), default=None,
                   help="1 = single-level VQ-VAE ablation")
    p.add_argument("--no-vel-acc", action="store_true",
                   help="ablation: drop the velocity/acceleration loss terms (alpha = beta = 0)")
    p.add_argument("--augment", action="store_true",
                   help="turn and mirror the tokenizer's training windows at random: for a "
                        "small corpus of real motion capture (docs/real-data.md)")
    p.add_argument("--no-resume", action="store_true",
                   help="start over even if a checkpoint exists")
    p.add_argument("--checkpoint-every", type=positive_int, default=200,
                   help="steps between saved training states (default %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_tokenizer)


def _run_tokenizer(args: argparse.Namespace) -> int:
    from ..train import train_tokenizer
    overrides: dict[str, Any] = {}
    if args.levels is not None:
        overrides["levels"] = args.levels
    if args.no_vel_acc:
        overrides.update(alpha=0.0, beta=0.0)
    if args.augment:
        overrides["augment"] = True
    from ..datasets import prepare_corpus
    from ..vqvae import TokenizerConfig
    data = prepare_corpus(args.data, need_beats=False,
                          window=TokenizerConfig.preset(args.preset, **overrides).window)
    metrics = train_tokenizer(data, args.out, preset=args.preset, seed=args.seed,
                              steps=args.steps, resume=not args.no_resume,
                              checkpoint_every=args.checkpoint_every, progress=not args.quiet,
                              **overrides)
    keys = ("mpjpe_m", "root_velocity_error_mps", "top_usage", "bottom_usage", "train_seconds")
    print(json.dumps({k: metrics[k] for k in keys if k in metrics}, indent=1))
    return 0


# -- train style -------------------------------------------------------------------------------

def _add_style(train_sub: Any) -> None:
    p = train_sub.add_parser("style", help="train the style encoder (genre classifier)")
    p.add_argument("--data", required=True, type=_corpus, help="corpus folder (corpus.json)")
    p.add_argument("--out", required=True, type=output_dir,
                   help="output folder (style.pt, metrics.json)")
    p.add_argument("--preset", default="tiny", choices=sorted(PRESET_NAMES))
    p.add_argument("--seed", type=seed_arg, default=0)
    p.add_argument("--steps", type=positive_int, default=None, help="override the preset's steps")
    p.add_argument("--no-resume", action="store_true", help="ignore a saved training state")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    # Accepted (and unused) so `train style` and `train interpolator` take the same flags.
    p.add_argument("--tokenizer", default=None, help=argparse.SUPPRESS)
    p.set_defaults(func=_run_style)


def _run_style(args: argparse.Namespace) -> int:
    from ..style_encoder import METRICS_FILE, MODEL_FILE
    from ..train import train_style
    from ..datasets import prepare_corpus
    model = train_style(prepare_corpus(args.data, need_beats=False), args.out,
                        preset=args.preset, seed=args.seed,
                        steps=args.steps, resume=not args.no_resume, progress=not args.quiet)
    m = json.loads((Path(args.out) / METRICS_FILE).read_text())
    acc = m["heldout"].get("clip_accuracy")
    print(f"style encoder ({len(model.genres)} genres, S = {model.dim}-d) -> "
          f"{Path(args.out) / MODEL_FILE}; held-out clip accuracy "
          f"{'n/a' if acc is None else f'{acc:.2f}'} (chance {m['chance']:.2f})")
    return 0


# -- train interpolator ------------------------------------------------------------------------

def _add_interpolator(train_sub: Any) -> None:
    p = train_sub.add_parser(
        "interpolator", help="train the top and bottom pose interpolators",
        description="Train the conditional pose-interpolation networks (paper 2.3) on the "
                    "spans between consecutive beats; writes top.pt, bottom.pt, style.pt and "
                    "metrics.json.")
    p.add_argument("--data", required=True, type=_corpus, help="corpus folder (corpus.json)")
    p.add_argument("--tokenizer", required=True, type=input_dir("tokenizer folder"),
                   help="trained tokenizer folder")
    p.add_argument("--out", required=True, type=output_dir, help="output folder")
    p.add_argument("--preset", default="tiny", choices=sorted(PRESET_NAMES))
    p.add_argument("--seed", type=seed_arg, default=0)
    p.add_argument("--style", default=None, type=input_dir("style encoder folder"),
                   help="trained style encoder folder (default: train one into OUT/style)")
    p.add_argument("--steps", type=positive_int, default=None, help="steps per level")
    p.add_argument("--alpha", type=nonnegative_float, default=None,
                   help="end weighting of the loss (eq. 6); 0 = plain cross entropy")
    p.add_argument("--attention", choices=["joint", "plain"], default=None,
                   help="'plain' = Table 3 ablation without T->B fusion")
    p.add_argument("--no-style", action="store_true", help="Table 3 ablation without S")
    p.add_argument("--no-resume", action="store_true", help="start over")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_beat_options(p)
    p.set_defaults(func=_run_interpolator)


def _run_interpolator(args: argparse.Namespace) -> int:
    from ..train import train_interpolator
    overrides: dict[str, Any] = {}
    if args.alpha is not None:
        overrides["alpha"] = args.alpha
    if args.attention is not None:
        overrides["attention"] = args.attention
    if args.no_style:
        overrides["use_style"] = False
    from ..datasets import prepare_corpus
    from ..style_encoder import StyleEncoder
    from ..vqvae import Tokenizer
    # The models it starts from are checked before the corpus's beats are found (minutes for
    # a large corpus with music to track).
    Tokenizer.load(args.tokenizer)
    if args.style is not None:
        StyleEncoder.load(args.style)
    data = prepare_corpus(args.data, beat_options_from_args(args), cache_dir=args.out,
                          progress=not args.quiet, log=print)
    m = train_interpolator(data, args.tokenizer, args.out, preset=args.preset,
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


# -- train all ---------------------------------------------------------------------------------

def _add_all(train_sub: Any) -> None:
    p = train_sub.add_parser("all", help="train every model and write a bundle",
                             description="Tokenizer -> graph -> style encoder -> interpolators, "
                                         "into one bundle folder.")
    p.add_argument("--data", required=True, type=_corpus, help="corpus folder (corpus.json)")
    p.add_argument("--out", required=True, type=output_dir, help="bundle folder to write")
    p.add_argument("--preset", default="tiny", choices=sorted(PRESET_NAMES))
    p.add_argument("--seed", type=seed_arg, default=0)
    p.add_argument("--tokenizer-steps", type=positive_int, default=None)
    p.add_argument("--interpolator-steps", type=positive_int, default=None)
    p.add_argument("--no-resume", action="store_true")
    p.add_argument("--augment", action="store_true",
                   help="turn and mirror the tokenizer's training windows at random: for a "
                        "small corpus of real motion capture (docs/real-data.md)")
    add_beat_options(p)
    p.set_defaults(func=_run_all)


def _run_all(args: argparse.Namespace) -> int:
    from ..bundle import MANIFEST
    from ..train import train_all
    path = train_all(args.data, args.out, preset=args.preset, seed=args.seed,
                     tokenizer_steps=args.tokenizer_steps,
                     interpolator_steps=args.interpolator_steps, resume=not args.no_resume,
                     beat_options=beat_options_from_args(args), log=print,
                     tokenizer_options={"augment": True} if args.augment else None)
    m = json.loads((Path(path) / MANIFEST).read_text())
    print(f"bundle written to {path}; training seconds: {m['training_seconds']}")
    for line in bundle_figures(m):
        print(line)
    return 0


def bundle_figures(manifest: dict) -> list[str]:
    """The held-out figures a bundle's ``manifest.json`` stores, as lines to print.

    The tokenizer's MPJPE and code usage on its evaluation clips, each interpolator's greedy
    accuracy against the copy-the-nearer-key baseline with the number of held-out spans it
    rests on, and where the corpus's beats came from.
    """
    out = []
    info = manifest.get("data", {}).get("info", {})
    if info.get("beats"):
        out.append("beats from: " + ", ".join(f"{k} {v} clip(s)"
                                              for k, v in info["beats"].items()))
    tok = manifest.get("metrics", {}).get("tokenizer", {})
    if "mpjpe_m" in tok:
        use = [f"{lv} {tok[k]['used']:.0%} of codes (perplexity {tok[k]['perplexity']:.0f})"
               for lv, k in (("top", "test_top_usage"), ("bottom", "test_bottom_usage"))
               if k in tok]
        ids = ""
        if "mpjpe_ids_only_m" in tok:   # a tokenizer with detail codes
            n = tok.get("config", {}).get("detail_layers")
            alone = f"{100 * tok['mpjpe_ids_only_m']:.2f} cm"
            if "mpjpe_filled_details_m" in tok:   # generated codes take looked-up details
                said = (f"the ids with looked-up details, as generated codes decode: "
                        f"{100 * tok['mpjpe_filled_details_m']:.2f} cm; the ids alone {alone}")
            else:
                said = f"the ids alone, as generated codes decode: {alone}"
            ids = f" (with its {f'{n} ' if n else ''}detail codes; {said})"
        out.append(f"tokenizer: {tok.get('eval_split', 'test')} MPJPE "
                   f"{100 * tok['mpjpe_m']:.2f} cm on {tok.get('n_eval_clips', '?')} clip(s)"
                   f"{ids}; codes used there: {', '.join(use)}")
    interp = manifest.get("metrics", {}).get("interpolator", {})
    for lv in ("top", "bottom"):
        m = interp.get(lv, {})
        g, c = m.get("greedy", {}).get("interior"), m.get("copy_endpoint", {}).get("interior")
        if g is not None and c is not None:
            verdict = "beats" if g > c else "does NOT beat"
            out.append(f"{lv} interpolator: held-out greedy accuracy {g:.3f} {verdict} copying "
                       f"the nearer key ({c:.3f}); {m.get('n_spans')} spans, "
                       f"{m.get('n_interior_codes')} interior codes")
        elif m.get("n_spans") == 0:
            out.append(f"{lv} interpolator: no held-out spans (no test clip with two beats)")
    return out
