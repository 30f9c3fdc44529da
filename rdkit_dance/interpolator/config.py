"""The pose interpolator's config and its named presets (one per level).

:class:`InterpolatorConfig` is the frozen dataclass stored inside every interpolator
checkpoint; :data:`PRESETS` (the bottom model, the default level) and :data:`TOP_PRESETS` (the
top model) are the tables :meth:`InterpolatorConfig.preset` reads (the project's one preset
idiom, :mod:`rdkit_dance.presets`). The network is in :mod:`.network`, its loss in
:mod:`.loss`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from ..presets import pick_preset
from ..skeleton import BOTTOM_RATE, CODE_RATIO, TOP_RATE

__all__ = ["InterpolatorConfig", "PRESETS", "TOP_PRESETS", "METRICS_FILE"]

#: Held-out accuracy and training figures beside ``top.pt`` / ``bottom.pt``.
METRICS_FILE = "metrics.json"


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
        return (self.max_span + CODE_RATIO - 2) // CODE_RATIO + 1

    @property
    def rate(self) -> int:
        """Motion frames per code at this level."""
        return TOP_RATE if self.level == "top" else BOTTOM_RATE

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> "InterpolatorConfig":
        """A named preset of the level in ``overrides`` (default ``'bottom'``).

        ``'tiny'`` (2 CPU cores, minutes) or ``'paper'`` (12 layers, 512 channels). The top
        level reads :data:`TOP_PRESETS`, the bottom level :data:`PRESETS`. Codebook sizes and
        ``style_dim`` come from the tokenizer and style encoder, as overrides.

        Raises
        ------
        ValueError
            Unknown preset, unknown field, or field values the config refuses.
        """
        table = TOP_PRESETS if overrides.get("level", cls.level) == "top" else PRESETS
        return pick_preset(table, name, overrides, "interpolator")


#: Bottom-model presets (the default level).
PRESETS: dict[str, InterpolatorConfig] = {
    # 2 layers of 64 channels: trains both levels on 2 CPU cores in minutes; the bundled
    # models (data/samples/bundle) were made with it.
    "tiny": InterpolatorConfig(level="bottom", n_layer=2, n_head=4, n_embd=64, dropout=0.1,
                               max_span=48, steps=800, batch_size=64, lr=1e-3),
    # The paper's 12 layers and 512 channels, but 8 heads of 64 instead of the paper's 12
    # (512 is not divisible by 12); lr 3e-5 as in the paper.
    "paper": InterpolatorConfig(level="bottom", n_layer=12, n_head=8, n_embd=512, dropout=0.1,
                                max_span=128, steps=100_000, batch_size=64, lr=3e-5),
}

#: Top-model presets: the bottom ones at level ``'top'``, except the tiny step budget.
TOP_PRESETS: dict[str, InterpolatorConfig] = {
    # Half the bottom model's steps: at 3.75 Hz a span between beats has only 0-2 interior
    # top codes, and more steps only overfit a small corpus.
    "tiny": dataclasses.replace(PRESETS["tiny"], level="top", steps=400),
    "paper": dataclasses.replace(PRESETS["paper"], level="top"),
}
