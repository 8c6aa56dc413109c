"""Training datasets and test sequences: format, resumability, truth, bad input."""

from __future__ import annotations

import subprocess
import sys
import time

import cv2
import numpy as np
import pytest
from dualgait.assets import default_motions
from dualgait.cli import main
from dualgait.render.characters import default_characters
from dualgait.render.dataset import RenderConfig, load_training, render_training, shard_name
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.bvh import Motion, read_bvh, write_bvh
from dualgait.render.sequence import SequenceCamera, render_sequence

SMALL = RenderConfig(views=(0.0, 90.0, 210.0), n_poses=8)
MOTIONS = [str(p) for p in default_motions()[:2]]
CHARS = [str(p) for p in default_characters()[:2]]


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    out = tmp_path_factory.mktemp("clean")
    render_training(MOTIONS, CHARS, out, SMALL, workers=1, progress=False)
    return out, load_training(out)


def test_dataset_layout_and_manifest(clean):
    out, data = clean
    assert data.masks.shape == (2, 2, 3, 8, 100, 60)
    m = data.manifest
    assert m["counts"]["silhouettes"] == 2 * 2 * 3 * 8
    assert set(m["versions"]) >= {"dualgait", "numpy", "opencv", "python"}
    import hashlib
    for name, digest in m["shards"].items():
        assert hashlib.sha256((out / "shards" / name).read_bytes()).hexdigest() == digest
    kin = data.kinematics
    assert kin["rotations"].shape[:2] == (2, 8) and kin["positions"].shape == (2, 8, 15, 3)
    assert list(kin["canonical_joints"])[0] == "hip"
    with np.load(out / "shards" / shard_name(1, 1)) as d:
        assert d["K"].shape == (3, 8, 3, 3) and d["R"].shape == (3, 8, 3, 3)


def test_silhouettes_are_hip_centred_and_height_normalized(clean):
    _, data = clean
    m = data.masks
    assert m[:, :, :, :, 49:51, 29:31].any(axis=(-1, -2)).all()  # the hip is at the centre
    rows = m.any(axis=-1)
    heights = rows.sum(axis=-1)  # silhouette height in pixels, about 100 / 1.2
    assert 70 < heights.min() and heights.max() < 90
    sdt = data.appearances()
    assert (sdt[m] > 0).all() and (sdt[~m] < 0).all()


def test_resume_after_a_kill_equals_a_clean_run(clean, tmp_path):
    _, ref = clean
    out = tmp_path / "killed"
    code = ("from dualgait.render.dataset import *; "
            "render_training(%r, %r, %r, RenderConfig(views=(0.0, 90.0, 210.0), n_poses=8), "
            "progress=False)") % (MOTIONS, CHARS, str(out))
    proc = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.time() + 60
    while time.time() < deadline and not list((out / "shards").glob("*.npz")):
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    done = sorted(p.name for p in (out / "shards").glob("*.npz"))
    assert 1 <= len(done) < 4, done
    assert not (out / "manifest.json").exists()
    (out / "shards" / done[0]).write_bytes(b"truncated")  # a damaged shard is redone too
    render_training(MOTIONS, CHARS, out, SMALL, workers=2, progress=False)
    again = load_training(out)
    np.testing.assert_array_equal(again.masks, ref.masks)
    assert again.manifest["shards"] == ref.manifest["shards"]


def test_other_settings_need_force(clean):
    out, _ = clean
    with pytest.raises(DualgaitInputError, match="other settings"):
        render_training(MOTIONS, CHARS, out, RenderConfig(views=(0.0,), n_poses=8), progress=False)


def test_bad_inputs_fail_before_writing(tmp_path):
    still = read_bvh(MOTIONS[0])
    standing = Motion(still.skeleton, np.repeat(still.values[:1], 200, axis=0), still.frame_time)
    write_bvh(standing, tmp_path / "standing.bvh")
    with pytest.raises(DualgaitInputError, match="standing.bvh.*no walking cycle"):
        render_training([tmp_path / "standing.bvh"], CHARS, tmp_path / "o1", SMALL, progress=False)
    assert not (tmp_path / "o1").exists()
    with pytest.raises(DualgaitInputError, match="cannot write"):
        render_training(MOTIONS, CHARS, "/proc/nowhere/out", SMALL, progress=False)


def test_sequence_truth_matches_the_frames(tmp_path):
    out = tmp_path / "seq"
    info = render_sequence(MOTIONS[1], CHARS[1], out, SequenceCamera(view_deg=30, orbit_deg_s=40),
                           fps=30, progress=False)
    t = np.load(out / "truth.npz")
    n = info["frames"]
    assert len(list((out / "frames").glob("*.png"))) == n and t["joints"].shape == (n, 15, 3)
    view = np.unwrap(np.radians(t["view_deg"]))
    rate = np.degrees(np.diff(view)).mean() * 30
    assert rate == pytest.approx(40, abs=2) and abs(t["view_deg"][0] - 30) < 2
    for k in (0, n // 2, n - 1):
        mask = cv2.imread(str(out / "frames" / f"{k:05d}.png"), cv2.IMREAD_GRAYSCALE) > 0
        cam = (t["K"][k], t["R"][k], t["t"][k])
        p = cam[0] @ (cam[1] @ t["hip3d"][k] + cam[2])
        np.testing.assert_allclose(p[:2] / p[2], t["hip2d"][k], atol=1e-6)
        x, y = np.round(t["hip2d"][k] - 0.5).astype(int)
        assert mask[y, x]  # the hip is inside its silhouette
    assert t["cycles"].shape[1] == 2 and (np.diff(t["cycles"], axis=1) > 20).all()


def test_render_cli_runs_and_rejects_bad_input(tmp_path, capsys):
    assert main(["render", "training", "--motions", MOTIONS[0], "--characters", CHARS[0],
                 "--views", "2", "--poses", "4", "--workers", "1", "--out", str(tmp_path / "d")]) == 0
    assert (tmp_path / "d" / "montage.png").exists()
    capsys.readouterr()
    assert main(["render", "sequence", "--motion", MOTIONS[0], "--character", str(tmp_path / "x.glb"),
                 "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert "x.glb" in err and err.count("\n") == 1
    assert main(["render", "sequence", "--motion", MOTIONS[0], "--character", CHARS[0],
                 "--orbit", "bad", "--out", str(tmp_path / "s")]) == 2
    assert "--orbit" in capsys.readouterr().err


def test_opengait_export_of_training_sets_and_sequences(clean, tmp_path, capsys):
    import pickle

    out, data = clean
    assert main(["render", "opengait", str(out), "--out", str(tmp_path / "og")]) == 0
    files = sorted((tmp_path / "og").rglob("*.pkl"))
    assert len(files) == 2 * 2 * 3
    arr = pickle.loads(files[0].read_bytes())
    assert arr.shape == (8, 64, 64) and arr.dtype == np.uint8 and arr.max() == 255
    assert files[0].parent.name == files[0].stem  # .../<view>/<view>.pkl
    seq = tmp_path / "seq"
    render_sequence(MOTIONS[0], CHARS[0], seq, SequenceCamera(view_deg=90), fps=15, progress=False)
    assert main(["render", "opengait", str(seq), "--out", str(tmp_path / "og2")]) == 0
    (pkl,) = (tmp_path / "og2").rglob("*.pkl")
    assert pkl.parent.name == "090" and pickle.loads(pkl.read_bytes()).shape[1:] == (64, 64)
    assert main(["render", "opengait", str(tmp_path), "--out", str(tmp_path / "og3")]) == 2
