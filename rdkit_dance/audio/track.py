"""The dynamic-programming beat tracker (Ellis 2007), following a tempo per frame, in numpy.

- :func:`dp_beats`: beat frames of an onset envelope given the tempo at every frame: the
  method of D. P. W. Ellis, "Beat tracking by dynamic programming", J. New Music Research
  36(1), 2007, as ``librosa.beat.beat_track(onset_envelope=..., bpm=<array>)`` runs it
  (librosa 0.11), with the same arithmetic, so the same inputs give the same frames.
- :func:`librosa_dp_beats`: librosa's own tracker called with the same arguments, to compare
  with (tests, benchmarks; it imports librosa, which costs seconds).

The method, in four steps (Ellis 2007, section 3):

1. *Local score*: the envelope divided by its standard deviation, smoothed by a Gaussian
   window whose width follows the beat period ``p`` of each frame (``exp(-0.5 (32 k / p)^2)``
   for ``k = -p..p``): strong onsets near where a beat may fall.
2. *Dynamic programme*: the best score of a beat sequence ending at frame ``i`` is its local
   score plus the best, over predecessors ``i - d`` with ``round(p / 2) <= d <= 2 p``, of
   that predecessor's score minus ``tightness * (log d - log p)^2``: the interval should be
   the period, and halving or doubling it costs the same.
3. *Backtracking* from the last local maximum of the cumulative score that reaches half
   their median, along the best predecessors.
4. *Trimming*: beats at the start and at the end whose local score is at most half the RMS
   of the (Hann-smoothed) local score at the beats are dropped: the tracker would otherwise
   go on beating through a fade or a silent intro.

Why it is ours: importing ``librosa.beat`` loads numba and its compiled caches (about 5 s
of a 10 s ``rdkit-dance generate`` run, docs/benchmarks.md "generate as a whole process");
this is 0.05 s of numpy. librosa stays a dependency: :func:`librosa_dp_beats` is the
reference ``tests/test_audio.py`` compares against.

Not here: the onset envelope (:mod:`rdkit_dance.audio.onset`), the tempo path
(:mod:`rdkit_dance.audio.tempo`), the padding, checks and tempo of the beats found
(:func:`rdkit_dance.audio.beats.track_envelope`).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import AudioError

__all__ = ["dp_beats", "librosa_dp_beats"]


def _periods(onset: np.ndarray, bpm: np.ndarray | float, frame_rate: float) -> np.ndarray:
    """Beat period of every frame in whole frames (float64, as librosa rounds it)."""
    bpm = np.atleast_1d(np.asarray(bpm, np.float64))
    if bpm.ndim != 1 or len(bpm) not in (1, len(onset)):
        raise AudioError(f"bpm must be one tempo or one per envelope frame ({len(onset)}), "
                         f"got shape {bpm.shape}")
    if not np.all(np.isfinite(bpm) & (bpm > 0)):
        raise AudioError("bpm must be finite and > 0 at every frame")
    periods = np.round(float(frame_rate) * 60.0 / bpm)
    if periods.min() < 2:
        raise AudioError(f"tempo up to {bpm.max():.0f} BPM is too fast for {frame_rate:g} "
                         f"envelope frames per second (a beat period under 2 frames)")
    return np.broadcast_to(periods, onset.shape).copy()


def _local_score(x: np.ndarray, periods: np.ndarray) -> np.ndarray:
    """Step 1: ``x`` smoothed by a Gaussian of the frame's own period, float64 (n,).

    Summed in librosa's order: for frame ``i`` of period ``p`` the terms
    ``w[k] * x[i + p - k]`` for ``k = 0, 1, ..., 2p`` with ``1 <= i + p - k <= n - 1``
    (librosa's loop never reaches frame 0), added one after the other (a running sum along
    ``k``: ``np.sum`` adds pairwise, which rounds differently).
    """
    n = len(x)
    x = x.astype(np.float64)
    out = np.zeros(n)
    for p in np.unique(periods):
        frames = np.flatnonzero(periods == p)
        half = int(p)
        # As librosa's compiled loop computes it: the square as a product (``** 2`` on a
        # numpy scalar calls pow, off in the last bit for 33 of the periods 2-400) and the
        # C library's exp (math.exp; numpy's vectorised exp may differ in the last bit).
        u = np.arange(-p, p + 1) * 32.0 / p
        window = np.array([math.exp(-0.5 * (v * v)) for v in u])            # (2p + 1,)
        rows = max(1, 2 ** 20 // len(window))                # about 8 MB of terms at a time
        for at in range(0, len(frames), rows):
            f = frames[at:at + rows]
            j = f[:, None] + half - np.arange(len(window))[None, :]          # (rows, 2p + 1)
            ok = (j >= 1) & (j <= n - 1)
            terms = np.where(ok, window[None, :] * x[np.clip(j, 0, n - 1)], 0.0)
            out[f] = np.cumsum(terms, axis=1)[:, -1]
    return out


def _dynamic_programme(score: np.ndarray, periods: np.ndarray, tightness: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Step 2: best predecessor (-1: none) and cumulative score of every frame.

    Frame ``i`` looks back ``d = round(p / 2) .. 2 p`` frames; on a tie the nearest
    predecessor wins (librosa scans from the nearest and keeps the first maximum). A frame
    depends only on frames at least ``min round(p / 2)`` back, so that many frames at a time
    are solved together.
    """
    n = len(score)
    # librosa passes tightness as float32; the penalty's logs are the C library's (math.log).
    tight = float(np.float32(tightness))
    nearest = np.round(periods / 2).astype(np.int64)
    farthest = (2 * periods).astype(np.int64)
    logs = np.array([-np.inf] + [math.log(d) for d in range(1, int(farthest.max()) + 1)])
    log_period = logs[periods.astype(np.int64)]
    cum = np.zeros(n)
    back = np.full(n, -1, np.int64)
    step = int(nearest.min())
    for start in range(0, n, step):
        rows = np.arange(start, min(start + step, n))
        width = int((farthest[rows] - nearest[rows]).max()) + 1
        d = nearest[rows, None] + np.arange(width)[None, :]              # (rows, width)
        loc = rows[:, None] - d
        ok = (d <= farthest[rows, None]) & (loc >= 0)
        off = logs[d.clip(max=len(logs) - 1)] - log_period[rows, None]
        candidate = cum[np.maximum(loc, 0)] - tight * (off * off)
        candidate = np.where(ok, candidate, -np.inf)
        best = np.argmax(candidate, axis=1)
        found = ok.any(axis=1)
        cum[rows] = np.where(found, score[rows] + candidate[np.arange(len(rows)), best],
                             score[rows])
        back[rows] = np.where(found, loc[np.arange(len(rows)), best], -1)
    # Until the first frame scoring 1 % of the maximum no beat has a predecessor (the
    # first beat waits for the music to start).
    first = int(np.argmax(score >= 0.01 * score.max()))
    back[:first] = -1
    return back, cum


