"""Silhouettes rendered by headless Blender (``bpy``): the ``bpy`` backend.

One private scene (:data:`SCENE_NAME`) holds a mesh and a camera; they are
built on the first call and reused while the triangles stay the same, so a
frame costs a vertex update (``foreach_set`` on the ``position`` attribute,
much faster than on ``vertices``' ``co``), a camera update and a render.
The user's own scenes are left alone. Our world coordinates (Y up) go into
Blender unchanged: the camera is built in the same coordinates, so Blender's
Z-up convention never enters.

Camera. An OpenCV camera (x right, y down, z forward; ``R``, ``t`` world to
camera) looks along +z; a Blender camera looks down its -Z with +Y up, so its
``matrix_world`` has the columns ``R[0], -R[1], -R[2]`` and the camera centre.
With ``sensor_fit = 'HORIZONTAL'`` the focal length in pixels is
``lens / sensor_width * width`` and both lens shifts are in units of the
width: ``shift_x = (width / 2 - cx) / width``, ``shift_y = (cy - height / 2) /
width`` (pixel centres at integer + 0.5, as in :mod:`render.camera`).

Mask. The film is transparent and the mask is ``alpha > 0.5`` of the render,
written to an uncompressed PNG in a private temporary folder and read back
with OpenCV (Blender's "Render Result" image has no readable pixels, and a
compositor Viewer node left no "Viewer Node" image in a background render).
No lights or materials are needed. Blender's per-frame "Fra:/Saved:/Time:"
lines on stdout are silenced.

Engine. Workbench (anti-aliasing off: one sample at each pixel centre, as the
raster backend) is about twice as fast as Cycles (1 sample, Blackman-Harris
pixel filter of width 0.01, no denoising, no bounces) but needs an OpenGL/EGL
context, and without one Blender aborts the whole process. ``engine=None`` therefore uses
Workbench when a throw-away subprocess could render with it (checked once per
process; always in Blender's UI) and Cycles otherwise;
``$DUALGAIT_BPY_ENGINE`` (``workbench`` or ``cycles``) or ``engine=`` forces one.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from typing import Any, Iterator, Sequence

import numpy as np
from dualgait.render.camera import Camera

SCENE_NAME = "dualgait_masks"
ENGINES = {"workbench": "BLENDER_WORKBENCH", "cycles": "CYCLES"}
SENSOR_WIDTH_MM = 36.0

_PROBE = """
import bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.engine = "BLENDER_WORKBENCH"
scene.render.resolution_x = scene.render.resolution_y = 4
cam = bpy.data.objects.new("probe", bpy.data.cameras.new("probe"))
scene.collection.objects.link(cam)
scene.camera = cam
bpy.ops.render.render()
print("dualgait-workbench-ok")
"""


@dataclass(frozen=True)
class BlenderCamera:
    """A pinhole camera in Blender's terms (``sensor_fit = 'HORIZONTAL'``)."""

    matrix_world: np.ndarray  # (4, 4), camera looks down its -Z, +Y up
    lens: float  # mm
    sensor_width: float  # mm
    shift_x: float  # fractions of the image width
    shift_y: float
    width: int
    height: int


def blender_camera(camera: Camera, sensor_width: float = SENSOR_WIDTH_MM) -> BlenderCamera:
    """The Blender camera reproducing an OpenCV pinhole ``camera`` (square pixels only)."""
    fx, fy = camera.K[0, 0], camera.K[1, 1]
    if not np.isclose(fx, fy, rtol=1e-9) or abs(camera.K[0, 1]) > 1e-12:
        raise ValueError(f"the bpy backend needs square pixels and no skew (fx={fx}, fy={fy})")
    m = np.eye(4)
    m[:3, :3] = camera.R.T @ np.diag([1.0, -1.0, -1.0])
    m[:3, 3] = camera.center
    w, h = camera.width, camera.height
    return BlenderCamera(m, fx * sensor_width / w, sensor_width, (w / 2 - camera.K[0, 2]) / w,
                         (camera.K[1, 2] - h / 2) / w, w, h)


