"""The tokenizer's configuration: :class:`TokenizerConfig` and its named :data:`PRESETS`.

A frozen dataclass stored in every checkpoint (so a tokenizer always knows how it was made),
with the package's one preset idiom (:mod:`rdkit_dance.presets`): ``tiny`` trains on 2 CPU
cores in minutes, ``paper`` has the sizes of the paper's section 3.1. Each preset's measured
reason is in the comment above the table.

Not here: the network (:mod:`rdkit_dance.vqvae.network`) and its training
(:mod:`rdkit_dance.train.tokenizer`). Only the standard library and the skeleton's facts are
imported.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..presets import pick_preset
from ..skeleton import FPS, NUM_JOINTS, TOP_RATE

__all__ = ["TokenizerConfig", "PRESETS", "group_codes"]


def group_codes(num_codes: int, groups: int) -> int:
    """K_g with ``K_g ** groups == num_codes``.

    Raises
    ------
    ValueError
        No such integer.
    """
    k = max(1, round(num_codes ** (1.0 / groups)))
    for cand in (k - 1, k, k + 1):
        if cand >= 1 and cand ** groups == num_codes:
            return cand
    raise ValueError(f"{num_codes} codes cannot be split into {groups} equal codebooks: it is "
                     f"not a {groups}-th power (e.g. {k ** groups})")


@dataclass(frozen=True)
class TokenizerConfig:
    """Sizes and training settings of the tokenizer; stored in every checkpoint.

    Use a preset: ``TokenizerConfig.preset("tiny")`` (CPU, minutes), ``"mocap"`` (real
    motion capture on a CPU: steps that follow the corpus, early stopping) or ``"paper"``
    (the paper's sizes, GPU). Override fields with keyword arguments.
    """

    name: str = "tiny"
    channels: int = 64            # C, per-level feature width (paper: 512)
    code_dim: int = 0             # width of the codes; 0 = C (paper). Smaller = factorised codes
    k_top: int = 64               # top codebook size (paper: 256)
    k_bottom: int = 512           # bottom codebook size (paper: 512): the number of bottom ids
    bottom_groups: int = 1        # G > 1: product quantisation, G codebooks of k_bottom^(1/G)
                                  # codes on C/G channels each, one combined id (quantize.py)
    top_groups: int = 1           # the same for the top level
    group_mode: str = "product"    # how the groups combine: 'product' (channel slices) or
                                  # 'residual' (each quantises the remainder)
    detail_layers: int = 0        # L > 0: every bottom code gets L residual detail codes
                                  # (each quantises what the code and the details before it
                                  # left); the id stays the bottom code (docs/tokenizer.md)
    k_detail: int = 0             # codes per detail codebook; 0 = k_bottom
    detail_dropout: float = 0.5   # training: the fraction of windows decoded with a random
                                  # number (0..L) of their details, so fewer decode sanely
    detail_lookup: bool = False   # with details: after training, keep the training clips' ids
                                  # and details; a sequence without details (generated) takes
                                  # each slot's details from a training slot of the same ids
                                  # around it (Tokenizer.set_detail_table; on in mocap,
                                  # docs/tokenizer.md)
    detail_steps: int = 0         # > 0 (with details): a third stage of this many steps trains
                                  # a predictor of the details from the ids, which decodes
                                  # code sequences that come without details (generated ones)
    levels: int = 2               # 2 = VQ-VAE-2; 1 = single-level VQ-VAE ablation (Table 2)
    stage2_encoder: bool = False  # stage 2 also trains E1 (the top codes follow it); False:
                                  # E1 frozen after stage 1 (the paper's two stages)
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
    window: int = 64              # frames per training window (a multiple of TOP_RATE)
    batch_size: int = 32
    lr: float = 2e-3
    steps_top: int = 800          # stage 1; a single-level model trains one stage of
    steps_bottom: int = 1600      # steps_top + steps_bottom steps (the same budget)
    grad_clip: float = 1.0
    augment: bool = False         # random turns about y + left/right mirroring of windows
    augment_turn: float = 360.0   # turns drawn within +-augment_turn/2 degrees (360: any);
                                  # 0 with augment: mirroring alone
    # work that scales with the corpus, and early stopping (the mocap preset; docs/tokenizer.md)
    epochs: float = 0.0           # > 0: steps = epochs x training frames / (batch x window),
    min_steps: int = 0            # at least this, at most steps_top + steps_bottom (the ratio
                                  # of the two stages kept); 0: the fixed step counts
    val_fraction: float = 0.0     # > 0: the last fraction of every training clip validates
    val_every: int = 200          # steps between validations (held-out MPJPE of the stage)
    patience: int = 0             # validations without 0.2 % improvement that end a stage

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
        if self.group_mode not in ("product", "residual"):
            raise ValueError(f"group_mode must be 'product' or 'residual', "
                             f"got {self.group_mode!r}")
        cd = self.code_dim or self.channels
        for level in ("top", "bottom"):
            g, k = getattr(self, f"{level}_groups"), getattr(self, f"k_{level}")
            if g < 1 or (self.group_mode == "product" and cd % g):
                raise ValueError(f"{level}_groups must be a positive divisor of the code width "
                                 f"{cd}, got {g}")
            try:
                group_codes(k, g)
            except ValueError as exc:
                raise ValueError(f"k_{level} = {k} with {level}_groups = {g}: {exc}") from None
        for f in ("detail_layers", "k_detail", "detail_steps"):
            if getattr(self, f) < 0:
                raise ValueError(f"{f} must be 0 or more, got {getattr(self, f)}")
        if not 0.0 <= self.detail_dropout <= 1.0:
            raise ValueError(f"detail_dropout must be in [0, 1], got {self.detail_dropout}")
        if not 0.0 <= self.val_fraction < 0.5:
            raise ValueError(f"val_fraction must be in [0, 0.5), got {self.val_fraction}")
        for f in ("epochs", "min_steps", "patience"):
            if getattr(self, f) < 0:
                raise ValueError(f"{f} must be 0 or more, got {getattr(self, f)}")
        if not 0.0 <= self.augment_turn <= 360.0:
            raise ValueError(f"augment_turn must be in [0, 360] degrees, got {self.augment_turn}")
        if self.val_every < 1:
            raise ValueError(f"val_every must be positive, got {self.val_every}")

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> "TokenizerConfig":
        """A named preset (``'tiny'``, ``'mocap'`` or ``'paper'``) with some fields overridden.

        Raises
        ------
        ValueError
            An unknown preset name or field.
        """
        return pick_preset(PRESETS, name, overrides, "tokenizer")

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
#: ``mocap``: real motion capture on 2 CPU cores (docs/real-data.md has every figure and its
#: command: CMU salsa, 356 s of training takes, takes 07/14/15 held out; the procedural
#: corpus). Its work follows the corpus: 150 passes over the training frames in windows, at
#: least tiny's 2,400 steps and at most 2,000 + 4,000 (reached from about 15 min of mocap;
#: ~4 min on an idle machine), split 1:2 as tiny's. K = 128/1024: 6.85 -> 6.44 cm held out on
#: the salsa, 2.94 -> 2.91 on the procedural corpus. C stays 64: C = 128 gave 6.62 vs 6.60 cm
#: at twice the time per step and 3.4x the file. No augmentation: at C = 128 it raised the
#: training-clip error from 3.8 to 6.3 cm and the held-out one from 6.55 to 6.77. No
#: validation split: holding out the last 10 % of every clip never stopped it early (the
#: held-out error still fell at the end) and cost 6.44 -> 6.61 cm on the salsa
#: (``val_fraction``/``patience`` turn it on). Four detail codes of 1,024 under every bottom
#: code (residual, detail dropout 0.5): 6.44 -> 3.38 cm held out on the salsa (1, 2, 3, 5
#: details: 4.96, 4.21, 3.70, 3.19 cm; 256-code details 4.05 cm at 3), the ids alone
#: 6.66 cm; no detail predictor (its most likely details decoded the ids to 7.34 cm).
#: Generated codes come without details: ``detail_lookup`` gives them the training takes'
#: details by context. Alone it lowered FID_k over 10-s windows 140 -> 120 (mean of seeds
#: 0-9) but raised the contact-foot speed 1.16x -> 1.35x the dancers'; with the root's path
#: from the feet (the generation option root_from_feet) 115 -> 98 to the recordings and
#: 95 -> 90 on the takes' own beats, the feet at 0.94x and 1.10x (docs/motion-cleanup.md).
PRESETS: dict[str, TokenizerConfig] = {
    "tiny": TokenizerConfig(),
    "paper": TokenizerConfig(name="paper", channels=512, k_top=256, k_bottom=512, depth=2,
                             window=240, batch_size=64, lr=1e-5, vel_weight=1.0,
                             restart_threshold=1.0, steps_top=100_000, steps_bottom=100_000),
    "mocap": TokenizerConfig(name="mocap", k_top=128, k_bottom=1024, epochs=150,
                             min_steps=2400, steps_top=2000, steps_bottom=4000,
                             detail_layers=4, detail_lookup=True),
}
