"""Feet on the ground: foot-contact detection, foot locking, and the numbers that show it.

A decoder predicts every joint of every frame on its own, so a foot that should stand still
on the floor drifts by centimetres per frame ("foot skating"), the most visible flaw of
generated dance (EDGE's PFC score measures it). The cleanup here is the classic one of
motion-capture pipelines:

1. **Detect contacts** (:func:`foot_contacts`): a foot is planted where it is low (within
   ``height`` of the floor) and slow (horizontal speed under ``speed``), for at least
   ``min_frames`` frames.
2. **Lock** (:func:`lock_feet`): during each contact the ankle is held at one place (the
   median of where the decoder put it), with a short blend in and out so nothing pops; the
   leg reaches it by two-bone inverse kinematics (hip fixed, thigh and shin lengths kept, the
   knee in the plane the decoder chose), and the foot keeps one direction. Bone lengths do
   not change, so the result stays exactly representable on the SMPL-24 hierarchy (BVH).

:func:`ground_stats` gives the figures the benchmarks report: contact-foot speed, the share of
frames with a foot on the floor, and PFC.

Only numpy (and scipy's ndimage for the run-length filters) is used.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .errors import MotionError
from .motion import validate_joints
from .skeleton import FPS, JOINT_INDEX, REST_POSITIONS

__all__ = ["foot_heights", "foot_contacts", "lock_feet", "ground_feet", "ground_stats", "two_bone_ik",
           "FOOT_HEIGHT", "FOOT_SPEED"]

#: A foot closer than this to the floor (metres) may be planted.
FOOT_HEIGHT = 0.03
#: ... and slower than this horizontally (m/s). A planted foot of real mocap moves under
#: ~0.2 m/s (pivots, weight shifts); a decoder's planted foot slides at up to ~1 m/s, while
#: a swinging foot moves at 1.5-4 m/s (measured on generated dances, docs/animation.md).
FOOT_SPEED = 1.0

_SIDES = ("l", "r")
_LEG = {s: (JOINT_INDEX[f"{s}hip"], JOINT_INDEX[f"{s}knee"], JOINT_INDEX[f"{s}ankle"],
            JOINT_INDEX[f"{s}toes"]) for s in _SIDES}
#: Height of the ankle joint above the sole in the SMPL rest pose (ankle above toes), m.
_ANKLE_H = float(REST_POSITIONS[JOINT_INDEX["lankle"], 1] - REST_POSITIONS[JOINT_INDEX["ltoes"], 1])


def foot_heights(joints: Any) -> np.ndarray:
    """Height of each foot's lowest point above y = 0: min(toes, ankle - ankle height).

    Parameters
    ----------
    joints : array-like [shape=(T, 24, 3)], metres, y-up

    Returns
    -------
    np.ndarray [shape=(T, 2)], metres, columns left and right.
    """
    j = validate_joints(joints, name="joints").astype(np.float64)
    return np.stack([np.minimum(j[:, _LEG[s][3], 1], j[:, _LEG[s][2], 1] - _ANKLE_H)
                     for s in _SIDES], axis=1)


def _foot_speed(j: np.ndarray, fps: float) -> np.ndarray:
    """Horizontal speed (m/s) of each foot's midpoint (ankle, toes), (T, 2); central
    differences, one-sided at the ends."""
    mid = np.stack([0.5 * (j[:, _LEG[s][2]] + j[:, _LEG[s][3]])[:, [0, 2]] for s in _SIDES],
                   axis=1)
    if len(mid) < 2:
        return np.zeros(mid.shape[:2])
    v = np.gradient(mid, axis=0) * fps
    return np.linalg.norm(v, axis=-1)


def foot_contacts(joints: Any, fps: float = FPS, height: float = FOOT_HEIGHT,
                  speed: float = FOOT_SPEED, min_frames: int = 3) -> np.ndarray:
    """Frames where each foot is planted.

    Parameters
    ----------
    joints : array-like [shape=(T, 24, 3)], metres, y-up, the floor at y = 0
    fps : float
    height : float
        Metres above the floor under which a foot may be planted.
    speed : float
        Horizontal speed (m/s) under which a low foot is planted.
    min_frames : int
        Contacts shorter than this are dropped, gaps shorter than this between two contacts
        of the same foot are closed.

    Returns
    -------
    np.ndarray [shape=(T, 2)], bool, columns left and right.
    """
    from scipy.ndimage import binary_closing, binary_opening

    j = validate_joints(joints, name="joints").astype(np.float64)
    low = foot_heights(j) < height
    slow = _foot_speed(j, fps) < speed
    c = low & slow
    if min_frames > 1 and len(c) >= min_frames:
        st = np.ones(min_frames, bool)
        for k in range(2):
            col = binary_closing(c[:, k], structure=st, border_value=0) | c[:, k]
            c[:, k] = binary_opening(col, structure=st, border_value=0)
    return c


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) runs of True."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def two_bone_ik(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray,
                target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Place knee and ankle so the ankle reaches ``target`` with the same bone lengths.

    The thigh |knee - hip| and shin |ankle - knee| keep their lengths; the knee stays in the
    plane of the hip, the target and the original knee (the bend the decoder chose). A
    target out of reach is pulled onto the leg's reach along the hip->target line.

    Parameters
    ----------
    hip, knee, ankle, target : np.ndarray [shape=(T, 3)]

    Returns
    -------
    knee, ankle : np.ndarray [shape=(T, 3)]
    """
    l1 = np.linalg.norm(knee - hip, axis=-1, keepdims=True)
    l2 = np.linalg.norm(ankle - knee, axis=-1, keepdims=True)
    to = target - hip
    d = np.linalg.norm(to, axis=-1, keepdims=True)
    u = to / np.maximum(d, 1e-9)
    d = np.clip(d, np.abs(l1 - l2) + 1e-6, l1 + l2 - 1e-6)
    x = (l1 ** 2 - l2 ** 2 + d ** 2) / (2 * d)          # knee's distance along the hip->ankle axis
    r = np.sqrt(np.maximum(l1 ** 2 - x ** 2, 0.0))       # and away from it
    pole = (knee - hip) - np.sum((knee - hip) * u, axis=-1, keepdims=True) * u
    pn = np.linalg.norm(pole, axis=-1, keepdims=True)
    # A straight leg has no bend plane: bend forwards-ish (+z) as a default.
    fallback = np.cross(u, np.array([1.0, 0.0, 0.0]))
    pole = np.where(pn > 1e-6, pole / np.maximum(pn, 1e-12),
                    fallback / np.maximum(np.linalg.norm(fallback, axis=-1, keepdims=True), 1e-9))
    new_knee = hip + x * u + r * pole
    new_ankle = hip + d * u
    return new_knee, new_ankle


