"""Parametric walks: the embedded default gaits, in the CMU MotionBuilder layout.

A walk is drawn from the fitted :class:`~render.motion.gait_prior.GaitPrior`
(stride time, stride, knee flexion, arm swing, pelvis rotation, trunk lean)
and a body size. The root moves so that the planted foot neither slides nor
leaves the floor: its height puts the lowest foot point on y = 0, and its
horizontal motion cancels the planted foot's motion relative to the pelvis.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from dualgait.render.io import atomic_write_text
from dualgait.render.motion.bvh import Motion, Skeleton, write_bvh
from dualgait.render.motion.fk import chain_transforms
from dualgait.render.motion.gait_prior import GaitPrior
from dualgait.render.motion.kinematics import motion_from_rotations
from scipy.ndimage import gaussian_filter1d

FOOT_JOINTS = {"l": ("LeftFoot", "LeftToeBase"), "r": ("RightFoot", "RightToeBase")}
BODY_SCALE_RANGE = (0.9, 1.1)  # relative size of the figure (about 1.60-1.95 m tall)
CADENCE_RANGE = (80.0, 130.0)  # steps/min of ordinary adult walking, slow to brisk
START_PHASE = -np.pi / 2  # files start in late swing, so the first heel strike is detectable


def _foot_points(skeleton: Skeleton, rot: np.ndarray) -> dict[str, np.ndarray]:
    """Root-relative positions (F, K, 3) of each foot's ankle, toe and toe tip (file units)."""
    n = rot.shape[0]
    trans = np.broadcast_to(skeleton.offsets, (n, skeleton.n_joints, 3)).copy()
    trans[:, np.flatnonzero(skeleton.parents < 0)] = 0.0
    g_rot, g_pos = chain_transforms(skeleton, rot, trans)
    out = {}
    for side, names in FOOT_JOINTS.items():
        joints = [skeleton.index(name) for name in names]
        points = [g_pos[:, j] for j in joints]
        for j in joints:
            tip = skeleton.end_site_of(j)
            if tip is not None:
                points.append(g_pos[:, j] + np.einsum("fab,b->fa", g_rot[:, j], tip))
        out[side] = np.stack(points, axis=1)
    return out


def stance_weights(backwards: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """How much of the body each foot carries per frame, from its stance mask.

    A foot is in stance while it moves backwards relative to the pelvis
    (between Zeni et al.'s heel strike and toe-off). In double support the
    load passes linearly from the trailing foot to the leading one.
    """
    w_l = backwards["l"].astype(float)
    both = backwards["l"] & backwards["r"]
    edges = np.flatnonzero(np.diff(np.concatenate([[0], both.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        left_leads = a > 0 and not backwards["l"][a - 1]  # the left foot has just struck
        ramp = (np.arange(a, b) - a + 1) / (b - a + 1)
        w_l[a:b] = ramp if left_leads else 1.0 - ramp
    none = ~(backwards["l"] | backwards["r"])
    w_l[none] = 0.5
    return {"l": w_l, "r": 1.0 - w_l}


def plant_root(skeleton: Skeleton, rot: np.ndarray, fps: float) -> np.ndarray:
    """Root positions (F, 3) in file units that keep the stance foot planted.

    Each foot's contact point is its lowest (ankle, toe or toe tip, measured
    against its height above the sole in the rest pose); the root moves
    against the stance feet's contact points and stands at their height,
    weighted by :func:`stance_weights`.
    """
    rest = _foot_points(skeleton, np.broadcast_to(np.eye(3), (1,) + rot.shape[1:]).copy())
    floor = min(r[0, :, 1].min() for r in rest.values())
    pts = _foot_points(skeleton, rot)
    n = rot.shape[0]
    k = np.arange(n - 1)
    gap, step, backwards = {}, {}, {}
    for side, p in pts.items():
        g = p[:, :, 1] - (rest[side][0, :, 1] - floor)
        point = np.argmin(g, axis=1)
        gap[side] = g[np.arange(n), point]
        step[side] = p[k, point[:-1]] - p[k + 1, point[:-1]]  # root moves against the contact
        backwards[side] = np.gradient(p[:, 0, 2]) < 0
    w = stance_weights(backwards)
    mid = {s: 0.5 * (w[s][:-1] + w[s][1:]) for s in w}
    moves = sum(mid[s][:, None] * step[s] for s in step)
    xz = np.vstack([np.zeros((1, 3)), np.cumsum(moves, axis=0)])
    xz[:, 0] -= np.linspace(0.0, xz[-1, 0], n)  # no sideways drift: walk along +Z
    height = -sum(w[s] * gap[s] for s in gap)
    root = np.column_stack([xz[:, 0], height, xz[:, 2]])
    return gaussian_filter1d(root, 0.01 * fps, axis=0, mode="nearest")


def synthesize_walk(prior: GaitPrior, params: dict[str, float], body_scale: float = 1.0,
                    n_cycles: int = 4, fps: float = 120.0, source: str | None = None) -> Motion:
    """A straight walk of ``n_cycles`` cycles along +Z; the first left heel strike is at T/4."""
    sk = prior.skeleton
    skeleton = Skeleton(sk.names, sk.parents, sk.offsets * body_scale, sk.channels,
                        tuple((p, o * body_scale) for p, o in sk.end_sites))
    n_frames = int(round(n_cycles * params["stride_time_s"] * fps)) + 1
    phases = START_PHASE + 2 * np.pi * np.arange(n_frames) / (params["stride_time_s"] * fps)
    rot = prior.rotations(phases, params)
    return motion_from_rotations(skeleton, rot, 1.0 / fps, plant_root(skeleton, rot, fps), source)


def sample_gaits(prior: GaitPrior, count: int, rng: np.random.Generator) -> list[dict[str, float]]:
    """``count`` parameter sets (with ``body_scale``) drawn from the prior.

    Stride times are kept to :data:`CADENCE_RANGE` (two steps per stride).
    """
    out = []
    for _ in range(count):
        params = prior.sample(rng)
        params["stride_time_s"] = float(np.clip(params["stride_time_s"], 120.0 / CADENCE_RANGE[1],
                                                120.0 / CADENCE_RANGE[0]))
        params["body_scale"] = float(rng.uniform(*BODY_SCALE_RANGE))
        out.append(params)
    return out


def write_default_gaits(out_dir: Path, count: int, rng: np.random.Generator, n_cycles: int = 4,
                        fps: float = 120.0, prior: GaitPrior | None = None) -> list[Path]:
    """Write ``gait_NN.bvh`` files and ``gaits.json`` (their parameters) into ``out_dir``."""
    prior = prior or GaitPrior.load()
    gaits = sample_gaits(prior, count, rng)
    paths = []
    for n, params in enumerate(gaits):
        path = Path(out_dir) / f"gait_{n:02d}.bvh"
        gait = {k: v for k, v in params.items() if k != "body_scale"}
        write_bvh(synthesize_walk(prior, gait, params["body_scale"], n_cycles, fps, str(path)), path)
        paths.append(path)
    meta = {"generator": "dualgait motions synth", "n_cycles": n_cycles, "fps": fps,
            "gaits": {p.name: {k: round(v, 6) for k, v in g.items()} for p, g in zip(paths, gaits)}}
    atomic_write_text(Path(out_dir) / "gaits.json", json.dumps(meta, indent=1) + "\n")
    return paths
