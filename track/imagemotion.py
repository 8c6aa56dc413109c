"""The view a static camera's image motion implies: a prior on the view without calibration.

An extension of the paper (issue 13). A silhouette leaves its view ambiguous between
theta and its front/back mirror 180 - theta (walking towards the camera or away, half a
cycle off), but a static camera sees which: a walker coming closer grows in the image,
one going away shrinks, and the side the camera sees decides which way the walker crosses
the image. Over a window of about a gait cycle, the silhouette's relative growth rate
``g = d(log h)/dt`` is the walker's speed towards the camera over its distance,
``v cos(theta) / d``, and its column's rate, turned into an angular rate about the camera,
``omega``, is ``-v sin(theta) / d`` (dualgait's view 90 deg sees the walker's left side, and the
walker crosses the image right to left); off the image's axis (at azimuth phi) the box height
follows the depth rather than the range, so ``g`` loses ``tan(phi) * omega`` first. A camera
looking down sees the walker foreshortened more as they come closer, which hides much of the
growth (from 40 deg, a walker seen at 30 deg reads as 75); where its elevation is known (at
least ``ground_elevation_deg``), the hip's image row gives instead its distance on the ground
(the ray's depression below the horizon, ``e + atan((row - cy) / f)``, against the camera's height
above the hip) and its column the side, so the walker's path on the ground, up to scale, gives the
view: the heading against the direction to the camera (:func:`ground_view`). Level, it is
``theta = atan2(-omega, g)``: the focal length
needed for ``omega`` is the user's or else a guess (:func:`track.placement.default_focal`) whose
error only stretches theta away from 0 and 180 deg, never across them.

The prior's spread is the measurement's (the fits' standard errors), the focal guess's (a
factor :attr:`MotionViewSettings.focal_factor` either way) and a floor (walks curve, boxes
swing with the stride), added in quadrature; where it is vaguer than ``max_deg``, or the walker
barely moves (slower than ``min_speed``: standing, or seen by a camera that follows them), there
is none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dualgait.track.checks import check_at_least, check_integers, check_positive
from dualgait.track.circular import angle_diff
from dualgait.track.placement import default_focal


@dataclass(frozen=True)
class MotionViewSettings:
    """How the image motion becomes a view prior."""

    window_s: float = 2.0
    """The local fits span this much of the walk (s), about two gait cycles: the stride's own
    swing of the box averages out."""
    min_frames: int = 6
    """A window needs this many usable frames."""
    focal_factor: float = 1.5
    """The focal length may be off by this factor either way."""
    floor_deg: float = 20.0
    """The prior is never sharper: paths curve and the walker's box is not its distance."""
    max_deg: float = 60.0
    """Vaguer than this, no prior."""
    min_speed: float = 0.25
    """Slower than this (statures per second, about 0.4 m/s; walking is 0.6-1), no prior: a
    walker standing still, or a camera that follows the walker."""
    ground_elevation_deg: float = 10.0
    """From this known elevation up, the view comes from the walker's path on the ground."""
    min_depression_deg: float = 2.0
    """A hip seen less than this below the horizon gives no distance from its row."""

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first setting out of range."""
        check_positive(self, "window_s", "floor_deg", "max_deg", "min_speed", "ground_elevation_deg",
                       "min_depression_deg")
        check_at_least(self, 1, "focal_factor")
        check_integers(self, 3, "min_frames")


def local_slopes(t: np.ndarray, y: np.ndarray, valid: np.ndarray, half: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame, the least-squares slope of ``y`` against ``t`` over the usable frames within
    ``half`` frames each side, its standard error and the number of frames (box sums, no loop)."""
    w = valid.astype(float)
    t0 = np.where(valid, t - t[valid].mean(), 0.0)  # centred: the sums keep their precision
    y = np.where(valid, y, 0.0)
    def box(v: np.ndarray) -> np.ndarray:  # sums over [i - half, i + half], clipped at the ends
        c = np.concatenate([[0.0], np.cumsum(np.pad(v, half))])
        return c[2 * half + 1:] - c[:-2 * half - 1]

    n, st, sy = box(w), box(w * t0), box(w * y)
    stt, sty, syy = box(w * t0 * t0), box(w * t0 * y), box(w * y * y)
    with np.errstate(invalid="ignore", divide="ignore"):
        var_t = stt - st * st / n
        slope = (sty - st * sy / n) / var_t
        resid = np.maximum(syy - sy * sy / n - slope * (sty - st * sy / n), 0.0)
        se = np.sqrt(resid / np.maximum(n - 2, 1) / var_t)
    return slope, se, n


