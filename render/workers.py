"""Process pools whose workers never outlive the process that started them."""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from typing import Iterable, Iterator

from dualgait.render.io import sweep_temps

PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent: int) -> None:
    """Pool initializer: the kernel kills this worker when ``parent`` dies (``PR_SET_PDEATHSIG``,
    Linux), SIGINT is left to the parent, which tears the pool down, and SIGTERM kills."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


@contextmanager
def process_pool(workers: int, context: multiprocessing.context.BaseContext,
                 writes_into: Iterable[str | os.PathLike] = ()) -> Iterator[ProcessPoolExecutor]:
    """A :class:`ProcessPoolExecutor` of ``workers`` processes that die with this one; if the
    block fails or is interrupted (an exception, SIGINT, the CLI's SIGTERM) the pending work is
    cancelled and the workers are killed at once, not waited for, and what their writes in the
    folders ``writes_into`` left half-done is removed (:func:`render.io.sweep_temps`)."""
    before = set(multiprocessing.active_children())
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=die_with_parent,
                               initargs=(os.getpid(),))
    try:
        yield pool
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in set(multiprocessing.active_children()) - before:
            proc.kill()
            proc.join(5)
        for folder in set(writes_into):
            sweep_temps(folder)
        raise
    pool.shutdown(wait=True)
