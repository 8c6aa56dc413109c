"""The pyrender backend: silhouettes from an offscreen OpenGL depth buffer.

Headless only: OSMesa (software, the CPU default) or EGL (any EGL device,
Mesa's llvmpipe on a machine without a GPU). ``PYOPENGL_PLATFORM`` selects
between them and must be set before PyOpenGL is first imported, so this
module sets it on import, before importing pyrender: a value the user set is
kept (it must be ``osmesa`` or ``egl``); otherwise ``osmesa`` when
``libOSMesa`` loads (Debian: ``libosmesa6``), else ``egl`` when ``libEGL``
does (``libegl1``, ``libegl-mesa0``). The choice is process-wide.

Cameras are converted exactly from the OpenCV convention of
:class:`render.camera.Camera`: the GL camera pose is the inverse extrinsics
times ``diag(1, -1, -1)``, and ``pyrender.IntrinsicsCamera`` takes ``cx``,
``cy`` in the same top-left, y-down pixel coordinates as ``K`` (pixel centres
at integer + 0.5), so a pixel is inside when its centre is inside a projected
triangle, as in :mod:`render.backends.raster`. Two pyrender details matter:

* on framebuffer platforms (EGL) pyrender draws into a 4x multisampled buffer
  and resolves depth with a nearest blit, which reads one sample that is not
  the pixel centre, shifting the mask by a fraction of a pixel (IoU 0.96 at
  200x200). ``RenderFlags.SEG`` makes pyrender disable ``GL_MULTISAMPLE``,
  so every sample is tested at the pixel centre; combined with
  ``DEPTH_ONLY`` only the depth buffer is read back.
* depth-only passes always cull back faces, whatever the material says, so
  each triangle is drawn in both windings: the mask is the union of all
  triangles, open or inconsistently wound meshes included.

One offscreen context per image size is cached and reused across calls; per
frame only the vertex buffer is replaced (a new ``pyrender.Primitive``
sharing the index array) and the camera node moved.
"""

from __future__ import annotations

import atexit
import ctypes
import os
import sys
import threading
from typing import Sequence

import numpy as np

from render.camera import Camera

PLATFORMS = ("osmesa", "egl")
_LIBRARIES = {
    "osmesa": ("libOSMesa.so", "libOSMesa.so.8", "libOSMesa.so.6"),
    "egl": ("libEGL.so", "libEGL.so.1"),
}
_PYOPENGL_CLASSES = {"OSMesaPlatform": "osmesa", "EGLPlatform": "egl"}
_HINT = ("install OSMesa (Debian/Ubuntu: apt-get install libosmesa6) or EGL "
         "(apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri)")


def _loads(names: Sequence[str]) -> bool:
    for name in names:
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            continue
    return False


def select_platform() -> str:
    """Set ``PYOPENGL_PLATFORM`` (unless the user did) and return it.

    Raises ImportError when neither OSMesa nor EGL can be used.
    """
    chosen = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    loaded = sys.modules.get("OpenGL.platform")
    if loaded is not None:
        # PyOpenGL fixed its platform when it was first imported; follow it.
        actual = _PYOPENGL_CLASSES.get(type(getattr(loaded, "PLATFORM", None)).__name__)
        if actual is None or (chosen and chosen != actual):
            raise ImportError(
                f"the pyrender backend needs PyOpenGL on OSMesa or EGL, but OpenGL was already "
                f"imported with {type(getattr(loaded, 'PLATFORM', None)).__name__}; set "
                f"PYOPENGL_PLATFORM=osmesa (or egl) before anything imports OpenGL")
        chosen = actual
    elif chosen:
        if chosen not in PLATFORMS:
            raise ImportError(f"PYOPENGL_PLATFORM={os.environ['PYOPENGL_PLATFORM']!r}: the pyrender "
                              f"backend renders offscreen with {' or '.join(PLATFORMS)}")
    else:
        chosen = next((p for p in PLATFORMS if _loads(_LIBRARIES[p])), "")
        if not chosen:
            raise ImportError(f"the pyrender backend found neither libOSMesa nor libEGL: {_HINT}")
    os.environ["PYOPENGL_PLATFORM"] = chosen
    return chosen


PLATFORM = select_platform()

import pyrender  # noqa: E402  (PYOPENGL_PLATFORM must be set first)

