"""The add-on's one exception for bad input, how operators report it, and atomic writes."""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator


class AddonInputError(ValueError):
    """Bad input named by the file (or setting) it came from: ``str(err)`` is ``"SOURCE: why"``."""

    def __init__(self, source: str | os.PathLike | None, why: str):
        self.source = None if source is None else os.fspath(source)
        self.why = why
        super().__init__(why if self.source is None else f"{self.source}: {why}")


def reported(report, work: Callable[[], str | None]) -> set[str]:
    """Run ``work``; its message becomes an INFO report and ``{'FINISHED'}``, an
    :class:`AddonInputError` an ERROR report and ``{'CANCELLED'}``."""
    try:
        message = work()
    except AddonInputError as err:
        report({"ERROR"}, str(err))
        return {"CANCELLED"}
    if message:
        report({"INFO"}, f"Dual Gait: {message}")
    return {"FINISHED"}


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; it replaces ``path`` only if the block succeeds
    (as the project's ``render.io.atomic_path``, which the add-on cannot import)."""
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=target.suffix, dir=target.parent)
        os.close(fd)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
    except OSError as err:
        raise AddonInputError(target, f"cannot write: {err.strerror or err}") from None
    try:
        yield Path(tmp)
        os.replace(tmp, target)
    except OSError as err:
        raise AddonInputError(target, f"cannot write: {err.strerror or err}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
