"""Benchmark: leave one gait out on the level-ground CMU walks, Table-I rows for each.

    python bench/lowerbound_loo.py [CMU_DIR]

For each walk with a complete cycle, KGGM is fitted to the first cycles of
the others and the held-out walk's ERR-I is computed for (a) the best
training gait, (b) the manifold optimum (the lower error bound) and (c) the
mean training gait, on the subject's own skeleton.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dualgait.model.lowerbound import leave_one_gait_out  # noqa: E402

LEVEL_WALKS = ["02_01", "02_02", "05_01", "06_01"] + [f"07_{i:02d}" for i in range(1, 13)] + \
    [f"08_{i:02d}" for i in range(1, 12)]


def main(argv: list[str]) -> int:
    root = Path(argv[0]) if argv else Path(__file__).resolve().parents[2] / "shared/data/cmu_walk"
    t0 = time.perf_counter()
    names, a = leave_one_gait_out([root / f"{n}.bvh" for n in LEVEL_WALKS])
    print(f"{'held out':9s} {'(a) best':>9s} {'(b) LEB':>9s} {'(c) mean':>9s}   ERR-I mm")
    for name, row in zip(names, a):
        print(f"{Path(name).stem:9s} {row[0]:9.2f} {row[1]:9.2f} {row[2]:9.2f}")
    print(f"{'mean':9s} {a[:, 0].mean():9.2f} {a[:, 1].mean():9.2f} {a[:, 2].mean():9.2f}")
    print(f"LEB below the best training gait for {np.mean(a[:, 1] < a[:, 0]):.0%} of {len(a)} "
          f"held-out gaits; on average {1 - a[:, 1].mean() / a[:, 0].mean():.1%} lower "
          f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
