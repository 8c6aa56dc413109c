"""Copy the CC0 characters into assets/characters and write their checksums.

    python tools/copy_characters.py ../shared/data/characters

The characters were exported from MakeHuman's CC0 data with the PyPI package
``anny`` (see assets/characters/SOURCES.md); for each id it copies the numpy
rig (``_rig.npz``), the rigged glTF (``.glb``) and the readable skeleton, and
writes ``SHA256SUMS``, so ``sha256sum -c`` checks the copy.
"""

from __future__ import annotations

import hashlib
import shutil
import sys
from pathlib import Path

IDS = ("male_average", "female_average", "male_tall_thin", "male_short_heavy",
       "female_tall_thin", "female_short_heavy")
SUFFIXES = ("_rig.npz", ".glb", "_skeleton.json")
OUT = Path(__file__).resolve().parents[1] / "assets" / "characters"


def main(argv: list[str]) -> int:
    if len(argv) != 1 or not Path(argv[0]).is_dir():
        print(__doc__, file=sys.stderr)
        return 2
    src = Path(argv[0])
    OUT.mkdir(parents=True, exist_ok=True)
    sums = []
    for cid in IDS:
        for suffix in SUFFIXES:
            name = cid + suffix
            shutil.copyfile(src / name, OUT / name)
            sums.append(f"{hashlib.sha256((OUT / name).read_bytes()).hexdigest()}  {name}")
    for extra in ("LICENSE-CC0-1.0.md", "SOURCES.md"):
        shutil.copyfile(src / extra, OUT / extra)
    (OUT / "SHA256SUMS").write_text("\n".join(sums) + "\n")
    print(f"copied {len(IDS)} characters to {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
