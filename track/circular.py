"""Angles and sample sets: wrapping, circular statistics, resampling, periodic table lookup."""

from __future__ import annotations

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


def systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices drawn by systematic resampling (low variance, one uniform draw)."""
    n = len(weights)
    positions = (rng.random() + np.arange(n)) / n
    return np.minimum(np.searchsorted(np.cumsum(weights), positions), n - 1)


def mode_estimate(angles: np.ndarray, centre: float, window: float,
                  period: float = TAU) -> tuple[float, float]:
    """Mean and spread of the samples within ``window`` of ``centre`` (e.g. the MAP sample's angle).

    A posterior over an angle can have several modes; the estimate is the
    mode around ``centre``, not the mean of all modes.
    """
    near = np.abs(angle_diff(angles, centre, period)) <= window
    return circular_mean(angles[near], period=period), circular_std(angles[near], period=period)


def periodic_lookup(table: np.ndarray, *coords: np.ndarray) -> np.ndarray:
    """Multilinear interpolation in a table periodic in every axis; coords in cells (any real)."""
    out = 0.0
    idx0, frac = [], []
    for axis, c in enumerate(coords):
        c = np.asarray(c, dtype=float)
        f = np.floor(c)
        idx0.append(f.astype(np.int64) % table.shape[axis])
        frac.append(c - f)
    for corner in range(1 << len(coords)):
        w = 1.0
        index = []
        for axis in range(len(coords)):
            up = (corner >> axis) & 1
            w = w * (frac[axis] if up else 1.0 - frac[axis])
            index.append((idx0[axis] + up) % table.shape[axis])
        out = out + w * table[tuple(index)]
    return out


def wrapped_normal_logpdf(x: np.ndarray | float, mu: np.ndarray | float,
                          delta: np.ndarray | float) -> np.ndarray:
    """log of the wrapped normal density of x around mu with spread delta (three images)."""
    d = angle_diff(x, mu)
    terms = [-0.5 * ((d + k * TAU) / delta) ** 2 for k in (-1, 0, 1)]
    return np.logaddexp(np.logaddexp(terms[0], terms[1]), terms[2]) - np.log(np.sqrt(TAU) * delta)
