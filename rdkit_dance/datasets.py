"""Corpus folders: a ``corpus.json`` manifest beside dance and music files (docs/corpus.md, "The corpus folder").

::

    corpus.json  {"clips": [{"name", "dance", "music", "genre", "split", ...}], ...}

Paths are relative to the folder. Every training command takes any such folder, so a user's
own data becomes trainable by writing one. Extra per-clip fields (the sample corpus keeps true
beat times and the key-pose sequence) are kept in :attr:`Clip.extra`.
"""
from __future__ import annotations

import json
import os
import random
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from .errors import CorpusError, FormatError
from .fileio import atomic_write, read_json
from .motion import Dance
from .skeleton import FPS

__all__ = ["Clip", "Corpus", "load_corpus", "write_corpus", "CorpusError", "build_aist_corpus",
           "sample_corpus_path", "samples_dir"]

MANIFEST = "corpus.json"


def samples_dir() -> Path:
    """The folder of shipped samples (``data/samples`` in the source tree, or
    ``$RDKIT_DANCE_SAMPLES``): the corpus and the tiny pretrained bundle."""
    env = os.environ.get("RDKIT_DANCE_SAMPLES")
    return Path(env) if env else Path(__file__).resolve().parents[1] / "data" / "samples"


def sample_corpus_path() -> Path:
    """The small procedural corpus shipped in ``data/samples/corpus`` (8 clips, 4 styles).

    Lessons and examples use it; ``rdkit-dance synth`` makes larger ones. The environment
    variable ``RDKIT_DANCE_SAMPLES`` points at another ``data/samples`` folder.

    Raises
    ------
    CorpusError
        If the package was installed without its sample data (e.g. from a wheel).
    """
    path = samples_dir() / "corpus"
    if not (path / MANIFEST).is_file():
        raise CorpusError(f"{path}: the sample corpus is not here (install the toolkit from "
                          "its source tree with `pip install -e .`, or make one with "
                          "`rdkit-dance synth --out DIR`)")
    return path


@dataclass
class Clip:
    """One entry of a corpus: a dance, its music, genre and split."""

    name: str
    dance: Path
    music: Path | None
    genre: str
    split: str = "train"
    extra: dict = field(default_factory=dict)

    def load_dance(self, fps: float | None = 60.0, num_joints: int | None = 24) -> Dance:
        """The clip's dance (resampled to ``fps`` unless None), with genre, music and name
        filled in from the manifest where the file lacks them.

        ``num_joints`` (24: every model here is SMPL-24) is checked at load, so a corpus
        of 17-joint keypoints fails with the file named instead of deep inside training;
        ``None`` accepts any skeleton.
        """
        from .formats import load_dance
        d = load_dance(self.dance, fps=fps, num_joints=num_joints)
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
#: Per-clip fields and the JSON types they may have (None: may be null or absent).
_FIELD_TYPES = {"name": (str,), "dance": (str,), "genre": (str,), "music": (str, type(None)),
                "split": (str,)}


