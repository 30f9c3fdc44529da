"""Is the dance on the beat? Motion beats, their offsets from the music beats, the lag.

A *motion beat* is a local minimum of the body's smoothed speed (the moment a dancer hits a
pose; Bailando's and EDGE's definition, used by the Beat Align Score). The **beat lag** is
the median signed offset, in frames, from each music beat to the nearest motion beat within
a window: positive when the motion comes after the music. It is the figure
``docs/motion-cleanup.md`` reports for generated dances and for their training data (a
style's own offset is part of the style: a pose held after the beat puts the speed minimum
in the middle of the hold).

Speeds here are central differences (``|p[t+1] - p[t-1]| / 2``), so a pose reached exactly
on frame f gives a minimum at f; :func:`rdkit_dance.metrics.motion_beats` (the BAS
reference) uses forward differences, whose minima sit half a frame early. This module only
measures; the foot cleanup is :mod:`rdkit_dance.contact`.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .errors import MetricsError, MotionError
from .motion import validate_joints
from .skeleton import FPS

__all__ = ["body_speed", "motion_beat_frames", "beat_offsets", "beat_lag", "speed_profile",
           "LAG_WINDOW"]

#: Frames either side of a music beat searched for its motion beat: half a beat at 120 BPM
#: (30 frames per beat at 60 fps), so each music beat finds its own motion beat.
LAG_WINDOW = 15


def body_speed(joints: Any, fps: float = FPS, smooth: float = 5.0) -> np.ndarray:
    """Mean joint speed per frame, central differences, Gaussian-smoothed.

    Parameters
    ----------
    joints : array-like [shape=(T, J, 3)] (T >= 3), metres
    fps : float
        Frames per second (the speed is in m/s).
    smooth : float
        Gaussian sigma, frames (0: no smoothing). 5 frames at 60 fps, as the BAS reference.

    Returns
    -------
    np.ndarray [shape=(T,)], m/s; the end frames repeat their neighbours.
    """
    from scipy.ndimage import gaussian_filter1d

    if not (np.isfinite(fps) and fps > 0):
        raise MotionError(f"fps must be a finite number > 0, got {fps!r}")
    if not (np.isfinite(smooth) and smooth >= 0):
        raise MotionError(f"smooth must be a finite number >= 0, got {smooth!r}")
    j = validate_joints(joints, num_joints=None, name="joints", min_frames=3).astype(np.float64)
    v = np.empty(len(j))
    v[1:-1] = np.linalg.norm(j[2:] - j[:-2], axis=-1).mean(axis=1) * (fps / 2)
    v[0], v[-1] = v[1], v[-2]
    return gaussian_filter1d(v, smooth, mode="nearest") if smooth > 0 else v


def motion_beat_frames(joints: Any, fps: float = FPS, smooth: float = 5.0) -> np.ndarray:
    """Motion beats: strict local minima of :func:`body_speed`.

    Returns
    -------
    np.ndarray [shape=(B,)], int64, frames of ``joints``, increasing; empty for a still pose.
    """
    v = body_speed(joints, fps, smooth)
    inner = np.flatnonzero((v[1:-1] < v[:-2]) & (v[1:-1] < v[2:])) + 1
    return inner.astype(np.int64)


def _music_frames(music_beat_frames: Any, n_frames: int) -> np.ndarray:
    b = np.asarray(music_beat_frames, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(b)):
        raise MetricsError("music_beat_frames contain NaN/inf")
    return b[(b >= 0) & (b < n_frames)]


def beat_offsets(joints: Any, music_beat_frames: Any, fps: float = FPS,
                 window: int = LAG_WINDOW, smooth: float = 5.0) -> np.ndarray:
    """Signed offset from each music beat to the nearest motion beat.

    Parameters
    ----------
    joints : array-like [shape=(T, J, 3)], metres
    music_beat_frames : array-like [shape=(K,)]
        Music beats as frames of ``joints`` (beats outside the dance are left out).
    fps, smooth
        As :func:`body_speed`.
    window : int
        Frames: a music beat with no motion beat within ``window`` gets NaN.

    Returns
    -------
    np.ndarray [shape=(K',)], float64, frames (motion beat minus music beat; > 0: the motion
    comes late), one per music beat inside the dance. Where two motion beats are equally
    near, the offset is their mean (0: no side is preferred).

    Raises
    ------
    MotionError
        Bad joints or options. MetricsError: NaN/inf beats or a window < 0.
    """
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 0:
        raise MetricsError(f"window must be an integer >= 0 (frames), got {window!r}")
    j = validate_joints(joints, num_joints=None, name="joints", min_frames=3)
    beats = _music_frames(music_beat_frames, len(j))
    mb = motion_beat_frames(j, fps, smooth).astype(np.float64)
    out = np.full(len(beats), np.nan)
    if len(mb) == 0:
        return out
    i = np.searchsorted(mb, beats)
    before = np.where(i > 0, mb[np.maximum(i - 1, 0)] - beats, -np.inf)
    after = np.where(i < len(mb), mb[np.minimum(i, len(mb) - 1)] - beats, np.inf)
    d = np.where(np.abs(before) < np.abs(after), before,
                 np.where(np.abs(after) < np.abs(before), after, 0.5 * (before + after)))
    ok = np.abs(d) <= window
    out[ok] = d[ok]
    return out


def beat_lag(joints: Any, music_beat_frames: Any, fps: float = FPS, window: int = LAG_WINDOW,
             smooth: float = 5.0) -> float:
    """Median of :func:`beat_offsets` over the music beats that have a motion beat near.

    Returns
    -------
    float
        Frames (> 0: motion after the music); NaN when no music beat has a motion beat
        within ``window`` (a still dancer).

    Examples
    --------
    >>> import numpy as np
    >>> from rdkit_dance.skeleton import rest_pose
    >>> t = np.arange(240)
    >>> sway = 0.1 * np.cos(np.pi * t / 30)          # still (speed minima) every 30 frames
    >>> joints = rest_pose()[None] + sway[:, None, None] * np.array([1.0, 0.0, 0.0])
    >>> float(beat_lag(joints, np.arange(30, 240, 30)))
    0.0
    """
    o = beat_offsets(joints, music_beat_frames, fps, window, smooth)
    o = o[np.isfinite(o)]
    return float(np.median(o)) if len(o) else float("nan")


def speed_profile(joints: Any, frames: Any, radius: int = LAG_WINDOW, fps: float = FPS,
                  smooth: float = 0.0) -> np.ndarray:
    """Mean body speed around given frames (e.g. key frames), relative to its own mean.

    Parameters
    ----------
    joints : array-like [shape=(T, J, 3)], metres
    frames : array-like of int
        Centre frames; those closer than ``radius`` to an end are left out.
    radius : int
        Frames either side.
    smooth : float
        Gaussian sigma of the speed, frames (default none: the raw shape).

    Returns
    -------
    np.ndarray [shape=(2 * radius + 1,)]: index ``radius`` is the centre frame; its argmin
    minus ``radius`` is where, on average, the body is slowest relative to the frames.

    Raises
    ------
    MetricsError
        No frame far enough from the ends.
    """
    v = body_speed(joints, fps, smooth)
    f = np.asarray(frames, dtype=np.int64).reshape(-1)
    f = f[(f - radius >= 0) & (f + radius < len(v))]
    if len(f) == 0:
        raise MetricsError(f"speed_profile: no frame at least {radius} frames from the ends")
    rows = v[f[:, None] + np.arange(-radius, radius + 1)[None]]
    p = rows.mean(axis=0)
    return p / max(float(p.mean()), 1e-12)
