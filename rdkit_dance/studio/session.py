"""One studio session: a song, its walk on the beats, edits, undo, and the dance they make.

Part of :mod:`rdkit_dance.studio` (import from there). :class:`StudioSession` is the state
behind the page, usable without a browser (every button is a method; tests/test_studio.py
drives it):

- **The song** (:meth:`~StudioSession.set_music`): read and beat-tracked by the pipeline's
  own first stage (:func:`rdkit_dance.pipeline.music_key_frames`), so the studio puts key
  motions on exactly the beats ``generate`` would.
- **The walk**: one key motion per beat (paper 2.2). :meth:`~StudioSession.candidates` are
  the graph's next key motions after the previous beat, with their probabilities;
  :meth:`~StudioSession.choose` sets a beat, :meth:`~StudioSession.pin` keeps a beat through
  re-walks, ``lock_first`` / ``lock_last`` keep the first / last pose;
  :meth:`~StudioSession.rewalk` walks every other beat again
  (:func:`rdkit_dance.graph.walk` with those beats pinned, a seed, a temperature, a genre);
  :meth:`~StudioSession.undo` takes back any of these.
- **The dance** (:meth:`~StudioSession.make_dance`): the pipeline's stages, called as
  :func:`rdkit_dance.pipeline.generate` calls them (style vector, interpolation, decoding,
  finishing), except that the interpolation reuses every span an edit did not touch
  (:func:`rdkit_dance.interpolator.interpolate_dance` ``reuse``): after changing beat k only
  the spans next to it are decoded again.
- **Files**: :meth:`~StudioSession.export` gives npz, BVH, MP4 (with the music) or the walk
  as JSON (:mod:`.walkfile`), which :meth:`~StudioSession.load_walk` and ``rdkit-dance
  generate --walk`` read again.

Everything the page uploads lives in the session's own folder (:class:`.uploads.SessionFolder`),
removed by :meth:`~StudioSession.close`.
"""
from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import AudioError, GraphError
from ..graph.keys import KeyMotion
from .uploads import SessionFolder, Upload, user_message
from .walkfile import WalkFile, load_walk

__all__ = ["StudioSession", "EXPORTS", "label"]

#: What :meth:`StudioSession.export` writes, by kind: the file suffix.
EXPORTS = {"npz": ".npz", "bvh": ".bvh", "mp4": ".mp4", "walk": ".json"}
#: Per-beat ``how`` of a beat the user set.
CHOSEN = "chosen"


def label(node: KeyMotion) -> str:
    """A key motion as the page writes it: ``T12·B301`` (top code 12, bottom code 301)."""
    return f"T{node[0]}·B{node[1]}" if node[1] >= 0 else f"T{node[0]}"


