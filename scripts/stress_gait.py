#!/usr/bin/env python3
"""Stress table: NCD (and the peers) on every dev recording under cadence, encoder, offset, rate and short-
calibration changes, scored exactly as ``ncd benchmark`` scores them. Prints a markdown table; asserts nothing.

    .venv/bin/python scripts/stress_gait.py [--data ../shared/data/walking] [--fast] [--methods ncd hmm ...] [--json]

Cases (one column each): Moore pre protocol A (train [5, 25) s, score [25 s, end)), Moore post protocol B (the
pre model, score all of post), van der Zee protocol A. Conditions (one row each):

- ``original``: the protocol as it is;
- ``cadence x0.8`` / ``x1.25``: train on the original, test on a copy with the time axis scaled by that factor
  (strides 20 % shorter / 25 % longer) at the original sample rate (``ncd_ros.data.resample.stretch_table``); the
  test window starts at the scaled start;
- ``noise 0.2 deg`` / ``quantised 0.05 deg``: white noise (seed 0) / rounding on every joint angle of the whole
  recording, training included (an encoder degrades its calibration data too);
- ``offset +10 deg``: +10 degrees on every joint angle of the test recording only (applied after training);
- ``150 Hz`` / ``500 Hz``: the whole recording resampled (``ncd_ros.data.resample``), trained and tested there;
- ``N strides``: training window [5 s, 5 s + N median strides) for N in 5, 10, 15, 20, 30; the scored window
  is the same for every N: [5 s + 30 strides, end) for protocol A, all of post for B.

Each cell: worst false-positive % / worst false-negative % / worst offset MAE (ms) over the four events.
``--fast``: NCD only, no 500 Hz row (the slowest training).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from provenance import short_commit  # noqa: E402

from ncd_ros.data.recording import Recording  # noqa: E402
from ncd_ros.data.resample import resample_table, stretch_table  # noqa: E402
from ncd_ros.data.walking_csv import WalkingTable, read_walking_table  # noqa: E402
from ncd_ros.evaluation.benchmark import METHODS, score  # noqa: E402
from ncd_ros.gait.metrics import worst_scores  # noqa: E402
from ncd_ros.vocabulary import DEFAULT_TOLERANCE_S, TRAIN_DURATION_S, TRAIN_START_S  # noqa: E402

PRE, POST, VDZ = "moore2015_s15_pre", "moore2015_s15_post", "vanderzee2022_p10_t3"
CASES = (("Moore pre A", PRE, PRE), ("Moore post B", PRE, POST), ("van der Zee A", VDZ, VDZ))
STRIDES = (5, 10, 15, 20, 30)
DEG = math.pi / 180.0
PEERS_CHEAP = ("kinematic", "oscillator", "hmm")  # not the supervised classifier: the slowest fit, and it learns
# from contact labels, another class of method than the unsupervised ones compared here


def with_positions(recording: Recording, change: Callable[[np.ndarray], np.ndarray]) -> Recording:
    """The recording with ``change`` applied to its joint angles (truth and stamps untouched)."""
    joints = dataclasses.replace(recording.joints, positions=change(recording.joints.positions))
    return Recording(joints, recording.truth, recording.source)


def median_stride_s(recording: Recording) -> float:
    """Median heel-strike-to-heel-strike interval over both legs, from the contact truth."""
    events = recording.truth.events
    return float(np.median(np.concatenate([np.diff(events[f"{side}_heel_strike"]) for side in ("left", "right")])))


@dataclasses.dataclass(frozen=True)
class Trial:
    """Train on ``train`` (a key of the training windows), score ``test`` from ``test_start`` s on."""

    train: str
    test: Recording
    test_start: float


def degraded(tables: dict[str, WalkingTable], fast: bool) -> dict[str, dict[str, Recording]]:
    """Whole recordings per variant that both training and test see: ``original``, encoder degradations, rates."""
    rng = np.random.default_rng(0)
    original = {name: table.recording() for name, table in tables.items()}
    variants = {
        "original": original,
        "noise 0.2 deg": {name: with_positions(r, lambda q: q + rng.normal(0.0, 0.2 * DEG, q.shape))
                          for name, r in original.items()},
        "quantised 0.05 deg": {name: with_positions(r, lambda q: np.round(q / (0.05 * DEG)) * (0.05 * DEG))
                               for name, r in original.items()},
    }
    for rate in (150.0,) if fast else (150.0, 500.0):
        variants[f"{rate:g} Hz"] = {name: resample_table(table, rate).recording() for name, table in tables.items()}
    return variants


def training_windows(variants: dict[str, dict[str, Recording]], name: str) -> dict[str, Recording]:
    """Every training window of recording ``name``: [5, 25) s of each variant, and the learning curve's."""
    windows = {key: recordings[name].window(TRAIN_START_S, TRAIN_DURATION_S) for key, recordings in variants.items()}
    original = variants["original"][name]
    stride = median_stride_s(original)
    for strides in STRIDES:
        windows[f"{strides} strides"] = original.window(TRAIN_START_S, strides * stride)
    return windows


