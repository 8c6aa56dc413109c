"""Gait events and cycles on the real walks, and their resampling to the pose circle."""

from __future__ import annotations

import numpy as np
import pytest
from dualgait.render.motion.artefacts import drop_artefacts
from dualgait.render.motion.bvh import read_bvh
from dualgait.render.motion.cycles import detect_events, find_cycles, resample_cycle
from dualgait.render.motion.fk import canonical_positions
from dualgait.render.motion.report import inspect_motion
from dualgait.render.motion.walks import load_walk

from tests.conftest import LEVEL_WALKS, RUNS

# A heel strike is the maximum of a flat-topped curve: its timing is uncertain
# by about a frame at each end of a cycle, so durations get two frames of slack.
SLACK_S = 2 / 120


def test_level_walks_yield_cycles_of_walking_length(cmu_dir):
    with_cycle = 0
    for name in LEVEL_WALKS:
        info = inspect_motion(cmu_dir / f"{name}.bvh")
        assert info["gait"] == "walking", name
        if info["cycles"]:
            with_cycle += 1
        else:
            assert info["rejected"] and all(r["reason"] for r in info["rejected"]), name
        for c in info["cycles"]:
            assert 0.8 - SLACK_S <= c["duration_s"] <= 1.6 + SLACK_S, (name, c)
    assert with_cycle >= 25


def test_runs_are_not_walking(cmu_dir):
    for name in RUNS:
        info = inspect_motion(cmu_dir / f"{name}.bvh")
        short = all(c["duration_s"] < 0.8 for c in info["cycles"])
        assert info["gait"] == "running" or short, (name, info["cycles"])
        assert not info["cycles"], name
        assert any("not walking" in r["reason"] for r in info["rejected"]), name


def _strikes_in_file_frames(path):
    motion = drop_artefacts(read_bvh(path))
    ev = detect_events(motion)
    offset = len(motion.dropped)  # artefacts are leading frames in these files
    return {s: v + offset for s, v in ev.heel_strikes.items()}, motion


def _segment_dirs(motion, joints):
    pos = canonical_positions(motion, joints=joints)
    d = pos[:, 1] - pos[:, 0]
    return d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("name", ["07_01", "02_01", "05_01", "08_03", "06_01"])
def test_mb_and_daz_conversions_agree(cmu_dir, name):
    mb_ev, mb = _strikes_in_file_frames(cmu_dir / f"{name}.bvh")
    dz_ev, dz = _strikes_in_file_frames(cmu_dir / "daz" / f"{name}.bvh")
    edge = 0.2 * mb.fps  # events this close to where either file's data starts or ends
    first, last = max(len(mb.dropped), len(dz.dropped)) + edge, mb.n_frames - edge
    for side in "lr":
        a = mb_ev[side][(mb_ev[side] > first) & (mb_ev[side] < last)]
        b = dz_ev[side]
        assert a.size and np.max([np.min(np.abs(b - t)) for t in a]) <= 3.0, (side, a, b)
    cycles = [[(c["start"], c["end"]) for c in inspect_motion(p)["cycles"]]
              for p in (cmu_dir / f"{name}.bvh", cmu_dir / "daz" / f"{name}.bvh")]
    assert len(cycles[0]) == len(cycles[1]) >= 1
    np.testing.assert_allclose(cycles[0], cycles[1], atol=3.0)
    common = np.arange(max(len(mb.dropped), len(dz.dropped)), mb.n_frames + len(mb.dropped))
    for seg in (("lthigh", "lknee"), ("lknee", "lfoot"), ("rthigh", "rknee"), ("rknee", "rfoot")):
        u = _segment_dirs(mb, seg)[common - len(mb.dropped)]
        v = _segment_dirs(dz, seg)[common - len(dz.dropped)]
        angle = np.degrees(np.arccos(np.clip(np.sum(u * v, axis=1), -1, 1)))
        assert angle.mean() < 10.0, (seg, angle.mean())


@pytest.mark.parametrize("step", [2, 4])
def test_cycles_do_not_depend_on_frame_rate(cmu_dir, step):
    full = drop_artefacts(read_bvh(cmu_dir / "07_03.bvh"))
    low = full.take(slice(0, None, step))
    low.frame_time = full.frame_time * step
    a = [c for c in find_cycles(full) if c.ok]
    b = [c for c in find_cycles(low) if c.ok]
    assert len(a) == len(b) >= 1
    for x, y in zip(a, b):
        assert abs(x.duration - y.duration) <= 1.5 / low.fps
        assert abs(x.start / x.fps - y.start / y.fps) <= 1.5 / low.fps


def test_phase_zero_is_a_double_support_left_heel_strike(cmu_dir):
    walk = load_walk(cmu_dir / "07_01.bvh", n_poses=30)
    cyc = walk.cycles[0]
    assert cyc.n_poses == 30 and cyc.motion.fps == pytest.approx(30 / cyc.cycle.duration)
    pos = canonical_positions(cyc.motion, joints=("hip", "lfoot", "rfoot"))
    ahead = pos[:, 1, 2] - pos[:, 0, 2]  # body frame: forward is +Z
    assert np.argmax(ahead) in (0, 1, 29)  # left foot furthest ahead at phase 0
    assert pos[0, 2, 2] < pos[0, 0, 2]  # right foot behind the pelvis
    heights = pos[:, 1:, 1]
    assert np.all(heights[0] - heights.min(axis=0) < 0.05)  # both feet on the ground


def test_resampling_matches_the_original_frames(cmu_dir):
    motion = drop_artefacts(read_bvh(cmu_dir / "08_03.bvh"))
    cycle = next(c for c in find_cycles(motion) if c.ok)
    n = int(round(cycle.end - cycle.start))
    res = resample_cycle(motion, cycle, n_poses=n)
    original = canonical_positions(motion)
    local = canonical_positions(res.motion)
    frames = np.clip(np.round(cycle.start + (cycle.end - cycle.start) * np.arange(n) / n), 0,
                     motion.n_frames - 1).astype(int)
    rel_o = original[frames] - original[frames][:, :1]
    rel_l = local - local[:, :1]
    # same body shape (hip-relative, heading aside: compare distances between joints)
    d_o = np.linalg.norm(rel_o[:, :, None] - rel_o[:, None], axis=-1)
    d_l = np.linalg.norm(rel_l[:, :, None] - rel_l[:, None], axis=-1)
    assert np.abs(d_o - d_l).max() < 0.03  # at most half a frame of motion apart
    assert 0.8 < res.speed < 1.8
