"""Observations: silhouettes from image folders, videos or arrays, checked frame by frame.

For video from a static camera the silhouettes come from OpenCV background
subtraction (MOG2 or KNN), a morphological clean-up and the largest connected
component, the steps of Section VII-A2 of the paper. Every frame is checked;
a frame with no person or a broken silhouette is flagged with the reason and
later bridged by the tracker's prediction alone, never fed to the likelihood.

Pre-cropped, height-normalized silhouettes (OpenGait ``.pkl`` sequences, read
by :mod:`track.opengait`, or image folders whose every silhouette spans the
image's full height, like CASIA-B's 64 x 64) are marked ``precropped``: there
a silhouette touching the top and bottom is the crop, not a person cut off.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import cv2
import numpy as np
from dualgait.render.errors import DualgaitInputError
from dualgait.track.background import open_video, prepass, video_frames
from dualgait.track.opengait import OPENGAIT_FPS, opengait_sequences, read_pkl, sequence_pkl, silhouettes_of

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm")
MIN_AREA_PX = 150  # foreground pixels: less is noise, not a person
MIN_HEIGHT_PX = 32  # a person's silhouette spans at least this many rows (a far walker in a
# large frame is small, so neither bound is a share of the image)
MIN_COMPONENT_SHARE = 0.6  # the person must hold this share of all foreground
ASPECT_RANGE = (1.0, 9.0)  # bounding-box height / width of a walking person, long stride to side-on


@dataclass(frozen=True, eq=False)
class ImageSource:
    """Where each silhouette lies in the source footage: the file, its frames and the offsets.

    ``path`` is a video or a folder of images (``kind`` ``"video"`` or
    ``"images"``) of ``size`` (width, height) pixels as decoded (OpenCV applies
    a video's ``rotation_deg`` metadata); silhouette ``f`` is source frame
    ``frames[f]``, and its pixel (0, 0) is source pixel ``offsets[f]`` (x, y).
    ``boxes`` (F, 4) x0 y0 x1 y1, where known, is the person's box as a people
    tracker followed it (predicted when occluded, the visible part when cut by
    the image edge). ``static_camera``: the footage is known to come from a
    camera that does not move, so the walker's image motion is their own.
    """

    path: str
    kind: str
    size: tuple[int, int]
    frames: np.ndarray  # (F,) int
    offsets: np.ndarray  # (F, 2) pixels
    rotation_deg: int = 0
    boxes: np.ndarray | None = None
    static_camera: bool = False  # a video (its camera checked not to move), or a folder said to be

    def record(self) -> dict:
        """The JSON-able description stored in a result's meta."""
        return {"path": str(Path(self.path).resolve()), "kind": self.kind, "size": list(self.size),
                "rotation_deg": int(self.rotation_deg)}


def video_rotation_deg(path: str | os.PathLike) -> int:
    """The rotation a video's metadata asks for (0, 90, 180, 270; OpenCV applies it when decoding)."""
    capture = cv2.VideoCapture(str(path))
    try:
        return int(round(capture.get(cv2.CAP_PROP_ORIENTATION_META) or 0)) % 360
    finally:
        capture.release()


@dataclass(eq=False)
class Observation:
    """Per-frame silhouettes (F, H, W) and the frames not to trust, with why.

    ``precropped``: each frame is already cropped to the person and scaled to
    the image height (the image position and size of the walker are gone).
    ``origin``: where the silhouettes lie in the source footage, when known.
    """

    masks: np.ndarray
    fps: float
    flags: dict[int, str] = field(default_factory=dict)
    source: str | None = None
    precropped: bool = False
    origin: ImageSource | None = None

    @property
    def valid(self) -> np.ndarray:
        ok = np.ones(len(self.masks), dtype=bool)
        ok[list(self.flags)] = False
        return ok


def largest_component(mask: np.ndarray) -> tuple[np.ndarray, float]:
    """The largest 8-connected component and its share of all foreground pixels."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return np.zeros(mask.shape, dtype=bool), 0.0
    areas = stats[1:, cv2.CC_STAT_AREA]
    k = int(np.argmax(areas)) + 1
    return labels == k, float(areas.max() / areas.sum())


def check_silhouette(mask: np.ndarray, precropped: bool = False) -> str | None:
    """Why a silhouette cannot be used (no person, fragments, wrong shape, cut off), or None.

    A ``precropped`` silhouette spans the image height by construction: it is never "cut off".
    """
    area = int(mask.sum())
    if area < MIN_AREA_PX:
        return "no person (foreground too small)"
    person, share = largest_component(mask)
    if share < MIN_COMPONENT_SHARE:
        return f"broken silhouette (largest part holds {share:.0%} of the foreground)"
    rows, cols = np.flatnonzero(person.any(axis=1)), np.flatnonzero(person.any(axis=0))
    if rows[-1] - rows[0] + 1 < MIN_HEIGHT_PX:
        return f"no person (silhouette {rows[-1] - rows[0] + 1} px tall, under {MIN_HEIGHT_PX})"
    aspect = (rows[-1] - rows[0] + 1) / (cols[-1] - cols[0] + 1)
    if not ASPECT_RANGE[0] <= aspect <= ASPECT_RANGE[1]:
        return f"broken silhouette (height/width {aspect:.2f} is not a walking person)"
    if not precropped and (rows[0] == 0 or rows[-1] == mask.shape[0] - 1):
        return "silhouette cut off at the top or bottom of the image"
    return None


def clean_silhouette(mask: np.ndarray, kernel: int = 3) -> np.ndarray:
    """Morphological opening and closing, then the largest component with its holes filled."""
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kernel, kernel))
    m = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, k)
    m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, k, iterations=2)
    person, _ = largest_component(m)
    if not person.any():
        return person
    filled = person.astype(np.uint8)
    contours, _ = cv2.findContours(filled, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    return filled.astype(bool)


def height_normalized(masks: np.ndarray) -> bool:
    """Whether every non-empty silhouette spans the full image height (a pre-cropped sequence)."""
    rows = masks.any(axis=2)
    full = rows.any(axis=1)
    return bool(full.any() and (rows[full, 0] & rows[full, -1]).all())


def _checked(masks: np.ndarray, fps: float, source: str | None,
             extra: dict[int, str] | None = None, precropped: bool = False) -> Observation:
    flags = dict(extra or {})
    for i, m in enumerate(masks):
        if i not in flags and (why := check_silhouette(m, precropped)) is not None:
            flags[i] = why
    return Observation(masks, fps, dict(sorted(flags.items())), source, precropped)


def from_arrays(masks: Iterable[np.ndarray], fps: float = 30.0, source: str | None = None) -> Observation:
    """Silhouettes given as arrays (any non-zero pixel is foreground)."""
    try:
        stack = np.stack([np.asarray(m) > 0 for m in masks])
    except (TypeError, ValueError) as err:
        raise DualgaitInputError(source, f"silhouettes must be a non-empty (F, H, W) stack ({err})") \
            from None
    if stack.ndim != 3:
        raise DualgaitInputError(source, f"silhouettes must be (F, H, W), not {stack.shape}")
    return _checked(stack, fps, source)


def from_folder(path: str | os.PathLike, fps: float = 30.0, static_camera: bool = False) -> Observation:
    """Silhouette images of a folder, in name order; pixels above 127 are foreground.

    ``static_camera``: the images come from a camera that does not move (a mask folder may come
    from any segmenter, of any footage, so this is the caller's word, or a ``render sequence``
    folder's record of its camera).
    """
    from dualgait.render.sequence import check_sequence
    from dualgait.render.sequence import static_camera as rendered_static

    root = Path(path)
    if root.name == "frames":  # a render sequence folder: finished, one render's frames
        static_camera = rendered_static(check_sequence(root.parent)) or static_camera
    files = sorted(f for f in root.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise DualgaitInputError(root, "folder holds no silhouette images")
    images = [cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in files]
    readable = [im for im in images if im is not None]
    if not readable:
        raise DualgaitInputError(root, "no readable silhouette image in the folder")
    shape = readable[0].shape
    masks, flags = [], {}
    for i, (f, img) in enumerate(zip(files, images)):
        if img is None:
            flags[i] = f"unreadable image {f.name}"
            img = np.zeros(shape, dtype=np.uint8)
        if img.shape != shape:
            raise DualgaitInputError(f, f"image is {img.shape[1]}x{img.shape[0]}, the others "
                                     f"{shape[1]}x{shape[0]}")
        masks.append(img > 127)
    stack = np.stack(masks)
    obs = _checked(stack, fps, str(root), flags, height_normalized(stack))
    if not obs.precropped:
        obs.origin = ImageSource(str(root), "images", (shape[1], shape[0]), np.arange(len(stack)),
                                 np.zeros((len(stack), 2)), static_camera=static_camera)
    return obs


def from_opengait(path: str | os.PathLike, fps: float = OPENGAIT_FPS) -> Observation:
    """An OpenGait ``.pkl`` sequence (pre-cropped), read with :func:`track.opengait.read_pkl`."""
    return _checked(silhouettes_of(read_pkl(path)), fps, str(path), precropped=True)


SUBTRACTOR_THRESHOLDS = {"mog2": 50.0, "knn": 1200.0}  # above OpenCV's 16 / 400: compression noise


def from_video(path: str | os.PathLike, method: str = "mog2", history: int = 200,
               fps: float | None = None, threshold: float | None = None) -> Observation:
    """Silhouettes of a static-camera video by background subtraction (MOG2 or KNN).

    A first pass takes the per-pixel median of (up to 200 evenly spread)
    frames as the background: a walker passes, so every pixel shows the
    background most of the time. The subtractor learns that image, then
    labels each frame without learning further; shadows are dropped and
    :func:`clean_silhouette` applied. ``threshold`` is the subtractor's
    (MOG2 ``varThreshold``, KNN ``dist2Threshold``); the defaults, above
    OpenCV's, ignore the block noise of compressed video. Frames the file announces but cannot
    decode (a truncated video) are flagged as missing. A moving camera is refused
    (:func:`track.background.prepass`). For several people, :func:`track.people.find_people`.
    """
    path = Path(path)
    capture, video_fps, announced, _ = open_video(path)  # no such file, or unreadable: one line
    capture.release()
    prepass(path, fps=fps)  # refuses a moving camera in one line
    rate = fps or video_fps or 30.0
    if method not in SUBTRACTOR_THRESHOLDS:
        raise DualgaitInputError(None, f"method must be mog2 or knn, not {method!r}")
    thr = SUBTRACTOR_THRESHOLDS[method] if threshold is None else threshold
    if method == "mog2":
        sub = cv2.createBackgroundSubtractorMOG2(history=history, varThreshold=thr, detectShadows=True)
    else:
        sub = cv2.createBackgroundSubtractorKNN(history=history, dist2Threshold=thr, detectShadows=True)
    stride = max(1, -(-announced // 200))  # at most 200 frames for the median
    sample = [f for i, f in enumerate(video_frames(path)) if i % stride == 0]
    if not sample:
        raise DualgaitInputError(path, "video has no readable frames")
    background = np.median(np.stack(sample), axis=0).astype(np.uint8)
    for _ in range(min(history, 50)):
        sub.apply(background, learningRate=-1)
    masks = [clean_silhouette(sub.apply(f, learningRate=0) == 255) for f in video_frames(path)]
    flags = {}
    for i in range(len(masks), max(announced, len(masks))):
        masks.append(np.zeros_like(masks[0]))
        flags[i] = "missing (the video is truncated here)"
    obs = _checked(np.stack(masks), float(rate), str(path), flags)
    obs.origin = ImageSource(str(path), "video", masks[0].shape[::-1], np.arange(len(masks)),
                             np.zeros((len(masks), 2)), video_rotation_deg(path), static_camera=True)
    return obs


def sequence_input(path: str | os.PathLike) -> Path:
    """What ``path`` names, resolved to one sequence: a ``render sequence`` folder's ``frames/``,
    an OpenGait sequence folder's ``.pkl``, else ``path`` itself.

    An OpenGait tree of several sequences is refused with how many it holds
    (:func:`track.opengait.opengait_sequences` lists them for a batch).
    """
    path = Path(path)
    if not path.is_dir():
        return path
    if (path / "frames").is_dir():
        return path / "frames"
    if (pkl := sequence_pkl(path)) is not None:
        return pkl
    if not any(f.suffix.lower() in IMAGE_SUFFIXES for f in path.iterdir()):
        seqs = opengait_sequences(path)
        if len(seqs) == 1:
            return seqs[0].path
        if seqs:
            raise DualgaitInputError(path, f"an OpenGait tree of {len(seqs)} sequences: track one "
                                     f"(e.g. {seqs[0].path.parent}) or pass them as a batch")
    return path


def load_observation(path: str | os.PathLike, fps: float | None = None,
                     subtractor: str = "mog2", static_camera: bool = False) -> Observation:
    """Silhouettes by what ``path`` is: a folder of images, a ``render sequence`` folder (its
    ``frames/``), an OpenGait ``.pkl`` or sequence folder (see :func:`sequence_input`), or a video.
    ``static_camera``: a folder's images come from a camera that does not move."""
    path = sequence_input(path)
    if path.is_dir():
        return from_folder(path, fps or 30.0, static_camera)
    if path.suffix.lower() == ".pkl":
        return from_opengait(path, fps or OPENGAIT_FPS)
    if path.suffix.lower() in VIDEO_SUFFIXES:
        return from_video(path, subtractor, fps=fps)
    raise DualgaitInputError(path, "input must be a folder of silhouette images, a rendered sequence, "
                             f"an OpenGait .pkl or a video ({', '.join(VIDEO_SUFFIXES)})")
