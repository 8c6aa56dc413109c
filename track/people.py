"""People in a static-camera video: found, confirmed, followed under an identity, one Observation each.

:func:`find_people` reads a video twice: :func:`track.background.prepass`
refuses a moving camera and seeds the background; then every frame's
foreground (shadows and lighting changes removed) is cut into person-sized
candidates (fragments of one body, e.g. split by a post, are joined; two people
the association predicts in one are kept apart, :func:`split_merged`), each cut
out again at the video's full size (:mod:`track.refine`), and
:class:`track.association.MultiPersonTracker` follows them. A followed track
is kept as a person when it is upright, of a size plausible for its image
row (a ground model, height against foot row, fitted on all tracks), walks
(it crosses at least half its height) or OpenCV's HOG people detector,
shipped with OpenCV, finds a person in its crops. Frames in which a person
is merged, occluded, cut by the image edge, of an implausible size or under
a lighting change are flagged; :meth:`People.observation` gives the masks of
one person with those frames flagged, for the tracker to bridge.
"""

from __future__ import annotations

import json
import os
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from dualgait.render.errors import DualgaitInputError
from dualgait.render.io import atomic_imwrite, atomic_write_text
from dualgait.track.association import (
    FLAG_EDGE,
    FLAG_LIGHTING,
    FLAG_MERGED,
    FLAG_SIZE,
    HIST_BINS,
    AssociationSettings,
    MultiPersonTracker,
    Track,
    colour_histogram,
    covered,
)
from dualgait.track.background import (
    BackgroundModel,
    BackgroundSettings,
    channel_quartiles,
    prepass,
    shrink,
    video_frames,
)
from dualgait.track.blas import one_blas_thread
from dualgait.track.horizon import CameraElevation, HorizonSettings, estimate_elevation
from dualgait.track.observe import ImageSource, Observation, check_silhouette, video_rotation_deg
from dualgait.track.placement import check_focal
from dualgait.track.refine import FullSizeCutter, RefineSettings

HIST_SIZE = int(np.prod(HIST_BINS))


@dataclass(frozen=True)
class PeopleSettings:
    """What a person is, in shares of the image or of the person's own height."""

    min_area: float = 0.0006  # of the image: smaller foreground parts are noise
    min_height: float = 0.04  # of the image height: a smaller candidate is not a person
    join_gap: float = 0.3  # parts this many heights apart, one above the other, are one body
    join_overlap: float = 0.3  # ... when they overlap by this share of the narrower one's width
    side_gap_px: int = 3  # parts side by side this close (working pixels), overlapping in rows, too
    min_aspect: float = 1.2  # a standing or walking person is at least this much taller than wide
    size_range: tuple[float, float] = (0.65, 1.45)  # height / the ground model's, one whole person
    person_size_range: tuple[float, float] = (0.6, 1.6)  # a person's median of that ratio
    min_walk: float = 0.5  # a person crosses at least this many of their heights ...
    min_hog: float = 0.5  # ... or HOG finds a person in this share of their crops
    min_seconds: float = 1.0  # shorter tracks are not listed
    crop_every_s: float = 0.5  # a colour crop of each person this often (HOG, contact sheet)
    edge_px: int = 2  # a box this close to the border (working pixels) is cut by the edge
    split_cover: float = 0.4  # a followed person predicted this much inside a candidate is in it
    split_valley: float = 0.25  # two people in one are cut apart at a column this empty (of the
    # fuller column on either side) between their predicted centres ...
    split_height: float = 0.7  # ... when each part is at least this share of its predicted height
    stack_overlap: float = 0.5  # people predicted sharing this share of the narrower one's columns
    # stand one behind the other: cut at a row between them, not a column
    grow_side: float = 0.15  # a person grows into weak foreground this far (of its height) each side,
    grow_up: float = 0.05  # ... above its head,
    grow_feet: float = 0.12  # ... and not in its lowest rows (a cast shadow lies at the feet)
    sheet_frames: int = 4
    refine: RefineSettings | None = RefineSettings()  # None: the working masks, scaled up
    horizon: HorizonSettings = HorizonSettings()  # the camera's elevation from the people
    background: BackgroundSettings = BackgroundSettings()
    association: AssociationSettings = AssociationSettings()


@dataclass(frozen=True)
class PackedMask:
    """A boolean crop stored as deflated bits: a long video's full-size silhouettes, a few hundred
    bytes each, stay small in memory (as bits alone, a 1080p walker's take 20 KB a frame).
    ``origin``: the full-size frame's pixel (x, y) at its top left, or None for a working-size
    crop of its person's box."""

    shape: tuple[int, int]
    bits: bytes
    origin: tuple[int, int] | None = None

    @classmethod
    def pack(cls, mask: np.ndarray, origin: tuple[int, int] | None = None) -> "PackedMask":
        return cls(mask.shape, zlib.compress(np.packbits(mask, axis=None).tobytes(), 1), origin)

    def unpack(self) -> np.ndarray:
        bits = np.frombuffer(zlib.decompress(self.bits), np.uint8)
        return np.unpackbits(bits, count=self.shape[0] * self.shape[1]).reshape(self.shape).astype(bool)


