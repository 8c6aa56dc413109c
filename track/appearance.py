"""The observation model (Eq. 13) arranged for speed: VGGM contracted one variable at a time.

Algorithm 1 updates one latent variable with the others fixed, so each
step contracts the VGGM core with the fixed variables once and scores every
sample of the free one in the pixel basis ``B`` of the model:
``||y - B c||^2 = ||y||^2 - 2 (B^T y) . c + ||c||^2``. Pose and view share a
likelihood table over a (view, phase) grid, read by interpolation; the
gait, a 1-D table over the gait angle.
"""

from __future__ import annotations

import functools
import os
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TypeVar
from weakref import WeakKeyDictionary

import numpy as np
from dualgait.model.dual import DualGaitModel
from dualgait.model.kernels import rbf_pose_kernel
from dualgait.model.tensor import multi_mode_dot
from dualgait.render.silhouette import WINDOW
from dualgait.track.blas import one_blas_thread
from dualgait.track.circular import TAU
from dualgait.track.settings import TrackerSettings


@dataclass(frozen=True, eq=False)
class Appearance:
    """One observed appearance: the signed distance image ``y`` (d,) and what scoring needs."""

    y: np.ndarray
    y_basis: np.ndarray  # B^T y
    y_norm2: float


def observation_loglik(obs: Appearance, c: np.ndarray, sigma: float) -> np.ndarray:
    """Eq. 13: ``log p(y | x) = -MSE(y, B c) / (2 sigma^2)`` for coefficients c (..., r_d).

    MSE is the mean over the d pixels of the squared signed-distance
    difference (pixels^2), so ``sigma`` is in pixels of the normalized image.
    """
    d = obs.y.shape[0]
    sq = obs.y_norm2 - 2.0 * (c @ obs.y_basis) + np.einsum("...d,...d->...", c, c)
    return -np.maximum(sq, 0.0) / (d * 2.0 * sigma ** 2)


def factored_loglik(obs: Appearance, a: np.ndarray, q: np.ndarray, sigma: float) -> np.ndarray:
    """Eq. 13 (:func:`observation_loglik`) for coefficients ``c = a @ q`` (a (n, k), q (k, r_d))
    without forming them: ``c . B^T y = a @ (q B^T y)`` and ``|c|^2 = a^T (q q^T) a``, k^2
    numbers where c has r_d (k is the gait or shape rank, r_d the pixel basis')."""
    d = obs.y.shape[0]
    sq = obs.y_norm2 - 2.0 * (a @ (q @ obs.y_basis)) + ((a @ (q @ q.T)) * a).sum(axis=-1)
    return -np.maximum(sq, 0.0) / (d * 2.0 * sigma ** 2)


@dataclass(frozen=True, eq=False)
class CropGeometry:
    """Where training silhouettes have the hip: ``hip_ratio`` of the box height above its bottom,
    the box ``height_ratio`` of the stature, and per view the hip's horizontal offset from the
    upper body's centroid, in box heights (the upper body leans forward of the hip when seen
    from the side)."""

    hip_ratio: float
    height_ratio: float
    view_deg: np.ndarray
    offsets: np.ndarray

    def offset(self, view_deg: np.ndarray) -> np.ndarray:
        """The horizontal hip offset (box heights) at views in degrees, periodic interpolation."""
        return np.interp(np.mod(view_deg, 360.0), self.view_deg, self.offsets, period=360.0)


@dataclass(frozen=True, eq=False)
class TrainingGaitMaps:
    """The training gaits at the mean shape, for a search over all of them (the initialization,
    the view scan): their angles on the visual manifold (G,), their :meth:`AppearanceModel.
    given_shape_gaits` maps (G, r_v, L, r_d) and each map's part of its pose-view table
    (:meth:`AppearanceModel.map_norms`, (G, n_view, n_phase))."""

    angles: np.ndarray
    maps: np.ndarray
    norms: np.ndarray


@dataclass(frozen=True, eq=False)
class _CoreLayouts:
    """The core in the two layouts the contractions read, made once per model."""

    by_view_shape: np.ndarray  # (r_v r_s, r_g L r_d) float32
    by_gait: np.ndarray  # (r_g, r_s r_v L r_d) float32


T = TypeVar("T")

