"""The table of docs/real-data.md: `tiny` against `mocap` on real salsa and on the procedural
corpus, every row measured on held-out data.

    OMP_NUM_THREADS=2 python benchmarks/bench_real_data.py [--runs salsa:tiny salsa:mocap
        procedural:tiny procedural:mocap] [--bundle RUN=FOLDER ...] [--salsa DIR]
        [--music DIR] [--out DIR] [--json FILE] [--markdown FILE]

* **salsa**: the 28 CMU salsa takes (``--salsa``, default ../shared/data/real/cmu_salsa_bvh)
  through ``rdkit-dance bvh-corpus --genre salsa --group-by '_(\\d+)_' --test-fraction 0.2
  --seed 0``: takes 07, 14 and 15 held out with both partners (6 clips, 103 s), 22 clips
  (356 s) train. No music was recorded: key frames come from the motion's own beats. Each
  held-out take is danced to one of the recordings in ``--music`` (default
  ../shared/data/real/music; sorted, one per take, cut to the take's length).
* **procedural**: ``rdkit-dance synth --clips 24 --seed 1`` (the shipped bundle's corpus,
  16 train / 8 test clips of 24 s); each test clip is danced to its own music.

Per run (corpus:preset): ``train all`` wall time with the load average (the machine is
shared) and an estimate for an idle one; the tokenizer's held-out MPJPE overall and by joint
group (rdkit_dance.train.JOINT_GROUPS); each interpolator's held-out greedy accuracy against
copying the end key, as codes, and the joint-space figures ``interpolator/metrics.json``
holds where the trainer writes them; then one dance per held-out clip (seed 0, the clip's
genre) against the held-out ground truth: Dist_k (rdkit_dance.metrics.evaluate, Bailando's
code), the beat lag (median frames from a beat to the nearest motion beat, > 0 late; the
ground truth against its own key beats), the lower foot's contact speed, and BAS against its
chance level. ``--bundle salsa:mocap=data/samples/bundle_salsa`` evaluates a trained bundle
instead of training one (its manifest's training seconds are reported).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SHARED = ROOT.parent / "shared" / "data" / "real"
#: The salsa split: the group pattern and the split's fraction and seed.
SALSA_SPLIT = dict(genre="salsa", group_by=r"_(\d+)_", test_fraction=0.2, seed=0)
RUNS = ("salsa:tiny", "salsa:mocap", "procedural:tiny", "procedural:mocap")


def salsa_corpus(bvh: Path, out: Path) -> Path:
    from rdkit_dance.datasets import build_bvh_corpus
    if not (out / "corpus.json").is_file():
        build_bvh_corpus(bvh, out, **SALSA_SPLIT)
    return out


def procedural_corpus(out: Path) -> Path:
    from rdkit_dance.synth_corpus import make_corpus
    if not (out / "corpus.json").is_file():
        make_corpus(out, n_clips=24, seed=1, duration=24.0)
    return out


def train(corpus: Path, preset: str, bundle: Path) -> dict:
    """``train all`` (resumes a finished bundle at once); wall seconds and load averages."""
    from rdkit_dance.train import train_all
    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    train_all(corpus, bundle, preset=preset, progress=False)
    # CPU seconds (all threads) depend far less on the other jobs than wall time does.
    return {"wall_s": round(time.perf_counter() - t0, 1),
            "cpu_s": round(time.process_time() - c0, 1),
            "load": [round(load0, 1), round(os.getloadavg()[0], 1)]}


def dances(corpus: Path, bundle: Path, songs: list[Path]) -> dict:
    """One generated dance per held-out clip against the held-out ground truth."""
    from rdkit_dance import generate, load_bundle
    from rdkit_dance.datasets import prepare_corpus
    from rdkit_dance.metrics import beat_lag, evaluate, ground_stats
    c = prepare_corpus(corpus)
    b = load_bundle(bundle)
    gen, gt, gen_rows, gt_rows = [], [], [], []
    for k, clip in enumerate(c.test):
        truth = clip.load_dance()
        music = clip.music or songs[k % len(songs)]
        d = generate(music, genre=clip.genre if clip.genre in b.genres else None, seed=0,
                     bundle=b, max_duration=truth.duration)
        # The clip's beats: its music's (true or tracked) or, without music, its motion's own.
        beats = np.asarray(clip.extra.get("beat_frames") or np.round(
            np.asarray(clip.extra["beat_times"]) * truth.fps), dtype=int)
        truth = truth.replace(beat_frames=beats)
        gen.append(d)
        gt.append(truth)
        gen_rows.append({"contact_speed": ground_stats(d.joints)["contact_speed"],
                         "lag": beat_lag(d.joints, d.beat_frames)})
        gt_rows.append({"contact_speed": ground_stats(truth.joints)["contact_speed"],
                        "lag": beat_lag(truth.joints, beats)})
    m = evaluate(gen, gt)
    mean = {name: {key: float(np.nanmedian([r[key] for r in rows])) if key == "lag" else
                   float(np.nanmean([r[key] for r in rows])) for key in rows[0]}
            for name, rows in (("generated", gen_rows), ("data", gt_rows))}
    return {"n": len(gen), "Dist_k": m["Dist_k"], "Dist_k_data": m["gt"]["Dist_k"],
            "FID_k": m["FID_k"], "BAS": m["BAS"], "BAS_chance": m["BAS_chance"],
            "BAS_data": m["gt"].get("BAS"), **{f"{k}_{n}": v for n, r in mean.items()
                                                for k, v in r.items()}}


def figures(bundle: Path, corpus: Path) -> dict:
    """The held-out figures the bundle's manifest stores (the tokenizer's by joint group and
    on the training clips measured here for a bundle made before they were stored)."""
    man = json.loads((bundle / "manifest.json").read_text())
    tok = dict(man["metrics"]["tokenizer"])
    if "mpjpe_by_group_m" not in tok:
        from rdkit_dance.datasets import load_corpus
        from rdkit_dance.train import evaluate_tokenizer
        from rdkit_dance.vqvae import Tokenizer
        c, t = load_corpus(corpus), Tokenizer.load(bundle / "tokenizer")
        tok.update(evaluate_tokenizer(t, c.test))
        tok["train_mpjpe_m"] = evaluate_tokenizer(t, c.train)["mpjpe_m"]
    out = {"training_seconds": man["training_seconds"], "preset": man["preset"],
           "mpjpe_cm": 100 * tok["mpjpe_m"],
           "groups_cm": {g: 100 * v for g, v in tok.get("mpjpe_by_group_m", {}).items()},
           "train_mpjpe_cm": 100 * tok["train_mpjpe_m"] if "train_mpjpe_m" in tok else None,
           "tokenizer_steps": tok.get("steps")}
    for lv in ("top", "bottom"):
        m = man["metrics"]["interpolator"].get(lv, {})
        row = {"greedy": m.get("greedy", {}).get("interior"),
               "copy": m.get("copy_endpoint", {}).get("interior"),
               "n_codes": m.get("n_interior_codes")}
        out[lv] = row
    # The held-out spans decoded to joints: the interpolators, copying the key motion, linear
    # interpolation of the key poses, and the tokenizer's own reconstruction (a floor).
    joints = man["metrics"]["interpolator"].get("joints") or {}
    out["joints"] = {k: v for k, v in joints.items() if isinstance(v, dict)}
    return out


#: The tokenizer ablation of docs/real-data.md ("How the mocap preset was chosen"): name ->
#: (preset, TokenizerConfig overrides), each trained with seed 0 on the corpus's train split
#: and scored on its held-out clips (``--ablation NAME ...``).
ABLATIONS: dict[str, tuple[str, dict]] = {
    "tiny": ("tiny", {}),
    "tiny+augment,4800,val": ("tiny", {"augment": True, "steps_top": 1600, "steps_bottom": 3200,
                                       "val_fraction": 0.1, "val_every": 300}),
    "C128,K1024": ("tiny", {"channels": 128, "k_top": 128, "k_bottom": 1024}),
    "C128,K1024+augment": ("tiny", {"channels": 128, "k_top": 128, "k_bottom": 1024,
                                    "augment": True}),
    "mocap": ("mocap", {}),
    "mocap+val": ("mocap", {"val_fraction": 0.1, "val_every": 200, "patience": 3}),
    "mocap+val,1500": ("mocap", {"val_fraction": 0.1, "val_every": 200, "patience": 3,
                                 "min_steps": 1500}),
    "mocap+val,1500,C128": ("mocap", {"val_fraction": 0.1, "val_every": 200, "patience": 3,
                                      "min_steps": 1500, "channels": 128}),
    # Product quantisation of the bottom level (TokenizerConfig.bottom_groups; one combined
    # id per slot, so the interpolators and the graph see k_bottom ids as before).
    "mocap,PQ2x32": ("mocap", {"bottom_groups": 2}),
    "mocap,PQ2x64": ("mocap", {"bottom_groups": 2, "k_bottom": 4096}),
    "mocap,PQ4x8": ("mocap", {"bottom_groups": 4, "k_bottom": 4096}),
    "mocap,4800": ("mocap", {"min_steps": 4800}),
    "mocap,PQ2x64,4800": ("mocap", {"bottom_groups": 2, "k_bottom": 4096, "min_steps": 4800}),
    # Residual quantisation (group_mode "residual"): each codebook codes what the ones before left.
    "mocap,RVQ2x64": ("mocap", {"bottom_groups": 2, "k_bottom": 4096, "group_mode": "residual"}),
    "mocap,RVQ2x32": ("mocap", {"bottom_groups": 2, "group_mode": "residual"}),
    # 16 bits a slot (65,536 ids: more than an interpolator can learn here; do bits help?)
    "mocap,RVQ4x16": ("mocap", {"bottom_groups": 4, "k_bottom": 65536, "group_mode": "residual"}),
    # Stage 2 also trains E1 (frozen after stage 1 otherwise: what E1 dropped for the top
    # codes alone, the bottom codes cannot get back)
    "mocap,E1 in stage 2": ("mocap", {"stage2_encoder": True}),
    # Factorised codes: quantise a narrow projection (ViT-VQGAN's low-dimensional lookup)
    "mocap,code_dim16": ("mocap", {"code_dim": 16}),
    # One level (the bottom codebook trains with E1; diagnostic: no top codes for the graph)
    "mocap,1level": ("mocap", {"levels": 1}),
    # Mirroring alone (augment_turn 0), and with small turns: more poses, the facing kept.
    "mocap+mirror": ("mocap", {"augment": True, "augment_turn": 0.0}),
    "mocap+mirror,turn30": ("mocap", {"augment": True, "augment_turn": 30.0}),
    # Detail codes (TokenizerConfig.detail_layers): L residual codes under every bottom code,
    # the id unchanged; "mocap" has 4 of 1,024 since 2026-12-24 (the rows before it: none).
    "mocap,details4": ("mocap", {}),
    "mocap,details1": ("mocap", {"detail_layers": 1}),
    "mocap,details2": ("mocap", {"detail_layers": 2}),
    "mocap,details3": ("mocap", {"detail_layers": 3}),
    "mocap,details5": ("mocap", {"detail_layers": 5}),
    "mocap,details3,K256": ("mocap", {"detail_layers": 3, "k_detail": 256}),
    "mocap,details3,dropout0.2": ("mocap", {"detail_layers": 3, "detail_dropout": 0.2}),
    "mocap,predictor": ("mocap", {"detail_steps": 800, "detail_lookup": False}),
}
#: The rows above that keep the mocap preset's details; every other "mocap" row was measured
#: before the preset had them and trains without (detail_layers 0), as it did then.
DETAIL_ROWS = {n for n in ABLATIONS if n.startswith(("mocap,details", "mocap,predictor"))}


def no_quantiser(corpus: Path, out: Path) -> dict:
    """The ``mocap`` tokenizer's network and recipe with both quantisers replaced by the
    identity (a plain conv autoencoder, seed 0): the held-out error its encoders and
    decoders reach when the codes lose nothing, the floor no codebook can go below."""
    import torch
    from torch import nn

    from rdkit_dance.datasets import load_corpus
    from rdkit_dance.skeleton import TOP_RATE
    from rdkit_dance.train import fit, tokenizer_stages, validation_mpjpe
    from rdkit_dance.vqvae import TokenizerConfig

    class Identity(nn.Module):
        frozen = False

        def forward(self, z):
            return z, torch.zeros(z.shape[:-1], dtype=torch.long), torch.zeros(())

    cfg = TokenizerConfig.preset("mocap", detail_layers=0)   # as measured: no details
    c = load_corpus(corpus)
    model, stages = tokenizer_stages(cfg, c.train, 0)
    model.vq_top, model.vq_bottom = Identity(), Identity()
    res = fit(model, stages, out, kind="autoencoder", config=cfg, seed=0, resume=False,
              progress=False)
    model.eval()

    def mpjpe_cm(clips) -> float:  # validation_mpjpe: the loss's own root-relative MPJPE
        segments = []
        for clip in clips:
            rel, vel, _ = clip.load_dance(fps=cfg.fps).root_relative()
            n = len(rel) // TOP_RATE * TOP_RATE
            segments.append((torch.as_tensor(rel[:n].reshape(n, -1), dtype=torch.float32),
                             torch.as_tensor(vel[:n], dtype=torch.float32)))
        with torch.no_grad():
            return 100 * validation_mpjpe(model, segments, "bottom")

    return {"mpjpe_cm": mpjpe_cm(c.test), "train_mpjpe_cm": mpjpe_cm(c.train),
            "groups_cm": {}, "steps": res.step, "seconds": round(res.seconds, 1)}


def facing_free_corpus(corpus: Path, out: Path) -> Path:
    """A copy of ``corpus`` whose every frame is turned about the vertical through the root
    so that the hips face +z (the root path kept): the same poses with the dancer's facing
    taken out. A tokenizer trained and scored on it measures what removing the facing from
    the codes would give if the decoder knew the true facing (an upper bound of that lever:
    the joint errors do not change when a frame is turned back)."""
    import shutil

    from rdkit_dance.skeleton import JOINT_INDEX
    if (out / "corpus.json").is_file():
        return out
    (out / "dances").mkdir(parents=True, exist_ok=True)
    meta = json.loads((corpus / "corpus.json").read_text())
    for clip in meta["clips"]:
        src = np.load(corpus / clip["dance"], allow_pickle=False)
        arrays = {k: src[k] for k in src.files}
        j = arrays["joints"].astype(np.float64)
        across = j[:, JOINT_INDEX["lhip"]] - j[:, JOINT_INDEX["rhip"]]
        # facing = up x across (the SMPL body faces +z with its left hip at +x)
        theta = np.arctan2(-across[:, 2], across[:, 0])       # turn that brings across to +x
        c, s_ = np.cos(theta)[:, None], np.sin(theta)[:, None]
        rel = j - j[:, :1]
        x, z = rel[..., 0].copy(), rel[..., 2].copy()
        rel[..., 0], rel[..., 2] = c * x - s_ * z, s_ * x + c * z
        arrays["joints"] = (rel + j[:, :1]).astype(src["joints"].dtype)
        np.savez(out / clip["dance"], **arrays)
    shutil.copy(corpus / "corpus.json", out / "corpus.json")
    return out


def unseen_ids(tokenizer_dir: Path, corpus: Path) -> float:
    """The share of the held-out clips' bottom codes that never occur in the training clips'
    codes: how often a (product or residual) quantiser names a held-out slot by a
    combination it never gave a training slot."""
    from rdkit_dance.datasets import load_corpus
    from rdkit_dance.vqvae import Tokenizer
    c, tok = load_corpus(corpus), Tokenizer.load(tokenizer_dir)

    def bottom(clips):
        return np.concatenate([b for _, b in tok.encode_many(
            [clip.load_dance(fps=tok.fps).joints for clip in clips])])
    seen = set(bottom(c.train).tolist())
    return float(np.mean([b not in seen for b in bottom(c.test).tolist()]))


def ablation(name: str, corpus: Path, out: Path) -> dict:
    """One row of the tokenizer ablation: held-out and training-clip MPJPE, by group
    (``no-quantiser``: :func:`no_quantiser`; ``NAME,facing removed``: variant NAME trained
    and scored on :func:`facing_free_corpus`)."""
    from rdkit_dance.train import train_tokenizer
    if name == "no-quantiser":
        return no_quantiser(corpus, out)
    if name.endswith(",facing removed"):  # any variant, on the corpus without the facing
        corpus = facing_free_corpus(corpus, out.parent / f"{corpus.name}_facing_free")
        name = name[:-len(",facing removed")]
    preset, kw = ABLATIONS[name]
    if preset == "mocap" and name not in DETAIL_ROWS:
        kw = {"detail_layers": 0, **kw}
    load0 = os.getloadavg()[0]
    m = train_tokenizer(corpus, out, preset=preset, seed=0, progress=False, resume=False, **kw)
    return {"mpjpe_cm": 100 * m["mpjpe_m"], "train_mpjpe_cm": 100 * m["train_mpjpe_m"],
            "groups_cm": {g: 100 * v for g, v in m["mpjpe_by_group_m"].items()},
            "unseen_test_ids": unseen_ids(out, corpus),
            "ids_only_cm": 100 * m["mpjpe_ids_only_m"] if "mpjpe_ids_only_m" in m else None,
            "filled_details_cm": (100 * m["mpjpe_filled_details_m"]
                                  if "mpjpe_filled_details_m" in m else None),
            "steps": m["steps"], "seconds": m["train_seconds"],
            "load": [round(load0, 1), round(os.getloadavg()[0], 1)]}


#: What the shipped salsa bundle's manifest and data/samples/README.md say of its data.
CMU_ACKNOWLEDGEMENT = ("The data used in this project was obtained from mocap.cs.cmu.edu. The "
                       "database was created with funding from NSF EIA-0196217.")


def ship(src: Path, dst: Path) -> Path:
    """A trained bundle made small enough to ship (data/samples/bundle_salsa): the same
    models, without the resumable training states, the loss histories or the codebooks'
    EMA statistics (training-only), with CMU's acknowledgement in the manifest."""
    import shutil

    from rdkit_dance.bundle import write_manifest
    from rdkit_dance.vqvae import Tokenizer
    if dst.exists():
        shutil.rmtree(dst)
    (dst / "tokenizer").mkdir(parents=True)
    (dst / "interpolator").mkdir()
    # float16 weights and codebooks: the four detail codebooks fit data/samples' 15 MB
    Tokenizer.load(src / "tokenizer").save(dst / "tokenizer", ema_state=False, half=True)
    for rel in ("graph.json", "interpolator/top.pt", "interpolator/bottom.pt",
                "interpolator/style.pt"):
        if (src / rel).is_file():
            shutil.copy(src / rel, dst / rel)
    man = json.loads((src / "manifest.json").read_text())
    for rel, key in (("tokenizer/metrics.json", "tokenizer"),
                     ("interpolator/metrics.json", "interpolator")):
        m = json.loads((src / rel).read_text())
        m.pop("history", None)
        man["metrics"][key].pop("history", None)
        (dst / rel).write_text(json.dumps(m, indent=1))
    man.pop("files", None)
    man["acknowledgement"] = CMU_ACKNOWLEDGEMENT
    man["shipped_from"] = ("benchmarks/bench_real_data.py --runs salsa:mocap --ship "
                           f"{dst.name}: the models of the training split (takes 07, 14, 15 "
                           "held out), without training states, loss histories and EMA "
                           "statistics")
    return write_manifest(dst, man)


