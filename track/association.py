"""Who is who: boxes followed by Kalman filters, assigned by scipy's Hungarian solver.

Each person is a constant-velocity Kalman filter on the box (centre column,
bottom row, width, height). Every frame the predicted boxes and the detected
ones are matched (:func:`assign`, by :func:`scipy.optimize.linear_sum_assignment`)
on a cost of distance (in the person's heights), size change and colour
(Bhattacharyya distance of hue-saturation histograms); leaving a person or a
detection unmatched has a cost too, so a cheap match is never traded for more
matches. A detection that covers the predicted boxes of two or more people is
a merge: they are flagged and carried by their predictions, and when they part
the colour term tells who is who. A match suddenly much taller than the person
is them joined by someone not followed (who came into view behind or in front
of them): flagged, and carried by the prediction until it parts or stays.
A person not found is flagged occluded and predicted until they reappear, or
dropped after ``max_missed_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from dualgait.track.checks import check_at_least, check_integers, check_positive, check_share
from scipy.optimize import linear_sum_assignment

FLAG_MERGED = "merged with another person"
FLAG_OCCLUDED = "occluded (not seen; predicted)"
FLAG_EDGE = "cut by the image edge"
FLAG_LIGHTING = "lighting change"
FLAG_SIZE = "size not one whole person"
HIST_BINS = (12, 4)  # hue, saturation


@dataclass(frozen=True)
class AssociationSettings:
    """Gates and weights of the frame-to-frame assignment."""

    gate: float = 0.8  # a match may be at most this many heights from the prediction ...
    gate_growth: float = 1.5  # ... plus this many per second the person went unseen
    size_weight: float = 1.0  # cost per unit of |log| height ratio
    colour_weight: float = 0.6  # cost per unit of Bhattacharyya distance
    max_cost: float = 1.5  # no match above this cost
    merge_cover: float = 0.6  # a detection covering this share of two predicted boxes merges them
    same_size: float = 0.6  # ... when the shorter is at least this share of the taller's height
    max_missed_s: float = 2.0  # a person unseen this long is dropped
    min_hits: int = 3  # matches before a new person is kept
    hist_memory: float = 0.9  # weight of the old colour model when a clean view updates it
    max_growth: float = 1.35  # a match this much taller than the person is them joined with someone
    grown_accept_s: float = 1.0  # ... unless it stays that tall this long: then it is them
    height_memory_s: float = 2.0  # the person is as tall as their tallest match this recent

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first setting out of range."""
        check_positive(self, "gate", "max_cost", "max_missed_s")
        check_at_least(self, 0, "gate_growth", "size_weight", "colour_weight", "grown_accept_s",
                       "height_memory_s")
        if not (np.isfinite(self.max_growth) and self.max_growth > 1):
            raise ValueError(f"max_growth must be a ratio above 1, not {self.max_growth!r}")
        check_share(self, "merge_cover", "same_size", "hist_memory")
        check_integers(self, 1, "min_hits")


