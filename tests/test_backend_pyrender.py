"""The pyrender backend (OSMesa or EGL) against the numpy rasterizer, mask by mask.

Skipped where pyrender (the ``pyrender`` extra) or an OSMesa/EGL library is
missing; with DUALGAIT_REQUIRE_PYRENDER=1 a missing one fails instead.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from dualgait.render.backends.raster import render_masks as raster_masks
from dualgait.render.camera import Camera, view_camera

REPO = Path(__file__).resolve().parents[1]
MIN_IOU = 0.97


def _missing(what: str) -> None:
    if os.environ.get("DUALGAIT_REQUIRE_PYRENDER") == "1":
        pytest.fail(f"{what} is required here (DUALGAIT_REQUIRE_PYRENDER=1) but missing")
    pytest.skip(f"{what} not available")


@pytest.fixture(scope="module")
def gl():
    """``render.backends.gl``; imported before pyrender, which must not choose the GL platform."""
    if importlib.util.find_spec("pyrender") is None:
        _missing("pyrender (pip install 'dualgait[pyrender]')")
    try:
        from dualgait.render.backends import gl as module
    except ImportError as err:
        _missing(f"the pyrender backend ({err})")
    return module


@pytest.fixture(scope="module")
def walker():
    from dualgait.assets import default_motions
    from dualgait.render.characters import default_characters, load_character
    from dualgait.render.motion.walks import load_walk
    from dualgait.render.retarget import retarget
    from dualgait.render.skinning import ground, skin

    c = load_character(default_characters()[3])
    cyc = load_walk(default_motions()[0]).cycles[0].motion
    pose = ground(c, retarget(cyc, c))
    return c, pose, skin(c, pose)


def _ious(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    inter = (a & b).sum(axis=(1, 2))
    union = (a | b).sum(axis=(1, 2))
    return inter / np.maximum(union, 1)


@pytest.mark.parametrize("deg", [0, 90, 210])
def test_matches_raster(gl, walker, deg):
    c, pose, V = walker
    cams = [view_camera(deg, pose.positions[q, 0]) for q in range(len(V))]
    ours = gl.render_masks(V, c.faces, cams)
    ref = raster_masks(V, c.faces, cams)
    assert ours.shape == ref.shape == (len(V), 200, 200) and ours.dtype == bool
    assert ref.sum(axis=(1, 2)).min() > 1000
    ious = _ious(ours, ref)
    assert ious.min() >= MIN_IOU, f"view {deg}: IoU {ious.min():.4f} at frame {ious.argmin()}"


def test_off_centre_principal_point_and_non_square_image(gl, walker):
    c, pose, V = walker
    q = np.arange(0, len(V), 3)
    cams = []
    for i in q:
        base = view_camera(60, pose.positions[i, 0], width=320, height=240)
        K = np.array([[520.0, 0.0, 0.62 * 320 + 0.3], [0.0, 480.0, 0.42 * 240 - 0.7], [0.0, 0.0, 1.0]])
        cams.append(Camera(K, base.R, base.t, 320, 240))
    ours = gl.render_masks(V[q], c.faces, cams)
    ref = raster_masks(V[q], c.faces, cams)
    assert ours.shape == (len(q), 240, 320)
    assert ref.sum(axis=(1, 2)).min() > 1000
    ious = _ious(ours, ref)
    assert ious.min() >= MIN_IOU, f"IoU {ious.min():.4f} at frame {q[ious.argmin()]}"
    # the silhouette sits where the off-centre principal point puts it, not mirrored
    ys, xs = np.nonzero(ours[0])
    ys_r, xs_r = np.nonzero(ref[0])
    assert abs(xs.mean() - xs_r.mean()) < 0.5 and abs(ys.mean() - ys_r.mean()) < 0.5


def test_open_mesh_is_the_union_of_its_triangles(gl, walker):
    """Back faces are culled in depth-only passes; an open mesh must still show all of them."""
    c, pose, V = walker
    faces = c.faces[::2]
    assert gl.closed_and_oriented(c.faces) and not gl.closed_and_oriented(faces)
    cams = [view_camera(deg, pose.positions[0, 0]) for deg in (0, 150)]
    ours = gl.render_masks(V[[0, 0]], faces, cams)
    ref = raster_masks(V[[0, 0]], faces, cams)
    assert _ious(ours, ref).min() >= MIN_IOU


def test_contexts_are_reused_across_calls_and_sizes(gl, walker):
    c, pose, V = walker
    small = [view_camera(30, pose.positions[i, 0]) for i in range(4)]
    large = [view_camera(30, pose.positions[i, 0], width=240, height=320) for i in range(4)]
    first = gl.render_masks(V[:4], c.faces, small)
    other = gl.render_masks(V[:4], c.faces, large)
    again = gl.render_masks(V[:4], c.faces, small)
    assert other.shape == (4, 320, 240)
    np.testing.assert_array_equal(first, again)
    assert _ious(other, raster_masks(V[:4], c.faces, large)).min() >= MIN_IOU
    with pytest.raises(ValueError, match="camera 1"):
        gl.render_masks(V[:2], c.faces, [small[0], large[1]])


def _import_in_child(platform: str | None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    if platform is not None:
        env["PYOPENGL_PLATFORM"] = platform
    code = "import os, dualgait.render.backends.gl as g; print(g.PLATFORM, os.environ['PYOPENGL_PLATFORM'])"
    return subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=60)


def test_pyopengl_platform_is_set_and_a_users_choice_kept(gl):
    kept = _import_in_child(gl.PLATFORM)
    assert kept.returncode == 0, kept.stderr
    assert kept.stdout.split() == [gl.PLATFORM, gl.PLATFORM]
    chosen = _import_in_child(None)
    assert chosen.returncode == 0, chosen.stderr
    name = chosen.stdout.split()[0]
    assert name in gl.PLATFORMS and chosen.stdout.split() == [name, name]
    if gl._loads(gl._LIBRARIES["osmesa"]):
        assert name == "osmesa"
    wrong = _import_in_child("glx")
    assert wrong.returncode != 0 and "PYOPENGL_PLATFORM='glx'" in wrong.stderr
