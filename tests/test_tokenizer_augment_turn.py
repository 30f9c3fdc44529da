"""``TokenizerConfig.augment_turn``: the range of the training windows' random turns."""
from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from rdkit_dance.datasets import load_corpus, sample_corpus_path  # noqa: E402
from rdkit_dance.skeleton import JOINT_INDEX  # noqa: E402
from rdkit_dance.train import MotionWindows  # noqa: E402
from rdkit_dance.vqvae import TokenizerConfig  # noqa: E402


def _facing(rel: torch.Tensor) -> np.ndarray:
    """Heading (radians) of every frame of (B, W, 72) windows, from the hips."""
    j = rel.reshape(*rel.shape[:2], 24, 3).numpy()
    across = j[..., JOINT_INDEX["lhip"], :] - j[..., JOINT_INDEX["rhip"], :]
    return np.arctan2(across[..., 2], across[..., 0])


def _windows(**kw):
    clips = load_corpus(sample_corpus_path()).train
    return MotionWindows(clips, 64, 16, 0, 60, **kw).batcher(0)(5)


def test_full_turns_are_the_old_batches_and_small_turns_stay_in_range():
    plain = _windows()
    full = _windows(augment=True)
    assert torch.equal(full["rel"], _windows(augment=True, augment_turn=360.0)["rel"])
    # 0 degrees: every window is the plain one or its mirror image (x -> -x, left <-> right)
    mirror = _windows(augment=True, augment_turn=0.0)
    a = plain["rel"].reshape(16, 64, 24, 3)
    b = mirror["rel"].reshape(16, 64, 24, 3)
    same = (a - b).abs().amax((1, 2, 3)) < 1e-6
    assert 0 < int(same.sum()) < 16                       # some mirrored, some not
    assert torch.allclose(a[~same][..., 1].sort(-1).values, b[~same][..., 1].sort(-1).values)
    assert torch.equal(plain["vel"][same], mirror["vel"][same])
    # 30 degrees: the same windows mirrored (the same draws), the others turned by a constant
    # angle of at most 15 degrees
    small = _windows(augment=True, augment_turn=30.0)
    delta = np.angle(np.exp(1j * (_facing(small["rel"]) - _facing(plain["rel"]))))[same.numpy()]
    assert np.abs(delta).max() <= np.radians(15.0) + 1e-4
    assert np.allclose(delta, delta[:, :1], atol=1e-4) and np.abs(delta).max() > 0
    turned = np.angle(np.exp(1j * (_facing(full["rel"]) - _facing(plain["rel"]))))
    assert np.abs(turned).max() > np.radians(15.0)         # any angle without the option


def test_augment_turn_out_of_range_is_refused():
    with pytest.raises(ValueError, match="augment_turn must be in"):
        TokenizerConfig(augment=True, augment_turn=400.0)
    with pytest.raises(ValueError, match="augment_turn must be in"):
        TokenizerConfig(augment_turn=-1.0)
