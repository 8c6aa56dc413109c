"""The in-process rasterizer: triangles to a binary mask with numpy, no GL.

A pixel is inside when its centre is inside a projected triangle, as in GL.
A silhouette is the union of all triangles, so no depth test and no culling
are needed; each triangle tests only the pixel centres in its bounding box,
all triangles of a frame at once.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from dualgait.render.camera import Camera


def rasterize(tri: np.ndarray, width: int, height: int) -> np.ndarray:
    """Boolean mask (height, width) of the union of 2-D triangles (T, 3, 2) in pixels."""
    return rasterize_corners(tri[:, 0, 0], tri[:, 0, 1], tri[:, 1, 0], tri[:, 1, 1],
                             tri[:, 2, 0], tri[:, 2, 1], width, height)


def rasterize_corners(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray,
                      cx: np.ndarray, cy: np.ndarray, width: int, height: int) -> np.ndarray:
    """:func:`rasterize` with the triangles' corners as six coordinate arrays (T,)."""
    x0 = np.maximum(np.ceil(np.minimum(np.minimum(ax, bx), cx) - 0.5), 0).astype(np.int32)
    y0 = np.maximum(np.ceil(np.minimum(np.minimum(ay, by), cy) - 0.5), 0).astype(np.int32)
    x1 = np.minimum(np.floor(np.maximum(np.maximum(ax, bx), cx) - 0.5), width - 1).astype(np.int32)
    y1 = np.minimum(np.floor(np.maximum(np.maximum(ay, by), cy) - 0.5), height - 1).astype(np.int32)
    nx, ny = x1 - x0 + 1, y1 - y0 + 1
    keep = np.flatnonzero((nx > 0) & (ny > 0))
    mask = np.zeros((height, width), dtype=bool)
    if keep.size == 0:
        return mask
    nx, ny, x0, y0 = nx[keep], ny[keep], x0[keep], y0[keep]
    count = nx * ny
    owner = np.repeat(np.arange(keep.size), count)
    k = np.arange(owner.size) - np.repeat(np.cumsum(count) - count, count)
    nxo = nx[owner]
    px = x0[owner] + k % nxo
    py = y0[owner] + k // nxo
    px_c, py_c = px + 0.5, py + 0.5
    src = keep[owner]
    a_x, a_y, b_x, b_y, c_x, c_y = (v[src] for v in (ax, ay, bx, by, cx, cy))
    # edge functions: which side of each directed edge the pixel centre lies on
    e0 = (b_x - a_x) * (py_c - a_y) - (b_y - a_y) * (px_c - a_x)
    e1 = (c_x - b_x) * (py_c - b_y) - (c_y - b_y) * (px_c - b_x)
    e2 = (a_x - c_x) * (py_c - c_y) - (a_y - c_y) * (px_c - c_x)
    inside = ((e0 >= 0) & (e1 >= 0) & (e2 >= 0)) | ((e0 <= 0) & (e1 <= 0) & (e2 <= 0))
    mask[py[inside], px[inside]] = True
    return mask


def render_masks(vertices: np.ndarray, faces: np.ndarray, cameras: Sequence[Camera], *,
                 closed: bool = False) -> np.ndarray:
    """Masks (F, H, W) of posed vertices (F, V, 3), one camera per frame.

    ``closed``: the mesh is watertight, so the triangles facing one way (either
    way) already cover the silhouette and half of them are skipped.
    """
    out = np.zeros((len(cameras), cameras[0].height, cameras[0].width), dtype=bool)
    f0, f1, f2 = faces[:, 0], faces[:, 1], faces[:, 2]
    for f, c in enumerate(cameras):
        cam = vertices[f].astype(np.float32, copy=False) @ c.R.T.astype(np.float32) \
            + c.t.astype(np.float32)
        z = cam[:, 2]
        u = cam[:, 0] / z * np.float32(c.K[0, 0]) + np.float32(c.K[0, 2])
        v = cam[:, 1] / z * np.float32(c.K[1, 1]) + np.float32(c.K[1, 2])
        corners = [u[f0], v[f0], u[f1], v[f1], u[f2], v[f2]]
        keep = None
        if z.min() <= 1e-6:  # vertices behind the camera: drop their triangles
            keep = (z[f0] > 1e-6) & (z[f1] > 1e-6) & (z[f2] > 1e-6)
        if closed:
            ax, ay, bx, by, cx, cy = corners
            front = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax) > 0
            keep = front if keep is None else keep & front
        if keep is not None:
            corners = [k[keep] for k in corners]
        out[f] = rasterize_corners(*corners, c.width, c.height)
    return out