def load_corpus(folder: str | Path, check_files: bool = True) -> Corpus:
    """Read ``corpus.json`` from a folder.

    The file's size and nesting depth are checked before it is parsed (limits
    ``MAX_JSON_BYTES`` and ``MAX_DEPTH`` of :mod:`rdkit_dance.fileio`), then its structure:
    an object with a ``clips`` list of objects whose ``name``, ``dance``, ``genre`` (and
    ``music``, ``split`` where given) are strings.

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
    data = read_json(manifest, CorpusError)
    if not isinstance(data, dict) or not isinstance(data.get("clips"), list):
        got = type(data).__name__ if not isinstance(data, dict) else \
            f"'clips' of type {type(data.get('clips')).__name__}"
        raise CorpusError(f"{manifest}: expected an object with a 'clips' list, got {got}")
    clips = []
    seen = set()
    for i, c in enumerate(data["clips"]):
        if not isinstance(c, dict):
            raise CorpusError(f"{manifest}: clip {i} is not an object (got "
                              f"{type(c).__name__})")
        missing = [k for k in _REQUIRED if not c.get(k)]
        if missing:
            raise CorpusError(f"{manifest}: clip {i} lacks {', '.join(missing)}")
        for k, types in _FIELD_TYPES.items():
            if k in c and not isinstance(c[k], types):
                label = repr(c["name"]) if isinstance(c["name"], str) else str(i)
                raise CorpusError(f"{manifest}: clip {label}: {k!r} must be "
                                  f"{'a path string' if k in ('dance', 'music') else 'a string'}"
                                  f", got {type(c[k]).__name__}")
        if c["name"] in seen:
            raise CorpusError(f"{manifest}: clip name {c['name']!r} appears twice")
        seen.add(c["name"])
        try:
            dance = root / c["dance"]
            music = root / c["music"] if c.get("music") else None
        except ValueError as exc:  # e.g. an embedded NUL
            raise CorpusError(f"{manifest}: clip {c['name']!r}: bad path ({exc})") from None
        split = c.get("split", "train")
        if split not in ("train", "test", "val"):
            raise CorpusError(f"{manifest}: clip {c['name']!r} has split {split!r} "
                              "(use train, val or test)")
        if check_files:
            if not _is_file(dance):
                raise CorpusError(f"{manifest}: clip {c['name']!r}: dance file {dance} missing")
            if music is not None and not _is_file(music):
                raise CorpusError(f"{manifest}: clip {c['name']!r}: music file {music} missing")
        extra = {k: v for k, v in c.items() if k not in ("name", "dance", "music", "genre", "split")}
        clips.append(Clip(c["name"], dance, music, str(c["genre"]), split, extra))
    info = {k: v for k, v in data.items() if k != "clips"}
    return Corpus(root, clips, info)


def _is_file(p: Path) -> bool:
    try:
        return p.is_file()
    except (OSError, ValueError):  # a name too long for the file system, a NUL byte
        return False


def write_corpus(folder: str | Path, clips: list[Clip], **info: Any) -> Path:
    """Write ``corpus.json`` (atomically) for clips whose files live under ``folder``."""
    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    data = dict(info)
    data["clips"] = [c.to_json(root) for c in clips]
    path = root / MANIFEST
    with atomic_write(path, "w") as fh:
        fh.write(json.dumps(data, indent=1))
    return path


# ============================================================ building a corpus from AIST++
_SPLIT_FILES = {"train": "crossmodal_train.txt", "val": "crossmodal_val.txt",
                "test": "crossmodal_test.txt"}


def _read_list(path: Path) -> list[str]:
    return [ln.strip().split(".")[0] for ln in path.read_text().splitlines() if ln.strip()]


def _music_disjoint_split(music_ids: list[str], test_fraction: float, seed: int
                          ) -> dict[str, str]:
    """music id -> 'train'/'test', per genre, at least one test music for genres with two or
    more; no music is in both splits."""
    rng = random.Random(seed)
    by_genre: dict[str, list[str]] = {}
    for m in sorted(set(music_ids)):
        by_genre.setdefault(m[1:3], []).append(m)
    out = {}
    for g, ms in sorted(by_genre.items()):
        n_test = max(1, round(test_fraction * len(ms))) if len(ms) >= 2 else 0
        test = set(rng.sample(ms, n_test))
        out.update({m: "test" if m in test else "train" for m in ms})
    return out


def _find_music(music_dir: Path | None, music_id: str) -> Path | None:
    if music_dir is None:
        return None
    for ext in (".wav", ".mp3", ".ogg", ".flac", ".WAV", ".MP3"):
        p = music_dir / f"{music_id}{ext}"
        if p.is_file():
            return p
    return None


def build_aist_corpus(aist_root: str | Path, out_dir: str | Path,
                      music_dir: str | Path | None = None, on_floor: bool = True,
                      test_fraction: float = 0.2, seed: int = 0, progress: bool = False,
                      ) -> Path:
    """Make a corpus folder (docs/corpus.md, "The corpus folder") from an AIST++ download.

    Converts every ``motions/*.pkl`` under ``aist_root`` (skipping ``ignore_list.txt``) to
    our ``.npz`` in ``out_dir/dances/`` (60 fps, metres, y-up, on the floor unless
    ``on_floor=False``), pairs it with its music file ``<music id>.wav`` (or .mp3/.ogg/.flac)
    and writes ``out_dir/corpus.json``.

    Splits: with ``splits/crossmodal_{train,val,test}.txt`` (the official AIST++ music-disjoint
    splits) present, they are used and sequences in none of them are left out (AIST++ drops
    them because they share music with the test set). Otherwise music ids are split per genre,
    ``test_fraction`` of them to test, by ``seed``: no music in both splits.

    Parameters
    ----------
    aist_root : str or Path
        The AIST++ annotations folder (holding ``motions/``).
    out_dir : str or Path
        Where the corpus goes.
    music_dir : str or Path, optional
        The AIST Dance DB music folder (``mBR0.wav`` ...); default: ``aist_root/music``,
        ``aist_root/wav``, ``aist_root/musics`` or ``aist_root/audio`` if one exists.
        Without one, clips have no music (fine for the tokenizer, not for music-to-dance
        training).
    on_floor, test_fraction, seed, progress
        See above; ``progress`` shows a tqdm bar.

    Returns
    -------
    Path
        ``out_dir/corpus.json``. Its top level records the source, the split used and the
        files skipped (with the reason), clip extras the music id, situation, dancer,
        choreography and source file.

    Raises
    ------
    FileNotFoundError
        If ``aist_root`` or ``music_dir`` does not exist, or there is no ``motions/*.pkl``.
    """
    from .aist import AIST_GENRES, load_aist_pkl, parse_aist_name
    from .formats import save_npz

    root = Path(aist_root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such folder (the AIST++ annotations folder, "
                                "holding motions/)")
    motion_dir = root / "motions" if (root / "motions").is_dir() else root
    files = sorted(motion_dir.glob("*.pkl"))
    if not files:
        raise FileNotFoundError(f"{root}: no motions/*.pkl (download the AIST++ annotations "
                                "from google.github.io/aistplusplus_dataset; see docs/data.md)")
    if music_dir is not None:
        music = Path(music_dir)
        if not music.is_dir():
            raise FileNotFoundError(f"{music}: no such music folder")
    else:
        music = next((root / n for n in ("music", "wav", "musics", "audio")
                      if (root / n).is_dir()), None)
    ignore = set(_read_list(root / "ignore_list.txt")) if (root / "ignore_list.txt").is_file() \
        else set()
    split_dir = root / "splits"
    official = all((split_dir / f).is_file() for f in _SPLIT_FILES.values())
    split_of: dict[str, str] = {}
    if official:
        for split, f in _SPLIT_FILES.items():
            split_of.update({n: split for n in _read_list(split_dir / f)})
        split_source = "official AIST++ crossmodal splits"
    else:
        ids = []
        for f in files:
            try:
                ids.append(parse_aist_name(f)["music"])
            except ValueError:
                pass
        by_music = _music_disjoint_split(ids, test_fraction, seed)
        split_source = f"music-disjoint, {test_fraction:g} of each genre's music to test, seed {seed}"

    out = Path(out_dir)
    (out / "dances").mkdir(parents=True, exist_ok=True)
    clips: list[Clip] = []
    skipped: list[dict[str, str]] = []
    it = files
    if progress:
        from tqdm.auto import tqdm
        it = tqdm(files, desc="AIST++ motions", unit="file")
    for f in it:
        name = f.stem
        if name in ignore:
            skipped.append({"file": f.name, "reason": "in ignore_list.txt"})
            continue
        try:
            info = parse_aist_name(name)
        except ValueError as exc:
            skipped.append({"file": f.name, "reason": str(exc)})
            continue
        split = split_of.get(name) if official else by_music.get(info["music"], "train")
        if split is None:
            skipped.append({"file": f.name, "reason": "in no official split (shares music "
                                                      "with the test set)"})
            continue
        try:
            dance = load_aist_pkl(f, on_floor=on_floor)
        except (FormatError, OSError) as exc:
            skipped.append({"file": f.name, "reason": str(exc)})
            continue
        wav = _find_music(music, info["music"])
        if music is not None and wav is None:
            skipped.append({"file": f.name, "reason": f"no music file {info['music']}.wav in "
                                                      f"{music}"})
            continue
        dest = save_npz(dance, out / "dances" / f"{name}.npz")
        clips.append(Clip(name=name, dance=dest, music=wav, genre=info["genre"], split=split,
                          extra={"music_id": info["music"], "situation": info["situation"],
                                 "dancer": info["dancer"], "choreography": info["choreography"],
                                 "n_frames": dance.n_frames, "fps": dance.fps,
                                 "source": str(f)}))
    return write_corpus(out, clips, source="AIST++", aist_root=str(root),
                        music_dir=str(music) if music else None, split_source=split_source,
                        fps=FPS, on_floor=on_floor, genres=AIST_GENRES, skipped=skipped)


# ============================================================================ command line
def register_cli(subparsers: Any) -> None:
    """Add ``rdkit-dance aist-corpus AIST_ROOT --out DIR [--music DIR]``."""
    p = subparsers.add_parser(
        "aist-corpus", help="make a corpus folder from an AIST++ download",
        description="Convert AIST++ motions/*.pkl to .npz dances paired with their music and "
                    "write corpus.json (official music-disjoint splits if splits/ is there).")
    p.add_argument("aist_root", metavar="AIST_ROOT", help="AIST++ annotations folder (motions/)")
    p.add_argument("--out", required=True, metavar="DIR", help="corpus folder to write")
    p.add_argument("--music", metavar="DIR", default=None,
                   help="AIST Dance DB music folder (mBR0.wav ...); default AIST_ROOT/music")
    p.add_argument("--keep-height", action="store_true",
                   help="keep AIST++'s vertical offset instead of putting dancers on y = 0")
    p.add_argument("--seed", type=int, default=0, help="seed of the fallback split")
    p.set_defaults(func=_cli_corpus)


def _cli_corpus(args: Any) -> int:
    path = build_aist_corpus(args.aist_root, args.out, music_dir=args.music,
                             on_floor=not args.keep_height, seed=args.seed, progress=True)
    corpus = load_corpus(path.parent, check_files=False)
    counts = {s: len(corpus.split(s)) for s in ("train", "val", "test")}
    print(f"wrote {path}: {len(corpus)} clips ({', '.join(f'{k} {v}' for k, v in counts.items())}), "
          f"genres {' '.join(corpus.genres)}; split: {corpus.info.get('split_source')}")
    skipped = corpus.info.get("skipped") or []
    if skipped:
        print(f"skipped {len(skipped)} files, e.g. {skipped[0]['file']}: {skipped[0]['reason']}")
    if not corpus.info.get("music_dir"):
        print("note: no music folder found; clips have no music (pass --music DIR)")
    return 0