@dataclass
class Person:
    """One person's record: frames, full-size boxes (x, y, w, h), flags, image motion."""

    id: int
    frames: np.ndarray  # (n,) video frame numbers, consecutive
    boxes: np.ndarray  # (n, 4)
    velocity: np.ndarray  # (n, 2) centre column and foot row rates (Kalman), pixels per second
    flags: list[list[str]]
    hog_share: float
    crops: list[np.ndarray] = field(default_factory=list, repr=False)  # BGR, for the contact sheet
    masks: list[PackedMask | None] = field(default_factory=list, repr=False)  # per frame (see PackedMask)

    @property
    def usable(self) -> np.ndarray:
        return np.array([not f for f in self.flags], dtype=bool)

    @property
    def pixel_height(self) -> float:
        ok = self.usable
        return float(np.median(self.boxes[ok if ok.any() else slice(None), 3]))

    def image_motion(self, fps: float) -> dict:
        """Direction across the image and growth (toward the camera) over the usable frames."""
        ok = self.usable if self.usable.sum() >= 2 else np.ones(len(self.frames), bool)
        t = self.frames[ok] / fps
        foot = self.boxes[ok, 0] + self.boxes[ok, 2] / 2, self.boxes[ok, 1] + self.boxes[ok, 3]
        vx, vy, vh = ((np.polyfit(t, v, 1)[0] if np.ptp(t) > 0 else 0.0)
                      for v in (foot[0], foot[1], self.boxes[ok, 3]))
        return {"direction": "left to right" if vx >= 0 else "right to left",
                "speed_px_s": [round(float(vx), 2), round(float(vy), 2)],
                "height_change_per_s": round(float(vh / max(self.pixel_height, 1)), 4),
                "heights_per_s": round(float(np.hypot(vx, vy) / max(self.pixel_height, 1)), 3)}

    def record(self, fps: float) -> dict:
        return {"id": self.id, "first_frame": int(self.frames[0]), "last_frame": int(self.frames[-1]),
                "usable_frames": int(self.usable.sum()), "pixel_height": round(self.pixel_height, 1),
                "hog_share": round(self.hog_share, 3), "image_motion": self.image_motion(fps),
                "frames": [{"frame": int(f), "box": [round(float(v), 1) for v in b],
                            "foot": [round(float(b[0] + b[2] / 2), 1), round(float(b[1] + b[3]), 1)],
                            "velocity_px_s": [round(float(v), 1) for v in vel],
                            "height_rate_px_s": round(float(g), 1), "flags": fl}
                           for f, b, vel, g, fl in zip(self.frames, self.boxes, self.velocity,
                                                       self.height_rate(fps), self.flags)]}

    def silhouette_box(self, i: int) -> tuple[int, int, int, int]:
        """Whole-pixel x, y, w, h of frame ``i``'s silhouette in the video: where it was cut out
        at full size, else its box."""
        m = self.masks[i]
        if m is not None and m.origin is not None:
            return (*m.origin, m.shape[1], m.shape[0])
        x, y, w, h = self.boxes[i]
        return round(x), round(y), max(1, round(w)), max(1, round(h))

    def silhouette_boxes(self) -> np.ndarray:
        """(n, 4) :meth:`silhouette_box` of every frame."""
        return np.array([self.silhouette_box(i) for i in range(len(self.frames))], int).reshape(-1, 4)

    def silhouette(self, i: int) -> np.ndarray | None:
        """The person's mask in frame ``i`` (of :attr:`frames`) at full size, the shape of its
        :meth:`silhouette_box`."""
        m = self.masks[i]
        if m is None:
            return None
        if m.origin is not None:  # cut out at full size
            return m.unpack()
        bw, bh = self.silhouette_box(i)[2:]
        return cv2.resize(m.unpack().astype(np.uint8) * 255, (int(bw), int(bh)),
                          interpolation=cv2.INTER_LINEAR) > 127

    def frame_mask(self, i: int, size: tuple[int, int]) -> np.ndarray:
        """The person's mask in frame ``i`` pasted into a full frame of ``size`` (w, h)."""
        out = np.zeros((size[1], size[0]), bool)
        sil = self.silhouette(i)
        if sil is not None:
            x0, y0 = self.silhouette_box(i)[:2]
            paste(out, sil, x0, y0)
        return out

    def height_rate(self, fps: float, window_s: float = 1.0) -> np.ndarray:
        """Per frame, the rate (px/s) at which the usable boxes grow (toward the camera) over ~1 s."""
        ok = self.usable if self.usable.sum() >= 2 else np.ones(len(self.frames), bool)
        h = np.interp(self.frames, self.frames[ok], self.boxes[ok, 3])
        k = max(1, round(window_s * fps))
        smooth = np.convolve(np.pad(h, k, mode="edge"), np.ones(2 * k + 1) / (2 * k + 1), "valid")
        return np.gradient(smooth) * fps if len(h) > 1 else np.zeros(len(h))


