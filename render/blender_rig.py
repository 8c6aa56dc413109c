"""Blender's skinning of a retargeted pose: the second implementation of ``render.skinning.skin``.

:func:`blender_skin` imports a character's glTF file with Blender's own importer,
keys an Action on the armature so that every pose bone reproduces the numpy
pose (world rotation delta ``R_j`` and head position ``p_j`` of
:class:`render.retarget.PosedSkeleton`), lets the mesh's Armature modifier
deform the mesh and reads the result back in our frame. It needs ``bpy`` and is
imported only when asked for (``import render`` never imports Blender).

Frames. Our frame ("ours") is the character frame of :mod:`render.characters`;
:func:`load_character` reached it from the glTF scene by a rigid motion ``U``
(identity for the shipped characters), which is recovered here by least
squares from the file's bind-pose vertices. Blender's importer turns glTF's
Y-up into Z-up, ``(x, y, z) -> (x, -z, y)``, so ours maps to Blender world by
``T = A @ U^-1``. A bone's world deformation ``[R | p - R h]`` becomes
``T [R | p - R h] T^-1`` in Blender world, ``D = W^-1 (...) W`` in armature
space (``W`` the armature's ``matrix_world``) and the pose-bone matrix is
``D @ bone.matrix_local``; the keyed local channels are that matrix relative
to the parent's pose and the bone's rest offset (``matrix_basis``).

Vertices. The importer (``merge_vertices=False``) keeps glTF's vertex order for
the shipped characters; :func:`vertex_correspondence` checks that and falls
back to the nearest rest position otherwise, so merged or reordered vertices
are still matched (several of ours may then read one Blender vertex).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np
from dualgait.render.characters import Character
from dualgait.render.errors import DualgaitInputError
from dualgait.render.retarget import PosedSkeleton

#: glTF (Y up) to Blender (Z up), as the glTF importer converts.
GLTF_TO_BLENDER = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
#: How far (metres) a Blender rest vertex may be from ours and still be "the same".
MATCH_TOLERANCE = 1e-4


def character_glb(character: Character) -> Path:
    """The glTF file of a character: its source, or ``<id>.glb`` beside an ``<id>_rig.npz``."""
    if character.source is None:
        raise DualgaitInputError(None, f"character {character.name!r} has no source file")
    src = Path(character.source)
    if src.suffix.lower() in (".glb", ".gltf"):
        return src
    if src.name.endswith("_rig.npz"):
        glb = src.with_name(src.name[: -len("_rig.npz")] + ".glb")
        if glb.is_file():
            return glb
    raise DualgaitInputError(src, "no glTF file for this character (need <id>.glb beside it)")


def _affine(rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """4x4 matrices (..., 4, 4) from rotations (..., 3, 3) and translations (..., 3)."""
    out = np.zeros(rot.shape[:-2] + (4, 4))
    out[..., :3, :3], out[..., :3, 3], out[..., 3, 3] = rot, trans, 1.0
    return out


def ours_to_blender(glb_path: str | os.PathLike, character: Character) -> np.ndarray:
    """The 4x4 rigid transform taking our character frame to Blender world coordinates.

    ``U`` (glTF scene -> ours) is fitted by least squares from the file's rest
    vertices to ``character.vertices`` (same vertex order, as both come from
    the same file or the same rig export).
    """
    from dualgait.render.gltf import read_skinned_gltf

    raw = read_skinned_gltf(glb_path)["vertices"]
    if raw.shape != character.vertices.shape:
        raise DualgaitInputError(glb_path, f"{raw.shape[0]} vertices, the character has "
                                 f"{character.vertices.shape[0]}")
    homo = np.column_stack([raw, np.ones(len(raw))])
    fit, *_ = np.linalg.lstsq(homo, character.vertices, rcond=None)  # ours = homo @ fit
    u = _affine(fit[:3].T, fit[3])
    residual = np.abs(homo @ fit - character.vertices).max()
    if residual > MATCH_TOLERANCE:
        raise DualgaitInputError(glb_path, f"the character's vertices are not a rigid motion of "
                                 f"the file's ({residual * 1000:.2f} mm off)")
    return _affine(GLTF_TO_BLENDER, np.zeros(3)) @ np.linalg.inv(u)


def vertex_correspondence(blender_rest: np.ndarray, ours_rest: np.ndarray) -> np.ndarray:
    """For each of our vertices, the index of the Blender vertex at the same rest position.

    Identity when the importer kept the order (checked), else the nearest
    neighbour; raises when some vertex has no Blender vertex within
    :data:`MATCH_TOLERANCE`.
    """
    if blender_rest.shape == ours_rest.shape and \
            np.abs(blender_rest - ours_rest).max() <= MATCH_TOLERANCE:
        return np.arange(len(ours_rest))
    from scipy.spatial import cKDTree

    dist, index = cKDTree(blender_rest).query(ours_rest)
    if dist.max() > MATCH_TOLERANCE:
        raise DualgaitInputError(None, f"Blender's mesh does not match the character: a vertex is "
                                 f"{dist.max() * 1000:.2f} mm from the nearest Blender vertex")
    return index


def import_character(glb_path: str | os.PathLike):
    """Import a glTF character into an empty scene; returns ``(armature, mesh)`` objects.

    This resets Blender's data (``read_factory_settings(use_empty=True)``). The
    rest pose is the file's node pose (``guess_original_bind_pose=False``), as
    :func:`render.gltf.read_skinned_gltf` reads it.
    """
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.import_scene.gltf(filepath=str(glb_path), merge_vertices=False,
                                       guess_original_bind_pose=False, disable_bone_shape=True,
                                       loglevel=50)
    if result != {"FINISHED"}:
        raise DualgaitInputError(glb_path, f"Blender's glTF importer failed ({result})")
    for ob in bpy.context.scene.objects:
        mods = [m for m in ob.modifiers if m.type == "ARMATURE" and m.object is not None] \
            if ob.type == "MESH" else []
        if mods:
            mod = mods[0]
            mod.use_deform_preserve_volume = False  # plain linear blend skinning
            mod.use_vertex_groups, mod.use_bone_envelopes = True, False
            return mod.object, ob
    raise DualgaitInputError(glb_path, "Blender found no mesh with an Armature modifier")


def _bone_order(bones) -> list:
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


def pose_basis(armature, character: Character, pose: PosedSkeleton, to_blender: np.ndarray,
               frames: np.ndarray) -> dict[str, np.ndarray]:
    """Local pose matrices (``matrix_basis``, (F, 4, 4)) per bone name reproducing ``pose``.

    Bones the character does not have keep the identity (they follow their parent).
    """
    arm_world = np.array(armature.matrix_world)
    to_arm = np.linalg.inv(arm_world) @ to_blender  # ours -> armature space
    from_arm = np.linalg.inv(to_arm)
    rot = pose.rotations[frames]
    trans = pose.positions[frames] - np.einsum("fjab,jb->fja", rot, character.joint_heads)
    deform = to_arm @ _affine(rot, trans) @ from_arm  # (F, J, 4, 4) armature space
    index = {n: j for j, n in enumerate(character.joint_names)}
    eye = np.broadcast_to(np.eye(4), (len(frames), 4, 4))
    posed: dict[str, np.ndarray] = {}
    basis: dict[str, np.ndarray] = {}
    for bone in _bone_order(armature.data.bones):
        rest = np.array(bone.matrix_local)
        parent = bone.parent
        if parent is None:
            inherited = np.broadcast_to(rest, eye.shape)  # pose matrix with an identity basis
        else:
            inherited = posed[parent.name] @ (np.linalg.inv(np.array(parent.matrix_local)) @ rest)
        if bone.name in index:
            posed[bone.name] = deform[:, index[bone.name]] @ rest
            basis[bone.name] = np.linalg.inv(inherited) @ posed[bone.name]
        else:
            posed[bone.name] = inherited
    return basis


def _decompose(basis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Location (F, 3), quaternion w, x, y, z (F, 4, sign-continuous) and scale (F, 3)."""
    from scipy.spatial.transform import Rotation

    scale = np.linalg.norm(basis[:, :3, :3], axis=1)
    xyzw = Rotation.from_matrix(basis[:, :3, :3] / scale[:, None, :]).as_quat()
    quat = xyzw[:, [3, 0, 1, 2]]
    flip = np.cumprod(np.where(np.einsum("fi,fi->f", quat[1:], quat[:-1]) < 0, -1.0, 1.0))
    quat[1:] *= flip[:, None]
    return basis[:, :3, 3], quat, scale


