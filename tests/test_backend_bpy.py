"""The bpy backend (headless Blender) against the numpy rasterizer: the same silhouettes."""

from __future__ import annotations

import numpy as np
import pytest
from dualgait.assets import default_motions
from dualgait.render.camera import Camera, view_camera
from dualgait.render.characters import default_characters, load_character
from dualgait.render.motion.walks import load_walk
from dualgait.render.retarget import retarget
from dualgait.render.skinning import ground, skin

VIEWS = (0, 90, 210)
FRAME = 5
MIN_IOU = 0.97


def iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection over union per mask (F,) of boolean masks (F, H, W)."""
    return (a & b).sum(axis=(1, 2)) / np.maximum((a | b).sum(axis=(1, 2)), 1)


@pytest.fixture(scope="module")
def scene():
    """male_average in one frame of a default walking cycle, and cameras around it."""
    path = next(p for p in default_characters() if p.name.startswith("male_average"))
    character = load_character(path)
    motion = load_walk(default_motions()[0]).cycles[0].motion
    pose = ground(character, retarget(motion, character))
    vertices = skin(character, pose)[FRAME]
    hip = pose.positions[FRAME, character.joint("hip")]
    target = np.array([hip[0], character.stature / 2, hip[2]])
    cameras = [view_camera(v, target, width=200, height=200) for v in VIEWS]
    return vertices, character.faces, cameras, target


def _both(vertices, faces, cameras, engine=None):
    """bpy and raster masks of one pose seen by each camera (bpy through ``get_backend``)."""
    from dualgait.render.backends import get_backend

    frames = np.repeat(vertices[None], len(cameras), axis=0)
    return get_backend("bpy")(frames, faces, cameras, closed=True, engine=engine), \
        get_backend("raster")(frames, faces, cameras)


@pytest.mark.parametrize("engine", [None, "cycles"])  # None: the fastest engine that works here
def test_bpy_masks_match_the_rasterizer(bpy, scene, engine):
    vertices, faces, cameras, _ = scene
    ours, ref = _both(vertices, faces, cameras, engine=engine)
    assert ours.shape == ref.shape == (len(VIEWS), 200, 200) and ours.dtype == bool
    score = iou(ours, ref)
    assert ref.sum(axis=(1, 2)).min() > 2000, "the walker should fill a good part of the image"
    assert score.min() >= MIN_IOU, f"IoU per view {dict(zip(VIEWS, score.round(4)))}"


def test_off_centre_principal_point_and_wide_image(bpy, scene):
    """Lens shift and sensor fit: a 160 x 120 image with the principal point moved."""
    vertices, faces, _, target = scene
    out = []
    for size in ((160, 120), (120, 160)):
        c = view_camera(45, target, width=size[0], height=size[1], focal_px=300.0)
        K = c.K.copy()
        K[0, 2] += 17.3
        K[1, 2] -= 9.6
        out.append(Camera(K, c.R, c.t, *size))
    for cam in out:
        ours, ref = _both(vertices, faces, [cam])
        assert ours.shape == (1, cam.height, cam.width)
        assert iou(ours, ref).min() >= MIN_IOU


def test_survives_a_reset_of_blenders_data_and_new_triangles(bpy, scene):
    """The cached private scene is rebuilt after read_factory_settings and for another mesh."""
    from dualgait.render.backends.blender import render_masks

    vertices, faces, cameras, _ = scene
    render_masks(vertices[None], faces, cameras[:1])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    ours, ref = _both(vertices, faces, cameras[:1])
    assert iou(ours, ref).min() >= MIN_IOU
    half = faces[: len(faces) // 2]  # other triangles, same vertices
    ours, ref = _both(vertices, half, cameras[:1])
    assert iou(ours, ref).min() >= MIN_IOU


def test_rejects_non_square_pixels(bpy, scene):
    from dualgait.render.backends.blender import blender_camera

    c = scene[2][0]
    K = c.K.copy()
    K[1, 1] *= 1.1
    with pytest.raises(ValueError, match="square pixels"):
        blender_camera(Camera(K, c.R, c.t, c.width, c.height))
