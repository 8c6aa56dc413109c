"""model.tensor: multi_mode_dot and hosvd against naive einsum, and their size checks."""

from __future__ import annotations

import numpy as np
import pytest
from dualgait.model.tensor import hosvd, multi_mode_dot, unfold

RNG = np.random.default_rng(11)
T = RNG.normal(size=(3, 4, 5, 6))
A = RNG.normal(size=(7, 3))  # mode 0: 3 -> 7
B = RNG.normal(size=(2, 5))  # mode 2: 5 -> 2
v = RNG.normal(size=4)  # contracts mode 1
w = RNG.normal(size=6)  # contracts mode 3


def test_matrices_and_vectors_match_einsum():
    np.testing.assert_allclose(multi_mode_dot(T, [A]), np.einsum("ia,abcd->ibcd", A, T), rtol=1e-12)
    np.testing.assert_allclose(multi_mode_dot(T, [A, B], modes=[0, 2]),
                               np.einsum("ia,jc,abcd->ibjd", A, B, T), rtol=1e-12)
    # vectors contract their modes away; modes keep their numbering in the input tensor
    np.testing.assert_allclose(multi_mode_dot(T, [v, w], modes=[1, 3]),
                               np.einsum("b,d,abcd->ac", v, w, T), rtol=1e-12)
    np.testing.assert_allclose(multi_mode_dot(T, [w, A, v, B], modes=[3, 0, 1, 2]),
                               np.einsum("d,ia,b,jc,abcd->ij", w, A, v, B, T), rtol=1e-12)


def test_transpose_and_skip():
    np.testing.assert_allclose(multi_mode_dot(T, [A.T, B.T], modes=[0, 2], transpose=True),
                               np.einsum("ia,jc,abcd->ibjd", A, B, T), rtol=1e-12)
    np.testing.assert_allclose(multi_mode_dot(T, [A, v, B], modes=[0, 1, 2], skip=1),
                               np.einsum("ia,jc,abcd->ibjd", A, B, T), rtol=1e-12)
    # transpose leaves vectors alone
    np.testing.assert_allclose(multi_mode_dot(T, [v], modes=[1], transpose=True),
                               np.einsum("b,abcd->acd", v, T), rtol=1e-12)


def test_eq4_in_one_call_is_the_chained_contraction():
    core = RNG.normal(size=(4, 2, 3, 5, 8)).astype(np.float32)
    view, shape, gait = (RNG.normal(size=n).astype(np.float32) for n in (4, 2, 3))
    chained = np.tensordot(gait, np.tensordot(shape, np.tensordot(view, core, (0, 0)), (0, 0)), (0, 0))
    np.testing.assert_array_equal(multi_mode_dot(core, [view, shape, gait]), chained)  # bit for bit


@pytest.mark.parametrize("factors, modes, kw, needle", [
    ([RNG.normal(size=(7, 4))], [0], {}, "factor 0 for mode 0 has 4 columns, the tensor's mode 0 "
                                         "has size 3"),
    ([A, RNG.normal(size=3)], [0, 2], {},
     "factor 1 for mode 2 has 3 entries, the tensor's mode 2 has size 5"),
    ([A], [0], {"transpose": True}, "factor 0 for mode 0 has 7 rows"),
    ([A], [4], {}, "mode 4 .factor 0. is out of range for a 4-way tensor"),
    ([A, B], [0], {}, "2 factors but 1 modes"),
    ([A, A], [0, 0], {}, "modes must be distinct"),
    ([RNG.normal(size=(3, 3, 3))], [0], {}, "factor 0 for mode 0 must be a matrix or a vector"),
    ([A], [0], {"skip": 3}, "skip must index"),
])
def test_size_errors_name_the_factor_and_mode(factors, modes, kw, needle):
    with pytest.raises(ValueError, match=needle):
        multi_mode_dot(T, factors, modes, **kw)


def test_hosvd_matches_the_definition():
    t = hosvd(T, modes=(0, 2), ranks=(2, None))
    for mode, u in zip((0, 2), t.factors):
        s = np.linalg.svd(unfold(T, mode), compute_uv=False)
        np.testing.assert_allclose(u.T @ u, np.eye(u.shape[1]), atol=1e-12)  # orthonormal
        assert t.singular_values[t.modes.index(mode)] == pytest.approx(s[:u.shape[1]])
    assert [u.shape for u in t.factors] == [(3, 2), (5, 5)]
    np.testing.assert_allclose(t.core, np.einsum("ai,cj,abcd->ibjd", *t.factors, T), rtol=1e-10)
    # the truncated reconstruction is the projection onto the kept subspaces
    p0 = t.factors[0] @ t.factors[0].T
    np.testing.assert_allclose(t.reconstruct(), np.einsum("xa,abcd->xbcd", p0, T), atol=1e-10)
    np.testing.assert_allclose(hosvd(T).reconstruct(), T, atol=1e-10)  # full rank: exact


def test_scaled_hosvd_gives_distance_preserving_coefficients():
    slices = RNG.normal(size=(5, 4, 3))
    t = hosvd(slices, modes=(0,), scaled=True, rtol=1e-10)
    kappa = t.factors[0]
    d_kappa = np.linalg.norm(kappa[:, None] - kappa[None], axis=-1)
    d_slices = np.linalg.norm((slices[:, None] - slices[None]).reshape(5, 5, -1), axis=-1)
    np.testing.assert_allclose(d_kappa, d_slices, atol=1e-10)
    np.testing.assert_allclose(t.reconstruct(), slices, atol=1e-10)
    rank_deficient = np.concatenate([slices, slices[:1]])  # six slices spanning five dimensions
    assert hosvd(rank_deficient, modes=(0,), scaled=True, rtol=1e-10).factors[0].shape == (6, 5)
    with pytest.raises(ValueError, match="zero singular values"):
        hosvd(np.zeros((3, 4)), modes=(0,), scaled=True)
    with pytest.raises(ValueError, match="rank of mode 1 must be >= 1"):
        hosvd(T, modes=(0, 1), ranks=(None, 0))
