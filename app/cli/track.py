"""``dualgait track``: estimate a walk's 3-D kinematics from one camera's silhouettes."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from dualgait.track.settings import DEFAULT_PARTICLES, DEFAULT_RESTARTS
from dualgait.track.tracker import ALGORITHMS


def add_parser(sub: argparse._SubParsersAction) -> None:
    from dualgait.cli import args as v
    from dualgait.cli.render import add_ray_argument

    p = sub.add_parser("track", help="estimate a walk's 3-D kinematics from one camera's silhouettes",
                       description="Track pose, view, shape and gait through a silhouette sequence "
                       "(a folder of images, a rendered sequence folder, an OpenGait .pkl sequence or a "
                       "static-camera video) with a fitted model, and write "
                       "a result folder: result.npz, estimated.bvh, latents.csv, silhouettes/, plots/. "
                       "Several inputs: one result folder each under --out (a rendered sequence "
                       "folder stands for its frames/), summary.csv and a printed table.")
    p.add_argument("model", metavar="MODEL")
    p.add_argument("input", metavar="INPUT", nargs="+",
                   help="folder of silhouette images; a `render sequence` folder (its frames/); an "
                   "OpenGait sequence: its view.pkl or view folder (pre-cropped silhouettes, 25 fps "
                   "unless --fps); or a video file (several: a batch)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="the result folder (several inputs: the folder of their result folders)")
    p.add_argument("--algorithm", choices=ALGORITHMS, default="alg3",
                   help="alg1 no segmental gait model, alg2 offline alg1 with the gait fixed, alg3 "
                   "SJD-MCMC with online modes (default), alg4 offline with alg3's modes")
    p.add_argument("--particles", type=v.particles, default=DEFAULT_PARTICLES,
                   help=f"pose-and-view particles (default {DEFAULT_PARTICLES})")
    p.add_argument("--restarts", type=v.int_in(1, 100), default=DEFAULT_RESTARTS, metavar="N",
                   help="independent runs of the tracker from seeds drawn from --seed; the one whose "
                   f"silhouettes it explains best (most evidence) is kept, at N times the time "
                   f"(default {DEFAULT_RESTARTS})")
    p.add_argument("--seed", type=v.seed, default=0, help="random seed (default 0; every input of a batch)")
    p.add_argument("--camera", metavar="NPZ", default=None,
                   help="calibration: K, R, t (one or per frame), e.g. a sequence's truth.npz, or "
                   "'truth' for the input sequence folder's own truth.npz; enables the hip filter, "
                   "the global motion and ERR-II (default: uncalibrated, even for a sequence folder; "
                   "a batch: every input)")
    p.add_argument("--fps", type=v.fps, default=None, help="frame rate (default: the video's, or 30)")
    p.add_argument("--focal", type=v.positive_float, default=None, metavar="PX",
                   help="without --camera: the focal length (pixels) of the camera fitted to put the "
                   "estimate on the person, and for the elevation a video's people measure "
                   "(default: assumed, a phone's 26 mm-equivalent lens)")
    p.add_argument("--subtractor", choices=("mog2", "knn"), default="mog2",
                   help="background subtraction for a video with --camera (default mog2; "
                   "without --camera a video's people are found as by `dualgait people`)")
    p.add_argument("--static-camera", action="store_true",
                   help="a folder of masks comes from a camera that does not move: without --camera "
                   "the walker's image motion then guides the view (videos and sequences rendered "
                   "with a static camera: always)")
    p.add_argument("--elevation", type=v.float_in(-85, 85), default=None, metavar="DEG",
                   help="how far the camera looks down (deg), without --camera: the image motion's "
                        "view prior allows for it, and a model trained for another elevation is "
                        "pointed out (render training --elevation makes one for this camera); "
                        "default for one video without --camera: as its people measure it (see "
                        "`dualgait people`), else level")
    p.add_argument("--init", type=v.angle, nargs=2, default=None, metavar=("PHASE_DEG", "VIEW_DEG"),
                   help="a rough initial pose phase and view; default: search")
    add_ray_argument(p, "a batch: one Ray task per input; --out must be a folder every node sees")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    add_people_arguments(p)
    p.set_defaults(run=run_track)


def add_people_arguments(p: argparse.ArgumentParser) -> None:
    """--person, --all-people, --roi: whom of a video's people to track (see `dualgait people`)."""
    from dualgait.cli import args as v

    g = p.add_argument_group("people in a video", "a video's people are found and followed as by "
                             "`dualgait people`; by default the person with the most usable frames "
                             "is tracked")
    who = g.add_mutually_exclusive_group()
    who.add_argument("--person", type=int, default=None, metavar="ID",
                     help="track this person (an id of `dualgait people`)")
    who.add_argument("--all-people", action="store_true",
                     help="track everyone: one result folder person_ID per person under --out, with "
                     "people.json beside them")
    who.add_argument("--roi", type=float, nargs=4, default=None, metavar=("X", "Y", "W", "H"),
                     help="track the person inside this region (pixels): at --roi-frame, or in the "
                     "first usable frame in which someone is")
    g.add_argument("--roi-frame", type=v.int_in(0, 10**9), default=None, metavar="N",
                   help="with --roi: the video frame (from 0) the region is drawn on")


