"""Music to dance, end to end: the paper's figure 1.

::

    music --beats--> beat frames b_1..b_K (60 fps)                 rdkit_dance.audio
    graph --walk---> K key motions (top code, bottom code), one per beat   rdkit_dance.graph
    interpolator --> top codes between key motions, then bottom codes      rdkit_dance.interpolator
    tokenizer -----> root-relative joints + velocity decoder -> root path  rdkit_dance.vqvae

:func:`generate` is those four stages and nothing else: each stage's work lives behind its
own module's contract, and the few lines of glue between them (which beats can carry a key
motion, which style vector, the finishing of decoded joints) are the small public functions
below, so the baselines and the lessons call the very same steps. Everything the stages
need sits in a :class:`~rdkit_dance.bundle.Bundle` (one folder, made by
:func:`rdkit_dance.train.train_all`). This module only generates: training is
:mod:`rdkit_dance.train`, writing files is the dance's own (:meth:`Dance.save`) and
:mod:`rdkit_dance.animate`'s (video).
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .bundle import Bundle, load_bundle
from .errors import AudioError, BundleError
from .motion import Dance
from .skeleton import BOTTOM_RATE, FPS, rigid_bones

__all__ = ["generate", "generation_options", "walk_seed", "beat_key_frames", "music_key_frames",
           "choose_style", "finish_joints", "dance_from_codes"]


# -- glue between the stages -----------------------------------------------------------------

def beat_key_frames(beat_frames: np.ndarray, n_frames: int) -> np.ndarray:
    """Beat frames usable as key frames: inside the dance, at most one per bottom code.

    Two beats closer than one bottom code (4 frames, i.e. > 900 BPM) cannot both carry a key
    motion; the later one is dropped.

    Parameters
    ----------
    beat_frames : np.ndarray [shape=(K,)], int
        Music beats as motion frames (60 fps).
    n_frames : int
        Length of the dance in frames.

    Returns
    -------
    np.ndarray [shape=(K',)], int64, sorted.
    """
    f = np.asarray(beat_frames, dtype=np.int64)
    f = f[(f >= 0) & (f < n_frames)]
    keep, last_slot = [], -1
    for x in np.unique(f):
        if x // BOTTOM_RATE != last_slot:
            keep.append(x)
            last_slot = x // BOTTOM_RATE
    return np.asarray(keep, dtype=np.int64)


def music_key_frames(music: Any, max_duration: float | None = None,
                     beat_options: Mapping[str, Any] | None = None
                     ) -> tuple[Any, int, np.ndarray]:
    """Stage 1: music -> (music, dance length in frames, key frames).

    Parameters
    ----------
    music : str, Path, np.ndarray or rdkit_dance.audio.Music
        An audio file, samples at 22050 Hz, or music whose beats are known.
    max_duration : float, optional
        Use only the first seconds.
    beat_options : dict, optional
        Keyword arguments of :func:`rdkit_dance.audio.load_music` (``config``, a
        :class:`~rdkit_dance.audio.BeatConfig`, and ``allow_no_beats``), the one way beat
        settings travel through the package.

    Raises
    ------
    AudioError
        Missing, corrupt or silent music, or fewer than two usable beats.
    """
    from .audio import Music, load_music

    m = music if isinstance(music, Music) else load_music(music, fps=FPS,
                                                          max_duration=max_duration,
                                                          **dict(beat_options or {}))
    n_frames = int(round(m.duration * FPS))
    frames = beat_key_frames(m.beat_frames, n_frames)
    if len(frames) < 2:
        raise AudioError(f"{m.path or 'array'}: {len(frames)} usable beat(s) in "
                         f"{m.duration:.1f} s; a dance needs at least two beats")
    return m, n_frames, frames


def choose_style(bundle: Bundle, key_motions: Sequence[Any], genre: str | None = None,
                 style_clip: Any = None) -> tuple[Any, str | None]:
    """The style vector S of a generation and the genre it stands for.

    From ``style_clip`` ("dance like this") if given, else from ``genre``, else from the genre
    the walk's key motions were seen in most (the graph's majority vote). ``(None, genre)``
    when the bundle's interpolators use no style (the genre again the majority vote when none
    is given, so a dance always says its genre; a one-genre corpus trains without style).
    """
    if bundle.style is None or not bundle.top_model.config.use_style:
        return None, genre or bundle.graph.majority_genre(key_motions)
    if style_clip is not None:
        clip = style_clip.joints if isinstance(style_clip, Dance) else np.asarray(style_clip)
        return bundle.style.style_from_clip(clip), bundle.style.classify(clip)
    if genre is None:
        genre = bundle.graph.majority_genre(key_motions) or bundle.style.genres[0]
    return bundle.style.style_for_genre(genre), genre


def finish_joints(joints: np.ndarray, rigid: bool = True, clean_feet: bool = True,
                  root_from_feet: bool = False) -> np.ndarray:
    """Decoded joints -> a dance's joints: the root's path from the feet (optional), rigid
    SMPL-24 bones (optional), feet on the floor, planted feet locked (optional).

    See :func:`rdkit_dance.contact.root_from_feet` (the generation option of that name),
    :func:`rdkit_dance.skeleton.rigid_bones`, :func:`rdkit_dance.contact.feet_on_floor` and,
    for ``clean_feet=True``, :func:`rdkit_dance.contact.clean_feet` (docs/motion-cleanup.md).
    """
    from . import contact

    if root_from_feet:
        joints = contact.root_from_feet(joints)
    if rigid:
        joints = rigid_bones(joints)
    joints = contact.feet_on_floor(joints)
    return contact.clean_feet(joints) if clean_feet else joints


def dance_from_codes(joints: np.ndarray, music: Any, key_frames: np.ndarray,
                     top_codes: np.ndarray | None, bottom_codes: np.ndarray | None,
                     genre: str | None, seed: int, meta: Mapping[str, Any]) -> Dance:
    """The :class:`Dance` a generator returns, with the fields every dance file carries."""
    return Dance(joints=joints, fps=FPS, music=str(music.path) if music.path else None,
                 beat_frames=music.beat_frames, key_frames=key_frames, top_codes=top_codes,
                 bottom_codes=bottom_codes, genre=genre, seed=seed,
                 name=Path(music.path).stem if music.path else "generated",
                 meta={"tempo": float(music.tempo), "duration_s": float(music.duration),
                       **meta})


# -- the pipeline ----------------------------------------------------------------------------

def walk_seed(seed: int, key_frames: np.ndarray, options: Mapping[str, Any]) -> int:
    """The seed of the graph walk: ``seed`` itself, or with the generation option
    ``walk_seed_from_music`` a number drawn from ``seed`` and the music's key frames.

    The walk reads nothing of the music but its number of beats, so with one seed every song
    gets the same key motions (on real motion capture, whose graph has about one way on from
    each key motion, the same routine: docs/graph.md, "Walks on real dance"). Mixing the key
    frames into the seed gives each song its own walk; the same song and seed still give the
    same dance.

    Parameters
    ----------
    seed : int
    key_frames : np.ndarray [shape=(K,)], int
        The dance's key frames (60 fps).
    options : mapping
        :func:`generation_options`.

    Returns
    -------
    int
    """
    if not options.get("walk_seed_from_music"):
        return seed
    import zlib
    digest = zlib.crc32(np.asarray(key_frames, dtype=np.int64).tobytes())
    return int(np.random.SeedSequence([int(seed) % 2 ** 32, digest]).generate_state(1)[0])


def generation_options(bundle: Bundle, generation: Mapping[str, Any] | None = None,
                       **given: Any) -> dict[str, Any]:
    """How a bundle generates: :data:`rdkit_dance.interpolator.GENERATION_DEFAULTS`, over them
    the options the bundle stores (manifest ``"generation"``, from its preset), over those
    ``generation`` and the keyword arguments that are not None.

    Raises
    ------
    BundleError
        An option name this version does not know (in the bundle or ``generation``).
    rdkit_dance.errors.InterpolatorError
        An option value out of range, naming the option and where it was given
        (:func:`rdkit_dance.interpolator.check_generation_options`).
    """
    from .interpolator import GENERATION_DEFAULTS, check_generation_options

    opts = dict(GENERATION_DEFAULTS)
    for where, extra in (("the bundle's manifest", bundle.manifest.get("generation") or {}),
                         ("generation", generation or {}),
                         ("arguments", {k: v for k, v in given.items() if v is not None})):
        unknown = sorted(set(extra) - set(opts))
        if unknown:
            raise BundleError(f"unknown generation option(s) {unknown} in {where}; known: "
                              f"{sorted(opts)}")
        check_generation_options(extra, where)
        opts.update(extra)
    return opts


def generate(music: Any, genre: str | None = None, seed: int = 0, style_clip: Any = None,
             pinned: Mapping[int, Any] | None = None, bundle: Bundle | str | Path | None = None,
             walk_temperature: float = 1.0, no_repeat: bool = True,
             interp_temperature: float | None = None,
             dead_end: str = "nearest", max_duration: float | None = None,
             rigid: bool = True, clean_feet: bool = True,
             beat_options: Mapping[str, Any] | None = None,
             generation: Mapping[str, Any] | None = None) -> Dance:
    """Make a dance for a piece of music (the paper's figure 1).

    Parameters
    ----------
    music : str, Path, np.ndarray or Music
        An audio file (wav, mp3, ogg, flac; any rate, mono or stereo), samples at 22050 Hz, or
        a :class:`rdkit_dance.audio.Music` whose beats are already known.
    genre : str, optional
        Restrict the walk to key motions seen in this genre and use its mean style. Default:
        any genre, with the mean style of the genre the walk visits most.
    seed : int
        Same inputs and seed -> the same dance, bitwise on the same CPU and software, with
        any torch thread count (the model stages run on one thread; the caller's setting is
        restored afterwards).
    style_clip : Dance or np.ndarray [shape=(T, 24, 3)], optional
        "Dance like this": take the style vector from a reference clip instead of the genre.
    pinned : dict of int -> (int, int), optional
        ``{beat_index: (top_code, bottom_code)}``: key motions fixed on chosen beats.
    bundle : Bundle or folder, optional
        Models to use; default the bundled tiny models.
    walk_temperature : float
        The graph walk's temperature (transition probabilities ** 1/walk_temperature; paper
        2.2), > 0.
    no_repeat : bool
        No key motion on two consecutive beats.
    interp_temperature : float, optional
        The interpolator's: 0 is the paper's greedy decoding (eq. 4); > 0 samples. Default:
        the bundle's (:func:`generation_options`), 0 for a bundle that stores none.
    dead_end : {'nearest', 'restart'}
        What the walk does at a key motion with no way on.
    max_duration : float, optional
        Use only the first seconds of the music.
    rigid : bool
        Give the decoded joints fixed SMPL-24 bone lengths (:func:`finish_joints`).
    clean_feet : bool
        Ground the feet and lock planted ones (:func:`finish_joints`; on by default,
        docs/motion-cleanup.md).
    beat_options : dict, optional
        Keyword arguments of :func:`rdkit_dance.audio.load_music`: ``config`` (a
        :class:`~rdkit_dance.audio.BeatConfig`: tempo range, clarity threshold, ...) and
        ``allow_no_beats`` (:func:`rdkit_dance.cli.beats.beat_options_from_args` makes them
        from ``--tempo-range``, ``--min-clarity``, ``--allow-no-beats``).
    generation : dict, optional
        Generation options over the bundle's stored ones (:func:`generation_options`:
        ``repeat_penalty``, ``interp_top_k``, ``interp_top_p``, ``max_hold``,
        ``merge_similar``, ``neighbours``, ``neighbour_weight``, ``interp_temperature``,
        ``walk_seed_from_music`` (:func:`walk_seed`); docs/interpolator.md, docs/graph.md).

    Returns
    -------
    Dance
        ``joints`` (T, 24, 3) metres at 60 fps, ``beat_frames``, ``key_frames``,
        ``top_codes``, ``bottom_codes``, ``genre``, ``seed``, ``music``; ``meta`` holds the
        tempo, the walk log and per-stage seconds.

    Raises
    ------
    rdkit_dance.errors.AudioError
        Missing, corrupt or silent music, or fewer than two beats.
    rdkit_dance.errors.GraphError / rdkit_dance.errors.StyleError
        Unknown genre.
    """
    import torch

    from .graph import tokenizer_code_vectors, walk, walk_graph
    from .interpolator import interpolate_dance

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if not isinstance(bundle, Bundle):
        bundle = load_bundle(bundle)
    timings["load_models"] = time.perf_counter() - t0
    if genre is not None:  # an unknown genre fails before the music is read
        bundle.graph.check_genre(genre)
    opts = generation_options(bundle, generation, interp_temperature=interp_temperature)

    # 1. Music -> beat frames (60 fps) -> key frames.
    t = time.perf_counter()
    m, n_frames, frames = music_key_frames(music, max_duration=max_duration,
                                           beat_options=beat_options)
    timings["beats"] = time.perf_counter() - t

    # 2-4 on one torch thread, whatever the caller's setting: summation order then does not
    # depend on the thread count (2 threads moved joints by up to 6e-7 m), and for models this
    # small one thread is no slower (docs/reliability.md has the figures).
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        # 2. Walk the transition graph: one key motion per beat.
        t = time.perf_counter()
        vectors = tokenizer_code_vectors(bundle.tokenizer)
        graph = walk_graph(bundle.graph, vectors, opts["merge_similar"], opts["neighbours"],
                           opts["neighbour_weight"])
        path = walk(graph, len(frames), seed=walk_seed(seed, frames, opts),
                    temperature=walk_temperature,
                    genre=genre, no_repeat=no_repeat, pinned=pinned, dead_end=dead_end,
                    code_vectors=vectors)
        timings["walk"] = time.perf_counter() - t

        # 3. Style vector, then top and bottom codes between the key motions.
        t = time.perf_counter()
        style, style_genre = choose_style(bundle, path.nodes, genre, style_clip)
        torch.manual_seed(seed)
        top, bottom = interpolate_dance(bundle.top_model, bundle.bottom_model, frames,
                                        list(path.nodes), n_frames, style=style,
                                        temperature=opts["interp_temperature"],
                                        top_k=opts["interp_top_k"],
                                        seed=seed if opts["interp_temperature"] > 0 else None,
                                        repeat_penalty=opts["repeat_penalty"],
                                        top_p=opts["interp_top_p"], max_hold=opts["max_hold"])
        timings["interpolate"] = time.perf_counter() - t

        # 4. Codes -> joints (root path from the velocity decoder, or from the feet with the
        # bundle's root_from_feet), rigid bones, feet on the floor.
        t = time.perf_counter()
        joints = finish_joints(bundle.tokenizer.decode_chunked(top, bottom, np.zeros(3),
                                                               n_frames), rigid, clean_feet,
                               opts["root_from_feet"])
        timings["decode"] = time.perf_counter() - t
    finally:
        torch.set_num_threads(threads)
    timings["total"] = time.perf_counter() - t0

    return dance_from_codes(joints, m, frames, top, bottom, genre or style_genre, seed,
                            {"walk": [[s.beat, list(s.node), s.how] for s in path.log],
                             "timings_s": timings,
                             "bundle": str(bundle.path) if bundle.path else None,
                             "style_genre": style_genre, "clean_feet": bool(clean_feet),
                             "generation": opts})
