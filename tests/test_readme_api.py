"""The README's Python API section runs as written (on a smaller training set)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"
# the README's sizes -> a training set the test renders in seconds; every one must still be there
SMALLER = {
    "default_motions()[:-1]": "default_motions()[:5]",
    "default_characters()[:5]": "default_characters()[:2]",
    '"train", workers=2)': '"train", workers=2, views=(0, 60, 120, 180, 240, 300), n_poses=12, '
    "progress=False)",
    'dualgait.fit("train")': 'dualgait.fit("train", progress=False)',
    "SequenceCamera(orbit_deg_s=20))": "SequenceCamera(orbit_deg_s=20), progress=False)",
}


def api_blocks() -> list[str]:
    text = README.read_text(encoding="utf-8")
    section = text[text.index("## Python API") :]
    section = section[: section.index("\n## ", 4)]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_the_readme_python_api_runs(tmp_path, monkeypatch, capsys):
    first, live = api_blocks()
    for old, new in SMALLER.items():
        assert old in first, f"the README's API example no longer has {old!r}"
        first = first.replace(old, new)
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(first, "README.md", "exec"), ns)
    assert (tmp_path / "result" / "result.npz").is_file() and (tmp_path / "walk.bvh").is_file()
    assert sorted(p.name for p in (tmp_path / "result" / "plots").glob("*.png"))
    assert np.isfinite(ns["report"]["err1_mm"]) and ns["joints"].shape[1:] == (15, 3)
    offline = ns["result"]
    from dualgait.track.observe import from_folder

    ns["masks"] = from_folder(tmp_path / "seq" / "frames").masks[:20]
    exec(compile(live, "README.md", "exec"), ns)
    assert ns["result"].n_frames == 20 and ns["estimate"].observed
    assert offline.n_frames > 20
