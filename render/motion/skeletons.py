"""Skeleton layouts, their units, and the canonical joints every stage speaks.

The canonical skeleton is the 15 joints evaluated in the paper (Section VII),
plus the toes where a layout has them (used for foot contacts). A layout maps
canonical names onto its own joint names; add one with :func:`register_layout`
or load a user's JSON bone map with :func:`layout_from_json`.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from dualgait.render.errors import DualgaitInputError

CANONICAL_JOINTS: tuple[str, ...] = (
    "hip", "chest", "head",
    "lshoulder", "lelbow", "lhand", "rshoulder", "relbow", "rhand",
    "lthigh", "lknee", "lfoot", "rthigh", "rknee", "rfoot",
)
# Each canonical joint's parent (the hip is the root); parents come first in CANONICAL_JOINTS.
CANONICAL_PARENTS: dict[str, str | None] = {
    "hip": None, "chest": "hip", "head": "chest",
    "lshoulder": "chest", "lelbow": "lshoulder", "lhand": "lelbow",
    "rshoulder": "chest", "relbow": "rshoulder", "rhand": "relbow",
    "lthigh": "hip", "lknee": "lthigh", "lfoot": "lknee",
    "rthigh": "hip", "rknee": "rthigh", "rfoot": "rknee",
}
CANONICAL_PARENT_INDEX: tuple[int, ...] = tuple(
    CANONICAL_JOINTS.index(p) if p else -1 for p in (CANONICAL_PARENTS[j] for j in CANONICAL_JOINTS))
OPTIONAL_JOINTS: tuple[str, ...] = ("ltoe", "rtoe")
LEG_CHAINS = {"l": ("lthigh", "lknee", "lfoot"), "r": ("rthigh", "rknee", "rfoot")}

# Metres per file unit, to snap an unknown file's guessed scale onto.
KNOWN_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.056444}
ADULT_LEG_LENGTH_M = 0.85  # thigh + shin of an adult; only used to guess an unknown unit


def _sides(template: Mapping[str, str]) -> dict[str, str]:
    """Expand ``{L}``/``{R}``-style side placeholders in a name template map."""
    out = {}
    for canon, name in template.items():
        if canon.startswith("*"):
            for side, word, short, dot in (("l", "Left", "l", "L"), ("r", "Right", "r", "R")):
                out[side + canon[1:]] = name.format(Side=word, s=short, S=dot)
        else:
            out[canon] = name
    return out


@dataclass(frozen=True)
class Layout:
    """A named joint layout: canonical name -> the layout's joint name.

    ``prefixes`` are accepted in front of every name (Mixamo's ``mixamorig:``,
    Rigify's ``DEF-``/``ORG-``); ``signature`` names must also be present, to
    tell apart layouts that share names; ``unit_m`` is metres per file unit.
    """

    name: str
    joints: Mapping[str, str | tuple[str, ...]]  # a tuple lists alternatives, first found wins
    signature: tuple[str, ...] = ()
    prefixes: tuple[str, ...] = ("",)
    unit_m: float | None = None
    description: str = field(default="", compare=False)

    def resolve(self, names: Sequence[str]) -> dict[str, str] | None:
        """Canonical -> actual joint name for ``names``, or None if this layout does not fit."""
        present = set(names)
        for prefix in self.prefixes:
            pattern = re.compile(prefix) if prefix.startswith("^") else None

            def find(want: str) -> str | None:
                if pattern is None:
                    return prefix + want if prefix + want in present else None
                return next((n for n in names if pattern.match(n) and
                             n[pattern.match(n).end():] == want), None)

            if any(find(s) is None for s in self.signature):
                continue
            found = {c: next((f for a in ((n,) if isinstance(n, str) else n)
                              if (f := find(a)) is not None), None)
                     for c, n in self.joints.items()}
            if all(found.get(c) for c in CANONICAL_JOINTS):
                return {c: n for c, n in found.items() if n is not None}
        return None


_CMU_MB = Layout(
    "cmu_mb",
    _sides({"hip": "Hips", "chest": "Spine1", "head": "Head",
            "*shoulder": "{Side}Arm", "*elbow": "{Side}ForeArm", "*hand": "{Side}Hand",
            "*thigh": "{Side}UpLeg", "*knee": "{Side}Leg", "*foot": "{Side}Foot",
            "*toe": "{Side}ToeBase"}),
    signature=("LHipJoint", "RHipJoint"), unit_m=0.056444,
    description="CMU MotionBuilder-friendly BVH (cgspeed), 31 joints, ZYX")
_DAZ = Layout(
    "daz",
    _sides({"hip": "hip", "chest": "chest", "head": "head",
            "*shoulder": "{s}Shldr", "*elbow": "{s}ForeArm", "*hand": "{s}Hand",
            "*thigh": "{s}Thigh", "*knee": "{s}Shin", "*foot": "{s}Foot"}),
    signature=("abdomen",), unit_m=0.01,
    description="CMU Daz/Poser-friendly BVH (cgspeed), 43 joints, ZXY, about 1 cm units")
_MIXAMO = Layout(
    "mixamo",
    _sides({"hip": "Hips", "chest": "Spine2", "head": "Head",
            "*shoulder": "{Side}Arm", "*elbow": "{Side}ForeArm", "*hand": "{Side}Hand",
            "*thigh": "{Side}UpLeg", "*knee": "{Side}Leg", "*foot": "{Side}Foot",
            "*toe": "{Side}ToeBase"}),
    signature=("Spine2",), prefixes=(r"^mixamorig\d*:", ""),
    description="Mixamo rigs (mixamorig:*)")
_RIGIFY = Layout(
    "rigify",
    _sides({"hip": "spine", "chest": "spine.003", "head": ("spine.006", "spine.005"),
            "*shoulder": "upper_arm.{S}", "*elbow": "forearm.{S}", "*hand": "hand.{S}",
            "*thigh": "thigh.{S}", "*knee": "shin.{S}", "*foot": "foot.{S}",
            "*toe": "toe.{S}"}),
    prefixes=("DEF-", "ORG-", ""),
    description="Blender Rigify metarig and generated rigs (DEF-/ORG- bones)")

_LAYOUTS: list[Layout] = [_CMU_MB, _DAZ, _MIXAMO, _RIGIFY]


def register_layout(layout: Layout) -> None:
    """Add (or replace, by name) a layout; later detection tries it first."""
    _LAYOUTS[:] = [layout] + [lay for lay in _LAYOUTS if lay.name != layout.name]


def layouts() -> tuple[Layout, ...]:
    return tuple(_LAYOUTS)


def get_layout(name: str) -> Layout:
    for lay in _LAYOUTS:
        if lay.name == name:
            return lay
    raise KeyError(f"unknown layout {name!r}; known: {', '.join(lay.name for lay in _LAYOUTS)}")


def detect_layout(names: Sequence[str], source: str | None = None) -> tuple[Layout, dict[str, str]]:
    """The first registered layout that maps every canonical joint onto ``names``."""
    for lay in _LAYOUTS:
        found = lay.resolve(names)
        if found is not None:
            return lay, found
    raise DualgaitInputError(source, "unknown skeleton: no known layout maps all of "
                             f"{', '.join(CANONICAL_JOINTS)} (give a bone map)")


def layout_from_json(path: str | os.PathLike) -> Layout:
    """A bone map file: ``{"name", "joints": {canonical: joint or [alternatives]}}``.

    Optional keys: ``prefixes`` (tried in front of every name), ``signature``
    (names that must be present) and ``unit_m`` (metres per file unit).
    """
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
        joints = {str(c): n if isinstance(n, str) else tuple(n) for c, n in dict(data["joints"]).items()}
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise DualgaitInputError(path, f"not a bone map: {err}") from None
    missing = [c for c in CANONICAL_JOINTS if c not in joints]
    if missing:
        raise DualgaitInputError(path, f"bone map lacks {', '.join(missing)}")
    for key in ("prefixes", "signature"):
        if not isinstance(data.get(key, []), list) or not all(isinstance(x, str) for x in data.get(key, [])):
            raise DualgaitInputError(path, f"bone map {key!r} must be a list of names")
    unit = data.get("unit_m")
    if unit is not None and not (isinstance(unit, (int, float)) and unit > 0):
        raise DualgaitInputError(path, "bone map 'unit_m' must be a positive number or null")
    for prefix in data.get("prefixes", []):
        if prefix.startswith("^"):
            try:
                re.compile(prefix)
            except re.error as err:
                raise DualgaitInputError(path, f"bad prefix pattern {prefix!r}: {err}") from None
    return Layout(str(data.get("name", os.path.basename(os.fspath(path)))), joints,
                  tuple(data.get("signature", ())), tuple(data.get("prefixes", ("",))),
                  data.get("unit_m"), data.get("description", "user bone map"))


def layout_to_json(layout: Layout) -> str:
    """The bone map file of a layout (the inverse of :func:`layout_from_json`)."""
    return json.dumps({"name": layout.name, "description": layout.description,
                       "prefixes": list(layout.prefixes), "signature": list(layout.signature),
                       "unit_m": layout.unit_m,
                       "joints": {c: n if isinstance(n, str) else list(n)
                                  for c, n in layout.joints.items()}}, indent=1) + "\n"


def snap_unit(metres_per_unit: float) -> float:
    """The known unit nearest (in log scale, within 30%) to a guessed one, else the guess."""
    name, unit = min(KNOWN_UNITS.items(), key=lambda kv: abs(np.log(kv[1] / metres_per_unit)))
    return unit if abs(np.log(unit / metres_per_unit)) < np.log(1.3) else metres_per_unit


def guess_unit(offsets: np.ndarray, parents: np.ndarray, joint_map: Mapping[str, str] | None,
               names: Sequence[str]) -> float:
    """Metres per file unit for a skeleton of unknown units, from its leg length."""
    if joint_map is not None:
        idx = {n: i for i, n in enumerate(names)}
        legs = []
        for chain in LEG_CHAINS.values():
            a, b, c = (idx[joint_map[j]] for j in chain)
            length = 0.0
            for top, bottom in ((a, b), (b, c)):
                j = bottom
                while j != top and j >= 0:
                    length += float(np.linalg.norm(offsets[j]))
                    j = parents[j]
            legs.append(length)
        leg = float(np.mean(legs))
    else:  # no legs known: half of the rest figure's height
        rest = np.zeros_like(offsets)
        for j, p in enumerate(parents):
            rest[j] = offsets[j] + (rest[p] if p >= 0 else 0.0)
        leg = 0.5 * float(np.ptp(rest[:, 1]))
    if leg <= 0:
        return 1.0
    return snap_unit(ADULT_LEG_LENGTH_M / leg)
