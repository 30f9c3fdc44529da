"""The widgets the studio page and lesson 05's walk editor share.

Part of :mod:`rdkit_dance.studio` (import from there). One engine, two front ends: the
classes here are the pieces both the studio (:mod:`.page`) and :class:`.editor.WalkEditor`
build with.

- :class:`Timeline`: the song's waveform and beats, one key-motion thumbnail per beat;
  clicking a beat selects it (an `anywidget <https://anywidget.dev>`_, :file:`timeline.js`).
- :class:`CandidatePanel`: candidate key motions with their pictures and probabilities from
  the graph, one button each.
- :class:`Thumbs`: key-motion pictures as PNG bytes and data URLs, made once per key motion.
- :class:`Uploader` and :class:`Downloader`: files from and to the page in chunks
  (:file:`files.js`), so no file ever needs a path the page could name.

ipywidgets and anywidget are imported when a widget is made: importing this module is light.
"""
from __future__ import annotations

import base64
import functools
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..views.theme import STUDIO
from .session import label

__all__ = ["Timeline", "CandidatePanel", "Thumbs", "Uploader", "Downloader", "waveform_columns",
           "fixed_layout"]

_HERE = Path(__file__).resolve().parent
#: Pixels of a candidate picture.
CANDIDATE_PX = 64
#: Pixels of a timeline thumbnail.
THUMB_PX = 40
#: Widest timeline, pixels (browsers refuse canvases much wider than 32767).
MAX_TIMELINE_PX = 30000


@functools.lru_cache(maxsize=None)
def _widget_classes() -> tuple[type, type]:
    """The two anywidget classes (made on first use)."""
    try:
        import anywidget
    except ImportError:
        raise ImportError("the studio's widgets need anywidget: pip install anywidget (it comes "
                          "with rdkit-dance's [dev] and [jupyter] extras)") from None
    import traitlets as t

    css = (_HERE / "studio.css").read_text()

    class TimelineWidget(anywidget.AnyWidget):
        """Browser side of :class:`Timeline` (timeline.js)."""

        _esm = (_HERE / "timeline.js").read_text()
        _css = css
        duration = t.Float(0.0).tag(sync=True)
        waveform = t.List(t.Float()).tag(sync=True)
        beat_times = t.List(t.Float()).tag(sync=True)
        labels = t.List(t.Unicode()).tag(sync=True)
        thumbs = t.Dict().tag(sync=True)
        pinned = t.List(t.Int()).tag(sync=True)
        locked = t.List(t.Bool(), default_value=[False, False]).tag(sync=True)
        selected = t.Int(-1).tag(sync=True)
        dirty = t.List(t.Int()).tag(sync=True)
        px_per_s = t.Float(80.0).tag(sync=True)
        thumb_px = t.Int(THUMB_PX).tag(sync=True)
        caption = t.Unicode("").tag(sync=True)
        # Colours of the picture and its CSS (timeline.js sets them as --rd-studio-* CSS
        # variables and paints the canvas with them): the one theme's.
        colors = t.Dict(dict(STUDIO)).tag(sync=True)

    class FileWidget(anywidget.AnyWidget):
        """Browser side of :class:`Uploader` / :class:`Downloader` (files.js)."""

        _esm = (_HERE / "files.js").read_text()
        _css = css
        kind = t.Unicode("upload").tag(sync=True)
        accept = t.Unicode("").tag(sync=True)
        max_bytes = t.Int(0).tag(sync=True)
        chunk_bytes = t.Int(1 << 20).tag(sync=True)
        colors = t.Dict(dict(STUDIO)).tag(sync=True)      # as the timeline's (files.js)

    return TimelineWidget, FileWidget


def fixed_layout(width: int, height: int) -> Any:
    """A layout of exactly ``width`` x ``height`` pixels that flex boxes neither stretch nor
    shrink (without it JupyterLab scales an image to the output's width)."""
    import ipywidgets as W
    return W.Layout(width=f"{width}px", height=f"{height}px", min_width=f"{width}px",
                    max_width=f"{width}px", min_height=f"{height}px", flex="0 0 auto",
                    object_fit="contain")


