"""The lower error bound of KGGM for a new person's walk (Section VII-B, Table I).

Joint positions come from forward kinematics of the synthesized angles on the
subject's own skeleton (bone offsets from their BVH), with the hip at the
origin and the heading removed as in the local motion; the error is then the
model's, not the bone lengths'. ERR-I is the mean distance over the 15
canonical joints, in millimetres.
"""

from __future__ import annotations

import os

import numpy as np
from dualgait.model.dual import KinematicModel, canonical_indices
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.fk import motion_unit
from dualgait.render.motion.skeletons import CANONICAL_JOINTS
from dualgait.render.motion.walks import load_walk


def _hip_relative(model: KinematicModel, rot: np.ndarray, offsets_m: np.ndarray) -> np.ndarray:
    """Canonical joint positions (..., 15, 3) of local rotations on given offsets (metres)."""
    return model.space.joint_positions(rot, offsets_m)[..., canonical_indices(model), :]


def _errors(syn: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per-joint distances (A, P, F, J) between synthesized (A, P, J, 3) and true (F, J, 3)."""
    return np.linalg.norm(syn[:, :, None] - truth[None, None], axis=-1)


def search_grid(model: KinematicModel, n_angles: int, n_phases: int) -> tuple[np.ndarray, np.ndarray]:
    """The search's gait angles (``n_angles`` evenly, plus the training gaits' own, so the bound is
    never above the best training gait) and pose phases."""
    angles = np.sort(np.concatenate([np.linspace(0, 2 * np.pi, n_angles, endpoint=False),
                                     model.kinematic_manifold.knots]))
    return angles, np.linspace(0, 2 * np.pi, n_phases, endpoint=False)


def grid_kinematics(model: KinematicModel, kappas: np.ndarray, phases: np.ndarray) -> np.ndarray:
    """KGGM vectors z (A, P, k) of every gait coefficient (A, r) at every phase (P,)."""
    shape = (len(kappas), len(phases))
    return model.kggm.synthesize(np.broadcast_to(kappas[:, None], shape + kappas.shape[1:]),
                                 np.broadcast_to(phases, shape))


def best_on_grid(frame_err: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """For errors (A, P, F): the gait whose best phase per frame fits best in mean, the best phase
    per gait and frame (A, F), and the per-frame optimum over both (F,), as a flat index A x P."""
    best_phase = frame_err.argmin(axis=1)
    per_gait = np.take_along_axis(frame_err, best_phase[:, None], axis=1)[:, 0].mean(axis=1)
    return int(np.argmin(per_gait)), best_phase, frame_err.reshape(-1, frame_err.shape[-1]).argmin(axis=0)


def lower_bound(model: KinematicModel, motion: str | os.PathLike, n_angles: int = 180,
                n_phases: int = 60) -> dict:
    """ERR-I of (a) the best training gait, (b) the manifold optimum (LEB), (c) the mean gait.

    The search runs over ``n_angles`` gait angles on the kinematic manifold plus
    the training gaits' own angles (so the LEB is never above row (a)) and, for
    every frame, ``n_phases`` poses.
    """
    walk = load_walk(motion, n_poses=len(model.phases))
    sk = model.space.skeleton
    if walk.motion.skeleton.names != sk.names:
        raise DualgaitInputError(motion, "the motion's skeleton is not the model's training layout")
    if not walk.cycles:
        raise DualgaitInputError(motion, "motion has no walking cycle")
    unit = motion_unit(walk.motion)
    offsets = walk.motion.skeleton.offsets * unit
    truth = np.concatenate([_hip_relative(model, c.motion.local_rotations(), offsets)
                            for c in walk.cycles])  # (F, 15, 3)
    angles, phases = search_grid(model, n_angles, n_phases)
    kappas = {"training": model.kggm.gait_coefs_, "manifold": model.kinematic_manifold(angles),
              "mean": model.kggm.gait_coefs_.mean(axis=0, keepdims=True)}
    rows, per_frame = {}, None
    for name, kap in kappas.items():
        z = grid_kinematics(model, kap, phases)
        syn = _hip_relative(model, model.space.decode(z), offsets)  # (A, P, 15, 3)
        err = _errors(syn, truth)  # (A, P, F, J)
        frame_err = err.mean(axis=-1)  # (A, P, F)
        a, best_phase, best = best_on_grid(frame_err)
        joints = err[a, best_phase[a], np.arange(truth.shape[0])].mean(axis=0) * 1000
        rows[name] = {"gait": a, "per_joint_mm": joints.round(2).tolist(),
                      "mean_mm": round(float(joints.mean()), 2)}
        if name == "manifold":
            rows[name]["gait_angle"] = float(angles[a])
            per_frame = {"gait_angle": angles[best // n_phases].round(4).tolist(),
                         "phase": phases[best % n_phases].round(4).tolist(),
                         "err_mm": (frame_err.reshape(-1, truth.shape[0]).min(axis=0) * 1000)
                         .round(2).tolist()}
    rows["training"]["gait_name"] = model.gait_names[rows["training"]["gait"]]
    return {"motion": os.fspath(motion), "joints": list(CANONICAL_JOINTS), "frames": int(truth.shape[0]),
            "cycles": len(walk.cycles), "rows": rows, "per_frame": per_frame}


def format_table(result: dict) -> str:
    """Table-I-like text: one row per gait choice, one column per joint, ERR-I in mm."""
    names = {"training": "(a) best training gait", "manifold": "(b) KGGM manifold (LEB)",
             "mean": "(c) mean training gait"}
    head = f"{'':26s}" + "".join(f"{j:>10s}" for j in result["joints"]) + f"{'mean':>10s}"
    lines = [f"{result['motion']}: {result['frames']} frames in {result['cycles']} cycles, "
             "ERR-I (mm) on the subject's own skeleton", head]
    for key, label in names.items():
        r = result["rows"][key]
        lines.append(f"{label:26s}" + "".join(f"{v:10.1f}" for v in r["per_joint_mm"])
                     + f"{r['mean_mm']:10.1f}")
    return "\n".join(lines)


def leave_one_gait_out(paths: list[str | os.PathLike]) -> tuple[list[str], np.ndarray]:
    """For each walk with a cycle: KGGM fitted to the others' first cycles, then its bounds.

    Returns the held-out names and their (a), (b), (c) mean ERR-I rows (n, 3) in mm.
    """
    from dualgait.model.fit import fit_kinematic_model

    walks = {os.fspath(p): load_walk(p) for p in paths}
    names = [p for p, w in walks.items() if w.cycles]
    rows = []
    for held in names:
        others = [n for n in names if n != held]
        km = fit_kinematic_model([walks[n].cycles[0] for n in others], names=others)
        r = lower_bound(km, held)["rows"]
        rows.append([r["training"]["mean_mm"], r["manifold"]["mean_mm"], r["mean"]["mean_mm"]])
    return names, np.array(rows)
