"""The demo's report: ``report.md`` beside its plots, and a self-contained ``report.html``."""

from __future__ import annotations

import base64
import html
from pathlib import Path

import numpy as np
from dualgait.model.lowerbound import format_table
from dualgait.render.io import atomic_write_text

FIGURES = [("plots/training_montage.png", "Training silhouettes (first gait, first character, every view "
            "and pose)"),
           ("plots/view_manifold.png", "View manifold"),
           ("plots/gait_manifolds.png", "Kinematic and visual gait manifolds"),
           ("result/plots/latents.png", "Estimated (green) and true (red) gait, pose and view over the "
            "frames, alg3 (like Fig. 10-11)"),
           ("result/plots/sjd.png", "SJD-MCMC: generated and accepted gait samples, and the modes"),
           ("result/plots/errors.png", "ERR-I and ERR-II per frame, alg3"),
           ("result/plots/skeletons.png", "Estimated (green) and true (red) skeletons, body frame (like "
            "Fig. 12)")]
METRICS = [("ERR-I (mm)", "err1_mm"), ("ERR-I / LEB", "err1_over_leb"), ("ERR-II (mm)", "err2_mm"),
           ("MPJPE (mm)", "mpjpe_mm"), ("PA-MPJPE (mm)", "pa_mpjpe_mm"),
           ("view error (deg)", "view_error_deg"), ("gait error (deg)", "gait_error_deg"),
           ("phase error (deg)", "phase_error_deg")]


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def _markdown(stages: dict, reports: dict, bound: dict, info: dict) -> str:
    r3, r1 = reports["alg3"], reports["alg1"]
    lines = ["# dualgait demo report", "",
             f"Training set: {info['training']}. Test sequence: {info['test_motion']} on "
             f"{info['test_character']} (both held out of training), {info['frames']} frames at "
             f"{info['fps']:g} fps, camera orbiting the walker at {info['orbit_deg_s']:g} deg/s from a "
             f"{info['view_deg']:g} deg view" +
             (" (--quick)." if info["quick"] else "."), "",
             "## Lower error bound of KGGM (Table I)", "", "```", format_table(bound), "```", "",
             "## Tracking (Table II)", "",
             f"Sequence LEB {r3['leb_mm']:.2f} mm; mean-gait oracle (mean training gait at the true phase) "
             f"{r3['oracle_mean_gait_mm']:.2f} mm.", "",
             "| | alg1 | alg3 |", "|---|---|---|"]
    lines += [f"| {label} | {_fmt(r1.get(key))} | {_fmt(r3.get(key))} |" for label, key in METRICS]
    lines += ["", "## Stages", "", "| stage | seconds | per second | |", "|---|---|---|---|"]
    for name, s in stages.items():
        lines.append(f"| {name} | {s['seconds']:.1f} | {s.get('per_second', '')} | "
                     f"{'reused' if s.get('reused') else ''} |")
    lines += ["", "Per second: silhouettes rendered or fitted; frames tracked (the tracker alone, without "
              "evaluation and plots).", "", "## Figures", ""]
    lines += [f"![{caption}]({path})\n\n{caption}\n" for path, caption in FIGURES]
    lines += ["## Open the result in Blender", "", "```sh",
              "dualgait addon build --out dualgait.zip",
              "blender --command extension install-file -r user_default -e dualgait.zip",
              "```", "",
              "then File > Import > Dual Gait Result and pick `result/result.npz` (the truth: "
              "`sequence/truth.npz`), or look without Blender's window:", "", "```sh",
              "dualgait addon preview result --out preview.png --truth sequence/truth.npz", "```", "",
              "`estimated.bvh` is the estimated walk on the reference skeleton (any BVH importer reads it).",
              ""]
    return "\n".join(lines)


