"""The add-on's one exception for bad input; operators turn it into an error report."""

from __future__ import annotations

import os


class AddonInputError(ValueError):
    """Bad input named by the file (or setting) it came from: ``str(err)`` is ``"SOURCE: why"``."""

    def __init__(self, source: str | os.PathLike | None, why: str):
        self.source = None if source is None else os.fspath(source)
        self.why = why
        super().__init__(why if self.source is None else f"{self.source}: {why}")
