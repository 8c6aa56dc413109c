"""The pyrender backend: silhouettes from an offscreen OpenGL depth buffer.

Headless only: OSMesa (software, the CPU default) or EGL (any EGL device,
Mesa's llvmpipe on a machine without a GPU). ``PYOPENGL_PLATFORM`` selects
between them and must be set before PyOpenGL is first imported, so this
module sets it on import, before importing pyrender: a value the user set is
kept (it must be ``osmesa`` or ``egl``); otherwise ``osmesa`` when
``libOSMesa`` loads (Debian: ``libosmesa6``), else ``egl`` when ``libEGL``
does (``libegl1``; Mesa's software driver comes with ``libgl1``). The choice is
process-wide. Importing pyrender also needs ``libGL.so.1`` (``libgl1``), even
offscreen, because it imports its pyglet viewer.

Cameras are converted exactly from the OpenCV convention of
:class:`render.camera.Camera`: the GL camera pose is the inverse extrinsics
times ``diag(1, -1, -1)``, and ``pyrender.IntrinsicsCamera`` takes ``cx``,
``cy`` in the same top-left, y-down pixel coordinates as ``K`` (pixel centres
at integer + 0.5; skew is ignored, as in ``Camera.project``), so a pixel is
inside when its centre is inside a projected triangle, as in
:mod:`render.backends.raster`. Two pyrender details matter:

* on framebuffer platforms (EGL) pyrender draws into a 4x multisampled buffer
  and resolves depth with a nearest blit, which reads one sample that is not
  the pixel centre, shifting the mask by a fraction of a pixel (IoU 0.96 at
  200x200). ``RenderFlags.SEG`` makes pyrender disable ``GL_MULTISAMPLE``,
  so every sample is tested at the pixel centre; combined with
  ``DEPTH_ONLY`` only the depth buffer is read back.
* depth-only passes always cull back faces, whatever the material says. A
  closed, consistently wound mesh (every directed edge has exactly one
  opposite) has the same silhouette either way; any other mesh is drawn in
  both windings, so the mask is the union of all triangles, as in raster.

One offscreen context per image size is cached and reused across calls, with
one ``pyrender.Primitive`` whose index buffer stays on the GL side while the
faces do not change; per frame only the vertex positions are copied into its
vertex buffer (``glBufferSubData``) and the camera node is moved. Should a
pyrender release no longer expose the buffer, a new primitive per frame is
used instead (about 1 ms more per frame).
"""

from __future__ import annotations

import atexit
import ctypes
import os
import sys
import threading
from typing import Sequence

import numpy as np
from dualgait.render.camera import Camera

PLATFORMS = ("osmesa", "egl")
_LIBRARIES = {
    "osmesa": ("libOSMesa.so", "libOSMesa.so.8", "libOSMesa.so.6"),
    "egl": ("libEGL.so", "libEGL.so.1"),
}
_PYOPENGL_CLASSES = {"OSMesaPlatform": "osmesa", "EGLPlatform": "egl"}
_HINT = ("install OSMesa (Debian/Ubuntu: apt-get install libosmesa6 libgl1) or EGL "
         "(apt-get install libegl1 libgl1)")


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

try:
    import pyrender  # noqa: E402  (PYOPENGL_PLATFORM must be set first)
except ImportError as err:
    if "GL" not in str(err):
        raise
    # pyrender imports its pyglet viewer, which loads libGL.so.1 even for offscreen rendering
    raise ImportError(f"pyrender could not be imported ({err}); it needs libGL.so.1 even "
                      f"offscreen (Debian/Ubuntu: apt-get install libgl1)") from err
from OpenGL import GL  # noqa: E402

# OpenCV camera axes (x right, y down, z forward) to OpenGL's (y up, looking down -z).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
# SEG switches multisampling off (exact pixel-centre coverage); DEPTH_ONLY reads back depth only.
_FLAGS = pyrender.RenderFlags.DEPTH_ONLY | pyrender.RenderFlags.SEG
_MAX_CONTEXTS = 4


def closed_and_oriented(faces: np.ndarray) -> bool:
    """True when every directed edge of the triangles (T, 3) has exactly one opposite."""
    f = np.asarray(faces, dtype=np.int64)
    if f.size == 0:
        return True
    n = int(f.max()) + 1
    a, b = f.ravel(), f[:, [1, 2, 0]].ravel()
    forward, backward = np.sort(a * n + b), np.sort(b * n + a)
    return bool(np.all(forward[1:] != forward[:-1]) and np.array_equal(forward, backward))


