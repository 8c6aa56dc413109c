"""Dynamic models of the latent variables (Section VI-A, Eq. 14).

Pose moves at a constant speed along the circular pose manifold (the speed
is part of the state and drifts slowly); view is a random walk on the view
circle; shape weights are a random walk of their logits, so they stay on
the simplex. The gait has its own dynamics (:mod:`track.sjd`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dualgait.track.circular import TAU, wrap


@dataclass(frozen=True)
class DynamicsNoise:
    """Per-frame process noise of each latent variable (standard deviations)."""

    phase: float = 0.03  # rad; stiff enough that the pose does not slip half a cycle
    speed: float = 0.004  # rad/frame
    view_deg: float = 4.0
    shape_logit: float = 0.1
    gait: float = 0.05  # rad, random-walk gait of alg1/alg2


def predict_pose(phase: np.ndarray, speed: np.ndarray, noise: DynamicsNoise,
                 rng: np.random.Generator, min_speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant speed along the pose circle; the speed is kept above ``min_speed`` (walking forward)."""
    speed = np.maximum(speed + noise.speed * rng.standard_normal(speed.shape), min_speed)
    return wrap(phase + speed + noise.phase * rng.standard_normal(phase.shape)), speed


def predict_view(view_deg: np.ndarray, noise: DynamicsNoise, rng: np.random.Generator) -> np.ndarray:
    """Random walk on the view circle (degrees)."""
    return wrap(view_deg + noise.view_deg * rng.standard_normal(view_deg.shape), 360.0)


def predict_shape(logits: np.ndarray, noise: DynamicsNoise, rng: np.random.Generator) -> np.ndarray:
    """Random walk of shape logits (n, S)."""
    return logits + noise.shape_logit * rng.standard_normal(logits.shape)


def shape_weights(logits: np.ndarray) -> np.ndarray:
    """Softmax: logits (..., S) -> weights on the simplex."""
    e = np.exp(logits - logits.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def predict_gait(nu: np.ndarray, noise: DynamicsNoise, rng: np.random.Generator) -> np.ndarray:
    """Random walk on the gait angle, for the trackers without a segmental gait model."""
    return wrap(nu + noise.gait * rng.standard_normal(nu.shape), TAU)
