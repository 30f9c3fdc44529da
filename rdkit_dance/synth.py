"""Procedural choreography and the sample corpus (SPEC section 2, "The sample corpus").

AIST++ cannot be shipped, so the project makes its own dances. Each style has a handful of
key poses (SMPL axis-angle, built from readable helpers such as "raise the left arm" or
"bend the knees") and a Markov chain over them. A dance is a walk on that chain with one key
pose on every music beat; between beats the joints turn from one key pose to the next by
quaternion slerp under a style-specific easing (popping snaps then holds, waltz glides
sinusoidally, house bounces, breaking moves sharply into low stances). On top come secondary
motion (bounce, sway, breathing, head nods), root steps and turns that stay near a home
spot, small smooth noise, foot contact with the floor (the lowest foot sits on ``y = 0`` every
frame, the stance foot is held still against skating) and forward kinematics for the joints.

Because the generator's key-pose graph is known and saved beside the corpus
(``generator_graph.json``), a lesson can check that the transition graph learned from the
dances (paper section 2.2) recovers it.

Only numpy is imported at module level; music comes from :mod:`rdkit_dance.synth_music`.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .motion import Dance
from .skeleton import (FPS, JOINT_NAMES, LEFT_RIGHT_PAIRS, NUM_JOINTS, REST_POSITIONS,
                       axis_angle_to_matrix, forward_kinematics, matrix_to_axis_angle)

__all__ = ["STYLES", "BEATS_PER_BAR", "style_key_poses", "style_chain", "synth_dance",
           "make_clip", "make_corpus", "generator_graph", "quat_slerp", "GENERATOR_GRAPH",
           "pose", "Arm", "Leg"]

#: Dance styles of the sample corpus; each has a music style of the same name.
STYLES: tuple[str, ...] = ("breaking", "house", "popping", "waltz")
#: Beats per bar; beat 0 of every clip is a downbeat (as in :mod:`rdkit_dance.synth_music`).
BEATS_PER_BAR = {"breaking": 4, "house": 4, "popping": 4, "waltz": 3}
#: File name of the generator's key-pose graph inside a corpus folder.
GENERATOR_GRAPH = "generator_graph.json"

_J = {n: i for i, n in enumerate(JOINT_NAMES)}
_MIRROR = np.array([1.0, -1.0, -1.0])  # axis-angle of the left/right mirror image (x -> -x)


# ----------------------------------------------------------------------------- rotations
# Quaternions are (w, x, y, z). Everything is vectorised over leading axes.

def _rot(axis: str, deg: float) -> np.ndarray:
    """Rotation matrix about a world/local axis ``'x' | 'y' | 'z'`` by ``deg`` degrees."""
    v = np.zeros(3)
    v["xyz".index(axis)] = np.radians(deg)
    return axis_angle_to_matrix(v)


def _matrix_to_aa(R: np.ndarray) -> np.ndarray:
    return matrix_to_axis_angle(R)


def _aa_to_quat(aa: np.ndarray) -> np.ndarray:
    aa = np.asarray(aa, dtype=np.float64)
    angle = np.linalg.norm(aa, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(a/2)/a -> 1/2 as a -> 0: keep small rotations exact.
    small = angle < 1e-8
    k = np.where(small, 0.5 - angle ** 2 / 48.0, np.sin(half) / np.where(small, 1.0, angle))
    return np.concatenate([np.cos(half), aa * k], axis=-1)


def _quat_to_aa(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    q = q * np.where(q[..., :1] < 0, -1.0, 1.0)  # shortest rotation, angle in [0, pi]
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    scale = np.where(s < 1e-8, 2.0, angle / np.where(s < 1e-8, 1.0, s))
    return v * scale


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions, vectorised.

    Parameters
    ----------
    q0, q1 : np.ndarray [shape=(..., 4)]
        Unit quaternions (w, x, y, z); broadcast against each other.
    t : np.ndarray [shape=(...)]
        Interpolation weight; 0 gives ``q0``, 1 gives ``q1``. Values outside [0, 1]
        extrapolate along the same great circle (used for overshooting easings).

    Returns
    -------
    np.ndarray [shape=(..., 4)]
        Unit quaternions on the shorter arc from ``q0`` to ``q1``.
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)  # q and -q are the same rotation: take the short way
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_t = np.sin(theta)
    near = sin_t < 1e-6
    safe = np.where(near, 1.0, sin_t)
    w0 = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    w1 = np.where(near, t, np.sin(t * theta) / safe)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


# ----------------------------------------------------------------------------- pose builder
# SMPL local frames are aligned with the world in the rest (T-) pose: the body faces +z, its
# left is +x, y is up. So "raise the left arm" is a rotation of ``lshoulder`` about z, "bend
# the knee" a rotation about x, and the right side is the mirror image (x -> -x), whose
# axis-angle is (x, -y, -z). Angles below are degrees.

@dataclass(frozen=True)
class Arm:
    """A readable arm: ``raise_`` lifts it from hanging (0) through sideways (90) to overhead
    (180); ``forward`` swings it from the side (0) to the front (90) or behind (< 0);
    ``twist`` turns it about its own axis so the elbow bends upward (90) instead of forward
    (0); ``elbow`` bends the elbow; ``wrist`` bends the hand; ``shrug`` lifts the collar."""

    raise_: float = 8.0
    forward: float = 10.0
    twist: float = 0.0
    elbow: float = 12.0
    wrist: float = 0.0
    shrug: float = 0.0


@dataclass(frozen=True)
class Leg:
    """A readable leg: ``flex`` lifts the thigh forward (< 0 takes it back), ``out`` spreads
    it sideways, ``turn`` turns it out (knee and toes outward), ``knee`` bends the knee,
    ``point`` points the foot (toes down, heel up); ``flat`` keeps the sole level in the
    world (a foot standing on the floor) instead of following the shin."""

    flex: float = 0.0
    out: float = 4.0
    turn: float = 6.0
    knee: float = 3.0
    point: float = 0.0
    flat: bool = True


def _side_matrix(local_left: np.ndarray, right: bool) -> np.ndarray:
    """Mirror a rotation built for the left side onto the right one."""
    if not right:
        return local_left
    return axis_angle_to_matrix(_matrix_to_aa(local_left) * _MIRROR)


def pose(*, lean: float = 0.0, side: float = 0.0, twist: float = 0.0, nod: float = 0.0,
         look: float = 0.0, tilt: float = 0.0, hip_pitch: float = 0.0, hip_roll: float = 0.0,
         hip_yaw: float = 0.0, larm: Arm = Arm(), rarm: Arm = Arm(), lleg: Leg = Leg(),
         rleg: Leg = Leg()) -> np.ndarray:
    """Build one SMPL-24 pose from readable body parts.

    Parameters
    ----------
    lean, side, twist : float
        Torso: bend forward (degrees, < 0 arches back), bend to the dancer's left, turn the
        chest to the left; spread over belly, spine and chest.
    nod, look, tilt : float
        Head: chin down, turn left, tilt to the left; spread over neck and head.
    hip_pitch, hip_roll, hip_yaw : float
        Pelvis (root): tilt forward, roll to the dancer's left (lowering the left hip),
        turn left. The pelvis carries the legs as well as the torso.
    larm, rarm : Arm
        Left and right arm (the right one is mirrored, so the same numbers give a
        symmetric pose).
    lleg, rleg : Leg
        Left and right leg.

    Returns
    -------
    np.ndarray [shape=(24, 3)]
        Local axis-angle rotations, radians (SMPL ``smpl_poses`` layout).
    """
    R = np.repeat(np.eye(3)[None], NUM_JOINTS, axis=0)
    R[_J["root"]] = _rot("y", hip_yaw) @ _rot("x", hip_pitch) @ _rot("z", -hip_roll)
    for name, w in (("belly", 0.3), ("spine", 0.35), ("chest", 0.35)):
        R[_J[name]] = _rot("y", w * twist) @ _rot("x", w * lean) @ _rot("z", -w * side)
    for name, w in (("neck", 0.4), ("head", 0.6)):
        R[_J[name]] = _rot("y", w * look) @ _rot("x", w * nod) @ _rot("z", -w * tilt)
    for arm, right, pre in ((larm, False, "l"), (rarm, True, "r")):
        collar = _rot("z", arm.shrug)
        shoulder = (_rot("y", -arm.forward) @ _rot("z", arm.raise_ - 90.0 - arm.shrug)
                    @ _rot("x", -arm.twist))
        R[_J[pre + "inshoulder"]] = _side_matrix(collar, right)
        R[_J[pre + "shoulder"]] = _side_matrix(shoulder, right)
        R[_J[pre + "elbow"]] = _side_matrix(_rot("y", -arm.elbow), right)
        R[_J[pre + "wrist"]] = _side_matrix(_rot("y", -arm.wrist), right)
    for leg, right, pre in ((lleg, False, "l"), (rleg, True, "r")):
        hip = _side_matrix(_rot("x", -leg.flex) @ _rot("z", leg.out) @ _rot("y", leg.turn), right)
        knee = _rot("x", leg.knee)
        R[_J[pre + "hip"]] = hip
        R[_J[pre + "knee"]] = knee
        if leg.flat:
            # Sole level in the world: undo the pelvis-hip-knee rotation, keep its heading.
            W = R[_J["root"]] @ hip @ knee
            heading = np.degrees(np.arctan2(W[0, 2], W[2, 2]))
            R[_J[pre + "ankle"]] = W.T @ _rot("y", heading) @ _rot("x", leg.point)
        else:
            R[_J[pre + "ankle"]] = _rot("x", leg.point)
    return _matrix_to_aa(R)


def _mirror_pose(p: np.ndarray) -> np.ndarray:
    """The left/right mirror image of a pose (swap sides, reflect x)."""
    out = p * _MIRROR
    for a, b in LEFT_RIGHT_PAIRS:
        out[[a, b]] = out[[b, a]]
    return out


# ----------------------------------------------------------------------------- the styles
# Each style: key poses (name -> pose) and the Markov chain as weighted edges (from -> {to:
# weight}); weights are normalised per row. Strong cycles carry most of the weight, rare
# branches keep the graph connected. No self loops: a key motion never follows itself.

def _breaking() -> dict[str, np.ndarray]:
    guard = Arm(raise_=35, forward=65, elbow=95)
    poses = {
        # b-boy ready: low bounce, fists up in front
        "ready": pose(lean=22, nod=5, larm=guard, rarm=guard,
                      lleg=Leg(flex=38, out=12, turn=18, knee=58),
                      rleg=Leg(flex=38, out=12, turn=18, knee=58)),
        # toprock cross step: left foot crosses in front, arms open wide
        "cross_l": pose(lean=10, twist=-20, look=-10,
                        larm=Arm(raise_=70, forward=-5, elbow=45),
                        rarm=Arm(raise_=55, forward=40, elbow=80),
                        lleg=Leg(flex=25, out=-14, turn=-5, knee=30),
                        rleg=Leg(flex=5, out=8, turn=10, knee=25)),
        # Indian step kick: left leg kicks forward, body leans back
        "kick_l": pose(lean=-6, twist=10, nod=-5,
                       larm=Arm(raise_=40, forward=-30, elbow=60),
                       rarm=Arm(raise_=60, forward=70, elbow=40),
                       lleg=Leg(flex=60, out=8, turn=5, knee=35, point=25, flat=False),
                       rleg=Leg(flex=10, out=6, turn=10, knee=30)),
        # drop: deep crouch, chest over the knees, right hand reaching down
        "drop": pose(lean=55, nod=-10, twist=-10,
                     larm=Arm(raise_=60, forward=45, elbow=100),
                     rarm=Arm(raise_=12, forward=70, elbow=5),
                     lleg=Leg(flex=80, out=22, turn=25, knee=115, point=10),
                     rleg=Leg(flex=80, out=22, turn=25, knee=115, point=10)),
        # side lunge: low on the left leg, right leg long to the side
        "lunge_l": pose(lean=25, side=-12, look=-20,
                        larm=Arm(raise_=30, forward=60, elbow=90),
                        rarm=Arm(raise_=75, forward=-10, elbow=10),
                        lleg=Leg(flex=50, out=30, turn=30, knee=80),
                        rleg=Leg(flex=5, out=45, turn=10, knee=3)),
        # b-boy stance: arms folded, chest up, chin up
        "stance": pose(lean=-6, nod=-12,
                       larm=Arm(raise_=40, forward=80, elbow=125),
                       rarm=Arm(raise_=35, forward=85, elbow=120),
                       lleg=Leg(flex=8, out=14, turn=18, knee=12),
                       rleg=Leg(flex=8, out=14, turn=18, knee=12)),
        # point freeze: squat on the right leg, left leg out, left arm points up
        "freeze": pose(lean=30, side=8, look=20, nod=-15,
                       larm=Arm(raise_=165, forward=40, elbow=5),
                       rarm=Arm(raise_=30, forward=60, elbow=60),
                       lleg=Leg(flex=45, out=40, turn=20, knee=10),
                       rleg=Leg(flex=85, out=15, turn=25, knee=120, point=15)),
    }
    poses["cross_r"] = _mirror_pose(poses["cross_l"])
    poses["kick_r"] = _mirror_pose(poses["kick_l"])
    return poses


def _house() -> dict[str, np.ndarray]:
    loose = Arm(raise_=22, forward=45, elbow=70)
    poses = {
        # jack down: knees and chest drop on the beat
        "jack_down": pose(lean=28, nod=15, larm=loose, rarm=loose,
                          lleg=Leg(flex=30, out=8, turn=10, knee=42),
                          rleg=Leg(flex=30, out=8, turn=10, knee=42)),
        # jack up: chest out, knees nearly straight
        "jack_up": pose(lean=-8, nod=-6, larm=Arm(raise_=15, forward=20, elbow=35),
                        rarm=Arm(raise_=15, forward=20, elbow=35),
                        lleg=Leg(out=8, turn=10, knee=6), rleg=Leg(out=8, turn=10, knee=6)),
        # side step: left foot out, arms swing across
        "side_l": pose(lean=10, side=-10, look=15,
                       larm=Arm(raise_=55, forward=-15, elbow=35),
                       rarm=Arm(raise_=40, forward=70, elbow=95),
                       lleg=Leg(out=28, turn=15, knee=8),
                       rleg=Leg(flex=12, out=5, turn=10, knee=28)),
        # heel-toe: left heel forward, toes up
        "heel_l": pose(lean=12, twist=10, larm=Arm(raise_=30, forward=50, elbow=90),
                       rarm=Arm(raise_=30, forward=50, elbow=90),
                       lleg=Leg(flex=28, out=6, turn=5, knee=4, point=-25, flat=False),
                       rleg=Leg(flex=15, out=6, turn=10, knee=30)),
        # knee lift: right knee up, left elbow meets it
        "knee_r": pose(lean=15, twist=-25, side=5,
                       larm=Arm(raise_=40, forward=80, elbow=85),
                       rarm=Arm(raise_=45, forward=-25, elbow=50),
                       lleg=Leg(flex=10, out=6, turn=10, knee=22),
                       rleg=Leg(flex=75, out=10, turn=10, knee=85, point=20, flat=False)),
        # arms up: both hands overhead, chin up
        "arms_up": pose(lean=-10, nod=-15, larm=Arm(raise_=160, forward=20, elbow=25),
                        rarm=Arm(raise_=160, forward=20, elbow=25),
                        lleg=Leg(out=10, turn=12, knee=15), rleg=Leg(out=10, turn=12, knee=15)),
    }
    poses["side_r"] = _mirror_pose(poses["side_l"])
    poses["heel_r"] = _mirror_pose(poses["heel_l"])
    return poses


def _popping() -> dict[str, np.ndarray]:
    poses = {
        # the hit: goal-post arms, chest out, legs locked
        "hit": pose(lean=-6, nod=-5,
                    larm=Arm(raise_=85, forward=5, twist=90, elbow=90),
                    rarm=Arm(raise_=85, forward=5, twist=90, elbow=90),
                    lleg=Leg(out=10, turn=10, knee=5), rleg=Leg(out=10, turn=10, knee=5)),
        # robot: left forearm forward at the waist, head snapped left
        "robot_l": pose(look=50, larm=Arm(raise_=15, forward=80, elbow=90, wrist=-20),
                        rarm=Arm(raise_=8, forward=0, elbow=5),
                        lleg=Leg(out=6, turn=8, knee=4), rleg=Leg(out=6, turn=8, knee=4)),
        # fresno: step left, left forearm hangs from a horizontal upper arm
        "fresno_l": pose(side=-6, look=30,
                         larm=Arm(raise_=88, forward=0, twist=-80, elbow=90),
                         rarm=Arm(raise_=30, forward=75, elbow=100),
                         lleg=Leg(out=26, turn=20, knee=12),
                         rleg=Leg(out=6, turn=10, knee=14)),
        # wave: both arms straight forward, hands flexed, leaning back
        "wave": pose(lean=-12, nod=-5, larm=Arm(raise_=88, forward=85, elbow=3, wrist=35),
                     rarm=Arm(raise_=88, forward=85, elbow=3, wrist=-35),
                     lleg=Leg(out=8, turn=10, knee=8), rleg=Leg(out=8, turn=10, knee=8)),
        # twist-o-flex: chest turned, knees bent and turned out, arms folded across
        "twist": pose(twist=40, lean=8, look=20,
                      larm=Arm(raise_=50, forward=90, elbow=110),
                      rarm=Arm(raise_=55, forward=70, elbow=60),
                      lleg=Leg(flex=18, out=15, turn=35, knee=35),
                      rleg=Leg(flex=18, out=15, turn=-10, knee=35)),
        # chest pop: chest thrown forward, shoulders up, elbows back
        "chest_pop": pose(lean=-14, nod=8, larm=Arm(raise_=30, forward=-35, elbow=95, shrug=10),
                          rarm=Arm(raise_=30, forward=-35, elbow=95, shrug=10),
                          lleg=Leg(out=8, turn=8, knee=10), rleg=Leg(out=8, turn=8, knee=10)),
    }
    poses["robot_r"] = _mirror_pose(poses["robot_l"])
    poses["fresno_r"] = _mirror_pose(poses["fresno_l"])
    return poses


def _waltz() -> dict[str, np.ndarray]:
    # The closed frame of a leader dancing alone: left hand up at eye level, right hand on an
    # imagined partner's back, head turned to the left and chin up.
    fl = Arm(raise_=75, forward=30, twist=55, elbow=85)
    fr = Arm(raise_=70, forward=60, elbow=75)
    up = dict(nod=-10, look=25)
    poses = {
        # count 1: step and go down
        "down_fwd": pose(lean=-4, larm=fl, rarm=fr, **up,
                         lleg=Leg(flex=22, out=5, turn=8, knee=25),
                         rleg=Leg(flex=-15, out=5, turn=8, knee=22, point=10)),
        "down_side": pose(side=6, larm=fl, rarm=fr, **up,
                          lleg=Leg(out=18, turn=10, knee=22), rleg=Leg(out=5, turn=8, knee=22)),
        "down_turn": pose(twist=-25, hip_yaw=-15, larm=fl, rarm=fr, **up,
                          lleg=Leg(flex=10, out=8, turn=20, knee=26),
                          rleg=Leg(flex=-10, out=6, turn=5, knee=24)),
        # count 2: rise onto the toes
        "rise_side": pose(side=-8, larm=fl, rarm=fr, **up,
                          lleg=Leg(out=12, turn=8, knee=2, point=18),
                          rleg=Leg(out=12, turn=8, knee=2, point=18)),
        "rise_open": pose(twist=20, lean=-6, nod=-15, look=40,
                          larm=Arm(raise_=125, forward=15, elbow=20),
                          rarm=Arm(raise_=92, forward=-15, elbow=15),
                          lleg=Leg(flex=12, out=8, turn=15, knee=2, point=15),
                          rleg=Leg(flex=-12, out=6, turn=10, knee=5, point=20)),
        "rise_sway": pose(side=16, lean=-8, nod=-15, look=-15, larm=fl,
                          rarm=Arm(raise_=60, forward=45, elbow=60),
                          lleg=Leg(flex=-8, out=8, turn=8, knee=2, point=18),
                          rleg=Leg(flex=10, out=10, turn=8, knee=4, point=14)),
        # count 3: close the feet, high
        "close_high": pose(larm=fl, rarm=fr, **up, lleg=Leg(out=1, turn=5, knee=0, point=25),
                           rleg=Leg(out=1, turn=5, knee=0, point=25)),
        "close_flourish": pose(lean=-5, look=-30, nod=-12,
                               larm=Arm(raise_=95, forward=-5, elbow=20),
                               rarm=Arm(raise_=155, forward=30, elbow=30),
                               lleg=Leg(out=1, turn=5, knee=0, point=22),
                               rleg=Leg(out=1, turn=5, knee=0, point=22)),
        "close_turn": pose(twist=20, hip_yaw=15, larm=fl, rarm=fr, **up,
                           lleg=Leg(out=2, turn=5, knee=0, point=22),
                           rleg=Leg(out=2, turn=5, knee=0, point=22)),
    }
    return poses


_CHAINS: dict[str, dict[str, dict[str, float]]] = {
    # Toprock cycles between the cross steps, kicks cross back; the drop opens the floor
    # section (lunge, freeze), which climbs back up through the stance.
    "breaking": {
        "ready": {"cross_l": 0.4, "cross_r": 0.4, "drop": 0.15, "stance": 0.05},
        "cross_l": {"cross_r": 0.6, "kick_r": 0.25, "ready": 0.1, "drop": 0.05},
        "cross_r": {"cross_l": 0.6, "kick_l": 0.25, "ready": 0.1, "drop": 0.05},
        "kick_l": {"cross_r": 0.7, "ready": 0.2, "drop": 0.1},
        "kick_r": {"cross_l": 0.7, "ready": 0.2, "drop": 0.1},
        "drop": {"lunge_l": 0.5, "freeze": 0.35, "ready": 0.15},
        "lunge_l": {"drop": 0.5, "freeze": 0.3, "ready": 0.2},
        "freeze": {"stance": 0.85, "ready": 0.15},
        "stance": {"ready": 0.8, "cross_l": 0.1, "cross_r": 0.1},
    },
    # The jack (down-up) is the backbone; side steps and heel-toes alternate left/right.
    "house": {
        "jack_down": {"jack_up": 0.75, "side_l": 0.1, "side_r": 0.1, "knee_r": 0.05},
        "jack_up": {"jack_down": 0.6, "side_l": 0.15, "side_r": 0.15, "arms_up": 0.1},
        "side_l": {"side_r": 0.55, "jack_down": 0.25, "heel_r": 0.2},
        "side_r": {"side_l": 0.55, "jack_down": 0.25, "heel_l": 0.2},
        "heel_l": {"heel_r": 0.6, "knee_r": 0.25, "jack_down": 0.15},
        "heel_r": {"heel_l": 0.6, "jack_up": 0.3, "knee_r": 0.1},
        "knee_r": {"jack_down": 0.7, "arms_up": 0.3},
        "arms_up": {"jack_down": 0.85, "side_l": 0.15},
    },
    # Every phrase returns to the hit; robot and fresno run left-right.
    "popping": {
        "hit": {"robot_l": 0.35, "fresno_l": 0.35, "chest_pop": 0.2, "wave": 0.1},
        "robot_l": {"robot_r": 0.8, "hit": 0.2},
        "robot_r": {"hit": 0.6, "twist": 0.3, "robot_l": 0.1},
        "fresno_l": {"fresno_r": 0.85, "hit": 0.15},
        "fresno_r": {"fresno_l": 0.5, "chest_pop": 0.4, "hit": 0.1},
        "wave": {"hit": 0.5, "chest_pop": 0.5},
        "twist": {"hit": 0.7, "wave": 0.3},
        "chest_pop": {"hit": 0.6, "wave": 0.2, "fresno_l": 0.2},
    },
    # 3-periodic: count-1 poses (down) -> count-2 (rise) -> count-3 (close) -> count-1, so a
    # walk started on a downbeat keeps "down" on every downbeat (the waltz's rise and fall).
    "waltz": {
        "down_fwd": {"rise_side": 0.7, "rise_open": 0.2, "rise_sway": 0.1},
        "down_side": {"rise_side": 0.3, "rise_sway": 0.7},
        "down_turn": {"rise_open": 0.6, "rise_side": 0.4},
        "rise_side": {"close_high": 0.8, "close_turn": 0.2},
        "rise_open": {"close_flourish": 0.8, "close_high": 0.2},
        "rise_sway": {"close_high": 0.6, "close_turn": 0.4},
        "close_high": {"down_fwd": 0.5, "down_side": 0.4, "down_turn": 0.1},
        "close_flourish": {"down_side": 0.6, "down_fwd": 0.4},
        "close_turn": {"down_turn": 0.9, "down_fwd": 0.1},
    },
}

_POSE_BUILDERS: dict[str, Callable[[], dict[str, np.ndarray]]] = {
    "breaking": _breaking, "house": _house, "popping": _popping, "waltz": _waltz}
_CACHE: dict[str, tuple[list[str], np.ndarray]] = {}


def _check_style(style: str) -> str:
    if style not in STYLES:
        raise ValueError(f"unknown dance style {style!r}; choose one of {', '.join(STYLES)}")
    return style


def style_key_poses(style: str) -> tuple[list[str], np.ndarray]:
    """The key poses of a style.

    Parameters
    ----------
    style : str
        One of :data:`STYLES`.

    Returns
    -------
    names : list of str
        Key pose names, in the order of the transition matrix's rows.
    poses : np.ndarray [shape=(K, 24, 3)]
        SMPL local axis-angle rotations, radians (root orientation facing +z).
    """
    _check_style(style)
    if style not in _CACHE:
        d = _POSE_BUILDERS[style]()
        names = list(_CHAINS[style])  # the chain fixes the order
        if set(names) != set(d):
            raise AssertionError(f"{style}: chain and key poses disagree")  # a bug, not input
        _CACHE[style] = (names, np.stack([d[n] for n in names]))
    names, poses = _CACHE[style]
    return list(names), poses.copy()


def style_chain(style: str) -> np.ndarray:
    """The Markov transition matrix over a style's key poses.

    Returns
    -------
    np.ndarray [shape=(K, K)]
        ``P[a, b]`` = probability that key pose ``b`` follows ``a`` at the next beat; rows
        sum to 1, the diagonal is 0 (no self loops). Order as :func:`style_key_poses`.
    """
    _check_style(style)
    names = list(_CHAINS[style])
    P = np.zeros((len(names), len(names)))
    for a, row in _CHAINS[style].items():
        for b, w in row.items():
            P[names.index(a), names.index(b)] = w
    return P / P.sum(axis=1, keepdims=True)


def _waltz_count(name: str) -> int:
    """Bar position (0, 1, 2) a waltz key pose belongs to."""
    return {"down": 0, "rise": 1, "close": 2}[name.split("_")[0]]


# ----------------------------------------------------------------------------- the feel
# Easings map the phase u in [0, 1] between two beats to the slerp weight; all give 0 at
# u = 0 and 1 at u = 1, so each key pose is reached exactly on its beat.

def _ease_sharp(u: np.ndarray) -> np.ndarray:
    """Breaking: a short hold, then a quick quadratic in-out that lands on the beat."""
    x = np.clip((u - 0.3) / 0.7, 0.0, 1.0)
    return np.where(x < 0.5, 2.0 * x ** 2, 1.0 - 2.0 * (1.0 - x) ** 2)


def _ease_bouncy(u: np.ndarray) -> np.ndarray:
    """House: a small wind-up, then past the pose by a few percent and back onto it.

    Smoothstep plus ``-0.1 sin(2 pi u) sin(pi u)``: still at both ends (speed minima on the
    beats, where motion beats belong), 7 % anticipation early and 7 % overshoot late.
    """
    x = np.clip(u, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x) - 0.1 * np.sin(2.0 * np.pi * x) * np.sin(np.pi * x)


def _ease_snap(u: np.ndarray) -> np.ndarray:
    """Popping: hold the last pose, snap into the next one in the last third of the beat."""
    x = np.clip((u - 0.7) / 0.3, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _ease_smooth(u: np.ndarray) -> np.ndarray:
    """Waltz: a sinusoid over the whole beat, no holds."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(u, 0.0, 1.0))


