"""Real data end to end: corpora without beat times train, BVH folders become corpora, the
ground-truth BAS needs no beat_frames (docs/real-data.md).

The CMU salsa test runs only where ``../shared/data/real`` is (it is not part of the project);
everything else makes its own data from the sample corpus.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from rdkit_dance.datasets import (Clip, build_bvh_corpus, check_corpus, load_corpus,
                                  prepare_corpus, sample_corpus_path, write_corpus)

REAL = Path(os.environ.get("RDKIT_DANCE_REAL_DATA",
                           Path(__file__).resolve().parents[2] / "shared" / "data" / "real"))
SALSA = REAL / "cmu_salsa_bvh"


def _beatless_copy(root: Path, seconds: float = 6.0, music_for: int = 4) -> Path:
    """The sample corpus cut to ``seconds`` per clip with every beat removed: no beat_times
    in the manifest, no beat_frames in the dance files; the first ``music_for`` clips keep
    their music, the others have none (their key frames must come from the motion)."""
    src = load_corpus(sample_corpus_path())
    (root / "dances").mkdir(parents=True)
    clips = []
    for k, c in enumerate(src.clips):
        d = c.load_dance().slice(0, int(seconds * 60))
        d = d.replace(beat_frames=None, key_frames=None, music=None, meta={})
        path = d.save(root / "dances" / f"{c.name}.npz")
        clips.append(Clip(c.name, path, c.music if k < music_for else None, c.genre, c.split))
    write_corpus(root, clips, made_by="tests/test_real_data.py")
    return root


@pytest.mark.slow
def test_corpus_without_beats_trains_end_to_end(tmp_path, capsys):
    from rdkit_dance.cli import main
    from rdkit_dance import generate, load_bundle

    data = _beatless_copy(tmp_path / "corpus")
    raw = json.loads((data / "corpus.json").read_text())
    assert not any("beat_times" in c or "beat_frames" in c for c in raw["clips"])
    out = tmp_path / "bundle"
    rc = main(["train", "all", "--data", str(data), "--out", str(out),
               "--tokenizer-steps", "20", "--interpolator-steps", "10"])
    text = capsys.readouterr().out
    assert rc == 0, text
    m = json.loads((out / "manifest.json").read_text())
    assert m["data"]["info"]["beats"] == {"motion": 4, "music": 4}
    assert "check_and_beats" in m["training_seconds"]
    # train all prints the figures it stores
    assert f"MPJPE {100 * m['metrics']['tokenizer']['mpjpe_m']:.2f} cm" in text
    assert "bottom interpolator: held-out greedy accuracy" in text and "copying the nearer" in text
    assert "beats from: motion 4 clip(s), music 4 clip(s)" in text
    # the graph got key motions from every training clip, music or not
    assert m["graph"]["beats"] > 0 and len(m["graph"]["genres"]) == 4
    # the beats were kept: a second run tracks nothing
    assert (data / "beats.json").is_file()
    rc = main(["train", "all", "--data", str(data), "--out", str(tmp_path / "bundle2"),
               "--tokenizer-steps", "20", "--interpolator-steps", "10"])
    text = capsys.readouterr().out
    assert rc == 0 and "beats: tracked" not in text and "read from beats.json" in text
    # and the bundle makes a dance
    bundle = load_bundle(out)
    d = generate(load_corpus(sample_corpus_path()).test[0].music, bundle=bundle,
                 max_duration=4.0, seed=1)
    assert d.joints.shape[1:] == (24, 3) and np.isfinite(d.joints).all()


@pytest.mark.slow
def test_one_genre_corpus_trains_without_style(tmp_path):
    from rdkit_dance import load_bundle, train_all

    src = load_corpus(sample_corpus_path())
    root = tmp_path / "corpus"
    (root / "dances").mkdir(parents=True)
    clips = []
    for c in src.clips:
        if c.genre != "house":
            continue
        d = c.load_dance().slice(0, 360).replace(beat_frames=None, music=None)
        clips.append(Clip(c.name, d.save(root / "dances" / f"{c.name}.npz"), None, "house",
                          c.split))
    write_corpus(root, clips)
    lines: list[str] = []
    out = train_all(root, tmp_path / "b", tokenizer_steps=10, interpolator_steps=5,
                    progress=False, log=lines.append)
    assert any("one genre (house): no style encoder" in ln for ln in lines)
    bundle = load_bundle(out)
    assert bundle.style is None and not bundle.top_model.config.use_style


def test_train_commands_refuse_a_bad_corpus_before_training(tmp_path, capsys):
    from rdkit_dance.cli import main
    data = _beatless_copy(tmp_path / "corpus", seconds=2.0, music_for=0)
    raw = json.loads((data / "corpus.json").read_text())
    assert [c["split"] for c in raw["clips"]] == ["train"] * 4 + ["test"] * 4
    raw["clips"][4]["dance"] = "dances/missing.npz"
    raw["clips"][5]["genre"] = "tango"
    (data / "corpus.json").write_text(json.dumps(raw))
    for cmd in (["train", "tokenizer"], ["train", "all"]):
        rc = main(cmd + ["--data", str(data), "--out", str(tmp_path / "out")])
        err = capsys.readouterr().err
        assert rc == 2
        assert "2 problems" in err and "missing.npz missing" in err and "'tango'" in err
    assert not (tmp_path / "out" / "tokenizer").exists()


def test_evaluate_gt_bas_without_beat_frames(tmp_path, capsys):
    """The ground-truth row gets its BAS (and chance) from the dances' own music."""
    import shutil

    from rdkit_dance.cli import main
    from rdkit_dance.metrics import evaluate
    src = load_corpus(sample_corpus_path())
    (tmp_path / "gt").mkdir()
    (tmp_path / "music").mkdir()
    pred, dances = [], []
    for c in src.test[:3]:
        d = c.load_dance().slice(0, 600)
        shutil.copy(c.music, tmp_path / "music" / c.music.name)
        # music stored relative to the dance file's folder, as corpus folders do
        d.replace(beat_frames=None, music=f"../music/{c.music.name}").save(
            tmp_path / "gt" / f"{c.name}.npz")
        pred.append(d.save(tmp_path / f"pred_{c.name}.npz"))
        dances.append(d)
    rc = main(["evaluate", "--pred", *map(str, pred), "--gt", str(tmp_path / "gt"), "--json"])
    assert rc == 0
    result = json.loads(capsys.readouterr().out)
    assert result["gt"]["BAS"] is not None and result["gt"]["BAS_chance"] is not None
    # the same as scoring the ground truth against its true beats, up to tracking error
    truth = evaluate(dances, dances)["gt"]["BAS"]
    assert result["gt"]["BAS"] == pytest.approx(truth, abs=0.08)
    assert result["gt"]["BAS"] > result["gt"]["BAS_chance"]
    # without any music, the ground truth has no BAS and the command says why
    for f in (tmp_path / "gt").glob("*.npz"):
        from rdkit_dance.formats import load_dance
        load_dance(f).replace(music=None).save(f)
    rc = main(["evaluate", "--pred", *map(str, pred), "--gt", str(tmp_path / "gt"), "--json"])
    captured = capsys.readouterr()
    assert rc == 0 and json.loads(captured.out)["gt"]["BAS"] is None
    assert "3 of 3 ground-truth dances have no beat_frames and no music" in captured.err