def colour_histogram(bgr: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """A normalized hue-saturation histogram of the masked pixels of a BGR crop."""
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    hist = cv2.calcHist([hsv], [0, 1], mask.astype(np.uint8), list(HIST_BINS), [0, 180, 0, 256])
    total = float(hist.sum())
    return (hist / total).ravel().astype(np.float32) if total > 0 else \
        np.full(int(np.prod(HIST_BINS)), 1 / np.prod(HIST_BINS), np.float32)


def bhattacharyya(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Bhattacharyya distances between histograms (n, k) and (m, k), in [0, 1]."""
    bc = np.sqrt(a)[:, None, :] * np.sqrt(b)[None, :, :]
    return np.sqrt(np.clip(1 - bc.sum(-1), 0, 1))


def _kalman_matrices(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant velocity of the centre column and the feet; width and height as random walks."""
    F = np.eye(6)
    F[:2, 4:] = np.eye(2) * dt
    H = np.eye(4, 6)
    return F, H


@dataclass
class Track:
    """One followed person: Kalman state, colour model and the per-frame record."""

    id: int
    x: np.ndarray  # (6,) centre column, bottom row, width, height; the first two's rates per second
    P: np.ndarray  # (6, 6)
    hist: np.ndarray
    hits: int = 1
    missed: int = 0  # frames not found at all (dropped after max_missed_s)
    unseen: int = 0  # frames without a measurement (not found, or merged): the gate widens
    grown: int = 0  # frames matched to a detection too tall for them since their last clean match
    frames: list[int] = field(default_factory=list)
    boxes: list[np.ndarray] = field(default_factory=list)  # (x, y, w, h) full-size pixels
    velocity: list[np.ndarray] = field(default_factory=list)  # (vx, vy) of the centre and feet, px/s
    flags: list[list[str]] = field(default_factory=list)
    detections: list[int] = field(default_factory=list)  # index of the frame's detection, -1: none

    def box(self) -> np.ndarray:
        return box_of(self.x)


def box_of(x: np.ndarray) -> np.ndarray:
    """The (x, y, w, h) box of a Kalman state (centre column, bottom row, width, height, ...)."""
    cx, bottom, w, h = x[:4]
    return np.array([cx - w / 2, bottom - h, w, h])


# Process noise, in the person's heights per sqrt(second): box position and size, then the speed
# (a walker starts, stops and turns within a second or two).
_STATE_NOISE = np.array([0.16, 0.16, 0.16, 0.16, 1.6, 1.6])


def _state_noise(h: float, dt: float) -> np.ndarray:
    return np.diag((_STATE_NOISE * h) ** 2 * dt)


def _measure_noise(h: float) -> np.ndarray:
    return np.diag((np.array([0.04, 0.04, 0.08, 0.06]) * h) ** 2)


def covered(inner: np.ndarray, outer: np.ndarray) -> np.ndarray:
    """Share of each box ``inner`` (n, 4) inside each box ``outer`` (m, 4): (n, m)."""
    x0 = np.maximum(inner[:, None, 0], outer[None, :, 0])
    y0 = np.maximum(inner[:, None, 1], outer[None, :, 1])
    x1 = np.minimum(inner[:, None, 0] + inner[:, None, 2], outer[None, :, 0] + outer[None, :, 2])
    y1 = np.minimum(inner[:, None, 1] + inner[:, None, 3], outer[None, :, 1] + outer[None, :, 3])
    area = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    return area / np.maximum(inner[:, None, 2] * inner[:, None, 3], 1e-9)


def assign(cost: np.ndarray, unmatched: float) -> list[tuple[int, int]]:
    """The (row, column) pairs of least total cost when leaving a row and a column unmatched
    costs ``unmatched`` (half for each): no pair costs more, and no cheap pair is given up for
    more pairs (as a matching of as many rows as possible would, gated pairs made merely costly).

    Infinite costs are never paired. Solved by :func:`scipy.optimize.linear_sum_assignment` on the
    matrix padded with a dummy column per row and a dummy row per column.
    """
    n, m = cost.shape
    if n == 0 or m == 0:
        return []
    barred = 1e6 + 4 * unmatched * (n + m)  # more than leaving everything unmatched
    padded = np.full((n + m, n + m), barred)
    padded[:n, :m] = np.where(np.isfinite(cost), cost, barred)
    padded[np.arange(n), m + np.arange(n)] = unmatched / 2
    padded[n + np.arange(m), np.arange(m)] = unmatched / 2
    padded[n:, m:] = 0.0
    rows, cols = linear_sum_assignment(padded)
    return [(int(i), int(j)) for i, j in zip(rows, cols)
            if i < n and j < m and np.isfinite(cost[i, j])]


class MultiPersonTracker:
    """Frame-by-frame association of detected boxes with people; :meth:`step` per frame."""

    def __init__(self, fps: float, settings: AssociationSettings = AssociationSettings()):
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be positive, not {fps}")
        settings.validate()
        self.fps = float(fps)
        self.settings = settings
        self.F_, self.H_ = _kalman_matrices(1 / self.fps)
        self.active_: list[Track] = []
        self.finished_: list[Track] = []
        self.next_id_ = 1

    def _ahead(self, x: np.ndarray) -> np.ndarray:
        """The state ``x`` one frame on."""
        x = self.F_ @ x
        x[2:4] = np.maximum(x[2:4], 2.0)  # a box keeps a size
        return x

    def _predict(self, t: Track) -> None:
        t.x = self._ahead(t.x)
        t.P = self.F_ @ t.P @ self.F_.T + _state_noise(t.x[3], 1 / self.fps)

    def _update(self, t: Track, box: np.ndarray) -> None:
        z = np.array([box[0] + box[2] / 2, box[1] + box[3], box[2], box[3]])
        S = self.H_ @ t.P @ self.H_.T + _measure_noise(t.x[3])
        K = t.P @ self.H_.T @ np.linalg.inv(S)
        t.x = t.x + K @ (z - self.H_ @ t.x)
        t.P = (np.eye(6) - K @ self.H_) @ t.P

    def _new(self, box: np.ndarray, hist: np.ndarray) -> Track:
        x = np.zeros(6)
        x[:4] = [box[0] + box[2] / 2, box[1] + box[3], box[2], box[3]]
        P = np.diag(np.r_[np.full(4, 0.1 * box[3]), np.full(2, 1.0 * box[3])] ** 2)
        track = Track(self.next_id_, x, P, hist.copy())
        self.next_id_ += 1
        return track

    def forecast(self) -> np.ndarray:
        """(k, 4) boxes (x, y, w, h) where the established people are predicted in the next frame,
        the state unchanged."""
        return np.array([box_of(self._ahead(t.x)) for t in self.active_
                         if t.hits >= self.settings.min_hits], float).reshape(-1, 4)

    def costs(self, boxes: np.ndarray, hists: np.ndarray) -> np.ndarray:
        """Assignment cost of each active person (rows) to each detection (columns); inf: gated."""
        s = self.settings
        if not self.active_ or len(boxes) == 0:
            return np.zeros((len(self.active_), len(boxes)))
        pred = np.array([t.box() for t in self.active_])
        h = pred[:, 3:4]
        centre_p = pred[:, :2] + pred[:, 2:] / 2
        centre_d = boxes[:, :2] + boxes[:, 2:] / 2
        dist = np.linalg.norm(centre_p[:, None] - centre_d[None], axis=-1) / h
        size = np.abs(np.log(boxes[None, :, 3] / h))
        colour = bhattacharyya(np.array([t.hist for t in self.active_]), hists)
        cost = dist + s.size_weight * size + s.colour_weight * colour
        missed = np.array([t.unseen for t in self.active_])[:, None]
        gated = (dist > s.gate + s.gate_growth * missed / self.fps) | (cost > s.max_cost)
        return np.where(gated, np.inf, cost)

    def step(self, frame: int, boxes: np.ndarray, hists: np.ndarray, flags: list[list[str]],
             common: list[str] | None = None) -> None:
        """Advance to ``frame`` with its detections (boxes (n, 4), histograms, flags per box).

        ``common`` flags (a lighting change) apply to everyone and withhold every
        detection: people are then carried by their predictions.
        """
        s = self.settings
        boxes = np.asarray(boxes, float).reshape(-1, 4)
        for t in self.active_:
            self._predict(t)
        if common:
            boxes, hists, flags = boxes[:0], hists[:0], []
        pred = np.array([t.box() for t in self.active_]).reshape(-1, 4)
        cover = covered(pred, boxes) if len(pred) and len(boxes) else np.zeros((len(pred), len(boxes)))
        # detections holding two established people of about the same size (a reflection or a
        # fragment below someone is not a second person)
        held = cover >= s.merge_cover
        sizes = np.array([t.x[3] for t in self.active_])
        established = np.array([t.hits >= s.min_hits for t in self.active_], bool)
        multi = np.zeros(len(boxes), bool)
        for j in np.flatnonzero(held.sum(axis=0) >= 2):
            h = sizes[held[:, j] & established]
            multi[j] = len(h) >= 2 and np.sort(h)[-2] >= s.same_size * h.max()
        cost = self.costs(boxes, hists)
        match = dict(assign(cost, s.max_cost))
        claimed = set(match.values())
        for i, t in enumerate(self.active_):
            j = match.get(i)
            merged_into = np.flatnonzero(multi & (cover[i] >= s.merge_cover)) if len(boxes) else []
            if j is None and len(merged_into):
                j = int(merged_into[0])
            if j is not None and multi[j]:
                self._carry(t, frame, -1, [FLAG_MERGED] + list(common or []))
                claimed.add(j)
                continue
            if j is None:
                self._carry(t, frame, -1, [FLAG_OCCLUDED] + list(common or []), found=False)
                continue
            if t.hits >= s.min_hits and boxes[j, 3] > s.max_growth * self._tallest(t, frame) \
                    and t.grown < s.grown_accept_s * self.fps:
                t.grown += 1
                self._carry(t, frame, j, list(flags[j]) + [FLAG_SIZE], boxes[j])
                continue
            t.grown = 0
            self._update(t, boxes[j])
            t.hits += 1
            t.missed = t.unseen = 0
            if not flags[j]:
                t.hist = s.hist_memory * t.hist + (1 - s.hist_memory) * hists[j]
            self._record(t, frame, j, list(flags[j]), boxes[j])
        for j in range(len(boxes)):
            if j not in claimed:
                t = self._new(boxes[j], hists[j])
                self._record(t, frame, j, list(flags[j]), boxes[j])
                self.active_.append(t)
        max_missed = max(1, round(s.max_missed_s * self.fps))
        alive = []
        for t in self.active_:
            (self.finished_ if t.missed > max_missed else alive).append(t)
        self.active_ = alive

    def _carry(self, t: Track, frame: int, detection: int, flags: list[str],
               box: np.ndarray | None = None, *, found: bool = True) -> None:
        """Carry ``t`` by its prediction this frame: merged with someone, joined by someone not
        followed (``found``: it is there, not dropped), or not found at all."""
        t.missed = 0 if found else t.missed + 1
        t.unseen += 1
        self._record(t, frame, detection, flags, box)

    def _tallest(self, t: Track, frame: int) -> float:
        """The person's predicted height, or the tallest they were matched at within the last
        ``height_memory_s`` if taller (a part seen for a while, legs hidden, shrinks the filter's)."""
        since = frame - self.settings.height_memory_s * self.fps
        tallest = t.x[3]
        for f, box, d, flags in zip(reversed(t.frames), reversed(t.boxes), reversed(t.detections),
                                    reversed(t.flags)):
            if f < since:
                break
            if d >= 0 and FLAG_SIZE not in flags:
                tallest = max(tallest, box[3])
        return tallest

    def _record(self, t: Track, frame: int, detection: int, flags: list[str],
                box: np.ndarray | None = None) -> None:
        t.frames.append(frame)
        t.boxes.append(t.box() if box is None else np.asarray(box, float))
        t.velocity.append(t.x[4:6].copy())
        t.flags.append(flags)
        t.detections.append(detection)

    def tracks(self) -> list[Track]:
        """Every person followed for at least ``min_hits`` matches, trailing unseen frames cut."""
        out = []
        for t in self.finished_ + self.active_:
            if t.hits < self.settings.min_hits:
                continue
            last = max(i for i, d in enumerate(t.detections) if d >= 0 or FLAG_MERGED in t.flags[i])
            for name in ("frames", "boxes", "velocity", "flags", "detections"):
                setattr(t, name, getattr(t, name)[:last + 1])
            out.append(t)
        return sorted(out, key=lambda t: (t.frames[0], t.id))
