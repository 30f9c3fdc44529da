"""The transition graph itself: what it records, how to read it, edit it and build it.

Part of :mod:`rdkit_dance.graph` (import from there); paper section 2.2. Here:
:class:`TransitionGraph` (its accessors, transition probabilities, edits, merging and
statistics), :class:`Edge` (what an accessor returns for an edge) and :func:`build_graph`
(the graph from per-clip codes and beats). Key motions at beats are in :mod:`.keys`, the file
format in :mod:`.files`, walks in :mod:`.random_walk`. Views and the pipeline read a graph only
through the accessors below, never through the networkx attribute dicts.
"""
from __future__ import annotations

import math
from collections import Counter
from typing import Any, Callable, Hashable, Iterable, Mapping, NamedTuple, Sequence

import networkx as nx
import numpy as np

from ..errors import GraphError
from ..skeleton import BOTTOM_RATE, TOP_RATE
from .files import GraphFiles
from .keys import (ClipCodes, KeyMotion, as_key_motion, beat_frames_array, check_temperature,
                   key_motions_at, majority)


class Edge(NamedTuple):
    """One transition ``source -> target`` of a graph, as the accessors return it (a copy:
    changing it leaves the graph alone; edit with the graph's methods).

    Attributes
    ----------
    source, target : (int, int)
        Key motions.
    count : int
        Observed transitions (the target followed the source at the next beat).
    weight : float
        ``count`` until edited (:meth:`TransitionGraph.reweight_edge`).
    prob : float
        ``weight`` / out-weight of ``source``; sums to 1 over a node's out-edges.
    genres : dict of str -> int
        Observed transitions per genre.
    sources : list of (clip, beat_index_of_source)
    """

    source: KeyMotion
    target: KeyMotion
    count: int
    weight: float
    prob: float
    genres: dict
    sources: list

    def weight_in(self, genre: str | None) -> float:
        """The edge's weight in a genre walk: ``weight * genres[genre] / count``, so a user's
        reweighting carries over to genre walks; ``weight`` when ``genre`` is None."""
        return _genre_weight(self.weight, self.count, self.genres, genre)


def _genre_weight(weight: float, count: int, genres: Mapping, genre: str | None) -> float:
    # A genre's share of an edge keeps the user's reweighting: weight * genre_count / count.
    if genre is None:
        return float(weight)
    gc = genres.get(genre, 0)
    if gc <= 0:
        return 0.0
    return float(weight) * gc / max(count, 1)


def _edge(a: KeyMotion, b: KeyMotion, d: Mapping) -> Edge:
    return Edge(a, b, int(d["count"]), float(d["weight"]), float(d["prob"]), dict(d["genres"]),
                list(d["sources"]))


