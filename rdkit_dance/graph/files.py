"""Graph files: human-readable JSON (an exact round trip) and a GraphML export.

Part of :mod:`rdkit_dance.graph` (import from there). :class:`GraphFiles` holds the file
methods of :class:`rdkit_dance.graph.TransitionGraph` (``to_dict``, ``from_dict``, ``save``,
``load``, ``export_graphml``); this module is the graph file format, nothing else. It reads a
graph through its public accessors and writes the node and edge attributes documented on
:class:`~rdkit_dance.graph.TransitionGraph`.
"""
from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any, Mapping

import networkx as nx

from ..errors import GraphError
from .keys import as_key_motion

#: The ``format`` tag written into graph JSON files.
FORMAT = "rdkit_dance.transition_graph"
#: The layout version of graph JSON files this module reads and writes.
FILE_VERSION = 1


class GraphFiles:
    """The file methods of :class:`~rdkit_dance.graph.TransitionGraph` (a mixin: it needs the
    graph's ``g``, ``starts``, ``meta`` and accessors)."""

    def to_dict(self) -> dict:
        """A JSON-able node-link dict; canonical (sorted), so equal graphs give equal dicts."""
        nodes = []
        for n in self.nodes:
            nodes.append({"top": n[0], "bottom": n[1], "count": int(self.count(n)),
                          "genres": dict(sorted(self.genre_counts(n).items())),
                          "sources": [list(s) for s in self.sources(n)]})
        edges = []
        for e in self.edges():
            edges.append({"source": list(e.source), "target": list(e.target),
                          "count": int(e.count), "weight": float(e.weight),
                          "prob": float(e.prob), "genres": dict(sorted(e.genres.items())),
                          "sources": [list(s) for s in e.sources]})
        starts = {gname: [[n[0], n[1], int(k)] for n, k in sorted(c.items()) if k > 0]
                  for gname, c in sorted(self.starts.items())}
        return {"format": FORMAT, "version": FILE_VERSION, "meta": self.meta,
                "nodes": nodes, "edges": edges, "starts": starts}

    @classmethod
    def from_dict(cls, data: Mapping, what: str = "graph") -> Any:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        data : mapping
            What :meth:`to_dict` wrote (e.g. read back from JSON).
        what : str
            Names the source (a file) in error messages.

        Raises
        ------
        GraphError
            Not a graph, another file version, or malformed data; the message says which.
        """
        if not isinstance(data, Mapping) or data.get("format") != FORMAT:
            raise GraphError(f"{what}: not a transition graph (expected format {FORMAT!r})")
        if data.get("version") != FILE_VERSION:
            raise GraphError(f"{what}: graph file version {data.get('version')!r}, this "
                             f"rdkit_dance reads version {FILE_VERSION}")
        g = nx.DiGraph()
        try:
            for nd in data["nodes"]:
                g.add_node((int(nd["top"]), int(nd["bottom"])), count=int(nd["count"]),
                           genres={str(k): int(v) for k, v in nd["genres"].items()},
                           sources=[(str(s[0]), int(s[1]), int(s[2])) for s in nd["sources"]])
            for i, ed in enumerate(data["edges"]):
                a = as_key_motion(ed["source"], f"{what}: edge {i} source")
                b = as_key_motion(ed["target"], f"{what}: edge {i} target")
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
        instead (for Gephi/Cytoscape; :meth:`load` reads JSON only). Returns the path."""
        path = Path(path)
        if path.suffix.lower() == ".graphml":
            return self.export_graphml(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_dict(), indent=1))
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Any:
        """Read a graph written by :meth:`save` (JSON).

        Raises
        ------
        GraphError
            No such file, not JSON, or not a graph file (the message names the file).
        """
        path = Path(path)
        if not path.is_file():
            raise GraphError(f"{path}: no such graph file")
        try:
            data = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise GraphError(f"{path}: not valid JSON ({exc})") from None
        return cls.from_dict(data, what=str(path))

    def export_graphml(self, path: str | Path) -> Path:
        """Write GraphML: node ids ``"top,bottom"``, scalar attributes, the main ``genre`` and
        ``genres`` as a JSON string (GraphML has no dict type). Sources are left out (they
        can be large)."""
        path = Path(path)
        h = nx.DiGraph()
        for n in self.nodes:
            genres = self.genre_counts(n)
            h.add_node(f"{n[0]},{n[1]}", top=n[0], bottom=n[1], count=int(self.count(n)),
                       genre=self.genre_of(n) or "", genres=json.dumps(genres))
        for e in self.edges():
            (a, b) = e.source, e.target
            h.add_edge(f"{a[0]},{a[1]}", f"{b[0]},{b[1]}", count=int(e.count),
                       weight=float(e.weight), prob=float(e.prob),
                       genres=json.dumps(e.genres))
        path.parent.mkdir(parents=True, exist_ok=True)
        nx.write_graphml(h, path)
        return path
