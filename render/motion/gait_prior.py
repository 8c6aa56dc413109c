"""The statistical walk the default gaits are drawn from, and how it is fitted.

A walk is a per-joint rotation curve over the gait phase, stored as Fourier
series of rotation vectors about a reference rotation per joint. Six named
parameters change it the way people differ (Winter, "Biomechanics and Motor
Control of Human Movement", ch. on gait): stride (thigh swing), knee flexion,
arm swing, pelvis rotation (the amplitude of each group's oscillation),
trunk lean (a forward bend of the lower back, degrees) and cadence (stride
time). Their joint distribution is a Gaussian fitted to measured cycles and
clipped to the range seen there.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.bvh import Skeleton
from dualgait.render.motion.cycles import GaitCycle
from dualgait.render.motion.kinematics import decode_rotations, encode_rotations, mean_rotations
from dualgait.render.motion.rotations import axis_rotation, matrix_to_rotvec, rotvec_to_matrix

PRIOR_VERSION = 1
N_HARMONICS = 6
PARAMETERS = ("stride_time_s", "stride", "knee_flexion", "arm_swing", "pelvis_rotation",
              "trunk_lean_deg")
# Joint groups whose oscillation each amplitude parameter scales (CMU MB names).
GROUPS = {
    "stride": ("LeftUpLeg", "RightUpLeg"),
    "knee_flexion": ("LeftLeg", "RightLeg"),
    "arm_swing": ("LeftArm", "RightArm", "LeftForeArm", "RightForeArm"),
    "pelvis_rotation": ("Hips",),
}
# Knees flex from straight (their rest rotation), never beyond it: knee flexion
# scales the knee's whole rotation; the other groups scale their swing about the mean.
SCALED_FROM_REST = ("knee_flexion",)
LEAN_JOINT = "LowerBack"
DEFAULT_PRIOR = Path(__file__).with_name("gait_prior.json")


def fourier_basis(phases: np.ndarray, n_harmonics: int = N_HARMONICS) -> np.ndarray:
    """Columns 1, cos(k phi), sin(k phi) for k = 1..n_harmonics: (len(phases), 2H+1)."""
    k = np.arange(1, n_harmonics + 1)
    ang = np.outer(phases, k)
    return np.concatenate([np.ones((phases.size, 1)), np.cos(ang), np.sin(ang)], axis=1)


@dataclass(eq=False)
class GaitPrior:
    """Mean walk, parameter distribution and reference skeleton for synthesis."""

    skeleton: Skeleton  # the reference figure (CMU MB layout, file units)
    unit_m: float
    reference: np.ndarray  # (J, 3, 3) per-joint reference rotations
    coefs: np.ndarray  # (2H+1, J_rot * 3) Fourier coefficients of the mean walk
    param_mean: np.ndarray  # (P,)
    param_cov: np.ndarray  # (P, P)
    param_min: np.ndarray
    param_max: np.ndarray
    n_cycles: int = 0

    def curves(self, phases: np.ndarray) -> np.ndarray:
        """Mean-walk features (len(phases), J_rot * 3) at ``phases`` (radians)."""
        return fourier_basis(phases, (self.coefs.shape[0] - 1) // 2) @ self.coefs

    def rotations(self, phases: np.ndarray, params: dict[str, float]) -> np.ndarray:
        """Local rotations (len(phases), J, 3, 3) of a walk with the given parameters."""
        feats = self.curves(phases).reshape(phases.size, -1, 3)
        mean_feat = self.coefs[0].reshape(-1, 3)
        index = _rot_index(self.skeleton)
        for group, joints in GROUPS.items():
            if group in SCALED_FROM_REST:
                continue
            for name in joints:
                k = index[name]
                feats[:, k] = mean_feat[k] + params[group] * (feats[:, k] - mean_feat[k])
        rot = decode_rotations(feats.reshape(phases.size, -1), self.skeleton, "rotvec", self.reference)
        for group in SCALED_FROM_REST:
            for name in GROUPS[group]:
                j = self.skeleton.index(name)
                rot[:, j] = rotvec_to_matrix(params[group] * matrix_to_rotvec(rot[:, j]))
        lean = self.skeleton.index(LEAN_JOINT)
        rot[:, lean] = axis_rotation("X", np.radians(params["trunk_lean_deg"])) @ rot[:, lean]
        return rot

    def sample(self, rng: np.random.Generator) -> dict[str, float]:
        """Parameters drawn from the fitted Gaussian, clipped to the fitted range."""
        draw = rng.multivariate_normal(self.param_mean, self.param_cov)
        draw = np.clip(draw, self.param_min, self.param_max)
        return dict(zip(PARAMETERS, map(float, draw)))

    def save(self, path: str | os.PathLike) -> None:
        from dualgait.render.io import atomic_write_text

        sk = self.skeleton
        data = {"version": PRIOR_VERSION, "parameters": list(PARAMETERS), "n_cycles": self.n_cycles,
                "unit_m": self.unit_m,
                "skeleton": {"names": list(sk.names), "parents": sk.parents.tolist(),
                             "offsets": np.round(sk.offsets, 6).tolist(),
                             "channels": [list(c) for c in sk.channels],
                             "end_sites": [[int(p), np.round(o, 6).tolist()] for p, o in sk.end_sites]},
                "reference": np.round(self.reference, 8).tolist(),
                "coefs": np.round(self.coefs, 8).tolist(),
                "param_mean": self.param_mean.tolist(), "param_cov": self.param_cov.tolist(),
                "param_min": self.param_min.tolist(), "param_max": self.param_max.tolist()}
        atomic_write_text(path, json.dumps(data, indent=1))

    @classmethod
    def load(cls, path: str | os.PathLike = DEFAULT_PRIOR) -> "GaitPrior":
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            raise DualgaitInputError(path, f"cannot read gait prior: {err}") from None
        if data.get("version") != PRIOR_VERSION or data.get("parameters") != list(PARAMETERS):
            raise DualgaitInputError(path, f"gait prior version {data.get('version')} is not "
                                     f"{PRIOR_VERSION}")
        s = data["skeleton"]
        sk = Skeleton(tuple(s["names"]), np.array(s["parents"]), np.array(s["offsets"]),
                      tuple(tuple(c) for c in s["channels"]),
                      tuple((p, np.array(o)) for p, o in s["end_sites"]))
        return cls(sk, data["unit_m"], np.array(data["reference"]), np.array(data["coefs"]),
                   np.array(data["param_mean"]), np.array(data["param_cov"]),
                   np.array(data["param_min"]), np.array(data["param_max"]), data["n_cycles"])


def _rot_index(skeleton: Skeleton) -> dict[str, int]:
    """Joint name -> its slot among the rotating joints."""
    from dualgait.render.motion.kinematics import rotating_joints

    return {skeleton.names[j]: k for k, j in enumerate(rotating_joints(skeleton))}


def _group_scale(a: np.ndarray, m: np.ndarray) -> float:
    """Least-squares factor s minimising |a - s m| for the oscillating parts a and m."""
    return float(np.sum(a * m) / max(np.sum(m * m), 1e-12))


def mean_walk(cycles: Sequence[GaitCycle], n_harmonics: int = N_HARMONICS
              ) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint reference rotations (J, 3, 3) and Fourier coefficients of the mean walk."""
    sk = cycles[0].motion.skeleton
    rots = np.stack([c.motion.local_rotations() for c in cycles])  # (C, N, J, 3, 3)
    n_c, n_p = rots.shape[:2]
    reference = mean_rotations(rots.reshape(n_c * n_p, *rots.shape[2:]))
    feats = np.stack([encode_rotations(r, sk, "rotvec", reference) for r in rots]).mean(axis=0)
    basis = fourier_basis(2 * np.pi * np.arange(n_p) / n_p, n_harmonics)
    return reference, np.linalg.lstsq(basis, feats, rcond=None)[0]


