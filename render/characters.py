"""Characters: a skinned mesh with a skeleton in a known rest pose, in one frame.

Every character is brought into the frame the CMU BVH files use: metres, Y up,
facing +Z, its left along +X, feet on y = 0 and the hip joint above the origin.
Rest frames of the joints are taken as world-aligned: poses are rotations of
the rest pose, so any rig's bone roll is irrelevant here.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.rotations import axis_rotation
from dualgait.render.motion.skeletons import CANONICAL_JOINTS, Layout, detect_layout, layout_from_json

CHARACTER_SUFFIXES = (".npz", ".glb", ".gltf", ".fbx", ".blend")


@dataclass(eq=False)
class Character:
    """A rest-pose skinned mesh and its skeleton (see the module docstring for the frame)."""

    name: str
    vertices: np.ndarray  # (V, 3) rest pose
    faces: np.ndarray  # (T, 3)
    joint_names: tuple[str, ...]
    joint_parents: np.ndarray  # (J,), parents before children, -1 for the root
    joint_heads: np.ndarray  # (J, 3)
    joint_tails: np.ndarray  # (J, 3), NaN where unknown
    skin_indices: np.ndarray  # (V, K)
    skin_weights: np.ndarray  # (V, K), rows sum to 1
    canonical: dict[str, str]  # canonical joint -> this rig's joint name
    source: str | None = None

    @property
    def closed(self) -> bool:
        """Whether the mesh is watertight with consistent winding (cached)."""
        if not hasattr(self, "_closed"):
            import trimesh

            mesh = trimesh.Trimesh(self.vertices, self.faces, process=False)
            self._closed = bool(mesh.is_watertight and mesh.is_winding_consistent)
        return self._closed

    def joint(self, canonical: str) -> int:
        return self.joint_names.index(self.canonical[canonical])

    @property
    def stature(self) -> float:
        """Height of the rest mesh (metres)."""
        return float(np.ptp(self.vertices[:, 1]))

    @property
    def leg_length(self) -> float:
        """Mean hip-to-ankle length (thigh + shin) of both legs, in metres."""
        out = []
        for s in "lr":
            a, b, c = (self.joint_heads[self.joint(f"{s}{j}")] for j in ("thigh", "knee", "foot"))
            out.append(np.linalg.norm(b - a) + np.linalg.norm(c - b))
        return float(np.mean(out))


_NPZ_KEYS = ("vertices_tpose", "faces", "joint_names", "joint_parents", "joint_heads_tpose",
             "joint_tails_tpose", "skin_joint_indices", "skin_weights")
#: Most vertices, triangles and joints a character may have.
MAX_VERTICES, MAX_FACES, MAX_JOINTS = 5_000_000, 10_000_000, 10_000


def _from_npz(path: Path) -> dict:
    from dualgait.render.io import load_npz

    d = load_npz(path, _NPZ_KEYS, max_bytes=1 << 30)
    for key in ("faces", "joint_parents", "skin_joint_indices"):
        if d[key].dtype.kind not in "iu":
            raise DualgaitInputError(path, f"not a usable character: {key} are {d[key].dtype}, "
                                     "not integers")
    try:
        return {"vertices": d["vertices_tpose"].astype(float),
                "faces": d["faces"].astype(np.int64),
                "joint_names": tuple(str(n) for n in d["joint_names"].reshape(-1)),
                "joint_parents": d["joint_parents"].astype(np.int64),
                "joint_heads": d["joint_heads_tpose"].astype(float),
                "joint_tails": d["joint_tails_tpose"].astype(float),
                "skin_indices": d["skin_joint_indices"].astype(np.int64),
                "skin_weights": d["skin_weights"].astype(float)}
    except (TypeError, ValueError) as err:
        raise DualgaitInputError(path, f"not a character rig: {err}") from None


def _check(data: dict, path: Path) -> None:
    """Shapes, sizes, finite numbers, index bounds and an acyclic skeleton, whatever the format."""
    v, f, names = data["vertices"], data["faces"], data["joint_names"]
    parents, si, sw = data["joint_parents"], data["skin_indices"], data["skin_weights"]
    n_j = len(names)

    def bad(why: str) -> DualgaitInputError:
        return DualgaitInputError(path, f"not a usable character: {why}")

    if v.ndim != 2 or v.shape[1] != 3 or not 3 <= len(v) <= MAX_VERTICES:
        raise bad(f"vertices of shape {v.shape} (need (V, 3), 3 <= V <= {MAX_VERTICES})")
    if f.ndim != 2 or f.shape[1] != 3 or not 1 <= len(f) <= MAX_FACES:
        raise bad(f"faces of shape {f.shape} (need (T, 3), 1 <= T <= {MAX_FACES})")
    if not 1 <= n_j <= MAX_JOINTS or len(set(names)) != n_j:
        raise bad(f"{n_j} joints (need 1..{MAX_JOINTS}, with distinct names)")
    for key in ("joint_heads", "joint_tails"):
        if data[key].shape != (n_j, 3):
            raise bad(f"{key} of shape {data[key].shape} for {n_j} joints")
    if parents.shape != (n_j,) or si.ndim != 2 or si.shape != sw.shape or len(si) != len(v):
        raise bad("joint_parents, skin indices and weights disagree with the joints and vertices")
    for key in ("vertices", "joint_heads", "skin_weights"):
        if not np.isfinite(data[key]).all() or (np.abs(data[key]) > 1e6).any():
            raise bad(f"{key} hold NaN, infinite or absurd (> 1e6) values")
    if np.isinf(data["joint_tails"]).any():
        raise bad("joint_tails hold infinite values")
    if f.min() < 0 or f.max() >= len(v):
        raise bad(f"a face index ({int(f.max()) if f.max() >= len(v) else int(f.min())}) is out "
                  f"of range for {len(v)} vertices")
    if si.min() < 0 or si.max() >= n_j:
        raise bad(f"a skin joint index is out of range for {n_j} joints")
    if (sw < 0).any() or not (sw.sum(axis=1) > 0).all():
        raise bad("skin weights are negative or a vertex has none")
    if (parents < -1).any() or (parents >= n_j).any():
        raise bad(f"a joint parent is out of range for {n_j} joints")
    _depth(parents, path)


def _via_blender(path: Path) -> dict:
    """FBX and .blend characters: Blender converts them to glTF, which is read as usual."""
    import tempfile

    from dualgait.render.gltf import read_skinned_gltf
    try:
        import bpy
    except ImportError:
        raise DualgaitInputError(path, "reading FBX/.blend characters needs bpy "
                                 "(pip install 'dualgait[blender]')") from None
    with tempfile.TemporaryDirectory() as tmp:
        if path.suffix.lower() == ".blend":
            bpy.ops.wm.open_mainfile(filepath=str(path))
        else:
            bpy.ops.wm.read_factory_settings(use_empty=True)
            bpy.ops.import_scene.fbx(filepath=str(path))
        out = Path(tmp) / "character.glb"
        bpy.ops.export_scene.gltf(filepath=str(out), export_format="GLB", export_skins=True,
                                  export_animations=False)
        return read_skinned_gltf(out)


def _upright(data: dict, canonical: dict[str, str]) -> dict:
    """Turn about +Y so the toes point along +Z, then ground the feet and centre the hip."""
    names = data["joint_names"]
    head = {c: data["joint_heads"][names.index(n)] for c, n in canonical.items()}
    if "ltoe" in head and "rtoe" in head:
        fwd = head["ltoe"] + head["rtoe"] - head["lfoot"] - head["rfoot"]
    else:  # no toes: forward is up x left
        fwd = np.cross(head["lthigh"] - head["rthigh"], [0.0, 1.0, 0.0])
    yaw = np.arctan2(fwd[0], fwd[2])
    rot = axis_rotation("Y", -yaw)
    out = dict(data)
    for key in ("vertices", "joint_heads", "joint_tails"):
        out[key] = data[key] @ rot.T
    hip = out["joint_heads"][names.index(canonical["hip"])]
    shift = np.array([hip[0], out["vertices"][:, 1].min(), hip[2]])
    for key in ("vertices", "joint_heads", "joint_tails"):
        out[key] = out[key] - shift
    left = out["joint_heads"][names.index(canonical["lthigh"])]
    if left[0] < out["joint_heads"][names.index(canonical["rthigh"])][0]:
        raise DualgaitInputError(None, "the rig's left leg is on its right: the bone map swaps "
                                 "the sides")
    return out


def load_character(path: str | os.PathLike, bone_map: str | os.PathLike | Layout | None = None,
                   name: str | None = None) -> Character:
    """Read a rigged character (.npz rig, glTF, or FBX/.blend through bpy).

    ``bone_map`` maps the canonical joints onto the rig's joint names (a
    :class:`Layout` or a JSON file, see :func:`layout_from_json`); without one
    the known layouts (CMU, Daz, Mixamo, Rigify) are tried.
    """
    from dualgait.render.gltf import read_skinned_gltf

    path = Path(path)
    if not path.is_file():
        raise DualgaitInputError(path, "no such character file")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        data = _from_npz(path)
    elif suffix in (".glb", ".gltf"):
        data = read_skinned_gltf(path)
    elif suffix in (".fbx", ".blend"):
        data = _via_blender(path)
    else:
        raise DualgaitInputError(path, f"unknown character format (use one of "
                                 f"{', '.join(CHARACTER_SUFFIXES)})")
    _check(data, path)
    names = data["joint_names"]
    if bone_map is None:
        canonical = detect_layout(names, str(path))[1]
    else:
        layout = bone_map if isinstance(bone_map, Layout) else layout_from_json(bone_map)
        canonical = layout.resolve(names)
        if canonical is None:
            missing = [c for c in CANONICAL_JOINTS if (layout.joints.get(c) not in names)]
            raise DualgaitInputError(path, f"bone map {layout.name!r} names joints the rig lacks "
                                     f"({', '.join(missing)})")
    order = np.argsort(_depth(data["joint_parents"], path), kind="stable")
    data = _reorder(data, order)
    try:
        data = _upright(data, canonical)
    except DualgaitInputError as err:
        raise DualgaitInputError(path, err.why) from None
    stem = path.name[: -len("_rig.npz")] if path.name.endswith("_rig.npz") else path.stem
    return Character(name or stem, data["vertices"], data["faces"], data["joint_names"],
                     data["joint_parents"], data["joint_heads"], data["joint_tails"],
                     data["skin_indices"], data["skin_weights"], canonical, str(path))


def _depth(parents: np.ndarray, path: Path | None = None) -> np.ndarray:
    """Each joint's depth below its root, found iteratively; a cycle or self-parent is refused."""
    n = len(parents)
    depth = np.full(n, -1, dtype=np.int64)
    for j in range(n):
        chain, p = [], j
        while p >= 0 and depth[p] < 0:
            chain.append(p)
            if len(chain) > n:
                raise DualgaitInputError(path, f"not a usable character: the skeleton has a parent "
                                         f"cycle (above joint {j})")
            p = parents[p]
        d = -1 if p < 0 else depth[p]
        for k in reversed(chain):
            d += 1
            depth[k] = d
    return depth


def _reorder(data: dict, order: np.ndarray) -> dict:
    """Reorder joints (parents first), remapping parents and skin indices."""
    inverse = np.empty_like(order)
    inverse[order] = np.arange(order.size)
    out = dict(data)
    out["joint_names"] = tuple(data["joint_names"][k] for k in order)
    parents = data["joint_parents"][order]
    out["joint_parents"] = np.where(parents >= 0, inverse[np.maximum(parents, 0)], -1)
    out["joint_heads"], out["joint_tails"] = data["joint_heads"][order], data["joint_tails"][order]
    out["skin_indices"] = inverse[data["skin_indices"]]
    return out


def default_characters() -> list[Path]:
    """The CC0 characters shipped in ``assets/characters``."""
    root = Path(__file__).resolve().parents[1] / "assets" / "characters"
    return sorted(root.glob("*_rig.npz"))
