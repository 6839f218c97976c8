"""Forecast error 50 ms and 100 ms before each true gait event, for both forecasters, on real recordings.

    .venv/bin/python scripts/forecast_accuracy.py [--model MODEL] [--json]

Without ``--model`` it trains the default model on [5, 25) s of moore2015_s15_pre (the dev protocol), then
runs the causal estimator over the rest of pre ([25 s, end)) and over all of post, feeds the emitted events
to the forecaster as the node does, and scores the forecast against the contact truth (forecast - truth).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from ncd_ros.data.bag_io import load_recording
from ncd_ros.gait.estimator import StreamingEstimator
from ncd_ros.gait.forecast import forecast_errors
from ncd_ros.gait.model import GaitModel
from ncd_ros.gait.training import GaitNCD
from ncd_ros.vocabulary import TRAIN_DURATION_S, TRAIN_START_S

WALKING = Path(os.environ.get("NCD_WALKING_DIR", Path(__file__).resolve().parents[2] / "shared/data/walking"))
LEADS_S = (0.05, 0.10)


def _summary(errors_s: np.ndarray) -> dict:
    if errors_s.size == 0:
        return {"n": 0}
    ms = errors_s * 1000.0
    return {"n": int(ms.size), "mae_ms": round(float(np.mean(np.abs(ms))), 1),
            "mean_ms": round(float(np.mean(ms)), 1), "p95_abs_ms": round(float(np.percentile(np.abs(ms), 95)), 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", help="gait model file (default: train on [5, 25) s of pre)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    pre = load_recording(WALKING / "moore2015_s15_pre.csv")
    post = load_recording(WALKING / "moore2015_s15_post.csv")
    model = (GaitModel.load(args.model) if args.model
             else GaitNCD().fit(pre.window(TRAIN_START_S, TRAIN_DURATION_S)).model_)
    report = {"model_events": list(model.event_names)}
    test_start = TRAIN_START_S + TRAIN_DURATION_S
    for label, recording in ((f"pre[{test_start:g},end)", pre.window(test_start)), ("post", post)):
        output = StreamingEstimator(model).run(recording.joints.stamps, recording.joints.positions)
        truth = dict(recording.truth.events)
        for anchors in ("latest", "same_kind"):
            errors = forecast_errors(output.events, truth, LEADS_S, anchors=anchors)
            report[f"{label} {anchors}"] = {
                f"{lead * 1000:.0f}ms": {"all": _summary(np.concatenate([e[lead] for e in errors.values()])),
                                         **{name: _summary(e[lead]) for name, e in errors.items()}}
                for lead in LEADS_S}
    if args.json:
        print(json.dumps(report, indent=2))
        return
    for key, by_lead in report.items():
        if key == "model_events":
            print("model events:", ", ".join(by_lead))
            continue
        for lead, by_name in by_lead.items():
            cells = "  ".join(f"{name} {s.get('mae_ms', '-')}/{s.get('p95_abs_ms', '-')} (n={s['n']})"
                              for name, s in by_name.items())
            print(f"{key:22s} {lead:>5s} MAE/p95|err| ms: {cells}")


if __name__ == "__main__":
    main()
