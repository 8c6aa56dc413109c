"""Regenerate the CC0 characters in assets/characters from the PyPI package anny.

    python tools/make_characters.py [--out DIR] [--ids ID [ID ...]]

For each character id this writes the three files the project keeps:

* ``<id>_rig.npz``: numpy rig (T-pose and MakeHuman A-pose vertices, joint
  heads/tails and bone frames, faces, 7-influence skin weights, phenotype);
* ``<id>.glb``: rigged, skinned glTF 2.0 binary bound in the T-pose;
* ``<id>_skeleton.json``: joint names, parents, heads and tails as JSON;

and then ``SHA256SUMS`` over every kept file present in DIR (default
``assets/characters``), in the same format as ``tools/copy_characters.py``,
so ``sha256sum -c SHA256SUMS`` checks the folder. ``LICENSE-CC0-1.0.md`` and
``SOURCES.md`` are not written: they are kept in the folder by hand
(SOURCES.md describes the frame, rig, parameters and licences).

The meshes, morph targets, skeleton and skin weights are MakeHuman/MPFB2 CC0
data shipped inside the anny wheel; only anny's public API is used. The body
shapes are defined in ``CHARACTERS`` below; each one's ``height`` phenotype is
solved by bisection so that the rest mesh has the target stature.

This is an optional developer tool with its own requirements, which the project
itself does not need (pin torch: a plain ``pip install torch`` fetches a large
CUDA build, while the 2.13.0 CPU wheel is the one the committed files came from):

    pip install torch==2.13.0 anny==0.6.2

anny builds a cache on the first model build (about one minute; later runs
reuse it). It lives in ``~/.cache/anny`` unless the environment variable
``ANNY_CACHE_DIR`` names another folder, e.g.

    ANNY_CACHE_DIR=/tmp/annycache python tools/make_characters.py --out /tmp/chars

Adapted from the survey's exporter
``shared/data/characters/tools/export_anny_characters.py``, which produced the
committed files; this version keeps only the six project characters, drops the
OBJ files and the summary JSON, and writes the same bytes for the files kept.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import struct
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

ANNY_VERSION = "0.6.2"
INSTALL_HINT = "pip install torch==2.13.0 anny==0.6.2"
DEFAULT_OUT = Path(__file__).resolve().parents[1] / "assets" / "characters"
SUFFIXES = ("_rig.npz", ".glb", "_skeleton.json")

YOUNG = 2.0 / 3.0  # anny age anchors: newborn=-1/3, baby=0, child=1/3, young=2/3, old=1
# anny phenotype 'gender': 0 = male, 1 = female (anchors ["male", "female"]).
BASE_PHENOTYPE: dict[str, float] = dict(gender=0.0, age=YOUNG, muscle=0.5, weight=0.5,
                                        height=0.5, proportions=0.5)


@dataclass(frozen=True)
class Character:
    """One body shape: phenotype overrides, MakeHuman local changes, stature (m)."""

    cid: str
    phenotype: dict[str, float]
    local_changes: dict[str, float]
    stature_m: float


CHARACTERS: tuple[Character, ...] = (
    Character("male_average", dict(gender=0.0), {}, 1.78),
    Character("female_average", dict(gender=1.0), {}, 1.64),
    Character("male_tall_thin", dict(gender=0.0, muscle=0.3, weight=0.0), {}, 1.95),
    Character("male_short_heavy", dict(gender=0.0, muscle=0.7, weight=1.0),
              {"stomach-pregnant-incr": 0.7, "measure-waist-circ-incr": 0.9,
               "torso-scale-depth-incr": 0.4, "torso-scale-horiz-incr": 0.3,
               "hip-scale-horiz-incr": 0.3}, 1.65),
    Character("female_tall_thin", dict(gender=1.0, muscle=0.4, weight=0.1), {}, 1.80),
    Character("female_short_heavy", dict(gender=1.0, muscle=0.55, weight=1.0),
              {"measure-hips-circ-incr": 0.45, "buttocks-volume-incr": 0.35,
               "measure-waist-circ-incr": 0.9, "stomach-pregnant-incr": 0.4,
               "torso-scale-depth-incr": 0.3}, 1.52),
)
IDS = tuple(c.cid for c in CHARACTERS)

# anny/MPFB call the index joints *HandFinger1; the CMU BVH files call them *HandIndex1.
RENAME = {"LeftHandFinger1": "LeftHandIndex1", "RightHandFinger1": "RightHandIndex1"}
# anny/Blender frame (Z up, faces -Y, left = +X) -> glTF frame (Y up, faces +Z, left = +X).
TO_Y_UP = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=np.float64)
FRAME = "Y-up, character faces +Z, character's left = +X, metres, feet on y=0, origin under Hips"
NPZ_FRAME = "Y-up, faces +Z, left=+X, metres, feet on y=0, origin under Hips"


@dataclass(frozen=True)
class Model:
    """The anny model and its fixed rig data (the same for every character)."""

    torch: ModuleType
    anny: Any                   # anny.Anny(rig="cmu_mb", local_changes="default")
    labels: list[str]           # anny bone labels
    names: list[str]            # CMU BVH joint names (RENAME applied)
    parents: list[int]          # parent index per joint, -1 for the root
    children: dict[int, list[int]]
    faces: NDArray[np.int64]    # (F, 3) triangles
    skin_idx: NDArray[np.int64]  # (V, 7) joint index per influence
    skin_w: NDArray[np.float64]  # (V, 7) weights, rows sum to 1


def import_backend() -> tuple[ModuleType, ModuleType]:
    """Import torch and anny, or exit with a one-line message saying how to install them."""
    try:
        import anny
        import torch
    except ImportError as exc:
        raise SystemExit(f"make_characters.py: {exc}; this tool needs torch and anny: "
                         f"{INSTALL_HINT}") from None
    if getattr(anny, "__version__", "") != ANNY_VERSION:
        print(f"warning: anny {getattr(anny, '__version__', '?')} is installed; the committed "
              f"characters came from anny {ANNY_VERSION}", file=sys.stderr)
    return torch, anny


def load_model() -> Model:
    """Build anny's full-body model with the CMU MB rig (slow the first time: see ANNY_CACHE_DIR)."""
    torch, anny = import_backend()
    # Default topology "anny": the triangulated MakeHuman body with eyes, no helper geometry.
    model = anny.Anny(rig="cmu_mb", local_changes="default")
    labels = list(model.bone_labels)
    parents = [int(p) for p in list(model.bone_parents)]
    if not all(p < i for i, p in enumerate(parents)):
        raise RuntimeError("anny bone order is not parent-first")
    return Model(
        torch=torch, anny=model, labels=labels,
        names=[RENAME.get(lab, lab) for lab in labels], parents=parents,
        children={i: [j for j, p in enumerate(parents) if p == i] for i in range(len(parents))},
        faces=model.faces.numpy().astype(np.int64),
        skin_idx=model.vertex_bone_indices.numpy().astype(np.int64),
        skin_w=model.vertex_bone_weights.numpy().astype(np.float64),
    )


