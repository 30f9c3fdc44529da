"""Music to dance, end to end: the paper's figure 1 (SPEC section 1).

::

    music --beats--> beat frames b_1..b_K (60 fps)
    graph --walk---> K key motions (top code, bottom code), one per beat
    interpolator --> top codes between key motions, then bottom codes conditioned on top
    tokenizer -----> root-relative joints + velocity decoder -> root path -> Dance

:func:`generate` is those four lines; everything it needs lives in a :class:`Bundle` (one
folder: tokenizer, graph, style encoder, interpolators and a manifest), made by
``rdkit-dance train all`` and shipped tiny in ``data/samples/bundle``.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .datasets import samples_dir
from .motion import Dance, feet_on_floor
from .skeleton import BOTTOM_RATE, FPS, TOP_RATE, rigid_bones
from .errors import BundleError

__all__ = ["Bundle", "BundleError", "load_bundle", "default_bundle_path", "generate",
           "sample_music_path", "BUNDLE_FORMAT", "train_all", "beat_key_frames"]

#: Layout version of a bundle folder's manifest.
BUNDLE_FORMAT = 1


def default_bundle_path() -> Path:
    """The tiny pretrained bundle shipped in ``data/samples/bundle`` (override the folder with
    the ``RDKIT_DANCE_BUNDLE`` environment variable)."""
    env = os.environ.get("RDKIT_DANCE_BUNDLE")
    return Path(env) if env else samples_dir() / "bundle"


def sample_clip():
    """A bundled clip with music (the first test-split clip of ``data/samples/corpus``):
    music the bundled models never heard, with its ground-truth dance and genre."""
    from .datasets import load_corpus, sample_corpus_path
    corpus = load_corpus(sample_corpus_path())
    clips = [c for c in corpus.test if c.music] or [c for c in corpus if c.music]
    if not clips:
        raise BundleError(f"{corpus.root}: no clip with music")
    return clips[0]


def sample_music_path() -> Path:
    """The music file of :func:`sample_clip`."""
    return sample_clip().music


@dataclass
class Bundle:
    """Everything :func:`generate` needs, loaded from one folder.

    Attributes
    ----------
    tokenizer : rdkit_dance.vqvae.Tokenizer
    graph : rdkit_dance.graph.TransitionGraph
    style : rdkit_dance.style.StyleEncoder or None
        None when the interpolators were trained without a style vector.
    top_model, bottom_model : rdkit_dance.interpolator.PoseInterpolator
    manifest : dict
    path : Path
    """

    tokenizer: Any
    graph: Any
    style: Any
    top_model: Any
    bottom_model: Any
    manifest: dict = field(default_factory=dict)
    path: Path | None = None

    @property
    def genres(self) -> list[str]:
        return self.graph.genres

    def __repr__(self) -> str:
        return (f"Bundle({str(self.path)!r}, genres={self.genres}, "
                f"nodes={len(self.graph)}, preset={self.manifest.get('preset')!r})")


def load_bundle(folder: str | Path | None = None) -> Bundle:
    """Load a bundle folder (default: :func:`default_bundle_path`).

    Raises
    ------
    BundleError
        If the folder or one of its parts is missing; the message says which and how to make
        one (``rdkit-dance train all``).
    """
    import torch  # noqa: F401  (the parts need it; fail here, not halfway)

    from .graph import TransitionGraph
    from .interpolator import load_interpolators
    from .style import StyleEncoder
    from .vqvae import Tokenizer

    root = Path(folder) if folder is not None else default_bundle_path()
    manifest_path = root / "manifest.json"
    if not manifest_path.is_file():
        raise BundleError(f"{root}: not a model bundle (no manifest.json); make one with "
                          f"`rdkit-dance train all --data CORPUS --out {root}`")
    try:
        manifest = json.loads(manifest_path.read_text())
    except json.JSONDecodeError as exc:
        raise BundleError(f"{manifest_path}: not valid JSON ({exc})") from None
    if manifest.get("bundle_format") != BUNDLE_FORMAT:
        raise BundleError(f"{root}: bundle format {manifest.get('bundle_format')!r}, this "
                          f"rdkit_dance reads {BUNDLE_FORMAT}; retrain with `rdkit-dance train all`")
    for part in ("tokenizer", "graph.json", "interpolator"):
        if not (root / part).exists():
            raise BundleError(f"{root}: bundle lacks {part}")
    style_path = root / "interpolator" / "style.pt"
    style = StyleEncoder.load(style_path) if style_path.exists() else None
    top, bottom = load_interpolators(root / "interpolator")
    return Bundle(tokenizer=Tokenizer.load(root / "tokenizer"),
                  graph=TransitionGraph.load(root / "graph.json"), style=style,
                  top_model=top, bottom_model=bottom, manifest=manifest, path=root)


# -- the stages ------------------------------------------------------------------------------

def beat_key_frames(beat_frames: np.ndarray, n_frames: int) -> np.ndarray:
    """Beat frames usable as key frames: inside the dance, at most one per bottom code.

    Two beats closer than one bottom code (4 frames, i.e. > 900 BPM) cannot both carry a key
    motion; the later one is dropped.
    """
    f = np.asarray(beat_frames, dtype=np.int64)
    f = f[(f >= 0) & (f < n_frames)]
    keep, last_slot = [], -1
    for x in np.unique(f):
        if x // BOTTOM_RATE != last_slot:
            keep.append(x)
            last_slot = x // BOTTOM_RATE
    return np.asarray(keep, dtype=np.int64)


def decode_codes(tokenizer: Any, top_codes: np.ndarray, bottom_codes: np.ndarray,
                 n_frames: int, chunk_top: int = 256, margin_top: int = 8) -> np.ndarray:
    """Decode a code sequence of any length with bounded memory.

    The decoder is convolutional, so a long sequence is decoded in chunks of ``chunk_top``
    top codes with ``margin_top`` codes of context on each side, keeping only each chunk's
    middle; the root velocities are then integrated once over the whole dance, so the root path
    is continuous. Memory is O(chunk) whatever the length.

    Returns
    -------
    np.ndarray [shape=(n_frames, 24, 3)], float32, the root starting at x = z = 0.
    """
    import torch

    from .motion import from_root_relative
    top = np.asarray(top_codes, dtype=np.int64)
    bottom = np.asarray(bottom_codes, dtype=np.int64)
    n_top = len(top)
    bottom = np.concatenate([bottom, np.full(4 * n_top - len(bottom), bottom[-1])])
    rel_parts, vel_parts = [], []
    model = tokenizer.model
    with torch.no_grad():
        for a in range(0, n_top, chunk_top):
            b = min(n_top, a + chunk_top)
            lo, hi = max(0, a - margin_top), min(n_top, b + margin_top)
            t = torch.as_tensor(top[lo:hi][None])
            bt = torch.as_tensor(bottom[4 * lo:4 * hi][None])
            rel, vel = model.decode(t, bt)
            s, e = TOP_RATE * (a - lo), TOP_RATE * (a - lo) + TOP_RATE * (b - a)
            rel_parts.append(rel[0, s:e].cpu().numpy())
            vel_parts.append(vel[0, s:e].cpu().numpy())
    rel = np.concatenate(rel_parts)[:n_frames]
    vel = np.concatenate(vel_parts)[:n_frames]
    rel = rel.reshape(len(rel), -1, 3).astype(np.float32)
    return from_root_relative(rel, vel, np.zeros(3), fps=FPS).astype(np.float32)


def generate(music: Any, genre: str | None = None, seed: int = 0, style_clip: Any = None,
             pinned: Mapping[int, Any] | None = None, bundle: Bundle | str | Path | None = None,
             temperature: float = 1.0, no_repeat: bool = True, interp_temperature: float = 0.0,
             dead_end: str = "nearest", max_duration: float | None = None,
             rigid: bool = True) -> Dance:
    """Make a dance for a piece of music (SPEC sections 1 and 7).

    Parameters
    ----------
    music : str, Path, np.ndarray or Music
        An audio file (wav, mp3, ogg, flac; any rate, mono or stereo), samples at 22050 Hz, or
        a :class:`rdkit_dance.audio.Music` whose beats are already known.
    genre : str, optional
        Restrict the walk to key motions seen in this genre and use its mean style. Default:
        any genre, with the mean style of the genre the walk visits most.
    seed : int
        Same inputs and seed -> the same dance, bitwise on CPU.
    style_clip : Dance or np.ndarray [shape=(T, 24, 3)], optional
        "Dance like this": take the style vector from a reference clip instead of the genre.
    pinned : dict of int -> (int, int), optional
        ``{beat_index: (top_code, bottom_code)}``: key motions fixed on chosen beats.
    bundle : Bundle or folder, optional
        Models to use; default the bundled tiny models.
    temperature : float
        Walk temperature (transition probabilities ** 1/temperature).
    no_repeat : bool
        No key motion on two consecutive beats.
    interp_temperature : float
        0 (default) is the paper's greedy decoding; > 0 samples the interpolator.
    dead_end : {'nearest', 'restart'}
        What the walk does at a key motion with no way on.
    max_duration : float, optional
        Use only the first seconds of the music.
    rigid : bool
        Give the decoded joints fixed SMPL-24 bone lengths (:func:`rigid_bones`).

    Returns
    -------
    Dance
        ``joints`` (T, 24, 3) metres at 60 fps, ``beat_frames``, ``key_frames``,
        ``top_codes``, ``bottom_codes``, ``genre``, ``seed``, ``music``; ``meta`` holds the
        tempo, the walk log and per-stage seconds.

    Raises
    ------
    rdkit_dance.audio.AudioError
        Missing, corrupt or silent music, or fewer than two beats.
    rdkit_dance.graph.GraphError / rdkit_dance.style.StyleError
        Unknown genre.
    """
    import torch

    from .audio import AudioError, Music, load_music
    from .graph import tokenizer_code_vectors, walk
    from .interpolator import interpolate_dance

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if not isinstance(bundle, Bundle):
        bundle = load_bundle(bundle)
    timings["load_models"] = time.perf_counter() - t0

    # 1. Music -> beat frames (60 fps).
    t = time.perf_counter()
    m = music if isinstance(music, Music) else load_music(music, fps=FPS, max_duration=max_duration)
    n_frames = int(round(m.duration * FPS))
    frames = beat_key_frames(m.beat_frames, n_frames)
    name = m.path or "array"
    if len(frames) < 2:
        raise AudioError(f"{name}: {len(frames)} usable beat(s) in {m.duration:.1f} s; "
                         "a dance needs at least two beats")
    timings["beats"] = time.perf_counter() - t

    # 2. Walk the transition graph: one key motion per beat.
    t = time.perf_counter()
    if genre is not None:
        bundle.graph.check_genre(genre)
    path = walk(bundle.graph, len(frames), seed=seed, temperature=temperature, genre=genre,
                no_repeat=no_repeat, pinned=pinned, dead_end=dead_end,
                code_vectors=tokenizer_code_vectors(bundle.tokenizer))
    timings["walk"] = time.perf_counter() - t

    # 3. Style vector, then top and bottom codes between the key motions.
    t = time.perf_counter()
    style = None
    style_genre = genre
    if bundle.style is not None and bundle.top_model.config.use_style:
        if style_clip is not None:
            clip = style_clip.joints if isinstance(style_clip, Dance) else np.asarray(style_clip)
            style = bundle.style.style_from_clip(clip)
            style_genre = bundle.style.classify(clip)
        else:
            if style_genre is None:
                counts: dict[str, int] = {}
                for node in path.nodes:
                    for g, c in bundle.graph.g.nodes[node].get("genres", {}).items():
                        counts[g] = counts.get(g, 0) + c
                style_genre = max(sorted(counts), key=counts.get) if counts else bundle.style.genres[0]
            style = bundle.style.style_for_genre(style_genre)
    torch.manual_seed(seed)
    top, bottom = interpolate_dance(bundle.top_model, bundle.bottom_model, frames,
                                    list(path.nodes), n_frames, style=style,
                                    temperature=interp_temperature,
                                    seed=seed if interp_temperature > 0 else None)
    timings["interpolate"] = time.perf_counter() - t

    # 4. Codes -> joints, root path from the velocity decoder, rigid bones, feet on the floor.
    t = time.perf_counter()
    joints = decode_codes(bundle.tokenizer, top, bottom, n_frames)
    if rigid:
        joints = rigid_bones(joints)
    joints = feet_on_floor(joints)
    timings["decode"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0

    return Dance(joints=joints, fps=FPS, music=str(m.path) if m.path else None,
                 beat_frames=m.beat_frames, key_frames=frames, top_codes=top,
                 bottom_codes=bottom, genre=genre or style_genre, seed=seed,
                 name=Path(m.path).stem if m.path else "generated",
                 meta={"tempo": float(m.tempo), "duration_s": float(m.duration),
                       "walk": [[s.beat, list(s.node), s.how] for s in path.log],
                       "timings_s": timings, "bundle": str(bundle.path) if bundle.path else None,
                       "style_genre": style_genre})


def train_all(data_dir: str | Path, out_dir: str | Path, preset: str = "tiny", seed: int = 0,
              tokenizer_steps: int | None = None, style_steps: int | None = None,
              interpolator_steps: int | None = None, progress: bool = True,
              resume: bool = True) -> Path:
    """Train every model on a corpus folder and write a bundle (``rdkit-dance train all``).

    Stages, each resumable from its own checkpoints: tokenizer -> transition graph (key
    motions at the corpus's beats, train split) -> style encoder and interpolators. The
    manifest records versions, the preset, the data and how long each stage took.

    Returns
    -------
    Path
        The bundle folder (load it with :func:`load_bundle`).
    """
    import platform

    import torch

    from . import __version__
    from .datasets import load_corpus
    from .graph import build_graph_from_corpus
    from .interpolator_train import train_interpolator
    from .train import train_tokenizer
    from .vqvae import Tokenizer

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    corpus = load_corpus(data_dir)
    seconds: dict[str, float] = {}

    t = time.perf_counter()
    tok_metrics = train_tokenizer(data_dir, out / "tokenizer", preset=preset, seed=seed,
                                  steps=tokenizer_steps, resume=resume, progress=progress)
    seconds["tokenizer"] = time.perf_counter() - t

    t = time.perf_counter()
    tokenizer = Tokenizer.load(out / "tokenizer")
    graph = build_graph_from_corpus(corpus, tokenizer, beats="true", split="train")
    graph.save(out / "graph.json")
    seconds["graph"] = time.perf_counter() - t

    t = time.perf_counter()
    kw = {} if interpolator_steps is None else {"steps": interpolator_steps}
    if style_steps is not None:
        from .style import train_style
        train_style(data_dir, out / "interpolator" / "style", preset=preset, seed=seed,
                    steps=style_steps, resume=resume, progress=progress)
        kw["style_dir"] = out / "interpolator" / "style"
    interp_metrics = train_interpolator(data_dir, out / "tokenizer", out / "interpolator",
                                        preset=preset, seed=seed, resume=resume,
                                        progress=progress, **kw)
    seconds["style_and_interpolators"] = time.perf_counter() - t

    manifest = {
        "bundle_format": BUNDLE_FORMAT, "rdkit_dance": __version__, "torch": torch.__version__,
        "python": platform.python_version(), "preset": preset, "seed": seed,
        "data": {"corpus": str(Path(data_dir)), "clips": len(corpus),
                 "train_clips": len(corpus.train), "test_clips": len(corpus.test),
                 "genres": corpus.genres, "info": corpus.info},
        "training_seconds": {k: round(v, 1) for k, v in seconds.items()},
        "graph": graph.summary(),
        "metrics": {"tokenizer": tok_metrics, "interpolator": interp_metrics},
        "command": f"rdkit-dance train all --data {data_dir} --preset {preset} --out {out_dir} "
                   f"--seed {seed}",
    }
    tmp = out / "manifest.json.tmp"
    tmp.write_text(json.dumps(manifest, indent=1, default=str))
    tmp.replace(out / "manifest.json")
    return out


# -- command line ----------------------------------------------------------------------------

def _parse_pins(items: list[str] | None) -> dict[int, tuple[int, int]] | None:
    """``BEAT:TOP,BOTTOM`` strings -> ``{beat: (top, bottom)}``."""
    if not items:
        return None
    pins = {}
    for item in items:
        try:
            beat, node = item.split(":")
            top, bottom = node.split(",")
            pins[int(beat)] = (int(top), int(bottom))
        except ValueError:
            raise ValueError(f"--pin {item!r}: expected BEAT:TOP,BOTTOM, e.g. 4:12,301") from None
    return pins


def _check_outputs(*paths: Path | None) -> None:
    """Refuse before any work if an output folder cannot be written."""
    for p in paths:
        if p is None:
            continue
        parent = Path(p).resolve().parent
        if parent.exists() and not os.access(parent, os.W_OK):
            raise PermissionError(f"{parent}: not writable")


def export(dance: Dance, npz: Path | None = None, bvh: Path | None = None,
           video: Path | None = None, gif: Path | None = None, music: Path | str | None = None,
           size: tuple[int, int] = (640, 480), video_fps: int = 30, progress: bool = False) -> dict:
    """Write a dance's files; each is written atomically. Returns ``{kind: path}``."""
    out = {}
    if npz:
        out["npz"] = dance.save(npz)
    if bvh:
        out["bvh"] = dance.save(bvh)
    if video or gif:
        from .animate import write_gif, write_mp4
        if video:
            out["video"] = write_mp4(dance, video, music=music, size=size, fps=video_fps,
                                     progress=progress)
        if gif:
            out["gif"] = write_gif(dance, gif, progress=progress)
    return out


def _cmd_generate(args: Any) -> int:
    out = Path(args.out)
    if out.suffix.lower() != ".npz":
        raise ValueError(f"--out {out}: the dance file must end in .npz")
    _check_outputs(out, args.bvh, args.video)
    music = Path(args.music)
    if not music.is_file():
        raise FileNotFoundError(f"{music}: no such music file")
    dance = generate(music, genre=args.genre, seed=args.seed, bundle=args.models,
                     pinned=_parse_pins(args.pin), temperature=args.temperature,
                     max_duration=args.max_duration)
    files = export(dance, npz=out, bvh=args.bvh and Path(args.bvh),
                   video=args.video and Path(args.video), music=music,
                   progress=not args.quiet)
    t = dance.meta["timings_s"]
    print(f"{dance.duration:.1f} s dance, {len(dance.key_frames)} key motions, genre "
          f"{dance.genre}, seed {dance.seed}; generated in {t['total']:.2f} s")
    for kind, p in files.items():
        print(f"  {kind:5s} {p}")
    return 0


def _cmd_demo(args: Any) -> int:
    t0 = time.perf_counter()
    out = Path(args.out)
    _check_outputs(out / "x")
    clip = sample_clip()
    music = clip.music
    dance = generate(music, genre=clip.genre, seed=args.seed, bundle=args.models)
    out.mkdir(parents=True, exist_ok=True)
    files = export(dance, npz=out / "demo_dance.npz", bvh=out / "demo_dance.bvh",
                   video=out / "demo_dance.mp4", music=music, progress=not args.quiet)
    print(f"rdkit-dance demo: a {dance.duration:.1f} s {dance.genre} dance for {music.name} "
          f"({len(dance.key_frames)} beats) in {time.perf_counter() - t0:.1f} s")
    for kind, p in files.items():
        print(f"  {kind:5s} {p}")
    return 0


def _cmd_render(args: Any) -> int:
    from .formats import load_dance
    dance = load_dance(args.dance, fps=FPS)
    video = Path(args.video) if args.video else None
    gif = Path(args.gif) if args.gif else None
    bvh = Path(args.bvh) if args.bvh else None
    if not (video or gif or bvh):
        video = Path(args.dance).with_suffix(".mp4")
    _check_outputs(video, gif, bvh)
    music = args.music or (dance.music if dance.music and Path(dance.music).is_file() else None)
    files = export(dance, bvh=bvh, video=video, gif=gif, music=music,
                   size=(args.width, args.height), progress=not args.quiet)
    for kind, p in files.items():
        print(f"  {kind:5s} {p}")
    return 0


def register_cli(sub: Any) -> None:
    """``demo``, ``generate`` and ``render``."""
    p = sub.add_parser("demo", help="make a dance for a bundled track (video + BVH)",
                       description="Generate a dance for a bundled music track with the bundled "
                                   "tiny models; writes demo_dance.npz, .mp4 (with music), .bvh.")
    p.add_argument("--out", default="rdkit_dance_demo", help="output folder (default %(default)s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--models", default=None, help="bundle folder (default: the bundled one)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("generate", help="make a dance for a music file",
                       description="Music (wav/mp3/ogg/flac) -> dance .npz, optionally BVH and MP4.")
    p.add_argument("music")
    p.add_argument("--out", required=True, help="dance file to write (.npz)")
    p.add_argument("--genre", default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--bvh", default=None, help="also write a BVH file")
    p.add_argument("--video", default=None, help="also write an MP4 with the music")
    p.add_argument("--models", default=None, help="bundle folder (default: the bundled one)")
    p.add_argument("--pin", action="append", metavar="BEAT:TOP,BOTTOM",
                   help="fix a key motion on a beat (repeatable)")
    p.add_argument("--temperature", type=float, default=1.0, help="graph-walk temperature")
    p.add_argument("--max-duration", type=float, default=None, help="use only the first seconds")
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


def register_train_cli(train_sub: Any) -> None:
    """``rdkit-dance train all``."""
    p = train_sub.add_parser("all", help="train every model and write a bundle",
                             description="Tokenizer -> graph -> style encoder -> interpolators, "
                                         "into one bundle folder.")
    p.add_argument("--data", required=True, help="corpus folder (corpus.json)")
    p.add_argument("--out", required=True, help="bundle folder to write")
    p.add_argument("--preset", default="tiny", choices=["tiny", "paper"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tokenizer-steps", type=int, default=None)
    p.add_argument("--interpolator-steps", type=int, default=None)
    p.add_argument("--no-resume", action="store_true")

    def run(args: Any) -> int:
        path = train_all(args.data, args.out, preset=args.preset, seed=args.seed,
                         tokenizer_steps=args.tokenizer_steps,
                         interpolator_steps=args.interpolator_steps, resume=not args.no_resume)
        m = json.loads((path / "manifest.json").read_text())
        print(f"bundle written to {path}; training seconds: {m['training_seconds']}")
        return 0
    p.set_defaults(func=run)
