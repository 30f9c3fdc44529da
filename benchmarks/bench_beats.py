"""Beat tracking on the procedural music: F-measure and timing error across styles and tempos.

For every style of :data:`rdkit_dance.synth_music.STYLES` and every tempo (default 80, 90,
..., 160 BPM) a track is rendered with known beats, :func:`rdkit_dance.audio.beat_track`
finds beats in it, and :func:`rdkit_dance.audio.beat_f_measure` scores them: F-measure
with a +-70 ms window after skipping the first 5 s (as mir_eval does), and the median
absolute error of matched beats. Targets (issue 2): F >= 0.95 and median error <= 25 ms.

``--long MINUTES`` instead writes an hour-long (or any length) synthetic file to a temporary
folder and measures what :func:`rdkit_dance.audio.load_music` costs on it: seconds and
peak resident memory of a fresh process.

Usage::

    python benchmarks/bench_beats.py                      # 4 styles x 9 tempos, 30 s each
    python benchmarks/bench_beats.py --hop 512 --n-fft 2048   # librosa-like settings
    python benchmarks/bench_beats.py --long 60            # hour-long file: time and memory
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rdkit_dance.audio import BeatConfig, beat_f_measure, beat_track  # noqa: E402
from rdkit_dance.synth_music import STYLES, synth_music  # noqa: E402


def _librosa_default(y: np.ndarray, sr: int) -> tuple[float, np.ndarray]:
    """librosa.beat.beat_track with all its defaults (hop 512, its own onset envelope)."""
    import librosa
    tempo, beats = librosa.beat.beat_track(y=y, sr=sr, units="time")
    return float(np.atleast_1d(tempo)[0]), beats


def run_grid(cases: list[tuple[str, float, int]], duration: float, cfg: BeatConfig,
             window: float, skip: float, librosa_default: bool = False) -> list[dict]:
    rows = []
    for style, tempo, seed in cases:
        tr = synth_music(style, tempo, duration=duration, seed=seed)
        t0 = time.perf_counter()
        if librosa_default:
            est_tempo, beats = _librosa_default(tr.y, tr.sr)
        else:
            est_tempo, beats = beat_track(tr.y, tr.sr, config=cfg, name=style)
        dt = time.perf_counter() - t0
        sc = beat_f_measure(tr.beat_times, beats, window=window, skip=skip)
        rows.append(dict(style=style, tempo=tempo, seed=seed, est_tempo=est_tempo,
                         f=sc.f_measure, median_ms=1000 * sc.median_error,
                         matched=sc.n_matched, ref=sc.n_reference,
                         est=sc.n_estimated, seconds=dt))
    return rows


def print_grid(rows: list[dict], cfg: BeatConfig | str) -> dict:
    print(f"config: {cfg}")
    print(f"{'style':9s} {'tempo':>6s} {'seed':>4s} {'found':>7s} {'F':>6s} "
          f"{'median ms':>9s} {'matched':>11s}")
    for r in rows:
        print(f"{r['style']:9s} {r['tempo']:6.1f} {r['seed']:4d} {r['est_tempo']:7.1f} "
              f"{r['f']:6.3f} {r['median_ms']:9.1f} {r['matched']:4d}/{r['ref']:<3d}"
              f"({r['est']})")
    f = np.array([r["f"] for r in rows])
    med = np.array([r["median_ms"] for r in rows])
    tempo_err = np.array([abs(r["est_tempo"] / r["tempo"] - 1) for r in rows])
    summary = dict(tracks=len(rows), mean_f=float(f.mean()), min_f=float(f.min()),
                   share_f_ge_095=float((f >= 0.95).mean()),
                   median_error_ms=float(np.nanmedian(med)),
                   worst_median_error_ms=float(np.nanmax(med)),
                   tempo_within_5pct=float((tempo_err <= 0.05).mean()),
                   seconds_per_track=float(np.mean([r["seconds"] for r in rows])))
    print()
    print("per style:  mean F   min F   median ms")
    for style in dict.fromkeys(r["style"] for r in rows):
        sub = [r for r in rows if r["style"] == style]
        print(f"  {style:9s} {np.mean([r['f'] for r in sub]):6.3f}  "
              f"{np.min([r['f'] for r in sub]):6.3f}  "
              f"{np.nanmedian([r['median_ms'] for r in sub]):8.1f}")
    print()
    print(f"summary: {summary['tracks']} tracks, mean F {summary['mean_f']:.3f}, min F "
          f"{summary['min_f']:.3f}, F>=0.95 on {100 * summary['share_f_ge_095']:.0f} %, "
          f"median error {summary['median_error_ms']:.1f} ms (worst track "
          f"{summary['worst_median_error_ms']:.1f} ms), tempo within 5 % on "
          f"{100 * summary['tempo_within_5pct']:.0f} %, "
          f"{summary['seconds_per_track']:.2f} s per track")
    ok = summary["min_f"] >= 0.95 and summary["worst_median_error_ms"] <= 25.0
    print("targets (every track F >= 0.95 and median error <= 25 ms):",
          "met" if ok else "NOT met")
    return summary


_CHILD = r"""
import json, sys, time
def peak_mb():
    # VmHWM: this process's own peak resident memory. ru_maxrss would carry over the peak of
    # the parent that started us (Linux keeps it across fork and exec).
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
import numpy as np
t0 = time.perf_counter()
from rdkit_dance.audio import load_music
m = load_music(sys.argv[1], keep_audio=float(sys.argv[2]))
dt = time.perf_counter() - t0
np.save(sys.argv[3], m.beat_times)
rss = peak_mb()
print(json.dumps(dict(seconds=dt, peak_rss_mb=rss,
                      duration=m.duration, beats=m.n_beats, tempo=m.tempo,
                      kept_audio=m.y is not None, onset_values=len(m.onset_env))))
