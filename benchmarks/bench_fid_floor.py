"""What FID_k over 10-s windows charges for, measured on real dances (issue 19's FID_k target;
docs/real-data.md, "What FID_k over 10-s windows measures").

    OMP_NUM_THREADS=2 python benchmarks/bench_fid_floor.py --corpus SALSA \
        --models data/samples/bundle_salsa --music DIR_OF_RECORDINGS [--json FILE]

The target compares generated dances with the real *training* takes, both against the real
held-out takes' windows (FID_k, Bailando's features and normalisation, 10-s windows with a
2.5-s hop, as ``bench_mocap_dances.py``). Here the real training takes themselves go through
what a generated dance goes through, one step at a time, and each row says what that step
alone costs:

* the finishing ``generate`` gives every dance (rigid SMPL-24 bones, the foot cleanup);
* moving at another speed (the takes played 0.9, 0.8, 0.7 times as fast, by resampling);
* losing fast detail (a 4th-order Butterworth low-pass at 6 and 4 Hz, forwards and backwards);
* keeping time with music: each take warped piecewise-linearly so that its beats fall evenly
  (at its own mean beat interval), or on the beats of the k-th recording of ``--music``
  (``music_key_frames``, as ``generate`` finds them), which is what dancing this corpus's
  motion to those recordings asks of any method;
* the tokenizer: the held-out takes' own codes decoded (ids alone, as generated codes were
  before details were looked up; with their own details), finished as ``generate`` does.

Each row: FID_k, its ratio to the real training takes' (the target is <= 1.25) and the mean
world joint speed against the held-out dancers'.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_mocap_dances import motion_speeds, windows  # noqa: E402


def resample(joints: np.ndarray, src_times: np.ndarray) -> np.ndarray:
    """``joints`` (T, 24, 3) read at fractional frames ``src_times`` (linear)."""
    j = np.asarray(joints, np.float64)
    flat = j.reshape(len(j), -1)
    t = np.arange(len(j))
    out = np.stack([np.interp(src_times, t, flat[:, i]) for i in range(flat.shape[1])], -1)
    return out.reshape(len(src_times), *j.shape[1:])


def played_at(joints: np.ndarray, speed: float) -> np.ndarray:
    """The take played ``speed`` times as fast (0.8: every move takes 1.25x as long)."""
    return resample(joints, np.arange(0.0, len(joints) - 1, speed))


def warped(joints: np.ndarray, beats: np.ndarray, onto: np.ndarray) -> np.ndarray:
    """The take time-warped so its k-th beat falls on ``onto[k]`` (as many beats as both
    have; the warp starts at the take's first beat), piecewise linear between beats."""
    n = min(len(beats), len(onto))
    src = np.asarray(beats[:n], np.float64)
    dst = np.asarray(onto[:n], np.float64) - onto[0] + beats[0]
    frames = np.arange(int(np.ceil(dst[0])), int(dst[-1]) + 1)
    return resample(joints, np.interp(frames, dst, src))


def low_passed(joints: np.ndarray, hz: float, fps: float = 60.0) -> np.ndarray:
    from scipy.signal import butter, filtfilt
    b, a = butter(4, hz / (fps / 2))
    return filtfilt(b, a, np.asarray(joints, np.float64), axis=0)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--corpus", type=Path, required=True)
    ap.add_argument("--models", type=Path, required=True)
    ap.add_argument("--music", type=Path, required=True)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    import torch
    torch.set_num_threads(2)
    from rdkit_dance.bundle import load_bundle
    from rdkit_dance.contact import clean_feet, feet_on_floor
    from rdkit_dance.datasets import prepare_corpus
    from rdkit_dance.metrics import fid, kinetic_features
    from rdkit_dance.pipeline import finish_joints, music_key_frames
    from rdkit_dance.skeleton import rigid_bones
    from rdkit_dance.train.spans import clip_beat_frames

    corpus = prepare_corpus(a.corpus)
    tok = load_bundle(a.models).tokenizer

    def takes(clips):
        out = []
        for c in clips:
            d = c.load_dance(fps=60)
            out.append((d.joints.astype(np.float64), clip_beat_frames(c, d, 60)))
        return out
    train, test = takes(corpus.train), takes(corpus.test)
    songs = sorted(p for p in a.music.iterdir() if p.suffix in (".ogg", ".wav", ".mp3", ".flac"))
    song_beats = [music_key_frames(s)[2] for s in songs]

    def kw(js):
        return np.stack([kinetic_features(w) for j in js for w in windows(j)])
    k_test = kw([j for j, _ in test])
    world = np.mean([motion_speeds(j)["world"] for j, _ in test])
    rows: dict[str, dict] = {}

    def row(name, js):
        f = fid(kw(js), k_test)
        rows[name] = {"FID_k_windows": round(f, 1),
                      "speed_ratio": round(float(np.mean([motion_speeds(j)["world"]
                                                          for j in js]) / world), 3)}

    tr = [j for j, _ in train]
    row("training takes as recorded (the reference)", tr)
    row("... rigid SMPL-24 bones", [rigid_bones(j) for j in tr])
    row("... the foot cleanup (feet on the floor, planted feet locked)",
        [clean_feet(feet_on_floor(j)) for j in tr])
    row("... both (finish_joints, as generate)", [finish_joints(j) for j in tr])
    for s in (0.9, 0.8, 0.7):
        row(f"... played at {s} of their speed", [played_at(j, s) for j in tr])
    for hz in (6, 4):
        row(f"... low-passed at {hz} Hz", [low_passed(j, hz) for j in tr])
    row("... warped to even beats (their own mean interval)",
        [warped(j, b, np.linspace(b[0], b[-1], len(b))) for j, b in train])
    row("... warped onto the recordings' beats (take k on recording k mod n)",
        [warped(j, b, song_beats[k % len(song_beats)]) for k, (j, b) in enumerate(train)])
    row("... warped onto the recordings' beats, then finish_joints",
        [finish_joints(warped(j, b, song_beats[k % len(song_beats)]))
         for k, (j, b) in enumerate(train)])
    ids, own = [], []
    for j, _ in test:
        t, b, d = tok.encode(j, details=True)
        ids.append(finish_joints(tok.decode_chunked(t, b, np.zeros(3), len(j),
                                                    detail_codes=d[:, :0])))
        own.append(finish_joints(tok.decode_chunked(t, b, np.zeros(3), len(j), detail_codes=d)))
    row("held-out takes' own codes decoded: ids alone, then finish_joints", ids)
    row("held-out takes' own codes decoded: ids and their details, then finish_joints", own)
    ref = rows["training takes as recorded (the reference)"]["FID_k_windows"]
    for r in rows.values():
        r["ratio"] = round(r["FID_k_windows"] / ref, 2)
    out = {"corpus": str(a.corpus), "models": str(a.models), "music": [s.name for s in songs],
           "windows": {"test": len(k_test)}, "rows": rows}
    print("| real dances, and what is done to them | FID_k 10 s | / reference | speed |")
    print("|---|---|---|---|")
    for name, r in rows.items():
        print(f"| {name} | {r['FID_k_windows']} | {r['ratio']}x | {r['speed_ratio']} |")
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
