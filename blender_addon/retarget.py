"""Retargeting an imported motion onto any rig in the scene, baked into an action on that rig.

As in the render package's ``render/retarget.py``: a target bone ``b`` driven
by source bone ``s`` turns, in the world, by ``D_b(t) = D_s(t) @ C_b``, where
``D`` is a bone's world rotation relative to its rest pose (so rest frames
and bone rolls cancel) and ``C_b`` is the rest alignment. Limb segments
(thigh, shin, foot, upper arm, forearm) get ``C_b`` turning the target's rest
direction onto the source's (rest directions are posture: a T- or A-pose);
hands and toes carry their limb's alignment; torso, clavicle, neck and head
bones keep their rest directions (anatomy). Unmapped bones follow their parent.

Two additions, as the rigs here come in any placement: ``Q``, the rotation
taking the target's rest body frame (left: from the right to the left thigh;
up: the world axis nearest hip-to-head) onto the source's, joins every
``C_b``, so a rig that faces +X at rest still walks the source's way. The
root moves so that the midpoint of the thighs follows the source's, scaled by
the ratio of leg lengths (the render package scales the hip joint's path;
the hip bone's place differs between rigs: CMU's Hips sit 10 cm above the
thighs, Rigify's spine below them, and would lift or sink the feet).

Pose-bone matrices become keyed local channels through
``Bone.convert_local_to_pose``, which honours each bone's inherit and local
location options; quaternions are kept sign-continuous and Euler angles
compatible from frame to frame, so limbs do not flip between keys.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import bpy
import numpy as np
from mathutils import Matrix, Vector

from .animation import Keyer
from .axes import rotation_between
from .errors import AddonInputError
from .layouts import BoneMap, builtin_maps, detect, load_map, resolve_or_fail

LIMB_SEGMENTS = [(f"{s}{a}", f"{s}{b}") for s in "lr" for a, b in
                 (("thigh", "knee"), ("knee", "foot"), ("foot", "toe"), ("shoulder", "elbow"),
                  ("elbow", "hand"))]
CARRIED = {"lhand": "lelbow", "rhand": "relbow", "ltoe": "lfoot", "rtoe": "rfoot"}


@dataclass(eq=False)
class Plan:
    """Which source bone drives each target bone, its rest alignment ``C_b``, and the scale."""

    pairs: dict[str, str]  # target bone -> source bone
    alignment: dict[str, Matrix]  # target bone -> C_b (world, 3x3)
    scale: float  # target leg length / source leg length
    source_canonical: dict[str, str]
    target_canonical: dict[str, str]
    mover: str  # the target bone whose location carries the root motion


def bone_order(bones) -> list:
    """Bones with every parent before its children."""
    order, seen = [], set()

    def visit(bone) -> None:
        if bone.name in seen:
            return
        if bone.parent is not None:
            visit(bone.parent)
        seen.add(bone.name)
        order.append(bone)

    for bone in bones:
        visit(bone)
    return order


def choose_map(target, bone_map: str, map_path: str = "") -> tuple[BoneMap, dict[str, str]]:
    """The bone map ('AUTO', a shipped map's name, or 'FILE' with ``map_path``) resolved on ``target``."""
    names = [b.name for b in target.data.bones]
    if bone_map == "AUTO":
        return detect(names, target.name)
    if bone_map == "FILE":
        if not map_path:
            raise AddonInputError(None, "choose a bone map JSON file")
        chosen = load_map(bpy.path.abspath(map_path))
    else:
        maps = builtin_maps()
        if bone_map not in maps:
            raise AddonInputError(None, f"unknown bone map {bone_map!r} (known: {', '.join(maps)})")
        chosen = maps[bone_map]
    return chosen, resolve_or_fail(chosen, names, target.name)


def source_canonical(source) -> dict[str, str]:
    if "dg_joints" in source:
        raise AddonInputError(source.name, "a truth.npz armature has joint positions only; "
                              "retarget from the estimate or a BVH armature")
    if "dg_canonical" in source:
        return json.loads(source["dg_canonical"])
    return detect([b.name for b in source.data.bones], source.name)[1]


def _rest_heads(arm) -> dict[str, Vector]:
    return {b.name: arm.matrix_world @ b.head_local for b in arm.data.bones}


def _leg_length(heads: dict[str, Vector], canonical: dict[str, str]) -> float:
    return float(np.mean([sum((heads[canonical[f"{s}{b}"]] - heads[canonical[f"{s}{a}"]]).length
                              for a, b in (("thigh", "knee"), ("knee", "foot"))) for s in "lr"]))


def body_frame(heads: dict[str, Vector], canonical: dict[str, str]) -> np.ndarray:
    """Rest body frame (3, 3), columns left, up, forward, in the world."""
    up = np.array(heads[canonical["head"]] - heads[canonical["hip"]])
    axis = int(np.argmax(np.abs(up)))
    up = np.eye(3)[axis] * np.sign(up[axis])
    left = np.array(heads[canonical["lthigh"]] - heads[canonical["rthigh"]])
    left -= up * np.dot(left, up)
    if np.linalg.norm(left) < 1e-9:
        raise AddonInputError(None, "the thighs are not side by side: no left-right direction")
    left /= np.linalg.norm(left)
    return np.column_stack([left, up, np.cross(left, up)])


def make_plan(source, target, target_canonical: dict[str, str]) -> Plan:
    src_canon = source_canonical(source)
    src_bones, tgt_bones = source.data.bones, target.data.bones
    pairs = {b.name: b.name for b in tgt_bones if b.name in src_bones}
    for c, t in target_canonical.items():
        if c in src_canon:
            pairs[t] = src_canon[c]
    hs, ht = _rest_heads(source), _rest_heads(target)
    # Q = B_src B_tgt^T turns the target's rest body frame onto the source's
    q = body_frame(hs, src_canon) @ body_frame(ht, target_canonical).T
    alignment = {t: Matrix(q.tolist()) for t in pairs}
    for a, b in LIMB_SEGMENTS:
        if all(j in target_canonical and j in src_canon for j in (a, b)):
            d_tgt = q @ np.array(ht[target_canonical[b]] - ht[target_canonical[a]])
            d_src = np.array(hs[src_canon[b]] - hs[src_canon[a]])
            # C_b = rot(Q d_tgt -> d_src) Q
            alignment[target_canonical[a]] = Matrix((rotation_between(d_tgt, d_src) @ q).tolist())
    for end, limb in CARRIED.items():
        if end in target_canonical and limb in target_canonical and end in src_canon:
            alignment[target_canonical[end]] = alignment[target_canonical[limb]].copy()
    leg_src = _leg_length(hs, src_canon)
    if not leg_src > 0:
        raise AddonInputError(source.name, "the source's legs have no length")
    hip = tgt_bones[target_canonical["hip"]]
    for side in "lr":
        bone = tgt_bones[target_canonical[f"{side}thigh"]]
        if hip not in bone.parent_recursive:
            raise AddonInputError(target.name, f"thigh bone {bone.name!r} does not hang from the hip "
                                  f"bone {hip.name!r}")
    mover = hip
    while mover.use_connect and mover.parent is not None:
        mover = mover.parent
    if mover.use_connect:
        raise AddonInputError(target.name, f"the hip bone {hip.name!r} cannot move (connected)")
    return Plan(pairs, alignment, _leg_length(ht, target_canonical) / leg_src, src_canon,
                target_canonical, mover.name)


def sample_source(context, source, plan: Plan, frames: np.ndarray):
    """Per frame: world rotations from rest ``D_s`` of the driving bones, and the thighs' midpoint."""
    scene = context.scene
    names = sorted(set(plan.pairs.values()))
    rest_inv = {n: (source.matrix_world @ source.data.bones[n].matrix_local).to_3x3().normalized()
                .inverted() for n in names}
    thighs = (plan.source_canonical["lthigh"], plan.source_canonical["rthigh"])
    deltas, middles = [], []
    for f in frames:
        scene.frame_set(int(f))
        ob = source.evaluated_get(context.evaluated_depsgraph_get())
        world = ob.matrix_world
        pose = ob.pose.bones
        # D_s(t) = G_s(t) G_s(rest)^-1, both in the world
        deltas.append({n: (world @ pose[n].matrix).to_3x3().normalized() @ rest_inv[n] for n in names})
        middles.append(world @ ((pose[thighs[0]].head + pose[thighs[1]].head) / 2))
    return deltas, middles


def pose_bases(target, plan: Plan, deltas: dict[str, Matrix], middle: Vector,
               order: list) -> dict[str, Matrix]:
    """Local pose matrices (``matrix_basis``) of every target bone (``order``: parents first), one frame."""
    world = target.matrix_world
    w3 = world.to_3x3().normalized()
    w3_inv = w3.inverted()
    identity = Matrix.Identity(4)
    posed, bases = {}, {}

    def local(bone, matrix, invert):
        parent = bone.parent
        if parent is None:
            return bone.convert_local_to_pose(matrix, bone.matrix_local, invert=invert)
        return bone.convert_local_to_pose(matrix, bone.matrix_local, parent_matrix=posed[parent.name],
                                          parent_matrix_local=parent.matrix_local, invert=invert)

    for bone in order:
        inherited = local(bone, identity, False)
        source = plan.pairs.get(bone.name)
        if source is None:
            posed[bone.name], bases[bone.name] = inherited, identity.copy()
            continue
        # G_b(t) = W^-1 D_s(t) C_b W G_b(rest): the pose rotation in armature space
        rot = w3_inv @ deltas[source] @ plan.alignment[bone.name] @ w3 @ bone.matrix_local.to_3x3()
        posed[bone.name] = Matrix.Translation(inherited.translation) @ rot.to_4x4()
        bases[bone.name] = local(bone, posed[bone.name], True)
    bones = target.data.bones
    now = (posed[plan.target_canonical["lthigh"]].translation +
           posed[plan.target_canonical["rthigh"]].translation) / 2
    # the thighs' midpoint goes to scale * the source's (world), whatever the rig's hip bone is
    shift = world.inverted() @ (middle * plan.scale) - now
    mover = bones[plan.mover]
    posed[mover.name] = Matrix.Translation(shift) @ posed[mover.name]
    bases[mover.name] = local(mover, posed[mover.name], True)
    return bases


def _channels(bases: list[Matrix], mode: str) -> tuple[np.ndarray, str, np.ndarray, np.ndarray]:
    """Location, (rotation path, values) in the bone's rotation mode, scale; continuous over frames."""
    loc, rot, scale = [], [], []
    prev_q, prev_e = None, None
    for m in bases:
        t, q, s = m.decompose()
        if prev_q is not None and q.dot(prev_q) < 0:
            q = -q
        prev_q = q
        loc.append(tuple(t))
        scale.append(tuple(s))
        if mode == "QUATERNION":
            rot.append(tuple(q))
        elif mode == "AXIS_ANGLE":
            axis, angle = q.to_axis_angle()
            rot.append((angle, *axis))
        else:
            e = q.to_euler(mode, prev_e) if prev_e is not None else q.to_euler(mode)
            prev_e = e
            rot.append(tuple(e))
    path = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(
        mode, "rotation_euler")
    return np.array(loc), path, np.array(rot), np.array(scale)


def retarget(context, source, target, bone_map: str = "AUTO", map_path: str = "", report=print):
    """Bake ``source``'s motion onto ``target`` (see the module docstring); returns the new action."""
    if source is None or source.type != "ARMATURE":
        raise AddonInputError(None, "choose a source armature (import a result first)")
    if target is None or target.type != "ARMATURE":
        raise AddonInputError(None, "choose a target armature")
    if source == target:
        raise AddonInputError(target.name, "the target rig is the source itself")
    action = source.animation_data.action if source.animation_data else None
    if action is None:
        raise AddonInputError(source.name, "the source armature has no action")
    chosen, canonical = choose_map(target, bone_map, map_path)
    plan = make_plan(source, target, canonical)
    start, end = (int(round(v)) for v in action.frame_range)
    frames = np.arange(start, end + 1)
    frame_orig = context.scene.frame_current
    deltas, middles = sample_source(context, source, plan, frames)
    order = bone_order(target.data.bones)
    per_frame = [pose_bases(target, plan, d, m, order) for d, m in zip(deltas, middles)]
    for name in plan.pairs:
        pb = target.pose.bones[name]
        if any(not c.mute and c.influence > 0 for c in pb.constraints):
            report({"WARNING"}, f"bone {name!r} has constraints, which may override the baked action")
    keyer = Keyer(target, action=bpy.data.actions.new(f"{target.name} dualgait"))
    times = frames.astype(float)
    for bone in order:
        pb = target.pose.bones[bone.name]
        loc, rot_path, rot, scale = _channels([b[bone.name] for b in per_frame], pb.rotation_mode)
        path = f'pose.bones["{bpy.utils.escape_identifier(bone.name)}"]'
        keyer.key(f"{path}.location", times, loc, group=bone.name)
        keyer.key(f"{path}.{rot_path}", times, rot, group=bone.name)
        keyer.key(f"{path}.scale", times, scale, group=bone.name)
    target["dg_role"] = target.get("dg_role", "retarget")
    target["dg_retarget"] = json.dumps({"source": source.name, "bone_map": chosen.name,
                                        "scale": plan.scale, "canonical": canonical})
    context.scene.frame_set(frame_orig)
    report({"INFO"}, f"Dual Gait: {source.name} retargeted onto {target.name} ({chosen.name} bone map, "
           f"legs x{plan.scale:.3f})")
    return keyer.action

