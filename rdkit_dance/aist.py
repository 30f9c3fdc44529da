"""AIST++ motion files: safe pickle loading, names, and corpus building (docs/data.md, section 2).

AIST++ (Li et al., "AI Choreographer", ICCV 2021; google.github.io/aistplusplus_dataset)
ships one pickle per sequence:

* ``motions/NAME.pkl``: ``smpl_poses`` (T, 72) local axis-angle per SMPL joint, radians;
  ``smpl_trans`` (T, 3) and ``smpl_scaling`` (1,), with ``trans / scaling`` the root
  translation in metres (the SMPL body is the zero-shape one, so every dancer has SMPL's
  size); 60 fps; y-up.
* ``keypoints3d/NAME.pkl``: ``keypoints3d`` and ``keypoints3d_optim`` (T, 17, 3), COCO-17
  keypoints in centimetres.

Pickles can run code when loaded, so these are read with :class:`RestrictedUnpickler`, which
reconstructs numpy arrays and plain Python data and refuses everything else before it runs.

Sequence names such as ``gBR_sBM_cAll_d04_mBR0_ch01`` carry genre, situation, camera, dancer,
music and choreography (:func:`parse_aist_name`). A dance's ``genre`` is the two-letter
AIST++ code (``'BR'``) and its ``music`` the music id (``'mBR0'``), as in the AIST++ tools
and the papers that use them.
"""
from __future__ import annotations

import io
import math
import pickle
import pickletools
import re
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FormatError
from .fileio import check_file_size, limit, over_limit
from .motion import Dance, MotionError, check_plausible
from .skeleton import FPS, forward_kinematics

__all__ = ["load_aist_pkl", "parse_aist_name", "safe_load_pickle", "RestrictedUnpickler",
           "AIST_GENRES", "AIST_SITUATIONS", "COCO17_NAMES",
           "AIST_FPS"]

#: AIST++ motion frame rate.
AIST_FPS = 60.0

#: The ten AIST++ genres: code -> name.
AIST_GENRES: dict[str, str] = {
    "BR": "Break", "PO": "Pop", "LO": "Lock", "MH": "Middle Hip-hop",
    "LH": "LA-style Hip-hop", "HO": "House", "WA": "Waack", "KR": "Krump",
    "JS": "Street Jazz", "JB": "Ballet Jazz",
}
#: Filming situations of the AIST Dance DB (AIST++ uses BM and FM).
AIST_SITUATIONS: dict[str, str] = {
    "BM": "Basic dance", "FM": "Advanced dance", "MM": "Moving camera", "GR": "Group dance",
    "SH": "Showcase", "CY": "Cypher", "BT": "Battle",
}
#: COCO-17 keypoint order of AIST++ ``keypoints3d``.
COCO17_NAMES: tuple[str, ...] = (
    "nose", "leye", "reye", "lear", "rear", "lshoulder", "rshoulder", "lelbow", "relbow",
    "lwrist", "rwrist", "lhip", "rhip", "lknee", "rknee", "lankle", "rankle",
)

_NAME_RE = re.compile(
    r"^g(?P<genre>[A-Z]{2})_s(?P<situation>[A-Z]{2})_c(?P<camera>All|\d{2})"
    r"_(?P<dancers>d\d{2}(?:_d\d{2})*)_m(?P<music>[A-Z]{2}\d)_ch(?P<choreo>\d{2})$")


