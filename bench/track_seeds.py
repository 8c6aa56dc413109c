"""Benchmark: the tracker from every seed, leave one subject out (issue 16's numbers).

    python bench/track_seeds.py [--data DIR] [--cache DIR] [--subjects 02,05,06,07,08]
                                [--walks N] [--seeds 5] [--algorithm alg3] [--particles 300]
                                [--restarts 1] [--live] [--calibrated-only]
                                [--workers 2] [--out bench/results/track_seeds.md]

For each CMU subject of the shared level walks, a model is trained on the
other subjects' walks and the first five shipped characters (12 views, 30
poses); each of the left-out subject's walks (the first ``--walks`` of them,
all by default) is rendered on the sixth character, left out of training, by
two cameras: one orbiting at 30 deg/s from a 60 deg view, one fixed at 45 deg.
Each is tracked calibrated (the render's camera) and uncalibrated (the
silhouette's own box; the fixed camera's frames as a static camera's, so
its walker's image motion gives a view prior), from seeds 0 to ``--seeds`` - 1.
``--live`` tracks a frame at a time instead (``GaitTracker.start``, ``step``,
``finish``: alg1 and alg3 only), ``--calibrated-only`` skips the uncalibrated runs.

Per case: ERR-I of every seed, its mean and standard deviation, the
sequence's lower error bound (LEB) and mean-gait oracle, and the worst view
error. The summary checks issue 16's targets: std <= 5 % of the mean; mean
<= 1.2 x LEB calibrated, <= 1.3 x uncalibrated; mean below the oracle; no
uncalibrated fixed-view run with a view error above 30 deg. Models and
renders are cached under ``--cache``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dualgait.model.dual import load_model  # noqa: E402
from dualgait.render.characters import default_characters  # noqa: E402
from dualgait.render.dataset import RenderConfig  # noqa: E402
from dualgait.render.sequence import SequenceCamera, render_sequence  # noqa: E402
from dualgait.track.evaluate import bone_lengths, evaluate, load_truth, model_bounds  # noqa: E402
from dualgait.track.globalmotion import load_camera  # noqa: E402
from dualgait.track.observe import from_folder  # noqa: E402
from dualgait.track.tracker import GaitTracker  # noqa: E402
from real_footage import LEVEL_WALKS, cached_model, usable_walks  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CAMERAS = {"orbit": SequenceCamera(view_deg=60.0, orbit_deg_s=30.0), "fixed": SequenceCamera(view_deg=45.0)}
FPS = 30.0


@dataclass(frozen=True)
class Targets:
    """Issue 16's targets."""

    max_cv: float = 0.05
    leb_calibrated: float = 1.2
    leb_uncalibrated: float = 1.3
    max_view_error_deg: float = 30.0


def _track_one(task: tuple) -> dict:
    model_path, seq, calibrated, seed, algorithm, particles, restarts, live = task
    model = _model(model_path)
    static = CAMERAS[seq.name.rsplit("-", 1)[1]].orbit_deg_s == 0  # as its record says (old caches: none)
    obs = from_folder(seq / "frames", FPS, static_camera=static)
    camera = load_camera(seq / "truth.npz", len(obs.masks)) if calibrated else None
    tracker = GaitTracker(model, algorithm=algorithm, n_particles=particles, n_init=restarts,
                          random_state=seed)
    t0 = time.perf_counter()
    if live:
        tracker.start(fps=FPS, camera=camera)
        for mask in obs.masks:
            tracker.step(mask)
        result = tracker.finish()
    else:
        result = tracker.track(obs, camera=camera)
    secs = time.perf_counter() - t0
    ev = evaluate(result, load_truth(seq / "truth.npz"))
    return {"err1": ev["err1_mm"], "view": ev["view_error_deg"], "fps": len(obs.masks) / secs,
            "frames": len(obs.masks)}


def _bounds_one(task: tuple) -> dict:
    """A sequence's LEB and mean-gait oracle under its model: what no run of the tracker changes,
    so worked out once per sequence rather than with every run (each takes about as long as a
    track)."""
    model_path, seq = task
    truth = load_truth(seq / "truth.npz")
    lb, _, oracle = model_bounds(_model(model_path), truth.body, bone_lengths(truth.body), truth.cycles)
    return {"leb": lb["leb_mm"], "oracle": oracle}


_MODELS: dict = {}


def _model(path: str):
    """The model at ``path``, loaded once per worker process."""
    return _MODELS.get(path) or _MODELS.setdefault(path, load_model(path))


def cases(data: Path, cache: Path, subjects: list[str], n_walks: int | None) -> list[dict]:
    """The left-out subjects' walks, rendered by each camera on the test character, with the
    model that has not seen their subject (trained and rendered once, then cached)."""
    chars = default_characters()
    train_chars, test_char = chars[:5], chars[5]
    config = RenderConfig(views=tuple(np.arange(12) * 30.0), n_poses=30)
    walks = usable_walks([data / "cmu_walk" / f"{w}.bvh" for w in LEVEL_WALKS], config.n_poses)
    out = []
    for subject in subjects:
        test = [w for w in walks if w.stem.startswith(subject + "_")][:n_walks]
        train = [w for w in walks if not w.stem.startswith(subject + "_")]
        _, model_path = cached_model(train, train_chars, config, cache, f"loso-{subject}")
        for walk in test:
            for cam_name, camera in CAMERAS.items():
                seq = cache / "sequences" / f"{walk.stem}-{cam_name}"
                if not (seq / "truth.npz").is_file():
                    render_sequence(walk, test_char, seq, camera, fps=FPS, progress=False)
                out.append({"subject": subject, "walk": walk.stem, "camera": cam_name, "seq": seq,
                            "model": model_path})
    return out