def waveform_columns(y: np.ndarray | None, columns: int) -> list[float]:
    """A waveform as ``columns`` (min, max) pairs, flattened, scaled to -1..1.

    Parameters
    ----------
    y : np.ndarray [shape=(n,)] or None
        Mono samples (None: a flat line).
    columns : int
        Pixel columns of the picture.
    """
    columns = max(1, int(columns))
    if y is None or len(y) == 0:
        return [0.0, 0.0] * columns
    y = np.asarray(y, dtype=np.float32)
    edges = np.linspace(0, len(y), columns + 1).astype(np.int64)
    edges[-1] = len(y)
    lo = np.minimum.reduceat(y, np.minimum(edges[:-1], len(y) - 1))
    hi = np.maximum.reduceat(y, np.minimum(edges[:-1], len(y) - 1))
    peak = float(max(np.abs(lo).max(), np.abs(hi).max(), 1e-9))
    out = np.stack([lo / peak, hi / peak], axis=1).ravel()
    return [round(float(v), 3) for v in out]


class Thumbs:
    """Pictures of key motions, drawn once each.

    Parameters
    ----------
    joints_of : callable node -> joints (J, 3), or None
        E.g. :func:`rdkit_dance.views.tokenizer_thumbnails` (the tokenizer's decoding of
        the key motion). None: no pictures.
    """

    def __init__(self, joints_of: Callable[[Any], np.ndarray] | None) -> None:
        self.joints_of = joints_of
        self._png: dict[tuple[Any, int], bytes] = {}

    def png(self, node: Any, size: int) -> bytes | None:
        """The key motion as a ``size`` x ``size`` PNG stick figure (None without pictures)."""
        from ..views.graph import pose_png
        if self.joints_of is None:
            return None
        key = (tuple(node), int(size))
        if key not in self._png:
            self._png[key] = pose_png(self.joints_of(tuple(node)), int(size))
        return self._png[key]

    def data_url(self, node: Any, size: int) -> str | None:
        png = self.png(node, size)
        return None if png is None else "data:image/png;base64," + base64.b64encode(png).decode()


class Timeline:
    """The song's waveform and beats with one key-motion thumbnail per beat.

    Parameters
    ----------
    thumbs : Thumbs
        The pictures.
    on_select : callable beat -> None, optional
        Called (on the kernel's widget thread) when a beat is clicked.

    Attributes
    ----------
    widget : anywidget.AnyWidget
        The picture (CSS class ``rd-timeline``; each beat is a ``.rd-tl-beat`` with
        ``data-beat``).
    """

    def __init__(self, thumbs: Thumbs, on_select: Callable[[int], None] | None = None,
                 thumb_px: int = THUMB_PX) -> None:
        cls, _ = _widget_classes()
        self.thumbs = thumbs
        self.thumb_px = int(thumb_px)
        self.widget = cls(thumb_px=self.thumb_px)
        self.on_select = on_select
        self.widget.observe(self._selected, names="selected")

    def _selected(self, change: dict) -> None:
        if self.on_select is not None and change["new"] >= 0:
            self.on_select(int(change["new"]))

    def set_song(self, y: np.ndarray | None, duration: float, beat_times: Sequence[float]) -> None:
        """Show a song: samples ``y`` (mono, any rate) lasting ``duration`` seconds, and the
        times (s) of the beats that carry key motions."""
        times = [float(t) for t in beat_times]
        gap = float(np.median(np.diff(times))) if len(times) > 1 else 0.5
        # About a thumbnail and a bit between two beats, within what a browser draws.
        px = min(max((self.thumb_px + 6) / max(gap, 1e-3), 30.0), 240.0)
        px = min(px, MAX_TIMELINE_PX / max(duration, 1e-3))
        w = self.widget
        with w.hold_sync():
            w.px_per_s = px
            w.duration = float(duration)
            w.waveform = waveform_columns(y, min(2000, int(px * duration)))
            w.beat_times = times
            w.selected = -1

    def set_walk(self, nodes: Sequence[Any], pinned: Sequence[int] = (),
                 locked: tuple[bool, bool] = (False, False), dirty: Sequence[int] = (),
                 caption: str = "") -> None:
        """Show a walk: one key motion per beat (as many as beats shown; fewer leave the
        later beats without a picture), the pinned and locked beats, the spans to redo."""
        w = self.widget
        labels = [label(n) for n in nodes]
        thumbs = dict(w.thumbs)
        for n, lab in zip(nodes, labels):
            if lab not in thumbs:
                url = self.thumbs.data_url(n, self.thumb_px)
                if url is not None:
                    thumbs[lab] = url
        with w.hold_sync():
            if len(thumbs) != len(w.thumbs):
                w.thumbs = thumbs
            w.labels = labels
            w.pinned = sorted(int(b) for b in pinned)
            w.locked = [bool(locked[0]), bool(locked[1])]
            w.dirty = [int(k) for k in dirty]
            w.caption = caption

    def select(self, beat: int) -> None:
        self.widget.selected = int(beat)

    @property
    def selected(self) -> int:
        return int(self.widget.selected)