def parse_aist_name(name: str | Path) -> dict[str, Any]:
    """Fields of an AIST++ sequence name.

    Parameters
    ----------
    name : str or Path
        ``'gBR_sBM_cAll_d04_mBR0_ch01'``, optionally with a folder and extension.

    Returns
    -------
    dict
        ``genre`` ('BR'), ``genre_name`` ('Break'), ``situation`` ('BM'),
        ``situation_name`` ('Basic dance'), ``camera`` ('cAll'), ``dancer`` ('d04'; group
        dances: 'd01_d02_d03'), ``music`` ('mBR0'), ``choreography`` ('ch01').

    Raises
    ------
    ValueError
        If the name does not follow the AIST++ pattern or names an unknown genre.

    Examples
    --------
    >>> parse_aist_name("gBR_sBM_cAll_d04_mBR0_ch01")["genre_name"]
    'Break'
    """
    stem = Path(str(name)).name.split(".")[0]
    m = _NAME_RE.match(stem)
    if not m:
        raise ValueError(f"{stem!r} is not an AIST++ name like 'gBR_sBM_cAll_d04_mBR0_ch01' "
                         "(g<genre>_s<situation>_c<camera>_d<dancer>_m<music>_ch<choreography>)")
    g = m["genre"]
    if g not in AIST_GENRES:
        raise ValueError(f"{stem!r}: unknown AIST++ genre {g!r}; known: {', '.join(AIST_GENRES)}")
    return {"genre": g, "genre_name": AIST_GENRES[g], "situation": m["situation"],
            "situation_name": AIST_SITUATIONS.get(m["situation"], "unknown"),
            "camera": "c" + m["camera"], "dancer": m["dancers"], "music": "m" + m["music"],
            "choreography": "ch" + m["choreo"]}


# ============================================================================ safe pickles
# Pickles can run code and can also make a small file build a huge object: a 54-byte
# ``list(range(50_000_000))`` (allow-listed names only) once reached 1.9 GB, and numpy's own
# ``ndarray.__setstate__`` crashes the interpreter on an object array with a short item list.
# So every allowed callable is wrapped: containers charge their length to a per-load budget
# (``MAX_PICKLE_ITEMS``, shared with the count of opcodes, checked before loading), dtypes
# are plain numeric/string ones rebuilt from their type string (never numpy's state
# machinery), and arrays are checked to hold exactly the bytes their shape needs.
_NUMPY_KINDS = "biufcSU"  # bool, ints, floats, complex, bytes, str: no objects, no records


class _DtypeSpec:
    """What ``numpy.dtype(...)`` in a pickle stands for: a type string and a byte order,
    turned into a real dtype only by the array guards (numpy never sees the pickle's dtype
    state, whose ``flags`` could otherwise mark a dtype as holding objects)."""

    __slots__ = ("spec", "byteorder")

    def __init__(self, spec: Any, align: Any = False, copy: Any = True) -> None:
        if not isinstance(spec, str) or len(spec) > 16:
            raise pickle.UnpicklingError(f"refusing numpy.dtype({str(spec)[:40]!r}): only "
                                         "numeric and string dtypes are allowed")
        try:
            dt = np.dtype(spec)
        except (TypeError, ValueError):
            raise pickle.UnpicklingError(f"refusing numpy.dtype({spec!r})") from None
        if dt.kind not in _NUMPY_KINDS or dt.fields is not None or dt.subdtype is not None:
            raise pickle.UnpicklingError(f"refusing numpy.dtype({spec!r}): only numeric and "
                                         "string dtypes are allowed (no objects or records)")
        self.spec, self.byteorder = spec, "="

    def __setstate__(self, state: Any) -> None:
        # numpy's layout: (version, byteorder, subarray, names, fields, elsize, align, flags)
        if not (isinstance(state, tuple) and len(state) in (8, 9) and state[1] in "<>|="
                and state[2] is None and state[3] is None and state[4] is None):
            raise pickle.UnpicklingError("refusing a numpy dtype state with fields or "
                                         "sub-arrays")
        self.byteorder = state[1]

    def resolve(self) -> np.dtype:
        dt = np.dtype(self.spec)
        return dt.newbyteorder(self.byteorder) if self.byteorder in "<>" else dt


def _clean_dtype(dtype: Any) -> np.dtype:
    if not isinstance(dtype, _DtypeSpec):
        raise pickle.UnpicklingError(f"refusing an array whose dtype is a "
                                     f"{type(dtype).__name__}")
    return dtype.resolve()


