"""``ncd benchmark``: NCD and its peer detectors on every protocol of a recording folder, as one table."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from ncd_ros.errors import InputDataError

REPO = Path(__file__).resolve().parents[2]
SHARED_WALKING = REPO.parent / "shared" / "data" / "walking"
BUNDLED_BAGS = REPO / "bags"

# (header, width); the first three columns are text, left-aligned, the rest right-aligned.
COLUMNS = (("method", 10), ("protocol", 40), ("event", 17), ("truth", 5), ("FP", 4), ("FN", 4), ("offset", 7),
           ("std", 6), ("MAE", 6), ("delay", 7), ("p95", 7), ("train s", 8), ("run s", 7))
TEXT_COLUMNS = 3


def default_data_dir() -> Path:
    """``../shared/data/walking`` beside the repo when present, else the repo's ``bags/``."""
    return SHARED_WALKING if SHARED_WALKING.is_dir() else BUNDLED_BAGS


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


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
                 str(row["false_negatives"]), *(_ms(row[key]) for key in ("offset_ms_mean", "offset_ms_std",
                                                                          "offset_ms_mae", "delay_ms_mean",
                                                                          "delay_ms_p95")),
                 f"{row['train_s']:.2f}", f"{row['run_s']:.3f}"]
        lines.append(_line(cells) + ("" if row["emitted"] else "  (method names no such event)"))
    return lines


def run_benchmark_command(args: argparse.Namespace) -> int:
    from ncd_ros.evaluation.benchmark import METHODS, run_benchmark

    unknown = [name for name in args.methods or () if name not in METHODS]
    if unknown:
        raise InputDataError(f"--methods: unknown method {', '.join(unknown)} (choose from {', '.join(METHODS)})")
    methods = {name: METHODS[name] for name in args.methods} if args.methods else None
    folder = Path(args.data) if args.data else default_data_dir()
    started = time.perf_counter()
    result = run_benchmark(folder, methods=methods)
    seconds = time.perf_counter() - started
    if args.json:
        print(json.dumps({"data": str(folder), "seconds": seconds, "skipped": result.skipped, "rows": result.rows},
                         indent=2))
        return 0
    print(f"{folder}: {len(result.protocols)} protocol(s), tolerance 150 ms")
    print("\n".join(table_lines(result.rows)))
    for note in result.skipped:
        print(f"skipped {note}")
    print(f"benchmark took {seconds:.1f} s")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    # No import of the methods here: they pull in every peer's libraries, which every `ncd` command would pay
    # for (about 70 MB) just to build its parser; --methods is checked when the benchmark runs.
    benchmark = subparsers.add_parser(
        "benchmark", help="NCD against kinematic rules, adaptive oscillator, HMM and supervised classifier",
        description="Train every method on [5, 25) s of each recording with contact truth in DIR and score it on "
                    "[25 s, end) (protocol A); for each NAME_pre/NAME_post pair also score the NAME_pre model on "
                    "all of NAME_post (protocol B). Same causal velocities, windows and scorer for every method.")
    benchmark.add_argument("--data", metavar="DIR",
                           help=f"folder of recordings: every *.csv and bag in it (default: {SHARED_WALKING} when "
                                f"present, else {BUNDLED_BAGS})")
    benchmark.add_argument("--methods", nargs="+", metavar="METHOD",
                           help="methods to run (default all: ncd, kinematic, oscillator, hmm, supervised)")
    benchmark.add_argument("--json", action="store_true", help="rows as one JSON object on stdout")
    benchmark.set_defaults(run=run_benchmark_command)
