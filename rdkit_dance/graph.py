"""The key-motion transition graph: built from the beats, walked to make new key motions.

Paper section 2.2 (SPEC section 4). For every training dance, its music is beat-tracked and
each beat frame ``f`` (60 fps) gives a *key motion*::

    key motion = (top_codes[f // 16], bottom_codes[f // 4])

(clamped at the clip's end). Nodes of a directed graph are key motions; an edge a -> b means b
followed a at the next beat of some dance, with ``weight`` = how often and ``prob`` =
weight / out-weight of a. Generation random-walks this graph, one key motion per beat of the
new music. Beyond the paper's plain walk (SPEC section 4): a seed, temperature, genre-restricted
walks, no immediate repeats, dead ends that restart or jump to the nearest node in code space,
and key motions pinned to chosen beats.

The core works on plain arrays (:func:`build_graph`); :func:`build_graph_from_corpus` pulls the
arrays from a corpus folder and a tokenizer. :func:`recovery` is the teaching check on the
sample corpus, whose choreography came from a known key-pose Markov chain.

Only numpy and networkx are imported at module level (scipy inside functions).
"""
from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Hashable, Iterable, Mapping, NamedTuple, Sequence

import networkx as nx
import numpy as np

__all__ = [
    "KeyMotion", "ClipCodes", "GraphError", "TransitionGraph", "Walk", "Step",
    "key_motions_at", "build_graph", "build_graph_from_corpus", "clip_codes_from_corpus",
    "oracle_codes", "walk", "codebook_vectors", "tokenizer_code_vectors", "recovery",
    "recovery_from_arrays", "load_generator_graph", "true_beat_frames", "true_key_poses",
    "TOP_RATE", "BOTTOM_RATE", "FORMAT",
]

#: Frames per top code and per bottom code at 60 fps (SPEC section 3: 3.75 Hz and 15 Hz).
TOP_RATE = 16
BOTTOM_RATE = 4
#: The ``format`` tag written into graph JSON files.
FORMAT = "rdkit_dance.transition_graph"
_VERSION = 1

#: A key motion: ``(top_code, bottom_code)``. A coarsened graph may use ``-1`` for a level.
KeyMotion = tuple[int, int]


class GraphError(ValueError):
    """A graph, walk request or graph file that cannot be used."""


class ClipCodes(NamedTuple):
    """What :func:`build_graph` needs from one training dance.

    Attributes
    ----------
    name : str
        Clip name (unique), kept in node and edge ``sources``.
    genre : str
    top_codes : np.ndarray [shape=(ceil(T/16),)], int
    bottom_codes : np.ndarray [shape=(ceil(T/4),)], int
    beat_frames : np.ndarray [shape=(K,)], int
        Music beats as motion frames at 60 fps, increasing.
    """

    name: str
    genre: str
    top_codes: np.ndarray
    bottom_codes: np.ndarray
    beat_frames: np.ndarray


# ------------------------------------------------------------------------------------------
# Key motions at beats
# ------------------------------------------------------------------------------------------
def _int_vector(x: Any, what: str, allow_empty: bool = False) -> np.ndarray:
    arr = np.asarray(x)
    if arr.ndim != 1:
        raise GraphError(f"{what}: expected a 1-D array, got shape {arr.shape}")
    if arr.size == 0:
        if allow_empty:
            return arr.astype(np.int64)
        raise GraphError(f"{what}: empty")
    if not np.issubdtype(arr.dtype, np.integer):
        if not np.issubdtype(arr.dtype, np.number) or not np.all(np.isfinite(arr)) \
                or not np.array_equal(arr, np.round(arr)):
            raise GraphError(f"{what}: expected integers, got dtype {arr.dtype}")
    arr = arr.astype(np.int64)
    if np.any(arr < 0):
        raise GraphError(f"{what}: negative values ({int(arr.min())})")
    return arr


