"""What a tokenizer's detail codes do to the motion: held-out takes and generated dances
decoded with and without details, as FID_k over 10-s windows (docs/real-data.md, "Detail
codes").

    OMP_NUM_THREADS=1 python benchmarks/bench_detail_decoding.py --corpus SALSA \
        --models data/samples/bundle_salsa --music DIR_OF_RECORDINGS --seeds 0 1 2 3 4 5

For the corpus's held-out (test) takes: their ids decoded alone, with their own details (the
tokenizer's whole reconstruction) and with the details the tokenizer looks up for their ids
(``Tokenizer.lookup_details``; a bundle without a detail table gets one here, in memory,
from the corpus's training takes, as ``detail_lookup`` would have made it), each as MPJPE and FID_k over 10-s windows (hop 2.5 s) against
the held-out takes' windows, next to the real training takes' windows against the same. Then
one dance per held-out take and seed (``generate``, the k-th recording of ``--music`` cut to
the take's length, as bench_mocap_dances.py), decoded from its ids alone and with looked-up
details. Every decoding is finished as ``generate`` finishes its dances (rigid bones and the
foot cleanup, ``finish_joints``).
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


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--corpus", type=Path, required=True)
    ap.add_argument("--models", type=Path, required=True)
    ap.add_argument("--music", type=Path, required=True)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    import torch
    torch.set_num_threads(1)
    from bench_mocap_dances import windows
    from rdkit_dance.bundle import load_bundle
    from rdkit_dance.datasets import prepare_corpus
    from rdkit_dance.metrics import fid, ground_stats, kinetic_features
    from rdkit_dance.pipeline import finish_joints, generate

    bundle = load_bundle(a.models)
    tok = bundle.tokenizer
    if not tok.detail_layers:
        raise SystemExit(f"{a.models}: its tokenizer has no detail codes")
    corpus = prepare_corpus(a.corpus)
    train = [c.load_dance(fps=60).joints for c in corpus.train]
    test = [c.load_dance(fps=60).joints for c in corpus.test]
    kw = lambda js: np.stack([kinetic_features(w) for j in js for w in windows(j)])  # noqa: E731
    k_test = kw(test)
    def foot(js) -> float:   # contact-foot speed, m/s (bench_mocap_dances.py's figure)
        return float(np.mean([ground_stats(j)["contact_speed"] for j in js]))
    out: dict = {"models": str(a.models), "detail_source": tok.detail_source,
                 "FID_k_windows_real_train": fid(kw(train), k_test),
                 "contact_speed_real_test": foot(test)}

    def finished(top, bottom, n, detail):   # as generate decodes and finishes its codes
        return finish_joints(tok.decode_chunked(top, bottom, np.zeros(3), n,
                                                detail_codes=detail))
    out["table"] = "the bundle's" if tok.detail_source == "lookup" else "built here"
    if tok.detail_source != "lookup":   # in memory only: the corpus's training takes' details
        tok.set_detail_table(train)
    ways = {"ids_alone": lambda b, d: d[:, :0], "own_details": lambda b, d: d,
            "looked_up_details": lambda b, d: tok.lookup_details(b)}
    codes = [tok.encode(j, details=True) for j in test]
    for name, pick in ways.items():
        decoded, errs = [], []
        for j, (t, b, d) in zip(test, codes):
            det = pick(b, d)
            r = tok.decode(t, b, start=j[0, 0], n_frames=len(j), detail_codes=det)
            errs.append(np.linalg.norm((r - r[:, :1]) - (j - j[:, :1]), axis=-1)[:, 1:])
            decoded.append(finished(t, b, len(j), det))
        out[f"held_out_{name}"] = {"FID_k_windows": fid(kw(decoded), k_test),
                                   "mpjpe_cm": 100 * float(np.concatenate(errs).mean())}
    songs = sorted(p for p in a.music.iterdir() if p.suffix in (".ogg", ".wav", ".mp3", ".flac"))
    gen: dict = {"ids_alone": {}, "looked_up_details": {}}
    feet: dict = {k: {} for k in gen}
    for s in a.seeds:
        dances = {k: [] for k in gen}
        for k, j in enumerate(test):
            d = generate(songs[k % len(songs)], seed=s, bundle=bundle,
                         max_duration=len(j) / 60.0)
            dances["ids_alone"].append(finished(d.top_codes, d.bottom_codes, d.n_frames,
                                                np.zeros((len(d.bottom_codes), 0), np.int64)))
            # what generate itself decodes with the table (checked against its joints)
            assert np.allclose(finished(d.top_codes, d.bottom_codes, d.n_frames, None),
                               d.joints, atol=1e-5)
            dances["looked_up_details"].append(d.joints)
        for k in gen:
            gen[k][s] = fid(kw(dances[k]), k_test)
            feet[k][s] = foot(dances[k])
    for k, per_seed in gen.items():
        out[f"generated_{k}"] = {"FID_k_windows_per_seed": per_seed,
                                 "FID_k_windows_mean": float(np.mean(list(per_seed.values()))),
                                 "contact_speed_per_seed": feet[k],
                                 "contact_speed_ratio_mean": float(np.mean(list(
                                     feet[k].values()))) / out["contact_speed_real_test"]}
    print(json.dumps(out, indent=1))
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
