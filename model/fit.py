"""Fitting the dual gait model to a rendered training set."""

from __future__ import annotations

import itertools
from typing import Sequence

import numpy as np
from dualgait.model.dual import DualGaitModel, KinematicModel
from dualgait.model.gait_map import RBFGaitMap
from dualgait.model.kggm import KGGM, KinematicSpace
from dualgait.model.manifold import (
    ClosedCurve,
    ViewManifold,
    closed_spline_manifold,
    enforce_topology,
    shortest_gait_tour,
)
from dualgait.model.vggm import VGGM
from dualgait.render.dataset import TrainingSet, training_skeleton
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.bvh import Skeleton
from dualgait.render.motion.cycles import GaitCycle
from dualgait.render.motion.fk import motion_unit
from dualgait.render.motion.skeletons import detect_layout
from dualgait.render.silhouette import signed_distance


def select(names: Sequence[str], wanted: Sequence[str] | int | None, what: str) -> list[int]:
    """Indices of the chosen items: all, the first N, or those named (by name or index).

    ``what`` names the choice in errors (the parameter, or the CLI's flag)."""
    if wanted is None:
        return list(range(len(names)))
    if isinstance(wanted, int):
        if not 1 <= wanted <= len(names):
            raise DualgaitInputError(None, f"{what} must be between 1 and {len(names)}")
        return list(range(wanted))
    out = []
    for w in wanted:
        if w in names:
            out.append(list(names).index(w))
        elif str(w).isdigit() and int(w) < len(names):
            out.append(int(w))
        else:
            raise DualgaitInputError(None, f"{what}: {w!r} is not one of {', '.join(names)}")
    return out


def fit_kinematic_manifold(gait_coefs: np.ndarray) -> ClosedCurve:
    """Eq. 5-8: the closed spline through KGGM's gait coefficients in their shortest tour."""
    return closed_spline_manifold(gait_coefs, shortest_gait_tour(gait_coefs))


def fit_kinematic_model(cycles: Sequence[GaitCycle], kggm: KGGM | None = None,
                        names: Sequence[str] | None = None) -> KinematicModel:
    """KGGM and the kinematic manifold from resampled cycles of one layout (no rendering)."""
    sk = cycles[0].motion.skeleton
    rot = np.stack([c.motion.local_rotations() for c in cycles])
    offsets = np.median(np.stack([c.motion.skeleton.offsets for c in cycles]), axis=0)
    skeleton = Skeleton(sk.names, sk.parents, offsets, sk.channels, sk.end_sites)
    space = KinematicSpace.from_rotations(rot, skeleton, motion_unit(cycles[0].motion))
    model = (kggm or KGGM()).fit(space.encode(rot), cycles[0].phases)
    names = list(names) if names is not None else [str(c.source) for c in cycles]
    return KinematicModel(model, space, names, cycles[0].phases, detect_layout(sk.names)[1],
                          fit_kinematic_manifold(model.gait_coefs_))


def fit_dual_model(data: TrainingSet, *, gaits: Sequence[str] | int | None = None,
                   shapes: Sequence[str] | int | None = None, kggm: KGGM | None = None,
                   vggm: VGGM | None = None, progress: bool = True) -> DualGaitModel:
    """Fit KGGM on the kinematics and VGGM on the appearances of ``data``, then the manifolds."""
    from tqdm import tqdm

    kin = data.kinematics
    gait_names = [str(n) for n in kin["gait_names"]]
    shape_names = [c["name"] for c in data.manifest["characters"]]
    g_idx, s_idx = select(gait_names, gaits, "gaits"), select(shape_names, shapes, "shapes")
    if len(g_idx) < 3:
        raise DualgaitInputError(None, "need at least 3 gaits for a closed gait manifold")
    steps = tqdm(total=4, desc="fit", unit="step", disable=not progress)
    steps.set_postfix_str("KGGM")
    skeleton = training_skeleton(kin)
    rot = kin["rotations"][g_idx].astype(float)
    space = KinematicSpace.from_rotations(rot, skeleton, float(kin["unit_m"]))
    kggm = (kggm or KGGM()).fit(space.encode(rot), kin["phases"])
    steps.update()
    steps.set_postfix_str("appearances")
    n_v, n_p = data.masks.shape[2], data.masks.shape[3]
    Y = np.empty((n_v, len(s_idx), len(g_idx), n_p, int(np.prod(data.masks.shape[-2:]))),
                 dtype=np.float32)  # VGGM's (view, shape, gait, pose, d), filled in place
    for (gi, g), (si, s), v, q in itertools.product(enumerate(g_idx), enumerate(s_idx),
                                                    range(n_v), range(n_p)):
        Y[v, si, gi, q] = signed_distance(data.masks[g, s, v, q]).ravel()
    steps.update()
    steps.set_postfix_str("VGGM")
    vggm = (vggm or VGGM()).fit(Y, kin["phases"])
    del Y
    steps.update()
    steps.set_postfix_str("manifolds")
    views = np.array(data.manifest["config"]["views"], dtype=float)
    canonical = detect_layout(skeleton.names)[1]
    kinematic = fit_kinematic_manifold(kggm.gait_coefs_)
    model = DualGaitModel(kggm, vggm, space, views, [shape_names[i] for i in s_idx],
                          [gait_names[i] for i in g_idx], tuple(data.manifest["config"]["shape"]),
                          kin["phases"], canonical,
                          view_manifold=ViewManifold.fit(vggm.view_coefs_, views),
                          kinematic_manifold=kinematic,
                          visual_order=shortest_gait_tour(vggm.gait_coefs_),
                          visual_manifold=enforce_topology(vggm.gait_coefs_, kinematic.order),
                          gait_map=RBFGaitMap().fit(vggm.gait_coefs_, kggm.gait_coefs_),
                          elevation_deg=float(data.manifest["config"].get("elevation", 0.0)))
    steps.update()
    steps.close()
    return model
