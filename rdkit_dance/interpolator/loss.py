"""What the interpolator learns and what it may see: the end-weighted loss (paper eq. 6) and
the joint causal attention mask (paper fig. 5).

* :func:`end_weight` is the weighting ``f(x) = alpha x^2 - alpha x + 1`` of eq. 6 and
  :func:`span_loss` the end-weighted cross entropy of a batch of spans;
* :func:`joint_attention_mask` is the mask of fig. 5 as an array (the network builds the same
  mask on tensors, batched and padded, in :mod:`.network`).

Their pictures are in :mod:`.plots`; the training that uses the loss is in
:mod:`rdkit_dance.train.interpolator`.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

__all__ = ["end_weight", "span_loss", "joint_attention_mask"]


def end_weight(x: Any, alpha: float = 2.0) -> Any:
    """The paper's loss weighting ``f(x) = alpha x^2 - alpha x + 1`` (eq. 6).

    1 at both ends of a span (x = 0 and 1), ``1 - alpha/4`` in the middle (x = 0.5).
    Works on floats, numpy arrays and tensors.
    """
    return alpha * x * x - alpha * x + 1.0


def span_loss(logits: torch.Tensor, targets: torch.Tensor, n_codes: torch.Tensor,
              alpha: float = 2.0) -> torch.Tensor:
    """End-weighted cross entropy of a batch of spans (paper eq. 6).

    ``L = 1/N sum_{n=0}^{N-1} CE(p_hat_n, p_n) * f(n / (N-1))`` per span, averaged over spans.

    Parameters
    ----------
    logits : torch.Tensor [shape=(B, L, K)]
        Predictions for ``m_0 .. m_{L-1}`` (L >= the longest N; the rest is padding).
    targets : torch.Tensor [shape=(B, L)], long
        True codes; entries at ``n >= N`` are ignored.
    n_codes : torch.Tensor [shape=(B,)], long
        Span lengths N >= 2.
    alpha : float

    Returns
    -------
    torch.Tensor, scalar
    """
    B, L, K = logits.shape
    ce = F.cross_entropy(logits.reshape(B * L, K), targets.reshape(B * L).clamp(min=0),
                         reduction="none").view(B, L)
    n = torch.arange(L, device=logits.device)[None].to(logits.dtype)
    denom = (n_codes - 1).clamp(min=1)[:, None].to(logits.dtype)
    valid = n < n_codes[:, None]
    w = end_weight(n / denom, alpha) * valid
    return ((ce * w).sum(1) / n_codes.to(logits.dtype)).mean()


def joint_attention_mask(n_style: int, n_top: int, n_b: int, attention: str = "joint") -> np.ndarray:
    """Which query may attend to which key, for the sequence ``[S | T | B]`` (paper fig. 5).

    Parameters
    ----------
    n_style : int
        0 or 1 (the S token).
    n_top : int
        Number of T tokens (0 for the top model).
    n_b : int
        Number of B tokens (``p_start, p_end, m_0 ...``).
    attention : {'joint', 'plain'}
        ``'plain'``: one causal mask over the whole sequence minus T->B (T is dropped from
        the bottom model's input in that ablation; here its rows/cols stay for drawing).

    Returns
    -------
    np.ndarray [shape=(L, L)], bool
        ``mask[q, k]`` is True where query q sees key k; ``L = n_style + n_top + n_b``.
    """
    P = n_style + n_top
    L = P + n_b
    m = np.zeros((L, L), dtype=bool)
    if attention == "joint":
        m[:P, :P] = True                                   # S and T: full among themselves
        m[P:, :P] = True                                   # B sees S and T
        m[P:, P:] = np.tril(np.ones((n_b, n_b), bool))     # B causal; S/T never see B
    elif attention == "plain":
        m[:, :] = np.tril(np.ones((L, L), bool))
        m[P:, n_style:P] = False                           # no T -> B fusion
    else:
        raise ValueError(f"attention must be 'joint' or 'plain', got {attention!r}")
    return m