def _last_beat(cum: np.ndarray) -> int:
    """Step 3's start: the last local maximum of ``cum`` reaching half their median."""
    peak = np.zeros(len(cum), bool)
    peak[1:-1] = (cum[1:-1] > cum[:-2]) & (cum[1:-1] >= cum[2:])
    peak[-1] = cum[-1] > cum[-2]
    if not peak.any():
        return len(cum) - 1
    ranked = np.sort(cum[peak])
    half, odd = divmod(len(ranked), 2)
    median = ranked[half] if odd else (ranked[half - 1] + ranked[half]) / 2.0
    good = np.flatnonzero(peak & (cum >= 0.5 * median))
    return int(good[-1]) if len(good) else len(cum) - 1


def _trim(score: np.ndarray, beats: np.ndarray, trim: bool) -> np.ndarray:
    """Step 4: drop leading and trailing beats whose local score is weak (bool (n,))."""
    beats = beats.copy()
    threshold = 0.0
    if trim:
        # librosa's "same-mode" slice of a full convolution with hanning(5) = [0, .5, 1, .5,
        # 0] keeps two extra values at the end; its mean is a running sum.
        at = score[beats]
        smooth = np.convolve(at, np.hanning(5))[2:len(score) + 2]
        sq = smooth ** 2
        threshold = 0.5 * math.sqrt(float(np.cumsum(sq)[-1]) / len(sq)) if len(sq) else 0.0
    weak = score <= threshold
    lead = int(np.argmin(weak)) if not weak.all() else len(score)
    tail = int(np.argmin(weak[::-1])) if not weak.all() else len(score)
    beats[:lead] = False
    beats[len(score) - tail:] = False
    return beats