class _Context:
    """An offscreen renderer of one size, its scene, camera node and mesh primitive."""

    def __init__(self, width: int, height: int):
        self.renderer = pyrender.OffscreenRenderer(width, height)
        self.scene = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=[0.0, 0.0, 0.0])
        self.camera = pyrender.IntrinsicsCamera(1.0, 1.0, 0.0, 0.0)
        self.camera_node = self.scene.add(self.camera, pose=np.eye(4))
        self.mesh_node: pyrender.Node | None = None
        self.primitive: pyrender.Primitive | None = None
        self.indices: np.ndarray | None = None
        self.n_vertices = -1

    def set_mesh(self, indices: np.ndarray, positions: np.ndarray) -> None:
        """Use these triangles (and vertex count) from now on."""
        if self.primitive is not None and indices is self.indices and len(positions) == self.n_vertices:
            return
        if self.mesh_node is not None:
            self.scene.remove_node(self.mesh_node)  # its buffers are freed at the next render
        self.primitive = pyrender.Primitive(positions=positions, indices=indices)
        self.mesh_node = self.scene.add(pyrender.Mesh([self.primitive]))
        self.indices, self.n_vertices = indices, len(positions)

    def set_positions(self, positions: np.ndarray) -> None:
        """Replace the vertex positions (V, 3) float32 of the current mesh."""
        prim = self.primitive
        uploaded = getattr(prim, "_in_context", lambda: True)()
        buffers = getattr(prim, "_buffers", None)
        platform = getattr(self.renderer, "_platform", None)
        if uploaded and buffers and platform is not None:
            # positions are the primitive's only vertex attribute: buffer 0 holds just them
            prim.positions = positions
            platform.make_current()
            GL.glBindBuffer(GL.GL_ARRAY_BUFFER, buffers[0])
            GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, positions.nbytes, positions)
            GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)
        elif uploaded:
            self.primitive = None
            self.set_mesh(self.indices, positions)
        else:
            prim.positions = positions  # uploaded by the next render

    def render(self, positions: np.ndarray, cam: Camera) -> np.ndarray:
        self.set_positions(positions)
        K = np.asarray(cam.K, float)
        R, t = np.asarray(cam.R, float), np.asarray(cam.t, float)
        near, far = _clip_range(positions @ R[2].astype(np.float32) + np.float32(t[2]))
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
_lock = threading.RLock()
_last_faces: tuple[np.ndarray, np.ndarray] | None = None  # (faces copy, GL indices)


def _context(width: int, height: int) -> _Context:
    key = (int(width), int(height))
    ctx = _contexts.pop(key, None)
    if ctx is None:
        while len(_contexts) >= _MAX_CONTEXTS:
            _contexts.pop(next(iter(_contexts))).delete()
        ctx = _Context(*key)
    _contexts[key] = ctx  # most recently used last
    return ctx


def _indices(faces: np.ndarray) -> np.ndarray:
    """GL index array of the faces (both windings unless closed and oriented), kept for reuse."""
    global _last_faces
    if _last_faces is not None and np.array_equal(_last_faces[0], faces):
        return _last_faces[1]
    tri = faces if closed_and_oriented(faces) else np.concatenate([faces, faces[:, ::-1]])
    indices = np.ascontiguousarray(tri, dtype=np.uint32)
    _last_faces = (faces.copy(), indices)
    return indices


@atexit.register
def release() -> None:
    """Free every cached offscreen context (also done at exit)."""
    with _lock:
        while _contexts:
            _contexts.popitem()[1].delete()


def render_masks(vertices: np.ndarray, faces: np.ndarray, cameras: Sequence[Camera], *,
                 closed: bool = False) -> np.ndarray:
    """Masks (F, H, W) of posed vertices (F, V, 3), one camera per frame.

    ``closed`` is accepted for the common interface; this backend checks the
    mesh itself (:func:`closed_and_oriented`), since GL culls back faces.
    """
    vertices = np.asarray(vertices)
    faces = np.asarray(faces)
    if vertices.ndim != 3 or vertices.shape[-1] != 3:
        raise ValueError(f"vertices must be (F, V, 3), not {vertices.shape}")
    if faces.ndim != 2 or faces.shape[-1] != 3:
        raise ValueError(f"faces must be (T, 3), not {faces.shape}")
    if len(cameras) != len(vertices):
        raise ValueError(f"{len(vertices)} frames of vertices but {len(cameras)} cameras")
    if not len(cameras):
        return np.zeros((0, 0, 0), dtype=bool)
    width, height = cameras[0].width, cameras[0].height
    for f, cam in enumerate(cameras):
        if (cam.width, cam.height) != (width, height):
            raise ValueError(f"camera {f} is {cam.width}x{cam.height}, camera 0 {width}x{height}")
    out = np.zeros((len(cameras), height, width), dtype=bool)
    if faces.size == 0:
        return out
    if faces.min() < 0 or faces.max() >= vertices.shape[1]:
        raise ValueError(f"faces must index vertices 0..{vertices.shape[1] - 1}, "
                         f"not {faces.min()}..{faces.max()}")
    with _lock:
        indices = _indices(faces)
        ctx = _context(width, height)
        for f, cam in enumerate(cameras):
            positions = np.ascontiguousarray(vertices[f], dtype=np.float32)
            ctx.set_mesh(indices, positions)
            out[f] = ctx.render(positions, cam)
    return out
