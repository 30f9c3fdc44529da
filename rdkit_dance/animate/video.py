"""Dance videos: animated GIF and H.264 MP4 with the music muxed in.

Frames come from one :class:`~rdkit_dance.animate.scene.DanceScene` on the calling thread and
go to the ffmpeg binary that ships with ``imageio-ffmpeg``; the music is muxed in with the
same binary (the dance file format's promise, docs/animation.md: "MP4 with the music muxed
in"). Outputs are written to a temporary file and renamed, so an error never leaves a
half-written file. :func:`frame_indices` says which dance frame each video frame shows;
:func:`probe_streams` lists a media file's streams; :func:`check_music` refuses a file with
no audio before any rendering starts.

The player that plays a dance in a notebook is :mod:`.player`.
"""
from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Sequence

import numpy as np

from ..motion import Dance
from .render import as_dance, atomic_path, check_fps, check_size
from .scene import DanceScene

__all__ = ["frame_indices", "write_gif", "write_mp4", "probe_streams", "check_music",
           "ffmpeg_exe"]


def frame_indices(n_frames: int, fps_in: float, fps_out: float) -> np.ndarray:
    """Dance frame shown at each output frame k: the one nearest to time k / fps_out.

    ``n_frames`` dance frames at ``fps_in`` give ``round(n_frames * fps_out / fps_in)`` output
    frames (at least one); e.g. 60 -> 30 fps takes every second frame.
    """
    n_out = max(1, int(round(n_frames * fps_out / fps_in)))
    return np.clip(np.floor(np.arange(n_out) * fps_in / fps_out + 0.5).astype(int), 0,
                   n_frames - 1)



def _progress(it, total: int, enabled: bool, desc: str):
    if not enabled:
        return it
    from tqdm.auto import tqdm

    return tqdm(it, total=total, desc=desc, unit="frame", mininterval=1.0)


def write_gif(dance: Dance | np.ndarray, path: str | Path, size: Sequence[int] = (480, 360),
              fps: float = 15.0, every: int | None = None,
              view: str | tuple[float, float] = "three_quarter", follow: bool | None = None,
              trail: bool = True, shadow: bool = True, anti_aliasing: bool = False,
              progress: bool = False) -> Path:
    """Write the dance as a looping animated GIF.

    Parameters
    ----------
    dance : Dance or np.ndarray [shape=(T, 24, 3)]
    path : str or Path
        Output ``.gif``; written to a temporary file and renamed, so an error leaves nothing.
    size : (width, height)
        Pixels.
    fps : float
        GIF frame rate (browsers round frame delays to 10 ms).
    every : int, optional
        Show every ``every``-th dance frame; then the GIF plays at ``dance.fps / every``
        and ``fps`` is ignored. Default: derived from ``fps``.
    view, follow, trail, shadow, anti_aliasing
        As in :class:`DanceScene`.
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    Path
        ``path``. The GIF has ``len(range(0, T, every))`` frames when ``every`` is given.
    """
    from PIL import Image

    d = as_dance(dance)
    if every is not None:
        if int(every) != every or every < 1:
            raise ValueError(f"every must be a positive integer, got {every!r}")
        idx = np.arange(0, d.n_frames, int(every))
        fps = d.fps / int(every)
    else:
        fps = check_fps(fps)
        idx = frame_indices(d.n_frames, d.fps, fps)
    size = check_size(size)
    path = Path(path)
    frames: list[Image.Image] = []
    palette = None
    with DanceScene(d, size=size, view=view, follow=follow, trail=trail,
                    shadow=shadow, anti_aliasing=anti_aliasing) as scene:
        for i in _progress(idx, len(idx), progress, "gif"):
            im = Image.fromarray(scene.render(int(i)))
            # One palette (from the first frame) for all frames: no colour flicker, and 1 byte
            # per pixel in memory. The scene's colours are fixed, so it covers later frames.
            if palette is None:
                palette = im.quantize(colors=255, method=Image.Quantize.MEDIANCUT)
            frames.append(im.quantize(palette=palette, dither=Image.Dither.NONE))
    with atomic_path(path) as tmp:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:],
                       duration=max(10, int(round(1000.0 / fps))), loop=0, optimize=False)
    return path


def ffmpeg_exe() -> str:
    """Path of the ffmpeg binary bundled with imageio-ffmpeg (what every writer here runs)."""
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


