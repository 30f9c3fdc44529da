"""Tempo and beats from the onset envelope, and how to score beats against true ones.

- :func:`beat_track`: tempo and beat times of a mono signal; :func:`track_envelope` does the
  work on an onset envelope (:mod:`rdkit_dance.audio.onset`): the dynamic-programming
  tracker of :mod:`rdkit_dance.audio.track` following the local tempo path of
  :mod:`rdkit_dance.audio.tempo`, and the checks that refuse silence and pulseless sound
  (their message names the options that change that).
- :func:`beat_frames`: beat times as 60 fps motion frames.
- :func:`beat_f_measure`, :class:`BeatScore`: mir_eval-style F-measure.

Not here: reading audio (:mod:`rdkit_dance.audio.io`), the :class:`~rdkit_dance.audio.Music`
object (:mod:`rdkit_dance.audio.music`). Nothing here imports librosa (scipy.ndimage is
imported inside the tempo functions).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import AudioError
from .onset import DEFAULT_CONFIG, BeatConfig, onset_envelope
from .track import dp_beats

__all__ = ["beat_track", "track_envelope", "beat_frames", "beat_f_measure", "BeatScore",
           "no_beat_hint", "MIN_DURATION", "SILENCE_PEAK"]


# Shortest clip accepted for beat tracking: two beats at 60 BPM. Below this there is no
# tempo to speak of.
MIN_DURATION = 2.0

# Audio whose peak is below this (about -80 dBFS) counts as silence.
SILENCE_PEAK = 1e-4


# ----------------------------------------------------------------------------- beats

def no_beat_hint(silence: bool = False) -> str:
    """What the "no beat detected" message suggests, naming the command-line options
    (:func:`rdkit_dance.audio.add_beat_options`) and their Python spellings."""
    if silence:
        return ("to go on without beats pass --allow-no-beats (Python: "
                "allow_no_beats=True)")
    return ("if you hear a beat, pass --min-clarity 1.0 or --tempo-range LO HI around its "
            "tempo; --allow-no-beats goes on without beats (Python: "
            "BeatConfig(min_clarity=..., tempo_range=(lo, hi)), allow_no_beats=True)")


def track_envelope(env: np.ndarray, times: np.ndarray, sr: int,
                   config: BeatConfig = DEFAULT_CONFIG, name: str = "audio",
                   duration: float | None = None, peak: float = 1.0,
                   allow_no_beats: bool = False,
                   tracker: Callable[..., np.ndarray] = dp_beats) -> tuple[float, np.ndarray]:
    """Tempo and beat times from an onset envelope, with the checks that refuse silence
    and pulseless sound.

    The tempo path (:func:`rdkit_dance.audio.tempo.tempo_curve`) gives a tempo per frame;
    the dynamic-programming tracker (:func:`rdkit_dance.audio.track.dp_beats`, Ellis 2007)
    places beats on strong onsets that keep to it.

    Parameters
    ----------
    env : np.ndarray [shape=(m,)]
        Onset envelope (:func:`rdkit_dance.audio.onset_envelope`).
    times : np.ndarray [shape=(m,)]
        Its times, seconds.
    sr : int
        Sample rate it was computed at, Hz.
    config : BeatConfig
        Tempo, tracker and check settings.
    name : str
        What to call the audio in messages.
    duration : float, optional
        Length of the audio, seconds (default: from ``times``).
    peak : float
        Largest absolute sample (silence check).
    allow_no_beats : bool
        Return ``(0.0, [])`` instead of raising when there is no beat.
    tracker : callable
        ``tracker(onset, bpm, frame_rate, tightness=...)`` -> beat frames: ours
        (:func:`~rdkit_dance.audio.track.dp_beats`) or librosa's
        (:func:`~rdkit_dance.audio.track.librosa_dp_beats`, the same frames; for
        comparisons).

    Returns
    -------
    tempo : float
        BPM: 60 over the mean beat interval (intervals within 10 % of the median).
    beat_times : np.ndarray [shape=(K,), float64]
        Seconds.

    Raises
    ------
    AudioError
        Shorter than :data:`MIN_DURATION`; silence, a sound that never changes, no regular
        pulse (``beat_clarity < config.min_clarity``) or onsets too weak at the beats,
        unless ``allow_no_beats``. The message names the options that change this.
    """
    from .tempo import beat_clarity, tempo_curve
    env = np.asarray(env, np.float32)
    times = np.asarray(times, np.float64)
    if duration is None:
        duration = float(times[-1]) if len(times) else 0.0

    def none(reason: str, silence: bool = False) -> tuple[float, np.ndarray]:
        if allow_no_beats:
            return 0.0, np.zeros(0)
        raise AudioError(f"{name}: no beat detected ({reason}); {no_beat_hint(silence)}")

    if duration < MIN_DURATION:
        raise AudioError(f"{name}: clip is {duration:.2f} s long, shorter than two beats at "
                         f"60 BPM; beat tracking needs at least {MIN_DURATION:g} s")
    if peak == 0.0:
        return none("silence: every sample is zero", silence=True)
    if peak < SILENCE_PEAK:
        return none(f"silence: peak level {20 * np.log10(peak):.0f} dBFS", silence=True)
    if float(np.std(env)) <= 1e-6:
        return none("the sound never changes", silence=True)
    # A single huge onset (sound starting at full level after the leading silence, a crash
    # after a pause) must not outweigh every beat: the tracker normalises by the standard
    # deviation and trims beats weaker than half the RMS, so one spike of 10x the rest left
    # a single beat on noisy audio. Clip at twice the 99th percentile; clean beats sit
    # below that.
    env = np.minimum(env, np.float32(2.0 * float(np.percentile(env, 99))))
    curve = tempo_curve(env, sr, config)
    fps_env = sr / config.hop_length
    # Zeros either side (2 s) keep the tracker's edge effects off the music: without them
    # its local score is cut off at the ends and it pulled the last beat ~0.1 s early on
    # short clips. Beats that land in the padding are dropped. The tracker takes a tempo
    # per frame: the path's, held at its ends over the padding.
    pad = int(round(2.0 * fps_env))
    padded = np.concatenate([np.zeros(pad, env.dtype), env, np.zeros(pad, env.dtype)])
    bpm = np.pad(curve.at(np.arange(len(env)) / fps_env), pad, mode="edge")
    frames = tracker(padded, bpm, float(sr) / config.hop_length, tightness=config.tightness)
    frames = np.asarray(frames, dtype=np.int64) - pad
    frames = frames[(frames >= 0) & (frames < len(env))]
    if len(frames) < 2:
        return none(f"the tracker found {len(frames)} beat in {duration:.2f} s")
    beats = times[frames]
    # Report the tempo of the beats found. Single intervals are whole envelope frames
    # (about 3 % steps near 160 BPM), so take the mean of the intervals within 10 % of the
    # median (skipping gaps and doubled beats), which averages the rounding out.
    d = np.diff(beats)
    med = float(np.median(d))
    tempo = float(60.0 / np.mean(d[np.abs(d - med) <= 0.1 * med]))
    clarity = beat_clarity(env, sr, config, curve=curve)
    if clarity < config.min_clarity:
        return none(f"no regular pulse: clarity {clarity:.2f} < {config.min_clarity:g}, "
                    f"where 1 is the same sound shuffled")
    strength = float(np.median(env[frames]))
    if strength < config.min_onset:
        return none(f"onsets too weak: {strength:.2f} dB at the beats < "
                    f"{config.min_onset:g}")
    return tempo, beats


def beat_track(y: np.ndarray, sr: int, config: BeatConfig = DEFAULT_CONFIG,
               allow_no_beats: bool = False, name: str = "audio") -> tuple[float, np.ndarray]:
    """Tempo and beat times of a mono signal (the dynamic-programming tracker, Ellis 2007).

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
    return track_envelope(env, times, int(sr), config, name=name, duration=len(y) / sr,
                          peak=peak, allow_no_beats=allow_no_beats)


def beat_frames(beat_times: np.ndarray, fps: float = 60.0) -> np.ndarray:
    """Beat times (seconds) as motion frames: ``round(fps * t)``, int64 (docs/music.md)."""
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
