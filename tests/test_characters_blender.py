"""User characters in Blender's formats (FBX, .blend), read through bpy."""

from __future__ import annotations

import numpy as np
from dualgait.render.characters import default_characters, load_character


def test_fbx_and_blend_characters_load_like_their_gltf(bpy, tmp_path):
    npz = default_characters()[3]
    ref = load_character(npz)
    glb = str(npz).replace("_rig.npz", ".glb")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=glb)
    bpy.ops.export_scene.fbx(filepath=str(tmp_path / "c.fbx"), add_leaf_bones=False)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "c.blend"))
    for path in (tmp_path / "c.fbx", tmp_path / "c.blend"):
        c = load_character(path)
        assert c.canonical["lthigh"] == "LeftUpLeg" and len(c.joint_names) == 31
        assert abs(c.stature - ref.stature) < 0.005
        # same rest mesh, vertex order aside: every vertex has a twin within 2 mm
        from scipy.spatial import cKDTree
        d, _ = cKDTree(ref.vertices).query(c.vertices)
        assert d.max() < 0.002, (path.suffix, d.max())
        np.testing.assert_allclose(c.joint_heads[c.joint("lknee")],
                                   ref.joint_heads[ref.joint("lknee")], atol=0.002)
