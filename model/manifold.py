"""Manifolds in coefficient space: the view manifold and the gait manifolds (Eq. 5-9, 11).

A gait manifold is a closed 1-D curve through the training gait coefficients:
its order is the shortest closed tour through them (Eq. 5-6), the curve a
periodic cubic spline through them in that order (Eq. 7-8), parameterized by
arc length as an angle nu in [0, 2 pi).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import Bounds, LinearConstraint, milp

EXACT_DP_MAX = 12  # Held-Karp dynamic programming up to here, an exact ILP above


def _tour_length(dist: np.ndarray, order: np.ndarray) -> float:
    return float(dist[order, np.roll(order, -1)].sum())


def _held_karp(dist: np.ndarray) -> np.ndarray:
    """Exact shortest closed tour by dynamic programming over subsets (n <= ~15)."""
    n = dist.shape[0]
    full = 1 << (n - 1)  # subsets of cities 1..n-1; city 0 is the start
    cost = np.full((full, n), np.inf)
    parent = np.full((full, n), -1, dtype=np.int64)
    for j in range(1, n):
        cost[1 << (j - 1), j] = dist[0, j]
    for size in range(2, n):
        for subset in combinations(range(1, n), size):
            mask = sum(1 << (c - 1) for c in subset)
            for j in subset:
                prev = mask & ~(1 << (j - 1))
                cands = [(cost[prev, k] + dist[k, j], k) for k in subset if k != j]
                cost[mask, j], parent[mask, j] = min(cands)
    mask = full - 1
    last = int(np.argmin(cost[mask, 1:] + dist[1:, 0])) + 1
    order = [last]
    while mask:
        prev = parent[mask, order[-1]]
        mask &= ~(1 << (order[-1] - 1))
        if prev < 0:
            break
        order.append(int(prev))
    return np.array([0] + order[::-1][:n - 1])


def _ilp_tour(dist: np.ndarray) -> np.ndarray:
    """Exact shortest closed tour: degree-2 ILP (HiGHS) with subtour cuts added until none."""
    n = dist.shape[0]
    edges = [(i, j) for i in range(n) for j in range(i + 1, n)]
    c = np.array([dist[i, j] for i, j in edges])
    degree = np.zeros((n, len(edges)))
    for e, (i, j) in enumerate(edges):
        degree[i, e] = degree[j, e] = 1
    cuts = [LinearConstraint(degree, 2, 2)]
    while True:
        res = milp(c, constraints=cuts, integrality=np.ones(len(edges)), bounds=Bounds(0, 1))
        if not res.success:
            raise RuntimeError(f"tour ILP failed: {res.message}")
        chosen = [edges[e] for e in np.flatnonzero(res.x > 0.5)]
        parts = _components(n, chosen)
        if len(parts) == 1:
            return _walk(n, chosen)
        for part in parts:  # each part must be left by at least two edges
            row = np.array([1.0 if (i in part) != (j in part) else 0.0 for i, j in edges])
            cuts.append(LinearConstraint(row[None], 2, np.inf))


def _components(n: int, chosen: list[tuple[int, int]]) -> list[set[int]]:
    adj = {i: set() for i in range(n)}
    for i, j in chosen:
        adj[i].add(j)
        adj[j].add(i)
    seen, parts = set(), []
    for s in range(n):
        if s in seen:
            continue
        stack, part = [s], set()
        while stack:
            x = stack.pop()
            if x not in part:
                part.add(x)
                stack.extend(adj[x] - part)
        seen |= part
        parts.append(part)
    return parts


def _walk(n: int, chosen: list[tuple[int, int]]) -> np.ndarray:
    adj = {i: [] for i in range(n)}
    for i, j in chosen:
        adj[i].append(j)
        adj[j].append(i)
    order, prev = [0], None
    while len(order) < n:
        nxt = [k for k in adj[order[-1]] if k != prev][0]
        prev = order[-1]
        order.append(nxt)
    return np.array(order)


def shortest_gait_tour(coefs: np.ndarray) -> np.ndarray:
    """Eq. 5-6: the order of the shortest closed path through the rows of ``coefs``.

    Exact: Held-Karp for up to :data:`EXACT_DP_MAX` points, an integer
    programme with subtour elimination (scipy's HiGHS) above. The tour starts
    at point 0 and runs in the direction whose second point has the lower index.
    """
    n = coefs.shape[0]
    if n <= 3:
        return np.arange(n)
    dist = np.linalg.norm(coefs[:, None] - coefs[None], axis=-1)
    order = _held_karp(dist) if n <= EXACT_DP_MAX else _ilp_tour(dist)
    order = np.roll(order, -int(np.flatnonzero(order == 0)[0]))
    return order if order[1] < order[-1] else np.concatenate([[0], order[1:][::-1]])


@dataclass(eq=False)
class ClosedCurve:
    """A periodic cubic spline through points in order, parameterized by arc length in [0, 2 pi).

    ``knots`` are the parameters nu of the points it passes through.
    """

    spline: CubicSpline
    knots: np.ndarray  # nu of each point, in the curve's order
    order: np.ndarray  # index of each point in the original set
    length: float
    _table_nu: np.ndarray
    _table_u: np.ndarray

    def __call__(self, nu: np.ndarray | float) -> np.ndarray:
        """Points on the curve (..., dim) at angles ``nu``."""
        u = np.interp(np.mod(nu, 2 * np.pi), self._table_nu, self._table_u)
        return self.spline(u)

    def piece(self, nu: float) -> tuple[int, np.ndarray]:
        """The spline piece ``i`` holding angle ``nu`` and the powers ``w`` (4,) of its local
        parameter, highest first: ``curve(nu) == w @ spline.c[:, i]`` (a map linear in the
        curve's point can be precomputed per piece and combined by ``w``)."""
        u = float(np.interp(np.mod(nu, 2 * np.pi), self._table_nu, self._table_u))
        x = self.spline.x
        i = int(np.clip(np.searchsorted(x, u, side="right") - 1, 0, len(x) - 2))
        t = u - x[i]
        return i, np.array([t ** 3, t ** 2, t, 1.0])

    def nu_of(self, index: int) -> float:
        """The angle of original point ``index``."""
        return float(self.knots[int(np.flatnonzero(self.order == index)[0])])

    def project(self, points: np.ndarray, samples: int = 2048) -> np.ndarray:
        """Eq. 11: the angle of the nearest curve point to each of ``points`` (..., dim)."""
        grid = np.linspace(0, 2 * np.pi, samples, endpoint=False)
        curve = self(grid)
        pts = np.asarray(points, dtype=float)
        flat = pts.reshape(-1, pts.shape[-1])
        d = (curve ** 2).sum(axis=1)[None] - 2.0 * (flat @ curve.T)  # squared distance, less |point|^2
        best = grid[np.argmin(d, axis=1)]
        step = 2 * np.pi / samples
        fine = best[:, None] + np.linspace(-step, step, 33)[None]  # refine within one step
        dd = ((self(fine) - flat[:, None, :]) ** 2).sum(axis=-1)
        return np.mod(fine[np.arange(flat.shape[0]), np.argmin(dd, axis=1)], 2 * np.pi).reshape(
            pts.shape[:-1])

    def to_arrays(self) -> dict[str, np.ndarray]:
        """What the curve is, as named arrays (the spline's breakpoints and coefficients)."""
        return {"spline_x": self.spline.x, "spline_c": self.spline.c, "knots": self.knots,
                "order": self.order, "length": np.array(self.length), "table_nu": self._table_nu,
                "table_u": self._table_u}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> "ClosedCurve":
        """The curve :meth:`to_arrays` gave, evaluating bit for bit as before (nothing refitted)."""
        spline = CubicSpline.construct_fast(arrays["spline_c"], arrays["spline_x"], extrapolate="periodic")
        return cls(spline, arrays["knots"], arrays["order"], float(arrays["length"]),
                   arrays["table_nu"], arrays["table_u"])


def closed_spline_manifold(points: np.ndarray, order: np.ndarray | None = None,
                           samples: int = 4096) -> ClosedCurve:
    """Eq. 7-8: a closed spline through ``points`` in ``order``, by arc length as nu in [0, 2 pi)."""
    order = np.arange(points.shape[0]) if order is None else np.asarray(order)
    ring = points[order]
    closed = np.vstack([ring, ring[:1]])
    chord = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    u = np.concatenate([[0.0], np.cumsum(np.maximum(chord, 1e-12))])
    spline = CubicSpline(u, closed, bc_type="periodic")
    dense = np.linspace(0, u[-1], samples + 1)
    seg = np.linalg.norm(np.diff(spline(dense), axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    nu_table = 2 * np.pi * arc / arc[-1]
    knots = np.interp(u[:-1], dense, nu_table)
    return ClosedCurve(spline, knots, order, float(arc[-1]), nu_table, dense)


def enforce_topology(points: np.ndarray, kinematic_order: np.ndarray) -> ClosedCurve:
    """Eq. 9: the visual gait manifold through ``points`` in the kinematic manifold's order."""
    return closed_spline_manifold(points, kinematic_order)


@dataclass(eq=False)
class ViewManifold:
    """A closed spline through view coefficients over the view angle (degrees, periodic)."""

    angles: np.ndarray
    spline: CubicSpline

    @classmethod
    def fit(cls, view_coefs: np.ndarray, angles_deg: np.ndarray) -> "ViewManifold":
        order = np.argsort(np.mod(angles_deg, 360))
        a = np.mod(np.asarray(angles_deg, float)[order], 360)
        if len(a) < 3:
            raise ValueError("a view manifold needs at least 3 views")
        closed = np.vstack([view_coefs[order], view_coefs[order][:1]])
        return cls(a, CubicSpline(np.append(a, a[0] + 360), closed, bc_type="periodic"))

    def to_arrays(self) -> dict[str, np.ndarray]:
        """What the manifold is, as named arrays (see :meth:`ClosedCurve.to_arrays`)."""
        return {"angles": self.angles, "spline_x": self.spline.x, "spline_c": self.spline.c}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> "ViewManifold":
        """The manifold :meth:`to_arrays` gave (nothing refitted)."""
        spline = CubicSpline.construct_fast(arrays["spline_c"], arrays["spline_x"], extrapolate="periodic")
        return cls(arrays["angles"], spline)

    def __call__(self, angle_deg: np.ndarray | float) -> np.ndarray:
        """View coefficients (..., r_v) at any view angle."""
        return self.spline(self.angles[0] + np.mod(np.asarray(angle_deg) - self.angles[0], 360))
