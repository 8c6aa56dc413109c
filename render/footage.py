"""RGB footage: people in clothing colours, shaded, with contact shadows, over a background.

Each vertex gets a body part from the bone that dominates its skinning
(hair, skin, top, sleeves, bottom, shoes), each person a seeded palette. A
frame is one z-buffer of all people (:func:`render_fragments`), soft
Lambert shading of the interpolated vertex normals under one seeded light, a
soft contact shadow on the floor under each person, then global illumination
drift, Gaussian blur and sensor noise over the whole image, all vectorized.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np
from dualgait.render.backends.raster import Fragments, render_fragments
from dualgait.render.camera import Camera
from dualgait.render.characters import Character
from dualgait.render.errors import DualgaitInputError, DualgaitWriteError
from dualgait.render.io import TEMP_SUFFIX, atomic_imwrite, temp_prefix
from scipy import sparse

PARTS = ("skin", "hair", "top", "sleeve", "bottom", "shoes")
SKIN, HAIR, TOP, SLEEVE, BOTTOM, SHOES = range(len(PARTS))
# canonical joint whose bone dominates a vertex -> body part (the hip's and chest's split at the waist)
_CANONICAL_PART = {"hip": BOTTOM, "chest": TOP, "head": SKIN,
                   "lshoulder": TOP, "rshoulder": TOP, "lelbow": SLEEVE, "relbow": SLEEVE,
                   "lhand": SKIN, "rhand": SKIN, "lthigh": BOTTOM, "rthigh": BOTTOM,
                   "lknee": BOTTOM, "rknee": BOTTOM, "lfoot": SHOES, "rfoot": SHOES,
                   "ltoe": SHOES, "rtoe": SHOES}

# plausible clothing and skin colours (linear-ish RGB in 0..1); each person draws one of each
_TOPS = np.array([[.75, .12, .10], [.12, .22, .55], [.85, .85, .82], [.10, .10, .11], [.20, .45, .25],
                  [.90, .70, .15], [.45, .45, .48], [.55, .30, .55], [.30, .60, .75], [.80, .45, .30]])
_BOTTOMS = np.array([[.15, .20, .35], [.08, .08, .09], [.40, .38, .35], [.55, .48, .33],
                     [.25, .30, .45], [.30, .22, .15]])
_SKINS = np.array([[.95, .78, .65], [.85, .64, .50], [.65, .45, .32], [.45, .30, .20], [.30, .20, .14]])
_HAIRS = np.array([[.08, .06, .05], [.25, .15, .08], [.55, .40, .20], [.80, .70, .45], [.45, .45, .45]])
_SHOES = np.array([[.05, .05, .05], [.90, .90, .90], [.35, .22, .12], [.20, .20, .30]])


@dataclass(frozen=True)
class FootageSettings:
    """Look of a composite. ``noise`` is the sensor noise's standard deviation in 8-bit levels,
    ``blur`` the Gaussian blur's sigma in pixels, ``drift`` the amplitude of the global
    illumination gain (0.08: +-8 %)."""

    noise: float = 2.0
    blur: float = 0.7
    drift: float = 0.08
    ambient: float = 0.35  # share of light that reaches every surface
    wrap: float = 0.4  # soft Lambert: light wraps this far past the terminator
    shadow: float = 0.45  # darkening right under the feet
    shadow_radius_m: float = 0.25
    shadow_softness_m: float = 0.12
    drift_periods_s: tuple[float, float] = (6.0, 2.0)

    def validate(self) -> None:
        for name in ("noise", "blur", "drift"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, not {value}")
        if self.drift >= 1:
            raise ValueError(f"drift must be < 1 (a relative gain), not {self.drift}")


def body_parts(character: Character) -> np.ndarray:
    """Body part (index into PARTS) of each rest vertex (V,), from the dominant bone."""
    to_canonical = {name: c for c, name in character.canonical.items()}
    names, parents = character.joint_names, character.joint_parents
    joint_part = np.empty(len(names), dtype=np.int64)
    joint_canon = []
    for j in range(len(names)):  # nearest canonical ancestor (parents come first)
        canon = to_canonical.get(names[j])
        if canon not in _CANONICAL_PART:
            canon = joint_canon[parents[j]] if parents[j] >= 0 else "hip"
        joint_canon.append(canon)
        joint_part[j] = _CANONICAL_PART[canon]
    dominant = character.skin_indices[np.arange(len(character.vertices)),
                                      np.argmax(character.skin_weights, axis=1)]
    part = joint_part[dominant]
    y = character.vertices[:, 1]
    waist = character.joint_heads[character.joint("hip"), 1] + 0.06 * character.stature
    torso = np.isin(np.array(joint_canon)[dominant], ["hip", "chest"])
    part[torso] = np.where(y[torso] > waist, TOP, BOTTOM)
    collar = max(character.joint_heads[character.joint(s), 1] for s in ("lshoulder", "rshoulder"))
    part[torso & (y > collar + 0.02 * character.stature)] = SKIN  # the neck
    head = character.joint_heads[character.joint("head")]
    above = (y - head[1]) / (y.max() - head[1])  # 0 at the head joint, 1 at the crown
    behind = character.vertices[:, 2] < head[2] - 0.02  # characters face +Z
    part[(part == SKIN) & ((above > 0.6) | (behind & (above > 0.15)))] = HAIR
    return part


def random_palette(rng: np.random.Generator) -> np.ndarray:
    """Colours (len(PARTS), 3) of one person: skin, hair, top, sleeve, bottom, shoes."""
    skin = _SKINS[rng.integers(len(_SKINS))]
    top = _TOPS[rng.integers(len(_TOPS))]
    sleeve = top if rng.random() < 0.6 else skin  # long or short sleeves
    colours = np.stack([skin, _HAIRS[rng.integers(len(_HAIRS))], top, sleeve,
                        _BOTTOMS[rng.integers(len(_BOTTOMS))], _SHOES[rng.integers(len(_SHOES))]])
    return np.clip(colours * rng.uniform(0.85, 1.15, size=(len(PARTS), 1)), 0, 1)


class Cast:
    """The people of a scene as one mesh: per-face owner and winding, per-vertex colour, normals."""

    def __init__(self, characters: Sequence[Character], palettes: Sequence[np.ndarray]):
        faces, owner, albedo, outward, incidence = [], [], [], [], []
        offset = 0
        for i, (c, pal) in enumerate(zip(characters, palettes)):
            faces.append(c.faces + offset)
            owner.append(np.full(len(c.faces), i))
            albedo.append(pal[body_parts(c)])  # per vertex: seams blend across one triangle
            a, b, cc = (c.vertices[c.faces[:, k]] for k in range(3))
            volume = np.einsum("ij,ij->", a, np.cross(b, cc))  # > 0: the winding points out
            outward.append(np.full(len(c.faces), volume > 0))
            t = np.repeat(np.arange(len(c.faces)), 3)
            incidence.append(sparse.csr_matrix(
                (np.ones(t.size, np.float32), (c.faces.ravel(), t)),
                shape=(len(c.vertices), len(c.faces))))
            offset += len(c.vertices)
        self.faces = np.concatenate(faces)
        self.owner = np.concatenate(owner)
        self.albedo = np.concatenate(albedo).astype(np.float32)
        closed = all(c.closed for c in characters)
        self.outward = np.concatenate(outward) if closed else None
        self.face_sign = np.where(np.concatenate(outward), 1, -1).astype(np.float32)[:, None]
        self.incidence = incidence
        self.face_start = np.cumsum([0] + [len(c.faces) for c in characters])
        self.vertex_start = np.cumsum([0] + [len(c.vertices) for c in characters])
        self.n = len(characters)

    def normals(self, vertices: np.ndarray, people: Sequence[int] | None = None) -> np.ndarray:
        """Outward unit vertex normals (V, 3), area-weighted, of the concatenated vertices.

        Only ``people`` (default: everyone) get normals; the other rows are 0.
        """
        vn = np.zeros(vertices.shape, np.float32)
        for p in range(self.n) if people is None else people:
            fs, vs = slice(*self.face_start[p:p + 2]), slice(*self.vertex_start[p:p + 2])
            f = self.faces[fs]
            a = vertices[f[:, 0]]
            d1, d2 = vertices[f[:, 1]] - a, vertices[f[:, 2]] - a
            n = np.stack([d1[:, 1] * d2[:, 2] - d1[:, 2] * d2[:, 1],
                          d1[:, 2] * d2[:, 0] - d1[:, 0] * d2[:, 2],
                          d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]], axis=1) * self.face_sign[fs]
            vn[vs] = self.incidence[p] @ n
        return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)


def light_direction(rng: np.random.Generator) -> np.ndarray:
    """A light from above, tilted 25-50 deg towards a random azimuth (unit vector to the light)."""
    az, tilt = rng.uniform(0, 2 * np.pi), np.radians(rng.uniform(25, 50))
    return np.array([np.sin(tilt) * np.sin(az), np.cos(tilt), np.sin(tilt) * np.cos(az)])


def shade(frags: Fragments, cast: Cast, vertices: np.ndarray, light: np.ndarray,
          settings: FootageSettings) -> np.ndarray:
    """Colours (N, 3) of the fragments: albedo times soft Lambert of the interpolated normal."""
    vn = cast.normals(vertices, np.unique(cast.owner[frags.face]))
    corners = cast.faces[frags.face]  # (N, 3)
    n = np.einsum("nk,nkc->nc", frags.bary, vn[corners])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    lambert = np.clip((n @ light + settings.wrap) / (1 + settings.wrap), 0, 1)
    albedo = np.einsum("nk,nkc->nc", frags.bary, cast.albedo[corners])
    return albedo * (settings.ambient + (1 - settings.ambient) * lambert)[:, None]


def contact_shadow(image: np.ndarray, feet: np.ndarray, camera: Camera,
                   settings: FootageSettings) -> None:
    """Darken ``image`` (H, W, 3) float in place by a soft patch on the floor under each person.

    ``feet`` (P, 2, 3): the two foot joints of each person; the patch is the
    floor within ``shadow_radius_m`` of the segment between them (a capsule
    that stretches with the stride), blurred by ``shadow_softness_m``.
    """
    h, w = image.shape[:2]
    angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    circle = settings.shadow_radius_m * np.stack(
        [np.cos(angles), np.zeros_like(angles), np.sin(angles)], axis=1)
    for two in feet:
        ground = two * [1.0, 0.0, 1.0]
        uv, z = camera.project(np.concatenate([ground[0] + circle, ground[1] + circle]))
        if z.min() <= 0.1:
            continue
        uv = cv2.convexHull(uv.astype(np.float32))[:, 0]  # the capsule's outline
        sigma = camera.K[0, 0] * settings.shadow_softness_m / float(z.mean())
        pad = int(np.ceil(3 * sigma)) + 1
        x0, y0 = np.floor(uv.min(axis=0)).astype(int) - pad
        x1, y1 = np.ceil(uv.max(axis=0)).astype(int) + pad
        if x1 < 0 or y1 < 0 or x0 >= w or y0 >= h or x1 - x0 > 4 * w or y1 - y0 > 4 * h:
            continue
        disc = np.zeros((y1 - y0, x1 - x0), np.float32)
        cv2.fillPoly(disc, [np.round((uv - [x0, y0]) * 16).astype(np.int32)], 1.0,
                     lineType=cv2.LINE_AA, shift=4)
        disc = cv2.GaussianBlur(disc, (0, 0), max(sigma, 0.5))
        cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
        roi = disc[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0]
        image[cy0:cy1, cx0:cx1] *= (1 - settings.shadow * roi)[..., None]


def illumination_gain(n_frames: int, fps: float, settings: FootageSettings,
                      rng: np.random.Generator) -> np.ndarray:
    """A slowly varying global gain per frame (F,), within 1 +- ``drift``: two seeded sinusoids."""
    t = np.arange(n_frames) / fps
    p = rng.uniform(0, 2 * np.pi, size=2)
    periods = rng.uniform(0.7, 1.4, size=2) * np.array(settings.drift_periods_s)
    return 1 + settings.drift * (0.7 * np.sin(2 * np.pi * t / periods[0] + p[0])
                        + 0.3 * np.sin(2 * np.pi * t / periods[1] + p[1]))


class SensorNoise:
    """Seeded Gaussian noise images: a few drawn once, each frame a random window of one.

    Drawing a fresh 640 x 480 x 3 field per frame costs more than the rest of
    the composite; windows at random offsets of a small bank are as
    uncorrelated from frame to frame as the eye or a background model can tell.
    """

    BANK, MARGIN = 4, 64

    def __init__(self, width: int, height: int, sigma: float, rng: np.random.Generator):
        self.width, self.height, self.rng = width, height, rng
        shape = (self.BANK, height + self.MARGIN, width + self.MARGIN, 3)
        self.bank = rng.standard_normal(shape, dtype=np.float32) * np.float32(sigma / 255)

    def next(self) -> np.ndarray:
        k, dy, dx = (int(v) for v in self.rng.integers([self.BANK, self.MARGIN, self.MARGIN]))
        return self.bank[k, dy:dy + self.height, dx:dx + self.width]


def finish(image: np.ndarray, gain: float, settings: FootageSettings,
           noise: SensorNoise | None) -> np.ndarray:
    """Gain, blur and sensor noise over a float RGB image (H, W, 3) in 0..1 -> uint8."""
    out = image * np.float32(gain)
    if settings.blur > 0:
        out = cv2.GaussianBlur(out, (0, 0), settings.blur)
    if noise is not None and settings.noise > 0:
        out += noise.next()
    return np.clip(out * 255 + 0.5, 0, 255).astype(np.uint8)


class VideoWriter:
    """An MP4 (MPEG-4 part 2) written under a temporary name and renamed on :meth:`close`."""

    def __init__(self, path: str | os.PathLike, fps: float, width: int, height: int):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise DualgaitWriteError(self.path, f"cannot write: {err.strerror or err}") from None
        fd, tmp = tempfile.mkstemp(prefix=temp_prefix(self.path), suffix=TEMP_SUFFIX + ".mp4",
                                   dir=self.path.parent)  # the suffix chooses the container
        os.close(fd)
        self._tmp, self._frames = tmp, 0
        self._writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
        if not self._writer.isOpened():
            os.unlink(tmp)
            raise DualgaitInputError(self.path, "cannot write an MP4 video (OpenCV has no encoder)")

    def write(self, rgb: np.ndarray) -> None:
        self._writer.write(np.ascontiguousarray(rgb[:, :, ::-1]))
        self._frames += 1

    def close(self, keep: bool = True) -> None:
        """Finish the file; with ``keep``, check that it holds every frame (OpenCV reports no
        failed write: a full disk shows as missing frames) and move it into place."""
        self._writer.release()
        if keep:
            cap = cv2.VideoCapture(self._tmp)
            held = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
            cap.release()
            if held != self._frames:
                os.unlink(self._tmp)
                raise DualgaitWriteError(self.path, f"cannot write: the video holds {held} of "
                                         f"{self._frames} frames (disk full?)")
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self._tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual mode
            os.replace(self._tmp, self.path)
        elif os.path.exists(self._tmp):
            os.unlink(self._tmp)


def render_frame(background: np.ndarray, cast: Cast, vertices: np.ndarray, feet: np.ndarray,
                 camera: Camera, light: np.ndarray, settings: FootageSettings
                 ) -> tuple[np.ndarray, np.ndarray, Fragments]:
    """One composite before finishing: (image float (H, W, 3), owner per pixel (H, W), fragments).

    ``vertices`` are all people's, concatenated in the cast's order; ``owner``
    is the person seen at each pixel, -1 for the background.
    """
    h, w = camera.height, camera.width
    image = background.astype(np.float32) / 255
    contact_shadow(image, feet, camera, settings)
    frags = render_fragments(vertices, cast.faces, cast.owner, cast.n, camera, outward=cast.outward)
    colour = shade(frags, cast, vertices, light, settings)
    image.reshape(-1, 3)[frags.pixel] = colour
    owner = np.full(h * w, -1, dtype=np.int16)
    owner[frags.pixel] = cast.owner[frags.face]
    return image, owner.reshape(h, w), frags


def write_footage_sheet(folder: str | os.PathLike, truth: dict, path: str | os.PathLike,
                        n_frames: int = 4, width: int = 320) -> None:
    """Frames of a composite (``folder/video.mp4``) over the subject's visible mask, boxed.

    Columns are ``n_frames`` frames spread over those where the subject is in
    the image; the top row is the composite with every person's visible box
    (the subject's green, distractors' orange), the bottom row the true mask.
    """
    folder = Path(folder)
    seen = np.flatnonzero(truth["people_visible"][0] > 0)
    if seen.size == 0:
        seen = np.arange(truth["people_visible"].shape[1])
    picks = seen[np.linspace(0, seen.size - 1, min(n_frames, seen.size)).round().astype(int)]
    cap = cv2.VideoCapture(str(folder / "video.mp4"))
    frames, k = {}, 0
    while len(frames) < len(set(picks.tolist())):
        ok, frame = cap.read()
        if not ok:
            break
        if k in picks:
            frames[k] = frame
        k += 1
    cap.release()
    tiles = []
    for f in picks:
        if f not in frames:
            continue
        image = frames[f].copy()
        for p, box in enumerate(truth["people_box"][:, f]):
            if np.isfinite(box).all():
                colour = (60, 200, 60) if p == 0 else (0, 140, 255)
                cv2.rectangle(image, (int(box[0]), int(box[1])), (int(box[2]) - 1, int(box[3]) - 1),
                              colour, 2)
        mask = cv2.imread(str(folder / "masks" / f"{f:05d}.png"))
        cv2.putText(image, f"{f}", (6, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2)
        tile = np.concatenate([image, mask], axis=0)
        scale = width / tile.shape[1]
        tiles.append(cv2.resize(tile, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA))
    if tiles:
        atomic_imwrite(path, np.concatenate(tiles, axis=1))