def cycle_parameters(cycles: Sequence[GaitCycle], reference: np.ndarray,
                     coefs: np.ndarray) -> np.ndarray:
    """Each cycle's :data:`PARAMETERS` (C, P) relative to a mean walk.

    Amplitude parameters are least-squares factors on the oscillation of
    each joint group (on the whole rotation, from rest, for
    :data:`SCALED_FROM_REST`); the lean is the lower back's mean forward rotation
    beyond the mean walk's, in degrees; the stride time is the cycle's.
    """
    sk = cycles[0].motion.skeleton
    index = _rot_index(sk)
    n_h = (coefs.shape[0] - 1) // 2
    lean_col = 3 * index[LEAN_JOINT]  # x component of the lower back's rotation vector
    rows = []
    for cyc in cycles:
        feats = encode_rotations(cyc.motion.local_rotations(), sk, "rotvec", reference)
        mean_curve = fourier_basis(cyc.phases, n_h) @ coefs
        osc, mean_osc = feats - feats.mean(axis=0), mean_curve - mean_curve.mean(axis=0)
        row = [cyc.cycle.duration]
        for group, joints in GROUPS.items():
            if group in SCALED_FROM_REST:
                own = np.concatenate([matrix_to_rotvec(cyc.motion.local_rotations()[:, sk.index(n)])
                                      for n in joints])
                mean = np.concatenate([matrix_to_rotvec(decode_rotations(
                    mean_curve, sk, "rotvec", reference)[:, sk.index(n)]) for n in joints])
                row.append(_group_scale(own, mean))
                continue
            cols = [3 * index[n] + k for n in joints for k in range(3)]
            row.append(_group_scale(osc[:, cols], mean_osc[:, cols]))
        row.append(float(np.degrees(feats[:, lean_col].mean() - coefs[0, lean_col])))
        rows.append(row)
    return np.array(rows)


