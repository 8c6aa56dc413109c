"""Kills: the commands killed at seeded moments (the whole group, or the main process alone) leave
no process behind, and a re-run finishes with a clean run's files or refuses in one line; folders
mixing two renders are refused. The cases come from bench/kill.py, which runs more seeds."""

from __future__ import annotations

import importlib.util
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from dualgait.cli import main

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("dualgait_kill", REPO / "bench" / "kill.py")
kill = importlib.util.module_from_spec(_spec)
sys.modules["dualgait_kill"] = kill
_spec.loader.exec_module(kill)


def _demo_case(work: Path) -> str:
    """The demo's clean run, then the demo killed (the main process alone) and run again."""
    (sc,) = kill.scenarios(work, ("demo",))
    return kill.kill_case(sc, work / "case", 6, False)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The clean reference runs and the scenarios on them, by command; the demo's case runs
    beside them (a thread waiting on its processes), in a folder of its own."""
    work = tmp_path_factory.mktemp("kill")
    with ThreadPoolExecutor(1) as aside:
        demo = aside.submit(_demo_case, work / "demo")
        by_command = {}
        for sc in kill.scenarios(work / "main", tuple(c for c in kill.COMMANDS if c != "demo")):
            by_command[next(c for c in kill.COMMANDS if c in sc.name)] = sc
        yield work, by_command, demo


CASES = [("training", 0, False), ("training", 1, True), ("sequence", 2, True), ("fit", 4, False),
         ("track", 5, True)]


@pytest.mark.parametrize("command, seed, group", CASES,
                         ids=[f"{c}-{s}-{'group' if g else 'main'}" for c, s, g in CASES])
def test_killed_run_then_rerun(runs, command, seed, group):
    work, scenarios, _ = runs
    out = work / "cases" / f"{command}_{seed}"
    assert kill.kill_case(scenarios[command], out, seed, group) == ""


def test_killed_demo_then_rerun(runs):
    assert runs[2].result() == ""


POOL = """
import multiprocessing, time
from dualgait.render.workers import process_pool
with process_pool(2, multiprocessing.get_context("fork")) as pool:
    futures = [pool.submit(time.sleep, 60) for _ in range(2)]
    time.sleep(1.0)
    print(" ".join(str(p.pid) for p in multiprocessing.active_children()), flush=True)
    time.sleep(60)
"""


def test_pool_workers_die_with_the_main_process():
    proc = subprocess.Popen([sys.executable, "-c", POOL], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    workers = [int(p) for p in proc.stdout.readline().split()]
    assert len(workers) == 2 and set(workers) <= set(kill.alive_in_group(proc.pid))
    proc.kill()  # SIGKILL to the main process alone: no cleanup code of ours runs
    proc.wait()
    assert kill.orphans_after(proc.pid) == []


def test_sigterm_tears_the_pool_down_in_one_line(runs, tmp_path):
    work, scenarios, _ = runs
    argv = scenarios["training"].rerun(tmp_path / "t")
    proc = subprocess.Popen([sys.executable, "-c", kill.CLI, *argv], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 60
    while not list((tmp_path / "t").glob("shards/*.npz")) and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate(timeout=30)[1]
    assert proc.returncode == 128 + signal.SIGTERM
    assert [line for line in err.splitlines() if line.startswith("dualgait:")] == ["dualgait: terminated"]
    assert kill.orphans_after(proc.pid) == [] and kill.temporaries(tmp_path) == []
    assert not (tmp_path / "t" / "manifest.json").exists()


def _write_slowly(folder: str) -> None:
    from dualgait.render.io import atomic_path

    with atomic_path(Path(folder) / "shard.npz") as tmp:
        tmp.write_bytes(b"half a shard")
        time.sleep(60)


def test_a_failed_pool_removes_what_its_killed_workers_half_wrote(tmp_path):
    """The block fails (a full disk in the main process, say) while a worker is writing: the
    worker is killed at once, and its temporary goes with it."""
    from dualgait.render.io import TEMP_SUFFIX
    from dualgait.render.workers import process_pool

    with pytest.raises(RuntimeError, match="the main process failed"):
        with process_pool(1, multiprocessing.get_context("fork"), [tmp_path]) as pool:
            pool.submit(_write_slowly, str(tmp_path))
            deadline = time.monotonic() + 30
            while not list(tmp_path.glob(f"*{TEMP_SUFFIX}")) and time.monotonic() < deadline:
                time.sleep(0.02)
            assert list(tmp_path.glob(f"*{TEMP_SUFFIX}"))  # the worker is mid-write
            raise RuntimeError("the main process failed")
    assert list(tmp_path.iterdir()) == []


def test_sweep_removes_only_dead_processes_temporaries(tmp_path):
    from dualgait.render.io import OLD_SUFFIX, TEMP_SUFFIX, sweep_temps, temp_prefix

    gone = subprocess.Popen(["true"])
    gone.wait()
    dead = temp_prefix(tmp_path / "a.npz").replace(f"-{os.getpid()}.", f"-{gone.pid}.")
    (tmp_path / f"{dead}x1{TEMP_SUFFIX}").write_bytes(b"half")
    (tmp_path / f"{temp_prefix(tmp_path / 'b.npz')}x2{TEMP_SUFFIX}").write_bytes(b"mine, live")
    (tmp_path / f".c.npz.00000000-{gone.pid}.x3{TEMP_SUFFIX}").write_bytes(b"another host's")
    old = dead.replace(".a.npz.", ".result.")
    (tmp_path / f"{old}x4{OLD_SUFFIX}").mkdir()  # a result folder moved aside, never replaced
    (tmp_path / f"{old}x5{TEMP_SUFFIX}").mkdir()
    assert len(sweep_temps(tmp_path)) == 3
    assert sorted(p.name[:3] for p in tmp_path.iterdir()) == [".b.", ".c.", "res"]


def test_mixed_renders_are_refused_in_one_line(runs, tmp_path, capsys):
    """A shard of another render in a finished set (``fit``), a frame of another motion in a
    finished sequence (``track``, ``render opengait``): refused, naming the file."""
    work, scenarios, _ = runs
    train = tmp_path / "train"
    shutil.copytree(scenarios["training"].start, train)
    shard = sorted((train / "shards").glob("*.npz"))[1]
    shutil.copy(scenarios["training"].reference / "shards" / shard.name, shard)
    assert main(["fit", str(train), "--out", str(tmp_path / "m.npz")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("dualgait: error: ") and shard.name in err and "\n" not in err
    seq = tmp_path / "seq"
    shutil.copytree(scenarios["sequence"].start, seq)
    frame = sorted((seq / "frames").glob("*.png"))[3]
    shutil.copy(scenarios["sequence"].reference / "frames" / frame.name, frame)
    model = scenarios["fit"].reference / "model.npz"
    for argv in (["track", str(model), str(seq), "--out", str(tmp_path / "r"), "--quiet"],
                 ["render", "opengait", str(seq), "--out", str(tmp_path / "og")]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("dualgait: error: ") and frame.name in err and "\n" not in err
    assert not [p for p in tmp_path.iterdir() if p.name not in ("train", "seq")]