@dataclass
class People:
    """Everyone found in a video, and what is needed to hand one of them to the tracker."""

    source: str
    fps: float
    size: tuple[int, int]
    n_frames: int
    scale: float
    people: list[Person]
    lighting_frames: list[int]
    ground: tuple[float, float]  # height = a + b * foot row (full-size pixels)
    sheet_frames: list[tuple[int, np.ndarray]] = field(default_factory=list, repr=False)
    others: list[Person] = field(default_factory=list, repr=False)  # followed, not taken for people
    camera_elevation: CameraElevation | None = None  # how far the camera looks down, as the people
    # measure it (track.horizon); None where the scene does not decide it

    def ids(self) -> list[int]:
        return [p.id for p in self.people]

    def person(self, person_id: int) -> Person:
        """A listed person by id (or one of :attr:`others`, which only a region picks)."""
        for p in self.people + self.others:
            if p.id == person_id:
                return p
        raise ValueError(f"person_id {person_id} is not one of {self.ids()}")

    def default_person(self) -> Person:
        """The person with the most usable frames."""
        if not self.people:
            raise DualgaitInputError(self.source, "no person found in the video")
        return max(self.people, key=lambda p: (int(p.usable.sum()), -p.id))

    def person_in(self, roi: tuple[float, float, float, float], frame: int | None = None) -> Person:
        """The person inside ``roi`` (x, y, w, h): in video ``frame`` (the one whose box there,
        or in their frame nearest to it within a second, overlaps the region most), or else in
        the earliest usable frame in which someone is, most inside first.

        The region is the user's word that someone is there: if no listed person is, a region
        followed through the video but not taken for a person (:attr:`others`, e.g. of a size
        the scene's ground model does not expect) is.
        """
        x, y, w, h = roi
        if not (w > 0 and h > 0):
            raise ValueError(f"roi needs a positive width and height, not {roi}")
        def search(people: list[Person]) -> Person | None:
            return _in_region(people, roi) if frame is None else _at_frame(people, roi, frame, self.fps)

        found = search(self.people) or search(self.others)
        if found is None:
            at = "" if frame is None else f" at frame {frame}"
            raise DualgaitInputError(self.source, f"no person in the region {x:g} {y:g} {w:g} {h:g}{at}")
        return found

    def observation(self, person_id: int) -> Observation:
        """One person's silhouettes from their first to last frame, in a window that follows them.

        The window's size is fixed (the person's largest usable silhouette
        box with a margin); each silhouette is placed with its feet at the
        same spot, so the uncalibrated tracker crops it by its extent as
        usual. Flagged frames are empty and carry the reason; ``origin`` says
        where each window lies in the video.
        """
        p = self.person(person_id)
        ok = p.usable
        boxes = p.silhouette_boxes()
        ref = boxes[ok] if ok.any() else boxes
        wh, ww = int(np.ceil(ref[:, 3].max() * 1.25)) + 8, int(np.ceil(max(ref[:, 2].max(),
                                                                            0.8 * ref[:, 3].max()) * 1.4)) + 8
        masks = np.zeros((len(p.frames), wh, ww), dtype=bool)
        flags: dict[int, str] = {}
        sizes = boxes[:, 2:]
        corners = np.column_stack([ww // 2 - sizes[:, 0] // 2, wh - 4 - sizes[:, 1]])
        for i in range(len(p.frames)):
            if p.flags[i] or p.masks[i] is None:
                flags[i] = "; ".join(p.flags[i]) or "no silhouette"
                continue
            paste(masks[i], p.silhouette(i), int(corners[i, 0]), int(corners[i, 1]))
            if (why := check_silhouette(masks[i])) is not None:
                flags[i] = why
        origin = ImageSource(self.source, "video", tuple(self.size), p.frames.copy(),
                             boxes[:, :2] - corners, video_rotation_deg(self.source),
                             np.column_stack([p.boxes[:, :2], p.boxes[:, :2] + p.boxes[:, 2:]]),
                             static_camera=True)  # find_people refuses a moving camera
        return Observation(masks, self.fps, flags, f"{self.source} (person {person_id})", origin=origin)

    def to_json(self) -> dict:
        return {"video": self.source, "fps": self.fps, "size": list(self.size),
                "n_frames": self.n_frames, "lighting_frames": self.lighting_frames,
                "ground": {"height_px": "a + b * foot_row", "a": round(self.ground[0], 3),
                           "b": round(self.ground[1], 5)},
                "camera_elevation": None if self.camera_elevation is None else self.camera_elevation.record(),
                "people": [p.record(self.fps) for p in self.people]}

    def save(self, out: str | os.PathLike) -> None:
        """``people.json`` and the contact sheet ``people.png`` into folder ``out``."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "people.json", json.dumps(self.to_json(), indent=1) + "\n")
        atomic_imwrite(out / "people.png", contact_sheet(self))


def paste(canvas: np.ndarray, patch: np.ndarray, x0: int, y0: int) -> None:
    """Write ``patch`` into ``canvas`` with its pixel (0, 0) at (x0, y0), clipped to the canvas."""
    sy, sx = max(0, -y0), max(0, -x0)
    ey = min(patch.shape[0], canvas.shape[0] - y0)
    ex = min(patch.shape[1], canvas.shape[1] - x0)
    if ey > sy and ex > sx:
        canvas[y0 + sy:y0 + ey, x0 + sx:x0 + ex] = patch[sy:ey, sx:ex]


def _in_region(people: list[Person], roi: tuple[float, float, float, float]) -> Person | None:
    """Of ``people``, the one at least half inside ``roi`` earliest (the most inside first)."""
    best = None
    for p in people:
        ok = np.flatnonzero(p.usable)
        if not len(ok):
            continue
        inside = _overlap(p.boxes[ok], roi)
        hits = np.flatnonzero(inside >= 0.5)
        if len(hits):
            key = (int(p.frames[ok[hits[0]]]), -float(inside[hits[0]]))
            best = min(best, (key, p), key=lambda k: k[0]) if best else (key, p)
    return best[1] if best else None


def _overlap(boxes: np.ndarray, roi: tuple[float, float, float, float], smaller: bool = False) -> np.ndarray:
    """Share of each (x, y, w, h) box inside ``roi`` (``smaller``: of the smaller of the two)."""
    x, y, w, h = roi
    ix = np.clip(np.minimum(boxes[:, 0] + boxes[:, 2], x + w) - np.maximum(boxes[:, 0], x), 0, None)
    iy = np.clip(np.minimum(boxes[:, 1] + boxes[:, 3], y + h) - np.maximum(boxes[:, 1], y), 0, None)
    area = boxes[:, 2] * boxes[:, 3]
    return ix * iy / np.maximum(np.minimum(area, w * h) if smaller else area, 1e-9)


def _at_frame(people: list[Person], roi: tuple[float, float, float, float], frame: int,
              fps: float) -> Person | None:
    """Of ``people``, the one whose box in ``frame`` overlaps ``roi`` most, by at least half of
    the smaller of the two; a person first or last seen within a second of ``frame`` counts with
    their nearest box carried there at their velocity."""
    best, best_share = None, 0.5
    for p in people:
        i = int(np.argmin(np.abs(p.frames - frame)))
        gap = frame - int(p.frames[i])
        if abs(gap) <= fps:
            box = p.boxes[i:i + 1].copy()
            box[0, 0] += p.velocity[i, 0] * gap / fps
            box[0, 1] += p.velocity[i, 1] * gap / fps
            share = float(_overlap(box, roi, smaller=True)[0])
            if share >= best_share:
                best, best_share = p, share
    return best


def _joined_parts(stats: np.ndarray, s: PeopleSettings, predicted: np.ndarray | None = None) -> np.ndarray:
    """Group label of each part: parts one above the other, or side by side and touching, join,
    unless they lie in two different people's ``predicted`` boxes (one behind the other, seen
    from above; two side by side)."""
    n = len(stats)
    x, y, w, h = (stats[:, k].astype(float) for k in range(4))
    ox = np.minimum(x[:, None] + w[:, None], x + w) - np.maximum(x[:, None], x)  # column overlap
    oy = np.minimum(y[:, None] + h[:, None], y + h) - np.maximum(y[:, None], y)  # row overlap
    tall = np.maximum(h[:, None], h)
    above = (ox >= s.join_overlap * np.minimum(w[:, None], w)) & (-oy <= s.join_gap * tall)
    beside = (-ox <= s.side_gap_px) & (oy >= 0.6 * np.minimum(h[:, None], h))
    link = above | beside
    if predicted is not None and len(predicted) >= 2:
        share = covered(stats[:, :4].astype(float), predicted)  # (parts, people)
        owner = np.where(share.max(axis=1) >= 0.5, share.argmax(axis=1), -1)
        link &= ~((owner[:, None] >= 0) & (owner[None, :] >= 0) & (owner[:, None] != owner[None, :]))
    group = np.arange(n)
    for _ in range(n):  # label propagation: a part takes the smallest label it touches
        new = np.where(link, group[None, :], n).min(axis=1)
        new = np.minimum(new, group)
        if np.array_equal(new, group):
            break
        group = new
    return group


def grow(labels: np.ndarray, members: np.ndarray, weak: np.ndarray, box: tuple[int, int, int, int],
         s: PeopleSettings) -> tuple[tuple[int, int, int, int], np.ndarray]:
    """A person's foreground parts grown by hysteresis into the weak foreground connected to them,
    within a margin of their box and above their feet, never into other foreground: the parts
    of a body that MOG2 calls background (clothes the colour of the scene) or shadow (dark
    clothes). Returns the new box (x0, y0, x1, y1) and its mask crop."""
    x0, y0, x1, y1 = box
    h, cols = y1 - y0, labels.shape[1]
    gx0, gx1 = max(0, int(x0 - s.grow_side * h)), min(cols, int(np.ceil(x1 + s.grow_side * h)))
    gy0, gy1 = max(0, int(y0 - s.grow_up * h)), y1
    own = np.isin(labels[gy0:gy1, gx0:gx1], members)
    free = weak[gy0:gy1, gx0:gx1] & (labels[gy0:gy1, gx0:gx1] == 0)
    free[max(0, int(y1 - s.grow_feet * h) - gy0):] = False
    _, parts = cv2.connectedComponents((own | free).astype(np.uint8), connectivity=8)
    touching = np.unique(parts[own])
    body = np.isin(parts, touching[touching > 0])
    ys, xs = np.flatnonzero(body.any(axis=1)), np.flatnonzero(body.any(axis=0))
    nx0, ny0, nx1, ny1 = gx0 + xs[0], gy0 + ys[0], gx0 + xs[-1] + 1, gy0 + ys[-1] + 1
    return (nx0, ny0, nx1, ny1), body[ny0 - gy0:ny1 - gy0, nx0 - gx0:nx1 - gx0]


def candidates(foreground: np.ndarray, s: PeopleSettings, weak: np.ndarray | None = None,
               predicted: np.ndarray | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Person-sized foreground regions of a working-size mask: (box x, y, w, h; its mask crop),
    each grown into the ``weak`` foreground connected to it where given (:func:`grow`); parts in
    two of the ``predicted`` people's boxes (working pixels) are not joined
    (:func:`_joined_parts`)."""
    k3 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    m = cv2.morphologyEx(foreground.astype(np.uint8), cv2.MORPH_OPEN, k3)
    m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5)))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    keep = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= s.min_area * m.size / 4) + 1
    if not len(keep):
        return []
    group = _joined_parts(stats[keep, :4], s, predicted)
    out = []
    for g in np.unique(group):
        members = keep[group == g]
        st = stats[members]
        if st[:, cv2.CC_STAT_AREA].sum() < s.min_area * m.size:
            continue
        x0, y0 = st[:, 0].min(), st[:, 1].min()
        x1, y1 = (st[:, 0] + st[:, 2]).max(), (st[:, 1] + st[:, 3]).max()
        if y1 - y0 < s.min_height * m.shape[0]:
            continue
        if weak is not None:
            (x0, y0, x1, y1), crop = grow(labels, members, weak, (x0, y0, x1, y1), s)
        else:
            crop = np.isin(labels[y0:y1, x0:x1], members)
        out.append((np.array([x0, y0, x1 - x0, y1 - y0], float), crop))
    return out


