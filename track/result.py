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
  (width, height). Where the footage is known (a video or an image folder):
  ``image_frames`` (F,) its frame of each result frame, ``image_offset`` (F, 2)
  where silhouette pixel (0, 0) lies in it, and the person there:
  ``image_box`` (F, 4) x0 y0 x1 y1, ``image_hip`` (F, 2), ``image_height``
  (F,) pixels, NaN where not measured; meta ``source`` names the footage
  (``relative`` to the result folder, tried first, and ``path``). Without a
  calibration a fitted camera then places the estimate on the person
  (:mod:`track.placement`): ``fit_K``, ``fit_R``, ``fit_t`` (one static
  camera), ``fit_hip3d``, ``fit_heading``, ``fit_joints_world`` (the walk on its
  ground), described by meta ``placement``. Where the tracker had a view prior
  (a calibration's geometric view, a static camera's image motion, the view
  scan of pre-cropped silhouettes: meta ``view_prior`` says which),
  ``view_prior_deg`` (F,) its centre and ``view_prior_std`` (F,) its spread in
  degrees as the filter used it (live and calibrated, widened by the walking
  direction's), NaN on the frames without one, frames not used included. ``meta`` is a JSON string (format,
  version, algorithm, settings, names, flagged frames and why);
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
IMAGE_ARRAYS = ("image_frames", "image_offset", "image_box", "image_hip", "image_height")  # the footage
FIT_ARRAYS = ("fit_K", "fit_R", "fit_t", "fit_hip3d", "fit_heading", "fit_joints_world")  # fitted camera
PRIOR_ARRAYS = ("view_prior_deg", "view_prior_std")  # the view prior the tracker was given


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
    image: dict[str, np.ndarray] | None = None  # image_* arrays: the person in the footage
    placement: dict[str, np.ndarray] | None = None  # fit_* arrays: the fitted camera's placement
    view_prior: dict[str, np.ndarray] | None = None  # view_prior_* arrays: the prior on the view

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
            save_result(self, tmp, self.masks, final=folder)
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


def save_result(result: TrackResult, out: str | os.PathLike, masks: np.ndarray | None = None, *,
                final: str | os.PathLike | None = None) -> Path:
    """Write the result folder (arrays, BVH, CSV and, given ``masks`` (F, H, W), silhouettes);
    the footage's relative path is taken from ``final`` (where the folder ends up; default ``out``)."""
    out = Path(out)
    sk = result.skeleton
    meta = {"format": RESULT_FORMAT, "version": RESULT_VERSION, "dualgait": package_version(),
            "fps": result.fps, "frames": result.n_frames, "calibrated": result.calibrated,
            "unit_m": result.unit_m, "joint_names": list(result.joint_names),
            "skeleton_joints": list(sk.names), **result.meta}
    if isinstance(meta.get("source"), dict):
        where = Path(final if final is not None else out).resolve()
        meta["source"] = {**meta["source"], "relative": Path(os.path.relpath(meta["source"]["path"],
                                                                              where)).as_posix()}
    arrays = {name: getattr(result, name) for name in _ARRAYS}
    camera = {**(result.camera or {}), **(result.image or {}), **(result.placement or {}),
              **(result.view_prior or {})}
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
    """Read a result folder written by :func:`save_result`; refuse another format, version or damage."""
    from dualgait.render.io import load_npz, require_finite

    folder = Path(folder)
    path = folder / "result.npz"
    if not path.is_file():
        raise DualgaitInputError(folder, "not a dualgait result folder (no result.npz)")
    arrays = load_npz(path, ("meta", "fps", "joint_names", "offsets", "parents", "channels") + _ARRAYS,
                      optional=("K", "R", "t", "image_size", "joints_world") + IMAGE_ARRAYS + FIT_ARRAYS
                      + PRIOR_ARRAYS,
                      max_bytes=2 << 30,
                      what="a dualgait result")
    try:
        meta = json.loads(str(arrays["meta"]))
    except ValueError:
        raise DualgaitInputError(path, "corrupted result: meta is not JSON") from None
    if not isinstance(meta, dict):
        raise DualgaitInputError(path, "corrupted result: meta is not a JSON object")
    if meta.get("format") != RESULT_FORMAT or meta.get("version") != RESULT_VERSION:
        raise DualgaitInputError(path, f"result format {meta.get('format')!r} version "
                                 f"{meta.get('version')!r} is not {RESULT_FORMAT!r} version "
                                 f"{RESULT_VERSION!r}")
    if [str(x) for x in arrays["joint_names"].reshape(-1)] != list(meta.get("joint_names", [])):
        raise DualgaitInputError(path, "corrupted result: joint_names disagree with meta")
    n = arrays["phase"].shape[0] if arrays["phase"].ndim == 1 else -1
    _check_result_arrays(path, arrays, n)
    require_finite(path, arrays, "fps", "offsets", *(k for k in _ARRAYS if k not in ("hip3d", "heading")))
    for key in ("offsets",) + _ARRAYS:  # hip3d and heading are NaN without a camera
        a = arrays[key]
        if a.dtype.kind == "f" and (np.isinf(a).any() or (np.abs(np.nan_to_num(a)) > 1e6).any()):
            raise DualgaitInputError(path, f"corrupted result: {key} holds infinite or absurd (> 1e6) "
                                     "values")
    try:
        sk = Skeleton(tuple(str(x) for x in meta["skeleton_joints"]), arrays["parents"].astype(int),
                      arrays["offsets"], tuple(tuple(str(c).split()) for c in arrays["channels"]), ())
        _check_parents(path, sk.parents)
        camera = {k: arrays[k] for k in ("K", "R", "t", "image_size")} if "K" in arrays else None
        if camera is not None and ("R" not in arrays or "t" not in arrays):
            raise DualgaitInputError(path, "corrupted result: K without R and t")
        fps, unit = float(arrays["fps"]), float(meta["unit_m"])
        if arrays["fps"].dtype.kind not in "iuf" or not (0 < fps <= 10_000 and 0 < unit <= 1e3):
            raise DualgaitInputError(path, "corrupted result: fps not within (0, 10000] or unit_m "
                                     "not within (0, 1000]")
        image, placement, prior = (_group(path, arrays, keys) for keys in (IMAGE_ARRAYS, FIT_ARRAYS,
                                                                          PRIOR_ARRAYS))
        return TrackResult(fps, **{k: arrays[k] for k in _ARRAYS}, skeleton=sk,
                           unit_m=unit, joint_names=tuple(str(x) for x in meta["joint_names"]),
                           meta=meta, camera=camera, image=image, placement=placement, view_prior=prior)
    except DualgaitInputError:
        raise
    except KeyError as err:
        raise DualgaitInputError(path, f"corrupted result: missing {err}") from None
    except (TypeError, ValueError) as err:
        raise DualgaitInputError(path, f"corrupted result: {err}") from None


