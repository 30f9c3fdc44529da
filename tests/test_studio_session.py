"""The studio's engine through its public behaviour (rdkit_dance.studio), without a browser.

Partial regeneration (only the spans next to an edited beat are decoded again, every other
span's codes stay bitwise, the seams move no faster than the training data), pins and locks
kept by re-walks, undo, the walk file round trip (studio -> JSON -> studio or ``generate
--walk``: the same dance), every upload check, the page's widgets driven from Python, and
the command's checks made before anything is served. The browser test is
tests/browser/test_studio.py.
"""
from __future__ import annotations

import json
import re
import socket
import wave
from pathlib import Path

import numpy as np
import pytest

import rdkit_dance as rd
from rdkit_dance.errors import AudioError, GraphError, InterpolatorError, RdkitDanceError
from rdkit_dance.interpolator import interpolate_dance
from rdkit_dance.studio import (MAX_UPLOAD_BYTES, SessionFolder, StudioSession, Upload,
                                WalkFile, check_upload, load_walk, save_walk, serve,
                                walk_from_dict)

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def bundle():
    try:
        return rd.load_bundle()
    except RdkitDanceError as exc:
        pytest.skip(f"no bundled models here: {exc}")


@pytest.fixture(scope="module")
def song():
    from rdkit_dance.datasets import sample_real_music_path
    return sample_real_music_path()


@pytest.fixture
def session(bundle, song, tmp_path):
    s = StudioSession(bundle, folder_root=tmp_path)
    s.set_music(song)
    yield s
    s.close()


def _speed(joints: np.ndarray) -> np.ndarray:
    """Fastest joint per frame step, m/s (60 fps)."""
    return np.linalg.norm(np.diff(joints, axis=0), axis=-1).max(axis=1) * 60


@pytest.fixture(scope="module")
def data_speed_max():
    """The fastest joint speed in the sample corpus's dances (what the models learned from)."""
    from rdkit_dance.datasets import load_corpus, sample_corpus_path
    return max(float(_speed(c.load_dance().joints).max()) for c in load_corpus(sample_corpus_path()))


def _other_candidate(s: StudioSession, beat: int, new_top: bool = True):
    """A candidate for ``beat`` that differs from its key motion (in its top code if asked)."""
    now = s.nodes[beat]
    cands = [c[0] for c in s.candidates(beat) if c[0] != now]
    pick = [n for n in cands if n[0] != now[0]] if new_top else []
    if pick or cands:
        return (pick or cands)[0]
    return next(n for n in s.bundle.graph.nodes if n != now)


# -- partial regeneration ----------------------------------------------------------------------
@pytest.mark.slow
def test_regenerating_one_span_keeps_every_other_span_bitwise(session, data_speed_max):
    s = session
    d0 = s.make_dance()
    assert s.last_regeneration["bottom"] == s.last_regeneration["of_bottom"] == s.n_beats - 1
    top0, bot0, f = d0.top_codes.copy(), d0.bottom_codes.copy(), s.key_frames
    k = s.n_beats // 2
    s.choose(k, _other_candidate(s, k))
    assert s.dirty_spans() == [k - 1, k]
    d1 = s.make_dance()
    r = s.last_regeneration
    assert r["bottom"] == 2 and r["top"] <= 2, r      # the two spans next to beat k
    # Bottom codes outside beats k-1 .. k+1 are bitwise the old ones; so are top codes
    # outside the top slots of those beats.
    lo, hi = f[k - 1] // 4, f[k + 1] // 4
    assert np.array_equal(d1.bottom_codes[:lo + 1], bot0[:lo + 1])
    assert np.array_equal(d1.bottom_codes[hi:], bot0[hi:])
    assert not np.array_equal(d1.bottom_codes[lo:hi + 1], bot0[lo:hi + 1])
    tlo, thi = f[k - 1] // 16, f[k + 1] // 16
    assert np.array_equal(d1.top_codes[:tlo + 1], top0[:tlo + 1])
    assert np.array_equal(d1.top_codes[thi:], top0[thi:])
    # The seams join smoothly: no joint faster there than anywhere in the training dances.
    v = _speed(d1.joints)
    for seam in (f[k - 1], f[k], f[k + 1]):
        assert v[max(0, seam - 3):seam + 3].max() <= data_speed_max
    # And the dance is exactly the one a full generation of the same walk makes.
    pins = dict(enumerate(s.nodes))
    full = rd.generate(s.music, genre=s.style_genre, seed=s.seed, pinned=pins, bundle=s.bundle)
    assert np.array_equal(full.joints, d1.joints)
    assert np.array_equal(full.bottom_codes, d1.bottom_codes)