def probe_streams(path: str | Path) -> dict[str, list[str]]:
    """Streams of a media file as ffmpeg lists them: ``{"video": [...], "audio": [...]}``.

    Uses the ffmpeg bundled with imageio-ffmpeg (``ffmpeg -i FILE`` prints the streams).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    res = subprocess.run([ffmpeg_exe(), "-hide_banner", "-i", str(path)], capture_output=True,
                         text=True, errors="replace")
    out: dict[str, list[str]] = {"video": [], "audio": []}
    for line in res.stderr.splitlines():
        line = line.strip()
        if line.startswith("Stream #"):
            for kind in ("Video", "Audio"):
                if f": {kind}:" in line:
                    out[kind.lower()].append(line)
    return out


def check_music(music: str | Path) -> Path:
    """``music`` as a Path if ffmpeg finds an audio stream in it.

    Raises ``FileNotFoundError`` (no such file) or ``ValueError`` (no audio stream), naming
    the file.
    """
    music = Path(music)
    if not music.is_file():
        raise FileNotFoundError(f"music {music}: no such file")
    if not probe_streams(music)["audio"]:
        raise ValueError(f"music {music}: ffmpeg finds no audio stream in it (corrupt or not "
                         f"an audio file?)")
    return music


def write_mp4(dance: Dance | np.ndarray, path: str | Path, music: str | Path | None = None,
              size: Sequence[int] = (640, 480), fps: float = 30.0,
              view: str | tuple[float, float] = "three_quarter", follow: bool | None = None,
              trail: bool = True, shadow: bool = True, anti_aliasing: bool = False,
              quality: float = 7.0, progress: bool = False) -> Path:
    """Write the dance as an H.264 MP4, with the music muxed in if given.

    Frames are rendered off-screen with one plotter and piped to the ffmpeg binary bundled
    with imageio-ffmpeg; the music is then muxed with the same binary: AAC, starting at the
    dance's frame 0 (offset 0) and cut at the dance's end. Output goes to a temporary file
    renamed on success, so an error leaves no half-written video.

    Parameters
    ----------
    dance : Dance or np.ndarray [shape=(T, 24, 3)]
    path : str or Path
        Output ``.mp4``.
    music : str or Path, optional
        Any audio file ffmpeg reads (wav, mp3, ogg, flac ...). Checked before rendering.
    size : (width, height)
        Pixels; rounded to the nearest multiples of 16 (H.264 macroblocks; players and
        ``yuv420p`` need even sizes), so (650, 490) gives (656, 496).
    fps : float
        Video frame rate; dance frames are picked nearest in time (60 fps -> 30 fps takes
        every second frame).
    view, follow, trail, shadow, anti_aliasing
        As in :class:`DanceScene`.
    quality : float
        1-10 (imageio-ffmpeg's scale; 7 = x264 CRF 15).
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    MotionError
        NaN/inf or wrong-shaped joints (not 24 joints).
    FileNotFoundError, ValueError
        Missing or unreadable music, bad size or fps, output folder missing.
    RenderingUnavailable
        No off-screen OpenGL.
    """
    import imageio_ffmpeg

    d = as_dance(dance)
    fps = check_fps(fps)
    size = check_size(size, multiple=16)
    music_path = check_music(music) if music is not None else None
    if not 1 <= float(quality) <= 10:
        raise ValueError(f"quality must be between 1 and 10, got {quality}")
    path = Path(path)
    idx = frame_indices(d.n_frames, d.fps, fps)
    duration = len(idx) / fps
    with atomic_path(path) as tmp, DanceScene(d, size=size, view=view, follow=follow,
                                                trail=trail, shadow=shadow,
                                                anti_aliasing=anti_aliasing) as scene:
        video = tmp if music_path is None else tmp.with_name(tmp.stem + ".video.mp4")
        try:
            writer = imageio_ffmpeg.write_frames(
                str(video), size, fps=fps, quality=float(quality), macro_block_size=16,
                codec="libx264", pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
                ffmpeg_log_level="error",
                output_params=["-preset", "veryfast", "-movflags", "+faststart", "-f", "mp4"])
            writer.send(None)
            try:
                for i in _progress(idx, len(idx), progress, "mp4"):
                    writer.send(scene.render(int(i)))
            finally:
                writer.close()
            if music_path is not None:
                _mux(video, music_path, tmp, duration)
        finally:
            if video != tmp and video.exists():
                video.unlink()
    return path


def _mux(video: Path, music: Path, out: Path, duration: float) -> None:
    """Copy the video stream and add the music as AAC, cut to ``duration`` seconds."""
    cmd = [ffmpeg_exe(), "-y", "-v", "error", "-i", str(video), "-i", str(music),
           "-map", "0:v:0", "-map", "1:a:0", "-c:v", "copy", "-c:a", "aac", "-b:a", "160k",
           "-t", f"{duration:.6f}", "-movflags", "+faststart", "-f", "mp4", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, errors="replace")
    if res.returncode != 0:
        tail = " | ".join(res.stderr.strip().splitlines()[-3:])
        raise ValueError(f"muxing music {music} into the video failed: {tail}")

