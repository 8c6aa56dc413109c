"""The dual gait model: KGGM, VGGM, their manifolds and the map, in one object and file.

A gait angle ``nu`` on the visual gait manifold gives the visual gait
coefficient (VGGM), which maps (Eq. 10) and projects (Eq. 11) onto the
kinematic gait manifold, whose coefficient gives kinematics (KGGM, Eq. 3).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dualgait.model.gait_map import RBFGaitMap, project_to_manifold
from dualgait.model.kggm import KGGM, KinematicSpace
from dualgait.model.manifold import ClosedCurve, ViewManifold
from dualgait.model.vggm import VGGM
from dualgait.render.errors import DualgaitInputError
from dualgait.render.io import atomic_savez
from dualgait.render.motion.bvh import Skeleton
from dualgait.render.motion.skeletons import CANONICAL_JOINTS

MODEL_FORMAT = "dualgait-model"
MODEL_VERSION = 2  # v2: the manifolds, tours and gait map are saved, not refitted on loading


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
    kinematic_manifold: ClosedCurve  # through the gait coefficients in their shortest tour

    @property
    def kinematic_order(self) -> np.ndarray:
        """Eq. 5-6: the training gaits in the order of the shortest closed tour through them."""
        return self.kinematic_manifold.order


@dataclass(eq=False)
class DualGaitModel:
    """Everything the tracker needs, fitted (:func:`model.fit.fit_dual_model`); save with
    :meth:`save`, read with :func:`load_model`, which assembles and never refits."""

    kggm: KGGM
    vggm: VGGM
    space: KinematicSpace
    view_angles: np.ndarray  # degrees of the training views
    shape_names: list[str]
    gait_names: list[str]
    appearance_shape: tuple[int, int]
    phases: np.ndarray
    canonical_map: dict[str, str]  # canonical joint -> training skeleton joint
    view_manifold: ViewManifold
    kinematic_manifold: ClosedCurve  # Eq. 7-8, in the kinematic tour
    visual_order: np.ndarray  # the visual gait coefficients' own shortest tour (before Eq. 9)
    visual_manifold: ClosedCurve  # Eq. 9: through the visual coefficients in the kinematic tour
    gait_map: RBFGaitMap  # Eq. 10
    elevation_deg: float | None = None  # the training cameras' elevation (None: a file saved before
    # models recorded it)

    @property
    def kinematic_order(self) -> np.ndarray:
        """Eq. 5-6: the training gaits in the order of the shortest closed tour of their kappa."""
        return self.kinematic_manifold.order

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
        """One versioned ``.npz``; :func:`load_model` checks version, shapes and values."""
        k, v, sp, gm = self.kggm, self.vggm, self.space, self.gait_map
        meta = {"format": MODEL_FORMAT, "version": MODEL_VERSION,
                "kggm": {"n_centers": k.n_centers, "width": k.width, "reg": k.reg,
                         "gait_rank": k.gait_rank},
                "vggm": {"n_centers": v.n_centers, "width": v.width, "reg": v.reg,
                         "ranks": list(v.ranks), "pixel_rank": v.pixel_rank,
                         "random_state": v.random_state},
                "gait_map": {"width": gm.width, "reg": gm.reg},
                "shape_names": self.shape_names, "gait_names": self.gait_names,
                "appearance_shape": list(self.appearance_shape), "form": sp.form,
                "unit_m": sp.unit_m, "canonical_map": self.canonical_map,
                "joint_names": list(sp.skeleton.names),
                "joint_channels": [" ".join(c) for c in sp.skeleton.channels],
                "elevation_deg": self.elevation_deg}
        parts = {"view_manifold": self.view_manifold.to_arrays(),
                 "kinematic_manifold": self.kinematic_manifold.to_arrays(),
                 "visual_manifold": self.visual_manifold.to_arrays(), "gait_map": gm.to_arrays()}
        fitted = {f"{part}_{name}": a for part, arrays in parts.items() for name, a in arrays.items()}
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
                     view_angles=self.view_angles, phases=self.phases, visual_order=self.visual_order,
                     **fitted)


def _curve_shapes(prefix: str, coefs: str) -> dict:
    """Expected shapes of a saved :class:`ClosedCurve` through the rows of array ``coefs``."""
    return {f"{prefix}_spline_x": lambda a: (a[coefs].shape[0] + 1,),
            f"{prefix}_spline_c": lambda a: (4,) + a[coefs].shape,
            f"{prefix}_knots": lambda a: (a[coefs].shape[0],),
            f"{prefix}_order": lambda a: (a[coefs].shape[0],),
            f"{prefix}_length": lambda a: (),
            f"{prefix}_table_nu": lambda a: (max(a[f"{prefix}_table_nu"].size, 2),),
            f"{prefix}_table_u": lambda a: a[f"{prefix}_table_nu"].shape}


_SHAPES = {  # array -> how its shape follows from the others
    "kggm_core": lambda a: (a["kggm_gait_coefs"].shape[1],) + a["kggm_mappings"].shape[1:],
    "kggm_singular_values": lambda a: (a["kggm_gait_coefs"].shape[1],),
    "vggm_core": lambda a: (a["vggm_view_coefs"].shape[1], a["vggm_shape_coefs"].shape[1],
                            a["vggm_gait_coefs"].shape[1]) + a["vggm_core"].shape[3:],
    "vggm_pixel_basis": lambda a: (a["vggm_pixel_basis"].shape[0], a["vggm_core"].shape[-1]),
    "vggm_gait_coefs": lambda a: (a["kggm_gait_coefs"].shape[0], a["vggm_gait_coefs"].shape[1]),
    "reference": lambda a: (a["offsets"].shape[0], 3, 3),
    "view_angles": lambda a: (a["vggm_view_coefs"].shape[0],),
    "view_manifold_angles": lambda a: (a["vggm_view_coefs"].shape[0],),
    "view_manifold_spline_x": lambda a: (a["vggm_view_coefs"].shape[0] + 1,),
    "view_manifold_spline_c": lambda a: (4,) + a["vggm_view_coefs"].shape,
    **_curve_shapes("kinematic_manifold", "kggm_gait_coefs"),
    **_curve_shapes("visual_manifold", "vggm_gait_coefs"),
    "visual_order": lambda a: (a["kggm_gait_coefs"].shape[0],),
    "gait_map_centers": lambda a: a["vggm_gait_coefs"].shape,
    "gait_map_weights": lambda a: a["kggm_gait_coefs"].shape,
    "gait_map_width": lambda a: (),
}
_ORDERS = ("kinematic_manifold_order", "visual_manifold_order", "visual_order")  # tours of the gaits


def _check_version(path: Path, meta: dict) -> None:
    """Refuse another format, and any version but this one, numerically, with what to do."""
    if meta.get("format") != MODEL_FORMAT:
        raise DualgaitInputError(path, f"not a dualgait model file (format {meta.get('format')!r})")
    version = meta.get("version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise DualgaitInputError(path, f"model format version {version!r} is not a whole number; this "
                                 f"dualgait reads v{MODEL_VERSION} files: refit with `dualgait fit`")
    if version != MODEL_VERSION:
        newer = " (or update dualgait)" if version > MODEL_VERSION else ""
        raise DualgaitInputError(path, f"model file is format v{version}; this dualgait reads "
                                 f"v{MODEL_VERSION}: refit with `dualgait fit`{newer}")


def _check_arrays(path: Path, meta: dict, arrays: dict[str, np.ndarray]) -> None:
    """Shapes that follow from each other, finite numbers, increasing spline breakpoints, gait
    tours that are orders of the gaits."""
    try:
        for name, expected in _SHAPES.items():
            if arrays[name].shape != expected(arrays):
                raise DualgaitInputError(path, f"corrupted model: {name} has shape "
                                         f"{arrays[name].shape}, expected {expected(arrays)}")
    except KeyError as err:
        raise DualgaitInputError(path, f"corrupted model: missing {err}") from None
    except IndexError:
        raise DualgaitInputError(path, f"corrupted model: {name} or an array it follows from has "
                                 "the wrong number of dimensions") from None
    for name, a in arrays.items():
        if a.dtype.kind in "fc" and not np.isfinite(a).all():
            raise DualgaitInputError(path, f"corrupted model: {name} has non-finite values")
    for name in [k for k in _SHAPES if k.endswith(("_spline_x", "_table_nu"))]:
        steps = np.diff(arrays[name])
        if not ((steps > 0) if name.endswith("_x") else (steps >= 0)).all():
            raise DualgaitInputError(path, f"corrupted model: {name} is not increasing")
    n_gaits = len(arrays["kggm_gait_coefs"])
    for name in _ORDERS:
        order = arrays[name]
        if order.dtype.kind not in "iu" or not np.array_equal(np.sort(order), np.arange(n_gaits)):
            raise DualgaitInputError(path, f"corrupted model: {name} is not an order of the {n_gaits} gaits")
    if not np.array_equal(arrays["visual_manifold_order"], arrays["kinematic_manifold_order"]):
        raise DualgaitInputError(path, "corrupted model: the visual manifold does not follow the "
                                 "kinematic tour (Eq. 9)")
    d_app = int(np.prod(meta["appearance_shape"]))
    if arrays["vggm_pixel_basis"].shape[0] != d_app or len(meta["gait_names"]) != n_gaits or \
            len(meta["shape_names"]) != len(arrays["vggm_shape_coefs"]):
        raise DualgaitInputError(path, "corrupted model: names and arrays disagree")


#: Largest magnitude of any number in a fitted model (appearances are signed distances in
#: pixels; coefficients reach about 1e4): beyond it a file is refused as not a fitted model.
MODEL_MAX_ABS = 1e12
_INDICES = ("parents", "end_site_parents") + _ORDERS  # integer arrays; all others are numbers


def load_model(path: str | os.PathLike) -> DualGaitModel:
    """Read a model file: check format, version, shapes and values, and assemble (no refitting).

    Read through :func:`render.io.load_npz` (declared sizes checked against the
    file before anything is allocated, no pickles), then every array's kind,
    shape, finiteness and range, and the skeleton's hierarchy.
    """
    from dualgait.render.io import load_npz

    path = Path(path)
    arrays = load_npz(path, what="a dualgait model file")
    text = arrays.pop("meta", None)
    try:
        meta = json.loads(str(text)) if text is not None and text.dtype.kind == "U" else None
    except ValueError:
        meta = None
    if not isinstance(meta, dict):
        raise DualgaitInputError(path, "not a dualgait model file (bad metadata)")
    _check_version(path, meta)
    _check_kinds(path, arrays)
    try:
        _check_arrays(path, meta, arrays)
        _check_skeleton(path, meta, arrays)
        return _assemble(meta, arrays)
    except DualgaitInputError:
        raise
    except (KeyError, TypeError, ValueError, IndexError) as err:
        raise DualgaitInputError(path, f"corrupted model: {err}") from None


def _check_kinds(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Index arrays hold integers, every other array real numbers within :data:`MODEL_MAX_ABS`."""
    for name, a in arrays.items():
        kinds = "iu" if name in _INDICES else "fiu"
        if a.dtype.kind not in kinds:
            raise DualgaitInputError(path, f"corrupted model: {name} holds {a.dtype} values, not "
                                     f"{'integers' if kinds == 'iu' else 'numbers'}")
        if a.dtype.kind == "f" and a.size and np.isfinite(a).all() and np.abs(a).max() > MODEL_MAX_ABS:
            raise DualgaitInputError(path, f"corrupted model: {name} holds values beyond "
                                     f"{MODEL_MAX_ABS:g}")


