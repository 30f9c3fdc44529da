"""The graph from a corpus folder, the recovery check, and ``rdkit-dance graph``.

Part of :mod:`rdkit_dance.graph` (import from there). :func:`recovery` is the teaching check on
the sample corpus, whose choreography came from a known key-pose Markov chain.
"""
from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..errors import GraphError
from ..skeleton import BOTTOM_RATE, TOP_RATE
from .core import TransitionGraph, build_graph
from .keys import ClipCodes, KeyMotion, majority
from .random_walk import walk

# ------------------------------------------------------------------------------------------
# The teaching check: does the learned graph recover the generator's key-pose chain?
# ------------------------------------------------------------------------------------------
def _node_labels(graph: TransitionGraph, genre: str, true_poses: Mapping[str, Sequence[int]],
                 true_beats: Mapping[str, np.ndarray] | None,
                 clip_genre: Mapping[str, str]) -> tuple[dict, int, int]:
    """Majority true key pose of each node over its sources in one genre.

    Returns ``(labels {node: pose}, agreeing sources, all sources)``. A source (clip, beat,
    frame) is mapped to the true key pose of the nearest true beat to its frame when true
    beat frames are given (so beats from a beat tracker work too), else of its beat index.
    """
    labels = {}
    agree = total = 0
    for n in graph.nodes:
        votes: Counter = Counter()
        for clip, k, f in graph.sources(n):
            if clip_genre.get(clip) != genre or clip not in true_poses:
                continue
            seq = true_poses[clip]
            if true_beats is not None and clip in true_beats and len(true_beats[clip]):
                tb = np.asarray(true_beats[clip])
                j = int(np.argmin(np.abs(tb - f)))
            else:
                j = k
            if 0 <= j < len(seq):
                votes[seq[j]] += 1
        if votes:
            lab = majority(votes)
            labels[n] = lab
            agree += votes[lab]
            total += sum(votes.values())
    return labels, agree, total


def _recover_level(graph: TransitionGraph, true_poses, generator, true_beats, clip_genre,
                   min_count: int) -> dict:
    styles = {}
    for genre, (poses, T) in sorted(generator.items()):
        if genre not in graph.genres:
            continue
        T = np.asarray(T, dtype=np.float64)
        pos = {p: i for i, p in enumerate(poses)}
        labels, agree, total = _node_labels(graph, genre, true_poses, true_beats, clip_genre)
        # Collapse onto key poses: C holds the walk's weights (edits included), counts the
        # observed transitions (for the min_count edge threshold).
        C = np.zeros_like(T)
        counts = np.zeros_like(T)
        for e in graph.edges(genre):
            la, lb = labels.get(e.source), labels.get(e.target)
            if la in pos and lb in pos:
                C[pos[la], pos[lb]] += e.weight_in(genre)
                counts[pos[la], pos[lb]] += e.genres[genre]
        rows = C.sum(1) > 0
        P = np.divide(C, C.sum(1, keepdims=True), out=np.zeros_like(C), where=C.sum(1,
                      keepdims=True) > 0)
        learned = counts >= min_count
        true = T > 0
        tp = int((learned & true).sum())
        per_pose = Counter(labels.values())
        styles[genre] = {
            "key_poses": len(poses),
            "nodes": len(labels),
            "true_edges": int(true.sum()),
            "learned_edges": int(learned.sum()),
            "edge_precision": float(tp / learned.sum()) if learned.sum() else 0.0,
            "edge_recall": float(tp / true.sum()) if true.sum() else 0.0,
            "rows_covered": float(rows.mean()) if len(rows) else 0.0,
            "tv_distance": float(0.5 * np.abs(P - T)[rows].sum(1).mean()) if rows.any() else 1.0,
            "mean_abs_diff": float(np.abs(P - T)[rows].mean()) if rows.any() else 1.0,
            "purity": agree / total if total else 0.0,
            "nodes_per_pose": (sum(per_pose.values()) / len(per_pose)) if per_pose else 0.0,
            "max_nodes_per_pose": max(per_pose.values()) if per_pose else 0,
            "poses_found": len(per_pose),
            "poses": list(poses),
            "learned_matrix": P.tolist(),
            "true_matrix": T.tolist(),
        }
    keys = ("edge_precision", "edge_recall", "tv_distance", "mean_abs_diff", "purity",
            "nodes_per_pose", "rows_covered")
    mean = {k: float(np.mean([s[k] for s in styles.values()])) if styles else float("nan")
            for k in keys}
    return {"styles": styles, "mean": mean, "nodes": len(graph)}