def run_people_track(args: argparse.Namespace, model, settings) -> int:
    """``track`` on a video: find its people, track the chosen ones with ``model`` and the
    tracker ``settings``, one result folder each. Without ``--elevation`` the camera's elevation
    is the one the people measure, where they do."""
    from dataclasses import replace

    from dualgait.render.errors import DualgaitInputError
    from dualgait.render.io import atomic_write_text
    from dualgait.track.people import find_people, select_people
    from dualgait.track.placement import place_results

    out = Path(args.out)
    roi = tuple(args.roi) if args.roi else None
    if roi is not None and not (roi[2] > 0 and roi[3] > 0 and all(map(math.isfinite, roi))):
        raise DualgaitInputError(None, "--roi needs finite X Y and a positive W H")
    if args.roi_frame is not None and roi is None:
        raise DualgaitInputError(None, "--roi-frame goes with --roi")
    people = find_people(args.input[0], fps=args.fps, progress=not args.quiet, focal=args.focal)
    chosen = select_people(people, args.person, roi, args.all_people, args.roi_frame)
    elevation, measured = args.elevation, people.camera_elevation
    if elevation is None and measured is not None:
        elevation = round(measured.elevation_deg, 1)
        print(f"camera elevation {elevation:g} deg (+-{measured.spread_deg:.0f}), as the people in the "
              "scene measure it; --elevation DEG sets it")
    if elevation is not None and (note := elevation_note(args.model, model.elevation_deg, elevation)):
        print(note, file=sys.stderr)
    settings = replace(settings, elevation=elevation)
    if args.person is None and roi is None and not args.all_people:
        print(f"tracking person {chosen[0].id} of {len(people.people)} (the most usable frames; "
              "see `dualgait people`, choose with --person ID)")
    if args.all_people:
        import json
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "people.json", json.dumps(people.to_json(), indent=1) + "\n")
    tracked = []
    for person in chosen:
        obs = people.observation(person.id)
        if obs.valid.sum() < 2:
            print(f"person {person.id}: fewer than 2 usable frames, not tracked")
            continue
        tracker = settings.tracker(model, not args.quiet)
        t0 = time.perf_counter()
        result = tracker.track(obs)
        secs = time.perf_counter() - t0
        record = person.record(people.fps)
        result.meta.update({"model": str(Path(args.model).resolve()), "seed": args.seed, "camera": None,
                            "seconds": round(secs, 3), "video": str(Path(args.input[0]).resolve()),
                            "person": person.id, "first_frame": record["first_frame"],
                            "image_motion": record["image_motion"]})
        tracked.append((person, obs, result, record, secs))
    prior = (args.elevation, 0.0) if args.elevation is not None else \
        None if measured is None else (measured.elevation_deg, measured.jackknife_deg)
    place_results([r for _, _, r, _, _ in tracked], args.focal, prior)  # one camera, one ground
    for person, obs, result, record, secs in tracked:
        where = out / f"person_{person.id}" if args.all_people else out
        result.save(where)
        reasons: dict[str, int] = {}
        for why in obs.flags.values():
            reasons[why] = reasons.get(why, 0) + 1
        bridged = ", ".join(f"{n} {why}" for why, n in sorted(reasons.items(), key=lambda kv: -kv[1]))
        bridged = f"; bridged: {bridged}" if bridged else ""
        print(f"{where}: person {person.id}, video frames {record['first_frame']}-{record['last_frame']} "
              f"({int(result.valid.sum())} of {result.n_frames} used{bridged}) in {secs:.1f} s")
    if tracked:
        from dualgait.report import write_track_report

        print(f"{write_track_report(out, [r for _, _, r, _, _ in tracked])}: the estimate over the footage")
    return 0


