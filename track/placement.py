"""Placement without calibration: where the person is in the footage, and a camera that puts the
estimate there.

An uncalibrated result knows, per frame, the person's box, hip point and
pixel height in the source image (:func:`image_measures`). :func:`fit_camera`
fits one static perspective camera to them (a focal length assumed from the
image size or given; the principal point at the image centre; no roll or
yaw): its height above the ground and its pitch are the least-squares fit of
each measured hip, put at the depth its pixel height implies, onto the
estimate's hip height, with a prior on the camera height and, where the
user gives the camera's elevation or the people in the scene measure it
(:mod:`track.horizon`), on the pitch. Several people share one camera and one
ground plane.
:func:`place` then walks the estimate on that ground: the hip on its image
point at the (smoothed) depth, the heading the one at which the camera sees
the estimated view angle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from dualgait.render.silhouette import silhouette_box, silhouette_extent
from dualgait.track.observe import ImageSource
from dualgait.track.result import ANKLE_HEIGHT_M, TrackResult, to_world
from scipy.ndimage import gaussian_filter1d


@dataclass(frozen=True)
class PlacementSettings:
    """The assumptions behind a fitted camera, and how firmly they hold."""

    focal_per_long_side: float = 0.72  # a phone's main camera (26 mm equivalent): 69 deg on the long side
    camera_height_m: float = 1.5  # prior: a camera held or mounted at eye height ...
    camera_height_sd_m: float = 0.5  # ... within this
    hip_sd_m: float = 0.05  # how well one frame's hip height fits
    pitch_range_deg: tuple[float, float] = (-30.0, 80.0)  # searched, 0.25 deg apart
    horizon_sd_deg: float = 3.0  # a pitch prior holds at least this loosely
    depth_smoothing_s: float = 0.5  # a walker's depth changes smoothly
    end_fit_s: float = 0.5  # before the first and after the last measured frame the walker keeps the
    # velocity of this long a stretch of measured frames ...
    box_inset: float = 0.25  # ... but keeps this share of the box width inside a people tracker's box


def image_measures(masks: np.ndarray, valid: np.ndarray, origin: ImageSource,
                   hip_ratio: float) -> dict[str, np.ndarray]:
    """Per frame in source pixels: the box (x0, y0, x1, y1), the hip point (the tracker's crop centre:
    the centroid column, ``hip_ratio`` of the box above its bottom) and the box height of the
    silhouette; NaN where the frame is not used, but for the box the people tracker's where known."""
    n = len(masks)
    box, hip, height = np.full((n, 4), np.nan), np.full((n, 2), np.nan), np.full(n, np.nan)
    for i in np.flatnonzero(valid):
        spans = silhouette_box(masks[i])
        if spans is None:
            continue
        top, bottom, left, right = spans
        box[i] = [left, top, right, bottom]
        hip[i], height[i] = silhouette_extent(masks[i], hip_ratio, spans)
    offset = np.asarray(origin.offsets, float)
    box += np.tile(offset, 2)
    if origin.boxes is not None:
        box[np.isnan(height)] = origin.boxes[np.isnan(height)]
    return {"image_frames": np.asarray(origin.frames, np.int64), "image_offset": offset,
            "image_box": box, "image_hip": hip + offset, "image_height": height}


def hip_height_m(result: TrackResult) -> float:
    """The estimate's hip above the floor where it walks in place (as ``estimated.bvh`` has it)."""
    return float(ANKLE_HEIGHT_M - np.min(result.joints[..., 1]))


def default_focal(size: tuple[int, int], settings: PlacementSettings = PlacementSettings()) -> float:
    """The assumed focal length (pixels) of an image ``size`` (width, height)."""
    return settings.focal_per_long_side * max(size)


def check_focal(focal: float | None) -> None:
    """Raise ``ValueError`` unless ``focal`` is None (assumed) or a positive number of pixels."""
    if focal is not None and not (np.isfinite(focal) and focal > 0):
        raise ValueError(f"focal must be a positive number of pixels, not {focal!r}")


