"""Files in and out safely: size limits for readers, atomic writes, bounded JSON.

Three things every reader and writer of the package shares:

* **Limits** (:data:`MAX_FRAMES`, :data:`MAX_FRAME_JOINTS`, ...): sizes a reader checks
  *before* it allocates, so that a small hostile file cannot make the process grow (a
  3 KB ``.npz`` with ``fps = 1e-6`` once asked for 24 GB when resampled to 60 fps). Each is
  a module-level constant; ``RDKIT_DANCE_<NAME>`` in the environment (e.g.
  ``RDKIT_DANCE_MAX_FRAMES=2000000``) or :func:`limits` in code raises it. With the
  defaults, no input under 1 MB makes a reader use more than about 1 GB (docs/reliability.md
  has the measurements).
* **Atomic writes** (:func:`atomic_write`): a temporary file beside the target, renamed over
  it once complete; on any failure (full disk, Ctrl-C, an exception in the caller) the
  temporary file is removed, so no half-written file is ever left under the target's name
  or beside it. :func:`clean_stale_temps` removes the temporaries of runs that were killed
  (``kill -9`` cannot clean up after itself).
* **Bounded JSON** (:func:`read_json`, :func:`loads_json`): file size and nesting depth are
  checked before :func:`json.loads` runs (a 100 000-deep ``[[[[...]]]]`` otherwise ends in a
  ``RecursionError``).

Only the standard library and numpy are imported here.
"""
from __future__ import annotations

import contextlib
import contextvars
import json
import os
import re
import secrets
import time
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .errors import RdkitDanceError

__all__ = ["MAX_FRAMES", "MAX_JOINTS", "MAX_FRAME_JOINTS", "MIN_FPS", "MAX_FPS",
           "MAX_FILE_BYTES", "MAX_UNPACKED_BYTES", "MAX_JSON_BYTES", "MAX_DEPTH",
           "MAX_PICKLE_ITEMS", "limit", "limits", "over_limit", "check_file_size",
           "atomic_write", "temp_path", "clean_stale_temps", "json_depth", "loads_json",
           "read_json"]

# ------------------------------------------------------------------------------- limits
#: Most frames of one dance, as read or after resampling: 2 hours at 60 fps (an hour-long
#: track must work; a dance longer than a film is a mistake or an attack).
MAX_FRAMES = 432_000
#: Most joints (BVH joints plus End Sites; J of an ``.npz``). Full-body rigs with fingers
#: have about 70-150; face rigs a few hundred.
MAX_JOINTS = 1_000
#: Most frames x joints of one motion array: 16 M cells are 190 MB of float32 positions
#: (SMPL-24 at 60 fps for 3 h), 380 MB as the float64 BVH forward kinematics works in.
MAX_FRAME_JOINTS = 16_000_000
#: Frame rates a file may declare, frames per second. Motion capture runs at 24 to about
#: 2000 fps; 1 fps or less is a slide show (``Frame Time: 3600`` asked for 7 GB).
MIN_FPS = 1.0
MAX_FPS = 10_000.0
#: Largest BVH, pickle or ``.npz`` file read into memory (1 GiB; a 1-hour 120 fps BVH of a
#: full rig is about 500 MB).
MAX_FILE_BYTES = 1 << 30
#: Largest total of an ``.npz``'s arrays once decompressed (deflate packs zeros 1000:1, so
#: a 1 MB file may unpack to 1 GB): 512 MiB.
MAX_UNPACKED_BYTES = 1 << 29
#: Largest JSON manifest (``corpus.json``, a bundle's ``manifest.json``, an ``.npz``'s
#: ``meta``): 64 MiB.
MAX_JSON_BYTES = 64 << 20
#: Deepest nesting of a BVH hierarchy or a JSON document (real rigs nest about 10-30 deep,
#: our manifests 6).
MAX_DEPTH = 200
#: Most objects a pickle may build (opcodes plus the elements of containers made by calls):
#: AIST++ motion files build about 100 (a 1-minute motion as Python lists of floats, 260 k);
#: 1 M empty sets, the worst a 1 MB pickle can make, peak at 400 MB.
MAX_PICKLE_ITEMS = 1_000_000

_NAMES = ("MAX_FRAMES", "MAX_JOINTS", "MAX_FRAME_JOINTS", "MIN_FPS", "MAX_FPS",
          "MAX_FILE_BYTES", "MAX_UNPACKED_BYTES", "MAX_JSON_BYTES", "MAX_DEPTH",
          "MAX_PICKLE_ITEMS")