@pytest.mark.skipif(not SALSA.is_dir(), reason="../shared/data/real is not here")
def test_bvh_corpus_on_cmu_salsa(tmp_path):
    import shutil
    three = tmp_path / "bvh"
    three.mkdir()
    for name in ("60_01_scaled", "60_10_scaled", "61_10_scaled"):
        shutil.copy(SALSA / f"{name}.bvh", three)
    path = build_bvh_corpus(three, tmp_path / "salsa", genre="salsa", test=["60_10_scaled"])
    c = load_corpus(path.parent)
    assert sorted(x.name for x in c) == ["60_01_scaled", "60_10_scaled", "61_10_scaled"]
    assert [x.name for x in c.test] == ["60_10_scaled"] and c.genres == ["salsa"]
    frames = {x.name: x.extra["n_frames"] for x in c}
    assert frames == {"60_01_scaled": 1121, "60_10_scaled": 599, "61_10_scaled": 599}
    assert all(x.extra["source_skeleton"] == "daz" and x.extra["source_fps"] == 120 for x in c)
    d = c["60_01_scaled"].load_dance()
    assert d.fps == 60 and d.joints[..., 1].min() == 0.0
    height = np.median(d.joints[:, 15, 1] - d.joints[:, [7, 8, 10, 11], 1].min(1))
    assert 1.3 < height < 1.7                     # head over the lowest foot, metres
    assert check_corpus(c, window=64) == []
    # no music: every clip takes key frames from the motion, a plausible beat apart
    ready = prepare_corpus(c)
    assert ready.info["beats"] == {"motion": 3}
    gaps = np.diff(ready["60_01_scaled"].extra["beat_frames"])
    assert 15 <= np.median(gaps) <= 60            # 60-240 beats per minute


