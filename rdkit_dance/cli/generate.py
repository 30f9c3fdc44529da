"""``rdkit-dance demo``, ``generate`` and ``render``: music to a dance, a dance to a video.

Thin over :mod:`rdkit_dance.pipeline`: arguments are checked here, before any work (a bad
seed or an output that cannot be written fails in milliseconds, not after the dance is made),
then the API is called. Building these parsers imports nothing heavy: torch and the models
are imported by the command functions when they run.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from .args import (bundle_arg, input_file, int_range, output_dir, output_file, parse_pin,
                   positive_float, prepare_outputs, seed_arg)
from .beats import add_beat_options, beat_options_from_args

__all__ = ["add_commands"]


def _export(dance: Any, npz: Path | None = None, bvh: Path | None = None,
            video: Path | None = None, gif: Path | None = None, music: Path | str | None = None,
            size: tuple[int, int] | None = None, video_fps: int = 30,
            progress: bool = False, worker: Any = None) -> dict[str, Path]:
    """Write the files a command was asked for, each atomically; ``{kind: path}``.

    npz and BVH by the dance's own writers (:meth:`rdkit_dance.Dance.save`), MP4 (with the
    music) and GIF by :mod:`rdkit_dance.animate`, imported only when a video is asked for.
    ``size`` is the MP4's (width, height), default ``animate.video.VIDEO_SIZE``. With a
    ``worker`` (:func:`_video_worker`) the MP4 is written by that process instead.
    """
    out = {}
    if npz:
        out["npz"] = dance.save(npz)
    if bvh:
        out["bvh"] = dance.save(bvh)
    if video or gif:
        from ..animate import write_gif, write_mp4
        from ..animate.video import VIDEO_SIZE
        if video and worker is not None:
            out["video"] = worker.write_mp4(dance, video, music=music, size=size or VIDEO_SIZE,
                                            fps=video_fps)
        elif video:
            out["video"] = write_mp4(dance, video, music=music, size=size or VIDEO_SIZE,
                                     fps=video_fps, progress=progress)
        if gif:
            out["gif"] = write_gif(dance, gif, progress=progress)
    return out


def _video_worker(progress: bool) -> Any:
    """Start the process that will write the MP4 (:class:`rdkit_dance.animate.worker.VideoWorker`):
    it checks this machine can render (the probe) and imports pyvista while this process loads
    torch and makes the dance, then writes the video. ``worker.wait_ready()`` is the probe's
    answer: :class:`~rdkit_dance.errors.RenderingUnavailable` on a machine without EGL,
    OSMesa or X, before any file is written."""
    from ..animate.worker import VideoWorker
    return VideoWorker(progress=progress)


def _rendering_starts() -> None:
    """Start the off-screen GL probe in the background (:mod:`rdkit_dance.animate.render`):
    a command that writes a video checks the machine can render before it writes anything,
    and the probe (1-3 s, a subprocess) runs while the inputs, models or dance are made."""
    from ..animate import start_rendering_check
    start_rendering_check()


def _rendering_works() -> None:
    """The probe's answer: :class:`~rdkit_dance.errors.RenderingUnavailable` on a machine
    without EGL, OSMesa or X (the command line prints it in one line and exits 2, before
    any file is written)."""
    from ..animate import check_rendering
    check_rendering()


def _cmd_generate(args: Any) -> int:
    music = Path(args.music)   # checked by the parser (args.input_file): an existing file
    worker = _video_worker(progress=not args.quiet) if args.video else None
    try:
        return _generate(args, music, worker)
    finally:
        if worker is not None:
            worker.close()


def _generate(args: Any, music: Path, worker: Any) -> int:
    from ..pipeline import generate

    if worker is not None:
        worker.wait_ready()
    out, bvh, video = prepare_outputs(args.out, args.bvh, args.video)
    pinned, genre, source = (dict(args.pin) if args.pin else None), args.genre, music
    if args.walk:
        # A studio walk (docs/studio.md): every beat's key motion pinned, the style it used.
        from ..pipeline import music_key_frames
        from ..studio import load_walk
        walk = load_walk(args.walk)
        source, _, frames = music_key_frames(music, max_duration=args.max_duration,
                                             beat_options=beat_options_from_args(args))
        if walk.key_frames and list(walk.key_frames) != [int(f) for f in frames]:
            print(f"note: {args.walk} was made on other beats ({len(walk.key_motions)} key "
                  f"motions; this music has {len(frames)} beats): they go on its beats in order")
        pinned = {**walk.pinned_all(len(frames)), **(pinned or {})}
        genre = genre or walk.style_genre
    dance = generate(source, genre=genre, seed=args.seed, bundle=args.models, pinned=pinned,
                     walk_temperature=args.temperature, max_duration=args.max_duration,
                     clean_feet=not args.no_foot_lock, beat_options=beat_options_from_args(args))
    files = _export(dance, npz=out, bvh=bvh, video=video, music=music, progress=not args.quiet,
                    worker=worker)
    t = dance.meta["timings_s"]
    # Without --genre the genre is the one the walk's key motions were seen in most: it
    # depends on the seed, not on the music (docs/data.md), so say so.
    how = "" if args.genre else " (chosen by the walk: it changes with --seed; --genre fixes it)"
    print(f"{dance.duration:.1f} s dance, {len(dance.key_frames)} key motions, genre "
          f"{dance.genre}{how}, seed {dance.seed}; generated in {t['total']:.2f} s")
    for kind, p in files.items():
        print(f"  {kind:5s} {p}")
    return 0


def _cmd_demo(args: Any) -> int:
    t0 = time.perf_counter()
    # The video's process starts first: it runs the off-screen rendering probe (a sphere,
    # 1-3 s) and imports pyvista while torch, the models and the dance are made here, then
    # writes the MP4; on 2 cores that takes the probe and the scene's set-up off the first
    # video's path (docs/benchmarks.md, "Seconds to the first video").
    worker = _video_worker(progress=not args.quiet)
    try:
        return _demo(args, t0, worker)
    finally:
        worker.close()


def _demo(args: Any, t0: float, worker: Any) -> int:
    from ..bundle import load_bundle, sample_clip
    from ..pipeline import generate

    bundle = load_bundle(args.models)
    if args.music_real:
        from ..datasets import REAL_MUSIC_CREDIT, sample_real_music_path
        # House: of the bundle's genres, the one whose training tempi (119-129 BPM) are
        # nearest this recording's 130 BPM.
        music, genre = sample_real_music_path(), "house"
    else:
        clip = sample_clip()
        music, genre = clip.music, clip.genre
    if genre not in bundle.genres:  # another bundle's genres (the salsa one has only salsa)
        genre = bundle.genres[0] if len(bundle.genres) == 1 else None
    dance = generate(music, genre=genre, seed=args.seed, bundle=bundle,
                     clean_feet=not args.no_foot_lock)
    # The probe's answer before any folder or file is made: without EGL/OSMesa/X this raises
    # RenderingUnavailable (one line, exit 2) and nothing is written.
    worker.wait_ready()
    out = Path(args.out)
    npz, bvh, video = prepare_outputs(out / "demo_dance.npz", out / "demo_dance.bvh",
                                      out / "demo_dance.mp4")
    files = _export(dance, npz=npz, bvh=bvh, video=video, music=music, progress=not args.quiet,
                    worker=worker)
    print(f"rdkit-dance demo: a {dance.duration:.1f} s {dance.genre} dance for {music.name} "
          f"({len(dance.key_frames)} beats) in {time.perf_counter() - t0:.1f} s")
    if args.music_real:
        print(f"  music: {REAL_MUSIC_CREDIT}")
    for kind, p in files.items():
        print(f"  {kind:5s} {p}")
    return 0


def _cmd_render(args: Any) -> int:
    from ..formats import load_dance
    from ..skeleton import FPS

    video, gif, bvh = (Path(p) if p else None for p in (args.video, args.gif, args.bvh))
    if not (video or gif or bvh):
        video = Path(args.dance).with_suffix(".mp4")
    if video or gif:
        _rendering_starts()
    dance = load_dance(args.dance, fps=FPS, num_joints=24)
    if video or gif:
        _rendering_works()
    video, gif, bvh = prepare_outputs(video, gif, bvh)
    music = Path(args.music) if args.music else None
    if music is None and dance.music:
        # A dance file's music path may be relative to the dance file's own folder.
        for cand in (Path(dance.music), Path(args.dance).parent / dance.music):
            if cand.is_file():
                music = cand
                break
        else:
            print(f"note: the dance's music {dance.music!r} was not found; the video is silent")
    from ..animate.video import VIDEO_SIZE

    size = (args.width or VIDEO_SIZE[0], args.height or VIDEO_SIZE[1])
    files = _export(dance, bvh=bvh, video=video, gif=gif, music=music, size=size,
                    progress=not args.quiet)
    for kind, p in files.items():
        print(f"  {kind:5s} {p}")
    return 0


def _models_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--models", type=bundle_arg, default=None,
                   help="bundle folder, or a shipped bundle's name: procedural (the default) "
                        "or salsa (real mocap, CMU)")


def _foot_lock_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-foot-lock", action="store_true",
                   help="keep the decoder's feet as they are: no grounding, no locking of "
                        "planted feet (docs/motion-cleanup.md)")


def add_commands(sub: Any) -> None:
    """Add ``demo``, ``generate`` and ``render`` to the top-level sub-parsers."""
    p = sub.add_parser("demo", help="make a dance for a bundled track (video + BVH)",
                       description="Generate a dance for a bundled music track with the bundled "
                                   "tiny models; writes demo_dance.npz, .mp4 (with music), .bvh.")
    p.add_argument("--out", type=output_dir, default="rdkit_dance_demo",
                   help="output folder (default %(default)s)")
    p.add_argument("--seed", type=seed_arg, default=0)
    p.add_argument("--music-real", action="store_true",
                   help="dance to the bundled real recording (30 s of Kevin MacLeod's "
                        "\"Vibe Ace\", CC BY 3.0) instead of a procedural track")
    _models_arg(p)
    _foot_lock_arg(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_demo, quick_exit=True)   # cli.run: no interpreter teardown

    p = sub.add_parser("generate", help="make a dance for a music file",
                       description="Music (wav/mp3/ogg/flac) -> dance .npz, optionally BVH and MP4.")
    p.add_argument("music", type=input_file("music file"))
    p.add_argument("--out", required=True, type=output_file((".npz",), "dance file"),
                   help="dance file to write (.npz)")
    p.add_argument("--genre", default=None,
                   help="one of the bundle's genres (default: the genre the walk visits "
                        "most, which depends on --seed)")
    p.add_argument("--seed", type=seed_arg, default=0, help="0 .. 2**63-1 (default 0)")
    p.add_argument("--bvh", type=output_file(), default=None, help="also write a BVH file")
    p.add_argument("--video", type=output_file(), default=None,
                   help="also write an MP4 with the music")
    _models_arg(p)
    p.add_argument("--pin", action="append", type=parse_pin, metavar="BEAT:TOP,BOTTOM",
                   help="fix a key motion on a beat (repeatable)")
    p.add_argument("--walk", type=input_file("walk file"), default=None, metavar="F.json",
                   help="a walk saved by the studio: its key motions on the music's beats, in "
                        "order, and its style (--genre and --pin override it)")
    p.add_argument("--temperature", type=positive_float, default=1.0,
                   help="graph-walk temperature (> 0)")
    p.add_argument("--max-duration", type=positive_float, default=None,
                   help="use only the first seconds (> 0)")
    _foot_lock_arg(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    add_beat_options(p)
    p.set_defaults(func=_cmd_generate, quick_exit=True)   # cli.run: no interpreter teardown

    p = sub.add_parser("render", help="video/GIF/BVH of an existing dance file",
                       description="Render a dance file (.npz, .bvh, AIST++ .pkl) to MP4/GIF/BVH.")
    p.add_argument("dance", type=input_file())
    p.add_argument("--video", type=output_file(), default=None,
                   help="MP4 to write (default: beside the dance)")
    p.add_argument("--gif", type=output_file(), default=None)
    p.add_argument("--bvh", type=output_file(), default=None)
    p.add_argument("--music", type=input_file("music file"), default=None,
                   help="music to mux (default: the dance's own)")
    # A frame is width x height x 3 bytes per video frame in memory; 8192 is 8K video.
    p.add_argument("--width", type=int_range(16, 8192, "pixels"), default=None,
                   help="video width in pixels (default 512)")
    p.add_argument("--height", type=int_range(16, 8192, "pixels"), default=None,
                   help="video height in pixels (default 384)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_render, quick_exit=True)   # cli.run: no interpreter teardown

