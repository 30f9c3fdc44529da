"""Tempo and beats from the onset envelope, and how to score beats against true ones.

- :func:`beat_track`: tempo and beat times of a mono signal; :func:`track_envelope` does the
  work on an onset envelope (:mod:`rdkit_dance.audio.onset`), with the checks that refuse
  silence and beatless sound.
- :func:`pulse_clarity`: how regular the onsets are at a period.
- :func:`beat_frames`: beat times as 60 fps motion frames.
- :func:`beat_f_measure`, :class:`BeatScore`: mir_eval-style F-measure.

Not here: reading audio (:mod:`rdkit_dance.audio.io`), the :class:`~rdkit_dance.audio.Music`
object (:mod:`rdkit_dance.audio.music`). librosa and scipy are imported inside the
functions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import AudioError
from .onset import DEFAULT_CONFIG, BeatConfig, onset_envelope

__all__ = ["beat_track", "track_envelope", "pulse_clarity", "beat_frames", "beat_f_measure",
           "BeatScore", "MIN_DURATION", "SILENCE_PEAK"]


# Shortest clip accepted for beat tracking: two beats at 60 BPM. Below this there is no
# tempo to speak of (and librosa's tempo estimate looks at 8 s windows anyway).
MIN_DURATION = 2.0

# Audio whose peak is below this (about -80 dBFS) counts as silence.
SILENCE_PEAK = 1e-4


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


def track_envelope(env: np.ndarray, times: np.ndarray, sr: int, cfg: BeatConfig, name: str,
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
    return track_envelope(env, times, int(sr), config, name, len(y) / sr, peak, allow_no_beats)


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
