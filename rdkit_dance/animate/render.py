"""Where and how rendering may happen: the headless-OpenGL probe, input checks, the GL thread.

- :func:`check_rendering` finds out once, in a subprocess, whether off-screen OpenGL works
  (EGL or OSMesa). Without it vtk *segfaults* the whole kernel; we raise
  :class:`RenderingUnavailable` that says which system packages to install instead.
  :func:`start_rendering_check` starts that probe in the background, so a command can load
  its models meanwhile and still refuse before any work.
- :func:`as_dance`, :func:`as_frame`, :func:`check_size`, :func:`check_fps`: the checks every
  renderer runs on its input before any OpenGL work, so bad input fails fast and clearly;
  :func:`atomic_path`, so an output file appears whole or not at all.
- :class:`RenderThread` and :func:`gl_thread`: one thread that owns every long-lived OpenGL
  context of the process. An OpenGL context is current on one thread only; a vtk scene made
  on one thread and rendered from another draws garbage (vtk logs "attempt to add attribute
  without a handleless buffer"). Jupyter calls widget callbacks on whatever thread it likes
  (ipykernel 7 runs them on a subshell thread under JupyterLab 4.6's default
  ``commsOverSubshells``), so the notebook player hands all of its vtk work to this thread.

The meshes are in :mod:`.mesh`, the scene and stills in :mod:`.scene`, the files in
:mod:`.video`, the player in :mod:`.player`.
"""
from __future__ import annotations

import atexit
import contextlib
import ctypes.util
import itertools
import os
import queue
import re
import subprocess
import sys
import threading
import uuid
from concurrent.futures import Future
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from ..errors import RenderingUnavailable
from ..motion import Dance, MotionError, validate_joints
from ..skeleton import NUM_JOINTS

__all__ = ["check_rendering", "start_rendering_check", "rendering_available",
           "choose_gl_window", "probe_render", "probe_failure", "record_probe_answer",
           "INSTALL_HINT", "as_dance",
           "as_frame", "check_size", "check_fps", "atomic_path", "RenderThread", "gl_thread",
           "RenderingUnavailable"]


# ---------------------------------------------------------------------------------------------
# Headless rendering: probe once in a subprocess, because a missing EGL/OSMesa segfaults vtk.
# ---------------------------------------------------------------------------------------------

INSTALL_HINT = ("install the system packages for headless OpenGL: on Debian/Ubuntu "
                 "`apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri` (EGL), or OSMesa "
                 "(`libosmesa6`), or run under an X display")

# Renders a lit sphere in a fresh interpreter (probe_render); prints the window class on success.
_PROBE = "from rdkit_dance.animate.render import probe_render\nprint(probe_render())"


def probe_render() -> str:
    """Render a lit 32 x 32 sphere with pyvista here; the render window's vtk class name.

    What the probe runs in its fresh interpreter (and what
    :class:`~rdkit_dance.animate.worker.VideoWorker` runs first): on a machine without
    EGL, OSMesa or X this segfaults or raises, which is why it never runs in the caller.
    Exits (``SystemExit``) when the picture is blank.
    """
    import pyvista as pv

    p = pv.Plotter(off_screen=True, window_size=(32, 32))
    p.add_mesh(pv.Sphere())   # pyvista's default colour: any non-blank picture will do
    img = p.screenshot(return_img=True)
    name = p.render_window.GetClassName()
    p.close()
    if img is None or img.std() == 0:
        sys.exit("rendered image is blank")
    return name


#: What the answer depends on: the display, vtk's window class, and the variables the GL
#: loaders read (libglvnd picks its EGL vendor library from ``__EGL_VENDOR_LIBRARY_*``; a
#: machine whose libEGL finds no vendor is a machine without EGL).
_PROBE_ENV = ("DISPLAY", "WAYLAND_DISPLAY", "VTK_DEFAULT_OPENGL_WINDOW",
              "__EGL_VENDOR_LIBRARY_FILENAMES", "__EGL_VENDOR_LIBRARY_DIRS", "LD_LIBRARY_PATH",
              "LIBGL_ALWAYS_SOFTWARE")

_probe_cache: dict[tuple, str | None] = {}
#: Probes started by :func:`start_rendering_check` and not yet read, per environment key.
_probe_running: dict[tuple, subprocess.Popen] = {}
# vtk's log prefix: "2026-12-23 22:38:28.079 (   4.425s) [    7F5779057B80]file.cxx:958   WARN| "
_VTK_LOG_PREFIX = re.compile(r"^\S+ \S+ \(\s*[\d.]+s\) \[[^\]]*\]\s*\S+\s+\w+\|\s*")