@dataclass(frozen=True)
class _Feel:
    """How a style moves between and around its key poses (degrees, metres, beats)."""

    ease: Callable[[np.ndarray], np.ndarray]
    bounce: float = 0.0       # knee bend on every beat: down on the beat, up on the "and"
    nod: float = 0.0          # head nod on the beat
    sway: float = 0.0         # torso side sway
    sway_beats: float = 2.0   # sway period
    hit: float = 0.0          # popping hit: a muscle pop just after the beat
    lift: float = 1.0         # height of step lifts (1 = the full _LIFT angles)
    noise: float = 1.0        # std of smooth per-joint noise
    turn_prob: float = 0.0    # chance of a turn on a beat
    turns: tuple[float, ...] = (45.0, -45.0)
    face_pull: float = 0.3    # fraction of the yaw given back towards the front per beat
    spin: float = 0.0         # steady turn per beat (waltz)
    step_prob: float = 0.0    # chance of a travelling step on a beat
    step_len: float = 0.2
    home_pull: float = 0.2    # fraction of the distance from home given back per beat


_FEELS = {
    "breaking": _Feel(_ease_sharp, bounce=7.0, nod=6.0, sway=3.0, noise=1.2, turn_prob=0.2,
                      turns=(45.0, -45.0, 90.0, -90.0), face_pull=0.25, step_prob=0.25,
                      step_len=0.22),
    "house": _Feel(_ease_bouncy, bounce=11.0, nod=8.0, sway=4.0, noise=1.0, turn_prob=0.12,
                   face_pull=0.35, step_prob=0.35, step_len=0.25),
    "popping": _Feel(_ease_snap, hit=7.0, lift=0.8, noise=0.5, turn_prob=0.2, face_pull=0.5,
                     step_prob=0.12, step_len=0.18, home_pull=0.3),
    "waltz": _Feel(_ease_smooth, lift=0.7, sway=5.0, sway_beats=6.0, noise=0.8, face_pull=0.0,
                   spin=-30.0),
}

