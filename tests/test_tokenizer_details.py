"""Detail codes (``TokenizerConfig.detail_layers``): every bottom code carries L residual
codes; the id everything downstream sees stays the bottom code, and code sequences without
details (generated ones) decode from the ids alone or with a trained predictor's details."""
from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from rdkit_dance.vqvae import MotionVQVAE, Tokenizer, TokenizerConfig  # noqa: E402

torch.set_num_threads(1)

SMALL = dict(channels=16, k_top=8, k_bottom=16, window=32, batch_size=4)


def _tok(make_motion, **kw) -> Tokenizer:
    """A small tokenizer whose codebooks sit on the data (a few training steps)."""
    cfg = TokenizerConfig(**SMALL, **kw)
    torch.manual_seed(0)
    model = MotionVQVAE(cfg)
    j = make_motion(128)
    rel = (j - j[:, :1]).reshape(len(j), -1)
    model.set_statistics(rel, np.zeros((len(j), 3)))
    x = torch.as_tensor(rel[None], dtype=torch.float32)
    with torch.no_grad():   # the decoder reads the bottom half of e_q (zero at initialisation)
        model.dec_motion[0].weight.normal_(0.0, 0.1)
    model.train()
    for stage in ("top", "bottom"):
        model.set_stage(stage)
        model.loss(x, torch.zeros(1, len(j), 3), stage)   # data-initialised codebooks
    return Tokenizer(model)


def test_config_checks_and_defaults():
    assert TokenizerConfig().detail_layers == 0            # tiny: no details
    assert TokenizerConfig.preset("tiny").detail_steps == 0
    for bad, msg in ((dict(detail_layers=-1), "detail_layers must be 0 or more"),
                     (dict(k_detail=-2), "k_detail must be 0 or more"),
                     (dict(detail_steps=-1), "detail_steps must be 0 or more"),
                     (dict(detail_dropout=1.5), r"detail_dropout must be in \[0, 1\]")):
        with pytest.raises(ValueError, match=msg):
            TokenizerConfig(**bad)


def test_details_leave_every_other_weight_as_it_was():
    """The detail codebooks are made last: a tokenizer with details draws the same initial
    weights for everything else (so the presets without them are bitwise unchanged)."""
    torch.manual_seed(3)
    plain = MotionVQVAE(TokenizerConfig(**SMALL)).state_dict()
    torch.manual_seed(3)
    rich = MotionVQVAE(TokenizerConfig(**SMALL, detail_layers=2, detail_steps=5)).state_dict()
    assert set(plain) < set(rich)
    assert all(torch.equal(plain[k], rich[k]) for k in plain)
    extra = {k.split(".")[0] for k in set(rich) - set(plain)}
    assert extra == {"vq_detail", "detail_predictor", "detail_predictor_trained",
                     "detail_table_ids", "detail_table_codes"}


def test_encode_and_decode_with_details(make_motion):
    tok = _tok(make_motion, detail_layers=3)
    j = make_motion(100)
    top, bottom = tok.encode(j)
    t2, b2, det = tok.encode(j, details=True)
    assert np.array_equal(top, t2) and np.array_equal(bottom, b2)   # the ids are unchanged
    assert det.shape == (25, 3) and det.dtype == np.int64
    assert 0 <= det.min() and det.max() < tok.k_detail == 16
    # the decoder reads the sum of the code and its details
    whole = tok.decode(top, bottom, detail_codes=det)
    ids_only = tok.decode(top, bottom, detail_codes=det[:, :0])
    assert np.array_equal(ids_only, tok.decode(top, bottom))        # no predictor: ids alone
    assert not np.allclose(whole, ids_only)
    q = tok.model.vq_bottom.lookup(torch.as_tensor(bottom)) + sum(
        tok.model.vq_detail[i].lookup(torch.as_tensor(det[:, i])) for i in range(3))
    assert torch.allclose(tok.model.detail_vectors(torch.as_tensor(det)) +
                          tok.model.vq_bottom.lookup(torch.as_tensor(bottom)), q)
    # residual: each detail is the nearest code to what the code and the details before left
    z = torch.as_tensor(tok.features(j)[1])
    rest = z - tok.model.vq_bottom.lookup(torch.as_tensor(bottom))
    for i, vq in enumerate(tok.model.vq_detail):
        assert torch.equal(vq.distances(rest).argmin(1), torch.as_tensor(det[:, i]))
        rest = rest - vq.lookup(torch.as_tensor(det[:, i]))
    # chunked decoding gives the one-piece joints, and reconstruct uses the details
    chunked = tok.decode_chunked(top, bottom, detail_codes=det, chunk_top=2, margin_top=4)
    assert np.abs(chunked - whole).max() < 1e-5
    rec = tok.reconstruct(j)
    assert np.allclose(rec, tok.decode(top, bottom, start=j[0, 0], n_frames=100,
                                       detail_codes=det), atol=1e-6)
    # many at once, mixed with and without details
    many = tok.decode_many([(top, bottom, det), (top, bottom)])
    assert np.allclose(many[0], whole, atol=1e-6) and np.allclose(many[1], ids_only, atol=1e-6)


