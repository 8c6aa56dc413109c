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


#: Largest glTF/GLB file, external buffer or decoded data URI read (bytes).
MAX_BYTES = 1 << 30


class _Bad(ValueError):
    """A damaged or hostile glTF file; the message says what is wrong."""


def _read_container(path: Path) -> tuple[dict, list[bytes]]:
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise _Bad(f"{size} bytes is more than the limit of {MAX_BYTES}")
    data = path.read_bytes()
    if data[:4] == b"glTF":
        if len(data) < 12:
            raise _Bad("GLB header truncated")
        _, _, length = struct.unpack_from("<4sII", data, 0)
        if length > len(data):
            raise _Bad(f"truncated GLB: header declares {length} bytes, file has {len(data)}")
        offset, doc, binary = 12, None, b""
        while offset < length:
            if offset + 8 > length:
                raise _Bad("truncated GLB chunk header")
            size, kind = struct.unpack_from("<II", data, offset)
            if offset + 8 + size > length:
                raise _Bad(f"truncated GLB chunk: declares {size} bytes, {length - offset - 8} left")
            chunk = data[offset + 8: offset + 8 + size]
            if kind == 0x4E4F534A:
                doc = json.loads(chunk.decode("utf-8"))
            elif kind == 0x004E4942:
                binary = chunk
            offset += 8 + size
        if doc is None:
            raise _Bad("GLB without a JSON chunk")
    else:
        doc, binary = json.loads(data.decode("utf-8-sig")), b""
    if not isinstance(doc, dict):
        raise _Bad("the JSON document is not an object")
    buffers = []
    for k, buf in enumerate(_list(doc, "buffers")):
        uri = buf.get("uri") if isinstance(buf, dict) else None
        if uri is None:
            buffers.append(binary)
        elif not isinstance(uri, str):
            raise _Bad(f"buffer {k} has a non-string uri")
        elif uri.startswith("data:"):
            buffers.append(_data_uri(uri, k))
        else:
            buffers.append(_external(path, uri, k))
    return doc, buffers


def _data_uri(uri: str, k: int) -> bytes:
    head, sep, payload = uri.partition(",")
    if not sep or not head.endswith(";base64"):
        raise _Bad(f"buffer {k}: only base64 data URIs are read")
    if len(payload) * 3 // 4 > MAX_BYTES:
        raise _Bad(f"buffer {k}: data URI of more than {MAX_BYTES} bytes")
    try:
        return base64.b64decode(payload, validate=True)
    except ValueError:
        raise _Bad(f"buffer {k}: bad base64 in the data URI") from None


def _external(path: Path, uri: str, k: int) -> bytes:
    """An external buffer: a relative file inside the glTF's own folder, regular, size-checked."""
    from urllib.parse import unquote, urlsplit

    parts = urlsplit(uri)
    rel = unquote(parts.path)
    if parts.scheme or parts.netloc or rel.startswith(("/", "\\")) or os.path.isabs(rel) or not rel:
        raise _Bad(f"buffer {k}: uri {uri!r} is not a relative path (refused)")
    folder = path.parent.resolve()
    target = (folder / rel).resolve()
    if not target.is_relative_to(folder):
        raise _Bad(f"buffer {k}: uri {uri!r} leaves the glTF file's folder (refused)")
    if not target.is_file():
        raise _Bad(f"buffer {k}: uri {uri!r} is not a regular file in the glTF file's folder")
    size = target.stat().st_size
    if size > MAX_BYTES:
        raise _Bad(f"buffer {k}: {uri!r} has {size} bytes, more than the limit of {MAX_BYTES}")
    return target.read_bytes()


def _list(doc: dict, key: str) -> list:
    value = doc.get(key, [])
    if not isinstance(value, list):
        raise _Bad(f"{key!r} is not a list")
    return value


def _item(doc: dict, key: str, index, what: str) -> dict:
    items = _list(doc, key)
    if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(items):
        raise _Bad(f"{what} refers to {key}[{index!r}], which does not exist ({len(items)} there)")
    if not isinstance(items[index], dict):
        raise _Bad(f"{key}[{index}] is not an object")
    return items[index]


