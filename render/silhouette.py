"""Silhouette appearances: the one normalization shared by training and tracking, the
signed distance transform, and the OpenGait export.

The normalized window is centred on the hip and ``window`` times the
subject's height in pixels tall (Section VII-A2 of the paper puts the hip at
the image centre); it is resampled to ``shape`` (100 x 60 by default).
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator

import cv2
import numpy as np

NORMALIZED_SHAPE = (100, 60)  # height, width
WINDOW = 1.2  # window height in subject heights: head and feet fit with a margin
HIP_RATIO = 0.52  # hip joint height over bounding-box height of a walking adult (the default rigs)


def normalize_silhouette(mask: np.ndarray, hip_xy: np.ndarray, height_px: float,
                         shape: tuple[int, int] = NORMALIZED_SHAPE, window: float = WINDOW) -> np.ndarray:
    """Boolean (shape) silhouette: the hip-centred window, scaled by the subject's height."""
    out_h, out_w = shape
    scale = window * float(height_px) / out_h  # input pixels per output pixel
    k = int(round(scale)) if scale > 1.5 else 0  # a box blur averages away what resampling would alias
    # output pixel centre (u + .5, v + .5) -> input position, pixel centres at integers + .5
    x0 = hip_xy[0] - scale * out_w / 2 - 0.5 + 0.5 * scale
    y0 = hip_xy[1] - scale * out_h / 2 - 0.5 + 0.5 * scale
    # only the part of the image the window samples, with the blur's reach around it (the same
    # pixels as blurring the whole image: where it is cut, it is cut at the image's own border)
    reach = k // 2 + 2
    rows = _span(y0, scale * out_h, reach, mask.shape[0])
    cols = _span(x0, scale * out_w, reach, mask.shape[1])
    src = mask[rows, cols].astype(np.float32)
    if k and src.size:
        src = cv2.blur(src, (k, k))
    if not src.size:
        return np.zeros(shape, dtype=bool)
    m = np.array([[scale, 0, x0 - cols.start], [0, scale, y0 - rows.start]], dtype=np.float64)
    warped = cv2.warpAffine(src, m, (out_w, out_h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return warped >= 0.5


def _span(start: float, length: float, reach: int, size: int) -> slice:
    """The pixels from ``start`` over ``length`` (input coordinates) and ``reach`` either side,
    within an axis of ``size`` pixels."""
    lo = max(0, int(np.floor(start)) - reach)
    hi = min(size, int(np.ceil(start + length)) + reach + 1)
    return slice(lo, max(lo, hi))


def signed_distance(mask: np.ndarray) -> np.ndarray:
    """Signed distance transform in pixels: positive inside, negative outside (float32)."""
    m = mask.astype(np.uint8)
    if not m.any():
        return np.full(m.shape, -float(sum(m.shape)), dtype=np.float32)
    if m.all():
        return np.full(m.shape, float(sum(m.shape)), dtype=np.float32)
    with _without_ipp():
        inside = cv2.distanceTransform(m, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        outside = cv2.distanceTransform(1 - m, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return (inside - outside).astype(np.float32)


@contextmanager
def _without_ipp() -> Iterator[None]:
    """OpenCV without Intel IPP for the block: IPP's precise distance transform differs by an ulp
    from one process to the next (on ~1 % of pixels), which made fits irreproducible; OpenCV's
    own is exact (equal to scipy's EDT) and faster on these sizes."""
    was = cv2.ipp.useIPP()
    cv2.ipp.setUseIPP(False)
    try:
        yield
    finally:
        cv2.ipp.setUseIPP(was)


def appearance(mask: np.ndarray, hip_xy: np.ndarray, height_px: float,
               shape: tuple[int, int] = NORMALIZED_SHAPE) -> tuple[np.ndarray, np.ndarray]:
    """The normalized silhouette and its signed distance transform (the model's appearance)."""
    norm = normalize_silhouette(mask, hip_xy, height_px, shape)
    return norm, signed_distance(norm)


def silhouette_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """The rows and columns a mask's pixels (its non-zero ones, of any type) span, ``(top,
    bottom, left, right)`` with the ends exclusive, or None if it is empty (OpenCV's bounding
    rectangle: one pass over the pixels, not a reduction per axis)."""
    mask = np.asarray(mask)
    if mask.dtype != bool:  # any non-zero pixel is the silhouette's, whatever the type
        mask = mask != 0
    x, y, w, h = cv2.boundingRect(np.ascontiguousarray(mask).view(np.uint8))
    return (y, y + h, x, x + w) if w else None


def column_centroid(mask: np.ndarray, left: int = 0) -> float:
    """The mean column of a mask's non-zero pixels (their column counts against the column
    numbers, ``left`` the first one's: integer sums, so the same float as averaging the columns
    ``np.nonzero`` gives); NaN if it is empty."""
    counts = np.count_nonzero(mask, axis=0)
    total = int(counts.sum())
    return float(counts @ np.arange(left, left + len(counts))) / total if total else float("nan")


def silhouette_extent(mask: np.ndarray, hip_ratio: float = HIP_RATIO,
                      box: tuple[int, int, int, int] | None = None) -> tuple[np.ndarray, float] | None:
    """Without a calibrated camera: a hip estimate and the bounding-box height, or None if empty.

    The hip is taken at the silhouette's horizontal centroid and ``hip_ratio``
    of the bounding-box height above its bottom; the tracker passes the ratio
    its model's training silhouettes have (:meth:`track.appearance.AppearanceModel.geometry`).
    ``box`` is the mask's :func:`silhouette_box` where the caller has it already.
    """
    box = silhouette_box(mask) if box is None else box
    if box is None:
        return None
    top, bottom, left, right = box
    height = float(bottom - top)
    x_mean = column_centroid(mask[top:bottom, left:right], left)
    return np.array([x_mean + 0.5, bottom - hip_ratio * height]), height


def opengait_silhouette(mask: np.ndarray, size: int = 64) -> np.ndarray:
    """OpenGait's pretreatment: uint8 ``size`` x ``size``, height-normalized, centroid-centred."""
    rows = np.flatnonzero(mask.any(axis=1))
    out = np.zeros((size, size), dtype=np.uint8)
    if rows.size == 0:
        return out
    crop = mask[rows[0]:rows[-1] + 1].astype(np.uint8) * 255
    width = max(1, int(round(crop.shape[1] * size / crop.shape[0])))
    crop = cv2.resize(crop, (width, size), interpolation=cv2.INTER_CUBIC)
    cols = np.flatnonzero(crop.sum(axis=0) > 0)
    if cols.size == 0:
        return out
    cx = int(round(np.average(np.arange(crop.shape[1]), weights=crop.sum(axis=0))))
    padded = np.pad(crop, ((0, 0), (size, size)))
    return np.ascontiguousarray(padded[:, cx + size - size // 2: cx + size + size - size // 2])
