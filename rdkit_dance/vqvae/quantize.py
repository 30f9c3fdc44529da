"""Nearest-code vector quantisation (paper eq. 1) with EMA codebooks and dead-code restarts.

``quantized, indices, commit_loss = Quantizer(K, C)(z)``: every vector of ``z`` is replaced by
its nearest code (squared Euclidean distance, eq. 1) with straight-through gradients. Beyond
the paper, and on by default because codebook collapse is the usual way a VQ-VAE fails: EMA
codebook updates (van den Oord et al. 2017, appendix; Razavi et al. 2019) and restarting
dead codes from encoder outputs (Dhariwal et al. 2020, Jukebox). Under ``torch.distributed``
every rank keeps the same codebook. :func:`code_usage` measures how much of a codebook is used.

Not here: what is quantised (the encoders, :mod:`rdkit_dance.vqvae.network`).
"""
from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["Quantizer", "code_usage"]


def _dist():
    """``torch.distributed`` when a process group is running, else None."""
    import torch.distributed as dist
    return dist if dist.is_available() and dist.is_initialized() else None


class Quantizer(nn.Module):
    """Nearest-code vector quantiser: ``quantized, indices, commit_loss = vq(z)``.

    Parameters
    ----------
    num_codes : int
        Codebook size K.
    dim : int
        Code width C.
    omega : float
        Commitment weight ω of eq. 2.
    ema : bool
        Update codes by exponential moving averages instead of the codebook loss.
    decay : float
        EMA decay.
    restart : bool
        Replace dead codes (EMA count below ``threshold``) by random encoder vectors of the
        current batch. Only with ``ema``.
    threshold : float
        Dead-code threshold, in expected vectors per batch.

    Notes
    -----
    Under ``torch.distributed`` the EMA counts and sums are all-reduced and the encoder
    vectors used for data initialisation and restarts are gathered from every rank; rank 0
    picks the restarted codes and broadcasts the codebook, so all ranks hold the same
    codebook and a run on N ranks matches one process with the same global batch.
    Set :attr:`frozen` to stop all updates (stage 2 freezes the top codebook).
    """

    def __init__(self, num_codes: int, dim: int, omega: float = 0.15, ema: bool = True,
                 decay: float = 0.99, restart: bool = True, threshold: float = 1.0,
                 eps: float = 1e-5) -> None:
        super().__init__()
        self.num_codes, self.dim, self.omega = num_codes, dim, omega
        self.ema, self.decay, self.eps = ema, decay, eps
        self.restart, self.threshold = restart and ema, threshold
        self.frozen = False
        init = torch.randn(num_codes, dim) / math.sqrt(dim)
        if ema:
            self.register_buffer("codebook", init)
        else:
            self.codebook = nn.Parameter(init)
        self.register_buffer("ema_count", torch.ones(num_codes))
        self.register_buffer("ema_sum", init.clone())
        self.register_buffer("initialised", torch.tensor(False))
        # Restarts draw from a generator seeded by (seed, update count), both saved in the
        # state dict, so a resumed run restarts the same codes as an uninterrupted one.
        self.register_buffer("seed", torch.randint(0, 2**31 - 1, ()))
        self.register_buffer("updates", torch.tensor(0))

    def distances(self, flat: torch.Tensor) -> torch.Tensor:
        """Squared Euclidean distances (N, K) between vectors (N, C) and the codes."""
        cb = self.codebook
        return (flat.pow(2).sum(1, keepdim=True) - 2.0 * flat @ cb.t()
                + cb.pow(2).sum(1)[None, :])

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Quantise vectors.

        Parameters
        ----------
        z : torch.Tensor [shape=(..., C)]

        Returns
        -------
        quantized : torch.Tensor [shape=(..., C)]
            Nearest codes, with straight-through gradients to ``z``.
        indices : torch.Tensor [shape=(...)], int64
        commit_loss : torch.Tensor, scalar
            ω·||z − sg[q]||², plus the codebook term ||sg[z] − q||² when not using EMA.
        """
        flat = z.reshape(-1, self.dim)
        update = self.training and not self.frozen
        if update and not bool(self.initialised):
            self._init_from(flat.detach())
        idx = self.distances(flat.detach()).argmin(1)
        q = self.codebook[idx]
        if update and self.ema:
            self._ema_update(flat.detach(), idx)
        loss = self.omega * F.mse_loss(flat, q.detach())
        if not self.ema:
            loss = loss + F.mse_loss(q, flat.detach())
        q = flat + (q - flat).detach()  # straight-through estimator
        return q.view_as(z), idx.view(z.shape[:-1]), loss

    def lookup(self, indices: torch.Tensor) -> torch.Tensor:
        """Codes for indices: (...) -> (..., C)."""
        return F.embedding(indices, self.codebook)

    # -- EMA and restarts, kept identical on every rank --------------------------------------
    def _gather(self, flat: torch.Tensor) -> torch.Tensor:
        dist = _dist()
        if dist is None:
            return flat
        parts = [torch.empty_like(flat) for _ in range(dist.get_world_size())]
        dist.all_gather(parts, flat.contiguous())
        return torch.cat(parts)

    def _random_rows(self, pool: torch.Tensor, n: int) -> torch.Tensor:
        g = torch.Generator().manual_seed(int(self.seed) * 1_000_003 + int(self.updates))
        pick = torch.randint(0, len(pool), (n,), generator=g)
        return pool[pick.to(pool.device)]

    def _broadcast(self) -> None:
        dist = _dist()
        if dist is not None:
            for t in (self.codebook.data, self.ema_sum, self.ema_count):
                dist.broadcast(t, 0)

    @torch.no_grad()
    def _init_from(self, flat: torch.Tensor) -> None:
        # Codes start on the data (random encoder vectors), so none starts dead.
        pool = self._gather(flat)
        rows = self._random_rows(pool, self.num_codes)
        self.codebook.data.copy_(rows)
        self.ema_sum.copy_(rows)
        self.ema_count.fill_(1.0)
        self.initialised.fill_(True)
        self._broadcast()

    @torch.no_grad()
    def _ema_update(self, flat: torch.Tensor, idx: torch.Tensor) -> None:
        counts = torch.bincount(idx, minlength=self.num_codes).to(flat.dtype)
        sums = torch.zeros_like(self.ema_sum).index_add_(0, idx, flat)
        dist = _dist()
        if dist is not None:
            dist.all_reduce(counts)
            dist.all_reduce(sums)
        self.ema_count.mul_(self.decay).add_(counts, alpha=1 - self.decay)
        self.ema_sum.mul_(self.decay).add_(sums, alpha=1 - self.decay)
        n = self.ema_count.sum()
        smoothed = (self.ema_count + self.eps) / (n + self.num_codes * self.eps) * n  # Laplace
        self.codebook.data.copy_(self.ema_sum / smoothed[:, None])
        self.updates += 1
        if self.restart:
            dead = self.ema_count < self.threshold
            if bool(dead.any()):
                pool = self._gather(flat)
                dist = _dist()
                if dist is None or dist.get_rank() == 0:
                    rows = self._random_rows(pool, int(dead.sum()))
                    self.codebook.data[dead] = rows
                    self.ema_sum[dead] = rows
                    self.ema_count[dead] = 1.0
                self._broadcast()


def code_usage(indices: np.ndarray | torch.Tensor, num_codes: int) -> dict[str, float]:
    """How much of a codebook some code indices use.

    Returns
    -------
    dict
        ``used`` (fraction of the K codes that occur at least once), ``perplexity``
        (exp of the entropy of the code histogram: K when all are equally used, 1 for one),
        ``n`` (number of indices).
    """
    idx = np.asarray(indices.cpu() if isinstance(indices, torch.Tensor) else indices).ravel()
    counts = np.bincount(idx, minlength=num_codes).astype(np.float64)
    n = counts.sum()
    p = counts[counts > 0] / max(n, 1)
    return {"used": float((counts > 0).mean()), "perplexity": float(np.exp(-(p * np.log(p)).sum())),
            "n": int(n)}
