"""Shared fixtures: the real-data folder and Blender, each skipped with a reason when absent.

CI sets DUALGAIT_REQUIRE_DATA=1, DUALGAIT_REQUIRE_BPY=1 and DUALGAIT_REQUIRE_PYRENDER=1,
which turn those skips into failures, so nothing that needs them is silently left out there.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _missing(what: str, flag: str) -> None:
    if os.environ.get(flag) == "1":
        pytest.fail(f"{what} is required here ({flag}=1) but missing")
    pytest.skip(f"{what} not available")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` beside the checkout, or ``$DUALGAIT_DATA``."""
    root = Path(os.environ.get("DUALGAIT_DATA", REPO.parent / "shared" / "data"))
    if not (root / "cmu_walk").is_dir():
        _missing(f"real data folder {root} (set DUALGAIT_DATA)", "DUALGAIT_REQUIRE_DATA")
    return root


@pytest.fixture(scope="session")
def cmu_dir(shared_data: Path) -> Path:
    return shared_data / "cmu_walk"


@pytest.fixture(scope="session")
def bpy():
    """Blender as a Python module (the ``blender`` extra)."""
    try:
        import bpy as module
    except ImportError:
        _missing("bpy (pip install 'dualgait[blender]')", "DUALGAIT_REQUIRE_BPY")
    return module


# Level-ground walking trials and the non-walking ones, by the SOURCES.md categories.
LEVEL_WALKS = ["02_01", "02_02", "05_01", "06_01"] + [f"07_{i:02d}" for i in range(1, 13)] + \
    [f"08_{i:02d}" for i in range(1, 12)]
RUNS = ["02_03"] + [f"09_{i:02d}" for i in range(1, 12)]


@pytest.fixture(scope="session")
def default_walk():
    """The first embedded default gait (no shared data needed)."""
    from dualgait.assets import default_motions
    from dualgait.render.motion.bvh import read_bvh

    return read_bvh(default_motions()[0])


@pytest.fixture(scope="session")
def cmu_dir_or_none(cmu_dir):
    return cmu_dir


@pytest.fixture(scope="session")
def tracking_model(tmp_path_factory):
    """A small dual model (8 default gaits x 3 characters x 12 views) and its file, for tracking tests."""
    from dualgait.assets import default_motions
    from dualgait.model.fit import fit_dual_model
    from dualgait.render.characters import default_characters
    from dualgait.render.dataset import load_training, render_training

    out = tmp_path_factory.mktemp("tracking_model")
    render_training(default_motions()[:8], default_characters()[:3], out / "train", workers=2, progress=False)
    model = fit_dual_model(load_training(out / "train"), progress=False)
    model.save(out / "model.npz")
    return model, out / "model.npz"


@pytest.fixture(scope="session")
def tracking_sequence(tmp_path_factory):
    """A default gait and a character that the tracking model never saw, orbiting camera, 30 fps."""
    from dualgait.assets import default_motions
    from dualgait.render.characters import default_characters
    from dualgait.render.sequence import SequenceCamera, render_sequence

    out = tmp_path_factory.mktemp("tracking_sequence")
    render_sequence(default_motions()[12], default_characters()[4], out,
                    SequenceCamera(view_deg=60, orbit_deg_s=20), fps=30, progress=False)
    return out
