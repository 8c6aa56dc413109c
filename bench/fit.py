"""Benchmark: fit the dual model on the paper-size training set, time and peak memory.

    python bench/fit.py [DATASET]

Without DATASET it first renders the paper-size set (20 default gaits x the
first 5 characters x 12 views x 30 poses, raster backend) into a temporary
folder. The fit (KGGM, appearances, VGGM, manifolds) is timed alone; peak
memory is this process's largest resident set (loading included).
"""

from __future__ import annotations

import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dualgait.assets import default_motions  # noqa: E402
from dualgait.model.fit import fit_dual_model  # noqa: E402
from dualgait.render.characters import default_characters  # noqa: E402
from dualgait.render.dataset import load_training, render_training  # noqa: E402


def main(argv: list[str]) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        root = argv[0] if argv else tmp
        if not argv:
            render_training(default_motions()[:20], default_characters()[:5], tmp, workers=2,
                            progress=False)
        data = load_training(root)
        c = data.manifest["counts"]
        t0 = time.perf_counter()
        model = fit_dual_model(data, progress=False)
        secs = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"training set: {c['gaits']} gaits x {c['shapes']} shapes x {c['views']} views x "
          f"{c['poses']} poses = {c['silhouettes']} silhouettes")
    print(f"fit: {secs:.1f} s (target 60 s: {secs / 60:.2f} of it); peak memory {peak:.0f} MB "
          f"(target 4096 MB: {peak / 4096:.2f} of it)")
    print(f"VGGM core {model.vggm.core_.shape}, KGGM core {model.kggm.core_.shape}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