@pytest.mark.slow
def test_with_a_bundle_that_stores_decoding_options_the_studio_still_equals_generate(song,
                                                                                    tmp_path):
    # The salsa bundle's preset decodes with a repeat penalty and a minimum-change rule
    # (manifest "generation"); the studio's dance, before and after a partial regeneration,
    # is the one generate() makes of the same walk with the same bundle.
    salsa = rd.load_bundle("salsa")
    gen = salsa.manifest.get("generation") or {}
    assert gen.get("repeat_penalty") and gen.get("max_hold"), gen
    s = StudioSession(salsa, folder_root=tmp_path)
    try:
        s.set_music(song)
        s.make_dance()
        k = s.n_beats // 2
        s.choose(k, _other_candidate(s, k, new_top=False))
        d = s.make_dance()
        assert s.last_regeneration["bottom"] == 2, s.last_regeneration
        full = rd.generate(s.music, genre=s.style_genre, seed=s.seed,
                           pinned=dict(enumerate(s.nodes)), bundle=salsa)
        assert np.array_equal(full.bottom_codes, d.bottom_codes)
        assert np.array_equal(full.top_codes, d.top_codes)
        assert np.array_equal(full.joints, d.joints)
    finally:
        s.close()


def test_with_walk_seed_from_music_two_songs_get_two_walks_at_one_seed(song, tmp_path):
    # The salsa bundle's preset draws the walk's seed from the seed and the music's beats, as
    # generate() does: the same seed on another song is another routine.
    salsa = rd.load_bundle("salsa")
    assert (salsa.manifest.get("generation") or {}).get("walk_seed_from_music")
    import soundfile

    y, sr = soundfile.read(str(song), dtype="float32")
    walks = []
    for i, (start, length) in enumerate(((0.0, 12.0), (12.0, 12.0))):
        part = tmp_path / f"part{i}.wav"
        soundfile.write(str(part), y[int(start * sr):int((start + length) * sr)], sr)
        s = StudioSession(salsa, folder_root=tmp_path / f"s{i}")
        try:
            s.set_music(part)
            walks.append(list(s.nodes))
            s.rewalk(seed=s.seed)
            assert list(s.nodes) == walks[-1]          # same song, same seed: same walk
        finally:
            s.close()
    n = min(map(len, walks))
    assert walks[0][:n] != walks[1][:n]


def test_an_unchanged_walk_decodes_nothing_again(session):
    session.make_dance()
    d = session.make_dance()
    assert session.last_regeneration["top"] == session.last_regeneration["bottom"] == 0
    assert session.dirty_spans() == [] and d.n_frames == session.n_frames


def test_interpolate_dance_reuse_copies_unchanged_spans(bundle):
    frames = np.array([0, 30, 61, 90, 122, 150])
    nodes = [bundle.graph.nodes[i] for i in (0, 3, 5, 7, 9, 11)]
    top, bot, info = interpolate_dance(bundle.top_model, bundle.bottom_model, frames, nodes, 160,
                                       style=None if not bundle.top_model.config.use_style
                                       else bundle.style.style_for_genre(bundle.style.genres[0]),
                                       return_info=True)
    style = None if not bundle.top_model.config.use_style else \
        bundle.style.style_for_genre(bundle.style.genres[0])
    again = interpolate_dance(bundle.top_model, bundle.bottom_model, frames, nodes, 160,
                              style=style, return_info=True, reuse=(top, bot, info))
    assert again[2]["decoded"] == {"top": [], "bottom": []}
    assert np.array_equal(again[0], top) and np.array_equal(again[1], bot)
    with pytest.raises(InterpolatorError, match="greedy"):
        interpolate_dance(bundle.top_model, bundle.bottom_model, frames, nodes, 160, style=style,
                          temperature=1.0, reuse=(top, bot, info))
    with pytest.raises(InterpolatorError, match="do not fit"):
        interpolate_dance(bundle.top_model, bundle.bottom_model, frames, nodes, 200, style=style,
                          reuse=(top, bot, info))


