"""Dance metrics that match the field's reference code (SPEC section 6, paper section 3.2).

What is measured, on joints (T, 24, 3) in metres, y-up, at 60 fps:

- **FID_k / FID_g**: Fréchet distance between generated and ground-truth dances in the space
  of *kinetic* features (72 = 24 joints x {horizontal speed², vertical speed², acceleration})
  and *geometric* features (32 Müller-style booleans averaged over frames).
- **Dist_k / Dist_g**: diversity, the mean pairwise Euclidean distance between the generated
  dances' features.
- **BAS**: Beat Align Score (paper eq. 7), how close each music beat is to a motion beat
  (a local minimum of the mean joint speed), with a chance baseline from random beats.
- **PFC**: EDGE's physical foot contact score (foot skating weighted by root acceleration).

The default variants agree (to 1e-6 relative, ``tests/test_metrics.py``) with the published
code, so numbers are comparable with published tables:

- kinetic and geometric features: google/aistplusplus_api ``aist_plusplus/features/`` (the
  same code ships with Bailando, ``utils/features/``), including its known slips, which are
  kept by default and fixed with ``corrected=True``;
- FID, diversity, normalisation and BAS: lisiyao21/Bailando ``utils/metrics_new.py`` and
  ``utils/beat_align_score.py``;
- PFC: Stanford-TML/EDGE ``eval/eval_pfc.py`` (z-up there; y-up here).

Inputs that are not 60 fps are resampled to 60 fps first (linear interpolation, see
:func:`rdkit_dance.motion.resample_joints`): every window, threshold and sigma of the
references is in 60 fps frames. Only numpy and scipy are used. See ``docs/metrics.md``.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .motion import Dance, MotionError, resample_joints, validate_joints
from .skeleton import FPS, JOINT_NAMES, NUM_JOINTS
from .errors import MetricsError, MetricsWarning

__all__ = ["kinetic_features", "geometric_features", "fid", "diversity", "normalize",
           "motion_beats", "beat_align_score", "beat_align_chance", "pfc", "evaluate",
           "format_table", "MetricsError", "MetricsWarning", "KINETIC_DIM", "GEOMETRIC_DIM"]

KINETIC_DIM = 3 * NUM_JOINTS  # 72
GEOMETRIC_DIM = 32


_J = {name: i for i, name in enumerate(JOINT_NAMES)}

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
def _prepare(joints: Any, fps: float = FPS, name: str = "joints",
             min_frames: int = 3) -> np.ndarray:
    """Validated float64 joints (T, 24, 3) at 60 fps; a :class:`Dance` brings its own fps."""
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
    p = _prepare(joints, fps, min_frames=3)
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
    p = _prepare(joints, fps, min_frames=2)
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
        return special[j] if j in special else cur[:, _J[j]]

    def q(j: str) -> np.ndarray:
        return prev[:, _J[j]]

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


# -- FID and diversity ---------------------------------------------------------------------------
def _feature_matrix(feats: Any, name: str, min_rows: int = 2) -> np.ndarray:
    try:
        arr = np.asarray(feats, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MetricsError(f"{name}: not a numeric array ({exc})") from None
    if arr.ndim != 2:
        raise MetricsError(f"{name}: expected (N, D) features, got shape {arr.shape}")
    if len(arr) < min_rows:
        raise MetricsError(f"{name}: {len(arr)} sequence(s), need at least {min_rows} "
                           "(a covariance / a pairwise distance needs two)")
    if not np.all(np.isfinite(arr)):
        raise MetricsError(f"{name}: features contain NaN/inf")
    return arr


def normalize(feats: np.ndarray, ref_feats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalise both sets by the mean and (population) std of ``ref_feats``, + 1e-10 on the
    std, as Bailando's ``normalize(gt, pred)``.

    Returns
    -------
    (feats_normalised, ref_normalised) : tuple of np.ndarray, shapes as given
    """
    import warnings
    ref = np.asarray(ref_feats, dtype=np.float64)
    mean, std = ref.mean(axis=0), ref.std(axis=0)
    feats = np.asarray(feats, dtype=np.float64)
    # Features constant over the ground truth get divided by 1e-10 (as in Bailando): harmless
    # where the generated dances have the same value, dominant wherever they differ.
    constant = std < 1e-12
    blown = np.flatnonzero(constant & np.any(np.abs(feats - mean) > 1e-12, axis=0))
    if len(blown):
        warnings.warn(f"{len(blown)} of {ref.shape[1]} features are constant over the "
                      f"ground truth but not over the dances compared (indices "
                      f"{blown[:8].tolist()}{' ...' if len(blown) > 8 else ''}); like "
                      "Bailando they are divided by 1e-10, so they dominate FID and Dist. Use "
                      "more or more varied ground-truth dances.", MetricsWarning, stacklevel=3)
    return ((feats - mean) / (std + 1e-10),
            (ref - mean) / (std + 1e-10))


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Fréchet distance between Gaussians fitted to the rows of ``a`` and ``b`` (no
    normalisation): ``|mu_a - mu_b|² + tr(S_a + S_b - 2 sqrtm(S_a S_b))``, real part.

    Covariances are unbiased (``np.cov``). If the matrix square root is not finite, 1e-5 is
    added to both diagonals and it is retried, as in Bailando's ``calc_fid``.
    """
    import warnings

    from scipy import linalg
    a = _feature_matrix(a, "a")
    b = _feature_matrix(b, "b")
    if a.shape[1] != b.shape[1]:
        raise MetricsError(f"feature sizes differ: {a.shape[1]} vs {b.shape[1]}")
    mu1, mu2 = a.mean(axis=0), b.mean(axis=0)
    s1, s2 = np.atleast_2d(np.cov(a, rowvar=False)), np.atleast_2d(np.cov(b, rowvar=False))
    with warnings.catch_warnings():
        # Fewer sequences than dimensions makes S_a S_b singular, which is the usual case
        # here (SPEC section 6, see fid); scipy's "singular matrix" warning says nothing new.
        warnings.simplefilter("ignore", linalg.LinAlgWarning)
        covmean = linalg.sqrtm(s1 @ s2)
        if not np.all(np.isfinite(covmean)):
            offset = np.eye(len(s1)) * 1e-5
            covmean = linalg.sqrtm((s1 + offset) @ (s2 + offset))
    diff = mu1 - mu2
    return float(diff @ diff + np.trace(s1) + np.trace(s2) - 2.0 * np.trace(covmean).real)


def fid(pred_feats: Any, gt_feats: Any) -> float:
    """FID between generated and ground-truth feature sets (FID_k on kinetic, FID_g on
    geometric features), as Bailando's ``quantized_metrics``.

    Both sets are normalised by the ground truth's mean and std (:func:`normalize`), then
    :func:`frechet_distance` is taken.

    Parameters
    ----------
    pred_feats : array-like [shape=(N, D)]
        Features of N >= 2 generated dances.
    gt_feats : array-like [shape=(M, D)]
        Features of M >= 2 ground-truth dances.

    Returns
    -------
    float
        Dimensionless (features are in GT-std units). 0 for identical sets.

    Notes
    -----
    With fewer sequences than dimensions (72 or 32) the covariances are rank-deficient. The
    distance is still defined and this is how published AIST++ tables are made (40 test
    dances), but it is noisy: compare numbers computed on the same number of dances.
    """
    pred = _feature_matrix(pred_feats, "pred_feats")
    gt = _feature_matrix(gt_feats, "gt_feats")
    if pred.shape[1] != gt.shape[1]:
        raise MetricsError(f"pred_feats has {pred.shape[1]} features, gt_feats {gt.shape[1]}")
    pred_n, gt_n = normalize(pred, gt)
    return frechet_distance(pred_n, gt_n)


def diversity(feats: Any, ref_feats: Any | None = None) -> float:
    """Mean pairwise Euclidean distance between the rows of ``feats`` (Dist_k / Dist_g).

    Parameters
    ----------
    feats : array-like [shape=(N, D)]
        Features of N >= 2 dances.
    ref_feats : array-like [shape=(M, D)], optional
        If given, ``feats`` are first normalised by the mean and std of ``ref_feats`` (the
        ground truth), which is how Bailando reports Dist_k and Dist_g. If ``None`` the
        features are used as they are.

    Returns
    -------
    float
        Mean over all N(N-1)/2 pairs (Bailando's ``calculate_avg_distance``; its
        ``calc_diversity`` over ordered pairs gives the same number).
    """
    from scipy.spatial.distance import pdist
    x = _feature_matrix(feats, "feats")
    if ref_feats is not None:
        ref = _feature_matrix(ref_feats, "ref_feats", min_rows=1)
        if ref.shape[1] != x.shape[1]:
            raise MetricsError(f"feats has {x.shape[1]} features, ref_feats {ref.shape[1]}")
        x, _ = normalize(x, ref)
    return float(pdist(x, "euclidean").mean())


# -- beats -----------------------------------------------------------------------------------------
def motion_beats(joints: Any, fps: float = FPS, smooth: float = 5.0) -> np.ndarray:
    """Motion beats: strict local minima of the mean joint speed, smoothed (Bailando
    ``calc_db``).

    The speed at index t is the mean over joints of |p[t+1] - p[t]| (metres per frame),
    t = 0..T-2; it is smoothed with a Gaussian of ``smooth`` frames (``scipy.ndimage``,
    reflect mode) and its local minima (``scipy.signal.argrelextrema``, ``np.less``) are the
    beats.

    Returns
    -------
    np.ndarray [shape=(B,)], int64
        Frame indices (60 fps) of motion beats, increasing; empty for a still pose.
    """
    from scipy.ndimage import gaussian_filter1d
    from scipy.signal import argrelextrema
    p = _prepare(joints, fps, min_frames=2)
    speed = np.linalg.norm(p[1:] - p[:-1], axis=2).mean(axis=1)
    speed = gaussian_filter1d(speed, smooth)
    return argrelextrema(speed, np.less)[0].astype(np.int64)


def _music_beats(music_beat_frames: Any, n_speed: int, fps: float, name: str) -> np.ndarray:
    if music_beat_frames is None:
        raise MetricsError(f"{name}: no music beats given (and the dance has no beat_frames)")
    beats = np.asarray(music_beat_frames, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(beats)):
        raise MetricsError(f"{name}: music beat frames contain NaN/inf")
    if np.any(beats < 0):
        raise MetricsError(f"{name}: negative music beat frame {beats.min():g}")
    if abs(fps - FPS) > 1e-9:
        beats = beats * (FPS / fps)
    beats = np.round(beats).astype(np.int64)
    # The reference truncates the beat track to the length of the speed curve (T-1 frames).
    beats = beats[beats < n_speed]
    if len(beats) == 0:
        raise MetricsError(f"{name}: no music beat falls inside the dance "
                           f"({n_speed + 1} frames at {FPS} fps)")
    return beats


def _ba(music: np.ndarray, dance: np.ndarray, sigma: float) -> float:
    if len(dance) == 0:
        return 0.0  # no motion beat: nothing aligns (the reference would fail on np.min([]))
    d2 = ((dance[None, :] - music[:, None]) ** 2).min(axis=1)
    return float(np.exp(-d2 / (2.0 * sigma ** 2)).mean())


def beat_align_score(joints: Any, music_beat_frames: Any = None, fps: float = FPS,
                     sigma: float = 3.0) -> float:
    """Beat Align Score (paper eq. 7, Bailando ``BA``): for each music beat,
    ``exp(-d² / (2 sigma²))`` with d the distance in frames to the nearest motion beat,
    averaged over music beats.

    Parameters
    ----------
    joints : np.ndarray [shape=(T, 24, 3)] or Dance
        The dance; a Dance without explicit beats uses its ``beat_frames``.
    music_beat_frames : array-like of int, optional
        Music beats as motion frames at ``fps``. Beats at or after frame T-1 are dropped, as
        the reference does; at least one must remain.
    fps : float
        Frame rate of ``joints`` and of the beat frames (resampled to 60).
    sigma : float
        Tolerance in 60 fps frames (3, as the reference).

    Returns
    -------
    float in [0, 1]
        1 when every music beat sits on a motion beat; 0 if the dance has no motion beat.

    Notes
    -----
    BAS rewards any dance with many speed minima; random beats often score as high as the
    true ones (SPEC section 6). Report :func:`beat_align_chance` beside it.
    """
    name = "joints"
    if isinstance(joints, Dance):
        name = joints.name or name
        if music_beat_frames is None:
            music_beat_frames = joints.beat_frames
        fps = joints.fps
    p = _prepare(joints, fps, min_frames=2, name=name)
    music = _music_beats(music_beat_frames, len(p) - 1, fps, name)
    return _ba(music, motion_beats(p), sigma)


def beat_align_chance(joints: Any, music_beats: Any = None, n_trials: int = 100,
                      seed: int = 0, fps: float = FPS, sigma: float = 3.0) -> float:
    """Chance level of :func:`beat_align_score` for this dance: the mean score against
    ``n_trials`` sets of random beat frames.

    Each trial draws as many beats as the music has (inside the dance) uniformly at random
    among frames 0..T-2, without repeats. Same seed, same number.

    Parameters
    ----------
    joints : np.ndarray [shape=(T, 24, 3)] or Dance
    music_beats : int or array-like of int, optional
        A beat count, or the music beat frames (only their count inside the dance is used).
        ``None`` with a Dance uses its ``beat_frames``.
    n_trials : int
        Random beat sets averaged over (>= 1).
    seed : int
    fps, sigma : float
        As :func:`beat_align_score`.

    Returns
    -------
    float in [0, 1]
    """
    name = "joints"
    if isinstance(joints, Dance):
        name = joints.name or name
        if music_beats is None:
            music_beats = joints.beat_frames
        fps = joints.fps
    if int(n_trials) < 1:
        raise MetricsError(f"n_trials must be at least 1, got {n_trials}")
    p = _prepare(joints, fps, min_frames=2, name=name)
    n_speed = len(p) - 1
    if np.ndim(music_beats) == 0 and music_beats is not None:
        k = int(music_beats)
        if k < 1:
            raise MetricsError(f"{name}: need at least one music beat, got {k}")
    else:
        k = len(_music_beats(music_beats, n_speed, fps, name))
    dance = motion_beats(p)
    rng = np.random.default_rng(seed)
    scores = [_ba(np.sort(rng.choice(n_speed, size=k, replace=k > n_speed)), dance, sigma)
              for _ in range(int(n_trials))]
    return float(np.mean(scores))


# -- physical foot contact -----------------------------------------------------------------------
_FEET = [_J["lankle"], _J["ltoes"], _J["rankle"], _J["rtoes"]]


def pfc(joints: Any, fps: float = FPS, score_fps: float | None = 30.0) -> float:
    """Physical Foot Contact score (EDGE ``calc_physical_score``); lower is more plausible.

    Per frame: ``min(|v| left ankle, left toes) * min(|v| right ankle, right toes) * a_root``,
    with v the horizontal (x, z) foot displacement per frame and ``a_root`` the root
    acceleration magnitude (its upward part clamped at >= 0, so free fall and lifts are not
    penalised) divided by its maximum over the dance. The mean over frames, times 10000.

    Parameters
    ----------
    joints : np.ndarray [shape=(T, 24, 3)] or Dance
        Metres, y-up (EDGE is z-up; the axes are adapted).
    fps : float
        Frame rate of ``joints`` (resampled to 60 fps like every metric here).
    score_fps : float or None
        Rate at which the score is taken. EDGE's motions are 30 fps and foot displacements
        are per frame, so the default 30 takes every second 60 fps frame and gives numbers on
        EDGE's scale; ``None`` scores the 60 fps frames (about 4x smaller).

    Returns
    -------
    float >= 0
        0 also when the root never accelerates (peak below 1e-6 m/s²; EDGE would divide by
        zero or by rounding noise).
    """
    p = _prepare(joints, fps, min_frames=3)
    if score_fps is not None:
        p = resample_joints(p, FPS, score_fps)
        if len(p) < 3:
            raise MotionError(f"joints: {len(p)} frames at {score_fps:g} fps, need at least 3")
    dt = 1.0 / (score_fps or FPS)
    root_v = (p[1:, 0] - p[:-1, 0]) / dt
    root_a = (root_v[1:] - root_v[:-1]) / dt
    root_a[:, 1] = np.maximum(root_a[:, 1], 0.0)  # y is up here
    root_a = np.linalg.norm(root_a, axis=-1)
    # A root that never accelerates (within float rounding, here 1e-6 m/s²) gives 0: EDGE
    # would divide by zero, or normalise rounding noise up to 1.
    if root_a.max() < 1e-6:
        return 0.0
    root_a = root_a / root_a.max()
    feet = p[:, _FEET][:, :, [0, 2]]
    foot_v = np.linalg.norm(feet[2:] - feet[1:-1], axis=-1)  # (T-2, 4), metres per frame
    left = np.minimum(foot_v[:, 0], foot_v[:, 1])
    right = np.minimum(foot_v[:, 2], foot_v[:, 3])
    return float((left * right * root_a).mean() * 10000.0)


# -- everything at once ----------------------------------------------------------------------------
def _as_dances(items: Sequence[Any], what: str) -> list[Dance]:
    if isinstance(items, (Dance, np.ndarray)):
        raise MetricsError(f"{what}: expected a list of dances, got a single "
                           f"{type(items).__name__}")
    out = []
    for k, item in enumerate(items):
        if isinstance(item, Dance):
            d = item
        else:
            d = Dance(joints=validate_joints(item, num_joints=NUM_JOINTS, name=f"{what}[{k}]"),
                      name=f"{what}[{k}]")
        if d.num_joints != NUM_JOINTS:
            raise MotionError(f"{d.name or f'{what}[{k}]'}: expected {NUM_JOINTS} joints, "
                              f"got {d.num_joints}")
        out.append(d.resample(FPS) if abs(d.fps - FPS) > 1e-9 else d)
    if len(out) < 2:
        raise MetricsError(f"{what}: {len(out)} dance(s); FID and diversity need at least 2 "
                           "(published AIST++ tables use the 40 test dances)")
    return out


def _bas_pair(dances: list[Dance], beats: Sequence[Any] | None, n_trials: int,
              seed: int) -> tuple[float | None, float | None]:
    scores, chance = [], []
    for k, d in enumerate(dances):
        b = beats[k] if beats is not None else d.beat_frames
        if b is None:
            continue
        scores.append(beat_align_score(d, b))
        chance.append(beat_align_chance(d, b, n_trials=n_trials, seed=seed + k))
    if not scores:
        return None, None
    return float(np.mean(scores)), float(np.mean(chance))


def evaluate(pred_dances: Sequence[Any], gt_dances: Sequence[Any],
             music_beats: Sequence[Any] | None = None, corrected: bool = False,
             n_trials: int = 100, seed: int = 0) -> dict[str, Any]:
    """All metrics of SPEC section 6 for a set of generated dances against ground truth.

    Parameters
    ----------
    pred_dances, gt_dances : sequences of Dance or np.ndarray [shape=(T, 24, 3)]
        At least 2 each (arrays are taken as 60 fps; Dances at other rates are resampled).
    music_beats : sequence of array-like of int, optional
        Music beat frames (60 fps) for each generated dance, in order. ``None`` uses each
        Dance's ``beat_frames``; dances without beats are left out of BAS.
    corrected : bool
        Use the corrected kinetic and geometric features instead of the reference ones.
    n_trials, seed : int
        For the chance baseline (:func:`beat_align_chance`).

    Returns
    -------
    dict
        ``FID_k, FID_g, Dist_k, Dist_g, BAS, BAS_chance, PFC`` for the generated dances (BAS
        and BAS_chance ``None`` without beats), ``n_pred``, ``n_gt``, ``corrected`` and ``gt``:
        the same diversity, BAS and PFC figures for the ground truth (Dist over GT-normalised
        GT features), as published tables show a ground-truth row.
    """
    pred = _as_dances(pred_dances, "pred_dances")
    gt = _as_dances(gt_dances, "gt_dances")
    if music_beats is not None and len(music_beats) != len(pred):
        raise MetricsError(f"music_beats has {len(music_beats)} entries for {len(pred)} "
                           "generated dances")
    kp = np.stack([kinetic_features(d, corrected=corrected) for d in pred])
    kg = np.stack([kinetic_features(d, corrected=corrected) for d in gt])
    gp = np.stack([geometric_features(d, corrected=corrected) for d in pred])
    gg = np.stack([geometric_features(d, corrected=corrected) for d in gt])
    bas, bas_chance = _bas_pair(pred, music_beats, n_trials, seed)
    gt_bas, gt_chance = _bas_pair(gt, None, n_trials, seed)
    return {
        "FID_k": fid(kp, kg), "FID_g": fid(gp, gg),
        "Dist_k": diversity(kp, kg), "Dist_g": diversity(gp, gg),
        "BAS": bas, "BAS_chance": bas_chance,
        "PFC": float(np.mean([pfc(d) for d in pred])),
        "n_pred": len(pred), "n_gt": len(gt), "corrected": bool(corrected),
        "gt": {"Dist_k": diversity(kg, kg), "Dist_g": diversity(gg, gg),
               "BAS": gt_bas, "BAS_chance": gt_chance,
               "PFC": float(np.mean([pfc(d) for d in gt]))},
    }


_COLUMNS = ("FID_k", "FID_g", "Dist_k", "Dist_g", "BAS", "BAS_chance", "PFC")


def format_table(result: dict[str, Any]) -> str:
    """The result of :func:`evaluate` as an aligned text table (rows: generated, ground truth)."""
    def cell(v: Any, col: str) -> str:
        if v is None:
            return "-"
        if abs(v) >= 1e6:
            return f"{v:.3g}"
        return f"{v:.3f}" if col.startswith("BAS") else f"{v:.2f}"

    rows = [("pred", result), ("gt", result.get("gt", {}))]
    cells = [[cell(r.get(c), c) for c in _COLUMNS] for _, r in rows]
    widths = [max([len(c), 8] + [len(row[k]) for row in cells]) for k, c in enumerate(_COLUMNS)]
    name_w = max(len(label) for label, _ in rows)
    lines = [" " * name_w + "  " + "  ".join(c.rjust(w) for c, w in zip(_COLUMNS, widths))]
    for (label, _), row in zip(rows, cells):
        lines.append(label.ljust(name_w) + "  " + "  ".join(x.rjust(w)
                                                            for x, w in zip(row, widths)))
    lines.append(f"({result['n_pred']} generated, {result['n_gt']} ground-truth dances; "
                 f"{'corrected' if result.get('corrected') else 'reference'} features; "
                 "FID/Dist in GT-std units, BAS in [0, 1], PFC x 1e4 at 30 fps)")
    return "\n".join(lines)


# -- command line ----------------------------------------------------------------------------------
def _expand(paths: Sequence[str], what: str, patterns: Sequence[str]) -> list[Path]:
    out: list[Path] = []
    for s in paths:
        p = Path(s)
        if p.is_dir():
            found = sorted(f for pat in patterns for f in p.glob(pat))
            if not found:
                raise FileNotFoundError(f"{what} {p}: no {' / '.join(patterns)} files in it")
            out.extend(found)
        elif p.is_file():
            out.append(p)
        else:
            raise FileNotFoundError(f"{what} {p}: no such file or directory")
    return out


def _load_dances(paths: Sequence[str], what: str) -> list[Dance]:
    from .formats import load_dance
    return [load_dance(f, fps=FPS) for f in _expand(paths, what, ["*.npz"])]


def _beats_from_audio(path: Path) -> np.ndarray:
    """Music beat frames (60 fps) of an audio file, via ``rdkit_dance.audio.load_music``."""
    try:
        from .audio import load_music
    except ImportError:
        raise MetricsError(f"--music {path}: rdkit_dance.audio.load_music is not available; "
                           "use dances with beat_frames instead") from None
    music = load_music(path)
    frames = getattr(music, "beat_frames", None)
    if frames is None and getattr(music, "beat_times", None) is not None:
        frames = np.round(np.asarray(music.beat_times) * FPS)
    if frames is None:
        raise MetricsError(f"--music {path}: the loaded music has no beat_frames/beat_times")
    return np.asarray(frames, dtype=np.int64)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    pred = _load_dances(args.pred, "--pred")
    gt = _load_dances(args.gt, "--gt")
    beats = None
    if args.music:
        music = _expand(args.music, "--music", ["*.wav", "*.mp3", "*.ogg", "*.flac"])
        if len(music) != len(pred):
            raise MetricsError(f"--music: {len(music)} audio files for {len(pred)} generated "
                               "dances (give one per dance, in the same order)")
        beats = [_beats_from_audio(m) for m in music]
    import warnings
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MetricsWarning)
        result = evaluate(pred, gt, music_beats=beats, corrected=args.corrected,
                          n_trials=args.trials, seed=args.seed)
    for w in caught:  # anything but our own warnings is shown as Python would
        if not issubclass(w.category, MetricsWarning):
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    for msg in dict.fromkeys(str(w.message) for w in caught
                             if issubclass(w.category, MetricsWarning)):
        print(f"rdkit-dance evaluate: warning: {msg}", file=sys.stderr)
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(format_table(result))
    return 0


def register_cli(subparsers: Any) -> None:
    """Add ``rdkit-dance evaluate``."""
    p = subparsers.add_parser(
        "evaluate", help="FID_k, FID_g, Dist_k, Dist_g, BAS and PFC of generated dances",
        description="Compare generated dances with ground truth using the AIST++/Bailando "
                    "metrics (SPEC section 6). A directory means all *.npz files in it.")
    p.add_argument("--pred", nargs="+", required=True, metavar="DIR_OR_FILE",
                   help="generated dances (.npz files or directories of them)")
    p.add_argument("--gt", nargs="+", required=True, metavar="DIR_OR_FILE",
                   help="ground-truth dances (.npz files or directories of them)")
    p.add_argument("--music", nargs="+", metavar="DIR_OR_FILE",
                   help="audio, one per generated dance in the same order, for the music "
                        "beats (default: the dances' own beat_frames)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--corrected", action="store_true",
                   help="use the corrected kinetic/geometric features (not comparable with "
                        "published tables)")
    p.add_argument("--trials", type=int, default=100,
                   help="random beat sets for the BAS chance baseline (default 100)")
    p.add_argument("--seed", type=int, default=0, help="seed of the chance baseline")
    p.set_defaults(func=_cmd_evaluate)