def key_action(armature, basis: dict[str, np.ndarray], times: np.ndarray, name: str = "dualgait"):
    """Key location, rotation_quaternion and scale of each bone in ``basis`` at scene ``times``.

    Uses the Blender 5.0 layered-action API (slot + channel bag), as Blender's
    BVH importer does. Returns the Action.
    """
    import bpy
    from bpy_extras import anim_utils

    action = bpy.data.actions.new(name=name)
    slot = action.slots.new(armature.id_type, "Slot")
    channelbag = anim_utils.action_ensure_channelbag_for_slot(action, slot)
    adt = armature.animation_data_create()
    adt.action = action
    adt.action_slot = slot
    times = np.asarray(times, dtype=float)
    for bone_name, mats in basis.items():
        pb = armature.pose.bones[bone_name]
        pb.rotation_mode = "QUATERNION"
        bone = armature.data.bones[bone_name]
        bone.use_inherit_rotation, bone.inherit_scale, bone.use_local_location = True, "FULL", True
        if bone.use_connect and np.abs(mats[:, :3, 3]).max() > 1e-6:
            raise DualgaitInputError(None, f"bone {bone_name!r} is connected: it cannot move")
        loc, quat, scale = _decompose(mats)
        path = f'pose.bones["{bpy.utils.escape_identifier(bone_name)}"]'
        for channel, values in (("location", loc), ("rotation_quaternion", quat),
                                ("scale", scale)):
            for axis in range(values.shape[1]):
                curve = channelbag.fcurves.new(data_path=f"{path}.{channel}", index=axis,
                                               group_name=bone_name)
                curve.keyframe_points.add(len(times))
                curve.keyframe_points.foreach_set(
                    "co", np.column_stack([times, values[:, axis]]).ravel().astype(np.float32))
                curve.update()
    return action


