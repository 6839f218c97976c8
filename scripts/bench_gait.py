#!/usr/bin/env python3
"""Gait-model benchmark: the results table at 100, 150 and 500 Hz, training time, evaluate throughput.

    .venv/bin/python scripts/bench_gait.py [--data ../shared/data/walking] [--markdown]

Protocol A: train on [5, 25) s of moore2015_s15_pre, evaluate on [25 s, end) of it; Protocol B: the same model
on all of moore2015_s15_post. The 150 and 500 Hz rows use both files resampled (ncd_ros.data.resample). Same
command, no per-file or per-rate setting. Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from ncd_ros.data.resample import resample_table  # noqa: E402
from ncd_ros.data.walking_csv import read_walking_table  # noqa: E402
from ncd_ros.errors import NcdError  # noqa: E402
from ncd_ros.evaluation.evaluation import evaluate  # noqa: E402
from ncd_ros.gait.metrics import worst_scores  # noqa: E402
from ncd_ros.gait.training import GaitNCD  # noqa: E402
from ncd_ros.vocabulary import TRAIN_DURATION_S, TRAIN_START_S  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data" / "walking")
    parser.add_argument("--markdown", action="store_true", help="print the README table")
    args = parser.parse_args()
    tables = {name: read_walking_table(args.data / f"moore2015_s15_{name}.csv") for name in ("pre", "post")}
    rows = []
    for rate, preset in ((None, "auto"), (150.0, "auto"), (500.0, "auto"), (None, "2-mode"), (None, "4-mode"),
                         (None, "6-mode")):
        pre, post = (t.recording() if rate is None else resample_table(t, rate).recording() for t in tables.values())
        started = time.perf_counter()
        model = GaitNCD(preset=preset).fit(pre.window(TRAIN_START_S, TRAIN_DURATION_S)).model_
        train_s = time.perf_counter() - started
        for protocol, recording, start in (("A", pre, TRAIN_START_S + TRAIN_DURATION_S), ("B", post, 0.0)):
            started = time.perf_counter()
            result = evaluate(model, recording, start=start)
            run_s = time.perf_counter() - started
            rows.append({"rate_hz": round(model.sample_rate_hz), "preset": preset, "protocol": protocol,
                         "modes": model.n_modes, "train_s": train_s,
                         "eval_samples_per_s": len(result.recording.joints) / run_s,
                         **worst_scores(result.report["events"].values())})
            r = rows[-1]
            print(f"{preset:6s} {r['rate_hz']:4d} Hz protocol {protocol}: {model.n_modes} modes, "
                  f"worst FP {r['fp_pct']:.1f} %, FN {r['fn_pct']:.1f} %, MAE {r['mae_ms']:.1f} ms, "
                  f"delay p95 {r['delay_p95_ms']:.1f} ms over {r['events']} events; train {train_s:.2f} s, "
                  f"evaluate {r['eval_samples_per_s']:,.0f} samples/s", flush=True)
    if args.markdown:
        print("\n| preset | rate | protocol | modes | events | worst FP | worst FN | worst offset MAE "
              "| worst delay p95 | train time | evaluate |\n|---|---|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['preset']} | {r['rate_hz']} Hz | {r['protocol']} | {r['modes']} | {r['events']} | "
                  f"{r['fp_pct']:.1f} % | {r['fn_pct']:.1f} % | {r['mae_ms']:.1f} ms | {r['delay_p95_ms']:.1f} ms | "
                  f"{r['train_s']:.1f} s | {r['eval_samples_per_s'] / 1000:,.0f} k samples/s |")


if __name__ == "__main__":
    try:
        main()
    except (NcdError, OSError) as error:  # e.g. no dev recordings in --data: one line, exit 2, like the CLI
        print(f"bench_gait: error: {error}", file=sys.stderr)
        sys.exit(2)