def choose_gl_window() -> None:
    """Pick vtk's headless window class when there is no X display and the user did not.

    vtk >= 9.4 wheels choose X, EGL or OSMesa at run time and try X first; without a display
    that prints a warning on every plotter. Naming EGL (or OSMesa if only that exists)
    through ``VTK_DEFAULT_OPENGL_WINDOW`` skips the failed attempt.
    """
    if os.environ.get("VTK_DEFAULT_OPENGL_WINDOW") or os.environ.get("DISPLAY"):
        return
    if ctypes.util.find_library("EGL"):
        os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"
    elif ctypes.util.find_library("OSMesa"):
        os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkOSOpenGLRenderWindow"


def check_rendering(refresh: bool = False, timeout: float = 120.0) -> None:
    """Raise unless off-screen rendering with pyvista works here.

    The first call renders a sphere in a subprocess (about 2-3 s) and caches the answer for
    this process (per setting of ``DISPLAY``, ``VTK_DEFAULT_OPENGL_WINDOW`` and the variables
    the GL loaders read), so a machine without EGL or OSMesa gets this error instead of a
    segmentation fault of the caller. A probe started by :func:`start_rendering_check` is
    waited for instead of starting another.

    Parameters
    ----------
    refresh : bool
        Probe again even if an answer is cached.
    timeout : float
        Seconds to wait for the probe.

    Raises
    ------
    RenderingUnavailable
        (a ``RuntimeError``) saying what failed and which packages to install.
    """
    key = _probe_key()
    if refresh or key not in _probe_cache:
        running = _probe_running.pop(key, None)
        if refresh and running is not None:
            running.kill()
            running.wait()
            running = None
        _probe_cache[key] = _probe_result(running or _start_probe(), timeout)
    error = _probe_cache[key]
    if error is not None:
        raise RenderingUnavailable(error)


def start_rendering_check() -> None:
    """Start :func:`check_rendering`'s probe in the background and return at once.

    A command that will render calls this first, does its other preparation (loading torch
    and the models takes about as long as the probe), then calls :func:`check_rendering`,
    which waits for this probe's answer instead of starting another. Does nothing when the
    answer is known or a probe is already running.
    """
    key = _probe_key()
    if key not in _probe_cache and key not in _probe_running:
        _probe_running[key] = _start_probe()


@atexit.register
def _stop_probes() -> None:
    """A command that failed before it asked for the answer leaves no probe behind."""
    for proc in _probe_running.values():
        proc.kill()
    _probe_running.clear()


def rendering_available() -> bool:
    """``True`` if :func:`check_rendering` passes (never raises)."""
    try:
        check_rendering()
    except RenderingUnavailable:
        return False
    return True


def _probe_key() -> tuple:
    """The environment the probe's answer holds for (after :func:`choose_gl_window`)."""
    choose_gl_window()
    return tuple(os.environ.get(name) for name in _PROBE_ENV)


def _start_probe() -> subprocess.Popen:
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "1")
    return subprocess.Popen([sys.executable, "-c", _PROBE], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True,
                            env=env)


def _probe_result(proc: subprocess.Popen, timeout: float) -> str | None:
    """Wait for a probe; ``None`` on success, else the error message."""
    try:
        _, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return f"off-screen rendering probe hung (> {timeout:g} s); {INSTALL_HINT}"
    if proc.returncode == 0:
        return None
    return probe_failure(proc.returncode, stderr)


def probe_failure(returncode: int, stderr: str | None) -> str:
    """The message for a probe that ended with ``returncode`` (< 0: killed by a signal) and
    printed ``stderr``: what failed, vtk's last lines, and which packages to install."""
    if returncode < 0:
        how = f"crashed with signal {-returncode}"
        if -returncode == 11:
            how += " (segmentation fault: no usable EGL/OSMesa/X OpenGL)"
    else:
        how = f"failed (exit {returncode})"
    stderr = re.sub(r"\x1b\[[0-9;]*m", "", stderr or "")  # vtk colours its log lines
    tail = " | ".join(_VTK_LOG_PREFIX.sub("", line.strip())
                      for line in stderr.strip().splitlines()[-3:])
    return (f"off-screen rendering with pyvista/vtk is unavailable: a test render {how}"
            f"{': ' + tail if tail else ''}. To fix, {INSTALL_HINT}.")


def record_probe_answer(error: str | None) -> None:
    """Record a probe's answer got elsewhere (a :class:`~rdkit_dance.animate.worker.VideoWorker`
    probes in its own process) for this environment: :func:`check_rendering` then raises
    ``error`` (or passes, when ``None``) without probing again."""
    key = _probe_key()
    running = _probe_running.pop(key, None)
    if running is not None:
        running.kill()
        running.wait()
    _probe_cache[key] = error


# ---------------------------------------------------------------------------------------------
# Input checks (before any OpenGL work)
# ---------------------------------------------------------------------------------------------

