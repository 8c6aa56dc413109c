"""Benchmark: people detection and association on a real video, against the tracker's own rate.

    python bench/people.py [--video ../shared/data/real/video/vtest.avi] [--model MODEL]
                           [--particles 300] [--all-people] [--repeats 2]

Times :func:`track.people.find_people` (both passes: camera check and
background seed, then foreground, candidates, Kalman/Hungarian association
and person confirmation) on the video at its full size, the best of
``--repeats`` runs, and the tracker (alg3) on the person with the most usable
frames (at the camera's elevation as the people measure it, :mod:`track.horizon`, as
``track`` does without ``--elevation``), and prints both rates and their ratio: the two share the machine in
the same run, so the ratio holds when other work slows both. The issue asks
for >= 30 frames/s of people detection on vtest.avi on 2 cores.

With ``--all-people`` every listed person is tracked and, per person, the
cadence (steps/min, from the phase's rate: a gait cycle is two steps) and how far the
estimated view is from the view their image motion suggests (:mod:`track.imagemotion`,
which the tracker also uses as a view prior) are printed: the median over their frames
(``gap``; people turn) and between the two means over the walk (``means``). A check of
consistency, not ground truth. Without ``--model`` a small model is
fitted as tests/conftest.py does (8 default gaits x 3 characters), at the measured elevation.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dualgait.track.circular import angle_diff, circular_mean  # noqa: E402
from dualgait.track.imagemotion import motion_view  # noqa: E402
from dualgait.track.people import find_people, select_people  # noqa: E402
from dualgait.track.tracker import GaitTracker  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def small_model(workdir: Path, elevation: float = 0.0):
    """The small model of tests/conftest.py, trained at ``elevation`` deg."""
    from dualgait.assets import default_motions
    from dualgait.model.fit import fit_dual_model
    from dualgait.render.characters import default_characters
    from dualgait.render.dataset import RenderConfig, load_training, render_training

    render_training(default_motions()[:8], default_characters()[:3], workdir / "train",
                    RenderConfig(elevation=elevation), workers=2, progress=False)
    return fit_dual_model(load_training(workdir / "train"), progress=False)


def cadence_steps_min(result) -> float:
    """Steps per minute from the phase's rate over the used frames (one cycle, 2 pi, is two steps)."""
    phase = np.unwrap(result.phase)
    t = np.arange(len(phase)) / result.fps
    ok = result.valid
    rate = np.polyfit(t[ok], phase[ok], 1)[0] if ok.sum() >= 2 else np.nan
    return float(abs(rate) / (2 * np.pi) * 2 * 60)


def view_from_image_motion(person, fps: float, size: tuple[int, int], elevation: float | None) -> np.ndarray:
    """The view (deg) a walker's image motion suggests per frame of theirs
    (:func:`track.imagemotion.motion_view` on their boxes, as the tracker's prior, for a camera
    looking down ``elevation`` deg, None: level), NaN where it suggests none."""
    centres = np.column_stack([person.boxes[:, 0] + person.boxes[:, 2] / 2,
                               person.boxes[:, 1] + person.boxes[:, 3] / 2])
    view, _ = motion_view(centres, person.boxes[:, 3], person.usable, fps, size,
                          elevation_deg=elevation or 0.0)
    return view


def view_gaps(result, motion: np.ndarray) -> tuple[float, float]:
    """How far the tracked view is from the image motion's: the median over the frames used that
    have one (people turn: vtest.avi's walkers follow its paths), and between the two means over
    the walk; NaN without any."""
    both = result.valid & np.isfinite(motion)
    if not both.any():
        return float("nan"), float("nan")
    per_frame = np.abs(angle_diff(result.view_deg[both], motion[both], 360.0))
    means = angle_diff(circular_mean(result.view_deg[result.valid], period=360.0),
                       circular_mean(motion[np.isfinite(motion)], period=360.0), 360.0)
    return float(np.median(per_frame)), float(abs(means))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    data = Path(os.environ.get("DUALGAIT_DATA", ROOT.parent / "shared" / "data"))
    ap.add_argument("--video", default=str(data / "real" / "video" / "vtest.avi"),
                    help="default: vtest.avi of $DUALGAIT_DATA or ../shared/data")
    ap.add_argument("--model", default=None)
    ap.add_argument("--particles", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--all-people", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        people = find_people(args.video, progress=False)
        times.append(time.perf_counter() - t0)
    people_fps = people.n_frames / min(times)
    print(f"{args.video}: {people.size[0]}x{people.size[1]}, {people.n_frames} frames, "
          f"{len(people.people)} people, {len(people.lighting_frames)} lighting-change frames")
    print(f"people detection + association: {people_fps:.1f} frames/s (best of {args.repeats})")

    measured = people.camera_elevation
    elevation = None if measured is None else round(measured.elevation_deg, 1)
    print("camera elevation as the people measure it: " + (
        "none (level)" if measured is None else f"{elevation:g} deg (+-{measured.spread_deg:.1f})"))
    from dualgait.model.dual import load_model
    with tempfile.TemporaryDirectory() as tmp:  # without --model, one trained for the camera
        model = load_model(args.model) if args.model else small_model(Path(tmp), elevation or 0.0)
    chosen = select_people(people, all_people=args.all_people)
    rates, rows = [], []
    for person in chosen:
        obs = people.observation(person.id)
        if obs.valid.sum() < 10:
            continue
        tracker = GaitTracker(model, algorithm="alg3", n_particles=args.particles, random_state=args.seed,
                              elevation_deg=elevation)  # as track without --elevation
        t0 = time.perf_counter()
        result = tracker.track(obs)
        rates.append(result.n_frames / (time.perf_counter() - t0))
        motion = view_from_image_motion(person, people.fps, people.size, elevation)
        rows.append((person.id, int(obs.valid.sum()), cadence_steps_min(result),
                     *view_gaps(result, motion), person.image_motion(people.fps)["direction"]))
    tracker_fps = float(np.mean(rates))
    print(f"tracker (alg3, {args.particles} particles): {tracker_fps:.1f} frames/s")
    print(f"ratio people / tracker: {people_fps / tracker_fps:.1f}")
    if args.all_people:
        print(f"{'id':>3} {'used':>5} {'steps/min':>9} {'gap':>5} {'means':>5}  direction")
        for pid, used, cad, gap, means, direction in rows:
            print(f"{pid:>3} {used:>5} {cad:>9.1f} {gap:>5.0f} {means:>5.0f}  {direction}")
        cads, gaps, means = (np.array([r[k] for r in rows]) for k in (2, 3, 4))
        print(f"cadence in 70-140 steps/min: {np.mean((cads >= 70) & (cads <= 140)):.0%}; view within "
              f"30 deg of the image motion: {np.mean(gaps <= 30):.0%} (median over each person's "
              f"frames; their means over the walk: {np.mean(means <= 30):.0%})")


if __name__ == "__main__":
    main()