def split_merged(found: list[tuple[np.ndarray, np.ndarray]], predicted: np.ndarray,
                 s: PeopleSettings) -> list[tuple[np.ndarray, np.ndarray]]:
    """Candidates (:func:`candidates`) holding two or more people side by side, or one behind
    the other seen from above, cut apart.

    A candidate in which two or more followed people of about the same height
    (``association.same_size``) are predicted (``predicted``: their boxes, working pixels) is
    cut between each two neighbours at the emptiest column between their centres, where that
    column holds at most ``split_valley`` of the fuller column on either side (people touching
    by a hand, a swinging leg, a bag); each part, trimmed to its foreground, must stand
    ``split_height`` of its person's predicted height. People predicted in the same columns
    (``stack_overlap``), the one behind above the other's head, are cut at the emptiest row
    between them instead, on the same conditions (:func:`_cut_rows`). A candidate that cannot
    be cut so (one in front of the other) stays whole: the association flags it as a merge.
    """
    if len(predicted) < 2 or not found:
        return found
    boxes = np.array([b for b, _ in found])
    inside = covered(predicted, boxes) >= s.split_cover  # (people, candidates)
    out = []
    for j, (box, crop) in enumerate(found):
        pred = predicted[inside[:, j]]
        if len(pred) >= 2:
            pred = pred[pred[:, 3] >= s.association.same_size * pred[:, 3].max()]
        if len(pred) < 2:
            out.append((box, crop))
        elif stacked(pred, s.stack_overlap):
            out.extend(_cut_rows(box, crop, pred[np.argsort(pred[:, 1] + pred[:, 3] / 2)], s))
        else:
            out.extend(_cut_apart(box, crop, pred[np.argsort(pred[:, 0] + pred[:, 2] / 2)], s))
    return out


