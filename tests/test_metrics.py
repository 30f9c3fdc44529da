"""Metrics: agreement with the reference code, known answers, properties, bad input, CLI.

The ``_ref_*`` functions below are deliberately literal re-implementations of the published
evaluation code (loops, argument order and known slips kept), transcribed for comparison
only; the library's vectorised code in ``rdkit_dance/metrics/`` must agree with them to
1e-6 relative. Sources:

- google/aistplusplus_api ``aist_plusplus/features/utils.py``, ``features/kinetic.py`` and
  ``features/manual.py`` (identical in lisiyao21/Bailando ``utils/features/``, where the
  geometric file is ``manual_new.py``);
- lisiyao21/Bailando ``utils/metrics_new.py`` (normalize, calc_fid, calc_diversity,
  calculate_avg_distance) and ``utils/beat_align_score.py`` (calc_db, BA);
- Stanford-TML/EDGE ``eval/eval_pfc.py`` (calc_physical_score; z-up there, y-up here).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from rdkit_dance import Dance, MotionError
from rdkit_dance import metrics as M
from rdkit_dance.skeleton import JOINT_NAMES, forward_kinematics

RTOL = 1e-6


# ==== transcribed from google/aistplusplus_api aist_plusplus/features/utils.py + kinetic.py ====
def _ref_avg_velocity_axes(positions, i, joint, window, frame_time, axes):
    count = 0
    acc = np.zeros(3)
    for j in range(-window, window + 1):
        if i + j - 1 < 0 or i + j >= len(positions):
            continue
        acc += positions[i + j][joint] - positions[i + j - 1][joint]
        count += 1
    return np.linalg.norm(np.array([acc[a] for a in axes]) / (count * frame_time))


def _ref_avg_acceleration(positions, i, joint, window, frame_time, fixed=False):
    count = 0
    acc = np.zeros(3)
    for j in range(-window, window + 1):
        if i + j - 1 < 0 or i + j + 1 >= len(positions):
            continue
        v2 = (positions[i + j + 1][joint] - positions[i + j][joint]) / frame_time
        if fixed:  # the fix proposed in Bailando #46 / aistplusplus_api PR #33
            v1 = (positions[i + j][joint] - positions[i + j - 1][joint]) / frame_time
        else:      # the published code: only the second term is divided by frame_time
            v1 = (positions[i + j][joint] - positions[i + j - 1][joint] / frame_time)
        acc += (v2 - v1) / frame_time
        count += 1
    return np.linalg.norm(acc / count)


def _ref_kinetic(positions, fixed=False):
    frame_time, window = 1.0 / 60, 2  # KineticFeatures(frame_time=1/60, up_vec="y", window=2)
    out = []
    for joint in range(positions.shape[1]):
        h = v = e = 0.0
        for i in range(1, len(positions)):
            h += _ref_avg_velocity_axes(positions, i, joint, window, frame_time, [0, 2]) ** 2
        for i in range(1, len(positions)):
            v += _ref_avg_velocity_axes(positions, i, joint, window, frame_time, [1]) ** 2
        for i in range(1, len(positions)):
            e += _ref_avg_acceleration(positions, i, joint, window, frame_time, fixed)
        n = len(positions) - 1.0
        out.extend([h / n, v / n, e / n])
    return np.array(out, dtype=np.float32)


# ==== transcribed from google/aistplusplus_api aist_plusplus/features/manual.py + utils.py ====
_REF_TPF = 1 / 120


def _ref_geometric(positions, tpf=_REF_TPF):
    names = list(JOINT_NAMES)
    hl = np.linalg.norm(np.array([1.99113488e-01, 2.36807942e-01, -1.80702247e-02])
                        - np.array([4.54445392e-01, 2.21158922e-01, -4.10167128e-02]))
    sw = np.linalg.norm(np.array([1.99113488e-01, 2.36807942e-01, -1.80702247e-02])
                        - np.array([-1.91692337e-01, 2.36928746e-01, -1.23055102e-02]))
    hw = np.linalg.norm(np.array([5.64076714e-02, -3.23069185e-01, 1.09197125e-02])
                        - np.array([-6.24834076e-02, -3.31302464e-01, 1.50412619e-02]))
    state = {"frame": 1}

    def pos(j):
        f = state["frame"]
        if j == "y_unit":
            return [0, 1, 0]
        if j == "minus_y_unit":
            return [0, -1, 0]
        if j == "zero":
            return [0, 0, 0]
        if j == "y_min":
            return [0, min([y for (_, y, _) in positions[f]]), 0]
        return positions[f][names.index(j)]

    def prev(j):
        return positions[state["frame"] - 1][names.index(j)]

    def f_move(j1, j2, j3, j4, thr):
        j1p, j2p, j3p = prev(j1), prev(j2), prev(j3)
        a, b, p = pos(j1), pos(j2), pos(j3)  # the reference passes j3 (not j4) as the mover
        vel = np.array(p) - np.array(a) - (np.array(j3p) - np.array(j1p))
        d = np.array(b) - np.array(a)
        return np.dot(vel, d) / np.linalg.norm(d) / tpf > thr

    def f_nmove(j1, j2, j3, j4, thr):
        j1p, j4p = prev(j1), prev(j4)
        a, b, c, p = pos(j1), pos(j2), pos(j3), pos(j4)
        vel = np.array(p) - np.array(a) - (np.array(j4p) - np.array(j1p))
        d = np.cross(np.array(c) - np.array(a), np.array(b) - np.array(a))
        return np.dot(vel, d) / np.linalg.norm(d) / tpf > thr

    def f_plane(j1, j2, j3, j4, thr):
        a, b, c, p = (np.array(pos(j)) for j in (j1, j2, j3, j4))
        cross = np.cross(c - a, b - a)
        return np.dot(cross, p - a) / np.linalg.norm(cross) > thr

    def f_nplane(j1, j2, j3, j4, thr):
        n1, n2, a, p = (np.array(pos(j)) for j in (j1, j2, j3, j4))
        normal = n2 - n1
        return np.dot(normal, p - a) / np.linalg.norm(normal) > thr

    def f_angle(j1, j2, j3, j4, rng):
        a, b, c, d = (np.array(pos(j)) for j in (j1, j2, j3, j4))
        u, v = b - a, d - c
        ang = np.degrees(np.arccos(np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v))))
        return bool(ang > rng[0] and ang < rng[1])

    def f_fast(j, thr):
        return np.linalg.norm(np.array(pos(j)) - np.array(prev(j))) / tpf > thr

    feats = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for _ in range(1, positions.shape[0]):
            feats.append([
                f_nmove("neck", "rhip", "lhip", "rwrist", 1.8 * hl),
                f_nmove("neck", "lhip", "rhip", "lwrist", 1.8 * hl),
                f_nplane("chest", "neck", "neck", "rwrist", 0.2 * hl),
                f_nplane("chest", "neck", "neck", "lwrist", 0.2 * hl),
                f_move("belly", "chest", "chest", "rwrist", 1.8 * hl),
                f_move("belly", "chest", "chest", "lwrist", 1.8 * hl),
                f_angle("relbow", "rshoulder", "relbow", "rwrist", [0, 110]),
                f_angle("lelbow", "lshoulder", "lelbow", "lwrist", [0, 110]),
                f_nplane("lshoulder", "rshoulder", "lwrist", "rwrist", 2.5 * sw),
                f_move("lwrist", "rwrist", "rwrist", "lwrist", 1.4 * hl),
                f_move("rwrist", "root", "lwrist", "root", 1.4 * hl),
                f_move("lwrist", "root", "rwrist", "root", 1.4 * hl),
                f_fast("rwrist", 2.5 * hl),
                f_fast("lwrist", 2.5 * hl),
                f_plane("root", "lhip", "ltoes", "rankle", 0.38 * hl),
                f_plane("root", "rhip", "rtoes", "lankle", 0.38 * hl),
                f_nplane("zero", "y_unit", "y_min", "rankle", 1.2 * hl),
                f_nplane("zero", "y_unit", "y_min", "lankle", 1.2 * hl),
                f_nplane("lhip", "rhip", "lankle", "rankle", 2.1 * hw),
                f_angle("rknee", "rhip", "rknee", "rankle", [0, 110]),
                f_angle("lknee", "lhip", "lknee", "lankle", [0, 110]),
                f_fast("rankle", 2.5 * hl),
                f_fast("lankle", 2.5 * hl),
                f_angle("neck", "root", "rshoulder", "relbow", [25, 180]),
                f_angle("neck", "root", "lshoulder", "lelbow", [25, 180]),
                f_angle("neck", "root", "rhip", "rknee", [50, 180]),
                f_angle("neck", "root", "lhip", "lknee", [50, 180]),
                f_plane("rankle", "neck", "lankle", "root", 0.5 * hl),
                f_angle("neck", "root", "zero", "y_unit", [70, 110]),
                f_nplane("zero", "minus_y_unit", "y_min", "rwrist", -1.2 * hl),
                f_nplane("zero", "minus_y_unit", "y_min", "lwrist", -1.2 * hl),
                f_fast("root", 2.3 * hl),
            ])
            state["frame"] += 1
    return np.array(feats, dtype=np.float32).mean(axis=0)


# ==== transcribed from lisiyao21/Bailando utils/metrics_new.py ====
def _ref_normalize(feat, feat2):
    mean = feat.mean(axis=0)
    std = feat.std(axis=0)
    return (feat - mean) / (std + 1e-10), (feat2 - mean) / (std + 1e-10)


def _ref_calc_fid(kps_gen, kps_gt):
    import warnings

    from scipy import linalg
    mu1, mu2 = np.mean(kps_gen, axis=0), np.mean(kps_gt, axis=0)
    sigma1, sigma2 = np.cov(kps_gen, rowvar=False), np.cov(kps_gt, rowvar=False)
    diff = mu1 - mu2
    with warnings.catch_warnings():  # (the reference prints a message instead)
        warnings.simplefilter("ignore", linalg.LinAlgWarning)
        covmean = linalg.sqrtm(sigma1.dot(sigma2))  # (disp=False: deprecated, scipy >= 1.16)
        if not np.isfinite(covmean).all():
            offset = np.eye(sigma1.shape[0]) * 1e-5
            covmean = linalg.sqrtm((sigma1 + offset).dot(sigma2 + offset))
    if np.iscomplexobj(covmean):
        if not np.allclose(np.diagonal(covmean).imag, 0, atol=1e-3):
            covmean = covmean.real  # (inside the if, as published: may stay complex)
    tr_covmean = np.trace(covmean)
    return diff.dot(diff) + np.trace(sigma1) + np.trace(sigma2) - 2 * tr_covmean


def _ref_quantized_fid_div(pred, gt):
    gt_n, pred_n = _ref_normalize(gt, pred)
    return np.real(_ref_calc_fid(pred_n, gt_n)), _ref_avg_distance(pred_n)


def _ref_calc_diversity(feats):
    n, c = feats.shape
    diff = np.array([feats] * n) - feats.reshape(n, 1, c)
    return np.sqrt(np.sum(diff ** 2, axis=2)).sum() / n / (n - 1)


def _ref_avg_distance(feats):
    n = feats.shape[0]
    dist = 0
    for i in range(n):
        for j in range(i + 1, n):
            dist += np.linalg.norm(feats[i] - feats[j])
    return dist / ((n * n - n) / 2)


# ==== transcribed from lisiyao21/Bailando utils/beat_align_score.py ====
def _ref_calc_db(keypoints):
    from scipy.ndimage import gaussian_filter as G
    from scipy.signal import argrelextrema
    keypoints = np.array(keypoints).reshape(-1, 24, 3)
    kinetic_vel = np.mean(np.sqrt(np.sum((keypoints[1:] - keypoints[:-1]) ** 2, axis=2)), axis=1)
    kinetic_vel = G(kinetic_vel, 5)
    return argrelextrema(kinetic_vel, np.less), len(kinetic_vel)


def _ref_ba(music_beats, motion_beats):
    ba = 0
    for bb in music_beats:
        ba += np.exp(-np.min((motion_beats[0] - bb) ** 2) / 2 / 9)
    return ba / len(music_beats)


def _ref_bas(joints, music_beat_frames):
    dance_beats, length = _ref_calc_db(joints)
    track = np.zeros(max(length, int(np.max(music_beat_frames)) + 1), dtype=bool)
    track[np.asarray(music_beat_frames)] = True
    beats = np.arange(len(track[:length]))[track[:length]]  # get_mb(key, length)
    return _ref_ba(beats, dance_beats)


# ==== transcribed from Stanford-TML/EDGE eval/eval_pfc.py (up_dir 2 -> 1 for y-up) ====
def _ref_pfc(joint3d, up_dir=1, DT=1 / 30):
    flat_dirs = [i for i in range(3) if i != up_dir]
    root_v = (joint3d[1:, 0, :] - joint3d[:-1, 0, :]) / DT
    root_a = (root_v[1:] - root_v[:-1]) / DT
    root_a[:, up_dir] = np.maximum(root_a[:, up_dir], 0)
    root_a = np.linalg.norm(root_a, axis=-1)
    root_a /= root_a.max()
    feet = joint3d[:, [7, 10, 8, 11]]
    foot_v = np.linalg.norm(feet[2:, :, flat_dirs] - feet[1:-1, :, flat_dirs], axis=-1)
    foot_mins = np.zeros((len(foot_v), 2))
    foot_mins[:, 0] = np.minimum(foot_v[:, 0], foot_v[:, 1])
    foot_mins[:, 1] = np.minimum(foot_v[:, 2], foot_v[:, 3])
    return (foot_mins[:, 0] * foot_mins[:, 1] * root_a).mean() * 10000


# ==== test motions ====
def _dancer(T=150, seed=0, speed=1.0, start=(0.3, 0.0, -0.2)):
    """A plausible SMPL-24 dancer: smooth random joint rotations + a wandering root (FK)."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) / 60.0
    poses = np.zeros((T, 24, 3))
    for k in range(1, 24):
        for ax in range(3):
            f = rng.uniform(0.3, 2.0) * speed
            poses[:, k, ax] = rng.uniform(0.1, 0.6) * np.sin(2 * np.pi * f * t + rng.uniform(0, 6))
    a, ph = rng.uniform(0.5, 1.5, 3), rng.uniform(0, 6, 3)
    trans = np.stack([0.4 * a[0] * np.sin(0.7 * speed * t + ph[0]),
                      0.05 * a[1] * np.sin(3 * speed * t + ph[1]),
                      0.3 * a[2] * np.cos(0.5 * speed * t + ph[2])], 1) + np.asarray(start)
    return forward_kinematics(poses, trans).astype(np.float64)


