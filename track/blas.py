"""The tracker's arithmetic on one BLAS thread: the same bits whatever the machine's thread count.

OpenBLAS shares a matrix product between its threads in a way that depends on how many there
are, so the float32 products of the likelihood tables (and the one-time core contractions
behind them) differ in their last bits between a laptop's several threads and a Ray worker's
one; a particle filter can turn such a bit into another accepted move, and the result's
kinematics differ wherever it reads them. The tracker's products are a frame's tables, small
enough that a second thread gains little (``bench/track.py`` measures the whole tracker). The
maps of the core and the crop geometry kept per model (:mod:`track.appearance`) are made on one
thread too, whoever asks for them first, so that every later tracker of the model reads the
same bits.
The people finder's Kalman filters invert 4 x 4 matrices: with another job on the machine,
waking a second thread for each took 7.7 s of a 47 s pass over vtest.avi (0.65 s idle).

The limit is the process's (OpenBLAS has one thread pool): set when the first of any number of
trackers, in any threads, starts, and the count before it restored when the last one ends.
threadpoolctl (3.8 and later) lets one Python thread at a time control OpenBLAS; the limit
takes that control for its set and its restore and leaves none behind, so a tracker computes on
one thread even inside another thread's ``threadpool_limits``, whose count it then restores.
"""

from __future__ import annotations

import functools
import os
import sys
import threading
from collections.abc import Callable
from typing import TypeVar

import threadpoolctl

F = TypeVar("F", bound=Callable)


def _release_control() -> None:
    """Let the calling thread set OpenBLAS's threads (threadpoolctl 3.8+ hands that to one thread)."""
    clear = getattr(threadpoolctl.OpenBLASController, "clear_controlling_thread", None)
    if clear is not None:
        clear(force=True)


class _OneThread:
    """How many decorated calls are running, and the limit while any is."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.running = 0
        self.limiter = None
        self.controller: threadpoolctl.ThreadpoolController | None = None
        self.modules = -1

    def enter(self) -> None:
        with self.lock:
            if self.running == 0:
                if len(sys.modules) != self.modules:  # a new module may have loaded another BLAS
                    self.controller = threadpoolctl.ThreadpoolController()  # (a look-up costs 0.5 ms)
                    self.modules = len(sys.modules)
                _release_control()
                self.limiter = self.controller.limit(limits=1, user_api="blas")
            self.running += 1

    def exit(self) -> None:
        with self.lock:
            self.running -= 1
            if self.running == 0:
                _release_control()
                self.limiter.restore_original_limits()
                self.limiter = None
                _release_control()


_STATE = _OneThread()
# a forked child has none of the parent's other threads: it starts with no tracker running
os.register_at_fork(after_in_child=lambda: globals().update(_STATE=_OneThread()))


def one_blas_thread(func: F) -> F:
    """``func`` with numpy's and scipy's BLAS on one thread while it (or any other such call)
    runs, the count before restored when the last one returns or raises."""

    @functools.wraps(func)
    def on_one_thread(*args, **kwargs):
        _STATE.enter()
        try:
            return func(*args, **kwargs)
        finally:
            _STATE.exit()

    return on_one_thread
