"""BVH reading and writing: any hierarchy, 3 or 6 channels in any order, LF or CRLF.

Position channels give a joint's translation relative to its parent and take
the place of its OFFSET (as in Blender's ``import_anim.bvh``); rotation
channels compose in the order listed (``Zrotation Yrotation Xrotation`` is
``Rz @ Ry @ Rx``). Values stay in file units and degrees; scaling to metres
happens in forward kinematics.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from dualgait.render.errors import DualgaitInputError
from dualgait.render.motion.rotations import euler_to_matrix

CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint hierarchy: names, parents (-1 for a root), offsets and channels."""

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    end_sites: tuple[tuple[int, np.ndarray], ...] = ()

    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def n_channels(self) -> int:
        return sum(len(c) for c in self.channels)

    @property
    def channel_starts(self) -> np.ndarray:
        """Index of each joint's first channel in a frame row."""
        return np.cumsum([0] + [len(c) for c in self.channels])[:-1]

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"joint {name!r} not in skeleton") from None

    def rotation_order(self, joint: int) -> str:
        """The joint's rotation axes in channel order, e.g. ``"ZYX"``."""
        return "".join(c[0] for c in self.channels[joint] if c.endswith("rotation"))

    def children(self, joint: int) -> list[int]:
        return [int(k) for k in np.flatnonzero(self.parents == joint)]

    def end_site_of(self, joint: int) -> np.ndarray | None:
        for parent, offset in self.end_sites:
            if parent == joint:
                return offset
        return None


@dataclass(eq=False)
class Motion:
    """A skeleton and its frames of raw channel values (file units, degrees)."""

    skeleton: Skeleton
    values: np.ndarray
    frame_time: float
    source: str | None = None
    dropped: tuple[int, ...] = field(default=())  # original frame indices removed as artefacts

    def __post_init__(self) -> None:
        self.values = np.asarray(self.values, dtype=float)
        self.frame_time = float(self.frame_time)
        if self.values.ndim != 2 or self.values.shape[1] != self.skeleton.n_channels:
            raise ValueError(f"values of shape {self.values.shape} do not fit "
                             f"{self.skeleton.n_channels} channels")

    @property
    def n_frames(self) -> int:
        return self.values.shape[0]

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def joint_values(self, joint: int) -> np.ndarray:
        """The (F, n) channel values of one joint."""
        start = self.skeleton.channel_starts[joint]
        return self.values[:, start:start + len(self.skeleton.channels[joint])]

    def local_rotations(self) -> np.ndarray:
        """Per-joint rotations relative to the parent, (F, J, 3, 3)."""
        sk = self.skeleton
        out = np.broadcast_to(np.eye(3), (self.n_frames, sk.n_joints, 3, 3)).copy()
        for j, chans in enumerate(sk.channels):
            cols = [n for n, c in enumerate(chans) if c.endswith("rotation")]
            if cols:
                out[:, j] = euler_to_matrix(self.joint_values(j)[:, cols], sk.rotation_order(j))
        return out

    def local_translations(self) -> np.ndarray:
        """Per-joint translations relative to the parent in file units, (F, J, 3)."""
        sk = self.skeleton
        out = np.broadcast_to(sk.offsets, (self.n_frames, sk.n_joints, 3)).copy()
        for j, chans in enumerate(sk.channels):
            vals = self.joint_values(j)
            for n, c in enumerate(chans):
                if c.endswith("position"):
                    out[:, j, "XYZ".index(c[0])] = vals[:, n]
        return out

    def take(self, frames: np.ndarray | slice) -> "Motion":
        """A new motion with only the given frames."""
        return Motion(self.skeleton, self.values[frames], self.frame_time, self.source, self.dropped)


class _Tokens:
    """Whitespace tokens of the hierarchy with the (1-based) line they sit on."""

    def __init__(self, lines: list[str], path: str):
        self.items = [(tok, n + 1) for n, line in enumerate(lines) for tok in line.split()]
        self.pos = 0
        self.path = path
        self.last_line = len(lines)

    def peek(self) -> tuple[str, int] | None:
        return self.items[self.pos] if self.pos < len(self.items) else None

    def next(self, what: str) -> tuple[str, int]:
        item = self.peek()
        if item is None:
            raise DualgaitInputError(self.path, f"unexpected end of file, expected {what}",
                                     self.last_line)
        self.pos += 1
        return item

    def expect(self, word: str) -> int:
        tok, line = self.next(repr(word))
        if tok.upper() != word.upper():
            raise DualgaitInputError(self.path, f"expected {word!r}, found {tok!r}", line)
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise DualgaitInputError(self.path, f"bad number {tok!r} in {what}", line) from None
        if not np.isfinite(value):
            raise DualgaitInputError(self.path, f"non-finite number {tok!r} in {what}", line)
        return value

    def name(self, keyword_line: int) -> str:
        """Every token left on the keyword's line, before any '{'."""
        parts = []
        while (item := self.peek()) is not None and item[1] == keyword_line and item[0] != "{":
            parts.append(item[0])
            self.pos += 1
        if not parts:
            raise DualgaitInputError(self.path, "joint without a name", keyword_line)
        return " ".join(parts)