# -- pins, locks, undo --------------------------------------------------------------------------
def test_pins_and_locks_are_kept_by_rewalks(session):
    s = session
    last = s.n_beats - 1
    for b in (3, 10):
        s.choose(b, _other_candidate(s, b, new_top=False))
        s.pin(b)
    s.set_locks(first=True, last=True)
    kept = {b: s.nodes[b] for b in (0, 3, 10, last)}
    changed = 0
    for seed in (1, 2, 3):
        before = list(s.nodes)
        s.rewalk(seed=seed, temperature=1.5)
        assert {b: s.nodes[b] for b in kept} == kept
        assert s.how[3] == s.how[10] == "chosen"
        changed += sum(a != b for a, b in zip(before, s.nodes))
    assert changed > 0                       # the other beats were walked again
    s.pin(3, False)
    s.rewalk(seed=9)
    assert s.nodes[10] == kept[10] and s.nodes[0] == kept[0] and s.nodes[last] == kept[last]


def test_undo_takes_back_each_edit(session):
    s = session
    start = (list(s.nodes), set(s.pins), s.lock_first)
    s.choose(5, _other_candidate(s, 5))
    s.pin(5)
    s.set_locks(first=True)
    s.rewalk(seed=4)
    assert [s.undo() for _ in range(4)] == ["re-walk", "lock", "pin", "choose"]
    assert (s.nodes, s.pins, s.lock_first) == start
    assert s.undo() is None and not s.can_undo


def test_same_seed_same_walk(bundle, song, tmp_path):
    a, b = (StudioSession(bundle, folder_root=tmp_path) for _ in range(2))
    a.set_music(song), b.set_music(song)
    a.rewalk(seed=11, genre=bundle.graph.genres[0]), b.rewalk(seed=11, genre=bundle.graph.genres[0])
    assert a.nodes == b.nodes and a.style_genre == b.style_genre == bundle.graph.genres[0]


def test_bad_edits_are_refused(session, bundle, tmp_path):
    with pytest.raises(GraphError, match="outside the walk"):
        session.choose(session.n_beats, session.nodes[0])
    with pytest.raises(GraphError, match="not a key motion"):
        session.choose(0, (10**6, 0))
    with pytest.raises(GraphError):
        session.rewalk(genre="tango")
    empty = StudioSession(bundle, folder_root=tmp_path)
    with pytest.raises(GraphError, match="no song"):
        empty.make_dance()
    with pytest.raises(GraphError, match="no song"):
        empty.rewalk()


# -- the walk file ---------------------------------------------------------------------------------
@pytest.mark.slow
def test_walk_json_round_trip_makes_the_same_dance(session, bundle, song, tmp_path):
    s = session
    s.choose(7, _other_candidate(s, 7))
    s.pin(7)
    s.set_locks(last=True)
    s.rewalk(seed=3)
    dance = s.make_dance()
    path = save_walk(s.walk_file(), tmp_path / "walk.json")
    w = load_walk(path)
    assert w.key_motions == s.nodes and w.pinned == [7] and w.lock_last and w.seed == 3
    # The studio loads it again: the same dance.
    t = StudioSession(bundle, folder_root=tmp_path)
    t.set_music(song)
    t.load_walk(path)
    assert t.nodes == s.nodes and t.pins == {7} and t.lock_last
    assert np.array_equal(t.make_dance().joints, dance.joints)
    # generate loads it: the same dance, from the API and from the command line.
    g = rd.generate(song, genre=w.style_genre, seed=w.seed, pinned=w.pinned_all(), bundle=bundle)
    assert np.array_equal(g.joints, dance.joints)
    from rdkit_dance.cli import main
    out = tmp_path / "cli.npz"
    assert main(["generate", str(song), "--out", str(out), "--walk", str(path)]) == 0
    assert np.array_equal(rd.load_dance(out).joints, dance.joints)