def _noise(T=80, seed=1):
    return np.random.default_rng(seed).normal(0, 0.3, (T, 24, 3))


def _pulse_dancer(T=300, period=30, phase=0):
    """All joints move along x with speed 1.05 - cos(2 pi (t - phase) / period) per frame
    (x 1 cm): the speed minima, hence the motion beats, sit on a known grid."""
    t = np.arange(T - 1)
    speed = 0.01 * (1.05 - np.cos(2 * np.pi * (t - phase) / period))
    x = np.concatenate([[0.0], np.cumsum(speed)])
    j = np.zeros((T, 24, 3))
    j[:, :, 0] = x[:, None]
    j += np.linspace(0, 1, 24)[None, :, None]  # joints at different places, same motion
    return j


def _close(a, b, rtol=RTOL, atol=0.0):
    np.testing.assert_allclose(a, b, rtol=rtol, atol=atol)


# ==== kinetic ====
@pytest.mark.parametrize("make", [lambda: _dancer(120, 0), lambda: _noise(60, 2),
                                  lambda: _dancer(40, 5, speed=3.0)])
def test_kinetic_matches_reference(make):
    j = make()
    zeroed = j - j[:1, :1]
    _close(M.kinetic_features(j), _ref_kinetic(zeroed))            # Bailando's zero start
    _close(M.kinetic_features(j, zero_start=False), _ref_kinetic(j))
    _close(M.kinetic_features(j, corrected=True), _ref_kinetic(zeroed, fixed=True))
    assert M.kinetic_features(j).shape == (72,)