def lock_feet(joints: Any, fps: float = FPS, contacts: np.ndarray | None = None,
              blend: int = 4, **contact_options: Any) -> np.ndarray:
    """Hold planted feet still (foot locking with two-bone IK).

    Parameters
    ----------
    joints : array-like [shape=(T, 24, 3)], metres, y-up, floor at y = 0
    fps : float
    contacts : np.ndarray [shape=(T, 2)], bool, optional
        Planted frames per foot; default :func:`foot_contacts` with ``contact_options``.
    blend : int
        Frames over which the lock fades in before and out after a contact.

    Returns
    -------
    np.ndarray [shape=(T, 24, 3)], float32. Only hips-down leg joints (knee, ankle, toes)
    change; every bone keeps its length.
    """
    j = validate_joints(joints, name="joints").astype(np.float64)
    if contacts is None:
        contacts = foot_contacts(j, fps, **contact_options)
    contacts = np.asarray(contacts, dtype=bool)
    if contacts.shape != (len(j), 2):
        raise MotionError(f"contacts: expected shape ({len(j)}, 2), got {contacts.shape}")
    out = j.copy()
    n = len(j)
    heights = foot_heights(j)
    for k, s in enumerate(_SIDES):
        hip, knee, ankle, toes = _LEG[s]
        target = j[:, ankle].copy()
        foot = j[:, toes] - j[:, ankle]          # the foot's direction, per frame
        foot_len = np.linalg.norm(foot, axis=-1, keepdims=True)
        foot_target = foot.copy()
        weight = np.zeros(n)
        for a, b in _segments(contacts[:, k]):
            locked = np.median(j[a:b, ankle], axis=0)
            locked[1] -= float(np.median(heights[a:b, k]))  # sole on the floor
            # A planted foot does not turn either: hold its direction (the median one).
            f_locked = np.median(foot[a:b], axis=0)
            f_locked /= max(float(np.linalg.norm(f_locked)), 1e-9)
            lo, hi = max(0, a - blend), min(n, b + blend)
            w = np.ones(hi - lo)
            ramp_in = np.arange(lo, a)
            w[: a - lo] = (ramp_in - (a - blend - 1)) / (blend + 1)
            ramp_out = np.arange(b, hi)
            w[b - lo:] = ((b + blend) - ramp_out) / (blend + 1)
            # Where two contacts' ramps overlap, the stronger lock wins.
            better = w > weight[lo:hi]
            idx = np.arange(lo, hi)[better]
            wb = w[better, None]
            target[idx] = wb * locked + (1 - wb) * j[idx, ankle]
            fd = wb * f_locked * foot_len[idx] + (1 - wb) * foot[idx]
            foot_target[idx] = fd / np.maximum(np.linalg.norm(fd, axis=-1, keepdims=True),
                                               1e-9) * foot_len[idx]
            weight[lo:hi] = np.maximum(weight[lo:hi], w)
        moved = weight > 0
        if not moved.any():
            continue
        new_knee, new_ankle = two_bone_ik(j[moved, hip], j[moved, knee], j[moved, ankle],
                                          target[moved])
        out[moved, knee] = new_knee
        out[moved, toes] = new_ankle + foot_target[moved]
        out[moved, ankle] = new_ankle
    return out.astype(np.float32)