@pytest.mark.parametrize("change, match", [
    (lambda d: d.update(format="x"), "not a walk file"),
    (lambda d: d.update(version=99), "version 99"),
    (lambda d: d.update(key_motions=[]), "non-empty"),
    (lambda d: d.update(key_motions=[[1, "a"]]), "key motion"),
    (lambda d: d.update(key_motions=[[-1, 2]]), "negative"),
    (lambda d: d.update(pinned=[5]), "outside the walk"),
    (lambda d: d.update(pinned=[True]), "integer"),
    (lambda d: d.update(temperature=0), "temperature"),
    (lambda d: d.update(genre=3), "genre"),
    (lambda d: d.update(seed=1.5), "seed"),
])
def test_bad_walk_files_are_refused(change, match):
    data = WalkFile(key_motions=[(1, 2), (3, 4)], pinned=[1]).to_dict()
    change(data)
    with pytest.raises(GraphError, match=match):
        walk_from_dict(data, "w.json")


def test_a_walk_file_that_is_not_json(tmp_path):
    p = tmp_path / "w.json"
    p.write_text("{not json")
    with pytest.raises(GraphError, match="w.json: not valid JSON"):
        load_walk(p)
    with pytest.raises(GraphError, match="up.json"):
        load_walk(b"\xff\xfe", where="up.json")


def test_a_walk_for_other_models_is_refused(session, tmp_path):
    p = save_walk(WalkFile(key_motions=[(10**6, 10**6)]), tmp_path / "w.json")
    with pytest.raises(GraphError, match="walk beat 0"):
        session.load_walk(p)


# -- uploads --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name, size, match", [
    ("notes.txt", 10, "not a music file"),
    ("song", 10, "not a music file"),
    ("song.wav", 0, "empty file"),
    ("song.wav", -1, "bad size"),
    ("song.wav", MAX_UPLOAD_BYTES + 1, "over the upload limit of 200 MB"),
    ("../../etc/passwd.wav", 0, "passwd.wav: empty"),
])
def test_upload_checks(name, size, match):
    with pytest.raises(AudioError, match=match):
        check_upload(name, size)


def test_upload_kinds_and_the_cap_option(monkeypatch):
    assert check_upload("a.MP3", 5) == "music" and check_upload("w.json", 5) == "walk"
    monkeypatch.setenv("RDKIT_DANCE_STUDIO_MAX_UPLOAD_MB", "1")
    with pytest.raises(AudioError, match="over the upload limit of 1 MB"):
        check_upload("a.ogg", 2 * 1024 * 1024)
    monkeypatch.setenv("RDKIT_DANCE_STUDIO_MAX_UPLOAD_MB", "lots")
    with pytest.raises(AudioError, match="not a number"):
        check_upload("a.ogg", 5)


def test_uploads_stay_in_the_session_folder(tmp_path):
    folder = SessionFolder(tmp_path)
    up = Upload(folder, "../../../evil name.wav", 6)
    assert up.path.parent == folder.path and up.path.name == "upload-1.wav"
    up.add(b"abc")
    with pytest.raises(AudioError, match="incomplete"):
        up.finish()
    assert not up.path.exists()
    up = Upload(folder, "a.wav", 3)
    with pytest.raises(AudioError, match="more bytes than announced"):
        up.add(b"abcd")
    with pytest.raises(AudioError, match="not a file of this session"):
        folder.inside(tmp_path / "elsewhere.wav")
    folder.close()
    assert not folder.path.exists()


def _finished(s: StudioSession, name: str, data: bytes) -> Upload:
    up = s.receive(name, len(data))
    up.add(data)
    up.finish()
    return up


