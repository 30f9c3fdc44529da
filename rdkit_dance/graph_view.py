"""Pictures and a hand-walking editor for the key-motion transition graph (SPEC section 4).

- :func:`draw_graph`: matplotlib drawing; node size = how often the key motion occurs,
  colour = its main genre, edge width = transition probability, and optional pose
  thumbnails (little stick figures) at the most frequent nodes.
- :class:`WalkEditor`: an ipywidgets app to step a walk by hand: the candidate next key
  motions with their probabilities and thumbnails, undo, prune or reweight the current edge,
  re-walk with a seed, and a strip of the walk's poses. Its logic is plain methods
  (:meth:`WalkEditor.candidates`, :meth:`~WalkEditor.choose`, :meth:`~WalkEditor.rewalk`, ...)
  so it can be tested and scripted without a browser.

Thumbnails are callables ``node -> joints (J, 3) or (n, J, 3)`` (root-relative, metres,
y-up): :func:`tokenizer_thumbnails` decodes the key motion's codes, :func:`source_thumbnails`
shows the pose in the training dance where the key motion first occurs.

matplotlib and ipywidgets are imported inside functions: this module is never imported by
``import rdkit_dance``.
"""
from __future__ import annotations

import io
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .graph import GraphError, KeyMotion, TransitionGraph, walk
from .graph.core import _majority
from .skeleton import PARENTS

__all__ = ["pose_segments", "draw_pose", "draw_graph", "draw_walk_strip", "draw_recovery",
           "graph_layout", "genre_colors", "tokenizer_thumbnails", "source_thumbnails", "WalkEditor"]

Thumbnails = Callable[[KeyMotion], np.ndarray]