def _html(markdown: str, out: Path) -> str:
    """A small Markdown subset (headings, tables, code, images, paragraphs) to HTML, images inline."""
    body, in_code, in_table = [], False, False
    for line in markdown.splitlines():
        if line.startswith("```"):
            body.append("</pre>" if in_code else "<pre>")
            in_code = not in_code
            continue
        if in_code:
            body.append(html.escape(line))
            continue
        if in_table and not line.startswith("|"):
            body.append("</table>")
            in_table = False
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            body.append(f"<h{level}>{html.escape(line[level:].strip())}</h{level}>")
        elif line.startswith("|"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            if set("".join(cells)) <= set("-"):
                continue
            if not in_table:
                body.append("<table>")
                in_table = True
            body.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>")
        elif line.startswith("!["):
            caption, src = line[2:].split("](", 1)
            data = base64.b64encode((out / src.rstrip(")")).read_bytes()).decode("ascii")
            body.append(f'<figure><img src="data:image/png;base64,{data}" alt="{html.escape(caption)}">'
                        "</figure>")
        elif line.strip():
            body.append(f"<p>{html.escape(line)}</p>")
    if in_table:
        body.append("</table>")
    style = ("body{font-family:sans-serif;max-width:60em;margin:2em auto}table{border-collapse:collapse}"
             "td{border:1px solid #ccc;padding:2px 8px}img{max-width:100%}pre{background:#f4f4f4;"
             "padding:8px;overflow-x:auto}")
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>dualgait demo</title><style>{style}"
            "</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


def write_reports(out: Path, stages: dict, reports: dict, bound: dict, info: dict) -> tuple[Path, Path]:
    """``report.md`` and ``report.html`` (every image embedded) in ``out``."""
    md = _markdown(stages, reports, bound, info)
    atomic_write_text(out / "report.md", md)
    atomic_write_text(out / "report.html", _html(md, out))
    return out / "report.md", out / "report.html"


# -- a real-video track's report: the estimate over the footage ------------------------------------

PERSON_BGR = ((51, 217, 26), (255, 115, 26), (13, 191, 255), (242, 51, 217), (230, 217, 13), (26, 115, 255))


def project_fitted(result) -> np.ndarray:
    """The placed estimate's joints (F, 15, 2) in footage pixels, through the fitted camera."""
    p = result.placement
    cam = result.placement["fit_joints_world"] @ p["fit_R"].T + p["fit_t"]
    return cam[..., :2] / cam[..., 2:] * np.diag(p["fit_K"])[:2] + p["fit_K"][:2, 2]


def _footage_frames(result, indices: np.ndarray) -> list[np.ndarray | None]:
    """Footage frames (BGR) at the footage indices ``indices``; None where unreadable."""
    import cv2
    from dualgait.track.observe import IMAGE_SUFFIXES

    source = result.meta["source"]
    if source["kind"] == "video":
        capture = cv2.VideoCapture(source["path"])
        out = []
        try:
            for i in indices:
                capture.set(cv2.CAP_PROP_POS_FRAMES, int(i))
                ok, image = capture.read()
                out.append(image if ok else None)
        finally:
            capture.release()
        return out
    files = sorted(f for f in Path(source["path"]).iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
    return [cv2.imread(str(files[i]), cv2.IMREAD_COLOR) if i < len(files) else None for i in indices]


def footage_strip(result, colour: tuple[int, int, int] = PERSON_BGR[0], n_tiles: int = 6,
                  tile_height: int = 240) -> np.ndarray:
    """Frames of the footage cropped about the person, the placed estimate drawn on each (BGR)."""
    import cv2
    from dualgait.render.motion.skeletons import CANONICAL_PARENT_INDEX

    frames = np.unique(np.linspace(0, result.n_frames - 1, n_tiles).round().astype(int))
    uv = project_fitted(result)
    images = _footage_frames(result, result.image["image_frames"][frames])
    heights = result.image["image_height"]
    size = float(np.nanmedian(heights)) * 1.5
    tiles = []
    for f, image in zip(frames, images):
        if image is None:
            continue
        image = image.copy()
        points = np.round(uv[f]).astype(int)
        for j, parent in enumerate(CANONICAL_PARENT_INDEX):
            if parent >= 0:
                cv2.line(image, tuple(points[parent]), tuple(points[j]), colour, max(2, int(size / 100)),
                         cv2.LINE_AA)
        centre = uv[f, 0]
        x0, y0 = (np.clip(centre - size / 2, 0, None)).astype(int)
        crop = image[y0:y0 + int(size), x0:x0 + int(size * 0.75)]
        if crop.size == 0:
            continue
        tile = cv2.resize(crop, (max(1, round(crop.shape[1] * tile_height / crop.shape[0])), tile_height))
        cv2.putText(tile, f"frame {int(result.image['image_frames'][f])}", (6, 20),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(tile)
    if not tiles:
        return np.zeros((tile_height, tile_height, 3), np.uint8)
    return np.hstack(tiles)


def write_track_report(out: Path, results: list) -> Path:
    """``report.html`` in ``out`` for a real-video track: per person a strip of footage frames with
    the estimate drawn over them through the fitted camera (self-contained, images inline)."""
    import cv2

    out = Path(out)
    placed = [r for r in results if r.placement is not None and r.image is not None]
    body = ["<h1>dualgait track</h1>"]
    if placed:
        source, cam = placed[0].meta["source"], placed[0].meta["placement"]
        body.append(f"<p>Footage {html.escape(source['path'])} ({source['size'][0]}x{source['size'][1]}); "
                    f"a {cam['model']} camera fitted to it: focal {cam['focal_px']:.0f} px ({cam['focal']}), "
                    f"{cam['camera_height_m']:.2f} m above the ground, looking down {cam['pitch_deg']:.1f} "
                    "deg.</p>")
    for k, r in enumerate(placed):
        who = f"person {r.meta['person']}" if r.meta.get("person") is not None else "the walker"
        frames = r.image["image_frames"]
        ok, png = cv2.imencode(".png", footage_strip(r, PERSON_BGR[k % len(PERSON_BGR)]))
        data = base64.b64encode(png.tobytes()).decode("ascii")
        body.append(f"<h2>{html.escape(who)}</h2><p>footage frames {int(frames[0])}-{int(frames[-1])}, "
                    f"{int(r.valid.sum())} of {r.n_frames} used</p>"
                    f'<figure><img src="data:image/png;base64,{data}" alt="{html.escape(who)}: the estimate '
                    "over the footage\"><figcaption>The estimate over the footage, through the fitted "
                    "camera</figcaption></figure>")
    if not placed:
        body.append("<p>No footage to show: the results were not placed on it.</p>")
    style = "body{font-family:sans-serif;max-width:75em;margin:2em auto}img{max-width:100%}"
    atomic_write_text(out / "report.html", "<!DOCTYPE html><html><head><meta charset='utf-8'><title>dualgait "
                      f"track</title><style>{style}</style></head><body>\n" + "\n".join(body) +
                      "\n</body></html>\n")
    return out / "report.html"