def robust_inliers(params: np.ndarray, k: float = 3.5) -> np.ndarray:
    """Rows within ``k`` scaled median absolute deviations of the median in every column."""
    med = np.median(params, axis=0)
    mad = 1.4826 * np.median(np.abs(params - med), axis=0)
    return np.all(np.abs(params - med) <= k * np.maximum(mad, 1e-9), axis=1)


def fit_gait_prior(cycles: Sequence[GaitCycle], unit_m: float,
                   n_harmonics: int = N_HARMONICS) -> GaitPrior:
    """Fit the prior to resampled walking cycles of one layout (CMU MB).

    Cycles whose parameters are outliers (:func:`robust_inliers`: walks on
    uneven ground, turns) are dropped and the mean walk refitted without
    them. The reference skeleton takes each joint's median offset.
    """
    if len(cycles) < 3:
        raise ValueError(f"need at least 3 cycles to fit a gait prior, got {len(cycles)}")
    sk0 = cycles[0].motion.skeleton
    if any(c.motion.skeleton.names != sk0.names for c in cycles):
        raise ValueError("all cycles must share one skeleton layout")
    reference, coefs = mean_walk(cycles, n_harmonics)
    keep = robust_inliers(cycle_parameters(cycles, reference, coefs))
    cycles = [c for c, k in zip(cycles, keep) if k]
    reference, coefs = mean_walk(cycles, n_harmonics)
    params = cycle_parameters(cycles, reference, coefs)
    offsets = np.median(np.stack([c.motion.skeleton.offsets for c in cycles]), axis=0)
    skeleton = Skeleton(sk0.names, sk0.parents, offsets, sk0.channels, sk0.end_sites)
    return GaitPrior(skeleton, unit_m, reference, coefs, params.mean(axis=0),
                     np.cov(params, rowvar=False), params.min(axis=0), params.max(axis=0),
                     len(cycles))
