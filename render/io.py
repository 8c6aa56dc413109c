"""Atomic file writes: a temporary file beside the target, then ``os.replace``."""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np
from dualgait.render.errors import DualgaitInputError


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; it replaces ``path`` only if the block succeeds."""
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as err:
        raise DualgaitInputError(target, f"cannot write: {err.strerror or err}") from None
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual mode
    try:
        yield Path(tmp)
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


@contextmanager
def atomic_dir(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; if the block succeeds it replaces ``path`` whole.

    An earlier folder at ``path`` is moved aside, the new one renamed in, the
    old one removed; a failure leaves ``path`` as it was.
    """
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    except OSError as err:
        raise DualgaitInputError(target, f"cannot write: {err.strerror or err}") from None
    try:
        yield tmp
        tmp.chmod(0o777 & ~_umask())  # mkdtemp makes 0700
        if target.exists():
            old = target.parent / f"{tmp.name}.old"
            target.rename(old)
            tmp.rename(target)
            shutil.rmtree(old)
        else:
            tmp.rename(target)
    except OSError as err:
        raise DualgaitInputError(target, f"cannot write: {err.strerror or err}") from None
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def atomic_savez(path: str | os.PathLike, **arrays: np.ndarray) -> None:
    """``np.savez_compressed`` to ``path`` (which should end in .npz), atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)


def package_version() -> str:
    """The installed dualgait version, or 'unknown' when run from a bare checkout."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("dualgait")
    except PackageNotFoundError:
        return "unknown"


def atomic_imwrite(path: str | os.PathLike, image: np.ndarray) -> None:
    """``cv2.imwrite`` atomically; the format follows ``path``'s suffix."""
    import cv2

    target = Path(path)
    tmp = target.with_name(f".{target.stem}.tmp{target.suffix}")
    try:
        ok = cv2.imwrite(str(tmp), image)
        if not ok:
            raise DualgaitInputError(target, "cannot write image")
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()
