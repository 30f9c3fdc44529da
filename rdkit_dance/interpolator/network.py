"""The pose-interpolation network: one transformer per code level, with a key/value cache.

:class:`PoseInterpolator` reads ``[S | T | p_start p_end m_0 ..]`` (style, top codes, the
span's codes; paper fig. 4) and predicts the next code of the span under joint causal
attention (paper fig. 5): :meth:`~PoseInterpolator.forward` recomputes everything (teacher
forcing, training), :meth:`~PoseInterpolator.init_cache` / :meth:`~PoseInterpolator.step`
decode with a cache (the prefix S, T never sees B, so its keys and values are computed once
per span), and :meth:`~PoseInterpolator.generate` fills a padded batch of spans, greedy
(paper eq. 4) or sampled. Every B position also carries a time-to-arrival embedding (codes
left until ``p_end``).

Not here: the config (:mod:`.config`), the loss and the mask as an array (:mod:`.loss`),
spans over a whole dance (:mod:`.decode`), training (:mod:`rdkit_dance.train.interpolator`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from ..checkpoint import load_checkpoint, load_weights, save_checkpoint
from ..errors import InterpolatorError
from ..skeleton import CODE_RATIO
from .config import InterpolatorConfig

__all__ = ["PoseInterpolator", "KVCache", "CHECKPOINT_KIND"]

#: The ``kind`` of an interpolator checkpoint (``top.pt``, ``bottom.pt``).
CHECKPOINT_KIND = "interpolator"

# Roles of the tokens (a learned embedding each).
_ROLE_STYLE, _ROLE_TOP, _ROLE_START, _ROLE_END, _ROLE_GEN = range(5)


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
    #: (B, 3) long: p_start, p_end and the last B token fed (the copy head's candidates).
    copy_codes: torch.Tensor | None = None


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
        if config.copy_head:
            # Three learned logit boosts per position, for p_start, p_end and the previous
            # code (a pointer in the spirit of See et al. 2017's pointer-generator): copying a
            # key or holding a code then needs no per-code learning, rare codes included.
            self.copy_gate = nn.Linear(C, 3)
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
            slot = ((off[:, None] + target[None]) // CODE_RATIO).clamp(max=cfg.max_top - 1)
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
        h = self.ln_f(x[:, P:])
        logits = self._with_copy(self.head(h), h, tokens[:, :2],
                                 tokens) if self.config.copy_head else self.head(h)
        return (logits, x[:, :P]) if return_prefix else logits

    def _with_copy(self, logits: torch.Tensor, h: torch.Tensor, keys: torch.Tensor,
                   fed: torch.Tensor) -> torch.Tensor:
        """Add the copy head's boosts: ``logits[b, j, c] += g_k`` for c = p_start, p_end and
        the code fed at position j (the one before the code it predicts). ``h`` (B, l, C),
        ``keys`` (B, 2), ``fed`` (B, l)."""
        idx = torch.cat([keys[:, None, :].expand(-1, fed.shape[1], 2), fed[..., None]], -1)
        return logits.scatter_add(-1, idx, self.copy_gate(h).to(logits.dtype))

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
        h = self.ln_f(x)
        if not self.config.copy_head:
            return self.head(h)
        if start == 0:
            if l < 2:
                raise InterpolatorError("the copy head needs p_start and p_end in the first step")
            cache.copy_codes = tokens[:, :2]
        return self._with_copy(self.head(h), h, cache.copy_codes, tokens)

    @torch.no_grad()
    def generate(self, p_start: torch.Tensor, p_end: torch.Tensor, n_codes: torch.Tensor,
                 style: torch.Tensor | None = None, top: torch.Tensor | None = None,
                 top_len: torch.Tensor | None = None, offset: torch.Tensor | None = None,
                 temperature: float = 0.0, top_k: int | None = None,
                 generator: torch.Generator | None = None,
                 repeat_penalty: float = 0.0, top_p: float | None = None,
                 max_hold: int | None = None) -> torch.Tensor:
        """Decode a padded batch of spans with the key/value cache.

        Greedy argmax (paper eq. 4) when ``temperature == 0``; otherwise samples from
        ``softmax(logits / temperature)`` restricted to the ``top_k`` most likely codes and to
        the nucleus of probability ``top_p`` (the fewest likeliest codes whose probabilities
        sum to at least ``top_p``; Holtzman et al. 2020), with ``generator`` for
        reproducibility. ``m_0 = p_start`` and ``m_{N-1} = p_end`` always.
        ``repeat_penalty`` is subtracted from the logit of the code just decoded before each
        pick (0: none, the paper's decoding): greedy decoding otherwise holds a code far more
        often than dancers do (docs/interpolator.md, "Real motion capture"). ``max_hold``:
        a code already held ``max_hold`` times in a row (``p_start`` counts) may not come
        again (None: no such rule).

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
                if repeat_penalty:
                    logits = logits.scatter_add(-1, out[:, t - 1:t],
                                                torch.full_like(logits[:, :1], -repeat_penalty))
                if max_hold is not None and t >= max_hold:
                    run = out[:, t - max_hold:t]
                    held = (run == run[:, -1:]).all(1)
                    codes = torch.arange(logits.shape[-1], device=logits.device)[None]
                    logits = logits.masked_fill(held[:, None] & (codes == run[:, -1:]),
                                                float("-inf"))
                m_t = _pick(logits, temperature, top_k, generator, top_p)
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
          generator: torch.Generator | None, top_p: float | None = None) -> torch.Tensor:
    """Next code per row: argmax (eq. 4) or temperature / top-k / nucleus sampling."""
    if temperature <= 0:
        return logits.argmax(-1)
    logits = logits.float() / temperature
    if top_k is not None and top_k < logits.shape[-1]:
        kth = torch.topk(logits, top_k, dim=-1).values[:, -1:]
        logits = logits.masked_fill(logits < kth, float("-inf"))
    if top_p is not None and top_p < 1.0:
        p, order = logits.softmax(-1).sort(-1, descending=True)
        # Drop a code when the likelier ones already hold top_p; the likeliest always stays.
        drop = (p.cumsum(-1) - p) >= top_p
        logits = logits.masked_fill(drop.scatter(-1, order, drop), float("-inf"))
    return torch.multinomial(logits.softmax(-1), 1, generator=generator)[:, 0]