def as_dance(dance: Any, fps: float | None = None, name: str = "dance") -> Dance:
    """A :class:`Dance` with validated SMPL-24 joints from a Dance or a (T, 24, 3) array.

    Raises
    ------
    MotionError
        Wrong shape, wrong joint count, or NaN/inf joints (naming the first bad frame).
    """
    if isinstance(dance, Dance):
        joints = validate_joints(dance.joints, NUM_JOINTS, name=dance.name or name)
        return dance if joints is dance.joints else dance.replace(joints=joints)
    joints = validate_joints(dance, NUM_JOINTS, name=name)
    return Dance(joints=joints, fps=fps or 60.0)


def as_frame(joints_frame: Any, name: str = "joints_frame") -> np.ndarray:
    """One frame of SMPL-24 joints as float64 (24, 3); :class:`MotionError` otherwise."""
    arr = np.asarray(joints_frame, dtype=np.float64)
    if arr.shape != (NUM_JOINTS, 3):
        raise MotionError(f"{name}: expected one frame of shape ({NUM_JOINTS}, 3), "
                          f"got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise MotionError(f"{name}: contains NaN/inf")
    return arr


def check_size(size: Sequence[int], multiple: int = 1, name: str = "size") -> tuple[int, int]:
    """(width, height) in pixels, each 16-8192, rounded to the nearest multiple of ``multiple``.

    ``check_size((650, 490), multiple=16) == (656, 496)``: H.264 wants whole macroblocks.
    """
    try:
        w, h = (int(round(float(v))) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (width, height) in pixels, got {size!r}") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise ValueError(f"{name} must be between 16 and 8192 pixels per side, got {(w, h)}")
    if multiple > 1:
        w = max(multiple, int(round(w / multiple)) * multiple)
        h = max(multiple, int(round(h / multiple)) * multiple)
    return w, h


def check_fps(fps: Any, name: str = "fps") -> float:
    """A frame rate in (0, 240] frames per second, as float; ``ValueError`` otherwise."""
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number of frames per second, got {fps!r}") from None
    if not (np.isfinite(fps) and 0 < fps <= 240):
        raise ValueError(f"{name} must be in (0, 240] frames per second, got {fps}")
    return fps


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a directory, expected an output file name")
    if not path.parent.exists():
        raise FileNotFoundError(f"{path}: folder {path.parent} does not exist")
    # A unique hidden name beside the target (same file system, so the rename is atomic);
    # the writer creates it with ordinary permissions.
    tmp = path.with_name(f".{path.stem}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()



# ---------------------------------------------------------------------------------------------
# The GL thread: every long-lived vtk scene lives and renders on one thread
# ---------------------------------------------------------------------------------------------

class RenderThread:
    """A worker thread that runs submitted calls one at a time, most urgent first.

    Whatever it runs owns its OpenGL contexts for good: create a scene with
    ``thread.call(DanceScene, ...)`` and render it with ``thread.call(scene.render, i)``, from
    any thread, and vtk always sees the same thread. Lower ``priority`` numbers run first;
    calls of equal priority run in the order they were submitted (so a scrub request, priority
    0, overtakes queued pre-rendering, priority 1).

    Parameters
    ----------
    name : str
        The thread's name (shows in tracebacks and ``threading.enumerate()``).

    Notes
    -----
    The thread is a daemon: a kernel that shuts down does not wait for queued renders.
    """

    def __init__(self, name: str = "rdkit-dance-gl") -> None:
        self._queue: queue.PriorityQueue = queue.PriorityQueue()
        self._order = itertools.count()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    @property
    def thread(self) -> threading.Thread:
        """The worker thread itself."""
        return self._thread

    def submit(self, fn: Callable[..., Any], *args: Any, priority: int = 0,
               **kwargs: Any) -> Future:
        """Queue ``fn(*args, **kwargs)``; returns a ``Future`` of its result."""
        future: Future = Future()
        self._queue.put((priority, next(self._order), future, fn, args, kwargs))
        return future

    def call(self, fn: Callable[..., Any], *args: Any, timeout: float | None = None,
             **kwargs: Any) -> Any:
        """Run ``fn`` on the worker and wait for its result (or its exception).

        Called from the worker itself (a submitted function calling another), it runs at once
        instead of waiting for itself.
        """
        if threading.current_thread() is self._thread:
            return fn(*args, **kwargs)
        return self.submit(fn, *args, **kwargs).result(timeout)

    def _run(self) -> None:
        while True:
            _, _, future, fn, args, kwargs = self._queue.get()
            if not future.set_running_or_notify_cancel():
                continue
            try:
                future.set_result(fn(*args, **kwargs))
            except BaseException as exc:  # handed to the caller, the worker lives on
                future.set_exception(exc)


_GL_THREAD: RenderThread | None = None
_GL_LOCK = threading.Lock()


def gl_thread() -> RenderThread:
    """The process's one :class:`RenderThread`, started on first use.

    One thread for all players: they share the CPU anyway, and a scrub of one player may
    overtake the pre-rendering of another.
    """
    global _GL_THREAD
    with _GL_LOCK:
        if _GL_THREAD is None:
            _GL_THREAD = RenderThread()
        return _GL_THREAD
