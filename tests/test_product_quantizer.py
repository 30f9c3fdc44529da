"""Product quantisation of a tokenizer level (``TokenizerConfig.bottom_groups`` /
``top_groups``): G codebooks, one combined id, transparent to everything downstream."""
from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from rdkit_dance.motion import to_root_relative  # noqa: E402
from rdkit_dance.vqvae import (MotionVQVAE, ProductQuantizer, Quantizer,  # noqa: E402
                               ResidualQuantizer, Tokenizer, TokenizerConfig, make_quantizer)

torch.set_num_threads(1)

SMALL = dict(channels=16, k_top=8, k_bottom=16, window=32, batch_size=4)


def test_nearest_concatenated_code_and_combined_id():
    torch.manual_seed(0)
    pq = ProductQuantizer(5, 6, 3, ema=False).eval()       # 125 ids, groups of 2 channels
    assert pq.num_codes == 125 and pq.codebook.shape == (125, 6)
    z = torch.randn(4, 9, 6, requires_grad=True)
    q, idx, loss = pq(z)
    assert idx.shape == (4, 9) and idx.dtype == torch.int64
    assert 0 <= int(idx.min()) and int(idx.max()) < 125
    # eq. 1 over all 125 concatenated vectors, by brute force
    brute = torch.cdist(z.detach().reshape(-1, 6), pq.codebook.detach()).argmin(1).view(4, 9)
    assert torch.equal(idx, brute)
    assert torch.equal(pq.distances(z.detach().reshape(-1, 6)).argmin(1).view(4, 9), idx)
    assert torch.allclose(q, pq.codebook[idx])
    # the id is b_1 K^2 + b_2 K + b_3, each b_g the nearest code of its own group
    parts = [torch.cdist(z.detach()[..., 2 * g:2 * g + 2].reshape(-1, 2),
                         pq.quantizers[g].codebook.detach()).argmin(1).view(4, 9)
             for g in range(3)]
    assert torch.equal(idx, parts[0] * 25 + parts[1] * 5 + parts[2])
    assert torch.equal(pq.split(idx), torch.stack(parts, -1))
    up = torch.randn_like(q)
    (q * up).sum().backward()
    assert torch.allclose(z.grad, up)                     # straight-through
    d2 = (z.detach() - pq.codebook.detach()[idx]).pow(2).mean()
    assert torch.isclose(loss, (1 + 0.15) * d2)           # the one-codebook loss, per channel


def test_decode_of_an_id_is_the_concatenation():
    torch.manual_seed(1)
    pq = ProductQuantizer(4, 8, 2)
    ids = torch.tensor([[0, 5, 15], [3, 12, 9]])
    vec = pq.lookup(ids)
    assert vec.shape == (2, 3, 8)
    hi, lo = ids // 4, ids % 4
    want = torch.cat([pq.quantizers[0].codebook[hi], pq.quantizers[1].codebook[lo]], -1)
    assert torch.equal(vec, want)
    assert torch.equal(pq.combine(pq.split(ids)), ids)


def test_one_group_is_the_old_quantizer_bitwise():
    """A product of one codebook draws, codes and trains exactly as :class:`Quantizer`, and
    ``make_quantizer`` with one group is the plain quantiser (the presets' files unchanged)."""
    assert type(make_quantizer(16, 4, 1)) is Quantizer
    torch.manual_seed(3)
    old = Quantizer(16, 4, threshold=1.0)
    torch.manual_seed(3)
    new = ProductQuantizer(16, 4, 1, threshold=1.0)
    for step in range(30):
        z = torch.randn(64, 4) * (1 + step % 3)
        a, b = old.train()(z), new.train()(z)
        for x, y in zip(a, b):
            assert torch.equal(x, y)
    assert torch.equal(old.codebook, new.codebook)
    for name in ("vq_top", "vq_bottom"):
        assert type(getattr(MotionVQVAE(TokenizerConfig.preset("mocap")), name)) is Quantizer