def test_bad_detail_codes_get_clear_errors(make_motion):
    tok = _tok(make_motion, detail_layers=2)
    top, bottom, det = tok.encode(make_motion(64), details=True)
    with pytest.raises(ValueError, match=r"detail codes must be \(bottom codes, L <= 2\)"):
        tok.decode(top, bottom, detail_codes=det[:-1])
    with pytest.raises(ValueError, match=r"detail codes must be \(bottom codes, L <= 2\)"):
        tok.decode(top, bottom, detail_codes=np.zeros((len(bottom), 3), int))
    with pytest.raises(ValueError, match=r"detail codes must be in 0\.\.15"):
        tok.decode(top, bottom, detail_codes=det + 16)
    plain = _tok(make_motion)
    assert plain.detail_layers == 0 and plain.encode(make_motion(64), details=True)[2].shape \
        == (16, 0)
    with pytest.raises(ValueError, match=r"L <= 0"):
        plain.decode(top, bottom, detail_codes=det)


def test_detail_stage_trains_the_predictor_and_decodes_generated_codes(make_motion, tmp_path):
    """A third stage fits the predictor on the encoder's details; afterwards a code sequence
    without details is decoded with the predicted ones (chunked the same), and the predictor
    learns: its accuracy on the training windows rises above chance (1/16)."""
    tok = _tok(make_motion, detail_layers=2, detail_steps=40)
    model = tok.model
    assert not tok.predicts_details
    j = make_motion(128)
    rel = torch.as_tensor((j - j[:, :1]).reshape(1, len(j), -1), dtype=torch.float32)
    model.train()
    model.set_stage("detail")
    frozen = {k: v.clone() for k, v in model.state_dict().items()
              if not k.startswith("detail_predictor")}
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-2)
    accs = []
    for _ in range(40):
        loss, logs = model.loss(rel, torch.zeros(1, len(j), 3), "detail")
        opt.zero_grad()
        loss.backward()
        opt.step()
        accs.append(float(logs["accuracy"]))
    assert accs[-1] > max(accs[0], 1 / 16) and accs[-1] > 0.5
    after = model.state_dict()
    assert all(torch.equal(after[k], v) for k, v in frozen.items()
               if k != "detail_predictor_trained")
    model.eval()
    assert tok.predicts_details
    top, bottom, det = tok.encode(j, details=True)
    pred = model.predict_details(torch.as_tensor(top[None]), torch.as_tensor(bottom[None]))[0]
    assert pred.shape == det.shape
    assert np.array_equal(tok.decode(top, bottom), tok.decode(top, bottom, detail_codes=pred))
    assert np.abs(tok.decode_chunked(top, bottom, chunk_top=2, margin_top=8)
                  - tok.decode(top, bottom)).max() < 1e-5
    # saved and loaded, it predicts the same
    back = Tokenizer.load(tok.save(tmp_path / "t"))
    assert back.predicts_details and np.array_equal(back.decode(top, bottom),
                                                    tok.decode(top, bottom))
    with pytest.raises(ValueError, match="no detail predictor"):
        _tok(make_motion, detail_layers=2).model.set_stage("detail")