def key_motions_at(top_codes: Any, bottom_codes: Any, beat_frames: Any,
                   top_rate: int = TOP_RATE, bottom_rate: int = BOTTOM_RATE,
                   name: str = "clip") -> list[KeyMotion]:
    """The key motion at each beat frame (paper 2.2, SPEC section 4).

    Parameters
    ----------
    top_codes : array-like [shape=(ceil(T/16),)], int
    bottom_codes : array-like [shape=(ceil(T/4),)], int
    beat_frames : array-like [shape=(K,)], int
        Beat frames at 60 fps, strictly increasing. Frames past the end of the codes use the
        last code (a beat in the final partial window).
    top_rate, bottom_rate : int
        Frames per top / bottom code (16 and 4 for the VQ-VAE-2 of SPEC section 3).
    name : str
        Used in error messages.

    Returns
    -------
    list of (int, int)
        ``(top_codes[f // 16], bottom_codes[f // 4])`` per beat, length K.
    """
    top = _int_vector(top_codes, f"{name}: top_codes")
    bottom = _int_vector(bottom_codes, f"{name}: bottom_codes")
    beats = _int_vector(beat_frames, f"{name}: beat_frames", allow_empty=True)
    if beats.size > 1 and np.any(np.diff(beats) <= 0):
        raise GraphError(f"{name}: beat_frames must be strictly increasing")
    ti = np.minimum(beats // top_rate, len(top) - 1)
    bi = np.minimum(beats // bottom_rate, len(bottom) - 1)
    return [(int(t), int(b)) for t, b in zip(top[ti], bottom[bi])]


def _node(x: Any, what: str = "node") -> KeyMotion:
    """Parse a node given as a pair of ints (tuple, list or array)."""
    try:
        a, b = x
        if float(a) != int(a) or float(b) != int(b):
            raise ValueError
        return (int(a), int(b))
    except (TypeError, ValueError):
        raise GraphError(f"{what}: expected a key motion (top_code, bottom_code), got {x!r}") \
            from None


# ------------------------------------------------------------------------------------------
# The graph
# ------------------------------------------------------------------------------------------
class TransitionGraph:
    """A key-motion transition graph: a thin wrapper over :class:`networkx.DiGraph`.

    Node attributes (node = ``(top_code, bottom_code)``):
    ``count`` (beats on which it occurs), ``genres`` ({genre: count}),
    ``sources`` ([(clip, beat_index, frame), ...]).
    Edge attributes: ``count`` (observed transitions), ``weight`` (``count`` until edited),
    ``prob`` (weight / out-weight of the source node; sums to 1 over each node's out-edges),
    ``genres`` ({genre: count}), ``sources`` ([(clip, beat_index_of_a), ...]).

    Attributes
    ----------
    g : networkx.DiGraph
    starts : dict of str -> Counter
        Per genre, how many dances start at each node (the start distribution).
    meta : dict
        JSON-able facts about how it was built (beats source, tokenizer, clips ...).
    """

    def __init__(self, g: nx.DiGraph | None = None, starts: Mapping[str, Mapping] | None = None,
                 meta: dict | None = None) -> None:
        self.g = g if g is not None else nx.DiGraph()
        self.starts: dict[str, Counter] = {k: Counter(v) for k, v in (starts or {}).items()}
        self.meta = dict(meta or {})
        self._version = 0           # bumped by every edit; invalidates cached chains
        self._cache: dict = {}

    # -- basic facts ---------------------------------------------------------------------------
    def __len__(self) -> int:
        return self.g.number_of_nodes()

    def __contains__(self, node: Any) -> bool:
        try:
            return _node(node) in self.g
        except GraphError:
            return False

    def __repr__(self) -> str:
        return (f"TransitionGraph({self.g.number_of_nodes()} key motions, "
                f"{self.g.number_of_edges()} edges, genres={self.genres})")

    @property
    def nodes(self) -> list[KeyMotion]:
        """All key motions, sorted (the order every walk and matrix uses)."""
        return sorted(self.g.nodes)

    @property
    def genres(self) -> list[str]:
        """Sorted genres seen on any node."""
        if "genres" not in self._cache:
            gs: set[str] = set()
            for _, d in self.g.nodes(data=True):
                gs.update(d["genres"])
            self._cache["genres"] = sorted(gs)
        return list(self._cache["genres"])

    def check_genre(self, genre: str | None) -> None:
        """Raise :class:`GraphError` for a genre the graph has never seen (None is fine)."""
        if genre is None:
            return
        if self.g.number_of_nodes() == 0:
            raise GraphError("the graph is empty (no key motions): build it from some dances")
        if genre not in self.genres:
            raise GraphError(f"unknown genre {genre!r}; this graph has {self.genres}")

    def check_node(self, node: Any, what: str = "node") -> KeyMotion:
        n = _node(node, what)
        if n not in self.g:
            raise GraphError(f"{what} {n} is not a key motion of this graph")
        return n

    def nodes_in(self, genre: str | None) -> list[KeyMotion]:
        """Sorted key motions seen in ``genre`` (all when None)."""
        self.check_genre(genre)
        if genre is None:
            return self.nodes
        return sorted(n for n, d in self.g.nodes(data=True) if d["genres"].get(genre, 0) > 0)

    def start_counts(self, genre: str | None = None) -> Counter:
        """How many dances (of ``genre``, or all) start at each node still in the graph."""
        self.check_genre(genre)
        out: Counter = Counter()
        for gname, c in self.starts.items():
            if genre is None or gname == genre:
                out.update({n: k for n, k in c.items() if n in self.g})
        return out

    # -- transition probabilities ---------------------------------------------------------------
    def _edge_weight(self, d: dict, genre: str | None) -> float:
        # A genre's share of an edge keeps the user's reweighting: weight * genre_count / count.
        if genre is None:
            return float(d["weight"])
        gc = d["genres"].get(genre, 0)
        if gc <= 0:
            return 0.0
        return float(d["weight"]) * gc / max(d["count"], 1)

    def next_distribution(self, node: Any, genre: str | None = None, temperature: float = 1.0,
                          no_repeat: bool = True) -> tuple[list[KeyMotion], np.ndarray]:
        """Admissible next key motions after ``node`` and their probabilities.

        Parameters
        ----------
        node : (int, int)
        genre : str or None
            Only edges seen in this genre (their genre share of the weight).
        temperature : float > 0
            Probabilities proportional to ``p ** (1 / temperature)``: below 1 sharpens
            towards the most frequent transition, above 1 flattens towards uniform.
        no_repeat : bool
            Leave out the self-loop (the same key motion on the next beat).

        Returns
        -------
        nodes : list of (int, int), sorted
        probs : np.ndarray [shape=(len(nodes),)], float64
            Sums to 1, or both empty when ``node`` is a dead end under these settings.
        """
        n = self.check_node(node)
        self.check_genre(genre)
        _check_temperature(temperature)
        return self._next(n, genre, temperature, no_repeat)

    def _next(self, n: KeyMotion, genre: str | None, temperature: float,
              no_repeat: bool) -> tuple[list[KeyMotion], np.ndarray]:
        succ = []
        for v in sorted(self.g.succ[n]):
            if no_repeat and v == n:
                continue
            w = self._edge_weight(self.g.edges[n, v], genre)
            if w > 0:
                succ.append((v, w))
        if not succ:
            return [], np.zeros(0)
        return [v for v, _ in succ], _tempered(np.array([w for _, w in succ]), temperature)

    def _renormalise(self, node: KeyMotion) -> None:
        out = self.g.succ[node]
        total = sum(float(d["weight"]) for d in out.values())
        for d in out.values():
            d["prob"] = float(d["weight"]) / total if total > 0 else 0.0

    def _touch(self) -> None:
        self._version += 1
        self._cache.clear()

    # -- edits (the walk editor's operations) ---------------------------------------------------
    def prune_edge(self, a: Any, b: Any) -> None:
        """Remove the edge a -> b; a's other out-edges are renormalised."""
        a, b = self.check_node(a, "a"), self.check_node(b, "b")
        if not self.g.has_edge(a, b):
            raise GraphError(f"no edge {a} -> {b} to prune")
        self.g.remove_edge(a, b)
        self._renormalise(a)
        self._touch()

    def _restore_edge(self, a: KeyMotion, b: KeyMotion, data: Mapping) -> None:
        """Put back an edge removed by :meth:`prune_edge` (the editor's undo)."""
        self.g.add_edge(a, b, **{k: (dict(v) if isinstance(v, dict) else
                                     list(v) if isinstance(v, list) else v)
                                 for k, v in data.items()})
        self._renormalise(a)
        self._touch()

    def reweight_edge(self, a: Any, b: Any, weight: float) -> None:
        """Set the weight of a -> b (a positive number; counts stay as observed) and
        renormalise a's out-edges. Use :meth:`prune_edge` to remove an edge."""
        a, b = self.check_node(a, "a"), self.check_node(b, "b")
        if not self.g.has_edge(a, b):
            raise GraphError(f"no edge {a} -> {b} to reweight")
        w = float(weight)
        if not (math.isfinite(w) and w > 0):
            raise GraphError(f"weight must be a positive finite number, got {weight!r} "
                             "(use prune_edge to remove an edge)")
        self.g.edges[a, b]["weight"] = w
        self._renormalise(a)
        self._touch()

    def remove_node(self, node: Any) -> None:
        """Remove a key motion, its edges and its starts; predecessors are renormalised."""
        n = self.check_node(node)
        preds = [p for p in self.g.pred[n] if p != n]
        self.g.remove_node(n)
        for p in preds:
            self._renormalise(p)
        for c in self.starts.values():
            c.pop(n, None)
        self._touch()

    def copy(self) -> "TransitionGraph":
        """A deep copy (edits on it leave this graph alone)."""
        return TransitionGraph.from_dict(self.to_dict())

    # -- merging nodes ---------------------------------------------------------------------------
    def coarsen(self, key: Callable[[KeyMotion], Hashable] | str) -> "TransitionGraph":
        """Merge nodes that ``key`` maps to the same value (counts, weights, genres and sources
        summed; edges inside a group become self-loops). This equals rebuilding the graph from
        the mapped per-beat sequences, so it shows what a coarser tokenizer would give.

        Parameters
        ----------
        key : callable or 'top' or 'bottom'
            Node -> new node. 'top' keeps the top code only (``(top, -1)``), 'bottom' the
            bottom code only (``(-1, bottom)``). A callable must return (int, int).
        """
        if key == "top":
            key = lambda n: (n[0], -1)  # noqa: E731
        elif key == "bottom":
            key = lambda n: (-1, n[1])  # noqa: E731
        elif not callable(key):
            raise GraphError(f"key must be 'top', 'bottom' or a callable, got {key!r}")
        mapping = {n: key(n) for n in self.g.nodes}
        g = nx.DiGraph()
        for n in self.nodes:
            d = self.g.nodes[n]
            m = mapping[n]
            if m not in g:
                g.add_node(m, count=0, genres={}, sources=[])
            nd = g.nodes[m]
            nd["count"] += d["count"]
            _add_counts(nd["genres"], d["genres"])
            nd["sources"].extend(d["sources"])
        for a, b in sorted(self.g.edges):
            d = self.g.edges[a, b]
            ma, mb = mapping[a], mapping[b]
            if not g.has_edge(ma, mb):
                g.add_edge(ma, mb, count=0, weight=0.0, prob=0.0, genres={}, sources=[])
            ed = g.edges[ma, mb]
            ed["count"] += d["count"]
            ed["weight"] += float(d["weight"])
            _add_counts(ed["genres"], d["genres"])
            ed["sources"].extend(d["sources"])
        for nd in g.nodes.values():
            nd["sources"].sort()
        for ed in g.edges.values():
            ed["sources"].sort()
        starts = {}
        for gname, c in self.starts.items():
            nc: Counter = Counter()
            for n, k in c.items():
                if n in mapping:
                    nc[mapping[n]] += k
            starts[gname] = nc
        out = TransitionGraph(g, starts, dict(self.meta, coarsened=True))
        for n in out.g.nodes:
            out._renormalise(n)
        return out

    # -- statistics ------------------------------------------------------------------------------
    def summary(self) -> dict:
        """Statistics a user wants first.

        Returns
        -------
        dict
            ``nodes, edges, beats`` (total node count), ``sinks`` (no out-edge),
            ``isolated`` (no edge at all), ``self_loops``, ``mean_out_degree``,
            ``entropy_bits`` (count-weighted mean entropy of the next-key-motion
            distribution, bits; 0 = deterministic), ``start_nodes``, ``genres``:
            per genre ``{nodes, edges, beats, starts}``.
        """
        g = self.g
        n = g.number_of_nodes()
        ent_num = ent_den = 0.0
        for v in g.nodes:
            ps = np.array([d["prob"] for d in g.succ[v].values()])
            if ps.size:
                ps = ps[ps > 0]
                w = g.nodes[v]["count"]
                ent_num += w * float(-(ps * np.log2(ps)).sum())
                ent_den += w
        per_genre = {}
        for gen in self.genres:
            per_genre[gen] = {
                "nodes": sum(1 for _, d in g.nodes(data=True) if d["genres"].get(gen, 0) > 0),
                "edges": sum(1 for _, _, d in g.edges(data=True) if d["genres"].get(gen, 0) > 0),
                "beats": sum(d["genres"].get(gen, 0) for _, d in g.nodes(data=True)),
                "starts": int(sum(self.starts.get(gen, Counter()).values())),
            }
        return {
            "nodes": n,
            "edges": g.number_of_edges(),
            "beats": int(sum(d["count"] for _, d in g.nodes(data=True))),
            "sinks": sum(1 for v in g.nodes if g.out_degree(v) == 0),
            "isolated": sum(1 for v in g.nodes if g.degree(v) == 0),
            "self_loops": nx.number_of_selfloops(g),
            "mean_out_degree": g.number_of_edges() / n if n else 0.0,
            "entropy_bits": ent_num / ent_den if ent_den else 0.0,
            "start_nodes": len(self.start_counts()) if n else 0,
            "genres": per_genre,
        }

    # -- files -----------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """A JSON-able node-link dict; canonical (sorted), so equal graphs give equal dicts."""
        nodes = []
        for n in self.nodes:
            d = self.g.nodes[n]
            nodes.append({"top": n[0], "bottom": n[1], "count": int(d["count"]),
                          "genres": dict(sorted(d["genres"].items())),
                          "sources": [list(s) for s in d["sources"]]})
        edges = []
        for a, b in sorted(self.g.edges):
            d = self.g.edges[a, b]
            edges.append({"source": list(a), "target": list(b), "count": int(d["count"]),
                          "weight": float(d["weight"]), "prob": float(d["prob"]),
                          "genres": dict(sorted(d["genres"].items())),
                          "sources": [list(s) for s in d["sources"]]})
        starts = {gname: [[n[0], n[1], int(k)] for n, k in sorted(c.items()) if k > 0]
                  for gname, c in sorted(self.starts.items())}
        return {"format": FORMAT, "version": _VERSION, "meta": self.meta,
                "nodes": nodes, "edges": edges, "starts": starts}

    @classmethod
    def from_dict(cls, data: Mapping, what: str = "graph") -> "TransitionGraph":
        """Inverse of :meth:`to_dict`; raises :class:`GraphError` naming the problem."""
        if not isinstance(data, Mapping) or data.get("format") != FORMAT:
            raise GraphError(f"{what}: not a transition graph (expected format {FORMAT!r})")
        if data.get("version") != _VERSION:
            raise GraphError(f"{what}: graph file version {data.get('version')!r}, this "
                             f"rdkit_dance reads version {_VERSION}")
        g = nx.DiGraph()
        try:
            for i, nd in enumerate(data["nodes"]):
                g.add_node((int(nd["top"]), int(nd["bottom"])), count=int(nd["count"]),
                           genres={str(k): int(v) for k, v in nd["genres"].items()},
                           sources=[(str(s[0]), int(s[1]), int(s[2])) for s in nd["sources"]])
            for i, ed in enumerate(data["edges"]):
                a, b = _node(ed["source"], f"{what}: edge {i} source"), \
                    _node(ed["target"], f"{what}: edge {i} target")
                if a not in g or b not in g:
                    raise GraphError(f"{what}: edge {i} {a} -> {b} names a missing node")
                g.add_edge(a, b, count=int(ed["count"]), weight=float(ed["weight"]),
                           prob=float(ed["prob"]),
                           genres={str(k): int(v) for k, v in ed["genres"].items()},
                           sources=[(str(s[0]), int(s[1])) for s in ed["sources"]])
            starts = {str(gname): Counter({(int(t), int(b)): int(k) for t, b, k in rows})
                      for gname, rows in data["starts"].items()}
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            if isinstance(exc, GraphError):
                raise
            raise GraphError(f"{what}: malformed graph data ({type(exc).__name__}: {exc})") \
                from None
        return cls(g, starts, dict(data.get("meta") or {}))

    def save(self, path: str | Path) -> Path:
        """Write the graph as human-readable JSON (atomically). ``.graphml`` writes GraphML
        instead (for Gephi/Cytoscape; :meth:`load` reads JSON only)."""
        path = Path(path)
        if path.suffix.lower() == ".graphml":
            return self.export_graphml(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_dict(), indent=1))
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "TransitionGraph":
        """Read a graph written by :meth:`save` (JSON)."""
        path = Path(path)
        if not path.is_file():
            raise GraphError(f"{path}: no such graph file")
        try:
            data = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise GraphError(f"{path}: not valid JSON ({exc})") from None
        return cls.from_dict(data, what=str(path))

    def export_graphml(self, path: str | Path) -> Path:
        """Write GraphML: node ids ``"top,bottom"``, scalar attributes, and ``genres`` as a
        JSON string (GraphML has no dict type). Sources are left out (they can be large)."""
        path = Path(path)
        h = nx.DiGraph()
        for n, d in self.g.nodes(data=True):
            h.add_node(f"{n[0]},{n[1]}", top=n[0], bottom=n[1], count=int(d["count"]),
                       genre=_majority(d["genres"]) or "", genres=json.dumps(d["genres"]))
        for a, b, d in self.g.edges(data=True):
            h.add_edge(f"{a[0]},{a[1]}", f"{b[0]},{b[1]}", count=int(d["count"]),
                       weight=float(d["weight"]), prob=float(d["prob"]),
                       genres=json.dumps(d["genres"]))
        path.parent.mkdir(parents=True, exist_ok=True)
        nx.write_graphml(h, path)
        return path


def _add_counts(into: dict, more: Mapping) -> None:
    for k, v in more.items():
        into[k] = into.get(k, 0) + v


def _majority(counts: Mapping) -> Any:
    """The key with the largest count (ties: the smallest key); None when empty."""
    if not counts:
        return None
    return min(counts, key=lambda k: (-counts[k], str(k)))


def _check_temperature(t: float) -> None:
    if not (isinstance(t, (int, float)) and math.isfinite(t) and t > 0):
        raise GraphError(f"temperature must be a positive number, got {t!r}")


def _tempered(w: np.ndarray, temperature: float) -> np.ndarray:
    """Probabilities proportional to ``w ** (1 / temperature)`` for positive ``w``, computed
    in log space so small temperatures do not overflow."""
    lw = np.log(w) / temperature
    lw -= lw.max()
    p = np.exp(lw)
    return p / p.sum()


def build_graph(clips: Iterable[ClipCodes | Sequence], top_rate: int = TOP_RATE,
                bottom_rate: int = BOTTOM_RATE, meta: dict | None = None) -> TransitionGraph:
    """Build the key-motion transition graph from per-clip codes and beats (paper 2.2).

    Parameters
    ----------
    clips : iterable of ClipCodes or (name, genre, top_codes, bottom_codes, beat_frames)
        ``top_codes`` (ceil(T/16),) and ``bottom_codes`` (ceil(T/4),) ints; ``beat_frames``
        (K,) increasing ints at 60 fps. A clip with one beat adds a node and no edge; a clip
        with no beats adds nothing.
    top_rate, bottom_rate : int
        Frames per code at each level.
    meta : dict, optional
        Stored with the graph (and in its file).

    Returns
    -------
    TransitionGraph

    Raises
    ------
    GraphError
        Malformed codes or beats (the message names the clip), or two clips with one name.
    """
    g = nx.DiGraph()
    starts: dict[str, Counter] = {}
    names: dict[str, str] = {}
    for i, c in enumerate(clips):
        try:
            name, genre, top, bottom, beats = c
        except (TypeError, ValueError):
            raise GraphError(f"clip {i}: expected (name, genre, top_codes, bottom_codes, "
                             "beat_frames)") from None
        name, genre = str(name), str(genre)
        if not genre:
            raise GraphError(f"clip {name!r}: empty genre")
        if name in names:
            raise GraphError(f"clip name {name!r} appears twice")
        names[name] = genre
        beats_arr = _int_vector(beats, f"{name}: beat_frames", allow_empty=True)
        kms = key_motions_at(top, bottom, beats_arr, top_rate, bottom_rate, name)
        for k, (km, f) in enumerate(zip(kms, beats_arr)):
            if km not in g:
                g.add_node(km, count=0, genres={}, sources=[])
            d = g.nodes[km]
            d["count"] += 1
            d["genres"][genre] = d["genres"].get(genre, 0) + 1
            d["sources"].append((name, k, int(f)))
            if k == 0:
                starts.setdefault(genre, Counter())[km] += 1
            else:
                a = kms[k - 1]
                if not g.has_edge(a, km):
                    g.add_edge(a, km, count=0, weight=0.0, prob=0.0, genres={}, sources=[])
                e = g.edges[a, km]
                e["count"] += 1
                e["weight"] += 1.0
                e["genres"][genre] = e["genres"].get(genre, 0) + 1
                e["sources"].append((name, k - 1))
    m = {"top_rate": top_rate, "bottom_rate": bottom_rate, "clips": names}
    m.update(meta or {})
    out = TransitionGraph(g, starts, m)
    for n in g.nodes:
        out._renormalise(n)
    return out


# ------------------------------------------------------------------------------------------
# Walks
# ------------------------------------------------------------------------------------------
@dataclass
class Step:
    """Why one beat of a walk got its key motion.

    ``how`` is one of: ``start`` (sampled from the start distribution or given),
    ``sampled`` (an out-edge of the previous key motion), ``planned`` (an out-edge, sampled
    conditioned on reaching the next pin), ``pinned`` (the pinned key motion, reached by an
    edge), ``pinned-jump`` (the pin, not reachable by an edge: a jump), ``restart`` (dead end:
    from the start distribution), ``nearest`` (dead end: the nearest key motion in code
    space), ``stay`` (dead end with nowhere else to go: the same key motion again).
    ``prob`` is the probability the chosen key motion had under the step's distribution.
    """

    beat: int
    node: KeyMotion
    how: str
    prob: float | None = None
    note: str = ""


_JUMPS = ("restart", "nearest", "stay", "pinned-jump")


@dataclass
class Walk:
    """A walk: one key motion per beat and a log of how each was chosen."""

    nodes: list[KeyMotion]
    log: list[Step] = field(default_factory=list)
    genre: str | None = None
    seed: int | None = None

    def __len__(self) -> int:
        return len(self.nodes)

    @property
    def top_codes(self) -> np.ndarray:
        """(K,) int64 top code per beat."""
        return np.array([n[0] for n in self.nodes], dtype=np.int64)

    @property
    def bottom_codes(self) -> np.ndarray:
        """(K,) int64 bottom code per beat."""
        return np.array([n[1] for n in self.nodes], dtype=np.int64)

    def counts(self) -> Counter:
        """How many steps of each kind (see :class:`Step`)."""
        return Counter(s.how for s in self.log)

    @property
    def dead_ends(self) -> int:
        """Steps where the previous key motion had no admissible out-edge."""
        return sum(1 for s in self.log if s.how in ("restart", "nearest", "stay"))

    @property
    def jumps(self) -> int:
        """Steps that did not follow an edge of the graph (dead ends and pin jumps)."""
        return sum(1 for s in self.log if s.how in _JUMPS)


class _Chain:
    """The walk's Markov chain for one (genre, temperature, no_repeat): a sparse row-
    stochastic matrix over all nodes (dead-end rows are zero)."""

    def __init__(self, graph: TransitionGraph, genre: str | None, temperature: float,
                 no_repeat: bool) -> None:
        from scipy import sparse
        self.nodes = graph.nodes
        self.index = {n: i for i, n in enumerate(self.nodes)}
        rows, cols, vals = [], [], []
        for i, n in enumerate(self.nodes):
            succ, p = graph._next(n, genre, temperature, no_repeat)
            rows.extend([i] * len(succ))
            cols.extend(self.index[v] for v in succ)
            vals.extend(p.tolist())
        N = len(self.nodes)
        self.P = sparse.csr_matrix((vals, (rows, cols)), shape=(N, N))
        self.P.sort_indices()
        self.has_out = np.diff(self.P.indptr) > 0
        if genre is None:
            self.allowed = np.ones(N, bool)
        else:
            self.allowed = np.array([graph.g.nodes[n]["genres"].get(genre, 0) > 0
                                     for n in self.nodes])
        # Start distribution: where dances (of the genre) start; node frequency if none left.
        s = np.zeros(N)
        for n, k in graph.start_counts(genre).items():
            s[self.index[n]] += k
        if s.sum() == 0:
            s = np.array([graph.g.nodes[n]["genres"].get(genre, 0) if genre else
                          graph.g.nodes[n]["count"] for n in self.nodes], float)
        self.start = s * self.allowed
        freq = np.array([graph.g.nodes[n]["count"] for n in self.nodes], float)
        self.freq = freq * self.allowed

    def row(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        a, b = self.P.indptr[i], self.P.indptr[i + 1]
        return self.P.indices[a:b], self.P.data[a:b]

    def backward(self, target: int, steps: int) -> list[np.ndarray]:
        """``beta[s][x]`` proportional to P(reach ``target`` exactly ``steps - s`` steps after
        being at x), s = 0..steps (beta[steps] is the indicator of the target). Rescaled per
        step so long horizons do not underflow (only ratios within a step matter)."""
        beta = np.zeros(len(self.nodes))
        beta[target] = 1.0
        out = [beta]
        for _ in range(steps):
            beta = self.P @ beta
            m = beta.max()
            if m > 0:
                beta = beta / m
            out.append(beta)
        return out[::-1]


def _chain(graph: TransitionGraph, genre, temperature, no_repeat) -> _Chain:
    key = ("chain", genre, float(temperature), bool(no_repeat))
    if key not in graph._cache:
        graph._cache[key] = _Chain(graph, genre, temperature, no_repeat)
    return graph._cache[key]


def _code_space(graph: TransitionGraph, code_vectors: Callable) -> np.ndarray:
    """(N, D) code vectors of all nodes in sorted order, cached per graph version."""
    key = ("vectors", id(code_vectors))
    hit = graph._cache.get(key)
    if hit is None or hit[0] is not code_vectors:
        vecs = [np.asarray(code_vectors(n), dtype=np.float64).reshape(-1) for n in graph.nodes]
        if len({v.shape for v in vecs}) > 1:
            raise GraphError("code_vectors returned vectors of different lengths")
        hit = (code_vectors, np.stack(vecs) if vecs else np.zeros((0, 0)))
        graph._cache[key] = hit
    return hit[1]


def _sample(rng: np.random.Generator, w: np.ndarray) -> tuple[int, float]:
    """Index drawn with probability proportional to ``w`` (one uniform draw: inverse CDF),
    and that probability."""
    c = np.cumsum(w)
    i = int(np.searchsorted(c, rng.random() * c[-1], side="right"))
    i = min(i, len(w) - 1)
    return i, float(w[i] / c[-1])


def walk(graph: TransitionGraph, n_beats: int, seed: int | None = 0, temperature: float = 1.0,
         genre: str | None = None, no_repeat: bool = True, start: Any = None,
         pinned: Mapping[int, Any] | None = None, dead_end: str = "nearest",
         code_vectors: Callable[[KeyMotion], np.ndarray] | None = None) -> Walk:
    """Random-walk the graph: one key motion per beat (paper 2.2, SPEC section 4).

    Parameters
    ----------
    graph : TransitionGraph
    n_beats : int >= 1
        Number of key motions (beats of the new music).
    seed : int or None
        Seeds a :class:`numpy.random.Generator`: same seed, same graph -> same walk.
    temperature : float > 0
        Transition probabilities proportional to ``p ** (1 / temperature)``.
    genre : str or None
        Only key motions and transitions seen in this genre.
    no_repeat : bool
        Never the same key motion on two consecutive beats (unless there is no other).
    start : None, 'data', 'uniform' or (int, int)
        First key motion: sampled from where the training dances (of the genre) start
        (None or 'data'), uniformly over the genre's key motions, or this node.
    pinned : dict of int -> (int, int), optional
        ``{beat_index: key_motion}``: the walk goes through these key motions at these beats
        (key-frame editing). Between pins the walk is sampled *conditioned on reaching the
        next pin* (backward messages over the chain, i.e. forward-filtering/backward-sampling
        on a known target). The start and dead-end jumps also prefer key motions from which
        the next pin can be reached. When a pin cannot be reached along edges, the walk jumps
        to it and the log says ``pinned-jump``. A pinned key motion may come from outside
        ``genre``.
    dead_end : 'nearest' or 'restart'
        At a key motion with no admissible out-edge: jump to the nearest key motion in code
        space (needs ``code_vectors``; falls back to 'restart' without) or restart from the
        start distribution. Either way the walk never stalls.
    code_vectors : callable, optional
        Node -> 1-D vector, e.g. the concatenated top and bottom codebook vectors
        (:func:`tokenizer_code_vectors`).

    Returns
    -------
    Walk
        ``nodes`` (n_beats key motions) and ``log`` (a :class:`Step` per beat).

    Raises
    ------
    GraphError
        Empty graph, unknown genre or node, ``n_beats < 1``, a pin outside the walk or in
        conflict with ``start``, bad temperature or ``dead_end``.
    """
    if len(graph) == 0:
        raise GraphError("cannot walk an empty graph (no key motions): build it from dances "
                         "with at least one beat")
    if isinstance(n_beats, bool) or not isinstance(n_beats, (int, np.integer)) or n_beats < 1:
        raise GraphError(f"n_beats must be an integer >= 1, got {n_beats!r}")
    n_beats = int(n_beats)
    graph.check_genre(genre)
    _check_temperature(temperature)
    if dead_end not in ("nearest", "restart"):
        raise GraphError(f"dead_end must be 'nearest' or 'restart', got {dead_end!r}")
    pins: dict[int, KeyMotion] = {}
    for b, n in (pinned or {}).items():
        if isinstance(b, bool) or not isinstance(b, (int, np.integer)):
            raise GraphError(f"pinned: beat index must be an int, got {b!r}")
        if not 0 <= b < n_beats:
            raise GraphError(f"pinned: beat {b} is outside the walk (0..{n_beats - 1})")
        pins[int(b)] = graph.check_node(n, f"pinned[{b}]")
    start_node = None
    if start is not None and not (isinstance(start, str) and start in ("data", "uniform")):
        start_node = graph.check_node(start, "start")
        if 0 in pins and pins[0] != start_node:
            raise GraphError(f"start {start_node} conflicts with pinned[0] = {pins[0]}")
    ch = _chain(graph, genre, temperature, no_repeat)
    vectors = _code_space(graph, code_vectors) if (dead_end == "nearest" and code_vectors) \
        else None
    rng = np.random.default_rng(seed)
    idx = ch.index
    pin_beats = sorted(pins)
    betas: dict[int, list[np.ndarray]] = {}   # pin beat -> backward messages from prev pin

    def beta_at(t: int) -> np.ndarray | None:
        """Backward message at beat t towards the next pin after t (None: no pin ahead)."""
        nxt = next((b for b in pin_beats if b > t), None)
        if nxt is None:
            return None
        if nxt not in betas:
            prev = max([b for b in pin_beats if b < nxt], default=0)
            betas[nxt] = ch.backward(idx[pins[nxt]], nxt - prev)
        return betas[nxt][len(betas[nxt]) - 1 - (nxt - t)]

    def planned(w: np.ndarray, beta: np.ndarray | None) -> np.ndarray:
        # Jump targets that can still reach the next pin along edges, if there are any.
        if beta is None:
            return w
        wb = w * (beta > 0)
        return wb if wb.sum() > 0 else w

    def restart_from(cur: int, beta: np.ndarray | None) -> tuple[int, float | None]:
        # Prefer starts that are not themselves dead ends, and not the current key motion;
        # then any key motion of the genre by frequency. With a pin ahead, first look in
        # each pool for key motions that can still reach it.
        for reach in ((beta > 0,) if beta is not None else ()) + (None,):
            for cand in (ch.start * ch.has_out, ch.start, ch.freq * ch.has_out, ch.freq):
                c = cand.copy()
                if no_repeat:
                    c[cur] = 0
                if reach is not None:
                    c = c * reach
                if c.sum() > 0:
                    return _sample(rng, c)
        return -1, None

    def nearest_to(cur: int, beta: np.ndarray | None) -> int:
        ok = ch.allowed.copy()
        ok[cur] = False
        pref = ok & ch.has_out
        pool = pref if pref.any() else ok
        pool = planned(pool.astype(float), beta) > 0
        if not pool.any():
            return -1
        d = np.linalg.norm(vectors - vectors[cur], axis=1)
        d[~pool] = np.inf
        return int(np.argmin(d))     # ties: the first in sorted node order

    nodes: list[KeyMotion] = []
    log: list[Step] = []
    cur: int | None = None
    for t in range(n_beats):
        if t in pins:
            v = idx[pins[t]]
            if cur is None:
                step = Step(t, pins[t], "pinned", 1.0, "pinned start")
            else:
                cols, p = ch.row(cur)
                hit = np.nonzero(cols == v)[0]
                if hit.size:
                    step = Step(t, pins[t], "pinned", None, "reached along an edge")
                else:
                    step = Step(t, pins[t], "pinned-jump", None,
                                f"not reachable from {ch.nodes[cur]} along edges")
            cur = v
            nodes.append(pins[t]); log.append(step)
            continue
        beta = beta_at(t)
        if cur is None:
            if start_node is not None:
                cur = idx[start_node]
                step = Step(t, start_node, "start", 1.0, "given")
            else:
                # With a pin ahead, start where the pin can be reached, if anywhere.
                uniform = start == "uniform"
                i, p = _sample(rng, planned(ch.allowed.astype(float) if uniform else ch.start,
                                            beta))
                cur, step = i, Step(t, ch.nodes[i], "start", p,
                                    "uniform" if uniform else "start distribution")
            nodes.append(ch.nodes[cur]); log.append(step)
            continue
        cols, p = ch.row(cur)
        if beta is not None and cols.size:
            w = p * beta[cols]
            if w.sum() > 0:
                j, q = _sample(rng, w)
                cur = int(cols[j])
                nxt = next(b for b in pin_beats if b > t)
                nodes.append(ch.nodes[cur])
                log.append(Step(t, ch.nodes[cur], "planned", q, f"towards pin at beat {nxt}"))
                continue
        if cols.size:
            j, q = _sample(rng, p)
            cur = int(cols[j])
            step = Step(t, ch.nodes[cur], "sampled", q)
        else:
            here = ch.nodes[cur]
            j = -1
            how = "restart"
            note = f"dead end at {here}"
            if dead_end == "nearest":
                if vectors is not None:
                    j = nearest_to(cur, beta)
                    how = "nearest"
                else:
                    note += " (no code vectors: restart)"
            q = None
            if j < 0:
                how = "restart"
                j, q = restart_from(cur, beta)
            if j < 0:
                j, how, note = cur, "stay", f"dead end at {here} and no other key motion"
            cur = int(j)
            step = Step(t, ch.nodes[cur], how, q, note)
        nodes.append(ch.nodes[cur]); log.append(step)
    return Walk(nodes, log, genre, seed)


# ------------------------------------------------------------------------------------------
# Code space (for nearest-node dead ends)
# ------------------------------------------------------------------------------------------
def codebook_vectors(top_codebook: Any, bottom_codebook: Any) -> Callable[[KeyMotion], np.ndarray]:
    """Node -> concatenated top and bottom codebook vectors (the key motion in code space).

    Parameters
    ----------
    top_codebook : array-like [shape=(K_top, C)]
    bottom_codebook : array-like [shape=(K_bottom, C)]

    Returns
    -------
    callable
        ``f((top, bottom)) -> np.ndarray [shape=(2C,)]``; a level coded ``-1`` (a coarsened
        graph) contributes zeros.
    """
    top = np.asarray(top_codebook, dtype=np.float64)
    bottom = np.asarray(bottom_codebook, dtype=np.float64)
    if top.ndim != 2 or bottom.ndim != 2:
        raise GraphError(f"codebooks must be 2-D (K, C), got {top.shape} and {bottom.shape}")

    def vec(node: KeyMotion) -> np.ndarray:
        t, b = node
        for c, book, what in ((t, top, "top"), (b, bottom, "bottom")):
            if c >= len(book):
                raise GraphError(f"{what} code {c} is outside the {what} codebook "
                                 f"({len(book)} codes)")
        vt = top[t] if t >= 0 else np.zeros(top.shape[1])
        vb = bottom[b] if b >= 0 else np.zeros(bottom.shape[1])
        return np.concatenate([vt, vb])

    return vec


def tokenizer_code_vectors(tokenizer: Any) -> Callable[[KeyMotion], np.ndarray]:
    """:func:`codebook_vectors` from a tokenizer's top and bottom codebooks.

    Looks for ``tokenizer.codebooks()`` returning ``(top (K_top, C), bottom (K_bottom, C))``,
    ``codebook('top')`` / ``codebook('bottom')``, attributes ``top_codebook`` /
    ``bottom_codebook``, or (:class:`rdkit_dance.vqvae.Tokenizer`) the codebooks of its
    model's quantisers; tensors are converted to numpy.
    """
    def as_np(x: Any) -> np.ndarray:
        if hasattr(x, "detach"):
            x = x.detach().cpu().numpy()
        return np.asarray(x, dtype=np.float64)

    if hasattr(tokenizer, "codebooks"):
        top, bottom = tokenizer.codebooks()
    elif hasattr(tokenizer, "codebook"):
        top, bottom = tokenizer.codebook("top"), tokenizer.codebook("bottom")
    elif hasattr(tokenizer, "top_codebook") and hasattr(tokenizer, "bottom_codebook"):
        top, bottom = tokenizer.top_codebook, tokenizer.bottom_codebook
    elif hasattr(getattr(tokenizer, "model", None), "vq_bottom"):
        # rdkit_dance.vqvae.Tokenizer: its MotionVQVAE's quantisers. A single-level
        # tokenizer has no top codebook (its top codes are all 0): a zero vector stands in.
        model = tokenizer.model
        bottom = model.vq_bottom.codebook
        top = model.vq_top.codebook if hasattr(model, "vq_top") else np.zeros((1, 1))
    else:
        raise GraphError(f"{type(tokenizer).__name__} exposes no codebooks (expected "
                         "codebooks(), codebook(level) or top_codebook/bottom_codebook)")
    return codebook_vectors(as_np(top), as_np(bottom))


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
    for n, d in graph.g.nodes(data=True):
        votes: Counter = Counter()
        for clip, k, f in d["sources"]:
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
            lab = _majority(votes)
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
        for a, b, d in graph.g.edges(data=True):
            gc = d["genres"].get(genre, 0)
            la, lb = labels.get(a), labels.get(b)
            if gc and la in pos and lb in pos:
                C[pos[la], pos[lb]] += graph._edge_weight(d, genre)
                counts[pos[la], pos[lb]] += gc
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
    from .datasets import Corpus, load_corpus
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
            raise GraphError(f"clip {clip.name!r}: no true beats in the manifest or the dance "
                             "file; use beats='librosa'")
        return f[f < dance.n_frames]     # beats after the dance ends carry no key motion
    if beats == "dance":
        if dance.beat_frames is None:
            raise GraphError(f"clip {clip.name!r}: the dance file has no beat_frames")
        return dance.beat_frames
    if beats == "librosa":
        if clip.music is None:
            raise GraphError(f"clip {clip.name!r}: no music file to beat-track")
        from .audio import load_music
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
        from .vqvae import Tokenizer
        tok = Tokenizer.load(args.tokenizer)
    g = build_graph_from_corpus(args.data, tok, beats=args.beats,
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
    p = subparsers.add_parser("graph", help="build, inspect and walk the key-motion "
                              "transition graph", description="The key-motion transition "
                              "graph of paper section 2.2.")
    sub = p.add_subparsers(dest="graph_command", metavar="ACTION", required=True)
    b = sub.add_parser("build", help="build a graph from a corpus folder")
    b.add_argument("--data", required=True, help="corpus folder (with corpus.json)")
    b.add_argument("--tokenizer", help="tokenizer folder, or 'oracle' (true key poses, sample "
                   "corpus only); default: codes stored in the dance files")
    b.add_argument("--beats", choices=("true", "dance", "librosa"), default="true")
    b.add_argument("--split", default="train", help="train, val, test or all")
    b.add_argument("--out", required=True, help="graph file (.json, or .graphml to export)")
    b.set_defaults(func=_cmd_build)
    s = sub.add_parser("summary", help="print a graph's statistics")
    s.add_argument("graph")
    s.set_defaults(func=_cmd_summary)
    w = sub.add_parser("walk", help="random-walk a graph and print the key motions")
    w.add_argument("graph")
    w.add_argument("--beats", type=int, required=True, help="number of key motions")
    w.add_argument("--seed", type=int, default=0)
    w.add_argument("--temperature", type=float, default=1.0)
    w.add_argument("--genre")
    w.add_argument("--pin", action="append", metavar="BEAT=TOP,BOTTOM",
                   help="pin a key motion to a beat (repeatable)")
    w.add_argument("--allow-repeats", action="store_true")
    w.add_argument("--json", action="store_true")
    w.set_defaults(func=_cmd_walk)
    r = sub.add_parser("recovery", help="compare a graph of the sample corpus with the "
                       "generator's key-pose chain")
    r.add_argument("graph")
    r.add_argument("--data", required=True, help="the sample corpus folder")
    r.set_defaults(func=_cmd_recovery)
