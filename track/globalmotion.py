"""Global motion (Section VII-A4) and the crop of each frame's appearance.

With a calibrated camera a particle filter localizes the hip in 3-D: a
walker moving at constant speed and turning rate on the ground, with random
walks in hip height. Hypotheses are projected through the camera and
compared with the hip and the feet measured on the silhouette's upper body
and its lowest rows. The heading follows from the hip trajectory. The crop
then follows the projected hip and the subject's height at the hip's depth,
as in training. Without calibration the crop uses the silhouette's own
extent (:func:`render.silhouette.silhouette_extent`), its head and feet rows
steadied over the walk where one frame's stray from the frames around it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dualgait.render.camera import body_view_deg
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.local import HEADING_SMOOTHING_S
from dualgait.render.silhouette import column_centroid, silhouette_box, silhouette_extent
from dualgait.track.circular import circular_std, normalized, systematic_resample
from dualgait.track.settings import HipFilterSettings
from scipy.ndimage import gaussian_filter1d, median_filter
from scipy.stats import theilslopes


@dataclass(frozen=True, eq=False)
class CameraTrack:
    """Per-frame pinhole cameras (OpenCV convention, world to camera), world Y up, metres."""

    K: np.ndarray  # (F, 3, 3)
    R: np.ndarray  # (F, 3, 3)
    t: np.ndarray  # (F, 3)
    image_size: np.ndarray  # (width, height)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (F, n, 2) and depths (F, n) of per-frame world points (F, n, 3)."""
        cam = np.einsum("fij,fnj->fni", self.R, points) + self.t[:, None]
        z = cam[..., 2]
        f = self.K[:, [0, 1], [0, 1]][:, None]  # the focal lengths (fx, fy)
        return cam[..., :2] / z[..., None] * f + self.K[:, None, :2, 2], z

    def as_arrays(self) -> dict[str, np.ndarray]:
        return {"K": self.K, "R": self.R, "t": self.t, "image_size": self.image_size}

    def for_frames(self, n: int) -> "CameraTrack":
        if len(self.K) == 1:
            return CameraTrack(*(np.repeat(a, n, axis=0) for a in (self.K, self.R, self.t)),
                               self.image_size)
        return self


def load_camera(path: str | os.PathLike, n_frames: int) -> CameraTrack:
    """``K``, ``R``, ``t`` (one camera or one per frame) from an .npz, e.g. a sequence's truth.npz.

    Checked: finite numbers, positive focal lengths, rotations that are
    rotations, and one camera or one per frame.
    """
    from dualgait.render.io import load_npz, require_finite
    from dualgait.render.sequence import check_sequence

    path = Path(path)
    if path.name == "truth.npz":
        check_sequence(path.parent)  # a render sequence's truth: only of a finished render
    d = load_npz(path, ("K", "R", "t"), optional=("image_size",), max_bytes=1 << 30,
                 what="a camera file with K, R and t")
    require_finite(path, d, "K", "R", "t", "image_size")
    try:
        K, R, t = (np.asarray(d[k], float) for k in ("K", "R", "t"))
        K, R, t = K.reshape(-1, 3, 3), R.reshape(-1, 3, 3), t.reshape(-1, 3)
        size = np.asarray(d["image_size"]).reshape(2) if "image_size" in d else np.array([0, 0])
    except (TypeError, ValueError) as err:
        raise DualgaitInputError(path, f"not a camera file with K, R and t ({err})") from None
    if not len(K) == len(R) == len(t) or len(K) not in (1, n_frames):
        raise DualgaitInputError(path, f"holds {len(K)} cameras for {n_frames} frames")
    if not ((K[:, 0, 0] > 0) & (K[:, 1, 1] > 0)).all() or (np.abs(K) > 1e7).any():
        raise DualgaitInputError(path, "K's focal lengths are not > 0, or K holds values beyond 1e7 px")
    if (np.abs(t) > 1e6).any():
        raise DualgaitInputError(path, "t puts a camera more than 1e6 m away")
    ortho = np.einsum("fji,fjk->fik", R, R) - np.eye(3)
    if (np.abs(ortho) > 1e-3).any() or (np.linalg.det(R) < 0).any():
        raise DualgaitInputError(path, "R is not a rotation (orthonormal, det +1) in every frame")
    if (size < 0).any() or (size > 1 << 16).any():
        raise DualgaitInputError(path, f"image_size {size.tolist()} is out of range")
    return CameraTrack(K, R, t, size).for_frames(n_frames)


@dataclass(frozen=True)
class SilhouetteMeasures:
    """What the hip filter reads off each frame (NaN where the frame is not used)."""

    hip2d: np.ndarray  # (F, 2) upper-body centre column, hip row
    foot2d: np.ndarray  # (F, 2) lowest rows' centre and the bottom row
    height_px: np.ndarray  # (F,) bounding-box height