def _clean_shape(shape: Any) -> tuple[int, ...]:
    if not (isinstance(shape, tuple) and len(shape) <= 32
            and all(type(d) is int and d >= 0 for d in shape)):
        raise pickle.UnpicklingError(f"refusing an array shape {str(shape)[:60]}")
    return shape


class _NdarrayRef:
    """Stands for ``numpy.ndarray`` in a pickle: accepted as ``_reconstruct``'s first
    argument, refused as a call (``ndarray((10**9,), object)`` would fill 8 GB)."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        raise pickle.UnpicklingError("refusing a direct numpy.ndarray(...) call")


_NDARRAY = _NdarrayRef()


class _PickledArray(np.ndarray):
    """An array being unpickled: its ``__setstate__`` checks the state before numpy's runs
    (dtype rebuilt, shape x itemsize == len(data)); :func:`safe_load_pickle` hands out plain
    ``ndarray`` views of it."""

    def __setstate__(self, state: Any) -> None:
        if not (isinstance(state, tuple) and len(state) in (4, 5)):
            raise pickle.UnpicklingError("refusing a malformed numpy array state")
        version = state[0] if len(state) == 5 else None
        shape, dtype, fortran, data = state[-4:]
        shape, dt = _clean_shape(shape), _clean_dtype(dtype)
        if not isinstance(data, (bytes, bytearray)) or not isinstance(fortran, bool):
            raise pickle.UnpicklingError("refusing a numpy array state without raw bytes")
        n = math.prod(shape)
        if n * dt.itemsize != len(data) or (dt.itemsize == 0 and n):
            raise pickle.UnpicklingError(f"refusing a numpy array of shape {shape} and dtype "
                                         f"{dt} with {len(data)} bytes of data")
        clean = (shape, dt, fortran, data) if version is None else (version, shape, dt,
                                                                    fortran, data)
        np.ndarray.__setstate__(self, clean)


def _latin1_encode(obj: str, encoding: str = "latin1") -> bytes:
    """``_codecs.encode`` as protocol-2 pickles use it for bytes, latin-1 only."""
    if encoding not in ("latin1", "latin-1") or not isinstance(obj, str):
        raise pickle.UnpicklingError(f"refusing _codecs.encode with encoding {encoding!r}")
    return obj.encode("latin1")


def _numpy_funcs() -> tuple[Any, Any, Any]:
    try:
        from numpy._core import multiarray, numeric
    except ImportError:  # numpy < 2
        from numpy.core import multiarray, numeric  # type: ignore[no-redef]
    return multiarray._reconstruct, multiarray.scalar, getattr(numeric, "_frombuffer", None)


class RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that rebuilds numpy arrays and plain data and refuses anything else.

    ``find_class`` answers only for numpy's array/dtype/scalar reconstruction functions and
    the plain-data builtins (dict, list, tuple, set, str, bytes, numbers, range, slice,
    ``collections.OrderedDict``), each wrapped in a guard; any other global (for example
    ``os.system`` smuggled in through ``__reduce__``) raises
    :class:`pickle.UnpicklingError` before it can be called. Persistent ids are refused too.

    The guards bound what a small file can build: every container made by a call charges
    its length to a budget of ``max_items`` (default: the ``MAX_PICKLE_ITEMS`` limit of
    :mod:`rdkit_dance.fileio`); numpy dtypes must be numeric or string types (no object
    arrays, whose unpickling numpy does not check); arrays must carry exactly the bytes
    their shape needs; ``numpy.ndarray`` may not be called directly.

    Parameters
    ----------
    file : binary file
    max_items : int, optional
        Budget of container elements built by calls.
    """

    def __init__(self, file: Any, max_items: float | None = None) -> None:
        super().__init__(file)
        self.max_items = limit("MAX_PICKLE_ITEMS") if max_items is None else max_items
        self.items = 0
        self._table = self._guards()

    def charge(self, n: int, what: str) -> None:
        """Count ``n`` elements against the budget; refuse when it is spent."""
        self.items += n
        if self.items > self.max_items:
            raise pickle.UnpicklingError(f"refusing {what}: " + over_limit(
                "MAX_PICKLE_ITEMS", f"{self.items:,} elements built"))

    def _sized(self, make: Any, name: str) -> Any:
        """``make`` with its arguments' lengths (or an int size) charged first."""
        def guarded(*args: Any, **kwargs: Any) -> Any:
            if kwargs:
                raise pickle.UnpicklingError(f"refusing {name} with keyword arguments")
            for a in args:
                if type(a) is int:
                    n = a if name in ("bytes", "bytearray") else 0
                elif isinstance(a, (np.ndarray, _DtypeSpec)):
                    raise pickle.UnpicklingError(f"refusing {name}() of a numpy object")
                else:
                    try:
                        n = len(a)
                    except (TypeError, OverflowError):
                        n = 0 if isinstance(a, (float, complex, bool, type(None))) else \
                            self.max_items + 1
                self.charge(max(int(n), 0), f"{name}()")
            return make(*args)
        return guarded

    def _guards(self) -> dict[tuple[str, str], Any]:
        import builtins
        import collections

        reconstruct, scalar, frombuffer = _numpy_funcs()

        def reconstruct_guard(subtype: Any, shape: Any, typecode: Any) -> np.ndarray:
            if subtype is not _NDARRAY:
                raise pickle.UnpicklingError("refusing _reconstruct of anything but ndarray")
            _clean_shape(shape)
            if typecode not in (b"b", "b") or math.prod(shape):
                raise pickle.UnpicklingError("refusing _reconstruct with a non-empty shape")
            return reconstruct(_PickledArray, shape, typecode)

        def scalar_guard(dtype: Any, data: Any = None) -> Any:
            dt = _clean_dtype(dtype)
            if not isinstance(data, bytes) or len(data) != dt.itemsize:
                raise pickle.UnpicklingError("refusing a numpy scalar without its raw bytes")
            return scalar(dt, data)

        def frombuffer_guard(buf: Any, dtype: Any, shape: Any, order: Any) -> np.ndarray:
            dt, shape = _clean_dtype(dtype), _clean_shape(shape)
            if not isinstance(buf, (bytes, bytearray, pickle.PickleBuffer)) or \
                    order not in ("C", "F"):
                raise pickle.UnpicklingError("refusing _frombuffer without raw bytes")
            nbytes = memoryview(buf).nbytes
            if math.prod(shape) * dt.itemsize != nbytes or dt.itemsize == 0:
                raise pickle.UnpicklingError(f"refusing a numpy array of shape {shape} and "
                                             f"dtype {dt} with {nbytes} bytes of data")
            return frombuffer(buf, dt, shape, order)

        table: dict[tuple[str, str], Any] = {("numpy", "ndarray"): _NDARRAY,
                                             ("numpy", "dtype"): _DtypeSpec,
                                             ("_codecs", "encode"): self._sized(_latin1_encode,
                                                                                "encode")}
        for mod in ("numpy.core.multiarray", "numpy._core.multiarray"):
            table[(mod, "_reconstruct")] = reconstruct_guard
            table[(mod, "scalar")] = scalar_guard
        if frombuffer is not None:
            for mod in ("numpy.core.numeric", "numpy._core.numeric"):
                table[(mod, "_frombuffer")] = frombuffer_guard
        # Plain data only: nothing that reaches attributes, code or the system.
        for n in ("int", "float", "complex", "bool", "slice", "range"):
            table[("builtins", n)] = table[("__builtin__", n)] = getattr(builtins, n)
        for n in ("dict", "list", "tuple", "set", "frozenset", "bytearray", "bytes", "str"):
            table[("builtins", n)] = table[("__builtin__", n)] = self._sized(
                getattr(builtins, n), n)
        table[("collections", "OrderedDict")] = self._sized(collections.OrderedDict,
                                                            "OrderedDict")
        return table

    def find_class(self, module: str, name: str) -> Any:
        try:
            return self._table[(module, name)]
        except KeyError:
            raise pickle.UnpicklingError(
                f"refusing to load {module}.{name}: only numpy arrays and plain data "
                "(dict, list, numbers, strings) are allowed") from None

    def persistent_load(self, pid: Any) -> Any:
        raise pickle.UnpicklingError("refusing persistent ids")


