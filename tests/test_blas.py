"""track.blas: the tracker and the people finder compute on one BLAS thread, whatever the
caller's, and give the caller's back."""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest
import threadpoolctl
from dualgait.model.dual import load_model
from dualgait.render.errors import DualgaitInputError
from dualgait.track import appearance
from dualgait.track.algorithm1 import FilterPass
from dualgait.track.appearance import AppearanceModel, _gait_piece, _phase_maps
from dualgait.track.association import MultiPersonTracker
from dualgait.track.blas import one_blas_thread
from dualgait.track.observe import from_folder
from dualgait.track.people import find_people
from dualgait.track.tracker import GaitTracker

from tests.test_people import _crossing


def _blas_threads() -> set[int]:
    """The thread counts of the BLAS libraries that can run on two (numpy's, scipy's; OpenCV's
    bundled OpenBLAS is built for one)."""
    return {lib["num_threads"] for lib in threadpoolctl.threadpool_info()
            if lib["user_api"] == "blas" and lib["filepath"] in _ADJUSTABLE}


_ADJUSTABLE: set[str] = set()


@pytest.fixture
def two_threads():
    """The caller's BLAS on two threads (OpenBLAS allows more threads than cores)."""
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        _ADJUSTABLE.update(lib["filepath"] for lib in threadpoolctl.threadpool_info()
                           if lib["user_api"] == "blas" and lib["num_threads"] == 2)
        if not _ADJUSTABLE:
            pytest.skip("no BLAS library here runs on two threads")
        yield


def _threads_seen_by_steps(monkeypatch, cls: type) -> list[set[int]]:
    """The BLAS thread counts seen by every call of ``cls.step`` from now on."""
    seen: list[set[int]] = []
    step = cls.step

    def spy(self, *args, **kwargs):
        seen.append(_blas_threads())
        return step(self, *args, **kwargs)

    monkeypatch.setattr(cls, "step", spy)
    return seen


@pytest.fixture
def seen_in_steps(monkeypatch):
    """The BLAS thread counts seen by every filter step."""
    return _threads_seen_by_steps(monkeypatch, FilterPass)


def test_tracking_runs_on_one_thread_and_restores_the_callers(tracking_model, tracking_sequence,
                                                              two_threads, seen_in_steps):
    masks = from_folder(tracking_sequence / "frames", 30).masks[:12]
    GaitTracker(tracking_model[0], algorithm="alg1", n_particles=20, random_state=0).track(masks, fps=30)
    assert len(seen_in_steps) == 12 and all(s == {1} for s in seen_in_steps)
    assert _blas_threads() == {2}


def _maps_thread_running() -> bool:
    return any(t.name == "dualgait-maps" for t in threading.enumerate())


def test_the_maps_made_behind_the_frames_are_one_threads_bits(tracking_model, tracking_sequence,
                                                              two_threads, monkeypatch):
    """The tracker makes its phase-grid maps and gait pieces on a second thread while it tracks,
    under its one-thread limit (the process's): the bits made in turn on one thread. The thread is
    gone when tracking returns, or raises (here before the slowed maps are made)."""
    behind, in_turn = load_model(tracking_model[1]), load_model(tracking_model[1])  # nothing made yet
    masks = from_folder(tracking_sequence / "frames", 30).masks[:12]
    GaitTracker(behind, algorithm="alg1", n_particles=20, random_state=0).track(masks, fps=30)
    assert not _maps_thread_running() and _blas_threads() == {2}
    psi = AppearanceModel(behind).psi_grid
    asked_outside = load_model(tracking_model[1])  # by the caller on two threads: made on one
    np.testing.assert_array_equal(_phase_maps(asked_outside, psi), _phase_maps(behind, psi))
    np.testing.assert_array_equal(_gait_piece(asked_outside, 0, 2 ** 28), _gait_piece(behind, 0, 2 ** 28))
    with threadpoolctl.threadpool_limits(limits=1, user_api="blas"):
        np.testing.assert_array_equal(_phase_maps(behind, psi), _phase_maps(in_turn, psi))
    make = appearance._phase_maps
    monkeypatch.setattr(appearance, "_phase_maps", lambda *a: (time.sleep(0.5), make(*a))[1])
    with pytest.raises(DualgaitInputError, match="no usable silhouette"):
        GaitTracker(load_model(tracking_model[1]), algorithm="alg1", n_particles=20,
                    random_state=0).track(np.zeros((5, 64, 48), bool), fps=30)
    assert not _maps_thread_running() and _blas_threads() == {2}


@pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork on this platform")
def test_a_forked_child_makes_the_maps_a_thread_of_its_parent_was_making(tracking_model):
    """A fork while another thread makes maps (holding their lock): the child makes its own."""
    model = load_model(tracking_model[1])
    psi = AppearanceModel(model).psi_grid
    with appearance._MAKING:  # as the maps' thread of a walk being prepared holds it
        pid = os.fork()
        if pid == 0:  # the child: no pytest from here on
            signal.alarm(20)  # a child waiting on the parent's lock would wait for ever
            try:
                _phase_maps(model, psi)
            finally:
                os._exit(0 if appearance._PHASE_MAPS.get(model) else 1)
    _, status = os.waitpid(pid, 0)
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0, f"child status {status}"


def test_live_tracking_runs_on_one_thread_too(tracking_model, tracking_sequence, two_threads, seen_in_steps):
    masks = from_folder(tracking_sequence / "frames", 30).masks[:6]
    tracker = GaitTracker(tracking_model[0], algorithm="alg1", n_particles=20, random_state=0).start(fps=30)
    for m in masks:
        tracker.step(m)
        assert _blas_threads() == {2}  # between frames the caller's own count
    tracker.finish()
    assert len(seen_in_steps) == 6 and all(s == {1} for s in seen_in_steps)


def test_finding_people_runs_on_one_thread(tmp_path, two_threads, monkeypatch):
    seen = _threads_seen_by_steps(monkeypatch, MultiPersonTracker)
    people = find_people(_crossing(tmp_path, n=30), progress=False)
    assert len(seen) == people.n_frames == 30 and all(s == {1} for s in seen)
    assert _blas_threads() == {2}


def test_the_limit_holds_until_the_last_of_overlapping_calls_in_threads_ends(two_threads):
    """A starts, B starts, A ends (B still computes), B ends: then the caller's count is back."""
    both_in, a_out, b_may_end = threading.Barrier(2, timeout=30), threading.Event(), threading.Event()
    seen = {}

    @one_blas_thread
    def a():
        both_in.wait()

    @one_blas_thread
    def b():
        both_in.wait()
        assert a_out.wait(30)
        seen["b, after a ended"] = _blas_threads()
        assert b_may_end.wait(30)

    threads = [threading.Thread(target=a), threading.Thread(target=b)]
    for t in threads:
        t.start()
    threads[0].join(30)
    seen["between"] = _blas_threads()
    a_out.set()
    b_may_end.set()
    threads[1].join(30)
    assert seen == {"between": {1}, "b, after a ended": {1}} and _blas_threads() == {2}


def test_an_error_inside_still_restores(two_threads):
    @one_blas_thread
    def failing():
        assert _blas_threads() == {1}
        raise RuntimeError("a tracker failed")

    with pytest.raises(RuntimeError, match="a tracker failed"):
        failing()
    assert _blas_threads() == {2}
