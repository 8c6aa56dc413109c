"""Atomic file writes: a temporary file beside the target, then ``os.replace``.

Temporary names are ``.NAME.OWNER.RANDOM.dualgait-tmp`` (``OWNER`` is this
host and process); the first write into a folder removes those a killed
process left there (:func:`sweep_temps`).
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import socket
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np
from dualgait.render.errors import DualgaitInputError, DualgaitWriteError


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; it replaces ``path`` only if the block succeeds."""
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        _sweep_once(target.parent)
        fd, tmp = tempfile.mkstemp(prefix=temp_prefix(target), suffix=TEMP_SUFFIX, dir=target.parent)
    except OSError as err:
        raise DualgaitWriteError(target, f"cannot write: {err.strerror or err}") from None
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual mode
    try:
        yield Path(tmp)
        os.replace(tmp, target)
    except OSError as err:
        _raise_as_target(err, Path(tmp), target)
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
        _sweep_once(target.parent)
        tmp = Path(tempfile.mkdtemp(prefix=temp_prefix(target), suffix=TEMP_SUFFIX, dir=target.parent))
    except OSError as err:
        raise DualgaitWriteError(target, f"cannot write: {err.strerror or err}") from None
    try:
        yield tmp
        tmp.chmod(0o777 & ~_umask())  # mkdtemp makes 0700
        if target.exists():
            old = tmp.with_name(tmp.name[:-len(TEMP_SUFFIX)] + OLD_SUFFIX)
            target.rename(old)
            tmp.rename(target)
            shutil.rmtree(old)
        else:
            tmp.rename(target)
    except OSError as err:
        _raise_as_target(err, tmp, target, always=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


#: How a temporary file or folder of an atomic write ends; ``OLD_SUFFIX``: a replaced folder's.
TEMP_SUFFIX = ".dualgait-tmp"
OLD_SUFFIX = ".old" + TEMP_SUFFIX
_TEMP_NAME = re.compile(r"^\.(?P<name>.+)\.(?P<host>[0-9a-f]{8})-(?P<pid>\d+)\.[^.]+"
                        r"(?P<old>\.old)?\.dualgait-tmp(\.[A-Za-z0-9]+)?$")  # a suffix a writer needs
_SWEPT: set[tuple[int, str]] = set()


def _host() -> str:
    return hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]


def temp_prefix(target: Path) -> str:
    """``.NAME.OWNER.``: the start of a temporary name beside ``target`` (see :func:`sweep_temps`)."""
    return f".{target.name}.{_host()}-{os.getpid()}."


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def sweep_temps(folder: str | os.PathLike) -> list[Path]:
    """Remove what killed atomic writes left in ``folder``: temporaries of processes of this host
    that are gone (a live one's, or another host's, are left alone). A replaced folder moved
    aside whose replacement never came is moved back. Returns the paths removed or restored."""
    root, host, done = Path(folder), _host(), []
    try:
        entries = list(os.scandir(root))
    except OSError:
        return done
    for entry in entries:
        m = _TEMP_NAME.match(entry.name)
        if m is None or m["host"] != host or _alive(int(m["pid"])):
            continue
        path, target = Path(entry.path), root / m["name"]
        try:
            if m["old"] and not target.exists():
                path.rename(target)
            elif entry.is_dir(follow_symlinks=False):
                shutil.rmtree(path)
            else:
                path.unlink()
        except OSError:
            continue
        done.append(path)
    return done


def _sweep_once(folder: Path) -> None:
    """:func:`sweep_temps` the first time this process writes into ``folder``."""
    key = (os.getpid(), os.path.abspath(folder))
    if key not in _SWEPT:
        _SWEPT.add(key)
        sweep_temps(folder)