def _count_opcodes(data: bytes, budget: float) -> int:
    """Opcodes of a pickle, read without building anything (:func:`pickletools.genops`);
    refused past ``budget``: each can build an object (an empty set is 216 bytes)."""
    n = 0
    for _ in pickletools.genops(data):
        n += 1
        if n > budget:
            raise pickle.UnpicklingError("refusing the pickle: " + over_limit(
                "MAX_PICKLE_ITEMS", f"{n:,}+ opcodes"))
    return n


def _plain(obj: Any, max_depth: float) -> Any:
    """The loaded object with every :class:`_PickledArray` turned into a plain ndarray view
    (iteratively; containers nested deeper than ``max_depth`` are refused)."""
    if isinstance(obj, _PickledArray):
        return obj.view(np.ndarray)
    if isinstance(obj, _DtypeSpec):
        return obj.resolve()
    if not isinstance(obj, (dict, list)):
        return obj
    root = [obj]
    stack: list[tuple[Any, int]] = [(root, 0)]
    seen: set[int] = set()
    while stack:
        node, depth = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if depth > max_depth:
            raise pickle.UnpicklingError("refusing " + over_limit(
                "MAX_DEPTH", f"containers nested {depth} deep"))
        items = node.items() if isinstance(node, dict) else enumerate(node)
        for k, v in list(items):
            if isinstance(v, _PickledArray):
                node[k] = v.view(np.ndarray)
            elif isinstance(v, _DtypeSpec):
                node[k] = v.resolve()
            elif isinstance(v, (dict, list)):
                stack.append((v, depth + 1))
    return root[0]


