"""dualgait: estimate how a person walks, in 3-D, from one camera.

Stages, in data-flow order: motions -> render -> fit -> track -> Blender add-on.
"""

from __future__ import annotations

import argparse
import errno
import os
import signal
import sys
import threading
from contextlib import contextmanager
from importlib.metadata import PackageNotFoundError, version
from typing import Iterator

from dualgait.render.errors import DualgaitInputError

# FFmpeg (inside OpenCV) logs to stderr on its own: a damaged video would print a line before
# ours. It reads this once, at its first use; DUALGAIT users who want it set it themselves.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")

#: OSErrors that are the user's situation, not a bug: reported in one line naming the path.
EXPECTED_ERRNO = frozenset({errno.ENOSPC, errno.EACCES, errno.EROFS, errno.EDQUOT, errno.EPERM,
                            errno.ENOENT, errno.ENOTDIR, errno.EISDIR, errno.EEXIST,
                            errno.ENAMETOOLONG, errno.EFBIG, errno.EIO, errno.EMFILE, errno.ENFILE,
                            errno.ELOOP, errno.ENOTEMPTY, errno.EXDEV, errno.ETXTBSY})


class UsageError(Exception):
    """A command line argparse refused (its message names the argument)."""


class _Parser(argparse.ArgumentParser):
    """argparse whose errors come back to :func:`main` instead of printing usage and exiting."""

    def error(self, message: str):
        raise UsageError(f"{message} (see {self.prog} --help)")


def _version() -> str:
    try:
        return version("dualgait")
    except PackageNotFoundError:
        return "unknown"


def _get_parser() -> argparse.ArgumentParser:
    from dualgait.cli import addon as addon_cli
    from dualgait.cli import data as data_cli
    from dualgait.cli import demo
    from dualgait.cli import evaluate as evaluate_cli
    from dualgait.cli import fit as fit_cli
    from dualgait.cli import lowerbound as lowerbound_cli
    from dualgait.cli import motions as motions_cli
    from dualgait.cli import people as people_cli
    from dualgait.cli import render as render_cli
    from dualgait.cli import track as track_cli
    from dualgait.cli.args import int_in

    parser = _Parser(prog="dualgait", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-V", "--version", action="version", version=f"dualgait {_version()}")
    parser.add_argument("--max-frames", type=int_in(1, 10**9), default=None, metavar="N",
                        help="read BVH files of up to N frames (default 100000, or "
                        "$DUALGAIT_MAX_FRAMES); give it before the command")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    data_cli.add_parser(sub)
    motions_cli.add_parser(sub)
    render_cli.add_parser(sub)
    fit_cli.add_parser(sub)
    lowerbound_cli.add_parser(sub)
    people_cli.add_parser(sub)
    track_cli.add_parser(sub)
    evaluate_cli.add_parser(sub)
    demo.add_parser(sub)
    addon_cli.add_parser(sub)
    return parser


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that writes and worker pools are cleaned up
    (a BaseException, so that no ``except Exception`` of a batch takes it for a failed input)."""


def main(argv: list[str] | None = None) -> int:
    """Run the ``dualgait`` command; every expected failure is one line on stderr and status 2."""
    try:
        args = _get_parser().parse_args(argv)
        with _frame_limit(args.max_frames), _terminate_cleanly():
            return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print("dualgait: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("dualgait: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except BaseException as err:
        line = failure_line(err)
        if line is None:
            raise
        print(f"dualgait: error: {line}", file=sys.stderr)
        return 2


@contextmanager
def _terminate_cleanly() -> Iterator[None]:
    """SIGTERM raises :class:`Terminated` while the command runs (in the main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminated(signum, frame):
        raise Terminated()

    before = signal.signal(signal.SIGTERM, terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)


@contextmanager
def _frame_limit(n: int | None) -> Iterator[None]:
    """``--max-frames`` for this command and the processes it starts (through the environment)."""
    if n is None:
        yield
        return
    before = os.environ.get("DUALGAIT_MAX_FRAMES")
    os.environ["DUALGAIT_MAX_FRAMES"] = str(n)
    try:
        yield
    finally:
        if before is None:
            del os.environ["DUALGAIT_MAX_FRAMES"]
        else:
            os.environ["DUALGAIT_MAX_FRAMES"] = before


def failure_line(err: BaseException) -> str | None:
    """The one line for an expected failure (bad input, a refused flag, a full or read-only disk,
    no memory for a declared size), or None for a bug, which keeps its traceback."""
    if isinstance(err, (DualgaitInputError, UsageError, ValueError)):  # the library names the parameter
        line = " ".join(str(err).split("\n"))
        return line.replace("the max_frames limit;", "dualgait --max-frames N or")  # the CLI's flag
    if isinstance(err, OSError) and err.errno in EXPECTED_ERRNO:
        where = err.filename if err.filename is not None else None
        why = err.strerror or str(err)
        return f"{where}: {why}" if where is not None else why
    if isinstance(err, MemoryError):
        return f"out of memory ({err or 'an input declares more data than fits'})"
    return None


if __name__ == "__main__":
    sys.exit(main())
