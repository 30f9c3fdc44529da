"""The conditional pose-interpolation network with joint causal attention (paper 2.3, SPEC 5).

Two transformers of the same shape fill in the motion between key motions, coarse to fine:

* the **top model** generates the top codes (3.75 Hz) of a span between two key motions from
  the style vector S;
* the **bottom model** generates the bottom codes (15 Hz) of a span from S and the span's top
  codes T.

Input, concatenated along time (paper fig. 4)::

    [ S | T_0 .. T_{t-1} | p_start  p_end  m_0 .. m_{N-2} ]      (T: bottom model only)
      prefix (style, top)  B: the codes of the span

and the output at ``p_end`` predicts ``m_0``, the output at ``m_{n-1}`` predicts ``m_n``; a span
of N codes has ``m_0 = p_start`` and ``m_{N-1} = p_end``, which decoding forces. **Joint causal
attention** (paper fig. 5, :func:`joint_attention_mask`): B is causal among itself, S and T
attend fully among themselves, B attends to S and T, S and T never attend to B. Because the
prefix never sees B, its keys and values are computed once per span and cached; every span of a
dance is independent given its key motions, so all of them decode as one padded batch with a
key/value cache (:func:`decode_spans`).

Beyond the paper (SPEC 5): every B position carries a *time-to-arrival* embedding, the number
of codes left until ``p_end`` (as in robust motion in-betweening), so the model knows how far
the target is; the loss is the paper's end-weighted cross entropy (eq. 6)
``mean_n CE_n * f(n/(N-1))``, ``f(x) = a x^2 - a x + 1`` (:func:`end_weight`).

**Top spans and collisions** (the decision SPEC 5 leaves open, see :func:`plan_top_keys`): the
top sequence is one code per 16-frame slot for the whole dance, decided once. A key motion at
frame f claims top slot ``f // 16``; when several consecutive key frames fall into one slot
(common: 3.75 Hz is one or two top codes per beat), the key whose frame is nearest the slot's
centre keeps the slot (ties: the earlier one) and the others' top codes are dropped (their
bottom codes stay exact). Top spans run between consecutive *distinct* key slots. Each bottom
span reads the slice of that global top sequence covering it, so two bottom spans in one top
slot see the same top code and the bottom level always has a consistent top context.

Preset ``paper``: 12 layers and 512 channels as in the paper, but **8 heads of 64** channels
instead of the paper's 12 (512 is not divisible by 12).

Training (spans between beats, batches, held-out accuracy, ``rdkit-dance train
interpolator``) is in :mod:`rdkit_dance.interpolator_train`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from .checkpoint import CheckpointError, load_checkpoint, load_weights, save_checkpoint
from .vqvae import BOTTOM_RATE, TOP_RATE  # motion frames per code (SPEC 3: 3.75 / 15 Hz)
from .errors import InterpolatorError

__all__ = ["InterpolatorConfig", "PoseInterpolator", "InterpolatorError", "end_weight",
           "span_loss", "joint_attention_mask", "decode_spans", "plan_top_keys",
           "interpolate_dance", "load_interpolators", "KVCache", "plot_attention_mask",
           "plot_end_weight", "TOP_RATE", "BOTTOM_RATE"]

#: Bottom codes per top code.
RATIO = TOP_RATE // BOTTOM_RATE

CHECKPOINT_KIND = "interpolator"
METRICS_FILE = "metrics.json"

# Roles of the tokens (a learned embedding each).
_ROLE_STYLE, _ROLE_TOP, _ROLE_START, _ROLE_END, _ROLE_GEN = range(5)


@dataclass(frozen=True)
class InterpolatorConfig:
    """Shape and training settings of one pose interpolator (top or bottom level).

    Attributes
    ----------
    level : {'top', 'bottom'}
        Which code level it generates; only ``'bottom'`` reads top codes T.
    codebook_size : int
        Codes it generates (K_top for the top model, K_bottom for the bottom one).
    top_codebook_size : int
        K_top, the codes T are drawn from (bottom level only).
    style_dim : int
        Length of the style vector S (the style encoder's ``dim``).
    n_layer, n_head, n_embd : int
        Transformer depth, heads, channels (``n_embd % n_head == 0``).
    dropout : float
    max_span : int
        Longest span, in codes of this level, including both key motions.
    alpha : float
        End weighting of the loss (eq. 6), ``0 <= alpha < 4``; 0 is plain cross entropy.
    attention : {'joint', 'plain'}
        ``'joint'`` is the paper's joint causal attention. ``'plain'`` is the Table 3 ablation:
        plain causal attention over ``[S, B]`` with no T -> B fusion (T is not fed at all).
    use_style : bool
        ``False`` is the Table 3 ablation without the style vector (no S token).
    steps, batch_size, lr : int, int, float
        AdamW steps, spans per step, learning rate.
    """

    level: str = "bottom"
    codebook_size: int = 512
    top_codebook_size: int = 256
    style_dim: int = 64
    n_layer: int = 2
    n_head: int = 4
    n_embd: int = 64
    dropout: float = 0.1
    max_span: int = 48
    alpha: float = 2.0
    attention: str = "joint"
    use_style: bool = True
    steps: int = 800
    batch_size: int = 64
    lr: float = 1e-3

    def __post_init__(self) -> None:
        if self.level not in ("top", "bottom"):
            raise ValueError(f"InterpolatorConfig.level must be 'top' or 'bottom', got {self.level!r}")
        if self.attention not in ("joint", "plain"):
            raise ValueError("InterpolatorConfig.attention must be 'joint' or 'plain', "
                             f"got {self.attention!r}")
        if self.n_embd % self.n_head:
            raise ValueError(f"n_embd={self.n_embd} is not divisible by n_head={self.n_head}")
        if not 0.0 <= self.alpha < 4.0:
            raise ValueError(f"alpha must be in [0, 4) so the loss weights stay positive "
                             f"(paper eq. 6), got {self.alpha}")
        if self.max_span < 2:
            raise ValueError(f"max_span must be at least 2 (both key motions), got {self.max_span}")
        for name in ("codebook_size", "top_codebook_size", "style_dim", "n_layer"):
            if getattr(self, name) <= 0:
                raise ValueError(f"InterpolatorConfig.{name} must be positive")

    @property
    def uses_top(self) -> bool:
        """Whether T tokens are part of the input (bottom level, joint attention)."""
        return self.level == "bottom" and self.attention == "joint"

    @property
    def max_top(self) -> int:
        """Most top codes a bottom span of ``max_span`` codes can touch (any phase)."""
        return (self.max_span + RATIO - 2) // RATIO + 1

    @property
    def rate(self) -> int:
        """Motion frames per code at this level."""
        return TOP_RATE if self.level == "top" else BOTTOM_RATE

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> "InterpolatorConfig":
        """``'tiny'`` (2 CPU cores, minutes) or ``'paper'`` (12 layers, 512 channels,
        8 heads of 64 since 512 is not divisible by the paper's 12; lr 3e-5 as in the paper).
        Codebook sizes and ``style_dim`` come from the tokenizer and style encoder.

        The top model gets half the bottom model's steps in ``tiny``: at 3.75 Hz a span between
        beats has only 0-2 interior top codes, and more steps only overfit a small corpus."""
        level = overrides.get("level", cls.level)
        presets = {
            "tiny": dict(n_layer=2, n_head=4, n_embd=64, dropout=0.1, max_span=48,
                         steps=400 if level == "top" else 800, batch_size=64, lr=1e-3),
            "paper": dict(n_layer=12, n_head=8, n_embd=512, dropout=0.1, max_span=128,
                          steps=100_000, batch_size=64, lr=3e-5),
        }
        if name not in presets:
            raise ValueError(f"unknown interpolator preset {name!r}; choose one of {sorted(presets)}")
        return cls(**{**presets[name], **overrides})


# -- loss --------------------------------------------------------------------------------------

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


# -- the attention mask ------------------------------------------------------------------------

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


def plot_attention_mask(n_style: int = 1, n_top: int = 3, n_b: int = 6,
                        attention: str = "joint", ax: Any = None) -> Any:
    """Draw :func:`joint_attention_mask` as the paper's figure 5: rows are queries, columns
    keys, dark = may attend; the S / T / B blocks are outlined and labelled.

    Returns
    -------
    matplotlib Axes
    """
    import matplotlib.pyplot as plt
    m = joint_attention_mask(n_style, n_top, n_b, attention)
    if ax is None:
        _, ax = plt.subplots(figsize=(4, 4))
    ax.imshow(m, cmap="Blues", vmin=0, vmax=1.3, interpolation="nearest")
    labels = (["S"] * n_style + [f"T{i}" for i in range(n_top)] + ["p_start", "p_end"]
              + [f"m{i}" for i in range(max(0, n_b - 2))])[:len(m)]
    ax.set_xticks(range(len(m)), labels, rotation=90, fontsize=8)
    ax.set_yticks(range(len(m)), labels, fontsize=8)
    ax.set_xlabel("key (attended to)")
    ax.set_ylabel("query")
    edges = np.cumsum([0, n_style, n_top, n_b]) - 0.5
    for e in edges[1:-1]:
        ax.axhline(e, color="#d04030", lw=1.5)
        ax.axvline(e, color="#d04030", lw=1.5)
    blocks = [(name, (a + b) / 2) for name, a, b in
              (("S", edges[0], edges[1]), ("T", edges[1], edges[2]), ("B", edges[2], edges[3]))
              if b > a]
    top = ax.secondary_xaxis("top")
    top.set_xticks([c for _, c in blocks], [n for n, _ in blocks], color="#d04030",
                   fontsize=11, fontweight="bold")
    top.tick_params(length=0)
    ax.set_title("joint causal attention (paper fig. 5)" if attention == "joint" else
                 "plain causal attention, no T -> B (Table 3)",
                 fontsize=10)
    return ax


def plot_end_weight(alphas: Sequence[float] = (0.0, 1.0, 2.0, 3.0), ax: Any = None) -> Any:
    """Plot the loss weighting ``f(x) = alpha x^2 - alpha x + 1`` (eq. 6) for some alphas.

    Returns
    -------
    matplotlib Axes
    """
    import matplotlib.pyplot as plt
    if ax is None:
        _, ax = plt.subplots(figsize=(4, 3))
    x = np.linspace(0, 1, 101)
    for a in alphas:
        ax.plot(x, end_weight(x, a), label=f"alpha = {a:g}" + (" (paper)" if a == 2 else ""))
    ax.set_xlabel("n / (N - 1): position in the span")
    ax.set_ylabel("weight f(x) of the cross entropy")
    ax.set_ylim(0, 1.1)
    ax.legend(fontsize=8)
    return ax


# -- the network -------------------------------------------------------------------------------

class _Attention(nn.Module):
    """Multi-head self-attention written out so the key/value cache is explicit (eq. 5)."""

    def __init__(self, config: InterpolatorConfig) -> None:
        super().__init__()
        self.n_head = config.n_head
        self.head_dim = config.n_embd // config.n_head
        self.qkv = nn.Linear(config.n_embd, 3 * config.n_embd)
        self.proj = nn.Linear(config.n_embd, config.n_embd)
        self.attn_drop = nn.Dropout(config.dropout)

    def forward(self, x: torch.Tensor, allowed: torch.Tensor,
                past: tuple[torch.Tensor, torch.Tensor] | None = None
                ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """``x`` (B, l, C) new tokens; ``allowed`` (B, l, P + l) over past + new keys."""
        B, l, C = x.shape
        q, k, v = self.qkv(x).view(B, l, 3, self.n_head, self.head_dim).permute(2, 0, 3, 1, 4)
        if past is not None:
            k = torch.cat([past[0], k], dim=2)
            v = torch.cat([past[1], v], dim=2)
        att = (q @ k.transpose(-2, -1)) / math.sqrt(self.head_dim)
        att = att.masked_fill(~allowed[:, None], float("-inf"))
        att = self.attn_drop(att.softmax(dim=-1))
        y = (att @ v).transpose(1, 2).reshape(B, l, C)
        return self.proj(y), (k, v)


class _Block(nn.Module):
    """Pre-norm transformer layer (attention, then a 4x MLP)."""

    def __init__(self, config: InterpolatorConfig) -> None:
        super().__init__()
        self.ln1 = nn.LayerNorm(config.n_embd)
        self.attn = _Attention(config)
        self.ln2 = nn.LayerNorm(config.n_embd)
        self.mlp = nn.Sequential(nn.Linear(config.n_embd, 4 * config.n_embd), nn.GELU(),
                                 nn.Linear(4 * config.n_embd, config.n_embd),
                                 nn.Dropout(config.dropout))
        self.drop = nn.Dropout(config.dropout)

    def forward(self, x, allowed, past=None):
        a, kv = self.attn(self.ln1(x), allowed, past)
        x = x + self.drop(a)
        return x + self.mlp(self.ln2(x)), kv


@dataclass
class KVCache:
    """Keys and values of every layer for the tokens seen so far.

    ``kv[i]`` is ``(k, v)``, each (B, heads, P + n_b, head_dim); ``prefix_valid`` (B, P) marks
    real S/T tokens (T is right-padded in a batch); ``n_b`` is how many B tokens are cached.
    """

    kv: list
    prefix_valid: torch.Tensor
    n_b: int = 0


class PoseInterpolator(nn.Module):
    """One level of the conditional pose-interpolation network.

    Parameters
    ----------
    config : InterpolatorConfig
    """

    def __init__(self, config: InterpolatorConfig) -> None:
        super().__init__()
        self.config = config
        C = config.n_embd
        self.code_emb = nn.Embedding(config.codebook_size, C)
        self.role_emb = nn.Embedding(5, C)
        self.pos_emb = nn.Embedding(config.max_span + 1, C)      # index j within B
        self.tta_emb = nn.Embedding(config.max_span + 1, C)      # codes left until p_end
        if config.level == "bottom":
            # Which top slot of the span a B position falls in; the T tokens carry the same
            # embedding, so attention can line each bottom position up with its top code.
            self.slot_emb = nn.Embedding(config.max_top, C)
        if config.uses_top:
            self.top_emb = nn.Embedding(config.top_codebook_size, C)
        if config.use_style:
            self.style_proj = nn.Linear(config.style_dim, C)
        self.drop = nn.Dropout(config.dropout)
        self.blocks = nn.ModuleList([_Block(config) for _ in range(config.n_layer)])
        self.ln_f = nn.LayerNorm(C)
        self.head = nn.Linear(C, config.codebook_size)
        self.apply(self._init)

    @staticmethod
    def _init(m: nn.Module) -> None:
        if isinstance(m, nn.Linear):
            nn.init.normal_(m.weight, std=0.02)
            nn.init.zeros_(m.bias)
        elif isinstance(m, nn.Embedding):
            nn.init.normal_(m.weight, std=0.02)

    # -- embeddings --------------------------------------------------------------------------
    def _prefix(self, style: torch.Tensor | None, top: torch.Tensor | None,
                top_len: torch.Tensor | None, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
        """S and T tokens: ``(h (B, P, C), valid (B, P) bool)``."""
        cfg = self.config
        dev = self.head.weight.device
        parts, valid = [], []
        if cfg.use_style:
            if style is None:
                raise InterpolatorError("this interpolator was trained with a style vector; "
                                        "pass style (use_style=False models take none)")
            s = self.style_proj(style.to(self.head.weight.dtype)) + self.role_emb.weight[_ROLE_STYLE]
            parts.append(s[:, None])
            valid.append(torch.ones(batch, 1, dtype=torch.bool, device=dev))
        if cfg.uses_top:
            if top is None:
                raise InterpolatorError("the bottom model needs the span's top codes")
            n_t = top.shape[1]
            slots = torch.arange(n_t, device=dev).clamp(max=cfg.max_top - 1)
            t = (self.top_emb(top.clamp(min=0)) + self.slot_emb(slots)[None]
                 + self.role_emb.weight[_ROLE_TOP])
            parts.append(t)
            valid.append(torch.arange(n_t, device=dev)[None] < top_len[:, None])
        if not parts:
            return (torch.zeros(batch, 0, cfg.n_embd, device=dev, dtype=self.head.weight.dtype),
                    torch.zeros(batch, 0, dtype=torch.bool, device=dev))
        return torch.cat(parts, 1), torch.cat(valid, 1)

    def _b_tokens(self, tokens: torch.Tensor, start: int, n_codes: torch.Tensor,
                  offset: torch.Tensor | None) -> torch.Tensor:
        """B tokens at positions ``start .. start + l - 1``: code + role + position +
        time-to-arrival (+ top slot). ``tokens`` (B, l) -> (B, l, C)."""
        cfg = self.config
        dev = tokens.device
        j = torch.arange(start, start + tokens.shape[1], device=dev)
        role = torch.full_like(j, _ROLE_GEN)
        role[j == 0] = _ROLE_START
        role[j == 1] = _ROLE_END
        # B position j predicts m_{j-1}; codes left from there to p_end = (N-1) - (j-1) = N - j.
        tta = (n_codes[:, None] - j[None]).clamp(0, cfg.max_span)
        h = (self.code_emb(tokens) + self.role_emb(role)[None]
             + self.pos_emb(j.clamp(max=cfg.max_span))[None] + self.tta_emb(tta))
        if cfg.level == "bottom":
            off = torch.zeros_like(n_codes) if offset is None else offset
            target = (j - 1).clamp(min=0)
            slot = ((off[:, None] + target[None]) // RATIO).clamp(max=cfg.max_top - 1)
            h = h + self.slot_emb(slot)
        return h

    # -- full recomputation (training) -------------------------------------------------------
    def forward(self, tokens: torch.Tensor, n_codes: torch.Tensor, style: torch.Tensor | None = None,
                top: torch.Tensor | None = None, top_len: torch.Tensor | None = None,
                offset: torch.Tensor | None = None, return_prefix: bool = False) -> Any:
        """Logits for every B position, recomputing everything (teacher forcing).

        Parameters
        ----------
        tokens : torch.Tensor [shape=(B, l)], long
            ``[p_start, p_end, m_0, ..., m_{l-3}]`` (right-padded with any valid code).
        n_codes : torch.Tensor [shape=(B,)], long
            Span lengths N (number of codes ``m_0 .. m_{N-1}``).
        style : torch.Tensor [shape=(B, style_dim)], optional
        top : torch.Tensor [shape=(B, t)], long, optional
            The span's top codes (bottom model), right-padded; ``top_len`` (B,) real counts.
        offset : torch.Tensor [shape=(B,)], long, optional
            Bottom model: ``start_code % 4``, where the span starts inside its first top slot.

        return_prefix : bool
            Also return the final hidden states of the S/T tokens (B, P, C) (to check that
            they never depend on B).

        Returns
        -------
        torch.Tensor [shape=(B, l, K)]
            ``logits[:, j]`` predicts ``m_{j-1}`` for j >= 1 (j = 0 is unused).
        """
        B, l = tokens.shape
        prefix, valid = self._prefix(style, top, top_len, B)
        P = prefix.shape[1]
        x = torch.cat([prefix, self._b_tokens(tokens, 0, n_codes, None if offset is None else offset)], 1)
        L = P + l
        dev = tokens.device
        allowed = torch.zeros(B, L, L, dtype=torch.bool, device=dev)
        eye = torch.eye(P, dtype=torch.bool, device=dev)
        allowed[:, :P, :P] = valid[:, None, :] | eye              # S/T among themselves
        allowed[:, P:, :P] = valid[:, None, :]                    # B -> S, T
        allowed[:, P:, P:] = torch.tril(torch.ones(l, l, dtype=torch.bool, device=dev))
        x = self.drop(x)
        for block in self.blocks:
            x, _ = block(x, allowed)
        logits = self.head(self.ln_f(x[:, P:]))
        return (logits, x[:, :P]) if return_prefix else logits

    # -- cached decoding ---------------------------------------------------------------------
    def init_cache(self, batch: int, style: torch.Tensor | None = None,
                   top: torch.Tensor | None = None, top_len: torch.Tensor | None = None) -> KVCache:
        """Run the prefix (S, T) once and keep its keys/values. S and T never attend to B
        (joint causal attention), so these never change while B is generated."""
        prefix, valid = self._prefix(style, top, top_len, batch)
        P = prefix.shape[1]
        eye = torch.eye(P, dtype=torch.bool, device=prefix.device)
        allowed = valid[:, None, :] | eye
        x = self.drop(prefix)
        kv = []
        for block in self.blocks:
            x, layer_kv = block(x, allowed)
            kv.append(layer_kv)
        return KVCache(kv=kv, prefix_valid=valid, n_b=0)

    def step(self, cache: KVCache, tokens: torch.Tensor, n_codes: torch.Tensor,
             offset: torch.Tensor | None = None) -> torch.Tensor:
        """Feed the next ``l`` B tokens (B, l) and return their logits (B, l, K); the cache
        grows by ``l``. Equal to :meth:`forward` on the whole sequence (tested)."""
        B, l = tokens.shape
        start = cache.n_b
        x = self.drop(self._b_tokens(tokens, start, n_codes, offset))
        P = cache.prefix_valid.shape[1]
        dev = tokens.device
        q = torch.arange(start, start + l, device=dev)
        k = torch.arange(start + l, device=dev)
        causal = (k[None] <= q[:, None])[None].expand(B, l, start + l)
        allowed = torch.cat([cache.prefix_valid[:, None, :].expand(B, l, P), causal], 2)
        for i, block in enumerate(self.blocks):
            x, cache.kv[i] = block(x, allowed, cache.kv[i])
        cache.n_b = start + l
        return self.head(self.ln_f(x))

    @torch.no_grad()
    def generate(self, p_start: torch.Tensor, p_end: torch.Tensor, n_codes: torch.Tensor,
                 style: torch.Tensor | None = None, top: torch.Tensor | None = None,
                 top_len: torch.Tensor | None = None, offset: torch.Tensor | None = None,
                 temperature: float = 0.0, top_k: int | None = None,
                 generator: torch.Generator | None = None) -> torch.Tensor:
        """Decode a padded batch of spans with the key/value cache.

        Greedy argmax (paper eq. 4) when ``temperature == 0``; otherwise samples from
        ``softmax(logits / temperature)`` restricted to the ``top_k`` most likely codes, with
        ``generator`` for reproducibility. ``m_0 = p_start`` and ``m_{N-1} = p_end`` always.

        Returns
        -------
        torch.Tensor [shape=(B, max N)], long
            Codes per span; entries at ``n >= N`` are -1.
        """
        was = self.training
        self.eval()
        B = p_start.shape[0]
        n_max = int(n_codes.max())
        out = torch.full((B, n_max), -1, dtype=torch.long, device=p_start.device)
        out[:, 0] = p_start
        if n_max > 2:
            cache = self.init_cache(B, style, top, top_len)
            logits = self.step(cache, torch.stack([p_start, p_end, p_start], 1), n_codes, offset)[:, -1]
            for t in range(1, n_max - 1):
                m_t = _pick(logits, temperature, top_k, generator)
                out[:, t] = m_t
                if t < n_max - 2:
                    logits = self.step(cache, m_t[:, None], n_codes, offset)[:, -1]
        # Force the end (and clear padding) last, so it overrides whatever was sampled there.
        n = torch.arange(n_max, device=out.device)[None]
        out = torch.where(n == (n_codes[:, None] - 1), p_end[:, None], out)
        out = torch.where(n >= n_codes[:, None], torch.full_like(out, -1), out)
        self.train(was)
        return out

    # -- files -------------------------------------------------------------------------------
    def save(self, path: str | Path, extra: dict | None = None) -> Path:
        """Write the model atomically (kind ``'interpolator'``, config inside)."""
        return save_checkpoint(path, CHECKPOINT_KIND, self.config, {"model": self.state_dict()},
                               extra or {})

    @classmethod
    def load(cls, path: str | Path, map_location: str = "cpu") -> "PoseInterpolator":
        """Read a model written by :meth:`save`.

        Raises
        ------
        CheckpointError
            Missing, corrupt, another kind, or weights that do not fit the stored config.
        """
        config, state, _ = load_checkpoint(path, CHECKPOINT_KIND, InterpolatorConfig, map_location)
        return load_weights(cls(config), state, path)


def _pick(logits: torch.Tensor, temperature: float, top_k: int | None,
          generator: torch.Generator | None) -> torch.Tensor:
    """Next code per row: argmax (eq. 4) or temperature/top-k sampling."""
    if temperature <= 0:
        return logits.argmax(-1)
    logits = logits.float() / temperature
    if top_k is not None and top_k < logits.shape[-1]:
        kth = torch.topk(logits, top_k, dim=-1).values[:, -1:]
        logits = logits.masked_fill(logits < kth, float("-inf"))
    return torch.multinomial(logits.softmax(-1), 1, generator=generator)[:, 0]


def load_interpolators(folder: str | Path) -> tuple[PoseInterpolator, PoseInterpolator]:
    """``(top_model, bottom_model)`` from a folder written by :func:`rdkit_dance.interpolator_train.train_interpolator`
    (``top.pt``, ``bottom.pt``)."""
    folder = Path(folder)
    top, bottom = PoseInterpolator.load(folder / "top.pt"), PoseInterpolator.load(folder / "bottom.pt")
    if top.config.level != "top" or bottom.config.level != "bottom":
        raise CheckpointError(f"{folder}: top.pt/bottom.pt hold levels {top.config.level!r}/"
                              f"{bottom.config.level!r}")
    return top, bottom


# -- decoding spans ----------------------------------------------------------------------------

def _check_codes(name: str, codes: np.ndarray, size: int) -> np.ndarray:
    arr = np.asarray(codes)
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.isfinite(arr)) or not np.array_equal(arr, np.round(arr)):
            raise InterpolatorError(f"{name} must be integer codes, got dtype {arr.dtype}")
    arr = arr.astype(np.int64)
    bad = (arr < 0) | (arr >= size)
    if bad.any():
        raise InterpolatorError(f"{name}: code {int(arr[bad].flat[0])} is outside the codebook "
                                f"(valid codes are 0..{size - 1})")
    return arr


def decode_spans(model: PoseInterpolator, starts: Sequence[int], ends: Sequence[int],
                 lengths: Sequence[int], style: np.ndarray | None = None,
                 tops: Sequence[np.ndarray] | None = None, offsets: Sequence[int] | None = None,
                 batch_size: int | None = None, temperature: float = 0.0, top_k: int | None = None,
                 seed: int | None = None) -> list[np.ndarray]:
    """Fill in spans between key codes, all in padded batches with a key/value cache.

    Parameters
    ----------
    model : PoseInterpolator
    starts, ends : sequence of int [length S]
        Key codes ``p_start`` and ``p_end`` of each span.
    lengths : sequence of int [length S]
        Codes per span N, both keys included (N >= 2, N <= ``max_span``).
    style : np.ndarray [shape=(style_dim,) or (S, style_dim)], optional
        Required unless the model was trained with ``use_style=False``.
    tops : sequence of np.ndarray, optional
        Bottom model: the top codes covering each span (``offset`` and N fix how many:
        ``(offset + N - 1) // 4 + 1``).
    offsets : sequence of int, optional
        Bottom model: ``start_code % 4`` of each span.
    batch_size : int, optional
        Spans per batch; ``None`` decodes all at once, 1 one at a time.
    temperature, top_k, seed
        Sampling (see :meth:`PoseInterpolator.generate`); ``temperature=0`` is greedy.

    Returns
    -------
    list of np.ndarray [shape=(N_i,)], int64
        ``out[i][0] == starts[i]`` and ``out[i][-1] == ends[i]``.

    Raises
    ------
    InterpolatorError
        Span shorter than 2 or longer than ``max_span``, codes outside a codebook, missing or
        wrong-sized style or top codes.
    """
    cfg = model.config
    n_spans = len(lengths)
    if len(starts) != n_spans or len(ends) != n_spans:
        raise InterpolatorError(f"starts, ends and lengths differ in length "
                                f"({len(starts)}, {len(ends)}, {n_spans})")
    if n_spans == 0:
        return []
    lengths_a = np.asarray(lengths, dtype=np.int64)
    short = np.nonzero(lengths_a < 2)[0]
    if short.size:
        raise InterpolatorError(f"span {short[0]} has length {lengths_a[short[0]]}: a span holds "
                                "both key motions, so it needs at least 2 codes")
    long_ = np.nonzero(lengths_a > cfg.max_span)[0]
    if long_.size:
        raise InterpolatorError(f"span {long_[0]} has {lengths_a[long_[0]]} {cfg.level} codes; "
                                f"this model handles at most max_span={cfg.max_span} (add key "
                                "frames or train with a larger max_span)")
    starts_a = _check_codes("starts", starts, cfg.codebook_size)
    ends_a = _check_codes("ends", ends, cfg.codebook_size)
    style_t = None
    if cfg.use_style:
        if style is None:
            raise InterpolatorError("style is required: this interpolator was trained with a "
                                    "style vector (get one from StyleEncoder.style_for_genre)")
        st = np.asarray(style, dtype=np.float32)
        if st.ndim == 1:
            st = np.broadcast_to(st, (n_spans, st.shape[0]))
        if st.shape != (n_spans, cfg.style_dim) or not np.all(np.isfinite(st)):
            raise InterpolatorError(f"style must be finite with shape ({cfg.style_dim},) or "
                                    f"({n_spans}, {cfg.style_dim}), got {np.shape(style)}")
        style_t = torch.from_numpy(np.array(st, dtype=np.float32))
    offsets_a = np.zeros(n_spans, dtype=np.int64) if offsets is None else np.asarray(offsets, np.int64)
    if cfg.level == "bottom" and (offsets_a.shape != (n_spans,) or (offsets_a < 0).any()
                                  or (offsets_a >= RATIO).any()):
        raise InterpolatorError(f"offsets must be {n_spans} values in 0..{RATIO - 1}")
    top_list: list[np.ndarray] = []
    if cfg.level == "bottom":
        if tops is None or len(tops) != n_spans:
            raise InterpolatorError("the bottom model needs one array of top codes per span")
        for i, t in enumerate(tops):
            t = _check_codes(f"tops[{i}]", np.asarray(t).reshape(-1), cfg.top_codebook_size)
            need = (offsets_a[i] + lengths_a[i] - 1) // RATIO + 1
            if len(t) != need:
                raise InterpolatorError(f"tops[{i}] has {len(t)} top codes; a span of "
                                        f"{lengths_a[i]} bottom codes at offset {offsets_a[i]} "
                                        f"covers {need}")
            top_list.append(t)
    dtype = model.head.weight.dtype
    gen = None
    if seed is not None:
        gen = torch.Generator().manual_seed(int(seed))
    step = n_spans if batch_size is None else max(1, int(batch_size))
    out: list[np.ndarray] = []
    for a in range(0, n_spans, step):
        idx = slice(a, a + step)
        n_t = torch.from_numpy(lengths_a[idx])
        kwargs: dict[str, Any] = {}
        if style_t is not None:
            kwargs["style"] = style_t[idx].to(dtype)
        if cfg.level == "bottom":
            chunk = top_list[idx]
            width = max(len(t) for t in chunk)
            padded = np.zeros((len(chunk), width), dtype=np.int64)
            for i, t in enumerate(chunk):
                padded[i, :len(t)] = t
            kwargs.update(top=torch.from_numpy(padded),
                          top_len=torch.tensor([len(t) for t in chunk]),
                          offset=torch.from_numpy(offsets_a[idx]))
        codes = model.generate(torch.from_numpy(starts_a[idx]), torch.from_numpy(ends_a[idx]), n_t,
                               temperature=temperature, top_k=top_k, generator=gen, **kwargs)
        for row, n in zip(codes.numpy(), lengths_a[idx]):
            out.append(row[:n].copy())
    return out


# -- spans over a dance ------------------------------------------------------------------------

def _check_key_frames(key_frames: Sequence[int], n_frames: int) -> np.ndarray:
    f = np.asarray(key_frames)
    if f.ndim != 1 or len(f) < 2:
        raise InterpolatorError(f"need at least 2 key frames to interpolate between, got "
                                f"{f.size} (a clip shorter than two beats?)")
    if not np.issubdtype(f.dtype, np.integer):
        raise InterpolatorError(f"key_frames must be integer frame indices, got {f.dtype}")
    f = f.astype(np.int64)
    if (np.diff(f) <= 0).any():
        i = int(np.nonzero(np.diff(f) <= 0)[0][0])
        raise InterpolatorError(f"key_frames must increase strictly: frame {f[i + 1]} follows "
                                f"{f[i]} (at index {i + 1})")
    if f[0] < 0 or f[-1] >= n_frames:
        raise InterpolatorError(f"key_frames must lie in 0..{n_frames - 1} (n_frames={n_frames}), "
                                f"got {f[0]}..{f[-1]}")
    return f


def plan_top_keys(key_frames: Sequence[int], key_top: Sequence[int]
                  ) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """Reconcile key motions that share a top code slot (the decision SPEC 5 leaves open).

    A key frame f claims top slot ``f // 16``. At 3.75 Hz there are one or two top codes per
    beat, so consecutive key frames often fall into one slot, each with its own top code.
    The top sequence has one code per slot for the whole dance, decided once, so only one can
    stay: the key whose frame is nearest the slot's centre (frame ``16 s + 7.5``, the key that
    best represents the slot; ties go to the earlier key). The other keys keep their bottom
    codes (the bottom level resolves them, reading the shared top code as context).

    Parameters
    ----------
    key_frames : sequence of int [shape=(K,)]
        Strictly increasing motion frames (60 fps).
    key_top : sequence of int [shape=(K,)]
        Top code of each key motion.

    Returns
    -------
    slots : np.ndarray [shape=(K',)], int64
        Distinct key slots, increasing (K' <= K).
    codes : np.ndarray [shape=(K',)], int64
        The top code kept in each slot.
    conflicts : list of dict
        One per dropped key: ``{"slot", "kept_frame", "dropped_frame", "kept_code",
        "dropped_code"}`` (for diagnostics; an empty list when no two keys share a slot).
    """
    frames = np.asarray(key_frames, dtype=np.int64)
    tops = np.asarray(key_top, dtype=np.int64)
    slots_all = frames // TOP_RATE
    slots, codes, conflicts = [], [], []
    i = 0
    while i < len(frames):
        j = i
        while j + 1 < len(frames) and slots_all[j + 1] == slots_all[i]:
            j += 1
        s = int(slots_all[i])
        centre = TOP_RATE * s + (TOP_RATE - 1) / 2
        group = range(i, j + 1)
        keep = min(group, key=lambda g: (abs(frames[g] - centre), g))
        slots.append(s)
        codes.append(int(tops[keep]))
        for g in group:
            if g != keep:
                conflicts.append({"slot": s, "kept_frame": int(frames[keep]),
                                  "dropped_frame": int(frames[g]), "kept_code": int(tops[keep]),
                                  "dropped_code": int(tops[g])})
        i = j + 1
    return np.asarray(slots, np.int64), np.asarray(codes, np.int64), conflicts


def _bottom_span_geometry(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end bottom-code index of each span between consecutive key frames."""
    idx = frames // BOTTOM_RATE
    same = np.nonzero(np.diff(idx) == 0)[0]
    if same.size:
        i = int(same[0])
        raise InterpolatorError(f"key frames {frames[i]} and {frames[i + 1]} fall into the same "
                                f"bottom code (one per {BOTTOM_RATE} frames); key frames must be "
                                f"in different {BOTTOM_RATE}-frame slots")
    return idx[:-1], idx[1:]


def interpolate_dance(top_model: PoseInterpolator, bottom_model: PoseInterpolator,
                      key_frames: Sequence[int], key_motions: Sequence[tuple[int, int]],
                      n_frames: int, style: np.ndarray | None = None, temperature: float = 0.0,
                      top_k: int | None = None, seed: int | None = None,
                      batch_size: int | None = None, return_info: bool = False) -> Any:
    """Full top and bottom code sequences for a dance with key motions on given frames.

    Coarse to fine (paper 2.3): the top model fills every top span, then the bottom model fills
    every bottom span reading the top codes that cover it; within a level all spans decode as
    one padded batch.

    * Top: the key motions' top codes go in slots ``f // 16``, collisions reconciled by
      :func:`plan_top_keys`; spans between consecutive distinct key slots are generated.
    * Bottom: the key motions' bottom codes go in slots ``f // 4``; each span between two
      consecutive key frames is generated with T = the global top codes of slots
      ``start // 4 .. end // 4`` (so spans inside one top slot share that top code).
    * Before the first and after the last key frame there is nothing to interpolate towards:
      those codes hold the first / last key code. Put key frames at 0 and ``n_frames - 1`` to
      have the whole dance generated.

    Parameters
    ----------
    top_model, bottom_model : PoseInterpolator
        Levels ``'top'`` and ``'bottom'`` (:func:`load_interpolators`).
    key_frames : sequence of int [shape=(K,)]
        Strictly increasing motion frames (60 fps), K >= 2, in ``0 .. n_frames - 1``.
    key_motions : sequence of (int, int) [length K]
        ``(top_code, bottom_code)`` of each key motion (SPEC 4: ``top[f // 16], bottom[f // 4]``).
    n_frames : int
        Length of the dance, frames.
    style : np.ndarray [shape=(style_dim,)], optional
        S from :meth:`StyleEncoder.style_for_genre` or ``style_from_clip``; required unless the
        models were trained with ``use_style=False``.
    temperature, top_k, seed
        Sampling; the default ``temperature=0`` is greedy argmax (eq. 4), deterministic.
    batch_size : int, optional
        Spans per decoding batch (``None``: all at once; 1: one at a time).
    return_info : bool
        Also return a dict with the spans and the top-slot conflicts.

    Returns
    -------
    top_codes : np.ndarray [shape=(ceil(n_frames / 16),)], int64
    bottom_codes : np.ndarray [shape=(ceil(n_frames / 4),)], int64
    info : dict, only with ``return_info``

    Raises
    ------
    InterpolatorError
        Fewer than 2 key frames, frames out of order or range, two key frames in one bottom
        code, codes outside a codebook, a span longer than a model's ``max_span``, wrong style.
    """
    if top_model.config.level != "top" or bottom_model.config.level != "bottom":
        raise InterpolatorError("pass (top_model, bottom_model) in that order: got levels "
                                f"{top_model.config.level!r}, {bottom_model.config.level!r}")
    if bottom_model.config.top_codebook_size != top_model.config.codebook_size:
        raise InterpolatorError(f"the bottom model reads {bottom_model.config.top_codebook_size} "
                                f"top codes but the top model makes {top_model.config.codebook_size}")
    n_frames = int(n_frames)
    frames = _check_key_frames(key_frames, n_frames)
    km = np.asarray(key_motions)
    if km.shape != (len(frames), 2):
        raise InterpolatorError(f"key_motions must be {len(frames)} (top, bottom) pairs, one per "
                                f"key frame; got shape {km.shape}")
    key_top = _check_codes("key_motions top codes", km[:, 0], top_model.config.codebook_size)
    key_bot = _check_codes("key_motions bottom codes", km[:, 1], bottom_model.config.codebook_size)
    n_top = -(-n_frames // TOP_RATE)
    n_bot = -(-n_frames // BOTTOM_RATE)
    b_start, b_end = _bottom_span_geometry(frames)     # checked before any decoding work

    # Top level: one code per slot for the whole dance, decided once.
    slots, slot_codes, conflicts = plan_top_keys(frames, key_top)
    top = np.full(n_top, -1, dtype=np.int64)
    top[slots] = slot_codes
    top_spans = list(zip(slots[:-1], slots[1:]))
    if top_spans:
        filled = decode_spans(top_model, slot_codes[:-1], slot_codes[1:],
                              [b - a + 1 for a, b in top_spans], style=style,
                              batch_size=batch_size, temperature=temperature, top_k=top_k,
                              seed=seed)
        for (a, b), codes in zip(top_spans, filled):
            top[a:b + 1] = codes
    top[:slots[0]] = slot_codes[0]
    top[slots[-1] + 1:] = slot_codes[-1]

    # Bottom level: spans between consecutive key frames, top context = the covering slice.
    bottom = np.full(n_bot, -1, dtype=np.int64)
    bottom[frames // BOTTOM_RATE] = key_bot
    tops = [top[a // RATIO:b // RATIO + 1] for a, b in zip(b_start, b_end)]
    filled = decode_spans(bottom_model, key_bot[:-1], key_bot[1:], b_end - b_start + 1,
                          style=style, tops=tops, offsets=b_start % RATIO, batch_size=batch_size,
                          temperature=temperature, top_k=top_k,
                          seed=None if seed is None else seed + 1)
    for a, b, codes in zip(b_start, b_end, filled):
        bottom[a:b + 1] = codes
    bottom[:b_start[0]] = key_bot[0]
    bottom[b_end[-1] + 1:] = key_bot[-1]
    if return_info:
        info = {"top_spans": [(int(a), int(b)) for a, b in top_spans],
                "bottom_spans": [(int(a), int(b)) for a, b in zip(b_start, b_end)],
                "conflicts": conflicts}
        return top, bottom, info
    return top, bottom
