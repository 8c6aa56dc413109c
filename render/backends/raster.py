"""The in-process rasterizer: triangles to a binary mask with numpy, no GL.

A pixel is inside when its centre is inside a projected triangle, as in GL.
A silhouette is the union of all triangles, so no depth test and no culling
are needed; each triangle tests only the pixel centres in its bounding box,
all triangles of a frame at once. :func:`render_fragments` adds the depth test
for colour footage: the nearest triangle per pixel, with its barycentrics.
"""

from __future__ import annotations

from dataclasses import dataclass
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
    mask = np.zeros((height, width), dtype=bool)
    px, py, *_ = covered_pixels(ax, ay, bx, by, cx, cy, width, height)
    mask[py, px] = True
    return mask


def covered_pixels(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray,
                   cx: np.ndarray, cy: np.ndarray, width: int, height: int
                   ) -> tuple[np.ndarray, ...]:
    """Every (pixel, triangle) pair whose pixel centre lies inside the triangle.

    Returns ``px``, ``py`` (N,) pixel columns and rows, ``tri`` (N,) the
    triangle's index and ``e0``, ``e1``, ``e2`` (N,) its edge functions there
    (``e1``, ``e2``, ``e0`` are proportional to the barycentric weights of
    corners a, b, c).
    """
    x0 = np.maximum(np.ceil(np.minimum(np.minimum(ax, bx), cx) - 0.5), 0).astype(np.int32)
    y0 = np.maximum(np.ceil(np.minimum(np.minimum(ay, by), cy) - 0.5), 0).astype(np.int32)
    x1 = np.minimum(np.floor(np.maximum(np.maximum(ax, bx), cx) - 0.5), width - 1).astype(np.int32)
    y1 = np.minimum(np.floor(np.maximum(np.maximum(ay, by), cy) - 0.5), height - 1).astype(np.int32)
    nx, ny = x1 - x0 + 1, y1 - y0 + 1
    keep = np.flatnonzero((nx > 0) & (ny > 0))
    if keep.size == 0:
        empty = np.zeros(0, np.int32)
        return empty, empty, empty, *(np.zeros(0, np.float32),) * 3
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
    return px[inside], py[inside], src[inside], e0[inside], e1[inside], e2[inside]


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


NEAR_M = 0.05  # triangles with a corner closer to the camera than this are dropped


@dataclass(frozen=True)
class Fragments:
    """The nearest surface at each covered pixel of one image (a z-buffer, compacted).

    ``pixel`` (N,) flat indices (row * width + column) of the covered pixels,
    ``face`` (N,) the nearest triangle there (an index into the faces given),
    ``bary`` (N, 3) its perspective-correct barycentric weights, ``depth`` (N,)
    the camera-space depth in metres; ``coverage`` (M, H, W) each mesh's own
    silhouette, occlusion by the others ignored.
    """

    pixel: np.ndarray
    face: np.ndarray
    bary: np.ndarray
    depth: np.ndarray
    coverage: np.ndarray


def render_fragments(vertices: np.ndarray, faces: np.ndarray, owner: np.ndarray, n_meshes: int,
                     camera: Camera, *, outward: np.ndarray | None = None) -> Fragments:
    """Z-buffer one frame of several meshes, concatenated: vertices (V, 3), faces (T, 3).

    ``owner`` (T,) says which mesh each triangle belongs to. ``outward`` (T,)
    bool, where given, marks the triangles whose winding points out of a closed
    mesh; their back-facing triangles are culled (hidden anyway) and the others
    kept. Depths are interpolated as 1/z, which is linear in the image.
    """
    w, h = camera.width, camera.height
    cam = vertices @ camera.R.T.astype(vertices.dtype) + camera.t.astype(vertices.dtype)
    z = cam[:, 2]
    u = cam[:, 0] / np.maximum(z, NEAR_M) * camera.K[0, 0] + camera.K[0, 2]
    v = cam[:, 1] / np.maximum(z, NEAR_M) * camera.K[1, 1] + camera.K[1, 2]
    f0, f1, f2 = faces[:, 0], faces[:, 1], faces[:, 2]
    keep = (z[f0] > NEAR_M) & (z[f1] > NEAR_M) & (z[f2] > NEAR_M)
    if outward is not None:
        a = cam[f0]
        d1, d2 = cam[f1] - a, cam[f2] - a
        # (d1 x d2) . a < 0: the normal points at the camera
        facing = ((d1[:, 1] * d2[:, 2] - d1[:, 2] * d2[:, 1]) * a[:, 0]
                  + (d1[:, 2] * d2[:, 0] - d1[:, 0] * d2[:, 2]) * a[:, 1]
                  + (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) * a[:, 2]) < 0
        keep &= np.where(outward, facing, ~facing)
    tri = np.flatnonzero(keep)
    a, b, c = f0[tri], f1[tri], f2[tri]
    px, py, src, e0, e1, e2 = covered_pixels(u[a], v[a], u[b], v[b], u[c], v[c], w, h)
    coverage = np.zeros((n_meshes, h, w), dtype=bool)
    face = tri[src]
    coverage[owner[face], py, px] = True
    s = e0 + e1 + e2  # twice the signed area
    ok = s != 0
    px, py, face, e0, e1, e2, s = (x[ok] for x in (px, py, face, e0, e1, e2, s))
    za, zb, zc = z[faces[face, 0]], z[faces[face, 1]], z[faces[face, 2]]
    wa, wb, wc = e1 / s / za, e2 / s / zb, e0 / s / zc  # barycentric / depth
    inv_z = wa + wb + wc
    pixel = py.astype(np.int64) * w + px
    order = np.lexsort((-inv_z, pixel))  # per pixel, nearest first
    pixel, face, inv_z = pixel[order], face[order], inv_z[order]
    first = np.ones(pixel.size, dtype=bool)
    first[1:] = pixel[1:] != pixel[:-1]
    sel = order[first]
    bary = np.stack([wa[sel], wb[sel], wc[sel]], axis=1) / inv_z[first, None]
    return Fragments(pixel[first], face[first], bary, 1.0 / inv_z[first], coverage)
