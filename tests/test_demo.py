"""``dualgait demo --quick`` end to end: the report, the BVH, the self-contained HTML, reuse."""

from __future__ import annotations

import json
import re

import numpy as np
from dualgait.cli import main
from dualgait.render.motion.bvh import read_bvh
from dualgait.report import FIGURES


def test_quick_demo_end_to_end(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--quick", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "report in" in printed
    md = (out / "report.md").read_text()
    for label in ("ERR-I (mm)", "ERR-I / LEB", "view error (deg)", "ERR-II (mm)"):
        row = next(line for line in md.splitlines() if line.startswith(f"| {label} |"))
        values = [float(v) for v in row.strip("|").split("|")[1:]]
        assert len(values) == 2 and np.isfinite(values).all(), row
    leb = float(re.search(r"Sequence LEB ([0-9.]+) mm", md).group(1))
    oracle = float(re.search(r"oracle \(mean training gait at the true phase\) ([0-9.]+) mm", md).group(1))
    assert 0 < leb < oracle < 200
    assert "(b) KGGM manifold (LEB)" in md and "blender --command extension install-file" in md
    stages = json.loads((out / "stages.json").read_text())
    assert {"render training", "fit", "render sequence", "track alg3", "track alg1"} <= set(stages)
    assert all(s["seconds"] > 0 for s in stages.values())
    bvh = read_bvh(out / "estimated.bvh")
    truth = np.load(out / "sequence" / "truth.npz")
    assert bvh.n_frames == len(truth["joints"]) and abs(bvh.fps - 30.0) < 1e-6
    page = (out / "report.html").read_text()
    sources = re.findall(r'<img src="([^"]+)"', page)
    assert len(sources) == len(FIGURES) and all(s.startswith("data:image/png;base64,") for s in sources)
    assert 'src="result' not in page and 'src="plots' not in page  # nothing links outside the page
    # a second run reuses every stage and writes the same numbers
    assert main(["demo", "--quick", "--out", str(out)]) == 0
    again = capsys.readouterr().out
    assert again.count("reused") == 5
    assert (out / "report.md").read_text().split("## Stages")[0] == md.split("## Stages")[0]


def test_demo_refuses_too_few_motions(tmp_path, capsys):
    (tmp_path / "few").mkdir()
    assert main(["demo", "--quick", "--out", str(tmp_path / "o"), "--motions", str(tmp_path / "few")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--motions" in err[0]
    assert not (tmp_path / "o").exists()


def test_demo_on_your_own_motions(tmp_path, cmu_dir, capsys):
    """``--motions``: CMU walks in, the last one held out as the test walk, the rest trained on."""
    own = tmp_path / "walks"
    own.mkdir()
    trials = ["02_01", "05_01", "06_01", "07_01", "08_01", "08_07"]  # 08_07 has no whole cycle
    for t in trials:
        (own / f"{t}.bvh").symlink_to(cmu_dir / f"{t}.bvh")
    out = tmp_path / "demo"
    assert main(["demo", "--quick", "--out", str(out), "--motions", str(own)]) == 0
    printed = capsys.readouterr().out
    assert "08_07.bvh has no walking cycle; left out" in printed
    assert "held out: gait 08_01" in printed and "4 gaits x 2 characters" in printed
    md = (out / "report.md").read_text()
    assert "08_01.bvh on" in md and "4 gaits x 2 characters x 8 views" in md