class TransitionGraph(GraphFiles):
    """A key-motion transition graph: a thin wrapper over :class:`networkx.DiGraph`.

    Read it through the accessors: :attr:`nodes`, :meth:`count`, :meth:`genre_counts`,
    :meth:`sources`, :meth:`genre_of`, :meth:`majority_genre`, :meth:`nodes_in`,
    :meth:`has_edge`, :meth:`edge`, :meth:`edges`, :meth:`out_edges`,
    :meth:`next_distribution`, :meth:`start_counts`, :meth:`summary`. Edit it with
    :meth:`prune_edge`, :meth:`restore_edge`, :meth:`reweight_edge`, :meth:`remove_node`
    (they keep probabilities consistent and bump :attr:`version`, which invalidates the
    walks' cached chains). Files: :meth:`save`, :meth:`load`, :meth:`to_dict`,
    :meth:`from_dict`, :meth:`export_graphml` (:mod:`.files`).

    Under the hood, node attributes (node = ``(top_code, bottom_code)``): ``count`` (beats on
    which it occurs), ``genres`` ({genre: count}), ``sources`` ([(clip, beat_index, frame),
    ...]); edge attributes: ``count``, ``weight``, ``prob``, ``genres``, ``sources``
    ([(clip, beat_index_of_a), ...]), as in :class:`Edge`.

    Attributes
    ----------
    g : networkx.DiGraph
        The graph, for networkx's own algorithms (read-only by convention: edits made
        directly on it skip the renormalisation and the cache invalidation).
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
        self._version = 0
        self._genres: list[str] | None = None

    # -- basic facts ---------------------------------------------------------------------------
    def __len__(self) -> int:
        return self.g.number_of_nodes()

    def __contains__(self, node: Any) -> bool:
        try:
            return as_key_motion(node) in self.g
        except GraphError:
            return False

    def __repr__(self) -> str:
        return (f"TransitionGraph({self.g.number_of_nodes()} key motions, "
                f"{self.g.number_of_edges()} edges, genres={self.genres})")

    @property
    def version(self) -> int:
        """Bumped by every edit: a cache built from the graph is valid while this is unchanged."""
        return self._version

    @property
    def nodes(self) -> list[KeyMotion]:
        """All key motions, sorted (the order every walk and matrix uses)."""
        return sorted(self.g.nodes)

    @property
    def genres(self) -> list[str]:
        """Sorted genres seen on any node."""
        if self._genres is None:
            gs: set[str] = set()
            for _, d in self.g.nodes(data=True):
                gs.update(d["genres"])
            self._genres = sorted(gs)
        return list(self._genres)

    def check_genre(self, genre: str | None) -> None:
        """Raise :class:`GraphError` for a genre the graph has never seen (None is fine)."""
        if genre is None:
            return
        if self.g.number_of_nodes() == 0:
            raise GraphError("the graph is empty (no key motions): build it from some dances")
        if genre not in self.genres:
            raise GraphError(f"unknown genre {genre!r}; this graph has {self.genres}")

    def check_node(self, node: Any, what: str = "node") -> KeyMotion:
        """``node`` as a key motion of this graph, or :class:`GraphError` naming ``what``."""
        n = as_key_motion(node, what)
        if n not in self.g:
            raise GraphError(f"{what} {n} is not a key motion of this graph")
        return n

    # -- nodes ---------------------------------------------------------------------------------
    def count(self, node: Any, genre: str | None = None) -> int:
        """On how many beats of the training dances (of ``genre``, or all) the key motion
        occurs: its frequency, the node size of the drawings."""
        d = self.g.nodes[self.check_node(node)]
        return int(d["count"]) if genre is None else int(d["genres"].get(genre, 0))

    def genre_counts(self, node: Any) -> dict[str, int]:
        """``{genre: beats}`` for a key motion (a copy)."""
        return dict(self.g.nodes[self.check_node(node)]["genres"])

    def sources(self, node: Any) -> list[tuple[str, int, int]]:
        """Where a key motion occurs: ``[(clip, beat_index, frame), ...]`` (frames at 60 fps;
        a copy, in build order)."""
        return list(self.g.nodes[self.check_node(node)]["sources"])

    def genre_of(self, node: Any) -> str | None:
        """A key motion's main genre: the one it occurs in most (ties: the first by name)."""
        return majority(self.g.nodes[self.check_node(node)]["genres"])

    def majority_genre(self, nodes: Iterable[Any]) -> str | None:
        """The genre a sequence of key motions (e.g. a walk) visits most.

        Sums the per-genre beat counts of every node in ``nodes`` (a node that occurs twice
        counts twice) and takes the :func:`~rdkit_dance.graph.majority` (ties: the first by
        name). None for no nodes.
        """
        counts: dict[str, int] = {}
        for node in nodes:
            for g, c in self.g.nodes[self.check_node(node)]["genres"].items():
                counts[g] = counts.get(g, 0) + c
        return majority(counts)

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

    # -- edges ---------------------------------------------------------------------------------
    def has_edge(self, a: Any, b: Any) -> bool:
        """Whether the transition a -> b is in the graph (False for unknown key motions)."""
        try:
            return self.g.has_edge(as_key_motion(a), as_key_motion(b))
        except GraphError:
            return False

    def edge(self, a: Any, b: Any) -> Edge:
        """The transition a -> b (:class:`Edge`), or :class:`GraphError` if there is none."""
        a, b = self.check_node(a, "a"), self.check_node(b, "b")
        if not self.g.has_edge(a, b):
            raise GraphError(f"no edge {a} -> {b}")
        return _edge(a, b, self.g.edges[a, b])

    def edges(self, genre: str | None = None) -> list[Edge]:
        """All transitions (seen in ``genre``, or all), sorted by (source, target)."""
        self.check_genre(genre)
        return [_edge(a, b, d) for a, b, d in sorted(self.g.edges(data=True),
                                                      key=lambda e: (e[0], e[1]))
                if genre is None or d["genres"].get(genre, 0) > 0]

    def out_edges(self, node: Any, genre: str | None = None) -> list[Edge]:
        """Transitions out of ``node`` (seen in ``genre``, or all), sorted by target; their
        ``prob`` sums to 1 over all out-edges. Self-loops included."""
        n = self.check_node(node)
        self.check_genre(genre)
        return [_edge(n, v, self.g.edges[n, v]) for v in sorted(self.g.succ[n])
                if genre is None or self.g.edges[n, v]["genres"].get(genre, 0) > 0]

    # -- transition probabilities ---------------------------------------------------------------
    def next_distribution(self, node: Any, genre: str | None = None, temperature: float = 1.0,
                          no_repeat: bool = True) -> tuple[list[KeyMotion], np.ndarray]:
        """Admissible next key motions after ``node`` and their probabilities.

        Parameters
        ----------
        node : (int, int)
        genre : str or None
            Only edges seen in this genre (their genre share of the weight,
            :meth:`Edge.weight_in`).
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
        check_temperature(temperature)
        succ = []
        for v in sorted(self.g.succ[n]):
            if no_repeat and v == n:
                continue
            d = self.g.edges[n, v]
            w = _genre_weight(d["weight"], d["count"], d["genres"], genre)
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
        self._genres = None

    # -- edits (the walk editor's operations) ---------------------------------------------------
    def prune_edge(self, a: Any, b: Any) -> Edge:
        """Remove the edge a -> b; a's other out-edges are renormalised. Returns the removed
        edge (give it to :meth:`restore_edge` to put it back)."""
        a, b = self.check_node(a, "a"), self.check_node(b, "b")
        if not self.g.has_edge(a, b):
            raise GraphError(f"no edge {a} -> {b} to prune")
        removed = _edge(a, b, self.g.edges[a, b])
        self.g.remove_edge(a, b)
        self._renormalise(a)
        self._touch()
        return removed

    def restore_edge(self, edge: Edge) -> None:
        """Put back an edge removed by :meth:`prune_edge` (counts, weight, genres, sources);
        its source's out-edges are renormalised (the editor's undo)."""
        a = self.check_node(edge.source, "edge source")
        b = self.check_node(edge.target, "edge target")
        if self.g.has_edge(a, b):
            raise GraphError(f"edge {a} -> {b} is already in the graph")
        self.g.add_edge(a, b, count=int(edge.count), weight=float(edge.weight),
                        prob=float(edge.prob), genres=dict(edge.genres),
                        sources=list(edge.sources))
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


def _add_counts(into: dict, more: Mapping) -> None:
    for k, v in more.items():
        into[k] = into.get(k, 0) + v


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
        beats_arr = beat_frames_array(beats, name)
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