def pitched_rotation(pitch: float) -> np.ndarray:
    """World to camera (OpenCV axes) for a camera looking along +Z, tilted down by ``pitch`` rad."""
    c, s = np.cos(pitch), np.sin(pitch)
    return np.array([[-1.0, 0.0, 0.0], [0.0, -c, -s], [0.0, -s, c]])


@dataclass(frozen=True)
class FittedCamera:
    """One static camera: K, R, t (OpenCV, world to camera, Y up, metres), and how it was found."""

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    size: tuple[int, int]
    focal_given: bool
    camera_height_m: float
    pitch_deg: float

    @property
    def centre(self) -> np.ndarray:
        return -self.R.T @ self.t

    def record(self) -> dict:
        return {"model": "perspective", "focal_px": round(float(self.K[0, 0]), 3),
                "focal": "given" if self.focal_given else "assumed",
                "camera_height_m": round(self.camera_height_m, 4), "pitch_deg": round(self.pitch_deg, 3),
                "size": list(self.size)}


def _depths(result: TrackResult, focal: float, hip_ratio: float) -> np.ndarray:
    """Per frame the depth (m) at which the estimate's box is as tall as the measured one."""
    return focal * hip_height_m(result) / hip_ratio / result.image["image_height"]


def fit_camera(results: Sequence[TrackResult], size: tuple[int, int], focal: float | None = None,
               pitch_prior: tuple[float, float] | None = None,
               settings: PlacementSettings = PlacementSettings()) -> FittedCamera:
    """The static camera that stands every result's estimate on its person (see the module docstring).

    ``pitch_prior`` (deg, its spread in deg) is the camera's elevation where known: the user's
    word (spread 0) or as the people in the scene measure it at this focal length (its jackknife);
    it holds never more firmly than ``horizon_sd_deg``.
    """
    check_focal(focal)
    f = default_focal(size, settings) if focal is None else float(focal)
    cx, cy = size[0] / 2.0, size[1] / 2.0
    hips, z_all, y_all = [], [], []
    for r in results:
        z = _depths(r, f, float(r.meta["hip_ratio"]))
        ok = np.isfinite(z)
        z_all.append(z[ok])
        y_all.append((r.image["image_hip"][ok, 1] - cy) * z[ok] / f)
        hips.append(np.full(ok.sum(), hip_height_m(r)))
    z, yc, hip = (np.concatenate(a) for a in (z_all, y_all, hips))
    if not len(z):
        raise ValueError("no frame with a measured person to fit a camera to")
    pitch = np.radians(np.arange(*settings.pitch_range_deg, 0.25))
    # camera height above the hip = cos(pitch) Yc + sin(pitch) Zc for each frame's hip
    q = hip[None] + np.cos(pitch)[:, None] * yc[None] + np.sin(pitch)[:, None] * z[None]
    wq, wh = 1.0 / settings.hip_sd_m ** 2, 1.0 / settings.camera_height_sd_m ** 2
    height = (wq * q.sum(axis=1) + wh * settings.camera_height_m) / (wq * len(z) + wh)
    cost = wq * ((q - height[:, None]) ** 2).sum(axis=1) + wh * (height - settings.camera_height_m) ** 2
    if pitch_prior is not None:
        sd = np.radians(np.hypot(settings.horizon_sd_deg, pitch_prior[1]))
        cost = cost + ((pitch - np.radians(pitch_prior[0])) / sd) ** 2
    best = int(np.argmin(cost))
    R = pitched_rotation(pitch[best])
    centre = np.array([0.0, height[best], 0.0])
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    return FittedCamera(K, R, -R @ centre, (int(size[0]), int(size[1])), focal is not None,
                        float(height[best]), float(np.degrees(pitch[best])))


