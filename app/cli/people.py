"""``dualgait people``: everyone who walks through a static-camera video, each under one identity."""

from __future__ import annotations

import argparse
import math
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    from dualgait.cli import args as v

    p = sub.add_parser("people", help="find and follow the people of a static-camera video",
                       description="Find the people walking through a static-camera video, follow each "
                       "under one identity through crossings and occlusions, and write people.json (per "
                       "person: id, first/last frame, per-frame box, flags and image motion, usable "
                       "frames, pixel height; and the camera's elevation as the people measure it) and "
                       "people.png (a contact sheet with the ids) into --out. "
                       "Pick one for `dualgait track --person ID`.")
    p.add_argument("video", metavar="VIDEO")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--fps", type=float, default=None, help="frame rate (default: the video's, or 30)")
    p.add_argument("--min-seconds", type=float, default=1.0,
                   help="list only people followed this long (default 1 s)")
    p.add_argument("--focal", type=v.positive_float, default=None, metavar="PX",
                   help="the camera's focal length in pixels, for the elevation the people measure "
                   "(default: assumed from the image size)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run_people)


def describe(people) -> list[str]:
    """One line per person, as printed by ``dualgait people``."""
    lines = []
    for q in people.people:
        motion = q.image_motion(people.fps)
        lines.append(f"person {q.id}: frames {q.frames[0]}-{q.frames[-1]} ({int(q.usable.sum())} usable), "
                     f"{q.pixel_height:.0f} px tall, walking {motion['direction']}")
    e = people.camera_elevation
    if e is not None:
        lines.append(f"camera elevation {e.elevation_deg:.1f} deg (+-{e.spread_deg:.1f}; the horizon at row "
                     f"{e.horizon_row:.0f}, the camera {e.camera_height:.1f} statures up), as the people "
                     "measure it: `track` uses it without --elevation; `render training --elevation` "
                     "trains a model for it")
    elif people.people:
        lines.append("camera elevation: the people do not measure it (too few, or their feet on too few "
                     "rows); `track` takes the camera for level without --elevation")
    return lines


def run_people(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from dualgait.render.errors import DualgaitInputError
    from dualgait.track.people import PeopleSettings, find_people

    if args.fps is not None and not (math.isfinite(args.fps) and args.fps > 0):
        raise DualgaitInputError(None, "--fps must be a positive number")
    if not (math.isfinite(args.min_seconds) and args.min_seconds > 0):
        raise DualgaitInputError(None, "--min-seconds must be a positive number")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise DualgaitInputError(out, "--out exists and is not a folder")
    people = find_people(args.video, replace(PeopleSettings(), min_seconds=args.min_seconds),
                         fps=args.fps, progress=not args.quiet, focal=args.focal)
    people.save(out)
    for line in describe(people):
        print(line)
    if not people.people:
        print(f"{args.video}: no person found (nobody walks through the video for "
              f"{args.min_seconds:g} s or more)")
    print(f"{out}: people.json, people.png ({len(people.people)} people, {people.n_frames} frames)")
    return 0