def stacked(pred: np.ndarray, overlap: float) -> bool:
    """Whether boxes (x, y, w, h), taken top to bottom, each share at least ``overlap`` of the
    narrower one's columns with the next: people one behind the other, not side by side."""
    pred = pred[np.argsort(pred[:, 1] + pred[:, 3] / 2)]
    a, b = pred[:-1], pred[1:]
    shared = np.minimum(a[:, 0] + a[:, 2], b[:, 0] + b[:, 2]) - np.maximum(a[:, 0], b[:, 0])
    return bool(np.all(shared >= overlap * np.minimum(a[:, 2], b[:, 2])))


def _cut_rows(box: np.ndarray, crop: np.ndarray, pred: np.ndarray, s: PeopleSettings
              ) -> list[tuple[np.ndarray, np.ndarray]]:
    """The candidate ``box``/``crop`` cut into one part per predicted box (sorted top to bottom:
    the farther first, seen from above) at the emptiest row between the one's predicted feet and
    the next one's predicted head (of equals the nearest their middle), or kept whole where a cut
    is not clean (:func:`_cut_at_valleys`; the one behind hidden by the other's head)."""
    bounds = []
    for a, b in zip(pred[:-1], pred[1:]):
        feet, head = a[1] + a[3] - box[1], b[1] - box[1]
        bounds.append((int(np.floor(min(feet, head))), int(np.ceil(max(feet, head))), (feet + head) / 2))
    return _cut_at_valleys(box, crop, pred, bounds, 0, s)


def _cut_apart(box: np.ndarray, crop: np.ndarray, pred: np.ndarray, s: PeopleSettings
               ) -> list[tuple[np.ndarray, np.ndarray]]:
    """The candidate ``box``/``crop`` cut into one part per predicted box (sorted left to right) at
    the emptiest column between their centres (of equals the nearest the middle), or kept whole
    where a cut is not clean (:func:`_cut_at_valleys`)."""
    centres = pred[:, 0] + pred[:, 2] / 2 - box[0]
    bounds = [(int(np.ceil(a)), int(np.floor(b)), (a + b) / 2) for a, b in zip(centres[:-1], centres[1:])]
    return _cut_at_valleys(box, crop, pred, bounds, 1, s)


