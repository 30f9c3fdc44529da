"""Procedural music: styles, known beats, determinism, speed, writing files."""
from __future__ import annotations

import time

import numpy as np
import pytest

from rdkit_dance.synth_music import (CHECK_STYLES, STYLES, MusicStyle, SynthTrack, pick_tempo,
                                     synth_music, vary_tempo, write_audio)


def test_styles_match_the_dance_styles():
    assert {"breaking", "house", "popping", "waltz"} <= set(STYLES)
    for name, st in STYLES.items():
        assert st.name == name
        lo, hi = st.tempo_range
        assert 80 <= lo < hi <= 160
        n = st.steps_per_bar
        for pattern in (st.kick, st.snare, st.hat, st.open_hat):
            assert len(pattern) == n and set(pattern) <= set("Xxo.")
        # The beat must be easy to hear: a kick on the downbeat, something on every beat.
        assert st.kick[0] == "X"
        for beat in range(st.meter):
            assert any(p[4 * beat] != "." for p in (st.kick, st.snare, st.hat))
        assert all(0 <= step < n for step, _, _ in st.bass)
    assert STYLES["waltz"].meter == 3
    assert all(STYLES[s].meter == 4 for s in ("breaking", "house", "popping"))


@pytest.mark.parametrize("style", sorted(STYLES))
def test_track_has_known_beats(style):
    tr = synth_music(style, tempo=100, n_beats=12, seed=3)
    assert isinstance(tr, SynthTrack)
    assert tr.y.dtype == np.float32 and tr.y.ndim == 1
    assert len(tr.y) == round(12 * 0.6 * tr.sr)
    assert np.max(np.abs(tr.y)) == pytest.approx(0.9, abs=1e-6)
    np.testing.assert_allclose(tr.beat_times, np.arange(12) * 0.6)
    np.testing.assert_allclose(tr.downbeat_times, tr.beat_times[::tr.meter])
    assert tr.style == style and tr.meter == STYLES[style].meter and tr.tempo == 100
    np.testing.assert_array_equal(tr.beat_frames(60), np.round(tr.beat_times * 60))
    # Sound starts on the beats: the first 5 ms after each beat are louder than the 20 ms
    # before it (every style puts a kick, snare or accented hat on each beat).
    sr = tr.sr
    for t in tr.beat_times[1:]:
        i = int(round(t * sr))
        before = np.sqrt(np.mean(tr.y[i - int(0.02 * sr):i] ** 2))
        after = np.sqrt(np.mean(tr.y[i:i + int(0.005 * sr)] ** 2))
        assert after > before


def test_duration_keeps_every_beat_before_the_end():
    tr = synth_music("house", tempo=120, duration=3.3, seed=0)
    assert tr.duration == pytest.approx(3.3, abs=1 / tr.sr)
    np.testing.assert_allclose(tr.beat_times, np.arange(7) * 0.5)


def test_same_seed_same_samples_bitwise():
    a = synth_music("breaking", 97.5, duration=6.0, seed=11)
    b = synth_music("breaking", 97.5, duration=6.0, seed=11)
    c = synth_music("breaking", 97.5, duration=6.0, seed=12)
    assert a.y.tobytes() == b.y.tobytes()
    assert a.y.tobytes() != c.y.tobytes()


@pytest.mark.parametrize("style", ["breaking", "house"])
def test_swing_moves_only_off_sixteenths(style):
    st = STYLES[style]
    assert st.swing > 0
    straight = MusicStyle(**{**st.__dict__, "swing": 0.0})
    a = synth_music(st, 110, n_beats=8, seed=1)
    b = synth_music(straight, 110, n_beats=8, seed=1)
    np.testing.assert_array_equal(a.beat_times, b.beat_times)
    assert a.y.tobytes() != b.y.tobytes()              # the swing is audible
    # Up to the first off-16th note nothing differs.
    odd = [k for k in range(1, st.steps_per_bar, 2)
           if any(p[k] != "." for p in (st.kick, st.snare, st.hat, st.open_hat))
           or any(step == k for step, _, _ in st.bass)]
    first = int(min(odd) * 60 / 110 / 4 * a.sr)
    np.testing.assert_allclose(a.y[:first] / np.abs(a.y).max(),
                               b.y[:first] / np.abs(b.y).max(), atol=1e-6)


def test_thirty_seconds_render_fast():
    synth_music("popping", 120, duration=2.0)       # scipy import, filters: warm up
    t0 = time.perf_counter()
    synth_music("popping", 120, duration=30.0, seed=5)
    # Well under a second on an idle core (docs/music.md); generous bound for shared CI.
    assert time.perf_counter() - t0 < 3.0


def test_pick_tempo_in_range_and_deterministic():
    for style, st in STYLES.items():
        ts = [pick_tempo(style, seed) for seed in range(20)]
        assert all(st.tempo_range[0] <= t <= st.tempo_range[1] for t in ts)
        assert ts == [pick_tempo(style, seed) for seed in range(20)]


@pytest.mark.parametrize("kwargs, message", [
    (dict(style="salsa", tempo=120, n_beats=4), "unknown music style 'salsa'; choose one of"),
    (dict(style="house", tempo=20, n_beats=4), "tempo must be between 40 and 240 BPM, got 20.0"),
    (dict(style="house", tempo=float("nan"), n_beats=4), "tempo must be between"),
    (dict(style="house", tempo=120), "give exactly one of n_beats and duration"),
    (dict(style="house", tempo=120, n_beats=4, duration=2.0),
     "give exactly one of n_beats and duration"),
    (dict(style="house", tempo=120, n_beats=0), "n_beats must be at least 1, got 0"),
    (dict(style="house", tempo=120, duration=-1.0),
     "duration must be a positive number of seconds, got -1.0"),
    (dict(style="house", tempo=120, n_beats=4, sr=100), "sr must be an integer sample rate"),
])
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        synth_music(**kwargs)


