"""Files dualgait ships: the embedded default gaits (and, later, characters)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent


def motions_dir() -> Path:
    """The folder of the embedded default gaits (BVH, CMU MotionBuilder layout)."""
    return ROOT / "motions"


def default_motions() -> list[Path]:
    """The embedded default gaits, sorted by name."""
    return sorted(motions_dir().glob("*.bvh"))
