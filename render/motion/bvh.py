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


#: Most frames a BVH file may hold unless lifted (``dualgait --max-frames`` or
#: ``$DUALGAIT_MAX_FRAMES``): about 14 minutes at 120 fps.
MAX_FRAMES = 100_000
#: Most joints a hierarchy may hold (CMU has 31, game rigs a few hundred).
MAX_JOINTS = 10_000
_ROWS_PER_CHUNK = 4096


def max_frames_limit() -> int:
    """The frame limit in force: ``$DUALGAIT_MAX_FRAMES`` if set, else :data:`MAX_FRAMES`."""
    try:
        return max(1, int(os.environ.get("DUALGAIT_MAX_FRAMES", MAX_FRAMES)))
    except ValueError:
        return MAX_FRAMES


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
        if not np.isfinite(value) or abs(value) > 1e9:
            raise DualgaitInputError(self.path, f"number {tok!r} in {what} is not finite or "
                                     "beyond 1e9", line)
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


@dataclass
class _Hierarchy:
    names: list = field(default_factory=list)
    parents: list = field(default_factory=list)
    offsets: list = field(default_factory=list)
    channels: list = field(default_factory=list)
    end_sites: list = field(default_factory=list)


def _joint_head(tokens: _Tokens, parent: int, h: _Hierarchy, seen: set) -> tuple[int, str, int]:
    """Parse ``NAME { OFFSET CHANNELS`` after ROOT/JOINT; return (index, name, keyword line)."""
    _, keyword_line = tokens.items[tokens.pos - 1]
    name = tokens.name(keyword_line)
    if name in seen:
        raise DualgaitInputError(tokens.path, f"duplicate joint name {name!r}", keyword_line)
    if len(h.names) >= MAX_JOINTS:
        raise DualgaitInputError(tokens.path, f"more than {MAX_JOINTS} joints", keyword_line)
    seen.add(name)
    index = len(h.names)
    h.names.append(name)
    h.parents.append(parent)
    tokens.expect("{")
    tokens.expect("OFFSET")
    h.offsets.append([tokens.number(f"OFFSET of {name}") for _ in range(3)])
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
    h.channels.append(tuple(chans))
    return index, name, keyword_line


def _parse_hierarchy(tokens: _Tokens) -> _Hierarchy:
    """Every ROOT block, with an explicit stack (any depth, no recursion limit)."""
    h, seen = _Hierarchy(), set()
    tokens.expect("HIERARCHY")
    while tokens.peek() is not None:
        tokens.expect("ROOT")
        stack = [_joint_head(tokens, -1, h, seen)]
        while stack:
            index, name, keyword_line = stack[-1]
            if tokens.peek() is None:
                raise DualgaitInputError(tokens.path, f"unbalanced braces: joint {name!r} (line "
                                         f"{keyword_line}) is not closed", tokens.last_line + 1)
            tok, line = tokens.next(f"'}}' closing joint {name!r}")
            key = tok.upper()
            if key == "}":
                stack.pop()
            elif key == "JOINT":
                stack.append(_joint_head(tokens, index, h, seen))
            elif key == "END":
                tokens.expect("Site")
                tokens.expect("{")
                tokens.expect("OFFSET")
                site = np.array([tokens.number(f"End Site OFFSET of {name}") for _ in range(3)])
                tokens.expect("}")
                h.end_sites.append((index, site))
            else:
                raise DualgaitInputError(tokens.path, f"unexpected {tok!r} in joint {name!r}", line)
    return h


class _Lines:
    """Numbered lines of a text stream, read one at a time."""

    def __init__(self, stream, path: str):
        self.stream, self.path, self.n = stream, path, 0

    def next(self) -> str | None:
        try:
            line = self.stream.readline()
        except UnicodeDecodeError as err:
            raise DualgaitInputError(self.path, f"not text in the declared encoding ({err.reason})",
                                     self.n + 1) from None
        if not line:
            return None
        self.n += 1
        if "\x00" in line:
            raise DualgaitInputError(self.path, "holds NUL bytes: not a BVH text file (UTF-16 "
                                     "without a byte-order mark, or binary)", self.n)
        return line

    def next_nonblank(self) -> str | None:
        while (line := self.next()) is not None and not line.strip():
            pass
        return line

    def at_end(self, look: int = 4096) -> bool:
        """Whether nothing but blanks follows (looking ``look`` characters ahead; on an error path)."""
        try:
            return not self.stream.read(look).strip()
        except UnicodeDecodeError:
            return False