def measure_one(mask: np.ndarray, hip_ratio: float, settings: HipFilterSettings = HipFilterSettings()
                ) -> tuple[np.ndarray, np.ndarray, float] | None:
    """The hip (upper body's centre column, ``hip_ratio`` of the box above its bottom), the feet
    (the lowest rows' centre, the bottom row) and the box height of a silhouette; None if empty."""
    box = silhouette_box(mask)
    if box is None:
        return None
    top, bottom, left, right = box
    h = float(bottom - top)
    hy = bottom - hip_ratio * h  # silhouette_extent's hip row
    upper = column_centroid(mask[top:top + int(settings.upper_body * h) + 1, left:right], left)
    low = column_centroid(mask[bottom - max(1, int(settings.foot_rows * h)):bottom, left:right], left)
    return np.array([upper + 0.5, hy]), np.array([low + 0.5, bottom]), h


def measure(masks: np.ndarray, valid: np.ndarray, hip_ratio: float,
            settings: HipFilterSettings = HipFilterSettings()) -> SilhouetteMeasures:
    """:func:`measure_one` of each usable silhouette (NaN elsewhere)."""
    n = len(masks)
    hip, foot, height = np.full((n, 2), np.nan), np.full((n, 2), np.nan), np.full(n, np.nan)
    for i in np.flatnonzero(valid):
        got = measure_one(masks[i], hip_ratio, settings)
        if got is not None:
            hip[i], foot[i], height[i] = got
    return SilhouetteMeasures(hip, foot, height)


def _ray_ground(camera: CameraTrack, i: int, uv: np.ndarray, height: float) -> np.ndarray:
    """The world point at height ``height`` on the camera ray through pixel ``uv``."""
    K, R, t = camera.K[i], camera.R[i], camera.t[i]
    d = R.T @ np.linalg.solve(K, np.array([uv[0], uv[1], 1.0]))
    c = -R.T @ t
    return c + d * (height - c[1]) / d[1]


@dataclass(frozen=True)
class HipTrack:
    """The filtered hip (F, 3), its spread (F,), heading (F,) and the subject's stature (m)."""

    hip3d: np.ndarray
    spread: np.ndarray
    heading: np.ndarray
    stature: float


