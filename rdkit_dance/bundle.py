"""Model bundles: one folder with everything :func:`rdkit_dance.pipeline.generate` needs.

::

    bundle/
      manifest.json     versions, preset, data, training seconds, metrics, file checksums
      tokenizer/        tokenizer.pt (VQ-VAE-2, rdkit_dance.vqvae)
      graph.json        the key-motion transition graph (rdkit_dance.graph)
      interpolator/     top.pt, bottom.pt (rdkit_dance.interpolator), style.pt (rdkit_dance.style)

``rdkit-dance train all`` writes one (:func:`rdkit_dance.pipeline.train_all`); a tiny one
ships in ``data/samples/bundle``. This module only finds and loads them; torch is imported
when a bundle is loaded, not before.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .checkpoint import read_manifest, verify_files
from .datasets import samples_dir
from .errors import BundleError

__all__ = ["Bundle", "BundleError", "load_bundle", "default_bundle_path", "sample_clip",
           "sample_music_path", "BUNDLE_FORMAT", "MANIFEST"]

#: Layout version of a bundle folder's manifest.
BUNDLE_FORMAT = 1
#: The manifest's file name inside a bundle folder.
MANIFEST = "manifest.json"


def default_bundle_path() -> Path:
    """The tiny pretrained bundle shipped in ``data/samples/bundle`` (override the folder with
    the ``RDKIT_DANCE_BUNDLE`` environment variable)."""
    env = os.environ.get("RDKIT_DANCE_BUNDLE")
    return Path(env) if env else samples_dir() / "bundle"


def sample_clip():
    """A bundled clip with music (the first test-split clip of ``data/samples/corpus``):
    music the bundled models never heard, with its ground-truth dance and genre."""
    from .datasets import load_corpus, sample_corpus_path
    corpus = load_corpus(sample_corpus_path())
    clips = [c for c in corpus.test if c.music] or [c for c in corpus if c.music]
    if not clips:
        raise BundleError(f"{corpus.root}: no clip with music")
    return clips[0]


def sample_music_path() -> Path:
    """The music file of :func:`sample_clip`."""
    return sample_clip().music


@dataclass
class Bundle:
    """Everything :func:`generate` needs, loaded from one folder.

    Attributes
    ----------
    tokenizer : rdkit_dance.vqvae.Tokenizer
    graph : rdkit_dance.graph.TransitionGraph
    style : rdkit_dance.style.StyleEncoder or None
        None when the interpolators were trained without a style vector.
    top_model, bottom_model : rdkit_dance.interpolator.PoseInterpolator
    manifest : dict
    path : Path
    """

    tokenizer: Any
    graph: Any
    style: Any
    top_model: Any
    bottom_model: Any
    manifest: dict = field(default_factory=dict)
    path: Path | None = None

    @property
    def genres(self) -> list[str]:
        return self.graph.genres

    def __repr__(self) -> str:
        return (f"Bundle({str(self.path)!r}, genres={self.genres}, "
                f"nodes={len(self.graph)}, preset={self.manifest.get('preset')!r})")


def load_bundle(folder: str | Path | None = None) -> Bundle:
    """Load a bundle folder (default: :func:`default_bundle_path`).

    Raises
    ------
    BundleError
        If the folder or one of its parts is missing; the message says which and how to make
        one (``rdkit-dance train all``).
    """
    import torch  # noqa: F401  (the parts need it; fail here, not halfway)

    from .graph import TransitionGraph
    from .interpolator import load_interpolators
    from .style import StyleEncoder
    from .vqvae import Tokenizer

    root = Path(folder) if folder is not None else default_bundle_path()
    # Size- and depth-bounded read; then every file the manifest lists is checked against its
    # sha256 and size, so a damaged or swapped model file is named, not used (docs/reliability.md).
    manifest = read_manifest(root)
    verify_files(root, manifest)
    if manifest.get("bundle_format") != BUNDLE_FORMAT:
        raise BundleError(f"{root}: bundle format {manifest.get('bundle_format')!r}, this "
                          f"rdkit_dance reads {BUNDLE_FORMAT}; retrain with `rdkit-dance train all`")
    for part in ("tokenizer", "graph.json", "interpolator"):
        if not (root / part).exists():
            raise BundleError(f"{root}: bundle lacks {part}")
    style_path = root / "interpolator" / "style.pt"
    style = StyleEncoder.load(style_path) if style_path.exists() else None
    top, bottom = load_interpolators(root / "interpolator")
    return Bundle(tokenizer=Tokenizer.load(root / "tokenizer"),
                  graph=TransitionGraph.load(root / "graph.json"), style=style,
                  top_model=top, bottom_model=bottom, manifest=manifest, path=root)
