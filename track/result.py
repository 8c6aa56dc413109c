"""The tracker's result folder: the contract between ``dualgait track``, ``evaluate`` and Blender.

A result folder holds

- ``result.npz``: per frame F the latent variables and their posterior spread
  (``phase``/``phase_std`` radians, ``view_deg``/``view_std`` degrees,
  ``shape_weights``/``shape_std`` (F, S), ``gait_angle``/``gait_std`` radians),
  ``valid`` (frames the likelihood used), the kinematics (``rotations``
  (F, J, 3, 3) local joint rotations of the reference skeleton; ``joints``
  (F, 15, 3) canonical joints in metres, hip at the origin, in the body frame:
  Y up, the walker facing +Z), and the global motion (``hip3d`` (F, 3) metres
  and ``heading`` (F,) radians about +Y, 0 = +Z; ``joints_world`` (F, 15, 3));
  these three are NaN without a calibrated camera. With one, ``K``, ``R``,
  ``t`` per frame (OpenCV convention, world to camera) and ``image_size``
  (width, height). ``meta`` is a JSON string (format, version, algorithm,
  settings, names, flagged frames and why);
- ``estimated.bvh``: the motion on the reference skeleton (Y up, file units of
  the training motions), which Blender's BVH importer reads;
- ``silhouettes/NNNNN.png``: the observed silhouettes, one per frame;
- ``latents.csv``: the latent variables as text;
- ``plots/``: PNG plots; and, after ``dualgait evaluate``, ``evaluation.json``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from dualgait.render.errors import DualgaitInputError
from dualgait.render.io import atomic_dir, atomic_imwrite, atomic_savez, atomic_write_text, package_version
from dualgait.render.motion.bvh import Skeleton, write_bvh
from dualgait.render.motion.kinematics import motion_from_rotations
from dualgait.render.motion.rotations import axis_rotation

if TYPE_CHECKING:
    from dualgait.track.algorithm1 import PassTrace

RESULT_FORMAT = "dualgait-track"
RESULT_VERSION = 1
ANKLE_HEIGHT_M = 0.08  # ankle joint above the floor, to stand an in-place estimate on the ground
_ARRAYS = ("phase", "phase_std", "view_deg", "view_std", "shape_weights", "shape_std", "gait_angle",
           "gait_std", "valid", "rotations", "joints", "hip3d", "heading")


def to_world(body: np.ndarray, hip: np.ndarray | None, heading: np.ndarray) -> np.ndarray:
    """Body-frame joints (F, J, 3) turned by ``heading`` (F,) about +Y and put at ``hip`` (F, 3),
    or left hip-relative when ``hip`` is None."""
    turned = np.einsum("fij,fkj->fki", axis_rotation("Y", heading), body)
    return turned if hip is None else turned + hip[:, None]


@dataclass(eq=False)
class TrackResult:
    """What the tracker estimated, frame by frame (see the module docstring for units)."""

    fps: float
    phase: np.ndarray
    phase_std: np.ndarray
    view_deg: np.ndarray
    view_std: np.ndarray
    shape_weights: np.ndarray
    shape_std: np.ndarray
    gait_angle: np.ndarray
    gait_std: np.ndarray
    valid: np.ndarray
    rotations: np.ndarray
    joints: np.ndarray
    hip3d: np.ndarray
    heading: np.ndarray
    skeleton: Skeleton
    unit_m: float
    joint_names: tuple[str, ...]
    meta: dict = field(default_factory=dict)
    camera: dict[str, np.ndarray] | None = None  # K, R, t, image_size when calibrated
    masks: np.ndarray | None = field(default=None, repr=False)  # (F, H, W) the observed silhouettes
    trace: "PassTrace | None" = field(default=None, repr=False)  # the final pass, for the SJD plot

    @property
    def n_frames(self) -> int:
        return len(self.phase)

    @property
    def calibrated(self) -> bool:
        return self.camera is not None

    @property
    def joints_world(self) -> np.ndarray:
        """Canonical joints (F, 15, 3) in the world: the body frame turned by heading, at the hip."""
        return to_world(self.joints, self.hip3d, self.heading)

    def save(self, folder: str | os.PathLike, *, plots: bool = True) -> Path:
        """Write the whole result folder (arrays, BVH, CSV, silhouettes, ``plots/``), built aside
        and moved in at once: a failure leaves ``folder`` as it was; a finished folder replaces
        an earlier result there (and its stale evaluation)."""
        from dualgait.track.plots import write_track_plots

        with atomic_dir(folder) as tmp:
            save_result(self, tmp, self.masks)
            if plots:
                write_track_plots(self, tmp / "plots", self.trace)
        return Path(folder)

    def to_bvh(self, path: str | os.PathLike) -> Path:
        """The estimated walk as BVH on the reference skeleton (Y up, the training motions' units)."""
        write_bvh(estimated_motion(self), path)
        return Path(path)

    def world_rotations(self) -> np.ndarray:
        """Local rotations with the heading put back into the root (F, J, 3, 3)."""
        rot = self.rotations.copy()
        root = int(np.flatnonzero(self.skeleton.parents < 0)[0])
        heading = np.where(np.isfinite(self.heading), self.heading, 0.0)
        rot[:, root] = axis_rotation("Y", heading) @ rot[:, root]
        return rot


def save_result(result: TrackResult, out: str | os.PathLike, masks: np.ndarray | None = None) -> Path:
    """Write the result folder (arrays, BVH, CSV and, given ``masks`` (F, H, W), silhouettes)."""
    out = Path(out)
    sk = result.skeleton
    meta = {"format": RESULT_FORMAT, "version": RESULT_VERSION, "dualgait": package_version(),
            "fps": result.fps, "frames": result.n_frames, "calibrated": result.calibrated,
            "unit_m": result.unit_m, "joint_names": list(result.joint_names),
            "skeleton_joints": list(sk.names), **result.meta}
    arrays = {name: getattr(result, name) for name in _ARRAYS}
    camera = result.camera or {}
    if masks is not None:
        sil = out / "silhouettes"
        sil.mkdir(parents=True, exist_ok=True)
        for stale in sil.glob("*.png"):
            stale.unlink()
        for i, m in enumerate(masks):
            atomic_imwrite(sil / f"{i:05d}.png", m.astype(np.uint8) * 255)
    write_bvh(estimated_motion(result), out / "estimated.bvh")
    atomic_write_text(out / "latents.csv", _latents_csv(result, meta.get("shape_names")))
    atomic_savez(out / "result.npz", meta=np.array(json.dumps(meta)), fps=np.float64(result.fps),
                 joints_world=result.joints_world, joint_names=np.array(result.joint_names),
                 offsets=sk.offsets, parents=sk.parents,
                 channels=np.array([" ".join(c) for c in sk.channels]), **arrays, **camera)
    return out


def estimated_motion(result: TrackResult):
    """The estimate as a BVH motion; uncalibrated, in place with the lowest ankle an ankle's
    height above the floor."""
    hip = np.where(np.isfinite(result.hip3d), result.hip3d, 0.0)
    if not result.calibrated:
        hip = np.zeros((result.n_frames, 3))
        hip[:, 1] = ANKLE_HEIGHT_M - np.min(result.joints[..., 1])
    return motion_from_rotations(result.skeleton, result.world_rotations(), 1.0 / result.fps,
                                 root_positions=hip / result.unit_m, source="estimated")


def _latents_csv(result: TrackResult, shape_names: list[str] | None) -> str:
    names = shape_names or [f"shape{j}" for j in range(result.shape_weights.shape[1])]
    head = ["frame", "valid", "phase", "phase_std", "view_deg", "view_std", "gait_angle", "gait_std"]
    lines = [",".join(head + [f"w_{n}" for n in names])]
    for f in range(result.n_frames):
        row = [str(f), str(int(result.valid[f]))] + [f"{getattr(result, k)[f]:.5f}" for k in head[2:]]
        lines.append(",".join(row + [f"{w:.4f}" for w in result.shape_weights[f]]))
    return "\n".join(lines) + "\n"


def load_result(folder: str | os.PathLike) -> TrackResult:
    """Read a result folder written by :func:`save_result`; refuse another format or version."""
    folder = Path(folder)
    path = folder / "result.npz"
    if not path.is_file():
        raise DualgaitInputError(folder, "not a dualgait result folder (no result.npz)")
    try:
        with np.load(path, allow_pickle=False) as d:
            arrays = {k: d[k] for k in d.files}
        meta = json.loads(str(arrays["meta"]))
    except (OSError, ValueError, KeyError, EOFError) as err:
        raise DualgaitInputError(path, f"unreadable result ({err})") from None
    if meta.get("format") != RESULT_FORMAT or meta.get("version") != RESULT_VERSION:
        raise DualgaitInputError(path, f"result format {meta.get('format')} v{meta.get('version')} is "
                                 f"not {RESULT_FORMAT} v{RESULT_VERSION}")
    try:
        sk = Skeleton(tuple(meta["skeleton_joints"]), arrays["parents"], arrays["offsets"],
                      tuple(tuple(c.split()) for c in arrays["channels"]), ())
        camera = {k: arrays[k] for k in ("K", "R", "t", "image_size")} if "K" in arrays else None
        return TrackResult(float(arrays["fps"]), **{k: arrays[k] for k in _ARRAYS}, skeleton=sk,
                           unit_m=float(meta["unit_m"]), joint_names=tuple(meta["joint_names"]),
                           meta=meta, camera=camera)
    except KeyError as err:
        raise DualgaitInputError(path, f"corrupted result: missing {err}") from None
