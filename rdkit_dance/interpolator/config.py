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

__all__ = ["InterpolatorConfig", "PRESETS", "TOP_PRESETS", "METRICS_FILE", "GENERATION_DEFAULTS",
           "GENERATION_PRESETS"]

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
    weight_decay : float
        AdamW weight decay (0: none, as ``tiny``).
    schedule, warmup : str, int
        Learning-rate schedule (``'constant'`` or ``'cosine'``, :class:`rdkit_dance.train.loop.Stage`)
        and linear warm-up steps.
    val_fraction : float
        Share of every training clip's spans, its last ones in time, kept out of training to
        stop it early (with ``patience``); 0 trains on every span for ``steps``.
    copy_head : bool
        Add the pointer-like copy head (:class:`~rdkit_dance.interpolator.PoseInterpolator`):
        learned logit boosts for p_start, p_end and the previous code.
    augment : int
        Turned and mirrored copies of every training dance re-encoded as extra span data
        (:func:`rdkit_dance.train.spans.turned_copies`; read from the bottom config when both
        levels train); 0: the dances alone.
    scheduled_sampling : float
        Share of the fed codes replaced by the model's own greedy guesses in training
        (:mod:`rdkit_dance.train.interpolator`), against the gap between teacher forcing and
        greedy decoding; 0: teacher forcing alone.
    patience, validate_every : int
        Early stopping: validate the held-out loss every ``validate_every`` steps, end the
        level when ``patience`` validations in a row did not improve it, and keep the best
        weights (0: never stop early).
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
    weight_decay: float = 0.0
    schedule: str = "constant"
    warmup: int = 0
    val_fraction: float = 0.0
    patience: int = 0
    validate_every: int = 100
    copy_head: bool = False
    scheduled_sampling: float = 0.0
    augment: int = 0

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
        if self.schedule not in ("constant", "cosine"):
            raise ValueError(f"InterpolatorConfig.schedule must be 'constant' or 'cosine', "
                             f"got {self.schedule!r}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if not 0.0 <= self.scheduled_sampling <= 1.0:
            raise ValueError(f"scheduled_sampling must be in [0, 1], got {self.scheduled_sampling}")
        if self.patience and not self.val_fraction:
            raise ValueError("patience needs val_fraction > 0 (spans to validate on)")
        if self.augment < 0:
            raise ValueError(f"InterpolatorConfig.augment must be >= 0, got {self.augment}")
        for name in ("codebook_size", "top_codebook_size", "style_dim", "n_layer",
                     "validate_every"):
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

        ``'tiny'`` (2 CPU cores, minutes), ``'mocap'`` (real motion capture on a CPU) or
        ``'paper'`` (12 layers, 512 channels). The top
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
    # Real motion capture on 2 CPU cores (docs/interpolator.md, "Real motion capture"): tiny's
    # network, trained on 3 turned and mirrored copies of every dance besides the dance (on 6
    # min of salsa tiny overfits: train 0.92 vs held-out 0.16 teacher forced), with scheduled
    # sampling 0.8 (greedy decoding otherwise holds codes: 72-80 % repeats against the data's
    # 25 %), stopped on the held-out loss of the last 10 % of every training dance.
    "mocap": InterpolatorConfig(level="bottom", n_layer=2, n_head=4, n_embd=64, dropout=0.1,
                                max_span=48, steps=2000, batch_size=64, lr=1e-3, augment=3,
                                scheduled_sampling=0.8, val_fraction=0.1, patience=3,
                                validate_every=100),
}

#: Top-model presets: the bottom ones at level ``'top'``, except the tiny step budget.
TOP_PRESETS: dict[str, InterpolatorConfig] = {
    # Half the bottom model's steps: at 3.75 Hz a span between beats has only 0-2 interior
    # top codes, and more steps only overfit a small corpus.
    "tiny": dataclasses.replace(PRESETS["tiny"], level="top", steps=400),
    "paper": dataclasses.replace(PRESETS["paper"], level="top"),
    "mocap": dataclasses.replace(PRESETS["mocap"], level="top", steps=1000),
}


#: How :func:`rdkit_dance.pipeline.generate` decodes and walks when neither the caller nor the
#: bundle says otherwise: the paper's greedy decoding (eq. 4) and plain walk.
GENERATION_DEFAULTS: dict[str, Any] = {
    "interp_temperature": 0.0,    # 0: greedy argmax
    "interp_top_k": None,         # sampling restricted to the k likeliest codes
    "interp_top_p": None,         # ... and to the nucleus of this probability (None: off)
    "repeat_penalty": 0.0,        # logit penalty on holding the previous code (decode_spans)
    "max_hold": None,             # a code held this often in a row must change (None: off)
    "merge_similar": 0.0,         # rdkit_dance.graph.merge_similar share (0: off)
    "neighbours": 0,              # rdkit_dance.graph.neighbour_transitions k (0: off)
    "neighbour_weight": 0.0,      # ... and its weight
    "walk_seed_from_music": False,  # the walk's draws depend on the music's beats too
    "root_from_feet": False,      # the root's path over the floor from the supporting foot
                                  # (rdkit_dance.contact.root_from_feet), not the decoder's
}

#: Generation options a bundle trained with a preset stores (manifest ``"generation"``,
#: written by ``train all``); a bundle without them (the shipped tiny one) generates with
#: :data:`GENERATION_DEFAULTS`. Measured in docs/interpolator.md, "Real motion capture".
GENERATION_PRESETS: dict[str, dict[str, Any]] = {
    "tiny": {},
    "paper": {},
    # Greedy decoding holds a code after each key motion about twice as long as dancers do
    # (salsa: 2.8 bottom codes against 1.2), which puts the motion beat 1-2 frames after the
    # beat; a penalty of 0.5 on holding brings it to the data's timing. It still holds 57 % of
    # the bottom codes (the data: 30 %): a code held twice must change (max_hold 2) takes that
    # to 38 %, the spans' speed from 0.74 to 0.78 of the dancers'. A walk on real mocap is
    # nearly a replay of a training take, so one seed gave every song the same routine:
    # walk_seed_from_music draws the walk's seed from the seed and the music's key frames.
    # Together on the salsa development split (one dance per held-out take, seeds 0-9 and
    # 10-19 each alone): Dist_k 0.92 / 0.83 -> 1.23 / 1.29 x the real takes', FID_k over
    # 10-s windows 191 / 204 -> 179 / 160 (docs/graph.md, "Walks on real dance").
    # The velocity decoder gives generated codes little travel (the root at 0.56 of the
    # dancers' speed, their feet sliding): root_from_feet gives the root its steps. Salsa
    # test split, seeds 0-9 each alone, the tokenizer's ids alone: FID_k over 10-s windows
    # 117 -> 95 on the takes' own beats, 140 -> 115 to the recordings; contact-foot speed
    # 1.28x -> 1.02x and 1.16x -> 0.87x (docs/motion-cleanup.md, "The root from the feet").
    # train all keeps it only where its check on the training clips finds that it brings the
    # generated dances' root speed nearer the dancers' (train.bundle.check_root_from_feet).
    "mocap": {"repeat_penalty": 0.5, "max_hold": 2, "walk_seed_from_music": True,
              "root_from_feet": True},
}