# ------------------------------------------------------------------------------------------
# Stick figures
# ------------------------------------------------------------------------------------------
def _one_pose(joints: Any) -> np.ndarray:
    j = np.asarray(joints, dtype=np.float64)
    if j.ndim == 3:                 # a short clip: its middle frame
        j = j[len(j) // 2]
    if j.ndim != 2 or j.shape[1] != 3:
        raise GraphError(f"a thumbnail must be joints (J, 3) or (n, J, 3), got {j.shape}")
    return j - j[:1]                # root-relative, so every figure sits on its node


def pose_segments(joints: Any, parents: Sequence[int] = PARENTS) -> np.ndarray:
    """Bones of one pose seen from the front (x right, y up; SMPL faces +z).

    Parameters
    ----------
    joints : np.ndarray [shape=(J, 3) or (n, J, 3)]
        Metres; for a clip the middle frame is drawn.

    Returns
    -------
    np.ndarray [shape=(J - 1, 2, 2)]
        One (start, end) pair of screen points per bone, root at the origin.
    """
    j = _one_pose(joints)
    if len(j) != len(parents):
        raise GraphError(f"pose has {len(j)} joints, the skeleton {len(parents)}")
    return np.array([[j[p, :2], j[k, :2]] for k, p in enumerate(parents) if p >= 0])


def draw_pose(ax: Any, joints: Any, center: Sequence[float] = (0.0, 0.0), height: float = 1.0,
              color: Any = "k", linewidth: float = 1.0, zorder: int = 3) -> Any:
    """Draw one pose as a stick figure of about ``height`` data units centred at ``center``.

    Returns the :class:`matplotlib.collections.LineCollection`.
    """
    from matplotlib.collections import LineCollection
    seg = pose_segments(joints)
    pts = seg.reshape(-1, 2)
    span = max(float(np.ptp(pts[:, 1])), float(np.ptp(pts[:, 0])), 1e-6)
    mid = (pts.max(0) + pts.min(0)) / 2
    seg = (seg - mid) * (height / span) + np.asarray(center, dtype=np.float64)
    lc = LineCollection(seg, colors=color, linewidths=linewidth, zorder=zorder,
                        capstyle="round")
    ax.add_collection(lc)
    return lc


def tokenizer_thumbnails(tokenizer: Any) -> Thumbnails:
    """Thumbnails decoded by a tokenizer: the key motion (top t, bottom b) is drawn as the
    bottom code b decoded in the context of top code t (``tokenizer.decode_code('bottom', b,
    context=t)``), cached per node. A coarsened node ``(t, -1)`` draws the top code alone."""
    cache: dict = {}

    def thumb(node: KeyMotion) -> np.ndarray:
        if node not in cache:
            t, b = node
            if b < 0:
                cache[node] = tokenizer.decode_code("top", int(t))
            else:
                cache[node] = tokenizer.decode_code("bottom", int(b), context=int(t))
        return cache[node]

    return thumb


def source_thumbnails(graph: TransitionGraph, corpus: Any) -> Thumbnails:
    """Thumbnails from the data: the pose at the first frame where the key motion occurs in
    a training dance of ``corpus`` (a Corpus or folder). Dances are loaded on first use."""
    from .graph.corpus import _as_corpus
    corpus = _as_corpus(corpus)
    dances: dict = {}

    def thumb(node: KeyMotion) -> np.ndarray:
        srcs = graph.g.nodes[node]["sources"]
        if not srcs:
            raise GraphError(f"key motion {node} has no source frame")
        clip, _, frame = srcs[0]
        if clip not in dances:
            dances[clip] = corpus[clip].load_dance(fps=60.0).joints
        j = dances[clip]
        return j[min(frame, len(j) - 1)]

    return thumb


def _thumb_png(joints: Any, size: float = 0.9, color: Any = "k") -> bytes:
    from matplotlib.figure import Figure
    fig = Figure(figsize=(size, size), dpi=72)
    ax = fig.add_axes([0, 0, 1, 1])
    draw_pose(ax, joints, height=0.9, color=color, linewidth=1.5)
    ax.set_xlim(-0.5, 0.5); ax.set_ylim(-0.5, 0.5); ax.set_aspect("equal"); ax.axis("off")
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


# ------------------------------------------------------------------------------------------
# The graph picture
# ------------------------------------------------------------------------------------------
def graph_layout(graph: TransitionGraph, nodes: Sequence[KeyMotion] | None = None,
                 layout: str | Mapping = "spring", seed: int = 0) -> dict:
    """Node positions ``{node: (x, y)}``.

    ``layout``: 'spring' (force-directed, seeded), 'kamada_kawai', 'circular', 'genre'
    (one cluster per main genre, spring layout inside) or a ready ``{node: (x, y)}``.
    """
    import networkx as nx
    nodes = list(graph.nodes if nodes is None else nodes)
    h = graph.g.subgraph(nodes).to_undirected()
    if isinstance(layout, Mapping):
        missing = [n for n in nodes if n not in layout]
        if missing:
            raise GraphError(f"layout has no position for {len(missing)} nodes, e.g. {missing[0]}")
        return {n: np.asarray(layout[n], dtype=float) for n in nodes}
    if layout == "spring":
        # Per connected component, packed side by side: one spring layout of a graph with
        # several components (e.g. one per genre) pushes them to the corners.
        comps = sorted((sorted(c) for c in nx.connected_components(h)), key=lambda c: (-len(c), c))
        return _pack([nx.spring_layout(h.subgraph(c), seed=seed, iterations=60)
                      if len(c) > 1 else {c[0]: np.zeros(2)} for c in comps])
    if layout == "kamada_kawai":
        return nx.kamada_kawai_layout(h)
    if layout == "circular":
        return nx.circular_layout(h)
    if layout == "genre":
        groups: dict[str, list] = {}
        for n in nodes:
            groups.setdefault(_majority(graph.g.nodes[n]["genres"]), []).append(n)
        return _pack([nx.spring_layout(h.subgraph(groups[gname]), seed=seed, iterations=60)
                      if len(groups[gname]) > 1 else {groups[gname][0]: np.zeros(2)}
                      for gname in sorted(groups)])
    raise GraphError(f"layout must be 'spring', 'kamada_kawai', 'circular', 'genre' or a "
                     f"dict of positions, got {layout!r}")


def _pack(parts: list[dict]) -> dict:
    """Place sub-layouts (each about [-1, 1]^2) on a grid, scaled by sqrt of their size."""
    pos = {}
    if not parts:
        return pos
    n_max = max(len(p) for p in parts)
    cols = int(np.ceil(np.sqrt(len(parts))))
    for i, part in enumerate(parts):
        r, c = divmod(i, cols)
        scale = np.sqrt(len(part) / n_max)
        centre = np.array([2.4 * c, -2.4 * r])
        for n, p in part.items():
            pos[n] = centre + scale * np.asarray(p, dtype=float)
    return pos


def genre_colors(genres: Sequence[str]) -> dict:
    """A fixed colour per genre (tab10, in sorted genre order)."""
    import matplotlib
    cmap = matplotlib.colormaps["tab10"]
    return {g: cmap(i % 10) for i, g in enumerate(sorted(genres))}


def draw_graph(graph: TransitionGraph, ax: Any = None, thumbnails: Thumbnails | None = None,
               layout: str | Mapping = "spring", seed: int = 0, genre: str | None = None,
               max_nodes: int | None = 300, max_thumbnails: int = 24,
               highlight: Sequence[KeyMotion] | None = None, title: str | None = None) -> Any:
    """Draw the transition graph.

    Parameters
    ----------
    graph : TransitionGraph
    ax : matplotlib Axes, optional
        Drawn into a new figure when omitted.
    thumbnails : callable node -> joints (J, 3) or (n, J, 3), optional
        Stick figures drawn beside the ``max_thumbnails`` most frequent nodes (e.g.
        :func:`tokenizer_thumbnails` or :func:`source_thumbnails`).
    layout : str or dict
        See :func:`graph_layout`; positions are seeded by ``seed``.
    genre : str, optional
        Only the key motions and edges of this genre.
    max_nodes : int or None
        Draw only the most frequent key motions (large graphs are unreadable anyway); the
        title says how many are shown.
    highlight : sequence of nodes, optional
        A walk to draw on top (red path).

    Returns
    -------
    matplotlib Axes
    """
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Patch
    if len(graph) == 0:
        raise GraphError("cannot draw an empty graph")
    nodes = graph.nodes_in(genre)
    nodes.sort(key=lambda n: (-graph.g.nodes[n]["count"], n))
    shown = nodes[:max_nodes] if max_nodes else nodes
    keep = set(shown)
    pos = graph_layout(graph, shown, layout, seed)
    if ax is None:
        _, ax = plt.subplots(figsize=(8, 8))
    counts = np.array([graph.g.nodes[n]["count"] for n in shown], float)
    sizes = 15 + 385 * counts / counts.max()
    colors = genre_colors(graph.genres)
    node_genre = [_majority(graph.g.nodes[n]["genres"]) for n in shown]
    segs, widths = [], []
    for a, b, d in graph.g.edges(data=True):
        if a in keep and b in keep and a != b and (genre is None or d["genres"].get(genre)):
            segs.append([pos[a], pos[b]])
            widths.append(0.3 + 2.5 * d["prob"])
    if segs:
        ax.add_collection(LineCollection(segs, linewidths=widths, colors=(0.4, 0.4, 0.4, 0.35),
                                         zorder=1))
    xy = np.array([pos[n] for n in shown])
    ax.scatter(xy[:, 0], xy[:, 1], s=sizes, c=[colors[g] for g in node_genre], zorder=2,
               edgecolors="white", linewidths=0.5)
    if highlight:
        path = np.array([pos[n] for n in highlight if n in keep])
        if len(path) > 1:
            ax.plot(path[:, 0], path[:, 1], "-o", color="crimson", lw=1.5, ms=3, zorder=4)
    extent = float(max(np.ptp(xy[:, 0]), np.ptp(xy[:, 1]), 1e-3))
    if thumbnails is not None:
        # Figures about half the typical distance between neighbouring nodes.
        if len(xy) > 1:
            d = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(len(xy)) * 1e9
            h = float(np.clip(1.2 * np.median(d.min(1)), 0.04 * extent, 0.12 * extent))
        else:
            h = 0.1
        for n in shown[:max_thumbnails]:
            p = np.asarray(pos[n]) + np.array([0.0, 0.6 * h])
            draw_pose(ax, thumbnails(n), center=p, height=h, color="black", linewidth=0.8)
    pad = 0.08 * extent
    ax.set_xlim(xy[:, 0].min() - pad, xy[:, 0].max() + pad)
    ax.set_ylim(xy[:, 1].min() - pad, xy[:, 1].max() + pad + (0.12 * extent if thumbnails else 0))
    ax.set_aspect("equal")
    ax.axis("off")
    used = sorted(set(node_genre))
    ax.legend(handles=[Patch(color=colors[g], label=g) for g in used], loc="lower left",
              fontsize=8, frameon=False, title="main genre", title_fontsize=8)
    if title is None:
        title = (f"{len(shown)} of {len(nodes)} key motions" if len(shown) < len(nodes)
                 else f"{len(nodes)} key motions") + (f" ({genre})" if genre else "")
    ax.set_title(title)
    return ax


def draw_walk_strip(poses: Sequence[Any], ax: Any = None, labels: Sequence[str] | None = None,
                    color: Any = "k") -> Any:
    """Draw poses side by side, one per beat (a walk's key motions).

    Parameters
    ----------
    poses : sequence of joints (J, 3) or (n, J, 3)
    labels : sequence of str, optional
        Written under each pose (e.g. the beat or the codes).
    """
    import matplotlib.pyplot as plt
    if ax is None:
        _, ax = plt.subplots(figsize=(max(2.0, 0.8 * len(poses)), 1.6))
    for i, j in enumerate(poses):
        draw_pose(ax, j, center=(i, 0.0), height=0.85, color=color, linewidth=1.2)
        if labels is not None:
            ax.text(i, -0.55, labels[i], ha="center", va="top", fontsize=6)
    ax.set_xlim(-0.6, max(len(poses), 1) - 0.4)
    ax.set_ylim(-0.75 if labels is not None else -0.5, 0.5)
    ax.set_aspect("equal")
    ax.axis("off")
    return ax


def draw_recovery(result: Mapping, genre: str, axes: Any = None,
                  pose_names: Sequence[str] | None = None) -> Any:
    """The learned transition matrix (collapsed onto true key poses) beside the generator's,
    for one style of a :func:`rdkit_dance.graph.recovery` result.

    Returns the two Axes.
    """
    import matplotlib.pyplot as plt
    styles = result["styles"]
    if genre not in styles:
        raise GraphError(f"no recovery figures for genre {genre!r}; have {sorted(styles)}")
    s = styles[genre]
    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(9, 4.2))
    names = list(pose_names) if pose_names is not None else [str(p) for p in s["poses"]]
    for ax, key, title in ((axes[0], "learned_matrix", "learned (collapsed)"),
                           (axes[1], "true_matrix", "generator")):
        im = ax.imshow(np.asarray(s[key]), vmin=0, vmax=1, cmap="viridis")
        ax.set_title(f"{genre}: {title}", fontsize=9)
        ax.set_xticks(range(len(names)), names, rotation=90, fontsize=7)
        ax.set_yticks(range(len(names)), names, fontsize=7)
        ax.set_xlabel("next key pose", fontsize=8)
    axes[0].set_ylabel("key pose", fontsize=8)
    axes[0].figure.colorbar(im, ax=list(axes), shrink=0.8, label="P(next | now)")
    return axes


