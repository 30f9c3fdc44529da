"""Nearest-code vector quantisation (paper eq. 1) with EMA codebooks and dead-code restarts.

``quantized, indices, commit_loss = Quantizer(K, C)(z)``: every vector of ``z`` is replaced by
its nearest code (squared Euclidean distance, eq. 1) with straight-through gradients. Beyond
the paper, and on by default because codebook collapse is the usual way a VQ-VAE fails: EMA
codebook updates (van den Oord et al. 2017, appendix; Razavi et al. 2019) and restarting
dead codes from encoder outputs (Dhariwal et al. 2020, Jukebox). Under ``torch.distributed``
every rank keeps the same codebook. :class:`ProductQuantizer` splits the vector into groups,
each with its own :class:`Quantizer`, and names the combination of their codes by one integer
(product quantisation, Jégou et al. 2011): K_g^G codes from G small codebooks.
:class:`ResidualQuantizer` names the same way G codebooks that each quantise what the ones
before left (residual VQ, as SoundStream's).
:func:`code_usage` measures how much of a codebook is used.

Not here: what is quantised (the encoders, :mod:`rdkit_dance.vqvae.network`).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .config import group_codes

__all__ = ["Quantizer", "ProductQuantizer", "ResidualQuantizer", "make_quantizer",
           "code_usage"]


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


class ProductQuantizer(nn.Module):
    """Product quantiser: ``G`` groups of channels, one :class:`Quantizer` each, one id.

    The vector (C,) is cut into ``groups`` consecutive slices of C / G channels; slice g is
    replaced by the nearest of its own ``codes_per_group`` codes (EMA, dead-code restarts, as
    :class:`Quantizer`). The codes ``b_1 .. b_G`` are named by one integer, the first group
    most significant::

        id = b_1 K_g^(G-1) + b_2 K_g^(G-2) + ... + b_G          (0 <= id < K_g^G)

    and the code vector of ``id`` is the concatenation of the group vectors. Because the
    squared distance to a concatenated vector is the sum of the groups' distances, the
    nearest of the K_g^G concatenated codes is the combination of each group's nearest: this
    is eq. 1 over the :attr:`codebook` of all K_g^G vectors, at the cost of G searches over
    K_g codes. Everything downstream sees one codebook of ``num_codes = K_g^G`` codes; what
    it gains over one free codebook of as many codes is that a new combination of familiar
    parts (a held-out pose whose arms and legs were each seen, but never together) has a
    code of its own (docs/tokenizer.md, "Product quantisation").

    Parameters
    ----------
    codes_per_group : int
        K_g, the size of each group's codebook.
    dim : int
        Code width C, a multiple of ``groups``.
    groups : int
        G, at least 1.
    **kwargs
        The :class:`Quantizer` options (``omega``, ``ema``, ``decay``, ``restart``,
        ``threshold``, ``eps``), the same for every group.
    """

    def __init__(self, codes_per_group: int, dim: int, groups: int, **kwargs: Any) -> None:
        super().__init__()
        if groups < 1 or dim % groups:
            raise ValueError(f"groups must be a positive divisor of the code width {dim}, "
                             f"got {groups}")
        self.groups, self.codes_per_group, self.dim = groups, codes_per_group, dim
        self.num_codes = codes_per_group ** groups
        self.quantizers = nn.ModuleList(Quantizer(codes_per_group, dim // groups, **kwargs)
                                        for _ in range(groups))
        # place value of each group's code in the combined id, first group most significant
        self.register_buffer("radix", codes_per_group ** torch.arange(groups - 1, -1, -1),
                             persistent=False)

    @property
    def frozen(self) -> bool:
        """True when no group updates its codebook (set it to freeze or thaw them all)."""
        return all(q.frozen for q in self.quantizers)

    @frozen.setter
    def frozen(self, value: bool) -> None:
        for q in self.quantizers:
            q.frozen = value

    def split(self, indices: torch.Tensor) -> torch.Tensor:
        """Combined ids (...) -> each group's code (..., G)."""
        return torch.div(indices[..., None], self.radix, rounding_mode="floor") \
            % self.codes_per_group

    def combine(self, parts: torch.Tensor) -> torch.Tensor:
        """Each group's code (..., G) -> combined ids (...)."""
        return (parts * self.radix).sum(-1)

    @property
    def codebook(self) -> torch.Tensor:
        """All K_g^G code vectors (K_g^G, C), row ``id`` the concatenation of its groups'."""
        return self.lookup(torch.arange(self.num_codes, device=self.radix.device))

    def distances(self, flat: torch.Tensor) -> torch.Tensor:
        """Squared Euclidean distances (N, K_g^G) to every concatenated code: the sum of the
        groups' distances (the whole table; :meth:`forward` never builds it)."""
        d = 0
        for g, q in enumerate(self.quantizers):
            dg = q.distances(flat[:, g * q.dim:(g + 1) * q.dim])            # (N, K_g)
            shape = [len(flat)] + [1] * self.groups
            shape[1 + g] = self.codes_per_group
            d = d + dg.view(shape)
        return d.reshape(len(flat), self.num_codes)

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Quantise vectors group by group (as :meth:`Quantizer.forward`).

        Parameters
        ----------
        z : torch.Tensor [shape=(..., C)]

        Returns
        -------
        quantized : torch.Tensor [shape=(..., C)]
            The concatenated nearest group codes, straight-through gradients to ``z``.
        indices : torch.Tensor [shape=(...)], int64
            Combined ids in ``0 .. K_g^G - 1``.
        commit_loss : torch.Tensor, scalar
            The mean of the groups' losses: with equal group widths, the same
            ω·||z − sg[q]||² per channel as one quantiser over all C channels.
        """
        qs, idxs, losses = [], [], []
        for g, q in enumerate(self.quantizers):
            qg, ig, lg = q(z[..., g * q.dim:(g + 1) * q.dim])
            qs.append(qg)
            idxs.append(ig)
            losses.append(lg)
        return (torch.cat(qs, -1), self.combine(torch.stack(idxs, -1)),
                torch.stack(losses).mean())

    def lookup(self, indices: torch.Tensor) -> torch.Tensor:
        """Code vectors of combined ids: (...) -> (..., C)."""
        parts = self.split(indices)
        return torch.cat([q.lookup(parts[..., g]) for g, q in enumerate(self.quantizers)], -1)


class ResidualQuantizer(ProductQuantizer):
    """Residual quantiser: G codebooks of K_g codes, each on the whole vector's remainder.

    Codebook 1 quantises z, codebook 2 what is left (z − q_1), and so on; the code vector is
    the sum q_1 + ... + q_G and the id names the codes as :class:`ProductQuantizer`'s does
    (``id = b_1 K_g^(G-1) + ... + b_G``). Each stage is a :class:`Quantizer` (EMA, dead-code
    restarts on the remainders it sees). The codes are chosen greedily, stage by stage, so
    unlike the product quantiser's they need not be the nearest of the K_g^G sums in
    :attr:`codebook`; the remainder is smaller after every stage.

    Parameters
    ----------
    codes_per_group : int
        K_g, the size of each stage's codebook.
    dim : int
        Code width C (every stage has it).
    groups : int
        G, the number of stages, at least 1.
    **kwargs
        The :class:`Quantizer` options, the same for every stage.
    """

    def __init__(self, codes_per_group: int, dim: int, groups: int, **kwargs: Any) -> None:
        nn.Module.__init__(self)
        if groups < 1:
            raise ValueError(f"groups must be at least 1, got {groups}")
        self.groups, self.codes_per_group, self.dim = groups, codes_per_group, dim
        self.num_codes = codes_per_group ** groups
        self.quantizers = nn.ModuleList(Quantizer(codes_per_group, dim, **kwargs)
                                        for _ in range(groups))
        self.register_buffer("radix", codes_per_group ** torch.arange(groups - 1, -1, -1),
                             persistent=False)

    def distances(self, flat: torch.Tensor) -> torch.Tensor:
        """Squared Euclidean distances (N, K_g^G) to every summed code (the whole table)."""
        cb = self.codebook
        return (flat.pow(2).sum(1, keepdim=True) - 2.0 * flat @ cb.t()
                + cb.pow(2).sum(1)[None, :])

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Quantise vectors stage by stage.

        Returns
        -------
        quantized : torch.Tensor [shape=(..., C)]
            q_1 + ... + q_G, straight-through gradients to ``z``.
        indices : torch.Tensor [shape=(...)], int64
            Combined ids in ``0 .. K_g^G - 1``.
        commit_loss : torch.Tensor, scalar
            The mean of the stages' losses (stage g pulls z towards q_1 + ... + q_g).
        """
        rest, total = z, torch.zeros_like(z)
        idxs, losses = [], []
        for q in self.quantizers:
            qg, ig, lg = q(rest)
            code = qg.detach()          # the stage's code vector (its value, no gradient)
            total = total + code
            rest = rest - code
            idxs.append(ig)
            losses.append(lg)
        quantized = z + (total - z).detach()
        return quantized, self.combine(torch.stack(idxs, -1)), torch.stack(losses).mean()

    def lookup(self, indices: torch.Tensor) -> torch.Tensor:
        """Code vectors of combined ids (the sums of their stages' codes): (...) -> (..., C)."""
        parts = self.split(indices)
        return sum(q.lookup(parts[..., g]) for g, q in enumerate(self.quantizers))


def make_quantizer(num_codes: int, dim: int, groups: int = 1, mode: str = "product",
                   **kwargs: Any) -> Quantizer | ProductQuantizer:
    """The quantiser of one level: a :class:`Quantizer` of ``num_codes`` codes for
    ``groups == 1`` (exactly as before groups existed: same parameters, same random draws),
    else ``groups`` codebooks of ``num_codes ** (1 / groups)`` codes (``num_codes`` must be
    that power) combined as ``mode`` says: ``'product'`` (:class:`ProductQuantizer`, each
    on its slice of the channels) or ``'residual'`` (:class:`ResidualQuantizer`).

    Raises
    ------
    ValueError
        ``num_codes`` is not a ``groups``-th power, ``groups`` does not divide ``dim`` (product)
        or an unknown ``mode``.
    """
    if mode not in ("product", "residual"):
        raise ValueError(f"mode must be 'product' or 'residual', got {mode!r}")
    if groups == 1:
        return Quantizer(num_codes, dim, **kwargs)
    cls = ProductQuantizer if mode == "product" else ResidualQuantizer
    return cls(group_codes(num_codes, groups), dim, groups, **kwargs)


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
