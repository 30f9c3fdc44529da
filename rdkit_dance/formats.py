"""Reading and writing dances: our ``.npz``, AIST++ ``.pkl`` and BVH.

One entry point each way: :func:`load_dance` picks the reader by file extension and
:func:`save_dance` the writer. Every reader returns a :class:`~rdkit_dance.motion.Dance` in
metres, y-up; readers resample to 60 fps only when asked (``fps=60``).
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FormatError, MotionError
from .motion import Dance, register_io, validate_joints

__all__ = ["load_dance", "save_dance", "FormatError", "NPZ_FORMAT_VERSION"]

#: Version of our ``.npz`` layout (SPEC section 8); bumped only with a reader for the old one.
NPZ_FORMAT_VERSION = 1


_INT_FIELDS = ("beat_frames", "key_frames", "top_codes", "bottom_codes")
_STR_FIELDS = ("genre", "music", "name")


def save_npz(dance: Dance, path: str | Path) -> Path:
    """Write a dance as ``.npz`` (SPEC section 8) atomically (temp file + rename)."""
    path = Path(path)
    arrays: dict[str, Any] = {
        "joints": dance.joints.astype(np.float32),
        "fps": np.asarray(dance.fps, dtype=np.float64),
        "format_version": np.asarray(NPZ_FORMAT_VERSION),
    }
    for k in _INT_FIELDS:
        v = getattr(dance, k)
        if v is not None:
            arrays[k] = np.asarray(v, dtype=np.int64)
    for k in _STR_FIELDS:
        v = getattr(dance, k)
        if v is not None:
            arrays[k] = np.asarray(str(v))
    if dance.seed is not None:
        arrays["seed"] = np.asarray(dance.seed, dtype=np.int64)
    if dance.meta:
        arrays["meta"] = np.asarray(json.dumps(dance.meta, default=_json_default))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    tmp.replace(path)
    return path


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"cannot store {type(o).__name__} in dance metadata")


def load_npz(path: str | Path) -> Dance:
    """Read our ``.npz`` dance (no pickles are ever loaded: ``allow_pickle=False``)."""
    path = Path(path)
    if path.is_file() and not zipfile.is_zipfile(path):
        raise FormatError(f"{path}: not a readable .npz dance (not a zip archive; an .npz "
                          "is written by Dance.save or numpy.savez)")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except ValueError as exc:
        if "pickle" in str(exc):
            raise FormatError(f"{path}: not a readable .npz dance (it holds a pickled object "
                              "array; dances are plain arrays and pickles are never "
                              "loaded)") from None
        raise FormatError(f"{path}: not a readable .npz dance ({exc})") from None
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise FormatError(f"{path}: not a readable .npz dance ({exc})") from None
    if "joints" not in data:
        raise FormatError(f"{path}: no 'joints' array (keys: {sorted(data)})")
    version = int(data.get("format_version", NPZ_FORMAT_VERSION))
    if version > NPZ_FORMAT_VERSION:
        raise FormatError(f"{path}: written by a newer rdkit_dance (format {version}, "
                          f"this one reads up to {NPZ_FORMAT_VERSION}); upgrade rdkit_dance")
    # Validate here so messages name the file once (Dance would prefix its own name too).
    try:
        data["joints"] = validate_joints(data["joints"], num_joints=None, name=str(path))
    except MotionError as exc:
        raise FormatError(str(exc)) from None
    fields: dict[str, Any] = {"joints": data["joints"],
                              "fps": float(data["fps"]) if "fps" in data else 60.0}
    for k in _INT_FIELDS:
        if k in data:
            fields[k] = data[k]
    for k in _STR_FIELDS:
        if k in data:
            fields[k] = str(data[k])
    if "seed" in data:
        fields["seed"] = int(data["seed"])
    if "meta" in data:
        fields["meta"] = json.loads(str(data["meta"]))
    fields.setdefault("name", path.stem)
    try:
        return Dance(**fields)
    except MotionError as exc:
        raise FormatError(f"{path}: {exc}") from None


def load_dance(path: str | Path, fps: float | None = None, **kwargs: Any) -> Dance:
    """Load a dance from ``.npz`` (ours), AIST++ ``.pkl`` or ``.bvh``.

    Parameters
    ----------
    path : str or Path
    fps : float, optional
        Resample to this frame rate (e.g. 60) after reading.
    **kwargs
        Passed to the format's reader.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    FormatError
        If it cannot be read (the message names the file and the problem).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    ext = path.suffix.lower()
    if ext == ".npz":
        dance = load_npz(path, **kwargs)
    elif ext in (".pkl", ".pickle"):
        from .aist import load_aist_pkl
        dance = load_aist_pkl(path, **kwargs)
    elif ext == ".bvh":
        from .bvh import read_bvh
        dance = read_bvh(path, **kwargs)
    else:
        raise FormatError(f"{path}: unknown dance format {ext!r} (use .npz, .pkl or .bvh)")
    if fps is not None:
        dance = dance.resample(fps)
    return dance


def save_dance(dance: Dance, path: str | Path, **kwargs: Any) -> Path:
    """Write a dance; ``.npz`` or ``.bvh`` by extension. Returns the path written."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext == ".npz":
        return save_npz(dance, path, **kwargs)
    if ext == ".bvh":
        from .bvh import write_bvh
        return write_bvh(dance, path, **kwargs)
    raise FormatError(f"{path}: cannot write {ext!r}; use .npz or .bvh")


register_io(load_dance, save_dance)
