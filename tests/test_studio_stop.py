"""The studio always stops: if Voilà's shutdown after Ctrl-C or SIGTERM has not ended within
``STOP_GRACE_S`` seconds, the studio kills its kernels, removes its run folder and exits 0."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

import pytest

psutil = pytest.importorskip("psutil")

from rdkit_dance.studio.launch import STOP_GRACE_S  # noqa: E402

#: A studio whose shutdown hangs: a "kernel" child process, the watch armed, then no exit.
HUNG = textwrap.dedent("""
    import subprocess, sys, time
    from pathlib import Path
    from rdkit_dance.studio.launch import watch_stop
    run = Path(sys.argv[1])
    kernel = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    print(kernel.pid, flush=True)
    watch_stop(run, 0.5)
    time.sleep(60)          # Voila's shutdown, stuck
""")


def test_a_hung_shutdown_is_cut_short(tmp_path):
    run = tmp_path / "run"
    (run / "sessions").mkdir(parents=True)
    (run / "sessions" / "upload.ogg").write_bytes(b"x")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", HUNG, str(run)], capture_output=True,
                          text=True, timeout=30, cwd=os.getcwd())
    took = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr
    kernel_pid = int(proc.stdout.split()[0])
    assert "rdkit-dance studio: stopped (1 kernel process(es) killed: the shutdown took " \
           "over 0.5 s)" in proc.stdout
    assert took < 20 and not run.exists()
    for _ in range(50):    # the killed kernel is gone (reaped once its parent exited)
        if not psutil.pid_exists(kernel_pid) or \
                psutil.Process(kernel_pid).status() == psutil.STATUS_ZOMBIE:
            break
        time.sleep(0.1)
    else:
        raise AssertionError(f"kernel {kernel_pid} still runs")


KILL = textwrap.dedent("""
    import subprocess, sys
    from rdkit_dance.studio.launch import kill_children
    kids = [subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
            for _ in range(2)]
    n = kill_children()
    print(n, [k.wait(timeout=10) for k in kids], kill_children())
""")


def test_kill_children_kills_the_processes_it_started():
    # in a process of its own: here it would kill the test run's other children too
    out = subprocess.run([sys.executable, "-c", KILL], capture_output=True, text=True,
                         timeout=30).stdout.split(maxsplit=1)
    assert out[0] == "2" and out[1].strip() == "[-9, -9] 0"
    assert 5 <= STOP_GRACE_S <= 60
