"""The demo's report: ``report.md`` beside its plots, and a self-contained ``report.html``."""

from __future__ import annotations

import base64
import html
from pathlib import Path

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