def test_kinetic_corrected_differs_only_in_acceleration():
    j = _dancer(90, 3)
    ref, cor = M.kinetic_features(j), M.kinetic_features(j, corrected=True)
    _close(ref[0::3], cor[0::3])
    _close(ref[1::3], cor[1::3])
    assert np.all(np.abs(ref[2::3] - cor[2::3]) > 1.0)
    # The corrected term is translation invariant; the reference one is not.
    moved = j + np.array([5.0, 0.0, 0.0])
    _close(M.kinetic_features(moved, corrected=True, zero_start=False),
           M.kinetic_features(j, corrected=True, zero_start=False), atol=1e-6)
    assert not np.allclose(M.kinetic_features(moved, zero_start=False),
                           M.kinetic_features(j, zero_start=False))


def test_kinetic_still_pose():
    j = np.repeat(_dancer(1, 0), 50, axis=0)
    k = M.kinetic_features(j).reshape(24, 3)
    assert np.all(k[:, :2] == 0)
    assert np.all(M.kinetic_features(j, corrected=True)[2::3] == 0)
    # Reference slip on a still pose: v1 = p - p/dt, so |a| = (1/dt - 1)/dt * |p - root0|.
    offset = np.linalg.norm(j[0] - j[0, :1], axis=1)
    _close(k[:, 2], 59.0 * 60.0 * offset, atol=1e-9)


