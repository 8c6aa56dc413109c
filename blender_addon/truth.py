"""The ground truth as a second armature: joints of a ``truth.npz``, or a BVH file.

``truth.npz`` (``dualgait render sequence``) holds joint positions only, so
its armature is a stick figure: one unparented bone per body segment between
two canonical joints, rest pose = frame 0, keyed with the segment's head
(location), the smallest rotation from its frame-0 direction, and its length
(scale along the bone). A BVH truth goes through Blender's BVH importer, its
frames timed to the scene's frame rate.
"""

from __future__ import annotations

import json
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix

from .animation import Keyer
from .axes import continuous_quaternions, rotation_between, to_blender
from .errors import AddonInputError
from .estimate import import_bvh_armature, style_armature
from .layouts import CANONICAL_JOINTS, detect, guess_unit
from .results import read_bvh_header, read_truth_npz

TRUTH_RGB = (0.95, 0.1, 0.1)
#: Stick-figure bones: (name, head joint, tail joint).
SEGMENTS = (("spine", "hip", "chest"), ("neck", "chest", "head"),
            ("clavicle.L", "chest", "lshoulder"), ("upper_arm.L", "lshoulder", "lelbow"),
            ("forearm.L", "lelbow", "lhand"), ("clavicle.R", "chest", "rshoulder"),
            ("upper_arm.R", "rshoulder", "relbow"), ("forearm.R", "relbow", "rhand"),
            ("pelvis.L", "hip", "lthigh"), ("thigh.L", "lthigh", "lknee"), ("shin.L", "lknee", "lfoot"),
            ("pelvis.R", "hip", "rthigh"), ("thigh.R", "rthigh", "rknee"), ("shin.R", "rknee", "rfoot"))


def check_truth(path: str | Path) -> tuple[str, object]:
    """Read (npz) or check (BVH: a known skeleton) a truth file before anything is built."""
    path = Path(path)
    if path.suffix.lower() == ".bvh":
        if not path.is_file():
            raise AddonInputError(path, "no such file")
        header = read_bvh_header(path)
        bone_map, canonical = detect(header.names, path)
        return "bvh", (header, bone_map, canonical)
    if path.suffix.lower() == ".npz":
        return "npz", read_truth_npz(path)
    raise AddonInputError(path, "ground truth must be a truth.npz or a .bvh file")


def joint_armature(context, joints: np.ndarray, name: str):
    """A stick-figure armature keyed on canonical joints (F, 15, 3), Blender world (see module doc)."""
    index = {c: k for k, c in enumerate(CANONICAL_JOINTS)}
    heads = np.stack([joints[:, index[a]] for _, a, _ in SEGMENTS], axis=1)
    tails = np.stack([joints[:, index[b]] for _, _, b in SEGMENTS], axis=1)
    data = bpy.data.armatures.new(name)
    arm = bpy.data.objects.new(name, data)
    context.collection.objects.link(arm)
    for ob in context.view_layer.objects:
        ob.select_set(False)
    arm.select_set(True)
    context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    for k, (bone_name, _, _) in enumerate(SEGMENTS):
        eb = data.edit_bones.new(bone_name)
        eb.head, eb.tail = heads[0, k], tails[0, k]
    bpy.ops.object.mode_set(mode="OBJECT")
    frames = np.arange(1, len(joints) + 1, dtype=float)
    keyer = Keyer(arm, name=name)
    for k, (bone_name, _, _) in enumerate(SEGMENTS):
        bone = data.bones[bone_name]
        rest = bone.matrix_local
        rest_inv = rest.inverted()
        d0 = tails[0, k] - heads[0, k]
        loc, quat, scale = [], [], []
        for f in range(len(joints)):
            d = tails[f, k] - heads[f, k]
            swing = Matrix(rotation_between(d0, d).tolist()).to_4x4()
            posed = Matrix.Translation(heads[f, k]) @ swing @ rest.to_3x3().to_4x4() @ \
                Matrix.Diagonal((1.0, np.linalg.norm(d) / np.linalg.norm(d0), 1.0, 1.0))
            t, q, s = (rest_inv @ posed).decompose()
            loc.append(tuple(t))
            quat.append(tuple(q))
            scale.append(tuple(s))
        pb = arm.pose.bones[bone_name]
        pb.rotation_mode = "QUATERNION"
        path = f'pose.bones["{bpy.utils.escape_identifier(bone_name)}"]'
        keyer.key(f"{path}.location", frames, np.array(loc), group=bone_name)
        keyer.key(f"{path}.rotation_quaternion", frames, continuous_quaternions(np.array(quat)),
                  group=bone_name)
        keyer.key(f"{path}.scale", frames, np.array(scale), group=bone_name)
    style_armature(arm, "truth")
    arm["dg_joints"] = json.dumps({a: [s, "head"] for s, a, _ in SEGMENTS} |
                                  {b: [s, "tail"] for s, _, b in SEGMENTS})
    return arm


def import_truth(context, path: str | Path, checked: tuple[str, object], n_frames: int,
                 name: str, report=print):
    """The truth armature from a checked truth file (see :func:`check_truth`)."""
    kind, data = checked
    if kind == "npz":
        fps = context.scene.render.fps / context.scene.render.fps_base
        if data.fps is not None and abs(data.fps - fps) > 1e-6 * fps:
            report({"WARNING"}, f"truth at {data.fps:g} fps, the result at {fps:g} fps: frames are "
                   "matched one to one")
        if len(data.joints) != n_frames:
            report({"WARNING"}, f"truth has {len(data.joints)} frames, the result {n_frames}")
        return joint_armature(context, to_blender(data.joints), name)
    header, bone_map, canonical = data
    unit = bone_map.unit_m or guess_unit(header.leg_length(canonical))
    arm = import_bvh_armature(context, path, unit, name, use_fps_scale=True)
    style_armature(arm, "truth")
    arm["dg_canonical"] = json.dumps(canonical)
    return arm


def joint_position(arm, canonical_joint: str):
    """World position of a canonical joint of an armature (estimate, truth or rig), this frame."""
    joints = json.loads(arm.get("dg_joints", "{}"))
    if canonical_joint in joints:
        bone, end = joints[canonical_joint]
        pb = arm.pose.bones[bone]
        return arm.matrix_world @ (pb.head if end == "head" else pb.tail)
    if "dg_canonical" in arm:
        canonical = json.loads(arm["dg_canonical"])
    elif "dg_retarget" in arm:
        canonical = json.loads(arm["dg_retarget"])["canonical"]
    else:
        canonical = detect([b.name for b in arm.data.bones], arm.name)[1]
    return arm.matrix_world @ arm.pose.bones[canonical[canonical_joint]].head