_OVERRIDES: contextvars.ContextVar[dict[str, float]] = contextvars.ContextVar(
    "rdkit_dance_limits", default={})


def limit(name: str) -> float:
    """The limit in force: :func:`limits` overrides, else ``RDKIT_DANCE_<NAME>``, else the
    module constant.

    Parameters
    ----------
    name : str
        One of the constants above, e.g. ``"MAX_FRAMES"``.

    Raises
    ------
    RdkitDanceError
        If the environment variable is not a positive number.
    """
    if name not in _NAMES:
        raise KeyError(f"no limit named {name!r}; known: {', '.join(_NAMES)}")
    over = _OVERRIDES.get()
    if name in over:
        return over[name]
    env = os.environ.get(f"RDKIT_DANCE_{name}")
    if env is not None:
        try:
            value = float(env)
        except ValueError:
            value = float("nan")
        if not (value > 0 and np.isfinite(value)):
            raise RdkitDanceError(f"RDKIT_DANCE_{name}={env!r}: must be a positive number")
        return value
    return globals()[name]


@contextlib.contextmanager
def limits(**overrides: float) -> Iterator[None]:
    """Raise (or lower) limits inside a ``with`` block, for this thread / task only.

    Examples
    --------
    >>> from rdkit_dance.fileio import limits, limit
    >>> with limits(MAX_FRAMES=10**7):
    ...     limit("MAX_FRAMES")
    10000000
    """
    unknown = sorted(set(overrides) - set(_NAMES))
    if unknown:
        raise KeyError(f"no limit named {', '.join(unknown)}; known: {', '.join(_NAMES)}")
    token = _OVERRIDES.set({**_OVERRIDES.get(), **overrides})
    try:
        yield
    finally:
        _OVERRIDES.reset(token)


def over_limit(name: str, what: str) -> str:
    """The tail of a message about a limit: ``"<what> is more than the limit of N (set
    RDKIT_DANCE_NAME to raise it)"``."""
    v = limit(name)
    shown = f"{int(v):,}" if float(v).is_integer() else f"{v:g}"
    return f"{what} is more than the limit of {shown} (set RDKIT_DANCE_{name} to raise it)"


def check_file_size(path: Path, error: type[RdkitDanceError], name: str = "MAX_FILE_BYTES"
                    ) -> int:
    """The size of ``path`` in bytes; ``error`` naming the file when over the limit."""
    size = path.stat().st_size
    if size > limit(name):
        raise error(f"{path}: " + over_limit(name, f"the file's size, {size:,} bytes,"))
    return size


# ------------------------------------------------------------------------- atomic writes
_TMP_RE = re.compile(r"^\.(?P<target>.+?)\.(?P<pid>\d+)(?:[.-][0-9a-f]{8})?\.tmp(?P<suffix>\.\w+)?$")
#: Extensions whose legacy ``NAME.tmp`` temporaries (no process id) we wrote in the past.
_OWN_EXT = (".npz", ".bvh", ".json", ".pt", ".mp4", ".gif", ".png", ".csv")


