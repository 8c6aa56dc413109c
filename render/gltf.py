"""A minimal reader of skinned glTF 2.0 (.glb or .gltf): mesh, skin weights and joints.

Only what silhouettes need: triangle positions, up to 8 joint influences,
the skin's joints with their hierarchy, and the bind pose (each joint's
world matrix is the inverse of its inverse-bind matrix).
"""

from __future__ import annotations

import base64
import json
import os
import struct
from pathlib import Path

import numpy as np
from dualgait.render.errors import DualgaitInputError

_DTYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
           5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def _read_container(path: Path) -> tuple[dict, list[bytes]]:
    data = path.read_bytes()
    if data[:4] == b"glTF":
        _, _, length = struct.unpack_from("<4sII", data, 0)
        offset, doc, binary = 12, None, b""
        while offset < length:
            size, kind = struct.unpack_from("<II", data, offset)
            chunk = data[offset + 8: offset + 8 + size]
            if kind == 0x4E4F534A:
                doc = json.loads(chunk.decode("utf-8"))
            elif kind == 0x004E4942:
                binary = chunk
            offset += 8 + size
        if doc is None:
            raise ValueError("GLB without a JSON chunk")
    else:
        doc, binary = json.loads(data.decode("utf-8")), b""
    buffers = []
    for buf in doc.get("buffers", []):
        uri = buf.get("uri")
        if uri is None:
            buffers.append(binary)
        elif uri.startswith("data:"):
            buffers.append(base64.b64decode(uri.split(",", 1)[1]))
        else:
            buffers.append((path.parent / uri).read_bytes())
    return doc, buffers


def _accessor(doc: dict, buffers: list[bytes], index: int) -> np.ndarray:
    acc = doc["accessors"][index]
    dtype = np.dtype(_DTYPES[acc["componentType"]])
    width = _WIDTH[acc["type"]]
    view = doc["bufferViews"][acc["bufferView"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    stride = view.get("byteStride", dtype.itemsize * width)
    raw = np.frombuffer(buffers[view["buffer"]], dtype=np.uint8, count=stride * (acc["count"] - 1)
                        + dtype.itemsize * width, offset=start)
    rows = np.lib.stride_tricks.as_strided(raw, (acc["count"], dtype.itemsize * width), (stride, 1))
    out = np.ascontiguousarray(rows).view(dtype).reshape(acc["count"], width).astype(np.float64)
    if acc.get("normalized") and dtype.kind in "iu":
        out /= np.iinfo(dtype).max
    return out


def _node_matrix(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.array(node["matrix"], dtype=float).reshape(4, 4).T
    t = np.array(node.get("translation", [0, 0, 0]), dtype=float)
    x, y, z, w = node.get("rotation", [0, 0, 0, 1])
    s = np.array(node.get("scale", [1, 1, 1]), dtype=float)
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = rot * s
    m[:3, 3] = t
    return m


def read_skinned_gltf(path: str | os.PathLike) -> dict:
    """Rest-pose arrays of the first skinned mesh: vertices, faces, joints, weights.

    Returns a dict with ``vertices`` (V, 3) and ``joint_heads`` (J, 3) in world
    space at the bind pose, ``faces`` (T, 3), ``joint_names``, ``joint_parents``,
    ``skin_indices``/``skin_weights`` (V, K) and ``joint_tails`` (J, 3) where the
    file's joint extras give them (else NaN).
    """
    path = Path(path)
    try:
        doc, buffers = _read_container(path)
    except (OSError, ValueError, KeyError, struct.error) as err:
        raise DualgaitInputError(path, f"not a readable glTF file: {err}") from None
    nodes = doc.get("nodes", [])
    holder = next((i for i, n in enumerate(nodes) if "mesh" in n and "skin" in n), None)
    if holder is None:
        raise DualgaitInputError(path, "mesh has no skeleton (no skinned mesh in the glTF file)")
    skin = doc["skins"][nodes[holder]["skin"]]
    joints = list(skin["joints"])
    parent_of = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    world = {}

    def world_of(i: int) -> np.ndarray:
        if i not in world:
            local = _node_matrix(nodes[i])
            world[i] = world_of(parent_of[i]) @ local if i in parent_of else local
        return world[i]

    ibm = (_accessor(doc, buffers, skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
           if "inverseBindMatrices" in skin else np.broadcast_to(np.eye(4), (len(joints), 4, 4)))
    skin_mats = np.stack([world_of(j) for j in joints]) @ ibm
    verts, faces, idx, wts = [], [], [], []
    for prim in doc["meshes"][nodes[holder]["mesh"]]["primitives"]:
        if prim.get("mode", 4) != 4:
            continue
        attrs = prim["attributes"]
        pos = _accessor(doc, buffers, attrs["POSITION"])
        j_sets = [_accessor(doc, buffers, attrs[k]) for k in ("JOINTS_0", "JOINTS_1") if k in attrs]
        w_sets = [_accessor(doc, buffers, attrs[k]) for k in ("WEIGHTS_0", "WEIGHTS_1") if k in attrs]
        if not j_sets:
            raise DualgaitInputError(path, "mesh primitive has no skin weights (JOINTS_0)")
        tri = (_accessor(doc, buffers, prim["indices"]).astype(np.int64).reshape(-1, 3)
               if "indices" in prim else np.arange(pos.shape[0]).reshape(-1, 3))
        faces.append(tri + sum(v.shape[0] for v in verts))
        verts.append(pos)
        idx.append(np.concatenate(j_sets, axis=1).astype(np.int64))
        wts.append(np.concatenate(w_sets, axis=1))
    if not verts:
        raise DualgaitInputError(path, "skinned mesh has no triangles")
    v, ji, jw = np.concatenate(verts), np.concatenate(idx), np.concatenate(wts)
    jw = jw / np.maximum(jw.sum(axis=1, keepdims=True), 1e-12)
    homo = np.concatenate([v, np.ones((v.shape[0], 1))], axis=1)
    posed = np.einsum("vk,vkab,vb->va", jw, skin_mats[ji], homo)[:, :3]
    heads = np.stack([world_of(j)[:3, 3] for j in joints])
    index = {node: k for k, node in enumerate(joints)}
    parents = []
    for j in joints:
        p = parent_of.get(j)
        while p is not None and p not in index:
            p = parent_of.get(p)
        parents.append(-1 if p is None else index[p])
    tails = np.full_like(heads, np.nan)
    for k, j in enumerate(joints):
        tail = nodes[j].get("extras", {}).get("tail")
        if tail is not None and len(tail) == 3:
            tails[k] = tail
    names = tuple(nodes[j].get("name", f"joint_{k}") for k, j in enumerate(joints))
    return {"vertices": posed, "faces": np.concatenate(faces), "joint_names": names,
            "joint_parents": np.array(parents), "joint_heads": heads, "joint_tails": tails,
            "skin_indices": ji, "skin_weights": jw}