def test_bad_uploads_get_a_message_with_the_users_name(session):
    s = session
    nodes = list(s.nodes)
    with pytest.raises(AudioError) as info:
        s.open_upload(_finished(s, "holiday.mp3", b"not audio at all" * 64))
    msg = str(info.value)
    assert msg.startswith("holiday.mp3: not audio") and str(s.folder.path) not in msg
    assert "\n" not in msg
    buf = bytearray()
    with wave.open(_Sink(buf), "wb") as w:      # three seconds of silence: no beats
        w.setnchannels(1), w.setsampwidth(2), w.setframerate(22050)
        w.writeframes(b"\0\0" * 22050 * 3)
    with pytest.raises(AudioError, match=r"^quiet\.wav: "):
        s.open_upload(_finished(s, "quiet.wav", bytes(buf)))
    with pytest.raises(GraphError, match=r"^w\.json: not a walk file"):
        s.open_upload(_finished(s, "w.json", json.dumps({"a": 1}).encode()))
    assert s.nodes == nodes                     # the song and walk before are still there


def test_a_good_upload_becomes_the_song(session, song):
    text = session.open_upload(_finished(session, "my song.ogg", Path(song).read_bytes()))
    assert text.startswith("my song.ogg: 30.0 s") and session.track == "my song.ogg"


class _Sink:
    """A write-only file over a bytearray (for :mod:`wave`)."""

    def __init__(self, buf: bytearray) -> None:
        self.buf = buf

    def write(self, b: bytes) -> int:
        self.buf += b
        return len(b)

    def tell(self) -> int:
        return len(self.buf)

    def seek(self, pos: int, whence: int = 0) -> None:
        raise OSError("not seekable")

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass


# -- exports --------------------------------------------------------------------------------------
def test_exports_name_no_server_path(session):
    name, data = session.export("bvh")
    assert name.endswith("-dance.bvh") and data.startswith(b"HIERARCHY")
    name, data = session.export("npz")
    assert name.endswith(".npz")
    import io
    z = np.load(io.BytesIO(data), allow_pickle=False)
    assert str(session.folder.path) not in json.dumps({k: str(z[k]) for k in z.files})
    name, data = session.export("walk")
    assert json.loads(data)["format"] == "rdkit-dance-walk"
    with pytest.raises(GraphError, match="export kind"):
        session.export("gif")
    assert not list(session.folder.path.glob("export*"))   # nothing left behind


def _short_song(song: Path, seconds: float, folder: Path) -> Path:
    """The first ``seconds`` of ``song`` as a wav (a shorter video to render)."""
    import soundfile
    y, sr = soundfile.read(str(song), frames=int(seconds * soundfile.info(str(song)).samplerate))
    out = folder / "short.wav"
    soundfile.write(str(out), y, sr)
    return out


def _ffmpeg_streams(path: Path) -> str:
    """What ffmpeg (imageio-ffmpeg's binary, an independent reader) says of a file's streams."""
    import subprocess
    import imageio_ffmpeg
    r = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)],
                       capture_output=True, text=True)
    return r.stderr        # "-i" without an output: exit 1, the streams on stderr


def _audio_seconds(path: Path, rate: int = 22050) -> float:
    """The audio stream's length: its samples decoded by ffmpeg, counted."""
    import subprocess
    import imageio_ffmpeg
    r = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(path),
                        "-map", "0:a:0", "-f", "s16le", "-ac", "1", "-ar", str(rate), "-"],
                       capture_output=True, check=True)
    return len(r.stdout) / 2 / rate


