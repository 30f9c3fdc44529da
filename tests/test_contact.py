"""Feet on the floor (rdkit_dance.contact), and the ground figures that measure it
(rdkit_dance.metrics.ground_stats).

Every dance here is made by the test: a walk by forward kinematics whose stance foot slides,
a still dancer, a jump, a drifting float. One end-to-end check runs the shipped bundle
(generate with and without the cleanup).
"""
from __future__ import annotations


import numpy as np
import pytest

from rdkit_dance.contact import (clean_feet, feet_on_floor, foot_contacts, foot_heights,
                                 foot_speeds, ground_feet, lock_feet, root_from_feet,
                                 two_bone_ik)
from rdkit_dance.errors import MotionError
from rdkit_dance.metrics import ground_stats
from rdkit_dance.skeleton import JOINT_INDEX, bone_lengths, forward_kinematics, rest_pose

FPS = 60


def _on_floor(j: np.ndarray) -> np.ndarray:
    """Lower foot on y = 0 on every frame (a perfectly grounded dancer)."""
    j = j.copy()
    j[..., 1] -= foot_heights(j).min(axis=1)[:, None]
    return j


def sliding_walk(n_frames: int = 240, slide: float = 0.3) -> np.ndarray:
    """A walk in place by forward kinematics, then a drift of ``slide`` m/s.

    Legs swing in opposition (hip flexion), the swinging leg bends its knee so its foot
    lifts, the ankles keep the feet flat. The root is first moved so the stance foot (the
    lower one) stays exactly still, a clean walk; then the whole body drifts forward, so
    every planted foot slides at ``slide`` m/s, the decoder flaw foot locking removes.
    """
    t = np.arange(n_frames)
    phase = 2 * np.pi * t / 60.0                      # one stride per second
    poses = np.zeros((n_frames, 24, 3))
    swing = 0.25 * np.sin(phase)
    for side, sign in (("l", 1.0), ("r", -1.0)):
        hip, knee = -sign * swing, 0.15 + 0.9 * np.maximum(0.0, sign * np.cos(phase)) ** 2
        poses[:, JOINT_INDEX[f"{side}hip"], 0] = hip
        poses[:, JOINT_INDEX[f"{side}knee"], 0] = knee      # bent while swinging forward
        poses[:, JOINT_INDEX[f"{side}ankle"], 0] = -(hip + knee)   # the foot stays flat
    j = _on_floor(forward_kinematics(poses))
    stance = np.argmin(foot_heights(j), axis=1)
    feet = np.stack([j[:, JOINT_INDEX["lankle"]], j[:, JOINT_INDEX["rankle"]]], axis=1)
    shift = np.zeros((n_frames, 3))
    for k in range(1, n_frames):                      # hold the stance foot still
        s = stance[k]
        shift[k] = shift[k - 1] - (feet[k, s] - feet[k - 1, s]) * [1, 0, 1]
    j = j + shift[:, None]
    j[..., 2] += (slide / FPS) * t[:, None]
    return j.astype(np.float32)


def still_dancer(n_frames: int = 50) -> np.ndarray:
    return _on_floor(np.repeat(rest_pose()[None], n_frames, axis=0)).astype(np.float32)


# -- contacts and locking -----------------------------------------------------------------

def test_clean_walk_is_grounded_and_still_sliding_one_is_not():
    clean = ground_stats(sliding_walk(slide=0.0))
    slid = ground_stats(sliding_walk(slide=0.3))
    assert clean["grounded"] == 1.0 and slid["grounded"] == 1.0
    assert clean["contact_speed"] < 0.08                  # the stance foot is still
    assert slid["contact_speed"] > 0.25                   # ... and slides at 0.3 m/s


def test_foot_cleanup_lowers_contact_speed_of_a_sliding_walk():
    j = sliding_walk()
    before = ground_stats(j)
    out = clean_feet(j)
    after = ground_stats(out)
    assert after["contact_speed"] < 0.45 * before["contact_speed"]
    assert after["contact_speed"] < 0.15
    assert after["pfc"] <= before["pfc"]
    assert after["grounded"] > 0.95
    # Each planted stretch: the locked foot barely moves.
    c = foot_contacts(j)
    v = foot_speeds(out)
    assert np.median(v[c]) < 0.05
    # The swing is kept: the swinging foot still lifts off the floor; nothing goes under it.
    assert foot_heights(out).max() > 0.05
    assert out[..., 1].min() >= -1e-6 and foot_heights(out).min() >= -1e-6