def test_augmented_windows_are_turned_and_mirrored_copies():
    """--augment: the same windows, turned about y and mirrored, bones and speeds intact."""
    import torch

    from rdkit_dance.skeleton import PARENTS
    from rdkit_dance.train import MotionWindows
    clips = load_corpus(sample_corpus_path()).train
    plain = MotionWindows(clips, 64, 16, 0, 60).batcher(0)(5)
    again = MotionWindows(clips, 64, 16, 0, 60, augment=False).batcher(0)(5)
    aug = MotionWindows(clips, 64, 16, 0, 60, augment=True).batcher(0)(5)
    assert torch.equal(plain["rel"], again["rel"])          # off: bitwise the old batches
    a, b = plain["rel"].reshape(16, 64, 24, 3), aug["rel"].reshape(16, 64, 24, 3)
    assert not torch.allclose(a, b)

    def bones(r):
        return torch.stack([(r[..., k, :] - r[..., p, :]).norm(dim=-1)
                            for k, p in enumerate(PARENTS) if p >= 0], -1)
    # Heights and bone lengths are kept (up to the left/right swap), so are speeds.
    assert torch.allclose(a[..., 1].sort(-1).values, b[..., 1].sort(-1).values)
    assert torch.allclose(bones(a).sort(-1).values, bones(b).sort(-1).values, atol=1e-5)
    assert torch.allclose(plain["vel"].norm(dim=-1), aug["vel"].norm(dim=-1), atol=1e-5)
    assert torch.allclose(plain["vel"][..., 1], aug["vel"][..., 1])


def test_shipped_real_recording_and_its_credit():
    from rdkit_dance.audio import load_music
    from rdkit_dance.datasets import REAL_MUSIC_CREDIT, sample_real_music_path, samples_dir
    path = sample_real_music_path()
    assert path.stat().st_size < 300_000
    m = load_music(path)
    assert m.tempo == pytest.approx(130, rel=0.05) and m.n_beats >= 60
    assert "Kevin MacLeod" in REAL_MUSIC_CREDIT and "Attribution 3.0" in REAL_MUSIC_CREDIT
    readme = (samples_dir() / "README.md").read_text()
    assert path.name in readme and "creativecommons.org/licenses/by/3.0" in readme


# ------------------------------------------------------------------ the split by take (issue 19)
def _takes_folder(root: Path, takes=("01", "02", "03", "04", "05")) -> Path:
    """BVH files named as CMU's salsa: the lead (60) and the follow (61) of each take."""
    from rdkit_dance.formats import write_bvh
    d = load_corpus(sample_corpus_path()).clips[0].load_dance().slice(0, 80)
    root.mkdir(parents=True)
    for k, t in enumerate(takes):
        for who in ("60", "61"):
            write_bvh(d.slice(k, 80), root / f"{who}_{t}_scaled.bvh")
    return root


def _splits(path: Path) -> dict[str, set[str]]:
    """{split: the takes (the number between underscores) of its clips}."""
    c = load_corpus(path.parent)
    return {s: {x.name.split("_")[1] for x in c.split(s)} for s in ("train", "test")}


