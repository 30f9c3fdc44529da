"""Music: load any audio file, find its beats and tempo (SPEC sections 1 and 7).

The pipeline starts here: music -> librosa beats -> beat frames ``b_1..b_K`` at 60 fps, one
key motion per beat (paper section 2, SPEC section 1).

- :func:`load_audio` reads wav, flac, ogg and mp3 (and whatever else libsndfile reads)
  with soundfile; files it cannot open go through the ``ffmpeg`` binary that
  ``imageio-ffmpeg`` ships (m4a, aac, wma, ...). Stereo is averaged to mono and any sample
  rate is resampled (soxr, high quality).
- :func:`onset_envelope` is a spectral-flux onset strength (librosa's recipe, computed here
  block by block so an hour of audio costs a few MB, see ``docs/music.md``).
- :func:`beat_track` runs librosa's dynamic-programming beat tracker on it, with the
  settings and timing correction described in :class:`BeatConfig`.
- :func:`load_music` does all of it and returns a :class:`Music`.

Behaviour on difficult input (each one tested, messages in ``docs/music.md``):

- missing, empty, non-audio or corrupt file: :class:`AudioError` naming the file;
- silence, or sound without a detectable beat: ``AudioError("... no beat detected ...")``,
  unless ``allow_no_beats=True``, which returns no beats and tempo 0;
- shorter than :data:`MIN_DURATION` seconds, or fewer than two beats found:
  :class:`AudioError` ("shorter than two beats");
- long audio (an hour or more): streamed from disk in blocks; only the onset envelope
  (about 4 bytes x 86 per second) is kept, and ``Music.y`` is ``None`` when the audio is longer
  than ``keep_audio`` seconds.

``import rdkit_dance.audio`` is light: librosa, soundfile and scipy are imported inside the
functions that use them.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .errors import AudioError

__all__ = ["AudioError", "BeatConfig", "BeatScore", "Music", "load_audio", "load_music",
           "beat_track", "beat_frames", "beat_f_measure", "onset_envelope", "pulse_clarity",
           "MIN_DURATION", "register_cli"]

# Shortest clip accepted for beat tracking: two beats at 60 BPM. Below this there is no
# tempo to speak of (and librosa's tempo estimate looks at 8 s windows anyway).
MIN_DURATION = 2.0

# Audio whose peak is below this (about -80 dBFS) counts as silence.
SILENCE_PEAK = 1e-4


# ----------------------------------------------------------------------------- configuration

@dataclass(frozen=True)
class BeatConfig:
    """Settings of the onset envelope and beat tracker.

    The defaults were chosen by measuring on the procedural tracks of
    :mod:`rdkit_dance.synth_music` (4 styles x 80-160 BPM, ``benchmarks/bench_beats.py``);
    the reasons are in ``docs/music.md``.

    Attributes
    ----------
    hop_length : int
        Samples between onset-envelope frames (256 at 22050 Hz = 11.6 ms). librosa's default
        512 quantises tempo and beat positions twice as coarsely.
    n_fft : int
        STFT window, samples (1024 = 46 ms). Shorter windows localise onsets better.
    n_mels : int
        Mel bands the spectral flux is averaged over.
    start_bpm, std_bpm : float
        Centre (BPM) and width (octaves) of librosa's log-normal tempo prior.
    tempo_range : (float, float) or None
        If given, tempos outside it are ruled out (BPM). ``None`` keeps librosa's prior only.
    tightness : float
        How strictly the tracker keeps to the tempo (librosa's default 100).
    floor_db : float
        Spectral floor below full scale, dB; quieter detail is ignored (librosa uses 80 dB
        below the loudest frame; a fixed full-scale reference lets us work block by block).
    min_pulse : float
        Smallest :func:`pulse_clarity` at the beat period (0..1) that counts as a beat;
        below it the audio has "no detectable beat". Noise, steady tones and randomly
        timed hits measured below 0.1, the procedural tracks 0.5-0.7.
    min_onset : float
        Smallest median onset strength at the beats found (dB per band); a steady tone
        measured 0.03, the procedural tracks 20-30, with loud white noise added about 3.
    log_gain : float or None
        ``None``: log power in dB with the ``floor_db`` floor (librosa's recipe). A number
        ``g``: ``10 log10(1 + g P / P_full_scale)`` instead, linear below about
        ``-10 log10(g)`` dBFS, which keeps noise fluctuations in quiet bands out of the
        flux: far more robust to hiss (F 0.99 instead of 0.84 with white noise at -20 dB,
        ``g = 1000``) but it made octave errors on 11 % of the clean benchmark tracks, so
        it is not the default.
    local_tempo_after : float
        Audio longer than this (seconds) gets a tempo per ``tempo_block`` seconds instead of
        one for the whole: an hour-long mix changes tempo, a song does not (and one tempo
        per song is the more robust choice there).
    tempo_block : float
        Block length for the local tempo (and for computing the tempogram piecewise),
        seconds.
    """

    hop_length: int = 256
    n_fft: int = 1024
    n_mels: int = 64
    start_bpm: float = 120.0
    std_bpm: float = 1.0
    tempo_range: tuple[float, float] | None = None
    tightness: float = 100.0
    floor_db: float = 80.0
    min_pulse: float = 0.1
    min_onset: float = 1.0
    log_gain: float | None = None
    local_tempo_after: float = 600.0
    tempo_block: float = 30.0

    @property
    def time_offset(self) -> float:
        """Where an onset sits relative to the start of the frame whose flux peaks, in
        samples: three quarters of a window. As the window slides forward an onset enters
        at its right edge, and the Hann weight rises fastest a quarter window right of the
        centre, so that frame sees the biggest increase. (librosa's ``center=True`` puts
        the onset at the centre plus half a window: beats on our tracks came out
        16-20 ms late with its defaults.)"""
        return 0.75 * self.n_fft


DEFAULT_CONFIG = BeatConfig()


# ----------------------------------------------------------------------------- reading

_BLOCK_SECONDS = 30.0


def _check_file(path: Path) -> None:
    if not path.exists():
        raise AudioError(f"{path}: no such file")
    if path.is_dir():
        raise AudioError(f"{path}: is a folder, not an audio file")
    if path.stat().st_size == 0:
        raise AudioError(f"{path}: empty file (0 bytes)")


def _ffmpeg_exe() -> str | None:
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    try:
        import imageio_ffmpeg
        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:  # not installed, or no binary for this platform
        return None


class _Source:
    """An opened audio file that yields float32 blocks (frames, channels) at its own rate."""

    def __init__(self, path: Path):
        import soundfile as sf
        self.path = path
        self._ffmpeg = None
        try:
            info = sf.info(str(path))
            self.sr = int(info.samplerate)
            self.channels = int(info.channels)
            self.frames = int(info.frames)
            self.backend = "soundfile"
            self._sf_error = None
        except Exception as exc:  # libsndfile cannot open it: try ffmpeg
            self._sf_error = exc
            self._open_ffmpeg()

    def _sf_reason(self) -> str:
        # libsndfile's own words without its "Error opening 'path': " prefix; for data it
        # cannot parse it sometimes says "File does not exist", which would mislead.
        exc = self._sf_error
        msg = getattr(exc, "error_string", None) or str(exc)
        msg = msg.strip().splitlines()[-1].rstrip(".") if msg.strip() else "unknown error"
        if "does not exist" in msg or "not a regular file" in msg:
            msg = "unrecognised data"
        return f"libsndfile: {msg}"

    def _open_ffmpeg(self) -> None:
        exe = _ffmpeg_exe()
        reason = self._sf_reason()
        if exe is None:
            raise AudioError(f"{self.path}: not audio, or corrupt ({reason}; no ffmpeg "
                             f"to try instead)")
        # Ask ffmpeg for the stream's rate and channels, then decode to float32 on a pipe.
        probe = subprocess.run([exe, "-hide_banner", "-i", str(self.path)],
                               capture_output=True, text=True)
        m = re.search(r"Audio:.*?(\d+) Hz, ([^,]+)", probe.stderr)
        if not m:
            raise AudioError(f"{self.path}: not audio, or corrupt ({reason}; ffmpeg: no "
                             f"audio stream)")
        self.sr = int(m.group(1))
        layout = m.group(2).strip()
        self.channels = {"mono": 1, "stereo": 2}.get(layout, 2)
        self.frames = -1
        self.backend = "ffmpeg"
        self._ffmpeg = exe

    def blocks(self, block_frames: int) -> Iterator[np.ndarray]:
        """Float32 blocks of shape (frames, channels)."""
        if self.backend == "soundfile":
            import soundfile as sf
            try:
                with sf.SoundFile(str(self.path)) as f:
                    while True:
                        b = f.read(block_frames, dtype="float32", always_2d=True)
                        if len(b) == 0:
                            break
                        yield b
            except sf.LibsndfileError as exc:
                raise AudioError(f"{self.path}: corrupt audio ({exc})") from None
            return
        cmd = [self._ffmpeg, "-v", "error", "-i", str(self.path), "-f", "f32le",
               "-ac", str(self.channels), "-"]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            nbytes = block_frames * self.channels * 4
            while True:
                raw = proc.stdout.read(nbytes)
                if not raw:
                    break
                n = len(raw) // (4 * self.channels)
                yield np.frombuffer(raw[: n * 4 * self.channels], dtype="<f4").reshape(
                    n, self.channels)
        finally:
            proc.stdout.close()
            err = proc.stderr.read().decode(errors="replace").strip()
            proc.stderr.close()
            rc = proc.wait()
        if rc != 0:
            last = err.splitlines()[-1] if err else f"exit status {rc}"
            raise AudioError(f"{self.path}: corrupt audio (ffmpeg: {last})")


class _Resampler:
    """Streaming resampler (soxr, high quality) that is a no-op at equal rates."""

    def __init__(self, sr_in: int, sr_out: int, channels: int):
        self.same = sr_in == sr_out
        if not self.same:
            import soxr
            self._s = soxr.ResampleStream(sr_in, sr_out, channels, dtype="float32",
                                          quality="HQ")

    def __call__(self, x: np.ndarray, last: bool = False) -> np.ndarray:
        if self.same:
            return x
        return self._s.resample_chunk(np.ascontiguousarray(x), last=last)


def _stream(path: Path, sr: int | None, mono: bool, max_duration: float | None
            ) -> tuple[_Source, Iterator[np.ndarray]]:
    """Open ``path``; return it and a generator of float32 blocks (frames, channels) at
    ``sr`` (``None``: the file's own rate)."""
    src = _Source(path)
    sr = src.sr if sr is None else sr
    if src.sr <= 0 or src.channels <= 0:
        raise AudioError(f"{path}: not audio, or corrupt (bad header)")
    if src.frames == 0:
        raise AudioError(f"{path}: audio file is empty (0 samples)")
    limit = None if max_duration is None else int(round(max_duration * src.sr))

    def gen() -> Iterator[np.ndarray]:
        rs = _Resampler(src.sr, sr, 1 if mono else src.channels)
        read = 0
        for b in src.blocks(int(_BLOCK_SECONDS * src.sr)):
            if limit is not None and read + len(b) >= limit:
                b = b[: limit - read]
                read = limit
            else:
                read += len(b)
            if mono:
                b = b.mean(axis=1, keepdims=True, dtype=np.float32)
            out = rs(b)
            if len(out):
                yield out
            if limit is not None and read >= limit:
                break
        if not rs.same:
            tail = rs(np.zeros((0, 1 if mono else src.channels), np.float32), last=True)
            if len(tail):
                yield tail
        if read == 0:
            raise AudioError(f"{path}: audio file is empty (0 samples)")

    return src, gen()


def load_audio(path: str | Path, sr: int | None = 22050, mono: bool = True,
               max_duration: float | None = None) -> tuple[np.ndarray, int]:
    """Read an audio file as float32 samples.

    Parameters
    ----------
    path : str or Path
        A wav, flac, ogg or mp3 file (anything libsndfile reads; other formats through
        ffmpeg where available).
    sr : int or None
        Target sample rate, Hz; ``None`` keeps the file's own.
    mono : bool
        Average the channels to one.
    max_duration : float, optional
        Read at most this many seconds from the start.

    Returns
    -------
    y : np.ndarray [shape=(n,) if mono else (channels, n), float32]
        Samples in [-1, 1].
    sr : int
        Their sample rate, Hz.

    Raises
    ------
    AudioError
        If the file is missing, empty (0 bytes or 0 samples), not audio, or corrupt.
    """
    if sr is not None and (not isinstance(sr, (int, np.integer)) or sr <= 0):
        raise AudioError(f"sr must be a positive integer (Hz) or None, got {sr!r}")
    path = Path(path)
    _check_file(path)
    src, blocks = _stream(path, None if sr is None else int(sr), mono, max_duration)
    target = src.sr if sr is None else int(sr)
    parts = list(blocks)
    y = np.concatenate(parts, axis=0) if parts else np.zeros((0, 1), np.float32)
    if len(y) == 0:
        raise AudioError(f"{path}: audio file is empty (0 samples)")
    if not np.all(np.isfinite(y)):
        raise AudioError(f"{path}: corrupt audio (NaN or inf samples)")
    return (y[:, 0].copy() if mono else np.ascontiguousarray(y.T)), target


# ----------------------------------------------------------------------------- onset envelope

class _OnsetStream:
    """Spectral-flux onset strength, fed block by block; the same frames as on the whole.

    Frame ``k`` is the window starting at sample ``k * hop - pad`` (the signal is preceded by
    ``pad = n_fft`` zeros so an onset at t = 0 can still be found). Its value is the mean over
    mel bands of the positive increase in log power (dB, floored ``floor_db`` below full
    scale) from frame ``k - 1``: librosa's ``onset_strength`` recipe.
    """

    def __init__(self, sr: int, cfg: BeatConfig):
        import librosa
        self.sr, self.cfg = sr, cfg
        self.hop, self.n_fft = cfg.hop_length, cfg.n_fft
        if self.n_fft < self.hop:
            raise ValueError(f"n_fft ({self.n_fft}) must be at least hop_length ({self.hop})")
        # Unnormalised triangles (peak 1): a full-scale sine at a band centre has mel power
        # about (n_fft / 4)^2, which fixes the dB reference for the floor.
        self.mel = librosa.filters.mel(sr=sr, n_fft=self.n_fft, n_mels=cfg.n_mels,
                                       norm=None).astype(np.float32)
        self.window = np.hanning(self.n_fft + 1)[:-1].astype(np.float32)
        ref_db = 20.0 * np.log10(self.n_fft / 4.0)
        self.amin = np.float32(10.0 ** ((ref_db - cfg.floor_db) / 10.0))
        self.ref_power = np.float32(10.0 ** (ref_db / 10.0))
        self.pad = self.n_fft
        self.buf = np.zeros(self.pad, np.float32)
        self.prev: np.ndarray | None = None
        self.out: list[np.ndarray] = []
        self.n_samples = 0
        self.peak = 0.0

    def feed(self, x: np.ndarray) -> None:
        x = np.asarray(x, np.float32).reshape(-1)
        if len(x):
            self.peak = max(self.peak, float(np.max(np.abs(x))))
        self.n_samples += len(x)
        self.buf = np.concatenate([self.buf, x])
        if len(self.buf) < self.n_fft:
            return
        n_frames = 1 + (len(self.buf) - self.n_fft) // self.hop
        from scipy.fft import rfft
        view = np.lib.stride_tricks.sliding_window_view(self.buf, self.n_fft)
        frames = view[::self.hop][:n_frames]
        spec = rfft(frames * self.window, axis=1)
        power = (spec.real ** 2 + spec.imag ** 2).astype(np.float32)
        mel = power @ self.mel.T                                           # (n_frames, n_mels)
        if self.cfg.log_gain is None:
            db = 10.0 * np.log10(np.maximum(mel, self.amin))
        else:
            db = 10.0 * np.log10(1.0 + self.cfg.log_gain * mel / self.ref_power)
        prev = db[:1] if self.prev is None else self.prev                  # flux 0 at frame 0
        diff = np.diff(np.concatenate([prev, db]), axis=0)
        self.out.append(np.maximum(diff, 0.0).mean(axis=1).astype(np.float32))
        self.prev = db[-1:]
        self.buf = self.buf[n_frames * self.hop:]

    def finish(self) -> tuple[np.ndarray, np.ndarray]:
        """Flush the last (zero-padded) frames; return (envelope, times in seconds)."""
        self.feed(np.zeros(self.n_fft, np.float32))
        self.n_samples -= self.n_fft
        env = np.concatenate(self.out) if self.out else np.zeros(0, np.float32)
        times = (np.arange(len(env)) * self.hop - self.pad + self.cfg.time_offset) / self.sr
        keep = (times >= 0) & (times <= self.n_samples / self.sr)
        # Frames are kept whole: the envelope index <-> time relation stays linear.
        first = int(np.argmax(keep)) if keep.any() else 0
        last = len(keep) - int(np.argmax(keep[::-1])) if keep.any() else 0
        return env[first:last], times[first:last]


def onset_envelope(y: np.ndarray, sr: int, config: BeatConfig = DEFAULT_CONFIG
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Onset strength of a mono signal.

    Parameters
    ----------
    y : np.ndarray [shape=(n,)]
        Mono samples.
    sr : int
        Sample rate, Hz.
    config : BeatConfig
        ``hop_length``, ``n_fft``, ``n_mels``, ``floor_db``.

    Returns
    -------
    env : np.ndarray [shape=(m,), float32]
        Onset strength (mean positive dB increase per mel band), about ``sr / hop_length``
        values per second.
    times : np.ndarray [shape=(m,), float64]
        Time of each value, seconds (already corrected by ``config.time_offset``).
    """
    y = np.asarray(y, dtype=np.float32)
    if y.ndim != 1:
        raise AudioError(f"onset_envelope wants mono samples (n,), got shape {y.shape}")
    st = _OnsetStream(int(sr), config)
    block = int(_BLOCK_SECONDS * sr)
    for i in range(0, len(y), block):
        st.feed(y[i:i + block])
    return st.finish()


# ----------------------------------------------------------------------------- beats

def _tempo_blocks(env: np.ndarray, sr: int, cfg: BeatConfig, block: int
                  ) -> tuple[float, list[float]]:
    """Tempo (BPM) of the whole envelope and of each ``block`` frames: librosa's estimate on
    mean tempograms, computed block by block so an hour of envelope never builds the full
    (lags x frames) matrix (~850 MB at hop 256)."""
    import librosa
    hop = cfg.hop_length
    win = int(librosa.time_to_frames(8.0, sr=sr, hop_length=hop))   # librosa's ac_size
    prior = None
    if cfg.tempo_range is not None:
        import scipy.stats
        lo_bpm, hi_bpm = cfg.tempo_range
        prior = scipy.stats.uniform(lo_bpm, hi_bpm - lo_bpm)

    def estimate(mean_tg: np.ndarray) -> float:
        return float(librosa.feature.tempo(tg=mean_tg[:, None], sr=sr, hop_length=hop,
                                           start_bpm=cfg.start_bpm, std_bpm=cfg.std_bpm,
                                           prior=prior)[0])

    total = np.zeros(win, np.float64)
    local = []
    for i in range(0, len(env), block):
        # Each block carries half a window either side so every column sees its full
        # centred window, as on the whole envelope.
        lo, hi = max(0, i - win // 2), min(len(env), i + block + win // 2)
        tg = librosa.feature.tempogram(onset_envelope=env[lo:hi], sr=sr, hop_length=hop,
                                       win_length=win)
        a, b = i - lo, i - lo + min(block, len(env) - i)
        part = tg[:, a:b].sum(axis=1)
        total += part
        local.append(part / max(b - a, 1))
    glob = estimate(total / max(len(env), 1))
    return glob, [estimate(t) for t in local] if len(local) > 1 else [glob]


def pulse_clarity(env: np.ndarray, period: float) -> float:
    """How regular the onsets are at a given period: the autocorrelation of the onset
    envelope, with its 1 s moving average removed, at ``period`` frames (best of the three
    nearest whole lags), divided by its value at lag 0.

    Parameters
    ----------
    env : np.ndarray [shape=(m,)]
        Onset envelope (about 86 values per second).
    period : float
        Beat period, envelope frames.

    Returns
    -------
    float
        About 0 for noise, steady tones or random clicks (< 0.1 on our test signals),
        0.5-0.7 for the procedural tracks.
    """
    from scipy.ndimage import uniform_filter1d
    e = np.asarray(env, np.float64)
    k = int(round(period))
    if len(e) < 2 * k + 2 or k < 1:
        return 0.0
    e = e - uniform_filter1d(e, size=max(3, 2 * k + 1), mode="nearest")
    n = len(e)
    spec = np.fft.rfft(e, 2 * n)
    ac = np.fft.irfft(spec.real ** 2 + spec.imag ** 2, 2 * n)[: k + 2]
    if ac[0] <= 0:
        return 0.0
    return float(ac[max(1, k - 1):k + 2].max() / ac[0])


def _track(env: np.ndarray, times: np.ndarray, sr: int, cfg: BeatConfig, name: str,
           duration: float, peak: float, allow_no_beats: bool) -> tuple[float, np.ndarray]:
    """Tempo and beat times from an onset envelope; the checks of :func:`beat_track`."""
    import librosa

    def none(reason: str) -> tuple[float, np.ndarray]:
        if allow_no_beats:
            return 0.0, np.zeros(0)
        raise AudioError(f"{name}: no beat detected ({reason}); pass allow_no_beats=True "
                         f"to get an empty beat list instead")

    if duration < MIN_DURATION:
        raise AudioError(f"{name}: clip is {duration:.2f} s long, shorter than two beats at "
                         f"60 BPM; beat tracking needs at least {MIN_DURATION:g} s")
    if peak == 0.0:
        return none("silence: every sample is zero")
    if peak < SILENCE_PEAK:
        return none(f"silence: peak level {20 * np.log10(peak):.0f} dBFS")
    if float(np.std(env)) <= 1e-6:
        return none("the sound never changes")
    # A single huge onset (sound starting at full level after the leading silence, a crash
    # after a pause) must not outweigh every beat: the tracker normalises by the standard
    # deviation and trims beats weaker than half the RMS, so one spike of 10x the rest left
    # a single beat on noisy audio. Clip at twice the 99th percentile; clean beats sit
    # below that.
    env = np.minimum(env, 2.0 * float(np.percentile(env, 99)))
    fps_env = sr / cfg.hop_length
    local = duration > cfg.local_tempo_after
    # Tempogram blocks of 30 s of frames: librosa's tempogram needs ~5x its (lags x frames)
    # output in temporaries, ~35 MB for such a block at hop 256.
    block = int(round(cfg.tempo_block * fps_env))
    tempo, block_tempos = _tempo_blocks(env, sr, cfg, block)
    # Zeros either side (2 s) keep the tracker's edge effects off the music: without them
    # its local score is cut off at the ends and it pulled the last beat ~0.1 s early on
    # short clips. Beats that land in the padding are dropped.
    pad = int(round(2.0 * sr / cfg.hop_length))
    padded = np.concatenate([np.zeros(pad, env.dtype), env, np.zeros(pad, env.dtype)])
    if local:
        # One tempo per block, each frame taking its block's (librosa's tracker accepts a
        # tempo per frame).
        bpm = np.pad(np.repeat(np.asarray(block_tempos), block)[: len(env)], pad, mode="edge")
    _, frames = librosa.beat.beat_track(onset_envelope=padded, sr=sr,
                                        hop_length=cfg.hop_length,
                                        bpm=bpm if local else float(tempo),
                                        tightness=cfg.tightness, trim=True, units="frames")
    frames = np.asarray(frames, dtype=np.int64) - pad
    frames = frames[(frames >= 0) & (frames < len(env))]
    if len(frames) < 2:
        return none(f"the tracker found {len(frames)} beat in {duration:.2f} s")
    beats = times[frames]
    # Report the tempo of the beats found: the tempogram grid is coarse (lags are whole
    # frames: about 3 % steps near 160 BPM, where a beat is 32 frames at hop 256). Single
    # intervals are whole frames too, so take the mean of the intervals within 10 % of the
    # median (skipping gaps and doubled beats), which averages the rounding out.
    d = np.diff(beats)
    med = float(np.median(d))
    tempo = float(60.0 / np.mean(d[np.abs(d - med) <= 0.1 * med]))
    if local:
        # Clarity per block at that block's beat interval; the median decides.
        per = []
        for i in range(0, len(env), block):
            fb = frames[(frames >= i) & (frames < i + block)]
            if len(fb) >= 4:
                per.append(pulse_clarity(env[i:i + block], float(np.median(np.diff(fb)))))
        clarity = float(np.median(per)) if per else 0.0
    else:
        clarity = pulse_clarity(env, 60.0 * fps_env / tempo)
    if clarity < cfg.min_pulse:
        return none(f"no regular pulse: clarity {clarity:.2f} < {cfg.min_pulse:g}")
    strength = float(np.median(env[frames]))
    if strength < cfg.min_onset:
        return none(f"onsets too weak: {strength:.2f} dB at the beats < {cfg.min_onset:g}")
    return tempo, beats


def beat_track(y: np.ndarray, sr: int, config: BeatConfig = DEFAULT_CONFIG,
               allow_no_beats: bool = False, name: str = "audio") -> tuple[float, np.ndarray]:
    """Tempo and beat times of a mono signal (librosa's dynamic-programming tracker).

    Parameters
    ----------
    y : np.ndarray [shape=(n,)]
        Mono samples.
    sr : int
        Sample rate, Hz.
    config : BeatConfig
        Onset and tracker settings.
    allow_no_beats : bool
        On silence or beatless sound return ``(0.0, [])`` instead of raising.
    name : str
        What to call the audio in error messages (a file name).

    Returns
    -------
    tempo : float
        Beats per minute (from the median interval of the beats found).
    beat_times : np.ndarray [shape=(K,), float64]
        Beat times, seconds.

    Raises
    ------
    AudioError
        Shorter than :data:`MIN_DURATION`, silence or no detectable beat (unless
        ``allow_no_beats``), or fewer than two beats found.
    """
    y = np.asarray(y, dtype=np.float32)
    if y.ndim != 1:
        raise AudioError(f"{name}: beat_track wants mono samples (n,), got shape {y.shape}")
    if not np.all(np.isfinite(y)):
        raise AudioError(f"{name}: samples contain NaN or inf")
    env, times = onset_envelope(y, sr, config)
    peak = float(np.max(np.abs(y))) if len(y) else 0.0
    return _track(env, times, int(sr), config, name, len(y) / sr, peak, allow_no_beats)


def beat_frames(beat_times: np.ndarray, fps: float = 60.0) -> np.ndarray:
    """Beat times (seconds) as motion frames: ``round(fps * t)``, int64 (SPEC section 1)."""
    t = np.asarray(beat_times, dtype=np.float64)
    return np.round(t * fps).astype(np.int64)


@dataclass(frozen=True)
class BeatScore:
    """How well estimated beats match reference beats (see :func:`beat_f_measure`)."""

    f_measure: float
    precision: float
    recall: float
    median_error: float          # seconds, median |estimated - reference| of matched pairs
    n_matched: int
    n_reference: int
    n_estimated: int


def beat_f_measure(reference: np.ndarray, estimated: np.ndarray, window: float = 0.07,
                   skip: float = 5.0) -> BeatScore:
    """F-measure of estimated beats against reference beats, mir_eval style.

    Beats before ``skip`` seconds are dropped from both lists (mir_eval's ``trim_beats``:
    trackers need a few seconds to lock on), then each reference beat is matched to at most
    one estimated beat within ``window`` seconds and vice versa; the matching is maximum
    (a sweep over both sorted lists, taking for each reference beat the earliest free
    estimate in its window, which is optimal for intervals on a line).
    ``precision = matched / estimated``, ``recall = matched / reference``.

    Parameters
    ----------
    reference, estimated : np.ndarray [shape=(K,)]
        Beat times, seconds.
    window : float
        Tolerance, seconds (0.07, as in mir_eval).
    skip : float
        Seconds ignored at the start (5.0 as in mir_eval; 0 to keep all).

    Returns
    -------
    BeatScore
        F-measure, precision, recall, median absolute error of matched pairs (seconds,
        NaN when none matched) and counts.
    """
    ref = np.sort(np.asarray(reference, dtype=np.float64).ravel())
    est = np.sort(np.asarray(estimated, dtype=np.float64).ravel())
    ref, est = ref[ref >= skip], est[est >= skip]
    errors = []
    j = 0
    for r in ref:
        while j < len(est) and est[j] < r - window:
            j += 1                                 # too early for this and every later ref
        if j < len(est) and est[j] <= r + window:
            errors.append(est[j] - r)
            j += 1
    m = len(errors)
    p = m / len(est) if len(est) else 0.0
    r = m / len(ref) if len(ref) else 0.0
    f = 2 * p * r / (p + r) if m else 0.0
    med = float(np.median(np.abs(errors))) if m else float("nan")
    return BeatScore(f, p, r, med, m, len(ref), len(est))


# ----------------------------------------------------------------------------- Music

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
        _check_file(path)
        name = str(path)
        _, blocks = _stream(path, sr, True, max_duration)
        st = _OnsetStream(sr, config)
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
            rs = _Resampler(sr_in, sr, 1)
            y = np.concatenate([rs(y[:, None]), rs(np.zeros((0, 1), np.float32), last=True)])[:, 0]
        st = _OnsetStream(sr, config)
        block = int(_BLOCK_SECONDS * sr)
        for i in range(0, len(y), block):
            st.feed(y[i:i + block])
        n = len(y)
        if keep_audio is not None and n > keep_audio * sr:
            y = None
    peak = st.peak
    env, times = st.finish()
    duration = n / sr
    tempo, bt = _track(env, times, sr, config, name, duration, peak, allow_no_beats)
    return Music(path=str(path) if path is not None else None, y=y, sr=sr, duration=duration,
                 beat_times=bt, beat_frames=beat_frames(bt, fps), tempo=tempo,
                 onset_env=env, onset_times=times, fps=float(fps))


# ----------------------------------------------------------------------------- CLI

def _cmd_beats(args: Any) -> int:
    m = load_music(args.music, sr=args.sr, fps=args.fps, max_duration=args.max_duration,
                   allow_no_beats=args.allow_no_beats, keep_audio=0)
    if args.json:
        print(json.dumps(m.to_json()))
        return 0
    print(f"# {m.path}: {m.duration:.2f} s, tempo {m.tempo:.1f} BPM, {m.n_beats} beats")
    print("# time_s  frame")
    for t, f in zip(m.beat_times, m.beat_frames):
        print(f"{t:.3f}  {f}")
    return 0


def register_cli(sub: Any) -> None:
    """Add ``rdkit-dance beats MUSIC [--json]``."""
    p = sub.add_parser("beats", help="print the beat times and tempo of a music file",
                       description="Find the beats of a music file (wav, mp3, ogg, flac, ...) "
                                   "and print them: seconds and 60 fps motion frames.")
    p.add_argument("music", help="audio file")
    p.add_argument("--json", action="store_true", help="print one JSON object instead")
    p.add_argument("--sr", type=int, default=22050, help="analysis sample rate, Hz")
    p.add_argument("--fps", type=float, default=60.0, help="motion frame rate for frames")
    p.add_argument("--max-duration", type=float, default=None,
                   help="use only the first this many seconds")
    p.add_argument("--allow-no-beats", action="store_true",
                   help="print an empty list instead of failing on beatless audio")
    p.set_defaults(func=_cmd_beats)