"""


def run_long(minutes: float, suffix: str, keep_audio: float, folder: str | None) -> dict:
    """Write ``minutes`` of music part by part (4-minute parts cycling through the styles
    and tempos 100-149 BPM, never all in memory), time a fresh process loading it, and
    score its beats against the true ones."""
    import soundfile as sf
    folder = Path(folder or tempfile.mkdtemp(prefix="rd_long_"))
    path = folder / f"long_{minutes:g}min{suffix}"
    sr = 22050
    ref_path = path.with_suffix(".beats.json")
    if not path.exists() or not ref_path.exists():
        # One 4-minute track per style in turn, at different tempos, written in sequence.
        fmt = {".wav": ("WAV", "PCM_16"), ".flac": ("FLAC", "PCM_16"),
               ".ogg": ("OGG", "VORBIS"), ".mp3": ("MP3", "MPEG_LAYER_III")}[suffix]
        t0 = time.perf_counter()
        ref, offset = [], 0.0
        with sf.SoundFile(str(path), "w", sr, 1, format=fmt[0], subtype=fmt[1]) as f:
            left, i = minutes * 60.0, 0
            styles = list(STYLES)
            while left > 0:
                # Whole beats per part, so the beat grid runs on across the joins.
                tempo = 100 + 7 * (i % 8)
                n_beats = max(1, int(min(240.0, left) * tempo / 60))
                tr = synth_music(styles[i % len(styles)], tempo, n_beats=n_beats, seed=i)
                f.write(tr.y)
                ref.append(tr.beat_times + offset)
                offset += len(tr.y) / sr
                left -= len(tr.y) / sr
                i += 1
        ref_path.write_text(json.dumps(np.concatenate(ref).round(6).tolist()))
        print(f"wrote {path} ({path.stat().st_size / 1e6:.0f} MB) in "
              f"{time.perf_counter() - t0:.0f} s")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    est_path = folder / "estimated_beats.npy"
    out = subprocess.run([sys.executable, "-c", _CHILD, str(path), str(keep_audio),
                          str(est_path)], capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise SystemExit(out.stderr)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    sc = beat_f_measure(np.array(json.loads(ref_path.read_text())), np.load(est_path))
    res.update(file=str(path), minutes=minutes, f=sc.f_measure,
               median_error_ms=1000 * sc.median_error)
    print(f"load_music on {minutes:g} min {suffix}: {res['seconds']:.1f} s, peak RSS "
          f"{res['peak_rss_mb']:.0f} MB, {res['beats']} beats, tempo {res['tempo']:.1f}, "
          f"audio kept: {res['kept_audio']}, onset values: {res['onset_values']}, "
          f"F {res['f']:.3f}, median error {res['median_error_ms']:.1f} ms")
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--styles", nargs="*", default=list(STYLES))
    ap.add_argument("--tempos", nargs="*", type=float,
                    default=[80, 90, 100, 110, 120, 130, 140, 150, 160])
    ap.add_argument("--duration", type=float, default=30.0, help="seconds per track")
    ap.add_argument("--seeds", nargs="*", type=int, default=[0])
    ap.add_argument("--random", type=int, default=None, metavar="N",
                    help="instead of the grid: N random (style, tempo in 80-160, seed) cases")
    ap.add_argument("--librosa-default", action="store_true",
                    help="score librosa.beat.beat_track with its defaults instead")
    ap.add_argument("--window", type=float, default=0.07, help="F-measure window, s")
    ap.add_argument("--skip", type=float, default=5.0, help="seconds skipped at the start")
    ap.add_argument("--hop", type=int, default=None)
    ap.add_argument("--n-fft", type=int, default=None)
    ap.add_argument("--start-bpm", type=float, default=None)
    ap.add_argument("--tempo-range", nargs=2, type=float, default=None)
    ap.add_argument("--long", type=float, default=None, metavar="MINUTES",
                    help="instead: time and memory of load_music on a file this long")
    ap.add_argument("--suffix", default=".flac", help="file type for --long")
    ap.add_argument("--keep-audio", type=float, default=600.0, help="load_music keep_audio")
    ap.add_argument("--folder", default=None, help="where --long writes its file")
    ap.add_argument("--json", default=None, help="also write the results here")
    args = ap.parse_args(argv)
    if args.long:
        res = run_long(args.long, args.suffix, args.keep_audio, args.folder)
    else:
        changes = {k: v for k, v in dict(hop_length=args.hop, n_fft=args.n_fft,
                                         start_bpm=args.start_bpm,
                                         tempo_range=tuple(args.tempo_range)
                                         if args.tempo_range else None).items()
                   if v is not None}
        cfg = BeatConfig(**changes)
        if args.random:
            rng = np.random.default_rng(0)
            cases = [(str(rng.choice(args.styles)), float(np.round(rng.uniform(80, 160), 1)),
                      int(rng.integers(0, 10_000))) for _ in range(args.random)]
        else:
            cases = [(s, t, seed) for s in args.styles for t in args.tempos for seed in args.seeds]
        rows = run_grid(cases, args.duration, cfg, args.window, args.skip,
                        args.librosa_default)
        label = "librosa.beat.beat_track defaults" if args.librosa_default else cfg
        res = dict(summary=print_grid(rows, label), rows=rows)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