def _group(path: Path, arrays: dict[str, np.ndarray], keys: tuple[str, ...]) -> dict[str, np.ndarray] | None:
    """The optional arrays ``keys`` (saved together or not at all), None where none is there."""
    present = [k for k in keys if k in arrays]
    if not present:
        return None
    if len(present) < len(keys):
        missing = next(k for k in keys if k not in arrays)
        raise DualgaitInputError(path, f"corrupted result: {present[0]} without {missing}")
    return {k: arrays[k] for k in keys}


def _check_result_arrays(path: Path, a: dict[str, np.ndarray], n: int) -> None:
    """Every per-frame array has the frame count ``n`` and its expected trailing shape."""
    j = a["parents"].shape[0] if a["parents"].ndim == 1 else -1
    s = a["shape_weights"].shape[1] if a["shape_weights"].ndim == 2 else -1
    want = {"phase": (n,), "phase_std": (n,), "view_deg": (n,), "view_std": (n,),
            "shape_weights": (n, s), "shape_std": (n, s), "gait_angle": (n,), "gait_std": (n,),
            "valid": (n,), "rotations": (n, j, 3, 3), "joints": (n, 15, 3), "hip3d": (n, 3),
            "heading": (n,), "offsets": (j, 3), "channels": (j,), "fps": ()}
    for key, shape in want.items():
        if n < 1 or j < 1 or s < 1 or a[key].shape != shape:
            raise DualgaitInputError(path, f"corrupted result: {key} has shape {a[key].shape}, "
                                     f"expected {shape} for {n} frames")
    optional = {"image_frames": (n,), "image_offset": (n, 2), "image_box": (n, 4), "image_hip": (n, 2),
                "image_height": (n,), "fit_K": (3, 3), "fit_R": (3, 3), "fit_t": (3,), "fit_hip3d": (n, 3),
                "fit_heading": (n,), "fit_joints_world": (n, 15, 3), "view_prior_deg": (n,),
                "view_prior_std": (n,)}
    for key, shape in optional.items():
        if key in a and a[key].shape != shape:
            raise DualgaitInputError(path, f"corrupted result: {key} has shape {a[key].shape}, "
                                     f"expected {shape} for {n} frames")
    if "K" in a and (a["K"].shape not in ((n, 3, 3), (1, 3, 3), (3, 3))):
        raise DualgaitInputError(path, f"corrupted result: K has shape {a['K'].shape}")


def _check_parents(path: Path, parents: np.ndarray) -> None:
    """Parents in range and before their children (so acyclic), as save_result writes them."""
    idx = np.arange(len(parents))
    if (parents < -1).any() or (parents >= idx).any() or parents[0] != -1:
        raise DualgaitInputError(path, "corrupted result: the skeleton's parents are out of order, "
                                 "out of range or cyclic")
