"""The VQ-VAE-2 motion tokenizer (paper section 2.1, SPEC section 3).

Motion becomes two streams of integer codes, and codes become motion again::

    joints (T,24,3) ──root-relative, normalised──► M (T,72)
        E1: 1-D convs, ×4 down ──► e_bottom (T/4, C) ──quantise──► bottom codes (15 Hz)
        E2: ×4 down more       ──► e_top    (T/16, C) ──quantise──► top codes    (3.75 Hz)
    e_q = concat(upsample(e_q_top), e_q_bottom) (T/4, 2C)
        ──motion decoder D──► M_D (T,72)     ──velocity decoder D_v──► V (T,3) m/s
        ──from_root_relative──► joints (T,24,3)

Quantisation is nearest-code (eq. 1) with straight-through gradients. Beyond the paper, and
on by default because codebook collapse is the usual way a VQ-VAE fails: EMA codebook
updates (van den Oord et al. 2017, appendix; Razavi et al. 2019) and restarting dead codes
from encoder outputs (Dhariwal et al. 2020, Jukebox).

Training has the paper's two stages: stage 1 trains E1, E2, the top codebook and the
decoders fed the top codes alone (the bottom half of e_q zero); stage 2 freezes the top part
and trains the bottom codebook and the decoders D and D_v, starting from stage 1's. Loss
(eq. 2, 3)::

    L_rec(M, M_D) = |M - M_D| + α|M' - M'_D| + β|M'' - M''_D|     α = 0.8, β = 0.9
    L = L_rec(M, M_D) + λ_v L_rec(V, V_D) + ||sg[e] - e_q||² + ω||e - sg[e_q]||²,  ω = 0.15

With EMA the codebook term ||sg[e] - e_q||² is replaced by the EMA update (it moves every
code to the running mean of the encoder vectors assigned to it, which is what that term's
gradient does on average). |.| is the Huber loss by default (``rec_loss``; β = 1 in
normalised units, as Bailando): quadratic for small errors, so the difference terms do not
pull with a constant-size L1 gradient on tiny differences, linear for the few large errors of
fast limbs. It gave lower error than L1 or L2 in our trials (docs/tokenizer.md).

The :class:`Tokenizer` wrapper is what the rest of the package uses: ``encode(joints)`` and
``decode(top_codes, bottom_codes)``, ``decode_code`` for galleries, ``save``/``load``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from .motion import Dance, MotionError, from_root_relative, validate_joints
from .skeleton import FPS, NUM_JOINTS
from .train import train_tokenizer  # the recipe lives with the shared loop

__all__ = ["TokenizerConfig", "PRESETS", "Quantizer", "MotionVQVAE", "Tokenizer", "code_usage",
           "reconstruction_loss", "TOP_RATE", "BOTTOM_RATE", "train_tokenizer",
           "register_train_cli", "CHECKPOINT_KIND", "CHECKPOINT_FILE"]

#: Frames per top code (two ×4 downsamplings) and per bottom code, at 60 fps.
TOP_RATE = 16
BOTTOM_RATE = 4

CHECKPOINT_KIND = "tokenizer"
CHECKPOINT_FILE = "tokenizer.pt"


@dataclass(frozen=True)
class TokenizerConfig:
    """Sizes and training settings of the tokenizer; stored in every checkpoint.

    Use a preset: ``TokenizerConfig.preset("tiny")`` (CPU, minutes) or ``"paper"`` (the
    paper's sizes, GPU). Override fields with keyword arguments.
    """

    name: str = "tiny"
    channels: int = 64            # C, per-level feature width (paper: 512)
    code_dim: int = 0             # width of the codes; 0 = C (paper). Smaller = factorised codes
    k_top: int = 64               # top codebook size (paper: 256)
    k_bottom: int = 512           # bottom codebook size (paper: 512)
    levels: int = 2               # 2 = VQ-VAE-2; 1 = single-level VQ-VAE ablation (Table 2)
    depth: int = 1                # residual blocks after every ×2 resampling
    num_joints: int = NUM_JOINTS
    fps: int = FPS
    # loss, eq. 2-3
    alpha: float = 0.8            # weight of the velocity (first difference) term
    beta: float = 0.9             # weight of the acceleration (second difference) term
    omega: float = 0.15           # commitment weight
    vel_weight: float = 0.3       # weight of the velocity-decoder loss L_rec(V, V_D)
    rec_loss: str = "smooth_l1"   # |.| of eq. 3: 'l1', 'smooth_l1' (Huber, as Bailando) or 'l2'
    # codebook options beyond the paper
    ema: bool = True
    ema_decay: float = 0.99
    restart: bool = True
    restart_threshold: float = 0.1  # EMA count (vectors per batch) below which a code is dead
    # training
    window: int = 64              # frames per training window (a multiple of 16)
    batch_size: int = 32
    lr: float = 2e-3
    steps_top: int = 800          # stage 1; a single-level model trains one stage of
    steps_bottom: int = 1600      # steps_top + steps_bottom steps (the same budget)
    grad_clip: float = 1.0

    def __post_init__(self) -> None:
        if self.levels not in (1, 2):
            raise ValueError(f"levels must be 1 or 2, got {self.levels}")
        if self.window % TOP_RATE or self.window < TOP_RATE:
            raise ValueError(f"window must be a positive multiple of {TOP_RATE} frames, "
                             f"got {self.window}")
        if self.rec_loss not in ("l1", "smooth_l1", "l2"):
            raise ValueError(f"rec_loss must be 'l1', 'smooth_l1' or 'l2', got {self.rec_loss!r}")
        for f in ("channels", "k_top", "k_bottom", "batch_size", "num_joints"):
            if getattr(self, f) < 1:
                raise ValueError(f"{f} must be positive, got {getattr(self, f)}")

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> "TokenizerConfig":
        """A named preset (``'tiny'`` or ``'paper'``) with some fields overridden."""
        if name not in PRESETS:
            raise ValueError(f"unknown tokenizer preset {name!r}; choose from {sorted(PRESETS)}")
        return dataclasses.replace(PRESETS[name], **overrides)

    @property
    def steps(self) -> int:
        """Total training steps (both stages; the one stage of a single-level model)."""
        return self.steps_top + self.steps_bottom


#: ``tiny`` (the field defaults): trains on 2 CPU cores in about two minutes (docs/tokenizer.md).
#: C = 64 instead of 512. K_top = 64 instead of 256: the sample corpus has ~1,400 top vectors
#: (16 clips x 24 s / 16 frames), too few to use 256 codes; K_bottom stays 512 (5,800
#: vectors; 256 codes gave 3.2 cm held-out MPJPE, 512 gave 2.8 cm). lr 2e-3 with a cosine
#: decay instead of the paper's 1e-5: we train 2,400 steps, not two GPU-days, and a small
#: network with Adam and clipped gradients is stable at that rate. Huber loss and a velocity-
#: decoder weight of 0.3 lowered MPJPE in 300-step trials (L1 7.6 cm, Huber 5.6, L2 6.1;
#: weight 1 -> 0.3: 5.6 -> 5.1 cm at the same velocity error). Dead codes restart below an
#: EMA count of 0.1 (unused for ~10 batches): with 512 codes and ~500 bottom vectors a batch,
#: Jukebox's 1.0 restarts codes that are merely rare.
#: ``paper``: section 3.1 of the paper: C = 512, K_top = 256, K_bottom = 512, 300-frame
#: windows (we use 240, a multiple of 16), batch 64, Adam lr 1e-5, velocity loss weight 1.
#: The paper gives no step count; 10^5 per stage is our estimate of its 2 GPU-days.
PRESETS: dict[str, TokenizerConfig] = {
    "tiny": TokenizerConfig(),
    "paper": TokenizerConfig(name="paper", channels=512, k_top=256, k_bottom=512, depth=2,
                             window=240, batch_size=64, lr=1e-5, vel_weight=1.0,
                             restart_threshold=1.0, steps_top=100_000, steps_bottom=100_000),
}


# -- quantiser -------------------------------------------------------------------------------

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


# -- networks --------------------------------------------------------------------------------

class _ResBlock(nn.Module):
    def __init__(self, c: int, dilation: int) -> None:
        super().__init__()
        self.conv = nn.Conv1d(c, c, 3, padding=dilation, dilation=dilation)
        self.proj = nn.Conv1d(c, c, 1)
        # Zero-initialised output: every block starts as the identity, so at initialisation
        # the whole network is a linear map that already passes information through
        # (Jukebox's ``zero_out``); the nonlinear parts grow from there.
        nn.init.zeros_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.proj(F.relu(self.conv(F.relu(x))))


def _res_stack(c: int, depth: int) -> list[nn.Module]:
    # Growing dilations widen the receptive field cheaply (as in Jukebox's encoder).
    return [_ResBlock(c, 3 ** i) for i in range(depth)]


def _trunk(conv: nn.Module) -> nn.Module:
    """LeCun-normal init (variance preserving) for a linear trunk conv: with PyTorch's
    default init every layer shrinks the signal ~3x and the stacked linear trunk learns
    slowly from near zero (a deep-linear-network saddle)."""
    w = conv.weight
    if isinstance(conv, nn.Conv1d):
        fan_in = w.shape[1] * w.shape[2]
    else:  # ConvTranspose1d: each output sums in_channels * kernel / stride inputs
        fan_in = w.shape[0] * w.shape[2] / conv.stride[0]
    nn.init.normal_(w, 0.0, fan_in ** -0.5)
    nn.init.zeros_(conv.bias)
    return conv


def _encoder(c_in: int, c: int, downs: int, depth: int) -> nn.Sequential:
    """1-D temporal conv encoder, ×2 down per step: (B, c_in, T) -> (B, c, T / 2^downs).

    The trunk (strided convs) is linear and the nonlinearity lives in residual branches, as
    in Jukebox's VQ-VAE; a lean trunk (no full-rate convs besides the first) trained ~3x
    faster on CPU than a conv-ReLU stack here, to a lower error.
    """
    layers: list[nn.Module] = []
    for i in range(downs):
        layers += [_trunk(nn.Conv1d(c_in if i == 0 else c, c, 4, stride=2, padding=1)),
                   *_res_stack(c, depth)]
    return nn.Sequential(*layers)


def _decoder(c_in: int, c: int, c_out: int, ups: int, depth: int) -> nn.Sequential:
    """Mirror of :func:`_encoder`: (B, c_in, T') -> (B, c_out, T' * 2^ups)."""
    layers: list[nn.Module] = [_trunk(nn.Conv1d(c_in, c, 3, padding=1))]
    for i in range(ups):
        last = i == ups - 1
        layers += [*_res_stack(c, depth),
                   _trunk(nn.ConvTranspose1d(c, c_out if last else c, 4, stride=2, padding=1))]
    return nn.Sequential(*layers)


def _diff(x: torch.Tensor, n: int) -> torch.Tensor:
    for _ in range(n):
        x = x[:, 1:] - x[:, :-1]
    return x


_LOSSES = {"l1": F.l1_loss, "smooth_l1": F.smooth_l1_loss, "l2": F.mse_loss}


def reconstruction_loss(target: torch.Tensor, pred: torch.Tensor, alpha: float,
                        beta: float, kind: str = "l1") -> torch.Tensor:
    """L_rec of eq. 3 on (B, T, D) sequences: positions, first and second differences."""
    f = _LOSSES[kind]
    loss = f(pred, target)
    if alpha:
        loss = loss + alpha * f(_diff(pred, 1), _diff(target, 1))
    if beta:
        loss = loss + beta * f(_diff(pred, 2), _diff(target, 2))
    return loss


class MotionVQVAE(nn.Module):
    """The two-level motion VQ-VAE (or one level, ``config.levels == 1``).

    Works on root-relative joints ``rel`` (B, T, 3J) in metres and root velocity ``vel``
    (B, T, 3) in m/s, T a multiple of 16. The dataset statistics ``mean``/``std`` (3J,) and
    ``vel_mean``/``vel_std`` (3,) are buffers, so they travel in the checkpoint; ``std`` is one
    scale shared by all channels, so the loss weighs every joint by its error in metres (what
    MPJPE measures) instead of inflating joints that barely move relative to the root.
    """

    def __init__(self, config: TokenizerConfig) -> None:
        super().__init__()
        self.config = cfg = config
        d, c = 3 * cfg.num_joints, cfg.channels
        cd = cfg.code_dim or c
        self.register_buffer("mean", torch.zeros(d))
        self.register_buffer("std", torch.ones(d))
        self.register_buffer("vel_mean", torch.zeros(3))
        self.register_buffer("vel_std", torch.ones(3))
        # Most frequent top code seen with each bottom code: the top context that
        # decode_code gives a bottom code when drawing galleries.
        self.register_buffer("bottom_context", torch.zeros(cfg.k_bottom, dtype=torch.long))
        vq = dict(omega=cfg.omega, ema=cfg.ema, decay=cfg.ema_decay, restart=cfg.restart,
                  threshold=cfg.restart_threshold)
        self.enc_bottom = _encoder(d, c, 2, cfg.depth)                      # E1
        if cfg.levels == 2:
            self.enc_top = _encoder(c, c, 2, cfg.depth)                     # E2
            self.pre_top = nn.Conv1d(c, cd, 1)
            self.vq_top = Quantizer(cfg.k_top, cd, **vq)
        # Bottom pre-quantisation conv: E1 is frozen in stage 2, so the bottom codebook gets
        # a small trainable layer that chooses what of e_bottom to quantise.
        self.pre_bottom = nn.Sequential(nn.Conv1d(c, c, 3, padding=1), *_res_stack(c, 1),
                                        nn.Conv1d(c, cd, 1))
        self.vq_bottom = Quantizer(cfg.k_bottom, cd, **vq)
        c_q = 2 * cd if cfg.levels == 2 else cd
        self.dec_motion = _decoder(c_q, c, d, 2, cfg.depth)                 # D
        self.dec_vel = _decoder(c_q, c, 3, 2, cfg.depth)                    # D_v
        if cfg.levels == 2:
            # Stage 1's "decoder from top alone" is D itself with the bottom half of e_q
            # zero. Its weights on the bottom half start at zero, so stage 2 starts exactly
            # where stage 1 ended and learns only what the bottom codes add (a fresh decoder
            # in stage 2 spent most of its steps relearning the top's reconstruction).
            with torch.no_grad():
                for dec in (self.dec_motion, self.dec_vel):
                    dec[0].weight[:, cd:].zero_()
            # Stage 2 then tunes D for real bottom codes, after which it no longer decodes
            # the top alone; a frozen copy of D and D_v taken when stage 2 starts keeps the
            # stage-1 decoder for decode_top / decode_code('top').
            self.dec_top_motion = _decoder(c_q, c, d, 2, cfg.depth)
            self.dec_top_vel = _decoder(c_q, c, 3, 2, cfg.depth)
            self.register_buffer("top_decoder_saved", torch.tensor(False))

    # -- normalisation -----------------------------------------------------------------------
    @torch.no_grad()
    def set_statistics(self, rel: np.ndarray, vel: np.ndarray) -> None:
        """Dataset statistics from training frames: ``rel`` (N, 3J) metres, ``vel`` (N, 3)."""
        rel = torch.as_tensor(rel, dtype=torch.float64)
        vel = torch.as_tensor(vel, dtype=torch.float64)
        mean = rel.mean(0)
        scale = (rel - mean).pow(2).mean().sqrt().clamp_min(1e-3)
        self.mean.copy_(mean)
        self.std.fill_(float(scale))
        self.vel_mean.copy_(vel.mean(0))
        self.vel_std.fill_(float((vel - vel.mean(0)).pow(2).mean().sqrt().clamp_min(1e-3)))

    def normalise(self, rel: torch.Tensor, vel: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return (rel - self.mean) / self.std, (vel - self.vel_mean) / self.vel_std

    def denormalise(self, m: torch.Tensor, v: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        rel = m * self.std + self.mean
        # the root is 0 by definition
        rel = torch.cat([torch.zeros_like(rel[..., :3]), rel[..., 3:]], -1)
        return rel, v * self.vel_std + self.vel_mean

    # -- encode / decode ---------------------------------------------------------------------
    def _features(self, m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(B, T, 3J) normalised -> e_bottom (B, C, T/4), e_top (B, C, T/16) or None."""
        e_b = self.enc_bottom(m.transpose(1, 2))
        e_t = self.enc_top(e_b) if self.config.levels == 2 else None
        return e_b, e_t

    def _quantise_top(self, e_t: torch.Tensor):
        q, idx, loss = self.vq_top(self.pre_top(e_t).transpose(1, 2))
        return q.transpose(1, 2), idx, loss

    def _quantise_bottom(self, e_b: torch.Tensor):
        q, idx, loss = self.vq_bottom(self.pre_bottom(e_b).transpose(1, 2))
        return q.transpose(1, 2), idx, loss

    def _decode_q(self, q_t: torch.Tensor | None,
                  q_b: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """Quantised features (B, C', T/16) and (B, C', T/4) -> normalised motion (B, T, 3J)
        and velocity (B, T, 3). ``q_b=None`` decodes from the top codes alone (with the
        stage-1 decoder once stage 2 has started)."""
        dec_m, dec_v = self.dec_motion, self.dec_vel
        if q_t is not None:
            # Each top code covers exactly the 4 bottom slots under it: repeat, then concat.
            up = q_t.repeat_interleave(TOP_RATE // BOTTOM_RATE, dim=2)
            if q_b is None and bool(self.top_decoder_saved):
                dec_m, dec_v = self.dec_top_motion, self.dec_top_vel
            q_b = torch.cat([up, torch.zeros_like(up) if q_b is None else q_b], 1)
        return dec_m(q_b).transpose(1, 2), dec_v(q_b).transpose(1, 2)

    @torch.no_grad()
    def encode(self, rel: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Root-relative joints (B, T, 3J), T % 16 == 0 -> top (B, T/16), bottom (B, T/4) codes.
        With one level the top codes are all 0."""
        m = (rel - self.mean) / self.std
        e_b, e_t = self._features(m)
        _, b_idx, _ = self._quantise_bottom(e_b)
        if e_t is None:
            t_idx = torch.zeros(b_idx.shape[0], b_idx.shape[1] // 4, dtype=torch.long,
                                device=b_idx.device)
        else:
            _, t_idx, _ = self._quantise_top(e_t)
        return t_idx, b_idx

    @torch.no_grad()
    def decode(self, top: torch.Tensor, bottom: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Codes top (B, n), bottom (B, 4n) -> rel (B, 16n, 3J) metres, velocity (B, 16n, 3) m/s."""
        q_b = self.vq_bottom.lookup(bottom).transpose(1, 2)
        q_t = self.vq_top.lookup(top).transpose(1, 2) if self.config.levels == 2 else None
        return self.denormalise(*self._decode_q(q_t, q_b))

    @torch.no_grad()
    def decode_top_only(self, top: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Decode from the top codes alone (the bottom half of e_q zero, as in stage 1):
        top (B, n) -> rel (B, 16n, 3J) metres, velocity (B, 16n, 3) m/s."""
        return self.denormalise(*self._decode_q(self.vq_top.lookup(top).transpose(1, 2), None))

    # -- training ----------------------------------------------------------------------------
    def set_stage(self, stage: str) -> None:
        """Choose what trains: ``'top'`` (E1, E2, top codebook, and the decoders fed the
        top codes alone) or ``'bottom'`` (bottom codebook and the decoders; with one level
        also E1)."""
        if stage not in ("top", "bottom"):
            raise ValueError(f"stage must be 'top' or 'bottom', got {stage!r}")
        two = self.config.levels == 2
        if stage == "top" and not two:
            raise ValueError("a single-level tokenizer has no top stage")
        top_parts = [self.enc_bottom, self.enc_top, self.pre_top, self.vq_top,
                     self.dec_motion, self.dec_vel] if two else []
        for p in self.parameters():
            p.requires_grad_(False)
        bottom_parts = [self.pre_bottom, self.vq_bottom, self.dec_motion, self.dec_vel]
        train = top_parts if stage == "top" else bottom_parts + ([] if two else [self.enc_bottom])
        for mod in train:
            for p in mod.parameters():
                p.requires_grad_(True)
        if two:
            self.vq_top.frozen = stage != "top"
            if stage == "bottom" and not bool(self.top_decoder_saved):
                with torch.no_grad():  # keep the stage-1 decoder (once; a resume finds it saved)
                    self.dec_top_motion.load_state_dict(self.dec_motion.state_dict())
                    self.dec_top_vel.load_state_dict(self.dec_vel.state_dict())
                    self.top_decoder_saved.fill_(True)
        self.vq_bottom.frozen = stage != "bottom"

    def loss(self, rel: torch.Tensor, vel: torch.Tensor, stage: str) -> tuple[torch.Tensor, dict]:
        """Training loss of one stage (eq. 2-3) on rel (B, T, 3J) metres and vel (B, T, 3) m/s.

        Returns the scalar loss and a dict of detached parts for logging.
        """
        cfg = self.config
        m, v = self.normalise(rel, vel)
        if stage == "top":
            e_b, e_t = self._features(m)
            q_t, idx, vq_loss = self._quantise_top(e_t)
            m_hat, v_hat = self._decode_q(q_t, None)
            k = cfg.k_top
        else:
            if cfg.levels == 2:
                with torch.no_grad():  # the top part is frozen in stage 2
                    e_b, e_t = self._features(m)
                    q_t, _, _ = self._quantise_top(e_t)
            else:
                e_b, _ = self._features(m)
                q_t = None
            q_b, idx, vq_loss = self._quantise_bottom(e_b)
            m_hat, v_hat = self._decode_q(q_t, q_b)
            k = cfg.k_bottom
        rec = reconstruction_loss(m, m_hat, cfg.alpha, cfg.beta, cfg.rec_loss)
        rec_v = reconstruction_loss(v, v_hat, cfg.alpha, cfg.beta, cfg.rec_loss)
        loss = rec + cfg.vel_weight * rec_v + vq_loss
        with torch.no_grad():
            err = ((m_hat - m) * self.std).view(*m.shape[:2], -1, 3)[:, :, 1:]
            mpjpe = err.pow(2).sum(-1).sqrt().mean()
        logs = {"loss": loss.detach(), "rec": rec.detach(), "vel": rec_v.detach(),
                "vq": vq_loss.detach(), "mpjpe": mpjpe,
                "perplexity": torch.tensor(code_usage(idx.detach(), k)["perplexity"])}
        return loss, logs


# -- the user-facing wrapper ---------------------------------------------------------------

def _pad_to(x: np.ndarray, n: int) -> np.ndarray:
    """Edge-repeat the last frame of (T, ...) up to n frames."""
    if len(x) >= n:
        return x
    return np.concatenate([x, np.repeat(x[-1:], n - len(x), axis=0)])


class Tokenizer:
    """Motion <-> codes, the interface every later stage speaks through.

    Any clip length T >= 16 frames works: the clip is padded to a multiple of 16 by repeating
    its last frame, encoded, and the codes of the padding are dropped, so a clip gets
    ``ceil(T / 16)`` top codes and ``ceil(T / 4)`` bottom codes. :meth:`decode` gives
    ``4 * len(bottom_codes)`` frames unless told ``n_frames``. Motion is 60 fps; a
    :class:`~rdkit_dance.motion.Dance` at another rate is resampled first.

    Examples
    --------
    >>> tok = Tokenizer.load("data/samples/bundle/tokenizer")     # doctest: +SKIP
    >>> top, bottom = tok.encode(dance.joints)                     # doctest: +SKIP
    >>> joints = tok.decode(top, bottom, start=dance.joints[0, 0])  # doctest: +SKIP
    """

    def __init__(self, model: MotionVQVAE) -> None:
        self.model = model.eval()
        self.config: TokenizerConfig = model.config

    @classmethod
    def create(cls, config: TokenizerConfig | str = "tiny", seed: int = 0) -> "Tokenizer":
        """An untrained tokenizer (weights drawn with ``seed``)."""
        if isinstance(config, str):
            config = TokenizerConfig.preset(config)
        torch.manual_seed(seed)
        return cls(MotionVQVAE(config))

    # -- facts -------------------------------------------------------------------------------
    @property
    def levels(self) -> int:
        return self.config.levels

    @property
    def k_top(self) -> int:
        """Number of distinct top codes (1 for a single-level tokenizer)."""
        return self.config.k_top if self.levels == 2 else 1

    @property
    def k_bottom(self) -> int:
        return self.config.k_bottom

    @property
    def fps(self) -> int:
        return self.config.fps

    def __repr__(self) -> str:
        c = self.config
        return (f"Tokenizer({c.name!r}, levels={c.levels}, C={c.channels}, K_top={self.k_top}, "
                f"K_bottom={c.k_bottom})")

    def _device(self) -> torch.device:
        return self.model.mean.device

    # -- encode ------------------------------------------------------------------------------
    def _prepare(self, joints: Any, name: str) -> np.ndarray:
        if isinstance(joints, Dance):
            name = joints.name or name
            joints = joints.resample(self.fps).joints if joints.fps != self.fps else joints.joints
        arr = validate_joints(joints, self.config.num_joints, name=name)
        if len(arr) < TOP_RATE:
            raise MotionError(f"{name}: {len(arr)} frames is shorter than one top code "
                              f"({TOP_RATE} frames at {self.fps} fps); the tokenizer needs at "
                              f"least {TOP_RATE}")
        return arr

    def encode(self, joints: Any, name: str = "joints") -> tuple[np.ndarray, np.ndarray]:
        """Codes of one clip.

        Parameters
        ----------
        joints : np.ndarray [shape=(T, 24, 3)] or Dance
            Joint positions, metres, 60 fps, T >= 16.

        Returns
        -------
        top_codes : np.ndarray [shape=(ceil(T/16),)], int64
        bottom_codes : np.ndarray [shape=(ceil(T/4),)], int64

        Raises
        ------
        MotionError
            Wrong joint count, NaN/inf, or fewer than 16 frames.
        """
        return self.encode_many([joints], names=[name])[0]

    def encode_many(self, clips: Sequence[Any], names: Sequence[str] | None = None,
                    batch_size: int = 64) -> list[tuple[np.ndarray, np.ndarray]]:
        """:meth:`encode` for many clips, batched; clips of equal padded length share a batch,
        so every clip gets exactly the codes :meth:`encode` gives it alone."""
        names = list(names) if names is not None else [f"clip {i}" for i in range(len(clips))]
        rels = []
        for j, n in zip(clips, names):
            arr = self._prepare(j, n)
            rels.append((arr - arr[:, :1]).reshape(len(arr), -1))
        out: list[Any] = [None] * len(rels)
        groups: dict[int, list[int]] = {}
        for i, r in enumerate(rels):
            groups.setdefault(-(-len(r) // TOP_RATE) * TOP_RATE, []).append(i)
        for t_pad, members in groups.items():
            for s in range(0, len(members), batch_size):
                chunk = members[s:s + batch_size]
                x = torch.as_tensor(np.stack([_pad_to(rels[i], t_pad) for i in chunk]),
                                    device=self._device())
                top, bottom = self.model.encode(x)
                for i, t, b in zip(chunk, top.cpu().numpy(), bottom.cpu().numpy()):
                    T = len(rels[i])
                    out[i] = (t[:-(-T // TOP_RATE)].astype(np.int64),
                              b[:-(-T // BOTTOM_RATE)].astype(np.int64))
        return out

    # -- decode ------------------------------------------------------------------------------
    def _check_codes(self, top: Any, bottom: Any) -> tuple[np.ndarray, np.ndarray]:
        top = np.asarray(top).astype(np.int64, casting="unsafe").ravel()
        bottom = np.asarray(bottom).astype(np.int64, casting="unsafe").ravel()
        if len(bottom) == 0:
            raise ValueError("decode: no bottom codes")
        if len(top) != -(-len(bottom) // 4):
            raise ValueError(f"decode: {len(top)} top codes do not fit {len(bottom)} bottom "
                             f"codes (one top code per 4 bottom codes: expected "
                             f"{-(-len(bottom) // 4)})")
        for name, c, k in (("top", top, self.k_top), ("bottom", bottom, self.k_bottom)):
            if c.min() < 0 or c.max() >= k:
                raise ValueError(f"decode: {name} codes must be in 0..{k - 1}, got "
                                 f"{c.min()}..{c.max()}")
        return top, bottom

    def decode(self, top_codes: Any, bottom_codes: Any, start: np.ndarray | None = None,
               n_frames: int | None = None) -> np.ndarray:
        """Joints of one code sequence.

        Parameters
        ----------
        top_codes : array-like [shape=(n,)], int
        bottom_codes : array-like [shape=(m,)], int, with ``n == ceil(m / 4)``
        start : np.ndarray [shape=(3,)], optional
            Root position of the first frame, metres. If omitted the root starts at x = z = 0
            and the dance is lifted so its lowest joint touches the floor (y = 0).
        n_frames : int, optional
            Frames to return (at most 16n); default 4m.

        Returns
        -------
        np.ndarray [shape=(T, 24, 3)], float32
            Joints, metres; the root path is integrated from the velocity decoder.
        """
        return self.decode_many([(top_codes, bottom_codes)], starts=[start],
                                n_frames=[n_frames])[0]

    def decode_many(self, codes: Sequence[tuple[Any, Any]], starts: Sequence[Any] | None = None,
                    n_frames: Sequence[int | None] | None = None,
                    batch_size: int = 64) -> list[np.ndarray]:
        """:meth:`decode` for many code sequences, batched by length."""
        codes = [self._check_codes(t, b) for t, b in codes]
        starts = list(starts) if starts is not None else [None] * len(codes)
        n_frames = list(n_frames) if n_frames is not None else [None] * len(codes)
        out: list[Any] = [None] * len(codes)
        groups: dict[int, list[int]] = {}
        for i, (t, _) in enumerate(codes):
            groups.setdefault(len(t), []).append(i)
        for n_top, members in groups.items():
            for s in range(0, len(members), batch_size):
                chunk = members[s:s + batch_size]
                dev = self._device()
                top = torch.as_tensor(np.stack([codes[i][0] for i in chunk]), device=dev)
                bottom = torch.as_tensor(np.stack([_pad_to(codes[i][1], 4 * n_top) for i in chunk]),
                                         device=dev)
                rel, vel = self.model.decode(top, bottom)
                for i, r, v in zip(chunk, rel.cpu().numpy(), vel.cpu().numpy()):
                    T = n_frames[i] or BOTTOM_RATE * len(codes[i][1])
                    if not 1 <= T <= len(r):
                        raise ValueError(f"decode: n_frames must be in 1..{len(r)}, got {T}")
                    out[i] = self._integrate(r[:T], v[:T], starts[i])
        return out

    def _integrate(self, rel: np.ndarray, vel: np.ndarray, start: Any) -> np.ndarray:
        rel = rel.reshape(len(rel), self.config.num_joints, 3).astype(np.float32)
        joints = from_root_relative(rel, vel, start, fps=self.fps)
        if start is None:
            joints[..., 1] -= joints[..., 1].min()
        return joints.astype(np.float32)

    def decode_top(self, top_codes: Any, start: np.ndarray | None = None,
                   n_frames: int | None = None) -> np.ndarray:
        """Joints from the top codes alone (the coarse motion; the bottom half of e_q zero,
        as in training stage 1).

        Parameters
        ----------
        top_codes : array-like [shape=(n,)], int
        start, n_frames
            As in :meth:`decode`; default ``16 n`` frames.

        Returns
        -------
        np.ndarray [shape=(T, 24, 3)], float32
        """
        if self.levels == 1:
            raise ValueError("a single-level tokenizer has no top codes to decode")
        top = np.asarray(top_codes).astype(np.int64, casting="unsafe").ravel()
        if len(top) == 0 or top.min() < 0 or top.max() >= self.k_top:
            raise ValueError(f"decode_top: need top codes in 0..{self.k_top - 1}")
        rel, vel = self.model.decode_top_only(torch.as_tensor(top[None], device=self._device()))
        T = n_frames or TOP_RATE * len(top)
        if not 1 <= T <= TOP_RATE * len(top):
            raise ValueError(f"decode_top: n_frames must be in 1..{TOP_RATE * len(top)}, got {T}")
        return self._integrate(rel[0, :T].cpu().numpy(), vel[0, :T].cpu().numpy(), start)

    def codebook(self, level: str) -> np.ndarray:
        """The code vectors of one level, (K, code_dim); a single-level tokenizer's top
        "codebook" is one zero vector (its top codes are all 0)."""
        if level not in ("top", "bottom"):
            raise ValueError(f"level must be 'top' or 'bottom', got {level!r}")
        if level == "top" and self.levels == 1:
            return np.zeros((1, self.model.vq_bottom.dim), dtype=np.float32)
        vq = self.model.vq_top if level == "top" else self.model.vq_bottom
        return vq.codebook.detach().cpu().numpy().copy()

    def reconstruct(self, joints: Any) -> np.ndarray:
        """Encode then decode a clip, starting from its own first root position."""
        arr = self._prepare(joints, "joints")
        top, bottom = self.encode(arr)
        return self.decode(top, bottom, start=arr[0, 0], n_frames=len(arr))

    def root_velocity(self, top_codes: Any, bottom_codes: Any) -> np.ndarray:
        """The velocity decoder's root velocity (4m, 3), m/s, for one code sequence."""
        top, bottom = self._check_codes(top_codes, bottom_codes)
        n = len(top)
        dev = self._device()
        _, vel = self.model.decode(torch.as_tensor(top[None], device=dev),
                                   torch.as_tensor(_pad_to(bottom, 4 * n)[None], device=dev))
        return vel[0, :4 * len(bottom)].cpu().numpy()

    def decode_code(self, level: str, code: int, context: int | None = None) -> np.ndarray:
        """What one code means: the root-relative poses it decodes to.

        A constant sequence of the code is decoded and the frames of one code in the middle
        are returned (away from the edges of the convolutions).

        Parameters
        ----------
        level : {'top', 'bottom'}
        code : int
        context : int, optional
            For a bottom code, the top code decoded with it; default the top code it occurs
            with most often in the training data.

        Returns
        -------
        np.ndarray [shape=(16, 24, 3) for top, (4, 24, 3) for bottom]
            Root-relative joints, metres (root at the origin). A top code is drawn with the
            stage-1 decoder, which sees only top codes: the coarse motion it stands for.
        """
        k = {"top": self.k_top, "bottom": self.k_bottom}.get(level)
        if k is None:
            raise ValueError(f"level must be 'top' or 'bottom', got {level!r}")
        if level == "top" and self.levels == 1:
            raise ValueError("a single-level tokenizer has no top codes to draw")
        if not 0 <= int(code) < k:
            raise ValueError(f"{level} code must be in 0..{k - 1}, got {code}")
        n, dev = 4, self._device()  # 4 top codes decoded: 64 frames; keep the middle code's
        if level == "top":
            rel, _ = self.model.decode_top_only(torch.full((1, n), int(code), device=dev))
            mid = rel[0, 24:40]
        else:
            ctx = int(self.model.bottom_context[int(code)]) if context is None else int(context)
            rel, _ = self.model.decode(torch.full((1, n), ctx, device=dev),
                                       torch.full((1, 4 * n), int(code), device=dev))
            mid = rel[0, 30:34]
        return mid.cpu().numpy().reshape(len(mid), self.config.num_joints, 3)

    def code_usage(self, clips: Sequence[Any]) -> dict[str, dict[str, float]]:
        """:func:`code_usage` of the top and bottom codes of some clips."""
        codes = self.encode_many(clips)
        out = {"bottom": code_usage(np.concatenate([b for _, b in codes]), self.k_bottom)}
        if self.levels == 2:
            out["top"] = code_usage(np.concatenate([t for t, _ in codes]), self.k_top)
        return out

    @torch.no_grad()
    def set_bottom_context(self, clips: Sequence[Any]) -> None:
        """Record, for every bottom code, the top code it occurs with most often in ``clips``
        (used by :meth:`decode_code`)."""
        if self.levels == 1:
            return
        pairs = np.zeros((self.k_bottom, self.k_top), dtype=np.int64)
        for t, b in self.encode_many(clips):
            np.add.at(pairs, (b, np.repeat(t, 4)[:len(b)]), 1)
        self.model.bottom_context.copy_(torch.as_tensor(pairs.argmax(1)))

    # -- files -------------------------------------------------------------------------------
    def save(self, folder: str | Path) -> Path:
        """Write ``folder/tokenizer.pt`` atomically (config, statistics and weights)."""
        from . import __version__
        state = {k: v.detach().cpu() for k, v in self.model.state_dict().items()}
        return save_checkpoint(Path(folder) / CHECKPOINT_FILE, CHECKPOINT_KIND, self.config,
                               {"model": state}, {"rdkit_dance": __version__})

    @classmethod
    def load(cls, path: str | Path, map_location: str = "cpu") -> "Tokenizer":
        """Read a tokenizer saved by :meth:`save` (a folder or the ``.pt`` file itself).

        Raises
        ------
        CheckpointError
            Missing or corrupt file, another kind of checkpoint, another version, or weights
            that do not fit the stored config.
        """
        path = Path(path)
        file = path / CHECKPOINT_FILE if path.is_dir() else path
        config, state, _ = load_checkpoint(file, CHECKPOINT_KIND, TokenizerConfig, map_location)
        model = MotionVQVAE(config)
        if not isinstance(state, dict) or not isinstance(state.get("model"), dict):
            raise CheckpointError(f"{file}: no model weights in the checkpoint")
        try:
            result = model.load_state_dict(state["model"], strict=False)
        except RuntimeError as exc:  # a tensor of the wrong shape
            lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
            raise CheckpointError(f"{file}: weights do not fit its config "
                                  f"({lines[1] if len(lines) > 1 else lines[0]})") from None
        # Tokenizers saved before the stage-1 decoder was kept lack only that copy: they
        # load, and decode the top codes alone with D (coarser galleries; retrain to fix).
        optional = ("dec_top_motion.", "dec_top_vel.", "top_decoder_saved")
        missing = [k for k in result.missing_keys if not k.startswith(optional)]
        bad = []
        for what, keys in (("missing", missing), ("unexpected", result.unexpected_keys)):
            if keys:
                bad.append(f"{len(keys)} {what} tensors, e.g. {keys[0]!r}")
        if bad:
            raise CheckpointError(f"{file}: weights do not fit its config ({'; '.join(bad)}); "
                                  f"written by another version of rdkit_dance? Retrain it")
        return cls(model.to(map_location))


# -- training (the loop itself is rdkit_dance.train.fit) ---------------------------------------

def register_train_cli(train_sub: Any) -> None:
    """Add ``rdkit-dance train tokenizer`` to the ``train`` command's sub-commands."""
    p = train_sub.add_parser(
        "tokenizer", help="train the VQ-VAE-2 motion tokenizer on a corpus folder",
        description="Train the VQ-VAE-2 motion tokenizer (paper section 2.1) in two stages; "
                    "writes tokenizer.pt, metrics.json and a resumable train_state.pt.")
    p.add_argument("--data", required=True, help="corpus folder (with corpus.json)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--preset", default="tiny", choices=sorted(PRESETS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=None,
                   help="total steps over both stages (default: the preset's)")
    p.add_argument("--levels", type=int, choices=(1, 2), default=None,
                   help="1 = single-level VQ-VAE ablation")
    p.add_argument("--no-vel-acc", action="store_true",
                   help="ablation: drop the velocity/acceleration loss terms (alpha = beta = 0)")
    p.add_argument("--no-resume", action="store_true",
                   help="start over even if a checkpoint exists")
    p.add_argument("--checkpoint-every", type=int, default=200)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cli_train_tokenizer)


def _cli_train_tokenizer(args: Any) -> int:
    import json
    overrides: dict[str, Any] = {}
    if args.levels is not None:
        overrides["levels"] = args.levels
    if args.no_vel_acc:
        overrides.update(alpha=0.0, beta=0.0)
    metrics = train_tokenizer(args.data, args.out, preset=args.preset, seed=args.seed,
                              steps=args.steps, resume=not args.no_resume,
                              checkpoint_every=args.checkpoint_every, progress=not args.quiet,
                              **overrides)
    keys = ("mpjpe_m", "root_velocity_error_mps", "top_usage", "bottom_usage", "train_seconds")
    print(json.dumps({k: metrics[k] for k in keys if k in metrics}, indent=1))
    return 0
