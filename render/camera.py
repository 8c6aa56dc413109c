"""Pinhole cameras (OpenCV convention: x right, y down, z forward) and the standard views.

A view angle is the camera's azimuth around the subject, measured from the
subject's front (0 deg: the camera faces the walker) counter-clockwise seen
from above, so 90 deg looks at the walker's left side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_VIEWS = tuple(range(0, 360, 30))


@dataclass(frozen=True, eq=False)
class Camera:
    """Intrinsics ``K`` and extrinsics ``R``, ``t`` (world to camera), image size in pixels."""

    K: np.ndarray  # (3, 3)
    R: np.ndarray  # (3, 3)
    t: np.ndarray  # (3,)
    width: int
    height: int

    @property
    def center(self) -> np.ndarray:
        """Camera position in world coordinates."""
        return -rotate(self.R.T, self.t)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (..., 2) and depths (...) of world points (..., 3)."""
        cam = rotate(self.R, points) + self.t
        z = cam[..., 2]
        uv = cam[..., :2] / z[..., None] * np.diag(self.K)[:2] + self.K[:2, 2]
        return uv, z

    def as_arrays(self) -> dict[str, np.ndarray]:
        return {"K": self.K, "R": self.R, "t": self.t, "size": np.array([self.width, self.height])}


def rotate(R: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``R @ p`` for points (..., 3), written out term by term.

    BLAS's small products (and ``np.linalg.norm``) take alignment-dependent SIMD paths whose
    last bit differs from one process to the next; cameras are part of a training shard, which
    must be the same bytes wherever it is rendered (a Ray worker, a pool, this process).
    """
    p = np.asarray(points, float)
    return np.stack([R[i, 0] * p[..., 0] + R[i, 1] * p[..., 1] + R[i, 2] * p[..., 2] for i in range(3)],
                    axis=-1)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 1.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera rotation and translation of a camera at ``eye`` looking at ``target``."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = _unit(target - eye)
    x = _unit(np.cross(z, np.asarray(up, float)))  # right; OpenCV y = z x x points down
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return R, -rotate(R, eye)


def intrinsics(width: int, height: int, focal_px: float) -> np.ndarray:
    return np.array([[focal_px, 0, width / 2], [0, focal_px, height / 2], [0, 0, 1.0]])


def view_camera(view_deg: float, target: np.ndarray, distance: float = 5.0,
                elevation_deg: float = 0.0, heading: float = 0.0, width: int = 200,
                height: int = 200, focal_px: float | None = None) -> Camera:
    """A camera ``distance`` metres from ``target`` at a view angle relative to ``heading``.

    ``heading`` is the walker's facing direction (radians about +Y, 0 = +Z);
    the default focal length gives 100 pixels per metre at ``distance``.
    """
    if not -85.0 <= elevation_deg <= 85.0:
        raise ValueError(f"elevation {elevation_deg} deg: a view camera stays within +-85 deg")
    az = heading + np.radians(view_deg)
    el = np.radians(elevation_deg)
    eye = np.asarray(target, float) + distance * np.array(
        [np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])
    R, t = look_at(eye, target)
    f = focal_px if focal_px is not None else 100.0 * distance
    return Camera(intrinsics(width, height, f), R, t, width, height)


def body_view_deg(hip: np.ndarray, heading: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """Azimuth of the camera (centres ``eye``) seen from the walker, less their heading, in [0, 360)."""
    d = eye - hip
    return np.degrees(np.arctan2(d[:, 0], d[:, 2]) - heading) % 360.0


def static_eye(target: np.ndarray, heading: float, view_deg: float, distance: float, *,
               height_m: float | None = None, elevation_deg: float | None = None) -> np.ndarray:
    """Where a fixed camera stands to see the walker at ``target`` from a body view angle.

    ``heading`` is the walker's facing there (radians), ``distance`` the
    straight-line distance from the camera to ``target`` (metres); the camera
    stands ``height_m`` above the floor (y = 0) or looks down ``elevation_deg``
    at ``target``. The azimuth from ``target`` to the camera is ``heading +
    view_deg``, so :func:`body_view_deg` there gives back ``view_deg``.
    """
    target = np.asarray(target, float)
    if not distance > 0:
        raise ValueError(f"distance must be > 0, not {distance}")
    if (height_m is None) == (elevation_deg is None):
        raise ValueError("give exactly one of height_m and elevation_deg")
    if elevation_deg is not None:
        if not -85.0 <= elevation_deg <= 85.0:
            raise ValueError(f"elevation_deg must be within +-85, not {elevation_deg}")
        rise = distance * np.sin(np.radians(elevation_deg))
    else:
        rise = height_m - target[1]
        if abs(rise) >= distance:
            raise ValueError(f"height_m {height_m} is out of reach at distance {distance} "
                             f"from a target {target[1]:.2f} m above the floor")
    ground = np.sqrt(distance**2 - rise**2)
    az = heading + np.radians(view_deg)
    return target + np.array([ground * np.sin(az), rise, ground * np.cos(az)])


def elevation_deg(points: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """Elevation of the camera ``eye`` (..., 3) seen from ``points`` (..., 3), degrees above level."""
    d = np.asarray(eye, float) - points
    return np.degrees(np.arctan2(d[..., 1], np.hypot(d[..., 0], d[..., 2])))
