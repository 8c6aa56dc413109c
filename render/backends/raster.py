"""The in-process rasterizer: triangles to a binary mask with numpy, no GL.

A pixel is inside when its centre is inside a projected triangle, as in GL.
A silhouette is the union of all triangles, so no depth test and no culling
are needed; each triangle tests only the pixel centres in its bounding box,
all triangles of a frame at once.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from render.camera import Camera


def rasterize(tri: np.ndarray, width: int, height: int) -> np.ndarray:
    """Boolean mask (height, width) of the union of 2-D triangles (T, 3, 2) in pixels."""
    xs, ys = tri[:, :, 0], tri[:, :, 1]
    ax, bx, cx = xs[:, 0], xs[:, 1], xs[:, 2]
    ay, by, cy = ys[:, 0], ys[:, 1], ys[:, 2]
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


def render_masks(vertices: np.ndarray, faces: np.ndarray, cameras: Sequence[Camera]) -> np.ndarray:
    """Masks (F, H, W) of posed vertices (F, V, 3), one camera per frame."""
    out = np.zeros((len(cameras), cameras[0].height, cameras[0].width), dtype=bool)
    for f, cam in enumerate(cameras):
        uv, z = cam.project(vertices[f].astype(np.float64))
        tri = uv[faces]
        in_front = (z[faces] > 1e-6).all(axis=1)
        out[f] = rasterize(tri[in_front], cam.width, cam.height)
    return out