def test_train_tokenizer_with_details_writes_every_mpjpe(tmp_path):
    """train_tokenizer runs the third stage and scores the whole reconstruction, the ids
    alone and the predicted details on the held-out clips."""
    from rdkit_dance.datasets import sample_corpus_path
    from rdkit_dance.train import train_tokenizer
    m = train_tokenizer(sample_corpus_path(), tmp_path / "tok", preset="tiny", steps=8,
                        progress=False, channels=16, k_top=8, k_bottom=32, detail_layers=2,
                        detail_steps=4)
    assert m["steps"] == 8 + 1     # the detail stage scaled as the rest: max(1, 4 * 8 / 2400)
    for f in ("mpjpe_m", "mpjpe_ids_only_m", "mpjpe_filled_details_m"):
        assert 0 < m[f] < 1, f
    saved = json.loads((tmp_path / "tok" / "metrics.json").read_text())
    assert saved["config"]["detail_layers"] == 2
    assert Tokenizer.load(tmp_path / "tok").predicts_details


def test_half_precision_file_is_smaller_and_decodes_the_same(make_motion, tmp_path):
    tok = _tok(make_motion, detail_layers=2)
    assert "details=2 x 16" in repr(tok)
    full = tok.save(tmp_path / "full")
    half = tok.save(tmp_path / "half", half=True)
    assert half.stat().st_size < 0.75 * full.stat().st_size
    back = Tokenizer.load(half)
    assert all(v.dtype == torch.float32 for v in back.model.state_dict().values()
               if v.is_floating_point())
    j = make_motion(64)
    t, b, d = tok.encode(j, details=True)
    a, h = tok.decode(t, b, detail_codes=d), back.decode(t, b, detail_codes=d)
    assert np.abs(a - h).max() < 5e-3           # float16 weights: millimetres at most
    assert not np.array_equal(a, h)


SALSA = __import__("pathlib").Path(__file__).resolve().parents[2] / "shared/data/real/cmu_salsa_bvh"


@pytest.mark.slow
@pytest.mark.skipif(not SALSA.is_dir(), reason="../shared/data/real is not here")
def test_shipped_salsa_tokenizer_reconstructs_held_out_takes_within_4_cm(tmp_path):
    """The shipped salsa bundle's tokenizer (float16 file) on the takes it never saw (07, 14,
    15, both partners, read from the real BVH files): within 4 cm with its details, as its
    metrics.json says, and its details more than halve what the ids alone leave."""
    import shutil

    from rdkit_dance.datasets import build_bvh_corpus, load_corpus, samples_dir
    from rdkit_dance.train import evaluate_tokenizer
    held_out = tmp_path / "bvh"
    held_out.mkdir()
    for take in ("07", "14", "15"):
        for who in ("60", "61"):
            shutil.copy(SALSA / f"{who}_{take}_scaled.bvh", held_out)
    corpus = load_corpus(build_bvh_corpus(held_out, tmp_path / "c", genre="salsa",
                                          group_by=r"_(\d+)_", test_groups=["07"]).parent)
    folder = samples_dir() / "bundle_salsa" / "tokenizer"
    tok = Tokenizer.load(folder)
    # generated codes take the training takes' details (detail_lookup)
    assert tok.detail_layers == 4 and tok.detail_source == "lookup"
    m = evaluate_tokenizer(tok, corpus.train + corpus.test)
    stored = json.loads((folder / "metrics.json").read_text())
    assert m["mpjpe_m"] <= 0.04
    assert abs(m["mpjpe_m"] - stored["mpjpe_m"]) < 5e-4        # float16 file: same figure
    assert m["mpjpe_m"] < 0.6 * m["mpjpe_ids_only_m"]