def rest_call(m: Model, ph: dict[str, float], lc: dict[str, float], **kw: Any) -> dict[str, Any]:
    """Run anny in its rest pose (identity local bone transforms) for one phenotype."""
    eye = m.torch.eye(4, dtype=m.torch.float64)[None, None].repeat(1, len(m.labels), 1, 1)
    return m.anny(pose_parameters=eye, phenotype_kwargs=ph, local_changes_kwargs=lc, **kw)


def stature(m: Model, ph: dict[str, float], lc: dict[str, float]) -> float:
    """Height (m) of the rest mesh, along anny's Z (up) axis."""
    z = rest_call(m, ph, lc)["rest_vertices"][0, :, 2]
    return float(z.max() - z.min())


def solve_height(m: Model, ph: dict[str, float], lc: dict[str, float], target: float) -> float:
    """Bisect the 'height' phenotype in [0, 1] so the rest mesh is ``target`` m tall (4 decimals)."""
    lo, hi = 0.0, 1.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if stature(m, {**ph, "height": mid}, lc) < target:
            lo = mid
        else:
            hi = mid
    return round(0.5 * (lo + hi), 4)


def subtree(m: Model, b: int) -> list[int]:
    """Joint ``b`` and all its descendants."""
    out, stack = [], [b]
    while stack:
        x = stack.pop()
        out.append(x)
        stack.extend(m.children[x])
    return out


