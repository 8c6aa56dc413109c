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


def write_footage_sheet(folder: str | os.PathLike, truth: dict, path: str | os.PathLike,
                        n_frames: int = 4, width: int = 320) -> None:
    """Frames of a composite (``folder/video.mp4``) over the subject's visible mask, boxed.

    Columns are ``n_frames`` frames spread over those where the subject is in
    the image; the top row is the composite with every person's visible box
    (the subject's green, distractors' orange), the bottom row the true mask.
    """
    from pathlib import Path

    folder = Path(folder)
    seen = np.flatnonzero(truth["people_visible"][0] > 0)
    if seen.size == 0:
        seen = np.arange(truth["people_visible"].shape[1])
    picks = seen[np.linspace(0, seen.size - 1, min(n_frames, seen.size)).round().astype(int)]
    cap = cv2.VideoCapture(str(folder / "video.mp4"))
    frames, k = {}, 0
    while len(frames) < len(set(picks.tolist())):
        ok, frame = cap.read()
        if not ok:
            break
        if k in picks:
            frames[k] = frame
        k += 1
    cap.release()
    tiles = []
    for f in picks:
        if f not in frames:
            continue
        image = frames[f].copy()
        for p, box in enumerate(truth["people_box"][:, f]):
            if np.isfinite(box).all():
                colour = (60, 200, 60) if p == 0 else (0, 140, 255)
                cv2.rectangle(image, (int(box[0]), int(box[1])), (int(box[2]) - 1, int(box[3]) - 1),
                              colour, 2)
        mask = cv2.imread(str(folder / "masks" / f"{f:05d}.png"))
        cv2.putText(image, f"{f}", (6, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2)
        tile = np.concatenate([image, mask], axis=0)
        scale = width / tile.shape[1]
        tiles.append(cv2.resize(tile, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA))
    if tiles:
        atomic_imwrite(path, np.concatenate(tiles, axis=1))