# OpenCV camera axes (x right, y down, z forward) to OpenGL's (y up, looking down -z).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
_FLAGS = pyrender.RenderFlags.DEPTH_ONLY | pyrender.RenderFlags.SEG
_MAX_CONTEXTS = 4


class _Context:
    """An offscreen renderer of one size, its scene and camera node."""

    def __init__(self, width: int, height: int):
        self.renderer = pyrender.OffscreenRenderer(width, height)
        self.scene = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=[0.0, 0.0, 0.0])
        self.camera = pyrender.IntrinsicsCamera(1.0, 1.0, 0.0, 0.0)
        self.camera_node = self.scene.add(self.camera, pose=np.eye(4))
        self.mesh_node: pyrender.Node | None = None

    def render(self, positions: np.ndarray, indices: np.ndarray, cam: Camera) -> np.ndarray:
        if self.mesh_node is not None:
            self.scene.remove_node(self.mesh_node)
        primitive = pyrender.Primitive(positions=positions, indices=indices)
        self.mesh_node = self.scene.add(pyrender.Mesh([primitive]))

        K = np.asarray(cam.K, float)
        R, t = np.asarray(cam.R, float), np.asarray(cam.t, float)
        depth = positions @ R[2].astype(np.float32) + np.float32(t[2])
        near, far = _clip_range(depth)
        c = self.camera
        c.fx, c.fy, c.cx, c.cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        c.znear = 0.0  # pyrender checks zfar > znear on assignment
        c.zfar, c.znear = far, near
        extrinsics = np.eye(4)
        extrinsics[:3, :3], extrinsics[:3, 3] = R, t
        self.scene.set_pose(self.camera_node, np.linalg.inv(extrinsics) @ _CV_TO_GL)
        seg = {self.mesh_node: (255, 255, 255)}
        return self.renderer.render(self.scene, flags=_FLAGS, seg_node_map=seg) > 0

    def delete(self) -> None:
        try:
            self.renderer.delete()
        except Exception:  # noqa: BLE001 - best effort at teardown
            pass


def _clip_range(depth: np.ndarray) -> tuple[float, float]:
    """Near and far planes around a frame's vertex depths (metres)."""
    front = depth[depth > 0]
    if front.size == 0:
        return 0.01, 1.0
    lo, hi = float(front.min()), float(front.max())
    return max(0.5 * lo, 1e-4), 2.0 * hi + 1.0


_contexts: dict[tuple[int, int], _Context] = {}
_lock = threading.Lock()


def _context(width: int, height: int) -> _Context:
    key = (int(width), int(height))
    ctx = _contexts.pop(key, None)
    if ctx is None:
        while len(_contexts) >= _MAX_CONTEXTS:
            _contexts.pop(next(iter(_contexts))).delete()
        ctx = _Context(*key)
    _contexts[key] = ctx  # most recently used last
    return ctx


@atexit.register
def release() -> None:
    """Free every cached offscreen context (also done at exit)."""
    with _lock:
        while _contexts:
            _contexts.popitem()[1].delete()


def render_masks(vertices: np.ndarray, faces: np.ndarray, cameras: Sequence[Camera]) -> np.ndarray:
    """Masks (F, H, W) of posed vertices (F, V, 3), one camera per frame."""
    vertices = np.asarray(vertices)
    if vertices.ndim != 3 or vertices.shape[-1] != 3:
        raise ValueError(f"vertices must be (F, V, 3), not {vertices.shape}")
    if len(cameras) != len(vertices):
        raise ValueError(f"{len(vertices)} frames of vertices but {len(cameras)} cameras")
    if not len(cameras):
        return np.zeros((0, 0, 0), dtype=bool)
    width, height = cameras[0].width, cameras[0].height
    out = np.zeros((len(cameras), height, width), dtype=bool)
    faces = np.asarray(faces)
    if faces.size == 0:
        return out
    # both windings: depth-only passes cull back faces
    indices = np.ascontiguousarray(np.concatenate([faces, faces[:, ::-1]]), dtype=np.uint32)
    with _lock:
        for f, cam in enumerate(cameras):
            if (cam.width, cam.height) != (width, height):
                raise ValueError(f"camera {f} is {cam.width}x{cam.height}, camera 0 {width}x{height}")
            ctx = _context(width, height)
            positions = np.ascontiguousarray(vertices[f], dtype=np.float32)
            out[f] = ctx.render(positions, indices, cam)
    return out
