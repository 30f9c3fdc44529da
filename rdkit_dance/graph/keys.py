"""Key motions: what a node of the transition graph is, and reading them off at beats.

Part of :mod:`rdkit_dance.graph` (import from there); paper section 2.2. A *key motion* is
the pair of tokenizer codes at a beat frame ``f`` (60 fps)::

    key motion = (top_codes[f // 16], bottom_codes[f // 4])

Here: the :data:`KeyMotion` type, :class:`ClipCodes` (what the graph is built from),
:func:`key_motions_at`, :func:`as_key_motion` (parse a node given as a pair), the one
majority rule every vote in the package uses (:func:`majority`) and the check of a walk
temperature. The graph itself is in :mod:`.core`. Only numpy is imported.
"""
from __future__ import annotations

import math
from typing import Any, Hashable, Mapping, NamedTuple

import numpy as np

from ..errors import GraphError
from ..skeleton import BOTTOM_RATE, TOP_RATE

#: A key motion: ``(top_code, bottom_code)``. A coarsened graph may use ``-1`` for a level.
KeyMotion = tuple[int, int]


class ClipCodes(NamedTuple):
    """What :func:`rdkit_dance.graph.build_graph` needs from one training dance.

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


def beat_frames_array(beat_frames: Any, name: str = "clip") -> np.ndarray:
    """Beat frames as a checked int64 vector (may be empty; no negatives; integers).

    Parameters
    ----------
    beat_frames : array-like [shape=(K,)]
        Frames at 60 fps.
    name : str
        The clip, named in error messages.

    Returns
    -------
    np.ndarray [shape=(K,)], int64
    """
    return _int_vector(beat_frames, f"{name}: beat_frames", allow_empty=True)


def key_motions_at(top_codes: Any, bottom_codes: Any, beat_frames: Any,
                   top_rate: int = TOP_RATE, bottom_rate: int = BOTTOM_RATE,
                   name: str = "clip") -> list[KeyMotion]:
    """The key motion at each beat frame (paper 2.2).

    Parameters
    ----------
    top_codes : array-like [shape=(ceil(T/16),)], int
    bottom_codes : array-like [shape=(ceil(T/4),)], int
    beat_frames : array-like [shape=(K,)], int
        Beat frames at 60 fps, strictly increasing. Frames past the end of the codes use the
        last code (a beat in the final partial window).
    top_rate, bottom_rate : int
        Frames per top / bottom code (16 and 4 for the VQ-VAE-2 tokenizer).
    name : str
        Used in error messages.

    Returns
    -------
    list of (int, int)
        ``(top_codes[f // 16], bottom_codes[f // 4])`` per beat, length K.

    Raises
    ------
    GraphError
        Codes or beats not 1-D non-negative integers, empty codes, beats not increasing.
    """
    top = _int_vector(top_codes, f"{name}: top_codes")
    bottom = _int_vector(bottom_codes, f"{name}: bottom_codes")
    beats = beat_frames_array(beat_frames, name)
    if beats.size > 1 and np.any(np.diff(beats) <= 0):
        raise GraphError(f"{name}: beat_frames must be strictly increasing")
    ti = np.minimum(beats // top_rate, len(top) - 1)
    bi = np.minimum(beats // bottom_rate, len(bottom) - 1)
    return [(int(t), int(b)) for t, b in zip(top[ti], bottom[bi])]


def as_key_motion(x: Any, what: str = "node") -> KeyMotion:
    """Parse a key motion given as a pair of integers (tuple, list or array).

    Raises
    ------
    GraphError
        ``x`` is not a pair of integral numbers; the message names ``what``.
    """
    try:
        a, b = x
        if float(a) != int(a) or float(b) != int(b):
            raise ValueError
        return (int(a), int(b))
    except (TypeError, ValueError):
        raise GraphError(f"{what}: expected a key motion (top_code, bottom_code), got {x!r}") \
            from None


def majority(counts: Mapping[Hashable, float]) -> Any:
    """The key with the largest count; ties go to the smallest key (compared as text).

    The one majority rule of the package: a node's main genre, the genre a walk visits most
    (:meth:`TransitionGraph.majority_genre`) and the true key pose a learned node stands for
    (:func:`rdkit_dance.graph.recovery`) all use it.

    Parameters
    ----------
    counts : mapping of key -> count

    Returns
    -------
    key or None
        None when ``counts`` is empty.
    """
    if not counts:
        return None
    return min(counts, key=lambda k: (-counts[k], str(k)))


def check_temperature(t: Any) -> float:
    """Return a walk temperature as a float, or raise :class:`GraphError` unless it is a
    positive finite number."""
    if isinstance(t, bool) or not (isinstance(t, (int, float, np.integer, np.floating))
                                   and math.isfinite(t) and t > 0):
        raise GraphError(f"temperature must be a positive number, got {t!r}")
    return float(t)
