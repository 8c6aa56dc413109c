"""Reusable argparse ``type=`` validators: a bad number is refused at parse time, by the flag's name.

argparse prefixes each message with ``argument --NAME:``; the CLI's main turns
it into the one line ``dualgait: error: argument --NAME: ...`` with status 2.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from typing import Callable

SEED_MAX = 2**32 - 1
#: Largest magnitude accepted for an angle in degrees (ten turns either way).
ANGLE_MAX_DEG = 3600.0


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def finite_float(text: str) -> float:
    """Any finite number (no nan, inf)."""
    return _number(text)


def float_in(lo: float, hi: float, lo_open: bool = False) -> Callable[[str], float]:
    """A finite number within [lo, hi] (or (lo, hi] with ``lo_open``)."""

    def check(text: str) -> float:
        value = _number(text)
        if value > hi or value < lo or (lo_open and value == lo):
            raise argparse.ArgumentTypeError(
                f"{text} is not within {'(' if lo_open else '['}{lo:g}, {hi:g}]")
        return value

    check.__name__ = f"float_in_{lo:g}_{hi:g}"
    return check


def positive_float(text: str) -> float:
    """A finite number > 0 (and at most 1e9)."""
    value = _number(text)
    if not 0 < value <= 1e9:
        raise argparse.ArgumentTypeError(f"{text} must be > 0 (and at most 1e9)")
    return value


def angle(text: str) -> float:
    """An angle in degrees: finite, within +-:data:`ANGLE_MAX_DEG`."""
    value = _number(text)
    if abs(value) > ANGLE_MAX_DEG:
        raise argparse.ArgumentTypeError(f"{text} degrees is beyond +-{ANGLE_MAX_DEG:g}")
    return value


def orbit(text: str) -> str:
    """``START_DEG:DEG_PER_S``: two finite angles; returned as given, for the renderer to parse."""
    parts = text.split(":")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"{text!r} is not START_DEG:DEG_PER_S")
    for part in parts:
        angle(part)
    return text


def int_in(lo: int, hi: int) -> Callable[[str], int]:
    """An integer within [lo, hi]."""

    def check(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{text} is not within {lo}..{hi}")
        return value

    check.__name__ = f"int_in_{lo}_{hi}"
    return check


seed = int_in(0, SEED_MAX)
seed.__doc__ = "A random seed, 0..2**32-1 (what numpy's generators accept)."
#: Shorthands used by several commands.
fps = float_in(0, 1000, lo_open=True)
count = int_in(1, 100_000)
views = int_in(1, 3600)


@dataclass(frozen=True)
class ParticleCost:
    """What one pose-and-view particle costs, for the ``--particles`` warning.

    Measured with alg3 on the test-sized model (8 gaits x 3 shapes x 12 views),
    113 frames, on a shared 2-core machine: 30 000 particles took 58 s and
    200 000 took 499 s (2.2e-5 s per particle and frame) with 172 MB more peak
    memory (about 0.9 kB per particle); below a few thousand particles the
    fixed cost per frame dominates.
    """

    warn_above: int = 20_000
    seconds_per_particle_frame: float = 2.2e-5
    bytes_per_particle: float = 0.9e3
    frames_assumed: int = 300


PARTICLE_COST = ParticleCost()


def particles(text: str) -> int:
    """Particle count 10..10**7; above :attr:`ParticleCost.warn_above` a warning with time and memory."""
    value = int_in(10, 10_000_000)(text)
    cost = PARTICLE_COST
    if value > cost.warn_above:
        secs = value * cost.seconds_per_particle_frame * cost.frames_assumed
        mem = value * cost.bytes_per_particle
        print(f"dualgait: warning: --particles {value} is expensive: about {secs / 60:.0f} min per "
              f"{cost.frames_assumed} frames (on 2 cores) and {mem / 2**30:.1f} GiB more memory",
              file=sys.stderr)
    return value