def safe_load_pickle(path: str | Path, max_items: float | None = None) -> Any:
    """Load a pickle with :class:`RestrictedUnpickler`, sizes bounded.

    The file size (``MAX_FILE_BYTES``) and the number of opcodes (``MAX_PICKLE_ITEMS``) are
    checked before anything is built; while loading, the guards of
    :class:`RestrictedUnpickler` bound what calls may build. Tuples and sets are returned as
    built; arrays inside dicts and lists come back as plain ``numpy.ndarray``.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    FormatError
        If it is not a pickle, is truncated, is over a limit, or asks for anything but numpy
        arrays and plain data (the message names what it asked for; nothing of it has run).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    check_file_size(path, FormatError)
    data = path.read_bytes()
    budget = limit("MAX_PICKLE_ITEMS") if max_items is None else max_items
    try:
        unpickler = RestrictedUnpickler(io.BytesIO(data), max_items=budget)
        unpickler.charge(_count_opcodes(data, budget), "opcodes")
        return _plain(unpickler.load(), limit("MAX_DEPTH"))
    except pickle.UnpicklingError as exc:
        msg = str(exc)
        if msg.startswith("refusing"):
            raise FormatError(f"{path}: unsafe pickle, {msg}") from None
        raise FormatError(f"{path}: not a readable pickle ({msg[:200]}); AIST++ files are "
                          "pickled dicts of numpy arrays") from None
    except Exception as exc:  # noqa: BLE001  anything the stdlib/numpy raise on a bad stream
        raise FormatError(f"{path}: not a readable pickle ({type(exc).__name__}: "
                          f"{str(exc)[:200] or 'truncated?'}); AIST++ files are pickled dicts "
                          "of numpy arrays") from None


# ============================================================================ reading
def _array(data: dict, key: str, path: Path, ndim_shapes: tuple[tuple[int | None, ...], ...]
           ) -> np.ndarray:
    v = data[key]
    kind = getattr(getattr(v, "dtype", None), "kind", "f")
    if kind not in "iuf":
        raise FormatError(f"{path}: {key!r} must be real numbers, got dtype {v.dtype}")
    try:
        arr = np.asarray(v, dtype=np.float64)
    except Exception:  # noqa: BLE001  TypeError, ValueError, RecursionError on odd objects
        raise FormatError(f"{path}: {key!r} is not numeric ({type(v).__name__})") from None
    for shape in ndim_shapes:
        if arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape)):
            break
    else:
        want = " or ".join("(" + ", ".join("T" if s is None else str(s) for s in sh) + ")"
                           for sh in ndim_shapes)
        raise FormatError(f"{path}: {key!r} has shape {arr.shape}, expected {want}")
    if len(arr) > limit("MAX_FRAMES"):
        raise FormatError(f"{path}: {key!r}: " + over_limit("MAX_FRAMES", f"{len(arr):,} frames"))
    bad = ~np.isfinite(arr)
    if bad.any():
        frame = int(np.nonzero(bad.reshape(len(arr), -1).any(axis=1))[0][0]) if arr.ndim else 0
        raise FormatError(f"{path}: {key!r} has NaN/inf values (first at frame {frame})")
    return arr


def _keys(data: dict) -> list[str]:
    """The dict's keys for a message: strings as they are, anything else by type (a hostile
    key's repr could be huge or recurse without end)."""
    shown = sorted(k[:40] if isinstance(k, str) else f"<{type(k).__name__}>" for k in data)
    return shown[:20] + (["..."] if len(shown) > 20 else [])