def test_kinetic_constant_velocity():
    v = np.array([0.3, 0.1, -0.4])  # m/s
    t = np.arange(100) / 60.0
    j = _dancer(1, 0)[0][None] + t[:, None, None] * v
    k = M.kinetic_features(j, corrected=True).reshape(24, 3)
    _close(k[:, 0], 0.25)      # 0.3² + 0.4²
    _close(k[:, 1], 0.01)      # 0.1²
    assert np.all(np.abs(k[:, 2]) < 1e-6)
    _close(M.kinetic_features(j).reshape(24, 3)[:, :2], k[:, :2])


# ==== geometric ====
@pytest.mark.parametrize("make", [lambda: _dancer(100, 0), lambda: _dancer(60, 7, speed=4.0),
                                  lambda: _noise(40, 3)])
def test_geometric_matches_reference(make):
    j = make()
    g = M.geometric_features(j)
    assert g.shape == (32,)
    _close(g, _ref_geometric(j))
    _close(M.geometric_features(j, corrected=True), _ref_geometric(j, tpf=1 / 60))


def test_geometric_constants_and_timing_flag():
    assert round(M.HUMERUS, 5) == 0.25684
    assert round(M.SHOULDER_WIDTH, 5) == 0.39085
    assert round(M.HIP_WIDTH, 5) == 0.11925
    # Wrists at 0.4 m/s: the reference (1/120 s per frame) sees 0.8 m/s > 2.5 * humerus
    # (0.642 m/s) and says "fast"; with the true 1/60 s it is not fast.
    T = 60
    j = np.repeat(_dancer(1, 0), T, axis=0)
    for w in ("lwrist", "rwrist"):
        j[:, JOINT_NAMES.index(w), 2] += 0.4 * np.arange(T) / 60.0
    fast_wrists = [12, 13]
    assert np.all(M.geometric_features(j)[fast_wrists] == 1.0)
    assert np.all(M.geometric_features(j, corrected=True)[fast_wrists] == 0.0)


def test_geometric_still_pose_has_no_motion_features():
    g = M.geometric_features(np.repeat(_dancer(1, 0), 20, axis=0))
    motion = [0, 1, 4, 5, 9, 10, 11, 12, 13, 21, 22, 31]  # move / nmove / fast relations
    assert np.all(g[motion] == 0)
    assert set(np.unique(g)) <= {0.0, 1.0}  # a still pose: each relation all true or all false


# ==== FID and diversity ====
@pytest.mark.parametrize("n_pred,n_gt,d", [(30, 40, 8), (12, 20, 72), (20, 25, 32)])
def test_fid_and_diversity_match_bailando(n_pred, n_gt, d):
    rng = np.random.default_rng(d)
    gt = rng.gamma(2.0, 1.5, (n_gt, d)) + rng.normal(0, 1, d)
    pred = 0.8 * rng.gamma(2.0, 1.5, (n_pred, d)) + 0.3
    ref_fid, ref_div = _ref_quantized_fid_div(pred, gt)
    _close(M.fid(pred, gt), ref_fid)
    _close(M.diversity(pred, gt), ref_div)
    gt_n, pred_n = _ref_normalize(gt, pred)
    _close(M.diversity(pred_n), _ref_calc_diversity(pred_n))  # both reference forms agree
    _close(M.diversity(gt, gt), _ref_avg_distance(gt_n))


def test_fid_on_real_features_matches_bailando():
    pred = np.stack([M.kinetic_features(_dancer(80, s, speed=1.5)) for s in range(6)])
    gt = np.stack([M.kinetic_features(_dancer(80, 100 + s)) for s in range(8)])
    _close(M.fid(pred, gt), _ref_quantized_fid_div(pred, gt)[0])
    pg = np.stack([M.geometric_features(_dancer(80, s, speed=1.5)) for s in range(6)])
    gg = np.stack([M.geometric_features(_dancer(80, 100 + s)) for s in range(8)])
    _close(M.fid(pg, gg), _ref_quantized_fid_div(pg, gg)[0])


