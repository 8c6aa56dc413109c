"""Backgrounds for composites: an image, or a video whose frames are used in turn, looping."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
from dualgait.render.errors import DualgaitInputError
from dualgait.render.io import quiet_stderr

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")


def fit_to_size(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """Scale ``image`` (h, w, 3) to cover ``width`` x ``height``, then crop the centre."""
    h, w = image.shape[:2]
    scale = max(width / w, height / h)
    nw, nh = max(width, round(w * scale)), max(height, round(h * scale))
    if (nw, nh) != (w, h):
        inter = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
        image = cv2.resize(image, (nw, nh), interpolation=inter)
    x0, y0 = (nw - width) // 2, (nh - height) // 2
    return image[y0:y0 + height, x0:x0 + width]


class Background:
    """Frames (height, width, 3) uint8 RGB of ``path``, read in order; a video loops.

    Read frames with :meth:`next`; an image gives the same frame every time.
    """

    def __init__(self, path: str | os.PathLike, width: int, height: int):
        self.path = Path(path)
        self.width, self.height = width, height
        if not self.path.is_file():
            raise DualgaitInputError(self.path, "background: no such file")
        self._still = None
        self._capture = None
        if self.path.suffix.lower() in IMAGE_SUFFIXES:
            image = cv2.imread(str(self.path), cv2.IMREAD_COLOR)
            if image is None:
                raise DualgaitInputError(self.path, "background: not a readable image")
            self._still = self._fit(image)
        else:
            self._open()
            first = self._read()
            if first is None:
                raise DualgaitInputError(self.path, "background: not a readable image or video")
            self._pending = first

    def _fit(self, bgr: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(fit_to_size(bgr, self.width, self.height)[:, :, ::-1])

    def _open(self) -> None:
        if self._capture is not None:
            self._capture.release()
        with quiet_stderr():  # a damaged file: OpenCV's and FFmpeg's own lines, before ours
            self._capture = cv2.VideoCapture(str(self.path))

    def _read(self) -> np.ndarray | None:
        with quiet_stderr():
            ok, frame = self._capture.read() if self._capture.isOpened() else (False, None)
        return self._fit(frame) if ok and frame is not None else None

    def next(self) -> np.ndarray:
        """The next frame; after a video's last frame, its first again."""
        if self._still is not None:
            return self._still
        if self._pending is not None:
            frame, self._pending = self._pending, None
            return frame
        frame = self._read()
        if frame is None:  # end of the video: loop
            self._open()
            frame = self._read()
            if frame is None:
                raise DualgaitInputError(self.path, "background: video stopped giving frames")
        return frame

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None
