"""Silhouette renderers behind one interface: ``render_masks(vertices, faces, cameras)``.

``raster`` (numpy, no GL, the fast default), ``pyrender`` (OSMesa or EGL) and
``bpy`` (headless Blender) take posed vertices (F, V, 3), the triangles and
one camera per frame, and return boolean masks (F, H, W). The keyword
``closed=True`` says the mesh is watertight, which the rasterizer uses to skip
half of the triangles; the GL backends ignore it.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from dualgait.render.errors import DualgaitInputError

BACKENDS = ("raster", "pyrender", "bpy")

RenderFn = Callable[..., np.ndarray]  # (vertices, faces, cameras, *, closed=False) -> masks


def get_backend(name: str) -> RenderFn:
    """The ``render_masks`` function of a backend, importing it only when asked for."""
    if name == "raster":
        from dualgait.render.backends.raster import render_masks
    elif name == "pyrender":
        from dualgait.render.backends.gl import render_masks
    elif name == "bpy":
        from dualgait.render.backends.blender import render_masks
    else:
        raise DualgaitInputError(None, f"backend must be one of {', '.join(BACKENDS)}, not {name!r}")
    return render_masks