def test_fid_properties():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 6))
    assert abs(M.fid(x, x)) < 1e-6
    y = rng.normal(size=(50, 6))
    assert abs(M.frechet_distance(x, y) - M.frechet_distance(y, x)) < 1e-8
    shifts = [M.fid(x + s, x) for s in (0.0, 0.5, 1.0, 2.0)]
    assert all(a < b for a, b in zip(shifts, shifts[1:]))
    # A shift of s GT-stds in every one of D dims adds about D s² (exactly, with population
    # std in the normalisation and an unchanged covariance).
    std = x.std(axis=0)
    _close(M.fid(x + 1.0 * std, x), 6.0, rtol=1e-6)


def test_frechet_one_dimensional_known_answer():
    a = np.array([[0.0], [1.0], [2.0], [3.0]])
    b = np.array([[10.0], [14.0], [12.0], [16.0], [13.0]])
    va, vb = a.var(ddof=1), b.var(ddof=1)
    want = (a.mean() - b.mean()) ** 2 + va + vb - 2 * math.sqrt(va * vb)
    _close(M.frechet_distance(a, b), want)


def test_constant_ground_truth_features_warn():
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(10, 4))
    gt[:, 2] = 0.5  # the same in every ground-truth dance
    pred = rng.normal(size=(8, 4))
    with pytest.warns(M.MetricsWarning, match=r"1 of 4 features are constant .*\(indices \[2\]"):
        value = M.fid(pred, gt)
    assert value > 1e15  # as in Bailando: (x - 0.5) / 1e-10 dominates


def test_constant_features_and_drop_constant():
    import warnings
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(10, 5))
    gt[:, [1, 3]] = 0.5                       # the same in every ground-truth dance
    pred = rng.normal(size=(8, 5))
    np.testing.assert_array_equal(M.constant_features(gt), [False, True, False, True, False])
    keep = [0, 2, 4]
    with warnings.catch_warnings():
        warnings.simplefilter("error", M.MetricsWarning)   # nothing to warn about: left out
        p_n, g_n = M.normalize(pred, gt, drop_constant=True)
        value = M.fid(pred, gt, drop_constant=True)
        dist = M.diversity(pred, gt, drop_constant=True)
    assert p_n.shape == (8, 3) and g_n.shape == (10, 3)
    np.testing.assert_allclose(g_n.mean(axis=0), 0.0, atol=1e-12)
    # The same numbers as on the varying columns alone, bit for bit.
    assert value == M.fid(pred[:, keep], gt[:, keep])
    assert dist == M.diversity(pred[:, keep], gt[:, keep])
    with pytest.warns(M.MetricsWarning):
        assert M.fid(pred, gt) > 1e15 > value      # what leaving them out avoids
    # Nothing constant: drop_constant changes nothing, to the last bit.
    other = rng.normal(size=(10, 5))
    assert M.fid(pred, other, drop_constant=True) == M.fid(pred, other)
    assert M.diversity(pred, other, drop_constant=True) == M.diversity(pred, other)


def test_drop_constant_bad_input():
    gt = np.ones((4, 3))
    with pytest.raises(M.MetricsError, match="all 3 features are constant"):
        M.fid(np.zeros((4, 3)), gt, drop_constant=True)
    with pytest.raises(M.MetricsError, match="drop_constant=True needs ref_feats"):
        M.diversity(np.zeros((4, 3)), drop_constant=True)
    with pytest.raises(M.MetricsError, match="ref_feats: expected \\(N, D\\)"):
        M.constant_features(np.ones(3))


def test_diversity_known_answers():
    assert M.diversity(np.ones((5, 3))) == 0.0
    assert M.diversity([[0.0, 0.0], [3.0, 4.0]]) == 5.0
    _close(M.diversity([[0.0], [1.0], [3.0]]), (1 + 3 + 2) / 3)


def test_fid_diversity_bad_input():
    x = np.zeros((5, 4))
    with pytest.raises(M.MetricsError, match="need at least 2"):
        M.fid(x[:1], x)
    with pytest.raises(M.MetricsError, match="need at least 2"):
        M.diversity(x[:1])
    with pytest.raises(M.MetricsError, match="4 features, gt_feats 3"):
        M.fid(x, np.zeros((5, 3)))
    with pytest.raises(M.MetricsError, match="expected \\(N, D\\)"):
        M.fid(np.zeros(5), x)
    bad = x.copy()
    bad[2, 1] = np.nan
    with pytest.raises(M.MetricsError, match="NaN"):
        M.diversity(bad)
    with pytest.raises(M.MetricsError, match="ref_feats 3"):
        M.diversity(x, np.zeros((5, 3)))


# ==== beats ====
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bas_matches_bailando(seed):
    j = _dancer(240, seed, speed=2.0)
    rng = np.random.default_rng(seed)
    beats = np.sort(rng.choice(260, 12, replace=False))  # some beyond the dance: truncated
    np.testing.assert_array_equal(M.motion_beats(j), _ref_calc_db(j)[0][0])
    _close(M.beat_align_score(j, beats), _ref_bas(j, beats))