def motion_view(centres: np.ndarray, heights: np.ndarray, valid: np.ndarray, fps: float,
                image_size: tuple[int, int], focal: float | None = None,
                settings: MotionViewSettings = MotionViewSettings(),
                elevation_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The view (deg) a static camera's image motion implies per frame, and its spread (deg).

    ``centres`` (F, 2) and ``heights`` (F,) are the silhouette's crop centre and height in the
    camera's full image of ``image_size`` (w, h) pixels, ``focal`` its focal length in pixels
    (None: :func:`track.placement.default_focal`), ``elevation_deg`` how far it looks down;
    frames not ``valid`` are skipped. NaN where there is no prior (see the module docstring).
    """
    if not (np.isfinite(elevation_deg) and abs(elevation_deg) <= 85.0):
        raise ValueError(f"elevation_deg must be within +-85, not {elevation_deg!r}")
    settings.validate()
    valid = valid & np.isfinite(heights) & (np.nan_to_num(heights) > 0) & np.isfinite(centres).all(axis=1)
    n_frames = len(heights)
    out = np.full(n_frames, np.nan), np.full(n_frames, np.nan)
    if valid.sum() < settings.min_frames:
        return out
    t = np.arange(n_frames) / fps
    half = max(1, int(round(settings.window_s * fps / 2)))
    focal = default_focal(image_size) if focal is None else float(focal)
    k = settings.focal_factor
    if elevation_deg >= settings.ground_elevation_deg:  # looking down: the path on the ground
        def at(f: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
            return ground_view(centres, heights, valid, t, half, image_size, f, elevation_deg, settings)

        theta, meas, n, speed = at(focal)
        focal_spread = np.abs(angle_diff(at(focal * k)[0], at(focal / k)[0])) / 2
    else:
        theta, meas, n, speed, focal_spread = level_view(centres, heights, valid, t, half, image_size,
                                                         focal, k)
    sigma = np.degrees(np.sqrt(meas ** 2 + focal_spread ** 2 + np.radians(settings.floor_deg) ** 2))
    ok = valid & (n >= settings.min_frames) & np.isfinite(sigma) & (sigma <= settings.max_deg) & \
        (np.nan_to_num(speed) >= settings.min_speed)
    out[0][ok] = np.degrees(theta[ok]) % 360.0
    out[1][ok] = sigma[ok]
    return out


def level_view(centres: np.ndarray, heights: np.ndarray, valid: np.ndarray, t: np.ndarray,
               half: int, image_size: tuple[int, int], focal: float, focal_factor: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per frame, the view (rad) a level camera's image motion implies, ``atan2(-omega, g)`` over
    ``half`` frames each side (see the module docstring); its standard error (rad), the frames it
    rests on, the walker's speed (statures per second) and the spread (rad) of a focal length
    ``focal_factor`` off either way."""
    x = np.where(valid, centres[:, 0], 0.0)
    g, g_se, n = local_slopes(t, np.log(np.where(valid, heights, 1.0)), valid, half)
    vx, vx_se, _ = local_slopes(t, x, valid, half)
    u = x - image_size[0] / 2.0
    to_angle = focal / (focal ** 2 + u ** 2)  # d atan(u / f) / du
    omega, omega_se = vx * to_angle, vx_se * to_angle
    with np.errstate(invalid="ignore", divide="ignore"):  # windows without two usable frames: NaN
        g = g - u / focal * omega  # the box height goes with depth, not range: off the axis, turning
        # about the camera changes it too (d log Z / dt = d log r / dt - tan(phi) d phi / dt)
        speed = np.hypot(vx, g * focal) / np.where(valid, heights, np.nan)  # statures per second
        theta = np.arctan2(-omega, g)
        meas = np.sqrt(g * g * omega_se ** 2 + omega * omega * g_se ** 2) / (g * g + omega * omega)
        k = focal_factor
        spread = np.abs(angle_diff(np.arctan2(-omega * k, g), np.arctan2(-omega / k, g))) / 2
    return theta, meas, n, speed, spread


def ground_view(centres: np.ndarray, heights: np.ndarray, valid: np.ndarray, t: np.ndarray,
                half: int, image_size: tuple[int, int], focal: float, elevation_deg: float,
                settings: MotionViewSettings = MotionViewSettings()
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per frame, the view (rad) of a walker whose hip a camera looking down ``elevation_deg``
    sees at ``centres`` (F, 2), ``heights`` (F,) pixels tall, from their path on the ground over
    ``half`` frames each side; its standard error (rad), the frames it rests on, and the walker's
    speed (statures per second) (see the module docstring). In camera heights above the hip, the
    hip is ``1 / tan(a)`` ahead and ``(col - cx) / f * cos(a - e) / sin(a)`` aside, ``a`` the
    ray's depression below the horizon, and the depth along the camera's axis is
    ``cos(a - e) / sin(a)``."""
    e = np.radians(elevation_deg)
    depression = e + np.arctan((centres[:, 1] - image_size[1] / 2.0) / focal)
    valid = valid & (depression > np.radians(settings.min_depression_deg))
    with np.errstate(invalid="ignore", divide="ignore"):
        ahead = np.where(valid, 1.0 / np.tan(depression), 0.0)
        aside = np.where(valid, (centres[:, 0] - image_size[0] / 2.0) / focal
                         * np.cos(depression - e) / np.sin(depression), 0.0)
        vx, vx_se, n = local_slopes(t, aside, valid, half)
        vz, vz_se, _ = local_slopes(t, ahead, valid, half)
        cx, cz = -aside, -ahead  # towards the camera
        theta = np.arctan2(vx * cz - vz * cx, vx * cx + vz * cz)
        meas = np.sqrt(vx * vx * vz_se ** 2 + vz * vz * vx_se ** 2) / (vx * vx + vz * vz)
        stature = heights / focal * np.cos(depression - e) / np.sin(depression)  # in camera heights
        speed = np.hypot(vx, vz) / stature
    theta[~valid], n[~valid], speed[~valid] = np.nan, 0, np.nan
    return theta, meas, n, speed