def _motion_header(lines: _Lines, max_frames: int) -> tuple[int, float]:
    """Parse ``Frames:`` and ``Frame Time:``; return (frames, frame_time)."""
    path = lines.path
    line = lines.next_nonblank()
    parts = line.split() if line is not None else []
    if len(parts) != 2 or parts[0].lower() != "frames:":
        raise DualgaitInputError(path, "expected 'Frames: N' after MOTION", lines.n + 1)
    try:
        frames = int(parts[1])
    except ValueError:
        raise DualgaitInputError(path, f"bad frame count {parts[1]!r}", lines.n) from None
    if frames < 1:
        raise DualgaitInputError(path, f"holds no frames (Frames: {parts[1]})", lines.n)
    if frames > max_frames:
        raise DualgaitInputError(path, f"{frames} frames is more than the limit of {max_frames} "
                                 "(the max_frames limit; DUALGAIT_MAX_FRAMES=N lifts it)", lines.n)
    line = lines.next()
    parts = line.split() if line is not None else []
    if len(parts) != 3 or [p.lower() for p in parts[:2]] != ["frame", "time:"]:
        raise DualgaitInputError(path, "expected 'Frame Time: SECONDS' after Frames", lines.n + 1)
    try:
        frame_time = float(parts[2])
    except ValueError:
        raise DualgaitInputError(path, f"bad frame time {parts[2]!r}", lines.n) from None
    if not (np.isfinite(frame_time) and 1e-6 <= frame_time <= 60):
        raise DualgaitInputError(path, f"frame time {parts[2]} is not within 1e-6..60 s", lines.n)
    return frames, frame_time


def _motion_values(lines: _Lines, frames: int, width: int) -> np.ndarray:
    """The frame rows as an (F, width) array, read in chunks; every row's count and numbers checked."""
    path = lines.path
    values = np.empty((frames, width))
    filled = 0
    while filled < frames:
        chunk, where = [], []
        while len(chunk) < min(_ROWS_PER_CHUNK, frames - filled):
            line = lines.next()
            if line is None:
                raise DualgaitInputError(path, f"truncated: header says {frames} frames, file has "
                                         f"{filled + len(chunk)}", lines.n + 1)
            row = line.split()
            if not row:
                continue
            if len(row) != width:
                cut = len(row) < width and lines.at_end()
                raise DualgaitInputError(path, ("truncated: the last " if cut else "") +
                                         f"frame row has {len(row)} values, the hierarchy "
                                         f"declares {width} channels", lines.n)
            chunk.append(row)
            where.append(lines.n)
        try:
            block = np.array(chunk, dtype=float).reshape(len(chunk), width)
        except ValueError:
            block = None
        if block is None or not (np.isfinite(block).all() and (np.abs(block) <= 1e9).all()):
            for n, row in zip(where, chunk):
                for tok in row:
                    try:
                        ok = bool(np.isfinite(float(tok)) and abs(float(tok)) <= 1e9)
                    except ValueError:
                        ok = False
                    if not ok:
                        raise DualgaitInputError(path, f"bad number {tok!r} in frame data (not "
                                                 "finite, or beyond 1e9)", n)
        values[filled:filled + len(chunk)] = block
        filled += len(chunk)
    while (line := lines.next()) is not None:
        if line.strip():
            rest = 1 + sum(1 for extra in iter(lines.next, None) if extra.strip())
            raise DualgaitInputError(path, f"header says {frames} frames, file has "
                                     f"{frames + rest} rows", lines.n)
    return values