def dp_beats(onset: np.ndarray, bpm: np.ndarray | float, frame_rate: float,
             tightness: float = 100.0, trim: bool = True) -> np.ndarray:
    """Beat frames of an onset envelope that keep to a tempo per frame (Ellis 2007).

    The same frames as ``librosa.beat.beat_track(onset_envelope=onset, sr=sr,
    hop_length=hop, bpm=bpm, tightness=tightness, trim=trim, units="frames")`` with
    ``frame_rate = sr / hop`` (:func:`librosa_dp_beats`; checked on the procedural, sample
    and shared real tracks in ``tests/test_audio.py``).

    Parameters
    ----------
    onset : np.ndarray [shape=(n,)]
        Onset strength per frame (float32 as :func:`rdkit_dance.audio.onset_envelope` gives
        it; the normalisation is done in its dtype, as librosa does).
    bpm : float or np.ndarray [shape=(n,)]
        Tempo, beats per minute: one for all frames or one per frame (float64).
    frame_rate : float
        Envelope frames per second (``sr / hop_length``).
    tightness : float
        Weight of the penalty for intervals off the period (100: librosa's default).
    trim : bool
        Drop weak leading and trailing beats.

    Returns
    -------
    np.ndarray [shape=(K,), int64]
        Beat frames, ascending (empty when the envelope is all zeros).

    Raises
    ------
    AudioError
        ``onset`` not 1-D or not finite, ``bpm`` of the wrong shape or not positive, a
        beat period under 2 frames, or ``tightness`` not positive.
    """
    onset = np.asarray(onset)
    if onset.ndim != 1:
        raise AudioError(f"dp_beats wants a 1-D onset envelope, got shape {onset.shape}")
    if not np.issubdtype(onset.dtype, np.floating):
        onset = onset.astype(np.float64)
    if not np.all(np.isfinite(onset)):
        raise AudioError("dp_beats: the onset envelope contains NaN or inf")
    if not (np.isfinite(tightness) and tightness > 0):
        raise AudioError(f"dp_beats: tightness must be > 0, got {tightness!r}")
    if len(onset) < 2 or not onset.any():
        return np.zeros(0, np.int64)
    periods = _periods(onset, bpm, frame_rate)
    tiny = np.finfo(onset.dtype).tiny
    score = _local_score(onset / (onset.std(ddof=1) + tiny), periods)
    back, cum = _dynamic_programme(score, periods, tightness)
    beats = np.zeros(len(onset), bool)
    n = _last_beat(cum)
    while n >= 0:
        beats[n] = True
        n = int(back[n])
    return np.flatnonzero(_trim(score, beats, trim)).astype(np.int64)


def librosa_dp_beats(onset: np.ndarray, bpm: np.ndarray | float, frame_rate: float,
                     tightness: float = 100.0, trim: bool = True) -> np.ndarray:
    """:func:`dp_beats` by ``librosa.beat.beat_track`` itself (imports librosa: seconds).

    Same parameters and result; ``frame_rate`` is passed as ``sr=frame_rate,
    hop_length=1``, which gives librosa the same frames per second.
    """
    import librosa
    bpm = np.asarray(bpm, np.float64)
    _, frames = librosa.beat.beat_track(onset_envelope=np.asarray(onset), sr=frame_rate,
                                        hop_length=1, bpm=bpm, tightness=tightness,
                                        trim=trim, units="frames")
    return np.asarray(frames, np.int64)