class CandidatePanel:
    """Candidate key motions as buttons with their pictures and graph probabilities.

    Parameters
    ----------
    thumbs : Thumbs
    on_pick : callable node -> None
        Called when a candidate's button is clicked.
    max_candidates : int
        Buttons shown (the first of the list given to :meth:`show`).

    Attributes
    ----------
    widget : ipywidgets.HBox
        CSS class ``rd-candidates``; each button ``rd-candidate``, the key motion the beat
        has now also ``rd-candidate-current``.
    """

    def __init__(self, thumbs: Thumbs, on_pick: Callable[[Any], None],
                 max_candidates: int = 8) -> None:
        import ipywidgets as W
        self.thumbs = thumbs
        self.on_pick = on_pick
        self.max_candidates = int(max_candidates)
        self.widget = W.HBox(layout=W.Layout(flex_flow="row wrap"))
        self.widget.add_class("rd-candidates")
        self.nodes: list[Any] = []

    def show(self, candidates: Sequence[tuple], current: Any = None, empty: str = "") -> None:
        """Show ``candidates``: ``(node, p)`` or ``(node, p, leads_on)`` tuples, in order.

        ``leads_on`` False marks a candidate after which the next beat's key motion does not
        follow by an edge (a jump there).
        """
        import ipywidgets as W
        boxes = []
        self.nodes = []
        for c in list(candidates)[:self.max_candidates]:
            node, p = c[0], c[1]
            leads = c[2] if len(c) > 2 else True
            b = W.Button(description=f"{label(node)}  p={p:.2f}" + ("" if leads else " ⤳"),
                         layout=W.Layout(width="150px"),
                         tooltip=("" if leads else "the next beat's key motion does not follow "
                                  "this one in the graph: a jump there"))
            b.add_class("rd-candidate")
            if current is not None and tuple(node) == tuple(current):
                b.add_class("rd-candidate-current")
                b.button_style = "info"
            b.on_click(lambda _b, n=node: self.on_pick(n))
            png = self.thumbs.png(node, CANDIDATE_PX)
            boxes.append(W.VBox([W.Image(value=png, format="png", width=str(CANDIDATE_PX),
                                         height=str(CANDIDATE_PX),
                                         layout=fixed_layout(CANDIDATE_PX, CANDIDATE_PX)), b])
                         if png else b)
            self.nodes.append(tuple(node))
        if not boxes and empty:
            boxes.append(W.HTML(empty))
        self.widget.children = boxes


class Uploader:
    """A file input whose files arrive in the kernel in chunks.

    Parameters
    ----------
    accept : str
        The input's ``accept`` (e.g. ``".wav,.mp3,.ogg,.flac,.json"``).
    max_bytes : int
        Files over it are refused in the page before anything is sent.
    on_message : callable (content: dict, buffers: list) -> None
        Receives ``begin`` (name, size), ``chunk`` (one buffer), ``end``, ``refused``
        (name, size) and ``failed`` messages, in order.
    """

    def __init__(self, accept: str, max_bytes: int, on_message: Callable[[dict, list], None],
                 chunk_bytes: int = 1 << 20) -> None:
        _, cls = _widget_classes()
        self.widget = cls(kind="upload", accept=accept, max_bytes=int(max_bytes),
                          chunk_bytes=int(chunk_bytes))
        self.widget.on_msg(lambda _w, content, buffers: on_message(content, list(buffers)))


class Downloader:
    """Saves files in the browser (an ``<a download>`` link, clicked for the user)."""

    def __init__(self) -> None:
        _, cls = _widget_classes()
        self.widget = cls(kind="download")

    def send(self, name: str, data: bytes, mime: str = "application/octet-stream") -> None:
        self.widget.send({"type": "download", "name": name, "mime": mime}, buffers=[data])
