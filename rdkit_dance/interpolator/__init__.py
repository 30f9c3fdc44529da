"""The conditional pose-interpolation network with joint causal attention (paper 2.3).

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

Beyond the paper: every B position carries a *time-to-arrival* embedding, the number of codes
left until ``p_end`` (as in robust motion in-betweening), so the model knows how far the target
is; the loss is the paper's end-weighted cross entropy (eq. 6)
``mean_n CE_n * f(n/(N-1))``, ``f(x) = a x^2 - a x + 1`` (:func:`end_weight`).

The rooms, in the order the data flows::

    config.py   InterpolatorConfig and its presets (PRESETS, TOP_PRESETS); the generation
                options bundles store (GENERATION_DEFAULTS, GENERATION_PRESETS)
    loss.py     end_weight, span_loss (eq. 6), joint_attention_mask (fig. 5)
    network.py  PoseInterpolator (forward, key/value cache, generate, save/load), KVCache
    decode.py   decode_spans, plan_top_keys, interpolate_dance, load_interpolators; the
                decoding settings' checks (check_decoding, check_generation_options)

The pictures of the mask and the loss weighting are :mod:`rdkit_dance.views.spans`.

Training (spans between beats, batches, held-out accuracy, ``rdkit-dance train
interpolator``) is in :mod:`rdkit_dance.train.interpolator`.
"""
from __future__ import annotations

from ..errors import InterpolatorError
from ..skeleton import BOTTOM_RATE, CODE_RATIO, TOP_RATE
from .config import (GENERATION_DEFAULTS, GENERATION_PRESETS, METRICS_FILE, PRESETS, TOP_PRESETS,
                     InterpolatorConfig)
from .decode import (DECODING_OPTIONS, check_decoding, check_generation_options,
                     decode_spans, interpolate_dance, load_interpolators, plan_top_keys)
from .loss import end_weight, joint_attention_mask, span_loss
from .network import CHECKPOINT_KIND, KVCache, PoseInterpolator

__all__ = ["InterpolatorConfig", "PoseInterpolator", "InterpolatorError", "end_weight",
           "span_loss", "joint_attention_mask", "decode_spans", "plan_top_keys",
           "interpolate_dance", "load_interpolators", "KVCache", "TOP_RATE", "BOTTOM_RATE",
           "CODE_RATIO", "PRESETS", "TOP_PRESETS", "METRICS_FILE", "CHECKPOINT_KIND",
           "GENERATION_DEFAULTS", "GENERATION_PRESETS", "DECODING_OPTIONS", "check_decoding",
           "check_generation_options"]
