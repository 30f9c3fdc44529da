"""The VQ-VAE-2 motion network (paper section 2.1): conv encoders, decoders, loss.

Motion becomes two streams of integer codes, and codes become motion again::

    joints (T,24,3) ──root-relative, normalised──► M (T,72)
        E1: 1-D convs, ×4 down ──► e_bottom (T/4, C) ──quantise──► bottom codes (15 Hz)
        E2: ×4 down more       ──► e_top    (T/16, C) ──quantise──► top codes    (3.75 Hz)
    e_q = concat(upsample(e_q_top), e_q_bottom) (T/4, 2C)
        ──motion decoder D──► M_D (T,72)     ──velocity decoder D_v──► V (T,3) m/s
        ──from_root_relative──► joints (T,24,3)

(×4 = ``BOTTOM_RATE`` and ``CODE_RATIO``, T/16 = T/``TOP_RATE``: :mod:`rdkit_dance.skeleton`.)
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

Not here: the quantiser (:mod:`rdkit_dance.vqvae.quantize`), the numpy-facing wrapper every
other stage uses (:mod:`rdkit_dance.vqvae.tokenizer`), the training recipe
(:mod:`rdkit_dance.train.tokenizer`).
"""
from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ..skeleton import BOTTOM_RATE, CODE_RATIO
from .config import TokenizerConfig
from .quantize import code_usage, make_quantizer

__all__ = ["MotionVQVAE", "reconstruction_loss"]

# Each ×2 resampling is one strided conv: E1 halves the frame rate log2(BOTTOM_RATE) times,
# E2 log2(CODE_RATIO) times more; the decoders double it log2(BOTTOM_RATE) times.
_BOTTOM_HALVINGS = int(math.log2(BOTTOM_RATE))
_TOP_HALVINGS = int(math.log2(CODE_RATIO))
assert 2 ** _BOTTOM_HALVINGS == BOTTOM_RATE and 2 ** _TOP_HALVINGS == CODE_RATIO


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
        self.enc_bottom = _encoder(d, c, _BOTTOM_HALVINGS, cfg.depth)        # E1
        if cfg.levels == 2:
            self.enc_top = _encoder(c, c, _TOP_HALVINGS, cfg.depth)          # E2
            self.pre_top = nn.Conv1d(c, cd, 1)
            self.vq_top = make_quantizer(cfg.k_top, cd, cfg.top_groups, cfg.group_mode, **vq)
        # Bottom pre-quantisation conv: E1 is frozen in stage 2, so the bottom codebook gets
        # a small trainable layer that chooses what of e_bottom to quantise.
        self.pre_bottom = nn.Sequential(nn.Conv1d(c, c, 3, padding=1), *_res_stack(c, 1),
                                        nn.Conv1d(c, cd, 1))
        self.vq_bottom = make_quantizer(cfg.k_bottom, cd, cfg.bottom_groups, cfg.group_mode,
                                        **vq)
        c_q = 2 * cd if cfg.levels == 2 else cd
        self.dec_motion = _decoder(c_q, c, d, _BOTTOM_HALVINGS, cfg.depth)  # D
        self.dec_vel = _decoder(c_q, c, 3, _BOTTOM_HALVINGS, cfg.depth)     # D_v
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
            self.dec_top_motion = _decoder(c_q, c, d, _BOTTOM_HALVINGS, cfg.depth)
            self.dec_top_vel = _decoder(c_q, c, 3, _BOTTOM_HALVINGS, cfg.depth)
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
            # Each top code covers exactly the CODE_RATIO bottom slots under it: repeat, concat.
            up = q_t.repeat_interleave(CODE_RATIO, dim=2)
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
            t_idx = torch.zeros(b_idx.shape[0], b_idx.shape[1] // CODE_RATIO, dtype=torch.long,
                                device=b_idx.device)
        else:
            _, t_idx, _ = self._quantise_top(e_t)
        return t_idx, b_idx

    @torch.no_grad()
    def features(self, rel: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor]:
        """The vectors :meth:`encode` quantises, before quantisation (e of eq. 1).

        Root-relative joints (B, T, 3J) metres, T % 16 == 0 -> top (B, T/16, D) or None (one
        level), bottom (B, T/4, D); D the code width. The same layers as :meth:`encode`, so
        ``vq.distances(features).argmin(-1)`` is its codes.
        """
        m = (rel - self.mean) / self.std
        e_b, e_t = self._features(m)
        z_b = self.pre_bottom(e_b).transpose(1, 2)
        z_t = None if e_t is None else self.pre_top(e_t).transpose(1, 2)
        return z_t, z_b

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
        top codes alone) or ``'bottom'`` (bottom codebook and the decoders; with one level,
        or with ``config.stage2_encoder``, also E1)."""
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
        if not two or self.config.stage2_encoder:
            bottom_parts.append(self.enc_bottom)
        train = top_parts if stage == "top" else bottom_parts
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
            if cfg.levels == 2 and cfg.stage2_encoder:
                e_b = self.enc_bottom(m.transpose(1, 2))    # E1 trains on the bottom loss
                with torch.no_grad():  # E2 and the top codebook stay frozen
                    q_t, _, _ = self._quantise_top(self.enc_top(e_b.detach()))
            elif cfg.levels == 2:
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
