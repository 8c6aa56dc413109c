"""OpenGait input: .pkl read without running code, trees listed, pre-cropped silhouettes, sequence folders."""

from __future__ import annotations

import pathlib
import pickle

import cv2
import numpy as np
import pytest
from dualgait.cli import main
from dualgait.render.errors import DualgaitInputError
from dualgait.render.opengait import export_sequence
from dualgait.render.silhouette import opengait_silhouette
from dualgait.track.observe import check_silhouette, from_folder, load_observation, sequence_input
from dualgait.track.opengait import opengait_sequences, read_pkl
from dualgait.track.result import load_result
from dualgait.track.tracker import GaitTracker


class _Touch:
    """Unpickling this creates a file (what a hostile .pkl could do with any callable)."""

    def __init__(self, target):
        self.target = pathlib.Path(target)

    def __reduce__(self):
        return (pathlib.Path.touch, (self.target,))


def _walker(h=240, w=200, top=20):
    """A crude upright walker (head, torso, two legs apart) in an image, feet above the bottom."""
    m = np.zeros((h, w), bool)
    cx = w // 2
    cv2.circle(m.view(np.uint8), (cx, top + 12), 12, 1, -1)
    m[top + 24:top + 110, cx - 14:cx + 14] = True
    for dx in (-22, 8):
        m[top + 110:top + 200, cx + dx:cx + dx + 14] = True
    return m


@pytest.mark.parametrize("protocol", [2, 4, 5])
def test_pkl_arrays_read_at_every_protocol(tmp_path, protocol):
    arr = (np.random.default_rng(0).random((5, 64, 44)) * 255).astype(np.uint8)
    path = tmp_path / "seq.pkl"
    path.write_bytes(pickle.dumps(arr, protocol=protocol))
    out = read_pkl(path)
    assert out.dtype == np.uint8 and np.array_equal(out, arr)