def evaluated_vertices(mesh_object, scene, frame: int) -> np.ndarray:
    """World coordinates (V, 3) of the mesh after its modifiers, at scene ``frame``."""
    import bpy

    scene.frame_set(int(frame))
    depsgraph = bpy.context.evaluated_depsgraph_get()
    ob = mesh_object.evaluated_get(depsgraph)
    me = ob.to_mesh()
    try:
        co = np.empty(len(me.vertices) * 3, dtype=np.float64)
        me.vertices.foreach_get("co", co)
        world = np.array(ob.matrix_world)
    finally:
        ob.to_mesh_clear()
    return co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]


def blender_skin(glb_path: str | os.PathLike, character: Character, pose: PosedSkeleton,
                 frames: Sequence[int] | None = None) -> np.ndarray:
    """Posed vertices (len(frames), V, 3) in our frame, skinned by Blender's Armature modifier.

    Parameters
    ----------
    glb_path : the character's glTF file (see :func:`character_glb`).
    character : the same character as loaded by :func:`render.characters.load_character`.
    pose : the numpy retarget of a motion onto ``character``.
    frames : pose frames to evaluate (default all); pose frame ``f`` is keyed at
        scene frame ``f + 1``.

    Resets Blender's data (the glTF file is imported into an empty scene).
    """
    import bpy

    frames = np.arange(len(pose.rotations)) if frames is None else np.asarray(frames, dtype=int)
    to_blender = ours_to_blender(glb_path, character)
    armature, mesh_object = import_character(glb_path)
    scene = bpy.context.scene
    from_blender = np.linalg.inv(to_blender)
    armature.data.pose_position = "REST"  # whatever the importer may have animated
    rest = evaluated_vertices(mesh_object, scene, scene.frame_current)
    armature.data.pose_position = "POSE"
    rest_ours = rest @ from_blender[:3, :3].T + from_blender[:3, 3]
    match = vertex_correspondence(rest_ours, character.vertices)
    missing = [n for n in character.joint_names if n not in armature.data.bones]
    if missing:
        raise DualgaitInputError(glb_path, f"Blender's armature lacks the bones {missing}")
    times = frames + 1
    key_action(armature, pose_basis(armature, character, pose, to_blender, frames), times)
    out = np.empty((len(frames), len(character.vertices), 3))
    for k, t in enumerate(times):
        world = evaluated_vertices(mesh_object, scene, t)[match]
        out[k] = world @ from_blender[:3, :3].T + from_blender[:3, 3]
    return out