def test_bvh_corpus_splits_by_take(tmp_path):
    from rdkit_dance.cli import main
    from rdkit_dance.datasets import group_key
    bvh = _takes_folder(tmp_path / "bvh")
    assert group_key("60_03_scaled", r"_(\d+)_") == "03"
    assert group_key("60_03_scaled", r"(?P<who>\d+)_(?P<take>\d+)") == "03"
    assert group_key("salsa", r"_(\d+)_") is None
    # By fraction: one take of five, both partners, and no take in both splits.
    p = build_bvh_corpus(bvh, tmp_path / "a", genre="salsa", group_by=r"_(\d+)_",
                         test_fraction=0.2, seed=0, scale="units")
    s = _splits(p)
    assert len(s["test"]) == 1 and not s["test"] & s["train"]
    assert len(s["train"] | s["test"]) == 5
    c = load_corpus(p.parent)
    assert len(c.test) == 2 and {x.name[:2] for x in c.test} == {"60", "61"}
    assert "by take" in c.info["split_source"]
    # Same seed, same split; the takes drawn depend on the seed.
    again = build_bvh_corpus(bvh, tmp_path / "b", genre="salsa", group_by=r"_(\d+)_",
                             test_fraction=0.2, seed=0, scale="units")
    assert _splits(again) == s
    drawn = {frozenset(_splits(build_bvh_corpus(
        bvh, tmp_path / f"s{k}", genre="salsa", group_by=r"_(\d+)_", test_fraction=0.4,
        seed=k, scale="units"))["test"]) for k in range(4)}
    assert len(drawn) > 1 and all(len(t) == 2 for t in drawn)
    # Named takes, from the command line.
    rc = main(["bvh-corpus", str(bvh), "--out", str(tmp_path / "c"), "--genre", "salsa",
               "--group-by", r"_(\d+)_", "--test-groups", "02", "05", "--scale", "units"])
    assert rc == 0 and _splits(tmp_path / "c" / "corpus.json") == {
        "train": {"01", "03", "04"}, "test": {"02", "05"}}
    # Without --group-by the old music-disjoint split is unchanged: every clip is its own
    # group, so partners can be split apart (what the option is for).
    plain = load_corpus(build_bvh_corpus(bvh, tmp_path / "d", genre="salsa", test_fraction=0.5,
                                         seed=0, scale="units").parent)
    assert len(plain.test) == 5


@pytest.mark.parametrize("kw, words", [
    ({"group_by": r"_(\d+)_", "test_groups": ["09"]}, "--test-groups 09: no clip of that take"),
    ({"group_by": r"^(\d+)x"}, "does not match the name of 10 clip(s)"),
    ({"group_by": r"_(\d+"}, "not a regular expression"),
    ({"test_groups": ["01"]}, "--test-groups needs --group-by"),
    ({"group_by": r"_(\d+)_", "test_groups": ["01"], "test": ["60_02_scaled"]}, "not both"),
])
def test_bvh_corpus_take_split_bad_input(tmp_path, kw, words):
    from rdkit_dance.errors import CorpusError
    bvh = _takes_folder(tmp_path / "bvh")
    with pytest.raises(CorpusError, match=None) as info:
        build_bvh_corpus(bvh, tmp_path / "c", scale="units", **kw)
    assert words in str(info.value)


def test_bvh_corpus_named_test_clip_says_when_its_partner_trains(tmp_path):
    bvh = _takes_folder(tmp_path / "bvh", takes=("01", "02"))
    p = build_bvh_corpus(bvh, tmp_path / "c", scale="units", group_by=r"_(\d+)_",
                         test=["60_02_scaled"])
    assert "NOT take- and music-disjoint" in load_corpus(p.parent).info["split_source"]
    p = build_bvh_corpus(bvh, tmp_path / "d", scale="units", group_by=r"_(\d+)_",
                         test=["60_02_scaled", "61_02_scaled"])
    assert load_corpus(p.parent).info["split_source"].endswith("; take- and music-disjoint")


@pytest.mark.slow
@pytest.mark.skipif(not SALSA.is_dir(), reason="../shared/data/real is not here")
def test_cmu_salsa_split_by_take(tmp_path):
    """The development split of docs/real-data.md: takes 07, 14, 15 held out, both partners."""
    p = build_bvh_corpus(SALSA, tmp_path / "salsa", genre="salsa", group_by=r"_(\d+)_",
                         test_fraction=0.2, seed=0)
    c = load_corpus(p.parent)
    assert len(c) == 28 and len(c.test) == 6
    assert _splits(p) == {"test": {"07", "14", "15"},
                          "train": {"01", "02", "03", "04", "05", "06", "09", "10", "11", "12",
                                    "13"}}


