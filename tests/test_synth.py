"""The embedded default gaits: reproducible, walking, and within the spread of real walks."""

from __future__ import annotations

import json

import numpy as np
import pytest
from dualgait.assets import default_motions, motions_dir
from dualgait.render.motion.bvh import read_bvh
from dualgait.render.motion.cycles import find_cycles
from dualgait.render.motion.fk import canonical_positions
from dualgait.render.motion.report import inspect_motion
from dualgait.render.motion.synth import write_default_gaits
from dualgait.render.motion.walks import load_walk

from tests.conftest import LEVEL_WALKS


def test_committed_gaits_are_what_the_command_regenerates(tmp_path):
    meta = json.loads((motions_dir() / "gaits.json").read_text())
    paths = write_default_gaits(tmp_path, len(meta["gaits"]), np.random.default_rng(0),
                                n_cycles=meta["n_cycles"], fps=meta["fps"])
    assert [p.name for p in paths] == [p.name for p in default_motions()]
    for new, old in zip(paths, default_motions()):
        a, b = read_bvh(new), read_bvh(old)
        np.testing.assert_allclose(a.values, b.values, atol=1e-6)
        np.testing.assert_allclose(a.skeleton.offsets, b.skeleton.offsets, atol=1e-6)


def test_default_gaits_are_distinct_walks():
    infos = [inspect_motion(p) for p in default_motions()]
    assert len(infos) >= 12
    for info in infos:
        assert info["layout"] == "cmu_mb" and info["gait"] == "walking", info["file"]
        assert info["cycles"], info["file"]
        assert 80 <= info["cadence_steps_min"] <= 130, info["file"]
        assert 0.7 < info["walking_speed_m_s"] < 1.8, info["file"]
        assert info["aerial_fraction"] < 0.1  # a foot is planted: the walker does not skate
    params = np.array([list(g.values()) for g in
                       json.loads((motions_dir() / "gaits.json").read_text())["gaits"].values()])
    spread = params.std(axis=0)
    gaps = np.abs(params[:, None] - params[None]) / np.where(spread > 0, spread, 1)
    off_diag = gaps.max(axis=2)[~np.eye(len(params), dtype=bool)]
    assert off_diag.min() > 0.5  # every pair differs by half a spread in some parameter


def test_planted_foot_neither_slides_nor_floats(default_walk):
    pos = canonical_positions(default_walk, joints=("lfoot", "rfoot", "ltoe", "rtoe"))
    speed = np.linalg.norm(np.diff(pos[:, :, [0, 2]], axis=0), axis=2) * default_walk.fps
    planted = speed.min(axis=1)
    # no more skating than real captures (median 0.07-0.10 m/s, 90th percentile 0.17-0.27)
    assert np.median(planted) < 0.12 and np.percentile(planted, 90) < 0.25
    assert pos[:, :, 1].min() > -0.02  # nothing sinks through the floor by more than 2 cm


def sagittal_angles(cycle_motion) -> np.ndarray:
    """Thigh, knee, upper-arm and elbow angles in the body's sagittal plane (deg), (N, 8)."""
    p = canonical_positions(cycle_motion)
    names = ["hip", "chest", "head", "lshoulder", "lelbow", "lhand", "rshoulder", "relbow",
             "rhand", "lthigh", "lknee", "lfoot", "rthigh", "rknee", "rfoot"]
    j = {n: k for k, n in enumerate(names)}

    def seg(a, b):
        d = p[:, j[b]] - p[:, j[a]]
        return np.degrees(np.arctan2(d[:, 2], -d[:, 1]))  # 0 = hanging down, + = forward

    out = []
    for s in "lr":
        thigh, shin = seg(f"{s}thigh", f"{s}knee"), seg(f"{s}knee", f"{s}foot")
        upper, fore = seg(f"{s}shoulder", f"{s}elbow"), seg(f"{s}elbow", f"{s}hand")
        out += [thigh, thigh - shin, upper, fore - upper]
    return np.stack(out, axis=1)


def test_sagittal_curves_lie_within_the_spread_of_real_walks(cmu_dir):
    real = np.array([sagittal_angles(c.motion) for n in LEVEL_WALKS
                     for c in load_walk(cmu_dir / f"{n}.bvh").cycles])
    lo, hi = real.min(axis=0), real.max(axis=0)
    widen = 0.25 * (hi - lo)
    for path in default_motions():
        for cyc in load_walk(path).cycles:
            ang = sagittal_angles(cyc.motion)
            outside = (ang < lo - widen) | (ang > hi + widen)
            assert not outside.any(), (path.name, np.argwhere(outside)[:5])


def test_synthesis_works_at_other_frame_rates(tmp_path):
    for fps in (30.0, 60.0):
        path = write_default_gaits(tmp_path / str(fps), 1, np.random.default_rng(3), fps=fps)[0]
        motion = read_bvh(path)
        assert motion.fps == pytest.approx(fps)
        assert sum(c.ok for c in find_cycles(motion)) >= 2
