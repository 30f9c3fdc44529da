"""Our .npz dance file (SPEC section 8), load_dance/save_dance dispatch, and bad files."""
from __future__ import annotations

import pickle

import numpy as np
import pytest

from rdkit_dance import Dance, FormatError, load_dance, save_dance
from rdkit_dance.formats import NPZ_FORMAT_VERSION, load_npz
from rdkit_dance.skeleton import forward_kinematics


def _dance(T=40, fps=60.0) -> Dance:
    rng = np.random.default_rng(0)
    poses = 0.2 * rng.normal(size=(T, 72))
    joints = forward_kinematics(poses, np.cumsum(rng.normal(scale=0.01, size=(T, 3)), 0))
    return Dance(joints=joints, fps=fps, music="track.wav", beat_frames=[0, 15, 30],
                 key_frames=[0, 16, 32], top_codes=[3, 1, 4], bottom_codes=[1, 5, 9, 2, 6],
                 genre="house", seed=7, name="demo", meta={"key_poses": ["a", "b"], "x": 1.5})


def test_npz_round_trip_keeps_every_field(tmp_path):
    d = _dance()
    path = save_dance(d, tmp_path / "sub" / "d.npz")
    assert path.is_file() and not list(tmp_path.rglob("*.tmp"))  # written atomically
    with np.load(path, allow_pickle=False) as z:  # the SPEC section 8 keys, plain arrays
        assert z["joints"].dtype == np.float32 and z["joints"].shape == (40, 24, 3)
        assert float(z["fps"]) == 60 and str(z["genre"]) == "house" and int(z["seed"]) == 7
        assert z["beat_frames"].dtype.kind == "i" and str(z["music"]) == "track.wav"
        assert int(z["format_version"]) == NPZ_FORMAT_VERSION
    back = load_dance(path)
    assert np.array_equal(back.joints, d.joints)
    for k in ("beat_frames", "key_frames", "top_codes", "bottom_codes"):
        assert np.array_equal(getattr(back, k), getattr(d, k)), k
    assert (back.fps, back.genre, back.seed, back.music, back.name) == (60, "house", 7,
                                                                        "track.wav", "demo")
    assert back.meta == d.meta
    assert np.array_equal(Dance.load(d.save(tmp_path / "e.npz")).joints, d.joints)


def test_minimal_npz_defaults(tmp_path):
    path = tmp_path / "bare.npz"
    np.savez(path, joints=np.zeros((3, 24, 3), np.float32))
    d = load_dance(path)
    assert d.fps == 60 and d.name == "bare" and d.genre is None and d.beat_frames is None


def test_load_dance_dispatch(tmp_path):
    d = _dance(T=31, fps=30)
    npz = save_dance(d, tmp_path / "a.npz")
    bvh = save_dance(d, tmp_path / "a.bvh")
    motion = {"smpl_poses": np.zeros((5, 72)), "smpl_trans": np.zeros((5, 3))}
    pkl = tmp_path / "gHO_sFM_cAll_d20_mHO1_ch05.pkl"
    pkl.write_bytes(pickle.dumps(motion))
    upper = tmp_path / "B.PICKLE"
    upper.write_bytes(pickle.dumps(motion))
    assert load_dance(npz).meta == d.meta
    assert load_dance(bvh).meta["source"] == "bvh"
    assert np.linalg.norm(load_dance(bvh).joints - d.joints, axis=-1).max() < 5e-3
    assert load_dance(pkl).genre == "HO" and load_dance(upper).n_frames == 5
    # fps= resamples whatever the format; reader options pass through.
    assert load_dance(npz, fps=60).n_frames == 61 and load_dance(bvh, fps=60).fps == 60
    assert load_dance(bvh, mapping="none").num_joints == 29
    assert load_dance(pkl, on_floor=True).joints[..., 1].min() == pytest.approx(0, abs=1e-6)


BAD = [
    ("unknown extension", "d.txt", b"joints", FormatError,
     r"unknown dance format '\.txt' \(use \.npz, \.pkl or \.bvh\)"),
    ("corrupt npz", "d.npz", b"PK\x03\x04 not really a zip", FormatError,
     r"not a readable \.npz dance"),
    ("text as npz", "d.npz", b"hello", FormatError,
     r"not a readable \.npz dance \(not a zip archive"),
]


@pytest.mark.parametrize("label,name,blob,exc,message", BAD, ids=[b[0] for b in BAD])
def test_bad_files(tmp_path, label, name, blob, exc, message):
    path = tmp_path / name
    path.write_bytes(blob)
    with pytest.raises(exc, match=message) as info:
        load_dance(path)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nope\.npz: no such file"):
        load_dance(tmp_path / "nope.npz")


def test_npz_without_joints(tmp_path):
    np.savez(tmp_path / "n.npz", positions=np.zeros((3, 24, 3)))
    with pytest.raises(FormatError, match=r"no 'joints' array \(keys: \['positions'\]\)"):
        load_dance(tmp_path / "n.npz")


def test_npz_from_newer_version(tmp_path):
    np.savez(tmp_path / "v.npz", joints=np.zeros((3, 24, 3)), format_version=99)
    with pytest.raises(FormatError, match="newer rdkit_dance \\(format 99"):
        load_dance(tmp_path / "v.npz")


def test_npz_with_nan_or_bad_shape(tmp_path):
    j = np.zeros((4, 24, 3), np.float32)
    j[2, 5, 0] = np.nan
    np.savez(tmp_path / "nan.npz", joints=j)
    with pytest.raises(FormatError, match=r"nan\.npz: 1 NaN/inf values, first at frame 2"):
        load_dance(tmp_path / "nan.npz")
    np.savez(tmp_path / "flat.npz", joints=np.zeros((4, 5)))
    with pytest.raises(FormatError, match=r"expected shape \(T, J, 3\), got \(4, 5\)"):
        load_dance(tmp_path / "flat.npz")


def test_npz_never_unpickles(tmp_path):
    """An .npz holding a pickled object array is refused (np.load(allow_pickle=False))."""
    np.savez(tmp_path / "obj.npz", joints=np.zeros((3, 24, 3)),
             meta=np.array([{"evil": 1}], dtype=object))
    with pytest.raises(FormatError, match="holds a pickled object array; .* never loaded"):
        load_dance(tmp_path / "obj.npz")


def test_truncated_npz(tmp_path):
    path = save_dance(_dance(), tmp_path / "t.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError, match="not a readable .npz dance"):
        load_dance(path)


def test_save_dance_bad_extension(tmp_path):
    with pytest.raises(FormatError, match=r"cannot write '\.gif'; use \.npz or \.bvh"):
        save_dance(_dance(), tmp_path / "d.gif")
    assert not (tmp_path / "d.gif").exists()