def _parse_joint(tokens: _Tokens, parent: int, names: list, parents: list, offsets: list,
                 channels: list, end_sites: list) -> None:
    """Parse one ``{ OFFSET CHANNELS (JOINT | End Site)* }`` block after ROOT/JOINT name."""
    _, keyword_line = tokens.items[tokens.pos - 1]
    name = tokens.name(keyword_line)
    if name in names:
        raise DualgaitInputError(tokens.path, f"duplicate joint name {name!r}", keyword_line)
    index = len(names)
    names.append(name)
    parents.append(parent)
    tokens.expect("{")
    tokens.expect("OFFSET")
    offsets.append([tokens.number(f"OFFSET of {name}") for _ in range(3)])
    line = tokens.expect("CHANNELS")
    count = tokens.number(f"CHANNELS of {name}")
    if count not in (0, 1, 2, 3, 4, 5, 6):
        raise DualgaitInputError(tokens.path, f"joint {name!r} has {count:g} channels", line)
    chans = []
    for _ in range(int(count)):
        tok, tline = tokens.next(f"a channel name of {name}")
        canon = next((c for c in CHANNEL_NAMES if c.lower() == tok.lower()), None)
        if canon is None or canon in chans:
            why = "repeated" if canon else "unknown"
            raise DualgaitInputError(tokens.path, f"{why} channel {tok!r} for joint {name!r}", tline)
        chans.append(canon)
    channels.append(tuple(chans))
    while True:
        if tokens.peek() is None:
            raise DualgaitInputError(tokens.path, f"unbalanced braces: joint {name!r} (line "
                                     f"{keyword_line}) is not closed", tokens.last_line + 1)
        tok, line = tokens.next(f"'}}' closing joint {name!r}")
        key = tok.upper()
        if key == "}":
            return
        if key == "JOINT":
            _parse_joint(tokens, index, names, parents, offsets, channels, end_sites)
        elif key == "END":
            tokens.expect("Site")
            tokens.expect("{")
            tokens.expect("OFFSET")
            site = np.array([tokens.number(f"End Site OFFSET of {name}") for _ in range(3)])
            tokens.expect("}")
            end_sites.append((index, site))
        else:
            raise DualgaitInputError(tokens.path, f"unexpected {tok!r} in joint {name!r}", line)


def _motion_header(lines: list[str], start: int, path: str) -> tuple[int, float, int]:
    """Parse ``Frames:`` and ``Frame Time:``; return (frames, frame_time, first data line)."""
    n = start
    while n < len(lines) and not lines[n].strip():
        n += 1
    parts = lines[n].split() if n < len(lines) else []
    if len(parts) != 2 or parts[0].lower() != "frames:":
        raise DualgaitInputError(path, "expected 'Frames: N' after MOTION", n + 1)
    try:
        frames = int(parts[1])
    except ValueError:
        raise DualgaitInputError(path, f"bad frame count {parts[1]!r}", n + 1) from None
    n += 1
    parts = lines[n].split() if n < len(lines) else []
    if len(parts) != 3 or [p.lower() for p in parts[:2]] != ["frame", "time:"]:
        raise DualgaitInputError(path, "expected 'Frame Time: SECONDS' after Frames", n + 1)
    try:
        frame_time = float(parts[2])
    except ValueError:
        raise DualgaitInputError(path, f"bad frame time {parts[2]!r}", n + 1) from None
    if frames < 0 or not np.isfinite(frame_time) or frame_time <= 0:
        raise DualgaitInputError(path, "frame count must be >= 0 and frame time > 0", n + 1)
    return frames, frame_time, n + 1


