"""Music with its beats: :func:`load_music` reads (or takes) audio and tracks its beats.

:class:`Music` holds the samples (up to ``keep_audio`` seconds), the onset envelope, the tempo
and the beats in seconds and in motion frames: what the pipeline needs from music (paper
section 2: one key motion per beat).

Also here: :func:`resolve_music_path` (where the music a dance file names is) and
:func:`click_track` / :func:`write_click_track` (the music with a click on every beat, to
check beats by ear).

Not here: reading files (:mod:`rdkit_dance.audio.io`), the beat tracker
(:mod:`rdkit_dance.audio.beats`).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import AudioError
from .beats import beat_frames, track_envelope
from .io import BLOCK_SECONDS, check_audio_file, resample, stream_audio
from .onset import DEFAULT_CONFIG, BeatConfig, OnsetStream

__all__ = ["Music", "load_music", "resolve_music_path", "click_track", "write_click_track"]


@dataclass
class Music:
    """A piece of music with its beats.

    Attributes
    ----------
    path : str or None
        Where it came from (None for an array).
    y : np.ndarray [shape=(n,), float32] or None
        Mono samples at ``sr``; None for audio longer than ``keep_audio`` seconds (read it
        again from ``path`` if needed).
    sr : int
        Sample rate, Hz.
    duration : float
        Seconds.
    beat_times : np.ndarray [shape=(K,), float64]
        Beats, seconds.
    beat_frames : np.ndarray [shape=(K,), int64]
        Beats as motion frames at ``fps``, ``round(fps * t)``.
    tempo : float
        Beats per minute (0 if no beat was found and that was allowed).
    onset_env : np.ndarray [shape=(m,), float32]
        Onset strength.
    onset_times : np.ndarray [shape=(m,), float64]
        Its times, seconds.
    fps : float
        Motion frame rate the beat frames refer to.
    """

    path: str | None
    y: np.ndarray | None
    sr: int
    duration: float
    beat_times: np.ndarray
    beat_frames: np.ndarray
    tempo: float
    onset_env: np.ndarray
    onset_times: np.ndarray
    fps: float = 60.0

    @classmethod
    def from_beat_frames(cls, frames: Any, n_frames: int, fps: float = 60.0) -> "Music":
        """Beats without audio: ``frames`` (motion frames at ``fps``) over ``n_frames``
        frames, the tempo from their median interval (0 for fewer than two). What a dance's
        own beats become for :func:`rdkit_dance.generate` (a corpus without music)."""
        f = np.asarray(frames, np.int64)
        gap = float(np.median(np.diff(f))) if len(f) > 1 else 0.0
        return cls(path=None, y=None, sr=22050, duration=n_frames / fps, beat_times=f / fps,
                   beat_frames=f, tempo=60.0 * fps / gap if gap > 0 else 0.0,
                   onset_env=np.zeros(0, np.float32), onset_times=np.zeros(0), fps=fps)

    @property
    def n_beats(self) -> int:
        return len(self.beat_times)

    @property
    def n_frames(self) -> int:
        """Motion frames the music spans at ``fps``."""
        return int(round(self.duration * self.fps))

    def __repr__(self) -> str:
        src = self.path or "array"
        return (f"Music({src!r}, {self.duration:.2f} s, {self.tempo:.1f} BPM, "
                f"{self.n_beats} beats, sr={self.sr})")

    def to_json(self) -> dict:
        """Plain-data summary (for ``rdkit-dance beats --json``)."""
        return {"music": self.path, "duration": round(self.duration, 6), "sr": self.sr,
                "tempo": round(self.tempo, 3), "fps": self.fps,
                "beat_times": [round(float(t), 6) for t in self.beat_times],
                "beat_frames": [int(f) for f in self.beat_frames]}


def load_music(source: str | Path | np.ndarray | tuple, sr: int = 22050, fps: float = 60.0,
               max_duration: float | None = None, config: BeatConfig = DEFAULT_CONFIG,
               allow_no_beats: bool = False, keep_audio: float | None = 600.0) -> Music:
    """Load music and find its beats.

    Parameters
    ----------
    source : str, Path, np.ndarray or (np.ndarray, int)
        An audio file, mono samples at ``sr``, or a ``(samples, their_sr)`` pair (resampled
        to ``sr``). Any object with ``y`` and ``sr`` attributes (a
        :class:`~rdkit_dance.synth_music.SynthTrack`) works too.
    sr : int
        Analysis sample rate, Hz.
    fps : float
        Motion frame rate for ``beat_frames``.
    max_duration : float, optional
        Use at most this many seconds from the start.
    config : BeatConfig
        Onset and tracker settings.
    allow_no_beats : bool
        On silence or beatless sound return a Music with no beats and tempo 0 instead of
        raising.
    keep_audio : float or None
        Keep the samples in ``Music.y`` only up to this many seconds (``None``: always). Files
        are streamed, so an hour of music needs memory only for its onset envelope.

    Returns
    -------
    Music

    Raises
    ------
    AudioError
        Bad file, too short, silence / no detectable beat (see :func:`beat_track`).
    """
    if not isinstance(sr, (int, np.integer)) or sr <= 0:
        raise AudioError(f"sr must be a positive integer (Hz), got {sr!r}")
    if fps <= 0:
        raise AudioError(f"fps must be positive, got {fps!r}")
    sr = int(sr)
    if hasattr(source, "y") and hasattr(source, "sr"):
        source = (source.y, source.sr)
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        check_audio_file(path)
        name = str(path)
        blocks = stream_audio(path, sr, True, max_duration)
        st = OnsetStream(sr, config)
        kept: list[np.ndarray] | None = []
        finite = True
        for b in blocks:
            b = b[:, 0]
            finite = finite and bool(np.all(np.isfinite(b)))
            if not finite:
                raise AudioError(f"{name}: corrupt audio (NaN or inf samples)")
            st.feed(b)
            if kept is not None:
                kept.append(b)
                if keep_audio is not None and st.n_samples > keep_audio * sr:
                    kept = None                  # too long to keep: drop what we have
        n = st.n_samples
        y = np.concatenate(kept) if kept else (np.zeros(0, np.float32) if kept == [] else None)
        if n == 0:
            raise AudioError(f"{name}: audio file is empty (0 samples)")
    else:
        name, path = "audio", None
        if isinstance(source, tuple):
            if len(source) != 2:
                raise AudioError("pass samples as an array or a (samples, sr) pair")
            y, sr_in = np.asarray(source[0], np.float32), int(source[1])
        else:
            y, sr_in = np.asarray(source, np.float32), sr
        if y.ndim == 2:                       # (channels, n), librosa's layout
            y = y.mean(axis=0)
        if y.ndim != 1:
            raise AudioError(f"audio samples must be (n,) or (channels, n), got {y.shape}")
        if len(y) == 0:
            raise AudioError("audio is empty (0 samples)")
        if not np.all(np.isfinite(y)):
            raise AudioError("audio samples contain NaN or inf")
        if max_duration is not None:
            y = y[: int(round(max_duration * sr_in))]
        if sr_in != sr:
            y = resample(y, sr_in, sr)
        st = OnsetStream(sr, config)
        block = int(BLOCK_SECONDS * sr)
        for i in range(0, len(y), block):
            st.feed(y[i:i + block])
        n = len(y)
        if keep_audio is not None and n > keep_audio * sr:
            y = None
    peak = st.peak
    env, times = st.finish()
    duration = n / sr
    tempo, bt = track_envelope(env, times, sr, config, name=name, duration=duration, peak=peak,
                               allow_no_beats=allow_no_beats)
    return Music(path=str(path) if path is not None else None, y=y, sr=sr, duration=duration,
                 beat_times=bt, beat_frames=beat_frames(bt, fps), tempo=tempo,
                 onset_env=env, onset_times=times, fps=float(fps))


# ----------------------------------------------------------------------------- paths, clicks

def resolve_music_path(music: str | os.PathLike | None, relative_to: str | os.PathLike,
                       must_exist: bool = True) -> Path | None:
    """Where a dance's music is: a path stored in a dance file, resolved as a user expects.

    A dance file's ``music`` field may be absolute, relative to the dance file's folder
    (what corpus folders and ``generate`` write), or, in older files, relative to where the
    command ran. They are tried in that order.

    Parameters
    ----------
    music : str, PathLike or None
        The stored path (``Dance.music``); ``None`` or ``""`` means no music.
    relative_to : str or PathLike
        The dance file, or the folder it is in.
    must_exist : bool
        Raise if the music is named but found nowhere; otherwise return ``None`` then.

    Returns
    -------
    Path or None
        The existing music file, or ``None`` (no music named, or not found and not
        ``must_exist``).

    Raises
    ------
    AudioError
        If ``must_exist`` and no candidate exists; the message lists the places tried.
    """
    if music is None or str(music) == "":
        return None
    stored = Path(music)
    base = Path(relative_to)
    folder = base if base.is_dir() else base.parent
    tried = [stored] if stored.is_absolute() else [folder / stored, stored]
    for candidate in tried:
        if candidate.is_file():
            return candidate
    if must_exist:
        where = " or ".join(str(c) for c in tried)
        raise AudioError(f"music {str(music)!r} of {base}: not found at {where}")
    return None


def click_track(y: np.ndarray, sr: int, beat_times: np.ndarray, level: float = 0.5
                ) -> np.ndarray:
    """The music with a click on every beat, for checking beats by ear.

    Parameters
    ----------
    y : np.ndarray [shape=(n,)]
        Mono samples.
    sr : int
        Their rate, Hz.
    beat_times : np.ndarray [shape=(K,)]
        Beats, seconds.
    level : float
        Click peak level (the music is scaled to peak 0.6 first).

    Returns
    -------
    np.ndarray [shape=(n,), float32]
        Music plus 30 ms 1.5 kHz clicks (exponential decay), clipped to [-1, 1].
    """
    y = np.asarray(y, np.float32)
    peak = float(np.max(np.abs(y))) if len(y) else 0.0
    out = (y * (0.6 / peak) if peak > 0 else y.copy()).astype(np.float32)
    t = np.arange(int(0.03 * sr)) / sr
    click = (level * np.sin(2 * np.pi * 1500.0 * t) * np.exp(-t / 0.006)).astype(np.float32)
    for b in np.asarray(beat_times, np.float64):
        i = int(round(b * sr))
        if 0 <= i < len(out):
            n = min(len(click), len(out) - i)
            out[i:i + n] += click[:n]
    return np.clip(out, -1.0, 1.0)


def write_click_track(out: str | os.PathLike, music: str | os.PathLike,
                      beat_times: np.ndarray, sr: int = 44100,
                      max_duration: float | None = None) -> Path:
    """Write ``music`` with a click on every beat (:func:`click_track`) to ``out``.

    Parameters
    ----------
    out : str or PathLike
        A ``.wav``, ``.flac`` or ``.ogg`` file to write (written next to it first, then
        renamed).
    music : str or PathLike
        The audio file the beats belong to.
    beat_times : np.ndarray [shape=(K,)]
        Seconds.
    sr : int
        Sample rate of the file written, Hz.
    max_duration : float, optional
        Write only the first this many seconds.

    Returns
    -------
    Path
        ``out``.
    """
    import soundfile as sf

    from .io import load_audio
    out = Path(out)
    formats = {".wav": "WAV", ".flac": "FLAC", ".ogg": "OGG"}
    if out.suffix.lower() not in formats:
        raise AudioError(f"{out}: click track must be .wav, .flac or .ogg")
    y, _ = load_audio(music, sr=sr, max_duration=max_duration)
    tmp = out.with_name(f".{out.name}.tmp{out.suffix}")
    out.parent.mkdir(parents=True, exist_ok=True)
    sf.write(str(tmp), click_track(y, sr, beat_times), sr, format=formats[out.suffix.lower()])
    tmp.replace(out)
    return out
