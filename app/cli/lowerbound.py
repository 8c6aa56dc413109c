"""``dualgait lowerbound``: the lower error bound of KGGM for a new person's walk (Table I)."""

from __future__ import annotations

import argparse
import json
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    q = sub.add_parser("lowerbound", help="the lower error bound of KGGM for a new person's walk",
                       description="Search the kinematic gait manifold and the pose circle for the "
                       "gait whose kinematics, on the subject's own skeleton, fit the motion best "
                       "(Table I of the paper).")
    q.add_argument("model", metavar="MODEL")
    q.add_argument("--motion", required=True, metavar="BVH")
    q.add_argument("--json", action="store_true")
    q.set_defaults(run=run_lowerbound)


def run_lowerbound(args: argparse.Namespace) -> int:
    from dualgait.model.dual import load_model
    from dualgait.model.lowerbound import format_table, lower_bound

    result = lower_bound(load_model(args.model), args.motion)
    if args.json:
        json.dump(result, sys.stdout, indent=1)
        print()
    else:
        print(format_table(result))
    return 0
