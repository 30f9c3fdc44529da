"""The one source of the pictures' colours, line widths and figure sizes.

Every picture of the package reads its look from here: the matplotlib figures
(:mod:`.figures`, :mod:`.codebook`, :mod:`.graph`, :mod:`.spans`), the pyvista dancer and
scene (:mod:`rdkit_dance.animate`), the notebook player's timeline and the studio's beat
timeline (:mod:`rdkit_dance.studio`). Change a colour here and the stick figures, the 3-D
dancer and the videos change together.

Colours are given the way their users take them: RGB 0-255 tuples for the meshes (vtk's
per-point colours), ``#rrggbb`` strings for matplotlib and the browser. Only the standard
library is imported: ``import rdkit_dance.animate`` reads this without loading matplotlib.
"""
from __future__ import annotations

from typing import Sequence

__all__ = ["BODY", "SCENE", "SIDE", "INK", "PLAYER", "STUDIO", "GENRE_PALETTE", "LEVEL", "LINE",
           "CMAP", "FIGSIZE", "hex_color", "rgba", "genre_colors"]


def hex_color(rgb: Sequence[int]) -> str:
    """``(r, g, b)`` 0-255 -> ``'#rrggbb'``."""
    return "#%02x%02x%02x" % tuple(int(c) for c in rgb)


def rgba(hex_str: str, alpha: float = 1.0) -> tuple[float, float, float, float]:
    """``'#rrggbb'`` -> ``(r, g, b, alpha)`` floats in [0, 1], as a matplotlib colour map
    gives them."""
    h = hex_str.lstrip("#")
    return (int(h[0:2], 16) / 255, int(h[2:4], 16) / 255, int(h[4:6], 16) / 255, float(alpha))


#: The dancer (RGB 0-255): its left and right side, its centre line, its head. Left blue,
#: right coral in every picture, so a viewer tells a mirrored pose from a turned one.
BODY = {"left": (95, 145, 220), "right": (232, 128, 102), "center": (205, 198, 188),
        "head": (226, 205, 180)}

#: The 3-D scene around the dancer (RGB 0-255): floor, its grid, the shadow, the root's
#: trail, and the background's gradient (bottom, top).
SCENE = {"floor": (236, 235, 231), "grid": (196, 200, 206), "shadow": (206, 206, 206),
         "trail": (150, 120, 200), "background": (250, 250, 252),
         "background_top": (214, 226, 240)}

#: Stick figures on white (matplotlib): the body's sides, a darker centre (thin lines on
#: white need more contrast than the lit 3-D body).
SIDE = {"left": hex_color(BODY["left"]), "right": hex_color(BODY["right"]),
        "center": "#7d766d"}

#: Ink of the figures and the player: ``text`` (captions, legends), ``joint`` (joint dots),
#: ``floor`` (the floor line), ``curve`` (a measured curve, e.g. the body's speed; the
#: player's playhead), ``beat`` (music beats), ``accent`` (block edges of a matrix),
#: ``walk`` (a walk drawn on the graph), ``edge`` (graph edges, RGBA), ``muted`` (a
#: placeholder's text) on ``placeholder`` (its background), ``track`` and ``tick`` (the
#: player's timeline and its beat ticks), ``paper`` (the background of a rendered picture),
#: ``figure`` (one-colour stick figures: thumbnails, walk strips), ``outline`` (the rim of
#: a head, a graph node, a key-motion diamond).
INK = {"text": "#55606e", "joint": "#4a4a4a", "floor": "#c8c8c8", "curve": "#3a4a66",
       "beat": "#e8806f", "accent": "#d04030", "walk": "#dc143c",
       "edge": (0.4, 0.4, 0.4, 0.35), "muted": (0.4, 0.4, 0.4),
       "placeholder": (0.95, 0.95, 0.95), "track": "#e4e7ec", "tick": "#7a8699",
       "paper": hex_color(SCENE["background"]), "figure": "#000000", "outline": "#ffffff"}

#: The notebook player's colours (CSS): text and playhead, the picture's background, the
#: legend, the timeline's track, its music-beat ticks and key-motion diamonds.
PLAYER = {"ink": INK["curve"], "paper": INK["paper"], "legend": INK["text"],
          "track": INK["track"], "tick": INK["tick"], "key": INK["beat"],
          "outline": INK["outline"]}

#: The studio's beat timeline and file widgets (CSS colours; the timeline's canvas too):
#: ``text`` (beat numbers, captions), ``border`` (the timeline's frame), ``hover`` and
#: ``selected`` (a beat's rim under the pointer, the clicked beat and its line), ``card``
#: (a thumbnail's background), ``pinned`` and ``locked`` (the background of a pinned beat,
#: of a locked first/last beat), ``placeholder`` (a beat without a picture, the waveform's
#: background), ``wave`` (the waveform), ``beat`` (a beat's line on it), ``dirty`` (the
#: shade of a span the next generation decodes again).
STUDIO = {"text": INK["text"], "border": INK["track"], "hover": INK["tick"],
          "selected": INK["accent"], "card": INK["paper"], "pinned": "#e8f0ff",
          "locked": "#eee6ff",
          "placeholder": hex_color([round(255 * c) for c in INK["placeholder"]]),
          "wave": "#5b7fa6", "beat": "rgba(0, 0, 0, 0.55)", "dirty": "rgba(255, 170, 0, 0.25)"}

#: Colours per genre, in the order of the sorted genre names (matplotlib's ``tab10``).
GENRE_PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                 "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")

#: Colours per tokenizer level: top codes (one per 16 frames), bottom codes (one per 4).
LEVEL = {"top": GENRE_PALETTE[0], "bottom": GENRE_PALETTE[1]}

#: Line widths (points): a stick figure's bones, a small one's (a pose picture, a walk
#: strip, a thumbnail on the graph, a figure drawn without a width), the floor line, a
#: measured curve, a beat line, a matrix's block edges, a walk, a graph node's rim.
LINE = {"bone": 2.5, "thumbnail": 1.5, "strip": 1.2, "graph_thumbnail": 0.8, "thin": 1.0,
        "floor": 1.0, "curve": 1.5, "beat": 1.0, "accent": 1.5, "walk": 1.5, "outline": 0.5}

#: Colour maps (matplotlib names): an attention mask, a transition matrix.
CMAP = {"mask": "Blues", "matrix": "viridis"}

#: Figure sizes (inches, width x height) of the figures that have one size.
FIGSIZE = {"pose": (3.2, 4.0), "speed": (9.0, 3.0), "mask": (4.0, 4.0),
           "end_weight": (4.0, 3.0), "graph": (8.0, 8.0), "recovery": (9.0, 4.2)}


def genre_colors(genres: Sequence[str]) -> dict[str, tuple[float, float, float, float]]:
    """A colour for each genre: :data:`GENRE_PALETTE` over the sorted names (cycling after
    10), as RGBA floats.

    Examples
    --------
    >>> genre_colors(["waltz", "house"])["house"]
    (0.12156862745098039, 0.4666666666666667, 0.7058823529411765, 1.0)
    """
    return {g: rgba(GENRE_PALETTE[i % len(GENRE_PALETTE)]) for i, g in enumerate(sorted(genres))}
