"""Moved: the interpolators' training is now :mod:`rdkit_dance.train.interpolator` (the recipe)
and :mod:`rdkit_dance.train.spans` (its data); ``rdkit-dance train interpolator`` is in
:mod:`rdkit_dance.train.cli`.

This module only re-exports those names so that ``from rdkit_dance.interpolator_train import
train_interpolator`` keeps working for one release; import from :mod:`rdkit_dance.train`
instead.
"""
from __future__ import annotations

from .train.interpolator import (CodedClip, SpanBatches, clip_beat_frames, code_corpus,
                                 evaluate_spans, position_groups, spans_from_codes,
                                 train_interpolator, train_on_codes)

__all__ = ["CodedClip", "SpanBatches", "spans_from_codes", "evaluate_spans", "position_groups",
           "train_on_codes", "clip_beat_frames", "code_corpus", "train_interpolator"]
