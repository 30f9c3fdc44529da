"""The onset envelope: how much new sound starts in each 11.6 ms, and its settings.

- :class:`BeatConfig`: settings of the onset envelope and of the beat tracker
  (:mod:`rdkit_dance.audio.beats`), with the measured reasons for each default.
- :class:`OnsetStream`: spectral-flux onset strength (librosa's ``onset_strength`` recipe)
  fed block by block, so an hour of audio costs a few MB and gives the same frames as the
  whole.
- :func:`onset_envelope`: the same on an array.
- :func:`mel_filterbank`: the mel triangles the flux is averaged over (the values of
  ``librosa.filters.mel(..., norm=None)``, in our numpy: the onset envelope imports no
  librosa).

Not here: reading files (:mod:`rdkit_dance.audio.io`), tempo and beats
(:mod:`rdkit_dance.audio.beats`). ``scipy.fft`` is imported inside the functions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import AudioError
from .io import BLOCK_SECONDS

__all__ = ["BeatConfig", "DEFAULT_CONFIG", "OnsetStream", "onset_envelope", "mel_filterbank"]


# ----------------------------------------------------------------------------- configuration

@dataclass(frozen=True)
class BeatConfig:
    """Settings of the onset envelope, the tempo path and the beat tracker.

    The onset and tracker defaults were chosen on the procedural tracks of
    :mod:`rdkit_dance.synth_music` (4 styles x 80-160 BPM), the tempo-path and clarity
    defaults on those plus expressive-tempo and triple-metre tracks, real recordings, noise
    and random clicks (``benchmarks/bench_beats.py``); the reasons are in ``docs/music.md``.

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
        Centre (BPM) and width (octaves) of the log-normal tempo prior: where the beat level
        is ambiguous (80 or 160?), the tempo nearer 120 BPM wins. 0.8 octave, narrower than
        librosa's 1.0: the comb favours the slower of two levels a little (its 2x period is
        the faster one's 4x), and with 1.0 the drum tracks at 150 BPM went to 75.
    tempo_range : (float, float) or None
        If given, only tempos in it are considered (BPM); ``None`` searches 40-240 BPM
        (``rdkit-dance ... --tempo-range LO HI``).
    tempo_window, tempo_hop : float
        Length and spacing of the windows the local tempo is measured in, seconds. 6 s
        holds 4 beats at 40 BPM and follows a tempo that swings +-15 % over 12 s.
    tempo_drift : float
        How fast the tempo may drift: std of the change in log2 tempo, octaves per square
        root second (0.085: about 6 % per second).
    tempo_jump : float
        Probability per window of a jump to any tempo (a new section). With 0.002 a steady
        song flipped between two levels (117 and 90 BPM) for a minute; with 1e-5 a medley
        jumping from 100 to 150 BPM stayed at 75.
    comb : float
        Weight of the better of the 2x and 3x beat periods in a tempo's score (its beats
        grouped in twos or threes), against 1 for the period itself: with it the beat level
        beats the eighth-note level in 3/4.
    metre_fit : float
        Exponent of :func:`~rdkit_dance.audio.tempo.metre_fit`, the factor that lowers a
        tempo whose whole numbers of beats (1, 2, 3, 4, 6) miss the window's strongest
        periodicity (a level cutting across the bar). With 2 duple tracks accented
        3 + 3 + 2 (tresillo) at 90-110 BPM went from 4/3 of their tempo to their tempo,
        and every procedural, triple-metre, swinging and shuffle track kept its tempo;
        1.5-4 measured the same, 1 fixed fewer tresillo tracks. 0 turns it off (the
        tracker before it; ``docs/music.md``, "Metre").
    accent_power : float
        The envelope is raised to this power before the autocorrelation, so loud onsets
        (the beats) count more than the steady texture between them (1.5: the eighth notes
        of a slow waltz no longer win; with 1 they did at 80-84 BPM, with 2 drum tracks at
        150 BPM went to half time).
    tightness : float
        How strictly the tracker keeps to the tempo path (librosa's default 100).
    floor_db : float
        Spectral floor below full scale, dB; quieter detail is ignored (librosa uses 80 dB
        below the loudest frame; a fixed full-scale reference lets us work block by block).
    min_clarity : float
        Smallest :func:`~rdkit_dance.audio.tempo.beat_clarity` that counts as a beat (1 =
        no more regular than the same onsets shuffled); below it the audio has "no
        detectable beat". Measured: white, pink and brown noise of 3-60 s 0.25-1.16,
        randomly timed clicks up to 1.43 (1 of 55 signals at or above 1.25); the shared real
        recordings 1.35 (a 5 s trumpet loop) to 4.0, procedural tracks 8-10
        (``docs/music.md``; ``rdkit-dance ... --min-clarity``).
    clarity_surrogates : int
        Shuffled envelopes :func:`~rdkit_dance.audio.tempo.beat_clarity` compares with.
    min_onset : float
        Smallest median onset strength at the beats found (dB per band); a steady tone
        measured 0.03, the procedural tracks 20-30, with loud white noise added about 3.
    log_gain : float or None
        ``None``: log power in dB with the ``floor_db`` floor (librosa's recipe). A number
        ``g``: ``10 log10(1 + g P / P_full_scale)`` instead, linear below about
        ``-10 log10(g)`` dBFS, which keeps noise fluctuations in quiet bands out of the
        flux: more robust to hiss, but not the default (``docs/music.md``).
    """

    hop_length: int = 256
    n_fft: int = 1024
    n_mels: int = 64
    start_bpm: float = 120.0
    std_bpm: float = 0.8
    tempo_range: tuple[float, float] | None = None
    tempo_window: float = 6.0
    tempo_hop: float = 0.5
    tempo_drift: float = 0.085
    tempo_jump: float = 1e-4
    comb: float = 0.5
    metre_fit: float = 2.0
    accent_power: float = 1.5
    tightness: float = 100.0
    floor_db: float = 80.0
    min_clarity: float = 1.25
    clarity_surrogates: int = 12
    min_onset: float = 1.0
    log_gain: float | None = None

    def __post_init__(self) -> None:
        if self.tempo_range is not None:
            try:
                lo, hi = (float(x) for x in self.tempo_range)
            except (TypeError, ValueError):
                raise AudioError(f"tempo_range must be two numbers (LO, HI) in BPM, got "
                                 f"{self.tempo_range!r}") from None
            if not (np.isfinite(lo) and np.isfinite(hi) and 10.0 <= lo < hi <= 1000.0):
                raise AudioError(f"tempo_range must be LO < HI between 10 and 1000 BPM, "
                                 f"got {self.tempo_range!r}")
            object.__setattr__(self, "tempo_range", (lo, hi))
        for name in ("tempo_window", "tempo_hop", "tempo_drift", "std_bpm", "start_bpm",
                     "tightness", "accent_power"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise AudioError(f"BeatConfig.{name} must be a positive number, got {v!r}")
        if not (isinstance(self.metre_fit, (int, float)) and np.isfinite(self.metre_fit)
                and self.metre_fit >= 0):
            raise AudioError(f"BeatConfig.metre_fit must be a number >= 0, got "
                             f"{self.metre_fit!r}")
        if not 0.0 < self.tempo_jump < 1.0:
            raise AudioError(f"BeatConfig.tempo_jump must be in (0, 1), got "
                             f"{self.tempo_jump!r}")
        if not (isinstance(self.min_clarity, (int, float)) and self.min_clarity >= 0):
            raise AudioError(f"BeatConfig.min_clarity must be a number >= 0, got "
                             f"{self.min_clarity!r}")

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


# ----------------------------------------------------------------------------- mel filterbank

def _hz_to_mel(f: np.ndarray) -> np.ndarray:
    """Slaney's mel scale (the Auditory Toolbox's, librosa's default ``htk=False``): linear,
    3 mels per 200 Hz, below 1 kHz; logarithmic, 27 mels per factor 6.4, above."""
    f = np.asarray(f, np.float64)
    f_sp, min_log_hz = 200.0 / 3, 1000.0
    min_log_mel, logstep = min_log_hz / f_sp, np.log(6.4) / 27.0
    mels = f / f_sp
    log = f >= min_log_hz
    return np.where(log, min_log_mel + np.log(np.where(log, f, min_log_hz) / min_log_hz)
                    / logstep, mels)


def _mel_to_hz(m: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_hz_to_mel`."""
    m = np.asarray(m, np.float64)
    f_sp, min_log_hz = 200.0 / 3, 1000.0
    min_log_mel, logstep = min_log_hz / f_sp, np.log(6.4) / 27.0
    freqs = f_sp * m
    log = m >= min_log_mel
    freqs[log] = min_log_hz * np.exp(logstep * (m[log] - min_log_mel))
    return freqs


def mel_filterbank(sr: float, n_fft: int, n_mels: int, fmin: float = 0.0,
                   fmax: float | None = None) -> np.ndarray:
    """Triangular mel filters with peak 1, on the bins of an ``n_fft`` real FFT.

    ``n_mels + 2`` edge frequencies equally spaced on Slaney's mel scale from ``fmin`` to
    ``fmax``; filter ``i`` rises linearly from edge ``i`` to 1 at edge ``i + 1`` and falls to
    0 at edge ``i + 2``. These are the values of ``librosa.filters.mel(sr=sr, n_fft=n_fft,
    n_mels=n_mels, fmin=fmin, fmax=fmax, norm=None)`` (the same float64 arithmetic, rounded
    to float32 once; ``tests/test_audio.py`` checks them bit for bit), computed here so the
    onset envelope does not import librosa (its import costs seconds: docs/benchmarks.md).

    Parameters
    ----------
    sr : float
        Sample rate, Hz.
    n_fft : int
        FFT length, samples; the filters have ``1 + n_fft // 2`` bins.
    n_mels : int
        Number of filters.
    fmin, fmax : float
        Lowest and highest edge, Hz (``fmax`` defaults to ``sr / 2``).

    Returns
    -------
    np.ndarray [shape=(n_mels, 1 + n_fft // 2), float32]
        Filter weights, each row's peak about 1 (exactly 1 where a bin sits on a centre).
    """
    if not (n_fft >= 2 and n_mels >= 1 and sr > 0):
        raise AudioError(f"mel_filterbank wants sr > 0, n_fft >= 2 and n_mels >= 1, got "
                         f"sr={sr!r}, n_fft={n_fft!r}, n_mels={n_mels!r}")
    if fmax is None:
        fmax = float(sr) / 2
    fft_hz = np.fft.rfftfreq(n=int(n_fft), d=1.0 / sr)                   # (n_bins,)
    edges = _mel_to_hz(np.linspace(_hz_to_mel(fmin), _hz_to_mel(fmax), int(n_mels) + 2))
    width = np.diff(edges)                                                # (n_mels + 1,)
    ramps = edges[:, None] - fft_hz[None, :]                              # (n_mels + 2, n_bins)
    rising = -ramps[:-2] / width[:-1, None]
    falling = ramps[2:] / width[1:, None]
    return np.maximum(0, np.minimum(rising, falling)).astype(np.float32)


# ----------------------------------------------------------------------------- onset envelope

class OnsetStream:
    """Spectral-flux onset strength, fed block by block; the same frames as on the whole.

    ``OnsetStream(sr, config)``, then :meth:`feed` mono blocks of any length, then
    :meth:`finish` for ``(env, times)`` as :func:`onset_envelope` returns them.

    Frame ``k`` is the window starting at sample ``k * hop - pad`` (the signal is preceded by
    ``pad = n_fft`` zeros so an onset at t = 0 can still be found). Its value is the mean over
    mel bands of the positive increase in log power (dB, floored ``floor_db`` below full
    scale) from frame ``k - 1``: librosa's ``onset_strength`` recipe.
    """

    def __init__(self, sr: int, cfg: BeatConfig):
        self.sr, self.cfg = sr, cfg
        self.hop, self.n_fft = cfg.hop_length, cfg.n_fft
        if self.n_fft < self.hop:
            raise ValueError(f"n_fft ({self.n_fft}) must be at least hop_length ({self.hop})")
        # Unnormalised triangles (peak 1): a full-scale sine at a band centre has mel power
        # about (n_fft / 4)^2, which fixes the dB reference for the floor.
        self.mel = mel_filterbank(sr, self.n_fft, cfg.n_mels)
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
        """Add the next mono samples (any length, float32)."""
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
    st = OnsetStream(int(sr), config)
    block = int(BLOCK_SECONDS * sr)
    for i in range(0, len(y), block):
        st.feed(y[i:i + block])
    return st.finish()