class HipFilter:
    """The hip particle filter, a frame at a time: constant speed and turning rate on the ground,
    random-walk hip height (Section VII-A4).

    State per hypothesis: ground x, z, hip height, walking direction, speed, turning rate.
    Hypotheses are projected through the frame's camera and weighed by the measured hip and
    feet; given the ``stature`` (e.g. from a first pass) the box height measures depth too.
    ``hip_ratio`` and ``height_ratio`` are the hip height over the silhouette's box height and
    the box height over the stature, as in training.
    """

    def __init__(self, camera: CameraTrack, fps: float, rng: np.random.Generator, hip_ratio: float,
                 height_ratio: float, settings: HipFilterSettings = HipFilterSettings(),
                 stature: float | None = None):
        self.camera, self.dt, self.rng = camera, 1.0 / fps, rng
        self.hip_ratio, self.height_ratio, self.s, self.stature = hip_ratio, height_ratio, settings, stature
        self.x: np.ndarray | None = None

    def _start(self, i: int, foot2d: np.ndarray, height_px: float) -> None:
        s, rng, camera = self.s, self.rng, self.camera
        n = max(s.n_particles, s.n_particles_start)
        ground = _ray_ground(camera, i, foot2d, 0.0)
        depth0 = (camera.R[i] @ ground + camera.t[i])[2]
        box0 = height_px * depth0 / camera.K[i, 0, 0]
        x = np.empty((n, 6), order="F")  # x, z, hip height, direction, speed, turning rate: columns
        x[:, 0] = ground[0] + s.init_ground_m * rng.standard_normal(n)
        x[:, 1] = ground[2] + s.init_ground_m * rng.standard_normal(n)
        x[:, 2] = self.hip_ratio * box0 * (1 + s.init_height_rel * rng.standard_normal(n))
        x[:, 3] = rng.uniform(0, 2 * np.pi, n)
        x[:, 4] = rng.uniform(*s.init_speed_ms, n)
        x[:, 5] = s.init_turn * rng.standard_normal(n)
        self.x = x

    def _predict(self) -> None:
        s, rng, x, dt, n = self.s, self.rng, self.x, self.dt, len(self.x)
        e = rng.standard_normal((6, n))  # one draw: the same numbers as six of n, in turn
        x[:, 3] += x[:, 5] * dt + s.direction_noise * e[0]
        x[:, 4] = np.clip(x[:, 4] + s.speed_noise * e[1], 0.0, s.max_speed_ms)
        x[:, 5] += s.turn_noise * e[2]
        x[:, 0] += x[:, 4] * np.sin(x[:, 3]) * dt + s.ground_noise_m * e[3]
        x[:, 1] += x[:, 4] * np.cos(x[:, 3]) * dt + s.ground_noise_m * e[4]
        x[:, 2] += s.height_noise_m * e[5]

    def _weigh(self, i: int, hip2d: np.ndarray, foot2d: np.ndarray, h: float) -> np.ndarray:
        s, x = self.s, self.x
        K, R, t = self.camera.K[i], self.camera.R[i], self.camera.t[i]
        # each hypothesis's ground point (x, 0, z) and its hip above it in camera coordinates,
        # column by column (CameraTrack.project's formula, without its (F, n, 3) arrays)
        ground = [R[k, 0] * x[:, 0] + R[k, 2] * x[:, 1] + t[k] for k in range(3)]
        hip = [ground[k] + R[k, 1] * x[:, 2] for k in range(3)]
        fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        su, sv = s.hip_scale[0] * h, s.hip_scale[1] * h
        fu, fv = s.foot_scale[0] * h, s.foot_scale[1] * h
        chi2 = ((hip[0] / hip[2] * fx + (cx - hip2d[0])) / su) ** 2 \
            + ((hip[1] / hip[2] * fy + (cy - hip2d[1])) / sv) ** 2 \
            + ((ground[0] / ground[2] * fx + (cx - foot2d[0])) / fu) ** 2 \
            + ((ground[1] / ground[2] * fy + (cy - foot2d[1])) / fv) ** 2
        if self.stature is not None:  # the box is height_ratio of the stature, within box_scale
            box = fy * self.stature * self.height_ratio / hip[2]
            chi2 += ((box - h) / (s.box_scale * h)) ** 2
        return normalized(-0.5 * chi2)

    def step(self, i: int, hip2d: np.ndarray, foot2d: np.ndarray, height_px: float
             ) -> tuple[np.ndarray, float] | None:
        """Frame ``i``'s measures (NaN height: not measured) -> hip (3,) world and its ground
        spread, None before the first measured frame; :attr:`direction` then holds the
        hypotheses' walking direction."""
        measured = np.isfinite(height_px)
        if self.x is None:
            if not measured:
                return None
            self._start(i, foot2d, height_px)
        else:
            self._predict()
        x = self.x
        if measured:
            w = self._weigh(i, hip2d, foot2d, height_px)
            est = w @ x
            self.x = np.asfortranarray(x[systematic_resample(w, self.rng, self._kept(w))])
        else:
            est = x.mean(axis=0)
        spread = float(np.sqrt(self.x[:, [0, 1]].var(axis=0).sum()))
        return np.array([est[0], est[2], est[1]]), spread

    def _kept(self, w: np.ndarray) -> int:
        """How many hypotheses to resample: ``n_particles_start`` until the walking direction
        (weighted by ``w``) is known, then ``n_particles``."""
        if len(w) > self.s.n_particles and \
                np.degrees(circular_std(self.x[:, 3], w)) <= self.s.direction_known_deg:
            return self.s.n_particles
        return len(w)

    @property
    def direction(self) -> float:
        """The hypotheses' mean walking direction (rad about +Y, 0 = +Z); NaN before the first frame."""
        if self.x is None:
            return float("nan")
        return float(np.arctan2(np.sin(self.x[:, 3]).mean(), np.cos(self.x[:, 3]).mean()))

    @property
    def direction_spread_deg(self) -> float:
        """The circular standard deviation (deg) of the hypotheses' walking directions: wide on
        the first frames, while the direction is still a guess; inf before the first frame."""
        if self.x is None:
            return float("inf")
        return float(np.degrees(circular_std(self.x[:, 3])))


def localize_hip(meas: SilhouetteMeasures, camera: CameraTrack, fps: float, rng: np.random.Generator,
                 hip_ratio: float, height_ratio: float, settings: HipFilterSettings = HipFilterSettings(),
                 x_offset: np.ndarray | None = None, stature: float | None = None) -> HipTrack:
    """The hip over a whole sequence (:class:`HipFilter`), its heading and the subject's stature.

    ``x_offset`` (F,) pixels moves the measured hip from the upper body's centroid to where
    training has it at the frame's view; frames before the first measured one take its hip.
    """
    valid = np.flatnonzero(np.isfinite(meas.height_px))
    if valid.size == 0:
        raise DualgaitInputError(None, "no usable silhouette to localize the walker")
    f0 = int(valid[0])
    hip_filter = HipFilter(camera, fps, rng, hip_ratio, height_ratio, settings, stature)
    F = len(meas.height_px)
    hip, spread = np.zeros((F, 3)), np.zeros(F)
    for i in range(f0, F):
        hip2d = meas.hip2d[i] + (0.0 if x_offset is None else np.array([x_offset[i], 0.0]))
        hip[i], spread[i] = hip_filter.step(i, hip2d, meas.foot2d[i], meas.height_px[i])
    hip[:f0] = hip[f0]
    stature = stature_of(meas, hip, camera, height_ratio)
    return HipTrack(hip, spread, heading_from_trajectory(hip, fps), stature)