def test_bas_on_a_grid():
    j = _pulse_dancer(T=300, period=30, phase=0)
    mb = M.motion_beats(j)
    np.testing.assert_array_equal(mb, np.arange(30, 299, 30))  # speed minima on the grid
    assert M.beat_align_score(j, mb) == 1.0
    _close(M.beat_align_score(j, mb + 3), math.exp(-9 / 18))     # 3 frames off: exp(-1/2)
    _close(M.beat_align_score(j, mb + 15), math.exp(-225 / 18))  # half a period off
    assert M.beat_align_score(j, mb + 3, sigma=6.0) > M.beat_align_score(j, mb + 3)


def test_bas_chance_baseline():
    j = _pulse_dancer(T=600, period=30)
    mb = M.motion_beats(j)
    c1 = M.beat_align_chance(j, mb, n_trials=200, seed=3)
    assert c1 == M.beat_align_chance(j, mb, n_trials=200, seed=3)   # same seed, same number
    assert c1 != M.beat_align_chance(j, mb, n_trials=200, seed=4)
    assert c1 == M.beat_align_chance(j, len(mb), n_trials=200, seed=3)  # a count works too
    # Uniform random beats against a 30-frame grid: E exp(-d²/18), d = distance to the grid.
    d = np.minimum(np.arange(30), 30 - np.arange(30))
    expected = np.exp(-d ** 2 / 18).mean()
    assert abs(c1 - expected) < 0.04
    assert c1 < 0.5 < M.beat_align_score(j, mb)


def test_bas_edge_cases_and_errors():
    still = np.repeat(_dancer(1, 0), 100, axis=0)
    assert len(M.motion_beats(still)) == 0
    assert M.beat_align_score(still, [10, 20]) == 0.0
    j = _pulse_dancer(120)
    with pytest.raises(M.MetricsError, match="no music beat falls inside"):
        M.beat_align_score(j, [500, 600])
    with pytest.raises(M.MetricsError, match="negative"):
        M.beat_align_score(j, [-3, 10])
    with pytest.raises(M.MetricsError, match="no music beats given"):
        M.beat_align_score(j)
    with pytest.raises(M.MetricsError, match="NaN"):
        M.beat_align_score(j, [np.nan])
    with pytest.raises(M.MetricsError, match="n_trials"):
        M.beat_align_chance(j, [30], n_trials=0)
    with pytest.raises(M.MetricsError, match="at least one music beat"):
        M.beat_align_chance(j, 0)


def test_bas_uses_dance_beats_and_fps():
    j = _pulse_dancer(T=300, period=30)
    mb = M.motion_beats(j)
    d = Dance(joints=j.astype(np.float32), beat_frames=mb)
    assert M.beat_align_score(d) == 1.0
    # The same dance at 120 fps with its beats in 120 fps frames: resampled to 60, same score.
    t = np.arange(599) / 120.0
    j120 = np.stack([np.interp(t, np.arange(300) / 60.0, j[:, k, a])
                     for k in range(24) for a in range(3)], 1).reshape(-1, 24, 3)
    d120 = Dance(joints=j120.astype(np.float32), fps=120, beat_frames=mb * 2)
    assert M.beat_align_score(d120) == 1.0


# ==== PFC ====
def test_pfc_matches_edge():
    j = _dancer(181, 4, speed=2.0)
    _close(M.pfc(j, score_fps=None), _ref_pfc(j, DT=1 / 60))
    _close(M.pfc(j), _ref_pfc(j[::2]))   # EDGE's 30 fps: every second 60 fps frame


def _bouncer(T=240, skate=False):
    """The root bobs up and down and sways; feet planted, or sliding along with the root."""
    t = np.arange(T) / 60.0
    base = _dancer(1, 0)[0]
    root = np.stack([0.1 * np.sin(2 * np.pi * t), 0.05 * np.sin(4 * np.pi * t),
                     0.1 * np.cos(2 * np.pi * 0.5 * t)], 1)
    j = base[None] + root[:, None, :]
    if not skate:
        feet = [JOINT_NAMES.index(n) for n in ("lankle", "ltoes", "rankle", "rtoes")]
        j[:, feet] = base[feet][None]
    return j


def test_pfc_planted_vs_skating():
    planted, skating = M.pfc(_bouncer()), M.pfc(_bouncer(skate=True))
    assert planted == 0.0
    assert skating > 1.0
    # A root at constant velocity never accelerates: 0 (EDGE would divide by zero).
    t = np.arange(60) / 60.0
    glide = _dancer(1, 0)[0][None] + (t[:, None] * [0.5, 0.0, 0.0])[:, None, :]
    assert M.pfc(glide) == 0.0


# ==== bad motion input ====
@pytest.mark.parametrize("fn", [M.kinetic_features, M.geometric_features, M.motion_beats,
                                M.pfc])
def test_bad_joints(fn):
    with pytest.raises(MotionError, match="expected 24 joints, got 17"):
        fn(np.zeros((30, 17, 3)))
    j = _dancer(30, 0)
    j[7, 3, 1] = np.nan
    with pytest.raises(MotionError, match="NaN/inf values, first at frame 7"):
        fn(j)
    with pytest.raises(MotionError, match="need at least"):
        fn(np.zeros((1, 24, 3)))
    with pytest.raises(MotionError, match="fps must be positive"):
        fn(_dancer(30, 0), fps=0)


def test_other_fps_is_resampled():
    j = _dancer(121, 0)
    k60 = M.kinetic_features(j)
    k30 = M.kinetic_features(j[::2], fps=30)  # resampled back to 60 fps by interpolation
    assert k30.shape == (72,)
    assert np.allclose(k30[0::3], k60[0::3], rtol=0.1, atol=1e-3)  # speeds roughly kept


