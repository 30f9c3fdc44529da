"""Corpus folders: a ``corpus.json`` manifest beside dance and music files (SPEC section 8).

::

    corpus.json  {"clips": [{"name", "dance", "music", "genre", "split", ...}], ...}

Paths are relative to the folder. Every training command takes any such folder, so a user's
own data becomes trainable by writing one. Extra per-clip fields (the sample corpus keeps true
beat times and the key-pose sequence) are kept in :attr:`Clip.extra`.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from .motion import Dance

__all__ = ["Clip", "Corpus", "load_corpus", "write_corpus", "CorpusError"]

MANIFEST = "corpus.json"


class CorpusError(ValueError):
    """A corpus folder or manifest that cannot be used."""


@dataclass
class Clip:
    """One entry of a corpus: a dance, its music, genre and split."""

    name: str
    dance: Path
    music: Path | None
    genre: str
    split: str = "train"
    extra: dict = field(default_factory=dict)

    def load_dance(self, fps: float | None = 60.0) -> Dance:
        """The clip's dance (resampled to ``fps`` unless None), with genre, music and name
        filled in from the manifest where the file lacks them."""
        from .formats import load_dance
        d = load_dance(self.dance, fps=fps)
        return d.replace(genre=d.genre or self.genre,
                         music=d.music or (str(self.music) if self.music else None),
                         name=self.name)

    def to_json(self, root: Path) -> dict:
        out = {"name": self.name, "dance": _rel(self.dance, root),
               "music": _rel(self.music, root) if self.music else None,
               "genre": self.genre, "split": self.split}
        out.update(self.extra)
        return out


def _rel(p: Path, root: Path) -> str:
    try:
        return Path(p).resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        return str(p)


@dataclass
class Corpus:
    """A loaded corpus manifest."""

    root: Path
    clips: list[Clip]
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.clips)

    def __iter__(self) -> Iterator[Clip]:
        return iter(self.clips)

    def split(self, name: str) -> list[Clip]:
        """Clips of one split (``'train'`` or ``'test'``)."""
        return [c for c in self.clips if c.split == name]

    @property
    def train(self) -> list[Clip]:
        return self.split("train")

    @property
    def test(self) -> list[Clip]:
        return self.split("test")

    @property
    def genres(self) -> list[str]:
        """Sorted distinct genres."""
        return sorted({c.genre for c in self.clips})

    def __getitem__(self, name: str) -> Clip:
        for c in self.clips:
            if c.name == name:
                return c
        raise KeyError(f"no clip named {name!r} in {self.root}")


_REQUIRED = ("name", "dance", "genre")


def load_corpus(folder: str | Path, check_files: bool = True) -> Corpus:
    """Read ``corpus.json`` from a folder.

    Raises
    ------
    CorpusError
        If the folder or manifest is missing or malformed, or (``check_files``) a listed
        dance or music file does not exist; the message names the clip and field.
    """
    root = Path(folder)
    manifest = root / MANIFEST if root.is_dir() else root
    if root.is_file():
        root = root.parent
    if not manifest.is_file():
        raise CorpusError(f"{root}: no {MANIFEST} (make one with `rdkit-dance synth --out "
                          f"{root}` or write it by hand; see docs/data.md)")
    try:
        data = json.loads(manifest.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CorpusError(f"{manifest}: not valid JSON ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("clips"), list):
        raise CorpusError(f"{manifest}: expected an object with a 'clips' list")
    clips = []
    seen = set()
    for i, c in enumerate(data["clips"]):
        if not isinstance(c, dict):
            raise CorpusError(f"{manifest}: clip {i} is not an object")
        missing = [k for k in _REQUIRED if not c.get(k)]
        if missing:
            raise CorpusError(f"{manifest}: clip {i} lacks {', '.join(missing)}")
        if c["name"] in seen:
            raise CorpusError(f"{manifest}: clip name {c['name']!r} appears twice")
        seen.add(c["name"])
        dance = root / c["dance"]
        music = root / c["music"] if c.get("music") else None
        split = c.get("split", "train")
        if split not in ("train", "test", "val"):
            raise CorpusError(f"{manifest}: clip {c['name']!r} has split {split!r} "
                              "(use train, val or test)")
        if check_files:
            if not dance.is_file():
                raise CorpusError(f"{manifest}: clip {c['name']!r}: dance file {dance} missing")
            if music is not None and not music.is_file():
                raise CorpusError(f"{manifest}: clip {c['name']!r}: music file {music} missing")
        extra = {k: v for k, v in c.items() if k not in ("name", "dance", "music", "genre", "split")}
        clips.append(Clip(c["name"], dance, music, str(c["genre"]), split, extra))
    info = {k: v for k, v in data.items() if k != "clips"}
    return Corpus(root, clips, info)


def write_corpus(folder: str | Path, clips: list[Clip], **info: Any) -> Path:
    """Write ``corpus.json`` (atomically) for clips whose files live under ``folder``."""
    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    data = dict(info)
    data["clips"] = [c.to_json(root) for c in clips]
    path = root / MANIFEST
    tmp = path.with_name(MANIFEST + ".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    tmp.replace(path)
    return path
