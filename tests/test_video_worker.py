"""The video process the commands start first (rdkit_dance.animate.worker.VideoWorker), and the
quick exit of the commands that use it (rdkit_dance.cli.run)."""
from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rdkit_dance.animate import check_rendering, probe_streams, rendering_available, write_mp4
from rdkit_dance.animate.worker import VideoWorker
from rdkit_dance.errors import RenderingUnavailable
from rdkit_dance.motion import Dance

ROOT = Path(__file__).resolve().parents[1]
MUSIC = next((ROOT / "data" / "samples" / "corpus" / "music").glob("*.ogg"))
_GLVND = any(Path(d).is_dir() for d in ("/usr/share/glvnd/egl_vendor.d",
                                        "/etc/glvnd/egl_vendor.d"))


@pytest.fixture
def gl():
    """Skip where off-screen OpenGL is missing (probed when a test needs it, not at import)."""
    if not rendering_available():
        pytest.skip("no off-screen OpenGL here")


def _dance(n: int = 40) -> Dance:
    """A short made-up dance: the rest pose swaying sideways (n frames at 60 fps)."""
    from rdkit_dance.skeleton import rest_pose

    base = np.asarray(rest_pose(), dtype=np.float32)
    base = base - [0.0, base[:, 1].min(), 0.0]
    t = np.arange(n, dtype=np.float32)[:, None, None] / 60.0
    joints = base[None] + np.float32(0.2) * np.sin(2 * np.pi * t) * np.array([1, 0, 0],
                                                                               np.float32)
    return Dance(joints=joints.astype(np.float32), fps=60.0)


def test_the_worker_writes_what_write_mp4_writes_and_survives_a_bad_request(gl, tmp_path):
    dance = _dance()
    here = write_mp4(dance, tmp_path / "here.mp4", music=MUSIC, size=(160, 128))
    with VideoWorker() as worker:
        worker.wait_ready()
        there = worker.write_mp4(dance, tmp_path / "there.mp4", music=MUSIC, size=(160, 128))
        # Same scene, same encoder, same arguments: the same file, byte for byte.
        assert there.read_bytes() == here.read_bytes()
        streams = probe_streams(there)
        assert len(streams["video"]) == 1 and "160x128" in streams["video"][0]
        assert len(streams["audio"]) == 1
        # Bad music is refused with write_mp4's message, and the worker keeps working.
        junk = tmp_path / "junk.ogg"
        junk.write_bytes(b"not audio at all" * 64)
        with pytest.raises(ValueError, match="junk.ogg: ffmpeg finds no audio stream"):
            worker.write_mp4(dance, tmp_path / "bad.mp4", music=junk, size=(160, 128))
        with pytest.raises(ValueError, match="size"):
            worker.write_mp4(dance, tmp_path / "bad.mp4", size=(0, 128))
        assert not (tmp_path / "bad.mp4").exists()
        again = worker.write_mp4(dance, tmp_path / "again.mp4", size=(160, 128))
        assert probe_streams(again)["video"] and not probe_streams(again)["audio"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again.mp4", "here.mp4", "junk.ogg",
                                                          "there.mp4"]


@pytest.mark.slow
@pytest.mark.skipif(not _GLVND, reason="libEGL is not libglvnd's: its vendor files do not apply")
@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is not None,
                    reason="OSMesa is installed: without EGL, vtk renders with it")
def test_a_worker_on_a_machine_without_egl_says_so_and_the_answer_is_kept(tmp_path,
                                                                         monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("VTK_DEFAULT_OPENGL_WINDOW", raising=False)
    monkeypatch.setenv("__EGL_VENDOR_LIBRARY_FILENAMES", str(tmp_path / "no-such-vendor.json"))
    worker = VideoWorker()
    with pytest.raises(RenderingUnavailable, match="apt-get install libegl1 libegl-mesa0"):
        worker.wait_ready()
    with pytest.raises(RenderingUnavailable):       # the same answer, again
        worker.write_mp4(_dance(), tmp_path / "d.mp4")
    with pytest.raises(RenderingUnavailable):       # and for this process's own renderers
        check_rendering()
    worker.close()
    assert not (tmp_path / "d.mp4").exists()


@pytest.mark.slow   # a real process: interpreter, torch, the models, a 2-s video
def test_generate_video_as_a_process_leaves_whole_files_and_no_temporary_ones(gl, tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp), OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-m", "rdkit_dance.cli", "generate", str(MUSIC),
                        "--out", str(tmp_path / "d.npz"), "--bvh", str(tmp_path / "d.bvh"),
                        "--video", str(tmp_path / "d.mp4"), "--max-duration", "2", "--quiet"],
                       capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "video" in r.stdout and str(tmp_path / "d.mp4") in r.stdout   # flushed before exit
    from rdkit_dance.formats import load_dance

    dance = load_dance(tmp_path / "d.npz")
    streams = probe_streams(tmp_path / "d.mp4")
    assert streams["video"] and streams["audio"]
    assert (tmp_path / "d.bvh").read_text().startswith("HIERARCHY")
    assert dance.n_frames > 100
    assert list(tmp.iterdir()) == [], "the worker's or the command's temporary files remain"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.bvh", "d.mp4", "d.npz", "tmp"]
