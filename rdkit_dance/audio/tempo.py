"""Tempo that may drift: a local tempo path through the onset envelope, and its clarity.

Real music does not keep one tempo: an orchestra slows into a phrase and rushes out of it,
a dance band drifts by a few BPM, a medley changes tempo. So the tempo is estimated per
window and followed over time:

1. **Local autocorrelation** (:func:`local_autocorrelation`): the onset envelope, raised to
   ``accent_power`` (so loud onsets count more than the texture between them) and with its
   1 s moving average removed, is cut into Hann windows of ``tempo_window`` seconds every
   ``tempo_hop`` seconds; each window's autocorrelation is divided by its value at lag 0
   and by the window's own overlap at that lag.
2. **Metrical comb** (:func:`tempo_scores`, after Ellis 2007's duple/triple tempo
   scores): a candidate beat period ``p`` scores the autocorrelation at ``p`` plus
   ``comb`` times the better of ``2p`` and ``3p``, times a log-normal prior around
   ``start_bpm``. Beats group in twos or threes, so a true beat has regular onsets at one
   of those multiples too; a level that cuts across the metre does not. That is what keeps
   a waltz at its quarter-note beat: from the eighth-note level, 2 and 3 times the period
   land on a beat and between beats, while from the beat level, 3 times is the bar (the
   strongest accent).
   **Metre fit** (:func:`metre_fit`): each score is also scaled by how well whole numbers
   of beats (1, 2, 3, 4, 6) explain the window's strongest repetition (the bar, half a bar,
   two beats), so a level that cuts across the bar, such as 3 sixteenths in a duple bar
   accented 3 + 3 + 2, loses to the quarter note.
3. **Tempo path** (:func:`tempo_curve`): a Viterbi path over the windows on a 1 % log-tempo
   grid, whose log2 tempo moves like a random walk (``tempo_drift`` octaves per
   square-root second) with rare jumps (``tempo_jump``, a new section).

:func:`beat_clarity` says how much more regular the onsets are along that path than the
same onsets shuffled in 46 ms pieces (which keeps the loudness of every moment and destroys
any pulse): about 1 for noise (0.25-1.16 measured), 1.35-10 for music (``docs/music.md``).
:func:`pulse_clarity` is the older single-period measure, kept for lessons.

Not here: the onset envelope (:mod:`rdkit_dance.audio.onset`) and placing the beats
(:mod:`rdkit_dance.audio.beats`). scipy is imported inside the functions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .onset import DEFAULT_CONFIG, BeatConfig

__all__ = ["TempoCurve", "tempo_grid", "local_autocorrelation", "tempo_scores", "metre_fit",
           "tempo_curve", "beat_clarity", "pulse_clarity", "SEARCH_RANGE"]

#: Tempos searched when ``BeatConfig.tempo_range`` is None, BPM: from a slow ballad's beat to
#: fast drum and bass; a clapping listener stays inside it.
SEARCH_RANGE = (40.0, 240.0)

# Windows whose autocorrelation is computed at once (memory: about 8 MB per batch).
_BATCH = 512
# Surrogate pieces for beat_clarity, envelope frames (4 x 11.6 ms = 46 ms, about one onset's
# flux): far shorter than the fastest beat (250 ms at 240 BPM). Of 4, 8 and 16 frames it
# kept the shared real recordings furthest above noise (docs/music.md).
_CHUNK = 4
# Surrogates look at no more than this much envelope (seconds): their level is steady, and
# an hour of envelope would cost 8 more tempo paths.
_SURROGATE_SECONDS = 300.0
# Whole numbers of beats that a window's strongest repetition may span (metre_fit): the beat,
# a 2/4 or 6/8 bar, a 3/4 bar, a 4/4 bar, two 3/4 bars. Not 8: 8 beats of 3 sixteenths make
# 1.5 bars of 4/4 and would let the tresillo level through.
_BEATS_PER_REPEAT = (1, 2, 3, 4, 6)
# The strongest repetition is looked for at lags from this many seconds (to half a window):
# two beats, a bar, or the beat of slow music. From 0.25 s it was often a fast tremolo or
# pulse, whose autocorrelation decays with lag in real recordings, so every slower level
# lost against it: the Brahms recording's path went to 240 BPM for its last 6 s.
_REPEAT_MIN_SECONDS = 0.5


@dataclass(frozen=True)
class TempoCurve:
    """The local tempo of a piece of music.

    Attributes
    ----------
    times : np.ndarray [shape=(n,), float64]
        Window centres, seconds from the start of the onset envelope.
    bpm : np.ndarray [shape=(n,), float64]
        Beat tempo at each, beats per minute.
    score : np.ndarray [shape=(n,), float64]
        The comb score (times the prior) along the path: how strong the pulse is there.
    """

    times: np.ndarray
    bpm: np.ndarray
    score: np.ndarray

    def at(self, t: np.ndarray) -> np.ndarray:
        """Tempo (BPM) at times ``t`` (seconds), interpolated linearly in log tempo."""
        return np.exp2(np.interp(np.asarray(t, np.float64), self.times, np.log2(self.bpm)))


def tempo_grid(config: BeatConfig = DEFAULT_CONFIG) -> np.ndarray:
    """Candidate tempos, BPM: 1 % log steps over ``config.tempo_range`` (or
    :data:`SEARCH_RANGE`), both ends included."""
    lo, hi = config.tempo_range if config.tempo_range is not None else SEARCH_RANGE
    n = max(2, int(np.ceil(np.log(hi / lo) / 0.01)) + 1)
    return np.exp(np.linspace(np.log(lo), np.log(hi), n))


def _fps(sr: int, config: BeatConfig) -> float:
    return sr / config.hop_length


def _detrend(env: np.ndarray, fps: float, config: BeatConfig) -> np.ndarray:
    """Envelope to the power ``accent_power``, 1 s moving average removed."""
    from scipy.ndimage import uniform_filter1d
    e = np.asarray(env, np.float64) ** config.accent_power
    return e - uniform_filter1d(e, size=max(3, int(round(fps))), mode="nearest")


def local_autocorrelation(env: np.ndarray, sr: int, config: BeatConfig = DEFAULT_CONFIG,
                          detrended: np.ndarray | None = None
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Normalised autocorrelation of the onset envelope in sliding windows.

    Parameters
    ----------
    env : np.ndarray [shape=(m,)]
        Onset envelope, ``sr / config.hop_length`` values per second.
    sr : int
        Sample rate the envelope was computed at, Hz.
    config : BeatConfig
        ``tempo_window``, ``tempo_hop``, ``accent_power``.
    detrended : np.ndarray [shape=(m,)], optional
        Use this already detrended envelope instead of ``env`` (for surrogates).

    Returns
    -------
    acf : np.ndarray [shape=(n_windows, n_lags), float64]
        ``acf[i, k]``: window ``i``'s autocorrelation at lag ``k`` envelope frames over its
        value at lag 0, divided by the Hann window's own autocorrelation at ``k`` (so long
        lags are not penalised); lags up to half a window, and 0 for a silent window.
    centres : np.ndarray [shape=(n_windows,), int64]
        Envelope frame at the centre of each window.
    """
    fps = _fps(sr, config)
    e = _detrend(env, fps, config) if detrended is None else np.asarray(detrended, np.float64)
    W = max(8, int(round(config.tempo_window * fps)))
    H = max(1, int(round(config.tempo_hop * fps)))
    L = W // 2 + 2
    centres = np.arange(0, max(len(e), 1), H, dtype=np.int64)
    padded = np.concatenate([np.zeros(W // 2), e, np.zeros(W)])
    win = np.hanning(W)
    n_fft = 2 * W
    own = np.fft.irfft(np.abs(np.fft.rfft(win, n_fft)) ** 2, n_fft)[:L]
    own = np.maximum(own / own[0], 0.05)
    acf = np.zeros((len(centres), L))
    view = np.lib.stride_tricks.sliding_window_view(padded, W)
    for i in range(0, len(centres), _BATCH):
        frames = view[centres[i:i + _BATCH]] * win
        ac = np.fft.irfft(np.abs(np.fft.rfft(frames, n_fft, axis=1)) ** 2, n_fft, axis=1)[:, :L]
        zero = ac[:, :1]
        ok = zero[:, 0] > 1e-12 * max(1.0, float(np.max(zero)))
        acf[i:i + _BATCH][ok] = ac[ok] / zero[ok] / own
    return acf, centres


def _at_lags(acf: np.ndarray, lags: np.ndarray) -> np.ndarray:
    """``acf`` at fractional lags (linear interpolation); lags past the end give 0."""
    top = acf.shape[1] - 2
    inside = lags <= top
    lo = np.minimum(np.floor(lags).astype(np.int64), top)
    frac = np.where(inside, lags - lo, 0.0)
    out = acf[:, lo] * (1.0 - frac) + acf[:, lo + 1] * frac
    return np.where(inside, out, 0.0)


def _peak_at(acf: np.ndarray, lags: np.ndarray, tolerance: float = 0.02) -> np.ndarray:
    """Largest ``acf`` within +-``tolerance`` of each lag (5 points): autocorrelation peaks
    are a frame or two wide, and a 1 % tempo grid must not fall between them."""
    # A running maximum: stacking the five first would hold five (windows, tempos) arrays,
    # about 50 MB more for an hour of music.
    out = _at_lags(acf, lags * (1.0 - tolerance))
    for f in (-0.5, 0.0, 0.5, 1.0):
        np.maximum(out, _at_lags(acf, lags * (1.0 + tolerance * f)), out=out)
    return out


def tempo_scores(acf: np.ndarray, bpm: np.ndarray, sr: int,
                 config: BeatConfig = DEFAULT_CONFIG) -> np.ndarray:
    """How well each candidate tempo explains each window (the metrical comb times the
    prior).

    Parameters
    ----------
    acf : np.ndarray [shape=(n_windows, n_lags)]
        From :func:`local_autocorrelation`.
    bpm : np.ndarray [shape=(B,)]
        Candidate tempos, BPM (:func:`tempo_grid`).
    sr : int
        Sample rate of the envelope, Hz.
    config : BeatConfig
        ``comb``, ``metre_fit``, ``start_bpm``, ``std_bpm``.

    Returns
    -------
    np.ndarray [shape=(n_windows, B), float64]
        Non-negative scores ``(A(p) + comb * max(A(2p), A(3p))) / (1 + comb)``, where
        ``A`` is the autocorrelation's peak near a lag and ``p`` the beat period (a duple
        or a triple grouping of beats, whichever the music has; lags past half a window
        count 0), clipped at 0, times :func:`metre_fit` and the prior
        ``exp(-0.5 (log2(bpm / start_bpm) / std_bpm)^2)``.
    """
    bpm = np.asarray(bpm, np.float64)
    period = 60.0 * _fps(sr, config) / bpm
    group = np.maximum(_peak_at(acf, 2.0 * period), _peak_at(acf, 3.0 * period))
    s = (_peak_at(acf, period) + config.comb * group) / (1.0 + config.comb)
    prior = np.exp(-0.5 * (np.log2(bpm / config.start_bpm) / config.std_bpm) ** 2)
    return np.clip(s, 0.0, None) * metre_fit(acf, period, sr, config) * prior


def metre_fit(acf: np.ndarray, period: np.ndarray, sr: int,
              config: BeatConfig = DEFAULT_CONFIG) -> np.ndarray:
    """How well whole numbers of beats explain each window's strongest periodicity.

    A beat level must divide the bar: the strongest repetition in a window (the bar, half a
    bar, two bars or the beat itself) is 1, 2, 3, 4 or 6 beats long. A level that cuts
    across it scores low: in a duple bar of 16 sixteenths whose kick, bass and chords play
    3 + 3 + 2 (a tresillo, common in country, pop and Latin music), 3 sixteenths repeat
    more than the quarter note itself (its neighbouring beats sound different), but no whole
    number of 3-sixteenth beats makes the 8-sixteenth half bar. Without this factor that
    music was tracked at 4/3 of its tempo at 70-130 BPM, as ``librosa.beat.beat_track``
    tracks it (``docs/music.md``, "Metre").

    Parameters
    ----------
    acf : np.ndarray [shape=(n_windows, n_lags)]
        From :func:`local_autocorrelation`.
    period : np.ndarray [shape=(B,)]
        Candidate beat periods, envelope frames.
    sr : int
        Sample rate of the envelope, Hz.
    config : BeatConfig
        ``metre_fit`` (the exponent; 0 turns the factor off).

    Returns
    -------
    np.ndarray [shape=(n_windows, B), float64]
        ``(max over m in {1, 2, 3, 4, 6} of A(m p) / max of A over lags 0.5 s to half a
        window) ** config.metre_fit``, in [0, 1]; 1 where the window has no periodicity.
        ``A`` is the autocorrelation with each lag's value raised to the largest of its
        neighbours (peaks of sharp onsets are one frame wide, and the candidate lags fall
        between frames).
    """
    from scipy.ndimage import maximum_filter1d
    if config.metre_fit == 0:
        return np.ones((acf.shape[0], len(period)))
    wide = maximum_filter1d(acf, size=3, axis=1)
    lo = int(round(_fps(sr, config) * _REPEAT_MIN_SECONDS))
    strongest = np.max(wide[:, lo:max(lo + 1, acf.shape[1] - 2)], axis=1)
    fit = _peak_at(wide, period * _BEATS_PER_REPEAT[0])
    for m in _BEATS_PER_REPEAT[1:]:
        np.maximum(fit, _peak_at(wide, m * period), out=fit)
    ok = strongest > 1e-9
    fit[ok] /= strongest[ok, None]
    fit[~ok] = 1.0
    np.clip(fit, 0.0, 1.0, out=fit)
    return fit ** config.metre_fit


def _viterbi(scores: np.ndarray, bpm: np.ndarray, config: BeatConfig) -> np.ndarray:
    """Most likely tempo index per window: emissions log(score), log2-tempo random walk."""
    n, B = scores.shape
    log_e = np.log(scores + 1e-3)       # the floor keeps a silent window from forcing a jump
    step = config.tempo_drift * np.sqrt(config.tempo_hop)
    d = np.log2(bpm)[:, None] - np.log2(bpm)[None, :]
    trans = np.logaddexp(-0.5 * (d / step) ** 2, np.log(config.tempo_jump))
    delta = log_e[0].copy()
    back = np.zeros((n, B), np.int32)
    rows = np.arange(B)
    for i in range(1, n):
        m = delta[None, :] + trans                       # (to, from)
        back[i] = np.argmax(m, axis=1)
        delta = m[rows, back[i]] + log_e[i]
    path = np.zeros(n, np.int64)
    path[-1] = int(np.argmax(delta))
    for i in range(n - 1, 0, -1):
        path[i - 1] = back[i, path[i]]
    return path


def _path(env_detrended: np.ndarray, sr: int, config: BeatConfig, bpm: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    acf, centres = local_autocorrelation(None, sr, config, detrended=env_detrended)
    s = tempo_scores(acf, bpm, sr, config)
    path = _viterbi(s, bpm, config)
    return centres, path, s[np.arange(len(path)), path]


def tempo_curve(env: np.ndarray, sr: int, config: BeatConfig = DEFAULT_CONFIG) -> TempoCurve:
    """The local tempo path of an onset envelope.

    Parameters
    ----------
    env : np.ndarray [shape=(m,)]
        Onset envelope (:func:`rdkit_dance.audio.onset_envelope`).
    sr : int
        Its sample rate, Hz.
    config : BeatConfig
        Window, comb, prior and path settings.

    Returns
    -------
    TempoCurve
        Tempo (BPM) every ``tempo_hop`` seconds; times are envelope frames over
        ``sr / hop_length`` (add the envelope's first time to get seconds of audio).
    """
    bpm = tempo_grid(config)
    centres, path, score = _path(_detrend(env, _fps(sr, config), config), sr, config, bpm)
    return TempoCurve(times=centres / _fps(sr, config), bpm=bpm[path], score=score)


def beat_clarity(env: np.ndarray, sr: int, config: BeatConfig = DEFAULT_CONFIG,
                 curve: TempoCurve | None = None) -> float:
    """How much more regular the onsets are than the same onsets in random order.

    The mean comb score along the tempo path, over the same for surrogates: the detrended
    envelope cut into 46 ms pieces and shuffled (``config.clarity_surrogates`` of them,
    fixed seed), which keeps every onset and its loudness and destroys any pulse. The path
    is chosen afresh on each surrogate, so chance regularities count on both sides.

    Parameters
    ----------
    env : np.ndarray [shape=(m,)]
        Onset envelope.
    sr : int
        Its sample rate, Hz.
    config : BeatConfig
        Tempo settings and ``clarity_surrogates``.
    curve : TempoCurve, optional
        The envelope's :func:`tempo_curve`, if already computed.

    Returns
    -------
    float
        About 1 for noise (0.25-1.16 measured for white, pink and brown noise of 3-60 s);
        1.35 and up for the real recordings, 8-10 for drum machines (``docs/music.md``).
        0 for an envelope without any change.
    """
    fps = _fps(sr, config)
    e = _detrend(env, fps, config)
    if not np.any(e):
        return 0.0
    bpm = tempo_grid(config)
    observed = float(np.mean(curve.score if curve is not None
                             else _path(e, sr, config, bpm)[2]))
    rng = np.random.default_rng(0)
    n = len(e) // _CHUNK * _CHUNK
    keep = min(len(e), int(_SURROGATE_SECONDS * fps))
    pieces = e[:n].reshape(-1, _CHUNK) if n else e[None, :]
    null = []
    for _ in range(max(1, config.clarity_surrogates)):
        shuffled = np.concatenate([pieces[rng.permutation(len(pieces))].ravel(), e[n:]])
        null.append(float(np.mean(_path(shuffled[:keep], sr, config, bpm)[2])))
    return observed / max(float(np.mean(null)), 1e-9)


def pulse_clarity(env: np.ndarray, period: float) -> float:
    """How regular the onsets are at one fixed period: the autocorrelation of the onset
    envelope, with its moving average over two periods removed, at ``period`` frames (best
    of the three nearest whole lags), divided by its value at lag 0.

    A fixed period suits a steady track; for music whose tempo drifts use
    :func:`beat_clarity`, which follows the tempo.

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
