"""Static-camera foreground: a background model with shadows, lighting changes and a moving camera.

The video is first read once at a small size: consecutive frames half a
second apart are registered by phase correlation, and a camera that moves
(pans, tilts, is carried) is refused with one clear line before anything
else is done, since background subtraction then returns the scene itself.
The per-pixel median of frames spread over the video seeds OpenCV's MOG2
model (a walker passes, so each pixel shows the background most of the
time), and those frames themselves, with the people passing through them
put back to the seed, then teach it the video's noise and the modes of what
sways (leaves). Each frame is brought to the seed's light
(a gain and offset per channel, so a slow drift of the exposure is no
foreground) and labelled at the working size: MOG2's shadow label (darker,
same chromaticity) is background, and a sudden change of brightness from one
frame to the next or a foreground covering much of the image is a lighting
change: the frame is flagged, not passed on, and the model re-learns quickly.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np
from dualgait.render.errors import DualgaitInputError
from dualgait.render.io import quiet_stderr

_K3 = cv2.getStructuringElement(cv2.MORPH_RECT, (3, 3))


@dataclass(frozen=True)
class BackgroundSettings:
    """How the background is modelled; sizes are in pixels of the working image."""

    max_side: int = 480  # frames are processed at most this large (speed; people stay > 30 px)
    history_s: float = 100.0  # MOG2 history (the learning rate is 1 / frames of it): someone standing
    # still for about a tenth of it becomes background
    var_threshold: float = 25.0  # MOG2 squared Mahalanobis distance for foreground
    shadow_threshold: float = 0.5  # MOG2 tau: a shadow keeps at least this share of the brightness
    median_frames: int = 60  # frames spread over the video for the initial background
    registration_side: int = 256  # frames are registered for camera motion at this width
    registration_gap_s: float = 0.1  # registered frames are this far apart
    max_camera_speed: float = 0.03  # of the image width per second: faster, the camera moves
    moving_share: float = 0.3  # the camera moves if this share of the frame pairs shifted
    lighting_jump: float = 0.08  # |log| change of the mean brightness in one frame: a lighting change
    lighting_foreground: float = 0.25  # foreground share of the image that is not people but light
    relearn_frames: int = 5  # frames of fast learning after a lighting change
    relearn_rate: float = 0.2
    weak_sigmas: float = 5.0  # weak foreground: a colour this many noise sigmas off the background
    weak_floor: float = 16.0  # ... and at least this many levels (block noise of compressed video)
    full_median_frames: int = 25  # at most this many frames at full size for the full-size background ...
    full_median_bytes: float = 2e8  # ... holding at most this much (a 4K video: fewer; their median
    # takes about twice as much again)
    passer_area: float = 0.0006  # of the image (the smallest person found): a sample frame's part
    # this large that is off the seed ...
    passer_aspect: float = 1.2  # ... and upright (its box this much taller than wide) is someone
    # passing, and does not teach the model
    passer_margin_px: int = 2  # ... nor does this margin around it (its blurred edge)


def open_video(path: str | os.PathLike) -> tuple[cv2.VideoCapture, float, int, tuple[int, int]]:
    """A capture, its frame rate (0 if unknown), announced frame count and (width, height)."""
    path = Path(path)
    if not path.is_file():
        raise DualgaitInputError(path, "no such video")
    with quiet_stderr():  # a damaged file: OpenCV's and FFmpeg's own lines, before ours
        capture = cv2.VideoCapture(str(path))
        if not capture.isOpened():
            raise DualgaitInputError(path, "cannot open video (unknown format or corrupted)")
        size = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        return capture, float(capture.get(cv2.CAP_PROP_FPS) or 0.0), \
            int(capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0), size


def video_frames(path: str | os.PathLike) -> Iterator[np.ndarray]:
    """The decodable frames of a video, in order (BGR)."""
    capture = open_video(path)[0]
    try:
        while True:
            with quiet_stderr():
                ok, frame = capture.read()
            if not ok:
                return
            yield frame
    finally:
        capture.release()


def shrink(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``image`` at ``size`` (width, height): an integer pixel-area step, then bilinear.

    OpenCV's area resampling is fast for integer factors only; this keeps its
    anti-aliasing at a fraction of the cost of a fractional area resize.
    """
    h, w = image.shape[:2]
    k = int(min(w / size[0], h / size[1]))
    if k >= 2:
        image = cv2.resize(image, (w // k, h // k), interpolation=cv2.INTER_AREA)
    if image.shape[1::-1] == tuple(size):
        return image
    return cv2.resize(image, tuple(size), interpolation=cv2.INTER_LINEAR)


def working_scale(size: tuple[int, int], max_side: int) -> float:
    """The factor that brings an image of ``size`` (width, height) to at most ``max_side``."""
    return min(1.0, max_side / max(size))


def camera_shifts(grays: list[np.ndarray], gap: int, tiles: int = 3) -> np.ndarray:
    """Translation (pixels) of each frame against the one ``gap`` frames before.

    Each of ``tiles`` x ``tiles`` tiles is registered by phase correlation and
    the median taken: a moving camera shifts every tile, people only a few.
    """
    if len(grays) <= gap:
        return np.zeros((0, 2))
    h, w = grays[0].shape
    th, tw = h // tiles, w // tiles
    window = cv2.createHanningWindow((tw, th), cv2.CV_32F)
    cells = [(r * th, c * tw) for r in range(tiles) for c in range(tiles)]
    out = np.empty((len(grays) - gap, 2))
    for k, i in enumerate(range(gap, len(grays))):
        a, b = grays[i - gap], grays[i]
        out[k] = np.median([cv2.phaseCorrelate(a[y:y + th, x:x + tw], b[y:y + th, x:x + tw], window)[0]
                            for y, x in cells], axis=0)
    return out


def check_static_camera(shifts: np.ndarray, width: int, fps: float, gap: int,
                        settings: BackgroundSettings, source: str | os.PathLike | None) -> None:
    """Refuse, in one line, a video whose background moves between frames."""
    if len(shifts) == 0:
        return
    speed = np.hypot(shifts[:, 0], shifts[:, 1]) / width / (gap / fps)
    moving = speed > settings.max_camera_speed
    if moving.mean() > settings.moving_share:
        speed = float(np.median(speed[moving])) * 100
        raise DualgaitInputError(source, f"the camera moves (the background shifts {speed:.0f} % of "
                                 f"the image width per second in {moving.mean():.0%} of the video): "
                                 "the video path needs a static camera; pass a folder of masks made "
                                 "by any segmenter instead")


@dataclass
class Prepass:
    """What one quick read of the video gives: frame count, rate, size, seed background."""

    n_frames: int
    fps: float
    size: tuple[int, int]  # full (width, height)
    scale: float
    background: np.ndarray  # working-size BGR median
    samples: list[np.ndarray]  # the working-size frames it is the median of
    full_background: np.ndarray | None = None  # full-size BGR median (None: not asked for, the
    # working size is the full size, or frames too large for three of them in full_median_bytes)


def prepass(path: str | os.PathLike, settings: BackgroundSettings = BackgroundSettings(),
            fps: float | None = None, full_size: bool = True) -> Prepass:
    """Read the video once: refuse a moving camera, and take the median background (at the
    working size, and with ``full_size`` at full size from fewer frames when the working size is
    smaller)."""
    capture, rate, announced, size = open_video(path)
    capture.release()
    rate = fps or rate or 30.0
    scale = working_scale(size, settings.max_side)
    work = (max(1, round(size[0] * scale)), max(1, round(size[1] * scale)))
    reg_scale = settings.registration_side / size[0]
    reg = (settings.registration_side, max(1, round(size[1] * reg_scale)))
    stride = max(1, -(-announced // settings.median_frames))
    n_full = int(min(settings.full_median_frames, settings.full_median_bytes // (3 * size[0] * size[1])))
    full_stride = stride * max(1, -(-settings.median_frames // max(n_full, 1)))
    grays, sample, at, full, full_at, n = [], [], [], [], [], 0
    for n, frame in enumerate(video_frames(path), start=1):
        small = shrink(frame, reg)
        grays.append(cv2.cvtColor(small, cv2.COLOR_BGR2GRAY).astype(np.float32))
        if (n - 1) % stride == 0:
            sample.append(shrink(frame, work))
            at.append(n - 1)
        if full_size and scale < 1 and n_full >= 3 and (n - 1) % full_stride == 0:
            full.append(frame)
            full_at.append(n - 1)
            if len(full) > n_full:  # more frames than announced: keep every other one, twice as sparse
                full, full_at, full_stride = full[::2], full_at[::2], 2 * full_stride
    if not sample:
        raise DualgaitInputError(path, "video has no readable frames")
    gap = max(1, round(settings.registration_gap_s * rate))
    check_static_camera(camera_shifts(grays, gap), reg[0], rate, gap, settings, path)
    # the background is seeded under the light of the first frames: up to the first sudden change
    light = np.log(np.array([g.mean() + 1.0 for g in grays]))
    jumps = np.flatnonzero(np.abs(np.diff(light)) > settings.lighting_jump)
    def first_light(frames: list[np.ndarray], where: list[int]) -> list[np.ndarray]:
        first = [im for im, i in zip(frames, where) if not len(jumps) or i <= jumps[0]]
        return first if len(first) >= 3 else frames

    seeds = first_light(sample, at)
    background = np.median(np.stack(seeds), axis=0).astype(np.uint8)
    full_background = full_median(first_light(full, full_at)) if full else None
    return Prepass(max(n, announced), float(rate), size, scale, background, seeds, full_background)


def full_median(frames: list[np.ndarray]) -> np.ndarray:
    """The per-pixel median (the lower one of an even count) of equal-sized uint8 frames, in their
    dtype (a float median of a video's frames at full size would take gigabytes)."""
    k = (len(frames) - 1) // 2
    return np.partition(np.stack(frames), k, axis=0)[k]


def channel_quartiles(image: np.ndarray, step: int = 4) -> np.ndarray:
    """(3, C) first quartile, median and third quartile of each channel, on every ``step``-th pixel."""
    per_channel = image.reshape(image.shape[0], image.shape[1], -1)[::step, ::step]
    return np.percentile(per_channel.reshape(-1, per_channel.shape[2]), (25, 50, 75), axis=0)


def relit(image: np.ndarray, quartiles: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``image`` under another light: per channel ``gain * image + offset`` that takes its
    quartiles (:func:`channel_quartiles`) to the ``target`` quartiles, so that a global change of
    light, a cloud or the camera's exposure, is no difference, while the few pixels of people do
    not move it. Float32."""
    spread = quartiles[2] - quartiles[0]
    gain = np.where(spread > 1.0, (target[2] - target[0]) / np.maximum(spread, 1.0), 1.0)
    matrix = np.column_stack([np.diag(gain), target[1] - gain * quartiles[1]])
    out = cv2.transform(image.reshape(image.shape[0], image.shape[1], -1).astype(np.float32), matrix)
    return out.reshape(image.shape)


def channel_max(image: np.ndarray) -> np.ndarray:
    """Each pixel's largest channel of an (H, W, C) image (an (H, W) one as it is): what
    ``image.max(axis=2)`` gives, 15 x faster as the channels' elementwise maximum (numpy reduces
    a short last axis slowly)."""
    return image if image.ndim == 2 else functools.reduce(np.maximum, np.moveaxis(image, 2, 0))


def channel_min(image: np.ndarray) -> np.ndarray:
    """Each pixel's smallest channel, as :func:`channel_max`."""
    return image if image.ndim == 2 else functools.reduce(np.minimum, np.moveaxis(image, 2, 0))


def noise_threshold(diff: np.ndarray, sigmas: float, floor: float) -> float:
    """The colour difference (levels) above which a pixel is foreground: ``sigmas`` times the
    noise of ``diff``, a frame's difference from the background where most pixels are background
    (its median, as a normal's sigma), or ``floor``, whichever is more."""
    noise = 1.4826 * float(np.median(diff))
    return max(floor, sigmas * noise)


class BackgroundModel:
    """MOG2 seeded with a background image; :meth:`apply` gives foreground and a lighting flag.

    ``samples`` (the frames the seed is the median of) then teach MOG2 the video's own noise and
    the modes of what sways, instead of the seed's single colour with the least variance, under
    which the first frames' noise alone is foreground everywhere; but not the people who pass
    through them (:meth:`_without_passers`): in a short clip a walker covers the pixels of their
    path in many of the samples, and MOG2 would take their clothes for a mode of the background
    there (a walker's legs lost where they crossed a lawn slowly). Every frame is brought to the
    seed's light first (:func:`relit`), and a lighting change is a sudden one, frame to frame: a
    slow drift of the exposure over a clip is neither foreground nor a change that re-learns the
    people in view into the background.
    """

    def __init__(self, background: np.ndarray, fps: float,
                 settings: BackgroundSettings = BackgroundSettings(), samples: list[np.ndarray] = ()):
        self.settings = settings
        history = max(50, round(settings.history_s * fps))
        self.subtractor_ = cv2.createBackgroundSubtractorMOG2(
            history=history, varThreshold=settings.var_threshold, detectShadows=True)
        self.reference_ = background.astype(np.float32)  # for weak(), under the frame's light
        self.seed_ = np.clip(background, 0, 255).astype(np.uint8)
        self.reference_quartiles_ = channel_quartiles(self.reference_)
        self.subtractor_.setShadowThreshold(settings.shadow_threshold)
        for _ in range(30):
            self.subtractor_.apply(background, learningRate=-1)
        for image in samples:
            self.subtractor_.apply(self._without_passers(self._level(image)), learningRate=-1)
        self.brightness_: float | None = None  # of the frames so far, smoothed (None before the first)
        self.relearn_left_ = 0

    def _level(self, frame: np.ndarray, quartiles: np.ndarray | None = None) -> np.ndarray:
        """``frame`` (of ``quartiles``, computed if not given) under the seed's light, as MOG2 sees it."""
        q = channel_quartiles(frame) if quartiles is None else quartiles
        level = relit(frame, q, self.reference_quartiles_)
        return np.clip(level, 0, 255).astype(np.uint8)

    def _without_passers(self, level: np.ndarray) -> np.ndarray:
        """A sample frame under the seed's light with its person-sized parts off the seed
        (:meth:`weak`'s test; parts of at least ``passer_area`` of the image, upright by
        ``passer_aspect``, and a margin of ``passer_margin_px``) put back to the seed: what passes
        is not taught; the noise, and what sways in small or wide parts, are."""
        s = self.settings
        off = self.weak(level, self.reference_quartiles_).astype(np.uint8)
        _, parts, stats, _ = cv2.connectedComponentsWithStats(off, connectivity=8)
        stats = stats[1:]
        upright = stats[:, cv2.CC_STAT_HEIGHT] >= s.passer_aspect * stats[:, cv2.CC_STAT_WIDTH]
        large = np.flatnonzero((stats[:, cv2.CC_STAT_AREA] >= s.passer_area * off.size) & upright) + 1
        if not len(large):
            return level
        k = 2 * s.passer_margin_px + 1
        passer = cv2.dilate(np.isin(parts, large).astype(np.uint8),
                            cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))).astype(bool)
        out = level.copy()
        out[passer] = self.seed_[passer]
        return out

    def weak(self, frame: np.ndarray, quartiles: np.ndarray | None = None) -> np.ndarray:
        """Weak foreground of a working-size frame, to grow people from their foreground by
        (:func:`track.people.candidates`): shadows and clothing the colour of the scene pass.

        A pixel is weak foreground where a colour channel is off the background (the seed
        image under the frame's light: per channel a gain and offset fitted to the frame's
        quartiles, robust to the people in it; a model that re-learns would hold the ghosts of
        people who just passed) by ``weak_sigmas`` times
        the frame's noise (from the median difference: most pixels are background) or by
        ``weak_floor`` levels, whichever is more, and not only in a thin line (the ringing of
        compression around a sharp edge).
        """
        s = self.settings
        q = channel_quartiles(frame) if quartiles is None else quartiles
        lit = relit(self.reference_, self.reference_quartiles_, q)
        diff = channel_max(cv2.absdiff(frame.astype(np.float32), lit))
        weak = (diff > noise_threshold(diff[::4, ::4], s.weak_sigmas, s.weak_floor)).astype(np.uint8)
        return cv2.morphologyEx(weak, cv2.MORPH_OPEN, _K3).astype(bool)

    def apply(self, frame: np.ndarray, quartiles: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """Foreground (shadows removed) of a working-size frame, and whether the light changed.
        ``quartiles``: the frame's :func:`channel_quartiles`, computed if not given (a caller that
        also asks for :meth:`weak` computes them once for both)."""
        s = self.settings
        brightness = float(frame[::4, ::4].mean()) + 1.0
        first = self.brightness_ is None
        jump = not first and abs(np.log(brightness / self.brightness_)) > s.lighting_jump
        self.brightness_ = brightness if first else 0.7 * self.brightness_ + 0.3 * brightness
        rate = s.relearn_rate if (self.relearn_left_ > 0 or jump) else -1
        labels = self.subtractor_.apply(self._level(frame, quartiles), learningRate=rate)
        foreground = labels == 255
        lit = jump or foreground.mean() > s.lighting_foreground
        if lit:
            self.relearn_left_ = s.relearn_frames
        elif self.relearn_left_ > 0:
            self.relearn_left_ -= 1
            lit = True
        return foreground, lit