@pytest.mark.parametrize("suffix", [".wav", ".flac", ".ogg", ".mp3"])
def test_write_audio_round_trip(tmp_path, suffix):
    sf = pytest.importorskip("soundfile")
    from rdkit_dance.synth_music import AUDIO_SUFFIXES
    fmt, subtype = AUDIO_SUFFIXES[suffix]
    if not sf.check_format(fmt, subtype):
        pytest.skip(f"this libsndfile cannot write {fmt}")
    tr = synth_music("waltz", 90, n_beats=6, seed=2)
    path = tr.write(tmp_path / f"w{suffix}")
    assert path.exists() and [p.name for p in tmp_path.iterdir()] == [path.name]
    y, sr = sf.read(path, dtype="float32")
    assert sr == tr.sr
    if suffix in (".wav", ".flac"):                 # 16-bit PCM: lossless up to 1/32768
        np.testing.assert_allclose(y, tr.y, atol=2 / 32768)
    else:                                           # lossy: same sound, maybe shifted
        n = min(len(y), len(tr.y))
        assert abs(len(y) - len(tr.y)) < 0.1 * tr.sr
        best = max(np.corrcoef(y[k:n], tr.y[: n - k])[0, 1] for k in range(0, 2000, 1))
        assert best > 0.9


def test_write_audio_bad_input_leaves_nothing(tmp_path):
    with pytest.raises(ValueError, match=r"cannot write audio with suffix '\.txt'"):
        write_audio(tmp_path / "a.txt", np.zeros(10), 22050)
    with pytest.raises(ValueError, match="refusing to write empty audio"):
        write_audio(tmp_path / "a.wav", np.zeros(0), 22050)
    with pytest.raises(ValueError, match="audio contains NaN or inf"):
        write_audio(tmp_path / "a.wav", np.array([0.0, np.nan]), 22050)
    assert list(tmp_path.iterdir()) == []


def test_check_styles_render_and_are_not_corpus_styles():
    assert set(CHECK_STYLES).isdisjoint(STYLES)
    st = CHECK_STYLES["slow_waltz"]
    assert st.meter == 3 and len(st.snare) == st.steps_per_bar == 12
    tr = synth_music("slow_waltz", 84, n_beats=9, seed=0)
    np.testing.assert_allclose(tr.beat_times, np.arange(9) * 60 / 84)
    assert tr.style == "slow_waltz" and len(tr.downbeat_times) == 3
    with pytest.raises(ValueError, match="unknown music style 'tango'"):
        synth_music("tango", 100, n_beats=4)


def test_triplet_subdivision_places_steps_on_thirds():
    # A shuffle with one hit per bar on the last triplet 8th of beat 1: it must sound a third
    # of a beat before beat 2, and the 16th-note default must be untouched.
    one = MusicStyle(name="trip", meter=4, tempo_range=(100, 120), swing=0.0,
                     kick="X...........", snare="..X.........", hat="." * 12,
                     open_hat="." * 12, bass=(), chords=(), progressions=((0,),),
                     subdivision=3)
    assert one.steps_per_bar == 12 and STYLES["house"].steps_per_bar == 16
    with pytest.raises(ValueError, match="style 'trip': kick must be 12 of"):
        MusicStyle(name="trip", meter=4, tempo_range=(100, 120), swing=0.0, kick="X" * 16,
                   snare="." * 12, hat="." * 12, open_hat="." * 12, bass=(), chords=(),
                   progressions=((0,),), subdivision=3)
    tr = synth_music(one, 60, n_beats=4, seed=0)
    loud = np.flatnonzero(np.abs(tr.y) > 0.05)
    second = loud[loud > 0.3 * tr.sr][0] / tr.sr          # the snare, after the kick's tail
    assert second == pytest.approx(2 / 3, abs=0.01)


def test_vary_tempo_moves_the_beats_with_the_audio():
    tr = synth_music("house", 100, duration=24.0, seed=2)
    v = vary_tempo(tr, depth=0.15, cycle=12.0)
    local = 60 / np.diff(v.beat_times)
    assert local.max() == pytest.approx(115, abs=2) and local.min() == pytest.approx(85, abs=2)
    assert v.tempo == 100 and v.sr == tr.sr and v.y.dtype == np.float32
    # Each true beat is where its kick is: the onset of the warped audio sits on it.
    for t in v.beat_times[1:-1:4]:
        i = int(round(t * v.sr))
        before = np.abs(v.y[i - 200:i - 20]).max()
        after = np.abs(v.y[i:i + 200]).max()
        assert after > 3 * before
    same = vary_tempo(tr, depth=0.0)
    np.testing.assert_allclose(same.beat_times, tr.beat_times, atol=1e-9)
    np.testing.assert_allclose(same.y, tr.y, atol=1e-6)
    with pytest.raises(ValueError, match="depth must be in"):
        vary_tempo(tr, depth=0.8)
    with pytest.raises(ValueError, match="cycle must be a positive"):
        vary_tempo(tr, cycle=0)
