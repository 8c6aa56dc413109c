"""The GL backends agree with each other too (each also agrees with raster, in its own test)."""

from __future__ import annotations

import os

import pytest
from dualgait.assets import default_motions
from dualgait.render.camera import view_camera
from dualgait.render.characters import default_characters, load_character
from dualgait.render.retarget import retarget
from dualgait.render.skinning import ground, skin


def test_bpy_and_pyrender_masks_agree(bpy):
    try:
        from dualgait.render.backends.gl import render_masks as gl_masks
    except ImportError as err:
        if os.environ.get("DUALGAIT_REQUIRE_PYRENDER") == "1":
            pytest.fail(f"pyrender is required here: {err}")
        pytest.skip(f"pyrender not available: {err}")
    from dualgait.render.backends.blender import render_masks as bpy_masks
    from dualgait.render.motion.bvh import read_bvh

    c = load_character(default_characters()[2])
    pose = ground(c, retarget(read_bvh(default_motions()[1]), c))
    frames = [0, 40, 80]
    verts = skin(c, pose)[frames]
    cams = [view_camera(v, pose.positions[f, c.joint("hip")]) for v, f in zip((30, 150, 270), frames)]
    a, b = bpy_masks(verts, c.faces, cams), gl_masks(verts, c.faces, cams)
    iou = (a & b).sum(axis=(1, 2)) / (a | b).sum(axis=(1, 2))
    assert (iou >= 0.97).all(), iou