@functools.lru_cache(maxsize=1)
def workbench_available() -> bool:
    """Whether Workbench can render here (it needs OpenGL/EGL; a failed try aborts Blender)."""
    import bpy

    if not bpy.app.background:
        return True
    try:
        run = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                             timeout=120)
    except (OSError, subprocess.SubprocessError):
        return False
    return run.returncode == 0 and "dualgait-workbench-ok" in run.stdout


def choose_engine(engine: str | None = None) -> str:
    """Blender's engine identifier for ``engine`` (``workbench``/``cycles``/``None`` = fastest)."""
    name = (engine or os.environ.get("DUALGAIT_BPY_ENGINE") or "").lower()
    if not name:
        name = "workbench" if workbench_available() else "cycles"
    if name not in ENGINES:
        raise ValueError(f"bpy engine must be one of {', '.join(ENGINES)}, not {name!r}")
    return ENGINES[name]


@dataclass(eq=False)
class _Stage:
    """The private scene: a mesh object and a camera, and where renders are written."""

    scene: Any
    mesh: Any
    camera: Any
    faces: np.ndarray
    n_vertices: int
    folder: str

    @property
    def png(self) -> str:
        return os.path.join(self.folder, "mask.png")

    def alive(self) -> bool:
        """False once Blender's data were reset (e.g. by ``read_factory_settings``)."""
        import bpy

        try:
            return bpy.data.scenes.get(SCENE_NAME) == self.scene and bool(self.mesh.name) \
                and bool(self.camera.name)
        except ReferenceError:
            return False


_STAGE: _Stage | None = None


@functools.lru_cache(maxsize=1)
def _folder() -> str:
    """A private temporary folder for the renders, removed at exit."""
    folder = tempfile.mkdtemp(prefix="dualgait-bpy-")
    atexit.register(shutil.rmtree, folder, True)
    return folder


def _fill_mesh(mesh, n_vertices: int, faces: np.ndarray) -> None:
    """Give ``mesh`` ``n_vertices`` vertices and the triangles ``faces`` (T, 3)."""
    mesh.clear_geometry()
    mesh.vertices.add(n_vertices)
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", faces.astype(np.int32).ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    mesh.update()


def _configure(scene, engine: str) -> None:
    """Render settings for a binary mask from ``engine`` (transparent film, one sample)."""
    r = scene.render
    r.engine = engine
    r.resolution_percentage = 100
    r.pixel_aspect_x = r.pixel_aspect_y = 1.0
    r.film_transparent = True
    r.use_compositing = r.use_sequencer = False
    r.use_persistent_data = True
    img = r.image_settings
    img.file_format, img.color_mode, img.color_depth, img.compression = "PNG", "RGBA", "8", 0
    scene.view_settings.view_transform = "Standard"
    if engine == "BLENDER_WORKBENCH":
        d = scene.display
        d.render_aa = "OFF"
        s = d.shading
        s.light, s.color_type = "FLAT", "SINGLE"
        s.show_shadows = s.show_cavity = s.show_object_outline = False
        s.show_specular_highlight = s.show_xray = s.use_dof = False
    else:
        c = scene.cycles
        c.device, c.samples, c.use_adaptive_sampling, c.use_denoising = "CPU", 1, False, False
        c.pixel_filter_type, c.filter_width = "BLACKMAN_HARRIS", 0.01  # narrower than a box
        c.max_bounces, c.seed, c.use_animated_seed = 0, 0, False


