"""The ``dualgait`` command, in-process: outputs, and one-line errors with status 2."""

from __future__ import annotations

import json

import numpy as np
import pytest
from dualgait.assets import default_motions
from dualgait.cli import main


def test_help_on_every_subcommand(capsys):
    for argv in (["--help"], ["motions", "--help"], ["motions", "inspect", "--help"],
                 ["motions", "joints", "--help"], ["motions", "synth", "--help"], ["demo", "--help"]):
        with pytest.raises(SystemExit) as ex:
            main(argv)
        assert ex.value.code == 0
        assert "usage: dualgait" in capsys.readouterr().out


def test_inspect_json_reports_what_the_issue_asks(capsys):
    assert main(["motions", "inspect", str(default_motions()[0]), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)[0]
    for key in ("layout", "joints", "fps", "frames", "dropped_frames", "walking_speed_m_s",
                "cadence_steps_min", "cycles", "rejected"):
        assert key in info
    assert info["layout"] == "cmu_mb" and info["joints"] == 31 and info["fps"] == 120
    assert all(c["end"] > c["start"] and c["duration_s"] > 0 for c in info["cycles"])


def test_joints_writes_positions(tmp_path, capsys):
    out = tmp_path / "j.npz"
    assert main(["motions", "joints", str(default_motions()[0]), "--out", str(out)]) == 0
    data = np.load(out)
    assert data["positions"].ndim == 3 and data["positions"].shape[1:] == (31, 3)
    assert list(data["names"])[0] == "Hips" and float(data["fps"]) == pytest.approx(120)
    assert 0.7 < np.median(data["positions"][:, 0, 1]) < 1.2  # hip height in metres


def test_synth_writes_gaits(tmp_path, capsys):
    assert main(["motions", "synth", "--out", str(tmp_path), "--count", "2", "--seed", "5"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gait_00.bvh", "gait_01.bvh", "gaits.json"]


@pytest.mark.parametrize("argv_fn, needle", [
    (lambda t: ["motions", "inspect", str(t / "missing.bvh")], "missing.bvh"),
    (lambda t: ["motions", "inspect", str(t / "bad.bvh")], "bad.bvh:"),
    (lambda t: ["motions", "joints", str(default_motions()[0]), "--out", str(t / "x.txt")], "x.txt"),
    (lambda t: ["motions", "joints", str(default_motions()[0]), "--out", str(t / "j.npz"),
                "--scale", "0"], "--scale"),
    (lambda t: ["motions", "synth", "--out", str(t / "s"), "--count", "0"], "--count"),
    (lambda t: ["motions", "synth", "--out", "/proc/forbidden/x", "--count", "1"], "/proc/forbidden"),
])
def test_bad_input_is_one_line_and_status_2(tmp_path, capsys, argv_fn, needle):
    (tmp_path / "bad.bvh").write_text("HIERARCHY\nROOT a\n{\nOFFSET 0 0 zero\n")
    assert main(argv_fn(tmp_path)) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("dualgait: error: ") and needle in err and "\n" not in err
    assert "Traceback" not in err
    assert not list(tmp_path.glob("**/*.npz")) and not list(tmp_path.glob("**/.*tmp"))
