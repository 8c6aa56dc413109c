"""Angles and sample sets: wrapping, circular statistics, resampling, periodic table lookup."""

from __future__ import annotations

import math

import numpy as np

TAU = 2 * np.pi


def wrap(angle: np.ndarray | float, period: float = TAU) -> np.ndarray:
    """Angles into [0, period)."""
    return np.mod(angle, period)


def angle_diff(a: np.ndarray | float, b: np.ndarray | float, period: float = TAU) -> np.ndarray:
    """Signed difference a - b in [-period/2, period/2)."""
    return np.mod(np.asarray(a) - b + period / 2, period) - period / 2


def circular_mean(angles: np.ndarray, weights: np.ndarray | None = None, period: float = TAU) -> float:
    """Weighted mean direction of angles, in [0, period)."""
    theta = np.asarray(angles) * (TAU / period)
    w = np.ones_like(theta) if weights is None else np.asarray(weights)
    return float(wrap(np.arctan2(w @ np.sin(theta), w @ np.cos(theta)) * period / TAU, period))


def circular_std(angles: np.ndarray, weights: np.ndarray | None = None, period: float = TAU) -> float:
    """Circular standard deviation sqrt(-2 ln R), in the angles' unit."""
    theta = np.asarray(angles) * (TAU / period)
    w = np.ones_like(theta) if weights is None else np.asarray(weights)
    w = w / w.sum()
    r = np.hypot(w @ np.sin(theta), w @ np.cos(theta))
    return float(np.sqrt(-2 * np.log(np.clip(r, 1e-12, 1.0))) * period / TAU)


def normalized(logw: np.ndarray) -> np.ndarray:
    """Weights from log weights, summing to one."""
    w = np.exp(logw - logw.max())
    return w / w.sum()


def systematic_resample(weights: np.ndarray, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """``n`` indices (default one per weight) drawn by systematic resampling (low variance, one
    uniform draw)."""
    n = len(weights) if n is None else n
    positions = (rng.random() + np.arange(n)) / n
    return np.minimum(np.searchsorted(np.cumsum(weights), positions), len(weights) - 1)


def mode_estimate(angles: np.ndarray, centre: float, window: float,
                  period: float = TAU) -> tuple[float, float]:
    """Mean and spread of the samples within ``window`` of ``centre`` (e.g. the MAP sample's angle).

    A posterior over an angle can have several modes; the estimate is the
    mode around ``centre``, not the mean of all modes.
    """
    near = np.abs(angle_diff(angles, centre, period)) <= window
    return circular_mean(angles[near], period=period), circular_std(angles[near], period=period)


def periodic_lookup(table: np.ndarray, *coords: np.ndarray) -> np.ndarray:
    """Multilinear interpolation in a table periodic in every axis; coords in cells (any real).

    A 1-D or 2-D table (the gait and the pose-view tables, looked up many times a frame) is
    read through its flat index, corners added in a fixed order.
    """
    coords = tuple(np.asarray(c, dtype=float) for c in coords)
    if table.ndim != len(coords):
        raise ValueError(f"a {table.ndim}-D table needs {table.ndim} coordinates, not {len(coords)}")
    floors = [np.floor(c) for c in coords]
    if table.ndim == 1:
        n = table.shape[0]
        i = floors[0].astype(np.int64) % n
        f = coords[0] - floors[0]
        return (1.0 - f) * table[i] + f * table[(i + 1) % n]
    if table.ndim == 2:
        n0, n1 = table.shape
        flat = table.ravel()
        i0, i1 = floors[0].astype(np.int64) % n0, floors[1].astype(np.int64) % n1
        f0, f1 = coords[0] - floors[0], coords[1] - floors[1]
        j0, j1 = ((i0 + 1) % n0) * n1, (i1 + 1) % n1
        i0 = i0 * n1
        return ((1.0 - f0) * (1.0 - f1) * flat[i0 + i1] + f0 * (1.0 - f1) * flat[j0 + i1]
                + (1.0 - f0) * f1 * flat[i0 + j1] + f0 * f1 * flat[j0 + j1])
    out = 0.0
    idx0 = [f.astype(np.int64) % n for f, n in zip(floors, table.shape)]
    frac = [c - f for c, f in zip(coords, floors)]
    for corner in range(1 << len(coords)):
        w = 1.0
        index = []
        for axis in range(len(coords)):
            up = (corner >> axis) & 1
            w = w * (frac[axis] if up else 1.0 - frac[axis])
            index.append((idx0[axis] + up) % table.shape[axis])
        out = out + w * table[tuple(index)]
    return out


WRAP_IMAGES_BELOW = np.pi / 6
"""Spreads (rad) below which the wrapped normal keeps only the two images nearest to x: the
third adds less than exp(-4 pi^2 / spread^2) < 1e-60 of the density where it is largest."""


def wrapped_normal_logpdf(x: np.ndarray | float, mu: np.ndarray | float,
                          delta: np.ndarray | float) -> np.ndarray:
    """log of the wrapped normal density of x around mu with spread delta (three images; the
    two nearest where every spread is below :data:`WRAP_IMAGES_BELOW`)."""
    if isinstance(x, float) and isinstance(mu, float) and isinstance(delta, float):  # numpy's too
        return wrapped_normal_logpdf_one(float(x), float(mu), float(delta))
    d = angle_diff(x, mu)
    norm = np.log(np.sqrt(TAU) * delta)
    if (delta if isinstance(delta, float) else np.max(delta)) < WRAP_IMAGES_BELOW:
        near = -0.5 * (d / delta) ** 2
        second = -0.5 * ((np.abs(d) - TAU) / delta) ** 2  # never above ``near``: |d| <= pi
        return near + np.log1p(np.exp(second - near)) - norm
    terms = [-0.5 * ((d + k * TAU) / delta) ** 2 for k in (-1, 0, 1)]
    return np.logaddexp(np.logaddexp(terms[0], terms[1]), terms[2]) - norm


def wrapped_normal_logpdf_one(x: float, mu: float, delta: float) -> float:
    """:func:`wrapped_normal_logpdf` of one angle in plain floats (Algorithm 2's chain calls it
    a few times a move)."""
    d = (x - mu + math.pi) % TAU - math.pi
    norm = math.log(math.sqrt(TAU) * delta)
    near = -0.5 * (d / delta) ** 2
    if delta < WRAP_IMAGES_BELOW:
        second = -0.5 * ((abs(d) - TAU) / delta) ** 2
        return near + math.log1p(math.exp(second - near)) - norm
    others = [-0.5 * ((d + k * TAU) / delta) ** 2 for k in (-1.0, 1.0)]  # never above ``near``
    return near + math.log(1.0 + math.exp(others[0] - near) + math.exp(others[1] - near)) - norm
