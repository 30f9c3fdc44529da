"""Checkpoints every model shares: atomic writes, ``weights_only`` loads, config checks.

A checkpoint is a plain dict saved with :func:`torch.save`::

    {"format": "rdkit_dance", "version": CHECKPOINT_VERSION, "kind": "tokenizer",
     "config": {...}, "state": {...}, "extra": {...}}

``config`` is a dataclass turned into a dict; ``state`` holds tensors (model/optimizer state
dicts, statistics); ``extra`` holds plain data (epoch, step, rng state as tensors, metrics).
Everything is loadable with ``torch.load(weights_only=True)``, so a checkpoint from the
internet cannot run code. Writes go to a temporary file that is renamed into place, so a kill
mid-write never leaves a half-written checkpoint.
"""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any
from .errors import CheckpointError

__all__ = ["CHECKPOINT_VERSION", "CheckpointError", "save_checkpoint", "load_checkpoint",
           "config_to_dict", "config_from_dict", "load_weights"]

#: Bumped when the layout of ``state`` changes incompatibly.
CHECKPOINT_VERSION = 1


def config_to_dict(config: Any) -> dict:
    """A frozen config dataclass as a plain dict (tuples become lists)."""
    if dataclasses.is_dataclass(config):
        return dataclasses.asdict(config)
    if isinstance(config, dict):
        return dict(config)
    raise TypeError(f"config must be a dataclass or dict, got {type(config).__name__}")


def config_from_dict(cls: type, data: dict, path: str | Path = "checkpoint") -> Any:
    """Rebuild a config dataclass; unknown or missing fields give a clear error."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise CheckpointError(f"{path}: config has fields this version of {cls.__name__} does "
                              f"not know: {', '.join(unknown)} (checkpoint from another version?)")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name in data:
            v = data[f.name]
            kwargs[f.name] = tuple(v) if isinstance(v, list) else v
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise CheckpointError(f"{path}: config does not fit {cls.__name__} ({exc})") from None


def save_checkpoint(path: str | Path, kind: str, config: Any, state: dict,
                    extra: dict | None = None) -> Path:
    """Write a checkpoint atomically (temp file in the same folder, fsync, rename)."""
    import torch
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format": "rdkit_dance", "version": CHECKPOINT_VERSION, "kind": kind,
               "config": config_to_dict(config), "state": state, "extra": extra or {}}
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            torch.save(payload, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def load_checkpoint(path: str | Path, kind: str, config_cls: type | None = None,
                    map_location: str = "cpu") -> tuple[Any, dict, dict]:
    """Load a checkpoint of a given kind with ``weights_only=True``.

    Returns
    -------
    config, state, extra
        ``config`` is rebuilt as ``config_cls`` when given, else left a dict.

    Raises
    ------
    CheckpointError
        Missing or corrupt file, not ours, another kind, or a newer version.
    """
    import pickle
    import zipfile

    import torch
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except (RuntimeError, pickle.UnpicklingError, zipfile.BadZipFile, EOFError, OSError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(f"{path}: not a readable checkpoint ({first})") from None
    if not isinstance(payload, dict) or payload.get("format") != "rdkit_dance":
        raise CheckpointError(f"{path}: not an rdkit_dance checkpoint")
    if payload.get("kind") != kind:
        raise CheckpointError(f"{path}: a {payload.get('kind')!r} checkpoint, expected {kind!r}")
    version = payload.get("version")
    if version != CHECKPOINT_VERSION:
        raise CheckpointError(f"{path}: checkpoint version {version}, this rdkit_dance reads "
                              f"version {CHECKPOINT_VERSION}; retrain or use a matching release")
    config = payload["config"]
    if config_cls is not None:
        config = config_from_dict(config_cls, config, path)
    return config, payload["state"], payload.get("extra", {})


def load_weights(model: Any, state: dict, path: str | Path) -> Any:
    """Load ``state["model"]`` into ``model`` and return it in eval mode; weights that do not
    fit the model built from the stored config give a :class:`CheckpointError`."""
    try:
        model.load_state_dict(state["model"])
    except (KeyError, RuntimeError) as exc:
        raise CheckpointError(f"{path}: weights do not fit the stored config "
                              f"({str(exc).splitlines()[0]})") from None
    return model.eval()