def rot_between(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The smallest rotation (3x3) that turns direction ``a`` into direction ``b``."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    s = np.linalg.norm(v)
    if s < 1e-12:
        return np.eye(3)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k * ((1 - c) / s**2)


def hom(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Homogeneous coordinates of a 3-D point."""
    return np.append(p, 1.0)


def pose_character(m: Model, ph: dict[str, float], lc: dict[str, float]) -> dict[str, NDArray]:
    """Rest (A-pose) and T-pose of one phenotype, in anny's frame.

    The T-pose rotates the upper arm, forearm and hand bones so each points
    straight along +-X, and skins the mesh with anny's own LBS
    (``pose_parameterization="world"``); a numpy LBS re-computation must agree
    within 1e-6. Keys: V, H, Tl, G (rest vertices, bone heads, tails, 4x4 bone
    frames) and Vt, Ht, Tt, Gt (the same in the T-pose).
    """
    out = rest_call(m, ph, lc, return_bone_ends=True)
    g = out["rest_bone_poses"][0].numpy().astype(np.float64)
    h = out["rest_bone_heads"][0].numpy().astype(np.float64)
    tl = out["rest_bone_tails"][0].numpy().astype(np.float64)
    v = out["rest_vertices"][0].numpy().astype(np.float64)
    t = np.tile(np.eye(4), (len(m.labels), 1, 1))  # world transform per bone, rest -> T-pose
    for side, target in (("Left", np.array([1.0, 0, 0])), ("Right", np.array([-1.0, 0, 0]))):
        for bone in (side + "Arm", side + "ForeArm", side + "Hand"):
            b = m.labels.index(bone)
            p = (t[b] @ hom(h[b]))[:3]
            q = (t[b] @ hom(tl[b]))[:3]
            r = rot_between(q - p, target)
            mat = np.eye(4)
            mat[:3, :3] = r
            mat[:3, 3] = p - r @ p
            for s in subtree(m, b):
                t[s] = mat @ t[s]
    gt = t @ g
    outt = m.anny(pose_parameters=m.torch.from_numpy(gt)[None], phenotype_kwargs=ph,
                  local_changes_kwargs=lc, pose_parameterization="world", return_bone_ends=True)
    vt = outt["vertices"][0].numpy().astype(np.float64)
    # numpy LBS cross-check of anny's skinning
    vh = np.concatenate([v, np.ones((len(v), 1))], 1)
    vn = np.zeros_like(v)
    for k in range(m.skin_idx.shape[1]):
        vn += m.skin_w[:, k:k + 1] * np.einsum("vij,vj->vi", t[m.skin_idx[:, k]], vh)[:, :3]
    err = float(np.abs(vn - vt).max())
    if err >= 1e-6:
        raise RuntimeError(f"numpy LBS differs from anny's by {err:.3g} m")
    return dict(V=v, H=h, Tl=tl, G=g, Vt=vt,
                Ht=outt["bone_heads"][0].numpy().astype(np.float64),
                Tt=outt["bone_tails"][0].numpy().astype(np.float64), Gt=gt)


def vertex_normals(v: NDArray[np.float64], f: NDArray[np.int64]) -> NDArray[np.float64]:
    """Area-weighted unit vertex normals."""
    n = np.zeros_like(v)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def pad4(b: bytes, fill: bytes = b"\x00") -> bytes:
    """Pad ``b`` to a multiple of 4 bytes (glTF chunk alignment)."""
    return b + fill * ((4 - len(b) % 4) % 4)


def write_glb(path: Path, m: Model, name: str, v: NDArray, f: NDArray, heads: NDArray,
              tails: NDArray, extras: dict[str, Any]) -> None:
    """Write a skinned glTF 2.0 binary bound in the pose given by ``v``/``heads``.

    Joint nodes carry only translations (world-aligned joint frames, as in a
    BVH) and ``extras.tail``; the 7 anny influences go into 8 glTF ones
    (JOINTS_0/1, WEIGHTS_0/1), sorted by weight.
    """
    bin_parts: list[bytes] = []
    views: list[dict[str, Any]] = []
    accessors: list[dict[str, Any]] = []

    def add(arr: NDArray, comp: int, typ: str, target: int | None = None,
            minmax: bool = False) -> int:
        data = arr.tobytes()
        view: dict[str, Any] = {"buffer": 0, "byteOffset": sum(len(x) for x in bin_parts),
                                "byteLength": len(data)}
        bin_parts.append(pad4(data))
        if target:
            view["target"] = target
        views.append(view)
        acc: dict[str, Any] = {"bufferView": len(views) - 1, "componentType": comp,
                               "count": int(arr.shape[0]), "type": typ}
        if minmax:
            acc["min"] = arr.min(0).astype(float).tolist()
            acc["max"] = arr.max(0).astype(float).tolist()
        accessors.append(acc)
        return len(accessors) - 1

    order = np.argsort(-m.skin_w, axis=1)
    wi = np.take_along_axis(m.skin_idx, order, 1)
    wv = np.take_along_axis(m.skin_w, order, 1)
    wi = np.concatenate([wi, np.zeros((len(wi), 8 - wi.shape[1]), np.int64)], 1)
    wv = np.concatenate([wv, np.zeros((len(wv), 8 - wv.shape[1]))], 1)
    wi[wv == 0] = 0
    wv = wv / wv.sum(1, keepdims=True)
    small = len(v) < 65536
    a_pos = add(v.astype(np.float32), 5126, "VEC3", 34962, True)
    a_nrm = add(vertex_normals(v, f).astype(np.float32), 5126, "VEC3", 34962)
    a_j0 = add(wi[:, :4].astype(np.uint8), 5121, "VEC4", 34962)
    a_w0 = add(wv[:, :4].astype(np.float32), 5126, "VEC4", 34962)
    a_j1 = add(wi[:, 4:].astype(np.uint8), 5121, "VEC4", 34962)
    a_w1 = add(wv[:, 4:].astype(np.float32), 5126, "VEC4", 34962)
    a_idx = add(f.reshape(-1).astype(np.uint16 if small else np.uint32),
                5123 if small else 5125, "SCALAR", 34963)
    ibm = np.tile(np.eye(4), (len(heads), 1, 1))
    ibm[:, :3, 3] = -heads
    a_ibm = add(np.ascontiguousarray(ibm.transpose(0, 2, 1)).reshape(len(heads), 16)
                .astype(np.float32), 5126, "MAT4")
    nodes: list[dict[str, Any]] = [{"name": name, "mesh": 0, "skin": 0}]
    for j, joint in enumerate(m.names):
        p = m.parents[j]
        t = heads[j] - (heads[p] if p >= 0 else 0.0)
        node: dict[str, Any] = {"name": joint, "translation": [float(x) for x in t],
                                "extras": {"tail": [float(x) for x in tails[j]]}}
        if m.children[j]:
            node["children"] = [c + 1 for c in m.children[j]]
        nodes.append(node)
    gltf = {
        "asset": {"version": "2.0",
                  "generator": f"anny {ANNY_VERSION} (MakeHuman/MPFB2 CC0 assets) export for "
                               "gait-silhouette project",
                  "copyright": "CC0 1.0 (MakeHuman/MPFB2 assets via anny)"},
        "scene": 0, "scenes": [{"nodes": [0, 1]}], "nodes": nodes,
        "meshes": [{"name": name, "primitives": [{
            "attributes": {"POSITION": a_pos, "NORMAL": a_nrm, "JOINTS_0": a_j0,
                           "WEIGHTS_0": a_w0, "JOINTS_1": a_j1, "WEIGHTS_1": a_w1},
            "indices": a_idx, "material": 0, "mode": 4}]}],
        "materials": [{"name": "skin_gray", "pbrMetallicRoughness": {
            "baseColorFactor": [0.8, 0.8, 0.8, 1.0], "metallicFactor": 0.0,
            "roughnessFactor": 1.0}}],
        "skins": [{"name": "CMU_31", "joints": list(range(1, len(m.names) + 1)), "skeleton": 1,
                   "inverseBindMatrices": a_ibm}],
        "accessors": accessors, "bufferViews": views,
        "buffers": [{"byteLength": sum(len(x) for x in bin_parts)}],
        "extras": extras,
    }
    js = pad4(json.dumps(gltf, separators=(",", ":")).encode(), b" ")
    bn = b"".join(bin_parts)
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(js) + 8 + len(bn))
                     + struct.pack("<I4s", len(js), b"JSON") + js
                     + struct.pack("<I4s", len(bn), b"BIN\x00") + bn)


def export_character(m: Model, char: Character, out: Path) -> dict[str, Any]:
    """Solve, pose and write the three files of one character; return a short summary."""
    ph = {**BASE_PHENOTYPE, **char.phenotype}
    lc = dict(char.local_changes)
    ph["height"] = solve_height(m, ph, lc, char.stature_m)
    r = pose_character(m, ph, lc)
    # origin on the floor under the Hips joint, then turn to Y up
    off = np.array([r["H"][0][0], r["H"][0][1], min(r["V"][:, 2].min(), r["Vt"][:, 2].min())])

    def cv(x: NDArray) -> NDArray:
        return (x - off) @ TO_Y_UP.T

    rot = np.eye(4)
    rot[:3, :3] = TO_Y_UP

    def cv_frames(g: NDArray) -> NDArray:
        g2 = g.copy()
        g2[:, :3, 3] -= off
        return np.einsum("ij,bjk->bik", rot, g2)

    va, vt = cv(r["V"]), cv(r["Vt"])
    ha, ta, ht, tt = cv(r["H"]), cv(r["Tl"]), cv(r["Ht"]), cv(r["Tt"])
    ga, gt = cv_frames(r["G"]), cv_frames(r["Gt"])
    height = float(vt[:, 1].max() - vt[:, 1].min())
    cid = char.cid
    extras = {"character_id": cid, "anny_version": ANNY_VERSION,
              "anny_model": 'anny.Anny(rig="cmu_mb") topology="anny"',
              "phenotype": ph, "local_changes": lc,
              "phenotype_note": "gender 0=male 1=female; age 2/3 = MakeHuman 'young' (~25y), "
                                "1 = 'old'",
              "bind_pose": "T-pose (arms straightened horizontally from MakeHuman A-pose by LBS)",
              "frame": FRAME,
              "joint_names_note": "CMU BVH (MotionBuilder-friendly) names; anny's "
                                  "LeftHandFinger1/RightHandFinger1 renamed to "
                                  "LeftHandIndex1/RightHandIndex1",
              "height_m": height}
    write_glb(out / f"{cid}.glb", m, cid, vt, m.faces, ht, tt, extras)
    np.savez_compressed(
        out / f"{cid}_rig.npz",
        faces=m.faces.astype(np.int32), joint_names=np.array(m.names),
        joint_parents=np.array(m.parents, np.int32),
        vertices_tpose=vt.astype(np.float32), joint_heads_tpose=ht.astype(np.float32),
        joint_tails_tpose=tt.astype(np.float32), bone_matrices_tpose=gt.astype(np.float32),
        vertices_apose=va.astype(np.float32), joint_heads_apose=ha.astype(np.float32),
        joint_tails_apose=ta.astype(np.float32), bone_matrices_apose=ga.astype(np.float32),
        skin_joint_indices=m.skin_idx.astype(np.int16), skin_weights=m.skin_w.astype(np.float32),
        phenotype_labels=np.array(list(ph.keys())),
        phenotype_values=np.array(list(ph.values()), np.float64),
        local_change_labels=np.array(list(lc.keys()) or [""]),
        local_change_values=np.array(list(lc.values()) or [0.0], np.float64),
        frame=np.array(NPZ_FRAME))
    skeleton = {"character_id": cid, "frame": FRAME, "joint_names": m.names,
                "parents": m.parents,
                "heads_tpose": np.round(ht, 5).tolist(), "tails_tpose": np.round(tt, 5).tolist(),
                "heads_apose": np.round(ha, 5).tolist(), "tails_apose": np.round(ta, 5).tolist(),
                "phenotype": ph, "local_changes": lc}
    (out / f"{cid}_skeleton.json").write_text(json.dumps(skeleton, indent=1))
    return {"id": cid, "height_phenotype": ph["height"], "stature_m": round(height, 3),
            "vertices": int(len(vt)), "faces": int(len(m.faces))}


def write_sha256sums(out: Path) -> int:
    """Write ``SHA256SUMS`` for every kept character file present in ``out``; return the count."""
    lines = []
    for cid in IDS:
        for suffix in SUFFIXES:
            path = out / (cid + suffix)
            if path.is_file():
                lines.append(f"{hashlib.sha256(path.read_bytes()).hexdigest()}  {path.name}")
    (out / "SHA256SUMS").write_text("\n".join(lines) + "\n")
    return len(lines)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line options."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n", 1)[0],
        epilog="Needs: " + INSTALL_HINT + ". Set ANNY_CACHE_DIR to choose anny's cache folder "
               "(the first model build takes about a minute).")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help="output folder (default: assets/characters of this repository)")
    parser.add_argument("--ids", nargs="+", choices=IDS, default=list(IDS), metavar="ID",
                        help="characters to write (default: all six: " + ", ".join(IDS) + ")")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Build the model, export the chosen characters and write SHA256SUMS."""
    args = parse_args(argv)
    import_backend()  # fail fast, before any work, if torch/anny are missing
    args.out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    model = load_model()
    print(f"anny model built in {time.perf_counter() - start:.0f} s", flush=True)
    wanted = set(args.ids)
    for char in CHARACTERS:
        if char.cid in wanted:
            print(json.dumps(export_character(model, char, args.out)), flush=True)
    n = write_sha256sums(args.out)
    print(f"wrote {len(wanted)} characters and SHA256SUMS ({n} files) to {args.out} "
          f"in {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
