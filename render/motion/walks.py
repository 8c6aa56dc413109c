"""One call from a BVH file to clean motion and its resampled gait cycles."""

from __future__ import annotations

import os
from dataclasses import dataclass

from dualgait.render.motion.artefacts import drop_artefacts
from dualgait.render.motion.bvh import Motion, read_bvh
from dualgait.render.motion.cycles import Cycle, GaitCycle, find_cycles, resample_cycle


@dataclass(eq=False)
class Walk:
    """A cleaned motion, all its candidate cycles, and the accepted ones resampled."""

    motion: Motion
    candidates: list[Cycle]
    cycles: list[GaitCycle]


def load_walk(path: str | os.PathLike, n_poses: int = 30) -> Walk:
    """Read ``path``, drop converter artefacts, cut and resample its walking cycles."""
    motion = drop_artefacts(read_bvh(path))
    candidates = find_cycles(motion)
    return Walk(motion, candidates, [resample_cycle(motion, c, n_poses) for c in candidates if c.ok])
