"""Every writing command on a full disk (a small tmpfs, filled): one line ``dualgait: error:``
naming the path and the full disk, status 2, and nothing partial left: no new file, or only a
resumable folder that its reader refuses as unfinished and a re-run completes; no temporaries.

``motions joints`` and ``motions synth`` are in tests/test_hostile.py; ``lowerbound`` writes
nothing; ``data cmu`` downloads (tests/test_cmu_download.py serves it on loopback)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from dualgait.assets import default_motions
from dualgait.cli import main
from dualgait.render.characters import default_characters

pytestmark = pytest.mark.filterwarnings("error::pytest.PytestUnraisableExceptionWarning")  # a
# finalizer's traceback (an open zip file's, on a full disk) is one more stderr line, in a process
TMPFS_BYTES = 4 << 20
PROGRESS = re.compile(r"^[^:]*: +\d+%\|")  # a progress bar's line (tqdm), not a message
MOTIONS = [str(p) for p in default_motions()[:3]]
CHARACTER = str(default_characters()[0])


@pytest.fixture(scope="module")
def disk(tmp_path_factory) -> Path:
    """A 4 MiB tmpfs, unmounted after the module; skipped where mounting is not allowed."""
    mnt = tmp_path_factory.mktemp("small_disk")
    mount = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={TMPFS_BYTES}", "tmpfs", str(mnt)],
                           capture_output=True, text=True)
    if mount.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mount.stderr.strip() or 'not permitted'}")
    yield mnt
    subprocess.run(["umount", str(mnt)], capture_output=True)


def fill(disk: Path, free: int) -> None:
    """Fill the tmpfs (keeping what is on it, less an earlier filler) but ``free`` bytes."""
    filler = disk / "filler"
    filler.unlink(missing_ok=True)
    with open(filler, "wb") as fh:
        try:
            while True:
                fh.write(bytes(64 << 10))
                fh.flush()
        except OSError:
            pass
    with open(filler, "r+b") as fh:
        fh.truncate(max(0, filler.stat().st_size - free))


def clear(disk: Path) -> None:
    for p in disk.iterdir():
        shutil.rmtree(p) if p.is_dir() else p.unlink()


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """A tiny training set and model, a short sequence, a result of it and a video of it."""
    import cv2
    from dualgait.model.fit import fit_dual_model
    from dualgait.model.kggm import KGGM
    from dualgait.model.vggm import VGGM
    from dualgait.render.dataset import RenderConfig, load_training, render_training
    from dualgait.render.sequence import SequenceCamera, render_sequence
    from dualgait.track.observe import from_folder
    from dualgait.track.tracker import GaitTracker

    root = tmp_path_factory.mktemp("disk_inputs")
    render_training(MOTIONS, [CHARACTER], root / "train", RenderConfig(views=(0.0, 90.0, 180.0, 270.0),
                                                                        n_poses=8), progress=False)
    model = fit_dual_model(load_training(root / "train"), kggm=KGGM(6), vggm=VGGM(8), progress=False)
    model.save(root / "model.npz")
    render_sequence(default_motions()[3], str(default_characters()[1]), root / "seq",
                    SequenceCamera(view_deg=60), fps=6, progress=False)
    obs = from_folder(root / "seq" / "frames", 6)
    GaitTracker(model, algorithm="alg1", n_particles=20, random_state=0,
                progress=False).track(obs).save(root / "result")
    rng = np.random.default_rng(0)  # a static textured scene, a dark figure walking across it
    scene = rng.integers(90, 200, (240, 320, 3), dtype=np.uint8)
    writer = cv2.VideoWriter(str(root / "walk.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10, (320, 240))
    for k in range(40):
        frame = scene.copy()
        frame[60:200, 20 + 6 * k:60 + 6 * k] = 20
        writer.write(frame)
    writer.release()
    return {"train": root / "train", "model": root / "model.npz", "seq": root / "seq",
            "result": root / "result", "video": root / "walk.avi", "motion": Path(MOTIONS[0])}


def _unfinished_training(folder: Path) -> None:
    from dualgait.render.dataset import load_training
    from dualgait.render.errors import DualgaitInputError

    with pytest.raises(DualgaitInputError, match="not a finished training set"):
        load_training(folder)


def _unfinished_sequence(folder: Path) -> None:
    from dualgait.render.errors import DualgaitInputError
    from dualgait.track.observe import load_observation

    assert not (folder / "truth.npz").exists()
    if (folder / "frames").is_dir():
        with pytest.raises(DualgaitInputError, match="unfinished"):
            load_observation(folder)


# name -> (command line from (inputs, disk), bytes left free, what may stay: None = nothing new,
# else the folder a re-run completes and a check that its reader refuses it)
CASES = {
    "render training": (lambda i, d: ["render", "training", "--motions", *MOTIONS, "--characters", CHARACTER,
                                      "--views", "4", "--poses", "8", "--workers", "1",
                                      "--out", str(d / "train")],
                        64 << 10, ("train", _unfinished_training)),
    "render sequence": (lambda i, d: ["render", "sequence", "--motion", MOTIONS[0], "--character", CHARACTER,
                                      "--fps", "10", "--out", str(d / "seq")],
                        32 << 10, ("seq", _unfinished_sequence)),
    "render opengait": (lambda i, d: ["render", "opengait", str(i["train"]), "--out", str(d / "og")],
                        16 << 10, ("og", None)),
    "fit": (lambda i, d: ["fit", str(i["train"]), "--out", str(d / "model.npz"), "--kernels", "6", "8",
                          "--plots", str(d / "plots")], 64 << 10, None),
    "track": (lambda i, d: ["track", str(i["model"]), str(i["seq"]), "--out", str(d / "result"),
                            "--particles", "20", "--algorithm", "alg1", "--quiet"], 48 << 10, None),
    "track batch": (lambda i, d: ["track", str(i["model"]), str(i["seq"]), str(i["seq"]), "--out",
                                  str(d / "batch"), "--particles", "20", "--algorithm", "alg1", "--quiet"],
                    48 << 10, ("batch", None)),
    "evaluate": (lambda i, d: ["evaluate", str(d / "result"), "--truth", str(i["seq"] / "truth.npz"),
                               "--model", str(i["model"])], 8 << 10, ("result", None)),
    "people": (lambda i, d: ["people", str(i["video"]), "--out", str(d / "people"), "--quiet"],
               2 << 10, ("people", None)),
    "demo": (lambda i, d: ["demo", "--quick", "--out", str(d / "demo")], 16 << 10, ("demo", None)),
    "addon build": (lambda i, d: ["addon", "build", "--out", str(d / "dualgait.zip")], 8 << 10, None),
    "motions synth": (lambda i, d: ["motions", "synth", "--out", str(d / "synth"), "--count", "6"],
                      16 << 10, ("synth", None)),
    "motions joints": (lambda i, d: ["motions", "joints", MOTIONS[0], "--out", str(d / "joints.npz")],
                       4 << 10, None),
}


@pytest.mark.parametrize("name", list(CASES))
def test_full_disk(name, disk, inputs, capsys, request):
    argv, free, stays = CASES[name]
    if name == "addon build":
        request.getfixturevalue("bpy")  # skipped without Blender, but not in CI
    clear(disk)
    if name == "evaluate":  # writes into the result folder it reads
        shutil.copytree(inputs["result"], disk / "result")
    fill(disk, free)
    before = _snapshot(disk)
    code = main(argv(inputs, disk))
    err = capsys.readouterr().err
    lines = [line for line in re.split(r"[\r\n]+", err) if line.strip() and not PROGRESS.search(line)]
    assert code == 2 and len(lines) == 1, err
    assert lines[0].startswith("dualgait: error: ") and "Traceback" not in err, err
    assert str(disk) in lines[0] and "No space left" in lines[0], lines[0]
    after = _snapshot(disk)
    assert not [p for p in after if ".dualgait-tmp" in p]
    new = [p for p in after if p not in before]
    if stays is None:
        assert new == [], new
    else:
        assert all(p.split("/")[0] == stays[0] for p in new), new
        if stays[1] is not None and (disk / stays[0]).exists():
            stays[1](disk / stays[0])


def _snapshot(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.name != "filler")


def test_a_rerun_with_space_completes_the_training_set(disk, inputs, capsys):
    """What a full disk left of ``render training`` is finished by the same command with room."""
    from dualgait.render.dataset import load_training

    argv = CASES["render training"][0](inputs, disk)
    clear(disk)
    fill(disk, 64 << 10)
    assert main(argv) == 2
    capsys.readouterr()
    (disk / "filler").unlink()
    assert main(argv) == 0
    got = load_training(disk / "train")
    assert got.masks.shape[:4] == (3, 1, 4, 8)
    manifest = json.loads((disk / "train" / "manifest.json").read_text())
    assert set(manifest["shards"]) == {p.name for p in (disk / "train" / "shards").iterdir()}
    assert np.isfinite(got.hip2d).all()


def test_a_video_cut_short_by_a_full_disk_is_refused(disk):
    """OpenCV's writer reports no failed write: the video is checked for every frame on close."""
    from dualgait.render.errors import DualgaitInputError
    from dualgait.render.footage import VideoWriter

    clear(disk)
    fill(disk, 32 << 10)
    writer = VideoWriter(disk / "video.mp4", 10, 320, 240)
    rng = np.random.default_rng(0)
    for _ in range(30):  # noise: about 30 kB a frame
        writer.write(rng.integers(0, 256, (240, 320, 3), dtype=np.uint8))
    with pytest.raises(DualgaitInputError, match="video.mp4: cannot write: the video holds"):
        writer.close()
    assert _snapshot(disk) == []