class StudioSession:
    """The state of one studio page: song, walk, pins, locks, undo, the dance.

    Parameters
    ----------
    bundle : Bundle or folder, optional
        The models (default the bundled tiny models); its graph is walked. A folder is
        loaded on first use (:attr:`bundle`), so a page can show before torch is imported.
    folder_root : str or Path, optional
        Where the session's temporary folder is made (default the system's temp folder).
    max_upload : int, optional
        Upload cap in bytes (default :func:`.uploads.max_upload_bytes`, 200 MB).
    clean_feet : bool
        Ground and lock planted feet, as ``generate`` does by default.

    Attributes
    ----------
    music : rdkit_dance.audio.Music or None
        The song, with its beats.
    track : str
        Its name as the page shows it (a file name, never a server path).
    key_frames : np.ndarray [shape=(K,)], int64
        The beats that carry key motions, as 60 fps frames.
    nodes : list of (int, int)
        The walk: one key motion per beat, ``len(nodes) == K``.
    how : list of str
        Per beat, how its key motion came: ``chosen`` (set by hand) or a walk step's kind.
    pins : set of int
        Beats kept by :meth:`rewalk`; ``lock_first`` / ``lock_last`` keep beat 0 / K-1.
    seed, temperature, genre
        Settings of the last re-walk (``genre`` None: any genre).
    style_genre : str or None
        The genre whose style vector the dance uses (fixed at each re-walk, so an edit of one
        beat never changes the style of the whole dance).
    dance : Dance or None
        The last dance :meth:`make_dance` made.
    last_regeneration : dict
        What the last :meth:`make_dance` decoded: ``{"top": n, "bottom": n, "of_top": n,
        "of_bottom": n, "seconds": s}``.
    """

    def __init__(self, bundle: Any = None, folder_root: str | Path | None = None,
                 max_upload: int | None = None, clean_feet: bool = True) -> None:
        self._bundle_arg = bundle
        self._bundle: Any = None
        self._bundle_lock = threading.Lock()
        self.folder = SessionFolder(folder_root)
        self.max_upload = max_upload
        self.clean_feet = bool(clean_feet)
        self.music: Any = None
        self.track = ""
        self.n_frames = 0
        self.key_frames = np.zeros(0, dtype=np.int64)
        self.nodes: list[KeyMotion] = []
        self.how: list[str] = []
        self.pins: set[int] = set()
        self.lock_first = False
        self.lock_last = False
        self.seed = 0
        self.temperature = 1.0
        self.genre: str | None = None
        self.style_genre: str | None = None
        self.dance: Any = None
        self.last_regeneration: dict[str, Any] = {}
        self._undo: list[dict] = []
        self._names: dict[str, str] = {}      # server path -> the name the user gave
        self._codes: tuple | None = None      # (top, bottom, info, style) of the last dance
        self._code_vectors: Any = None

    @property
    def bundle(self) -> Any:
        """The models (loaded on first use, once, whichever thread asks first)."""
        if self._bundle is None:
            from ..bundle import Bundle, load_bundle
            with self._bundle_lock:
                if self._bundle is None:
                    arg = self._bundle_arg
                    self._bundle = arg if isinstance(arg, Bundle) else load_bundle(arg)
        return self._bundle

    # -- the song ----------------------------------------------------------------------------
    def set_music(self, path: str | Path, name: str | None = None) -> Any:
        """Use the song at ``path``: find its beats, walk the graph on them (seeded).

        Parameters
        ----------
        path : str or Path
            An audio file (wav, mp3, ogg, flac; any rate, mono or stereo).
        name : str, optional
            How the page calls it (default the file name).

        Raises
        ------
        AudioError
            Not audio, corrupt, silent, or fewer than two usable beats (the messages of
            ``generate``); the session keeps its previous song.
        """
        from ..pipeline import music_key_frames
        m, n_frames, frames = music_key_frames(Path(path))
        self.music, self.n_frames, self.key_frames = m, n_frames, frames
        self.track = name or Path(path).name
        self._names[str(path)] = self.track
        self.pins, self.lock_first, self.lock_last = set(), False, False
        self.nodes, self.how, self._undo = [], [], []
        self._codes, self.dance = None, None
        self.rewalk(record=False)
        return m

    def receive(self, name: str, size: int) -> Upload:
        """Start an upload into this session's folder (checked: suffix, size cap)."""
        return Upload(self.folder, name, size, self.max_upload)

    def open_upload(self, upload: Upload) -> str:
        """Use a finished upload: a song (:meth:`set_music`) or a walk file
        (:meth:`load_walk`); returns the page's one-line message.

        Raises
        ------
        AudioError, GraphError
            With the user's file name in the message, never the server's folder.
        """
        path = self.folder.inside(upload.path)
        self._names[str(path)] = upload.name
        try:
            if upload.kind == "walk":
                self.load_walk(path)
                return (f"{upload.name}: walk of {len(self.nodes)} beats loaded "
                        f"({len(self.pins)} pinned)")
            m = self.set_music(path, upload.name)
            return (f"{upload.name}: {m.duration:.1f} s, {len(self.key_frames)} beats, "
                    f"{m.tempo:.0f} BPM")
        except (AudioError, GraphError) as exc:
            raise type(exc)(self.message_for(exc)) from None

    def message_for(self, exc: BaseException) -> str:
        """``exc`` as one line for the page (server paths replaced by the user's names)."""
        return user_message(exc, self.folder.path, self._names)

    # -- the walk ----------------------------------------------------------------------------
    @property
    def n_beats(self) -> int:
        return len(self.key_frames)

    def fixed(self) -> dict[int, KeyMotion]:
        """``{beat: key_motion}`` a re-walk keeps: the pins and the locked first/last beats."""
        keep = set(self.pins)
        if self.lock_first and self.nodes:
            keep.add(0)
        if self.lock_last and self.nodes:
            keep.add(len(self.nodes) - 1)
        return {b: self.nodes[b] for b in sorted(keep) if b < len(self.nodes)}

    def _check_beat(self, beat: int) -> int:
        if not self.nodes:
            raise GraphError("no song yet: upload one or pick a track")
        if isinstance(beat, bool) or int(beat) != beat or not 0 <= int(beat) < len(self.nodes):
            raise GraphError(f"beat {beat!r} is outside the walk (0..{len(self.nodes) - 1})")
        return int(beat)

    def candidates(self, beat: int) -> list[tuple[KeyMotion, float, bool]]:
        """Key motions for ``beat`` with their probabilities from the graph.

        Returns
        -------
        list of (node, p, leads_on)
            ``p`` is the graph's probability of ``node`` after the previous beat's key motion
            (in the walk's genre, at its temperature; for beat 0 the start distribution);
            ``leads_on`` says whether the next beat's key motion follows ``node`` by an edge.
            Those that lead on come first, then by ``p``.
        """
        beat = self._check_beat(beat)
        g = self.bundle.graph
        succ: list = []
        p = np.zeros(0)
        if beat > 0:
            succ, p = g.next_distribution(self.nodes[beat - 1], self.genre, self.temperature)
        if not succ:   # the first beat, or a dead end before it: where dances start
            starts = g.start_counts(self.genre) or {n: g.count(n) for n in g.nodes_in(self.genre)}
            succ = sorted(starts)
            total = float(sum(starts.values()))
            p = np.array([starts[n] / total for n in succ])
        nxt = self.nodes[beat + 1] if beat + 1 < len(self.nodes) else None
        out = [(n, float(q), nxt is None or g.has_edge(n, nxt)) for n, q in zip(succ, p)]
        out.sort(key=lambda c: (not c[2], -c[1], c[0]))
        return out

    def _snapshot(self, action: str) -> None:
        self._undo.append({"action": action, "nodes": list(self.nodes), "how": list(self.how),
                           "pins": set(self.pins), "locks": (self.lock_first, self.lock_last),
                           "walk": (self.seed, self.temperature, self.genre, self.style_genre)})

    def choose(self, beat: int, node: Any) -> None:
        """Put ``node`` (any key motion of the graph) on ``beat``."""
        beat = self._check_beat(beat)
        n = self.bundle.graph.check_node(node)
        self._snapshot("choose")
        self.nodes[beat], self.how[beat] = n, CHOSEN

    def pin(self, beat: int, on: bool = True) -> None:
        """Keep (or stop keeping) ``beat``'s key motion through re-walks."""
        beat = self._check_beat(beat)
        if (beat in self.pins) != bool(on):
            self._snapshot("pin" if on else "unpin")
            (self.pins.add if on else self.pins.discard)(beat)

    def set_locks(self, first: bool | None = None, last: bool | None = None) -> None:
        """Lock the first and/or last pose (kept by re-walks)."""
        first = self.lock_first if first is None else bool(first)
        last = self.lock_last if last is None else bool(last)
        if (first, last) != (self.lock_first, self.lock_last):
            self._snapshot("lock")
            self.lock_first, self.lock_last = first, last

    def rewalk(self, seed: int | None = None, temperature: float | None = None,
               genre: str | None | type = ..., record: bool = True) -> list[KeyMotion]:
        """Walk the graph again on every beat that is not pinned or locked.

        Parameters
        ----------
        seed, temperature : optional
            Default: the session's.
        genre : str or None, optional
            Restrict the walk to a genre (None: any); default: the session's. It also fixes
            the style of the dance (the walk's majority genre when None).
        """
        from ..graph import tokenizer_code_vectors, walk
        from ..pipeline import choose_style, generation_options, walk_seed
        if not self.n_beats:
            raise GraphError("no song yet: upload one or pick a track")
        g = self.bundle.graph
        genre = self.genre if genre is ... else genre
        g.check_genre(genre)
        if self._code_vectors is None:
            self._code_vectors = tokenizer_code_vectors(self.bundle.tokenizer)
        seed = self.seed if seed is None else int(seed)
        temperature = self.temperature if temperature is None else float(temperature)
        fixed = self.fixed()
        # The walk's seed as generate() draws it: with the bundle's walk_seed_from_music
        # (the mocap preset), each song gets its own walk for the same seed.
        w = walk(g, self.n_beats, seed=walk_seed(seed, self.key_frames,
                                                 generation_options(self.bundle)),
                 temperature=temperature, genre=genre, pinned=fixed, dead_end="nearest",
                 code_vectors=self._code_vectors)
        if record:
            self._snapshot("re-walk")
        self.nodes = list(w.nodes)
        self.how = [self.how[s.beat] if s.beat in fixed and s.beat < len(self.how) else s.how
                    for s in w.log]
        self.seed, self.temperature, self.genre = seed, temperature, genre
        self.style_genre = choose_style(self.bundle, self.nodes, genre)[1]
        return self.nodes

    def undo(self) -> str | None:
        """Take back the last edit (choose, pin, lock, re-walk, load walk); returns its name,
        or None when there is nothing to undo."""
        if not self._undo:
            return None
        s = self._undo.pop()
        self.nodes, self.how, self.pins = s["nodes"], s["how"], s["pins"]
        self.lock_first, self.lock_last = s["locks"]
        self.seed, self.temperature, self.genre, self.style_genre = s["walk"]
        return s["action"]

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    # -- the dance ---------------------------------------------------------------------------
    def dirty_spans(self) -> list[int]:
        """Spans (span k runs from beat k to beat k+1) the next :meth:`make_dance` decodes
        again: those next to a beat whose key motion changed since the last dance (all of
        them before the first dance or after the style changed)."""
        n = max(0, len(self.nodes) - 1)
        if self.dance is None or self._codes is None or \
                self.dance.meta.get("style_genre") != self.style_genre:
            return list(range(n))
        old = [tuple(x[1]) for x in self.dance.meta["walk"]]
        changed = {b for b, (a, c) in enumerate(zip(old, self.nodes)) if a != c}
        return sorted({k for b in changed for k in (b - 1, b) if 0 <= k < n})

    def make_dance(self) -> Any:
        """The dance of the walk; only the spans an edit touched are interpolated again.

        The stages are the pipeline's, in ``generate``'s order and settings: the style
        vector (:func:`~rdkit_dance.pipeline.choose_style`), top then bottom codes between
        the key motions (:func:`~rdkit_dance.interpolator.interpolate_dance`, greedy, with the
        bundle's repeat penalty and minimum-change rule, and the spans of the last dance
        reused where their keys and context are unchanged), the
        tokenizer's decoder, rigid bones and planted feet
        (:func:`~rdkit_dance.pipeline.finish_joints`), then
        :func:`~rdkit_dance.pipeline.dance_from_codes`. The result equals
        ``generate(music, pinned=<every beat>, genre=style_genre, seed=seed)``.

        Returns
        -------
        Dance
            Also :attr:`dance`; ``meta["walk"]`` is ``[beat, node, how]`` per beat and
            ``meta["regenerated"]`` is :attr:`last_regeneration`.
        """
        import torch

        from ..interpolator import interpolate_dance
        from ..pipeline import choose_style, dance_from_codes, finish_joints, generation_options
        if not self.nodes:
            raise GraphError("no song yet: upload one or pick a track")
        b = self.bundle
        t0 = time.perf_counter()
        # The bundle's decoding options (its preset's: e.g. the mocap preset's repeat
        # penalty, minimum-change rule and root from the feet), as generate() uses them; they
        # act within a span, so a reused span stays what it was (the root from the feet is
        # rebuilt over the whole dance, as generate() does). Sampling would not: the studio
        # decodes greedily.
        opts = generation_options(b)
        style, style_genre = choose_style(b, self.nodes, self.style_genre)
        reuse = None
        if self._codes is not None:
            top0, bot0, info0, style0 = self._codes
            same_style = (style is None and style0 is None) or (
                style is not None and style0 is not None and np.array_equal(style, style0))
            if same_style and len(top0) == -(-self.n_frames // 16):
                reuse = (top0, bot0, info0)
        # One torch thread, as generate(): the sums then do not depend on the thread count.
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            torch.manual_seed(self.seed)
            top, bottom, info = interpolate_dance(b.top_model, b.bottom_model, self.key_frames,
                                                  list(self.nodes), self.n_frames, style=style,
                                                  return_info=True, reuse=reuse,
                                                  repeat_penalty=opts["repeat_penalty"],
                                                  max_hold=opts["max_hold"])
            t1 = time.perf_counter()
            joints = finish_joints(b.tokenizer.decode_chunked(top, bottom, np.zeros(3),
                                                              self.n_frames),
                                   True, clean_feet=self.clean_feet,
                                   root_from_feet=opts["root_from_feet"])
        finally:
            torch.set_num_threads(threads)
        self._codes = (top, bottom, info, None if style is None else np.array(style))
        self.last_regeneration = {
            "top": len(info["decoded"]["top"]), "of_top": len(info["top_spans"]),
            "bottom": len(info["decoded"]["bottom"]), "of_bottom": len(info["bottom_spans"]),
            "interpolate_s": round(t1 - t0, 4), "seconds": round(time.perf_counter() - t0, 4)}
        self.dance = dance_from_codes(
            joints, self.music, self.key_frames, top, bottom, self.genre or style_genre,
            self.seed, {"walk": [[i, list(n), h] for i, (n, h) in enumerate(zip(self.nodes,
                                                                               self.how))],
                        "style_genre": style_genre, "clean_feet": self.clean_feet,
                        "regenerated": dict(self.last_regeneration),
                        "bundle": str(b.path) if b.path else None})
        return self.dance

    # -- files -------------------------------------------------------------------------------
    def walk_file(self) -> WalkFile:
        """The session's walk as a :class:`.walkfile.WalkFile`."""
        if not self.nodes:
            raise GraphError("no walk yet: upload a song or pick a track")
        return WalkFile(key_motions=list(self.nodes), pinned=sorted(self.pins),
                        lock_first=self.lock_first, lock_last=self.lock_last, seed=self.seed,
                        temperature=self.temperature, genre=self.genre,
                        style_genre=self.style_genre, music=self.track,
                        key_frames=[int(f) for f in self.key_frames], how=list(self.how))

    def load_walk(self, source: str | Path | bytes | WalkFile) -> WalkFile:
        """Put a saved walk on the current song (undoable).

        Beat i of the file goes on beat i of the song; a song with more beats keeps its own
        key motions after the file's last beat, one with fewer leaves the file's last beats
        out.

        Raises
        ------
        GraphError
            Not a walk file, or a key motion the bundle's graph does not have.
        """
        if not self.n_beats:
            raise GraphError("load a song first, then its walk")
        w = source if isinstance(source, WalkFile) else load_walk(source)
        g = self.bundle.graph
        k = min(len(w.key_motions), self.n_beats)
        nodes = [g.check_node(n, f"walk beat {i}") for i, n in enumerate(w.key_motions[:k])]
        if w.genre is not None:
            g.check_genre(w.genre)
        self._snapshot("load walk")
        self.nodes[:k] = nodes
        self.how[:k] = (w.how[:k] if len(w.how) >= k else [CHOSEN] * k)
        self.pins = {b for b in w.pinned if b < self.n_beats}
        self.lock_first, self.lock_last = w.lock_first, w.lock_last
        self.seed, self.temperature, self.genre = w.seed, w.temperature, w.genre
        self.style_genre = w.style_genre or self.style_genre
        return w

    def export(self, kind: str) -> tuple[str, bytes]:
        """A file of the session for download: ``(file name, bytes)``.

        Parameters
        ----------
        kind : {'npz', 'bvh', 'mp4', 'walk'}
            The dance (npz: our format; BVH: Blender, Unity, MotionBuilder), a video with the
            music, or the walk as JSON (:mod:`.walkfile`). A dance is made first if the walk
            changed since the last one.
        """
        if kind not in EXPORTS:
            raise GraphError(f"export kind must be one of {sorted(EXPORTS)}, got {kind!r}")
        stem = Path(self.track).stem or "dance"
        if kind == "walk":
            return f"{stem}-walk.json", self.walk_file().to_json().encode("utf-8")
        if self.dance is None or self.dirty_spans():
            self.make_dance()
        out = self.folder.path / f"export{EXPORTS[kind]}"
        # The file names the music by its name: no server path goes out with a download.
        dance = self.dance.replace(music=self.track or None)
        if kind == "mp4":
            from ..animate import write_mp4
            from ..animate.render import gl_thread
            # vtk's GL context belongs to the thread that made it: render where the player
            # renders (ipykernel 7 runs widget callbacks on other threads).
            gl_thread().call(write_mp4, dance, out, music=self.music.path)
        else:
            dance.save(out)
        data = out.read_bytes()
        out.unlink()
        return f"{stem}-dance{EXPORTS[kind]}", data

    def close(self) -> None:
        """Remove the session's folder (uploads, exports)."""
        self.folder.close()