def _raise_as_target(err: OSError, tmp: Path, target: Path, always: bool = False) -> None:
    """A write into ``tmp`` failed: name the file it was going to be (``target``...), not ``tmp``.

    An error about another file (one being read inside the block) is raised as it is.
    """
    names = [Path(os.fspath(n)) for n in (err.filename, err.filename2) if n is not None]
    ours = [n for n in names if n == tmp or tmp in n.parents]  # shutil names the source first
    if ours:
        where = target / ours[0].relative_to(tmp) if ours[0] != tmp else target
    elif not names or always and names[0] == target:
        where = target
    else:
        raise err
    raise DualgaitWriteError(where, f"cannot write: {err.strerror or err}") from None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def atomic_savez(path: str | os.PathLike, **arrays: np.ndarray) -> None:
    """``np.savez_compressed`` to ``path`` (which should end in .npz), atomically.

    Compressed in memory first: a zip file that fails to write mid-way (a full disk)
    is left open by numpy, and its finalizer prints a traceback of its own.
    """
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getbuffer())


def package_version() -> str:
    """The installed dualgait version, or 'unknown' when run from a bare checkout."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("dualgait")
    except PackageNotFoundError:
        return "unknown"


def atomic_imwrite(path: str | os.PathLike, image: np.ndarray) -> None:
    """Encode ``image`` (format from ``path``'s suffix) in memory, check it, then write atomically.

    ``cv2.imwrite`` reports a failed write only by its return value; encoding
    first and writing the bytes ourselves turns every failure into an error
    naming ``path`` and never leaves a short file in place.
    """
    import cv2

    target = Path(path)
    try:
        ok, buf = cv2.imencode(target.suffix or ".png", image)
    except cv2.error:
        ok = False
    if not ok:
        raise DualgaitInputError(target, "cannot encode image")
    atomic_write_bytes(target, buf.tobytes())


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())


def atomic_savefig(fig, path: str | os.PathLike, **kwargs) -> Path:
    """``fig.savefig`` to a temporary name beside ``path``, then moved in (format from the suffix)."""
    target = Path(path)
    with atomic_path(target) as tmp:
        fig.savefig(tmp, format=target.suffix.lstrip(".") or "png", **kwargs)
    return target


#: Largest total of array bytes :func:`load_npz` allocates unless told otherwise (4 GiB).
NPZ_MAX_BYTES = 4 << 30


def load_npz(path: str | os.PathLike, keys: tuple[str, ...] | list[str] | None = None,
             optional: tuple[str, ...] | list[str] = (), max_bytes: int = NPZ_MAX_BYTES,
             what: str | None = None) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` file, checked before anything large is allocated.

    Every member's ``.npy`` header is read first: object (pickled) arrays are
    refused, and each declared shape and dtype is compared with the member's
    size in the zip, the file's size and ``max_bytes`` (the total). ``keys``
    are required (all members are read when None), ``optional`` ones read when
    present. Any damage — not a zip, truncation, a bad CRC, a bad header — is
    one :class:`DualgaitInputError` naming the file (``"not WHAT (why)"`` given ``what``,
    e.g. ``"a sequence truth file"``).
    """
    try:
        return _load_npz(Path(path), keys, optional, max_bytes)
    except DualgaitInputError as err:
        if what is None:
            raise
        raise DualgaitInputError(err.source, f"not {what} ({err.why})") from None


def _load_npz(path: Path, keys, optional, max_bytes: int) -> dict[str, np.ndarray]:
    import zipfile
    import zlib

    try:
        file_size = path.stat().st_size
        if not path.is_file():
            raise DualgaitInputError(path, "not a regular file")
        zf = zipfile.ZipFile(path)
    except DualgaitInputError:
        raise
    except FileNotFoundError:
        raise DualgaitInputError(path, "no such file") from None
    except (OSError, zipfile.BadZipFile, ValueError, EOFError) as err:
        raise DualgaitInputError(path, f"not a readable .npz file ({_why(err)})") from None
    with zf:
        members = {info.filename[:-4]: info for info in zf.infolist() if info.filename.endswith(".npy")}
        wanted = list(members) if keys is None else list(keys) + [k for k in optional if k in members]
        missing = [k for k in wanted if k not in members]
        if missing:
            raise DualgaitInputError(path, f"missing array {missing[0]!r} (holds "
                                     f"{', '.join(sorted(members)) or 'no arrays'})")
        total, out = 0, {}
        try:
            for key in wanted:
                info = members[key]
                if info.header_offset + info.compress_size > file_size:
                    raise DualgaitInputError(path, f"truncated: array {key!r} runs past the end of "
                                             "the file")
                with zf.open(info) as fh:
                    shape, fortran, dtype, header = _npy_header(fh)
                    if dtype.hasobject:
                        raise DualgaitInputError(path, f"array {key!r} holds Python objects "
                                                 "(refused: loading them could run code)")
                    nbytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
                    if header + nbytes != info.file_size:
                        raise DualgaitInputError(path, f"array {key!r} declares {shape} {dtype} "
                                                 f"({nbytes} bytes) but its member holds "
                                                 f"{info.file_size - header} bytes")
                    total += nbytes
                    if total > max_bytes:
                        raise DualgaitInputError(path, f"arrays declare {total} bytes, more than the "
                                                 f"limit of {max_bytes} bytes")
                    if info.compress_size * _MAX_RATIO.get(info.compress_type, 1) + 1024 < nbytes:
                        raise DualgaitInputError(path, f"array {key!r} declares {nbytes} bytes, more "
                                                 f"than its {info.compress_size} stored bytes can hold")
                    data = fh.read(nbytes)
                    if len(data) != nbytes:
                        raise DualgaitInputError(path, f"truncated: array {key!r}")
                order = "F" if fortran else "C"
                out[key] = np.frombuffer(data, dtype=dtype).reshape(shape, order=order).copy(order="K")
        except DualgaitInputError:
            raise
        except (OSError, zipfile.BadZipFile, ValueError, EOFError, zlib.error, NotImplementedError,
                RuntimeError) as err:
            raise DualgaitInputError(path, f"damaged .npz file ({_why(err)})") from None
    return out


# Most bytes one stored byte can expand to: deflate's limit is 1032:1; bzip2 and lzma go further.
_MAX_RATIO = {0: 1, 8: 1100, 12: 1 << 40, 14: 1 << 40}


def _npy_header(fh) -> tuple[tuple[int, ...], bool, np.dtype, int]:
    """Shape, Fortran order, dtype and header length of an ``.npy`` stream (left after the header)."""
    fmt = np.lib.format
    version = fmt.read_magic(fh)
    if version == (1, 0):
        shape, fortran, dtype = fmt.read_array_header_1_0(fh)
    elif version in ((2, 0), (3, 0)):
        shape, fortran, dtype = fmt.read_array_header_2_0(fh)
    else:
        raise ValueError(f"unknown .npy version {version}")
    return tuple(int(n) for n in shape), bool(fortran), np.dtype(dtype), fh.tell()


def _why(err: BaseException) -> str:
    return str(err).splitlines()[0] if str(err) else type(err).__name__


@contextmanager
def quiet_stderr() -> Iterator[None]:
    """File descriptor 2 to /dev/null for the block: C libraries (OpenCV's own AVI parser, FFmpeg)
    print their own lines about a damaged file, before the one line dualgait gives about it."""
    try:
        saved, null = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    except OSError:  # no stderr to silence
        yield
        return
    try:
        os.dup2(null, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(null)


def require_finite(path: str | os.PathLike, arrays: dict[str, np.ndarray], *names: str) -> None:
    """Refuse NaN or infinite values in the named arrays, naming the file and the array."""
    for name in names:
        a = arrays.get(name)
        if a is not None and a.dtype.kind in "fc" and not np.isfinite(a).all():
            raise DualgaitInputError(path, f"array {name!r} holds NaN or infinite values")