def test_lock_keeps_every_bone_length_and_moves_only_legs():
    j = sliding_walk()
    out = lock_feet(j)
    np.testing.assert_allclose(bone_lengths(out), bone_lengths(j), atol=1e-5)
    legs = [JOINT_INDEX[n] for n in ("lknee", "rknee", "lankle", "rankle", "ltoes", "rtoes")]
    others = [k for k in range(24) if k not in legs]
    np.testing.assert_array_equal(out[:, others], j[:, others])
    assert np.abs(out[:, legs] - j[:, legs]).max() > 0.01


def squat_drift(n_frames: int = 120, slide: float = 0.3) -> np.ndarray:
    """Knees bent (room to reach), the whole body drifting forwards at ``slide`` m/s."""
    poses = np.zeros((n_frames, 24, 3))
    for side in ("l", "r"):
        poses[:, JOINT_INDEX[f"{side}hip"], 0] = -0.5
        poses[:, JOINT_INDEX[f"{side}knee"], 0] = 1.0
        poses[:, JOINT_INDEX[f"{side}ankle"], 0] = -0.5
    trans = np.zeros((n_frames, 3))
    trans[:, 2] = slide / FPS * np.arange(n_frames)
    return _on_floor(forward_kinematics(poses, trans)).astype(np.float32)


def test_lock_does_not_make_feet_jump_between_close_contacts():
    """Two contacts of one foot 3 frames apart hold the foot at two places 15 cm apart: the
    lock goes from one to the other over the gap instead of jumping there in one frame."""
    j = squat_drift(60)
    contacts = np.ones((len(j), 2), bool)
    contacts[29:32, 0] = False                    # the left foot's contact breaks briefly
    out = lock_feet(j, contacts=contacts)
    ankle = out[:, JOINT_INDEX["lankle"], [0, 2]]
    apart = np.linalg.norm(ankle[28] - ankle[32])
    assert apart > 0.1                                         # two different places
    steps = np.linalg.norm(np.diff(ankle, axis=0), axis=-1)
    assert steps.max() < 0.45 * apart                          # spread over the gap
    np.testing.assert_allclose(steps[:28], 0.0, atol=1e-6)     # held still before
    np.testing.assert_allclose(steps[32:], 0.0, atol=1e-6)     # and after
    np.testing.assert_allclose(bone_lengths(out), bone_lengths(j), atol=1e-5)


def test_still_dancer_is_planted_on_every_frame_and_left_alone():
    j = still_dancer()
    assert foot_contacts(j).all()
    feet = [JOINT_INDEX[n] for n in ("lankle", "rankle", "ltoes", "rtoes")]
    for out in (lock_feet(j), clean_feet(j)):
        # Nothing moves but the soles settling onto the floor (SMPL's rest feet differ in
        # height by 0.4 mm; a straight knee answers that with millimetres).
        np.testing.assert_allclose(out[:, feet][..., [0, 2]], j[:, feet][..., [0, 2]], atol=1e-5)
        np.testing.assert_allclose(out, j, atol=3e-3)
        assert np.abs(foot_heights(out)).max() < 1e-5
    s = ground_stats(j)
    assert s["contact_speed"] == pytest.approx(0.0, abs=1e-9) and s["grounded"] == 1.0


def test_swinging_foot_is_not_a_contact():
    j = sliding_walk(slide=0.0)
    c = foot_contacts(j)
    h = foot_heights(j)
    assert not c[h > 0.05].any()                          # a lifted foot is never planted
    assert 0.3 < c.mean() < 0.95                          # stance phases are


def test_two_bone_ik_reaches_reachable_targets_and_keeps_lengths():
    rng = np.random.default_rng(0)
    hip = np.zeros((50, 3))
    knee = hip + [0.0, -0.4, 0.05]
    ankle = knee + [0.0, -0.4, -0.05]
    target = ankle + rng.normal(scale=0.05, size=(50, 3))
    target[:, 1] = np.maximum(target[:, 1], -0.7)         # within 0.97 of the 0.80 m reach
    k2, a2 = two_bone_ik(hip, knee, ankle, target)
    np.testing.assert_allclose(a2, target, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(k2 - hip, axis=1), np.linalg.norm(knee - hip, axis=1))
    np.testing.assert_allclose(np.linalg.norm(a2 - k2, axis=1),
                               np.linalg.norm(ankle - knee, axis=1))
    far = hip + [0.0, -2.0, 0.0]                          # out of reach: eased onto it
    _, a3 = two_bone_ik(hip, knee, ankle, far)
    assert np.all(np.linalg.norm(a3 - hip, axis=1) <= 0.81)


