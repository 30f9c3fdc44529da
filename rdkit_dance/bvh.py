"""BVH motion files: read any skeleton onto SMPL-24, write SMPL-24 with per-bone rotations.

Reading (SPEC section 2, "Readers"): :func:`parse_bvh` turns the text into a hierarchy and a
channel table (any channel order, rotation and position channels on any joint, End Sites, any
frame time); :func:`bvh_forward_kinematics` gives world positions of every joint and End Site;
:func:`read_bvh` maps the skeleton onto SMPL-24 by joint names (CMU/Daz, Mixamo, CMU ASF,
SMPL names and our own writer's names), fills SMPL joints the source lacks
(:func:`complete_smpl24`), turns it y-up, scales it to metres and returns a
:class:`~rdkit_dance.motion.Dance`.

Writing (SPEC section 2, "Writers"): :func:`write_bvh` puts joint positions on the SMPL-24
hierarchy as per-bone rotations (:func:`positions_to_rotations`, an analytic inverse
kinematics), so Blender, Maya and Unity importers get a normal skinned-skeleton animation.

Conventions, the ones most BVH readers (Blender's, Holden's BVH.py) use:

* rotation channels compose in the order listed: ``Zrotation Xrotation Yrotation`` means
  ``R = Rz @ Rx @ Ry`` (degrees); a joint's world rotation is its parent's times its own;
* a joint's position channels, where present, *replace* the matching OFFSET component (files
  that give every joint six channels repeat the offsets there, so adding would double them);
* an End Site is kept as an extra node named ``<joint>_end``.
"""
from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .formats import FormatError
from .motion import Dance, MotionError, validate_joints
from .skeleton import (JOINT_NAMES, NUM_JOINTS, OFFSETS, PARENTS, REST_POSITIONS,
                       axis_angle_to_matrix, children)

__all__ = [
    "BvhData", "parse_bvh", "bvh_forward_kinematics", "read_bvh", "write_bvh",
    "positions_to_rotations", "euler_to_matrix", "matrix_to_euler", "complete_smpl24",
    "detect_profile", "PROFILES", "figure_size",
]

_AXES = {"X": 0, "Y": 1, "Z": 2}
_CHANNELS = {f"{a}{kind}": (kind, _AXES[a]) for a in "XYZ" for kind in ("position", "rotation")}


# ============================================================================ parsing
@dataclass
class BvhData:
    """A parsed BVH file: the hierarchy (joints and End Sites as nodes) and the motion table.

    Attributes
    ----------
    names : list of str
        Node names; End Sites are ``'<parent>_end'``.
    parents : list of int
        Parent node index, -1 for a root (parents precede children).
    offsets : np.ndarray [shape=(N, 3)]
        OFFSET of each node from its parent, file units.
    channels : list of list of str
        Channel names of each node (empty for End Sites).
    channel_start : list of int
        Column of each node's first channel in :attr:`motion`.
    is_end : list of bool
        Whether the node is an End Site.
    frame_time : float
        Seconds per frame.
    motion : np.ndarray [shape=(T, C)], float64
        Channel values per frame (degrees for rotations, file units for positions).
    path : str
        Where it came from (for messages).
    """

    names: list[str]
    parents: list[int]
    offsets: np.ndarray
    channels: list[list[str]]
    channel_start: list[int]
    is_end: list[bool]
    frame_time: float
    motion: np.ndarray
    path: str = "<bvh>"

    @property
    def n_frames(self) -> int:
        return int(self.motion.shape[0])

    @property
    def fps(self) -> float:
        """Frames per second, snapped to a whole number when within 0.05 % of one (BVH files
        round the frame time to 6 digits: 0.008333 s is 120 fps, not 120.005; 29.97 stays)."""
        fps = 1.0 / self.frame_time
        return float(round(fps)) if abs(fps - round(fps)) < 5e-4 * fps else fps

    def index(self, name: str) -> int:
        return self.names.index(name)


class _Tokens:
    """Hierarchy tokens with their line numbers; ROOT/JOINT names keep inner spaces."""

    def __init__(self, lines: list[str], path: str, first_line: int = 1):
        self.path = path
        self.items: list[tuple[str, int]] = []
        self.motion_line: int | None = None
        for n, raw in enumerate(lines, start=first_line):
            toks = raw.split()
            if not toks:
                continue
            head = toks[0]
            if head == "MOTION":
                self.motion_line = n
                break
            if head in ("ROOT", "JOINT"):
                rest = [t for t in toks[1:] if t != "{"]
                if not rest:
                    raise FormatError(f"{path}: line {n}: {head} without a joint name")
                self.items.append((head, n))
                self.items.append(("\0" + " ".join(rest), n))  # \0 marks a name token
                if toks[-1] == "{" and len(toks) > 2:
                    self.items.append(("{", n))
                continue
            if head == "End":
                self.items.append(("End", n))
                toks = toks[1:]
            for t in toks:
                # "{" and "}" may be glued to other tokens in hand-edited files.
                for part in re.split(r"([{}])", t):
                    if part:
                        self.items.append((part, n))
        self.pos = 0

    def peek(self) -> tuple[str, int]:
        if self.pos >= len(self.items):
            last = self.items[-1][1] if self.items else 0
            return ("<end of hierarchy>", (self.motion_line or last + 1))
        return self.items[self.pos]

    def take(self) -> tuple[str, int]:
        tok = self.peek()
        self.pos += 1
        return tok

    def expect(self, want: str, context: str) -> int:
        tok, n = self.take()
        if tok != want:
            raise FormatError(f"{self.path}: line {n}: expected {want!r} {context}, "
                              f"found {_show(tok)}")
        return n

    def number(self, context: str) -> float:
        tok, n = self.take()
        try:
            v = float(tok)
        except ValueError:
            raise FormatError(f"{self.path}: line {n}: expected a number {context}, "
                              f"found {_show(tok)}") from None
        if not math.isfinite(v):
            raise FormatError(f"{self.path}: line {n}: {tok} {context} is not finite")
        return v


