"""Errors of a tracking result against the truth of a rendered sequence (Section VII).

The kinematic truth is the source motion's own joints (``source_body`` of a
sequence's truth), as the paper's is HumanEva's motion capture; the
rendered character only carries it into the images. The skeleton mapping:
the estimate lives on the model's reference skeleton;
before ERR-I and ERR-II every canonical bone (each of the 15 joints to its
parent in :data:`render.motion.skeletons.CANONICAL_PARENTS`) keeps the estimated direction and takes
the subject's length (the median over the true frames), as the paper's
"scale/skeleton mappings". ERR-I is the mean joint distance, in mm, with the
hips aligned and both in their body frames (the walker facing +Z); ERR-II
the distance in the world. MPJPE (root-aligned, world orientation) and
PA-MPJPE (per-frame similarity Procrustes) use the unmapped estimate, as
HumanEva reporting does. The lower error bound (LEB) searches the
kinematic gait manifold and the pose circle for the same mapped joints,
like :func:`model.lowerbound.lower_bound` on the truth itself.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dualgait.model.dual import DualGaitModel, canonical_indices
from dualgait.model.lowerbound import best_on_grid, grid_kinematics, search_grid
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.rotations import axis_rotation
from dualgait.render.motion.skeletons import CANONICAL_JOINTS, CANONICAL_PARENT_INDEX
from dualgait.track.circular import TAU, angle_diff
from dualgait.track.result import TrackResult, to_world


@dataclass(frozen=True, eq=False)
class Truth:
    """The parts of a sequence's ``truth.npz`` the evaluation reads."""

    joints: np.ndarray  # (F, 15, 3) world, metres
    hip3d: np.ndarray
    heading: np.ndarray
    view_deg: np.ndarray
    cycles: np.ndarray  # (C, 2) [start, end) frames of true gait cycles
    fps: float
    source_body: np.ndarray | None = None  # (F, 15, 3) the source motion's own joints

    @property
    def body(self) -> np.ndarray:
        """Hip-relative joints in the body frame: the source motion's where known, else the character's."""
        if self.source_body is not None:
            return self.source_body
        return to_body_frame(self.joints, self.hip3d, self.heading)

    @property
    def world(self) -> np.ndarray:
        """World joints (F, 15, 3): :attr:`body` at the true hip and heading."""
        return to_world(self.body, self.hip3d, self.heading)

    def frames(self, start: int, stop: int) -> "Truth":
        """The truth of video frames [start, stop), frame ``start`` first: a person followed in a
        video is tracked from their first to their last frame. True gait cycles wholly inside
        are kept (re-counted from ``start``)."""
        n = len(self.joints)
        if not 0 <= start < stop <= n:
            raise ValueError(f"frames [{start}, {stop}) are not within the truth's {n}")
        inside = (self.cycles[:, 0] >= start) & (self.cycles[:, 1] <= stop)
        cut = slice(start, stop)
        return Truth(self.joints[cut], self.hip3d[cut], self.heading[cut], self.view_deg[cut],
                     self.cycles[inside] - start, self.fps,
                     None if self.source_body is None else self.source_body[cut])


def load_truth(path: str | os.PathLike) -> Truth:
    """A sequence's ``truth.npz``; shapes and finite numbers checked, at least one true gait cycle."""
    from dualgait.render.io import load_npz, require_finite
    from dualgait.render.sequence import check_sequence

    path = Path(path)
    if path.name == "truth.npz":
        check_sequence(path.parent)  # a render sequence's truth: only of a finished render
    d = load_npz(path, ("joint_names", "joints", "hip3d", "heading", "view_deg", "cycles", "fps"),
                 optional=("source_body",), max_bytes=1 << 30, what="a sequence truth file")
    names = tuple(str(n) for n in d["joint_names"].reshape(-1))
    n = len(d["joints"])
    if names != CANONICAL_JOINTS or d["joints"].shape != (n, 15, 3) or n < 1:
        raise DualgaitInputError(path, "joints are not the 15 canonical joints")
    if d["hip3d"].shape != (n, 3) or d["heading"].shape != (n,) or d["view_deg"].shape != (n,) or (
            "source_body" in d and d["source_body"].shape != (n, 15, 3)):
        raise DualgaitInputError(path, "per-frame arrays disagree in length")
    if d["fps"].size != 1 or d["fps"].dtype.kind not in "iuf" or d["cycles"].size % 2 or \
            d["cycles"].dtype.kind not in "iuf":
        raise DualgaitInputError(path, "fps is not one number or cycles are not (start, end) pairs")
    require_finite(path, d, "joints", "hip3d", "heading", "view_deg", "cycles", "fps", "source_body")
    cycles = d["cycles"].reshape(-1, 2)
    fps = float(d["fps"].reshape(-1)[0])
    if not 0 < fps <= 10_000:
        raise DualgaitInputError(path, f"fps {fps} is not within (0, 10000]")
    for key in ("joints", "hip3d", "source_body", "heading", "view_deg"):
        if key in d and (np.abs(d[key]) > 1e6).any():
            raise DualgaitInputError(path, f"{key} holds absurd values (beyond 1e6)")
    if len(cycles) == 0:
        raise DualgaitInputError(path, "holds no true gait cycle")
    if (cycles[:, 0] < 0).any() or (cycles[:, 1] > n).any() or (cycles[:, 0] >= cycles[:, 1]).any():
        raise DualgaitInputError(path, f"a gait cycle is not a [start, end) range within {n} frames")
    return Truth(d["joints"].astype(float), d["hip3d"].astype(float), d["heading"].astype(float),
                 d["view_deg"].astype(float), cycles.astype(float), fps,  # fractional frames
                 d["source_body"].astype(float) if "source_body" in d else None)