def test_detail_table_gives_generated_codes_the_training_details(make_motion, tmp_path):
    """set_detail_table keeps the training clips' ids and details; a sequence without details
    then takes, slot by slot, those of a training slot with the same ids around it (5, then 3
    slots, then the id alone), -1 for an id never seen; decode uses them; save/load keeps it."""
    tok = _tok(make_motion, detail_layers=2)
    clips = [make_motion(96, 1), make_motion(80, 2)]
    assert tok.detail_source is None
    with pytest.raises(ValueError, match="no detail table"):
        tok.lookup_details([0, 1])
    tok.set_detail_table(clips)
    assert tok.detail_source == "lookup"
    t, b, d = tok.encode(clips[0], details=True)
    # a training clip's own ids find its own slots' contexts: details of the same contexts
    found = tok.lookup_details(b)
    assert found.shape == d.shape and (found >= 0).all()
    ids = tok.model.detail_table_ids.numpy()
    table = tok.model.detail_table_codes.numpy()
    for i in range(2, len(b) - 2):   # whatever slot was picked shares the 5-slot context
        rows = [r for r in range(2, len(ids) - 2)
                if np.array_equal(ids[r - 2:r + 3], b[i - 2:i + 3])]
        assert any(np.array_equal(table[r], found[i]) for r in rows)
    # an id the table never saw gets no detail (-1), and -1 decodes as the ids alone there
    unseen = sorted(set(range(tok.k_bottom)) - set(ids.tolist()))
    if unseen:
        assert (tok.lookup_details(np.array([unseen[0]] * 4)) == -1).all()
    none = np.full_like(d, -1)
    assert np.allclose(tok.decode(t, b, detail_codes=none), tok.decode(t, b, detail_codes=d[:, :0]))
    # decoding without details uses the table
    assert np.array_equal(tok.decode(t, b), tok.decode(t, b, detail_codes=found))
    with pytest.raises(ValueError, match=r"or -1: none"):
        tok.decode(t, b, detail_codes=d - 5)
    back = Tokenizer.load(tok.save(tmp_path / "t", half=True))
    assert back.detail_source == "lookup"
    assert np.array_equal(back.lookup_details(b), found)
    with pytest.raises(ValueError, match="no detail codes to keep"):
        _tok(make_motion).set_detail_table(clips)


def test_train_summary_with_a_detail_table_says_what_generated_codes_decode_with():
    """With a detail table (detail_lookup) generated codes decode with looked-up details:
    the summary gives that figure and the ids alone beside it."""
    from rdkit_dance.cli.train import bundle_figures
    tok = {"mpjpe_m": 0.034, "mpjpe_ids_only_m": 0.066, "mpjpe_filled_details_m": 0.0725,
           "eval_split": "test", "n_eval_clips": 6, "config": {"detail_layers": 4}}
    line = bundle_figures({"metrics": {"tokenizer": tok}})[0]
    assert line.startswith("tokenizer: test MPJPE 3.40 cm on 6 clip(s) (with its 4 detail "
                           "codes; the ids with looked-up details, as generated codes decode: "
                           "7.25 cm; the ids alone 6.60 cm)")


def test_train_summary_says_what_the_ids_alone_reconstruct():
    """`train all` prints the whole reconstruction and, for a tokenizer with details, the
    ids alone (what a generated dance is decoded from); without details, as before."""
    from rdkit_dance.cli.train import bundle_figures
    tok = {"mpjpe_m": 0.034, "mpjpe_ids_only_m": 0.066, "eval_split": "test", "n_eval_clips": 6,
           "config": {"detail_layers": 4}}
    line = bundle_figures({"metrics": {"tokenizer": tok}})[0]
    assert line.startswith("tokenizer: test MPJPE 3.40 cm on 6 clip(s) (with its 4 detail "
                           "codes; the ids alone, as generated codes decode: 6.60 cm)")
    del tok["mpjpe_ids_only_m"]
    assert bundle_figures({"metrics": {"tokenizer": tok}})[0] == \
        "tokenizer: test MPJPE 3.40 cm on 6 clip(s); codes used there: "