def _cut_at_valleys(box: np.ndarray, crop: np.ndarray, pred: np.ndarray,
                    bounds: list[tuple[int, int, float]], axis: int, s: PeopleSettings
                    ) -> list[tuple[np.ndarray, np.ndarray]]:
    """``crop`` (of ``box``) cut across ``axis`` (0: at rows, 1: at columns), between each two
    neighbours of ``pred`` at the emptiest line within their ``(low, high, middle)`` bounds (of
    equals the nearest the middle), each part trimmed to its foreground; kept whole where a cut
    line holds more than ``split_valley`` of the fuller line on either side of it, or a part does
    not stand ``split_height`` of its person's predicted height (see :func:`split_merged`)."""
    lines = crop.sum(axis=1 - axis).astype(float)
    edges = [0]
    for low, high, middle in bounds:
        lo, hi = max(low, edges[-1] + 1), min(high, len(lines) - 2)
        if hi < lo:
            return [(box, crop)]
        span = np.arange(lo, hi + 1)
        cut = int(span[np.lexsort((np.abs(span - middle), lines[lo:hi + 1]))[0]])
        if lines[cut] > s.split_valley * min(lines[edges[-1]:cut].max(), lines[cut + 1:].max()):
            return [(box, crop)]
        edges.append(cut + 1)
    edges.append(len(lines))
    parts = []
    for (start, stop), p in zip(zip(edges[:-1], edges[1:]), pred):
        x0, y0 = (0, start) if axis == 0 else (start, 0)
        part = crop[start:stop] if axis == 0 else crop[:, start:stop]
        rows, cols = np.flatnonzero(part.any(axis=1)), np.flatnonzero(part.any(axis=0))
        if not len(rows) or rows[-1] + 1 - rows[0] < s.split_height * p[3]:
            return [(box, crop)]
        r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        parts.append((np.array([box[0] + x0 + c0, box[1] + y0 + r0, c1 - c0, r1 - r0], float),
                      part[r0:r1, c0:c1]))
    return parts


def _hog() -> cv2.HOGDescriptor:
    hog = cv2.HOGDescriptor()
    hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())
    return hog


def hog_finds_person(hog: cv2.HOGDescriptor, crop: np.ndarray) -> bool:
    """Whether OpenCV's HOG people detector finds a person in a crop scaled to 160 rows."""
    scale = 160 / crop.shape[0]
    img = cv2.resize(crop, (max(64, round(crop.shape[1] * scale)), 160))
    img = cv2.copyMakeBorder(img, 0, 0, 16, 16, cv2.BORDER_REPLICATE)
    rects, _ = hog.detectMultiScale(img, winStride=(8, 8), padding=(8, 8), scale=1.05, hitThreshold=0)
    return len(rects) > 0


def _full_crop(frame: np.ndarray, box: np.ndarray, margin: float = 0.15) -> np.ndarray:
    x, y, w, h = box
    m = margin * h
    x0, y0 = int(max(0, x - m)), int(max(0, y - m))
    x1, y1 = int(min(frame.shape[1], x + w + m)), int(min(frame.shape[0], y + h + m))
    return frame[y0:max(y1, y0 + 2), x0:max(x1, x0 + 2)].copy()


def fit_ground(bottoms: np.ndarray, heights: np.ndarray, image_height: int,
               n_people: int) -> tuple[float, float]:
    """Height against foot row, a + b * row, by a trimmed least-squares line.

    With fewer than three people, or feet over less than a tenth of the
    image's rows, the line is flat (the median height).
    """
    if len(heights) == 0:
        return 0.0, 0.0
    keep = np.ones(len(heights), bool)
    a, b = float(np.median(heights)), 0.0
    for _ in range(4):
        if np.ptp(bottoms[keep]) < 0.1 * image_height or keep.sum() < 10 or n_people < 3:
            a, b = float(np.median(heights[keep])), 0.0
        else:
            b, a = (float(v) for v in np.polyfit(bottoms[keep], heights[keep], 1))
            if b < 0:  # nearer the camera (lower in the image) is never smaller
                a, b = float(np.median(heights[keep])), 0.0
        ratio = heights / np.maximum(a + b * bottoms, 1.0)
        keep = np.abs(np.log(ratio)) < 0.3
        if keep.sum() < 3:
            break
    return a, b


