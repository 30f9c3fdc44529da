"""The studio page: a song, its beat timeline, the walk, the dance, the files.

Part of :mod:`rdkit_dance.studio` (import from there). :class:`StudioPage` lays out the
shared widgets (:mod:`.widgets`) over one :class:`.session.StudioSession`; ``rdkit-dance
studio`` serves it with Voilà, one kernel, session and temporary folder per page
(:mod:`.launch`). In a notebook, ``StudioPage()`` shows the same page.

Every button is guarded: bad input (a file that is not audio, one over the size cap, a song
without beats, a walk file for other models) becomes one line in the page's message bar and
the session goes on as it was. A bug is reported there too, in one line, with its traceback
in the server's log.
"""
from __future__ import annotations

import atexit
import sys
import threading
import traceback
import uuid
from pathlib import Path
from typing import Any, Callable, Sequence

from ..errors import RdkitDanceError, RenderingUnavailable
from .session import EXPORTS, StudioSession, label
from .uploads import MUSIC_SUFFIXES, WALK_SUFFIX, check_upload, max_upload_bytes
from .widgets import CandidatePanel, Downloader, Thumbs, Timeline, Uploader

__all__ = ["StudioPage", "Track", "bundled_tracks", "BUTTONS"]

#: The page's buttons by name; each has the CSS class ``rd-studio-<name>`` (a browser test
#: finds them by it).
BUTTONS = ("use-track", "pin", "re-walk", "undo", "generate", "export-npz", "export-bvh",
           "export-mp4", "export-walk")
#: MIME type of each export.
MIME = {"npz": "application/octet-stream", "bvh": "text/plain", "mp4": "video/mp4",
        "walk": "application/json"}
#: Input errors a button reports in one line (anything else is a bug: also one line, plus
#: the traceback in the server log). A machine without off-screen OpenGL is one of them: the
#: MP4 export and the player say which packages to install, as the command line does.
USER_ERRORS = (RdkitDanceError, ValueError, OSError, KeyError, LookupError,
               RenderingUnavailable)


class Track:
    """A song the page offers: its name, its file (never shown), its credit line."""

    def __init__(self, name: str, path: str | Path, credit: str = "") -> None:
        self.name, self.path, self.credit = name, Path(path), credit

    def to_dict(self) -> dict:
        return {"name": self.name, "path": str(self.path), "credit": self.credit}


def bundled_tracks() -> list[Track]:
    """The songs that come with the toolkit: the sample clip's procedural track and the
    real recording (CC BY 3.0, with its credit)."""
    from ..bundle import sample_music_path
    from ..datasets import REAL_MUSIC_CREDIT, sample_real_music_path
    out = []
    for path, credit in ((sample_music_path, "procedural music made by the toolkit"),
                         (sample_real_music_path, REAL_MUSIC_CREDIT)):
        try:
            p = path()
        except RdkitDanceError:          # installed without its sample data
            continue
        out.append(Track(Path(p).name, p, credit))
    return out