def test_hostile_pkl_is_refused_without_running(tmp_path, capsys):
    target = tmp_path / "pwned"
    path = tmp_path / "000.pkl"
    path.write_bytes(pickle.dumps(_Touch(target)))
    pickle.loads(path.read_bytes())  # the plain unpickler runs it: the test can fail
    assert target.exists()
    target.unlink()
    with pytest.raises(DualgaitInputError, match="refused global pathlib"):
        read_pkl(path)
    assert not target.exists()
    # through the command, before any model is read: one line, status 2, nothing written
    assert main(["track", str(tmp_path / "no_model.npz"), str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "000.pkl" in err[0] and "refused" in err[0]
    assert not target.exists() and not (tmp_path / "o").exists()


@pytest.mark.parametrize("payload, why", [
    ({"a": 1}, "refused global|holds a dict"),
    (np.array([[[object()]]], dtype=object), "refused global|dtype object"),
    (np.zeros((4, 64)), "not \\(frames, H, W\\)"),
    ("text", "holds a str"),
])
def test_non_silhouette_pickles_are_refused(tmp_path, payload, why):
    path = tmp_path / "x.pkl"
    path.write_bytes(pickle.dumps(payload, protocol=4))
    with pytest.raises(DualgaitInputError, match=why):
        read_pkl(path)
    (tmp_path / "bad.pkl").write_bytes(b"not a pickle")
    with pytest.raises(DualgaitInputError, match="bad.pkl"):
        read_pkl(tmp_path / "bad.pkl")


def _tree(root, n_views=3):
    arr = np.stack([opengait_silhouette(_walker())] * 6)
    for subject in ("001", "002"):
        for kind in ("nm-01", "bg-01"):
            for v in range(n_views):
                view = f"{v * 18:03d}"
                (root / subject / kind / view).mkdir(parents=True)
                (root / subject / kind / view / f"{view}.pkl").write_bytes(pickle.dumps(arr, protocol=4))
    return arr


def test_opengait_tree_is_listed_and_one_sequence_loads(tmp_path):
    arr = _tree(tmp_path)
    seqs = opengait_sequences(tmp_path)
    assert len(seqs) == 12
    assert [(s.subject, s.kind, s.view) for s in seqs[:3]] == [("001", "bg-01", "000"),
                                                               ("001", "bg-01", "018"),
                                                               ("001", "bg-01", "036")]
    assert seqs[1].view_deg == 18.0
    assert len(opengait_sequences(tmp_path / "002" / "nm-01")) == 3
    assert opengait_sequences(tmp_path / "002" / "nm-01")[0].subject == "002"
    for given in (tmp_path / "001" / "nm-01" / "018", tmp_path / "001" / "nm-01" / "018" / "018.pkl"):
        obs = load_observation(given)
        assert obs.precropped and obs.fps == 25.0 and obs.masks.shape == arr.shape
        assert np.array_equal(obs.masks, arr >= 128) and not obs.flags
    assert load_observation(tmp_path / "001" / "nm-01" / "018", fps=30).fps == 30
    with pytest.raises(DualgaitInputError, match="OpenGait tree of 12 sequences"):
        load_observation(tmp_path)


def test_precropped_silhouettes_are_not_cut_off(tmp_path):
    walker = _walker()
    crop = opengait_silhouette(walker) >= 128
    assert crop[0].any() and crop[-1].any()  # spans the image height
    assert check_silhouette(walker) is None
    assert check_silhouette(crop) == "silhouette cut off at the top or bottom of the image"
    assert check_silhouette(crop, precropped=True) is None
    assert check_silhouette(np.zeros((64, 64), bool), precropped=True).startswith("no person")
    for i in range(4):  # a folder of 64x64 crops is recognized as pre-cropped
        cv2.imwrite(str(tmp_path / f"{i:03d}.png"), crop.astype(np.uint8) * 255)
    obs = from_folder(tmp_path)
    assert obs.precropped and not obs.flags
    real = tmp_path / "real"  # a real image whose walker is cut in one frame is not pre-cropped
    real.mkdir()
    cut = np.pad(walker[30:], ((0, 30), (0, 0)))  # head above the image, feet still off the bottom
    for i, m in enumerate([walker, walker, cut, walker]):
        cv2.imwrite(str(real / f"{i:03d}.png"), m.astype(np.uint8) * 255)
    obs = from_folder(real)
    assert not obs.precropped and obs.flags == {2: "silhouette cut off at the top or bottom of the image"}


def test_casiab_pkl_tracks_uncalibrated(shared_data, tracking_model):
    path = shared_data / "real" / "casiab" / "001" / "nm-01" / "090" / "090.pkl"
    obs = load_observation(path)
    assert obs.precropped and obs.masks.shape[1:] == (64, 64)
    assert len(obs.flags) <= 0.1 * len(obs.masks)
    result = GaitTracker(tracking_model[0], algorithm="alg1", n_particles=60, random_state=0).track(obs)
    assert result.n_frames == len(obs.masks) and result.valid.mean() >= 0.9
    assert np.isfinite(result.view_deg).all() and np.isfinite(result.joints).all()


def test_sequence_folder_is_input_and_its_truth_only_when_asked(tracking_sequence, tracking_model,
                                                                tmp_path, capsys):
    assert sequence_input(tracking_sequence) == tracking_sequence / "frames"
    obs = load_observation(tracking_sequence)
    assert np.array_equal(obs.masks, from_folder(tracking_sequence / "frames").masks)
    assert not obs.precropped
    # the OpenGait export of the sequence tracks too (pre-cropped, so uncalibrated)
    export_sequence(tracking_sequence, tmp_path / "og")
    (pkl,) = [s.path for s in opengait_sequences(tmp_path / "og")]
    exported = load_observation(pkl)
    assert exported.precropped and len(exported.flags) <= 0.1 * len(exported.masks)
    model = str(tracking_model[1])
    args = ["--particles", "20", "--algorithm", "alg1", "--quiet"]
    assert main(["track", model, str(pkl), "--out", str(tmp_path / "p")] + args) == 0
    from_pkl = load_result(tmp_path / "p")
    assert from_pkl.valid.mean() >= 0.9 and from_pkl.fps == 25.0 and not from_pkl.calibrated
    assert main(["track", model, str(tracking_sequence), "--out", str(tmp_path / "a")] + args) == 0
    assert main(["track", model, str(tracking_sequence), "--out", str(tmp_path / "b"),
                 "--camera", "truth"] + args) == 0
    assert not load_result(tmp_path / "a").calibrated
    assert load_result(tmp_path / "b").calibrated
    capsys.readouterr()
    for argv, needle in [([str(tmp_path / "og"), "--camera", "truth"], "needs a `render sequence`"),
                         ([str(pkl), "--camera", str(tracking_sequence / "truth.npz")], "pre-cropped")]:
        assert main(["track", model, *argv, "--out", str(tmp_path / "c")] + args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0]
    assert not (tmp_path / "c").exists()
