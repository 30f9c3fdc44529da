"""A video writer in a process of its own, started before the dance exists.

``rdkit-dance demo`` (and ``generate --video``, ``render --video``) must check that this
machine can render before it writes anything, and then render 600 frames. The check is a
fresh interpreter that imports pyvista and renders a sphere (:func:`.render.check_rendering`:
vtk without EGL/OSMesa segfaults, so it cannot run in the caller), and the video needs the
same imports and an OpenGL context again in the caller. :class:`VideoWorker` does both in
one child process: started first, it imports pyvista and renders the probe's sphere on the
second core while the caller loads torch and makes the dance, says ``ready`` (or dies, and
its death is the probe's answer), then writes the MP4 it is sent. Measured on 2 cores:
the caller's own pyvista import and scene set-up, about 1.1 s of the demo's critical path,
leave it (docs/benchmarks.md, "Seconds to the first video").

The protocol is one JSON line each way on the child's stdin/stdout: the caller sends
``{"joints": NPY, "fps": F, "out": MP4, "music": PATH|null, "size": [W, H], "video_fps": F,
"progress": BOOL}``, the child answers ``{"ok": true}`` or ``{"error": "...", "type":
"ValueError"}``. The joints travel as a ``.npy`` file in a temporary folder of the caller's.

Run as ``python -m rdkit_dance.animate.worker [PROGRESS_FD]``; users never run it by hand.
"""
from __future__ import annotations

import builtins
import json
import os
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .. import errors
from ..errors import RenderingUnavailable
from . import render

__all__ = ["VideoWorker"]

_READY = "ready"