class StudioPage:
    """The studio as ipywidgets over one :class:`StudioSession`.

    Parameters
    ----------
    bundle : Bundle or folder, optional
        The models (default the bundled tiny models).
    tracks : sequence of Track, optional
        Songs to pick from (default :func:`bundled_tracks`).
    music : int, optional
        Index in ``tracks`` of a song to load at once.
    folder_root : str or Path, optional
        Where the session's temporary folder goes.
    max_upload : int, optional
        Upload cap, bytes (default :func:`.uploads.max_upload_bytes`).

    Attributes
    ----------
    session : StudioSession
    widget : ipywidgets.VBox
        The page (CSS class ``rd-studio``); its parts are attributes too: ``message``,
        ``timeline``, ``candidates``, ``buttons`` (see :data:`BUTTONS`), ``player_box``,
        ``player``.
    """

    def __init__(self, bundle: Any = None, tracks: Sequence[Track] | None = None,
                 music: int | None = None, folder_root: str | Path | None = None,
                 max_upload: int | None = None) -> None:
        import ipywidgets as W

        self.session = StudioSession(bundle, folder_root=folder_root, max_upload=max_upload)
        self.id = uuid.uuid4().hex[:12]
        self.tracks = list(bundled_tracks() if tracks is None else tracks)
        self.max_upload = max_upload_bytes() if max_upload is None else int(max_upload)
        self.player: Any = None
        self._upload: Any = None
        self._lock = threading.RLock()
        self._joints_of: Any = None
        self.thumbs = Thumbs(self._key_motion_joints)
        s = self.session

        self.message = W.HTML(layout=W.Layout(min_height="24px"))
        self.message.add_class("rd-studio-message")
        accept = ",".join(MUSIC_SUFFIXES + (WALK_SUFFIX,))
        self.uploader = Uploader(accept, self.max_upload, self._guarded_upload)
        self.track_pick = W.Dropdown(options=[(t.name, i) for i, t in enumerate(self.tracks)],
                                     description="or a track", layout=W.Layout(width="380px"))
        self.credit = W.HTML()
        self.track_pick.observe(lambda _c: self._show_credit(), names="value")
        self.timeline = Timeline(self.thumbs, on_select=self._guard_arg(self._selected))
        self.beat_info = W.HTML()
        self.candidates = CandidatePanel(self.thumbs, self._guard_arg(self._pick))
        self.buttons = {
            "use-track": W.Button(description="use track"),
            "pin": W.ToggleButton(description="pin beat",
                                  tooltip="keep this beat's key motion through re-walks"),
            "re-walk": W.Button(description="re-walk", button_style="info",
                                tooltip="walk every beat that is not pinned or locked again"),
            "undo": W.Button(description="undo"),
            "generate": W.Button(description="generate", button_style="success",
                                 tooltip="fill the spans between the key motions (only those "
                                         "an edit touched) and play the dance"),
        }
        for kind, text in (("npz", "npz"), ("bvh", "BVH"), ("mp4", "MP4 with music"),
                           ("walk", "walk JSON")):
            self.buttons[f"export-{kind}"] = W.Button(description=text)
        self.lock_first = W.Checkbox(description="lock first pose", indent=False,
                                     layout=W.Layout(width="140px"))
        self.lock_last = W.Checkbox(description="lock last pose", indent=False,
                                    layout=W.Layout(width="140px"))
        self.seed = W.BoundedIntText(value=s.seed, min=0, max=2**31 - 1, description="seed",
                                     layout=W.Layout(width="170px"))
        self.temperature = W.BoundedFloatText(value=s.temperature, min=0.05, max=20.0,
                                              step=0.1, description="temperature",
                                              layout=W.Layout(width="190px"))
        self.genre = W.Dropdown(options=[("any", None)], description="genre",
                                layout=W.Layout(width="200px"))
        self.gen_info = W.HTML()
        self.player_box = W.VBox()
        self.downloader = Downloader()
        b = self.buttons
        b["use-track"].on_click(self._guard(self._use_track))
        b["pin"].observe(self._guard_change(self._pin_toggled), names="value")
        b["re-walk"].on_click(self._guard(self._rewalk))
        b["undo"].on_click(self._guard(self._undo))
        b["generate"].on_click(self._guard(self._generate))
        for kind in EXPORTS:
            b[f"export-{kind}"].on_click(self._guard(lambda k=kind: self._export(k)))
        self.lock_first.observe(self._guard_change(self._locks), names="value")
        self.lock_last.observe(self._guard_change(self._locks), names="value")
        for name, w in b.items():
            w.add_class(f"rd-studio-{name}")
        for w, name in ((self.lock_first, "lock-first"), (self.lock_last, "lock-last"),
                        (self.seed, "seed"), (self.temperature, "temperature"),
                        (self.genre, "genre"), (self.track_pick, "track")):
            w.add_class(f"rd-studio-{name}")
        session_tag = W.HTML(f"<span class='rd-studio-session' data-session='{self.id}'>"
                             f"session {self.id}</span>")
        self.widget = W.VBox([
            W.HTML("<h3 style='margin:4px 0'>rdkit-dance studio</h3>"), self.message,
            W.HBox([W.HTML("<b>song</b>&nbsp;"), self.uploader.widget, self.track_pick,
                    b["use-track"]]),
            W.HBox([self.credit, session_tag]),
            self.timeline.widget,
            W.HBox([self.beat_info, b["pin"], self.lock_first, self.lock_last]),
            self.candidates.widget,
            W.HBox([self.seed, self.temperature, self.genre, b["re-walk"], b["undo"]]),
            W.HBox([b["generate"], self.gen_info]),
            self.player_box,
            W.HBox([W.HTML("<b>export</b>&nbsp;")] + [b[f"export-{k}"] for k in EXPORTS]
                   + [self.downloader.widget]),
        ])
        self.widget.add_class("rd-studio")
        atexit.register(self.close)             # the kernel ends with the page: clean up
        self._show_credit()
        self.say("upload a song (wav, mp3, ogg, flac; a walk JSON goes on the song loaded) "
                 "or pick a track")
        self.refresh()
        # The models load in the background once the page is on screen (the uploader says
        # hello): the page comes up without competing with torch's import, it is usable
        # (upload, pick) at once, and the first action that needs the models waits for them.
        self._models_thread: threading.Thread | None = None
        if music is not None:
            self._guard(lambda: self._load_track(int(music)))()

    def load_models_in_background(self) -> None:
        """Start loading the models on a thread of their own (once)."""
        with self._lock:
            if self._models_thread is None:
                self._models_thread = threading.Thread(target=self._load_models, daemon=True,
                                                       name="rdkit-dance-studio-models")
                self._models_thread.start()

    def _load_models(self) -> None:
        """Load the models (not under the page's lock: the page stays responsive)."""
        try:
            genres = self.session.bundle.graph.genres
        except Exception as exc:  # a broken bundle: said in the page, as any other problem
            self._report(exc)
            return
        self._genre_options(genres)

    def _genre_options(self, genres: Sequence[str]) -> None:
        options = [("any", None)] + [(g, g) for g in genres]
        if list(self.genre.options) != options:
            self.genre.options = options

    def _key_motion_joints(self, node: Any) -> Any:
        """A key motion as the bundle's tokenizer decodes it (the thumbnails' poses)."""
        if self._joints_of is None:
            from ..views.graph import tokenizer_thumbnails
            self._joints_of = tokenizer_thumbnails(self.session.bundle.tokenizer)
        return self._joints_of(node)

    # -- plumbing -----------------------------------------------------------------------------
    def say(self, text: str, warn: bool = False) -> None:
        """Put one line in the message bar."""
        import html
        self.message.value = (f"<span class='rd-studio-{'warning' if warn else 'info'}'>"
                              f"{'⚠ ' if warn else ''}{html.escape(text)}</span>")

    def _report(self, exc: BaseException) -> None:
        if isinstance(exc, USER_ERRORS):
            self.say(self.session.message_for(exc), warn=True)
        else:                                     # a bug: one line here, the details in the log
            traceback.print_exc(file=sys.stderr)
            self.say(f"internal error ({type(exc).__name__}: {exc}); the server log has the "
                     "details", warn=True)

    def _run(self, fn: Callable[..., Any], *args: Any) -> None:
        """Run ``fn(*args)`` under the page's lock; report what goes wrong in the page."""
        with self._lock:
            try:
                fn(*args)
            except Exception as exc:  # every failure becomes a line in the page
                self._report(exc)
                self.refresh()

    def _guard(self, fn: Callable[[], Any]) -> Callable[..., None]:
        """A button callback (its argument, the button, is not used)."""
        return lambda *_args: self._run(fn)

    def _guard_arg(self, fn: Callable[[Any], Any]) -> Callable[[Any], None]:
        """A callback of one value (a beat, a key motion)."""
        return lambda value: self._run(fn, value)

    def _guard_change(self, fn: Callable[[Any], Any]) -> Callable[[dict], None]:
        """A traitlets observer: ``fn`` gets the new value."""
        return lambda change: self._run(fn, change["new"])

    # -- actions ------------------------------------------------------------------------------
    def _show_credit(self) -> None:
        import html
        i = self.track_pick.value
        credit = self.tracks[i].credit if i is not None and i < len(self.tracks) else ""
        self.credit.value = f"<small>{html.escape(credit)}</small>"

    def _load_track(self, i: int) -> None:
        t = self.tracks[i]
        self.say(f"{t.name}: finding the beats…")
        m = self.session.set_music(t.path, t.name)
        self._song_changed()
        self.say(f"{t.name}: {m.duration:.1f} s, {self.session.n_beats} beats, "
                 f"{m.tempo:.0f} BPM; click a beat to change its key motion, then generate")

    def _use_track(self) -> None:
        if self.track_pick.value is None:
            raise RdkitDanceError("no track to pick: upload a song")
        self._load_track(int(self.track_pick.value))

    def _guarded_upload(self, content: dict, buffers: list) -> None:
        with self._lock:
            try:
                self._on_upload(content, buffers)
            except Exception as exc:  # the upload is dropped; the session goes on
                if self._upload is not None:
                    self._upload.abort()
                    self._upload = None
                self._report(exc)
                self.refresh()

    def _on_upload(self, content: dict, buffers: list) -> None:
        kind = content.get("type") if isinstance(content, dict) else None
        if kind == "hello":                      # the page is shown
            self.load_models_in_background()
        elif kind == "refused":                    # over the cap or empty: nothing was sent
            check_upload(str(content.get("name", "file")), int(content.get("size", 0)),
                         self.max_upload)
        elif kind == "begin":
            if self._upload is not None:
                self._upload.abort()
            self._upload = self.session.receive(str(content.get("name", "file")),
                                                int(content.get("size", -1)))
            self.say(f"{self._upload.name}: receiving…")
        elif kind == "chunk" and self._upload is not None:
            for buf in buffers:
                self._upload.add(bytes(buf))
        elif kind == "end" and self._upload is not None:
            up, self._upload = self._upload, None
            up.finish()
            self.say(f"{up.name}: reading…")
            text = self.session.open_upload(up)
            self._song_changed()
            self.say(text + ("; click a beat to change its key motion, then generate"
                             if up.kind == "music" else ""))
        elif kind == "failed":
            raise RdkitDanceError(f"{content.get('name')}: the browser could not read the file "
                                  f"({content.get('reason')})")

    def _song_changed(self) -> None:
        s = self.session
        m = s.music
        self.timeline.set_song(m.y, m.duration, [f / m.fps for f in s.key_frames])
        self._drop_player()
        self.refresh()

    def _selected(self, beat: int) -> None:
        self.refresh()

    def _pick(self, node: Any) -> None:
        beat = self.timeline.selected
        self.session.choose(beat, node)
        self.say(f"beat {beat}: {label(tuple(node))}")
        self.refresh()

    def _pin_toggled(self, on: bool) -> None:
        beat = self.timeline.selected
        if beat < 0 or not self.session.nodes:
            return
        if (beat in self.session.pins) != bool(on):
            self.session.pin(beat, on)
            self.say(f"beat {beat} {'pinned' if on else 'unpinned'}")
        self.refresh()

    def _locks(self, _value: Any) -> None:
        if self.session.nodes:
            self.session.set_locks(self.lock_first.value, self.lock_last.value)
        self.refresh()

    def _rewalk(self) -> None:
        s = self.session
        s.rewalk(seed=self.seed.value, temperature=self.temperature.value,
                 genre=self.genre.value)
        kept = len(s.fixed())
        self.say(f"re-walked {s.n_beats - kept} beats (seed {s.seed}, temperature "
                 f"{s.temperature:g}, genre {s.genre or 'any'}); {kept} kept")
        self.refresh()

    def _undo(self) -> None:
        what = self.session.undo()
        self.say(f"undid {what}" if what else "nothing to undo")
        self.refresh()

    def _generate(self) -> None:
        from ..animate import Player
        s = self.session
        button = self.buttons["generate"]
        button.disabled = True
        try:
            dirty = len(s.dirty_spans())
            self.say(f"generating ({dirty} span(s) to fill)…")
            dance = s.make_dance()
            r = s.last_regeneration
            self.gen_info.value = (f"<span class='rd-studio-regenerated'>{r['bottom']} of "
                                   f"{r['of_bottom']} spans interpolated in {r['seconds']:.2f} s"
                                   f"</span>")
            self._drop_player()
            self.player = Player(dance, music=s.music.path, backend="static")
            self.player_box.children = [self.player.widget]
            self.say(f"dance of {dance.duration:.1f} s ({len(dance.key_frames)} key motions, "
                     f"style {dance.meta['style_genre'] or 'none'}): press play")
        finally:
            button.disabled = False
            self.refresh()

    def _export(self, kind: str) -> None:
        if kind == "mp4":
            self.say("rendering the video with the music…")
        name, data = self.session.export(kind)
        self.downloader.send(name, data, MIME[kind])
        self.say(f"{name}: {max(1, len(data) // 1024)} kB")

    def _drop_player(self) -> None:
        if self.player is not None:
            self.player.close()
            self.player = None
        self.player_box.children = []

    # -- the picture --------------------------------------------------------------------------
    def refresh(self) -> None:
        """Show the session's state: walk, selection, candidates, controls."""
        s = self.session
        tl = self.timeline
        has = bool(s.nodes)
        dirty = s.dirty_spans() if has else []
        tl.set_walk(s.nodes, s.pins, (s.lock_first, s.lock_last), dirty,
                    caption=(f"{s.track}: {s.n_beats} beats · {len(s.pins)} pinned (●) · "
                             f"first/last locked (■) · {len(dirty)} span(s) to generate "
                             "(shaded)" if has else "no song yet"))
        beat = tl.selected
        if has and 0 <= beat < len(s.nodes):
            t = s.key_frames[beat] / s.music.fps
            self.beat_info.value = (f"<span class='rd-studio-beat'>beat {beat} at {t:.2f} s: "
                                    f"<b>{label(s.nodes[beat])}</b> ({s.how[beat]})</span>")
            self.candidates.show(s.candidates(beat), current=s.nodes[beat])
            pin = self.buttons["pin"]
            if pin.value != (beat in s.pins):
                pin.value = beat in s.pins          # the observer sees no change to make
        else:
            self.beat_info.value = "click a beat on the timeline" if has else ""
            self.candidates.show([])
        for name in ("pin", "re-walk", "generate") + tuple(f"export-{k}" for k in EXPORTS):
            self.buttons[name].disabled = not has
        self.buttons["undo"].disabled = not s.can_undo
        for box, value in ((self.lock_first, s.lock_first), (self.lock_last, s.lock_last)):
            if box.value != value:
                box.value = value
        self.seed.value, self.temperature.value = s.seed, s.temperature
        if has:
            self._genre_options(s.bundle.graph.genres)
        if self.genre.value != s.genre:
            self.genre.value = s.genre

    def _ipython_display_(self) -> None:
        from IPython.display import display
        display(self.widget)

    def close(self) -> None:
        """Stop the player and remove the session's folder."""
        try:
            self._drop_player()
        except Exception:  # the kernel is going away; the folder must go regardless
            pass
        self.session.close()