def summarize(rows: list[dict], targets: Targets) -> list[str]:
    """The per-case table and the targets' checks, as Markdown lines."""
    lines = ["| walk | camera | calibrated | ERR-I per seed (mm) | mean | std/mean | LEB | mean/LEB "
             "| oracle | worst view error (deg) | frames/s |", "|---" * 11 + "|"]
    checks = {"std <= 5% of the mean": [], "mean/LEB within target": [], "mean below the oracle": [],
              "uncalibrated fixed: no view error > 30 deg": []}
    for r in rows:
        e = np.array(r["err1"])
        mean, cv, ratio = e.mean(), e.std() / e.mean(), e.mean() / r["leb"]
        bound = targets.leb_calibrated if r["calibrated"] else targets.leb_uncalibrated
        checks["std <= 5% of the mean"].append(cv <= targets.max_cv)
        checks["mean/LEB within target"].append(ratio <= bound)
        checks["mean below the oracle"].append(mean < r["oracle"])
        if not r["calibrated"] and r["camera"] == "fixed":
            checks["uncalibrated fixed: no view error > 30 deg"].append(
                max(r["view"]) <= targets.max_view_error_deg)
        lines.append(f"| {r['walk']} | {r['camera']} | {'yes' if r['calibrated'] else 'no'} | "
                     f"{', '.join(f'{v:.1f}' for v in e)} | {mean:.1f} | {cv:.1%} | {r['leb']:.1f} | "
                     f"{ratio:.2f} | {r['oracle']:.1f} | {max(r['view']):.0f} | {np.median(r['fps']):.0f} |")
    ratios = [(label, [np.mean(r["err1"]) / r["leb"] for r in rows if r["calibrated"] == cal], bound)
              for label, cal, bound in (("calibrated", True, targets.leb_calibrated),
                                        ("uncalibrated", False, targets.leb_uncalibrated))]
    lines += ["", "mean ERR-I / LEB: " + ", ".join(f"{label} {np.mean(v):.2f} (target <= {bound})"
                                                   for label, v, bound in ratios if v), ""]
    lines += [f"- {name}: {sum(ok)} of {len(ok)} cases" for name, ok in checks.items() if ok]
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=os.environ.get("DUALGAIT_DATA", str(REPO.parent / "shared" / "data")))
    ap.add_argument("--cache", default=os.environ.get("DUALGAIT_BENCH_CACHE", str(
        Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "dualgait" / "track_seeds")))
    ap.add_argument("--subjects", default="02,05,06,07,08")
    ap.add_argument("--walks", type=int, default=None, help="walks per left-out subject (default all)")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--algorithm", default="alg3")
    ap.add_argument("--particles", type=int, default=300)
    ap.add_argument("--restarts", type=int, default=1, help="runs per track, the most evident kept")
    ap.add_argument("--live", action="store_true", help="track a frame at a time (alg1, alg3)")
    ap.add_argument("--calibrated-only", action="store_true", help="skip the uncalibrated runs")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "track_seeds.md"))
    args = ap.parse_args(argv)
    if args.live and args.algorithm not in ("alg1", "alg3"):
        ap.error(f"--live tracks with alg1 or alg3, not {args.algorithm}")
    from tqdm import tqdm

    t0 = time.perf_counter()
    todo = cases(Path(args.data), Path(args.cache), args.subjects.split(","), args.walks)
    calibrations = (True,) if args.calibrated_only else (True, False)
    tasks = [(str(c["model"]), c["seq"], cal, seed, args.algorithm, args.particles, args.restarts, args.live)
             for c in todo for cal in calibrations for seed in range(args.seeds)]
    with ProcessPoolExecutor(args.workers) as pool:
        runs = list(tqdm(pool.map(_track_one, tasks), total=len(tasks), desc="tracks", unit="track"))
        bounds = list(tqdm(pool.map(_bounds_one, [(str(c["model"]), c["seq"]) for c in todo]),
                           total=len(todo), desc="LEB and oracle", unit="walk"))
    rows, k = [], 0
    for c, bound in zip(todo, bounds):
        for cal in calibrations:
            got = runs[k:k + args.seeds]
            k += args.seeds
            rows.append({**c, "calibrated": cal, "err1": [g["err1"] for g in got], **bound,
                         "view": [g["view"] for g in got], "fps": [g["fps"] for g in got]})
    cmd = (f"python bench/track_seeds.py --subjects {args.subjects}"
           + (f" --walks {args.walks}" if args.walks else "") + f" --seeds {args.seeds} "
           f"--algorithm {args.algorithm} --particles {args.particles}"
           + (f" --restarts {args.restarts}" if args.restarts > 1 else "")
           + (" --live" if args.live else "") + (" --calibrated-only" if args.calibrated_only else ""))
    head = ["# The tracker from every seed, leave one subject out (issue 16)", "",
            f"`{cmd}` — {(time.perf_counter() - t0) / 60:.1f} min on {os.cpu_count()} cores "
            f"({args.workers} tracking processes; frames/s per process, under their shared load).", ""]
    text = "\n".join(head + summarize(rows, Targets())) + "\n"
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(out)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
