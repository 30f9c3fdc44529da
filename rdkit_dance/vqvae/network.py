"""The VQ-VAE-2 motion network (paper section 2.1): conv encoders, decoders, loss.

Motion becomes two streams of integer codes, and codes become motion again::

    joints (T,24,3) ──root-relative, normalised──► M (T,72)
        E1: 1-D convs, ×4 down ──► e_bottom (T/4, C) ──quantise──► bottom codes (15 Hz)
        E2: ×4 down more       ──► e_top    (T/16, C) ──quantise──► top codes    (3.75 Hz)
    e_q = concat(upsample(e_q_top), e_q_bottom) (T/4, 2C)
        ──motion decoder D──► M_D (T,72)     ──velocity decoder D_v──► V (T,3) m/s
        ──from_root_relative──► joints (T,24,3)

(×4 = ``BOTTOM_RATE`` and ``CODE_RATIO``, T/16 = T/``TOP_RATE``: :mod:`rdkit_dance.skeleton`.)
With ``config.detail_layers`` L > 0 every bottom code also carries L detail codes, residual
codes of what it left (e_q_bottom is then the sum of the code and its details); the ids stay
the bottom codes, and stage 2 trains the detail codebooks with the bottom one.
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
from .quantize import Quantizer, code_usage, make_quantizer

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


class DetailPredictor(nn.Module):
    """The detail codes of a code sequence that has none (a generated one), from its ids.

    Detail l of a slot is predicted from the top code vector above it and the bottom code
    vector plus the details 1..l-1 chosen so far, over a window of neighbouring slots
    (1-D convs, dilations 1, 3, 9: 27 slots = 1.8 s): ``logits(q_top, q_partial, l)`` ->
    (B, T/4, K_detail). Trained by cross-entropy on the encoder's details of the training
    clips (teacher forcing); :meth:`MotionVQVAE.predict_details` picks them greedily, layer
    by layer, as MoMask's residual transformer does for its residual layers.
    """

    def __init__(self, code_dim: int, channels: int, layers: int, num_codes: int,
                 top: bool = True) -> None:
        super().__init__()
        c_in = 2 * code_dim if top else code_dim
        self.inp = nn.Conv1d(c_in, channels, 3, padding=1)
        self.layer = nn.Embedding(layers, channels)
        self.blocks = nn.Sequential(*[_ResBlock(channels, 3 ** i) for i in range(3)])
        self.out = nn.Conv1d(channels, num_codes, 1)

    def forward(self, q_top: torch.Tensor | None, q_partial: torch.Tensor,
                layer: int) -> torch.Tensor:
        """q_top (B, C', T/4) (upsampled; None with one level), q_partial (B, C', T/4) ->
        logits (B, T/4, K_detail)."""
        x = q_partial if q_top is None else torch.cat([q_top, q_partial], 1)
        h = self.inp(x) + self.layer.weight[layer][None, :, None]
        return self.out(F.relu(self.blocks(h))).transpose(1, 2)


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
        if cfg.detail_layers:
            # Made last, so that every module above draws the same initial weights as in a
            # tokenizer without details. Detail l quantises what the bottom code and details
            # 1..l-1 left of the same vector (residual VQ); the decoder reads their sum.
            kd = cfg.k_detail or cfg.k_bottom
            self.vq_detail = nn.ModuleList(Quantizer(kd, cd, **vq)
                                           for _ in range(cfg.detail_layers))
            # The training clips' ids and details (Tokenizer.set_detail_table; empty until
            # then): the details a code sequence without any gets, by its ids' context.
            self.register_buffer("detail_table_ids", torch.zeros(0, dtype=torch.int32))
            self.register_buffer("detail_table_codes",
                                 torch.zeros(0, cfg.detail_layers, dtype=torch.int32))
            if cfg.detail_steps:
                self.detail_predictor = DetailPredictor(cd, c, cfg.detail_layers, kd,
                                                        top=cfg.levels == 2)
                self.register_buffer("detail_predictor_trained", torch.tensor(False))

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

    def _quantise_bottom(self, e_b: torch.Tensor, keep: torch.Tensor | None = None):
        """Bottom codes of e_bottom (B, C, T/4): quantised (B, C', T/4) with straight-through
        gradients, ids (B, T/4), commitment loss, and the detail codes (B, T/4, L) or None.
        ``keep`` (B,) decodes each window with only its first ``keep`` details (training's
        detail dropout); the codes are the same either way."""
        z = self.pre_bottom(e_b).transpose(1, 2)
        q, idx, loss = self.vq_bottom(z)
        if not self.config.detail_layers:
            return q.transpose(1, 2), idx, loss, None
        total = q.detach()
        rest = z - total
        details, loss = [], [loss]
        for layer, vq in enumerate(self.vq_detail):
            q_l, i_l, loss_l = vq(rest)
            q_l = q_l.detach()            # the code's value; gradients reach z straight through
            rest = rest - q_l
            total = total + (q_l if keep is None else q_l * (keep > layer).view(-1, 1, 1))
            details.append(i_l)
            loss.append(loss_l)
        q = z + (total - z).detach()
        return q.transpose(1, 2), idx, torch.stack(loss).sum(), torch.stack(details, -1)

    @property
    def has_detail_predictor(self) -> bool:
        """True when the tokenizer has details and a trained predictor of them."""
        return (bool(self.config.detail_layers) and hasattr(self, "detail_predictor")
                and bool(self.detail_predictor_trained))

    def _top_up(self, top: torch.Tensor) -> torch.Tensor | None:
        if self.config.levels != 2:
            return None
        return self.vq_top.lookup(top).transpose(1, 2).repeat_interleave(CODE_RATIO, dim=2)

    @torch.no_grad()
    def predict_details(self, top: torch.Tensor, bottom: torch.Tensor) -> torch.Tensor:
        """Detail codes (B, 4n, L) for ids top (B, n), bottom (B, 4n): the predictor's most
        likely detail of every slot, layer by layer (each layer sees the ones before)."""
        q_t = self._top_up(top)
        partial = self.vq_bottom.lookup(bottom)
        out = []
        for layer, vq in enumerate(self.vq_detail):
            logits = self.detail_predictor(q_t, partial.transpose(1, 2), layer)
            d = logits.argmax(-1)
            out.append(d)
            partial = partial + vq.lookup(d)
        return torch.stack(out, -1)

    def detail_vectors(self, detail: torch.Tensor) -> torch.Tensor:
        """The summed code vectors of detail codes (..., L) -> (..., C'); L may be fewer than
        the tokenizer's (the first L details); a code of -1 adds nothing."""
        out = 0
        for layer in range(detail.shape[-1]):
            d = detail[..., layer]
            v = self.vq_detail[layer].lookup(d.clamp_min(0))
            out = out + torch.where((d >= 0)[..., None], v, torch.zeros_like(v))  # -1: none
        return out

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
    def encode(self, rel: torch.Tensor, details: bool = False):
        """Root-relative joints (B, T, 3J), T % 16 == 0 -> top (B, T/16), bottom (B, T/4) codes,
        and with ``details`` also the detail codes (B, T/4, L) (L = 0 without details).
        With one level the top codes are all 0."""
        m = (rel - self.mean) / self.std
        e_b, e_t = self._features(m)
        _, b_idx, _, d_idx = self._quantise_bottom(e_b)
        if e_t is None:
            t_idx = torch.zeros(b_idx.shape[0], b_idx.shape[1] // CODE_RATIO, dtype=torch.long,
                                device=b_idx.device)
        else:
            _, t_idx, _ = self._quantise_top(e_t)
        if not details:
            return t_idx, b_idx
        if d_idx is None:
            d_idx = torch.zeros(*b_idx.shape, 0, dtype=torch.long, device=b_idx.device)
        return t_idx, b_idx, d_idx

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
    def decode(self, top: torch.Tensor, bottom: torch.Tensor,
               detail: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Codes top (B, n), bottom (B, 4n) and optionally detail codes (B, 4n, L' <= L) ->
        rel (B, 16n, 3J) metres, velocity (B, 16n, 3) m/s. Without ``detail`` the bottom codes
        alone are decoded (what detail dropout trains the decoder for)."""
        q_b = self.vq_bottom.lookup(bottom)
        if detail is not None and detail.shape[-1]:
            q_b = q_b + self.detail_vectors(detail)
        q_b = q_b.transpose(1, 2)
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
        if stage not in ("top", "bottom", "detail"):
            raise ValueError(f"stage must be 'top', 'bottom' or 'detail', got {stage!r}")
        if stage == "detail" and not hasattr(self, "detail_predictor"):
            raise ValueError("this tokenizer has no detail predictor to train "
                             "(detail_layers and detail_steps)")
        two = self.config.levels == 2
        if stage == "detail":
            for p in self.parameters():
                p.requires_grad_(False)
            for p in self.detail_predictor.parameters():
                p.requires_grad_(True)
            for vq in self.quantizers():
                vq.frozen = True
            self.detail_predictor_trained.fill_(True)
            return
        if stage == "top" and not two:
            raise ValueError("a single-level tokenizer has no top stage")
        top_parts = [self.enc_bottom, self.enc_top, self.pre_top, self.vq_top,
                     self.dec_motion, self.dec_vel] if two else []
        for p in self.parameters():
            p.requires_grad_(False)
        bottom_parts = [self.pre_bottom, self.vq_bottom, self.dec_motion, self.dec_vel]
        if self.config.detail_layers:
            bottom_parts.append(self.vq_detail)
            for vq in self.vq_detail:
                vq.frozen = stage != "bottom"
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

    def quantizers(self) -> list[nn.Module]:
        """Every quantiser of the model (top, bottom, details)."""
        out = [self.vq_bottom] + ([self.vq_top] if self.config.levels == 2 else [])
        return out + (list(self.vq_detail) if self.config.detail_layers else [])

    def _detail_loss(self, m: torch.Tensor) -> tuple[torch.Tensor, dict]:
        """Stage 3: cross-entropy of the detail predictor on the encoder's own details."""
        with torch.no_grad():
            e_b, e_t = self._features(m)
            top = self._quantise_top(e_t)[1] if e_t is not None else None
            _, bottom, _, detail = self._quantise_bottom(e_b)
            q_t = None if top is None else self._top_up(top)
            partial = self.vq_bottom.lookup(bottom)
        losses, hits = [], []
        for layer, vq in enumerate(self.vq_detail):
            logits = self.detail_predictor(q_t, partial.transpose(1, 2), layer)
            target = detail[..., layer]
            losses.append(F.cross_entropy(logits.reshape(-1, logits.shape[-1]),
                                          target.reshape(-1)))
            hits.append((logits.argmax(-1) == target).float().mean())
            partial = partial + vq.lookup(target)
        loss = torch.stack(losses).mean()
        return loss, {"loss": loss.detach(), "accuracy": torch.stack(hits).mean().detach()}

    def loss(self, rel: torch.Tensor, vel: torch.Tensor, stage: str) -> tuple[torch.Tensor, dict]:
        """Training loss of one stage (eq. 2-3) on rel (B, T, 3J) metres and vel (B, T, 3) m/s;
        stage ``'detail'``: the detail predictor's cross-entropy.

        Returns the scalar loss and a dict of detached parts for logging.
        """
        cfg = self.config
        m, v = self.normalise(rel, vel)
        if stage == "detail":
            return self._detail_loss(m)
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
            keep = None
            if cfg.detail_layers and self.training and cfg.detail_dropout:
                # detail dropout (SoundStream's quantiser dropout): some windows decode with
                # only their first n details, n uniform in 0..L, so the bottom codes alone
                # (and any first few details) decode to motion too
                n = len(e_b)
                drop = torch.rand(n, device=e_b.device) < cfg.detail_dropout
                fewer = torch.randint(0, cfg.detail_layers + 1, (n,), device=e_b.device)
                keep = torch.where(drop, fewer, torch.full_like(fewer, cfg.detail_layers))
            q_b, idx, vq_loss, _ = self._quantise_bottom(e_b, keep)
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