def _fmt(x, spec=".2f") -> str:
    return "-" if x is None or (isinstance(x, float) and np.isnan(x)) else format(x, spec)


def markdown(results: dict) -> str:
    runs = list(results)
    head = "| | " + " | ".join(f"{r.split(':')[0]}, `{r.split(':')[1]}`" for r in runs) + " |"
    lines = [head, "|---|" + "---|" * len(runs)]

    def row(name, f):
        lines.append(f"| {name} | " + " | ".join(f(results[r]) for r in runs) + " |")

    row("`train all` wall time, 2 cores (CPU time)", lambda r: (
        f"{sum(r['training_seconds'].values()):.0f} s" + (
            f" (load {r['load'][0]}-{r['load'][1]}; {r['cpu_s']:.0f} CPU s)"
            if "cpu_s" in r else f" (load {r['load'][0]}-{r['load'][1]})" if "load" in r
            else " (its manifest)")))
    row("tokenizer steps", lambda r: _fmt(r.get("tokenizer_steps"), "d"))
    row("tokenizer held-out MPJPE (train clips)", lambda r: f"{r['mpjpe_cm']:.2f} cm" + (
        f" ({r['train_mpjpe_cm']:.2f})" if r.get("train_mpjpe_cm") else ""))
    for g in ("torso", "arms", "hands", "legs", "feet"):
        row(f"... {g}", lambda r, g=g: _fmt(r["groups_cm"].get(g)) + " cm"
            if r["groups_cm"] else "-")
    for lv in ("top", "bottom"):
        row(f"{lv} interpolator, codes: greedy vs copy", lambda r, lv=lv: (
            f"{_fmt(r[lv]['greedy'], '.3f')} vs {_fmt(r[lv]['copy'], '.3f')}"))

    for what, key, unit, scale in (("MPJPE", "mpjpe_m", "cm", 100),
                                   ("speed / the data's", "speed_ratio", "x", 1)):
        row(f"held-out spans as joints, {what}: interpolators / copy / linear / tokenizer",
            lambda r, key=key, unit=unit, scale=scale: " / ".join(
                _fmt(scale * r["joints"][w][key]) if w in r["joints"] else "-"
                for w in ("interpolator", "copy", "linear", "tokenizer")) + f" {unit}"
            if r.get("joints") else "-")
    row("Dist_k, generated vs data", lambda r: (
        f"{_fmt(r['Dist_k'])} vs {_fmt(r['Dist_k_data'])} "
        f"({r['Dist_k'] / r['Dist_k_data']:.2f}x)"))
    row("FID_k (held-out data)", lambda r: _fmt(r["FID_k"]))
    row("beat lag, generated vs data (frames)", lambda r: (
        f"{r['lag_generated']:+.1f} vs {r['lag_data']:+.1f}"))
    row("contact-foot speed, generated vs data", lambda r: (
        f"{r['contact_speed_generated']:.2f} vs {r['contact_speed_data']:.2f} m/s "
        f"({r['contact_speed_generated'] / r['contact_speed_data']:.2f}x)"))
    row("BAS vs chance", lambda r: f"{_fmt(r['BAS'], '.3f')} vs {_fmt(r['BAS_chance'], '.3f')}")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", nargs="+", default=list(RUNS), metavar="CORPUS:PRESET")
    p.add_argument("--bundle", nargs="*", default=[], metavar="RUN=FOLDER",
                   help="evaluate this bundle for that run instead of training one")
    p.add_argument("--salsa", type=Path, default=SHARED / "cmu_salsa_bvh")
    p.add_argument("--music", type=Path, default=SHARED / "music")
    p.add_argument("--out", type=Path, default=None, help="work folder (default: a temp one)")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--markdown", type=Path, default=None)
    p.add_argument("--ship", type=Path, default=None, metavar="DIR",
                   help="also write the salsa:mocap bundle, made small, to DIR "
                        "(data/samples/bundle_salsa)")
    p.add_argument("--ablation", nargs="+", default=None, metavar="NAME",
                   help=f"train these tokenizer variants instead ({', '.join(ABLATIONS)}, "
                        "no-quantiser; 'NAME,facing removed': NAME on the corpus turned to "
                        "face +z, facing_free_corpus) on the corpora of --runs")
    args = p.parse_args()
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    out = args.out or Path(tempfile.mkdtemp(prefix="bench_real_data_"))
    out.mkdir(parents=True, exist_ok=True)
    given = dict(b.split("=", 1) for b in args.bundle)
    songs = sorted(args.music.glob("*.ogg")) if args.music.is_dir() else []
    if not songs:
        from rdkit_dance.datasets import sample_real_music_path
        songs = [sample_real_music_path()]
    results = json.loads(args.json.read_text()) if args.json and args.json.is_file() else {}
    if args.ablation:
        for name in sorted({r.split(":")[0] for r in args.runs}):
            corpus = (salsa_corpus(args.salsa, out / "salsa") if name == "salsa"
                      else procedural_corpus(out / "procedural"))
            for variant in args.ablation:
                r = ablation(variant, corpus, out / f"ablation_{name}_{variant}")
                results[f"{name}:ablation:{variant}"] = r
                print(f"{name} {variant}: {json.dumps(r)}", flush=True)
                if args.json:
                    args.json.write_text(json.dumps(results, indent=1))
        return
    for run in args.runs:
        name, preset = run.split(":")
        corpus = (salsa_corpus(args.salsa, out / "salsa") if name == "salsa"
                  else procedural_corpus(out / "procedural"))
        bundle = Path(given[run]) if run in given else out / f"bundle_{name}_{preset}"
        old = results.get(run, {})
        r = ({k: old[k] for k in ("wall_s", "cpu_s", "load") if k in old} if run in given
             else train(corpus, preset, bundle))
        if run == "salsa:mocap" and args.ship:
            print(f"shipped {ship(bundle, args.ship).parent}")
        r.update(figures(bundle, corpus))
        r.update(dances(corpus, bundle, songs))
        results[run] = r
        print(f"{run}: {json.dumps(r)}", flush=True)
        if args.json:
            args.json.write_text(json.dumps(results, indent=1))
    table = markdown({r: results[r] for r in args.runs if r in results})
    print(table)
    if args.markdown:
        args.markdown.write_text(table + "\n")


if __name__ == "__main__":
    main()