@one_blas_thread
def find_people(path: str | os.PathLike, settings: PeopleSettings = PeopleSettings(),
                fps: float | None = None, progress: bool = True, focal: float | None = None) -> People:
    """Everyone who walks through a static-camera video, each under one identity, and how far
    the camera looks down as they measure it (``focal``: its focal length in pixels, if known)."""
    from tqdm import tqdm

    s = settings
    if s.refine is not None:
        s.refine.validate()
    s.horizon.validate()
    check_focal(focal)
    pre = prepass(path, s.background, fps, full_size=s.refine is not None)
    scale = pre.scale
    work = pre.background.shape[1::-1]
    bg = BackgroundModel(pre.background, pre.fps, s.background, pre.samples)
    mot = MultiPersonTracker(pre.fps, s.association)
    hog = _hog()
    cutter = None if pre.full_background is None or s.refine is None else \
        FullSizeCutter(pre.full_background, bg.reference_quartiles_, scale, s.refine)
    crop_every = max(1, round(s.crop_every_s * pre.fps))
    sheet_at = set(np.linspace(0, max(pre.n_frames - 1, 0), s.sheet_frames + 2).round().astype(int)[1:-1])
    det_masks: list[list[PackedMask]] = []
    det_crops: dict[tuple[int, int], np.ndarray] = {}
    lighting, sheet, n = [], [], 0
    for n, frame in enumerate(tqdm(video_frames(path), total=pre.n_frames, disable=not progress,
                                   desc="people", unit="frame")):
        small = shrink(frame, work) if scale < 1 else frame
        quartiles = channel_quartiles(small)  # the frame's light, for both of its models
        foreground, lit = bg.apply(small, quartiles)
        ahead = mot.forecast() * scale  # where the people followed are expected, working pixels
        found = [] if lit else split_merged(candidates(foreground, s, bg.weak(small, quartiles), ahead),
                                            ahead, s)
        boxes = np.array([b for b, _ in found]).reshape(-1, 4)
        hists = np.array([colour_histogram(small[int(b[1]):int(b[1] + b[3]), int(b[0]):int(b[0] + b[2])], c)
                          for b, c in found]).reshape(len(found), HIST_SIZE)
        if cutter is not None and found:  # the silhouettes at full size; the boxes stay as found
            cutter.frame(frame, quartiles)
            packed = [PackedMask.pack(m, (int(b[0]), int(b[1]))) for b, m in
                      (cutter.cut(b, c) for b, c in found)]
        else:
            packed = [PackedMask.pack(c) for _, c in found]
        edge = ((boxes[:, 0] <= s.edge_px) | (boxes[:, 1] <= s.edge_px)
                | (boxes[:, 0] + boxes[:, 2] >= work[0] - s.edge_px)
                | (boxes[:, 1] + boxes[:, 3] >= work[1] - s.edge_px))
        flags = [[FLAG_EDGE] if e else [] for e in edge]
        if lit:
            lighting.append(n)
        mot.step(n, boxes / scale, hists, flags, [FLAG_LIGHTING] if lit else None)
        det_masks.append(packed)
        if n % crop_every == 0:
            for j, (b, _) in enumerate(found):
                det_crops[n, j] = _full_crop(frame, b / scale)
        if n in sheet_at:
            sheet.append((n, small.copy()))
    tracks = mot.tracks()
    h_full = pre.size[1]
    clean = [(np.array([b[1] + b[3] for b, fl in zip(t.boxes, t.flags) if not fl]),
              np.array([b[3] for b, fl in zip(t.boxes, t.flags) if not fl])) for t in tracks]
    walkers = [i for i, t in enumerate(tracks) if _walked(t) >= s.min_walk]
    ground = fit_ground(np.concatenate([clean[i][0] for i in walkers] or [np.zeros(0)]),
                        np.concatenate([clean[i][1] for i in walkers] or [np.zeros(0)]), h_full,
                        len(walkers))
    confirmed = [_confirm(t, ground, det_masks, det_crops, hog, pre.fps, s) for t in tracks]
    people = [p for p, why in confirmed if p is not None and why is None]
    for new_id, p in enumerate(people, start=1):
        p.id = new_id
    others = [p for p, why in confirmed if p is not None and why is not None]
    for new_id, p in enumerate(others, start=len(people) + 1):
        p.id = new_id
    return People(str(path), pre.fps, pre.size, max(n + 1, pre.n_frames), scale, people, lighting,
                  ground, sheet, others, people_elevation(people, pre.fps, pre.size, focal, s.horizon))


def people_elevation(people: list[Person], fps: float, size: tuple[int, int], focal: float | None,
                     settings: HorizonSettings) -> CameraElevation | None:
    """The camera's elevation from the listed people's usable boxes
    (:func:`track.horizon.estimate_elevation`)."""
    boxes = [p.boxes[p.usable] for p in people]
    if not boxes:
        return None
    b = np.concatenate(boxes)
    ids = np.concatenate([np.full(len(x), p.id) for x, p in zip(boxes, people)])
    t = np.concatenate([p.frames[p.usable] / fps for p in people])
    return estimate_elevation(b[:, 1] + b[:, 3], b[:, 3], ids, t, size, focal, settings)


def _walked(t: Track) -> float:
    """How far (in its median height) a track's feet moved between its first and last clean frames."""
    ok = [i for i, fl in enumerate(t.flags) if not fl]
    if len(ok) < 2:
        return 0.0
    b = np.array(t.boxes)[ok]
    foot = np.c_[b[:, 0] + b[:, 2] / 2, b[:, 1] + b[:, 3]]
    return float(np.linalg.norm(foot[-3:].mean(0) - foot[:3].mean(0)) / np.median(b[:, 3]))


def _confirm(t: Track, ground: tuple[float, float], det_masks, det_crops, hog, fps: float,
             s: PeopleSettings) -> tuple[Person | None, str | None]:
    """A followed track as a Person, and None; or, if it is not one (not upright, of a size the
    ground model does not expect, still), the Person and why not; (None, why) if too short.

    A frame is flagged as not one whole person when its box's height against the ground model
    strays from the person's own (a merge, a part), so a person the ground model misjudges
    (a child, an uneven floor) keeps their frames.
    """
    if len(t.frames) < s.min_seconds * fps:
        return None, "too short"
    boxes = np.array(t.boxes)
    flags = [list(f) for f in t.flags]
    expected = np.maximum(ground[0] + ground[1] * (boxes[:, 1] + boxes[:, 3]), 1.0)
    ratio = boxes[:, 3] / expected if ground[0] > 0 else np.ones(len(boxes))
    aspect = boxes[:, 3] / np.maximum(boxes[:, 2], 1)
    seen = np.array([d >= 0 for d in t.detections])
    if seen.sum() < s.min_seconds * fps * 0.5:
        return None, "too short"
    own = float(np.median(ratio[seen]))
    lo, hi = s.size_range
    for i, f in enumerate(flags):
        if not f and (not lo <= ratio[i] / own <= hi or aspect[i] < s.min_aspect * 0.9):
            f.append(FLAG_SIZE)
    crops = [det_crops[f, d] for f, d, fl in zip(t.frames, t.detections, t.flags)
             if d >= 0 and (f, d) in det_crops and FLAG_MERGED not in fl]
    tries = crops[:: max(1, len(crops) // 6)][:6]
    hog_share = float(np.mean([hog_finds_person(hog, c) for c in tries])) if tries else 0.0
    masks = [det_masks[f][d] if d >= 0 else None for f, d in zip(t.frames, t.detections)]
    person = Person(t.id, np.array(t.frames), boxes, np.array(t.velocity), flags, hog_share, crops, masks)
    lo, hi = s.person_size_range
    if not lo <= own <= hi:
        return person, f"{own:.2f} x the height the ground model expects at its feet"
    if np.median(aspect[seen]) < s.min_aspect:
        return person, "not upright"
    if _walked(t) < s.min_walk and hog_share < s.min_hog:
        return person, "neither walks nor looks like a person"
    return person, None


def _label(img: np.ndarray, text: str, org: tuple[int, int], colour, size: float = 0.6) -> None:
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, size, (0, 0, 0), 4, cv2.LINE_AA)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, size, colour, 2 if size >= 0.5 else 1, cv2.LINE_AA)


