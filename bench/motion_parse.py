"""Benchmark: parse every BVH file of a folder (default ../shared/data/cmu_walk, with daz/).

    python bench/motion_parse.py [DIR]

Prints files, frames and seconds for parsing alone, and for the full motion
report (parse, artefacts, forward kinematics, events, cycles), against the
5-second budget that issue 2 sets for parsing.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dualgait.render.motion.bvh import read_bvh  # noqa: E402
from dualgait.render.motion.report import inspect_motion  # noqa: E402

BUDGET_S = 5.0


def main(argv: list[str]) -> int:
    root = Path(argv[0]) if argv else Path(__file__).resolve().parents[2] / "shared/data/cmu_walk"
    files = sorted(root.glob("*.bvh")) + sorted(root.glob("daz/*.bvh"))
    if not files:
        print(f"bench: no BVH files under {root}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    frames = sum(read_bvh(f).n_frames for f in files)
    parse = time.perf_counter() - t0
    t0 = time.perf_counter()
    for f in files:
        inspect_motion(f)
    report = time.perf_counter() - t0
    print(f"files {len(files)}, frames {frames}")
    print(f"parse all:        {parse:6.2f} s  ({parse / BUDGET_S:.2f} of the {BUDGET_S:g} s budget, "
          f"{frames / parse:,.0f} frames/s)")
    print(f"inspect all:      {report:6.2f} s  ({report / parse:.1f}x parsing)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
