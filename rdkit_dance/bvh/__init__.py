"""BVH motion files: read any skeleton onto SMPL-24, write SMPL-24 with per-bone rotations.

Reading (docs/data.md, section 3): :func:`parse_bvh` turns the text into a hierarchy and a
channel table (any channel order, rotation and position channels on any joint, End Sites, any
frame time); :func:`bvh_forward_kinematics` gives world positions of every joint and End Site;
:func:`read_bvh` maps the skeleton onto SMPL-24 by joint names (CMU/Daz, Mixamo, CMU ASF,
SMPL names and our own writer's names), fills SMPL joints the source lacks
(:func:`complete_smpl24`), turns it y-up, scales it to metres and returns a
:class:`~rdkit_dance.motion.Dance`.

Writing (docs/data.md, section 4): :func:`write_bvh` puts joint positions on the SMPL-24
hierarchy as per-bone rotations (:func:`positions_to_rotations`, an analytic inverse
kinematics), so Blender, Maya and Unity importers get a normal skinned-skeleton animation.

Conventions, the ones most BVH readers (Blender's, Holden's BVH.py) use:

* rotation channels compose in the order listed: ``Zrotation Xrotation Yrotation`` means
  ``R = Rz @ Rx @ Ry`` (degrees); a joint's world rotation is its parent's times its own;
* a joint's position channels, where present, *replace* the matching OFFSET component (files
  that give every joint six channels repeat the offsets there, so adding would double them);
* an End Site is kept as an extra node named ``<joint>_end``.

The package: :mod:`.parse` (text, Euler angles, forward kinematics), :mod:`.mapping` (any
skeleton onto SMPL-24, :func:`read_bvh`) and :mod:`.write` (inverse kinematics,
:func:`write_bvh`); everything public is importable from ``rdkit_dance.bvh``.
"""

from ..skeleton import complete_smpl24  # re-exported: it lives with the skeleton facts
from .mapping import PROFILES, detect_profile, figure_size, read_bvh
from .parse import BvhData, bvh_forward_kinematics, euler_to_matrix, matrix_to_euler, parse_bvh
from .write import positions_to_rotations, write_bvh

__all__ = [
    "BvhData", "parse_bvh", "bvh_forward_kinematics", "read_bvh", "write_bvh",
    "positions_to_rotations", "euler_to_matrix", "matrix_to_euler", "complete_smpl24",
    "detect_profile", "PROFILES", "figure_size",
]
