#!/usr/bin/env python3
"""Start-up benchmark: wall time and peak memory of ``ncd --help`` and a few subcommands' ``--help``.

    .venv/bin/python scripts/bench_startup.py [--runs 5] [--ncd .venv/bin/ncd] [--compare DIR] [--markdown]

Each command runs ``--runs`` times, interleaved with the others, so a shared machine's load hits them alike;
the first row, the bare interpreter (``python -c pass``), is the floor that load sets, and the ratio column is
each median over it. Runs the installed ``ncd`` (``make setup`` first) unless ``--ncd`` names another;
``--compare DIR`` adds ``python -m ncd_ros.cli --help`` run from another source tree (say an older commit's
``git archive``), in the same interleaved rounds. Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SUBCOMMANDS = ("train", "evaluate", "benchmark", "synth-walk", "slip")


def run_once(argv: list[str], cwd: str | None = None) -> tuple[float, float]:
    """Wall time (s) and peak resident memory (MB) of one run of ``argv``, its output discarded."""
    started = time.perf_counter()
    process = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=cwd)
    _, status, usage = os.wait4(process.pid, 0)
    seconds = time.perf_counter() - started
    process.returncode = os.waitstatus_to_exitcode(status)
    if process.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} exited with {process.returncode}")
    return seconds, usage.ru_maxrss / 1024.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="runs of each command (default 5)")
    parser.add_argument("--ncd", default=str(REPO / ".venv" / "bin" / "ncd"), help="the ncd executable")
    parser.add_argument("--compare", metavar="DIR", help="also time `python -m ncd_ros.cli --help` in this source tree")
    parser.add_argument("--markdown", action="store_true", help="print a Markdown table")
    args = parser.parse_args()
    python = str(Path(args.ncd).with_name("python"))
    commands = {"python -c pass (floor)": [python, "-c", "pass"], "ncd --help": [args.ncd, "--help"],
                **{f"ncd {name} --help": [args.ncd, name, "--help"] for name in SUBCOMMANDS}}
    folders = dict.fromkeys(commands)
    if args.compare:
        label = f"ncd --help in {args.compare}"
        commands[label], folders[label] = [python, "-m", "ncd_ros.cli", "--help"], args.compare
    times: dict[str, list[float]] = {label: [] for label in commands}
    memory: dict[str, list[float]] = {label: [] for label in commands}
    for _ in range(args.runs):
        for label, argv in commands.items():
            seconds, megabytes = run_once(argv, folders[label])
            times[label].append(seconds)
            memory[label].append(megabytes)
    floor = statistics.median(times["python -c pass (floor)"])
    header = ("command", "median s", "min s", "max s", "x floor", "peak MB")
    rows = [(label, f"{statistics.median(t):.3f}", f"{min(t):.3f}", f"{max(t):.3f}",
             f"{statistics.median(t) / floor:.1f}", f"{max(memory[label]):.0f}") for label, t in times.items()]
    print(f"{args.runs} runs each, interleaved; {os.cpu_count()} CPUs, load average "
          f"{' '.join(f'{load:.1f}' for load in os.getloadavg())}")
    if args.markdown:
        print("| " + " | ".join(header) + " |")
        print("|" + "|".join("---" if i == 0 else "---:" for i in range(len(header))) + "|")
        for row in rows:
            print("| " + " | ".join(row) + " |")
    else:
        print(f"{header[0]:28s}" + "".join(f"{cell:>10s}" for cell in header[1:]))
        for row in rows:
            print(f"{row[0]:28s}" + "".join(f"{cell:>10s}" for cell in row[1:]))


if __name__ == "__main__":
    sys.exit(main())