_LAYOUTS: "WeakKeyDictionary[DualGaitModel, _CoreLayouts]" = WeakKeyDictionary()
_PHASE_MAPS: "WeakKeyDictionary[DualGaitModel, dict[int, np.ndarray]]" = WeakKeyDictionary()
_GAIT_PIECES: "WeakKeyDictionary[DualGaitModel, OrderedDict[int, np.ndarray]]" = WeakKeyDictionary()
_KEPT: "WeakKeyDictionary[DualGaitModel, dict[tuple, object]]" = WeakKeyDictionary()  # geometry, gaits
_MAKING = threading.Lock()  # phase maps being made
_PIECES = threading.Lock()  # the gait pieces' LRU
_KEEPING = threading.Lock()  # the rest of what is kept per model being made


def _fresh_locks() -> None:
    """A forked child has none of the parent's other threads, so none of them holds a lock there
    (a map being made at the fork is not in the child's caches: they take it once made)."""
    global _MAKING, _PIECES, _KEEPING
    _MAKING, _PIECES, _KEEPING = threading.Lock(), threading.Lock(), threading.Lock()


os.register_at_fork(after_in_child=_fresh_locks)


def _layouts(model: DualGaitModel) -> _CoreLayouts:
    """The core's layouts of ``model``, kept while the model lives (every tracker of it reads them)."""
    if model not in _LAYOUTS:
        rv, rs, rg, L, rd = model.vggm.core_.shape
        core = np.ascontiguousarray(model.vggm.core_, dtype=np.float32)
        _LAYOUTS[model] = _CoreLayouts(core.reshape(rv * rs, -1),
                                       np.ascontiguousarray(core.transpose(2, 1, 0, 3, 4)).reshape(rg, -1))
    return _LAYOUTS[model]


def _kept(cache: WeakKeyDictionary, lock: threading.Lock, model: DualGaitModel, key: Hashable,
          make: Callable[[], T]) -> T:
    """``make()``, kept in ``cache`` for ``model`` under ``key`` while the model lives: made once
    however many trackers of the model ask at the same time, and on one BLAS thread whoever asks
    first, a tracker or not, so that every tracker of the model reads the same bits
    (:mod:`track.blas`)."""
    with lock:
        kept = cache.setdefault(model, {})
        if key not in kept:
            kept[key] = one_blas_thread(make)()
        return kept[key]