def aligned_truth(result: TrackResult, truth: Truth, truth_path: str | os.PathLike | None = None) -> Truth:
    """``truth`` cut to the video frames a result covers, where the result says which (a person
    followed from their first to their last frame); unchanged otherwise."""
    image = result.image or {}
    if "image_frames" not in image or len(truth.joints) == result.n_frames:
        return truth
    frames = np.asarray(image["image_frames"], np.int64)
    if len(frames) != result.n_frames or (np.diff(frames) != 1).any() or frames[0] < 0 or \
            frames[-1] >= len(truth.joints):
        raise DualgaitInputError(truth_path, f"the result covers video frames {frames[0]}-{frames[-1]}, "
                                 f"the truth {len(truth.joints)} frames")
    return truth.frames(int(frames[0]), int(frames[-1]) + 1)


def to_body_frame(joints: np.ndarray, hip: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """World joints (F, J, 3) -> hip at the origin, turned by -heading about +Y."""
    yaw = axis_rotation("Y", -heading)
    return np.einsum("fij,fkj->fki", yaw, joints - hip[:, None])


def bone_lengths(joints: np.ndarray) -> np.ndarray:
    """Median length (15,) of each canonical bone over the frames (0 for the hip)."""
    parent = np.array(CANONICAL_PARENT_INDEX)
    d = np.linalg.norm(joints - joints[:, np.maximum(parent, 0)], axis=-1)
    return np.where(parent < 0, 0.0, np.median(d, axis=0))


def map_skeleton(joints: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """The skeleton mapping: each bone keeps its direction and takes ``lengths`` (..., 15, 3)."""
    out = np.zeros_like(joints)
    for j, p in enumerate(CANONICAL_PARENT_INDEX):  # parents come first in CANONICAL_JOINTS
        if p < 0:
            out[..., j, :] = joints[..., j, :]
            continue
        bone = joints[..., j, :] - joints[..., p, :]
        out[..., j, :] = out[..., p, :] + bone / np.maximum(
            np.linalg.norm(bone, axis=-1, keepdims=True), 1e-9) * lengths[j]
    return out


def procrustes(est: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``est`` (F, J, 3) aligned to ``truth`` per frame by rotation, translation and scale."""
    a, b = est - est.mean(1, keepdims=True), truth - truth.mean(1, keepdims=True)
    u, s, vt = np.linalg.svd(np.einsum("fji,fjk->fik", a, b))
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, -1] *= d[:, None]
    s[:, -1] *= d
    rot = u @ vt
    scale = s.sum(1) / np.maximum((a ** 2).sum((1, 2)), 1e-12)
    return scale[:, None, None] * a @ rot + truth.mean(1, keepdims=True)


def true_phase(cycles: np.ndarray, n_frames: int) -> np.ndarray:
    """Phase per frame from the true cycles (0 at each left heel strike), extrapolated at the ends."""
    frames = np.arange(n_frames, dtype=float)
    starts = np.concatenate([cycles[:, 0], cycles[-1:, 1]])
    k = np.arange(len(starts), dtype=float)
    period = np.mean(np.diff(starts)) if len(starts) > 1 else 30.0
    cyc = np.interp(frames, starts, k, left=np.nan, right=np.nan)
    cyc = np.where(frames < starts[0], (frames - starts[0]) / period, cyc)
    cyc = np.where(frames > starts[-1], k[-1] + (frames - starts[-1]) / period, cyc)
    return np.mod(cyc * TAU, TAU)


def _joints(model: DualGaitModel, z: np.ndarray) -> np.ndarray:
    return model.space.positions(z)[..., canonical_indices(model), :]


def sequence_lower_bound(model: DualGaitModel, truth_body: np.ndarray, lengths: np.ndarray,
                         n_angles: int = 180, n_phases: int = 60) -> dict:
    """The LEB of a sequence: one best angle on the kinematic gait manifold, the best phase per frame.

    Also the per-frame optimum (angle and phase per frame), whose angle is the
    reference of the gait error.
    """
    angles, phases = search_grid(model, n_angles, n_phases)
    z = grid_kinematics(model, model.kinematic_manifold(angles), phases)
    syn = map_skeleton(_joints(model, z), lengths).astype(np.float32)  # (A, P, 15, 3)
    frame_err = np.empty((len(angles), n_phases, len(truth_body)), np.float32)
    for s in range(0, len(truth_body), 32):  # frames in chunks: (A, P, 32, 15) at a time
        t = truth_body[s:s + 32].astype(np.float32)
        frame_err[:, :, s:s + 32] = np.linalg.norm(syn[:, :, None] - t[None, None], axis=-1).mean(-1)
    a, best_phase, best = best_on_grid(frame_err)
    frames = np.arange(len(truth_body))
    return {"leb_mm": float(frame_err[a, best_phase[a], frames].mean() * 1000),
            "gait_angle": float(angles[a]),
            "per_frame_angle": angles[best // n_phases], "per_frame_phase": phases[best % n_phases],
            "per_frame_mm": frame_err.reshape(-1, len(truth_body))[best, frames] * 1000.0}


def mean_gait_oracle_mm(model: DualGaitModel, truth_body: np.ndarray, lengths: np.ndarray,
                        phase: np.ndarray) -> float:
    """The mean-gait oracle's ERR-I (mm): the training gaits' mean kinematics at the true ``phase``
    (F,), on the true bone ``lengths``, against the true body (F, 15, 3); what knowing pose and
    view but nothing of the walker's own gait gives."""
    coefs = model.kggm.gait_coefs_
    mean_kappa = np.broadcast_to(coefs.mean(axis=0), (len(phase), coefs.shape[1]))
    oracle = map_skeleton(_joints(model, model.kggm.synthesize(mean_kappa, phase)), lengths)
    return float(np.linalg.norm(oracle - truth_body, axis=-1).mean() * 1000)


def model_bounds(model: DualGaitModel, truth_body: np.ndarray, lengths: np.ndarray, cycles: np.ndarray
                 ) -> tuple[dict, np.ndarray, float]:
    """What a sequence allows under ``model``, whatever the tracker does: its LEB
    (:func:`sequence_lower_bound`), the true phase per frame from its ``cycles`` (at least one
    whole cycle) and the mean-gait oracle's ERR-I (mm, :func:`mean_gait_oracle_mm`)."""
    phase = true_phase(cycles, len(truth_body))
    return (sequence_lower_bound(model, truth_body, lengths), phase,
            mean_gait_oracle_mm(model, truth_body, lengths, phase))


def evaluate(result: TrackResult, truth: Truth, model: DualGaitModel | None = None,
             truth_path: str | os.PathLike | None = None) -> dict:
    """ERR-I, ERR-II, MPJPE, PA-MPJPE, view error and (with the model) LEB, oracle and gait error.

    A result of one person in a video (its ``image_frames`` name the video frames it covers)
    is scored against the truth of those frames; the model's measures need a whole true gait
    cycle among them.
    """
    truth = aligned_truth(result, truth, truth_path)
    if truth.joints.shape[0] != result.n_frames:
        raise DualgaitInputError(truth_path, f"the truth has {truth.joints.shape[0]} frames, the result "
                                 f"{result.n_frames}")
    tb = truth.body
    lengths = bone_lengths(tb)
    est = map_skeleton(result.joints, lengths)
    err1 = np.linalg.norm(est - tb, axis=-1) * 1000  # (F, 15)
    out = {"frames": result.n_frames, "valid_frames": int(result.valid.sum()),
           "joints": list(CANONICAL_JOINTS), "err1_mm": float(err1.mean()),
           "err1_per_joint_mm": err1.mean(axis=0).round(2).tolist()}
    view_err = np.abs(angle_diff(result.view_deg, truth.view_deg, 360.0))
    out["view_error_deg"] = float(view_err.mean())
    est_oriented = to_world(result.joints, None, result.heading if result.calibrated else truth.heading)
    true_rel = to_world(tb, None, truth.heading)
    out["mpjpe_mm"] = float(np.linalg.norm(est_oriented - true_rel, axis=-1).mean() * 1000)
    out["pa_mpjpe_mm"] = float(np.linalg.norm(procrustes(result.joints, tb) - tb, axis=-1).mean() * 1000)
    per_frame = {"err1_mm": err1.mean(axis=1), "view_err_deg": view_err}
    if result.calibrated:
        world = to_world(est, result.hip3d, result.heading)
        err2 = np.linalg.norm(world - truth.world, axis=-1).mean(axis=1) * 1000
        out["err2_mm"] = float(err2.mean())
        out["hip_error_mm"] = float(np.linalg.norm(result.hip3d - truth.hip3d, axis=-1).mean() * 1000)
        out["heading_error_deg"] = float(np.degrees(np.abs(angle_diff(result.heading, truth.heading))).mean())
        per_frame["err2_mm"] = err2
    if model is not None and len(truth.cycles):  # the true phase needs a whole true cycle
        lb, phase, oracle_mm = model_bounds(model, tb, lengths, truth.cycles)
        est_angle = model.kinematic_manifold.project(model.kappa_of_angle(result.gait_angle))
        gait_err = np.degrees(np.abs(angle_diff(est_angle, lb["per_frame_angle"])))
        out.update({"leb_mm": lb["leb_mm"], "leb_per_frame_mm": float(lb["per_frame_mm"].mean()),
                    "oracle_mean_gait_mm": oracle_mm,
                    "gait_error_deg": float(gait_err.mean()),
                    "phase_error_deg": float(np.degrees(np.abs(angle_diff(result.phase, phase))).mean())})
        out["err1_over_leb"] = out["err1_mm"] / out["leb_mm"]
        per_frame.update({"leb_mm": lb["per_frame_mm"], "leb_gait_angle": lb["per_frame_angle"],
                          "gait_err_deg": gait_err, "true_phase": phase,
                          "gait_angle_kinematic": est_angle})
    out["per_frame"] = {k: np.asarray(v, float).round(4).tolist() for k, v in per_frame.items()}
    return out


def write_evaluation(result: TrackResult, truth: Truth, model: DualGaitModel | None,
                     folder: str | os.PathLike, truth_path: str | os.PathLike | None = None) -> dict:
    """Evaluate, write ``evaluation.json`` and the plots that need the truth into a result folder."""
    from dualgait.render.io import atomic_write_text
    from dualgait.track.plots import plot_errors, plot_latents, plot_skeletons

    truth = aligned_truth(result, truth, truth_path)
    report = evaluate(result, truth, model, truth_path)
    if truth_path is not None:
        report["truth"] = str(truth_path)
    folder = Path(folder)
    plots = folder / "plots"
    plots.mkdir(parents=True, exist_ok=True)
    plot_errors(report, plots / "errors.png")
    plot_latents(result, plots / "latents.png", report, truth.view_deg)
    plot_skeletons(map_skeleton(result.joints, bone_lengths(truth.body)), truth.body, plots / "skeletons.png")
    atomic_write_text(folder / "evaluation.json", json.dumps(json_safe(report), indent=1) + "\n")
    return report


def json_safe(value):
    """``value`` with every NaN or infinity replaced by None, for strict JSON."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def format_evaluation(report: dict) -> str:
    """A short text table of the evaluation."""
    rows = [("ERR-I (mm)", "err1_mm"), ("LEB (mm)", "leb_mm"), ("ERR-I / LEB", "err1_over_leb"),
            ("mean-gait oracle (mm)", "oracle_mean_gait_mm"), ("ERR-II (mm)", "err2_mm"),
            ("MPJPE (mm)", "mpjpe_mm"), ("PA-MPJPE (mm)", "pa_mpjpe_mm"),
            ("view error (deg)", "view_error_deg"), ("gait error (deg)", "gait_error_deg"),
            ("phase error (deg)", "phase_error_deg"), ("hip error (mm)", "hip_error_mm"),
            ("heading error (deg)", "heading_error_deg")]
    lines = [f"{report['frames']} frames, {report['valid_frames']} used"]
    lines += [f"{label:24s}{report[key]:10.2f}" for label, key in rows if key in report]
    lines.append("ERR-I per joint (mm): " + ", ".join(
        f"{j} {v:.1f}" for j, v in zip(report["joints"], report["err1_per_joint_mm"])))
    return "\n".join(lines)
