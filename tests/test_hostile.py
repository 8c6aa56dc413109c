"""Hostile input through the commands and readers: one line ``dualgait: error: ...`` naming the file
(or the flag), exit status 2, nothing left behind. The damaged files come from bench/fuzz.py's
generators (which runs them all, before and after, with time and memory limits)."""

from __future__ import annotations

import errno
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from dualgait.assets import default_motions
from dualgait.cli import failure_line, main
from dualgait.render.characters import default_characters, load_character
from dualgait.render.errors import DualgaitInputError
from dualgait.render.io import atomic_path, atomic_savez, load_npz
from dualgait.render.motion.bvh import read_bvh

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("dualgait_fuzz", REPO / "bench" / "fuzz.py")
fuzz = importlib.util.module_from_spec(_spec)
sys.modules["dualgait_fuzz"] = fuzz
_spec.loader.exec_module(fuzz)

BVH = fuzz.bvh_variants(long=False)
GLB = default_characters()[0].with_name(default_characters()[0].name.replace("_rig.npz", ".glb"))


def one_error_line(capsys, needle: str) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("dualgait: error: ") and "\n" not in err, err
    assert needle in err and "Traceback" not in err, err
    return err


def snapshot(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.mark.parametrize("name, data, valid", BVH, ids=[v[0] for v in BVH])
def test_damaged_bvh_through_inspect_and_joints(name, data, valid, tmp_path, capsys):
    f = tmp_path / f"{name}.bvh"
    f.write_bytes(data)
    out = tmp_path / "out"
    out.mkdir()
    code = main(["motions", "inspect", str(f)])
    if valid and name != "deep5000":  # readable: the same frames as the plain file
        assert code == 0
        assert read_bvh(f).n_frames == 40
        return
    if code == 2:
        one_error_line(capsys, f.name)
    else:
        assert valid and code == 0
    if name == "deep5000":  # read again by test_deep_hierarchy_is_read_iteratively
        return
    assert main(["motions", "joints", str(f), "--out", str(out / "j.npz")]) in ((0,) if valid else (2,))
    if not valid:
        one_error_line(capsys, f.name)
        assert snapshot(out) == []


def test_frame_limit_and_its_flag(tmp_path, capsys, monkeypatch):
    text = fuzz.good_bvh_text(40)
    f = tmp_path / "long.bvh"
    f.write_text(text)
    monkeypatch.setenv("DUALGAIT_MAX_FRAMES", "30")
    assert main(["motions", "inspect", str(f)]) == 2
    assert "--max-frames" in one_error_line(capsys, "long.bvh")
    monkeypatch.delenv("DUALGAIT_MAX_FRAMES")
    assert main(["--max-frames", "30", "motions", "inspect", str(f)]) == 2
    one_error_line(capsys, "more than the limit of 30")
    assert main(["--max-frames", "40", "motions", "inspect", str(f)]) == 0
    assert "DUALGAIT_MAX_FRAMES" not in os.environ


def test_deep_hierarchy_is_read_iteratively():
    deep = dict((n, d) for n, d, _ in BVH)["deep5000"]
    m = fuzz_read(deep)
    assert m.skeleton.n_joints == 5001 and m.skeleton.parents[-1] == 4999 and m.n_frames == 2
    from dualgait.render.motion.bvh import format_bvh, parse_bvh

    again = parse_bvh(format_bvh(m))  # written without recursion too
    assert again.skeleton.names == m.skeleton.names and (again.skeleton.parents == m.skeleton.parents).all()


def fuzz_read(data: bytes):
    from dualgait.render.motion.bvh import parse_bvh

    return parse_bvh(data.decode())


def test_bvh_byte_damage_never_escapes(tmp_path, capsys):
    """60 seeded random damages (a byte changed, a hostile token inserted): status 0 or one line."""
    rng = np.random.default_rng(14)
    tokens = ["nan", "inf", "1e308", "-", "{", "}", "JOINT", "\x00", "\ufeff", "9" * 40, "\r", "MOTION"]
    good = fuzz.good_bvh_text(8).encode()
    f = tmp_path / "h.bvh"
    for _ in range(60):
        data = bytearray(good)
        pos = int(rng.integers(len(data)))
        data[pos:pos + 1] = bytes([int(rng.integers(256))])
        at = int(rng.integers(len(data)))
        data[at:at] = tokens[int(rng.integers(len(tokens)))].encode()
        f.write_bytes(bytes(data[:len(data) - int(rng.integers(0, 40))]))
        code = main(["motions", "inspect", str(f)])
        err = capsys.readouterr().err.strip()
        assert code in (0, 2)
        if code == 2:
            assert err.startswith("dualgait: error: ") and "\n" not in err and "h.bvh" in err


def _glb_cases():
    doc, binary = fuzz.glb_parts(GLB)
    raw = GLB.read_bytes()
    jlen = int.from_bytes(raw[12:16], "little")
    cuts = [(f"cut{c}", raw[:c]) for c in (0, 4, 12, 20, 20 + jlen // 2, 28 + jlen, len(raw) - 4)]
    return cuts + [(n, fuzz.make_glb(d, b)) for n, d, b in fuzz.gltf_doc_variants(doc, binary)]


GLB_CASES = _glb_cases()


@pytest.mark.parametrize("name, data", GLB_CASES, ids=[c[0] for c in GLB_CASES])
def test_damaged_glb_is_refused(name, data, tmp_path):
    f = tmp_path / f"{name}.glb"
    f.write_bytes(data)
    with pytest.raises(DualgaitInputError) as err:
        load_character(f)
    line = failure_line(err.value)
    assert f.name in line and "\n" not in line


def test_hostile_gltf_uris_are_refused(tmp_path):
    doc, binary = fuzz.glb_parts(GLB)
    for name, uri in fuzz.hostile_uris(tmp_path):
        folder = tmp_path / name
        folder.mkdir()
        if name == "uri_symlink":
            os.symlink("/dev/zero", folder / "link.bin")
        if name == "uri_fifo":
            os.mkfifo(folder / "fifo.bin")
        doc["buffers"][0]["uri"] = uri
        (folder / "c.gltf").write_text(json.dumps(doc))
        with pytest.raises(DualgaitInputError, match="c.gltf"):
            load_character(folder / "c.gltf")
    (tmp_path / "ok").mkdir()
    (tmp_path / "ok" / "body.bin").write_bytes(binary)
    doc["buffers"][0]["uri"] = "body.bin"
    (tmp_path / "ok" / "c.gltf").write_text(json.dumps(doc))
    assert load_character(tmp_path / "ok" / "c.gltf").vertices.shape == load_character(GLB).vertices.shape


RIG = dict(np.load(default_characters()[0]))
RIG_CASES = fuzz.npz_variants(RIG, fuzz.RIG_KEYS)[::2]


@pytest.mark.parametrize("name, data", RIG_CASES, ids=[c[0] for c in RIG_CASES])
def test_damaged_rig_npz_is_refused(name, data, tmp_path):
    f = tmp_path / f"{name}_rig.npz"
    f.write_bytes(data)
    with pytest.raises(DualgaitInputError) as err:
        load_character(f)
    assert f.name in failure_line(err.value)


@pytest.mark.parametrize("change", ["self_parent", "cycle", "face_oob", "skin_oob", "nan_vertex"])
def test_rig_hierarchy_and_indices(change, tmp_path):
    rig = dict(RIG)
    if change == "self_parent":
        rig["joint_parents"] = rig["joint_parents"].copy()
        rig["joint_parents"][4] = 4
    elif change == "cycle":
        rig["joint_parents"] = rig["joint_parents"].copy()
        rig["joint_parents"][0] = len(rig["joint_parents"]) - 1
    elif change == "face_oob":
        rig["faces"] = rig["faces"].copy()
        rig["faces"][7, 2] = len(rig["vertices_tpose"])
    elif change == "skin_oob":
        rig["skin_joint_indices"] = rig["skin_joint_indices"] + len(rig["joint_names"])
    else:
        rig["vertices_tpose"] = rig["vertices_tpose"].copy()
        rig["vertices_tpose"][9, 0] = np.nan
    f = tmp_path / "x_rig.npz"
    np.savez(f, **rig)
    with pytest.raises(DualgaitInputError, match="x_rig.npz: not a usable character"):
        load_character(f)


def test_load_npz_checks_before_allocating(tmp_path):
    f = tmp_path / "a.npz"
    np.savez_compressed(f, a=np.arange(6.0).reshape(2, 3), s=np.array(["x", "yz"]))
    d = load_npz(f, ("a",), optional=("s", "none"))
    assert d["a"][1, 2] == 5.0 and list(d["s"]) == ["x", "yz"] and "none" not in d
    huge = dict(fuzz.npz_variants({"a": np.zeros(3)}))["huge_a"]
    f.write_bytes(huge)
    with pytest.raises(DualgaitInputError, match="declares"):
        load_npz(f)
    np.savez(f, o=np.array([{"x": 1}], dtype=object))
    with pytest.raises(DualgaitInputError, match="Python objects"):
        load_npz(f)
    with pytest.raises(DualgaitInputError, match="not a dualgait thing .missing array 'b'"):
        np.savez(f, a=np.zeros(2))
        load_npz(f, ("b",), what="a dualgait thing")


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    """A short rendered sequence (truth.npz, frames) and a result folder made from its truth."""
    from dualgait.render.motion.skeletons import CANONICAL_JOINTS
    from dualgait.render.sequence import SequenceCamera, render_sequence
    from dualgait.track.evaluate import load_truth
    from dualgait.track.result import TrackResult, save_result

    out = tmp_path_factory.mktemp("hostile_sequence")
    render_sequence(default_motions()[5], default_characters()[1], out / "seq", SequenceCamera(view_deg=60),
                    fps=4, progress=False)
    truth = load_truth(out / "seq" / "truth.npz")
    sk = read_bvh(default_motions()[0]).skeleton
    n = len(truth.joints)
    z, rot = np.zeros(n), np.broadcast_to(np.eye(3), (n, sk.n_joints, 3, 3)).copy()
    result = TrackResult(4.0, z, z, truth.view_deg, z, np.ones((n, 1)), np.zeros((n, 1)), z, z,
                         np.ones(n, bool), rot, truth.body, truth.hip3d, truth.heading, sk, 0.056,
                         CANONICAL_JOINTS)
    save_result(result, out / "result")
    return out


def test_fabricated_result_evaluates(sequence, capsys):
    assert main(["evaluate", str(sequence / "result"), "--truth", str(sequence / "seq" / "truth.npz"),
                 "--json"]) == 0


@pytest.mark.parametrize("what", ["result", "truth"])
def test_damaged_result_and_truth_through_evaluate(what, sequence, tmp_path, capsys):
    result_dir, truth = sequence / "result", sequence / "seq" / "truth.npz"
    good = dict(np.load(result_dir / "result.npz" if what == "result" else truth))
    cases = fuzz.npz_variants(good, tuple(k for k in good if k != "joints_world") if what == "result"
                              else fuzz.TRUTH_KEYS)
    if what == "result":
        meta = json.loads(str(good["meta"]))
        meta = np.array(json.dumps({**meta, "version": "1"}))
        cases.append(("version_str", fuzz.npz_bytes({**good, "meta": meta})))
    before = snapshot(result_dir)
    for k, (name, data) in enumerate(cases[::3]):
        if what == "result":
            folder = tmp_path / f"r{k}_{name}"
            folder.mkdir()
            (folder / "result.npz").write_bytes(data)
            argv, needle = ["evaluate", str(folder), "--truth", str(truth)], folder.name
        else:
            f = tmp_path / f"t{k}_{name}.npz"
            f.write_bytes(data)
            argv, needle = ["evaluate", str(result_dir), "--truth", str(f)], f.name
        assert main(argv) == 2, name
        one_error_line(capsys, needle)
        if what == "result":
            assert snapshot(folder) == ["result.npz"]
    assert snapshot(result_dir) == before


def test_damaged_cameras_are_refused(sequence, tmp_path):
    from dualgait.track.globalmotion import load_camera

    truth = dict(np.load(sequence / "seq" / "truth.npz"))
    cam = {k: truth[k] for k in ("K", "R", "t", "image_size")}
    n = len(truth["joints"])
    assert len(load_camera(sequence / "seq" / "truth.npz", n).K) == n
    cases = fuzz.npz_variants(cam) + [("R_scaled", fuzz.npz_bytes({**cam, "R": cam["R"] * 3})),
                                      ("focal0", fuzz.npz_bytes({**cam, "K": cam["K"] * 0}))]
    for name, data in cases:
        if name == "drop_image_size":  # optional
            continue
        f = tmp_path / f"c_{name}.npz"
        f.write_bytes(data)
        with pytest.raises(DualgaitInputError, match=f"c_{name}.npz"):
            load_camera(f, n)


SEQ = ["render", "sequence", "--motion", "M", "--character", "C", "--out", "O"]
TRAIN = ["render", "training", "--motions", "M", "--characters", "C", "--out", "O"]
FLAGS = [
    (SEQ + ["--view", "nan"], "--view"),
    (SEQ + ["--orbit", "nan:nan"], "--orbit"),
    (SEQ + ["--orbit", "10"], "--orbit"),
    (SEQ + ["--distance", "0"], "--distance"),
    (TRAIN + ["--angles", "inf"], "--angles"),
    (TRAIN + ["--workers", "0"], "--workers"),
    (["track", "M", "C", "--out", "O", "--seed", "-1"], "--seed"),
    (["track", "M", "C", "--out", "O", "--particles", "5"], "--particles"),
    (["motions", "synth", "--out", "O", "--seed", "4294967296"], "--seed"),
    (["demo", "--out", "O", "--seed", "-2"], "--seed"),
    (["fit", "D", "--out", "O.npz", "--ranks", "1", "0", "1"], "--ranks"),
    (["track", "M"], "required"),
]


@pytest.mark.parametrize("argv, flag", FLAGS, ids=[f"{a[0]}{f}" for a, f in FLAGS])
def test_flags_refused_at_parse_time(argv, flag, capsys, tmp_path):
    argv = [str(tmp_path / a) if a in ("M", "C", "O", "D", "O.npz") else a for a in argv]
    assert main(argv) == 2
    assert "argument" in one_error_line(capsys, flag) or flag == "required"
    assert not list(tmp_path.iterdir())


def test_many_particles_warn_with_time_and_memory(capsys):
    from dualgait.cli.args import particles

    assert particles("300") == 300 and capsys.readouterr().err == ""
    assert particles("1000000") == 1_000_000
    err = capsys.readouterr().err
    assert "min per 300 frames" in err and "GiB" in err


def test_expected_os_errors_are_one_line():
    line = failure_line(OSError(errno.ENOSPC, "No space left on device", "/data/out/x.png"))
    assert line == "/data/out/x.png: No space left on device"
    assert failure_line(OSError(errno.EROFS, "Read-only file system", "/ro")).startswith("/ro:")
    assert failure_line(RuntimeError("bug")) is None and failure_line(OSError(errno.EBADF, "x")) is None


def test_a_failed_write_names_the_target_and_leaves_nothing(tmp_path):
    target = tmp_path / "sub" / "x.npz"
    with pytest.raises(DualgaitInputError, match=r"sub/x.npz: cannot write: No space left"):
        with atomic_path(target) as tmp:
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp))
    assert snapshot(tmp_path) == ["sub"]
    atomic_savez(target, a=np.zeros(3))
    assert snapshot(tmp_path) == ["sub", "sub/x.npz"]


def test_images_are_encoded_then_checked(tmp_path):
    from dualgait.render.io import atomic_imwrite

    with pytest.raises(DualgaitInputError, match="cannot encode"):
        atomic_imwrite(tmp_path / "x.png", np.zeros((0, 0), np.uint8))
    atomic_imwrite(tmp_path / "y.png", np.full((4, 5), 255, np.uint8))
    assert snapshot(tmp_path) == ["y.png"]


def _mjpeg_avi(path: Path, frames: int = 6) -> bytes:
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 6, (64, 48))
    for k in range(frames):
        writer.write(np.full((48, 64, 3), 40 * k, np.uint8))
    writer.release()
    return path.read_bytes()