def _stage(faces: np.ndarray, n_vertices: int) -> _Stage:
    """The cached private scene, (re)built when missing or when the triangles changed."""
    import bpy

    global _STAGE
    if _STAGE is None or not _STAGE.alive():
        old = bpy.data.scenes.get(SCENE_NAME)
        if old is not None:
            bpy.data.scenes.remove(old)
        scene = bpy.data.scenes.new(SCENE_NAME)
        mesh = bpy.data.meshes.new(SCENE_NAME)
        scene.collection.objects.link(bpy.data.objects.new(SCENE_NAME, mesh))
        camera = bpy.data.objects.new(SCENE_NAME + "_camera", bpy.data.cameras.new(SCENE_NAME))
        scene.collection.objects.link(camera)
        scene.camera = camera
        camera.data.sensor_fit = "HORIZONTAL"
        _STAGE = _Stage(scene, mesh, camera, np.empty((0, 3), np.int64), -1, _folder())
        _STAGE.scene.render.filepath = _STAGE.png
    if _STAGE.n_vertices != n_vertices or not np.array_equal(_STAGE.faces, faces):
        _fill_mesh(_STAGE.mesh, n_vertices, faces)
        _STAGE.faces, _STAGE.n_vertices = np.array(faces, copy=True), n_vertices
    return _STAGE


def _place_camera(stage: _Stage, camera: Camera, vertices: np.ndarray) -> None:
    """Set the Blender camera and resolution; clip planes bracket the vertices' depths."""
    import mathutils

    bc = blender_camera(camera)
    data = stage.camera.data
    data.type, data.lens, data.sensor_width = "PERSP", bc.lens, bc.sensor_width
    data.shift_x, data.shift_y = bc.shift_x, bc.shift_y
    depth = vertices @ camera.R[2] + camera.t[2]
    data.clip_start = float(np.clip(depth.min() * 0.5, 1e-4, 1e-2))
    data.clip_end = float(max(depth.max() * 2.0, 1.0) + 1.0)
    stage.camera.matrix_world = mathutils.Matrix(bc.matrix_world.tolist())
    r = stage.scene.render
    r.resolution_x, r.resolution_y = bc.width, bc.height


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence what Blender prints on fd 1 from C (render progress, "Fra:", "Saved:", importer chatter)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        yield  # no real stdout to silence (e.g. redirected to a Python object)
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), fd)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, fd)
        os.close(saved)


def render_masks(vertices: np.ndarray, faces: np.ndarray, cameras: Sequence[Camera], *,
                 closed: bool = False, engine: str | None = None) -> np.ndarray:
    """Masks (F, H, W) of posed vertices (F, V, 3), one camera per frame, rendered by Blender.

    ``closed`` (the mesh is watertight) is accepted for the backend interface
    and ignored: Blender draws every triangle. ``engine``: ``"workbench"``,
    ``"cycles"`` or ``None`` (the fastest that works here, see the module
    docstring). All cameras must share one image size.
    """
    import bpy
    import cv2

    vertices = np.asarray(vertices)
    faces = np.asarray(faces)
    if len(cameras) != len(vertices):
        raise ValueError(f"{len(vertices)} frames of vertices but {len(cameras)} cameras")
    if len(cameras) == 0:
        return np.zeros((0, 0, 0), dtype=bool)
    if len({(c.width, c.height) for c in cameras}) > 1:
        raise ValueError("all cameras of one call must have the same image size")
    out = np.zeros((len(cameras), cameras[0].height, cameras[0].width), dtype=bool)
    stage = _stage(faces, vertices.shape[1])
    _configure(stage.scene, choose_engine(engine))
    position = stage.mesh.attributes["position"].data  # much faster than vertices' "co"
    with quiet_stdout():
        for f, camera in enumerate(cameras):
            co = np.ascontiguousarray(vertices[f], dtype=np.float32)
            position.foreach_set("vector", co.ravel())
            stage.mesh.update()
            _place_camera(stage, camera, co.astype(np.float64))
            bpy.ops.render.render(scene=SCENE_NAME, write_still=True)
            image = cv2.imread(stage.png, cv2.IMREAD_UNCHANGED)
            if image is None or image.ndim != 3 or image.shape[2] != 4:
                raise RuntimeError(f"Blender wrote no RGBA render to {stage.png}")
            out[f] = image[..., 3] > 127
    return out
