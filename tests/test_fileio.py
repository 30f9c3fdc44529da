"""fileio: limits and how to raise them, atomic writes that leave nothing behind, stale
temporaries of killed runs, JSON read with bounded size and depth."""
from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from rdkit_dance.errors import CorpusError, RdkitDanceError
from rdkit_dance.fileio import (MAX_FRAMES, atomic_write, clean_stale_temps, json_depth, limit,
                                limits, loads_json, read_json, temp_path)


def dead_pid() -> int:
    """The id of a process that has exited (reaped, so no process has it for a while)."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


# ------------------------------------------------------------------------------- limits
def test_limits_default_env_and_context(monkeypatch):
    assert limit("MAX_FRAMES") == MAX_FRAMES == 432_000
    monkeypatch.setenv("RDKIT_DANCE_MAX_FRAMES", "1000000")
    assert limit("MAX_FRAMES") == 1_000_000
    with limits(MAX_FRAMES=5):
        assert limit("MAX_FRAMES") == 5  # the context wins over the environment
    assert limit("MAX_FRAMES") == 1_000_000
    monkeypatch.setenv("RDKIT_DANCE_MAX_FRAMES", "lots")
    with pytest.raises(RdkitDanceError, match="RDKIT_DANCE_MAX_FRAMES='lots': must be a "
                                              "positive number"):
        limit("MAX_FRAMES")
    with pytest.raises(KeyError, match="no limit named MAX_FUN"):
        with limits(MAX_FUN=1):
            pass


# ------------------------------------------------------------------------- atomic writes
def test_atomic_write_replaces_only_when_complete(tmp_path):
    target = tmp_path / "sub" / "out.json"
    with atomic_write(target, "w") as fh:
        fh.write("{}")
    assert target.read_text() == "{}"
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_write(target, "w") as fh:
            fh.write("half")
            raise RuntimeError("boom")
    assert target.read_text() == "{}"  # the old file stays
    assert sorted(p.name for p in target.parent.iterdir()) == ["out.json"]  # no temporaries


def test_atomic_write_on_a_folder_creates_nothing(tmp_path):
    with pytest.raises(IsADirectoryError, match="is a folder"):
        with atomic_write(tmp_path, "wb"):
            pass
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_cleans_up_on_a_full_disk(tmp_path):
    # RLIMIT_FSIZE makes writes past 4 KB fail with EFBIG, as a full disk fails with ENOSPC.
    code = f"""
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
from rdkit_dance.fileio import atomic_write
try:
    with atomic_write({str(tmp_path / 'big.bin')!r}) as fh:
        fh.write(b"x" * 100_000)
except OSError as exc:
    print("OSError", exc.errno)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    assert out.stdout.startswith("OSError"), out.stderr
    assert list(tmp_path.iterdir()) == []


def test_clean_stale_temps(tmp_path):
    dead = dead_pid()
    stale = tmp_path / f".train_state.pt.{dead}.tmp"         # the checkpoint writer's
    stale2 = tmp_path / f".x.npz.{dead}.0a1b2c3d.tmp"        # atomic_write's
    video = tmp_path / f".clip.{dead}-0a1b2c3d.tmp.mp4"      # the video writer's
    live = tmp_path / f".y.npz.{os.getpid()}.0a1b2c3d.tmp"   # a live process: kept
    legacy_old, legacy_new = tmp_path / "X.npz.tmp", tmp_path / "Y.bvh.tmp"
    user = tmp_path / "notes.tmp"                            # not ours: kept
    for p in (stale, stale2, video, live, legacy_old, legacy_new, user):
        p.write_bytes(b"partial")
    old = time.time() - 7200
    os.utime(legacy_old, (old, old))
    os.utime(user, (old, old))
    assert clean_stale_temps(tmp_path, target="train_state.pt") == [stale]
    removed = clean_stale_temps(tmp_path)
    assert sorted(removed) == sorted([stale2, video, legacy_old])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [live.name, legacy_new.name, user.name])


def test_temp_name_is_hidden_and_tagged():
    t = temp_path("/x/dance.npz")
    assert t.name.startswith(".dance.npz.") and t.name.endswith(".tmp")
    assert f".{os.getpid()}." in t.name


# --------------------------------------------------------------------------- bounded JSON
def test_json_depth():
    assert json_depth('{"a": [1, {"b": []}]}') == 4
    assert json_depth('{"a": "[[[[[[not counted"}') == 1
    assert json_depth('"\\"[["') == 0
    assert json_depth("[" * 100_000 + "]" * 100_000) == 100_000


def test_deep_or_big_json_is_refused_before_parsing(tmp_path, monkeypatch):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(CorpusError, match=r"deep.json: JSON nesting 100000 deep is more than "
                                          r"the limit of 200 \(set RDKIT_DANCE_MAX_DEPTH"):
        read_json(deep, CorpusError)
    monkeypatch.setenv("RDKIT_DANCE_MAX_JSON_BYTES", "10")
    big = tmp_path / "big.json"
    big.write_text('{"a": "0123456789"}')
    with pytest.raises(CorpusError, match="big.json: the file's size, 19 bytes, is more than "
                                          "the limit of 10"):
        read_json(big, CorpusError)
    with pytest.raises(FileNotFoundError):
        read_json(tmp_path / "none.json", CorpusError)


@pytest.mark.parametrize("text,message", [
    (b"\xff\xfe{}", "not UTF-8 text"),
    (b"{'a': 1}", "not valid JSON"),
    (b'{"a": ' + b"9" * 5000 + b"}", "not usable JSON"),
])
def test_bad_json(text, message):
    with pytest.raises(CorpusError, match=f"where: {message}"):
        loads_json(text, "where", CorpusError)