@pytest.mark.parametrize("name, cut", [("empty.mp4", 0), ("cut_head.avi", 200), ("cut_list.avi", 4000)])
def test_damaged_video_prints_only_our_line(name, cut, tmp_path):
    """FFmpeg prints 'moov atom not found' on its own unless silenced (done when dualgait.cli is
    imported), OpenCV's AVI parser 'Unexpected element' (silenced at the descriptor while a video is
    opened or read); a fresh process shows them, as a user would."""
    f = tmp_path / name
    f.write_bytes(_mjpeg_avi(tmp_path / "good.avi")[:cut] if cut else b"")
    code = ("import sys; from dualgait.cli import main; from dualgait.track.observe import load_observation\n"
            "from dualgait.cli import failure_line\n"
            "try:\n    load_observation(sys.argv[1])\nexcept Exception as e:\n"
            "    print('dualgait: error:', failure_line(e), file=sys.stderr)\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith("OPENCV")}
    run = subprocess.run([sys.executable, "-c", code, str(f)], capture_output=True, text=True, env=env,
                         timeout=60)
    assert run.stderr.strip().splitlines() == [f"dualgait: error: {f}: cannot open video (unknown format "
                                               "or corrupted)"]


def test_full_disk_on_a_small_tmpfs(tmp_path, capsys):
    """The writing commands on a 256 kB tmpfs: one line naming the path, nothing partial left."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    mount = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)],
                           capture_output=True, text=True)
    if mount.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mount.stderr.strip() or 'not permitted'}")
    try:
        (mnt / "filler").write_bytes(bytes(200 * 1024))
        before = snapshot(mnt)
        for argv in (["motions", "joints", str(default_motions()[0]), "--out", str(mnt / "j.npz")],
                     ["motions", "synth", "--out", str(mnt / "gaits"), "--count", "3"]):
            assert main(argv) == 2
            err = capsys.readouterr().err.strip()
            assert err.startswith("dualgait: error: ") and "\n" not in err and str(mnt) in err
            assert "No space left" in err
            leftovers = [p for p in snapshot(mnt) if p not in before and not p.startswith("gaits")]
            assert leftovers == []
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)
