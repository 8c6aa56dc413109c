"""Benchmark: the tracker on new people, new bodies and a moving camera (issue 5's numbers).

    python bench/track.py [--model MODEL] [--trials 02_01,05_01,...] [--seeds 3] [--data DIR]
                          [--baseline REV] [--repeats 3] [--speed-only]

Without ``--model`` it renders the paper-size training set (the 20 default
gaits x the first 5 characters x 12 views x 30 poses) and fits the model.
Each test sequence is a CMU walk from ``../shared/data/cmu_walk`` (none is
in training) on the sixth character (not in training), seen by a camera
orbiting at 20 deg/s from a 60 deg view. It prints, per sequence and in
mean: the lower error bound (LEB) of the sequence, ERR-I of alg1-alg4
(calibrated crop), of alg3 with the uncalibrated crop, the mean-gait
oracle, the view error and the tracker's frames/s, each the mean over
``--seeds`` seeds (one seed's ERR-I varies by a few mm on a short walk).
Trials marked * were looked at while the tracker's defaults were chosen.

Speed is compared in the same run with the tracker of ``--baseline`` (a git
revision of this repository, default the commit before issue 16's speed-up):
both track the same sequences (alg3, 300 particles, calibrated, seed 0) in
fresh processes, taking turns ``--repeats`` times; each side's best run per
sequence counts (the least disturbed by other load), and the ratio of the two
total rates is printed, for a process's first pass over the sequences (what is made once per
model is paid in it, by the first sequence and, for the gait's spline pieces, the others as they
reach new ones) and warm (each sequence tracked again in the same process: a batch).
``--speed-only`` skips the accuracy table.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dualgait.assets import default_motions  # noqa: E402
from dualgait.model.dual import load_model  # noqa: E402
from dualgait.model.fit import fit_dual_model  # noqa: E402
from dualgait.render.characters import default_characters  # noqa: E402
from dualgait.render.dataset import load_training, render_training  # noqa: E402
from dualgait.render.sequence import SequenceCamera, render_sequence  # noqa: E402
from dualgait.track.evaluate import evaluate, load_truth  # noqa: E402
from dualgait.track.globalmotion import load_camera  # noqa: E402
from dualgait.track.observe import from_folder  # noqa: E402
from dualgait.track.tracker import GaitTracker  # noqa: E402

TRIALS = "02_01,02_02,05_01,06_01,07_01,07_03,07_06,08_01,08_03,08_06"
BASELINE = "488c4e7"  # the tracker before issue 16's speed-up
REPO = Path(__file__).resolve().parents[1]
DEVELOPMENT = {"02_01", "07_01", "08_01"}
RUNS = [("alg1", True), ("alg2", True), ("alg3", True), ("alg4", True), ("alg3", False)]


def _row(label: str, r) -> str:
    return (f"{label} " + " ".join(f"{v:5.1f}" for v in r[:5]) + f" {r[5]:10.1f} {r[6]:6.1f} {r[7]:9.1f}"
            f" {r[8]:4.0f}")


def baseline_package(rev: str, tmp: Path) -> Path:
    """``rev`` of this repository as an importable ``dualgait`` (a folder for PYTHONPATH): its
    files from ``git archive``, arranged as its own pyproject's package-dir says."""
    src, pkg = tmp / f"src-{rev}", tmp / f"pkg-{rev}"
    src.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev], check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(src, filter="data")
    dirs = tomllib.loads((src / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    shutil.copytree(src / dirs["dualgait"], pkg / "dualgait")
    for name, folder in dirs.items():
        if name != "dualgait":
            (pkg / name.replace(".", "/")).symlink_to(src / folder, target_is_directory=True)
    return pkg


def time_tracking(model_path: str, sequences: list[str], particles: int) -> list[float]:
    """Frames/s of alg3 (calibrated, seed 0) on each sequence folder, in this process, twice over:
    the process's first pass (what is made once per model paid in it), then warm."""
    model = load_model(model_path)
    rates = []
    for seq in [*map(Path, sequences)] * 2:
        obs = from_folder(seq / "frames", 30)
        camera = load_camera(seq / "truth.npz", len(obs.masks))
        tracker = GaitTracker(model, algorithm="alg3", n_particles=particles, random_state=0)
        t0 = time.perf_counter()
        tracker.track(obs, camera=camera)
        rates.append(len(obs.masks) / (time.perf_counter() - t0))
    return rates


def compare_speed(model_path: Path, sequences: list[Path], rev: str, repeats: int, particles: int,
                  tmp: Path) -> dict[str, tuple[float, float]]:
    """Frames/s of this tree and of ``rev`` over ``sequences``, best of ``repeats`` turns each:
    per side, the rate of a process's first pass and the warm rate (each sequence again)."""
    sides = {"this tree": os.environ.get("PYTHONPATH", ""),
             rev: str(baseline_package(rev, tmp))}
    frames = np.tile([len(list((s / "frames").glob("*.png"))) for s in sequences], 2)
    best = {side: np.zeros(len(frames)) for side in sides}
    for _ in range(repeats):
        for side, path in sides.items():
            env = dict(os.environ, PYTHONPATH=path)
            out = subprocess.run([sys.executable, __file__, "--worker", str(model_path),
                                  ",".join(map(str, sequences)), "--particles", str(particles)],
                                 check=True, capture_output=True, text=True, env=env).stdout
            best[side] = np.maximum(best[side], json.loads(out.strip().splitlines()[-1]))
    n = len(sequences)
    return {side: tuple(float(frames[part].sum() / (frames[part] / best[side][part]).sum())
                        for part in (slice(0, n), slice(n, None))) for side in sides}


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default=None)
    ap.add_argument("--trials", default=TRIALS)
    ap.add_argument("--data", default=os.environ.get("DUALGAIT_DATA", str(
        Path(__file__).resolve().parents[2] / "shared" / "data")))
    ap.add_argument("--particles", type=int, default=300)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--baseline", default=BASELINE, help="git revision to compare frames/s against")
    ap.add_argument("--repeats", type=int, default=3, help="turns of the speed comparison")
    ap.add_argument("--speed-only", action="store_true", help="only the speed comparison")
    ap.add_argument("--worker", nargs=2, metavar=("MODEL", "SEQUENCES"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(time_tracking(args.worker[0], args.worker[1].split(","), args.particles)))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        if args.model:
            model_path = Path(args.model)
            model = load_model(model_path)
        else:
            render_training(default_motions()[:20], default_characters()[:5], Path(tmp) / "train",
                            workers=2, progress=False)
            model = fit_dual_model(load_training(Path(tmp) / "train"), progress=False)
            model_path = Path(tmp) / "model.npz"
            model.save(model_path)
        character = default_characters()[5]
        print(f"model: {model.n_gaits} gaits x {len(model.shape_names)} shapes x "
              f"{len(model.view_angles)} views; test character {Path(character).stem}")
        sequences = []
        for trial in args.trials.split(","):
            sequences.append(Path(tmp) / trial)
            render_sequence(Path(args.data) / "cmu_walk" / f"{trial}.bvh", character, sequences[-1],
                            SequenceCamera(view_deg=60, orbit_deg_s=20), fps=30, progress=False)
        rates = compare_speed(model_path, sequences, args.baseline, args.repeats, args.particles, Path(tmp))
        (this, this_warm), (base, base_warm) = rates["this tree"], rates[args.baseline]
        print(f"frames/s, alg3, {args.particles} particles, calibrated (best of {args.repeats} turns, "
              f"{os.cpu_count()} cores): a process's first pass: this tree {this:.1f}, {args.baseline} "
              f"{base:.1f}: {this / base:.2f} x; warm: this tree {this_warm:.1f}, {args.baseline} "
              f"{base_warm:.1f}: {this_warm / base_warm:.2f} x", flush=True)
        if args.speed_only:
            return 0
        head = "sequence  frames   LEB  alg1  alg2  alg3  alg4 alg3-uncal oracle view(deg) fps"
        print(head)
        rows = []
        for trial, seq in zip(args.trials.split(","), sequences):
            obs = from_folder(seq / "frames", 30)
            truth = load_truth(seq / "truth.npz")
            camera = load_camera(seq / "truth.npz", len(obs.masks))
            errs, frames_s, views, report = [], [], [], None
            for alg, calibrated in RUNS:
                per_seed = []
                for seed in range(args.seeds):
                    tracker = GaitTracker(model, algorithm=alg, n_particles=args.particles, random_state=seed)
                    t0 = time.perf_counter()
                    res = tracker.track(obs, camera=camera if calibrated else None)
                    passes = 2 if alg in ("alg2", "alg4") else 1
                    frames_s.append(passes * len(obs.masks) / (time.perf_counter() - t0))
                    report = evaluate(res, truth, model)
                    per_seed.append(report["err1_mm"])
                    if alg == "alg3" and calibrated:
                        views.append(report["view_error_deg"])
                errs.append(float(np.mean(per_seed)))
            rows.append([report["leb_mm"], *errs, report["oracle_mean_gait_mm"], float(np.mean(views)),
                         float(np.median(frames_s))])
            mark = "*" if trial in DEVELOPMENT else " "
            print(_row(f"{trial + mark:8s} {len(obs.masks):7d}", rows[-1]), flush=True)
        m = np.mean(rows, axis=0)
        print(_row(f"{'mean':8s} {'':7s}", m))
    rows = np.array(rows)
    print(f"alg3 ERR-I / LEB: mean {np.mean(rows[:, 3] / rows[:, 0]):.2f}, worst "
          f"{np.max(rows[:, 3] / rows[:, 0]):.2f} (target <= 1.5)")
    print(f"alg3 vs mean-gait oracle: {m[3]:.1f} vs {m[6]:.1f} mm; alg3 better on "
          f"{int((rows[:, 3] < rows[:, 6]).sum())} of {len(rows)} sequences")
    print(f"order alg4 <= alg3 <= alg1 in mean: {m[4]:.1f} <= {m[3]:.1f} <= {m[1]:.1f}")
    held = np.array([t not in DEVELOPMENT for t in args.trials.split(",")])
    if held.any() and not held.all():
        h = rows[held].mean(axis=0)
        ratio = np.mean(rows[held, 3] / rows[held, 0])
        print(f"trials not looked at in development: alg3 ERR-I / LEB {ratio:.2f}, "
              f"alg3 {h[3]:.1f} vs oracle {h[6]:.1f} mm")
    print(f"uncalibrated crop: alg3 {m[5]:.1f} mm ({m[5] / m[3]:.2f} x calibrated)")
    print(f"view error {m[7]:.1f} deg (target <= 15); tracking {m[8]:.0f} frames/s "
          f"(target >= 25: {m[8] / 25:.2f} x)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
