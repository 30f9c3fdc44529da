"""The interpolators' decoding settings: nucleus sampling (``top_p``), the minimum-change rule
(``max_hold``), their checks, and their path through a bundle's generation options
(docs/interpolator.md, "Real motion capture")."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from rdkit_dance.errors import InterpolatorError
from rdkit_dance.interpolator import (InterpolatorConfig, PoseInterpolator, check_decoding,
                                      decode_spans, interpolate_dance)

torch.set_num_threads(1)

K_TOP, K_BOT, D = 8, 24, 6


def make_model(level: str = "bottom", seed: int = 0) -> PoseInterpolator:
    cfg = InterpolatorConfig(level=level, codebook_size=K_TOP if level == "top" else K_BOT,
                             top_codebook_size=K_TOP, style_dim=D, n_layer=2, n_head=4,
                             n_embd=32, dropout=0.0, max_span=24, steps=4, batch_size=8)
    torch.manual_seed(seed)
    m = PoseInterpolator(cfg).double().eval()
    with torch.no_grad():       # random, not near-zero weights: every input moves the logits
        for p in m.parameters():
            p.normal_(0, 0.3)
    return m


def spans(seed: int = 3, n: int = 8):
    rng = np.random.default_rng(seed)
    lengths = rng.integers(6, 20, n)
    offsets = rng.integers(0, 4, n)
    tops = [rng.integers(0, K_TOP, (o + k - 1) // 4 + 1) for k, o in zip(lengths, offsets)]
    return dict(starts=rng.integers(0, K_BOT, n), ends=rng.integers(0, K_BOT, n),
                lengths=lengths, tops=tops, offsets=offsets, style=rng.normal(size=D))


def decode(m, **kw):
    s = spans()
    return decode_spans(m, s["starts"], s["ends"], s["lengths"], s["style"], s["tops"],
                        s["offsets"], **kw)


def same(a, b) -> bool:
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))


def test_temperature_zero_is_greedy_bitwise_whatever_top_k_and_top_p():
    m = make_model()
    greedy = decode(m)
    assert same(greedy, decode(m, temperature=0.0, top_k=3, top_p=0.5, seed=4))


def test_nucleus_sampling_is_seeded_and_a_tiny_nucleus_is_greedy():
    m = make_model()
    a = decode(m, temperature=1.0, top_p=0.9, seed=7)
    assert same(a, decode(m, temperature=1.0, top_p=0.9, seed=7))
    assert not same(a, decode(m, temperature=1.0, top_p=0.9, seed=8))
    # A nucleus that only the likeliest code fills leaves nothing to draw: greedy again.
    assert same(decode(m, temperature=1.0, top_p=1e-9, seed=7), decode(m))
    # top_p = 1 keeps every code: plain sampling.
    assert same(decode(m, temperature=1.0, top_p=1.0, seed=7), decode(m, temperature=1.0, seed=7))


def test_max_hold_caps_every_run_and_keeps_the_keys():
    m = make_model()
    s = spans()
    plain = decode(m)
    longest = lambda c: max(len(r) for r in np.split(c, np.nonzero(np.diff(c))[0] + 1))  # noqa
    assert max(longest(c[:-1]) for c in plain) > 2     # otherwise the test says nothing
    for h in (1, 2):
        out = decode(m, max_hold=h)
        for c, st, e, n in zip(out, s["starts"], s["ends"], s["lengths"]):
            assert c[0] == st and c[-1] == e and len(c) == n
            assert longest(c[:-1]) <= h                # p_end is forced, the rest obeys
    assert same(decode(m, max_hold=1000), plain)       # a cap no run reaches changes nothing


@pytest.mark.parametrize("kw, name", [
    ({"temperature": -0.5}, "temperature"), ({"temperature": float("nan")}, "temperature"),
    ({"top_k": 0}, "top_k"), ({"top_k": 2.5}, "top_k"),
    ({"top_p": 0.0}, "top_p"), ({"top_p": 1.5}, "top_p"),
    ({"repeat_penalty": -1.0}, "repeat_penalty"), ({"max_hold": 0}, "max_hold"),
    ({"max_hold": True}, "max_hold")])
def test_bad_decoding_settings_are_refused_naming_them(kw, name):
    with pytest.raises(InterpolatorError, match=name):
        decode(make_model(), **kw)
    with pytest.raises(InterpolatorError, match=name):
        check_decoding(**kw)


def test_interpolate_dance_passes_the_settings_to_both_levels():
    top, bot = make_model("top", 1), make_model("bottom", 2)
    frames = [0, 40, 90, 150, 199]
    km = [(1, 3), (4, 10), (2, 7), (6, 20), (0, 5)]
    kw = dict(style=np.random.default_rng(0).normal(size=D))
    g = interpolate_dance(top, bot, frames, km, 200, **kw)
    assert all(np.array_equal(x, y) for x, y in
               zip(g, interpolate_dance(top, bot, frames, km, 200, top_p=0.5, **kw)))
    t1, b1 = interpolate_dance(top, bot, frames, km, 200, max_hold=1, **kw)
    for codes, rate in ((t1, 16), (b1, 4)):
        keys = np.zeros(len(codes), bool)
        keys[[f // rate for f in frames]] = True
        rep = codes[1:] == codes[:-1]
        assert not (rep & ~keys[1:]).any()             # only a forced key may repeat
    s1 = interpolate_dance(top, bot, frames, km, 200, temperature=1.0, top_p=0.8, seed=3, **kw)
    s2 = interpolate_dance(top, bot, frames, km, 200, temperature=1.0, top_p=0.8, seed=3, **kw)
    assert all(np.array_equal(x, y) for x, y in zip(s1, s2))


def test_generation_options_store_read_and_check_the_new_settings():
    """A bundle's manifest may store interp_top_p and max_hold; generate reads them (same
    seed, same dance; a stored setting changes the dance); a bad value is refused with the
    option and where it came from named."""
    from rdkit_dance.bundle import load_bundle, sample_music_path
    from rdkit_dance.pipeline import generate, generation_options
    bundle = load_bundle()
    assert generation_options(bundle)["interp_top_p"] is None
    assert generation_options(bundle)["max_hold"] is None
    kw = dict(bundle=bundle, seed=0, max_duration=6.0)
    plain = generate(sample_music_path(), **kw)
    bundle.manifest = dict(bundle.manifest, generation={"max_hold": 1, "interp_top_p": 0.9,
                                                        "interp_temperature": 1.0})
    assert generation_options(bundle)["max_hold"] == 1
    a = generate(sample_music_path(), **kw)
    assert a.meta["generation"]["interp_top_p"] == 0.9
    assert np.array_equal(a.joints, generate(sample_music_path(), **kw).joints)
    assert not np.array_equal(a.bottom_codes, plain.bottom_codes)
    # temperature 0 over the stored sampling: greedy again, with the stored max_hold only.
    g = generate(sample_music_path(), generation={"interp_temperature": 0.0}, **kw)
    bundle.manifest = dict(bundle.manifest, generation={"max_hold": 1})
    assert np.array_equal(g.joints, generate(sample_music_path(), **kw).joints)
    for bad, where in (({"interp_top_p": 2.0}, "generation"), ({"max_hold": -1}, "generation"),
                       ({"neighbours": 1.5}, "generation"), ({"merge_similar": 3}, "generation")):
        with pytest.raises(InterpolatorError, match=f"{next(iter(bad))} in {where}"):
            generation_options(bundle, bad)
    bundle.manifest = dict(bundle.manifest, generation={"interp_temperature": -1})
    with pytest.raises(InterpolatorError, match="interp_temperature in the bundle's manifest"):
        generation_options(bundle)


def test_walk_seed_from_music_gives_each_song_its_own_walk_and_stays_seeded():
    """Off (the default), one seed walks the same key motions whatever the song (a shorter
    song gets a prefix); on, the key frames enter the walk's seed: another song, another
    walk, and the same song and seed still give the same dance."""
    from rdkit_dance.bundle import load_bundle, sample_music_path
    from rdkit_dance.pipeline import generate, generation_options, walk_seed
    bundle = load_bundle()
    nodes = lambda d: [tuple(n) for _, n, _ in d.meta["walk"]]  # noqa: E731
    song = sample_music_path()
    short, long_ = (generate(song, seed=0, bundle=bundle, max_duration=t) for t in (6.0, 9.0))
    assert nodes(long_)[:len(nodes(short))] == nodes(short)          # the same routine
    on = {"walk_seed_from_music": True}
    a, b = (generate(song, seed=0, bundle=bundle, max_duration=t, generation=on)
            for t in (6.0, 9.0))
    assert nodes(b)[:len(nodes(a))] != nodes(a)
    again = generate(song, seed=0, bundle=bundle, max_duration=6.0, generation=on)
    assert np.array_equal(a.joints, again.joints)
    opts = generation_options(bundle, on)
    assert walk_seed(0, a.key_frames, opts) == walk_seed(0, again.key_frames, opts) != 0
    assert walk_seed(0, a.key_frames, opts) != walk_seed(1, a.key_frames, opts)
    assert walk_seed(5, a.key_frames, generation_options(bundle)) == 5
    with pytest.raises(InterpolatorError, match="walk_seed_from_music in generation"):
        generation_options(bundle, {"walk_seed_from_music": "yes"})
    with pytest.raises(InterpolatorError, match="root_from_feet in generation must be true or"):
        generation_options(bundle, {"root_from_feet": 1})


def test_the_shipped_salsa_bundle_stores_the_mocap_generation_preset():
    """train all copies GENERATION_PRESETS[preset] into the manifest (root_from_feet as its
    check on the training clips decided); the shipped salsa bundle was updated through the
    same writer (its checksums verify on load)."""
    from rdkit_dance.bundle import load_bundle
    from rdkit_dance.interpolator import GENERATION_PRESETS
    from rdkit_dance.pipeline import generation_options
    salsa = load_bundle("salsa")
    assert salsa.manifest["preset"] == "mocap"
    assert salsa.manifest["generation"] == GENERATION_PRESETS["mocap"]
    opts = generation_options(salsa)
    assert opts["max_hold"] == 2 and opts["walk_seed_from_music"] is True
    # root_from_feet was checked on the training takes (train.bundle.check_root_from_feet)
    check = salsa.manifest["generation_checks"]["root_from_feet"]
    assert opts["root_from_feet"] is True and check["kept"] and check["clips"] == 22