def _motion_values(lines: list[str], first: int, frames: int, width: int, path: str) -> np.ndarray:
    """The frame rows as an (F, width) array, checking every row's count and numbers."""
    rows = [(n + 1, line.split()) for n, line in enumerate(lines[first:], start=first)]
    rows = [(n, r) for n, r in rows if r]
    if len(rows) < frames:
        raise DualgaitInputError(path, f"truncated: header says {frames} frames, "
                                 f"file has {len(rows)}", len(lines) + 1 if lines else 1)
    if len(rows) > frames:
        raise DualgaitInputError(path, f"header says {frames} frames, file has {len(rows)} rows",
                                 rows[frames][0])
    for n, r in rows:
        if len(r) != width:
            raise DualgaitInputError(path, f"frame row has {len(r)} values, the hierarchy "
                                     f"declares {width} channels", n)
    try:
        values = np.array([tok for _, r in rows for tok in r], dtype=float).reshape(frames, width)
    except ValueError:
        values = None
    if values is None or not np.isfinite(values).all():
        for n, r in rows:
            for tok in r:
                try:
                    ok = np.isfinite(float(tok))
                except ValueError:
                    ok = False
                if not ok:
                    raise DualgaitInputError(path, f"bad number {tok!r} in frame data", n)
    return values


def parse_bvh(text: str, path: str = "<string>") -> Motion:
    """Parse BVH text; raise :class:`DualgaitInputError` naming ``path`` and the line."""
    lines = text.splitlines()
    motion_at = next((n for n, line in enumerate(lines) if line.strip().upper() == "MOTION"), None)
    if not text.strip():
        raise DualgaitInputError(path, "empty file", 1)
    if motion_at is None:
        raise DualgaitInputError(path, "no MOTION section", len(lines))
    tokens = _Tokens(lines[:motion_at], path)
    tokens.expect("HIERARCHY")
    names, parents, offsets, channels, end_sites = [], [], [], [], []
    while tokens.peek() is not None:
        tokens.expect("ROOT")
        _parse_joint(tokens, -1, names, parents, offsets, channels, end_sites)
    if not names:
        raise DualgaitInputError(path, "hierarchy has no ROOT joint", motion_at + 1)
    skeleton = Skeleton(tuple(names), np.array(parents, dtype=int), np.array(offsets, dtype=float),
                        tuple(channels), tuple(end_sites))
    frames, frame_time, first = _motion_header(lines, motion_at + 1, path)
    values = _motion_values(lines, first, frames, skeleton.n_channels, path)
    return Motion(skeleton, values, frame_time, path)


def read_bvh(path: str | os.PathLike) -> Motion:
    """Read a BVH file (see :func:`parse_bvh`)."""
    path = os.fspath(path)
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError as err:
        raise DualgaitInputError(path, err.strerror or str(err)) from None
    return parse_bvh(text, path)


def format_bvh(motion: Motion) -> str:
    """BVH text of a motion; read back, every channel is within 1e-9 relative."""
    sk = motion.skeleton
    out = ["HIERARCHY"]

    def block(j: int, depth: int) -> None:
        pad = "\t" * depth
        out.append(f"{pad}{'ROOT' if sk.parents[j] < 0 else 'JOINT'} {sk.names[j]}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET " + " ".join(f"{v:.10g}" for v in sk.offsets[j]))
        out.append(f"{pad}\tCHANNELS {len(sk.channels[j])} " + " ".join(sk.channels[j]))
        for k in sk.children(j):
            block(k, depth + 1)
        for parent, site in sk.end_sites:
            if parent == j:
                out.extend([f"{pad}\tEnd Site", f"{pad}\t{{",
                            f"{pad}\t\tOFFSET " + " ".join(f"{v:.10g}" for v in site),
                            f"{pad}\t}}"])
        out.append(f"{pad}}}")

    for root in np.flatnonzero(sk.parents < 0):
        block(int(root), 0)
    out += ["MOTION", f"Frames: {motion.n_frames}", f"Frame Time: {motion.frame_time!r}"]
    buf = io.StringIO()
    if motion.n_frames:
        np.savetxt(buf, motion.values, fmt="%.10g", delimiter=" ")
    return "\n".join(out) + "\n" + buf.getvalue()


def write_bvh(motion: Motion, path: str | os.PathLike) -> None:
    """Write a BVH file atomically (a temporary file, then ``os.replace``)."""
    from dualgait.render.io import atomic_write_text

    if motion.skeleton.names != tuple(_ordered_names(motion.skeleton)):
        raise ValueError("joints must be in depth-first order to be written as BVH")
    atomic_write_text(path, format_bvh(motion))


def _ordered_names(sk: Skeleton) -> list[str]:
    order: list[str] = []

    def visit(j: int) -> None:
        order.append(sk.names[j])
        for k in sk.children(j):
            visit(k)

    for root in np.flatnonzero(sk.parents < 0):
        visit(int(root))
    return order