# ---------------------------------------------------- the mocap preset and the salsa bundle
def test_mocap_is_the_first_preset_train_all_offers_besides_tiny_and_paper():
    from rdkit_dance.cli import build_parser
    from rdkit_dance.presets import PRESET_NAMES
    from rdkit_dance.vqvae import TokenizerConfig
    p = build_parser()
    sub = next(a for a in p._actions if a.dest == "command").choices["train"]
    train_all = next(a for a in sub._actions if a.dest == "model").choices["all"]
    choices = next(a for a in train_all._actions if a.dest == "preset").choices
    assert [c for c in choices if c not in ("tiny", "paper")][0] == "mocap" in PRESET_NAMES
    tok = TokenizerConfig.preset("mocap")
    # The method's rates are kept: E1 x4, E2 x4 more (a 16-frame top code).
    assert tok.name == "mocap" and tok.window % 16 == 0 and tok.levels == 2
    # Steps follow the corpus (tiny's 2,400 at least, 6,000 at most).
    from rdkit_dance.train import planned_steps
    assert tok.epochs > 0 and sum(planned_steps(tok, 60 * 60)) == 2400
    assert sum(planned_steps(tok, 60 * 60 * 45)) == 6000 > sum(planned_steps(tok, 60 * 60 * 10))
    assert TokenizerConfig.preset("tiny") == TokenizerConfig()  # tiny as it was


@pytest.mark.slow
@pytest.mark.skipif(not SALSA.is_dir(), reason="../shared/data/real is not here")
def test_mocap_preset_trains_on_a_few_salsa_takes(tmp_path):
    """train all --preset mocap on three performances (six takes), one held out by take, with
    a few steps: every metrics field is written, and the bundle generates."""
    import shutil

    from rdkit_dance import generate, load_bundle
    from rdkit_dance.train import train_all
    few = tmp_path / "bvh"
    few.mkdir()
    for take in ("01", "02", "10"):
        for who in ("60", "61"):
            shutil.copy(SALSA / f"{who}_{take}_scaled.bvh", few)
    corpus = build_bvh_corpus(few, tmp_path / "salsa", genre="salsa", group_by=r"_(\d+)_",
                              test_groups=["10"]).parent
    said = []
    bundle = train_all(corpus, tmp_path / "bundle", preset="mocap", tokenizer_steps=48,
                       interpolator_steps=30, progress=False, log=said.append)
    tok = json.loads((bundle / "tokenizer" / "metrics.json").read_text())
    assert tok["preset"] == "mocap" and tok["eval_split"] == "test"
    assert 0 < tok["mpjpe_m"] < 1 and set(tok["mpjpe_by_group_m"]) >= {"hands", "feet"}
    # 48 steps of the two stages (no detail predictor in mocap) and four detail codes
    assert tok["steps"] == 48 and tok["config"]["k_bottom"] == 1024
    assert tok["config"]["detail_layers"] == 4 and 0 < tok["mpjpe_ids_only_m"] < 1
    # the training takes' details kept for generated codes (detail_lookup), and what the ids
    # with looked-up details reconstruct
    assert tok["config"]["detail_lookup"] and 0 < tok["mpjpe_filled_details_m"] < 1
    interp = json.loads((bundle / "interpolator" / "metrics.json").read_text())
    for level in ("top", "bottom"):
        assert interp[level]["greedy"]["interior"] is not None
        assert interp[level]["copy_endpoint"]["interior"] is not None
    manifest = json.loads((bundle / "manifest.json").read_text())
    assert manifest["preset"] == "mocap" and manifest["data"]["info"]["beats"] == {"motion": 6}
    b = load_bundle(bundle)
    assert b.tokenizer.detail_source == "lookup"
    # the preset asks for the root's path from the feet; train all kept it or not by the
    # training clips' root speed (check_root_from_feet), and says which and why
    check = manifest["generation_checks"]["root_from_feet"]
    r = check["root_speed_ratio"]
    assert check["clips"] == 4 and r["decoder"] > 0 and r["feet"] > 0
    assert manifest["generation"]["root_from_feet"] is check["kept"]
    assert check["kept"] == (abs(np.log(r["feet"])) < abs(np.log(r["decoder"])))
    line = [x for x in said if x.startswith("root path:")]
    assert len(line) == 1 and line[0].startswith("root path: the feet's") == check["kept"]
    assert f"{r['decoder']:.2f} of the dancers' speed" in line[0]
    from rdkit_dance.datasets import sample_real_music_path
    # 6 s, not 4: the first 4 s of this track have a pulse clarity of 1.21, below the tracker's 1.25
    d = generate(sample_real_music_path(), seed=0, bundle=b, max_duration=6.0)
    assert d.genre == "salsa" and d.n_frames >= 200 and np.isfinite(d.joints).all()