ELEVATION_TOLERANCE_DEG = 15.0
"""A model trained this far from the camera's elevation is pointed out: on the real-footage
composites a 0 deg model tracked 20 deg cameras as well as a 20 deg model, and 40 deg ones
worse than a 40 deg model (``bench/real_footage.py``)."""


def elevation_note(model: str, trained_deg: float | None, camera_deg: float) -> str | None:
    """One line when ``model``, trained at ``trained_deg``, is not made for a camera looking down
    ``camera_deg``; None when it is."""
    if trained_deg is None:
        return (f"note: {model} does not record the elevation it was trained at (saved before models "
                f"did); for a camera looking down {camera_deg:g} deg, render training --elevation "
                f"{camera_deg:g}")
    if abs(trained_deg - camera_deg) <= ELEVATION_TOLERANCE_DEG:
        return None
    return (f"note: {model} was trained at {trained_deg:g} deg elevation and the camera looks down "
            f"{camera_deg:g} deg: a model trained for it (render training --elevation {camera_deg:g}) "
            "tracks better")


def settings_of(args: argparse.Namespace):
    from dualgait.batch import TrackSettings

    return TrackSettings(args.algorithm, args.particles, args.seed, args.camera, args.fps,
                         args.subtractor, tuple(args.init) if args.init else None, args.focal,
                         args.static_camera, args.restarts, args.elevation)


def run_track(args: argparse.Namespace) -> int:
    from dualgait.batch import TrackJob, track_input
    from dualgait.render.errors import DualgaitInputError

    if args.ray is not None:
        from dualgait.cluster import import_ray

        import_ray()  # before any work: without Ray, one line naming the extra
    settings = settings_of(args)
    settings.check()
    from dualgait.model.dual import load_model
    from dualgait.track.observe import VIDEO_SUFFIXES

    choose = args.person is not None or args.all_people or args.roi
    source = Path(args.input[0])
    is_video = source.suffix.lower() in VIDEO_SUFFIXES and not source.is_dir()
    people_path = len(args.input) == 1 and is_video and args.camera is None
    if args.elevation is not None and not people_path:  # the people path says it with its own
        if (note := elevation_note(args.model, load_model(args.model).elevation_deg, args.elevation)):
            print(note, file=sys.stderr)
    if len(args.input) > 1:
        if choose:
            raise DualgaitInputError(None, "--person, --all-people and --roi take one video")
        return run_batch(args, settings)
    if not people_path and choose:
        raise DualgaitInputError(source, "--person, --all-people and --roi need a video input "
                                 "and no --camera")
    if people_path:  # a video's people, found and followed
        if args.ray is not None:
            raise DualgaitInputError(source, "--ray tracks a batch of inputs; a video's people are "
                                     "tracked here")
        return run_people_track(args, load_model(args.model), settings)
    if args.ray is not None:
        from dualgait.cluster import ClusterSettings, connected, run_on_cluster

        job = TrackJob(str(Path(args.model).resolve()), str(Path(args.input[0]).resolve()),
                       str(Path(args.out).resolve()), settings)
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        with connected(args.ray):
            ((_, row, _),) = run_on_cluster(track_input, [job], ClusterSettings(),
                                            Path(job.out).parent, lambda j: j.input)
    else:
        row = track_input(TrackJob(args.model, args.input[0], args.out, settings,
                                   progress=not args.quiet))
    for frame, why in row["flags"].items():
        print(f"frame {frame}: {why} (bridged by prediction)")
    secs = row["seconds"]
    print(f"{args.out}: {row['frames']} frames ({row['used']} used) with {args.algorithm} "
          f"in {secs:.1f} s ({row['frames'] / secs:.1f} frames/s); estimated.bvh, result.npz, plots/")
    return 0


def run_batch(args: argparse.Namespace, settings) -> int:
    """Several inputs: one result folder each under --out, a summary; 1 if any input failed."""
    from dualgait.batch import batch_jobs, local_jobs, report_rows, track_batch

    jobs = batch_jobs(args.model, args.input, args.out, settings)
    if args.ray is None:
        rows = track_batch(jobs, args.out, local_jobs, progress=not args.quiet)
    else:
        from dualgait.batch import track_or_report
        from dualgait.cluster import ClusterSettings, connected, run_on_cluster

        Path(args.out).mkdir(parents=True, exist_ok=True)
        with connected(args.ray):
            rows = track_batch(jobs, args.out, lambda js: run_on_cluster(
                track_or_report, js, ClusterSettings(), Path(args.out), lambda j: j.input),
                progress=not args.quiet)
    return report_rows(rows, args.out, "inputs tracked; summary.csv")
