"""The transition graph itself: key motions at beats, the graph, building it from arrays.

Part of :mod:`rdkit_dance.graph` (import from there); paper section 2.2, SPEC section 4.
"""
from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path
from typing import Any, Callable, Hashable, Iterable, Mapping, NamedTuple, Sequence

import networkx as nx
import numpy as np

from ..errors import GraphError


#: Frames per top code and per bottom code at 60 fps (SPEC section 3: 3.75 Hz and 15 Hz).
TOP_RATE = 16
BOTTOM_RATE = 4
#: The ``format`` tag written into graph JSON files.
FORMAT = "rdkit_dance.transition_graph"
_VERSION = 1

#: A key motion: ``(top_code, bottom_code)``. A coarsened graph may use ``-1`` for a level.
KeyMotion = tuple[int, int]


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