def temp_path(path: str | Path) -> Path:
    """The temporary name :func:`atomic_write` uses: ``.NAME.PID.RANDOM.tmp`` beside it."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "wb", encoding: str | None = None,
                 fsync: bool = True) -> Iterator[Any]:
    """Open a temporary file that replaces ``path`` when the ``with`` block succeeds.

    The temporary file sits in the same folder (so the final :func:`os.replace` is atomic:
    readers see the old file or the new one, never a part), is flushed and fsync'ed, then
    renamed. On any exception, ``KeyboardInterrupt`` included, it is removed and the
    exception propagates; ``path`` is untouched.

    Parameters
    ----------
    path : str or Path
        The file to write; its folder is created if missing.
    mode : {'wb', 'w'}
    encoding : str, optional
        For text mode (default UTF-8).
    fsync : bool
        Flush to disk before the rename (survives a power cut, not only a kill).

    Raises
    ------
    IsADirectoryError
        If ``path`` is an existing folder (nothing is created).
    OSError
        From the file system (full disk, no permission); nothing is left behind.

    Examples
    --------
    >>> with atomic_write("out.json", "w") as fh:  # doctest: +SKIP
    ...     fh.write("{}")
    """
    path = Path(path)
    if mode not in ("wb", "w"):
        raise ValueError(f"mode must be 'wb' or 'w', got {mode!r}")
    if path.is_dir():
        raise IsADirectoryError(21, "is a folder; name a file inside it", str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    clean_stale_temps(path.parent, target=path.name)
    tmp = temp_path(path)
    try:
        with open(tmp, mode, encoding=encoding or ("utf-8" if mode == "w" else None)) as fh:
            yield fh
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True  # someone else's process, or cannot tell: keep the file
    return True


def clean_stale_temps(folder: str | Path, target: str | None = None,
                      legacy_age_s: float = 3600.0) -> list[Path]:
    """Remove temporary files that killed runs left in ``folder``.

    Removed: ``.NAME.PID[.RANDOM].tmp`` files (ours, :func:`atomic_write` and the
    checkpoint writer) whose process ``PID`` is no longer running on this machine, and
    legacy ``NAME.EXT.tmp`` files (no process id; ``EXT`` one of ours: npz, bvh, json, pt,
    mp4, gif, png, csv) older than ``legacy_age_s``. A temporary file of a live process is
    never touched.

    Parameters
    ----------
    folder : str or Path
        Not searched recursively.
    target : str, optional
        Only temporaries of this file name (e.g. ``"train_state.pt"``).
    legacy_age_s : float
        Age in seconds above which a legacy temporary counts as stale.

    Returns
    -------
    list of Path
        The files removed.
    """
    folder = Path(folder)
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    now = time.time()
    for e in entries:
        name = e.name
        if not name.endswith(".tmp") and ".tmp." not in name:
            continue
        m = _TMP_RE.match(name)
        stale = False
        if m:
            if target is not None and target not in (m["target"],
                                                     m["target"] + (m["suffix"] or "")):
                continue
            stale = not _pid_alive(int(m["pid"]))
        elif name.endswith(".tmp") and not name.startswith("."):
            base = name[:-4]
            if (target is not None and base != target) or not base.lower().endswith(_OWN_EXT):
                continue
            with contextlib.suppress(OSError):
                stale = now - e.stat().st_mtime > legacy_age_s
        if stale and e.is_file(follow_symlinks=False):
            with contextlib.suppress(OSError):
                os.unlink(e.path)
                removed.append(Path(e.path))
    return removed


# --------------------------------------------------------------------------- bounded JSON
_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.S)


def json_depth(text: str | bytes) -> int:
    """Deepest ``[``/``{`` nesting of a JSON text (brackets inside strings not counted).

    Linear time and memory (numpy over the bytes), so it can run before :func:`json.loads`
    on anything that passed the size check.
    """
    raw = text.encode("utf-8", "surrogatepass") if isinstance(text, str) else bytes(text)
    if b"[" not in raw and b"{" not in raw:
        return 0
    if b'"' in raw:
        raw = _JSON_STRING.sub(b'""', raw)
    a = np.frombuffer(raw, dtype=np.uint8)
    step = ((a == ord("[")) | (a == ord("{"))).astype(np.int32) - \
        ((a == ord("]")) | (a == ord("}"))).astype(np.int32)
    return int(np.cumsum(step).max(initial=0))


def loads_json(text: str | bytes, where: str, error: type[RdkitDanceError],
               max_depth: float | None = None) -> Any:
    """:func:`json.loads` after a depth check; every failure is ``error`` naming ``where``.

    Raises
    ------
    error
        Not UTF-8, not JSON, or nested deeper than ``max_depth`` (default
        :data:`MAX_DEPTH`).
    """
    depth_limit = limit("MAX_DEPTH") if max_depth is None else max_depth
    try:
        if isinstance(text, bytes):
            text = text.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{where}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    depth = json_depth(text)
    if depth > depth_limit:
        raise error(f"{where}: " + over_limit("MAX_DEPTH", f"JSON nesting {depth} deep"))
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{where}: not valid JSON ({exc})") from None
    except (RecursionError, ValueError) as exc:  # ValueError: e.g. int too long
        raise error(f"{where}: not usable JSON ({str(exc)[:120]})") from None


def read_json(path: str | Path, error: type[RdkitDanceError],
              max_bytes_name: str = "MAX_JSON_BYTES") -> Any:
    """Read a JSON file with the size and depth checked first.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    error
        Too big, too deep, not UTF-8, not JSON, or unreadable (the message names the file).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    check_file_size(path, error, max_bytes_name)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    return loads_json(raw, str(path), error)