def _show(tok: str) -> str:
    return repr(tok[1:]) if tok.startswith("\0") else repr(tok) if not tok.startswith("<") else tok


def parse_bvh(path: str | Path) -> BvhData:
    """Parse a BVH file without interpreting it.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    BvhData

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    FormatError
        On anything malformed; the message names the file, the line and the problem
        (missing HIERARCHY or MOTION, unbalanced braces, a CHANNELS count that does not match
        the names listed, an unknown channel, a non-numeric or non-finite value, a frame with
        the wrong number of values, fewer frames than ``Frames:`` says).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    raw = path.read_bytes()
    if b"\0" in raw[:4096]:
        raise FormatError(f"{path}: binary data, not a BVH text file")
    text = raw.decode("utf-8", errors="replace")
    lines = text.splitlines()
    where = str(path)

    first = next(((n, ln.split()[0]) for n, ln in enumerate(lines, 1) if ln.strip()), None)
    if first is None:
        raise FormatError(f"{where}: empty file")
    if first[1] != "HIERARCHY":
        raise FormatError(f"{where}: line {first[0]}: expected 'HIERARCHY' (the first word of "
                          f"a BVH file), found {first[1][:40]!r}")
    tokens = _Tokens(lines[first[0]:], where, first_line=first[0] + 1)

    names: list[str] = []
    parents: list[int] = []
    offsets: list[tuple[float, float, float]] = []
    channels: list[list[str]] = []
    is_end: list[bool] = []

    def node(parent: int, kind: str, name: str, line: int) -> None:
        idx = len(names)
        names.append(name)
        parents.append(parent)
        offsets.append((0.0, 0.0, 0.0))
        channels.append([])
        is_end.append(kind == "End")
        tokens.expect("{", f"after {kind} {name}")
        have_offset = False
        while True:
            tok, n = tokens.take()
            if tok == "}":
                break
            if tok == "OFFSET":
                offsets[idx] = tuple(tokens.number(f"in OFFSET of {name}") for _ in range(3))
                have_offset = True
            elif tok == "CHANNELS" and kind != "End":
                count_tok, cn = tokens.take()
                try:
                    count = int(count_tok)
                except ValueError:
                    raise FormatError(f"{where}: line {cn}: CHANNELS of {name} needs a count, "
                                      f"found {_show(count_tok)}") from None
                if not 0 <= count <= 64:
                    raise FormatError(f"{where}: line {cn}: CHANNELS count {count} of {name} "
                                      "is out of range")
                chans = []
                while len(chans) < count and tokens.peek()[0] in _CHANNELS:
                    chans.append(tokens.take()[0])
                if len(chans) != count:
                    nxt, nn = tokens.peek()
                    if nn == cn and not nxt.startswith("\0") and nxt not in ("{", "}"):
                        raise FormatError(f"{where}: line {nn}: unknown channel {_show(nxt)} "
                                          f"in {name} (use Xposition ... Zrotation)")
                    raise FormatError(f"{where}: line {cn}: CHANNELS of {name} says {count} "
                                      f"but lists {len(chans)} channel names")
                channels[idx] = chans
            elif tok in ("JOINT", "End") and kind != "End":
                if tok == "End":
                    site, sn = tokens.take()
                    if site != "Site":
                        raise FormatError(f"{where}: line {sn}: expected 'End Site', found "
                                          f"'End {_show(site)[1:-1]}'")
                    node(idx, "End", f"{name}_end", sn)
                else:
                    child, cl = tokens.take()
                    node(idx, "JOINT", child[1:], cl)
            elif tok.startswith("<end"):
                raise FormatError(f"{where}: line {n}: {kind} {name} (opened on line {line}) "
                                  "is never closed: missing '}' (or the file is truncated)")
            else:
                raise FormatError(f"{where}: line {n}: unexpected {_show(tok)} in {kind} "
                                  f"{name}")
        if not have_offset:
            raise FormatError(f"{where}: line {line}: {kind} {name} has no OFFSET")

    while True:
        tok, n = tokens.take()
        if tok.startswith("<end"):
            break
        if tok != "ROOT":
            raise FormatError(f"{where}: line {n}: expected ROOT or MOTION, found {_show(tok)}")
        name, ln = tokens.take()
        node(-1, "ROOT", name[1:], ln)
    if not names:
        raise FormatError(f"{where}: HIERARCHY has no ROOT joint")
    if tokens.motion_line is None:
        raise FormatError(f"{where}: no MOTION section (file truncated after the hierarchy?)")

    channel_start, col = [], 0
    for ch in channels:
        channel_start.append(col)
        col += len(ch)
    n_channels = col

    # ---- MOTION: "Frames: N", "Frame Time: t", then one line of values per frame.
    body = [(n, ln) for n, ln in enumerate(lines[tokens.motion_line:], tokens.motion_line + 1)
            if ln.strip()]
    if len(body) < 2:
        raise FormatError(f"{where}: line {tokens.motion_line}: MOTION needs 'Frames:' and "
                          "'Frame Time:' lines")
    (fn, fline), (tn, tline) = body[0], body[1]
    m = re.match(r"\s*Frames:\s*(\S+)\s*$", fline)
    if not m:
        raise FormatError(f"{where}: line {fn}: expected 'Frames: N', found {fline.strip()[:40]!r}")
    try:
        n_frames = int(m.group(1))
    except ValueError:
        raise FormatError(f"{where}: line {fn}: frame count {m.group(1)!r} is not an "
                          "integer") from None
    if n_frames <= 0:
        raise FormatError(f"{where}: line {fn}: Frames: {n_frames}; a dance needs at least "
                          "one frame")
    m = re.match(r"\s*Frame\s+Time:\s*(\S+)\s*$", tline)
    if not m:
        raise FormatError(f"{where}: line {tn}: expected 'Frame Time: seconds', found "
                          f"{tline.strip()[:40]!r}")
    try:
        frame_time = float(m.group(1))
    except ValueError:
        frame_time = float("nan")
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise FormatError(f"{where}: line {tn}: Frame Time {m.group(1)!r} must be a positive "
                          "number of seconds")
    data = body[2:]
    if len(data) < n_frames:
        last = data[-1][0] if data else tn
        raise FormatError(f"{where}: line {last}: truncated motion: 'Frames: {n_frames}' "
                          f"(line {fn}) but only {len(data)} frame lines follow")
    if len(data) > n_frames:
        warnings.warn(f"{where}: {len(data) - n_frames} lines after the {n_frames} frames "
                      "that 'Frames:' declares are ignored", stacklevel=2)
        data = data[:n_frames]
    rows = [ln.split() for _, ln in data]
    for i, (row, (n, _)) in enumerate(zip(rows, data)):
        if len(row) != n_channels:
            raise FormatError(f"{where}: line {n}: frame {i} has {len(row)} values, the "
                              f"hierarchy declares {n_channels} channels")
    try:
        motion = np.array(rows, dtype=np.float64).reshape(n_frames, n_channels)
    except ValueError:
        for i, (row, (n, _)) in enumerate(zip(rows, data)):
            for tok in row:
                try:
                    float(tok)
                except ValueError:
                    raise FormatError(f"{where}: line {n}: non-numeric value {tok[:20]!r} in "
                                      f"frame {i}") from None
        raise
    bad = ~np.isfinite(motion)
    if bad.any():
        i = int(np.nonzero(bad.any(axis=1))[0][0])
        raise FormatError(f"{where}: line {data[i][0]}: non-finite value (nan/inf) in frame {i}")
    return BvhData(names, parents, np.asarray(offsets, dtype=np.float64), channels,
                   channel_start, is_end, frame_time, motion, where)


# ============================================================================ rotations
def _axis_matrix(axis: int, angle: np.ndarray) -> np.ndarray:
    """Rotation about coordinate axis 0/1/2 by ``angle`` radians, shape (..., 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(np.shape(angle) + (3, 3))
    p, q = (axis + 1) % 3, (axis + 2) % 3
    R[..., axis, axis] = 1.0
    R[..., p, p] = c
    R[..., q, q] = c
    R[..., q, p] = s
    R[..., p, q] = -s
    return R


def euler_to_matrix(angles: np.ndarray, order: str = "ZXY", degrees: bool = True) -> np.ndarray:
    """Rotation matrices from Euler angles in BVH order (``'ZXY'``: ``R = Rz @ Rx @ Ry``).

    Parameters
    ----------
    angles : np.ndarray [shape=(..., 3)]
        Angles about the axes in ``order``, in that order.
    order : str
        Any sequence of three axes, e.g. ``'ZXY'``, ``'XYZ'``.
    degrees : bool
        Angles in degrees (BVH) rather than radians.

    Returns
    -------
    np.ndarray [shape=(..., 3, 3)]
    """
    a = np.asarray(angles, dtype=np.float64)
    if degrees:
        a = np.deg2rad(a)
    R = _axis_matrix(_AXES[order[0]], a[..., 0])
    for k in (1, 2):
        R = R @ _axis_matrix(_AXES[order[k]], a[..., k])
    return R


def matrix_to_euler(R: np.ndarray, order: str = "ZXY", degrees: bool = True) -> np.ndarray:
    """Inverse of :func:`euler_to_matrix` for Tait-Bryan orders (three distinct axes).

    The middle angle is in [-90, 90] degrees; at gimbal lock (middle angle +-90) the last
    angle is set to 0 and the first takes the whole rotation about the shared axis.

    Parameters
    ----------
    R : np.ndarray [shape=(..., 3, 3)]
    order : str
        One of ``XYZ XZY YXZ YZX ZXY ZYX``.

    Returns
    -------
    np.ndarray [shape=(..., 3)]
        Angles in ``order`` (degrees unless ``degrees=False``).
    """
    order = order.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise ValueError(f"Euler order must use X, Y and Z once each, got {order!r}")
    i, j, k = (_AXES[c] for c in order)
    e = 1.0 if (j - i) % 3 == 1 else -1.0  # parity of the axis permutation
    R = np.asarray(R, dtype=np.float64)
    sb = np.clip(e * R[..., i, k], -1.0, 1.0)
    beta = np.arcsin(sb)
    alpha = np.arctan2(-e * R[..., j, k], R[..., k, k])
    gamma = np.arctan2(-e * R[..., i, j], R[..., i, i])
    lock = np.abs(sb) > 1.0 - 1e-10
    if np.any(lock):
        # R = R_i(alpha) R_j(beta) with gamma = 0: read alpha from R @ R_j(beta)^T.
        M = R[lock] @ np.swapaxes(_axis_matrix(j, beta[lock]), -1, -2)
        p, q = (i + 1) % 3, (i + 2) % 3
        alpha[lock] = np.arctan2(M[..., q, p], M[..., p, p])
        gamma[lock] = 0.0
    out = np.stack([alpha, beta, gamma], axis=-1)
    return np.rad2deg(out) if degrees else out


# ============================================================================ FK
def bvh_forward_kinematics(bvh: BvhData, motion: np.ndarray | None = None,
                           ) -> tuple[np.ndarray, np.ndarray]:
    """World positions and rotations of every node of a parsed BVH, in file units.

    Parameters
    ----------
    bvh : BvhData
    motion : np.ndarray [shape=(T, C)], optional
        Channel values; ``bvh.motion`` by default (zeros give the rest pose).

    Returns
    -------
    positions : np.ndarray [shape=(T, N, 3)]
    rotations : np.ndarray [shape=(T, N, 3, 3)]
        World rotation of each node (End Sites: their parent's).
    """
    motion = bvh.motion if motion is None else np.asarray(motion, dtype=np.float64)
    T, N = motion.shape[0], len(bvh.names)
    pos = np.empty((T, N, 3))
    rot = np.empty((T, N, 3, 3))
    for k in range(N):
        t = np.broadcast_to(bvh.offsets[k], (T, 3)).copy()
        R = np.broadcast_to(np.eye(3), (T, 3, 3)).copy()
        for c, ch in enumerate(bvh.channels[k]):
            kind, axis = _CHANNELS[ch]
            v = motion[:, bvh.channel_start[k] + c]
            if kind == "position":
                t[:, axis] = v  # replaces the OFFSET component (module docstring)
            else:
                R = R @ _axis_matrix(axis, np.deg2rad(v))
        p = bvh.parents[k]
        if p < 0:
            pos[:, k] = t
            rot[:, k] = R
        else:
            pos[:, k] = pos[:, p] + np.einsum("tij,tj->ti", rot[:, p], t)
            rot[:, k] = rot[:, p] @ R
    return pos, rot


# ============================================================================ mapping
def _norm(name: str) -> str:
    """Normalised joint name: no namespace (``mixamorig:``), no rig prefix, lower case,
    letters and digits only. ``'mixamorig:LeftUpLeg'`` -> ``'leftupleg'``."""
    n = name.rsplit(":", 1)[-1].lower()
    for prefix in ("m_avg_", "f_avg_", "bip01 ", "bip001 ", "bip01_", "bip001_",
                   "character1_", "mixamorig_"):
        if n.startswith(prefix):
            n = n[len(prefix):]
    return re.sub(r"[^a-z0-9]", "", n)


def _sided(left: dict[str, list[str]]) -> dict[str, list[str]]:
    """Add the right-side entries mirroring left ones (``lshin`` -> ``rshin``,
    ``leftleg`` -> ``rightleg``)."""
    out = dict(left)
    for smpl, names in left.items():
        if smpl.startswith("l") and "r" + smpl[1:] in JOINT_NAMES:
            out["r" + smpl[1:]] = ["right" + n[4:] if n.startswith("left") else
                                   "r" + n[1:] for n in names]
    return out


#: Joint-name profiles: SMPL-24 joint -> candidate source names (normalised, see _norm),
#: tried in order; a source joint is used once. Joints not listed (or not found) are filled
#: by :func:`complete_smpl24`.
PROFILES: dict[str, dict[str, list[str]]] = {
    # Our own writer (write_bvh): SMPL-24 names as they are.
    "rdkit": {n: [n] for n in JOINT_NAMES},
    # SMPL / SMPL-X names (L_Hip, m_avg_L_Hip, left_hip). Beware: SMPL's "L_Foot" is the toe
    # and "L_Shoulder" the arm, unlike Mixamo's.
    "smpl": _sided({
        "root": ["pelvis"], "lhip": ["lhip", "lefthip"], "belly": ["spine1"],
        "lknee": ["lknee", "leftknee"], "spine": ["spine2"], "lankle": ["lankle", "leftankle"],
        "chest": ["spine3"], "ltoes": ["lfoot", "leftfoot"], "neck": ["neck"],
        "linshoulder": ["lcollar", "leftcollar"], "head": ["head"],
        "lshoulder": ["lshoulder", "leftshoulder"], "lelbow": ["lelbow", "leftelbow"],
        "lwrist": ["lwrist", "leftwrist"], "lhand": ["lhand", "lefthand"],
    }),
    # CMU "Daz-friendly" conversion and Daz/Poser figures (Genesis 1-3 names too). The root
    # is not the Daz "hip": SMPL's pelvis sits higher above the hip joints, so it is placed
    # by complete_smpl24. Daz "lHand" is the wrist; the SMPL hand comes from the fingers.
    "daz": _sided({
        "lhip": ["lthigh", "lthighbend"], "belly": ["abdomen", "abdomenlower"],
        "lknee": ["lshin"], "spine": ["abdomen2", "abdomenupper", "chest"],
        "lankle": ["lfoot"], "chest": ["chestlower", "chest", "chestupper"],
        "ltoes": ["ltoe", "ltoes"], "neck": ["neck", "necklower"],
        "linshoulder": ["lcollar"], "head": ["head"],
        "lshoulder": ["lshldr", "lshldrbend"], "lelbow": ["lforearm", "lforearmbend"],
        "lwrist": ["lhand"],
    }),
    # Mixamo (mixamorig:Hips ...), Unity humanoid exports and the CMU MotionBuilder-friendly
    # conversion (Hips LowerBack Spine Spine1 Neck Neck1 Head LeftUpLeg ...).
    "mixamo": _sided({
        "root": ["hips"], "lhip": ["leftupleg"], "belly": ["lowerback", "spine"],
        "lknee": ["leftleg"], "spine": ["spine", "spine1"], "lankle": ["leftfoot"],
        "chest": ["spine1", "spine2"], "ltoes": ["lefttoebase", "lefttoe"],
        "neck": ["neck"], "linshoulder": ["leftshoulder"], "head": ["head"],
        "lshoulder": ["leftarm"], "lelbow": ["leftforearm"], "lwrist": ["lefthand"],
    }),
    # CMU ASF bone names (joints sit at the start of each bone).
    "cmu": _sided({
        "root": ["root"], "lhip": ["lfemur"], "belly": ["lowerback"], "lknee": ["ltibia"],
        "spine": ["upperback"], "lankle": ["lfoot"], "chest": ["thorax"], "ltoes": ["ltoes"],
        "neck": ["lowerneck"], "linshoulder": ["lclavicle"], "head": ["head", "upperneck"],
        "lshoulder": ["lhumerus"], "lelbow": ["lradius"], "lwrist": ["lwrist"],
        "lhand": ["lhand"],
    }),
}

#: Joints every mapping must find in the source; the rest can be estimated.
_REQUIRED = ("lhip", "rhip", "lknee", "rknee", "lankle", "rankle", "lshoulder", "rshoulder",
             "lelbow", "relbow", "lwrist", "rwrist")

_IDX = {n: i for i, n in enumerate(JOINT_NAMES)}
_REST = {n: REST_POSITIONS[i] for n, i in _IDX.items()}
_MID_HIP_Y = 0.5 * (_REST["lhip"][1] + _REST["rhip"][1])
#: Heights along the spine chain above the mid-hip point in the SMPL rest pose (metres):
#: missing chain joints are placed between present ones at these proportions.
_CHAIN = ("root", "belly", "spine", "chest", "neck", "head")
_CHAIN_H = {n: _REST[n][1] - _MID_HIP_Y for n in _CHAIN}
#: Leg (hip-knee-ankle) plus spine (root..head) length of the SMPL rest skeleton, metres:
#: the yardstick for units and size (:func:`figure_size`).
_SMPL_SIZE = float(
    np.mean([np.linalg.norm(_REST[f"{s}knee"] - _REST[f"{s}hip"])
             + np.linalg.norm(_REST[f"{s}ankle"] - _REST[f"{s}knee"]) for s in "lr"])
    + sum(np.linalg.norm(_REST[b] - _REST[a]) for a, b in zip(_CHAIN[:-1], _CHAIN[1:])))


def _collar_weights(side: str) -> tuple[float, float]:
    """(a, b) with collar ~ chest + a (shoulder - chest) + b (neck - chest), least squares on
    the SMPL rest pose: where a source has no clavicle joint."""
    c = _REST["chest"]
    A = np.stack([_REST[f"{side}shoulder"] - c, _REST["neck"] - c], axis=1)
    ab, *_ = np.linalg.lstsq(A, _REST[f"{side}inshoulder"] - c, rcond=None)
    return float(ab[0]), float(ab[1])


def detect_profile(names: list[str]) -> tuple[str, int]:
    """The profile whose names match most of ``names``; returns ``(profile, matches)``."""
    have = {_norm(n) for n in names}
    best, score = "rdkit", -1
    for prof, table in PROFILES.items():
        s = sum(any(c in have for c in cands) for cands in table.values())
        if s > score:
            best, score = prof, s
    return best, score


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


def _map_bvh(bvh: BvhData, pos: np.ndarray, mapping: str | Mapping[str, str]
             ) -> tuple[np.ndarray, str, dict[str, str]]:
    """Map BVH node positions (T, N, 3) onto SMPL-24; returns joints, profile, how."""
    real = [i for i in range(len(bvh.names)) if not bvh.is_end[i]]
    by_norm: dict[str, int] = {}
    for i in real:
        by_norm.setdefault(_norm(bvh.names[i]), i)
    user: dict[str, str] = {}
    if isinstance(mapping, Mapping):
        user = dict(mapping)
        unknown = [k for k in user if k not in _IDX]
        if unknown:
            raise FormatError(f"{bvh.path}: mapping names unknown SMPL-24 joints "
                              f"{unknown}; known: {', '.join(JOINT_NAMES)}")
        profile, score = detect_profile([bvh.names[i] for i in real])
    elif mapping == "auto":
        profile, score = detect_profile([bvh.names[i] for i in real])
    elif mapping in PROFILES:
        profile, score = mapping, 1
    else:
        raise FormatError(f"mapping must be 'auto', 'none', one of {sorted(PROFILES)} or a "
                          f"dict {{smpl_joint: bvh_joint}}; got {mapping!r}")
    table = PROFILES[profile]
    found: dict[str, np.ndarray] = {}
    src: dict[str, int] = {}
    how: dict[str, str] = {}
    used: set[int] = set()
    for smpl in JOINT_NAMES:
        if smpl in user:
            if user[smpl] not in bvh.names:
                raise FormatError(f"{bvh.path}: mapping {smpl} -> {user[smpl]!r}: no such "
                                  f"joint in the file")
            i = bvh.names.index(user[smpl])
        else:
            i = next((by_norm[c] for c in table.get(smpl, []) if c in by_norm
                      and by_norm[c] not in used), None)
            if i is None:
                continue
        used.add(i)
        src[smpl] = i
        found[smpl] = pos[:, i]
        how[smpl] = bvh.names[i]
    # Source-specific estimates for toes and hands: the foot's / wrist's own children.
    kids = [[] for _ in bvh.names]
    for i, p in enumerate(bvh.parents):
        if p >= 0:
            kids[p].append(i)
    extra: dict[str, Any] = {}
    for s in "lr":
        if f"{s}ankle" in src:
            ch = kids[src[f"{s}ankle"]]
            if ch:
                extra[f"{s}toes"] = pos[:, ch[0]]
                extra[f"{s}toes_how"] = f"child of {bvh.names[src[f'{s}ankle']]}: {bvh.names[ch[0]]}"
        if f"{s}wrist" in src:
            ch = kids[src[f"{s}wrist"]]
            fingers = [c for c in ch if not bvh.is_end[c] and "thumb" not in _norm(bvh.names[c])]
            ends = [c for c in ch if bvh.is_end[c]]
            pick = fingers or ends or [c for c in ch]
            if pick:
                extra[f"{s}hand"] = pos[:, pick].mean(axis=1)
                extra[f"{s}hand_how"] = "mean of " + ", ".join(bvh.names[c] for c in pick)
    try:
        joints, filled = complete_smpl24(found, extra)
    except FormatError as exc:
        looks = (f"skeleton looks like {profile!r}" if score > 0 else
                 f"no joint name matches a known skeleton ({', '.join(PROFILES)})")
        raise FormatError(f"{bvh.path}: {exc} ({looks}; pass "
                          "mapping={'lknee': 'YourKneeJoint', ...})") from None
    how.update(filled)
    return joints, profile, how


# ============================================================================ size and axes
def figure_size(joints: np.ndarray) -> float:
    """Pose-independent size of an SMPL-24 figure: leg (hip-knee-ankle, mean of both) plus
    spine (root-belly-spine-chest-neck-head) path length, median over frames. The SMPL rest
    skeleton measures 1.46 (metres)."""
    j = np.asarray(joints, dtype=np.float64)
    seg = lambda a, b: np.linalg.norm(j[:, _IDX[b]] - j[:, _IDX[a]], axis=-1)  # noqa: E731
    leg = 0.5 * sum(seg(f"{s}hip", f"{s}knee") + seg(f"{s}knee", f"{s}ankle") for s in "lr")
    spine = sum(seg(a, b) for a, b in zip(_CHAIN[:-1], _CHAIN[1:]))
    return float(np.median(leg + spine))


_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
#: Figures whose size (in metres) is within this ratio of SMPL's count as adult-sized;
#: 'auto' scaling brings others to SMPL size (a warning says so).
_ADULT = (0.85, 1.2)


def _auto_scale(size: float, scale: Any, where: str) -> tuple[float, str, bool]:
    """(factor file->metres, units name, resized?) for a figure of ``size`` file units."""
    if size <= 0 or not math.isfinite(size):
        raise FormatError(f"{where}: degenerate skeleton (zero size); cannot scale it")
    if isinstance(scale, (int, float)) and not isinstance(scale, bool):
        if not (math.isfinite(scale) and scale > 0):
            raise FormatError(f"scale must be a positive number, got {scale}")
        return float(scale), "given", False
    if scale not in ("auto", "units", "smpl"):
        raise FormatError(f"scale must be 'auto', 'units', 'smpl' or a number; got {scale!r}")
    unit = min(_UNITS, key=lambda u: abs(math.log(size * _UNITS[u] / _SMPL_SIZE)))
    factor = _UNITS[unit]
    if scale == "units":
        return factor, unit, False
    ratio = size * factor / _SMPL_SIZE
    if scale == "smpl" or not _ADULT[0] <= ratio <= _ADULT[1]:
        if scale == "auto":
            warnings.warn(f"{where}: the figure measures {ratio:.2f} x the SMPL body in {unit}; "
                          "scaled to SMPL size (pass scale='units' to keep its size)",
                          stacklevel=3)
        return _SMPL_SIZE / size, f"{unit}, resized to SMPL", True
    return factor, unit, False


def _up_rotation(joints: np.ndarray, up: str) -> tuple[np.ndarray, str]:
    """Rotation taking the figure's up axis to +y, and the axis found ('+y', '+z', ...)."""
    axes = {"+x": (0, 1), "-x": (0, -1), "+y": (1, 1), "-y": (1, -1), "+z": (2, 1), "-z": (2, -1)}
    if up == "auto":
        v = np.median(joints[:, _IDX["head"]] - 0.5 * (joints[:, _IDX["lankle"]]
                                                       + joints[:, _IDX["rankle"]]), axis=0)
        a = int(np.argmax(np.abs(v)))
        up = ("+" if v[a] >= 0 else "-") + "xyz"[a]
    key = up if up[0] in "+-" else "+" + up
    if key not in axes:
        raise FormatError(f"up must be 'auto' or one of x, y, z, -x, -y, -z; got {up!r}")
    a, sign = axes[key]
    u = np.zeros(3)
    u[a] = sign
    y = np.array([0.0, 1.0, 0.0])
    if key == "+y":
        return np.eye(3), key
    if key == "-y":
        return np.diag([1.0, -1.0, -1.0]), key  # 180 degrees about x
    axis = np.cross(u, y)
    return axis_angle_to_matrix(axis * (np.pi / 2)), key


# ============================================================================ reading
def read_bvh(path: str | Path, fps: float | None = None, scale: Any = "auto",
             mapping: Any = "auto", up: str = "auto") -> Dance:
    """Read a BVH file as an SMPL-24 dance (metres, y-up).

    Parameters
    ----------
    path : str or Path
    fps : float, optional
        Resample to this rate (e.g. 60, SPEC section 2); the file's own rate otherwise.
    scale : 'auto', 'units', 'smpl' or float
        ``'units'``: detect the units (m, cm, mm, inches) from the figure's size and convert
        to metres. ``'auto'`` (default): the same, then if the figure is not adult-sized
        (0.85-1.2 x the SMPL body) scale it to SMPL size and warn, because every model here
        learns on SMPL-sized bodies. ``'smpl'``: always SMPL size. A number: metres per file
        unit.
    mapping : 'auto', 'none', a profile name or dict
        ``'auto'`` picks the profile of :data:`PROFILES` (rdkit, smpl, daz, mixamo, cmu) whose
        names match best; a dict ``{smpl_joint: bvh_joint}`` overrides single joints;
        ``'none'`` returns every BVH joint and End Site unmapped (J = number of nodes, file
        units, file axes) for inspection.
    up : str
        The file's up axis, ``'auto'`` (from head above ankles over the dance) or
        ``x``/``y``/``z``/``-x``/``-y``/``-z``.

    Returns
    -------
    Dance
        ``meta`` records the source skeleton (profile), the mapping (per SMPL joint: the BVH
        joint or how it was estimated), the source fps, units, scale factor and up axis.

    Raises
    ------
    FormatError
        On a malformed file (see :func:`parse_bvh`) or a skeleton that cannot be mapped.
    """
    path = Path(path)
    bvh = parse_bvh(path)
    pos, _ = bvh_forward_kinematics(bvh)
    meta: dict[str, Any] = {"source": "bvh", "file": str(path), "source_fps": bvh.fps,
                            "source_frames": bvh.n_frames,
                            "source_joints": [n for n, e in zip(bvh.names, bvh.is_end) if not e]}
    if mapping is None or mapping == "none":
        meta.update(source_skeleton="unmapped", joint_names=list(bvh.names))
        dance = Dance(joints=pos, fps=bvh.fps, name=path.stem, meta=meta)
        return dance.resample(fps) if fps else dance
    joints, profile, how = _map_bvh(bvh, pos, mapping)
    R, up_axis = _up_rotation(joints, up)
    joints = joints @ R.T
    factor, units, resized = _auto_scale(figure_size(joints), scale, str(path))
    joints = joints * factor
    meta.update(source_skeleton=profile, mapping=how, units=units, scale=factor,
                resized_to_smpl=resized, up_axis=up_axis)
    try:
        dance = Dance(joints=validate_joints(joints, NUM_JOINTS, str(path)), fps=bvh.fps,
                      name=path.stem, meta=meta)
    except MotionError as exc:
        raise FormatError(str(exc)) from None
    return dance.resample(fps) if fps else dance


# ============================================================================ IK and writing
def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12), n[..., 0]


