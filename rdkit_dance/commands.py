"""The pipeline's commands: ``demo``, ``generate`` and ``render`` (``train all`` is in
:mod:`rdkit_dance.train.cli` with the other trainers).

Thin over :mod:`rdkit_dance.pipeline`: arguments are checked here, before any work (a bad
seed or an output that cannot be written fails in milliseconds, not after the dance is made),
then the API is called. Building these parsers imports nothing heavy: torch and the models
are imported by the command functions when they run.
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

__all__ = ["register_cli", "parse_pin", "seed_arg", "positive_float",
           "prepare_outputs"]

#: Seeds are stored as int64 in dance files and fed to numpy/torch generators.
MAX_SEED = 2 ** 63 - 1


def seed_arg(text: str) -> int:
    """argparse type: a seed, an integer in [0, 2**63 - 1]."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"{text}: a seed is an integer from 0 to 2**63 - 1")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"{text}: must be a number greater than 0")
    return value


def parse_pin(text: str) -> tuple[int, tuple[int, int]]:
    """argparse type: ``BEAT:TOP,BOTTOM`` -> ``(beat, (top, bottom))``."""
    try:
        beat, node = text.split(":")
        top, bottom = node.split(",")
        pin = int(beat), (int(top), int(bottom))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected BEAT:TOP,BOTTOM, e.g. 4:12,301") from None
    if pin[0] < 0 or min(pin[1]) < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: beat and codes are non-negative")
    return pin


def prepare_outputs(*paths: str | Path | None) -> list[Path | None]:
    """Check every output before any work and make the folders they go in.

    Raises
    ------
    IsADirectoryError
        If an output names an existing folder.
    PermissionError
        If a folder cannot be written.
    """
    out: list[Path | None] = []
    for p in paths:
        if p is None:
            out.append(None)
            continue
        p = Path(p)
        if p.is_dir():
            raise IsADirectoryError(f"{p}: is a folder; give a file name")
        p.parent.mkdir(parents=True, exist_ok=True)
        if not os.access(p.parent, os.W_OK):
            raise PermissionError(f"{p.parent}: not writable")
        out.append(p)
    return out


def _music_file(path: str) -> Path:
    music = Path(path)
    if music.is_dir():
        raise IsADirectoryError(f"{music}: is a folder, not a music file")
    if not music.is_file():
        raise FileNotFoundError(f"{music}: no such music file")
    return music


def _cmd_generate(args: Any) -> int:
    from .pipeline import export, generate

    if Path(args.out).suffix.lower() != ".npz":
        raise ValueError(f"--out {args.out}: the dance file must end in .npz")
    music = _music_file(args.music)
    out, bvh, video = prepare_outputs(args.out, args.bvh, args.video)
    dance = generate(music, genre=args.genre, seed=args.seed, bundle=args.models,
                     pinned=dict(args.pin) if args.pin else None,
                     temperature=args.temperature, max_duration=args.max_duration,
                     clean_feet=not args.no_foot_lock)
    files = export(dance, npz=out, bvh=bvh, video=video, music=music, progress=not args.quiet)
    t = dance.meta["timings_s"]
    print(f"{dance.duration:.1f} s dance, {len(dance.key_frames)} key motions, genre "
          f"{dance.genre}, seed {dance.seed}; generated in {t['total']:.2f} s")
    for kind, p in files.items():
        print(f"  {kind:5s} {p}")
    return 0


def _cmd_demo(args: Any) -> int:
    from .pipeline import export, generate, sample_clip

    t0 = time.perf_counter()
    out = Path(args.out)
    npz, bvh, video = prepare_outputs(out / "demo_dance.npz", out / "demo_dance.bvh",
                                      out / "demo_dance.mp4")
    clip = sample_clip()
    music = clip.music
    dance = generate(music, genre=clip.genre, seed=args.seed, bundle=args.models,
                     clean_feet=not args.no_foot_lock)
    files = export(dance, npz=npz, bvh=bvh, video=video, music=music, progress=not args.quiet)
    print(f"rdkit-dance demo: a {dance.duration:.1f} s {dance.genre} dance for {music.name} "
          f"({len(dance.key_frames)} beats) in {time.perf_counter() - t0:.1f} s")
    for kind, p in files.items():
        print(f"  {kind:5s} {p}")
    return 0


def _cmd_render(args: Any) -> int:
    from .formats import load_dance
    from .pipeline import export
    from .skeleton import FPS

    video, gif, bvh = (Path(p) if p else None for p in (args.video, args.gif, args.bvh))
    if not (video or gif or bvh):
        video = Path(args.dance).with_suffix(".mp4")
    video, gif, bvh = prepare_outputs(video, gif, bvh)
    dance = load_dance(args.dance, fps=FPS)
    music = Path(args.music) if args.music else None
    if music is None and dance.music:
        # A dance file's music path may be relative to the dance file's own folder.
        for cand in (Path(dance.music), Path(args.dance).parent / dance.music):
            if cand.is_file():
                music = cand
                break
        else:
            print(f"note: the dance's music {dance.music!r} was not found; the video is silent")
    files = export(dance, bvh=bvh, video=video, gif=gif, music=music,
                   size=(args.width, args.height), progress=not args.quiet)
    for kind, p in files.items():
        print(f"  {kind:5s} {p}")
    return 0


def _models_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--models", default=None, help="bundle folder (default: the bundled one)")


def _foot_lock_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-foot-lock", action="store_true",
                   help="keep the decoder's feet as they are: no grounding, no locking of "
                        "planted feet (docs/motion-cleanup.md)")


def register_cli(sub: Any) -> None:
    """``demo``, ``generate`` and ``render``."""
    p = sub.add_parser("demo", help="make a dance for a bundled track (video + BVH)",
                       description="Generate a dance for a bundled music track with the bundled "
                                   "tiny models; writes demo_dance.npz, .mp4 (with music), .bvh.")
    p.add_argument("--out", default="rdkit_dance_demo", help="output folder (default %(default)s)")
    p.add_argument("--seed", type=seed_arg, default=0)
    _models_arg(p)
    _foot_lock_arg(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("generate", help="make a dance for a music file",
                       description="Music (wav/mp3/ogg/flac) -> dance .npz, optionally BVH and MP4.")
    p.add_argument("music")
    p.add_argument("--out", required=True, help="dance file to write (.npz)")
    p.add_argument("--genre", default=None)
    p.add_argument("--seed", type=seed_arg, default=0, help="0 .. 2**63-1 (default 0)")
    p.add_argument("--bvh", default=None, help="also write a BVH file")
    p.add_argument("--video", default=None, help="also write an MP4 with the music")
    _models_arg(p)
    p.add_argument("--pin", action="append", type=parse_pin, metavar="BEAT:TOP,BOTTOM",
                   help="fix a key motion on a beat (repeatable)")
    p.add_argument("--temperature", type=positive_float, default=1.0,
                   help="graph-walk temperature (> 0)")
    p.add_argument("--max-duration", type=positive_float, default=None,
                   help="use only the first seconds (> 0)")
    _foot_lock_arg(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_generate)

    p = sub.add_parser("render", help="video/GIF/BVH of an existing dance file",
                       description="Render a dance file (.npz, .bvh, AIST++ .pkl) to MP4/GIF/BVH.")
    p.add_argument("dance")
    p.add_argument("--video", default=None, help="MP4 to write (default: beside the dance)")
    p.add_argument("--gif", default=None)
    p.add_argument("--bvh", default=None)
    p.add_argument("--music", default=None, help="music to mux (default: the dance's own)")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_render)

