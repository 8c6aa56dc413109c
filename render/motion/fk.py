"""Forward kinematics: world joint positions in metres, Y up, from BVH channels."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.bvh import Motion, Skeleton
from dualgait.render.motion.skeletons import CANONICAL_JOINTS, detect_layout, guess_unit


def chain_transforms(skeleton: Skeleton, local_rot: np.ndarray,
                     local_trans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Compose local transforms down the hierarchy: (global rotations, global positions).

    ``local_rot`` is (F, J, 3, 3), ``local_trans`` (F, J, 3); parents precede
    their children in a BVH skeleton, so one pass over the joints suffices.
    """
    n_frames, n_joints = local_rot.shape[:2]
    rot = np.empty_like(local_rot)
    pos = np.empty((n_frames, n_joints, 3))
    for j, p in enumerate(skeleton.parents):
        if p < 0:
            rot[:, j] = local_rot[:, j]
            pos[:, j] = local_trans[:, j]
        else:
            rot[:, j] = rot[:, p] @ local_rot[:, j]
            pos[:, j] = pos[:, p] + np.einsum("fab,fb->fa", rot[:, p], local_trans[:, j])
    return rot, pos


def motion_unit(motion: Motion, scale: float | None = None) -> float:
    """Metres per file unit: ``scale`` if given, else the layout's unit, else a guess."""
    if scale is not None:
        if not scale > 0:
            raise DualgaitInputError(None, f"scale must be > 0, got {scale}")
        return float(scale)
    sk = motion.skeleton
    try:
        layout, joint_map = detect_layout(sk.names)
    except DualgaitInputError:
        return guess_unit(sk.offsets, sk.parents, None, sk.names)
    if layout.unit_m is not None:
        return layout.unit_m
    return guess_unit(sk.offsets, sk.parents, joint_map, sk.names)


@dataclass(frozen=True, eq=False)
class Pose:
    """World-space joint transforms of a motion, in metres."""

    names: tuple[str, ...]
    positions: np.ndarray  # (F, J, 3)
    rotations: np.ndarray  # (F, J, 3, 3) global joint frames
    unit_m: float

    def select(self, names: tuple[str, ...] | list[str]) -> np.ndarray:
        """Positions (F, len(names), 3) of the named joints."""
        return self.positions[:, [self.names.index(n) for n in names]]


def forward_kinematics(motion: Motion, scale: float | None = None) -> Pose:
    """World joint positions (metres, Y up) and frames of every joint of ``motion``."""
    unit = motion_unit(motion, scale)
    rot, pos = chain_transforms(motion.skeleton, motion.local_rotations(),
                                motion.local_translations() * unit)
    return Pose(motion.skeleton.names, pos, rot, unit)


def canonical_positions(motion: Motion, scale: float | None = None,
                        joints: tuple[str, ...] = CANONICAL_JOINTS) -> np.ndarray:
    """Positions (F, len(joints), 3) in metres of canonical joints, whatever the layout."""
    _, joint_map = detect_layout(motion.skeleton.names, motion.source)
    missing = [j for j in joints if j not in joint_map]
    if missing:
        raise DualgaitInputError(motion.source, f"skeleton lacks {', '.join(missing)}")
    return forward_kinematics(motion, scale).select([joint_map[j] for j in joints])