# Height of the ankle joint above the toes joint with the sole flat (SMPL rest pose), m:
# a foot touches the floor when its toes are at 0 or its ankle at this height.
_ANKLE_H = float(REST_POSITIONS[_J["lankle"], 1] - REST_POSITIONS[_J["ltoes"], 1])
_FOOT_LOCK = 0.995    # per-frame leak of the stance-foot lock (time constant ~3.3 s)
_LIFT = (30.0, 60.0, 25.0)  # hip flex, knee bend, ankle point of a full step lift, degrees
_LIFT_FROM, _LIFT_FULL = 0.02, 0.15  # m the feet move apart between two beats: no / full lift
_HINT_LIFT = 0.3  # lift (0..1) above which the other foot takes the weight
_FEET: dict[str, np.ndarray] = {}


def _feet_on_floor_plane(style: str) -> np.ndarray:
    """Pelvis-relative floor position of both feet in every key pose.

    Returns
    -------
    np.ndarray [shape=(K, 2, 2)]
        Metres: key pose, (left, right) foot, (x, z).
    """
    if style not in _FEET:
        _, poses = style_key_poses(style)
        j = forward_kinematics(poses)
        _FEET[style] = np.stack([0.5 * (j[:, _J[p + "ankle"]] + j[:, _J[p + "toes"]]) - j[:, 0]
                                 for p in ("l", "r")], axis=1)[..., [0, 2]]
    return _FEET[style]


