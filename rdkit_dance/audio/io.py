"""Reading audio: any file, any channel count, any sample rate, streamed in blocks.

- :func:`load_audio` reads wav, flac, ogg and mp3 (and whatever else libsndfile reads)
  with soundfile; files it cannot open go through the ``ffmpeg`` binary that
  ``imageio-ffmpeg`` ships (m4a, aac, wma, ...). Stereo is averaged to mono and any sample
  rate is resampled (soxr, high quality).
- :func:`stream_audio` yields the same samples block by block, so an hour of music is never
  in memory whole (:func:`rdkit_dance.audio.load_music` uses it).
- :func:`resample` resamples an array with the same filter.

Bad files raise :class:`AudioError` naming the file: missing, a folder, 0 bytes, 0 samples,
not audio, corrupt. Not here: onsets, tempo and beats (:mod:`rdkit_dance.audio.onset`,
:mod:`rdkit_dance.audio.beats`). soundfile and soxr are imported inside the functions.
"""
from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import AudioError

__all__ = ["AudioError", "load_audio", "stream_audio", "resample", "check_audio_file",
           "ffmpeg_exe", "BLOCK_SECONDS"]

#: Seconds of audio read from a file at a time.
BLOCK_SECONDS = 30.0


def check_audio_file(path: Path) -> None:
    """Raise :class:`AudioError` naming ``path`` if it is missing, a folder or 0 bytes."""
    if not path.exists():
        raise AudioError(f"{path}: no such file")
    if path.is_dir():
        raise AudioError(f"{path}: is a folder, not an audio file")
    if path.stat().st_size == 0:
        raise AudioError(f"{path}: empty file (0 bytes)")


def ffmpeg_exe() -> str | None:
    """The ``ffmpeg`` binary: the one on ``PATH``, else the one ``imageio-ffmpeg`` ships; ``None``
    if neither is there."""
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
        exe = ffmpeg_exe()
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


def _open(path: str | Path, sr: int | None, mono: bool, max_duration: float | None,
          block_seconds: float) -> tuple[_Source, Iterator[np.ndarray]]:
    """Open and check ``path``; return it and the generator of :func:`stream_audio`."""
    path = Path(path)
    check_audio_file(path)
    if not block_seconds > 0:
        raise AudioError(f"block_seconds must be positive, got {block_seconds!r}")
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
        for b in src.blocks(max(1, int(block_seconds * src.sr))):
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


def stream_audio(path: str | Path, sr: int | None = 22050, mono: bool = True,
                 max_duration: float | None = None, block_seconds: float = BLOCK_SECONDS
                 ) -> Iterator[np.ndarray]:
    """Read an audio file block by block, never holding it whole.

    The file is opened (and its header checked) at once, so a bad file raises here; the
    samples come as the returned iterator is consumed.

    Parameters
    ----------
    path : str or Path
        Any file :func:`load_audio` reads.
    sr : int or None
        Target sample rate, Hz (streaming soxr resampler); ``None`` keeps the file's own.
    mono : bool
        Average the channels to one.
    max_duration : float, optional
        Stop after this many seconds.
    block_seconds : float
        Length of the blocks read from the file, seconds (the resampler's output blocks
        are about as long).

    Yields
    ------
    np.ndarray [shape=(n, channels), float32]
        Consecutive blocks of samples (``channels`` is 1 when ``mono``).

    Raises
    ------
    AudioError
        If the file is missing, empty, not audio or corrupt (the last two possibly only
        while reading).
    """
    return _open(path, sr, mono, max_duration, block_seconds)[1]


def resample(y: np.ndarray, sr_in: int, sr_out: int) -> np.ndarray:
    """Resample mono samples (soxr, high quality; the same filter as for files).

    Parameters
    ----------
    y : np.ndarray [shape=(n,), float32]
        Mono samples at ``sr_in`` Hz.
    sr_in, sr_out : int
        Sample rates, Hz.

    Returns
    -------
    np.ndarray [shape=(about n * sr_out / sr_in,), float32]
    """
    y = np.asarray(y, np.float32)
    if sr_in == sr_out:
        return y
    rs = _Resampler(sr_in, sr_out, 1)
    return np.concatenate([rs(y[:, None]), rs(np.zeros((0, 1), np.float32), last=True)])[:, 0]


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
    check_audio_file(path)
    src, blocks = _open(path, None if sr is None else int(sr), mono, max_duration,
                        BLOCK_SECONDS)
    target = src.sr if sr is None else int(sr)
    parts = list(blocks)
    y = np.concatenate(parts, axis=0) if parts else np.zeros((0, 1), np.float32)
    if len(y) == 0:
        raise AudioError(f"{path}: audio file is empty (0 samples)")
    if not np.all(np.isfinite(y)):
        raise AudioError(f"{path}: corrupt audio (NaN or inf samples)")
    return (y[:, 0].copy() if mono else np.ascontiguousarray(y.T)), target
