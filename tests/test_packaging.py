"""The installed distribution is one import name, ``dualgait``, that a user's own modules cannot shadow."""

from __future__ import annotations

import csv
import io
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
USERS_OWN = {
    "model.py": "raise ImportError('the user model.py was imported')\n",
    "track.py": "raise ImportError('the user track.py was imported')\n",
    "render.py": "raise ImportError('the user render.py was imported')\n",
}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    run = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(REPO)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    (path,) = out.glob("dualgait-*.whl")
    return path


def test_the_wheel_installs_one_top_level_name(wheel):
    with zipfile.ZipFile(wheel) as z:
        record = next(n for n in z.namelist() if n.endswith(".dist-info/RECORD"))
        rows = list(csv.reader(io.StringIO(z.read(record).decode())))
    tops = {row[0].split("/")[0] for row in rows if row and row[0]}
    tops = {t.removesuffix(".py") for t in tops if not t.endswith(".dist-info")}
    assert tops == {"dualgait"}, tops
    names = {row[0] for row in rows}
    for needed in (
        "dualgait/render/motion/gait_prior.json",
        "dualgait/assets/motions/gaits.json",
        "dualgait/blender_addon/blender_manifest.toml",
        "dualgait/cli/__init__.py",
    ):
        assert needed in names, needed


def test_a_fresh_install_tracks_beside_a_users_own_modules(
    wheel, tmp_path, tracking_model, tracking_sequence
):
    """A fresh virtual environment with only the wheel (its dependencies seen through a .pth
    file onto this environment), run from a folder holding model.py, track.py, render.py, assets/."""
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    python = env_dir / "bin" / "python"
    purelib = Path(
        subprocess.run(
            [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    )
    with zipfile.ZipFile(wheel) as z:
        z.extractall(purelib)  # a wheel is a zip of site-packages (no scripts of its own but the entry point)
    # the dependencies (numpy, scipy, OpenCV ...) from this environment, after the fresh one
    (purelib / "zz_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    user = tmp_path / "project"
    (user / "assets").mkdir(parents=True)
    for name, text in USERS_OWN.items():
        (user / name).write_text(text)
    (user / "assets" / "__init__.py").write_text("raise ImportError('the user assets/ was imported')\n")
    code = (
        "import sys, dualgait, numpy as np\n"
        "from dualgait.track.observe import from_folder\n"
        "assert dualgait.__file__.startswith(sys.argv[3]), dualgait.__file__\n"
        "masks = from_folder(sys.argv[2]).masks[:12]\n"
        "r = dualgait.track(sys.argv[1], masks, algorithm='alg1', seed=0, n_particles=30)\n"
        "assert r.n_frames == 12 and np.isfinite(r.joints).all()\n"
        "print('tracked', r.n_frames)\n"
    )
    run = subprocess.run(
        [python, "-c", code, str(tracking_model[1]), str(tracking_sequence / "frames"), str(purelib)],
        cwd=user,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0 and "tracked 12" in run.stdout, run.stdout + run.stderr
    cli = subprocess.run(
        [python, "-m", "dualgait", "--help"], cwd=user, capture_output=True, text=True, timeout=120
    )
    assert cli.returncode == 0 and "usage: dualgait" in cli.stdout, cli.stdout + cli.stderr