def ground_feet(joints: Any, max_float: float = 0.1, sigma: float = 2.0) -> np.ndarray:
    """Put the lower foot on the floor on every frame that is not a jump.

    A decoder's vertical root speed integrates to small floats and sinks (a few centimetres,
    changing within a beat) that :func:`rdkit_dance.motion.feet_on_floor`'s slow floor
    estimate leaves in. Here the lower foot's height ``h(t)`` is removed wherever it is under
    ``max_float`` metres; where both feet are higher than that (a jump) the correction is
    interpolated between the jump's take-off and landing, so the jump keeps its shape. The
    correction is smoothed by a Gaussian of ``sigma`` frames, then no joint is left below
    y = 0.

    Returns
    -------
    np.ndarray [shape=(T, 24, 3)], float32
    """
    from scipy.ndimage import gaussian_filter1d

    j = validate_joints(joints, name="joints").astype(np.float64)
    h = foot_heights(j).min(axis=1)
    c = h.copy()
    air = h >= max_float
    if air.all():
        return j.astype(np.float32)
    if air.any():
        t = np.arange(len(h))
        c[air] = np.interp(t[air], t[~air], h[~air])
    if sigma > 0 and len(c) > 1:
        c = gaussian_filter1d(c, sigma, mode="nearest")
    j[..., 1] -= c[:, None]
    low = foot_heights(j).min(axis=1)
    j[..., 1] -= np.minimum(low, 0.0)[:, None]   # nothing under the floor
    return j.astype(np.float32)


def ground_stats(joints: Any, fps: float = FPS, height: float = FOOT_HEIGHT) -> dict[str, float]:
    """How grounded a dance is: the figures the benchmarks and lessons report.

    Returns
    -------
    dict
        ``contact_speed``: mean horizontal speed (m/s) of the lower foot on frames where it is
        within ``height`` of the floor (0 for a still dancer, high for skating);
        ``grounded``: share of frames with the lower foot within ``height`` of the floor;
        ``pfc``: :func:`rdkit_dance.metrics.pfc`.
    """
    from .metrics import pfc

    j = validate_joints(joints, name="joints", min_frames=3).astype(np.float64)
    h = foot_heights(j)
    v = _foot_speed(j, fps)
    lower = np.argmin(h, axis=1)
    rows = np.arange(len(j))
    on = h[rows, lower] < height
    return {"contact_speed": float(v[rows, lower][on].mean()) if on.any() else 0.0,
            "grounded": float(on.mean()), "pfc": float(pfc(j, fps=fps))}
