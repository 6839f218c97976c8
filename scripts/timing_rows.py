#!/usr/bin/env python3
"""The 40 timing rows that event-timing changes are judged on (docs/results.md, "What each change did"): NCD's
offset MAE per event in ten cases, and their mean. Prints figures; asserts nothing.

    .venv/bin/python scripts/timing_rows.py [--data ../shared/data/walking] [--synthetic] [--json]

Cases (the default ``GaitNCD()`` in each, scored as ``ncd benchmark`` scores): Moore pre protocol A (train [5, 25)
s, score [25 s, end)), Moore post B (the pre model on all of post), van der Zee A, van der Zee with the training
window [2, 22) s (score [22 s, end)), Moore post A; and the short calibrations of ``scripts/stress_gait.py``: 10
and 20 training strides on Moore pre A and on van der Zee A, 10 on Moore post B. Four events each: 40 rows.

``--synthetic``: instead, 48 rows that no change has been chosen on: the synthetic walker's four presets with
seeds 11, 12 and 13, 120 s at 100 Hz each, protocol A (train [5, 25) s, score [25 s, end)), about 80 scored strides
per row against the dev rows' 23-44. A gain that comes from fitting the dev rows' strides does not carry over here.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "scripts")]

from provenance import short_commit  # noqa: E402
from stress_gait import POST, PRE, STRIDES, VDZ, dev_data_parser, median_stride_s  # noqa: E402

from ncd_ros.data.recording import Recording  # noqa: E402
from ncd_ros.data.synth import WALKER_PRESETS, synthesize_walk  # noqa: E402
from ncd_ros.data.truth import truth_from_force  # noqa: E402
from ncd_ros.data.walking_csv import read_walking_table  # noqa: E402
from ncd_ros.evaluation.benchmark import NcdDetector, score  # noqa: E402
from ncd_ros.vocabulary import DEFAULT_TOLERANCE_S, TRAIN_DURATION_S, TRAIN_START_S  # noqa: E402


@dataclass(frozen=True)
class Case:
    label: str
    train: str
    train_start: float
    train_duration: float
    test: str
    test_start: float


def cases(recordings: dict[str, Recording]) -> list[Case]:
    end = TRAIN_START_S + TRAIN_DURATION_S
    out = [Case("Moore pre A", PRE, TRAIN_START_S, TRAIN_DURATION_S, PRE, end),
           Case("Moore post B", PRE, TRAIN_START_S, TRAIN_DURATION_S, POST, 0.0),
           Case("van der Zee A", VDZ, TRAIN_START_S, TRAIN_DURATION_S, VDZ, end),
           Case("van der Zee [2, 22)", VDZ, 2.0, TRAIN_DURATION_S, VDZ, 2.0 + TRAIN_DURATION_S),
           Case("Moore post A", POST, TRAIN_START_S, TRAIN_DURATION_S, POST, end)]
    for strides, name, test in ((10, PRE, PRE), (20, PRE, PRE), (10, VDZ, VDZ), (20, VDZ, VDZ), (10, PRE, POST)):
        stride = median_stride_s(recordings[name])
        test_start = 0.0 if test != name else TRAIN_START_S + max(STRIDES) * stride  # the stress table's curve
        label = f"{'Moore pre' if name == PRE else 'van der Zee'} {strides} strides{' -> post' if test == POST else ''}"
        out.append(Case(label, name, TRAIN_START_S, strides * stride, test, test_start))
    return out


SYNTHETIC_SEEDS = (11, 12, 13)
SYNTHETIC_SECONDS = 120.0


def synthetic_recordings() -> dict[str, Recording]:
    """The held-out walkers, generated in memory: every preset at every seed."""
    recordings = {}
    for preset, params in WALKER_PRESETS.items():
        for seed in SYNTHETIC_SEEDS:
            walk = synthesize_walk(SYNTHETIC_SECONDS, 100.0, seed, params)
            name = f"synth {preset} seed {seed}"
            recordings[name] = Recording(walk.joints, truth_from_force(walk.force), name)
    return recordings


def synthetic_cases(recordings: dict[str, Recording]) -> list[Case]:
    end = TRAIN_START_S + TRAIN_DURATION_S
    return [Case(name, name, TRAIN_START_S, TRAIN_DURATION_S, name, end) for name in recordings]


def main() -> None:
    parser = dev_data_parser(__doc__)
    parser.add_argument("--synthetic", action="store_true",
                        help="the 48 rows of the held-out synthetic walkers instead of the dev recordings")
    parser.add_argument("--json", action="store_true", help="the rows as JSON")
    args = parser.parse_args()
    started = time.perf_counter()
    if args.synthetic:
        recordings = synthetic_recordings()
        chosen = synthetic_cases(recordings)
    else:
        recordings = {name: read_walking_table(args.data / f"{name}.csv").recording() for name in (PRE, POST, VDZ)}
        chosen = cases(recordings)
    fitted: dict[tuple[str, float, float], NcdDetector] = {}
    rows = []
    for case in chosen:
        key = (case.train, case.train_start, case.train_duration)
        if key not in fitted:
            fitted[key] = NcdDetector().fit(recordings[case.train].window(case.train_start, case.train_duration))
        detector = fitted[key]
        report = score(detector.detect(recordings[case.test]), recordings[case.test], case.test_start,
                       tuple(detector.event_names_), DEFAULT_TOLERANCE_S)
        rows.extend({"case": case.label, "event": event, "false_positives": scored["false_positives"],
                     "false_negatives": scored["false_negatives"], "mae_ms": scored["offset_ms_mae"]}
                    for event, scored in report["events"].items())
    mean = float(np.mean([row["mae_ms"] for row in rows]))
    errors = sum(row["false_positives"] + row["false_negatives"] for row in rows)
    if args.json:
        print(json.dumps({"rows": rows, "mean_mae_ms": mean, "false_events": errors}, indent=1))
        return
    for row in rows:
        print(f"{row['case']:28s} {row['event']:18s} FP {row['false_positives']:2d} FN {row['false_negatives']:2d} "
              f"MAE {row['mae_ms']:6.2f} ms")
    print(f"{len(rows)} rows: mean MAE {mean:.3f} ms, false or missed events {errors} (commit {short_commit()}, "
          f"{time.perf_counter() - started:.0f} s)")


if __name__ == "__main__":
    main()