# ==== evaluate ====
def _dances(n, seed0, speed=1.0, beats=True):
    out = []
    for s in range(n):
        j = _dancer(150, seed0 + s, speed=speed).astype(np.float32)
        out.append(Dance(joints=j, beat_frames=np.arange(10, 150, 30) if beats else None,
                         name=f"d{seed0 + s}"))
    return out


# Small sets of test dances: some geometric relation fires in a generated dance but in no
# ground-truth one, which rightly warns (MetricsWarning); not what these tests are about.
_SMALL_SETS = pytest.mark.filterwarnings("ignore::rdkit_dance.metrics.MetricsWarning")


@_SMALL_SETS
def test_evaluate_values_and_keys():
    gt = _dances(5, 0)
    pred = _dances(4, 50, speed=2.0)
    r = M.evaluate(pred, gt, n_trials=20)
    kp = np.stack([M.kinetic_features(d) for d in pred])
    kg = np.stack([M.kinetic_features(d) for d in gt])
    _close(r["FID_k"], M.fid(kp, kg))
    _close(r["Dist_k"], M.diversity(kp, kg))
    _close(r["BAS"], np.mean([M.beat_align_score(d) for d in pred]))
    _close(r["PFC"], np.mean([M.pfc(d) for d in pred]))
    assert 0 <= r["BAS_chance"] <= 1 and r["gt"]["BAS"] is not None
    assert (r["n_pred"], r["n_gt"]) == (4, 5)
    same = M.evaluate(gt, gt, n_trials=5)
    # 5 dances in 72 / 32 dimensions: rank-deficient covariances, and sqrtm of a singular
    # product is accurate to about 1e-5 only (the reference behaves the same).
    assert abs(same["FID_k"]) < 1e-4 and abs(same["FID_g"]) < 1e-4
    _close(same["Dist_k"], same["gt"]["Dist_k"])
    json.dumps(r)  # plain numbers only


