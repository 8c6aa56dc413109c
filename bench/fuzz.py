"""Fuzz every reader through the commands that read it, before and after a change.

    python bench/fuzz.py [--base REV] [--kinds bvh,glb,...] [--work DIR] [--every N]

Generates damaged, extreme and hostile files of every input kind (BVH, glTF/GLB
and .npz characters, result, truth, camera and model .npz files, videos and
image folders, training sets, flags): truncations at every section boundary, wrong counts,
NaN/inf/1e308 in numeric fields, cycles, out-of-range indices, hostile URIs,
huge declared sizes and wrong encodings. Each goes through ``dualgait`` in a
forked child (``dualgait.cli.main`` in-process, stderr captured at the file
descriptor, so C libraries' lines count too). A case is *clean* when it ends
with exit status 2 and exactly one stderr line ``dualgait: error: ...`` that
names the file (or the flag), within 30 s and 1 GB more memory, with no
traceback, and leaves its output folder as it was. Cases marked *valid* (a
BOM, UTF-16 with a byte-order mark, a deep but well-formed hierarchy ...) may
instead succeed with status 0.

The same generated cases run against the working tree ("after") and against
``--base`` (default: the merge-base with ``main``), unpacked with ``git archive``
into the package layout ("before"); the table gives cases tried and clean per
kind. ``--every N`` keeps every N-th case of each kind (a quicker run).
"""

from __future__ import annotations

import argparse
import base64
import copy
import io
import json
import os
import re
import resource
import signal
import struct
import subprocess
import sys
import tempfile
import time
import traceback
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
TIME_LIMIT_S = 30.0
MEMORY_LIMIT_B = 1 << 30
RIG_KEYS = ("vertices_tpose", "faces", "joint_names", "joint_parents", "joint_heads_tpose",
            "joint_tails_tpose", "skin_joint_indices", "skin_weights")
TRUTH_KEYS = ("joint_names", "joints", "hip3d", "heading", "view_deg", "cycles", "fps", "source_body")
KINDS = ("bvh", "glb", "gltf", "rig", "result", "truth", "camera", "model", "dataset", "video", "flags")


@dataclass
class Case:
    kind: str
    name: str
    argv: list[str]
    needle: str  # must appear in the error line: the damaged file's name, or the flag
    watch: str  # folder that must be left as it was
    valid: bool = False  # a legitimate input: succeeding (status 0) is clean too


@dataclass
class Outcome:
    kind: str
    name: str
    clean: bool
    why: str
    code: int | None
    seconds: float
    peak_mb: float


# ---------------------------------------------------------------- generic damage of files


def npz_bytes(arrays: dict[str, np.ndarray], compress: bool = False) -> bytes:
    buf = io.BytesIO()
    (np.savez_compressed if compress else np.savez)(buf, **arrays)
    return buf.getvalue()


def npy_member(header: dict, payload: bytes) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)
    return buf.getvalue() + payload