def _swing(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Smallest rotation taking unit vectors u to v, shape (T, 3, 3) (Rodrigues)."""
    axis = np.cross(u, v)
    s = np.linalg.norm(axis, axis=-1)
    c = np.einsum("ti,ti->t", u, v)
    angle = np.arctan2(s, c)
    ax = axis / np.maximum(s, 1e-12)[:, None]
    flip = (s < 1e-9) & (c < 0)
    if np.any(flip):  # antiparallel: any axis perpendicular to u
        w = np.where(np.abs(u[flip, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        p = np.cross(u[flip], w)
        ax[flip] = p / np.linalg.norm(p, axis=-1, keepdims=True)
    return axis_angle_to_matrix(ax * angle[:, None])


def _kabsch(rest: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """Rotations R (T, 3, 3) minimising sum |R rest_i - obs_ti|^2 over unit directions."""
    H = np.einsum("ni,tnj->tij", rest, obs)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.swapaxes(Vt, 1, 2) @ np.swapaxes(U, 1, 2)))
    D = np.broadcast_to(np.eye(3), H.shape).copy()
    D[:, 2, 2] = d
    return np.swapaxes(Vt, 1, 2) @ D @ np.swapaxes(U, 1, 2)


def _smoothstep(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    t = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _rest_offsets(joints: np.ndarray) -> np.ndarray:
    """SMPL rest offsets with each bone rescaled to the dance's mean length, metres."""
    off = OFFSETS.copy()
    for k, p in enumerate(PARENTS):
        if p >= 0:
            L = np.linalg.norm(joints[:, k] - joints[:, p], axis=-1).mean()
            off[k] = OFFSETS[k] / np.linalg.norm(OFFSETS[k]) * L
    return off


# Hinge joints whose bend plane fixes the twist of the bone above them: (joint, child,
# grandchild, hinge axis in the rest frame). SMPL knees flex about +x; in the T-pose the
# elbows flex the forearm forward (+z), i.e. about -y on the left and +y on the right.
_HINGES = {"lhip": ("lknee", "lankle", (1.0, 0, 0)), "rhip": ("rknee", "rankle", (1.0, 0, 0)),
           "lshoulder": ("lelbow", "lwrist", (0, -1.0, 0)),
           "rshoulder": ("relbow", "rwrist", (0, 1.0, 0))}
# Spine joints take this share of the chest's twist about the spine relative to the pelvis,
# so the upper-body turn is spread over three joints instead of jumping at the chest.
_SPINE_TWIST = {"belly": 1.0 / 3.0, "spine": 2.0 / 3.0}


def positions_to_rotations(joints: np.ndarray, offsets: np.ndarray | None = None,
                           ) -> tuple[np.ndarray, np.ndarray]:
    """Per-bone world rotations that put the SMPL-24 rest skeleton onto joint positions.

    Analytic inverse kinematics, frame by frame (vectorised):

    * joints with several children (pelvis: hips and belly; chest: neck and clavicles): the
      best-fit rotation of the rest child directions onto the observed ones (Kabsch, SVD);
    * joints with one child: the smallest rotation from the parent's frame that points the
      bone at its child, plus a twist about the bone from a second reference, so nothing
      flips: hips and shoulders take the bend plane of the knee / elbow (faded out as the
      limb straightens, where that plane is undefined); belly and spine take 1/3 and 2/3 of
      the chest's twist; the others keep their parent's twist;
    * leaves (head, toes, hands): their parent's rotation.

    Parameters
    ----------
    joints : np.ndarray [shape=(T, 24, 3)]
        SMPL-24 positions, metres.
    offsets : np.ndarray [shape=(24, 3)], optional
        Rest offsets of the hierarchy (default: :func:`_rest_offsets` of ``joints``).

    Returns
    -------
    world : np.ndarray [shape=(T, 24, 3, 3)]
        World rotation of each joint.
    local : np.ndarray [shape=(T, 24, 3, 3)]
        Rotation relative to the parent (``parent_world^T @ world``); the root's is its world.
    """
    P = np.asarray(joints, dtype=np.float64)
    T = P.shape[0]
    off = _rest_offsets(P) if offsets is None else np.asarray(offsets, dtype=np.float64)
    kids = children(PARENTS)
    W = np.empty((T, NUM_JOINTS, 3, 3))
    # Multi-child joints first: they depend only on positions, and the spine twist needs them.
    multi = {k: _kabsch(_unit(off[kids[k]])[0], _unit(P[:, kids[k]] - P[:, k:k + 1])[0])
             for k in range(NUM_JOINTS) if len(kids[k]) > 1}
    x = np.array([1.0, 0.0, 0.0])
    for k, p in enumerate(PARENTS):
        name = JOINT_NAMES[k]
        if k in multi:
            W[:, k] = multi[k]
            continue
        Wp = W[:, p] if p >= 0 else np.broadcast_to(np.eye(3), (T, 3, 3))
        if not kids[k]:
            W[:, k] = Wp
            continue
        c = kids[k][0]
        d, _ = _unit(P[:, c] - P[:, k])
        r, _ = _unit(off[c])
        Ws = _swing(np.einsum("tij,j->ti", Wp, r), d) @ Wp
        target, weight = None, None
        if name in _HINGES:
            c2, g, axis = _IDX[_HINGES[name][0]], _IDX[_HINGES[name][1]], _HINGES[name][2]
            a_, la = _unit(P[:, c2] - P[:, k])
            b_, lb = _unit(P[:, g] - P[:, c2])
            n = np.cross(a_, b_)
            target, weight = n, _smoothstep(np.linalg.norm(n, axis=-1), 0.17, 0.5)
            ref = np.asarray(axis)
        elif name in _SPINE_TWIST:
            f = _SPINE_TWIST[name]
            lat = (1 - f) * np.einsum("tij,j->ti", W[:, 0], x) + f * np.einsum(
                "tij,j->ti", multi[_IDX["chest"]], x)
            target, weight, ref = lat, np.ones(T), x
        if target is not None:
            a = np.einsum("tij,j->ti", Ws, ref)
            a_perp = a - np.einsum("ti,ti->t", a, d)[:, None] * d
            t_perp = target - np.einsum("ti,ti->t", target, d)[:, None] * d
            theta = np.arctan2(np.einsum("ti,ti->t", d, np.cross(a_perp, t_perp)),
                               np.einsum("ti,ti->t", a_perp, t_perp))
            ok = (np.linalg.norm(a_perp, axis=-1) > 1e-6) & (np.linalg.norm(t_perp, axis=-1) > 1e-9)
            theta = np.where(ok, theta * weight, 0.0)
            Ws = axis_angle_to_matrix(d * theta[:, None]) @ Ws
        W[:, k] = Ws
    local = np.empty_like(W)
    for k, p in enumerate(PARENTS):
        local[:, k] = W[:, k] if p < 0 else np.swapaxes(W[:, p], 1, 2) @ W[:, k]
    return W, local


def _fit_offsets(P: np.ndarray) -> np.ndarray:
    """Rest offsets for writing: SMPL directions at the dance's mean bone lengths, except the
    children of the pelvis and chest, which must move rigidly together: they get the dance's
    own mean layout in the joint's frame (two Kabsch/average rounds), so read-back matches."""
    off = _rest_offsets(P)
    kids = children(PARENTS)
    for _ in range(2):
        for k in range(NUM_JOINTS):
            if len(kids[k]) > 1:
                R = _kabsch(_unit(off[kids[k]])[0], _unit(P[:, kids[k]] - P[:, k:k + 1])[0])
                loc = np.einsum("tji,tnj->tni", R, P[:, kids[k]] - P[:, k:k + 1])
                off[kids[k]] = loc.mean(axis=0)
    return off


def write_bvh(dance: Dance, path: str | Path, order: str = "ZXY", units: str = "m") -> Path:
    """Write an SMPL-24 dance as BVH with per-bone rotations (Blender/Maya/Unity import it).

    The hierarchy is SMPL-24 with our joint names (:data:`~rdkit_dance.skeleton.JOINT_NAMES`),
    a T-pose rest built from SMPL's rest directions at the dance's mean bone lengths; the
    root has ``Xposition Yposition Zposition`` and every joint three rotation channels in
    ``order``; values have 6 decimals; ``Frame Time`` is ``1 / fps``. Rotations come from
    :func:`positions_to_rotations`. Beats, codes and genre are not stored (BVH has no place
    for them): keep the ``.npz`` beside it.

    Parameters
    ----------
    dance : Dance
        24 joints (SMPL-24), metres, y-up.
    path : str or Path
    order : str
        Euler order of the rotation channels, ``'ZXY'`` (CMU/Daz, default) or ``'XYZ'``, or
        any Tait-Bryan order.
    units : {'m', 'cm'}
        Length unit written (Blender's default import expects metres; some tools want cm).

    Returns
    -------
    Path
        The file written (atomically: temp file + rename).
    """
    path = Path(path)
    if not isinstance(dance, Dance):
        raise TypeError(f"write_bvh needs a Dance, got {type(dance).__name__}")
    if dance.num_joints != NUM_JOINTS:
        skel = dance.meta.get("skeleton", f"{dance.num_joints} joints")
        raise FormatError(f"{path}: write_bvh needs SMPL-24 joints; this dance has "
                          f"{dance.num_joints} ({skel})")
    order = order.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise FormatError(f"{path}: order must use X, Y and Z once each, got {order!r}")
    if units not in ("m", "cm"):
        raise FormatError(f"{path}: units must be 'm' or 'cm', got {units!r}")
    k_units = 1.0 if units == "m" else 100.0
    P = dance.joints.astype(np.float64)
    off = _fit_offsets(P)
    _, local = positions_to_rotations(P, off)
    euler = matrix_to_euler(local, order)
    # Unwrap each channel over time: the same rotation without 360-degree jumps.
    euler = np.rad2deg(np.unwrap(np.deg2rad(euler), axis=0))

    kids = children(PARENTS)
    rot_ch = " ".join(f"{a}rotation" for a in order)
    out: list[str] = ["HIERARCHY"]
    dfs: list[int] = []  # the motion columns follow the order joints appear in the file

    def fmt(v) -> str:
        return " ".join(f"{x * k_units:.6f}" for x in v)

    def emit(k: int, depth: int) -> None:
        tab = "\t" * depth
        dfs.append(k)
        if k == 0:
            out.append(f"ROOT {JOINT_NAMES[k]}")
            out.append("{")
            out.append(f"\tOFFSET {fmt((0, 0, 0))}")
            out.append(f"\tCHANNELS 6 Xposition Yposition Zposition {rot_ch}")
        else:
            out.append(f"{tab}JOINT {JOINT_NAMES[k]}")
            out.append(f"{tab}{{")
            out.append(f"{tab}\tOFFSET {fmt(off[k])}")
            out.append(f"{tab}\tCHANNELS 3 {rot_ch}")
        if kids[k]:
            for c in kids[k]:
                emit(c, depth + 1)
        else:
            # End Site: where the leaf bone ends (Blender draws the bone to it).
            end = (np.array([0.0, np.linalg.norm(off[k]), 0.0]) if JOINT_NAMES[k] == "head"
                   else 0.5 * off[k])
            out.extend([f"{tab}\tEnd Site", f"{tab}\t{{", f"{tab}\t\tOFFSET {fmt(end)}",
                        f"{tab}\t}}"])
        out.append(f"{tab}}}")

    emit(0, 0)
    out += ["MOTION", f"Frames: {dance.n_frames}", f"Frame Time: {1.0 / dance.fps:.8f}"]
    cols = np.concatenate([P[:, 0] * k_units, euler[:, dfs].reshape(len(P), -1)], axis=1)
    body = "\n".join(" ".join(f"{v:.6f}" for v in row) for row in cols)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(out) + "\n" + body + "\n")
    tmp.replace(path)
    return path
