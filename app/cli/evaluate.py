"""``dualgait evaluate``: errors of a tracking result against a sequence's truth."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    q = sub.add_parser("evaluate", help="errors of a tracking result against a sequence's truth",
                       description="ERR-I (hip-aligned, body frame) per joint and in mean, ERR-II, "
                       "MPJPE, PA-MPJPE, view error and, with the model, the sequence's lower bound, "
                       "the mean-gait oracle and the gait error; writes DIR/evaluation.json and plots.")
    q.add_argument("result", metavar="DIR")
    q.add_argument("--truth", required=True, metavar="TRUTH.npz")
    q.add_argument("--model", default=None, metavar="MODEL",
                   help="model file (default: the one the result was tracked with, if still there)")
    q.add_argument("--json", action="store_true", help="print the report as JSON")
    q.set_defaults(run=run_evaluate)


def run_evaluate(args: argparse.Namespace) -> int:
    from dualgait.model.dual import load_model
    from dualgait.render.errors import DualgaitInputError
    from dualgait.track.evaluate import format_evaluation, json_safe, load_truth, write_evaluation
    from dualgait.track.result import load_result

    result = load_result(args.result)
    truth = load_truth(args.truth)
    model_path = args.model or result.meta.get("model")
    model = None
    if model_path and Path(model_path).is_file():
        model = load_model(model_path)
    elif args.model:
        raise DualgaitInputError(args.model, "no such model file")
    report = write_evaluation(result, truth, model, args.result, args.truth)
    if args.json:
        print(json.dumps(json_safe({k: v for k, v in report.items() if k != "per_frame"}), indent=1))
    else:
        print(format_evaluation(report))
    return 0