# -- on the floor, grounding and jumps -----------------------------------------------------

def test_feet_on_floor_removes_drift_and_keeps_a_jump():
    j = np.repeat(still_dancer(300)[:1], 300, axis=0)
    j[..., 1] += (np.linspace(0, 0.5, 300) + 0.1)[:, None].astype(np.float32)  # drift up
    j[150:160, :, 1] += 0.3                                                       # a jump
    out = feet_on_floor(j)
    assert out.dtype == np.float32 and out[..., 1].min() >= 0
    assert foot_heights(out)[:140].min(axis=1).max() < 0.05      # the drift is gone
    assert foot_heights(out)[155].min() > 0.2                     # the jump stays a jump
    np.testing.assert_array_equal(out[..., [0, 2]], j[..., [0, 2]])  # only heights change


def test_feet_on_floor_of_a_recording_is_one_shift():
    # window_s=None: the lowest joint of the whole dance to y = 0, one shift for every frame
    # (what the AIST++ and BVH corpus builders do); any skeleton, here COCO-17-sized.
    rng = np.random.default_rng(0)
    j = (rng.normal(size=(40, 17, 3)) * 0.3 + [0.0, 0.9, 0.0]).astype(np.float32)
    out = feet_on_floor(j, window_s=None)
    np.testing.assert_array_equal(out[..., 1], j[..., 1] - j[..., 1].min())
    np.testing.assert_array_equal(out[..., [0, 2]], j[..., [0, 2]])
    assert out[..., 1].min() == 0.0 and out is not j


@pytest.mark.parametrize("kwargs,message", [({"fps": 0.0}, "fps"), ({"window_s": -1.0}, "window_s"),
                                            ({"window_s": float("nan")}, "window_s")])
def test_bad_floor_options_are_motion_errors(kwargs, message):
    with pytest.raises(MotionError, match=message):
        feet_on_floor(still_dancer(), **kwargs)


def test_ground_feet_removes_float_and_keeps_a_jump():
    j = still_dancer(180).astype(np.float64)
    t = np.arange(180)
    drift = 0.03 * np.sin(2 * np.pi * t / 150.0)           # floats and sinks by 3 cm
    jump = np.zeros(180)
    air = (t >= 80) & (t < 110)
    jump[air] = 0.3 * np.sin(np.pi * (t[air] - 80) / 30.0)  # 30 cm, half a second
    j[..., 1] += (drift + jump)[:, None]
    out = ground_feet(j)
    h = foot_heights(out).min(axis=1)
    assert out[..., 1].min() >= -1e-6
    ground = (t < 70) | (t >= 120)
    assert np.abs(h[ground]).max() < 0.005
    assert h.min() >= -1e-6
    # The jump keeps its height (within the drift it rode on) and its shape.
    assert h[95] == pytest.approx(0.3, abs=0.02)
    assert (h[83:107] > 0.05).all()
    np.testing.assert_allclose(bone_lengths(out), bone_lengths(j), atol=1e-5)


def test_ground_feet_leaves_an_all_airborne_clip_alone():
    j = still_dancer(20)
    j[..., 1] += 0.5
    np.testing.assert_allclose(ground_feet(j), j, atol=1e-6)


# -- the root's path from the feet ----------------------------------------------------------

def _travel(j: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(j[:, 0, [0, 2]], axis=0), axis=-1).sum())