def _filled(values: np.ndarray, end_frames: int | None = None) -> np.ndarray:
    """NaN gaps of a per-frame series linearly bridged; the ends held, or with ``end_frames``
    continued along the line through that many measured frames at each end."""
    ok = np.flatnonzero(np.isfinite(values))
    idx = np.arange(len(values))
    if not len(ok):
        return values
    out = np.interp(idx, ok, values[ok])
    if end_frames is not None and len(ok) >= 2:
        k = max(2, end_frames)
        for near, outside in ((ok[:k], idx < ok[0]), (ok[-k:], idx > ok[-1])):
            slope, icpt = np.polyfit(near, values[near], 1)
            out[outside] = slope * idx[outside] + icpt
    return out


def _onto_boxes(hip: np.ndarray, boxes: np.ndarray, camera: FittedCamera, inset: float) -> np.ndarray:
    """Bridged hips (n, 3) moved sideways (along the camera's x axis, world -X: depth and image row
    unchanged) into the columns of the people tracker's box of their frame (n, 4; NaN where none),
    ``inset`` of its width from its sides: a person cut by the image edge keeps to what is seen."""
    cam = hip @ camera.R.T + camera.t
    u = cam[:, 0] / cam[:, 2] * camera.K[0, 0] + camera.K[0, 2]
    known = np.isfinite(boxes).all(axis=1)
    shift = np.zeros(len(hip))
    margin = inset * (boxes[known, 2] - boxes[known, 0])
    shift[known] = np.clip(u[known], boxes[known, 0] + margin, boxes[known, 2] - margin) - u[known]
    out = hip.copy()
    out[:, 0] -= shift * cam[:, 2] / camera.K[0, 0]  # camera x is world -X
    return out


def place(result: TrackResult, camera: FittedCamera,
          settings: PlacementSettings = PlacementSettings()) -> None:
    """Set ``result.placement``: the estimate walking on the ground where the camera sees its person."""
    f, (cx, cy) = camera.K[0, 0], camera.K[:2, 2]
    z = _depths(result, f, float(result.meta["hip_ratio"]))
    sigma = max(settings.depth_smoothing_s * result.fps, 1.0)
    measured = np.isfinite(z)
    z = gaussian_filter1d(_filled(z), sigma, mode="nearest")
    u, v = (result.image["image_hip"][:, k] for k in (0, 1))
    cam = np.column_stack([(u - cx) * z / f, (v - cy) * z / f, z])
    world = camera.centre + cam @ camera.R  # R^T p for each row; NaN where not measured
    world[~measured] = np.nan
    end = round(settings.end_fit_s * result.fps)
    hip = np.column_stack([_filled(world[:, 0], end), np.full(len(z), hip_height_m(result)),
                           _filled(world[:, 2], end)])
    hip[~measured] = _onto_boxes(hip[~measured], result.image["image_box"][~measured], camera,
                                 settings.box_inset)
    eye = camera.centre
    heading = np.unwrap(np.arctan2(eye[0] - hip[:, 0], eye[2] - hip[:, 2]) - np.radians(result.view_deg))
    result.placement = {"fit_K": camera.K, "fit_R": camera.R, "fit_t": camera.t, "fit_hip3d": hip,
                        "fit_heading": heading,
                        "fit_joints_world": to_world(result.joints, hip, heading)}
    result.meta["placement"] = camera.record()


def place_results(results: Sequence[TrackResult], focal: float | None = None,
                  pitch_prior: tuple[float, float] | None = None,
                  settings: PlacementSettings = PlacementSettings()) -> FittedCamera | None:
    """One camera for the results of one footage (those with image measures), each placed by it;
    None when none has them."""
    measured = [r for r in results if r.image is not None and np.isfinite(r.image["image_height"]).any()]
    if not measured:
        return None
    size = tuple(int(v) for v in measured[0].meta["source"]["size"])
    camera = fit_camera(measured, size, focal, pitch_prior, settings)
    for r in measured:
        place(r, camera, settings)
    return camera