def trials(tables: dict[str, WalkingTable], variants: dict[str, dict[str, Recording]], train_name: str,
           test_name: str) -> dict[str, Trial]:
    """Every condition of one case, in table order."""
    test_start = 0.0 if train_name != test_name else TRAIN_START_S + TRAIN_DURATION_S
    test = variants["original"][test_name]
    out = {"original": Trial("original", test, test_start)}
    for factor in (0.8, 1.25):
        out[f"cadence x{factor:g}"] = Trial("original", stretch_table(tables[test_name], factor).recording(),
                                           test_start * factor)
    for key in ("noise 0.2 deg", "quantised 0.05 deg"):
        out[key] = Trial(key, variants[key][test_name], test_start)
    out["offset +10 deg"] = Trial("original", with_positions(test, lambda q: q + 10.0 * DEG), test_start)
    for key in (k for k in variants if k.endswith(" Hz")):
        out[key] = Trial(key, variants[key][test_name], test_start)
    stride = median_stride_s(variants["original"][train_name])
    curve_start = 0.0 if train_name != test_name else TRAIN_START_S + max(STRIDES) * stride
    for strides in STRIDES:
        out[f"{strides} strides"] = Trial(f"{strides} strides", test, curve_start)
    return out


def run(data: Path, methods: tuple[str, ...], fast: bool, say: Callable[[str], None]) -> list[dict]:
    """One row per (case, method, condition); each method is fitted once per training window."""
    names = sorted({name for _, train, test in CASES for name in (train, test)})
    tables = {name: read_walking_table(data / f"{name}.csv") for name in names}
    variants = degraded(tables, fast)
    windows = {name: training_windows(variants, name) for name in {train for _, train, _ in CASES}}
    fitted: dict[tuple[str, str, str], object] = {}
    rows = []
    for label, train_name, test_name in CASES:
        for method in methods:
            for condition, trial in trials(tables, variants, train_name, test_name).items():
                started = time.perf_counter()
                key = (method, train_name, trial.train)
                if key not in fitted:
                    fitted[key] = METHODS[method]().fit(windows[train_name][trial.train])
                detector = fitted[key]
                report = score(detector.detect(trial.test), trial.test, trial.test_start,
                               tuple(detector.event_names_), DEFAULT_TOLERANCE_S)
                worst = worst_scores(report["events"].values())
                fp, fn, mae = worst["fp_pct"], worst["fn_pct"], worst["mae_ms"]
                rows.append({"case": label, "condition": condition, "method": method, "fp_pct": fp,
                             "fn_pct": fn, "mae_ms": mae})
                say(f"{label:14s} {condition:18s} {method:10s} FP {fp:5.1f} %  FN {fn:5.1f} %  MAE {mae:6.1f} ms  "
                    f"({time.perf_counter() - started:.1f} s)")
    return rows


def markdown(rows: list[dict]) -> list[str]:
    cases = [label for label, _, _ in CASES]
    lines = ["| condition | method | " + " | ".join(cases) + " |", "|---|---|" + "---|" * len(cases)]
    cells = {(r["condition"], r["method"], r["case"]): r for r in rows}
    for condition, method in dict.fromkeys((r["condition"], r["method"]) for r in rows):
        line = [condition, method]
        for case in cases:
            r = cells.get((condition, method, case))
            line.append("-" if r is None else f"{r['fp_pct']:.1f} / {r['fn_pct']:.1f} / {r['mae_ms']:.1f}")
        lines.append("| " + " | ".join(line) + " |")
    return lines


def dev_data_parser(doc: str) -> argparse.ArgumentParser:
    """A script's parser with its docstring as help and ``--data``, the folder of the three dev CSVs."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=doc)
    parser.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data" / "walking",
                        help="folder with the three dev CSVs (default: ../shared/data/walking beside the repo)")
    return parser


def main() -> None:
    parser = dev_data_parser(__doc__)
    parser.add_argument("--methods", nargs="+", choices=tuple(METHODS), metavar="METHOD",
                        help=f"methods (default: ncd {' '.join(PEERS_CHEAP)}; --fast: ncd)")
    parser.add_argument("--fast", action="store_true", help="NCD only (unless --methods), no 500 Hz row")
    parser.add_argument("--json", action="store_true",
                        help="the rows as JSON instead of the markdown table (mae_ms null: an event never matched)")
    args = parser.parse_args()
    methods = tuple(args.methods or (("ncd",) if args.fast else ("ncd", *PEERS_CHEAP)))
    started = time.perf_counter()
    rows = run(args.data, methods, args.fast, lambda line: print(line, file=sys.stderr, flush=True))
    if args.json:
        print(json.dumps([{**row, "mae_ms": None if math.isinf(row["mae_ms"]) else row["mae_ms"]} for row in rows],
                         indent=1))  # null: an event never matched
        return
    print(f"Commit {short_commit()}, {time.strftime('%Y-%m-%d', time.gmtime())}, {time.perf_counter() - started:.0f} s "
          "(`scripts/stress_gait.py" + (" --fast" if args.fast else "") + "`). Cells: worst FP % / worst FN % / "
          "worst offset MAE ms over the four events.\n")
    print("\n".join(markdown(rows)))


if __name__ == "__main__":
    main()