def stature_of(meas: SilhouetteMeasures, hip: np.ndarray, camera: CameraTrack, height_ratio: float) -> float:
    """The subject's stature (m): the median box height at the hip's depth, over the box's share."""
    depth = np.einsum("fij,fj->fi", camera.R[:len(hip)], hip)[:, 2] + camera.t[:len(hip), 2]
    return float(np.nanmedian(meas.height_px * depth / camera.K[:len(hip), 0, 0])) / height_ratio


def heading_from_trajectory(hip3d: np.ndarray, fps: float,
                            sigma_s: float = HEADING_SMOOTHING_S) -> np.ndarray:
    """Walking direction (radians about +Y, 0 = +Z) from the smoothed ground-plane hip velocity."""
    xz = gaussian_filter1d(hip3d[:, [0, 2]], max(sigma_s * fps, 1.0), axis=0, mode="nearest")
    v = np.gradient(xz, axis=0) if len(xz) > 1 else np.zeros_like(xz)
    return np.unwrap(np.arctan2(v[:, 0], v[:, 1]))


def geometric_view_deg(track: HipTrack, camera: CameraTrack) -> np.ndarray:
    """The view angle the calibration implies: the camera's azimuth from the hip, less the heading."""
    return body_view_deg(track.hip3d, track.heading, -np.einsum("fji,fj->fi", camera.R, camera.t))


def calibrated_crops(track: HipTrack, camera: CameraTrack) -> tuple[np.ndarray, np.ndarray]:
    """Crop centres (F, 2) and heights (F,) in pixels: the projected hip, the stature at its depth."""
    uv, z = camera.project(track.hip3d[:, None])
    return uv[:, 0], track.stature * camera.K[:, 0, 0] / z[:, 0]


def steady_extents(top: np.ndarray, bottom: np.ndarray, window: int, tolerance: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Head and feet rows (n,) of consecutive used frames, each kept where it is within
    ``tolerance`` of the height of its running median over ``window`` frames, else that
    median's row: a silhouette whose feet the floor's colour took, or that a shadow or someone's
    legs behind the head lengthened, is cropped as the frames around it are (an extension).

    The window is made odd (centred) and no longer than the walk; it runs over each row's
    residual from its robust straight line (Theil-Sen: a walker coming nearer grows steadily)
    reflected at the ends, so a first or last frame is judged by its neighbours without the
    trend's bias."""
    n = len(top)
    if window < 2 or n < 3:
        return top, bottom
    size = min(window | 1, n - 1 + n % 2)
    med_top, med_bottom = (_running_median(rows, size) for rows in (top, bottom))
    reach = tolerance * (med_bottom - med_top)
    return (np.where(np.abs(top - med_top) > reach, med_top, top),
            np.where(np.abs(bottom - med_bottom) > reach, med_bottom, bottom))


def _running_median(rows: np.ndarray, size: int) -> np.ndarray:
    """The running median of ``rows`` over ``size`` frames about their Theil-Sen line, reflected at
    the ends (:func:`steady_extents`)."""
    at = np.arange(len(rows), dtype=float)
    slope, intercept = theilslopes(rows, at)[:2]
    line = intercept + slope * at
    return line + median_filter(rows - line, size=size, mode="reflect")


def extent_crops(masks: np.ndarray, valid: np.ndarray, hip_ratio: float, height_ratio: float,
                 steady: tuple[int, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Crop centres and statures in pixels without calibration, from each silhouette's own box
    (with ``steady``, a window in frames and a tolerance, its head and feet rows steadied over
    the walk: :func:`steady_extents`).

    The centre column is the whole silhouette's centroid: without a view it is
    nearer the hip than the upper body's (1.0 vs 1.5 % of the box height,
    mean over the default training silhouettes).
    """
    centre, height = np.full((len(masks), 2), np.nan), np.full(len(masks), np.nan)
    used, top, bottom = [], [], []
    for i in np.flatnonzero(valid):
        box = silhouette_box(masks[i])
        if box is not None:
            used.append(i)
            centre[i, 0] = silhouette_extent(masks[i], hip_ratio, box)[0][0]
            top.append(box[0])  # the rows, whole pixels
            bottom.append(box[1])
    if used:
        top, bottom = np.array(top, float), np.array(bottom, float)
        if steady is not None:
            top, bottom = steady_extents(top, bottom, *steady)
        centre[used, 1] = bottom - hip_ratio * (bottom - top)
        height[used] = (bottom - top) / height_ratio
    return centre, height
