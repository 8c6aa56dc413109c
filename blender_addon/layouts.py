"""Bone maps: which rig bone plays each canonical joint (the JSON files of ``bone_maps/``).

A bone map file is ``{"name", "joints": {canonical: bone or [alternatives]}}``
with optional ``prefixes`` (tried in front of every name; one starting with
``^`` is a regular expression), ``signature`` (names that must be present) and
``unit_m`` (metres per file unit), as ``render.motion.skeletons`` reads them;
``bone_maps/`` is a copy of the project's ``assets/bone_maps``. Plain Python:
no ``bpy`` here.
"""

from __future__ import annotations

import functools
import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

from .errors import AddonInputError

CANONICAL_JOINTS: tuple[str, ...] = (
    "hip", "chest", "head",
    "lshoulder", "lelbow", "lhand", "rshoulder", "relbow", "rhand",
    "lthigh", "lknee", "lfoot", "rthigh", "rknee", "rfoot",
)
OPTIONAL_JOINTS: tuple[str, ...] = ("ltoe", "rtoe")
LEG_JOINTS: tuple[str, ...] = ("lthigh", "lknee", "lfoot", "rthigh", "rknee", "rfoot")
MAPS_DIR = Path(__file__).resolve().parent / "bone_maps"
MAP_ORDER = ("cmu_mb", "daz", "mixamo", "rigify")  # detection order, as the render package's
KNOWN_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.056444}
ADULT_LEG_LENGTH_M = 0.85


@dataclass(frozen=True)
class BoneMap:
    """A named bone map: canonical joint -> bone name alternatives (see the module docstring)."""

    name: str
    joints: Mapping[str, tuple[str, ...]]
    prefixes: tuple[str, ...] = ("",)
    signature: tuple[str, ...] = ()
    unit_m: float | None = None
    description: str = ""

    def _finder(self, prefix: str, names: Sequence[str], present: set[str]):
        pattern = re.compile(prefix) if prefix.startswith("^") else None

        def find(want: str) -> str | None:
            if pattern is None:
                return prefix + want if prefix + want in present else None
            return next((n for n in names if (m := pattern.match(n)) and n[m.end():] == want), None)

        return find

    def _candidates(self, names: Sequence[str]):
        present = set(names)
        for prefix in self.prefixes:
            find = self._finder(prefix, names, present)
            if any(find(s) is None for s in self.signature):
                continue
            yield {c: next((f for a in alts if (f := find(a)) is not None), None)
                   for c, alts in self.joints.items()}

    def resolve(self, names: Sequence[str]) -> dict[str, str] | None:
        """Canonical joint -> bone name for a rig with bones ``names``, or None if it does not fit."""
        for found in self._candidates(names):
            if all(found.get(c) for c in CANONICAL_JOINTS):
                return {c: n for c, n in found.items() if n is not None}
        return None

    def missing(self, names: Sequence[str]) -> list[str]:
        """The canonical joints the best-fitting prefix leaves unfound (all when none applies)."""
        best = list(CANONICAL_JOINTS)
        for found in self._candidates(names):
            lacking = [c for c in CANONICAL_JOINTS if not found.get(c)]
            if len(lacking) < len(best):
                best = lacking
        return best


def _parse(data: object, source: str | os.PathLike) -> BoneMap:
    try:
        joints = {str(c): (n,) if isinstance(n, str) else tuple(str(a) for a in n)
                  for c, n in dict(data["joints"]).items()}
    except (KeyError, TypeError, ValueError) as err:
        raise AddonInputError(source, f"not a bone map ({err})") from None
    missing = [c for c in CANONICAL_JOINTS if not joints.get(c)]
    if missing:
        raise AddonInputError(source, f"bone map lacks {', '.join(missing)}")
    for key in ("prefixes", "signature"):
        value = data.get(key, [])
        if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
            raise AddonInputError(source, f"bone map {key!r} must be a list of names")
    for prefix in data.get("prefixes", []):
        if prefix.startswith("^"):
            try:
                re.compile(prefix)
            except re.error as err:
                raise AddonInputError(source, f"bad prefix pattern {prefix!r}: {err}") from None
    unit = data.get("unit_m")
    if unit is not None and not (isinstance(unit, (int, float)) and unit > 0):
        raise AddonInputError(source, "bone map 'unit_m' must be a positive number or null")
    return BoneMap(str(data.get("name", Path(source).stem)), joints, tuple(data.get("prefixes") or ("",)),
                   tuple(data.get("signature", ())), unit, str(data.get("description", "user bone map")))


def load_map(path: str | os.PathLike) -> BoneMap:
    """Read and check a bone map file (every canonical joint named, fields well-formed)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise AddonInputError(path, f"not a bone map ({err})") from None
    if not isinstance(data, dict):
        raise AddonInputError(path, "not a bone map (not a JSON object)")
    return _parse(data, path)


def builtin_maps() -> dict[str, BoneMap]:
    """The shipped maps by name, in detection order (read once per session)."""
    return dict(_shipped_maps())


@functools.lru_cache(maxsize=1)
def _shipped_maps() -> dict[str, BoneMap]:
    maps = {p.stem: load_map(p) for p in sorted(MAPS_DIR.glob("*.json"))}
    order = [n for n in MAP_ORDER if n in maps] + [n for n in maps if n not in MAP_ORDER]
    return {n: maps[n] for n in order}


def detect(names: Sequence[str], source: str | os.PathLike | None = None) -> tuple[BoneMap, dict[str, str]]:
    """The first shipped map that finds every canonical joint among ``names``."""
    for bone_map in builtin_maps().values():
        found = bone_map.resolve(names)
        if found is not None:
            return bone_map, found
    raise AddonInputError(source, "unknown skeleton: no bone map (" + ", ".join(builtin_maps()) +
                          ") finds all of " + ", ".join(CANONICAL_JOINTS) + "; choose a JSON bone map")


def resolve_or_fail(bone_map: BoneMap, names: Sequence[str], rig: str) -> dict[str, str]:
    """:meth:`BoneMap.resolve`, or an error naming the canonical joints the rig lacks."""
    found = bone_map.resolve(names)
    if found is None:
        lacking = bone_map.missing(names)
        raise AddonInputError(rig, f"bone map {bone_map.name!r} finds no bone for "
                              f"{', '.join(lacking)}")
    return found


def map_to_json(name: str, joints: Mapping[str, str], description: str = "") -> str:
    """A bone map file naming exactly the bones of one rig (readable by :func:`load_map`)."""
    order = [c for c in CANONICAL_JOINTS + OPTIONAL_JOINTS if c in joints]
    return json.dumps({"name": name, "description": description, "prefixes": [""], "signature": [],
                       "unit_m": None, "joints": {c: joints[c] for c in order}}, indent=1) + "\n"


def guess_unit(leg_length: float) -> float:
    """Metres per file unit from a skeleton's leg length in file units, snapped to a known unit."""
    if not leg_length > 0:
        return 1.0
    guess = ADULT_LEG_LENGTH_M / leg_length
    unit = min(KNOWN_UNITS.values(), key=lambda u: abs(math.log(u / guess)))
    return unit if abs(math.log(unit / guess)) < math.log(1.3) else guess
