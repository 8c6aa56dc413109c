"""Render jobs and batch tracking on a real two-node Ray cluster (run by tests/test_cluster.py
inside a network namespace of its own, where loopback is the only interface).

The cluster (a head and a worker node, one CPU each, see ``tests/ray_cluster.py``) is started
once for the module and stopped at its end by the processes it started. The tests run in
file order: the last one kills the worker node.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from dualgait.assets import default_motions
from dualgait.batch import (
    TrackJob,
    TrackSettings,
    batch_jobs,
    result_names,
    track_batch,
    track_input,
    track_or_report,
)
from dualgait.cli import main
from dualgait.render.characters import default_characters
from dualgait.render.dataset import RenderConfig, load_training, render_training
from dualgait.render.errors import DualgaitInputError

ray = pytest.importorskip("ray", reason="the cluster extra (pip install 'dualgait[cluster]')")
from dualgait.cluster import ClusterSettings, RayShardRunner, connected, run_on_cluster, shard_options  # noqa: E402

from tests.ray_cluster import LoopbackCluster  # noqa: E402

SMALL = RenderConfig(views=(0.0, 90.0, 210.0), n_poses=8)
MOTIONS = [str(p) for p in default_motions()[:4]]
CHARS = [str(p) for p in default_characters()[:3]]
SETTINGS = TrackSettings("alg1", particles=10, seed=3)


@pytest.fixture(scope="module")
def cluster():
    c = LoopbackCluster(cpus=1)
    saved = {k: os.environ.get(k) for k in ("RAY_AUTH_MODE", "RAY_AUTH_TOKEN")}
    try:
        c.start()
        os.environ.update({k: c.env[k] for k in saved})
        yield c
    finally:
        c.stop()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The 4 gaits x 3 characters x 3 views x 8 poses set rendered here, by one process."""
    out = tmp_path_factory.mktemp("local")
    return render_training(MOTIONS, CHARS, out, SMALL, workers=1, progress=False)