def load_aist_pkl(path: str | Path, keypoints: str = "coco17", source_fps: float = AIST_FPS,
                  on_floor: bool = False) -> Dance:
    """Read an AIST++ motion or keypoints3d pickle as a dance.

    Parameters
    ----------
    path : str or Path
        ``motions/NAME.pkl`` (``smpl_poses``, ``smpl_trans``, optional ``smpl_scaling``,
        1 if absent) or ``keypoints3d/NAME.pkl`` (``keypoints3d_optim`` preferred, else
        ``keypoints3d``; centimetres).
    keypoints : {'coco17', 'smpl24'}
        For keypoints files only. COCO-17 is not SMPL-24: ``'coco17'`` returns the 17
        keypoints as they are (``meta['skeleton'] = 'coco17'``, names in
        ``meta['joint_names']``); ``'smpl24'`` estimates SMPL-24 from them (hips, knees,
        ankles, shoulders, elbows and wrists taken as they are; head from the ears; the
        spine, pelvis, neck, clavicles, toes and hands estimated at SMPL proportions, see
        :func:`rdkit_dance.bvh.complete_smpl24`; ``meta['estimated']`` lists them). Either
        way it is an approximation of the SMPL fit in ``motions/``: prefer those.
    source_fps : float
        Frame rate of the file (AIST++: 60).
    on_floor : bool
        Shift vertically so the lowest joint touches y = 0 (AIST++ floors are not at 0).

    Returns
    -------
    Dance
        Joints in metres, y-up; ``genre`` the AIST++ genre code and ``music`` the music id
        when the file name is an AIST++ name (else None); ``meta`` holds the parsed name,
        ``smpl_scaling`` and the source.

    Raises
    ------
    FileNotFoundError, FormatError
        Missing file; unsafe, corrupt or truncated pickle; missing keys; wrong shapes;
        NaN/inf; non-positive scaling.
    """
    path = Path(path)
    if keypoints not in ("coco17", "smpl24"):
        raise FormatError(f"keypoints must be 'coco17' or 'smpl24', got {keypoints!r}")
    data = safe_load_pickle(path)
    if not isinstance(data, dict):
        raise FormatError(f"{path}: expected a dict of arrays, got {type(data).__name__}")
    try:
        info = parse_aist_name(path)
    except ValueError:
        info = {}
    meta: dict[str, Any] = {"source": "aist++", "file": str(path)}
    if info:
        meta["aist"] = info
    if "smpl_poses" in data:
        if "smpl_trans" not in data:
            raise FormatError(f"{path}: has 'smpl_poses' but no 'smpl_trans' (keys: "
                              f"{_keys(data)})")
        poses = _array(data, "smpl_poses", path, ((None, 72), (None, 24, 3)))
        trans = _array(data, "smpl_trans", path, ((None, 3),))
        if len(poses) != len(trans):
            raise FormatError(f"{path}: smpl_poses has {len(poses)} frames but smpl_trans "
                              f"{len(trans)}")
        scaling = 1.0
        if data.get("smpl_scaling") is not None:
            raw = data["smpl_scaling"]
            try:
                if getattr(getattr(raw, "dtype", None), "kind", "f") not in "iuf":
                    raise TypeError
                s = np.ravel(np.asarray(raw, dtype=np.float64))
            except Exception:  # noqa: BLE001  any odd object
                raise FormatError(f"{path}: 'smpl_scaling' is not a number") from None
            if s.size != 1:
                raise FormatError(f"{path}: 'smpl_scaling' must be one number, got shape "
                                  f"{s.shape}")
            scaling = float(s[0])
            if not (np.isfinite(scaling) and scaling > 0):
                raise FormatError(f"{path}: smpl_scaling must be positive, got {scaling}")
        joints = forward_kinematics(poses, trans / scaling)
        meta.update(format="smpl", smpl_scaling=scaling, skeleton="smpl24")
    else:
        key = next((k for k in ("keypoints3d_optim", "keypoints3d") if k in data), None)
        if key is None:
            raise FormatError(f"{path}: neither an AIST++ motion (smpl_poses, smpl_trans) nor "
                              f"a keypoints3d file; keys: {_keys(data)}")
        kp = _array(data, key, path, ((None, 17, 3),)) / 100.0  # centimetres -> metres
        meta.update(format="keypoints3d", keypoints_key=key)
        if keypoints == "coco17":
            joints = kp
            meta.update(skeleton="coco17", joint_names=list(COCO17_NAMES))
        else:
            joints, how = _coco_to_smpl24(kp)
            meta.update(skeleton="smpl24", estimated=how,
                        note="estimated from COCO-17 keypoints; approximate")
    if len(joints) == 0:
        raise FormatError(f"{path}: zero frames")
    try:
        dance = Dance(joints=joints, fps=source_fps, genre=info.get("genre"),
                      music=info.get("music"), name=path.stem, meta=meta)
    except MotionError as exc:
        raise FormatError(f"{path}: {exc}") from None
    check_plausible(dance.joints, str(path), stacklevel=3)
    return dance.on_floor() if on_floor else dance


def _coco_to_smpl24(kp: np.ndarray) -> tuple[np.ndarray, dict[str, str]]:
    """SMPL-24 estimated from COCO-17 (T, 17, 3) metres; see :func:`load_aist_pkl`."""
    from .skeleton import complete_smpl24

    c = {n: kp[:, i] for i, n in enumerate(COCO17_NAMES)}
    found = {n: c[n] for n in ("lhip", "rhip", "lknee", "rknee", "lankle", "rankle",
                               "lshoulder", "rshoulder", "lelbow", "relbow", "lwrist", "rwrist")}
    found["head"] = 0.5 * (c["lear"] + c["rear"])
    # SMPL's neck sits 0.37 of the way from the shoulder midpoint to the head joint.
    mid_sh = 0.5 * (c["lshoulder"] + c["rshoulder"])
    found["neck"] = mid_sh + 0.37 * (found["head"] - mid_sh)
    joints, how = complete_smpl24(found)
    how = {"head": "mean of the ears", "neck": "shoulder midpoint -> head at 0.37", **how}
    return joints, how
