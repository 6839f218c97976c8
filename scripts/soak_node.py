#!/usr/bin/env python3
"""Soak the gait-phase node: a real recording, looped, at 500 Hz for 30 minutes.

The node runs as its own process (the real executable), a publisher process sends the recording resampled to
the rate on a fixed schedule, and this process counts every ``mode`` answer: the tooling of ``ncd bench-node``
(:class:`ncd_ros.ros.bench.NodeBench`), one measured phase per minute. Per minute it prints the samples
sent, received by the node and answered (so a loss shows on which side it happened), end-to-end latency
(publish -> mode received) p50/p99/max, the node's in-callback p99, CPU share and RSS (from /proc), what the
node's own /diagnostics said (samples rejected, messages dropped, events emitted) and the machine's load
average; at the end the totals and the memory growth. Between phases the stream pauses for the bench's 1.5 s
settle time, so the node restarts its estimator once a minute (a gap), as after any pause.

    .venv/bin/python scripts/soak_node.py                        # 30 min, dev model trained on the fly
    .venv/bin/python scripts/soak_node.py --minutes 10 --model M --recording BAG_OR_CSV --json out.json

Not part of the test run; ``pytest -m soak`` runs it for one short minute.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

DEV_RECORDING = REPO.parent / "shared" / "data" / "walking" / "moore2015_s15_pre.csv"
COLUMNS = ("minute", "sent", "node got", "answered", "lost", "e2e p50 us", "e2e p99 us", "e2e max us", "cmp p99 us",
           "cb p99 us", "cpu %", "rss MB", "rejected", "dropped", "events", "load 1m")


def train_dev_model(recording: Path, folder: Path) -> Path:
    """The dev model of the tests: the default search on [5, 25) s of the recording."""
    from ncd_ros.data.bag_io import load_recording
    from ncd_ros.gait.training import GaitNCD
    from ncd_ros.vocabulary import TRAIN_DURATION_S, TRAIN_START_S

    path = folder / "soak_model.npz"
    GaitNCD().fit(load_recording(recording).window(TRAIN_START_S, TRAIN_DURATION_S)).model_.save(path)
    return path


def _diagnostics_delta(bench, since_ns: int, key: str) -> int:
    """Growth of a counter the node reports in /diagnostics over the statuses received after ``since_ns``."""
    values = [int(v[key]) for stamp, v in bench.probe.diagnostics if stamp > since_ns and key in v]
    before = [int(v[key]) for stamp, v in bench.probe.diagnostics if stamp <= since_ns and key in v]
    return (values[-1] - (before[-1] if before else 0)) if values else 0


def soak(model: Path, recording: Path, minutes: float, rate_hz: float, phase_s: float = 60.0,
         report=print) -> dict:
    """Run the soak; ``report`` gets each table line as it is measured. Returns rows and the summary."""
    from ncd_ros.ros.bench import NodeBench

    bench = NodeBench(str(model), str(recording))
    rows = []
    report(" ".join(f"{name:>10}" for name in COLUMNS))
    try:
        bench.phase(rate_hz, 2.0)  # warm-up, not counted
        phases = max(1, round(minutes * 60 / phase_s))
        for number in range(1, phases + 1):
            since = time.monotonic_ns()
            phase = bench.phase(rate_hz, phase_s)
            latency = phase["latency_us"] or {}
            row = {
                "minute": round(number * phase_s / 60, 2), "sent": phase["sent"], "node got": phase["node_received"],
                "answered": phase["received"],
                "lost": phase["lost"], "e2e p50 us": latency.get("p50"), "e2e p99 us": latency.get("p99"),
                "e2e max us": latency.get("max"),
                "cmp p99 us": (phase["compute_us"] or {}).get("p99"),
                "cb p99 us": (phase["callback_us"] or {}).get("p99_worst_period"),
                "cpu %": phase["node_cpu_percent"], "rss MB": round(phase["node_rss_kb"]["end"] / 1024, 2),
                "rejected": _diagnostics_delta(bench, since, "rejected"),
                "dropped": _diagnostics_delta(bench, since, "dropped"),
                "events": _diagnostics_delta(bench, since, "events"),
                "load 1m": round(os.getloadavg()[0], 2),  # the machine is shared: latency depends on it
                "rss_start_kb": phase["node_rss_kb"]["start"], "rss_end_kb": phase["node_rss_kb"]["end"],
            }
            rows.append(row)
            report(" ".join(f"{row[name] if row[name] is not None else '-':>10}" for name in COLUMNS))
    finally:
        bench.close()
    p99s = [row["e2e p99 us"] for row in rows if row["e2e p99 us"] is not None]
    summary = {
        "model": str(model), "recording": str(recording), "rate_hz": rate_hz, "minutes": minutes,
        "sent": sum(row["sent"] for row in rows), "node_got": sum(row["node got"] for row in rows),
        "answered": sum(row["answered"] for row in rows),
        "lost": sum(row["lost"] for row in rows), "rejected": sum(row["rejected"] for row in rows),
        "dropped": sum(row["dropped"] for row in rows), "events": sum(row["events"] for row in rows),
        "rss_kb_start": rows[0]["rss_start_kb"], "rss_kb_end": rows[-1]["rss_end_kb"],
        "rss_growth_mb": round((rows[-1]["rss_end_kb"] - rows[0]["rss_start_kb"]) / 1024, 2),
        "e2e_p99_us_worst_minute": max(p99s) if p99s else None,
        "e2e_p99_us_median_minute": sorted(p99s)[len(p99s) // 2] if p99s else None,
    }
    report(json.dumps(summary))
    return {"rows": rows, "summary": summary}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=30.0, help="soak duration (default 30)")
    parser.add_argument("--rate", type=float, default=500.0, help="JointState rate, Hz (default 500)")
    parser.add_argument("--phase-seconds", type=float, default=60.0, help="one table row per phase (default 60)")
    parser.add_argument("--model", type=Path, help="gait model (default: trained on the dev recording now)")
    parser.add_argument("--recording", type=Path, default=DEV_RECORDING, help="recording sent, looped")
    parser.add_argument("--json", type=Path, help="also write rows and summary to this JSON file")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        model = args.model or train_dev_model(args.recording, Path(folder))
        result = soak(model, args.recording, args.minutes, args.rate, args.phase_seconds,
                      report=lambda line: print(line, flush=True))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0 if result["summary"]["lost"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
