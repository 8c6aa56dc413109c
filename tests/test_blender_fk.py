"""Our forward kinematics against Blender's own BVH importer (bpy, headless)."""

from __future__ import annotations

import numpy as np
import pytest
from dualgait.render.motion.bvh import read_bvh
from dualgait.render.motion.fk import forward_kinematics

FILES = ["07_01", "02_01", "08_05", "09_03", "05_01"]


def _blender_heads(bpy, path, names, frames):
    """World positions of every pose-bone head, back in BVH axes (Y up), at BVH frames."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.import_anim.bvh(filepath=str(path), global_scale=1.0, frame_start=1,
                                     use_fps_scale=False, rotate_mode="NATIVE",
                                     axis_forward="-Z", axis_up="Y")
    assert result == {"FINISHED"}
    arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    scene = bpy.context.scene
    out = []
    for f in frames:
        scene.frame_set(int(f) + 1)  # BVH frame 0 is Blender frame frame_start
        ob = arm.evaluated_get(bpy.context.evaluated_depsgraph_get())
        heads = np.array([tuple(ob.matrix_world @ ob.pose.bones[n].head) for n in names])
        out.append(np.column_stack([heads[:, 0], heads[:, 2], -heads[:, 1]]))  # Z up -> Y up
    return np.array(out)


@pytest.mark.parametrize("layout", ["", "daz/"])
def test_fk_agrees_with_blender_within_a_millimetre(bpy, cmu_dir, layout):
    for name in FILES:
        path = cmu_dir / f"{layout}{name}.bvh"
        motion = read_bvh(path)
        frames = np.linspace(0, motion.n_frames - 1, 7).round().astype(int)
        pose = forward_kinematics(motion)
        theirs = _blender_heads(bpy, path, motion.skeleton.names, frames) * pose.unit_m
        err = np.linalg.norm(theirs - pose.positions[frames], axis=2)
        assert err.max() < 1e-3, f"{path}: max {err.max() * 1000:.3f} mm"