def test_root_from_feet_rebuilds_a_walk_whose_root_path_was_lost():
    walk = sliding_walk(slide=0.0)                    # the stance foot never slides
    lost = walk - walk[:, :1] + walk[:1, :1]          # the same poses, the root kept in place
    assert _travel(lost) == 0.0 and ground_stats(lost)["contact_speed"] > 0.3
    back = root_from_feet(lost, slow_s=None)          # the feet's path alone
    # The poses and the root's height stay, the first frame stays, only x and z move.
    np.testing.assert_allclose(back - back[:, :1], lost - lost[:, :1], atol=1e-6)
    np.testing.assert_allclose(back[:, 0, 1], lost[:, 0, 1], atol=1e-6)
    np.testing.assert_allclose(back[0], lost[0], atol=1e-6)
    # The walk travels again, as far as the one it came from, on still feet.
    assert _travel(back) == pytest.approx(_travel(walk), rel=0.05)
    assert ground_stats(back)["contact_speed"] < 0.05
    np.testing.assert_allclose(back[-1, 0], walk[-1, 0], atol=0.05 * _travel(walk))


def test_root_from_feet_keeps_the_slow_travel_of_the_path_it_is_given():
    # By default (slow_s = ROOT_SLOW_S) travel slower than half a second stays the given
    # path's: a walk given a root that stays put steps in place (the body sways over its
    # stance foot, which no longer slides within a step) instead of walking away.
    walk = sliding_walk(slide=0.0)
    lost = walk - walk[:, :1] + walk[:1, :1]
    out = root_from_feet(lost)
    np.testing.assert_allclose(out - out[:, :1], lost - lost[:, :1], atol=1e-6)
    np.testing.assert_allclose(out[:, 0, 1], lost[:, 0, 1], atol=1e-6)
    walked = np.linalg.norm(walk[-1, 0, [0, 2]] - walk[0, 0, [0, 2]])
    assert walked > 1.0 and np.linalg.norm(out[-1, 0, [0, 2]] - out[0, 0, [0, 2]]) < 0.15
    assert ground_stats(out)["contact_speed"] < 0.25 * ground_stats(lost)["contact_speed"]
    # the slower the travel it keeps, the more the feet's path decides
    fast = root_from_feet(lost, slow_s=0.1)
    assert ground_stats(fast)["contact_speed"] > ground_stats(out)["contact_speed"]


def test_root_from_feet_takes_the_slide_out_of_a_sliding_walk():
    slid = sliding_walk(slide=0.3)
    out = root_from_feet(slid, slow_s=None)
    clean = ground_stats(sliding_walk(slide=0.0))["contact_speed"]     # 0.06 m/s, hand-overs
    assert ground_stats(slid)["contact_speed"] > clean + 0.25
    assert ground_stats(out)["contact_speed"] < clean + 0.01
    # the drift was not a step: what is left is the clean walk's own travel
    assert _travel(out) == pytest.approx(_travel(sliding_walk(slide=0.0)), rel=0.05)


def test_root_from_feet_leaves_a_still_dancer_where_it_stands():
    j = still_dancer()
    np.testing.assert_allclose(root_from_feet(j), j, atol=1e-7)
    np.testing.assert_allclose(root_from_feet(j, slow_s=None), j, atol=1e-7)


@pytest.mark.parametrize("name", ["switch", "slow_s", "fps"])
def test_root_from_feet_options_must_be_positive_numbers(name):
    for bad in (0.0, -0.01, float("nan")):
        with pytest.raises(MotionError, match=f"{name} must be a finite number > 0"):
            root_from_feet(still_dancer(), **{name: bad})


# -- bad input ---------------------------------------------------------------------------

@pytest.mark.parametrize("fn", [foot_heights, foot_speeds, foot_contacts, lock_feet, ground_feet,
                                clean_feet, feet_on_floor, ground_stats, root_from_feet])
def test_wrong_shape_is_a_motion_error(fn):
    with pytest.raises(MotionError):
        fn(np.zeros((30, 23, 3)))


@pytest.mark.parametrize("fn", [foot_heights, foot_contacts, lock_feet, ground_feet, clean_feet,
                                feet_on_floor, ground_stats, root_from_feet])
def test_nan_is_a_motion_error_naming_the_frame(fn):
    j = still_dancer(30)
    j[7, 3, 1] = np.nan
    with pytest.raises(MotionError, match="7"):
        fn(j)


@pytest.mark.parametrize("kwargs", [{"speed": -1.0}, {"height": 0.0}, {"min_frames": 0},
                                    {"speed": float("nan")}])
def test_bad_contact_options_are_motion_errors(kwargs):
    with pytest.raises(MotionError):
        foot_contacts(still_dancer(), **kwargs)


