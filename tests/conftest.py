"""Fixtures shared by the test modules.

``make_motion(n_frames, seed)`` is the one synthetic motion the tokenizer and training tests
use: smoothly varying random poses put through forward kinematics, so bone lengths are the
skeleton's and the motion is as smooth as a dance (no frame-to-frame jitter for the
difference terms of the loss to chase).
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import pytest

from rdkit_dance.skeleton import forward_kinematics


def smooth_motion(n_frames: int, seed: int = 0) -> np.ndarray:
    """Random poses eased between keys every 15 frames, walking forward with a sway.

    Returns
    -------
    np.ndarray [shape=(n_frames, 24, 3)], float32
        Joint positions, metres; the root moves 0.01 m per frame along x and sways ±0.1 m
        along z.
    """
    rng = np.random.default_rng(seed)
    n_keys = max(2, n_frames // 15 + 2)
    keys = rng.normal(0.0, 0.3, (n_keys, 24, 3))       # axis-angle per joint, radians
    t = np.linspace(0, n_keys - 1, n_frames)
    i0 = np.minimum(t.astype(int), n_keys - 2)
    w = (t - i0)[:, None, None]
    w = w * w * (3 - 2 * w)                            # smoothstep: no velocity jumps at keys
    poses = (1 - w) * keys[i0] + w * keys[i0 + 1]
    trans = np.stack([np.linspace(0, 0.01 * n_frames, n_frames), np.zeros(n_frames),
                      0.1 * np.sin(np.arange(n_frames) / 20)], -1)
    return forward_kinematics(poses, trans).astype(np.float32)


@pytest.fixture(scope="session")
def make_motion() -> Callable[..., np.ndarray]:
    """:func:`smooth_motion`: ``make_motion(n_frames, seed=0) -> (T, 24, 3)`` joints."""
    return smooth_motion
