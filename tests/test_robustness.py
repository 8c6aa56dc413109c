"""Bad and unusual input, found in review: each gives a clear error or a correct result."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from dualgait.assets import default_motions
from dualgait.cli import main
from dualgait.render.characters import default_characters
from dualgait.render.dataset import RenderConfig, load_training, render_training
from dualgait.render.errors import DualgaitInputError
from dualgait.render.io import atomic_write_text
from dualgait.render.motion.bvh import Motion, parse_bvh, read_bvh, write_bvh
from dualgait.render.sequence import SequenceCamera, render_sequence
from dualgait.track.observe import from_arrays, from_folder

from tests.helpers import CHAIN_BVH

TINY = RenderConfig(views=(0.0, 180.0), n_poses=4)


def test_damaged_zip_files_are_input_errors(tmp_path):
    from dualgait.model.dual import load_model

    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04" + bytes(50))
    with pytest.raises(DualgaitInputError, match="bad.npz"):
        load_model(bad)
    out = tmp_path / "ds"
    render_training(default_motions()[:1], default_characters()[:1], out, TINY, progress=False)
    (out / "shards" / "g000_s00.npz").write_bytes(b"PK\x03\x04" + bytes(50))
    with pytest.raises(DualgaitInputError, match="g000_s00.npz"):
        load_training(out)
    render_training(default_motions()[:1], default_characters()[:1], out, TINY, progress=False)
    assert load_training(out).masks.shape[:4] == (1, 1, 2, 4)  # the damaged shard was redone


def test_resume_refuses_changed_input_files(tmp_path):
    motion = tmp_path / "walk.bvh"
    motion.write_bytes(default_motions()[0].read_bytes())
    out = tmp_path / "ds"
    render_training([motion], default_characters()[:1], out, TINY, progress=False)
    motion.write_bytes(default_motions()[1].read_bytes())
    with pytest.raises(DualgaitInputError, match="changed"):
        render_training([motion], default_characters()[:1], out, TINY, progress=False)


def test_sequence_rerun_leaves_no_stale_frames(tmp_path):
    out = tmp_path / "seq"
    args = (default_motions()[0], default_characters()[0], out, SequenceCamera())
    long = render_sequence(*args, fps=30, progress=False)["frames"]
    short = render_sequence(*args, fps=15, progress=False)["frames"]
    assert short < long and len(list((out / "frames").glob("*.png"))) == short


def test_folder_with_an_unreadable_first_image(tmp_path):
    import cv2

    (tmp_path / "00000.png").write_bytes(b"not a png")
    img = np.zeros((120, 80), np.uint8)
    img[20:100, 30:50] = 255
    cv2.imwrite(str(tmp_path / "00001.png"), img)
    obs = from_folder(tmp_path)
    assert obs.masks.shape == (2, 120, 80) and "unreadable" in obs.flags[0] and 1 not in obs.flags
    with pytest.raises(DualgaitInputError):
        from_arrays([])
    with pytest.raises(DualgaitInputError):
        from_arrays([np.zeros((4, 4)), np.zeros((5, 5))])


def test_written_files_get_the_usual_mode(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "x.txt", "x")
    finally:
        os.umask(old)
    assert (tmp_path / "x.txt").stat().st_mode & 0o777 == 0o644


def test_inspect_json_is_strict_json_for_short_motions(tmp_path, capsys):
    m = read_bvh(default_motions()[0])
    write_bvh(m.take(slice(0, 40)), tmp_path / "short.bvh")
    assert main(["motions", "inspect", str(tmp_path / "short.bvh"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)[0]
    assert info["cadence_steps_min"] is None or np.isfinite(info["cadence_steps_min"])


def test_numpy_scalar_frame_time_still_writes_valid_bvh(tmp_path):
    m = parse_bvh(CHAIN_BVH)
    m2 = Motion(m.skeleton, m.values, np.float64(1.0) / 30)
    write_bvh(m2, tmp_path / "a.bvh")
    assert read_bvh(tmp_path / "a.bvh").frame_time == pytest.approx(1 / 30)


def test_bone_map_fields_are_checked(tmp_path):
    from dualgait.render.motion.skeletons import CANONICAL_JOINTS, layout_from_json

    joints = {c: c for c in CANONICAL_JOINTS}
    for extra, needle in (({"prefixes": "DEF-"}, "prefixes"), ({"unit_m": -1}, "unit_m"),
                          ({"prefixes": ["^(bad"]}, "pattern")):
        p = tmp_path / "m.json"
        p.write_text(json.dumps({"name": "m", "joints": joints, **extra}))
        with pytest.raises(DualgaitInputError, match=needle):
            layout_from_json(p)


def test_atomic_dir_replaces_whole_or_not_at_all(tmp_path):
    from dualgait.render.io import atomic_dir

    out = tmp_path / "result"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_dir(out) as tmp:
            (tmp / "new.txt").write_text("new")
            raise RuntimeError("half way")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result"]
    assert [p.name for p in out.iterdir()] == ["old.txt"]
    with atomic_dir(out) as tmp:
        (tmp / "new.txt").write_text("new")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result"]
    assert [p.name for p in out.iterdir()] == ["new.txt"]