def test_residual_stages_code_the_remainder():
    torch.manual_seed(2)
    rq = ResidualQuantizer(8, 4, 2)
    z = torch.randn(400, 4)
    for _ in range(40):
        rq.train()(z)
    rq.eval()
    q, idx, _ = rq(z)
    assert 0 <= int(idx.min()) and int(idx.max()) < 64
    assert torch.allclose(q, rq.codebook[idx], atol=1e-6)       # id -> the sum of its stages
    first = rq.quantizers[0].codebook[idx // 8]
    second = rq.quantizers[1].codebook[idx % 8]
    assert torch.allclose(q, first + second, atol=1e-6)
    # stage 2 codes what stage 1 left: the nearest of its codes to that remainder
    near = torch.cdist(z - first, rq.quantizers[1].codebook).argmin(1)
    assert torch.equal(near, idx % 8)
    # and the second stage lowers the error of the first alone
    assert (q - z).pow(2).mean() < 0.8 * (first - z).pow(2).mean()
    with pytest.raises(ValueError, match="mode must be 'product' or 'residual'"):
        make_quantizer(64, 4, 2, mode="sum")


def test_config_checks_the_groups():
    with pytest.raises(ValueError, match="k_bottom = 1000 with bottom_groups = 2"):
        TokenizerConfig(k_bottom=1000, bottom_groups=2)
    with pytest.raises(ValueError, match="bottom_groups must be a positive divisor"):
        TokenizerConfig(bottom_groups=3)                   # 64 channels
    with pytest.raises(ValueError, match="top_groups must be a positive divisor"):
        TokenizerConfig(top_groups=0)
    with pytest.raises(ValueError, match="group_mode must be"):
        TokenizerConfig(group_mode="sum")
    # residual stages each see all channels: 3 stages of 64 channels are fine
    assert TokenizerConfig(bottom_groups=3, k_bottom=512, group_mode="residual").bottom_groups == 3
    cfg = TokenizerConfig.preset("mocap", bottom_groups=2, k_bottom=4096)
    assert MotionVQVAE(cfg).vq_bottom.codes_per_group == 64


@pytest.fixture(scope="module")
def grouped(make_motion) -> Tokenizer:
    t = Tokenizer.create(TokenizerConfig.preset("tiny", bottom_groups=2, top_groups=2,
                                                **{**SMALL, "k_top": 9}), seed=0)
    rel, vel, _ = to_root_relative(make_motion(200))
    t.model.set_statistics(rel.reshape(len(rel), -1), vel)
    return t


def test_tokenizer_with_groups_encodes_decodes_and_eq1_holds(grouped, make_motion):
    j = make_motion(70, seed=2)
    top, bottom = grouped.encode(j)
    assert grouped.k_bottom == 16 and grouped.k_top == 9
    assert 0 <= bottom.min() and bottom.max() < 16 and top.max() < 9
    z_top, z_bottom = grouped.features(j)
    for z, cb, codes in ((z_top, grouped.codebook("top"), top),
                         (z_bottom, grouped.codebook("bottom"), bottom)):
        assert cb.shape == (len(cb), 16)
        np.testing.assert_array_equal(np.argmin(((z[:, None] - cb[None]) ** 2).sum(-1), 1),
                                      codes)
    assert grouped.decode(top, bottom).shape == (72, 24, 3)
    assert grouped.decode_code("bottom", 15).shape == (4, 24, 3)


def test_grouped_save_load_round_trip(grouped, tmp_path, make_motion):
    grouped.save(tmp_path / "full")
    grouped.save(tmp_path / "small", ema_state=False)
    j = make_motion(90, seed=5)
    codes = grouped.encode(j)
    for folder in ("full", "small"):
        back = Tokenizer.load(tmp_path / folder)
        assert back.config == grouped.config
        for a, b in zip(codes, back.encode(j)):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(grouped.decode(*codes), back.decode(*codes))
    vq = back.model.vq_bottom.quantizers[1]                 # EMA filled back on load
    assert torch.equal(vq.ema_sum, vq.codebook)


@pytest.mark.parametrize("mode", ["product", "residual"])
def test_overfit_with_two_groups_lowers_the_loss(make_motion, mode):
    torch.manual_seed(0)
    model = MotionVQVAE(TokenizerConfig.preset("tiny", bottom_groups=2, group_mode=mode,
                                               **SMALL))
    j = make_motion(128, seed=1)
    rel, vel, _ = to_root_relative(j)
    model.set_statistics(rel.reshape(128, -1), vel)
    x = torch.as_tensor(rel.reshape(4, 32, -1))
    v = torch.as_tensor(vel.reshape(4, 32, 3))
    model.train()
    for stage in ("top", "bottom"):
        model.set_stage(stage)
        opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], 1e-2)
        losses = []
        for _ in range(60):
            loss, _ = model.loss(x, v, stage)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
        bound = 0.85 if stage == "top" else 0.5
        assert np.mean(losses[-5:]) < bound * np.mean(losses[:3]), (stage, losses[:3], losses[-5:])
    assert model.vq_top.frozen and not model.vq_bottom.frozen
    assert not any(q.frozen for q in model.vq_bottom.quantizers)
    model.set_stage("top")
    assert all(q.frozen for q in model.vq_bottom.quantizers)


def test_stage2_encoder_trains_e1_and_leaves_the_top_codebook(make_motion):
    """``stage2_encoder``: stage 2 also trains E1; E2 and the top codebook stay frozen."""
    torch.manual_seed(0)
    model = MotionVQVAE(TokenizerConfig.preset("tiny", stage2_encoder=True, **SMALL))
    rel, vel, _ = to_root_relative(make_motion(128, seed=1))
    model.set_statistics(rel.reshape(128, -1), vel)
    x, v = torch.as_tensor(rel.reshape(4, 32, -1)), torch.as_tensor(vel.reshape(4, 32, 3))
    model.train()
    model.set_stage("top")
    model.loss(x, v, "top")                                # initialise the top codebook
    model.set_stage("bottom")
    assert all(p.requires_grad for p in model.enc_bottom.parameters())
    assert not any(p.requires_grad for p in model.enc_top.parameters())
    e1 = [p.detach().clone() for p in model.enc_bottom.parameters()]
    e2 = [p.detach().clone() for p in model.enc_top.parameters()]
    top_cb = model.vq_top.codebook.clone()
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], 1e-2)
    for _ in range(5):
        loss, _ = model.loss(x, v, "bottom")
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert any(not torch.equal(a, b) for a, b in zip(e1, model.enc_bottom.parameters()))
    assert all(torch.equal(a, b) for a, b in zip(e2, model.enc_top.parameters()))
    assert torch.equal(top_cb, model.vq_top.codebook)