def _colour(pid: int) -> tuple[int, int, int]:
    hue = np.uint8([[[(pid * 47) % 180, 220, 255]]])
    return tuple(int(v) for v in cv2.cvtColor(hue, cv2.COLOR_HSV2BGR)[0, 0])


def contact_sheet(people: People, strip: int = 8, crop_height: int = 96) -> np.ndarray:
    """Frames with each person's id on their box, then a strip of crops per person."""
    tiles = []
    for n, img in people.sheet_frames:
        img = img.copy()
        for p in people.people:
            hit = np.flatnonzero(p.frames == n)
            if len(hit):
                x, y, w, h = (p.boxes[hit[0]] * people.scale).astype(int)
                cv2.rectangle(img, (x, y), (x + w, y + h), _colour(p.id), 2)
                _label(img, str(p.id), (x, max(14, y - 4)), _colour(p.id))
        _label(img, f"frame {n}", (6, 20), (255, 255, 255))
        if people.camera_elevation is not None:
            _horizon(img, people.camera_elevation, people.scale)
        tiles.append(img)
    width = sum(t.shape[1] for t in tiles[:2]) if tiles else 640
    rows = [np.hstack(tiles[i:i + 2]) if len(tiles[i:i + 2]) == 2 else
            np.hstack([tiles[i], np.zeros_like(tiles[i])]) for i in range(0, len(tiles), 2)]
    for p in people.people:
        row = np.full((crop_height + 28, width, 3), 40, np.uint8)
        _label(row, f"person {p.id}: frames {p.frames[0]}-{p.frames[-1]}, {int(p.usable.sum())} usable, "
               f"{p.pixel_height:.0f} px, {p.image_motion(people.fps)['direction']}", (6, 20), _colour(p.id),
               min(0.6, width / 1150))
        x = 6
        for c in p.crops[:: max(1, len(p.crops) // strip)][:strip]:
            c = cv2.resize(c, (max(1, round(c.shape[1] * crop_height / c.shape[0])), crop_height))
            if x + c.shape[1] > width:
                break
            row[26:26 + crop_height, x:x + c.shape[1]] = c
            x += c.shape[1] + 6
        rows.append(row)
    if not rows:
        rows = [np.full((60, width, 3), 40, np.uint8)]
        _label(rows[0], "no people found", (6, 36), (255, 255, 255))
    return np.vstack(rows)


def _horizon(img: np.ndarray, e: CameraElevation, scale: float) -> None:
    """The horizon the people measure, dashed across a working-size frame, or a note at its foot
    where it lies outside."""
    text = f"camera {e.elevation_deg:.0f} deg down +-{e.spread_deg:.0f}"
    row = int(round(e.horizon_row * scale))
    size = min(0.5, img.shape[1] / 900)
    if 0 <= row < img.shape[0]:
        for x in range(0, img.shape[1], 16):
            cv2.line(img, (x, row), (min(x + 8, img.shape[1] - 1), row), (0, 255, 255), 1)
        _label(img, f"horizon: {text}", (6, max(34, row - 4)), (0, 255, 255), size)
    else:
        _label(img, f"{text}, horizon {'above' if row < 0 else 'below'}", (6, img.shape[0] - 8),
               (0, 255, 255), size)


def select_people(people: People, person_id: int | None = None,
                  roi: tuple[float, float, float, float] | None = None,
                  all_people: bool = False, roi_frame: int | None = None) -> list[Person]:
    """Whom to track: one by id, the one in ``roi`` (at ``roi_frame``, see
    :meth:`People.person_in`), everyone with usable frames, or by default the person with the
    most usable frames."""
    if (person_id is not None) + (roi is not None) + bool(all_people) > 1:
        raise ValueError("give at most one of person_id, roi and all_people")
    if not people.people:
        raise DualgaitInputError(people.source, "no person found in the video")
    if all_people:
        return [p for p in people.people if p.usable.any()]
    if person_id is not None:
        try:
            return [people.person(person_id)]
        except ValueError:
            raise DualgaitInputError(people.source, f"no person {person_id} (people: "
                                     f"{', '.join(map(str, people.ids()))})") from None
    if roi is not None:
        return [people.person_in(roi, roi_frame)]
    return [people.default_person()]