def recovery_from_arrays(graph: TransitionGraph, true_poses: Mapping[str, Sequence[int]],
                         generator: Mapping[str, tuple[Sequence[int], Any]],
                         true_beat_frames: Mapping[str, Any] | None = None,
                         clip_genres: Mapping[str, str] | None = None,
                         min_count: int = 1) -> dict:
    """How well a learned graph recovers a known key-pose Markov chain (the teaching check).

    Each learned node is labelled with the true key pose behind most of its sources (per
    style), the learned graph is collapsed onto key poses, and the collapsed transition
    matrix is compared with the generator's. The same is done for the graph coarsened to top
    codes only, to show what the tokenizer's resolution does.

    Parameters
    ----------
    graph : TransitionGraph
    true_poses : dict clip -> sequence of labels (int or str)
        The true key pose at each beat of each clip.
    generator : dict genre -> (poses, T)
        The key-pose labels of that style and its (K, K) transition matrix (rows sum to 1),
        ``T[i, j]`` = P(pose ``poses[j]`` next | pose ``poses[i]`` now).
    true_beat_frames : dict clip -> (K,) int, optional
        The true beat frames; when given, a node source is matched to the nearest true beat
        by frame (needed when the graph was built from tracked beats).
    clip_genres : dict clip -> genre, optional
        Defaults to ``graph.meta['clips']`` (written by :func:`build_graph`).
    min_count : int
        A collapsed transition seen fewer times does not count as a learned edge.

    Returns
    -------
    dict
        ``{'styles': {genre: {...}}, 'mean': {...}, 'nodes': N, 'top_only': {same}}`` where
        per style: ``edge_precision, edge_recall`` (collapsed edges vs the generator's nonzero
        entries), ``tv_distance`` (mean over key poses of 0.5 * L1 between learned and true
        next-pose distributions), ``mean_abs_diff`` (mean |P - T| over those rows),
        ``rows_covered``, ``purity`` (share of node sources that agree with the node's label),
        ``nodes_per_pose`` (learned nodes per true key pose: above 1 the tokenizer splits a
        pose into several key motions), ``poses``, ``learned_matrix`` and ``true_matrix``
        (rows and columns in ``poses`` order).
    """
    if len(graph) == 0:
        raise GraphError("recovery: the graph is empty")
    clip_genre = dict(clip_genres or graph.meta.get("clips") or {})
    if not clip_genre:
        raise GraphError("recovery: the graph does not say which clip has which genre; "
                         "pass clip_genres")
    gen = {}
    for genre, (poses, T) in generator.items():
        T = np.asarray(T, dtype=np.float64)
        if T.ndim != 2 or T.shape != (len(poses), len(poses)):
            raise GraphError(f"recovery: generator matrix of {genre!r} has shape {T.shape}, "
                             f"expected ({len(poses)}, {len(poses)})")
        gen[genre] = (list(poses), T)
    if not set(gen) & set(graph.genres):
        raise GraphError(f"recovery: no genre in common (graph {graph.genres}, generator "
                         f"{sorted(gen)})")
    tb = None if true_beat_frames is None else {k: np.asarray(v) for k, v in
                                                 true_beat_frames.items()}
    out = _recover_level(graph, true_poses, gen, tb, clip_genre, min_count)
    out["top_only"] = _recover_level(graph.coarsen("top"), true_poses, gen, tb, clip_genre,
                                     min_count)
    return out


