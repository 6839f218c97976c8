"""``ncd benchmark``: NCD and its peer detectors on every protocol of a recording folder, as one table."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from ncd_ros.cli.arguments import non_negative, positive
from ncd_ros.cli.text import fixed
from ncd_ros.errors import InputDataError
from ncd_ros.vocabulary import (
    BENCHMARK_CLEAR,
    BENCHMARK_METHODS,
    BENCHMARK_RESAMPLES,
    DEFAULT_TOLERANCE_S,
    TRAIN_DURATION_S,
    TRAIN_START_S,
)

if TYPE_CHECKING:
    from ncd_ros.evaluation.benchmark import MethodSummary

# Relative to the working directory, as ``ncd demo`` resolves its folders: the repository root on a clone.
SHARED_WALKING = Path("../shared/data/walking")
BUNDLED_BAGS = Path("bags")

# (header, width); the first three columns are text, left-aligned, the rest right-aligned.
COLUMNS = (("method", 10), ("protocol", 40), ("event", 17), ("truth", 5), ("FP", 4), ("FN", 4), ("offset", 7),
           ("std", 6), ("MAE", 6), ("delay", 7), ("p95", 7), ("train s", 8), ("run s", 7))
TEXT_COLUMNS = 3


def default_data_dir() -> Path:
    """``../shared/data/walking`` when present (from the working directory), else ``bags``."""
    return SHARED_WALKING if SHARED_WALKING.is_dir() else BUNDLED_BAGS


def summary_lines(summaries: list[MethodSummary]) -> list[str]:
    """One line per method: rows where its offset MAE is the lowest of the methods run (with two or more methods,
    how far resampling the strides moves that count and which rows they decide), rows with any FP/FN; then what the
    resampling is."""
    width = max((len(s.method) for s in summaries), default=0)
    compared = len(summaries) > 1  # with one method every ranked row is its own
    lines = [f"{s.method:{width}s}  lowest MAE in {s.lowest_mae:2d} of {s.rows} rows"
             + (f" (SD {s.lowest_mae_sd:.1f} over resampled strides; clearly in {s.clearly_lowest:2d}, clearly not in "
                f"{s.clearly_not_lowest:2d}, too close in {s.too_close:2d})" if compared else "")
             + f", FP or FN in {s.with_errors:2d} of {s.rows} rows" for s in summaries]
    if compared:
        lines.append(f"resampled strides: each row's (protocol and event's) scored truth events drawn with "
                     f"replacement {BENCHMARK_RESAMPLES} times, the same draws for every method; SD: the count's "
                     f"standard deviation over the draws; clearly (not): lowest in at least {BENCHMARK_CLEAR:.0%} "
                     f"(at most {1 - BENCHMARK_CLEAR:.0%}) of the draws")
    return lines


def _line(cells: list[str]) -> str:
    return " ".join(cell.ljust(width) if i < TEXT_COLUMNS else cell.rjust(width)
                    for i, (cell, (_, width)) in enumerate(zip(cells, COLUMNS, strict=True)))


def table_lines(rows: list[dict]) -> list[str]:
    """One line per (method, protocol, event); offsets and delays in ms, train and run time in s."""
    lines = [_line([name for name, _ in COLUMNS]) + "  (offset, std, MAE, delay, p95 in ms)"]
    for row in rows:
        protocol = row["protocol"] + " " + (row["train"] if row["train"] == row["test"]
                                            else f"{row['train']}->{row['test']}")
        cells = [row["method"], protocol, row["event"], str(row["truth"]), str(row["false_positives"]),
                 str(row["false_negatives"]), *(fixed(row[key]) for key in ("offset_ms_mean", "offset_ms_std",
                                                                          "offset_ms_mae", "delay_ms_mean",
                                                                          "delay_ms_p95")),
                 f"{row['train_s']:.2f}", f"{row['run_s']:.3f}"]
        lines.append(_line(cells) + ("" if row["emitted"] else "  (method names no such event)"))
    return lines


def run_benchmark_command(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from ncd_ros.evaluation.benchmark import METHODS, run_benchmark, summarise

    methods = {name: METHODS[name] for name in args.methods} if args.methods else None
    folder = Path(args.data) if args.data else default_data_dir()
    if not args.data and not folder.is_dir():
        raise InputDataError(f"neither {SHARED_WALKING} nor {BUNDLED_BAGS} is here ({Path.cwd()}): run from the "
                             "repository root or give --data DIR")
    if not args.data and folder == BUNDLED_BAGS:  # a 4-row synthetic table must not pass for the real one
        print(f"ncd benchmark: no {SHARED_WALKING} here: benchmarking the bundled synthetic recordings in "
              f"{BUNDLED_BAGS} (give --data DIR for others)", file=sys.stderr, flush=True)
    started = time.perf_counter()
    result = run_benchmark(folder, methods=methods, train_start=args.train_start,
                           train_duration=args.train_duration,
                           progress=lambda line: print(f"ncd benchmark: {line}", file=sys.stderr, flush=True))
    seconds = time.perf_counter() - started
    summaries = summarise(result.rows)
    if args.json:
        print(json.dumps({"data": str(folder), "train_start_s": args.train_start,
                          "train_duration_s": args.train_duration, "seconds": seconds, "skipped": result.skipped,
                          "summary": [asdict(s) for s in summaries], "rows": result.rows}, indent=2))
        return 0
    train_end = args.train_start + args.train_duration
    print(f"{folder}: {len(result.protocols)} protocol(s), train [{args.train_start:g}, {train_end:g}) s, "
          f"tolerance {DEFAULT_TOLERANCE_S * 1000:g} ms")
    print("\n".join(table_lines(result.rows)))
    print("\n".join(summary_lines(summaries)))
    for note in result.skipped:
        print(f"skipped {note}")
    print(f"benchmark took {seconds:.1f} s")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    benchmark = subparsers.add_parser(
        "benchmark", help="NCD against kinematic rules, adaptive oscillator, HMM and supervised classifier",
        description="Train every method on [S, S + D) s of each recording with contact truth in DIR and score it "
                    "on [S + D, end) (protocol A); for each NAME_pre/NAME_post pair also score the NAME_pre model "
                    "on all of NAME_post (protocol B). Same causal velocities, windows and scorer for every method. "
                    "A recording that is not a walking recording, is not in radians and seconds, has no contact "
                    "truth (or no contact event in the training window) or is too short is skipped with the "
                    "reason. The summary counts, per method, the rows (one per protocol and event) where its offset "
                    "MAE is the lowest of the methods run and the rows with any false positive or negative; with "
                    f"two or more methods also the count's standard deviation over {BENCHMARK_RESAMPLES} resamples "
                    "of each row's strides (the same for every method) and the rows it is clearly lowest in (in at "
                    f"least {BENCHMARK_CLEAR:.0%} of the resamples), clearly not (at most {1 - BENCHMARK_CLEAR:.0%}) "
                    "or too close to call.")
    benchmark.add_argument("--data", metavar="DIR",
                           help=f"folder of recordings: every *.csv and bag in it (default: {SHARED_WALKING} when "
                                f"present, else {BUNDLED_BAGS}; relative to the working directory)")
    benchmark.add_argument("--train-start", metavar="S", type=non_negative, default=TRAIN_START_S,
                           help="start of the training window, s from each recording's first sample "
                                f"(default {TRAIN_START_S:g})")
    benchmark.add_argument("--train-duration", metavar="D", type=positive, default=TRAIN_DURATION_S,
                           help=f"length of the training window, s (default {TRAIN_DURATION_S:g}); scoring starts "
                                "where it ends")
    benchmark.add_argument("--methods", nargs="+", choices=BENCHMARK_METHODS, metavar="METHOD",
                           help=f"methods to run (default all: {' '.join(BENCHMARK_METHODS)})")
    benchmark.add_argument("--json", action="store_true", help="rows as one JSON object on stdout")
    benchmark.set_defaults(run=run_benchmark_command)