def _driver(cluster, out: Path) -> subprocess.Popen:
    argv = ["render", "training", "--motions", *MOTIONS, "--characters", *CHARS, "--angles", "0", "90",
            "210", "--poses", "8", "--ray", cluster.address, "--out", str(out)]
    return subprocess.Popen([sys.executable, "-m", "dualgait", *argv], env=cluster.env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_shards(out: Path, proc: subprocess.Popen, n: int = 1, timeout: float = 90) -> None:
    deadline = time.time() + timeout
    while len(list((out / "shards").glob("*.npz"))) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline, "no shard rendered in time"
        time.sleep(0.02)


def test_resources_per_backend(monkeypatch):
    s = ClusterSettings(bpy_cpus=2, max_retries=5)
    assert shard_options("raster", {"CPU": 4}, s) == {"max_retries": 5, "num_cpus": 1.0}
    monkeypatch.setenv("DUALGAIT_BPY_ENGINE", "cycles")
    assert shard_options("bpy", {"CPU": 4, "GPU": 2}, s)["num_gpus"] == 1.0
    assert shard_options("bpy", {"CPU": 4, "GPU": 2}, s)["runtime_env"] == {
        "env_vars": {"DUALGAIT_BPY_ENGINE": "cycles"}}
    assert "num_gpus" not in shard_options("bpy", {"CPU": 4}, s)  # no GPU in the cluster
    monkeypatch.setenv("DUALGAIT_BPY_ENGINE", "workbench")
    opts = shard_options("bpy", {"CPU": 4, "GPU": 2}, s)
    assert opts["num_cpus"] == 2 and "num_gpus" not in opts


def test_training_on_two_nodes_equals_a_local_run(cluster, reference, tmp_path, capsys, monkeypatch):
    runner = RayShardRunner()
    with connected(cluster.address):
        manifest = render_training(MOTIONS, CHARS, tmp_path / "ray", SMALL, runner=runner,
                                   progress=False)
        heads = {n["NodeID"] for n in ray.nodes() if "node:__internal_head__" in n["Resources"]}
    assert manifest["shards"] == reference["shards"]  # bit-identical shard files
    assert manifest["kinematics_sha256"] == reference["kinematics_sha256"]
    used = set(runner.nodes_.values())
    assert len(runner.nodes_) == 12 and len(used) == 2 and used > heads  # the head and the worker
    # the command line, with --out relative to the driver's folder (not the workers')
    (tmp_path / "ray" / "shards" / "g002_s01.npz").unlink()
    monkeypatch.chdir(tmp_path)
    assert main(["render", "training", "--motions", *MOTIONS, "--characters", *CHARS, "--angles", "0",
                 "90", "210", "--poses", "8", "--ray", cluster.address, "--out", "ray"]) == 0
    assert re.search(r"^on 1 Ray node: \S+ \(1 shard\)$", capsys.readouterr().out, re.M)
    assert load_training(tmp_path / "ray").manifest["shards"] == reference["shards"]


def test_a_node_that_cannot_see_the_folder_fails_in_one_line(cluster, tmp_path, monkeypatch):
    import contextlib

    import dualgait.cluster as glue

    # the tasks look for a probe file the driver never wrote: what a node on another disk sees
    monkeypatch.setattr(glue, "_probe", lambda folder: contextlib.nullcontext(
        (str(folder / ".dualgait-probe-elsewhere"), "token")))
    with connected(cluster.address):
        with pytest.raises(DualgaitInputError, match="shards: not visible from the node at .*: the "
                           "output folder must be on a filesystem every node mounts") as err:
            render_training(MOTIONS[:1], CHARS[:1], tmp_path / "x", SMALL, runner=RayShardRunner(),
                            progress=False)
        assert "\n" not in str(err.value) and not (tmp_path / "x" / "manifest.json").exists()
        # a task that fails on the cluster is one input error naming its item
        bad = ray.remote(max_retries=0)(_divide).remote(0)
        with pytest.raises(DualgaitInputError, match=r"^item: failed on the cluster: .*division"):
            list(glue._results(ray, {bad: "item"}, str))


def _divide(x):
    return 1 / x


@pytest.fixture(scope="module")
def sequences(cluster, tmp_path_factory):
    """A small model, and 4 short sequences rendered through the cluster by ``render sequence``
    (other gaits and a character than the model's)."""
    from dualgait.model.fit import fit_dual_model

    root = tmp_path_factory.mktemp("batch")
    views = RenderConfig(views=tuple(float(v) for v in range(0, 360, 45)), n_poses=12)
    render_training(MOTIONS[:3], CHARS[:2], root / "train", views, workers=1, progress=False)
    fit_dual_model(load_training(root / "train"), progress=False).save(root / "model.npz")
    walks = [str(m) for m in default_motions()[5:9]]
    assert main(["render", "sequence", "--motion", *walks, "--character", str(default_characters()[3]),
                 "--view", "60", "--fps", "10", "--ray", cluster.address, "--out", str(root / "seqs")]) == 0
    seqs = sorted(p.parent for p in (root / "seqs").glob("*/truth.npz"))
    assert [p.name for p in seqs] == sorted(f"{Path(w).stem}_{default_characters()[3].stem}" for w in walks)
    return root / "model.npz", seqs


def test_sequences_rendered_on_the_cluster_equal_local_ones(cluster, sequences, tmp_path):
    import cv2
    from dualgait.render.sequence import SequenceCamera, render_sequence

    seq = sequences[1][2]
    walk = next(m for m in default_motions() if seq.name.startswith(Path(m).stem + "_"))
    render_sequence(walk, default_characters()[3], tmp_path / "here", SequenceCamera(view_deg=60), fps=10,
                    progress=False)
    a, b = np.load(tmp_path / "here" / "truth.npz"), np.load(seq / "truth.npz")
    for key in ("joints", "K", "R", "t", "view_deg", "hip2d"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    # one sequence with --ray: one task, into --out itself, as without --ray
    assert main(["render", "sequence", "--motion", str(walk), "--character", str(default_characters()[3]),
                 "--view", "60", "--fps", "10", "--ray", cluster.address,
                 "--out", str(tmp_path / "one")]) == 0
    np.testing.assert_array_equal(np.load(tmp_path / "one" / "truth.npz")["joints"], a["joints"])
    frames = sorted((seq / "frames").glob("*.png"))
    assert len(frames) == len(list((tmp_path / "here" / "frames").glob("*.png")))
    for f in frames[::7]:
        here = cv2.imread(str(tmp_path / "here" / "frames" / f.name))
        np.testing.assert_array_equal(cv2.imread(str(f)), here)


def test_batch_tracking_on_the_cluster_equals_one_by_one(cluster, sequences, tmp_path, capsys):
    model, seqs = sequences
    from dualgait.track.result import _ARRAYS, load_result

    inputs = [str(s) for s in seqs] + [str(tmp_path / "missing.mp4")]
    jobs = batch_jobs(str(model), inputs, tmp_path / "ray", SETTINGS)
    with connected(cluster.address):
        rows = track_batch(jobs, tmp_path / "ray", lambda js: run_on_cluster(
            track_or_report, js, ClusterSettings(), tmp_path / "ray"),
            progress=False)
    assert [r["status"] for r in rows] == ["ok"] * 4 + ["failed"]
    assert "missing.mp4" in rows[-1]["error"] and len({r["node"] for r in rows}) == 2
    for seq, name in zip(seqs, result_names([f"{s}/frames" for s in seqs])):
        assert name == seq.name
        alone = tmp_path / "alone" / name
        track_input(TrackJob(str(model), str(seq / "frames"), str(alone), SETTINGS))
        a, b = load_result(alone), load_result(tmp_path / "ray" / name)
        for key in _ARRAYS:  # every array of the result, bit for bit
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    summary = (tmp_path / "ray" / "summary.csv").read_text().splitlines()
    assert summary[0].startswith("input,status,folder") and len(summary) == 6
    # evaluate over the batch folder: each result against its own sequence's truth.npz
    assert main(["evaluate", str(tmp_path / "ray")]) == 0
    out = capsys.readouterr().out
    assert "4 of 4 results evaluated" in out and "mean" in out
    table = (tmp_path / "ray" / "evaluation.csv").read_text().splitlines()
    assert len(table) == 6 and table[-1].startswith("mean,4 ok")
    for seq in seqs:
        assert (tmp_path / "ray" / seq.name / "evaluation.json").is_file()


def test_batch_command_reports_a_failed_input_and_finishes_the_rest(cluster, sequences, tmp_path, capsys):
    model, seqs = sequences
    argv = ["track", str(model), str(seqs[0]), str(tmp_path / "nothing"), "--out", str(tmp_path / "b"),
            "--algorithm", "alg1", "--particles", "10", "--seed", "3", "--quiet"]
    assert main(argv) == 1
    out, err = capsys.readouterr()
    assert "1 of 2 inputs tracked" in out and seqs[0].name in out
    assert err.count("\n") == 1 and "nothing" in err and "Traceback" not in err
    assert (tmp_path / "b" / seqs[0].name / "result.npz").is_file()
    assert not (tmp_path / "b" / "nothing").exists()
    assert (tmp_path / "b" / "summary.csv").read_text().count("\n") == 3
    # one input with --ray: tracked by one task into --out itself, the same arrays
    from dualgait.track.result import _ARRAYS, load_result

    assert main(argv[:2] + [str(seqs[0] / "frames"), "--out", str(tmp_path / "one")] + argv[6:] +
                ["--ray", cluster.address]) == 0
    a, b = load_result(tmp_path / "one"), load_result(tmp_path / "b" / seqs[0].name)
    for key in _ARRAYS:
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


def test_killed_driver_then_a_rerun_completes_the_job(cluster, reference, tmp_path):
    out = tmp_path / "killed"
    proc = _driver(cluster, out)
    _wait_for_shards(out, proc)
    proc.kill()
    proc.wait()
    done = {p.name for p in (out / "shards").glob("*.npz")}
    assert 1 <= len(done) < 12 and not (out / "manifest.json").exists()
    runner = RayShardRunner()
    with connected(cluster.address):
        manifest = render_training(MOTIONS, CHARS, out, SMALL, runner=runner, progress=False)
    assert manifest["shards"] == reference["shards"]
    assert set(runner.nodes_).isdisjoint(done) and len(runner.nodes_) <= 12 - len(done)


def test_killed_worker_node_the_job_finishes_the_same(cluster, reference, tmp_path):
    out = tmp_path / "node_lost"
    proc = _driver(cluster, out)
    _wait_for_shards(out, proc)
    raylet = cluster.raylet(1)
    cluster.processes()  # remember the worker node's processes, to stop them at the end
    raylet.kill()
    assert not (out / "manifest.json").exists()  # killed mid-job
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    assert load_training(out).manifest["shards"] == reference["shards"]
