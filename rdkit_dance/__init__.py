"""rdkit_dance: music to 3D dance with the Rhythm Dancer method, for learning and tinkering.

The package reads in the order the data flows: music -> beats -> key motions -> codes ->
joints. ``import rdkit_dance`` stays light: torch, librosa and pyvista are imported only by
the functions that need them.

He, Peng, Wang, Xiao, "Rhythm dancer: 3D dance generation by key-motion transition graph and
pose-interpolation network", Big Data Research 2023, doi 10.11959/j.issn.2096-0271.2023004.
"""
from __future__ import annotations

from .datasets import Clip, Corpus, load_corpus
from .formats import FormatError, load_dance, save_dance
from .motion import Dance, MotionError
from .skeleton import FPS, JOINT_NAMES, PARENTS, forward_kinematics

__version__ = "0.1.0"

__all__ = ["Dance", "MotionError", "FormatError", "load_dance", "save_dance", "load_corpus",
           "Corpus", "Clip", "forward_kinematics", "JOINT_NAMES", "PARENTS", "FPS",
           "__version__"]