def _parse_stream(stream, path: str, max_frames: int | None) -> Motion:
    lines = _Lines(stream, path)
    hierarchy = []
    while (line := lines.next()) is not None and line.strip().upper() != "MOTION":
        hierarchy.append(line)
        if len(hierarchy) > 50 * MAX_JOINTS:
            raise DualgaitInputError(path, "no MOTION section within the hierarchy size limit",
                                     lines.n)
    if line is None:
        if not any(h.strip() for h in hierarchy):
            raise DualgaitInputError(path, "empty file", 1)
        raise DualgaitInputError(path, "no MOTION section", len(hierarchy))
    h = _parse_hierarchy(_Tokens(hierarchy, path))
    if not h.names:
        raise DualgaitInputError(path, "hierarchy has no ROOT joint", lines.n)
    skeleton = Skeleton(tuple(h.names), np.array(h.parents, dtype=int),
                        np.array(h.offsets, dtype=float).reshape(-1, 3), tuple(h.channels),
                        tuple(h.end_sites))
    frames, frame_time = _motion_header(lines, max_frames_limit() if max_frames is None else max_frames)
    values = _motion_values(lines, frames, skeleton.n_channels)
    return Motion(skeleton, values, frame_time, path)


def parse_bvh(text: str, path: str = "<string>", max_frames: int | None = None) -> Motion:
    """Parse BVH text; raise :class:`DualgaitInputError` naming ``path`` and the line.

    At most ``max_frames`` frames (default :func:`max_frames_limit`); numbers
    must be finite and within 1e9.
    """
    return _parse_stream(io.StringIO(text.removeprefix("\ufeff")), path, max_frames)


def read_bvh(path: str | os.PathLike, max_frames: int | None = None) -> Motion:
    """Read a BVH file (see :func:`parse_bvh`), streaming its frames in bounded memory.

    UTF-8 with or without a byte-order mark and UTF-16 with one are read;
    anything else that is not text is refused.
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            if not os.path.isfile(path):
                raise DualgaitInputError(path, "not a regular file")
            start = fh.read(4)
    except OSError as err:
        raise DualgaitInputError(path, err.strerror or str(err)) from None
    if start[:2] in (b"\xff\xfe", b"\xfe\xff"):
        encoding = "utf-16"
    elif start[:4] in (b"\x00\x00\xfe\xff", b"\xff\xfe\x00\x00"):
        encoding = "utf-32"
    else:
        encoding = "utf-8-sig"
    try:
        with open(path, encoding=encoding, errors="strict" if encoding != "utf-8-sig" else "replace",
                  newline=None) as stream:
            return _parse_stream(stream, path, max_frames)
    except OSError as err:
        raise DualgaitInputError(path, err.strerror or str(err)) from None


def format_bvh(motion: Motion) -> str:
    """BVH text of a motion; read back, every channel is within 1e-9 relative."""
    sk = motion.skeleton
    out = ["HIERARCHY"]
    # an explicit stack of (joint, depth, opening?) instead of recursion: any depth is written
    stack = [(int(r), 0, True) for r in np.flatnonzero(sk.parents < 0)][::-1]
    while stack:
        j, depth, opening = stack.pop()
        pad = "\t" * depth
        if not opening:
            for parent, site in sk.end_sites:
                if parent == j:
                    out.extend([f"{pad}\tEnd Site", f"{pad}\t{{",
                                f"{pad}\t\tOFFSET " + " ".join(f"{v:.10g}" for v in site),
                                f"{pad}\t}}"])
            out.append(f"{pad}}}")
            continue
        out.append(f"{pad}{'ROOT' if sk.parents[j] < 0 else 'JOINT'} {sk.names[j]}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET " + " ".join(f"{v:.10g}" for v in sk.offsets[j]))
        out.append(f"{pad}\tCHANNELS {len(sk.channels[j])} " + " ".join(sk.channels[j]))
        stack.append((j, depth, False))
        stack.extend((k, depth + 1, True) for k in sk.children(j)[::-1])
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
    stack = [int(r) for r in np.flatnonzero(sk.parents < 0)][::-1]
    while stack:
        j = stack.pop()
        order.append(sk.names[j])
        stack.extend(sk.children(j)[::-1])
    return order
