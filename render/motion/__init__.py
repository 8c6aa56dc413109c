"""Motion layer: BVH, forward kinematics, canonical joints, local motion, gait cycles.

>>> from render.motion import load_walk
>>> walk = load_walk("07_01.bvh")            # doctest: +SKIP
>>> walk.cycles[0].duration                  # doctest: +SKIP
"""

from dualgait.render.motion.bvh import Motion, Skeleton, read_bvh, write_bvh
from dualgait.render.motion.cycles import Cycle, GaitCycle, detect_events, find_cycles, resample_cycle
from dualgait.render.motion.fk import canonical_positions, forward_kinematics
from dualgait.render.motion.local import LocalMotion, to_local
from dualgait.render.motion.skeletons import CANONICAL_JOINTS, detect_layout, register_layout
from dualgait.render.motion.walks import Walk, load_walk

__all__ = ["Motion", "Skeleton", "read_bvh", "write_bvh", "Cycle", "GaitCycle", "detect_events",
           "find_cycles", "resample_cycle", "canonical_positions", "forward_kinematics",
           "LocalMotion", "to_local", "CANONICAL_JOINTS", "detect_layout", "register_layout",
           "Walk", "load_walk"]