def _accessor(doc: dict, buffers: list[bytes], index: int) -> np.ndarray:
    acc = _item(doc, "accessors", index, "a mesh or skin")
    try:
        dtype = np.dtype(_DTYPES[acc["componentType"]])
        width = _WIDTH[acc["type"]]
    except (KeyError, TypeError):
        raise _Bad(f"accessor {index}: unknown componentType or type") from None
    count = acc.get("count")
    if not isinstance(count, int) or count < 1 or count > MAX_BYTES:
        raise _Bad(f"accessor {index}: bad count {count!r}")
    view = _item(doc, "bufferViews", acc.get("bufferView"), f"accessor {index}")
    buffer = view.get("buffer")
    if not isinstance(buffer, int) or not 0 <= buffer < len(buffers):
        raise _Bad(f"bufferView of accessor {index} refers to buffer {buffer!r}, which does not exist")
    data = buffers[buffer]
    ints = [view.get("byteOffset", 0), acc.get("byteOffset", 0), view.get("byteLength", len(data)),
            view.get("byteStride", dtype.itemsize * width)]
    if not all(isinstance(v, int) and v >= 0 for v in ints):
        raise _Bad(f"accessor {index}: bad byte offset, length or stride")
    view_start, acc_start, view_len, stride = ints
    row = dtype.itemsize * width
    if stride < row:
        raise _Bad(f"accessor {index}: byteStride {stride} is less than a row ({row} bytes)")
    need = acc_start + stride * (count - 1) + row
    if view_start + view_len > len(data) or need > view_len:
        raise _Bad(f"accessor {index}: truncated buffer (needs {view_start + need} bytes, "
                   f"buffer has {len(data)})")
    raw = np.frombuffer(data, dtype=np.uint8, count=need - acc_start, offset=view_start + acc_start)
    rows = np.lib.stride_tricks.as_strided(raw, (count, row), (stride, 1))
    out = np.ascontiguousarray(rows).view(dtype).reshape(count, width).astype(np.float64)
    if acc.get("normalized") and dtype.kind in "iu":
        out /= np.iinfo(dtype).max
    if not np.isfinite(out).all():
        raise _Bad(f"accessor {index} holds NaN or infinite values")
    return out


def _numbers(node: dict, key: str, default: list[float]) -> np.ndarray:
    value = node.get(key, default)
    try:
        out = np.array(value, dtype=float).reshape(len(default))
    except (TypeError, ValueError):
        raise _Bad(f"node {node.get('name', '?')!r}: {key} is not {len(default)} numbers") from None
    if not np.isfinite(out).all() or (np.abs(out) > 1e9).any():
        raise _Bad(f"node {node.get('name', '?')!r}: {key} is not finite or beyond 1e9")
    return out


def _node_matrix(node: dict) -> np.ndarray:
    if "matrix" in node:
        return _numbers(node, "matrix", [0.0] * 16).reshape(4, 4).T
    t = _numbers(node, "translation", [0.0, 0.0, 0.0])
    x, y, z, w = _numbers(node, "rotation", [0.0, 0.0, 0.0, 1.0])
    s = _numbers(node, "scale", [1.0, 1.0, 1.0])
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
        return _read_skinned(path)
    except (OSError, ValueError, KeyError, TypeError, IndexError, struct.error,
            UnicodeDecodeError) as err:
        why = err.strerror if isinstance(err, OSError) and err.strerror else str(err).splitlines()[0]
        if isinstance(err, KeyError):
            why = f"missing {err}"
        raise DualgaitInputError(path, f"not a readable glTF file: {why}") from None


def _parents_of(nodes: list) -> dict[int, int]:
    """Each node's parent; refuse children out of range, two parents or a cycle (iteratively)."""
    parent_of: dict[int, int] = {}
    for i, n in enumerate(nodes):
        if not isinstance(n, dict):
            raise _Bad(f"nodes[{i}] is not an object")
        for c in n.get("children", []):
            if not isinstance(c, int) or not 0 <= c < len(nodes):
                raise _Bad(f"node {i} has child {c!r}, which does not exist")
            if c == i:
                raise _Bad(f"node {i} is its own child")
            if c in parent_of:
                raise _Bad(f"node {c} has two parents ({parent_of[c]} and {i})")
            parent_of[c] = i
    rooted: set[int] = set()
    for start in parent_of:
        path, p = [start], parent_of.get(start)
        on_path = {start}
        while p is not None and p not in rooted:
            if p in on_path:
                raise _Bad(f"the node hierarchy has a cycle through node {p}")
            path.append(p)
            on_path.add(p)
            p = parent_of.get(p)
        rooted.update(path)
    return parent_of