# ------------------------------------------------------------------------------------------
# From a corpus folder
# ------------------------------------------------------------------------------------------
def _as_corpus(corpus: Any):
    from ..datasets import Corpus, load_corpus
    return corpus if isinstance(corpus, Corpus) else load_corpus(corpus)


def true_beat_frames(clip: Any, fps: float = 60.0) -> np.ndarray | None:
    """The true beat frames (60 fps) a manifest keeps for a clip (sample corpus), or None.

    Reads ``beat_frames`` (frames) or ``beat_times`` (seconds, ``f = round(60 t)``) from
    :attr:`Clip.extra`.
    """
    ex = clip.extra
    if ex.get("beat_frames") is not None:
        return np.asarray(ex["beat_frames"], dtype=np.int64)
    if ex.get("beat_times") is not None:
        return np.round(np.asarray(ex["beat_times"], dtype=np.float64) * fps).astype(np.int64)
    return None


def true_key_poses(clip: Any) -> list[int] | None:
    """The true key pose per beat a manifest keeps for a clip (sample corpus), or None."""
    for k in ("key_poses", "key_pose_sequence", "key_pose_ids"):
        if clip.extra.get(k) is not None:
            return [int(p) for p in clip.extra[k]]
    return None


def _clip_truth(clip: Any, dance: Any = None) -> tuple[list | None, np.ndarray | None]:
    """(true key pose per beat, true beat frames) from the manifest, else the dance file's
    ``meta['key_pose_sequence']`` and ``beat_frames`` (the sample corpus writes both)."""
    poses, beats = true_key_poses(clip), true_beat_frames(clip)
    if poses is None or beats is None:
        if dance is None:
            try:
                dance = clip.load_dance(fps=60.0)
            except (OSError, ValueError):
                return poses, beats
        if poses is None and dance.meta.get("key_pose_sequence") is not None:
            poses = list(dance.meta["key_pose_sequence"])
        if beats is None and dance.beat_frames is not None:
            beats = np.asarray(dance.beat_frames, dtype=np.int64)
    return poses, beats


def _clip_beats(clip: Any, dance: Any, beats: str) -> np.ndarray:
    if beats == "true":
        f = true_beat_frames(clip, dance.fps)
        if f is None:
            f = dance.beat_frames
        if f is None:
            raise GraphError(f"clip {clip.name!r}: no beats in the manifest or the dance file; "
                             "let rdkit_dance.datasets.prepare_corpus find them (what `rdkit-dance "
                             "graph build` and `train` do) or use beats='librosa'")
        return f[f < dance.n_frames]     # beats after the dance ends carry no key motion
    if beats == "dance":
        if dance.beat_frames is None:
            raise GraphError(f"clip {clip.name!r}: the dance file has no beat_frames")
        return dance.beat_frames
    if beats == "librosa":
        if clip.music is None:
            raise GraphError(f"clip {clip.name!r}: no music file to beat-track")
        from ..audio import load_music
        return np.asarray(load_music(clip.music).beat_frames, dtype=np.int64)
    raise GraphError(f"beats must be 'true', 'dance' or 'librosa', got {beats!r}")