def test_evaluate_drop_constant():
    import warnings
    gt = _dances(4, 0)
    pred = _dances(4, 50, speed=2.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", M.MetricsWarning)
        kept = M.evaluate(pred, gt, n_trials=5)
    const = kept["constant_features"]
    assert kept["drop_constant"] is False and const["kinetic"] == []
    assert const["geometric"]                 # a few relations never fire in these dancers
    assert caught                             # ...and fire in a faster one: warned
    with warnings.catch_warnings():
        warnings.simplefilter("error", M.MetricsWarning)
        dropped = M.evaluate(pred, gt, n_trials=5, drop_constant=True)
    assert dropped["drop_constant"] is True and dropped["constant_features"] == const
    gg = np.stack([M.geometric_features(d) for d in gt])
    gp = np.stack([M.geometric_features(d) for d in pred])
    varying = ~M.constant_features(gg)
    assert dropped["FID_g"] == M.fid(gp[:, varying], gg[:, varying])
    assert dropped["Dist_g"] == M.diversity(gp[:, varying], gg[:, varying])
    assert dropped["FID_g"] < 1e6 < kept["FID_g"]
    # Nothing constant in the kinetic features: identical figures; BAS and PFC untouched.
    for c in ("FID_k", "Dist_k", "BAS", "BAS_chance", "PFC"):
        assert dropped[c] == kept[c], c
    assert "left out of FID/Dist" in M.format_table(dropped)
    assert "left out" not in M.format_table(kept)


@_SMALL_SETS
def test_evaluate_beats_and_inputs():
    gt = _dances(3, 0, beats=False)
    pred = _dances(3, 10, beats=False)
    r = M.evaluate(pred, gt, n_trials=5)
    assert r["BAS"] is None and r["BAS_chance"] is None and r["gt"]["BAS"] is None
    r = M.evaluate(pred, gt, music_beats=[[20, 50, 80]] * 3, n_trials=5)
    assert r["BAS"] is not None
    r2 = M.evaluate([d.joints for d in pred], [d.joints for d in gt], n_trials=5)
    _close(r2["FID_g"], M.evaluate(pred, gt, n_trials=5)["FID_g"])
    with pytest.raises(M.MetricsError, match="music_beats has 2 entries for 3"):
        M.evaluate(pred, gt, music_beats=[[1], [2]])
    with pytest.raises(M.MetricsError, match="need at least 2"):
        M.evaluate(pred[:1], gt)
    with pytest.raises(M.MetricsError, match="a list of dances"):
        M.evaluate(pred[0], gt)
    with pytest.raises(MotionError, match="expected 24 joints"):
        M.evaluate([np.zeros((30, 22, 3))] * 2, gt)
    with pytest.raises(MotionError, match="expected 24 joints"):
        M.evaluate([Dance(np.zeros((30, 22, 3)))] * 2, gt)


# ==== command line ====
def _cli(monkeypatch, argv):
    from rdkit_dance import cli
    try:
        return cli.main(argv)
    except SystemExit as exc:  # refused by the parser (a missing --pred, ...)
        return exc.code


def _write(folder: Path, dances):
    folder.mkdir(parents=True, exist_ok=True)
    for d in dances:
        d.save(folder / f"{d.name}.npz")
    return folder


@_SMALL_SETS
def test_cli_table_and_json(tmp_path, monkeypatch, capsys):
    pred = _write(tmp_path / "pred", _dances(3, 20, speed=2.0))
    gt = _write(tmp_path / "gt", _dances(4, 0))
    assert _cli(monkeypatch, ["evaluate", "--pred", str(pred), "--gt", str(gt),
                              "--trials", "5"]) == 0
    out = capsys.readouterr().out
    header = out.splitlines()[0].split()
    assert header == ["FID_k", "FID_g", "Dist_k", "Dist_g", "BAS", "BAS_chance", "PFC"]
    assert out.splitlines()[1].startswith("pred") and out.splitlines()[2].startswith("gt")
    files = sorted(str(p) for p in pred.glob("*.npz"))
    assert _cli(monkeypatch, ["evaluate", "--pred", *files, "--gt", str(gt), "--json",
                              "--trials", "5"]) == 0
    r = json.loads(capsys.readouterr().out)
    _close(r["FID_k"], M.evaluate(_dances(3, 20, speed=2.0), _dances(4, 0),
                                  n_trials=5)["FID_k"], rtol=1e-5)
    assert r["n_pred"] == 3 and r["n_gt"] == 4


def test_cli_warns_in_one_line(tmp_path, monkeypatch, capsys):
    pred = _write(tmp_path / "pred", _dances(2, 20))
    gt_dances = _dances(2, 0)
    for d in gt_dances:
        d.joints[:] = gt_dances[0].joints  # identical ground truth: every feature constant
    gt = _write(tmp_path / "gt", gt_dances)
    assert _cli(monkeypatch, ["evaluate", "--pred", str(pred), "--gt", str(gt),
                              "--trials", "2"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err and all(line.startswith("rdkit-dance evaluate: warning: ") for line in err)
    assert "constant over the ground truth" in err[0]


def test_cli_drop_constant(tmp_path, monkeypatch, capsys):
    pred = _write(tmp_path / "pred", _dances(3, 50, speed=2.0))
    gt = _write(tmp_path / "gt", _dances(4, 0))
    assert _cli(monkeypatch, ["evaluate", "--pred", str(pred), "--gt", str(gt), "--trials",
                              "3", "--drop-constant"]) == 0
    captured = capsys.readouterr()
    assert "warning" not in captured.err
    assert "left out of FID/Dist, constant over the ground truth: geometric [" in captured.out


def test_cli_bad_input(tmp_path, monkeypatch, capsys):
    gt = _write(tmp_path / "gt", _dances(2, 0))
    one = _write(tmp_path / "one", _dances(1, 9))
    (tmp_path / "empty").mkdir()
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    cases = [
        (["--pred", str(tmp_path / "missing"), "--gt", str(gt)], "missing: no such file or"),
        (["--pred", str(tmp_path / "empty"), "--gt", str(gt)], "no *.npz files"),
        (["--pred", str(one), "--gt", str(gt)], "need at least 2"),
        (["--pred", str(tmp_path / "junk.npz"), str(gt / "d0.npz"), "--gt", str(gt)],
         "not a readable .npz"),
        (["--pred", str(gt), "--gt", str(gt), "--music", str(gt / "d0.npz")],
         "1 audio files for 2"),
    ]
    for args, msg in cases:
        assert _cli(monkeypatch, ["evaluate", *args]) == 2
        err = capsys.readouterr().err.strip()
        assert msg in err and len(err.splitlines()) == 1, err


def test_cli_music_beats_from_audio(tmp_path, monkeypatch, capsys):
    """--music goes through rdkit_dance.audio.load_music (stubbed here: the test is about the
    pairing of audio files with dances and the beat_times -> 60 fps frames conversion)."""
    import types

    from rdkit_dance import audio
    pred = _write(tmp_path / "pred", _dances(2, 30, beats=False))
    gt = _write(tmp_path / "gt", _dances(2, 0))
    music = tmp_path / "music"
    music.mkdir()
    for name in ("a.wav", "b.ogg"):
        (music / name).write_bytes(b"")
    seen = []

    def load_music(path, **beat_options):   # the beat options the command passes
        seen.append(Path(path).name)
        return types.SimpleNamespace(beat_times=np.arange(0.25, 2.5, 0.5))

    monkeypatch.setattr(audio, "load_music", load_music)
    assert _cli(monkeypatch, ["evaluate", "--pred", str(pred), "--gt", str(gt), "--music",
                              str(music), "--json", "--trials", "5"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert seen == ["a.wav", "b.ogg"]
    want = np.mean([M.beat_align_score(d, np.arange(15, 150, 30))
                    for d in _dances(2, 30, beats=False)])
    _close(r["BAS"], want, rtol=1e-5)
    monkeypatch.delattr(audio, "load_music")                     # not available
    assert _cli(monkeypatch, ["evaluate", "--pred", str(pred), "--gt", str(gt), "--music",
                              str(music)]) == 2
    assert "load_music is not available" in capsys.readouterr().err


# ==== optional: real SMPL motion (../shared) ====
_REAL = Path(__file__).resolve().parents[2] / "shared/data/real/aistpp_style_sample"


@pytest.mark.skipif(not (_REAL / "sample_joints24_fk.npy").exists(),
                    reason="../shared/data/real is absent")
def test_real_motion_matches_references():
    j = np.load(_REAL / "sample_joints24_fk.npy").astype(np.float64)
    _close(M.kinetic_features(j), _ref_kinetic(j - j[:1, :1]))
    _close(M.geometric_features(j), _ref_geometric(j))
    _close(M.pfc(j), _ref_pfc(j[::2]))
    beats = np.arange(5, 126, 20)
    _close(M.beat_align_score(j, beats), _ref_bas(j, beats))
