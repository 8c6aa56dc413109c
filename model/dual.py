"""The dual gait model: KGGM, VGGM, their manifolds and the map, in one object and file.

A gait angle ``nu`` on the visual gait manifold gives the visual gait
coefficient (VGGM), which maps (Eq. 10) and projects (Eq. 11) onto the
kinematic gait manifold, whose coefficient gives kinematics (KGGM, Eq. 3).
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dualgait.model.gait_map import RBFGaitMap, project_to_manifold
from dualgait.model.kggm import KGGM, KinematicSpace
from dualgait.model.manifold import ViewManifold, closed_spline_manifold, enforce_topology, shortest_gait_tour
from dualgait.model.vggm import VGGM
from dualgait.render.errors import DualgaitInputError
from dualgait.render.io import atomic_savez
from dualgait.render.motion.bvh import Skeleton
from dualgait.render.motion.skeletons import CANONICAL_JOINTS

MODEL_FORMAT = "dualgait-model"
MODEL_VERSION = 1


def canonical_indices(model: "KinematicModel | DualGaitModel") -> list[int]:
    """Where the 15 canonical joints stand in the model's training skeleton."""
    names = model.space.skeleton.names
    return [names.index(model.canonical_map[j]) for j in CANONICAL_JOINTS]


@dataclass(eq=False)
class KinematicModel:
    """KGGM with its kinematic space and kinematic gait manifold (what ERR-I bounds need)."""

    kggm: KGGM
    space: KinematicSpace
    gait_names: list[str]
    phases: np.ndarray
    canonical_map: dict[str, str]

    def __post_init__(self) -> None:
        self.kinematic_order = shortest_gait_tour(self.kggm.gait_coefs_)
        self.kinematic_manifold = closed_spline_manifold(self.kggm.gait_coefs_, self.kinematic_order)


@dataclass(eq=False)
class DualGaitModel:
    """Everything the tracker needs, fitted; save with :meth:`save`, read with :func:`load_model`."""

    kggm: KGGM
    vggm: VGGM
    space: KinematicSpace
    view_angles: np.ndarray  # degrees of the training views
    shape_names: list[str]
    gait_names: list[str]
    appearance_shape: tuple[int, int]
    phases: np.ndarray
    canonical_map: dict[str, str]  # canonical joint -> training skeleton joint

    def __post_init__(self) -> None:
        self.view_manifold = ViewManifold.fit(self.vggm.view_coefs_, self.view_angles)
        self.kinematic_order = shortest_gait_tour(self.kggm.gait_coefs_)
        self.kinematic_manifold = closed_spline_manifold(self.kggm.gait_coefs_, self.kinematic_order)
        self.visual_order = shortest_gait_tour(self.vggm.gait_coefs_)  # before enforcement
        self.visual_manifold = enforce_topology(self.vggm.gait_coefs_, self.kinematic_order)
        self.gait_map = RBFGaitMap().fit(self.vggm.gait_coefs_, self.kggm.gait_coefs_)

    @property
    def n_gaits(self) -> int:
        return len(self.gait_names)

    def gait_angle_of(self, gait: int) -> float:
        """The visual-manifold angle of training gait ``gait``."""
        return self.visual_manifold.nu_of(gait)

    def kappa_of_angle(self, nu: np.ndarray | float) -> np.ndarray:
        """Visual gait angle -> kinematic gait coefficient (Eq. 10, then Eq. 11)."""
        return project_to_manifold(self.gait_map(self.visual_manifold(nu)), self.kinematic_manifold)[0]

    def kinematics(self, nu: np.ndarray | float, phase: np.ndarray) -> np.ndarray:
        """KGGM vectors z (..., k) for visual gait angles and pose phases (broadcast)."""
        kappa = self.kappa_of_angle(nu)
        kappa = np.broadcast_to(kappa, np.broadcast(np.asarray(phase)[..., None], kappa).shape)
        return self.kggm.synthesize(kappa, phase)

    def appearance(self, view_deg: float, shape_weights: np.ndarray, nu: float,
                   phase: np.ndarray) -> np.ndarray:
        """VGGM appearances (..., d) at a view angle, shape weights (simplex), gait angle, phases."""
        shape = np.asarray(shape_weights, float) @ self.vggm.shape_coefs_
        return self.vggm.synthesize(self.view_manifold(view_deg), shape, self.visual_manifold(nu), phase)

    def save(self, path: str | os.PathLike) -> None:
        """One versioned ``.npz``; :func:`load_model` checks version and shapes."""
        k, v, sp = self.kggm, self.vggm, self.space
        meta = {"format": MODEL_FORMAT, "version": MODEL_VERSION,
                "kggm": {"n_centers": k.n_centers, "width": k.width, "reg": k.reg,
                         "gait_rank": k.gait_rank},
                "vggm": {"n_centers": v.n_centers, "width": v.width, "reg": v.reg,
                         "ranks": list(v.ranks), "pixel_rank": v.pixel_rank,
                         "random_state": v.random_state},
                "shape_names": self.shape_names, "gait_names": self.gait_names,
                "appearance_shape": list(self.appearance_shape), "form": sp.form,
                "unit_m": sp.unit_m, "canonical_map": self.canonical_map,
                "joint_names": list(sp.skeleton.names),
                "joint_channels": [" ".join(c) for c in sp.skeleton.channels]}
        atomic_savez(path, meta=np.array(json.dumps(meta)),
                     kggm_core=k.core_, kggm_gait_coefs=k.gait_coefs_, kggm_mappings=k.mappings_,
                     kggm_singular_values=k.singular_values_,
                     vggm_core=v.core_, vggm_view_coefs=v.view_coefs_,
                     vggm_shape_coefs=v.shape_coefs_, vggm_gait_coefs=v.gait_coefs_,
                     vggm_pixel_basis=v.pixel_basis_,
                     reference=sp.reference, offsets=sp.skeleton.offsets,
                     parents=sp.skeleton.parents,
                     end_site_parents=np.array([p for p, _ in sp.skeleton.end_sites], dtype=int),
                     end_site_offsets=np.array([o for _, o in sp.skeleton.end_sites]).reshape(-1, 3),
                     view_angles=self.view_angles, phases=self.phases)