@pytest.mark.slow
def test_mp4_export_has_the_dance_and_the_music(bundle, song, tmp_path):
    pytest.importorskip("pyvista")
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    from rdkit_dance import animate
    if not animate.rendering_available():
        pytest.skip("no off-screen rendering here")
    import soundfile
    music = _short_song(Path(song), 8.0, tmp_path)
    seconds = soundfile.info(str(music)).duration
    s = StudioSession(bundle, folder_root=tmp_path / "sessions")
    try:
        s.set_music(music)
        name, data = s.export("mp4")
        dance = s.dance
    finally:
        s.close()
    assert name == "short-dance.mp4" and data[4:8] == b"ftyp"       # an ISO media file
    video = tmp_path / name
    video.write_bytes(data)
    streams = _ffmpeg_streams(video)
    assert re.search(r"Stream #0:0.*Video: h264.*yuv420p", streams), streams
    assert re.search(r"Stream #0:1.*Audio: aac", streams), streams
    frames = imageio_ffmpeg.read_frames(str(video))
    meta = next(frames)
    w, h = meta["size"]
    assert w % 16 == 0 and h % 16 == 0 and meta["fps"] == 30.0, meta
    pictures = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in frames]
    # One video frame per 1/30 s of the dance, and the dance lasts the song.
    assert abs(len(pictures) - round(dance.duration * 30)) <= 1, (len(pictures), dance.duration)
    assert abs(dance.duration - seconds) <= 1 / 60 + 1e-9
    assert abs(_audio_seconds(video) - seconds) < 0.1, (_audio_seconds(video), seconds)
    # A rendered dancer that moves: not blank, and the picture changes over the dance.
    first, middle = pictures[0].astype(int), pictures[len(pictures) // 2].astype(int)
    assert first.std() > 5 and np.abs(middle - first).mean() > 1.0


# libglvnd's libEGL finds no driver when __EGL_VENDOR_LIBRARY_FILENAMES names no file: the
# machine of a user without the EGL driver (tests/test_cli_errors.py does the same).
_GLVND = any(Path(d).is_dir() for d in ("/usr/share/glvnd/egl_vendor.d",
                                        "/etc/glvnd/egl_vendor.d"))


@pytest.mark.slow
@pytest.mark.skipif(not _GLVND, reason="libEGL is not libglvnd's: its vendor files do not apply")
def test_mp4_and_player_without_egl_are_one_line_in_the_page(bundle, song, tmp_path, monkeypatch,
                                                         capsys):
    pytest.importorskip("anywidget")
    pytest.importorskip("pyvista")
    import ctypes.util
    if ctypes.util.find_library("OSMesa") is not None:
        pytest.skip("OSMesa is installed: without EGL, vtk renders with it")
    from rdkit_dance.studio import StudioPage, Track
    page = StudioPage(bundle, tracks=[Track("short.wav", _short_song(Path(song), 8.0, tmp_path))],
                      music=0, folder_root=tmp_path)
    try:
        assert page.session.n_beats > 2, page.message.value
        assert not page.buttons["export-mp4"].disabled
        for var in ("DISPLAY", "WAYLAND_DISPLAY", "VTK_DEFAULT_OPENGL_WINDOW"):
            monkeypatch.delenv(var, raising=False)
        monkeypatch.setenv("__EGL_VENDOR_LIBRARY_FILENAMES", str(tmp_path / "no-vendor.json"))
        page.buttons["export-mp4"].click()
        msg = page.message.value
        assert "⚠ off-screen rendering with pyvista/vtk is unavailable" in msg, msg
        assert "apt-get install libegl1 libegl-mesa0" in msg and "internal error" not in msg
        assert "\n" not in msg and "Traceback" not in capsys.readouterr().err
        page.buttons["generate"].click()                        # the player needs it too
        assert "⚠ off-screen rendering" in page.message.value and page.player is None
        assert not page.buttons["export-bvh"].disabled          # the page goes on
        page.buttons["export-bvh"].click()
        assert "-dance.bvh:" in page.message.value, page.message.value
    finally:
        page.close()


# -- the page, from Python --------------------------------------------------------------------------
def test_pages_are_separate_sessions_and_survive_bad_uploads(bundle, song, tmp_path):
    pytest.importorskip("anywidget")
    from rdkit_dance.studio import StudioPage, Track
    a = StudioPage(bundle, tracks=[Track("song.ogg", song)], folder_root=tmp_path)
    b = StudioPage(bundle, tracks=[Track("song.ogg", song)], folder_root=tmp_path)
    assert a.id != b.id and a.session.folder.path != b.session.folder.path
    data = Path(song).read_bytes()
    a._on_upload({"type": "begin", "name": "up.ogg", "size": len(data)}, [])
    for i in range(0, len(data), 1 << 16):
        a._on_upload({"type": "chunk"}, [memoryview(data[i:i + (1 << 16)])])
    a._on_upload({"type": "end"}, [])
    assert a.session.n_beats > 8 and b.session.n_beats == 0
    assert a.timeline.widget.labels == [f"T{t}·B{u}" for t, u in a.session.nodes]
    a._guarded_upload({"type": "refused", "name": "huge.wav", "size": 10**10}, [])
    assert "⚠ huge.wav" in a.message.value and "over the upload limit" in a.message.value
    a._guarded_upload({"type": "begin", "name": "x.txt", "size": 4}, [])
    assert "not a music file" in a.message.value
    a.timeline.select(4)                                   # a click on beat 4
    assert "beat 4 at" in a.beat_info.value and a.candidates.nodes
    a.candidates.on_pick(a.candidates.nodes[-1])
    assert a.session.nodes[4] == a.candidates.nodes[-1] or a.session.how[4] == "chosen"
    a.buttons["undo"].click()
    assert "undid choose" in a.message.value
    folders = [a.session.folder.path, b.session.folder.path]
    a.close(), b.close()
    assert not any(f.exists() for f in folders)


def test_the_editor_shows_its_walk_on_the_tracks_beats(bundle):
    pytest.importorskip("anywidget")
    from rdkit_dance.views import tokenizer_thumbnails
    from rdkit_dance.studio import CandidatePanel, Timeline, WalkEditor
    ed = WalkEditor(bundle.graph.copy(), thumbnails=tokenizer_thumbnails(bundle.tokenizer),
                    n_beats=6, bundle=bundle)
    ed.rewalk(seed=2)
    ed.widget
    assert isinstance(ed.timeline, Timeline) and isinstance(ed.candidate_panel, CandidatePanel)
    assert ed.timeline.widget.labels == [f"T{t}·B{b}" for t, b in ed.nodes]
    assert len(ed.timeline.widget.beat_times) >= 6 and ed.timeline.widget.thumbs


def test_the_timeline_and_the_file_widgets_get_the_theme(bundle):
    # Their colours travel with the widgets (timeline.js and files.js set them as CSS
    # variables; tests/test_views_theme.py finds none written in studio/).
    pytest.importorskip("anywidget")
    from rdkit_dance.studio import Downloader, Thumbs, Timeline
    from rdkit_dance.views import theme
    assert Timeline(Thumbs(None)).widget.colors == theme.STUDIO
    assert Downloader().widget.colors == theme.STUDIO
    here = Path(rd.__file__).parent / "studio"
    used = set(re.findall(r"var\(--rd-studio-([a-z_]+)\)", (here / "studio.css").read_text()))
    painted = set(re.findall(r"colors\(\)\.([a-z_]+)", (here / "timeline.js").read_text()))
    assert used and painted and used | painted <= set(theme.STUDIO), (used | painted) - set(
        theme.STUDIO)


# -- the command ----------------------------------------------------------------------------------
def test_serve_refuses_a_taken_port_before_serving():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        with pytest.raises(RdkitDanceError, match=f"--port {port}"):
            serve(port=port, open_browser=False)


def test_serve_refuses_a_track_that_is_not_music(tmp_path):
    bad = tmp_path / "notes.txt"
    bad.write_text("x")
    with pytest.raises(RdkitDanceError, match="not a music file"):
        serve(tracks=[bad], port=0, open_browser=False)


@pytest.mark.parametrize("argv, match", [
    (["--port", "0"], "--port: 0: must be from 1"),
    (["/nowhere.ogg"], "no such music file"),
    (["--max-upload-mb", "-3"], "--max-upload-mb"),
])
def test_cli_studio_arguments_are_checked(argv, match, capsys):
    from rdkit_dance.cli import main
    with pytest.raises(SystemExit) as info:
        main(["studio", *argv])
    assert info.value.code == 2 and match in capsys.readouterr().err