def test_bad_lock_arguments_are_motion_errors():
    j = still_dancer()
    with pytest.raises(MotionError, match="contacts"):
        lock_feet(j, contacts=np.ones((len(j) - 1, 2), bool))
    with pytest.raises(MotionError, match="blend"):
        lock_feet(j, blend=0)
    with pytest.raises(MotionError, match="not both"):
        lock_feet(j, contacts=np.ones((len(j), 2), bool), speed=0.5)
    with pytest.raises(MotionError, match="max_float"):
        ground_feet(j, max_float=-0.1)


# -- the pipeline flag ----------------------------------------------------------------------

def test_no_foot_lock_flag_parses(tmp_path):
    from rdkit_dance.cli import build_parser
    ap = build_parser()
    music = tmp_path / "x.wav"          # the music argument must exist when parsed
    music.write_bytes(b"")
    out = str(tmp_path / "d.npz")
    assert ap.parse_args(["generate", str(music), "--out", out, "--no-foot-lock"]).no_foot_lock
    assert not ap.parse_args(["generate", str(music), "--out", out]).no_foot_lock
    assert ap.parse_args(["demo", "--no-foot-lock"]).no_foot_lock


def test_generate_cleans_feet_by_default_and_the_flag_turns_it_off():
    pytest.importorskip("torch")
    from rdkit_dance import generate, load_bundle, sample_music_path
    from rdkit_dance.pipeline import finish_joints
    bundle = load_bundle()
    raw = generate(sample_music_path(), seed=0, bundle=bundle, max_duration=8.0,
                   clean_feet=False)
    clean = generate(sample_music_path(), seed=0, bundle=bundle, max_duration=8.0)
    assert clean.meta["clean_feet"] and not raw.meta["clean_feet"]
    np.testing.assert_array_equal(clean.joints, clean_feet(raw.joints))
    assert ground_stats(clean.joints)["contact_speed"] < ground_stats(raw.joints)["contact_speed"]
    np.testing.assert_allclose(bone_lengths(clean.joints), bone_lengths(raw.joints), atol=1e-5)
    assert clean.joints[..., 1].min() >= -1e-6 and foot_heights(clean.joints).min() >= -1e-6
    # finish_joints is the one step generate() and the baselines share.
    j = raw.joints
    np.testing.assert_array_equal(finish_joints(j, rigid=False, clean_feet=True),
                                  clean_feet(finish_joints(j, rigid=False, clean_feet=False)))


def test_the_salsa_bundle_takes_its_root_path_from_the_feet():
    # The mocap preset's generation option root_from_feet: generate() then rebuilds the
    # decoder's root path from the feet before rigid bones and the cleanup; off, the path
    # is the velocity decoder's.
    pytest.importorskip("torch")
    from rdkit_dance import generate, load_bundle, sample_music_path
    salsa = load_bundle("salsa")
    kw = dict(seed=0, bundle=salsa, max_duration=8.0, rigid=False, clean_feet=False)
    on = generate(sample_music_path(), **kw)
    off = generate(sample_music_path(), generation={"root_from_feet": False}, **kw)
    assert on.meta["generation"]["root_from_feet"] and not off.meta["generation"]["root_from_feet"]
    np.testing.assert_array_equal(on.joints, root_from_feet(off.joints))
    assert ground_stats(on.joints)["contact_speed"] < ground_stats(off.joints)["contact_speed"]


# -- one home ------------------------------------------------------------------------------

def test_feet_on_the_floor_have_one_home():
    # Putting a dance on the floor (one shift, a slow floor, every frame, locked) is defined
    # in rdkit_dance.contact only: not on Dance, not in motion.py, not again elsewhere. (The
    # procedural choreography of rdkit_dance.synth_dance places its own feet while it makes
    # the motion; it is a generator, not a cleanup, and is not counted.)
    import ast
    from pathlib import Path

    from rdkit_dance.motion import Dance

    names = {"on_floor", "feet_on_floor", "ground_feet", "lock_feet", "clean_feet",
             "foot_heights", "foot_contacts"}
    pkg = Path(__file__).resolve().parents[1] / "rdkit_dance"
    found = {}
    for path in sorted(pkg.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and node.name in names:
                found.setdefault(node.name, []).append(path.relative_to(pkg).as_posix())
    assert found == {n: ["contact.py"] for n in names - {"on_floor"}}
    assert not hasattr(Dance, "on_floor")
