"""``dualgait data``: download public motion data."""

from __future__ import annotations

import argparse
import math
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    from dualgait.cli import args as v

    p = sub.add_parser("data", help="download public motion data", description=__doc__)
    dsub = p.add_subparsers(dest="data_command", required=True, metavar="COMMAND")

    q = dsub.add_parser("cmu", help="download CMU motion-capture trials as BVH",
                        description="Download CMU mocap trials (B. Hahne's MotionBuilder-friendly BVH "
                        "conversion) into DIR/TRIAL.bvh, resuming partial downloads and checking each "
                        "file parses before keeping it. Trials already in DIR are skipped. The URL comes "
                        "from --base-url, else $DUALGAIT_CMU_URL, else the una-dinosauria/cmu-mocap "
                        "mirror on GitHub.")
    q.add_argument("trials", nargs="+", metavar="TRIAL", help="SUBJECT_TRIAL, e.g. 35_01")
    q.add_argument("--out", required=True, metavar="DIR", help="output folder")
    q.add_argument("--base-url", default=None, metavar="URL",
                   help="a URL template with {subject} (an int, e.g. {subject:03d}) and {trial} "
                   "(e.g. 35_01), or a base URL that gets /{subject:03d}/{trial}.bvh appended")
    q.add_argument("--timeout", type=v.float_in(0, 3600, lo_open=True), default=30.0,
                   help="seconds to wait for a connection or data (default 30)")
    q.add_argument("--no-progress", action="store_true",
                   help="no progress bar (the default shows one on a terminal)")
    q.set_defaults(run=run_cmu)


def run_cmu(args: argparse.Namespace) -> int:
    from dualgait.render.errors import DualgaitInputError
    from dualgait.render.motion.download import ALREADY_THERE, DOWNLOADED, FAILED, download_cmu

    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise DualgaitInputError(None, "--timeout must be > 0")
    results = download_cmu(args.trials, args.out, args.base_url, args.timeout,
                           progress=False if args.no_progress else None)
    for r in results:
        if r.status == FAILED:
            print(f"dualgait: error: {r.trial}: {r.why}", file=sys.stderr)
    counts = {s: sum(r.status == s for r in results) for s in (DOWNLOADED, ALREADY_THERE, FAILED)}
    print(f"{args.out}: " + ", ".join(f"{n} {s}" for s, n in counts.items()))
    return 2 if counts[FAILED] else 0
