"""Retargeting a motion onto a character with per-bone rest-pose alignment.

For a mapped target bone b driven by source joint s, the world rotation is
``G_tgt(t) = G_src(t) @ C_b`` where ``C_b`` turns b's rest direction into s's
rest direction (both rest frames are world-aligned). Limb segments (thigh,
shin, foot, upper arm, forearm) get that alignment: their rest directions are
posture (CMU's T-pose splays the thighs about 16-20 deg) and must not be
copied. Torso, clavicle, neck and head bones keep ``C_b = I``: their rest
directions are anatomy (pelvis width, clavicle slope), which the character
keeps. Unmapped bones move rigidly with their parent. The root translation is
the source's scaled by the ratio of leg lengths, so the character keeps its
own proportions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dualgait.render.characters import Character
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.bvh import Motion
from dualgait.render.motion.fk import chain_transforms, forward_kinematics
from dualgait.render.motion.skeletons import detect_layout

LIMB_SEGMENTS = [(f"{s}{a}", f"{s}{b}") for s in "lr" for a, b in
                 (("thigh", "knee"), ("knee", "foot"), ("foot", "toe"), ("shoulder", "elbow"),
                  ("elbow", "hand"))]


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction ``a`` onto direction ``b``."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    v, c = np.cross(a, b), float(np.dot(a, b))
    if np.linalg.norm(v) < 1e-12:
        if c > 0:
            return np.eye(3)
        axis = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


@dataclass(frozen=True, eq=False)
class BoneMap:
    """Which source joint drives which target bone, and each bone's rest alignment."""

    source_index: np.ndarray  # (J_tgt,), source joint per target bone, -1 = follows its parent
    alignment: np.ndarray  # (J_tgt, 3, 3), C_b
    scale: float  # target leg length / source leg length
    source_hip: int
    target_hip: int


def source_rest_positions(motion: Motion, unit: float) -> np.ndarray:
    """Joint positions (J, 3) of the source skeleton with every rotation at zero (metres)."""
    sk = motion.skeleton
    rest = np.zeros((sk.n_joints, 3))
    for j, p in enumerate(sk.parents):
        rest[j] = sk.offsets[j] * unit + (rest[p] if p >= 0 else 0.0)
    return rest


def build_bone_map(motion: Motion, character: Character, unit: float) -> BoneMap:
    """Pair target bones with source joints (same names, else canonical joints) and align limbs."""
    src = motion.skeleton
    _, src_canon = detect_layout(src.names, motion.source)
    index = {n: j for j, n in enumerate(src.names)}
    source_index = np.array([index.get(n, -1) for n in character.joint_names])
    for canon, tgt_name in character.canonical.items():
        if canon in src_canon:
            source_index[character.joint_names.index(tgt_name)] = index[src_canon[canon]]
    rest_src = source_rest_positions(motion, unit)
    alignment = np.broadcast_to(np.eye(3), (len(character.joint_names), 3, 3)).copy()
    for a, b in LIMB_SEGMENTS:
        if a in character.canonical and b in character.canonical and a in src_canon \
                and b in src_canon:
            t = character.joint(a)
            d_tgt = character.joint_heads[character.joint(b)] - character.joint_heads[t]
            d_src = rest_src[index[src_canon[b]]] - rest_src[index[src_canon[a]]]
            alignment[t] = rotation_between(d_tgt, d_src)
    src_leg = np.mean([sum(np.linalg.norm(rest_src[index[src_canon[f"{s}{y}"]]] -
                                          rest_src[index[src_canon[f"{s}{x}"]]])
                           for x, y in (("thigh", "knee"), ("knee", "foot"))) for s in "lr"])
    if source_index[character.joint("hip")] < 0:
        raise DualgaitInputError(character.source, "the bone map leaves the hips unmapped")
    return BoneMap(source_index, alignment, character.leg_length / src_leg,
                   index[src_canon["hip"]], character.joint("hip"))


@dataclass(eq=False)
class PosedSkeleton:
    """A character's joints over frames: world rotations (deltas from rest) and positions."""

    rotations: np.ndarray  # (F, J, 3, 3)
    positions: np.ndarray  # (F, J, 3) joint heads, metres


def retarget(motion: Motion, character: Character, bone_map: BoneMap | None = None,
             scale: float | None = None) -> PosedSkeleton:
    """Pose ``character`` with ``motion`` (see the module docstring)."""
    src = forward_kinematics(motion, scale)
    bm = bone_map or build_bone_map(motion, character, src.unit_m)
    n = motion.n_frames
    parents = character.joint_parents
    rot = np.empty((n, len(parents), 3, 3))
    for j, p in enumerate(parents):
        s = bm.source_index[j]
        if s >= 0:
            rot[:, j] = src.rotations[:, s] @ bm.alignment[j]
        else:
            rot[:, j] = rot[:, p] if p >= 0 else np.eye(3)
    heads = character.joint_heads
    offsets = np.where((parents >= 0)[:, None], heads - heads[np.maximum(parents, 0)], heads)
    local = np.empty_like(rot)
    for j, p in enumerate(parents):  # chain_transforms wants local rotations
        local[:, j] = np.swapaxes(rot[:, p], -1, -2) @ rot[:, j] if p >= 0 else rot[:, j]
    _, pos = chain_transforms(_skeleton_of(character), local,
                              np.broadcast_to(offsets, (n,) + offsets.shape))
    hip_src = src.positions[:, bm.source_hip]
    target_hip = hip_src * bm.scale
    pos += (target_hip - pos[:, bm.target_hip])[:, None]
    return PosedSkeleton(rot, pos)


def _skeleton_of(character: Character):
    from dualgait.render.motion.bvh import Skeleton

    return Skeleton(character.joint_names, character.joint_parents, character.joint_heads,
                    tuple(() for _ in character.joint_names))
