"""bench/compare_results.py: equal means bit for bit; --allow-new accepts only additions."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np

_SPEC = importlib.util.spec_from_file_location(
    "compare_results", Path(__file__).resolve().parents[1] / "bench" / "compare_results.py")
compare_results = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(compare_results)


def _folder(root: Path, meta: dict, extra: dict | None = None, x=(1.0, 2.0)) -> Path:
    root.mkdir()
    np.savez(root / "model.npz", meta=np.array(json.dumps(meta)), x=np.array(x), **(extra or {}))
    (root / "run.json").write_text(json.dumps({"truth": str(root / "truth.npz"), "seconds": 1.0}))
    return root


def test_additions_pass_only_with_allow_new_and_changes_never(tmp_path, capsys):
    ref = _folder(tmp_path / "ref", {"version": 1, "a": 1})
    new = _folder(tmp_path / "new", {"version": 1, "a": 1, "b": 2}, {"saved": np.zeros(3)})
    main = compare_results.main
    assert main([str(ref), str(new)]) == 1  # an array and a key only NEW has
    assert main([str(ref), str(new), "--allow-new"]) == 0  # paths under each folder read alike
    changed = _folder(tmp_path / "changed", {"version": 1, "a": 1}, x=(1.0, np.nextafter(2.0, 3.0)))
    assert main([str(ref), str(changed), "--allow-new"]) == 1  # one ulp is a difference
    bumped = _folder(tmp_path / "bumped", {"version": 2, "a": 1})
    assert main([str(ref), str(bumped), "--allow-new"]) == 1
    assert main([str(ref), str(bumped), "--allow-new", "--ignore", "version"]) == 0
    assert "model.npz: meta: JSON data differ" in capsys.readouterr().out
    (new / "model.npz").unlink()
    assert main([str(ref), str(new), "--allow-new"]) == 1  # a missing file is never accepted
