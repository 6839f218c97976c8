#!/usr/bin/env python3
"""Long recordings: time and peak memory of `ncd synth-walk`, `ncd train` and `ncd evaluate` on an hour at 500 Hz.

Each command runs as its own process (the installed `ncd` of the venv); peak RSS is that process's own (wait4).
Times are compared as ratios within this run: the machine may be shared, so absolute seconds vary between runs.

    .venv/bin/python scripts/bench_long.py [--minutes 60] [--rate 500] [--work DIR] [--markdown]
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from provenance import short_commit

NCD = str(Path(sys.executable).with_name("ncd"))


def measure(*args: str) -> tuple[float, float, str]:
    """Wall seconds, peak RSS (MB) and stdout of one `ncd` command."""
    started = time.perf_counter()
    process = subprocess.Popen([NCD, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(process.pid, 0)
    seconds = time.perf_counter() - started
    stdout, stderr = process.stdout.read(), process.stderr.read()
    process.returncode = os.waitstatus_to_exitcode(status)
    if process.returncode != 0:
        raise SystemExit(f"ncd {' '.join(args)} failed ({process.returncode}): {stderr.strip()}")
    return seconds, usage.ru_maxrss / 1024, stdout


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--rate", type=float, default=500.0)
    parser.add_argument("--work", type=Path, help="folder for the bags (default: a temporary one, removed)")
    parser.add_argument("--markdown", action="store_true", help="print a markdown table")
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="bench_long."))
    work.mkdir(parents=True, exist_ok=True)
    long_bag, short_bag, model = work / "long", work / "short", work / "model.npz"
    for path in (long_bag, short_bag):
        shutil.rmtree(path, ignore_errors=True)
    model.unlink(missing_ok=True)
    samples = round(args.minutes * 60 * args.rate)
    rows = []
    try:
        seconds, rss, _ = measure("synth-walk", str(long_bag), "--seconds", str(args.minutes * 60), "--rate",
                                  str(args.rate), "--seed", "0")
        rows.append((f"synth-walk {args.minutes:g} min at {args.rate:g} Hz", seconds, rss, ""))
        measure("synth-walk", str(short_bag), "--seconds", "60", "--rate", str(args.rate), "--seed", "0")
        middle = round(args.minutes * 30)
        short_s, short_rss, _ = measure("train", str(short_bag), "-o", str(work / "short.npz"), "--start", "20",
                                        "--duration", "20", "--quiet")
        long_s, long_rss, _ = measure("train", str(long_bag), "-o", str(model), "--start", str(middle),
                                      "--duration", "20", "--quiet")
        rows.append(("train, 20 s window of the 1-min bag", short_s, short_rss, "baseline"))
        rows.append((f"train, 20 s window at {middle} s of the {args.minutes:g}-min bag", long_s, long_rss,
                     f"{long_s / short_s:.2f}x the baseline"))
        seconds, rss, _ = measure("evaluate", str(long_bag), "--model", str(model), "--json")
        rows.append((f"evaluate the whole {args.minutes:g}-min bag", seconds, rss,
                     f"{samples / seconds:,.0f} samples/s"))
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)
    commit = short_commit()
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    stamp = f"commit {commit}, {platform.node()} ({os.cpu_count()} cores, shared), {when}"
    if args.markdown:
        print(f"Measured at {stamp}.\n\n| command | wall s | peak RSS MB | note |\n|---|---:|---:|---|")
        for name, seconds, rss, note in rows:
            print(f"| {name} | {seconds:.1f} | {rss:.0f} | {note} |")
    else:
        print(stamp)
        for name, seconds, rss, note in rows:
            print(f"{name:55s} {seconds:7.1f} s {rss:7.0f} MB  {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