@pytest.mark.skipif(not SALSA.is_dir(), reason="../shared/data/real is not here")
def test_root_path_check_keeps_the_feet_for_salsa_and_not_for_procedural_dances(tmp_path):
    """check_root_from_feet on real and procedural data: the salsa bundle's dances on the
    training takes of three performances travel at about 0.6 of the dancers' speed with the
    decoder's root path and about 1.1 with the feet's, so the feet are kept; the procedural
    bundle's dances on the sample corpus already travel faster than its dancers with the
    decoder's (1.4x) and the feet would make that worse (1.9x), so they are not."""
    import shutil

    from rdkit_dance.datasets import prepare_corpus, samples_dir
    from rdkit_dance.train.bundle import check_root_from_feet
    few = tmp_path / "bvh"
    few.mkdir()
    for take in ("01", "02", "05", "10"):
        for who in ("60", "61"):
            shutil.copy(SALSA / f"{who}_{take}_scaled.bvh", few)
    corpus = build_bvh_corpus(few, tmp_path / "salsa", genre="salsa", group_by=r"_(\d+)_",
                              test_groups=["10"]).parent
    salsa = check_root_from_feet("salsa", prepare_corpus(corpus))
    assert salsa["kept"] and salsa["clips"] == 6
    assert salsa["root_speed_ratio"]["decoder"] < 0.8 < salsa["root_speed_ratio"]["feet"] < 1.25
    procedural = check_root_from_feet("procedural", prepare_corpus(samples_dir() / "corpus"))
    assert not procedural["kept"]
    assert 1.0 < procedural["root_speed_ratio"]["decoder"] < procedural["root_speed_ratio"]["feet"]


def test_root_path_check_without_usable_clips_keeps_the_decoders_path(monkeypatch):
    """Clips cut shorter than two beats cannot be danced: the check says so (no clip) and
    keeps the decoder's path rather than failing a finished training run."""
    from rdkit_dance.datasets import prepare_corpus, samples_dir
    from rdkit_dance.train import bundle as train_bundle
    monkeypatch.setattr(train_bundle, "CHECK_SECONDS", 0.2)     # 12 frames: under two beats
    check = train_bundle.check_root_from_feet("procedural",
                                              prepare_corpus(samples_dir() / "corpus"))
    assert check == {"kept": False, "root_speed_ratio": {"decoder": None, "feet": None},
                     "clips": 0, "seed": 0}
    # and train all's line for it says so instead of failing on the missing figures
    assert train_bundle.root_check_summary(check) == (
        "root path: the decoder's (no training clip could be danced to check the feet's)")


def test_the_shipped_salsa_bundle_loads_by_name_and_generates(tmp_path, capsys):
    from rdkit_dance import generate, load_bundle
    from rdkit_dance.bundle import bundle_path
    from rdkit_dance.cli import main
    from rdkit_dance.datasets import sample_real_music_path, samples_dir
    assert bundle_path("salsa") == samples_dir() / "bundle_salsa"
    assert bundle_path(None) == bundle_path("procedural") == samples_dir() / "bundle"
    b = load_bundle("salsa")
    assert b.genres == ["salsa"] and b.style is None
    assert b.manifest["preset"] == "mocap"
    assert "mocap.cs.cmu.edu" in b.manifest["acknowledgement"]
    assert "NSF EIA-0196217" in (samples_dir() / "README.md").read_text()
    d = generate(sample_real_music_path(), seed=0, bundle=b, max_duration=6.0)
    again = generate(sample_real_music_path(), seed=0, bundle=b, max_duration=6.0)
    assert d.genre == "salsa" and d.n_frames == 360 and np.array_equal(d.joints, again.joints)
    # From the command line, by name.
    out = tmp_path / "salsa.npz"
    assert main(["generate", str(sample_real_music_path()), "--models", "salsa", "--out",
                 str(out), "--max-duration", "8"]) == 0 and out.is_file()
    with pytest.raises(SystemExit):
        main(["generate", str(sample_real_music_path()), "--models", "tango", "--out",
              str(tmp_path / "x.npz")])
    assert "not one of the shipped bundles' names: procedural, salsa" in capsys.readouterr().err