# ------------------------------------------------------------------------------------------
# The walk editor
# ------------------------------------------------------------------------------------------
def _label(n: KeyMotion) -> str:
    return f"T{n[0]}·B{n[1]}" if n[1] >= 0 else f"T{n[0]}"


class WalkEditor:
    """Step a walk through the graph by hand, edit the graph as you go (SPEC section 4).

    Edits change ``graph`` in place (pass ``graph.copy()`` to keep the original). Every
    action is a method, so the editor works without a browser; :attr:`widget` builds the
    ipywidgets app over the same methods. Callbacks never print: messages go to a status
    line inside the widget.

    Parameters
    ----------
    graph : TransitionGraph
    thumbnails : callable node -> joints, optional
        Pictures on the candidate buttons and, without ``decode``, in the walk strip.
    decode : callable (list of nodes) -> sequence of poses, optional
        Poses of the whole walk for the strip (e.g. decoded by the tokenizer in context).
    genre, temperature, no_repeat, dead_end, code_vectors
        Walk settings, as in :func:`rdkit_dance.graph.walk`.
    n_beats : int
        Length of walks made by :meth:`rewalk`.
    max_candidates : int
        Candidate buttons shown (the most probable first).

    Examples
    --------
    >>> ed = WalkEditor(graph, genre="house")                 # doctest: +SKIP
    >>> ed.candidates()[:2]                                   # doctest: +SKIP
    [((12, 301), 0.41), ((3, 77), 0.22)]
    >>> ed.choose((12, 301)); ed.undo(); ed.rewalk(seed=3)     # doctest: +SKIP
    >>> ed                                                    # doctest: +SKIP  (the app)
    """

    def __init__(self, graph: TransitionGraph, thumbnails: Thumbnails | None = None,
                 decode: Callable[[list], Sequence] | None = None, genre: str | None = None,
                 temperature: float = 1.0, no_repeat: bool = True, n_beats: int = 16,
                 seed: int = 0, dead_end: str = "restart",
                 code_vectors: Callable | None = None, max_candidates: int = 8) -> None:
        if len(graph) == 0:
            raise GraphError("cannot edit walks on an empty graph")
        graph.check_genre(genre)
        self.graph = graph
        self.thumbnails = thumbnails
        self.decode = decode
        self.genre = genre
        self.temperature = float(temperature)
        self.no_repeat = bool(no_repeat)
        self.n_beats = int(n_beats)
        self.seed = int(seed)
        self.dead_end = dead_end
        self.code_vectors = code_vectors
        self.max_candidates = int(max_candidates)
        self.nodes: list[KeyMotion] = []
        self.how: list[str] = []          # per beat: 'chosen', 'jump' or a walk Step.how
        self._undo: list[tuple] = []
        self._widget = None
        self._png_cache: dict = {}
        self.message = ""

    # -- state ---------------------------------------------------------------------------------
    @property
    def current(self) -> KeyMotion | None:
        """The last key motion of the walk (None before the first choice)."""
        return self.nodes[-1] if self.nodes else None

    @property
    def current_edge(self) -> tuple[KeyMotion, KeyMotion] | None:
        """The edge the walk took last, if it followed one."""
        if len(self.nodes) >= 2 and self.graph.g.has_edge(self.nodes[-2], self.nodes[-1]):
            return self.nodes[-2], self.nodes[-1]
        return None

    @property
    def chosen(self) -> dict[int, KeyMotion]:
        """``{beat: node}`` for the beats picked by hand (kept as pins by :meth:`rewalk`)."""
        return {i: n for i, (n, h) in enumerate(zip(self.nodes, self.how)) if h in ("chosen",
                                                                                   "jump")}

    def candidates(self) -> list[tuple[KeyMotion, float]]:
        """Next key motions and their probabilities, most probable first.

        Before the first choice: the start distribution (of the genre); at a dead end: empty
        (choose any node of the graph to jump).
        """
        if self.current is None:
            starts = self.graph.start_counts(self.genre)
            if not starts:
                starts = {n: self.graph.g.nodes[n]["count"] for n in
                          self.graph.nodes_in(self.genre)}
            total = float(sum(starts.values()))
            out = [(n, k / total) for n, k in starts.items()]
        else:
            succ, p = self.graph.next_distribution(self.current, self.genre, self.temperature,
                                                   self.no_repeat)
            out = list(zip(succ, p.tolist()))
        out.sort(key=lambda x: (-x[1], x[0]))
        return out

    # -- actions --------------------------------------------------------------------------------
    def choose(self, node: Any) -> None:
        """Append ``node`` to the walk. Any key motion of the graph may be chosen; one that is
        not a candidate is recorded as a ``jump``."""
        n = self.graph.check_node(node)
        is_cand = any(n == c for c, _ in self.candidates())
        self._undo.append(("choose",))
        self.nodes.append(n)
        self.how.append("chosen" if is_cand else "jump")
        self.message = f"beat {len(self.nodes) - 1}: {_label(n)}" + ("" if is_cand else " (jump)")
        self._refresh()

    def undo(self) -> bool:
        """Undo the last action (choice, prune, reweight or re-walk). False if nothing to undo."""
        if not self._undo:
            self.message = "nothing to undo"
            self._refresh()
            return False
        act = self._undo.pop()
        if act[0] == "choose":
            self.nodes.pop(); self.how.pop()
        elif act[0] == "prune":
            _, a, b, data, nodes, how = act
            self.graph._restore_edge(a, b, data)
            self.nodes, self.how = nodes, how
        elif act[0] == "reweight":
            _, a, b, w = act
            self.graph.reweight_edge(a, b, w)
        elif act[0] == "rewalk":
            _, nodes, how, seed = act
            self.nodes, self.how, self.seed = nodes, how, seed
        self.message = f"undid {act[0]}"
        self._refresh()
        return True

    def prune_current_edge(self) -> tuple[KeyMotion, KeyMotion]:
        """Remove the edge the walk just took from the graph and step back one beat, so the
        next choice is made again without it."""
        e = self.current_edge
        if e is None:
            raise GraphError("no current edge: the walk has not followed an edge yet")
        a, b = e
        data = dict(self.graph.g.edges[a, b])
        self._undo.append(("prune", a, b, data, list(self.nodes), list(self.how)))
        self.graph.prune_edge(a, b)
        self.nodes.pop(); self.how.pop()
        self.message = f"pruned {_label(a)} -> {_label(b)}"
        self._refresh()
        return e

    def reweight_current_edge(self, weight: float) -> tuple[KeyMotion, KeyMotion]:
        """Set the weight of the edge the walk just took (probabilities renormalised)."""
        e = self.current_edge
        if e is None:
            raise GraphError("no current edge: the walk has not followed an edge yet")
        a, b = e
        old = float(self.graph.g.edges[a, b]["weight"])
        self.graph.reweight_edge(a, b, weight)
        self._undo.append(("reweight", a, b, old))
        self.message = (f"{_label(a)} -> {_label(b)}: weight {old:g} -> {float(weight):g}, "
                        f"p = {self.graph.g.edges[a, b]['prob']:.2f}")
        self._refresh()
        return e

    def rewalk(self, seed: int | None = None, n_beats: int | None = None,
               keep_choices: bool = True) -> list[KeyMotion]:
        """Replace the walk by a random walk (seeded); beats chosen by hand stay as pins when
        ``keep_choices``."""
        if seed is not None:
            self.seed = int(seed)
        if n_beats is not None:
            self.n_beats = int(n_beats)
        pins = {b: n for b, n in self.chosen.items() if b < self.n_beats} if keep_choices else {}
        w = walk(self.graph, self.n_beats, seed=self.seed, temperature=self.temperature,
                 genre=self.genre, no_repeat=self.no_repeat, pinned=pins,
                 dead_end=self.dead_end, code_vectors=self.code_vectors)
        self._undo.append(("rewalk", list(self.nodes), list(self.how), self.seed))
        self.nodes = list(w.nodes)
        self.how = ["chosen" if s.beat in pins else s.how for s in w.log]
        self.message = (f"walk of {len(w)} beats, seed {self.seed}: {w.jumps} jumps, "
                        f"{len(set(w.nodes))} distinct key motions")
        self._refresh()
        return self.nodes

    def reset(self) -> None:
        """Start over with an empty walk (undo history cleared)."""
        self.nodes, self.how, self._undo = [], [], []
        self.message = "reset"
        self._refresh()

    def strip_poses(self) -> list:
        """Poses of the walk for the strip (``decode`` if given, else thumbnails)."""
        if not self.nodes:
            return []
        if self.decode is not None:
            return list(self.decode(list(self.nodes)))
        if self.thumbnails is not None:
            return [self.thumbnails(n) for n in self.nodes]
        return []

    # -- the widget ------------------------------------------------------------------------------
    @property
    def widget(self) -> Any:
        """The ipywidgets app (built on first use)."""
        if self._widget is None:
            self._build()
            self._refresh()
        return self._widget

    def _ipython_display_(self) -> None:
        from IPython.display import display
        display(self.widget)

    def _node_png(self, n: KeyMotion) -> bytes | None:
        if self.thumbnails is None:
            return None
        if n not in self._png_cache:
            self._png_cache[n] = _thumb_png(self.thumbnails(n))
        return self._png_cache[n]

    def _build(self) -> None:
        import ipywidgets as W
        self._w_status = W.HTML()
        self._w_cands = W.HBox(layout=W.Layout(flex_flow="row wrap"))
        self._w_strip = W.Image(format="png")
        self._w_walk = W.HTML()
        undo = W.Button(description="undo", icon="undo")
        prune = W.Button(description="prune edge", button_style="warning")
        self._w_weight = W.BoundedFloatText(value=1.0, min=1e-6, max=1e9, step=0.5,
                                            description="weight", layout=W.Layout(width="160px"))
        reweight = W.Button(description="reweight edge")
        self._w_seed = W.IntSlider(value=self.seed, min=0, max=99, description="seed")
        self._w_beats = W.BoundedIntText(value=self.n_beats, min=1, max=10000,
                                         description="beats", layout=W.Layout(width="160px"))
        rewalk = W.Button(description="re-walk", button_style="info")
        reset = W.Button(description="reset")

        def guard(fn: Callable[[], Any]) -> Callable[[Any], None]:
            def cb(_btn: Any) -> None:
                try:
                    fn()
                except (GraphError, ValueError, KeyError) as exc:
                    self.message = f"⚠ {exc}"
                    self._refresh()
            return cb

        undo.on_click(guard(self.undo))
        prune.on_click(guard(self.prune_current_edge))
        reweight.on_click(guard(lambda: self.reweight_current_edge(self._w_weight.value)))
        rewalk.on_click(guard(lambda: self.rewalk(self._w_seed.value, self._w_beats.value)))
        reset.on_click(guard(self.reset))
        self._guard = guard
        self._widget = W.VBox([
            self._w_status,
            W.HTML("<b>next key motion</b> (probability)"), self._w_cands,
            W.HBox([undo, prune, self._w_weight, reweight]),
            W.HBox([self._w_seed, self._w_beats, rewalk, reset]),
            W.HTML("<b>walk</b>"), self._w_walk, self._w_strip,
        ])

    def _refresh(self) -> None:
        if self._widget is None:
            return
        import ipywidgets as W
        here = "start" if self.current is None else _label(self.current)
        self._w_status.value = (f"beat {len(self.nodes)} · at <b>{here}</b>"
                                + (f" · {self.message}" if self.message else ""))
        boxes = []
        cands = self.candidates()
        for n, p in cands[:self.max_candidates]:
            b = W.Button(description=f"{_label(n)}  p={p:.2f}", layout=W.Layout(width="150px"))
            b.on_click(self._guard(lambda n=n: self.choose(n)))
            png = self._node_png(n)
            boxes.append(W.VBox([W.Image(value=png, format="png", width=64, height=64), b])
                         if png else b)
        if not cands:
            boxes.append(W.HTML("dead end: re-walk, undo, or choose via <code>editor.choose"
                                "(node)</code>"))
        self._w_cands.children = boxes
        self._w_walk.value = " → ".join(
            (f"<b>{_label(n)}</b>" if h in ("chosen", "jump") else _label(n))
            + ("⤳" if h in ("jump", "restart", "nearest", "pinned-jump") else "")
            for n, h in zip(self.nodes, self.how)) or "(empty)"
        poses = self.strip_poses()
        if poses:
            from matplotlib.figure import Figure
            fig = Figure(figsize=(min(0.7 * len(poses), 14), 1.3), dpi=72)
            ax = fig.add_axes([0, 0, 1, 1])
            draw_walk_strip(poses, ax=ax, labels=[str(i) for i in range(len(poses))])
            buf = io.BytesIO()
            fig.savefig(buf, format="png")
            self._w_strip.value = buf.getvalue()
        else:
            self._w_strip.value = b""