def zip_boundaries(data: bytes) -> list[int]:
    """Offsets of every local header, every member's data, the central directory and its end."""
    cuts = set()
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        for info in zf.infolist():
            cuts.update({info.header_offset, info.header_offset + 30,
                         info.header_offset + 30 + len(info.filename) + info.compress_size // 2})
    cd = data.rfind(b"PK\x01\x02")
    eocd = data.rfind(b"PK\x05\x06")
    cuts.update({0, 1, 4, cd, eocd, eocd + 10, len(data) - 1})
    return sorted(c for c in cuts if 0 <= c < len(data))


def npz_variants(good: dict[str, np.ndarray], keys: tuple[str, ...] | None = None
                 ) -> list[tuple[str, bytes]]:
    """Damaged copies of an .npz file: truncations, dropped, non-finite, reshaped, swapped,
    object and hugely declared members (of ``keys``, the members the reader uses; default all)."""
    raw = npz_bytes(good, compress=True)
    out = [(f"cut{c}", raw[:c]) for c in zip_boundaries(raw)]
    out.append(("junk", bytes(range(256)) * 8))
    with zipfile.ZipFile(io.BytesIO(raw)) as zf:  # a flipped byte in the first member's data
        info = zf.infolist()[0]
        at = info.header_offset + 30 + len(info.filename) + info.compress_size // 2
    out.append(("crc", raw[:at] + bytes([raw[at] ^ 0xFF]) + raw[at + 1:]))
    for key, value in good.items():
        if keys is not None and key not in keys:
            continue
        arrays = dict(good)
        del arrays[key]
        out.append((f"drop_{key}", npz_bytes(arrays)))
        if value.dtype.kind == "f" and value.size:
            for label, bad in (("nan", np.nan), ("inf", np.inf), ("big", 1e308)):
                v = value.copy()
                v.flat[v.size // 2] = bad
                out.append((f"{label}_{key}", npz_bytes({**good, key: v})))
        if value.ndim >= 1 and len(value) > 1:
            out.append((f"short_{key}", npz_bytes({**good, key: value[:-1]})))
        if value.size > 1:
            out.append((f"flat_{key}", npz_bytes({**good, key: value.reshape(-1)[:1]})))
        out.append((f"str_{key}", npz_bytes({**good, key: np.array(["1"])})))
        out.append((f"object_{key}", npz_bytes({**good, key: np.array([{"x": 1}], dtype=object)})))
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            for k, v in good.items():
                if k == key:
                    zf.writestr(f"{k}.npy", npy_member({"descr": "<f8", "fortran_order": False,
                                                        "shape": (1 << 32,)}, bytes(64)))
                else:
                    with zf.open(f"{k}.npy", "w") as fh:
                        np.lib.format.write_array(fh, np.asanyarray(v), allow_pickle=False)
        out.append((f"huge_{key}", buf.getvalue()))
    floats = [k for k, v in good.items()
              if v.dtype.kind == "f" and v.ndim >= 2 and (keys is None or k in keys)]
    if len(floats) >= 2:
        a, b = floats[:2]
        out.append((f"swap_{a}_{b}", npz_bytes({**good, a: good[b], b: good[a]})))
    return out


# ---------------------------------------------------------------- the inputs


def good_bvh_text(frames: int = 40) -> str:
    text = (REPO / "assets" / "motions" / "gait_00.bvh").read_text()
    head, _, rest = text.partition("MOTION")
    lines = rest.strip().splitlines()
    rows = lines[2:2 + frames]
    return f"{head}MOTION\nFrames: {len(rows)}\n{lines[1]}\n" + "\n".join(rows) + "\n"


def bvh_variants(long: bool = True) -> list[tuple[str, bytes, bool]]:
    """(name, bytes, valid) BVH files; ``long`` adds a 20 MB one above the frame limit."""
    text = good_bvh_text()
    lines = text.splitlines(keepends=True)
    out: list[tuple[str, bytes, bool]] = []
    enc = text.encode()
    motion = next(i for i, line in enumerate(lines) if line.strip() == "MOTION")
    for i in range(len(lines)):  # truncation at every line of the hierarchy and the header
        if i <= motion + 3 or i == len(lines) - 1:
            out.append((f"cut_line{i}", "".join(lines[:i]).encode(), False))
    out.append(("cut_midrow", enc[:len(enc) - 40], False))
    body = "".join(lines[motion + 3:])
    head = "".join(lines[:motion + 1])
    ft = lines[motion + 2]
    for n in ("0", "-1", "41", "39", "1e3", "abc", "1000000000000", "210000"):
        out.append((f"frames_{n}", f"{head}Frames: {n}\n{ft}{body}".encode(), False))
    for t in ("0", "-1", "nan", "inf", "1e308", "x"):
        out.append((f"frametime_{t}", f"{head}Frames: 40\nFrame Time: {t}\n{body}".encode(), False))
    offsets = [i for i, line in enumerate(lines) if line.strip().startswith("OFFSET")]
    for k, i in enumerate(offsets[::6]):
        for bad in ("nan", "inf", "1e308", "-1e308", "zero"):
            mod = lines[:]
            mod[i] = re.sub(r"OFFSET\s+\S+", f"OFFSET {bad}", mod[i])
            out.append((f"offset{k}_{bad}", "".join(mod).encode(), False))
    chans = [i for i, line in enumerate(lines) if line.strip().startswith("CHANNELS")]
    for bad in ("7", "-1", "2", "x"):
        mod = lines[:]
        mod[chans[1]] = re.sub(r"CHANNELS\s+\d+", f"CHANNELS {bad}", mod[chans[1]])
        out.append((f"channels_{bad}", "".join(mod).encode(), False))
    mod = lines[:]
    mod[chans[0]] = mod[chans[0]].replace("Xposition", "Wposition")
    out.append(("channel_name", "".join(mod).encode(), False))
    first = motion + 3
    for row in (first, first + 20, len(lines) - 1):
        for bad in ("nan", "inf", "1e308", "-inf", "1e12", "0x1p3"):
            mod = lines[:]
            vals = mod[row].split()
            vals[0 if bad == "1e12" else 5] = bad
            mod[row] = " ".join(vals) + "\n"
            out.append((f"row{row}_{bad}", "".join(mod).encode(), False))
        mod = lines[:]
        mod[row] = mod[row].rstrip("\n") + " 0\n"
        out.append((f"row{row}_extra", "".join(mod).encode(), False))
        mod = lines[:]
        mod[row] = " ".join(mod[row].split()[:-1]) + "\n"
        out.append((f"row{row}_missing", "".join(mod).encode(), False))
    out.append(("unbalanced", text.replace("}", "", 1).encode(), False))
    out.append(("extra_brace", text.replace("MOTION", "}\nMOTION").encode(), False))
    deep = ("HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation "
            "Xrotation Yrotation\n" + "".join(f"JOINT j{k}\n{{\nOFFSET 0 0.1 0\nCHANNELS 3 Zrotation "
                                               "Xrotation Yrotation\n" for k in range(5000))
            + "}\n" * 5001 + "MOTION\nFrames: 2\nFrame Time: 0.01\n"
            + ("0 " * (6 + 3 * 5000) + "\n") * 2)
    out.append(("deep5000", deep.encode(), True))
    out.append(("bom", b"\xef\xbb\xbf" + enc, True))
    out.append(("utf16_bom", text.encode("utf-16"), True))
    out.append(("utf16le_nobom", text.encode("utf-16-le"), False))
    out.append(("latin1_name", text.replace("Hips", "H\xefps", 1).encode("latin-1"), True))
    out.append(("crlf", text.replace("\n", "\r\n").encode(), True))
    out.append(("empty", b"", False))
    out.append(("blank", b"  \n\n\t\n", False))
    out.append(("binary", bytes(range(256)) * 16, False))
    out.append(("no_motion", text[:text.index("MOTION")].encode(), False))
    if not long:
        return out
    width = len(lines[first].split())
    rows = 101_000  # above the default frame limit, in small rows (20 MB)
    big = f"{head}Frames: {rows}\n{ft}" + ("0 " * width + "\n") * rows
    out.append(("long101k", big.encode(), False))
    return out


def glb_parts(path: Path) -> tuple[dict, bytes]:
    data = path.read_bytes()
    jlen = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + jlen])
    blen = struct.unpack_from("<I", data, 20 + jlen)[0]
    return doc, data[28 + jlen:28 + jlen + blen]


def make_glb(doc: dict, binary: bytes) -> bytes:
    j = json.dumps(doc).encode()
    j += b" " * (-len(j) % 4)
    binary = binary + b"\0" * (-len(binary) % 4)
    body = struct.pack("<II", len(j), 0x4E4F534A) + j + struct.pack("<II", len(binary), 0x004E4942) + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def gltf_doc_variants(doc: dict, binary: bytes) -> list[tuple[str, dict, bytes]]:
    """(name, document, binary) with one thing wrong each."""
    out = []

    def mod(name, fn, data=None):
        d = copy.deepcopy(doc)
        fn(d)
        out.append((name, d, binary if data is None else data))

    joints = doc["skins"][0]["joints"]
    holder = next(i for i, n in enumerate(doc["nodes"]) if "skin" in n)
    prim = doc["meshes"][doc["nodes"][holder]["mesh"]]["primitives"][0]
    pos_acc = prim["attributes"]["POSITION"]
    for key in ("skins", "nodes", "meshes", "accessors", "bufferViews", "buffers"):
        mod(f"no_{key}", lambda d, k=key: d.pop(k, None))
    mod("no_joints0", lambda d: d["meshes"][0]["primitives"][0]["attributes"].pop("JOINTS_0"))
    mod("no_skin_ref", lambda d: d["nodes"][holder].pop("skin"))
    mod("skin_joint_oob", lambda d: d["skins"][0]["joints"].append(10**6))
    mod("skin_oob", lambda d: d["nodes"][holder].update(skin=7))
    mod("count_huge", lambda d: d["accessors"][pos_acc].update(count=2**31))
    mod("count_zero", lambda d: d["accessors"][pos_acc].update(count=0))
    mod("view_oob", lambda d: d["accessors"][pos_acc].update(bufferView=999))
    mod("offset_huge", lambda d: d["accessors"][pos_acc].update(byteOffset=2**40))
    mod("stride_small",
        lambda d: d["bufferViews"][d["accessors"][pos_acc]["bufferView"]].update(byteStride=1))
    mod("ctype_bad", lambda d: d["accessors"][pos_acc].update(componentType=1))
    mod("type_bad", lambda d: d["accessors"][pos_acc].update(type="MAT9"))
    mod("self_child", lambda d: d["nodes"][joints[1]].setdefault("children", []).append(joints[1]))
    mod("cycle", lambda d: d["nodes"][joints[-1]].setdefault("children", []).append(joints[0]))
    mod("child_oob", lambda d: d["nodes"][joints[2]].setdefault("children", []).append(10**6))
    for label, bad in (("nan", float("nan")), ("inf", float("inf")), ("big", 1e308)):
        mod(f"translation_{label}", lambda d, b=bad: d["nodes"][joints[1]].update(translation=[b, 0, 0]))
        mod(f"scale_{label}", lambda d, b=bad: d["nodes"][joints[0]].update(scale=[b, 1, 1]))
    mod("rotation_short", lambda d: d["nodes"][joints[1]].update(rotation=[0, 0]))
    mod("ibm_count", lambda d: d["accessors"][d["skins"][0]["inverseBindMatrices"]].update(count=1))
    if "indices" in prim:
        idx_acc = doc["accessors"][prim["indices"]]
        view = doc["bufferViews"][idx_acc["bufferView"]]
        start = view.get("byteOffset", 0) + idx_acc.get("byteOffset", 0)
        size = {5121: 1, 5123: 2, 5125: 4}[idx_acc["componentType"]]
        data = bytearray(binary)
        data[start:start + size] = b"\xff" * size
        out.append(("face_oob", copy.deepcopy(doc), bytes(data)))
    acc = doc["accessors"][pos_acc]
    view = doc["bufferViews"][acc["bufferView"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    for label, value in (("nan", np.nan), ("inf", np.inf), ("big", 3e38)):
        data = bytearray(binary)
        data[start + 4:start + 8] = np.float32(value).tobytes()
        out.append((f"vertex_{label}", copy.deepcopy(doc), bytes(data)))
    return out


def hostile_uris(work: Path) -> list[tuple[str, str]]:
    (work / "outside.bin").write_bytes(bytes(1024))
    return [("uri_abs", "/etc/passwd"), ("uri_dotdot", "../outside.bin"),
            ("uri_dotdot2", "../../../../../../etc/passwd"), ("uri_devzero", "/dev/zero"),
            ("uri_file", "file:///dev/zero"), ("uri_http", "http://127.0.0.1:9/x.bin"),
            ("uri_encoded", "%2e%2e/outside.bin"), ("uri_missing", "nothere.bin"),
            ("uri_data_bad", "data:application/octet-stream;base64,@@@@"),
            ("uri_symlink", "link.bin"), ("uri_fifo", "fifo.bin"), ("uri_dir", "."),
            ("uri_data_short",
             "data:application/octet-stream;base64," + base64.b64encode(bytes(16)).decode())]


# ---------------------------------------------------------------- building the cases


def _fixtures(work: Path) -> dict[str, Path]:
    """A small model, a short sequence, its truth and a result folder (made with the new code)."""
    from dualgait.assets import default_motions
    from dualgait.render.characters import default_characters
    from dualgait.render.sequence import SequenceCamera, render_sequence

    fix = work / "fixtures"
    paths = {"model": fix / "model.npz", "seq": fix / "seq", "result": fix / "result",
             "motion": fix / "good.bvh", "character": default_characters()[0]}
    if not paths["result"].is_dir():
        from dualgait.model.fit import fit_dual_model
        from dualgait.model.kggm import KGGM
        from dualgait.model.vggm import VGGM
        from dualgait.render.dataset import RenderConfig, load_training, render_training
        from dualgait.track.observe import from_folder
        from dualgait.track.result import save_result
        from dualgait.track.tracker import GaitTracker

        fix.mkdir(parents=True, exist_ok=True)
        render_training(default_motions()[:3], default_characters()[:2], fix / "train",
                        RenderConfig(views=(0.0, 90.0, 180.0, 270.0), n_poses=12), workers=1,
                        progress=False)
        model = fit_dual_model(load_training(fix / "train"), kggm=KGGM(6), vggm=VGGM(8), progress=False)
        model.save(paths["model"])
        render_sequence(default_motions()[5], default_characters()[1], paths["seq"],
                        SequenceCamera(view_deg=60), fps=6, progress=False)
        result = GaitTracker(model, algorithm="alg1", n_particles=20, random_state=0,
                             progress=False).track(from_folder(paths["seq"] / "frames"))
        result.meta["model"] = str(paths["model"])
        save_result(result, paths["result"])
    paths["motion"].write_text(good_bvh_text(frames=10**6))  # the whole walk: cycles for render
    return paths


def _load(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as d:
        return {k: d[k] for k in d.files}


def make_cases(work: Path) -> list[Case]:
    fx = _fixtures(work)
    cases: list[Case] = []
    files = work / "cases"
    files.mkdir(parents=True, exist_ok=True)

    def out_dir(name: str) -> Path:
        d = work / "out" / name
        d.mkdir(parents=True, exist_ok=True)
        (d / "keep.txt").write_text("left as it was\n")
        return d

    seq = ["--fps", "1", "--distance", "6"]
    for name, data, valid in bvh_variants():
        f = files / f"bvh_{name}.bvh"
        f.write_bytes(data)
        o = out_dir(f"bvh_{name}")
        cases.append(Case("bvh", f"inspect {name}", ["motions", "inspect", str(f)], f.name, str(o), valid))
        cases.append(Case("bvh", f"joints {name}", ["motions", "joints", str(f), "--out",
                                                    str(o / "j.npz")], f.name, str(o), valid))
        cases.append(Case("bvh", f"sequence {name}", ["render", "sequence", "--motion", str(f),
                                                      "--character", str(fx["character"]), "--out",
                                                      str(o / "seq"), *seq], f.name, str(o),
                          valid and name in ("bom", "utf16_bom", "crlf", "latin1_name")))
    glb = fx["character"].with_name(fx["character"].name.replace("_rig.npz", ".glb"))
    doc, binary = glb_parts(glb)
    raw = glb.read_bytes()
    jlen = struct.unpack_from("<I", raw, 12)[0]
    glb_cases = [(f"cut{c}", raw[:c]) for c in (0, 4, 8, 12, 16, 20, 20 + jlen // 2, 20 + jlen,
                                                 24 + jlen, 28 + jlen, 28 + jlen + 1000, len(raw) - 4)]
    glb_cases += [(n, make_glb(d, b)) for n, d, b in gltf_doc_variants(doc, binary)]
    glb_cases.append(("bin_declared_huge", raw[:20 + jlen] + struct.pack("<II", 2**31, 0x004E4942)
                      + raw[28 + jlen:]))
    glb_cases.append(("json_not_utf8", raw[:20] + b"\xff\xfe" + raw[22:]))
    for name, data in glb_cases:
        f = files / f"glb_{name}.glb"
        f.write_bytes(data)
        o = out_dir(f"glb_{name}")
        cases.append(Case("glb", name, ["render", "sequence", "--motion", str(fx["motion"]), "--character",
                                        str(f), "--out", str(o / "seq"), *seq], f.name, str(o)))
    for name, uri in hostile_uris(work / "cases"):
        folder = files / f"gltf_{name}"
        folder.mkdir(exist_ok=True)
        d = copy.deepcopy(doc)
        d["buffers"][0]["uri"] = uri
        d["buffers"][0]["byteLength"] = len(binary)
        if name == "uri_symlink" and not (folder / "link.bin").exists():
            os.symlink("/dev/zero", folder / "link.bin")
        if name == "uri_fifo" and not (folder / "fifo.bin").exists():
            os.mkfifo(folder / "fifo.bin")
        f = folder / "character.gltf"
        f.write_text(json.dumps(d))
        o = out_dir(f"gltf_{name}")
        cases.append(Case("gltf", name, ["render", "sequence", "--motion", str(fx["motion"]),
                                         "--character", str(f), "--out", str(o / "seq"), *seq],
                          f.name, str(o)))
    d = copy.deepcopy(doc)
    d["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(binary).decode()
    folder = files / "gltf_data_uri_ok"
    folder.mkdir(exist_ok=True)
    (folder / "character.gltf").write_text(json.dumps(d))
    o = out_dir("gltf_data_uri_ok")
    cases.append(Case("gltf", "data_uri_ok", ["render", "sequence", "--motion", str(fx["motion"]),
                                              "--character", str(folder / "character.gltf"), "--out",
                                              str(o / "seq"), *seq], "character.gltf", str(o), True))
    rig = _load(fx["character"])
    rig_extra = []
    p = rig["joint_parents"].copy()
    p[3] = 3
    rig_extra.append(("self_parent", npz_bytes({**rig, "joint_parents": p})))
    p = rig["joint_parents"].copy()
    p[0] = len(p) - 1
    rig_extra.append(("parent_cycle", npz_bytes({**rig, "joint_parents": p})))
    p = rig["joint_parents"].copy()
    p[2] = 10**6
    rig_extra.append(("parent_oob", npz_bytes({**rig, "joint_parents": p})))
    f_ = rig["faces"].copy()
    f_[5, 1] = 10**7
    rig_extra.append(("face_oob", npz_bytes({**rig, "faces": f_})))
    s_ = rig["skin_joint_indices"].copy()
    s_[0, 0] = -5
    rig_extra.append(("skin_oob", npz_bytes({**rig, "skin_joint_indices": s_})))
    rig_extra.append(("faces_float", npz_bytes({**rig, "faces": rig["vertices_tpose"]})))
    v = rig["vertices_tpose"].copy()
    v *= 1e9
    rig_extra.append(("absurd_size", npz_bytes({**rig, "vertices_tpose": v})))
    for name, data in npz_variants(rig, RIG_KEYS) + rig_extra:
        f = files / f"rig_{name}_rig.npz"
        f.write_bytes(data)
        o = out_dir(f"rig_{name}")
        cases.append(Case("rig", name, ["render", "sequence", "--motion", str(fx["motion"]), "--character",
                                        str(f), "--out", str(o / "seq"), *seq], f.name, str(o),
                          name in ("short_faces", "nan_joint_tails_tpose")))  # still a usable rig
    truth_path = fx["seq"] / "truth.npz"
    result = _load(fx["result"] / "result.npz")
    meta = json.loads(str(result["meta"]))
    str_version = np.array(json.dumps({**meta, "version": "1"}))
    res_extra = [("version_str", npz_bytes({**result, "meta": str_version})),
                 ("meta_notjson", npz_bytes({**result, "meta": np.array("{")})),
                 ("parents_cycle", npz_bytes({**result, "parents": np.roll(result["parents"], 1)}))]
    for name, data in npz_variants(result, tuple(k for k in result if k != "joints_world")) + res_extra:
        folder = files / f"result_{name}"
        folder.mkdir(exist_ok=True)
        (folder / "result.npz").write_bytes(data)
        cases.append(Case("result", name, ["evaluate", str(folder), "--truth", str(truth_path)],
                          folder.name, str(folder), name in ("nan_hip3d", "nan_heading")))  # uncalibrated
    truth = _load(truth_path)
    tr_extra = [("cycles_oob", npz_bytes({**truth, "cycles": truth["cycles"] + 10**6})),
                ("cycles_reversed", npz_bytes({**truth, "cycles": truth["cycles"][..., ::-1].copy()}))]
    for name, data in npz_variants(truth, TRUTH_KEYS) + tr_extra:
        f = files / f"truth_{name}.npz"
        f.write_bytes(data)
        cases.append(Case("truth", name, ["evaluate", str(fx["result"]), "--truth", str(f)], f.name,
                          str(fx["result"]), name in ("drop_source_body", "short_cycles")))  # optional
    cam = {k: truth[k] for k in ("K", "R", "t", "image_size")}
    cam_extra = [("R_scaled", npz_bytes({**cam, "R": cam["R"] * 3})),
                 ("focal_zero", npz_bytes({**cam, "K": cam["K"] * 0})),
                 ("t_1e12", npz_bytes({**cam, "t": cam["t"] + 1e12}))]
    track = ["--particles", "10", "--algorithm", "alg1", "--quiet"]
    for name, data in npz_variants(cam) + cam_extra:
        f = files / f"camera_{name}.npz"
        f.write_bytes(data)
        o = out_dir(f"camera_{name}")
        cases.append(Case("camera", name, ["track", str(fx["model"]), str(fx["seq"] / "frames"), "--camera",
                                           str(f), "--out", str(o / "r"), *track], f.name, str(o),
                          name == "drop_image_size"))  # optional
    model = _load(fx["model"])
    for name, data in npz_variants(model)[::3]:
        f = files / f"model_{name}.npz"
        f.write_bytes(data)
        cases.append(Case("model", name, ["lowerbound", str(f), "--motion", str(fx["motion"])], f.name,
                          str(files)))
    cases += dataset_cases(work / "fixtures" / "train", files, out_dir)
    import cv2

    frames = sorted((fx["seq"] / "frames").glob("*.png"))
    video = files / "video_good.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 6,
                             cv2.imread(str(frames[0])).shape[1::-1])
    for fr in frames:
        writer.write(cv2.imread(str(fr)))
    writer.release()
    vraw = video.read_bytes()
    vids = [("empty.mp4", b""), ("junk.mp4", bytes(range(256)) * 64), ("cut_head.avi", vraw[:200]),
            ("text.avi", b"not a video\n" * 100)]
    for name, data in vids:
        f = files / f"video_{name}"
        f.write_bytes(data)
        o = out_dir(f"video_{name}")
        cases.append(Case("video", name, ["track", str(fx["model"]), str(f), "--out", str(o / "r"), *track],
                          f.name, str(o)))
    for name, fill in (("empty_folder", None), ("text_pngs", b"not an image"), ("cut_pngs", "cut")):
        folder = files / f"images_{name}"
        folder.mkdir(exist_ok=True)
        if fill is not None:
            for fr in frames[:5]:
                (folder / fr.name).write_bytes(fill if fill != "cut" else fr.read_bytes()[:40])
        o = out_dir(f"images_{name}")
        cases.append(Case("video", name, ["track", str(fx["model"]), str(folder), "--out", str(o / "r"),
                                          *track], folder.name, str(o)))
    o = out_dir("flags")
    m, c = str(fx["motion"]), str(fx["character"])
    rseq = ["render", "sequence", "--motion", m, "--character", c, "--out", str(o / "s")]
    trk = ["track", str(fx["model"]), str(fx["seq"] / "frames"), "--out", str(o / "r")]
    flag_cases = [
        ([*rseq, "--view", "nan"], "--view"),
        ([*rseq, "--orbit", "nan:nan"],
         "--orbit"),
        ([*rseq, "--distance", "0"],
         "--distance"),
        ([*rseq, "--fps", "inf"], "--fps"),
        (["render", "training", "--motions", m, "--characters", c, "--out", str(o / "t"), "--angles", "inf"],
         "--angles"),
        (["render", "training", "--motions", m, "--characters", c, "--out", str(o / "t"), "--distance", "0"],
         "--distance"),
        (["render", "training", "--motions", m, "--characters", c, "--out", str(o / "t"), "--views", "0"],
         "--views"),
        (["render", "training", "--motions", m, "--characters", c, "--out", str(o / "t"), "--elevation",
          "nan"], "--elevation"),
        ([*trk, "--seed", "-1"], "--seed"),
        ([*trk, "--seed", str(2**40)],
         "--seed"),
        ([*trk, "--particles", "x"],
         "--particles"),
        ([*trk, "--init", "inf", "0"],
         "--init"),
        ([*trk, "--fps", "nan"], "--fps"),
        (["motions", "synth", "--out", str(o / "y"), "--seed", "-3"], "--seed"),
        (["motions", "synth", "--out", str(o / "y"), "--fps", "nan"], "--fps"),
        (["motions", "joints", m, "--out", str(o / "j.npz"), "--scale", "inf"], "--scale"),
        (["fit", str(work / "fixtures" / "train"), "--out", str(o / "m.npz"), "--kernels", "1", "1"],
         "--kernels"),
        (["data", "cmu", "01_01", "--out", str(o / "c"), "--timeout", "nan"], "--timeout"),
    ]
    for k, (argv, flag) in enumerate(flag_cases):
        cases.append(Case("flags", f"{k:02d} {flag} {argv[-1]}", argv, flag, str(o)))
    return cases


def dataset_variants(train: Path) -> list[tuple[str, str, bytes | None, bool]]:
    """(name, file in the set, its new bytes or None to delete it, whether the manifest is updated
    to the new file's sha256 too, as a consistent but damaged set would be)."""
    shard = sorted((train / "shards").glob("*.npz"))[0]
    out: list[tuple[str, str, bytes | None, bool]] = []
    for name, data in npz_variants(_load(train / "kinematics.npz"))[::3]:
        out += [(f"kin_{name}", "kinematics.npz", data, False), (f"kin_{name}_rehashed", "kinematics.npz",
                                                                  data, True)]
    for name, data in npz_variants(_load(shard))[::2]:
        out += [(f"shard_{name}", f"shards/{shard.name}", data, True)]
    out.append(("shard_missing", f"shards/{shard.name}", None, False))
    out.append(("shard_extra", "shards/g099_s00.npz", shard.read_bytes(), False))
    other = dict(_load(shard), config_key=np.array("0123456789abcdef"))
    out.append(("shard_other_config", f"shards/{shard.name}", npz_bytes(other, compress=True), True))
    manifest = json.loads((train / "manifest.json").read_text())
    text = json.dumps(manifest).encode()
    out += [(f"manifest_cut{c}", "manifest.json", text[:c], False) for c in (0, 1, len(text) // 2)]
    bad = []
    for key, value in (("gaits", 10**9), ("views", -1), ("poses", "12"), ("shapes", 0)):
        bad.append((f"manifest_{key}_{value}", {**manifest, "counts": {**manifest["counts"], key: value}}))
    bad += [("manifest_version_str", {**manifest, "version": "1"}),
            ("manifest_shape_huge", {**manifest, "config": {**manifest["config"], "shape": [10**6, 60]}}),
            ("manifest_no_shards", {k: v for k, v in manifest.items() if k != "shards"}),
            ("manifest_list", [manifest]),
            ("manifest_shard_hash", {**manifest, "shards": {k: "0" * 64 for k in manifest["shards"]}})]
    out += [(name, "manifest.json", json.dumps(m).encode(), False) for name, m in bad]
    return out


def dataset_cases(train: Path, files: Path, out_dir) -> list[Case]:
    """A copy of the fixture training set per damage, through ``dualgait fit``."""
    import hashlib
    import shutil

    cases = []
    for name, member, data, rehash in dataset_variants(train):
        folder = files / f"dataset_{name}"
        if folder.exists():
            shutil.rmtree(folder)
        shutil.copytree(train, folder)
        target = folder / member
        if data is None:
            target.unlink()
        else:
            target.write_bytes(data)
        if rehash:
            manifest = json.loads((folder / "manifest.json").read_text())
            digest = hashlib.sha256(data).hexdigest()
            if member == "kinematics.npz":
                manifest["kinematics_sha256"] = digest
            else:
                manifest["shards"][Path(member).name] = digest
            (folder / "manifest.json").write_text(json.dumps(manifest, indent=1))
        o = out_dir(f"dataset_{name}")
        cases.append(Case("dataset", name, ["fit", str(folder), "--out", str(o / "m.npz"), "--kernels", "6",
                                            "8", "--pixel-rank", "20"], folder.name, str(o)))
    return cases


# ---------------------------------------------------------------- running them


def _snapshot(folder: str) -> list[tuple[str, int]]:
    root = Path(folder)
    if not root.exists():
        return []
    return sorted((str(p.relative_to(root)), p.stat().st_size if p.is_file() else -1)
                  for p in root.rglob("*") if not p.is_symlink())


def _status_bytes(field: str) -> int:
    """``VmSize`` or ``VmRSS`` of this process, in bytes."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) * 1024
    return 0


def run_case(case: Case, main) -> Outcome:
    """Fork, run ``main(case.argv)`` in the child with stderr to a file, judge the outcome."""
    before = _snapshot(case.watch)
    err_file = tempfile.NamedTemporaryFile(prefix="fuzz-", suffix=".err", delete=False)
    err_file.close()
    vm, rss_now = _status_bytes("VmSize"), _status_bytes("VmRSS")
    t0 = time.monotonic()
    pid = os.fork()
    if pid == 0:  # the child
        os.setpgid(0, 0)
        resource.setrlimit(resource.RLIMIT_AS, (vm + 2 * MEMORY_LIMIT_B, vm + 2 * MEMORY_LIMIT_B))
        fd = os.open(err_file.name, os.O_WRONLY | os.O_TRUNC)
        os.dup2(fd, 2)
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        code = 1
        try:
            code = int(main(case.argv) or 0)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        except BaseException:
            traceback.print_exc()
        finally:
            sys.stderr.flush()
            sys.stdout.flush()
        os._exit(code)
    status, usage, timed_out = None, None, False
    while True:
        wpid, status, usage = os.wait4(pid, os.WNOHANG)
        if wpid:
            break
        if time.monotonic() - t0 > TIME_LIMIT_S:
            timed_out = True
            os.killpg(pid, signal.SIGKILL)
            wpid, status, usage = os.wait4(pid, 0)
            break
        time.sleep(0.02)
    secs = time.monotonic() - t0
    try:
        os.killpg(pid, signal.SIGKILL)  # anything the child left running
    except ProcessLookupError:
        pass
    code = os.waitstatus_to_exitcode(status)
    err = Path(err_file.name).read_text(errors="replace")
    os.unlink(err_file.name)
    peak = max(0, usage.ru_maxrss * 1024 - rss_now)  # the child's peak above what it inherited
    lines = [line for line in re.split(r"[\r\n]+", err) if line.strip()]
    after = _snapshot(case.watch)
    why = ""
    if timed_out:
        why = f"still running after {TIME_LIMIT_S:.0f} s"
    elif "Traceback" in err:
        why = "traceback: " + (lines[-1] if lines else "")
    elif code == 0 and case.valid:
        why = ""
    elif code != 2:
        why = f"exit status {code}: " + (lines[-1] if lines else "(no message)")
    elif len(lines) != 1 or not lines[0].startswith("dualgait: error: "):
        why = f"{len(lines)} stderr lines: " + " | ".join(lines[:3])[:300]
    elif case.needle not in lines[0]:
        why = f"does not name {case.needle}: {lines[0]}"
    if not why and peak > MEMORY_LIMIT_B:
        why = f"peak memory {peak / 2**20:.0f} MB more"
    if not why and code != 0 and after != before:
        why = f"output folder changed: {sorted(set(after) ^ set(before))[:3]}"
    return Outcome(case.kind, case.name, not why, why or (lines[0] if lines else "ok"), code, secs,
                   peak / 2**20)


def run_all(cases: list[Case], source: str | None, report: Path) -> None:
    if source:
        sys.path.insert(0, source)
    import importlib

    import dualgait
    from dualgait.cli import main

    for name in ("dualgait.render.sequence", "dualgait.render.dataset", "dualgait.render.gltf",
                 "dualgait.render.motion.report", "dualgait.model.dual", "dualgait.model.lowerbound",
                 "dualgait.model.fit", "dualgait.track.tracker", "dualgait.track.observe",
                 "dualgait.track.evaluate", "dualgait.track.plots", "dualgait.model.plots", "cv2",
                 "trimesh", "matplotlib.pyplot"):  # imported once here, not in every child
        try:
            importlib.import_module(name)
        except ImportError:
            pass
    where = Path(dualgait.__file__).resolve().parent
    print(f"dualgait from {where}", file=sys.stderr)
    out = []
    for k, case in enumerate(cases):
        o = run_case(case, main)
        out.append(asdict(o))
        mark = "ok " if o.clean else "BAD"
        print(f"[{k + 1}/{len(cases)}] {mark} {case.kind} {case.name}: {o.why[:160]} ({o.seconds:.1f} s)",
              file=sys.stderr, flush=True)
    report.write_text(json.dumps(out, indent=1))


def base_source(rev: str, dest: Path) -> Path:
    """``git archive REV`` unpacked as an importable ``dualgait`` package tree."""
    src = dest / "src"
    if not src.is_dir():
        src.mkdir(parents=True)
        tar = subprocess.run(["git", "-C", str(REPO), "archive", rev], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(src)], input=tar, check=True)
    pkg = dest / "pkg"
    if not pkg.is_dir():
        pkg.mkdir()
        os.symlink(src / "app", pkg / "dualgait")
        for name in ("render", "model", "track", "assets", "blender_addon"):
            os.symlink(src / name, src / "app" / name)
    return pkg


def table(before: list[dict] | None, after: list[dict]) -> str:
    rows = ["| kind | cases | clean before | clean after |", "|---|---:|---:|---:|"]
    total = [0, 0, 0]
    for kind in KINDS:
        a = [o for o in after if o["kind"] == kind]
        if not a:
            continue
        b = [o for o in (before or []) if o["kind"] == kind]
        nb = sum(o["clean"] for o in b) if before is not None else None
        na = sum(o["clean"] for o in a)
        rows.append(f"| {kind} | {len(a)} | {'-' if nb is None else nb} | {na} |")
        total = [total[0] + len(a), total[1] + (nb or 0), total[2] + na]
    rows.append(f"| all | {total[0]} | {total[1] if before is not None else '-'} | {total[2]} |")
    return "\n".join(rows)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default=None, help="base revision (default: merge-base with main)")
    ap.add_argument("--no-base", action="store_true", help="only the working tree")
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--work", default=None, help="work folder (default: a temporary one)")
    ap.add_argument("--every", type=int, default=1, help="keep every N-th case of each kind")
    ap.add_argument("--run", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--source", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--report", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.run:  # a child run over generated cases
        cases = [Case(**c) for c in json.loads(Path(args.run).read_text())]
        run_all(cases, args.source, Path(args.report))
        return 0
    work = Path(args.work or tempfile.mkdtemp(prefix="dualgait-fuzz-"))
    work.mkdir(parents=True, exist_ok=True)
    kinds = set(args.kinds.split(","))
    cases = [c for c in make_cases(work) if c.kind in kinds]
    cases = [c for kind in KINDS for c in [c for c in cases if c.kind == kind][::args.every]]
    (work / "cases.json").write_text(json.dumps([asdict(c) for c in cases]))
    print(f"{len(cases)} cases in {work}", file=sys.stderr)
    reports = {}
    runs = [("after", None)]
    if not args.no_base:
        rev = args.base or subprocess.run(["git", "-C", str(REPO), "merge-base", "HEAD", "main"],
                                          check=True, capture_output=True, text=True).stdout.strip()
        runs.insert(0, ("before", str(base_source(rev, work / f"base-{rev[:10]}"))))
    for label, source in runs:
        report = work / f"{label}.json"
        argv = [sys.executable, __file__, "--run", str(work / "cases.json"), "--report", str(report)]
        if source:
            argv += ["--source", source]
        print(f"--- {label}", file=sys.stderr, flush=True)
        subprocess.run(argv, check=True, cwd=work)
        reports[label] = json.loads(report.read_text())
    after = reports["after"]
    print(table(reports.get("before"), after))
    bad = [o for o in after if not o["clean"]]
    for o in bad:
        print(f"not clean after: {o['kind']} {o['name']}: {o['why'][:200]}")
    slow = max(after, key=lambda o: o["seconds"])
    big = max(after, key=lambda o: o["peak_mb"])
    print(f"slowest case {slow['seconds']:.1f} s ({slow['kind']} {slow['name']}); most memory "
          f"{big['peak_mb']:.0f} MB more ({big['kind']} {big['name']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