class VideoWorker:
    """A child process that checks off-screen rendering, then writes MP4s it is sent.

    Parameters
    ----------
    progress : bool
        Let the child draw its tqdm bar on this process's stderr.

    Examples
    --------
    >>> worker = VideoWorker()            # doctest: +SKIP
    >>> dance = generate(...)             # meanwhile the child imports pyvista and renders
    >>> worker.wait_ready()               # RenderingUnavailable if this machine cannot render
    >>> worker.write_mp4(dance, "dance.mp4", music="song.ogg")
    >>> worker.close()
    """

    def __init__(self, progress: bool = False) -> None:
        render.choose_gl_window()
        env = dict(os.environ)
        env.setdefault("OMP_NUM_THREADS", "1")
        self._log = tempfile.TemporaryFile()      # the child's stderr: vtk's messages
        self._tmp = tempfile.TemporaryDirectory(prefix="rdkit-dance-video-")
        argv = [sys.executable, "-m", "rdkit_dance.animate.worker"]
        pass_fds: tuple[int, ...] = ()
        self._progress_fd = None
        if progress:
            try:
                self._progress_fd = os.dup(sys.stderr.fileno())
            except (OSError, ValueError, AttributeError):   # no real stderr (a notebook)
                self._progress_fd = None
            if self._progress_fd is not None:
                argv.append(str(self._progress_fd))
                pass_fds = (self._progress_fd,)
        self._proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=self._log, text=True, env=env, pass_fds=pass_fds)
        self._ready: bool | None = None
        self._lock = threading.Lock()

    # -- the probe ------------------------------------------------------------------------
    def wait_ready(self, timeout: float = 120.0) -> None:
        """Wait for the child's probe; raise :class:`RenderingUnavailable` if it failed.

        The answer is recorded for :func:`.render.check_rendering` as well, so nothing in
        this process probes again.
        """
        if self._ready is None:
            line = self._read_line(timeout)
            if line is not None and line.strip() == _READY:
                self._ready = True
                render.record_probe_answer(None)
            else:
                if line is None:        # hung: stop it and say so
                    self._proc.kill()
                    self._proc.wait()
                    error = (f"off-screen rendering probe hung (> {timeout:g} s); "
                             f"{render.INSTALL_HINT}")
                else:
                    code = self._proc.wait()
                    self._log.seek(0)
                    error = render.probe_failure(code, self._log.read().decode("utf-8",
                                                                                "replace"))
                self._ready = False
                self._error = error
                render.record_probe_answer(error)
                self.close()
        if not self._ready:
            raise RenderingUnavailable(self._error)

    def _read_line(self, timeout: float) -> str | None:
        """The child's next stdout line ('' at its end), or ``None`` after ``timeout``."""
        out: list[str] = []
        reader = threading.Thread(target=lambda: out.append(self._proc.stdout.readline()),
                                  daemon=True)
        reader.start()
        reader.join(timeout)
        return out[0] if out else None

    # -- the video ------------------------------------------------------------------------
    def write_mp4(self, dance: Any, path: str | Path, music: str | Path | None = None,
                  size: Sequence[int] = (512, 384), fps: float = 30.0) -> Path:
        """Have the child write ``dance`` as :func:`.video.write_mp4` does; ``path``.

        Raises what :func:`.video.write_mp4` raises (``ValueError`` for a failed encode or
        bad music, ``FileNotFoundError``), with its message; ``RenderingUnavailable`` if the
        probe failed; ``RuntimeError`` if the child died.
        """
        self.wait_ready()
        d = render.as_dance(dance)     # bad joints refused here; music, size and fps by the child
        path = Path(path)
        with self._lock:
            joints = Path(self._tmp.name) / "joints.npy"
            np.save(joints, np.asarray(d.joints, dtype=np.float32))
            request = {"joints": str(joints), "fps": float(d.fps), "out": str(path.absolute()),
                       "music": None if music is None else str(Path(music).absolute()),
                       "size": [int(v) for v in size], "video_fps": float(fps),
                       "progress": self._progress_fd is not None}
            try:
                self._proc.stdin.write(json.dumps(request) + "\n")
                self._proc.stdin.flush()
                line = self._proc.stdout.readline()
            except BrokenPipeError:
                line = ""
        if not line:
            code = self._proc.wait()
            self._log.seek(0)
            tail = self._log.read().decode("utf-8", "replace").strip().splitlines()[-3:]
            raise RuntimeError(f"the video writer process ended (exit {code}) while writing "
                               f"{path}: {' | '.join(tail) or 'no message'}")
        answer = json.loads(line)
        if "error" in answer:
            # The child's exception class again: a builtin or one of the package's own.
            kind = getattr(errors, answer.get("type", ""), None) or getattr(
                builtins, answer.get("type", ""), None)
            if not (isinstance(kind, type) and issubclass(kind, Exception)):
                kind = RuntimeError
            raise kind(answer["error"])
        return path

    def close(self) -> None:
        """End the child (it exits when its stdin closes) and remove the temporary folder."""
        if self._proc.poll() is None:
            try:
                self._proc.stdin.close()
            except BrokenPipeError:
                pass
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        if self._progress_fd is not None:
            os.close(self._progress_fd)
            self._progress_fd = None
        self._log.close()
        self._tmp.cleanup()

    def __enter__(self) -> "VideoWorker":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _serve(progress_fd: int | None) -> None:
    """The child: the probe, ``ready``, then one MP4 per request line until stdin closes."""
    render.probe_render()               # a segfault or an exception here is the answer
    print(_READY, flush=True)
    from ..motion import Dance
    from .video import write_mp4

    progress_stream = os.fdopen(progress_fd, "w") if progress_fd is not None else None
    for line in sys.stdin:
        req = json.loads(line)
        try:
            dance = Dance(joints=np.load(req["joints"]), fps=req["fps"])
            stderr = sys.stderr
            if req.get("progress") and progress_stream is not None:
                sys.stderr = progress_stream            # tqdm draws on the caller's stderr
            try:
                write_mp4(dance, req["out"], music=req["music"], size=req["size"],
                          fps=req["video_fps"], progress=bool(req.get("progress")))
            finally:
                sys.stderr = stderr
            answer: dict[str, Any] = {"ok": True}
        except Exception as exc:        # noqa: BLE001 - every failure goes back as a message
            answer = {"error": str(exc), "type": type(exc).__name__}
        print(json.dumps(answer), flush=True)
    # Every file is written and closed: skip vtk's teardown (0.3 s), as cli.run does.
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    _serve(int(sys.argv[1]) if len(sys.argv) > 1 else None)