_SHAPES = {  # array -> how its shape follows from the others
    "kggm_core": lambda a: (a["kggm_gait_coefs"].shape[1],) + a["kggm_mappings"].shape[1:],
    "vggm_core": lambda a: (a["vggm_view_coefs"].shape[1], a["vggm_shape_coefs"].shape[1],
                            a["vggm_gait_coefs"].shape[1]) + a["vggm_core"].shape[3:],
    "vggm_pixel_basis": lambda a: (a["vggm_pixel_basis"].shape[0], a["vggm_core"].shape[-1]),
    "reference": lambda a: (a["offsets"].shape[0], 3, 3),
    "view_angles": lambda a: (a["vggm_view_coefs"].shape[0],),
}


def load_model(path: str | os.PathLike) -> DualGaitModel:
    """Read a model file; refuse another format or version, or arrays of inconsistent shape."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as d:
            arrays = {k: d[k] for k in d.files}
        meta = json.loads(str(arrays.pop("meta")))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
        raise DualgaitInputError(path, f"not a dualgait model file ({err})") from None
    if not isinstance(meta, dict):
        raise DualgaitInputError(path, "not a dualgait model file (bad metadata)")
    if meta.get("format") != MODEL_FORMAT or meta.get("version") != MODEL_VERSION:
        raise DualgaitInputError(path, f"model format {meta.get('format')} v{meta.get('version')}"
                                 f" is not {MODEL_FORMAT} v{MODEL_VERSION}; refit it")
    try:
        for name, expected in _SHAPES.items():
            if arrays[name].shape != expected(arrays):
                raise DualgaitInputError(path, f"corrupted model: {name} has shape "
                                         f"{arrays[name].shape}, expected {expected(arrays)}")
        d_app = int(np.prod(meta["appearance_shape"]))
        if arrays["vggm_pixel_basis"].shape[0] != d_app or len(meta["gait_names"]) != len(
                arrays["kggm_gait_coefs"]) or len(meta["shape_names"]) != len(arrays["vggm_shape_coefs"]):
            raise DualgaitInputError(path, "corrupted model: names and arrays disagree")
    except KeyError as err:
        raise DualgaitInputError(path, f"corrupted model: missing {err}") from None
    try:
        return _assemble(meta, arrays)
    except (KeyError, TypeError, ValueError) as err:
        raise DualgaitInputError(path, f"corrupted model: {err}") from None


def _assemble(meta: dict, arrays: dict[str, np.ndarray]) -> DualGaitModel:
    k = KGGM(**meta["kggm"])
    k.core_, k.gait_coefs_ = arrays["kggm_core"], arrays["kggm_gait_coefs"]
    k.mappings_, k.singular_values_ = arrays["kggm_mappings"], arrays["kggm_singular_values"]
    v = VGGM(**meta["vggm"])
    v.core_, v.view_coefs_ = arrays["vggm_core"], arrays["vggm_view_coefs"]
    v.shape_coefs_, v.gait_coefs_ = arrays["vggm_shape_coefs"], arrays["vggm_gait_coefs"]
    v.pixel_basis_ = arrays["vggm_pixel_basis"]
    sk = Skeleton(tuple(meta["joint_names"]), arrays["parents"], arrays["offsets"],
                  tuple(tuple(c.split()) for c in meta["joint_channels"]),
                  tuple((int(p), o) for p, o in zip(arrays["end_site_parents"], arrays["end_site_offsets"])))
    space = KinematicSpace(sk, arrays["reference"], meta["unit_m"], meta["form"])
    return DualGaitModel(k, v, space, arrays["view_angles"], meta["shape_names"], meta["gait_names"],
                         tuple(meta["appearance_shape"]), arrays["phases"], meta["canonical_map"])