@one_blas_thread
def _kept_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for a gait piece (kept per model, made outside :func:`_kept`'s lock): on one
    BLAS thread, as :func:`_kept` makes what it keeps."""
    return a @ b


def _phase_maps(model: DualGaitModel, psi_grid: np.ndarray) -> np.ndarray:
    """The core with the pose fixed at each phase of a grid: (n_phase, r_v r_s, r_g r_d) float32,
    all in one product (a walk visits every phase within a cycle), made when first asked for
    and kept while the model lives (one set per grid size)."""
    def make() -> np.ndarray:
        rv, rs, rg, L, rd = model.vggm.core_.shape
        core = _layouts(model).by_view_shape.reshape(rv, rs, rg, L, rd)
        by_pose = np.ascontiguousarray(np.moveaxis(core, 3, 0)).reshape(L, -1)  # (L, r_v r_s r_g r_d)
        return (np.asarray(psi_grid, np.float32) @ by_pose).reshape(len(psi_grid), rv * rs, -1)

    return _kept(_PHASE_MAPS, _MAKING, model, len(psi_grid), make)


def _phase_maps_made(model: DualGaitModel, psi_grid: np.ndarray) -> bool:
    """Whether the maps are made, or some model's are being made (never waits for them)."""
    return _MAKING.locked() or len(psi_grid) in _PHASE_MAPS.get(model, {})


def _gait_piece(model: DualGaitModel, i: int, max_bytes: int) -> np.ndarray:
    """The core contracted with the cubic coefficients of piece ``i`` of the visual manifold's
    spline: (4, r_s r_v L r_d) float32, so that the map at a gait on that piece is the weighted
    sum of four rows (:meth:`ClosedCurve.piece`) instead of a read of the whole core. Made when
    first asked for; the pieces kept per model come to at most ``max_bytes``, the least recently
    used going first."""
    with _PIECES:  # trackers of one model in several threads share its pieces
        pieces = _GAIT_PIECES.setdefault(model, OrderedDict())
        if i in pieces:
            pieces.move_to_end(i)
            return pieces[i]
    coefs = np.asarray(model.visual_manifold.spline.c[:, i], np.float32)  # (4, r_g)
    made = _kept_product(coefs, _layouts(model).by_gait)  # outside the lock: others read their pieces
    with _PIECES:
        pieces[i] = made
        while len(pieces) > 1 and sum(x.nbytes for x in pieces.values()) > max_bytes:
            pieces.popitem(last=False)
    return made


class _SymmetricPairs:
    """``psi_p^T A_t A_t^T psi_p`` over the (view, phase) grid from the Gram matrix ``G`` of a map's
    rows (v, l) (:meth:`AppearanceModel.pose_view_table`), on the distinct pairs only: the sum over
    views (v, w) and poses (l, l') is symmetric in each, so it runs over v <= w and l <= l' with the
    off-diagonal pairs counted twice (a quarter of the products of the full sum)."""

    def __init__(self, views: np.ndarray, psi: np.ndarray):
        rv, L = views.shape[1], psi.shape[1]
        v, w = np.triu_indices(rv)
        k, m = np.triu_indices(L)

        def flat(first: np.ndarray, second: np.ndarray) -> np.ndarray:  # G[(v, first), (w, second)]
            return (v[:, None] * L + first[None]) * (rv * L) + (w[:, None] * L + second[None])

        self._at, self._swapped = flat(k, m), flat(m, k)  # (pairs of v, pairs of l) into G.ravel()
        self._views = views[:, v] * views[:, w] * np.where(v == w, 1.0, 2.0)  # (n_view, pairs of v)
        self._poses = (psi[:, k] * psi[:, m] * np.where(k == m, 0.5, 1.0)).T  # (pairs of l, n_phase)

    def norms(self, gram: np.ndarray) -> np.ndarray:
        flat = gram.ravel()
        return self._views @ ((flat[self._at] + flat[self._swapped]) @ self._poses)


class AppearanceModel:
    """VGGM of a fitted model with its core laid out for coordinate-wise contraction.

    Algorithm 1 fixes all latent variables but one, so each step needs the
    core (Eq. 4) contracted with the fixed ones. The core is the one large
    array (r_v r_s r_g L r_d floats), and reading it would be what a frame
    costs, so a frame reads maps made from it once per model instead, and
    everything else is derived from the small maps those give:

    - :meth:`given_gait_angle` (the gait fixed at a point of the visual
      manifold): (r_s, r_v, L, r_d), the weighted sum of the four maps of its
      spline piece (:meth:`given_gait` reads the core for any coefficient),
      kept for the last two gaits, since the gait changes at most once a
      frame; the pose and view table (with the shape fixed too,
      :meth:`fix_shape`) and the shape likelihood (with view and pose,
      :meth:`fix_view_pose`) read it;
    - :meth:`given_view_shape_phase` (all but the gait, the pose between two
      of the table's phases): (r_g, r_d), for the gait likelihood over the
      gait grid (:meth:`given_view_shape_pose` reads the core at any pose);
    - :meth:`given_shape_gaits` (the shape fixed, then each of several gaits):
      (n, r_v, L, r_d), for a search over all training gaits at once (the
      initialization).

    The core and the maps contracted from it stay float32 (reading them is
    what a frame costs); the tables and likelihoods are summed in float64
    from them, except the pose-view table's products with the map (float32
    rounding of them is ~1e-4 nats of the table), and a seed gives the same
    track every time.

    Parameters
    ----------
    model : DualGaitModel
    sigma : float
        Eq. 13's sigma, in pixels of the signed distance image.
    n_phase, n_view, n_gait : int
        Grid sizes of the likelihood tables over the pose circle, the view
        circle and the gait angle.
    """

    GAIT_MAPS_KEPT = 2  # maps of the last gaits :meth:`given_gait` keeps (a frame asks for two)
    PHASE_MAPS_MAX_BYTES = 2 ** 30
    """The most the phase-grid maps of :meth:`given_view_shape_phase` may come to (n_phase / L
    times the core, all made at the first request, with a copy of the core while they are made);
    a model whose maps would be larger contracts the whole core instead."""
    GAIT_PIECES_MAX_BYTES = 2 ** 28
    """The most the gait-piece maps of :meth:`given_gait_angle` may hold per model (four maps per
    piece of the visual manifold's spline); a model one piece's maps would overflow reads the core."""

    def __init__(self, model: DualGaitModel, sigma: float = TrackerSettings.sigma, n_phase: int = 72,
                 n_view: int = 72, n_gait: int = 360):
        v = model.vggm
        self.model, self.sigma = model, sigma
        rv, rs, rg, L, rd = v.core_.shape
        self.ranks = (rv, rs, rg, L, rd)
        layouts = _layouts(model)
        self._by_view_shape, self._by_gait = layouts.by_view_shape, layouts.by_gait
        self._gait_maps: dict[bytes, np.ndarray] = {}
        self._angle_maps: dict[float, np.ndarray] = {}
        self.basis = np.ascontiguousarray(v.pixel_basis_, dtype=np.float64)
        self.phase_grid = np.arange(n_phase) * TAU / n_phase
        self.view_grid = np.arange(n_view) * 360.0 / n_view
        self.gait_grid = np.arange(n_gait) * TAU / n_gait
        self.psi_grid = self.pose_features(self.phase_grid)
        self.view_table = model.view_manifold(self.view_grid)
        self._pairs = _SymmetricPairs(self.view_table, self.psi_grid)
        self.gait_table = model.visual_manifold(self.gait_grid)
        self.shape_prototypes = v.shape_coefs_.astype(np.float64)

    def _phase_maps_fit(self) -> bool:
        rv, rs, rg, L, rd = self.ranks
        return len(self.phase_grid) * rv * rs * rg * rd * 4 <= self.PHASE_MAPS_MAX_BYTES

    def _gait_piece_bytes(self) -> int:
        """The size of one piece's maps (:func:`_gait_piece`): four float32 maps of the gait."""
        rv, rs, _, L, rd = self.ranks
        return 4 * rs * rv * L * rd * 4

    @contextmanager
    def maps_behind(self) -> Iterator[None]:
        """Make the maps of the core every walk reads on another thread while the block runs:
        the phase-grid maps of :meth:`given_view_shape_phase` (where they fit), then the gait
        pieces of :meth:`given_gait_angle` (where all of them fit), those not made yet. On
        leaving the block, the thread finishes the map it is making and stops.

        The tracker computes on one BLAS thread, so the second core is idle (the limit is the
        process's: the maps are the same bits as made in turn). A frame that needs a map sooner
        waits for the phase maps, or makes its gait piece itself; a map that fails to be made
        (memory) is left to the frame that needs it, which makes it or says why.
        """
        jobs: list[Callable[[], object]] = []
        if self._phase_maps_fit() and not _phase_maps_made(self.model, self.psi_grid):
            jobs.append(functools.partial(_phase_maps, self.model, self.psi_grid))
        n_pieces = self.model.visual_manifold.spline.c.shape[1]
        if n_pieces * self._gait_piece_bytes() <= self.GAIT_PIECES_MAX_BYTES:  # none pushes out another
            jobs += [functools.partial(_gait_piece, self.model, i, self.GAIT_PIECES_MAX_BYTES)
                     for i in range(n_pieces)]
        stop = threading.Event()

        def make() -> None:
            for job in jobs:
                if stop.is_set():
                    return
                try:
                    job()
                except MemoryError:
                    return  # the frames make what they need, or say why

        maker = threading.Thread(target=make, name="dualgait-maps", daemon=True)
        maker.start()
        try:
            yield
        finally:
            stop.set()
            maker.join()

    def pose_features(self, phase: np.ndarray) -> np.ndarray:
        """psi(p) of Eq. 2 (..., L)."""
        v = self.model.vggm
        return rbf_pose_kernel(phase, v.n_centers, v.width)

    def view_coef(self, view_deg: float) -> np.ndarray:
        return self.model.view_manifold(view_deg)

    def gait_coef(self, nu: float) -> np.ndarray:
        return self.model.visual_manifold(nu)

    def shape_coef(self, weights: np.ndarray) -> np.ndarray:
        return np.asarray(weights, float) @ self.shape_prototypes

    def observe(self, y: np.ndarray) -> Appearance:
        """Project an appearance (d,) onto the pixel basis."""
        return self.observe_many(np.asarray(y)[None])[0]

    def observe_many(self, ys: np.ndarray) -> list[Appearance]:
        """Project appearances (n, ...) onto the pixel basis, all in one product."""
        ys = np.asarray(ys, np.float64).reshape(len(ys), -1)
        coefs = ys @ self.basis
        return [Appearance(y, c, float(y @ y)) for y, c in zip(ys, coefs)]

    # -- the contractions that read the core ------------------------------------------------------
    def _kept(self, cache: dict, key: object, make: Callable[[], np.ndarray]) -> np.ndarray:
        """``cache[key]``, made by ``make`` if absent; a cache keeps the last :attr:`GAIT_MAPS_KEPT`."""
        if key not in cache:
            if len(cache) >= self.GAIT_MAPS_KEPT:
                del cache[next(iter(cache))]
            cache[key] = make()
        return cache[key]

    def given_gait(self, gait: np.ndarray) -> np.ndarray:
        """The (r_s, r_v, L, r_d) map of the core with the gait coefficient fixed (one core read,
        kept for the last :attr:`GAIT_MAPS_KEPT` gaits asked for)."""
        rv, rs, _, L, rd = self.ranks
        g = np.asarray(gait, np.float32)
        return self._kept(self._gait_maps, g.tobytes(), lambda: (g @ self._by_gait).reshape(rs, rv, L, rd))

    def given_gait_angle(self, nu: float) -> np.ndarray:
        """:meth:`given_gait` at the visual manifold's point at gait angle ``nu`` (Eq. 9), from
        the maps of its spline piece (:func:`_gait_piece`): four map-sized rows read, not the
        core. Kept for the last :attr:`GAIT_MAPS_KEPT` angles asked for, as :meth:`given_gait`."""
        rv, rs, _, L, rd = self.ranks
        if self._gait_piece_bytes() > self.GAIT_PIECES_MAX_BYTES:
            return self.given_gait(self.gait_coef(nu))

        def make() -> np.ndarray:
            i, powers = self.model.visual_manifold.piece(nu)
            rows = _gait_piece(self.model, i, self.GAIT_PIECES_MAX_BYTES)
            return (powers.astype(np.float32) @ rows).reshape(rs, rv, L, rd)

        return self._kept(self._angle_maps, float(nu), make)

    def given_view_shape_pose(self, view: np.ndarray, shape: np.ndarray, psi: np.ndarray) -> np.ndarray:
        """The (r_g, r_d) map of the core with view, shape and pose fixed (one core read)."""
        _, _, rg, L, rd = self.ranks
        vs = np.outer(view, shape).astype(np.float32).ravel()
        m = (vs @ self._by_view_shape).reshape(rg, L, rd)
        return np.matmul(np.asarray(psi, np.float32), m).astype(np.float64)

    def given_view_shape_phase(self, view: np.ndarray, shape: np.ndarray, phase: float) -> np.ndarray:
        """:meth:`given_view_shape_pose` at pose ``phase``: the appearance maps at the two phases
        of the grid around it, interpolated linearly (as the pose-view table is read), from
        maps with the pose fixed (:func:`_phase_maps`, each ``L`` times smaller than the core)."""
        n = len(self.phase_grid)
        if not self._phase_maps_fit():
            return self.given_view_shape_pose(view, shape, self.pose_features(phase))
        cell = float(np.mod(phase, TAU)) * n / TAU
        k = int(cell) % n
        f = cell - int(cell)
        vs = np.outer(view, shape).astype(np.float32).ravel()
        maps = _phase_maps(self.model, self.psi_grid)
        below, above = vs @ maps[k], vs @ maps[(k + 1) % n]
        _, _, rg, _, rd = self.ranks
        return ((1.0 - f) * below.astype(np.float64) + f * above.astype(np.float64)).reshape(rg, rd)

    def given_shape_gaits(self, shape: np.ndarray, gaits: np.ndarray) -> np.ndarray:
        """The (n, r_v, L, r_d) maps of the core with the shape coefficient fixed and each of the
        ``gaits`` (n, r_g) in turn (one core read for all, as the initialization's search asks)."""
        rv, rs, rg, L, rd = self.ranks
        gaits = np.asarray(gaits, np.float32)
        pairs = (gaits[:, :, None] * np.asarray(shape, np.float32)[None, None]).reshape(len(gaits), -1)
        maps = pairs @ self._by_gait.reshape(rg * rs, -1)  # one product: (n, r_g r_s) by the core
        return maps.reshape(len(gaits), rv, L, rd)

    def training_gait_maps(self) -> TrainingGaitMaps:
        """The training gaits' maps at the mean shape and their tables' norms on this grid, made
        once per model and grid (every walk's first frame searches them) and kept while the
        model lives."""
        key = ("training gaits", len(self.view_grid), len(self.phase_grid))
        return _kept(_KEPT, _KEEPING, self.model, key, self._make_training_gait_maps)

    def _make_training_gait_maps(self) -> TrainingGaitMaps:
        angles = np.array([self.model.gait_angle_of(g) for g in range(self.model.n_gaits)])
        maps = self.given_shape_gaits(self.mean_shape_coef(), self.gait_coef(angles))
        norms = np.stack([self.map_norms(m) for m in maps])
        for shared in (angles, maps, norms):  # every tracker of the model reads the same arrays
            shared.setflags(write=False)
        return TrainingGaitMaps(angles, maps, norms)

    def mean_shape_coef(self) -> np.ndarray:
        """The shape coefficient of the training characters' mean (equal weights)."""
        return self.shape_coef(np.full(len(self.shape_prototypes), 1.0 / len(self.shape_prototypes)))

    def given_shape_gait(self, shape: np.ndarray, gait: np.ndarray) -> np.ndarray:
        """The (r_v, L, r_d) map of the core with shape and gait coefficients fixed."""
        return self.fix_shape(self.given_gait(gait), shape).astype(np.float64)

    # -- what the small maps give ---------------------------------------------------------------------
    @staticmethod
    def fix_shape(gait_map: np.ndarray, shape: np.ndarray) -> np.ndarray:
        """A :meth:`given_gait` map with the shape coefficient fixed too: (r_v, L, r_d)."""
        rs, rv, L, rd = gait_map.shape
        fixed = np.asarray(shape, gait_map.dtype) @ gait_map.reshape(rs, -1)
        return fixed.reshape(rv, L, rd)

    @staticmethod
    def fix_view_pose(gait_map: np.ndarray, view: np.ndarray, psi: np.ndarray) -> np.ndarray:
        """A :meth:`given_gait` map with view and pose fixed too: (r_s, r_d)."""
        rs, rv, L, rd = gait_map.shape
        view_pose = np.outer(view, psi).astype(gait_map.dtype).ravel()
        return np.matmul(view_pose, gait_map.reshape(rs, rv * L, rd)).astype(np.float64)

    def pose_view_table(self, obs: Appearance, m: np.ndarray, norms: np.ndarray | None = None
                        ) -> np.ndarray:
        """Eq. 13 on the (view, phase) grid (n_view, n_phase) for a :meth:`given_shape_gait` map.

        With ``A_t = sum_v V[t, v] m_v`` the map at grid view t, the coefficients at
        (t, p) are ``A_t^T psi_p``; their product with ``B^T y`` is linear in ``m`` and their
        squared norm is ``psi_p^T A_t A_t^T psi_p`` (:meth:`map_norms`, or ``norms`` where the
        caller has them).
        """
        return self.pose_view_tables([obs], m, norms=norms)[0]

    def map_norms(self, m: np.ndarray) -> np.ndarray:
        """``psi_p^T A_t A_t^T psi_p`` over the (view, phase) grid (n_view, n_phase): the squared
        norms of a map's coefficients, its part of :meth:`pose_view_table` (whatever the frame),
        from the Gram matrices ``m_v m_w^T`` of the map without forming any ``A_t``."""
        rv, L, rd = m.shape
        flat = m.reshape(rv * L, rd)
        # m_v m_w^T in the map's own precision (float32: half the time), by numpy's BLAS
        return self._pairs.norms((flat @ flat.T).astype(np.float64))

    def pose_view_tables(self, observations: list[Appearance], m: np.ndarray, phase_step: int = 1,
                         norms: np.ndarray | None = None) -> np.ndarray:
        """:meth:`pose_view_table` of several observations (n, n_view, n_phase / phase_step) on
        every ``phase_step``-th phase of the grid, the map's part (:meth:`map_norms`, or
        ``norms``) computed once for all of them."""
        rv, L, rd = m.shape
        flat = m.reshape(rv * L, rd)
        # the products with B^T y in the map's own precision (float32: half the time; its rounding
        # is ~1e-4 nats of the table), by numpy's BLAS (scipy's would start a second pool)
        y_basis = np.stack([o.y_basis for o in observations]).astype(flat.dtype)
        products = (y_basis @ flat.T).astype(np.float64).reshape(len(observations), rv, L)
        h = np.matmul(self.view_table, products)  # (n, n_view, L)
        norm2 = (self.map_norms(m) if norms is None else norms)[:, ::phase_step]
        y_norm2 = np.array([o.y_norm2 for o in observations])[:, None, None]
        sq = y_norm2 - 2.0 * h @ self.psi_grid[::phase_step].T + norm2
        return -np.maximum(sq, 0.0) / (observations[0].y.shape[0] * 2.0 * self.sigma ** 2)

    def gait_loglik_table(self, obs: Appearance, qg: np.ndarray) -> np.ndarray:
        """Eq. 13 over the gait grid (n_gait,) for a :meth:`given_view_shape_pose` map."""
        return factored_loglik(obs, self.gait_table, qg, self.sigma)

    def shape_loglik(self, obs: Appearance, qs: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Eq. 13 for shape weight samples (n, S), given a :meth:`fix_view_pose` map."""
        return factored_loglik(obs, self.shape_coef(weights), qs, self.sigma)

    def geometry(self) -> CropGeometry:
        """How training framed a person (:meth:`measure_geometry`), measured once per model."""
        return _kept(_KEPT, _KEEPING, self.model, ("geometry",), self.measure_geometry)

    def measure_geometry(self, n_views: int = 12, n_phases: int = 8) -> CropGeometry:
        """How training framed a person, read off the model's own appearances.

        Positive signed distance is the silhouette; measured at the mean
        shape, every fourth training gait, ``n_views`` views and ``n_phases``
        poses, with the same definitions :func:`track.globalmotion.measure`
        uses on observed silhouettes.
        """
        h, _ = self.model.appearance_shape
        view_deg = np.arange(n_views) * 360.0 / n_views
        views = self.model.view_manifold(view_deg)
        psi = self.pose_features(np.arange(n_phases) * TAU / n_phases)
        shape = self.mean_shape_coef()
        ratios, offsets = [], []
        basis = self.basis.astype(np.float32)
        for nu in self.model.visual_manifold.knots[::4]:
            a = multi_mode_dot(self.given_shape_gait(shape, self.gait_coef(nu)), [views])
            # the images' signs: float32 is plenty, and half the time; one 2-D product (a stack of
            # one per view took 3.5 times as long)
            coefs = (psi @ a).astype(np.float32).reshape(n_views * n_phases, -1)
            inside = (coefs @ basis.T).reshape(n_views * n_phases, h, -1) > 0
            rows = inside.any(axis=2)
            top = rows.argmax(axis=1)
            bottom = h - rows[:, ::-1].argmax(axis=1)
            box = np.maximum(bottom - top, 1)
            upper = inside & (np.arange(h)[None, :, None] <= (top + box // 2)[:, None, None])
            cols = np.arange(inside.shape[2]) + 0.5
            centroid = (upper.sum(axis=1) @ cols) / np.maximum(upper.sum(axis=(1, 2)), 1)
            ok = rows.any(axis=1)
            ratios.append(np.stack([(bottom - h / 2) / box, box * WINDOW / h], 1)[ok])
            offsets.append(np.where(ok, (inside.shape[2] / 2 - centroid) / box, np.nan).reshape(
                n_views, n_phases))
        hip_ratio, height_ratio = np.concatenate(ratios).mean(axis=0)
        return CropGeometry(float(hip_ratio), float(height_ratio), view_deg,
                            np.nanmean(np.concatenate(offsets, axis=1), axis=1))

    def synthesize(self, phase: float, view_deg: float, weights: np.ndarray, nu: float) -> np.ndarray:
        """The model's appearance (d,) at a state, for plots and checks."""
        m = self.given_shape_gait(self.shape_coef(weights), self.gait_coef(nu))
        c = multi_mode_dot(m, [self.view_coef(view_deg)]).T @ self.pose_features(phase)
        return self.basis @ c
