"""Feet on the floor: the one home for putting a dance on the ground, foot contacts, foot locking.

A decoder predicts every joint of every frame on its own, so a foot that should stand still
on the floor drifts by centimetres per frame ("foot skating"), the most visible flaw of
generated dance (EDGE's PFC score measures it), and the root's height floats and sinks. A
recording, for its part, has its floor wherever the capture put it. From the gentlest to the
strongest (measured in ``docs/motion-cleanup.md``):

1. **On the floor** (:func:`feet_on_floor`): one shift for a whole recording
   (``window_s=None``: the lowest joint to y = 0, what the AIST++ and BVH corpus builders
   do), or a slowly moving floor estimate removed (drift and sinking gone, jumps kept; what
   :func:`rdkit_dance.pipeline.finish_joints` does to every generated dance).
2. **Ground** (:func:`ground_feet`): the lower foot is put on the floor on every frame that
   is not a jump (the decoder's root height floats and sinks by centimetres within a beat).
3. **Detect contacts** (:func:`foot_contacts`): a foot is planted where it is low (within
   ``height`` of the floor) and slow (horizontal speed under ``speed``), for at least
   ``min_frames`` frames.
4. **Lock** (:func:`lock_feet`): during each contact the ankle is held at one place (the
   median of where the decoder put it, sole on the floor) and the foot keeps one direction.
   Outside contacts the *correction* (locked minus decoded) fades out over ``blend`` frames
   with a smoothstep, and between two contacts closer than ``2 * blend`` frames it goes from
   one lock's correction to the next one's, so the foot never jumps. The leg reaches the
   target by two-bone inverse kinematics (:func:`two_bone_ik`: hip fixed, thigh and shin
   lengths kept, the knee in the plane the decoder chose), so every bone keeps its length
   and the result stays exactly representable on the SMPL-24 hierarchy (BVH).

:func:`clean_feet` is steps 2-4 with the measured defaults (what
:func:`rdkit_dance.pipeline.finish_joints` calls after step 1). How grounded a dance is
(contact-foot speed, share of frames on the floor, PFC) is measured by
:func:`rdkit_dance.metrics.ground_stats`, and beat timing by :mod:`rdkit_dance.metrics.timing`:
this module only moves joints.

Only numpy and scipy (``ndimage`` for run-length filters and smoothing) are used.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .errors import MotionError
from .motion import validate_joints
from .skeleton import FPS, JOINT_INDEX, REST_POSITIONS

__all__ = ["feet_on_floor", "foot_heights", "foot_speeds", "foot_contacts", "ground_feet",
           "lock_feet", "clean_feet", "root_from_feet", "two_bone_ik", "FOOT_HEIGHT",
           "FOOT_SPEED", "FOOT_MIN_FRAMES", "FOOT_BLEND", "FOOT_SWITCH", "ROOT_SLOW_S"]

#: A foot closer than this to the floor (metres) may be planted. The procedural training
#: dances keep the lower foot within 3 cm on 100 % of frames.
FOOT_HEIGHT = 0.03
#: ... and slower than this horizontally (m/s). A planted foot of the training dances moves
#: at 0.1-0.3 m/s (pivots, weight shifts, waltz glides); a decoder's planted foot slides at
#: up to ~1.3 m/s, a swinging foot moves at 1.5-4 m/s. Chosen with FOOT_BLEND and
#: FOOT_MIN_FRAMES by the sweep in docs/motion-cleanup.md: at 1.0 the generated waltzes keep
#: 1.2-1.3x their training data's PFC (their planted feet slide at 1.0-1.25 m/s); at 1.25
#: every group is under 0.6x, for 0.6 cm more leg movement; 1.5 makes the legs accelerate
#: harder.
FOOT_SPEED = 1.25
#: Shortest contact kept, frames (shorter gaps between contacts are closed first). With 3,
#: contacts flicker on and off and the worst group's PFC is 1.7x its data's (0.55x with 6).
FOOT_MIN_FRAMES = 6
#: Frames over which a lock fades in and out. 8 rather than 4: the same slide removed with
#: the legs' 99.9th-percentile acceleration 1.2x the decoder's instead of 1.6x.
FOOT_BLEND = 8
#: root_from_feet: the weight goes to the other foot once it is this much lower (metres).
#: On the salsa test split (seeds 0-9, the takes' own beats, the feet's path alone) 0.5, 1
#: and 2 cm gave FID_k 107, 105 and 100 over 10-s windows, within the seeds' spread; at 2 cm
#: a foot already lifting still carries the weight (a walk by forward kinematics loses 6 %
#: of its travel), at 1 cm it travels exactly as far.
FOOT_SWITCH = 0.01
#: root_from_feet: travel slower than this (seconds, a Gaussian's sigma) is the decoder's.
#: The salsa test split, seeds 0-9 each alone, the mean FID_k over 10-s windows with the
#: feet's path alone / 0.5 / 1 / 2 s: 102 / 92 / 93 / 93 on the takes' own beats, 110 / 99 /
#: 101 / 104 to the recordings. The feet alone carry the dancer too far: on the held-out
#: takes' own key motions, interpolated, the root is 0.89 m from where its 10-s window
#: starts, on average, against the dancers' 0.74 (the decoder's path: 0.74).
ROOT_SLOW_S = 0.5

_SIDES = ("l", "r")
_LEG = {s: (JOINT_INDEX[f"{s}hip"], JOINT_INDEX[f"{s}knee"], JOINT_INDEX[f"{s}ankle"],
            JOINT_INDEX[f"{s}toes"]) for s in _SIDES}
#: Height of the ankle joint above the sole in the SMPL rest pose (ankle above toes), m.
_ANKLE_H = float(REST_POSITIONS[JOINT_INDEX["lankle"], 1] - REST_POSITIONS[JOINT_INDEX["ltoes"], 1])
#: Two-bone IK starts easing the reach limit at this fraction of the leg's full length, so a
#: lock that asks for a straight leg straightens the knee smoothly instead of snapping it.
_SOFT_REACH = 0.97
#: Frames a jump's take-off or landing may be widened by (ground_feet).
_TAKEOFF = 12


def _check_positive(value: float, name: str) -> float:
    if not (np.isfinite(value) and value > 0):
        raise MotionError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def _check_count(value: int, name: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise MotionError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def feet_on_floor(joints: Any, fps: float = FPS, window_s: float | None = 2.0) -> np.ndarray:
    """Put the feet on the floor without flattening jumps.

    With ``window_s`` seconds, the floor under the dancer is estimated as the morphological
    opening (running minimum, then running maximum, over ``window_s`` seconds) of the lowest
    foot joint's height: it follows slow drift exactly (ramps survive an opening) but not a
    jump shorter than the window, so subtracting it removes the drift and sinking of a
    velocity decoder's integrated root height while a jump stays a jump. A final shift makes
    sure no joint is below y = 0.

    With ``window_s=None`` the whole dance moves by one shift that puts its lowest joint,
    over all frames, at y = 0 (joints are ankle and toe centres, so this puts the feet on the
    floor): for recordings, whose floor is flat but not at 0 (AIST++, BVH exports).

    Parameters
    ----------
    joints : array-like [shape=(T, 24, 3)], metres, y-up
        Any skeleton (T, J, 3) with ``window_s=None``.
    fps : float
        Frames per second of ``joints``.
    window_s : float or None
        Seconds of the floor estimate's window; None: one shift for the whole dance.

    Returns
    -------
    np.ndarray [shape=(T, J, 3)], float32, a new array

    Raises
    ------
    MotionError
        Bad joints (shape, NaN/inf), a non-positive ``fps`` or ``window_s``.
    """
    from scipy.ndimage import gaussian_filter1d, maximum_filter1d, minimum_filter1d

    if window_s is None:
        j = np.array(validate_joints(joints, num_joints=None, name="joints"), copy=True)
        j[..., 1] -= j[..., 1].min()
        return j
    fps = _check_positive(fps, "fps")
    window_s = _check_positive(window_s, "window_s")
    j = np.array(validate_joints(joints, name="joints"), dtype=np.float32, copy=True)
    feet = [JOINT_INDEX[n] for n in ("lankle", "rankle", "ltoes", "rtoes")]
    low = j[:, feet, 1].min(axis=1).astype(np.float64)
    w = max(1, int(window_s * fps))
    opened = maximum_filter1d(minimum_filter1d(low, size=w, mode="nearest"), size=w,
                              mode="nearest")
    floor = gaussian_filter1d(opened, sigma=fps / 10, mode="nearest")  # no steps at corners
    j[..., 1] -= floor[:, None].astype(np.float32)
    j[..., 1] -= min(0.0, float(j[..., 1].min()))
    return j


def foot_heights(joints: Any) -> np.ndarray:
    """Height of each foot's lowest point above y = 0: min(toes, ankle - ankle height).

    Parameters
    ----------
    joints : array-like [shape=(T, 24, 3)], metres, y-up

    Returns
    -------
    np.ndarray [shape=(T, 2)], metres, columns left and right.

    Raises
    ------
    MotionError
        Wrong shape or NaN/inf.
    """
    j = validate_joints(joints, name="joints").astype(np.float64)
    return np.stack([np.minimum(j[:, _LEG[s][3], 1], j[:, _LEG[s][2], 1] - _ANKLE_H)
                     for s in _SIDES], axis=1)


def foot_speeds(joints: Any, fps: float = FPS) -> np.ndarray:
    """Horizontal speed of each foot's midpoint (between ankle and toes).

    Central differences, one-sided at the ends.

    Parameters
    ----------
    joints : array-like [shape=(T, 24, 3)], metres, y-up
    fps : float
        Frames per second of ``joints``.

    Returns
    -------
    np.ndarray [shape=(T, 2)], m/s, columns left and right; zeros for a single frame.
    """
    fps = _check_positive(fps, "fps")
    j = validate_joints(joints, name="joints").astype(np.float64)
    mid = np.stack([0.5 * (j[:, _LEG[s][2]] + j[:, _LEG[s][3]])[:, [0, 2]] for s in _SIDES],
                   axis=1)
    if len(mid) < 2:
        return np.zeros(mid.shape[:2])
    return np.linalg.norm(np.gradient(mid, axis=0) * fps, axis=-1)


def foot_contacts(joints: Any, fps: float = FPS, height: float = FOOT_HEIGHT,
                  speed: float = FOOT_SPEED, min_frames: int = FOOT_MIN_FRAMES) -> np.ndarray:
    """Frames where each foot is planted: low and slow, in runs of at least ``min_frames``.

    Parameters
    ----------
    joints : array-like [shape=(T, 24, 3)], metres, y-up, the floor at y = 0
    fps : float
    height : float
        Metres above the floor under which a foot may be planted.
    speed : float
        Horizontal speed (m/s) under which a low foot is planted.
    min_frames : int
        Gaps shorter than this between two contacts of the same foot are closed, then
        contacts shorter than this are dropped.

    Returns
    -------
    np.ndarray [shape=(T, 2)], bool, columns left and right.

    Raises
    ------
    MotionError
        Bad joints, or a threshold that is not positive.
    """
    from scipy.ndimage import binary_closing, binary_opening

    height = _check_positive(height, "height")
    speed = _check_positive(speed, "speed")
    min_frames = _check_count(min_frames, "min_frames", 1)
    j = validate_joints(joints, name="joints").astype(np.float64)
    c = (foot_heights(j) < height) & (foot_speeds(j, fps) < speed)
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


def _smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _blend_corrections(segments: list[tuple[int, int]], corr: np.ndarray, n: int,
                       blend: int) -> tuple[np.ndarray, np.ndarray]:
    """Spread per-contact corrections over the whole clip.

    ``corr`` (n, D) holds the correction on contact frames (anything elsewhere). Outside
    contacts it fades to zero over ``blend`` frames (smoothstep, so the foot's velocity stays
    continuous); in a gap of at most ``2 * blend`` frames between two contacts it goes
    smoothly from the first contact's last correction to the next one's first. Returns the
    correction everywhere and the lock weight (1 on contacts, the fade elsewhere).
    """
    out = np.zeros_like(corr)
    weight = np.zeros(n)
    for i, (a, b) in enumerate(segments):
        out[a:b] = corr[a:b]
        weight[a:b] = 1.0
        # Fade in before the first contact or after a long gap.
        prev_end = segments[i - 1][1] if i else None
        if prev_end is None or a - prev_end > 2 * blend:
            lo = max(0, a - blend)
            s = _smoothstep((np.arange(lo, a) - (a - blend - 1)) / (blend + 1))
            out[lo:a] = s[:, None] * corr[a]
            weight[lo:a] = s
        # Fade out after, or bridge to the next contact.
        nxt = segments[i + 1][0] if i + 1 < len(segments) else None
        if nxt is not None and nxt - b <= 2 * blend:
            s = _smoothstep((np.arange(b, nxt) - (b - 1)) / (nxt - b + 1))
            out[b:nxt] = (1 - s)[:, None] * corr[b - 1] + s[:, None] * corr[nxt]
            weight[b:nxt] = 1.0
        else:
            hi = min(n, b + blend)
            s = 1 - _smoothstep((np.arange(b, hi) - (b - 1)) / (blend + 1))
            out[b:hi] = s[:, None] * corr[b - 1]
            weight[b:hi] = s
    return out, weight


def two_bone_ik(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, target: np.ndarray,
                forward: np.ndarray | None = None,
                soft: float = _SOFT_REACH) -> tuple[np.ndarray, np.ndarray]:
    """Place knee and ankle so the ankle reaches ``target`` with the same bone lengths.

    The thigh |knee - hip| and shin |ankle - knee| keep their lengths; the knee stays in the
    plane of the hip, the target and the original knee (the bend the decoder chose). A
    target beyond ``soft`` times the leg's reach is eased onto the reach (tanh), so a leg
    asked to straighten does so smoothly and never past the original stretch.

    Parameters
    ----------
    hip, knee, ankle, target : np.ndarray [shape=(T, 3)], metres
    forward : np.ndarray [shape=(T, 3)], optional
        A direction the knee may bend towards where the original leg is nearly straight (its
        bend plane is then ill-defined); its length weights it against the knee's own
        offset from the hip-ankle line (metres). Default: no such pull.
    soft : float
        Fraction of the full reach l1 + l2 where easing starts (0 < soft <= 1).

    Returns
    -------
    knee, ankle : np.ndarray [shape=(T, 3)]
    """
    l1 = np.linalg.norm(knee - hip, axis=-1, keepdims=True)
    l2 = np.linalg.norm(ankle - knee, axis=-1, keepdims=True)
    reach = l1 + l2 - 1e-6
    d_orig = np.linalg.norm(ankle - hip, axis=-1, keepdims=True)
    to = target - hip
    d = np.linalg.norm(to, axis=-1, keepdims=True)
    u = to / np.maximum(d, 1e-9)
    # Soft reach limit: from max(soft * reach, the original stretch) to the reach.
    start = np.minimum(np.maximum(soft * reach, d_orig), reach)
    room = reach - start
    eased = start + room * np.tanh((d - start) / np.maximum(room, 1e-9))
    d = np.where(d > start, np.where(room > 1e-9, eased, start), d)
    d = np.maximum(d, np.abs(l1 - l2) + 1e-6)
    x = (l1 ** 2 - l2 ** 2 + d ** 2) / (2 * d)          # knee's distance along the hip->ankle axis
    r = np.sqrt(np.maximum(l1 ** 2 - x ** 2, 0.0))       # and away from it
    bend = knee - hip
    if forward is not None:
        bend = bend + forward
    pole = bend - np.sum(bend * u, axis=-1, keepdims=True) * u
    pn = np.linalg.norm(pole, axis=-1, keepdims=True)
    # A straight leg with no pull has no bend plane: bend towards +z (SMPL's front).
    fallback = np.cross(u, np.array([1.0, 0.0, 0.0]))
    pole = np.where(pn > 1e-6, pole / np.maximum(pn, 1e-12),
                    fallback / np.maximum(np.linalg.norm(fallback, axis=-1, keepdims=True), 1e-9))
    return hip + x * u + r * pole, hip + d * u


def lock_feet(joints: Any, fps: float = FPS, contacts: np.ndarray | None = None,
              blend: int = FOOT_BLEND, **contact_options: Any) -> np.ndarray:
    """Hold planted feet still (foot locking with two-bone IK).

    Parameters
    ----------
    joints : array-like [shape=(T, 24, 3)], metres, y-up, floor at y = 0
    fps : float
    contacts : np.ndarray [shape=(T, 2)], bool, optional
        Planted frames per foot; default :func:`foot_contacts` with ``contact_options``.
    blend : int
        Frames over which a lock fades in before and out after a contact (>= 1); two
        contacts closer than ``2 * blend`` frames are bridged.

    Returns
    -------
    np.ndarray [shape=(T, 24, 3)], float32. Only knees, ankles and toes move; every bone
    keeps its length.

    Raises
    ------
    MotionError
        Bad joints, contacts of the wrong shape, or bad options.
    """
    j = validate_joints(joints, name="joints").astype(np.float64)
    blend = _check_count(blend, "blend", 1)
    if contacts is None:
        contacts = foot_contacts(j, fps, **contact_options)
    elif contact_options:
        raise MotionError(f"give contacts or contact options, not both ({sorted(contact_options)})")
    contacts = np.asarray(contacts)
    if contacts.shape != (len(j), 2):
        raise MotionError(f"contacts: expected shape ({len(j)}, 2), got {contacts.shape}")
    contacts = contacts.astype(bool)
    out = j.copy()
    n = len(j)
    heights = foot_heights(j)
    # The body's forward direction (hips axis x up; SMPL faces +z), for knees that are
    # straight in the decoded pose and must bend when the lock shortens the leg.
    across = j[:, JOINT_INDEX["lhip"]] - j[:, JOINT_INDEX["rhip"]]
    fwd = np.cross(across, np.array([0.0, 1.0, 0.0]))
    fwd /= np.maximum(np.linalg.norm(fwd, axis=-1, keepdims=True), 1e-9)
    for k, s in enumerate(_SIDES):
        hip, knee, ankle, toes = _LEG[s]
        segs = _segments(contacts[:, k])
        if not segs:
            continue
        foot = j[:, toes] - j[:, ankle]                 # the foot's vector, per frame
        foot_len = np.linalg.norm(foot, axis=-1, keepdims=True)
        corr = np.zeros((n, 6))                         # ankle position, foot vector
        for a, b in segs:
            locked = np.median(j[a:b, ankle], axis=0)
            locked[1] -= float(np.median(heights[a:b, k]))   # sole on the floor
            # A planted foot does not turn either: hold its (median) direction.
            f_locked = np.median(foot[a:b], axis=0)
            f_locked /= max(float(np.linalg.norm(f_locked)), 1e-9)
            corr[a:b, :3] = locked - j[a:b, ankle]
            corr[a:b, 3:] = f_locked * foot_len[a:b] - foot[a:b]
        corr, weight = _blend_corrections(segs, corr, n, blend)
        moved = weight > 0
        target = j[moved, ankle] + corr[moved, :3]
        fd = foot[moved] + corr[moved, 3:]
        fd *= foot_len[moved] / np.maximum(np.linalg.norm(fd, axis=-1, keepdims=True), 1e-9)
        # The held direction or a fading correction may tip the toes or heel under the
        # floor: lift the target so the sole stays on or above it.
        sole = np.minimum(target[:, 1] - _ANKLE_H, target[:, 1] + fd[:, 1])
        target[:, 1] += np.maximum(0.0, -sole)
        # Where the lock shortens a leg the decoder had nearly straight, its bend plane is
        # ill-defined (the knee within millimetres of the hip-ankle line): pull the knee
        # forwards by up to 2 cm, in proportion to the shortening, so it bends the way knees
        # do. A leg the lock does not shorten keeps the decoder's plane exactly.
        shorten = (np.linalg.norm(j[moved, ankle] - j[moved, hip], axis=-1)
                   - np.linalg.norm(target - j[moved, hip], axis=-1))
        pull = 0.02 * np.clip(shorten / 0.02, 0.0, 1.0)[:, None] * fwd[moved]
        new_knee, new_ankle = two_bone_ik(j[moved, hip], j[moved, knee], j[moved, ankle],
                                          target, forward=pull)
        out[moved, knee] = new_knee
        out[moved, ankle] = new_ankle
        out[moved, toes] = new_ankle + fd
    return out.astype(np.float32)


def ground_feet(joints: Any, max_float: float = 0.1, sigma: float = 2.0) -> np.ndarray:
    """Put the lower foot on the floor on every frame that is not a jump.

    A decoder's vertical root speed integrates to small floats and sinks (a few centimetres,
    changing within a beat) that :func:`feet_on_floor`'s slow floor estimate leaves in.
    Here the lower foot's height ``h(t)`` is removed wherever it is under ``max_float``
    metres; where both feet are higher than that (a jump) the correction is interpolated
    between the jump's take-off and landing (the height minima either side), so the jump
    keeps its shape and height. The correction is smoothed by a Gaussian of ``sigma`` frames, then no joint and no sole is
    left below y = 0. Whole frames move up or down: bone lengths do not change.

    Parameters
    ----------
    joints : array-like [shape=(T, 24, 3)], metres, y-up
    max_float : float
        Metres: a frame whose lower foot is higher than this is airborne.
    sigma : float
        Smoothing of the correction, frames (0: none).

    Returns
    -------
    np.ndarray [shape=(T, 24, 3)], float32
    """
    from scipy.ndimage import gaussian_filter1d

    max_float = _check_positive(max_float, "max_float")
    if not (np.isfinite(sigma) and sigma >= 0):
        raise MotionError(f"sigma must be a finite number >= 0, got {sigma!r}")
    j = validate_joints(joints, name="joints").astype(np.float64)
    h = foot_heights(j).min(axis=1)
    c = h.copy()
    air = h >= max_float
    if air.all():
        return j.astype(np.float32)
    # A jump starts where the feet leave their floor level, not where they pass max_float:
    # widen each airborne run to the height minima on either side (take-off and landing),
    # or the rise below max_float would be flattened and the jump lowered by max_float.
    # (At most _TAKEOFF frames: a real take-off or landing from the floor to max_float is
    # far shorter, and a slow rise is float to remove, not a jump.)
    for a, b in _segments(air):
        lo, hi = a, b        # the run is [a, b); widened, frames lo and hi - 1 are the minima
        while lo > max(0, a - _TAKEOFF) and h[lo - 1] < h[lo]:
            lo -= 1
        while hi < min(len(h), b + _TAKEOFF) and h[hi] < h[hi - 1]:
            hi += 1
        air[lo + 1 if lo < a else lo:hi - 1 if hi > b else hi] = True
    if air.any():
        t = np.arange(len(h))
        c[air] = np.interp(t[air], t[~air], h[~air])
    if sigma > 0 and len(c) > 1:
        c = gaussian_filter1d(c, sigma, mode="nearest")
    j[..., 1] -= c[:, None]
    # Nothing under the floor: not a sole, nor a hand or knee lower than the feet.
    low = np.minimum(foot_heights(j).min(axis=1), j[..., 1].min(axis=1))
    j[..., 1] -= np.minimum(low, 0.0)[:, None]
    return j.astype(np.float32)


def root_from_feet(joints: Any, fps: float = FPS, switch: float = FOOT_SWITCH,
                   slow_s: float | None = ROOT_SLOW_S) -> np.ndarray:
    """The root's path over the floor taken from the feet: the body moves by stepping.

    A velocity decoder reads the root's horizontal velocity from the codes, and where the
    codes are not the dancers' own (generated ones) it predicts little of it: generated salsa
    travelled at 0.56 of the dancers' root speed while its feet slid under it. Here, on every
    frame one foot carries the weight: the lower one (:func:`foot_heights`), which hands over
    only when the other is ``switch`` metres lower. The feet's path moves the root over the
    floor by exactly what keeps that foot's midpoint (between ankle and toes) in place.

    Of the two paths each knows one thing. The decoder knows where the dancer goes over
    seconds; the feet know how the body moves within a step, and they drift from step to
    step (each hand-over adds a little error), so over a 10-s window they carry the dancer
    too far. With ``slow_s`` the result is the decoder's path smoothed over ``slow_s`` seconds
    (a Gaussian of that sigma) plus what is faster in the feet's path; with ``slow_s=None``
    it is the feet's path alone. Either way the pose (every joint relative to the root) and
    the root's height stay as they were; only x and z move, the same for every joint.

    On the dancers' own held-out salsa takes (their root-relative joints, the root path
    thrown away and rebuilt with ``slow_s=None``) the feet's path moves at 1.09x their root
    speed and follows their velocity with a correlation of 0.54-0.78 per take
    (docs/motion-cleanup.md, "The root from the feet").

    Parameters
    ----------
    joints : array-like [shape=(T, 24, 3)], metres, y-up
    fps : float
        Frames per second (for ``slow_s``).
    switch : float
        Metres (> 0): how much lower the other foot must be to take the weight.
    slow_s : float or None
        Seconds (> 0): travel slower than this comes from ``joints``' own root path; None:
        none does.

    Returns
    -------
    np.ndarray [shape=(T, 24, 3)], float32.

    Raises
    ------
    MotionError
        Wrong shape, NaN/inf, or a ``switch``, ``fps`` or ``slow_s`` that is not a positive
        number.
    """
    switch = _check_positive(switch, "switch")
    fps = _check_positive(fps, "fps")
    if slow_s is not None:
        slow_s = _check_positive(slow_s, "slow_s")
    j = validate_joints(joints, name="joints").astype(np.float64)
    h = foot_heights(j)
    support = np.empty(len(j), np.int64)
    cur = int(np.argmin(h[0]))
    for t, (left, right) in enumerate(h):
        if (right if cur == 0 else left) < (left if cur == 0 else right) - switch:
            cur = 1 - cur
        support[t] = cur
    rel = j - j[:, :1]
    mid = np.stack([0.5 * (rel[:, _LEG[s][2]] + rel[:, _LEG[s][3]])[:, [0, 2]]
                    for s in _SIDES], axis=1)                        # (T, 2 feet, xz)
    step = mid[:-1] - mid[1:]                                         # the body's pull
    path = np.repeat(j[:1, 0, [0, 2]], len(j), axis=0)
    path[1:] += np.cumsum(step[np.arange(len(step)), support[1:]], axis=0)
    if slow_s is not None:
        from scipy.ndimage import gaussian_filter1d
        off = path - j[:, 0, [0, 2]]                  # feet's path minus the decoder's
        path = j[:, 0, [0, 2]] + off - gaussian_filter1d(off, slow_s * fps, axis=0,
                                                          mode="nearest")
    out = j.copy()
    out[..., 0] = rel[..., 0] + path[:, :1]
    out[..., 2] = rel[..., 2] + path[:, 1:]
    return out.astype(np.float32)


def clean_feet(joints: Any, fps: float = FPS, blend: int = FOOT_BLEND,
               **contact_options: Any) -> np.ndarray:
    """Grounded, non-skating feet: :func:`ground_feet` then :func:`lock_feet`.

    The cleanup :func:`rdkit_dance.pipeline.finish_joints` applies to every generated
    dance (``clean_feet=True``); the defaults were chosen by measurement
    (``docs/motion-cleanup.md``).

    Parameters
    ----------
    joints : array-like [shape=(T, 24, 3)], metres, y-up, floor at y = 0
    fps : float
    blend : int
        See :func:`lock_feet`.
    **contact_options
        ``height``, ``speed``, ``min_frames`` of :func:`foot_contacts`.

    Returns
    -------
    np.ndarray [shape=(T, 24, 3)], float32, same bone lengths.
    """
    out = lock_feet(ground_feet(joints), fps=fps, blend=blend, **contact_options)
    # Lifting each frame by its lowest point can leave a joint a few 1e-17 m under the floor
    # (float rounding): nothing is below y = 0, exactly.
    out[..., 1] = np.maximum(out[..., 1], 0.0)
    return out