def clip_codes_from_corpus(corpus: Any, tokenizer: Any = None, beats: str = "true",
                           split: str | None = "train",
                           codes: Callable[[Any, Any], tuple] | None = None) -> list[ClipCodes]:
    """Per-clip codes and beats of a corpus, ready for :func:`build_graph`.

    Parameters
    ----------
    corpus : Corpus or path to a corpus folder
    tokenizer : object with ``encode(joints (T,24,3)) -> (top (ceil(T/16),),
        bottom (ceil(T/4),))``, optional
        Without one (and without ``codes``), the codes stored in each dance file are used.
    beats : 'true', 'dance' or 'librosa'
        'true': the beats the manifest keeps (sample corpus) or the dance file's
        ``beat_frames``; 'dance': the dance file's; 'librosa': track the clip's music
        (:func:`rdkit_dance.audio.load_music`), as the paper does.
    split : str or None
        Only clips of this split (None: all).
    codes : callable (clip, dance) -> (top_codes, bottom_codes), optional
        Overrides the tokenizer, e.g. :func:`oracle_codes`.
    """
    corpus = _as_corpus(corpus)
    clips = corpus.clips if split is None else corpus.split(split)
    if not clips:
        raise GraphError(f"{corpus.root}: no clips in split {split!r}")
    out = []
    for clip in clips:
        dance = clip.load_dance(fps=60.0)
        if codes is not None:
            top, bottom = codes(clip, dance)
        elif tokenizer is not None:
            top, bottom = tokenizer.encode(dance.joints)
        elif dance.top_codes is not None and dance.bottom_codes is not None:
            top, bottom = dance.top_codes, dance.bottom_codes
        else:
            raise GraphError(f"clip {clip.name!r}: no tokenizer given and the dance file has "
                             "no top_codes/bottom_codes")
        if hasattr(top, "detach"):
            top, bottom = top.detach().cpu().numpy(), bottom.detach().cpu().numpy()
        out.append(ClipCodes(clip.name, clip.genre, np.asarray(top).reshape(-1),
                             np.asarray(bottom).reshape(-1), _clip_beats(clip, dance, beats)))
    return out


def build_graph_from_corpus(corpus: Any, tokenizer: Any = None, beats: str = "true",
                            split: str | None = "train",
                            codes: Callable[[Any, Any], tuple] | None = None) -> TransitionGraph:
    """Build the transition graph of a corpus folder (paper 2.2): tokenize every dance of
    ``split``, take its beats, and count key-motion transitions.

    Parameters are those of :func:`clip_codes_from_corpus`. The graph's ``meta`` records the
    corpus, split, beats source and tokenizer.
    """
    corpus = _as_corpus(corpus)
    clips = clip_codes_from_corpus(corpus, tokenizer, beats, split, codes)
    meta = {"corpus": str(corpus.root), "split": split, "beats": beats,
            "codes": ("custom" if codes is not None else
                      type(tokenizer).__name__ if tokenizer is not None else "dance files")}
    return build_graph(clips, meta=meta)


