"""Batch helpers and the --ray flag without Ray: result names, truth lookup, one-line errors."""

from __future__ import annotations

import sys

import pytest
from dualgait.assets import default_motions
from dualgait.batch import TrackSettings, batch_jobs, find_truth, frames_of, result_names
from dualgait.cli import main
from dualgait.render.characters import default_characters
from dualgait.render.errors import DualgaitInputError


@pytest.mark.parametrize("argv", [
    ["render", "training", "--motions", str(default_motions()[0]), "--characters",
     str(default_characters()[0]), "--views", "2", "--poses", "4", "--ray", "--out", "OUT"],
    ["track", "MODEL", "A", "B", "--out", "OUT", "--ray", "auto"],
])
def test_ray_flag_without_ray_names_the_extra(argv, tmp_path, monkeypatch, capsys):
    (tmp_path / "model.npz").write_bytes(b"")
    (tmp_path / "A").mkdir()
    argv = [str(tmp_path / a) if a in ("OUT", "MODEL", "A", "B") else a for a in argv]
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` fails as if it were not installed
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err == "dualgait: error: --ray needs Ray: pip install 'dualgait[cluster]'\n"


def test_result_names_and_truth_lookup(tmp_path):
    for k in (1, 2):
        (tmp_path / f"s{k}" / "frames").mkdir(parents=True)
        (tmp_path / f"s{k}" / "truth.npz").write_bytes(b"x")
    assert frames_of(str(tmp_path / "s1")) == str(tmp_path / "s1" / "frames")
    assert frames_of(str(tmp_path / "v.mp4")) == str(tmp_path / "v.mp4")
    assert result_names(["/a/s1/frames", "/b/s1/frames", "/c/walk.mp4", "/d/walk.avi"]) == \
        ["s1", "s1_2", "walk", "walk_2"]
    assert find_truth(str(tmp_path / "s2" / "frames")) == tmp_path / "s2" / "truth.npz"
    assert find_truth(str(tmp_path / "none")) is None and find_truth(None) is None


def test_batch_settings_are_checked_before_any_work(tmp_path):
    with pytest.raises(DualgaitInputError, match="--particles"):
        batch_jobs(str(tmp_path / "m.npz"), ["a"], tmp_path / "out", TrackSettings(particles=2))
    with pytest.raises(DualgaitInputError, match="no such model file"):
        batch_jobs(str(tmp_path / "m.npz"), ["a"], tmp_path / "out", TrackSettings())
    assert not (tmp_path / "out").exists()
