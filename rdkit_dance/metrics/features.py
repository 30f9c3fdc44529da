"""Per-dance features: the 72 kinetic and 32 geometric numbers FID and Dist compare.

Both follow google/aistplusplus_api ``aist_plusplus/features/`` (the same code ships with
Bailando, ``utils/features/``), including its known slips, kept by default and fixed with
``corrected=True`` (``docs/metrics.md``, "Known quirks"). Joints are (T, 24, 3) in metres,
y-up; other frame rates are resampled to 60 fps first (:func:`prepare_joints`), because every
window and threshold of the reference is in 60 fps frames.

Here: :func:`prepare_joints` (the input check every metric shares), :func:`kinetic_features`,
:func:`geometric_features` and their constants. Not here: the scores over feature sets and
beats (:mod:`rdkit_dance.metrics.scores`), everything at once (:mod:`.evaluation`).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import MotionError
from ..motion import Dance, resample_joints, validate_joints
from ..skeleton import FPS, JOINT_INDEX, NUM_JOINTS

__all__ = ["prepare_joints", "kinetic_features", "geometric_features", "KINETIC_DIM",
           "GEOMETRIC_DIM", "HUMERUS", "SHOULDER_WIDTH", "HIP_WIDTH"]

#: Length of :func:`kinetic_features`: 24 joints x {horizontal, vertical speed², acceleration}.
KINETIC_DIM = 3 * NUM_JOINTS  # 72
#: Length of :func:`geometric_features`.
GEOMETRIC_DIM = 32

# Body constants of the geometric features, from the SMPL rest pose as written in the AIST++
# API (``features/manual.py``: lshoulder, lelbow, rshoulder, lhip, rhip rest positions).
# They come out as humerus 0.25684 m, shoulder width 0.39085 m, hip width 0.11925 m.
_REST_LSHOULDER = np.array([1.99113488e-01, 2.36807942e-01, -1.80702247e-02])
_REST_LELBOW = np.array([4.54445392e-01, 2.21158922e-01, -4.10167128e-02])
_REST_RSHOULDER = np.array([-1.91692337e-01, 2.36928746e-01, -1.23055102e-02])
_REST_LHIP = np.array([5.64076714e-02, -3.23069185e-01, 1.09197125e-02])
_REST_RHIP = np.array([-6.24834076e-02, -3.31302464e-01, 1.50412619e-02])
HUMERUS = float(np.linalg.norm(_REST_LSHOULDER - _REST_LELBOW))
SHOULDER_WIDTH = float(np.linalg.norm(_REST_LSHOULDER - _REST_RSHOULDER))
HIP_WIDTH = float(np.linalg.norm(_REST_LHIP - _REST_RHIP))


# -- input handling ------------------------------------------------------------------------------
def prepare_joints(joints: Any, fps: float = FPS, name: str = "joints",
                   min_frames: int = 3) -> np.ndarray:
    """The joints every metric works on: validated, float64, at 60 fps.

    Parameters
    ----------
    joints : np.ndarray [shape=(T, 24, 3)] or Dance
        Metres; a Dance brings its own fps and name.
    fps : float
        Frame rate of a bare array; other than 60 is resampled to 60 fps (linear).
    name : str
        What error messages call the input.
    min_frames : int
        Fewest frames (at 60 fps) the caller needs.

    Returns
    -------
    np.ndarray [shape=(T', 24, 3)], float64
        T' = T at 60 fps; float64 input keeps its precision.

    Raises
    ------
    MotionError
        Wrong shape, NaN, a non-positive fps or too few frames.
    """
    if isinstance(joints, Dance):
        name = joints.name or name
        fps, joints = joints.fps, joints.joints
    checked = validate_joints(joints, num_joints=NUM_JOINTS, name=name)
    arr = np.asarray(joints)
    # Keep the caller's float64 precision (validate_joints returns float32).
    arr = (arr.astype(np.float64).reshape(checked.shape) if arr.dtype == np.float64
           else checked.astype(np.float64))
    if not (np.isfinite(fps) and fps > 0):
        raise MotionError(f"{name}: fps must be positive, got {fps}")
    if abs(fps - FPS) > 1e-9:
        arr = resample_joints(arr, fps, FPS)
    if len(arr) < min_frames:
        raise MotionError(f"{name}: {len(arr)} frames at {FPS} fps, need at least {min_frames}")
    return arr


def _windowed_sum(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Sums of ``x[lo[i]:hi[i]+1]`` along axis 0 (inclusive ranges, all non-empty).

    Done as a sum of at most five shifted slices rather than a cumulative sum, so rounding
    stays that of a direct five-term sum (the reference adds term by term).
    """
    out = np.zeros((len(lo),) + x.shape[1:])
    width = int((hi - lo).max()) + 1
    for s in range(width):
        idx = lo + s
        ok = idx <= hi
        out[ok] += x[idx[ok]]
    return out


# -- kinetic features ----------------------------------------------------------------------------
def kinetic_features(joints: Any, fps: float = FPS, corrected: bool = False,
                     zero_start: bool = True) -> np.ndarray:
    """Kinetic features of one dance: per joint, mean squared horizontal and vertical speed and
    mean acceleration magnitude (AIST++ API ``extract_kinetic_features``).

    For every frame i = 1..T-1 the velocity is the mean frame difference over the window
    i-2..i+2 (clipped to the sequence) divided by 1/60 s; the acceleration is the window mean
    of second differences over 1/60² s. Features are averaged over the T-1 frames.

    Parameters
    ----------
    joints : np.ndarray [shape=(T, 24, 3)] or Dance
        Joint positions, metres, y-up; T >= 3.
    fps : float
        Frame rate of ``joints``; other than 60 is resampled to 60 fps (a Dance uses its own).
    corrected : bool
        ``False`` (default) reproduces the reference's operator-precedence slip in the
        acceleration term, ``v1 = p[k] - p[k-1] / dt`` (Bailando #46, mint #62), which makes
        that term depend on absolute position; ``True`` uses ``v1 = (p[k] - p[k-1]) / dt``.
    zero_start : bool
        Subtract the root position of the first frame from every frame first, as Bailando's
        evaluation (``calc_and_save_feats``) does before extracting features. Only the
        uncorrected acceleration term depends on it.

    Returns
    -------
    np.ndarray [shape=(72,)], float64
        ``[h_0, v_0, a_0, h_1, v_1, a_1, ...]`` in joint order: h, v in m²/s², a in m/s²
        (with the reference slip, a is not a physical acceleration).
    """
    p = prepare_joints(joints, fps, min_frames=3)
    if zero_start:
        p = p - p[:1, :1]
    T = len(p)
    dt = 1.0 / FPS
    i = np.arange(1, T)  # frames the reference averages over

    # Velocity windows: frame differences d_k = p[k] - p[k-1], k in [i-2, i+2] ∩ [1, T-1].
    d = np.zeros_like(p)
    d[1:] = p[1:] - p[:-1]
    lo, hi = np.maximum(i - 2, 1), np.minimum(i + 2, T - 1)
    vel = _windowed_sum(d, lo, hi) / ((hi - lo + 1) * dt)[:, None, None]
    horizontal = (vel[..., 0] ** 2 + vel[..., 2] ** 2).mean(axis=0)  # y is up
    vertical = (vel[..., 1] ** 2).mean(axis=0)

    # Acceleration windows: k in [i-2, i+2] ∩ [1, T-2].
    v2 = (p[2:] - p[1:-1]) / dt                              # k = 1..T-2
    v1 = (p[1:-1] - p[:-2]) / dt if corrected else p[1:-1] - p[:-2] / dt
    acc = np.zeros_like(p)
    acc[1:-1] = (v2 - v1) / dt
    lo, hi = np.maximum(i - 2, 1), np.minimum(i + 2, T - 2)
    acc_mean = _windowed_sum(acc, lo, hi) / (hi - lo + 1)[:, None, None]
    energy = np.linalg.norm(acc_mean, axis=-1).mean(axis=0)

    return np.stack([horizontal, vertical, energy], axis=1).reshape(-1)


# -- geometric features --------------------------------------------------------------------------
def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def _norm(a: np.ndarray) -> np.ndarray:
    return np.sqrt(_dot(a, a))


def geometric_features(joints: Any, fps: float = FPS, corrected: bool = False) -> np.ndarray:
    """The 32 geometric (Müller-style) features of one dance, each the fraction of frames
    1..T-1 where a boolean relation holds (AIST++ API ``extract_manual_features``, used by
    Bailando as ``manual_new``).

    Thresholds are in units of the SMPL rest humerus (0.25684 m), shoulder width (0.39085 m)
    and hip width (0.11925 m); velocity relations use one-frame differences.

    Parameters
    ----------
    joints : np.ndarray [shape=(T, 24, 3)] or Dance
        Joint positions, metres, y-up; T >= 2.
    fps : float
        Frame rate of ``joints``; other than 60 is resampled to 60 fps.
    corrected : bool
        ``False`` (default) divides one-frame displacements by the reference's 1/120 s, so
        its velocity thresholds act as if the motion were twice as fast as the 60 fps data;
        ``True`` divides by the true 1/60 s.

    Returns
    -------
    np.ndarray [shape=(32,)], float64, values in [0, 1]

    Notes
    -----
    Kept as in the reference (documented in ``docs/metrics.md``): the "move" relations use
    the velocity of their *third* joint (the fourth is unused); an angle whose vectors have
    zero length counts as false; a plane distance over a zero-area plane is +inf (true) when
    its numerator is positive.
    """
    p = prepare_joints(joints, fps, min_frames=2)
    tpf = (1.0 / FPS) if corrected else (1.0 / 120.0)
    cur, prev = p[1:], p[:-1]
    n = len(cur)
    hl, sw, hw = HUMERUS, SHOULDER_WIDTH, HIP_WIDTH
    zero = np.zeros((n, 3))
    y_unit = np.tile([0.0, 1.0, 0.0], (n, 1))
    minus_y = -y_unit
    y_min = np.zeros((n, 3))
    y_min[:, 1] = cur[:, :, 1].min(axis=1)  # lowest joint of the frame (the floor)
    special = {"zero": zero, "y_unit": y_unit, "minus_y_unit": minus_y, "y_min": y_min}

    def c(j: str) -> np.ndarray:
        return special[j] if j in special else cur[:, JOINT_INDEX[j]]

    def q(j: str) -> np.ndarray:
        return prev[:, JOINT_INDEX[j]]

    def plane(a, b, cc, pt, thr):  # signed distance of pt from the plane (a, b, cc)
        cross = np.cross(c(cc) - c(a), c(b) - c(a))
        return _dot(cross, c(pt) - c(a)) / _norm(cross) > thr

    def nplane(n1, n2, a, pt, thr):  # distance of pt from the plane through a, normal n2-n1
        normal = c(n2) - c(n1)
        return _dot(normal, c(pt) - c(a)) / _norm(normal) > thr

    def angle(j1, j2, k1, k2, lo, hi):  # angle between j1->j2 and k1->k2 in (lo, hi) degrees
        u, v = c(j2) - c(j1), c(k2) - c(k1)
        deg = np.degrees(np.arccos(_dot(u, v) / (_norm(u) * _norm(v))))
        return (deg > lo) & (deg < hi)

    def move(j1, j2, j3, j4, thr):  # velocity of j3 rel. j1 along j1->j2; j4 is unused, as
        # in the reference, which passes j3 as the moving joint
        vel = (c(j3) - c(j1)) - (q(j3) - q(j1))
        direction = c(j2) - c(j1)
        return _dot(vel, direction) / _norm(direction) / tpf > thr

    def nmove(j1, j2, j3, j4, thr):  # velocity of j4 rel. j1 along the normal of (j1, j2, j3)
        vel = (c(j4) - c(j1)) - (q(j4) - q(j1))
        direction = np.cross(c(j3) - c(j1), c(j2) - c(j1))
        return _dot(vel, direction) / _norm(direction) / tpf > thr

    def fast(j, thr):
        return _norm(c(j) - q(j)) / tpf > thr

    with np.errstate(divide="ignore", invalid="ignore"):
        feats = [
            nmove("neck", "rhip", "lhip", "rwrist", 1.8 * hl),
            nmove("neck", "lhip", "rhip", "lwrist", 1.8 * hl),
            nplane("chest", "neck", "neck", "rwrist", 0.2 * hl),
            nplane("chest", "neck", "neck", "lwrist", 0.2 * hl),
            move("belly", "chest", "chest", "rwrist", 1.8 * hl),  # the reference, so these
            move("belly", "chest", "chest", "lwrist", 1.8 * hl),  # two are the same feature
            angle("relbow", "rshoulder", "relbow", "rwrist", 0, 110),
            angle("lelbow", "lshoulder", "lelbow", "lwrist", 0, 110),
            nplane("lshoulder", "rshoulder", "lwrist", "rwrist", 2.5 * sw),
            move("lwrist", "rwrist", "rwrist", "lwrist", 1.4 * hl),
            move("rwrist", "root", "lwrist", "root", 1.4 * hl),
            move("lwrist", "root", "rwrist", "root", 1.4 * hl),
            fast("rwrist", 2.5 * hl),
            fast("lwrist", 2.5 * hl),
            plane("root", "lhip", "ltoes", "rankle", 0.38 * hl),
            plane("root", "rhip", "rtoes", "lankle", 0.38 * hl),
            nplane("zero", "y_unit", "y_min", "rankle", 1.2 * hl),
            nplane("zero", "y_unit", "y_min", "lankle", 1.2 * hl),
            nplane("lhip", "rhip", "lankle", "rankle", 2.1 * hw),
            angle("rknee", "rhip", "rknee", "rankle", 0, 110),
            angle("lknee", "lhip", "lknee", "lankle", 0, 110),
            fast("rankle", 2.5 * hl),
            fast("lankle", 2.5 * hl),
            angle("neck", "root", "rshoulder", "relbow", 25, 180),
            angle("neck", "root", "lshoulder", "lelbow", 25, 180),
            angle("neck", "root", "rhip", "rknee", 50, 180),
            angle("neck", "root", "lhip", "lknee", 50, 180),
            plane("rankle", "neck", "lankle", "root", 0.5 * hl),
            angle("neck", "root", "zero", "y_unit", 70, 110),
            nplane("zero", "minus_y_unit", "y_min", "rwrist", -1.2 * hl),
            nplane("zero", "minus_y_unit", "y_min", "lwrist", -1.2 * hl),
            fast("root", 2.3 * hl),
        ]
    return np.stack(feats, axis=1).mean(axis=0, dtype=np.float64)