def _check_skeleton(path: Path, meta: dict, arrays: dict[str, np.ndarray]) -> None:
    """Parents before their children (so no cycle), end sites on joints, names for every joint."""
    parents, sites = arrays["parents"], arrays["end_site_parents"]
    n = len(arrays["offsets"])
    if parents.shape != (n,) or (parents >= np.arange(n)).any() or (parents < -1).any():
        raise DualgaitInputError(path, "corrupted model: parents is not a joint hierarchy (each "
                                 "parent a joint before its child)")
    if sites.ndim != 1 or ((sites < 0) | (sites >= n)).any() or \
            arrays["end_site_offsets"].shape != (len(sites), 3):
        raise DualgaitInputError(path, "corrupted model: end sites do not fit the joints")
    if len(meta.get("joint_names", ())) != n or len(meta.get("joint_channels", ())) != n:
        raise DualgaitInputError(path, "corrupted model: joint names or channels do not fit the joints")
    phases = arrays["phases"]
    if phases.ndim != 1 or not ((phases >= 0) & (phases <= 2 * np.pi)).all() or \
            (np.diff(phases) <= 0).any():
        raise DualgaitInputError(path, "corrupted model: phases are not increasing angles in [0, 2 pi]")


def _part(arrays: dict[str, np.ndarray], prefix: str) -> dict[str, np.ndarray]:
    return {k[len(prefix) + 1:]: a for k, a in arrays.items() if k.startswith(prefix + "_")}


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
                         tuple(meta["appearance_shape"]), arrays["phases"], meta["canonical_map"],
                         ViewManifold.from_arrays(_part(arrays, "view_manifold")),
                         ClosedCurve.from_arrays(_part(arrays, "kinematic_manifold")),
                         arrays["visual_order"],
                         ClosedCurve.from_arrays(_part(arrays, "visual_manifold")),
                         RBFGaitMap.from_arrays(_part(arrays, "gait_map"), **meta["gait_map"]),
                         meta.get("elevation_deg"))
