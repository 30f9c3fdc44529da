"""The SMPL-24 skeleton and vectorised forward kinematics.

Joint names, parents, rest offsets and the rest pose are facts of the SMPL body model (zero
shape, y-up, metres) as published in Stanford-TML/EDGE ``vis.py`` (MIT licence); the pelvis
rest position is the one for which the rest joints reproduce the body constants used by the
AIST++ API geometric features. Forward kinematics (docs/glossary.md, "forward kinematics")::

    p_root = trans + pelvis_rest
    R_world(k) = R_world(parent) @ R_local(k)
    p_k = p_parent + R_world(parent) @ offset_k

Only numpy is imported here: ``import rdkit_dance`` stays light.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from .errors import FormatError

__all__ = [
    "JOINT_NAMES", "PARENTS", "OFFSETS", "REST_POSITIONS", "PELVIS_REST", "NUM_JOINTS", "FPS",
    "axis_angle_to_matrix", "matrix_to_axis_angle", "forward_kinematics", "rest_pose",
    "bone_lengths", "joint_index", "children", "LEFT_RIGHT_PAIRS", "kabsch_rotations",
    "JOINT_INDEX", "TOP_RATE", "BOTTOM_RATE", "CODE_RATIO", "complete_smpl24", "rigid_bones",
]

#: Canonical motion frame rate (AIST++ is 60 fps).
FPS = 60

#: Motion frames per top code and per bottom code at 60 fps (paper 2.1: the encoder E1
#: downsamples x4, E2 x4 more; top 3.75 Hz, bottom 15 Hz). Defined once, here.
TOP_RATE = 16
BOTTOM_RATE = 4
#: Bottom codes per top code.
CODE_RATIO = TOP_RATE // BOTTOM_RATE

JOINT_NAMES: tuple[str, ...] = (
    "root", "lhip", "rhip", "belly", "lknee", "rknee", "spine", "lankle", "rankle", "chest",
    "ltoes", "rtoes", "neck", "linshoulder", "rinshoulder", "head", "lshoulder", "rshoulder",
    "lelbow", "relbow", "lwrist", "rwrist", "lhand", "rhand",
)
PARENTS: tuple[int, ...] = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17,
                            18, 19, 20, 21)
NUM_JOINTS = 24
#: Joint name -> index in JOINT_NAMES.
JOINT_INDEX: dict[str, int] = {n: i for i, n in enumerate(JOINT_NAMES)}

#: Rest offset of every joint from its parent, metres (SMPL zero shape, y-up).
OFFSETS = np.array([
    (0.0, 0.0, 0.0),
    (0.05858135, -0.08228004, -0.01766408),
    (-0.06030973, -0.09051332, -0.01354254),
    (0.00443945, 0.12440352, -0.03838522),
    (0.04345142, -0.38646945, 0.008037),
    (-0.04325663, -0.38368791, -0.00484304),
    (0.00448844, 0.1379564, 0.02682033),
    (-0.01479032, -0.42687458, -0.037428),
    (0.01905555, -0.4200455, -0.03456167),
    (-0.00226458, 0.05603239, 0.00285505),
    (0.04105436, -0.06028581, 0.12204243),
    (-0.03483987, -0.06210566, 0.13032329),
    (-0.0133902, 0.21163553, -0.03346758),
    (0.07170245, 0.11399969, -0.01889817),
    (-0.08295366, 0.11247234, -0.02370739),
    (0.01011321, 0.08893734, 0.05040987),
    (0.12292141, 0.04520509, -0.019046),
    (-0.11322832, 0.04685326, -0.00847207),
    (0.2553319, -0.01564902, -0.02294649),
    (-0.26012748, -0.01436928, -0.03126873),
    (0.26570925, 0.01269811, -0.00737473),
    (-0.26910836, 0.00679372, -0.00602676),
    (0.08669055, -0.01063603, -0.01559429),
    (-0.0887537, -0.00865157, -0.01010708),
], dtype=np.float64)

#: Rest position of every joint, metres (pelvis at PELVIS_REST).
REST_POSITIONS = np.array([
    (-0.00217368, -0.24078914, 0.02858379),
    (0.05640767, -0.32306918, 0.01091971),
    (-0.06248341, -0.33130246, 0.01504125),
    (0.00226577, -0.11638562, -0.00980143),
    (0.09985909, -0.70953863, 0.01895671),
    (-0.10574004, -0.71499038, 0.01019821),
    (0.00675421, 0.02157078, 0.0170189),
    (0.08506877, -1.13641321, -0.01847129),
    (-0.08668449, -1.13503588, -0.02436346),
    (0.00448963, 0.07760317, 0.01987395),
    (0.12612313, -1.19669902, 0.10357114),
    (-0.12152436, -1.19714154, 0.10595983),
    (-0.00890057, 0.2892387, -0.01359363),
    (0.07619208, 0.19160286, 0.00097578),
    (-0.07846403, 0.19007551, -0.00383344),
    (0.00121264, 0.37817604, 0.03681624),
    (0.19911349, 0.23680795, -0.01807022),
    (-0.19169235, 0.23692877, -0.01230551),
    (0.45444539, 0.22115892, -0.04101671),
    (-0.45181983, 0.22255949, -0.04357424),
    (0.72015464, 0.23385704, -0.04839144),
    (-0.72092819, 0.22935321, -0.049601),
    (0.80684519, 0.22322101, -0.06398573),
    (-0.80968189, 0.22070164, -0.05970808),
], dtype=np.float64)

#: Pelvis position of the rest pose; FK adds it to ``smpl_trans``.
PELVIS_REST = REST_POSITIONS[0].copy()

#: (left, right) joint index pairs, for mirroring and symmetric checks.
LEFT_RIGHT_PAIRS: tuple[tuple[int, int], ...] = tuple(
    (i, JOINT_NAMES.index("r" + n[1:])) for i, n in enumerate(JOINT_NAMES)
    if n.startswith("l") and "r" + n[1:] in JOINT_NAMES
)


def joint_index(name: str) -> int:
    """Index of an SMPL-24 joint by name (``'lwrist'`` -> 20)."""
    try:
        return JOINT_NAMES.index(name)
    except ValueError:
        raise KeyError(f"unknown SMPL-24 joint {name!r}; known: {', '.join(JOINT_NAMES)}") from None


def children(parents=PARENTS) -> list[list[int]]:
    """Child indices of every joint."""
    out: list[list[int]] = [[] for _ in parents]
    for k, p in enumerate(parents):
        if p >= 0:
            out[p].append(k)
    return out


def axis_angle_to_matrix(axis_angle: np.ndarray) -> np.ndarray:
    """Rodrigues' formula, vectorised.

    Parameters
    ----------
    axis_angle : np.ndarray [shape=(..., 3)]
        Rotation vectors (axis times angle, radians).

    Returns
    -------
    np.ndarray [shape=(..., 3, 3)]
        Rotation matrices.
    """
    aa = np.asarray(axis_angle, dtype=np.float64)
    angle = np.linalg.norm(aa, axis=-1, keepdims=True)
    # Small angles: axis is arbitrary, use the first-order series to stay exact near zero.
    safe = np.where(angle < 1e-12, 1.0, angle)
    axis = aa / safe
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zeros = np.zeros_like(x)
    K = np.stack([zeros, -z, y, z, zeros, -x, -y, x, zeros], axis=-1).reshape(aa.shape[:-1] + (3, 3))
    s = np.sin(angle)[..., None]
    c = np.cos(angle)[..., None]
    eye = np.eye(3)
    R = eye + s * K + (1.0 - c) * (K @ K)
    small = (angle < 1e-12)[..., 0]
    if np.any(small):
        R[small] = eye
    return R


def matrix_to_axis_angle(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`axis_angle_to_matrix` (angles in [0, pi]).

    Parameters
    ----------
    R : np.ndarray [shape=(..., 3, 3)]

    Returns
    -------
    np.ndarray [shape=(..., 3)]
    """
    R = np.asarray(R, dtype=np.float64)
    # Through the quaternion: numerically stable for every angle, including pi.
    q = matrix_to_quaternion(R)
    w = np.clip(q[..., 0], -1.0, 1.0)
    v = q[..., 1:]
    sin_half = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(sin_half, w)
    scale = np.where(sin_half < 1e-12, 2.0, angle / np.where(sin_half < 1e-12, 1.0, sin_half))
    return v * scale[..., None]


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Rotation matrices to unit quaternions (w, x, y, z) with w >= 0."""
    R = np.asarray(R, dtype=np.float64)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    # Shepperd's method: pick the largest of the four candidates for stability.
    t = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22,
                  1 - m00 - m11 + m22], axis=-1)
    k = np.argmax(t, axis=-1)
    q = np.empty(R.shape[:-2] + (4,))
    r = np.sqrt(np.maximum(np.take_along_axis(t, k[..., None], -1)[..., 0], 1e-300)) * 0.5
    f = 0.25 / r
    c0, c1, c2, c3 = (k == 0), (k == 1), (k == 2), (k == 3)
    q[..., 0] = np.where(c0, r, np.where(c1, (R[..., 2, 1] - R[..., 1, 2]) * f,
                 np.where(c2, (R[..., 0, 2] - R[..., 2, 0]) * f, (R[..., 1, 0] - R[..., 0, 1]) * f)))
    q[..., 1] = np.where(c0, (R[..., 2, 1] - R[..., 1, 2]) * f, np.where(c1, r,
                 np.where(c2, (R[..., 0, 1] + R[..., 1, 0]) * f, (R[..., 0, 2] + R[..., 2, 0]) * f)))
    q[..., 2] = np.where(c0, (R[..., 0, 2] - R[..., 2, 0]) * f, np.where(c1, (R[..., 0, 1] + R[..., 1, 0]) * f,
                 np.where(c2, r, (R[..., 1, 2] + R[..., 2, 1]) * f)))
    q[..., 3] = np.where(c0, (R[..., 1, 0] - R[..., 0, 1]) * f, np.where(c1, (R[..., 0, 2] + R[..., 2, 0]) * f,
                 np.where(c2, (R[..., 1, 2] + R[..., 2, 1]) * f, r)))
    q *= np.where(q[..., :1] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def forward_kinematics(poses: np.ndarray, trans: np.ndarray | None = None,
                       offsets: np.ndarray = OFFSETS, parents=PARENTS,
                       root_rest: np.ndarray = PELVIS_REST) -> np.ndarray:
    """Joint positions from SMPL axis-angle poses (docs/glossary.md, "forward kinematics").

    Parameters
    ----------
    poses : np.ndarray [shape=(T, 72) or (T, 24, 3)]
        Local axis-angle rotation of each joint (AIST++ ``smpl_poses``), radians.
    trans : np.ndarray [shape=(T, 3)], optional
        Root translation, metres (AIST++ ``smpl_trans / smpl_scaling``). Zero if omitted.
    offsets, parents, root_rest
        The skeleton; SMPL-24 by default.

    Returns
    -------
    np.ndarray [shape=(T, 24, 3)], float64
        Joint positions, metres, y-up.
    """
    poses = np.asarray(poses, dtype=np.float64)
    J = len(parents)
    if poses.ndim == 2 and poses.shape[1] == 3 * J:
        poses = poses.reshape(len(poses), J, 3)
    if poses.ndim != 3 or poses.shape[1:] != (J, 3):
        raise ValueError(f"poses must have shape (T, {3 * J}) or (T, {J}, 3); got {poses.shape}")
    T = poses.shape[0]
    if trans is None:
        trans = np.zeros((T, 3))
    trans = np.asarray(trans, dtype=np.float64)
    if trans.shape != (T, 3):
        raise ValueError(f"trans must have shape ({T}, 3); got {trans.shape}")
    R_local = axis_angle_to_matrix(poses)
    R_world = np.empty_like(R_local)
    pos = np.empty((T, J, 3))
    for k, p in enumerate(parents):  # parents precede children in SMPL order
        if p < 0:
            R_world[:, k] = R_local[:, k]
            pos[:, k] = trans + root_rest
        else:
            R_world[:, k] = R_world[:, p] @ R_local[:, k]
            pos[:, k] = pos[:, p] + R_world[:, p] @ offsets[k]
    return pos


def kabsch_rotations(rest: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """Per frame, the rotation that best maps a set of rest vectors onto observed ones.

    Kabsch's method: ``R`` minimises ``sum_i |R rest_i - obs_ti|^2`` (a proper rotation, no
    reflection), used to turn a joint whose children moved into one rotation.

    Parameters
    ----------
    rest : np.ndarray [shape=(n, 3)]
    obs : np.ndarray [shape=(T, n, 3)]

    Returns
    -------
    np.ndarray [shape=(T, 3, 3)]
    """
    H = np.einsum("ni,tnj->tij", rest, obs)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.swapaxes(Vt, 1, 2) @ np.swapaxes(U, 1, 2)))
    D = np.broadcast_to(np.eye(3), H.shape).copy()
    D[:, 2, 2] = d
    return np.swapaxes(Vt, 1, 2) @ D @ np.swapaxes(U, 1, 2)


def rest_pose() -> np.ndarray:
    """The SMPL-24 rest pose, shape (24, 3), metres (a copy)."""
    return REST_POSITIONS.copy()


def bone_lengths(joints: np.ndarray, parents=PARENTS) -> np.ndarray:
    """Length of every bone (joint to parent), shape (..., J-1), metres."""
    joints = np.asarray(joints)
    idx = [k for k, p in enumerate(parents) if p >= 0]
    par = [parents[k] for k in idx]
    return np.linalg.norm(joints[..., idx, :] - joints[..., par, :], axis=-1)


# ------------------------------------------------------- rigid bones and joint completion

def rigid_bones(joints: np.ndarray) -> np.ndarray:
    """Give decoded joints a rigid SMPL-24 skeleton (rest bone lengths, rigid pelvis/chest).

    A decoder predicts each joint on its own, so bones stretch by millimetres from frame to
    frame; a real body does not, and BVH (rotations on fixed offsets) cannot say it. Walking
    the hierarchy from the root: a joint with one child keeps the bone's direction with the
    rest length, ``p_k = p_parent + |offset_k| * unit(q_k - q_parent)``; a joint with several
    children (pelvis, chest) gets the rotation that best fits its children (Kabsch) and places
    them at their rest offsets, so the hips and shoulders stay a rigid frame. The result is
    exactly representable as rotations on the SMPL-24 hierarchy (lossless BVH export).

    Parameters
    ----------
    joints : np.ndarray [shape=(T, 24, 3)]

    Returns
    -------
    np.ndarray [shape=(T, 24, 3)], float32
    """
    q = np.asarray(joints, dtype=np.float64)
    out = np.empty_like(q)
    out[:, 0] = q[:, 0]
    for p, kids in enumerate(children(PARENTS)):
        if not kids:
            continue
        if len(kids) == 1:
            k = kids[0]
            d = q[:, k] - q[:, p]
            n = np.linalg.norm(d, axis=-1, keepdims=True)
            rest = OFFSETS[k] / np.linalg.norm(OFFSETS[k])
            unit = np.where(n > 1e-9, d / np.maximum(n, 1e-12), rest)  # degenerate: rest dir
            out[:, k] = out[:, p] + np.linalg.norm(OFFSETS[k]) * unit
        else:
            A = OFFSETS[kids]                                  # (n, 3) rest offsets
            R = kabsch_rotations(A, q[:, kids] - q[:, p][:, None])   # maps A onto the observed
            out[:, kids] = out[:, p][:, None] + np.einsum("tij,nj->tni", R, A)
    return out.astype(np.float32)


#: Joints every mapping must find in the source; the rest can be estimated.
_REQUIRED = ("lhip", "rhip", "lknee", "rknee", "lankle", "rankle", "lshoulder", "rshoulder",
             "lelbow", "relbow", "lwrist", "rwrist")

_REST = {n: REST_POSITIONS[i] for n, i in JOINT_INDEX.items()}
_MID_HIP_Y = 0.5 * (_REST["lhip"][1] + _REST["rhip"][1])
#: Heights along the spine chain above the mid-hip point in the SMPL rest pose (metres):
#: missing chain joints are placed between present ones at these proportions.
_CHAIN = ("root", "belly", "spine", "chest", "neck", "head")
_CHAIN_H = {n: _REST[n][1] - _MID_HIP_Y for n in _CHAIN}


def _collar_weights(side: str) -> tuple[float, float]:
    """(a, b) with collar ~ chest + a (shoulder - chest) + b (neck - chest), least squares on
    the SMPL rest pose: where a source has no clavicle joint."""
    c = _REST["chest"]
    A = np.stack([_REST[f"{side}shoulder"] - c, _REST["neck"] - c], axis=1)
    ab, *_ = np.linalg.lstsq(A, _REST[f"{side}inshoulder"] - c, rcond=None)
    return float(ab[0]), float(ab[1])


def complete_smpl24(found: Mapping[str, np.ndarray],
                    extra: Mapping[str, np.ndarray] | None = None,
                    ) -> tuple[np.ndarray, dict[str, str]]:
    """Fill the SMPL-24 joints a source skeleton lacks, from the ones it has.

    Rules (each recorded in the returned ``how``), derived from the SMPL rest pose:

    * ``root`` (pelvis): on the line from the mid-hip point to the lowest spine joint found,
      at SMPL's proportion (the pelvis sits above the hip joints).
    * ``belly``/``spine``/``chest``/``neck``: between the nearest chain joints found below
      and above, at SMPL's height proportions.
    * ``head``: above the neck, continuing chest->neck at SMPL's proportion.
    * ``linshoulder``/``rinshoulder`` (clavicles): the least-squares combination of
      chest->shoulder and chest->neck that gives SMPL's clavicle.
    * ``ltoes``/``rtoes``: ``extra['ltoes']`` if given (a foot End Site), else 13 cm ahead of
      and 6 cm below the ankle, scaled by leg length, along the body's forward direction.
    * ``lhand``/``rhand``: ``extra['lhand']`` if given (finger bases, a wrist End Site), else
      the forearm continued by 1/3 (SMPL's hand/forearm ratio).

    Parameters
    ----------
    found : mapping of SMPL joint name -> np.ndarray [shape=(T, 3)]
        Joints the source has. ``lhip rhip lknee rknee lankle rankle lshoulder rshoulder lelbow
        relbow lwrist rwrist`` and one of ``neck``/``head`` are required.
    extra : mapping, optional
        Source-specific estimates for ``ltoes rtoes lhand rhand``, used when ``found`` lacks
        them.

    Returns
    -------
    joints : np.ndarray [shape=(T, 24, 3)]
    how : dict
        For every joint estimated here, how.

    Raises
    ------
    FormatError
        If a required joint is missing (the message lists them).
    """
    J = {k: np.asarray(v, dtype=np.float64) for k, v in found.items()}
    extra = dict(extra or {})
    missing = [n for n in _REQUIRED if n not in J]
    if "neck" not in J and "head" not in J:
        missing.append("neck or head")
    if missing:
        raise FormatError(f"cannot map onto SMPL-24: no source joint for {', '.join(missing)}")
    how: dict[str, str] = {}
    mid_hip = 0.5 * (J["lhip"] + J["rhip"])
    H = dict(_CHAIN_H)

    if "root" not in J:
        top = next(n for n in _CHAIN[1:] if n in J)
        J["root"] = mid_hip + H["root"] / H[top] * (J[top] - mid_hip)
        how["root"] = f"mid-hip -> {top} at {H['root'] / H[top]:.2f} (SMPL proportion)"
    if "head" not in J:
        below = "chest" if "chest" in J else "spine" if "spine" in J else "root"
        f = (H["head"] - H["neck"]) / (H["neck"] - H[below])
        J["head"] = J["neck"] + f * (J["neck"] - J[below])
        how["head"] = f"neck + {f:.2f} x ({below} -> neck)"
    for n in ("belly", "spine", "chest", "neck"):
        if n in J:
            continue
        i = _CHAIN.index(n)
        lo = next(m for m in reversed(_CHAIN[:i]) if m in J)
        hi = next(m for m in _CHAIN[i + 1:] if m in J)
        f = (H[n] - H[lo]) / (H[hi] - H[lo])
        J[n] = J[lo] + f * (J[hi] - J[lo])
        how[n] = f"between {lo} and {hi} at {f:.2f}"
    for s in "lr":
        if f"{s}inshoulder" not in J:
            a, b = _collar_weights(s)
            c = J["chest"]
            J[f"{s}inshoulder"] = c + a * (J[f"{s}shoulder"] - c) + b * (J["neck"] - c)
            how[f"{s}inshoulder"] = f"chest + {a:.2f} (chest->shoulder) + {b:.2f} (chest->neck)"
    leg = np.median(np.linalg.norm(J["lknee"] - J["lhip"], axis=-1)
                    + np.linalg.norm(J["lankle"] - J["lknee"], axis=-1))
    leg_smpl = (np.linalg.norm(_REST["lknee"] - _REST["lhip"])
                + np.linalg.norm(_REST["lankle"] - _REST["lknee"]))
    up = J["neck"] - mid_hip
    up /= np.maximum(np.linalg.norm(up, axis=-1, keepdims=True), 1e-9)
    fwd = np.cross(J["lhip"] - J["rhip"], up)
    fwd /= np.maximum(np.linalg.norm(fwd, axis=-1, keepdims=True), 1e-9)
    for s in "lr":
        toes, hand = f"{s}toes", f"{s}hand"
        if toes not in J:
            if toes in extra:
                J[toes] = np.asarray(extra[toes], dtype=np.float64)
                how[toes] = extra.get(f"{toes}_how", "source estimate")
            else:
                k = leg / leg_smpl
                J[toes] = J[f"{s}ankle"] + k * (0.13 * fwd - 0.06 * up)
                how[toes] = "ankle + 13 cm forward, 6 cm down (scaled by leg length)"
        if hand not in J:
            if hand in extra:
                J[hand] = np.asarray(extra[hand], dtype=np.float64)
                how[hand] = extra.get(f"{hand}_how", "source estimate")
            else:
                J[hand] = J[f"{s}wrist"] + (J[f"{s}wrist"] - J[f"{s}elbow"]) / 3.0
                how[hand] = "forearm continued by 1/3"
    joints = np.stack([J[n] for n in JOINT_NAMES], axis=1)
    return joints, how