def oracle_codes(corpus: Any) -> Callable[[Any, Any], tuple[np.ndarray, np.ndarray]]:
    """A perfect "tokenizer" for the sample corpus: every code window gets the id of the true
    key pose of the nearest beat (``genre_index * 1000 + pose``, at both levels). A graph
    built with it is the generator's chain as counted from the corpus: the upper bound a real
    tokenizer is compared with in :func:`recovery`."""
    corpus = _as_corpus(corpus)
    gindex = {g: i for i, g in enumerate(corpus.genres)}

    def codes(clip: Any, dance: Any) -> tuple[np.ndarray, np.ndarray]:
        poses, beats = _clip_truth(clip, dance)
        if poses is None or beats is None:
            raise GraphError(f"clip {clip.name!r}: the manifest has no true key poses/beats "
                             "(oracle codes need the sample corpus)")
        beats = beats[:len(poses)]
        T = dance.n_frames

        def level(rate: int) -> np.ndarray:
            centre = np.arange(-(-T // rate)) * rate + rate // 2
            j = np.abs(centre[:, None] - beats[None, :]).argmin(1)
            return gindex[clip.genre] * 1000 + np.asarray(poses)[j]

        return level(TOP_RATE), level(BOTTOM_RATE)

    return codes


def load_generator_graph(corpus: Any) -> dict[str, tuple[list[str], np.ndarray]]:
    """The sample corpus's true key-pose chains: ``{genre: (key pose names, T (K, K))}``.

    Reads ``generator_graph.json`` in the corpus folder (written by
    :func:`rdkit_dance.synth.make_corpus`: ``{"styles": {style: {"key_poses": [names],
    "transition": K x K}}}``); ``T[i, j]`` = P(pose j next | pose i now).
    """
    corpus = _as_corpus(corpus)
    path = Path(corpus.root) / "generator_graph.json"
    if not path.is_file():
        raise GraphError(f"{corpus.root}: no generator_graph.json (only the sample corpus made "
                         "by `rdkit-dance synth` knows its true key-pose chain)")
    try:
        data = json.loads(path.read_text())
        out = {}
        for genre, s in data["styles"].items():
            T = np.asarray(s["transition"], dtype=np.float64)
            names = [str(n) for n in s["key_poses"]]
            if T.shape != (len(names), len(names)):
                raise ValueError(f"style {genre!r}: transition has shape {T.shape} for "
                                 f"{len(names)} key poses")
            out[str(genre)] = (names, T)
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, AttributeError, TypeError,
            ValueError) as exc:
        raise GraphError(f"{path}: malformed generator graph ({type(exc).__name__}: {exc})") \
            from None
    return out


def recovery(graph: TransitionGraph, corpus: Any, min_count: int = 1) -> dict:
    """:func:`recovery_from_arrays` with the true key poses, beats and generator chain read
    from a sample-corpus folder (its manifest and ``generator_graph.json``)."""
    corpus = _as_corpus(corpus)
    gen = load_generator_graph(corpus)
    poses, beats = {}, {}
    for clip in corpus.clips:
        p, b = _clip_truth(clip)
        if p is None or clip.genre not in gen:
            continue
        names = gen[clip.genre][0]
        # The manifest keeps key pose indices (into the style's key_poses); label by name.
        poses[clip.name] = [names[int(i)] if not isinstance(i, str) else i for i in p]
        if b is not None:
            beats[clip.name] = b[:len(p)]
    if not poses:
        raise GraphError(f"{corpus.root}: the manifest keeps no true key poses")
    return recovery_from_arrays(graph, poses, gen, beats or None,
                                {c.name: c.genre for c in corpus.clips}, min_count)


# ------------------------------------------------------------------------------------------
# Command line: rdkit-dance graph build | summary | walk | recovery
# ------------------------------------------------------------------------------------------
def _parse_pin(text: str) -> tuple[int, KeyMotion]:
    try:
        beat, code = text.split("=")
        t, b = code.split(",")
        return int(beat), (int(t), int(b))
    except ValueError:
        raise GraphError(f"--pin {text!r}: expected BEAT=TOP,BOTTOM, e.g. 8=12,301") from None


def _cmd_build(args: Any) -> int:
    tok = None
    codes = None
    if args.tokenizer == "oracle":
        codes = oracle_codes(args.data)
    elif args.tokenizer:
        from ..vqvae import Tokenizer
        tok = Tokenizer.load(args.tokenizer)
    data = args.data
    if args.beats == "true":
        # Clips without beat times get them as training does: the music's (tracked once,
        # cached in beats.json) or the motion's own (docs/data.md).
        from ..datasets import prepare_corpus
        data = prepare_corpus(args.data)
    g = build_graph_from_corpus(data, tok, beats=args.beats,
                                split=None if args.split == "all" else args.split, codes=codes)
    if args.tokenizer and args.tokenizer != "oracle":
        g.meta["tokenizer"] = str(args.tokenizer)
    path = g.save(args.out)
    s = g.summary()
    print(f"{path}: {s['nodes']} key motions, {s['edges']} edges, {s['sinks']} sinks, "
          f"genres {', '.join(s['genres'])}")
    return 0


def _cmd_summary(args: Any) -> int:
    s = TransitionGraph.load(args.graph).summary()
    print(json.dumps(s, indent=1))
    return 0


def _cmd_walk(args: Any) -> int:
    g = TransitionGraph.load(args.graph)
    pins = dict(_parse_pin(p) for p in args.pin or [])
    w = walk(g, args.beats, seed=args.seed, temperature=args.temperature, genre=args.genre,
             no_repeat=not args.allow_repeats, pinned=pins, dead_end="restart")
    if args.json:
        print(json.dumps({"nodes": [list(n) for n in w.nodes],
                          "log": [{"beat": s.beat, "how": s.how, "note": s.note}
                                  for s in w.log]}, indent=1))
    else:
        for s in w.log:
            print(f"{s.beat:4d}  T{s.node[0]:<4d} B{s.node[1]:<4d} {s.how}"
                  + (f"  ({s.note})" if s.note else ""))
    return 0


def _cmd_recovery(args: Any) -> int:
    r = recovery(TransitionGraph.load(args.graph), args.data)
    for level, rr in (("top+bottom", r), ("top only", r["top_only"])):
        print(f"{level}: {rr['nodes']} nodes")
        for genre, s in rr["styles"].items():
            print(f"  {genre:10s} precision {s['edge_precision']:.2f}  recall "
                  f"{s['edge_recall']:.2f}  TV {s['tv_distance']:.3f}  purity "
                  f"{s['purity']:.2f}  nodes/pose {s['nodes_per_pose']:.1f}")
    return 0


def register_cli(subparsers: Any) -> None:
    """Add ``rdkit-dance graph build | summary | walk | recovery``."""
    from ..cliargs import (checked, input_dir, input_file, int_range, output_file,
                           positive_float, seed_arg)
    corpus_dir = input_dir("corpus folder")
    graph_file = input_file("graph file")
    p = subparsers.add_parser("graph", help="build, inspect and walk the key-motion "
                              "transition graph", description="The key-motion transition "
                              "graph of paper section 2.2.")
    sub = p.add_subparsers(dest="graph_command", metavar="ACTION", required=True)
    b = sub.add_parser("build", help="build a graph from a corpus folder")
    b.add_argument("--data", required=True, type=corpus_dir,
                   help="corpus folder (with corpus.json)")
    b.add_argument("--tokenizer", type=input_dir("tokenizer folder", keywords=("oracle",)),
                   help="tokenizer folder, or 'oracle' (true key poses, sample corpus only); "
                        "default: codes stored in the dance files")
    b.add_argument("--beats", choices=("true", "dance", "librosa"), default="true")
    b.add_argument("--split", default="train", choices=("train", "val", "test", "all"),
                   help="clips to build from (default %(default)s)")
    b.add_argument("--out", required=True, type=output_file((".json", ".graphml"), "graph file"),
                   help="graph file (.json, or .graphml to export)")
    b.set_defaults(func=_cmd_build)
    s = sub.add_parser("summary", help="print a graph's statistics")
    s.add_argument("graph", type=graph_file)
    s.set_defaults(func=_cmd_summary)
    w = sub.add_parser("walk", help="random-walk a graph and print the key motions")
    w.add_argument("graph", type=graph_file)
    # One key motion per beat; a million beats is days of music.
    w.add_argument("--beats", type=int_range(1, 1_000_000), required=True,
                   help="number of key motions")
    w.add_argument("--seed", type=seed_arg, default=0)
    w.add_argument("--temperature", type=positive_float, default=1.0)
    w.add_argument("--genre")
    w.add_argument("--pin", action="append", type=checked(_parse_pin, "pin"),
                   metavar="BEAT=TOP,BOTTOM", help="pin a key motion to a beat (repeatable)")
    w.add_argument("--allow-repeats", action="store_true")
    w.add_argument("--json", action="store_true")
    w.set_defaults(func=_cmd_walk)
    r = sub.add_parser("recovery", help="compare a graph of the sample corpus with the "
                       "generator's key-pose chain")
    r.add_argument("graph", type=graph_file)
    r.add_argument("--data", required=True, type=corpus_dir, help="the sample corpus folder")
    r.set_defaults(func=_cmd_recovery)