def _read_skinned(path: Path) -> dict:
    doc, buffers = _read_container(path)
    nodes = _list(doc, "nodes")
    parent_of = _parents_of(nodes)
    holder = next((i for i, n in enumerate(nodes) if "mesh" in n and "skin" in n), None)
    if holder is None:
        raise DualgaitInputError(path, "mesh has no skeleton (no skinned mesh in the glTF file)")
    skin = _item(doc, "skins", nodes[holder]["skin"], f"node {holder}")
    joints = list(skin["joints"])
    if not joints or not all(isinstance(j, int) and 0 <= j < len(nodes) for j in joints):
        raise _Bad("the skin's joints are empty or name nodes that do not exist")
    if len(set(joints)) != len(joints):
        raise _Bad("the skin lists a joint twice")
    world: dict[int, np.ndarray] = {}

    def world_of(i: int) -> np.ndarray:
        chain = []
        while i not in world:
            chain.append(i)
            if i not in parent_of:
                break
            i = parent_of[i]
        for k in reversed(chain):
            local = _node_matrix(nodes[k])
            world[k] = world[parent_of[k]] @ local if k in parent_of else local
        return world[chain[0]] if chain else world[i]

    if "inverseBindMatrices" in skin:
        ibm = _accessor(doc, buffers, skin["inverseBindMatrices"])
        if ibm.shape != (len(joints), 16):
            raise _Bad(f"inverseBindMatrices holds {len(ibm)} matrices for {len(joints)} joints")
        ibm = ibm.reshape(-1, 4, 4).transpose(0, 2, 1)
    else:
        ibm = np.broadcast_to(np.eye(4), (len(joints), 4, 4))
    skin_mats = np.stack([world_of(j) for j in joints]) @ ibm
    verts, faces, idx, wts = [], [], [], []
    for prim in _item(doc, "meshes", nodes[holder]["mesh"], f"node {holder}")["primitives"]:
        if prim.get("mode", 4) != 4:
            continue
        attrs = prim["attributes"]
        pos = _accessor(doc, buffers, attrs["POSITION"])
        j_sets = [_accessor(doc, buffers, attrs[k]) for k in ("JOINTS_0", "JOINTS_1") if k in attrs]
        w_sets = [_accessor(doc, buffers, attrs[k]) for k in ("WEIGHTS_0", "WEIGHTS_1") if k in attrs]
        if not j_sets:
            raise DualgaitInputError(path, "mesh primitive has no skin weights (JOINTS_0)")
        if len(w_sets) != len(j_sets) or pos.shape[1] != 3 or any(
                a.shape != (len(pos), 4) for a in j_sets + w_sets):
            raise _Bad("POSITION, JOINTS_n and WEIGHTS_n disagree in count or width")
        tri = (_accessor(doc, buffers, prim["indices"]).astype(np.int64)
               if "indices" in prim else np.arange(pos.shape[0])[:, None])
        if tri.size % 3:
            raise _Bad(f"{tri.size} triangle indices is not a multiple of 3")
        tri = tri.reshape(-1, 3)
        if tri.size and (tri.min() < 0 or tri.max() >= len(pos)):
            raise _Bad(f"a face index ({int(tri.max())}) is out of range for {len(pos)} vertices")
        ji = np.concatenate(j_sets, axis=1).astype(np.int64)
        if ji.min() < 0 or ji.max() >= len(joints):
            raise _Bad(f"a skin joint index ({int(ji.max())}) is out of range for "
                       f"{len(joints)} joints")
        faces.append(tri + sum(v.shape[0] for v in verts))
        verts.append(pos)
        idx.append(ji)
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
        extras = nodes[j].get("extras")
        tail = extras.get("tail") if isinstance(extras, dict) else None
        if isinstance(tail, list) and len(tail) == 3:
            tails[k] = _numbers({"tail": tail}, "tail", [0.0, 0.0, 0.0])
    names = tuple(str(nodes[j].get("name", f"joint_{k}")) for k, j in enumerate(joints))
    return {"vertices": posed, "faces": np.concatenate(faces), "joint_names": names,
            "joint_parents": np.array(parents), "joint_heads": heads, "joint_tails": tails,
            "skin_indices": ji, "skin_weights": jw}
