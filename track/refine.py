"""A person's silhouette at the video's own resolution, from the working-size foreground.

An extension of the paper (issue 13). People are found and followed on a
working-size copy of every frame (:class:`track.background.BackgroundSettings`,
``max_side``): a phone video's 1280 rows become 480, and a walker 110 pixels
tall becomes a blob of 41 rows whose legs the morphology of the working mask
merges. The tracker needs the legs. So each person-sized candidate is cut out
again at full size: the colour difference against a full-size background (the
median of frames spread over the video, brought to the frame's light as the
working model is), thresholded by the frame's own noise, within a band of a
working pixel or two around the working mask (what MOG2 decided stays
decided: a parked car, a shadow, the next person), with the pixels that are
the background only darker (a cast shadow: same chromaticity, less light)
left out at the feet and around the person (within it, dark grey clothes look
the same). Where that finds much less than the working mask (clothes the
colour of the scene), the working mask, scaled up, is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from dualgait.track.background import channel_max, channel_min, noise_threshold, relit
from dualgait.track.checks import check_integers, check_positive, check_share

_K3 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))


@dataclass(frozen=True)
class RefineSettings:
    """How a working-size silhouette is cut out again at full size."""

    band_px: float = 1.5
    """The full-size silhouette may reach this far (working pixels) beyond the working mask:
    its boundary is known to about a working pixel."""
    sigmas: float = 5.0
    """Foreground: a colour channel this many noise sigmas off the full-size background ..."""
    floor: float = 16.0
    """... and at least this many levels (the block noise of compressed video)."""
    shadow_range: tuple[float, float] = (0.5, 0.92)
    """A pixel whose every channel keeps this share of the background's brightness ..."""
    shadow_chroma: float = 0.08
    """... with channel ratios this close to each other is a cast shadow (MOG2's test) ..."""
    shadow_rows: float = 0.12
    """... in the working mask's lowest rows of this share or outside it: above the feet, a pixel
    like that within the person is dark grey clothing (as :attr:`PeopleSettings.grow_feet`)."""
    min_share: float = 0.6
    """A cut-out with less than this share of the scaled-up working mask's area is not trusted:
    the scaled-up working mask is kept."""
    noise_step: int = 8
    """The frame's noise is measured on every this-many-th pixel each way."""

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first setting out of range."""
        check_positive(self, "band_px", "sigmas", "floor", "shadow_chroma", "shadow_rows")
        lo, hi = self.shadow_range
        if not 0 < lo < hi < 1:
            raise ValueError(f"shadow_range must be 0 < low < high < 1, not {self.shadow_range!r}")
        check_share(self, "min_share")
        check_integers(self, 1, "noise_step")


class FullSizeCutter:
    """Cuts each candidate of one frame out at full size (:func:`cut_out`), against ``background``
    (full-size BGR, under the light of ``reference_quartiles``); :meth:`frame` sets the frame."""

    def __init__(self, background: np.ndarray, reference_quartiles: np.ndarray, scale: float,
                 settings: RefineSettings = RefineSettings()):
        settings.validate()
        self.background = background.astype(np.float32)
        self.reference_quartiles = reference_quartiles
        self.scale = scale
        self.settings = settings
        self._frame = self._quartiles = None
        self._threshold = settings.floor

    def frame(self, frame: np.ndarray, quartiles: np.ndarray) -> None:
        """The full-size frame to cut from and its working copy's :func:`channel_quartiles`: its
        light is brought to the background's, its noise measured."""
        s = self.settings
        self._frame = frame
        self._quartiles = quartiles
        k = s.noise_step
        diff = channel_max(np.abs(relit(frame[::k, ::k], quartiles, self.reference_quartiles)
                                  - self.background[::k, ::k]))
        self._threshold = noise_threshold(diff, s.sigmas, s.floor)

    def cut(self, box: np.ndarray, guide: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The full-size box (x, y, w, h) and mask crop of a candidate whose working-size box is
        ``box`` and mask crop ``guide`` (:func:`cut_out`)."""
        return cut_out(self._frame, self._quartiles, self.reference_quartiles, self.background,
                       box, guide, self.scale, self._threshold, self.settings)


def shadow_like(pixels: np.ndarray, background: np.ndarray, settings: RefineSettings) -> np.ndarray:
    """Where ``pixels`` (H, W, 3 float, the background's light) are ``background`` only darker:
    every channel keeps a share in ``shadow_range`` of its brightness, all about the same share."""
    ratio = pixels / np.maximum(background, 1.0)
    lo, hi = settings.shadow_range
    least, most = channel_min(ratio), channel_max(ratio)
    return (least >= lo) & (most <= hi) & (most - least <= settings.shadow_chroma)


def cut_out(frame: np.ndarray, quartiles: np.ndarray, reference_quartiles: np.ndarray,
            background: np.ndarray, box: np.ndarray, guide: np.ndarray, scale: float,
            threshold: float, settings: RefineSettings = RefineSettings()
            ) -> tuple[np.ndarray, np.ndarray]:
    """A candidate cut out of the full-size ``frame``: its full-size box (x, y, w, h) and mask.

    ``box`` and ``guide`` are the candidate's working-size box and mask crop, ``scale`` the
    working size over the full size, ``threshold`` the colour difference (levels) that is
    foreground. The mask is the foreground within ``band_px`` working pixels of the scaled-up
    guide, not shadow-like (:func:`shadow_like`) in the guide's lowest ``shadow_rows`` or outside
    it, closed, its holes filled, its parts touching the guide kept; the guide scaled up where
    that keeps less than ``min_share`` of it.
    """
    h_full, w_full = frame.shape[:2]
    x0, y0 = round(box[0] / scale), round(box[1] / scale)
    w, h = max(1, round(box[2] / scale)), max(1, round(box[3] / scale))
    band = int(np.ceil(settings.band_px / scale))
    rx0, ry0 = max(0, x0 - band), max(0, y0 - band)
    rx1, ry1 = min(w_full, x0 + w + band), min(h_full, y0 + h + band)
    up = cv2.resize(guide.astype(np.uint8) * 255, (w, h), interpolation=cv2.INTER_LINEAR) > 127
    scaled = np.zeros((ry1 - ry0, rx1 - rx0), np.uint8)  # the guide at full size, cropped to the image
    gx0, gy0 = max(x0, 0), max(y0, 0)
    gx1, gy1 = min(x0 + w, w_full), min(y0 + h, h_full)
    scaled[gy0 - ry0:gy1 - ry0, gx0 - rx0:gx1 - rx0] = up[gy0 - y0:gy1 - y0, gx0 - x0:gx1 - x0]
    allowed = cv2.dilate(scaled, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * band + 1,) * 2))
    pixels = relit(frame[ry0:ry1, rx0:rx1], quartiles, reference_quartiles)
    under = background[ry0:ry1, rx0:rx1]
    feet = np.zeros(len(scaled), bool)  # a cast shadow lies at the feet; above them, shadow-like
    feet[max(0, int(y0 + (1 - settings.shadow_rows) * h) - ry0):] = True  # is dark grey clothing
    shadow = shadow_like(pixels, under, settings) & (feet[:, None] | ~scaled.astype(bool))
    fg = (channel_max(np.abs(pixels - under)) > threshold) & allowed.astype(bool) & ~shadow
    fg = cv2.morphologyEx(fg.astype(np.uint8), cv2.MORPH_CLOSE, _K3)
    fg = _filled(fg)
    n, parts = cv2.connectedComponents(fg, connectivity=8)
    touching = np.unique(parts[scaled.astype(bool) & (parts > 0)])
    body = np.isin(parts, touching) if n > 1 and len(touching) else np.zeros_like(fg, bool)
    if body.sum() < settings.min_share * scaled.sum():
        body = scaled.astype(bool)
    ys, xs = np.flatnonzero(body.any(axis=1)), np.flatnonzero(body.any(axis=0))
    if not len(ys):  # nothing found, and an empty guide to fall back on
        return np.array([gx0, gy0, gx1 - gx0, gy1 - gy0], float), np.zeros((gy1 - gy0, gx1 - gx0), bool)
    crop = body[ys[0]:ys[-1] + 1, xs[0]:xs[-1] + 1]
    return np.array([rx0 + xs[0], ry0 + ys[0], crop.shape[1], crop.shape[0]], float), crop


def _filled(mask: np.ndarray) -> np.ndarray:
    """``mask`` (uint8 0/1) with the holes that do not reach its border filled."""
    padded = np.pad(mask, 1)
    flood = padded.copy()
    cv2.floodFill(flood, None, (0, 0), 1)
    return (padded | (1 - flood))[1:-1, 1:-1].astype(np.uint8)