def _step_lifts(style: str, keyseq: list[int], yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which foot steps between beat i and i+1, and how high (0..1).

    Both feet stay on the floor only if the vector between them stays the same; when the
    key poses or a turn change it, the foot that moves more (pelvis-relative, turn
    included) is lifted so the other one can stay planted.
    """
    feet = _feet_on_floor_plane(style)[np.asarray(keyseq)]           # (n, 2, 2)
    c, s = np.cos(yaw), np.sin(yaw)
    # Yaw about +y maps (x, z) to (x cos + z sin, -x sin + z cos).
    world = np.stack([feet[..., 0] * c[:, None] + feet[..., 1] * s[:, None],
                      -feet[..., 0] * s[:, None] + feet[..., 1] * c[:, None]], axis=-1)
    move = np.linalg.norm(np.diff(world, axis=0), axis=-1)          # (n-1, 2)
    apart = np.linalg.norm(np.diff(world[:, 0] - world[:, 1], axis=0), axis=-1)
    amount = np.clip((apart - _LIFT_FROM) / (_LIFT_FULL - _LIFT_FROM), 0.0, 1.0)
    return np.argmax(move, axis=1), amount
_STANCE_HYST = 0.01   # m: the other foot must be this much lower to take the weight
_BREATH_HZ, _BREATH_DEG = 0.25, 1.2
_LEG_JOINTS = [_J[p + n] for p in "lr" for n in ("hip", "knee", "ankle", "toes")]


def _walk(style: str, names: list[str], P: np.ndarray, n: int, rng: np.random.Generator,
          first_downbeat: int) -> list[int]:
    """A key-pose sequence of length ``n`` from the style's chain (one pose per beat)."""
    K = len(names)
    if style == "waltz":
        # Start on the count that makes beat ``first_downbeat`` a "down" pose.
        count = (-first_downbeat) % BEATS_PER_BAR["waltz"]
        cand = [i for i, nm in enumerate(names) if _waltz_count(nm) == count]
        seq = [int(cand[rng.integers(len(cand))])]
    else:
        seq = [int(rng.integers(K))]
    for _ in range(1, n):
        seq.append(int(rng.choice(K, p=P[seq[-1]])))
    return seq


def _beat_phase(bf: np.ndarray, n_frames: int, fps: float) -> np.ndarray:
    """Continuous beat count per frame: k at beat frame k, linear in between, extrapolated
    before the first and after the last beat with the nearest beat period."""
    t = np.arange(n_frames, dtype=np.float64)
    n = len(bf)
    if n == 1:
        return (t - bf[0]) / (0.5 * fps)  # one beat: assume 120 BPM around it
    phi = np.interp(t, bf, np.arange(n, dtype=np.float64))
    before, after = t < bf[0], t > bf[-1]
    phi[before] = (t[before] - bf[0]) / (bf[1] - bf[0])
    phi[after] = n - 1 + (t[after] - bf[-1]) / (bf[-1] - bf[-2])
    return phi


def _smooth_noise(rng: np.random.Generator, n_frames: int, shape: tuple[int, ...],
                  std_deg: float, fps: float) -> np.ndarray:
    """Smooth random wobble: three sinusoids per channel, 0.2-1.0 Hz, std ``std_deg``."""
    t = np.arange(n_frames) / fps
    freq = rng.uniform(0.2, 1.0, size=(3,) + shape)
    phase = rng.uniform(0.0, 2.0 * np.pi, size=(3,) + shape)
    amp = np.radians(std_deg) / np.sqrt(1.5)  # 3 sinusoids of amplitude A: std A*sqrt(3/2)
    out = np.zeros((n_frames,) + shape)
    for m in range(3):
        out += amp * np.sin(2.0 * np.pi * freq[m] * t.reshape((-1,) + (1,) * len(shape))
                            + phase[m])
    return out


def _root_path(feel: _Feel, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Per-beat root yaw (radians) and floor position (x, z) targets, staying near home."""
    yaw = np.zeros(n)
    pos = np.zeros((n, 2))
    for i in range(1, n):
        turn = rng.choice(feel.turns) if rng.random() < feel.turn_prob else 0.0
        yaw[i] = yaw[i - 1] * (1.0 - feel.face_pull) + np.radians(turn + feel.spin)
        step = np.zeros(2)
        if rng.random() < feel.step_prob:
            # Mostly sideways steps in the dancer's frame, some forward/back.
            ang = rng.choice([0.0, np.pi, 0.5 * np.pi, -0.5 * np.pi], p=[0.35, 0.35, 0.15, 0.15])
            d = yaw[i] + ang
            step = feel.step_len * np.array([np.cos(d), -np.sin(d)])
        pos[i] = pos[i - 1] * (1.0 - feel.home_pull) + step
        r = np.linalg.norm(pos[i])
        if r > 1.0:  # never leave a 1 m circle around home
            pos[i] *= 1.0 / r
    return yaw, pos


def _contact_heights(joints: np.ndarray) -> np.ndarray:
    """Height of each foot's contact point above y = 0, shape (T, 2) for (left, right):
    the lower of the toes joint and the ankle joint minus its flat-foot height."""
    y = joints[..., 1]
    return np.stack([np.minimum(y[:, _J[p + "toes"]], y[:, _J[p + "ankle"]] - _ANKLE_H)
                     for p in ("l", "r")], axis=-1)


def _ground_and_lock(joints: np.ndarray, stance_hint: np.ndarray | None = None) -> np.ndarray:
    """Put the lowest foot on the floor every frame and hold the stance foot still.

    Vertical: shift each frame so the lower foot contact point is at ``y = 0`` (no floating,
    no sinking). Horizontal: the stance foot (the lower one, with a little hysteresis) is
    pinned by shifting the body against its motion; the pin leaks back towards the planned
    root path (``_FOOT_LOCK`` per frame) so the dancer never drifts away from it.
    ``stance_hint`` (T,) forces the stance foot (0 left, 1 right) where it is not -1: a foot
    that is being lifted for a step gives the weight to the other one at once.
    """
    j = joints.copy()
    h = _contact_heights(j)
    others = [k for k in range(NUM_JOINTS) if JOINT_NAMES[k][1:] not in ("ankle", "toes")]
    # A hand or knee below the feet would otherwise go through the floor.
    floor = np.minimum(h.min(axis=1), j[:, others, 1].min(axis=1))
    j[..., 1] -= floor[:, None]
    T = len(j)
    stance = np.empty(T, dtype=np.int64)
    stance[0] = int(np.argmin(h[0]))
    for t in range(1, T):
        s = stance[t - 1]
        if stance_hint is not None and stance_hint[t] >= 0:
            stance[t] = stance_hint[t]
        else:
            stance[t] = 1 - s if h[t, 1 - s] < h[t, s] - _STANCE_HYST else s
    foot = np.stack([0.5 * (j[:, _J[p + "ankle"]][:, [0, 2]] + j[:, _J[p + "toes"]][:, [0, 2]])
                     for p in ("l", "r")], axis=1)  # (T, 2 feet, xz)
    corr = np.zeros((T, 2))
    c = np.zeros(2)
    for t in range(1, T):
        c = _FOOT_LOCK * c
        if stance[t] == stance[t - 1]:
            c = c - (foot[t, stance[t]] - foot[t - 1, stance[t]])
        corr[t] = c
    j[:, :, 0] += corr[:, None, 0]
    j[:, :, 2] += corr[:, None, 1]
    return j


# ----------------------------------------------------------------------------- dances

def _check_int(value, name: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < low:
        raise ValueError(f"{name} must be at least {low}, got {value}")
    return int(value)


def synth_dance(style: str, beat_times: np.ndarray, n_frames: int, seed: int = 0,
                fps: float = FPS, first_downbeat: int = 0) -> tuple[Dance, list[int]]:
    """A procedural dance with one key pose on every beat.

    The key-pose sequence is a walk on :func:`style_chain`; joints turn from one key pose to
    the next by per-joint quaternion slerp under the style's easing, with secondary motion,
    root steps and turns, smooth noise and foot contact added (module docstring).

    Parameters
    ----------
    style : str
        One of :data:`STYLES`.
    beat_times : np.ndarray [shape=(n_beats,)]
        Music beats, seconds, strictly increasing. Beats at or after the end of the clip
        are ignored.
    n_frames : int
        Length of the dance, frames.
    seed : int
        Fixes the walk, turns, steps and noise (same seed, same joints, bitwise).
    fps : float
        Frame rate of the joints (60 is canonical).
    first_downbeat : int
        Index of the first beat that starts a bar (waltz: the "down" poses land there).

    Returns
    -------
    dance : Dance
        ``joints`` (n_frames, 24, 3) float32 metres, y-up, feet on ``y = 0``;
        ``beat_frames`` = ``key_frames`` = ``round(beat_times * fps)`` inside the clip;
        ``genre`` = style; ``meta['key_pose_sequence']`` and ``meta['key_pose_names']``.
    key_pose_sequence : list of int
        Key pose index (into :func:`style_key_poses`) at each beat inside the clip.

    Raises
    ------
    ValueError
        On an unknown style, a bad ``n_frames``/``seed``/``fps``, beats that are not finite,
        not increasing, closer than 2 frames, or none inside the clip.
    """
    _check_style(style)
    n_frames = _check_int(n_frames, "n_frames", 1)
    seed = _check_int(seed, "seed", 0)
    first_downbeat = _check_int(first_downbeat, "first_downbeat", 0)
    fps = float(fps)
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    bt = np.asarray(beat_times, dtype=np.float64)
    if bt.ndim != 1 or not np.all(np.isfinite(bt)):
        raise ValueError("beat_times must be a 1-D array of finite seconds")
    if np.any(np.diff(bt) <= 0) or (bt.size and bt[0] < 0):
        raise ValueError("beat_times must be non-negative and strictly increasing")
    bf = np.round(bt * fps).astype(np.int64)
    bf = bf[bf < n_frames]
    if bf.size == 0:
        raise ValueError(f"no beat falls inside the {n_frames} frames ({n_frames / fps:.2f} s)")
    if np.any(np.diff(bf) < 2):
        raise ValueError(f"beats closer than 2 frames at {fps:g} fps (tempo too high)")

    names, poses = style_key_poses(style)
    feel = _FEELS[style]
    rng = np.random.default_rng([seed, STYLES.index(style)])
    n = len(bf)
    keyseq = _walk(style, names, style_chain(style), n, rng, first_downbeat)
    yaw_b, pos_b = _root_path(feel, n, rng)

    # Which two key poses each frame sits between, and how far (eased).
    phi = _beat_phase(bf, n_frames, fps)
    i0 = np.clip(np.floor(phi).astype(np.int64), 0, max(n - 2, 0))
    i1 = np.minimum(i0 + 1, n - 1)
    w = feel.ease(np.clip(phi - i0, 0.0, 1.0)) if n > 1 else np.zeros(n_frames)
    seq = np.asarray(keyseq)
    Q = _aa_to_quat(poses)                                     # (K, 24, 4)
    q = quat_slerp(Q[seq[i0]], Q[seq[i1]], np.repeat(w[:, None], NUM_JOINTS, axis=1))

    # Secondary motion as small rotations in each joint's parent frame (radians).
    off = np.zeros((n_frames, NUM_JOINTS, 3))
    beat_wave = 0.5 + 0.5 * np.cos(2.0 * np.pi * phi)          # 1 on the beat, 0 on the "and"
    b = np.radians(feel.bounce) * beat_wave
    off[:, [_J["lhip"], _J["rhip"]], 0] -= 0.5 * b[:, None]    # flex the hips,
    off[:, [_J["lknee"], _J["rknee"]], 0] += b[:, None]        # bend the knees,
    off[:, [_J["lankle"], _J["rankle"]], 0] -= 0.5 * b[:, None]  # keep the soles level
    off[:, _J["chest"], 0] += 0.3 * b
    frac = (phi + 0.5) % 1.0 - 0.5                             # distance to nearest beat
    nod = np.radians(feel.nod) * np.exp(-(frac / 0.15) ** 2)
    off[:, _J["neck"], 0] += 0.4 * nod
    off[:, _J["head"], 0] += 0.6 * nod
    sway = np.radians(feel.sway) * np.sin(2.0 * np.pi * phi / feel.sway_beats)
    for name, wgt in (("root", 0.3), ("belly", 0.3), ("spine", 0.4), ("chest", 0.3)):
        off[:, _J[name], 2] -= wgt * sway
    t_sec = np.arange(n_frames) / fps
    breath = np.radians(_BREATH_DEG) * np.sin(2.0 * np.pi * _BREATH_HZ * t_sec)
    off[:, _J["chest"], 0] -= breath
    off[:, _J["linshoulder"], 2] += 0.5 * breath
    off[:, _J["rinshoulder"], 2] -= 0.5 * breath
    if feel.hit:
        # The pop: a fast contraction peaking 60 ms after the beat; it starts from rest on
        # the beat itself, so the key pose is still a speed minimum (a motion beat).
        since = np.clip(t_sec - bf[np.clip(np.searchsorted(bf, np.arange(n_frames), "right") - 1,
                                           0, n - 1)] / fps, 0.0, None)
        since[np.arange(n_frames) < bf[0]] = 10.0
        tau = 0.06
        h = np.radians(feel.hit) * (since / tau) ** 2 * np.exp(2.0 - 2.0 * since / tau)
        off[:, _J["chest"], 0] -= h
        off[:, _J["neck"], 0] += 0.5 * h
        off[:, _J["linshoulder"], 2] += 0.6 * h
        off[:, _J["rinshoulder"], 2] -= 0.6 * h
    # Steps: a foot that must move between two key poses is lifted on the way (an arc that
    # peaks mid-transition), so the other foot carries the weight and stays planted.
    rows = np.arange(n_frames)
    if n > 1:
        swing_b, amount_b = _step_lifts(style, keyseq, yaw_b)
        swing = swing_b[i0]
        # sqrt: the foot leaves the floor before it travels far, and lands after.
        lift = feel.lift * amount_b[i0] * np.sqrt(np.sin(np.pi * np.clip(w, 0.0, 1.0)))
    else:
        swing, lift = np.zeros(n_frames, dtype=np.int64), np.zeros(n_frames)
    for part, sign, deg in (("hip", -1.0, _LIFT[0]), ("knee", 1.0, _LIFT[1]),
                            ("ankle", 1.0, _LIFT[2])):
        idx = np.where(swing == 0, _J["l" + part], _J["r" + part])
        off[rows, idx, 0] += sign * np.radians(deg) * lift
    # Noise everywhere but gentler on the legs, whose wobble would slide the feet.
    noise = _smooth_noise(rng, n_frames, (NUM_JOINTS - 1, 3), feel.noise, fps)
    noise[:, [k - 1 for k in _LEG_JOINTS]] *= 0.3
    off[:, 1:] += noise
    q = _quat_mul(_aa_to_quat(off), q)

    # Root: turns and steps between beats follow the same easing as the poses.
    yaw = yaw_b[i0] + (yaw_b[i1] - yaw_b[i0]) * w
    pos = pos_b[i0] + (pos_b[i1] - pos_b[i0]) * w[:, None]
    q_yaw = _aa_to_quat(np.stack([np.zeros(n_frames), yaw, np.zeros(n_frames)], axis=-1))
    q[:, 0] = _quat_mul(q_yaw, q[:, 0])
    trans = np.stack([pos[:, 0], np.zeros(n_frames), pos[:, 1]], axis=-1)
    # A clearly lifted foot hands the weight to the other one at once.
    hint = np.where(lift > _HINT_LIFT * feel.lift, 1 - swing, -1)
    joints = _ground_and_lock(forward_kinematics(_quat_to_aa(q), trans), hint)

    dance = Dance(joints=joints.astype(np.float32), fps=fps, beat_frames=bf, key_frames=bf,
                  genre=style, seed=seed,
                  meta={"generator": "rdkit_dance.synth", "style": style,
                        "key_pose_sequence": keyseq, "key_pose_names": names,
                        "first_downbeat": first_downbeat})
    return dance, keyseq


# ----------------------------------------------------------------------------- clips, corpus

def make_clip(style: str, tempo: float, n_beats: int, seed: int = 0,
              dance_seed: int | None = None, sr: int = 22050):
    """Music and a dance to it, in one style.

    Parameters
    ----------
    style : str
        One of :data:`STYLES` (music and dance share the style).
    tempo : float
        Beats per minute.
    n_beats : int
        Number of beats; the clip lasts ``n_beats * 60 / tempo`` seconds.
    seed : int
        Music seed (key, chords, hits); also the dance seed unless ``dance_seed`` is given.
    dance_seed : int, optional
        Seed of the dance, so several dances can share one track.
    sr : int
        Audio sample rate, Hz.

    Returns
    -------
    dance : Dance
        60 fps joints lasting as long as the music, beats from the track's true beats.
    track : rdkit_dance.synth_music.SynthTrack
        The music with its true ``beat_times`` and ``downbeat_times``.
    key_pose_sequence : list of int
        Key pose index at every beat.
    """
    from .synth_music import synth_music
    _check_style(style)
    track = synth_music(style, tempo, n_beats=n_beats, seed=seed, sr=sr)
    n_frames = int(round(track.duration * FPS))
    dance, keyseq = synth_dance(style, track.beat_times, n_frames,
                                seed=seed if dance_seed is None else dance_seed, fps=FPS)
    dance.meta.update(tempo=float(track.tempo), music_seed=int(seed), meter=int(track.meter))
    return dance, track, keyseq


def generator_graph() -> dict:
    """The generator's key-pose graph for every style, as saved in ``generator_graph.json``.

    Returns
    -------
    dict
        ``{"format": ..., "fps": 60, "styles": {style: {"key_poses": [names],
        "transition": (K, K) nested list, "beats_per_bar": int, "poses_axis_angle":
        (K, 24, 3) radians, "joints": (K, 24, 3) metres (FK, lowest joint on y = 0)}}}``.
    """
    out: dict = {"format": "rdkit_dance.synth generator graph", "version": 1, "fps": FPS,
                 "joint_names": list(JOINT_NAMES), "styles": {}}
    for style in STYLES:
        names, poses = style_key_poses(style)
        j = forward_kinematics(poses)
        j[..., 1] -= j[..., 1].min(axis=1, keepdims=True)
        out["styles"][style] = {
            "key_poses": names,
            "transition": np.round(style_chain(style), 6).tolist(),
            "beats_per_bar": BEATS_PER_BAR[style],
            "poses_axis_angle": np.round(poses, 6).tolist(),
            "joints": np.round(j, 5).tolist(),
        }
    return out


_AUDIO_FORMATS = ("flac", "ogg", "wav")


def _prepare_folder(out_dir: str | Path) -> Path:
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OSError(f"{out}: exists and is not a folder; choose another --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".rdkit_dance_write_test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OSError(f"{out}: cannot write the corpus here ({exc.strerror or exc})") from None
    return out


def make_corpus(out_dir: str | Path, n_clips: int = 24, seed: int = 0, duration: float = 24.0,
                sr: int = 22050, audio_format: str = "flac", dances_per_track: int = 2,
                test_fraction: float = 0.25) -> Path:
    """Write a sample corpus folder: music, dances, ``corpus.json``, ``generator_graph.json``.

    Tracks cycle through :data:`STYLES`; each track (style, tempo, music seed) gets
    ``dances_per_track`` dances with different dance seeds. The split is by track, per
    style: the last ``round(test_fraction * tracks)`` tracks of a style (none when it has a
    single track) are ``test``, so no music is shared between train and test.

    Parameters
    ----------
    out_dir : str or Path
        Folder to write (created). Files of an earlier corpus with the same names are
        overwritten; others are left alone.
    n_clips : int
        Number of dances (>= 1).
    seed : int
        Fixes everything: same seed, same files (bitwise for ``.npz``, ``.wav``, ``.flac``).
    duration : float
        Length of each clip, seconds (every beat before it is kept; >= 2 s).
    sr : int
        Audio sample rate, Hz.
    audio_format : {'flac', 'ogg', 'wav'}
        Music file format (mono).
    dances_per_track : int
        Dances sharing each music track (>= 1).
    test_fraction : float
        Share of each style's tracks held out for testing, in [0, 1).

    Returns
    -------
    Path
        The written ``corpus.json``.

    Raises
    ------
    ValueError
        On a bad number, format or fraction.
    OSError
        When ``out_dir`` cannot be created or written.
    """
    from .datasets import Clip, write_corpus
    from .synth_music import pick_tempo, synth_music
    n_clips = _check_int(n_clips, "n_clips", 1)
    seed = _check_int(seed, "seed", 0)
    dances_per_track = _check_int(dances_per_track, "dances_per_track", 1)
    try:
        duration = float(duration)
    except (TypeError, ValueError):
        raise ValueError(f"duration must be a number of seconds, got {duration!r}") from None
    if not (np.isfinite(duration) and 2.0 <= duration <= 600.0):
        raise ValueError(f"duration must be between 2 and 600 seconds, got {duration!r}")
    if audio_format not in _AUDIO_FORMATS:
        raise ValueError(f"audio_format must be one of {', '.join(_AUDIO_FORMATS)}, "
                         f"got {audio_format!r}")
    if not (0.0 <= float(test_fraction) < 1.0):
        raise ValueError(f"test_fraction must be in [0, 1), got {test_fraction!r}")
    out = _prepare_folder(out_dir)
    from .synth_music import write_audio

    rng = np.random.default_rng([seed, 7919])
    n_tracks = -(-n_clips // dances_per_track)
    plan = []
    for k in range(n_tracks):
        style = STYLES[k % len(STYLES)]
        plan.append({"track": k, "style": style, "tempo": pick_tempo(style, rng),
                     "music_seed": int(rng.integers(2 ** 31))})
    for style in STYLES:  # split by track, per style: the last tracks of a style are test
        mine = [p for p in plan if p["style"] == style]
        n_test = int(len(mine) * test_fraction + 0.5) if len(mine) >= 2 else 0
        for i, p in enumerate(mine):
            p["split"] = "test" if i >= len(mine) - n_test else "train"

    clips = []
    done = 0
    for p in plan:
        style = p["style"]
        track = synth_music(style, p["tempo"], duration=duration, seed=p["music_seed"], sr=sr)
        music_name = f"music/{style}_{p['track']:03d}.{audio_format}"
        write_audio(out / music_name, track.y, track.sr)
        n_frames = int(round(track.duration * FPS))
        for d in range(min(dances_per_track, n_clips - done)):
            dance_seed = int(rng.integers(2 ** 31))
            dance, keyseq = synth_dance(style, track.beat_times, n_frames, seed=dance_seed)
            name = f"{style}_{p['track']:03d}_{d}"
            dance_name = f"dances/{name}.npz"
            dance = dance.replace(name=name, music=music_name, meta={
                **dance.meta, "tempo": float(track.tempo), "meter": int(track.meter),
                "music_seed": p["music_seed"], "track": p["track"], "split": p["split"]})
            dance.save(out / dance_name)
            clips.append(Clip(name=name, dance=out / dance_name, music=out / music_name,
                              genre=style, split=p["split"], extra={
                                  "style": style, "tempo": float(track.tempo),
                                  "meter": int(track.meter), "track": p["track"],
                                  "music_seed": p["music_seed"], "seed": dance_seed,
                                  "beat_times": [round(float(t), 6) for t in track.beat_times],
                                  "key_pose_sequence": keyseq}))
            done += 1
    graph_path = out / GENERATOR_GRAPH
    tmp = graph_path.with_name(GENERATOR_GRAPH + ".tmp")
    tmp.write_text(json.dumps(generator_graph()))
    tmp.replace(graph_path)
    return write_corpus(out, clips, generator="rdkit_dance.synth", seed=seed, fps=FPS, sr=sr,
                        duration=duration, audio_format=audio_format,
                        dances_per_track=dances_per_track, test_fraction=float(test_fraction),
                        styles=list(STYLES), generator_graph=GENERATOR_GRAPH)


# ----------------------------------------------------------------------------- command line

def _positive_int(text: str) -> int:
    import argparse
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _cmd_synth(args) -> int:
    import time
    from .datasets import load_corpus
    started = time.perf_counter()
    manifest = make_corpus(args.out, n_clips=args.clips, seed=args.seed, duration=args.duration,
                           audio_format=args.format, dances_per_track=args.dances_per_track)
    corpus = load_corpus(manifest)
    tracks = {c.music for c in corpus}
    print(f"wrote {len(corpus)} dances to {len(tracks)} tracks in {manifest.parent} "
          f"({len(corpus.train)} train, {len(corpus.test)} test; styles "
          f"{', '.join(corpus.genres)}) in {time.perf_counter() - started:.1f} s")
    if not corpus.test:
        print("note: no test split: every style has a single music track; use more --clips "
              "or --dances-per-track 1")
    return 0


def register_cli(subparsers) -> None:
    """Add ``rdkit-dance synth`` (make the sample corpus, SPEC section 8)."""
    p = subparsers.add_parser(
        "synth", help="make a procedural sample corpus (music + dances + corpus.json)",
        description="Write procedural music with known beats and procedural dances in the "
                    "styles " + ", ".join(STYLES) + ", a corpus.json manifest with a "
                    "music-disjoint train/test split, and generator_graph.json (the "
                    "key-pose Markov chains that made the dances).")
    p.add_argument("--out", required=True, metavar="DIR", help="folder to write (created)")
    p.add_argument("--clips", type=_positive_int, default=24, metavar="N",
                   help="number of dances (default 24)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="seed: same seed, same corpus (default 0)")
    p.add_argument("--duration", type=float, default=24.0, metavar="SEC",
                   help="length of each clip in seconds, 2-600 (default 24)")
    p.add_argument("--format", choices=_AUDIO_FORMATS, default="flac",
                   help="music file format (default flac)")
    p.add_argument("--dances-per-track", type=_positive_int, default=2, metavar="K",
                   help="dances sharing each music track (default 2)")
    p.set_defaults(func=_cmd_synth)
