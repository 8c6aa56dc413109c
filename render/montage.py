"""PNG contact sheets of silhouettes, for people to look at."""

from __future__ import annotations

import os

import cv2
import numpy as np
from dualgait.render.io import atomic_imwrite


def montage(masks: np.ndarray, columns: int, pad: int = 2) -> np.ndarray:
    """Tile boolean masks (N, H, W) into one uint8 image, ``columns`` wide, grey gutters."""
    n, h, w = masks.shape
    rows = -(-n // columns)
    sheet = np.full((rows * (h + pad) + pad, columns * (w + pad) + pad), 64, dtype=np.uint8)
    for k, m in enumerate(masks):
        r, c = divmod(k, columns)
        y, x = pad + r * (h + pad), pad + c * (w + pad)
        sheet[y:y + h, x:x + w] = m.astype(np.uint8) * 255
    return sheet


def write_training_montage(masks: np.ndarray, path: str | os.PathLike, scale: int = 1) -> None:
    """Views down, poses across, for one gait and shape of a training set (V, N, H, W)."""
    v, n = masks.shape[:2]
    poses = np.linspace(0, n - 1, min(n, 10)).round().astype(int)
    sheet = montage(masks[:, poses].reshape(-1, *masks.shape[2:]), len(poses))
    if scale > 1:
        sheet = cv2.resize(sheet, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    atomic_imwrite(path, sheet)
