"""``dualgait evaluate``: errors of a tracking result against a sequence's truth."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

# the columns of a batch's evaluation.csv: report key -> heading
BATCH_COLUMNS = {"frames": "frames", "err1_mm": "ERR-I mm", "err2_mm": "ERR-II mm",
                 "mpjpe_mm": "MPJPE mm", "pa_mpjpe_mm": "PA-MPJPE mm",
                 "view_error_deg": "view err deg", "gait_error_deg": "gait err deg",
                 "leb_mm": "LEB mm"}


def add_parser(sub: argparse._SubParsersAction) -> None:
    q = sub.add_parser("evaluate", help="errors of a tracking result against a sequence's truth",
                       description="ERR-I (hip-aligned, body frame) per joint and in mean, ERR-II, "
                       "MPJPE, PA-MPJPE, view error and, with the model, the sequence's lower bound, "
                       "the mean-gait oracle and the gait error; writes DIR/evaluation.json and plots. "
                       "DIR may be a batch folder of `dualgait track` (several inputs): each result "
                       "is evaluated against its input's truth.npz (in or beside the input folder) "
                       "and DIR/evaluation.csv sums them up.")
    q.add_argument("result", metavar="DIR")
    q.add_argument("--truth", default=None, metavar="TRUTH.npz",
                   help="the truth (required for one result; a batch finds each input's own)")
    q.add_argument("--model", default=None, metavar="MODEL",
                   help="model file (default: the one the result was tracked with, if still there)")
    q.add_argument("--json", action="store_true", help="print the report as JSON")
    q.set_defaults(run=run_evaluate)


def _model_for(result, path: str | None):
    from dualgait.model.dual import load_model
    from dualgait.render.errors import DualgaitInputError

    model_path = path or result.meta.get("model")
    if model_path and Path(model_path).is_file():
        return load_model(model_path)
    if path:
        raise DualgaitInputError(path, "no such model file")
    return None


def run_evaluate(args: argparse.Namespace) -> int:
    from dualgait.batch import result_folders
    from dualgait.render.errors import DualgaitInputError
    from dualgait.track.evaluate import format_evaluation, json_safe, load_truth, write_evaluation
    from dualgait.track.result import load_result

    folder = Path(args.result)
    if not (folder / "result.npz").exists() and result_folders(folder):
        return run_batch_evaluate(args)
    if args.truth is None:
        raise DualgaitInputError(None, "--truth is required to evaluate one result")
    result = load_result(args.result)
    truth = load_truth(args.truth)
    report = write_evaluation(result, truth, _model_for(result, args.model), args.result, args.truth)
    if args.json:
        print(json.dumps(json_safe({k: v for k, v in report.items() if k != "per_frame"}), indent=1))
    else:
        print(format_evaluation(report))
    return 0


def run_batch_evaluate(args: argparse.Namespace) -> int:
    """Every result folder of a batch against its own truth; DIR/evaluation.csv; 1 if one failed."""
    import csv
    import io
    import sys

    import numpy as np
    from dualgait.batch import find_truth, result_folders
    from dualgait.render.errors import DualgaitInputError
    from dualgait.render.io import atomic_write_text
    from dualgait.track.evaluate import json_safe, load_truth, write_evaluation
    from dualgait.track.result import load_result

    if args.truth is not None:
        raise DualgaitInputError(None, "--truth names one truth: a batch folder's results are "
                                 "evaluated against their own inputs' truth.npz")
    rows, models = [], {}
    for sub in result_folders(args.result):
        row = {"result": sub.name}
        try:
            result = load_result(sub)
            truth_path = find_truth(result.meta.get("input"))
            if truth_path is None:
                raise DualgaitInputError(sub, "no truth.npz in or beside its input "
                                         f"{result.meta.get('input')}")
            key = args.model or result.meta.get("model")
            if key not in models:
                models[key] = _model_for(result, args.model)
            report = write_evaluation(result, load_truth(truth_path), models[key], sub, truth_path)
            row.update({k: report.get(k) for k in BATCH_COLUMNS}, status="ok", truth=str(truth_path))
        except DualgaitInputError as err:
            row.update(status="failed", error=str(err))
        rows.append(row)
    ok = [r for r in rows if r["status"] == "ok"]
    values = {k: [r[k] for r in ok if r.get(k) is not None and np.isfinite(r[k])]
              for k in BATCH_COLUMNS if k != "frames"}
    mean = {k: float(np.mean(v)) if v else None for k, v in values.items()} if ok else {}
    buf = io.StringIO()
    w = csv.DictWriter(buf, ["result", "status", *BATCH_COLUMNS, "truth", "error"], lineterminator="\n",
                       extrasaction="ignore")
    w.writeheader()
    w.writerows([{k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()} for r in rows])
    if ok:
        w.writerow({"result": "mean", "status": f"{len(ok)} ok",
                    **{k: None if v is None else round(v, 3) for k, v in mean.items()}})
    atomic_write_text(Path(args.result) / "evaluation.csv", buf.getvalue())
    if args.json:
        print(json.dumps(json_safe({"results": rows, "mean": mean}), indent=1))
    else:
        heads = ["result", "status", *BATCH_COLUMNS.values()]
        table = [heads] + [[r["result"], r["status"], *(_cell(r.get(k)) for k in BATCH_COLUMNS)]
                           for r in rows]
        if ok:
            table.append(["mean", f"{len(ok)} ok", "", *(_cell(mean[k]) for k in BATCH_COLUMNS
                                                       if k != "frames")])
        widths = [max(len(row[i]) for row in table) for i in range(len(heads))]
        print("\n".join("  ".join(c.rjust(w) if i > 1 else c.ljust(w) for i, (c, w) in
                                  enumerate(zip(row, widths))) for row in table))
    for r in rows:
        if r["status"] != "ok":
            print(f"dualgait: error: {r['error']}", file=sys.stderr)
    print(f"{args.result}: {len(ok)} of {len(rows)} results evaluated; evaluation.csv")
    return 0 if len(ok) == len(rows) else 1


def _cell(value) -> str:
    import math

    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return str(value) if isinstance(value, int) else f"{value:.1f}"
