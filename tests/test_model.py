"""KGGM, VGGM, the manifolds, the gait map and the model file."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from dualgait.assets import default_motions
from dualgait.model.dual import DualGaitModel, load_model
from dualgait.model.fit import fit_dual_model
from dualgait.model.kernels import rbf_pose_kernel
from dualgait.model.manifold import (
    _held_karp,
    _ilp_tour,
    _tour_length,
    closed_spline_manifold,
    shortest_gait_tour,
)
from dualgait.model.tensor import hosvd
from dualgait.render.characters import default_characters
from dualgait.render.dataset import RenderConfig, first_cycle, load_training, render_shard, render_training
from dualgait.render.errors import DualgaitInputError

VIEWS = tuple(float(v) for v in range(0, 360, 30))


@pytest.fixture(scope="module")
def training(tmp_path_factory):
    out = tmp_path_factory.mktemp("train")
    render_training([str(p) for p in default_motions()[:6]], [str(p) for p in default_characters()[:2]],
                    out, RenderConfig(views=VIEWS, n_poses=30), workers=2, progress=False)
    return load_training(out)


@pytest.fixture(scope="module")
def model(training) -> DualGaitModel:
    return fit_dual_model(training, progress=False)


def test_rbf_kernel_and_hosvd_reconstruct():
    psi = rbf_pose_kernel(np.linspace(0, 2 * np.pi, 30, endpoint=False), 10)
    assert psi.shape == (30, 10) and np.allclose(psi[::3].diagonal(), 1.0)  # centres every 3 poses
    sums = psi.sum(axis=1)
    assert sums.max() / sums.min() < 1.05  # the circle is evenly covered
    t = np.random.default_rng(0).normal(size=(4, 5, 6))
    np.testing.assert_allclose(hosvd(t).reconstruct(), t, atol=1e-10)


def test_kggm_reconstructs_training_gaits_within_5mm(training, model):
    kin = training.kinematics
    z = model.space.encode(kin["rotations"].astype(float))
    k = model.kggm
    rec = k.synthesize(np.repeat(k.gait_coefs_[:, None], 30, axis=1), np.broadcast_to(kin["phases"], (6, 30)))
    err = np.linalg.norm(model.space.positions(z) - model.space.positions(rec), axis=-1)
    assert err.mean() < 0.005
    # kappa distances are the Frobenius distances between the B^i (the distance space)
    d_kappa = np.linalg.norm(k.gait_coefs_[:, None] - k.gait_coefs_[None], axis=-1)
    d_b = np.linalg.norm((k.mappings_[:, None] - k.mappings_[None]).reshape(6, 6, -1), axis=-1)
    np.testing.assert_allclose(d_kappa, d_b, atol=1e-8)


def test_vggm_reconstructs_training_silhouettes(training, model):
    v = model.vggm
    ious = []
    for g, s, k in itertools.product(range(6), range(2), range(0, 12, 2)):
        y = v.synthesize(v.view_coefs_[k], v.shape_coefs_[s], v.gait_coefs_[g], model.phases)
        pred, true = y.reshape(30, 100, 60) > 0, training.masks[g, s, k]
        ious.append((pred & true).sum((1, 2)) / (pred | true).sum((1, 2)))
    ious = np.concatenate(ious)
    assert ious.mean() >= 0.95 and np.percentile(ious, 5) > 0.85, (ious.mean(), ious.min())


def test_view_manifold_interpolates_unseen_views(training, model):
    cycle = first_cycle(default_motions()[2], 30).motion
    from dualgait.render.characters import load_character
    char = load_character(default_characters()[1])
    real = render_shard(cycle, char, RenderConfig(views=(15.0,), n_poses=30))
    real15 = np.unpackbits(real["masks"], axis=-1, count=60).astype(bool)[0]
    shape, gait = model.vggm.shape_coefs_[1], model.vggm.gait_coefs_[2]
    syn = model.vggm.synthesize(model.view_manifold(15.0), shape, gait, model.phases).reshape(30, 100, 60) > 0

    def iou(a, b):
        return float(((a & b).sum() / (a | b).sum()))

    assert iou(syn, real15) > iou(training.masks[2, 1, 0], real15)
    assert iou(syn, real15) > iou(training.masks[2, 1, 1], real15)
    np.testing.assert_allclose(model.view_manifold(np.array(VIEWS)), model.vggm.view_coefs_, atol=1e-9)


def test_shortest_tour_is_exact():
    rng = np.random.default_rng(3)
    for n in (4, 6, 8):
        pts = rng.normal(size=(n, 3))
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
        brute = min(_tour_length(d, np.array((0,) + p)) for p in itertools.permutations(range(1, n)))
        assert _tour_length(d, _held_karp(d)) == pytest.approx(brute)
        assert _tour_length(d, _ilp_tour(d)) == pytest.approx(brute)
    for n in (10, 12):  # the DP and the ILP agree where both are exact
        pts = rng.normal(size=(n, 5))
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
        assert _tour_length(d, _held_karp(d)) == pytest.approx(_tour_length(d, _ilp_tour(d)))
    order = shortest_gait_tour(rng.normal(size=(25, 4)))  # the ILP route
    assert sorted(order) == list(range(25)) and order[0] == 0


def test_closed_spline_passes_through_points_by_arc_length():
    rng = np.random.default_rng(4)
    pts = rng.normal(size=(9, 3))
    order = shortest_gait_tour(pts)
    curve = closed_spline_manifold(pts, order)
    np.testing.assert_allclose(curve(curve.knots), pts[order], atol=1e-9)
    nu = np.linspace(0, 2 * np.pi, 2001)
    step = np.linalg.norm(np.diff(curve(nu), axis=0), axis=1)
    assert step.std() / step.mean() < 0.01  # equal steps in nu are equal steps of arc
    np.testing.assert_allclose(curve(0.0), curve(2 * np.pi), atol=1e-9)
    np.testing.assert_allclose(curve.project(pts[order]), curve.knots, atol=2e-3)
    for nu in np.concatenate([rng.uniform(-1, 8, 50), curve.knots, [2 * np.pi]]):  # any angle, knots too
        i, powers = curve.piece(nu)  # the curve is the piece's cubic in its local parameter
        np.testing.assert_allclose(powers @ curve.spline.c[:, i], curve(nu), atol=1e-9)


def test_gait_map_and_topology_enforcement(model):
    m = model
    np.testing.assert_array_equal(m.visual_manifold.order, m.kinematic_order)
    for g in range(m.n_gaits):  # a training gait's visual angle gives back its kinematics
        kappa = m.kappa_of_angle(m.gait_angle_of(g))
        np.testing.assert_allclose(kappa, m.kggm.gait_coefs_[g], atol=1e-3 * np.abs(
            m.kggm.gait_coefs_).max())
    z = m.kinematics(np.linspace(0, 2 * np.pi, 7), np.linspace(0, 2 * np.pi, 7))
    assert z.shape == (7, m.kggm.core_.shape[1]) and np.isfinite(z).all()
    app = m.appearance(45.0, np.array([0.3, 0.7]), 1.0, m.phases[:3])
    assert app.shape == (3, 6000)


def _rewrite(path, tmp_path, change):
    """A copy of model file ``path`` after ``change(arrays, meta)``."""
    with np.load(path) as d:
        arrays = {k: d[k] for k in d.files}
    meta = json.loads(str(arrays["meta"]))
    change(arrays, meta)
    arrays["meta"] = np.array(json.dumps(meta))
    bad = tmp_path / "changed.npz"
    np.savez(bad, **arrays)
    return bad


def test_saved_model_loads_without_refitting_and_equal(model, tmp_path, monkeypatch):
    from dualgait.model import fit, gait_map, manifold
    from scipy.interpolate import CubicSpline

    path = tmp_path / "m.npz"
    model.save(path)

    def refit(*args, **kwargs):
        raise AssertionError("loading a model refitted part of it")

    for module, name in ((manifold, "shortest_gait_tour"), (manifold, "closed_spline_manifold"),
                         (manifold, "enforce_topology"), (manifold, "_held_karp"), (manifold, "_ilp_tour"),
                         (fit, "shortest_gait_tour"), (fit, "closed_spline_manifold"),
                         (fit, "enforce_topology"), (fit, "fit_kinematic_manifold")):
        monkeypatch.setattr(module, name, refit)
    monkeypatch.setattr(manifold.ViewManifold, "fit", classmethod(refit))
    monkeypatch.setattr(gait_map.RBFGaitMap, "fit", refit)
    monkeypatch.setattr(CubicSpline, "__init__", refit)  # no spline is fitted, only rebuilt
    back = load_model(path)
    monkeypatch.undo()
    np.testing.assert_array_equal(back.kinematic_order, model.kinematic_order)
    np.testing.assert_array_equal(back.visual_order, model.visual_order)
    for curve in ("kinematic_manifold", "visual_manifold", "view_manifold"):
        for name, a in getattr(model, curve).to_arrays().items():
            np.testing.assert_array_equal(getattr(back, curve).to_arrays()[name], a)
    for name, a in model.gait_map.to_arrays().items():
        np.testing.assert_array_equal(back.gait_map.to_arrays()[name], a)
    nu = np.linspace(-1.0, 7.5, 301)  # beyond one turn: the periodic splines wrap alike
    np.testing.assert_array_equal(back.visual_manifold(nu), model.visual_manifold(nu))
    np.testing.assert_array_equal(back.kinematic_manifold(nu), model.kinematic_manifold(nu))
    np.testing.assert_array_equal(back.view_manifold(nu * 60), model.view_manifold(nu * 60))
    np.testing.assert_array_equal(back.kappa_of_angle(nu), model.kappa_of_angle(nu))
    np.testing.assert_array_equal(back.kinematics(0.7, model.phases), model.kinematics(0.7, model.phases))
    np.testing.assert_array_equal(back.appearance(20.0, [0.4, 0.6], 2.0, model.phases),
                                  model.appearance(20.0, [0.4, 0.6], 2.0, model.phases))
    assert back.gait_angle_of(3) == model.gait_angle_of(3)
    again = tmp_path / "again.npz"
    back.save(again)
    with np.load(path) as a, np.load(again) as b:
        assert a.files == b.files
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k])


@pytest.mark.parametrize("version, needle", [
    (1, "model file is format v1; this dualgait reads v2: refit with `dualgait fit`"),
    (3, "format v3; this dualgait reads v2: refit with `dualgait fit` .or update dualgait."),
    ("2", "model format version '2' is not a whole number; this dualgait reads v2 files: refit with"),
    (2.0, "version 2.0 is not a whole number"),
    (True, "version True is not a whole number"),
    (None, "version None is not a whole number"),
])
def test_other_model_versions_are_refused_with_one_clear_message(model, tmp_path, capsys, version, needle):
    path = tmp_path / "m.npz"
    model.save(path)

    def older(arrays, meta):
        meta["version"] = version
        if version == 1:  # what a v1 file held: no saved manifolds, tours or map
            for k in [k for k in arrays if k.startswith(("view_manifold", "kinematic_manifold",
                                                          "visual_", "gait_map"))]:
                del arrays[k]

    bad = _rewrite(path, tmp_path, older)
    with pytest.raises(DualgaitInputError, match=needle) as err:
        load_model(bad)
    assert str(err.value).startswith(f"{bad}: ") and "\n" not in str(err.value)
    from dualgait.cli import main

    assert main(["lowerbound", str(bad), "--motion", str(tmp_path / "walk.bvh")]) == 2
    assert capsys.readouterr().err == f"dualgait: error: {err.value}\n"  # the same one line


def test_corrupted_model_files_are_refused(model, tmp_path):
    path = tmp_path / "m.npz"
    model.save(path)
    for change, needle in (
            (lambda a, m: a.update(kinematic_manifold_spline_c=a["kinematic_manifold_spline_c"][:, 1:]),
             "kinematic_manifold_spline_c has shape"),
            (lambda a, m: a.update(gait_map_weights=a["gait_map_weights"] * np.nan),
             "gait_map_weights has non-finite values"),
            (lambda a, m: a.update(visual_order=np.zeros_like(a["visual_order"])),
             "visual_order is not an order of the 6 gaits"),
            (lambda a, m: a.update(visual_manifold_order=a["visual_manifold_order"][::-1].copy()),
             "does not follow the kinematic tour"),
            (lambda a, m: a.pop("gait_map_width"), "missing 'gait_map_width'"),
            (lambda a, m: a.update(view_manifold_spline_x=a["view_manifold_spline_x"][::-1].copy()),
             "view_manifold_spline_x is not increasing"),
            (lambda a, m: m.pop("appearance_shape"), "corrupted model: 'appearance_shape'"),
            (lambda a, m: m.update(format="something-else"), "not a dualgait model file")):
        with pytest.raises(DualgaitInputError, match=needle):
            load_model(_rewrite(path, tmp_path, change))


def test_choices_are_named_as_parameters(training):
    with pytest.raises(DualgaitInputError, match="^gaits must be between 1 and 6$"):
        fit_dual_model(training, gaits=9, progress=False)
    with pytest.raises(DualgaitInputError, match="^shapes: 'zz' is not one of"):
        fit_dual_model(training, shapes=["zz"], progress=False)


def test_model_file_roundtrip_and_refusals(model, tmp_path):
    path = tmp_path / "m.npz"
    model.save(path)
    back = load_model(path)
    np.testing.assert_allclose(back.kinematics(0.7, model.phases), model.kinematics(0.7, model.phases))
    np.testing.assert_allclose(back.appearance(20.0, [1, 0], 2.0, 0.5),
                               model.appearance(20.0, [1, 0], 2.0, 0.5), atol=1e-5)
    with np.load(path) as d:
        arrays = {k: d[k] for k in d.files}
    meta = json.loads(str(arrays["meta"]))
    for change, needle in ((lambda a, m: m.update(version=99), "v99"),
                           (lambda a, m: m.update(version="2"), "not a whole number"),
                           (lambda a, m: a.update(kggm_core=a["kggm_core"][:-1]), "kggm_core"),
                           (lambda a, m: a.pop("vggm_core"), "missing")):
        a, m = dict(arrays), dict(meta)
        change(a, m)
        a["meta"] = np.array(json.dumps(m))
        bad = tmp_path / "bad.npz"
        np.savez(bad, **a)
        with pytest.raises(DualgaitInputError, match=needle):
            load_model(bad)
    (tmp_path / "junk.npz").write_bytes(b"not a model")
    with pytest.raises(DualgaitInputError, match="junk.npz"):
        load_model(tmp_path / "junk.npz")


def test_leave_one_gait_out_lower_bound_beats_training_gaits(cmu_dir):
    from dualgait.model.lowerbound import leave_one_gait_out

    from tests.conftest import LEVEL_WALKS

    names, a = leave_one_gait_out([cmu_dir / f"{n}.bvh" for n in LEVEL_WALKS])
    assert len(names) >= 25
    assert (a[:, 1] <= a[:, 0]).all()
    assert (a[:, 1] < a[:, 0]).mean() >= 0.8
    assert a[:, 1].mean() <= 0.95 * a[:, 0].mean()
    assert a[:, 0].mean() < a[:, 2].mean()  # the training gaits beat their mean


def test_fit_and_lowerbound_commands(training, tmp_path, capsys, cmu_dir):
    from dualgait.cli import main

    ds = tmp_path / "ds"
    render_training([str(p) for p in default_motions()[:4]], [str(default_characters()[0])], ds,
                    RenderConfig(views=(0.0, 120.0, 240.0), n_poses=30), progress=False)
    assert main(["fit", str(ds), "--out", str(tmp_path / "m.npz"), "--plots", str(tmp_path / "p")]) == 0
    assert {p.name for p in (tmp_path / "p").iterdir()} == {"view_manifold.png", "gait_manifolds.png"}
    capsys.readouterr()
    assert main(["lowerbound", str(tmp_path / "m.npz"), "--motion", str(cmu_dir / "07_01.bvh"),
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["rows"]) == {"training", "manifold", "mean"} and len(out["joints"]) == 15
    assert main(["fit", str(tmp_path / "nope"), "--out", str(tmp_path / "x.npz")]) == 2
    assert main(["fit", str(ds), "--out", str(tmp_path / "x.npz"), "--shapes", "zz"]) == 2
    assert "--shapes: 'zz' is not one of" in capsys.readouterr().err
    assert main(["fit", str(ds), "--out", str(tmp_path / "x.npz"), "--gaits", "9"]) == 2
    assert capsys.readouterr().err == "dualgait: error: --gaits must be between 1 and 4\n"
    assert not (tmp_path / "x.npz").exists()
