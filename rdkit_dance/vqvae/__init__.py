"""The VQ-VAE-2 motion tokenizer (paper section 2.1): motion <-> two streams of codes.

=======================  ===================================================================
``vqvae/config.py``      :class:`TokenizerConfig` and its :data:`PRESETS` (``tiny``, ``mocap``, ``paper``)
``vqvae/quantize.py``    :class:`Quantizer` (eq. 1, EMA, dead-code restarts),
                         :class:`ProductQuantizer`, :class:`ResidualQuantizer` (G codebooks,
                         one id), :func:`code_usage`
``vqvae/network.py``     the conv encoders E1, E2, decoders D, D_v, the loss (eq. 2-3),
                         :class:`MotionVQVAE`
``vqvae/tokenizer.py``   :class:`Tokenizer`: encode, features, decode, chunked decode,
                         galleries, save/load
``vqvae/details.py``     detail codes at decode: the check of given ones, the training
                         clips' table and the lookup that fills missing ones in
=======================  ===================================================================

The rest of the package speaks to :class:`Tokenizer` only. Its training recipe is
:func:`rdkit_dance.train.train_tokenizer` (``rdkit-dance train tokenizer``). ``TOP_RATE`` and
``BOTTOM_RATE`` (frames per top and bottom code) are :mod:`rdkit_dance.skeleton`'s, re-exported.
This package imports torch: ``import rdkit_dance`` does not import it.
"""
from __future__ import annotations

from ..skeleton import BOTTOM_RATE, CODE_RATIO, TOP_RATE
from .config import PRESETS, TokenizerConfig
from .network import MotionVQVAE, reconstruction_loss
from .quantize import (ProductQuantizer, Quantizer, ResidualQuantizer, code_usage,
                       make_quantizer)
from .tokenizer import CHECKPOINT_FILE, CHECKPOINT_KIND, Tokenizer

__all__ = ["TokenizerConfig", "PRESETS", "Quantizer", "ProductQuantizer", "ResidualQuantizer",
           "make_quantizer", "MotionVQVAE", "Tokenizer", "code_usage",
           "reconstruction_loss", "TOP_RATE", "BOTTOM_RATE", "CODE_RATIO", "CHECKPOINT_KIND",
           "CHECKPOINT_FILE"]
