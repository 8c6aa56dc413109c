"""Reading the tracker's files into plain data: the result folder, ``truth.npz`` and BVH headers.

The result folder is the contract written by ``track.result.save_result``:
``result.npz`` (latent variables, kinematics, camera), ``estimated.bvh``,
``silhouettes/NNNNN.png`` and, after evaluation, ``evaluation.json``. Result
frame ``f`` (0-based) is Blender frame ``f + 1``. An uncalibrated result of
known footage also records the footage (meta ``source``: a video or an image
folder, found relative to the result folder first), where each silhouette lies
in it (``image_*``) and a fitted camera placing the estimate on the person
(``fit_*``); ``dualgait track --all-people`` writes a folder of such results,
``person_ID/``, beside ``people.json``. Plain Python and numpy: no ``bpy``
here, so everything is checked before a data-block is made.
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import AddonInputError
from .layouts import CANONICAL_JOINTS

RESULT_FORMAT = "dualgait-track"
RESULT_VERSION = 1
PER_FRAME = ("phase", "phase_std", "view_deg", "view_std", "gait_angle", "gait_std", "valid",
             "shape_weights", "rotations", "joints", "hip3d", "heading")
EVALUATION_SERIES = ("err1_mm", "err2_mm", "view_err_deg")
IMAGE_ARRAYS = ("image_frames", "image_offset", "image_box", "image_hip", "image_height")
FIT_ARRAYS = ("fit_K", "fit_R", "fit_t", "fit_hip3d", "fit_heading", "fit_joints_world")


def _load_npz(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as d:
            return {k: d[k] for k in d.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise AddonInputError(path, f"unreadable ({err})") from None


@dataclass(eq=False)
class Result:
    """A tracker result folder, read and checked (see the module docstring)."""

    folder: Path
    meta: dict
    arrays: dict[str, np.ndarray]
    header: "BvhHeader | None" = None  # of estimated.bvh, read once by read_result
    evaluation: dict[str, np.ndarray] = field(default_factory=dict)
    silhouettes: list[Path] = field(default_factory=list)
    footage: Path | None = None  # the source video or image folder, where it was found

    @property
    def name(self) -> str:
        return self.folder.name or "result"

    @property
    def fps(self) -> float:
        return float(self.arrays["fps"])

    @property
    def n_frames(self) -> int:
        return len(self.arrays["phase"])

    @property
    def unit_m(self) -> float:
        return float(self.meta["unit_m"])

    @property
    def bvh(self) -> Path:
        return self.folder / "estimated.bvh"

    @property
    def calibrated(self) -> bool:
        """With a camera: ``estimated.bvh`` then moves through the world (else it walks in place)."""
        return "K" in self.arrays

    @property
    def placed(self) -> bool:
        """Uncalibrated, with a static camera fitted to put the estimate on its person."""
        return not self.calibrated and all(k in self.arrays for k in FIT_ARRAYS)

    @property
    def has_image(self) -> bool:
        """Whether the result says where each silhouette lies in its footage."""
        return all(k in self.arrays for k in IMAGE_ARRAYS)

    @property
    def footage_kind(self) -> str:
        return str((self.meta.get("source") or {}).get("kind", ""))

    @property
    def person(self) -> int | None:
        person = self.meta.get("person")
        return int(person) if isinstance(person, int) else None

    @property
    def shape_names(self) -> list[str]:
        n = self.arrays["shape_weights"].shape[1]
        names = list(self.meta.get("shape_names") or [])
        return names if len(names) == n else [f"shape{k}" for k in range(n)]

    @property
    def root_position_m(self) -> np.ndarray:
        """Where an uncalibrated ``estimated.bvh`` keeps the root (its first frame), metres.

        Read from the file itself, not assumed: the tracker stands an in-place
        estimate on the floor (root at an ankle's height above the lowest joint).
        """
        return self.header.root_position * self.unit_m

    def world_joints(self) -> np.ndarray:
        """Canonical joints (F, 15, 3), Y up, metres, where ``estimated.bvh`` puts them."""
        if self.calibrated:
            return self.arrays["joints_world"]
        if self.placed:
            return self.arrays["fit_joints_world"]
        return self.arrays["joints"] + self.root_position_m


def read_result(path: str | os.PathLike) -> Result:
    """Read a result folder (or its ``result.npz``); refuse anything else with one clear reason."""
    path = Path(path)
    folder = path.parent if path.name == "result.npz" else path
    npz = folder / "result.npz"
    if not npz.is_file():
        raise AddonInputError(folder, "not a dualgait result folder (no result.npz)")
    arrays = _load_npz(npz)
    try:
        meta = json.loads(str(arrays["meta"]))
    except (KeyError, ValueError) as err:
        raise AddonInputError(npz, f"no readable meta ({err})") from None
    if not isinstance(meta, dict) or meta.get("format") != RESULT_FORMAT or \
            meta.get("version") != RESULT_VERSION:
        got = (meta.get("format"), meta.get("version")) if isinstance(meta, dict) else (None, None)
        raise AddonInputError(npz, f"result format {got[0]} v{got[1]} is not {RESULT_FORMAT} "
                              f"v{RESULT_VERSION}")
    missing = [k for k in PER_FRAME + ("fps", "offsets", "parents", "joint_names") if k not in arrays]
    missing += [k for k in ("unit_m", "skeleton_joints") if k not in meta]
    if missing:
        raise AddonInputError(npz, f"corrupted result: missing {', '.join(missing)}")
    n = len(arrays["phase"])
    wrong = [k for k in PER_FRAME if len(arrays[k]) != n]
    if n < 1 or wrong:
        raise AddonInputError(npz, f"{n} frames, but {', '.join(wrong) or 'nothing'} disagrees")
    if not float(arrays["fps"]) > 0:
        raise AddonInputError(npz, f"fps {float(arrays['fps'])} is not > 0")
    names = [str(x) for x in arrays["joint_names"]]
    if names != list(CANONICAL_JOINTS) or arrays["joints"].shape[1:] != (len(CANONICAL_JOINTS), 3):
        raise AddonInputError(npz, f"joints are not the canonical {len(CANONICAL_JOINTS)}: {names}")
    result = Result(folder, meta, arrays)
    if "K" in arrays and not all(k in arrays for k in ("R", "t", "image_size", "joints_world")):
        raise AddonInputError(npz, "a camera K without R, t, image_size and joints_world")
    if not (folder / "estimated.bvh").is_file():
        raise AddonInputError(folder, "the result has no estimated.bvh")
    for group in (IMAGE_ARRAYS, FIT_ARRAYS):
        present = [k for k in group if k in arrays]
        if present and len(present) < len(group):
            raise AddonInputError(npz, f"corrupted result: {', '.join(present)} without "
                                  f"{', '.join(k for k in group if k not in arrays)}")
        wrong = [k for k in present if k not in ("fit_K", "fit_R", "fit_t") and len(arrays[k]) != n]
        if wrong:
            raise AddonInputError(npz, f"{n} frames, but {', '.join(wrong)} disagrees")
    result.footage = find_footage(folder, meta.get("source"))
    result.header = read_bvh_header(result.bvh)
    result.evaluation = read_evaluation(folder / "evaluation.json", n)
    sil = folder / "silhouettes"
    result.silhouettes = sorted(sil.glob("[0-9]*.png")) if sil.is_dir() else []
    return result


def find_footage(folder: Path, source) -> Path | None:
    """The footage a result names: relative to its folder first (a moved folder with its video
    beside it), else where it was tracked; None when neither exists."""
    if not isinstance(source, dict):
        return None
    tries = [folder / str(source["relative"])] if source.get("relative") else []
    tries += [Path(str(source["path"]))] if source.get("path") else []
    return next((p.resolve() for p in tries if p.exists()), None)


def read_results(path: str | os.PathLike) -> list[Result]:
    """One result, or every ``person_ID`` result of a ``--all-people`` folder (its folder or
    ``people.json``), in id order."""
    path = Path(path)
    folder = path.parent if path.name in ("people.json", "result.npz") else path
    if path.name != "result.npz" and not (folder / "result.npz").is_file() and \
            (folder / "people.json").is_file():
        people = sorted((p for p in folder.glob("person_*") if (p / "result.npz").is_file()),
                        key=lambda p: int(p.name.removeprefix("person_")) if
                        p.name.removeprefix("person_").isdigit() else 1 << 30)
        if not people:
            raise AddonInputError(folder, "people.json but no person_ID/result.npz beside it")
        return [read_result(p) for p in people]
    return [read_result(path)]


def read_evaluation(path: Path, n_frames: int) -> dict[str, np.ndarray]:
    """The per-frame series of ``evaluation.json`` (NaN for null or missing), or {} without one."""
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        per_frame = data.get("per_frame", {}) if isinstance(data, dict) else {}
    except (OSError, ValueError) as err:
        raise AddonInputError(path, f"unreadable evaluation ({err})") from None
    out = {}
    for key in EVALUATION_SERIES:
        values = per_frame.get(key)
        if values is None:
            continue
        if not isinstance(values, list) or len(values) != n_frames:
            raise AddonInputError(path, f"per_frame {key!r} must list {n_frames} numbers")
        try:
            out[key] = np.array([math.nan if v is None else float(v) for v in values])
        except (TypeError, ValueError):
            raise AddonInputError(path, f"per_frame {key!r} holds a non-number") from None
    return out


@dataclass(eq=False)
class Truth:
    """Ground-truth canonical joints (F, 15, 3), Y up, metres, from ``render sequence``."""

    path: Path
    joints: np.ndarray
    fps: float | None


def read_truth_npz(path: str | os.PathLike) -> Truth:
    path = Path(path)
    if not path.is_file():
        raise AddonInputError(path, "no such file")
    d = _load_npz(path)
    if "joints" not in d or "joint_names" not in d:
        raise AddonInputError(path, "not a truth.npz (no joints and joint_names)")
    names = [str(x) for x in d["joint_names"]]
    lacking = [c for c in CANONICAL_JOINTS if c not in names]
    joints = np.asarray(d["joints"], dtype=float)
    if lacking or joints.ndim != 3 or joints.shape[1:] != (len(names), 3):
        raise AddonInputError(path, f"truth joints {joints.shape} do not hold the canonical joints "
                              f"{', '.join(lacking)}".rstrip())
    fps = float(d["fps"]) if "fps" in d else None
    return Truth(path, joints[:, [names.index(c) for c in CANONICAL_JOINTS]], fps)


@dataclass(frozen=True)
class BvhHeader:
    """What a BVH file's hierarchy and MOTION header say (names, parents, offsets, timing)."""

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    frames: int
    frame_time: float
    root_position: np.ndarray = field(default_factory=lambda: np.zeros(3))  # first frame, file units

    def leg_length(self, joint_map: dict[str, str]) -> float:
        """Mean thigh + shin length in file units (from the OFFSETs along each leg chain)."""
        index = {n: j for j, n in enumerate(self.names)}
        legs = []
        for side in "lr":
            total = 0.0
            for top, bottom in ((f"{side}thigh", f"{side}knee"), (f"{side}knee", f"{side}foot")):
                j, stop = index[joint_map[bottom]], index[joint_map[top]]
                while j != stop and j >= 0:
                    total += float(np.linalg.norm(self.offsets[j]))
                    j = self.parents[j]
            legs.append(total)
        return float(np.mean(legs))


def read_bvh_header(path: str | os.PathLike) -> BvhHeader:
    """Joint names, parents and offsets, frame count and frame time of a BVH file."""
    path = Path(path)
    try:
        tokens = path.read_text(encoding="utf-8", errors="replace").split()
    except OSError as err:
        raise AddonInputError(path, f"cannot read ({err.strerror or err})") from None
    names, parents, offsets, stack = [], [], [], []
    root_channels: list[str] = []
    i, frames, frame_time, first = 0, None, None, []
    try:
        while i < len(tokens):
            tok = tokens[i].upper()
            if tok in ("ROOT", "JOINT"):
                names.append(tokens[i + 1])
                parents.append(stack[-1] if stack else -1)
                i += 2
            elif tok == "END":  # End Site { OFFSET x y z }
                stack.append(None)
                i += 2
            elif tok == "{":
                if not stack or stack[-1] is not None or tokens[i - 2].upper() != "END":
                    stack.append(len(names) - 1)
                i += 1
            elif tok == "}":
                stack.pop()
                i += 1
            elif tok == "OFFSET":
                if stack and stack[-1] is not None and len(offsets) < len(names):
                    offsets.append([float(t) for t in tokens[i + 1:i + 4]])
                i += 4
            elif tok == "CHANNELS":
                n = int(tokens[i + 1])
                if len(names) == 1 and not root_channels:
                    root_channels = [t.lower() for t in tokens[i + 2:i + 2 + n]]
                i += 2 + n
            elif tok == "FRAMES:":
                frames = int(tokens[i + 1])
                i += 2
            elif tok == "FRAME" and tokens[i + 1].upper() == "TIME:":
                frame_time = float(tokens[i + 2])
                first = [float(t) for t in tokens[i + 3:i + 3 + len(root_channels)]] if frames else []
                break
            else:
                i += 1
    except (IndexError, ValueError):
        raise AddonInputError(path, "not a BVH file (bad hierarchy or MOTION header)") from None
    if not names or len(offsets) != len(names) or frames is None or frame_time is None:
        raise AddonInputError(path, "not a BVH file (no joints, offsets or MOTION header)")
    root = np.array(offsets[0], float)  # a root without position channels stays at its OFFSET
    for axis, name in enumerate(("xposition", "yposition", "zposition")):
        if name in root_channels and len(first) == len(root_channels):
            root[axis] = first[root_channels.index(name)]
    return BvhHeader(tuple(names), tuple(parents), np.array(offsets, float), frames, frame_time, root)
