"""The one exception type for bad user input, shared by every stage."""

from __future__ import annotations

import os


class DualgaitInputError(ValueError):
    """Bad input named by the file (or argument) it came from.

    ``str(err)`` is a single line ``"FILE:LINE: why"`` (the line is optional;
    for a bad argument the message names the argument and there is no file),
    which the CLI prints as ``dualgait: error: ...`` with exit status 2.
    """

    def __init__(self, source: str | os.PathLike | None, why: str, line: int | None = None):
        self.source = None if source is None else os.fspath(source)
        self.why = why
        self.line = line
        where = self.source
        if where is not None and line is not None:
            where = f"{where}:{line}"
        super().__init__(why if where is None else f"{where}: {why}")

    def __reduce__(self):
        """Rebuilt from its parts when it crosses processes (a pool worker's, a Ray task's)."""
        return type(self), (self.source, self.why, self.line)


class DualgaitWriteError(DualgaitInputError):
    """A write that failed for the machine's reason (a full or read-only disk, no permission),
    named by the file it was writing: a batch stops at it, since the next input would fail too."""
