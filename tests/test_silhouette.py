"""The normalization shared by training and tracking, the SDT and the OpenGait export."""

from __future__ import annotations

import numpy as np
from dualgait.render.silhouette import (
    normalize_silhouette,
    opengait_silhouette,
    signed_distance,
    silhouette_extent,
)


def box(h=400, w=300, top=50, bottom=350, left=120, right=180):
    m = np.zeros((h, w), dtype=bool)
    m[top:bottom, left:right] = True
    return m


def test_normalization_centres_the_hip_and_scales_the_height():
    m = box()
    out = normalize_silhouette(m, hip_xy=np.array([150.0, 200.0]), height_px=300.0)
    rows, cols = np.flatnonzero(out.any(axis=1)), np.flatnonzero(out.any(axis=0))
    assert abs(len(rows) - 100 / 1.2) <= 1  # 300 px of subject fill 1/1.2 of the window
    assert abs((rows[0] + rows[-1] + 1) / 2 - 50) <= 0.5 and abs((cols[0] + cols[-1] + 1) / 2 - 30) <= 0.5
    assert abs(len(cols) - 60 * 100 / 1.2 / 300) <= 1


def test_signed_distance_sign_and_scale():
    m = box(40, 40, 10, 30, 10, 30)
    d = signed_distance(m)
    assert (d[m] > 0).all() and (d[~m] < 0).all()
    assert d[20, 20] == np.float32(10) and d[20, 0] == np.float32(-10)


def test_uncalibrated_extent_and_opengait():
    m = box()
    hip, height = silhouette_extent(m)
    assert height == 300 and hip[0] == 150
    og = opengait_silhouette(m)
    assert og.shape == (64, 64) and og.dtype == np.uint8
    cols = np.flatnonzero(og.max(axis=0) > 0)
    assert abs((cols[0] + cols[-1]) / 2 - 31.5) <= 1 and og[0].max() > 0 and og[-1].max() > 0
    assert silhouette_extent(np.zeros((5, 5), bool)) is None


def test_signed_distance_is_the_exact_euclidean_one():
    """Equal to scipy's exact EDT on every pixel (IPP's transform was an ulp off, differently in
    each process, which made fits irreproducible)."""
    from dualgait.render.silhouette import signed_distance
    from scipy.ndimage import distance_transform_edt

    rng = np.random.default_rng(0)
    for _ in range(20):
        mask = np.zeros((100, 60), bool)
        for _ in range(3):
            y, x, r = rng.integers(10, 90), rng.integers(5, 55), rng.integers(3, 15)
            yy, xx = np.ogrid[:100, :60]
            mask |= (yy - y) ** 2 + ((xx - x) * 1.7) ** 2 < r ** 2
        exact = (distance_transform_edt(mask) - distance_transform_edt(~mask)).astype(np.float32)
        np.testing.assert_array_equal(signed_distance(mask), exact)
