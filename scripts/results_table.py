#!/usr/bin/env python3
"""The README's results table: one row per dev recording and protocol, NCD with its peers beside it.

    .venv/bin/python scripts/results_table.py [--data ../shared/data/walking] [--train-start 5] [--train-duration 20]

Runs ``ncd benchmark``'s protocols (every recording with truth: protocol A, train on the window and score the
rest; every ``_pre``/``_post`` pair: protocol B) with NCD and the unsupervised peers, and prints, per protocol,
the worst case over the four events: NCD's false positive and negative rates, offset MAE and delay p95, then each
peer's worst offset MAE with its false positives + negatives. Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from ncd_ros.errors import NcdError  # noqa: E402
from ncd_ros.evaluation.benchmark import METHODS, run_benchmark  # noqa: E402
from ncd_ros.gait.metrics import worst_scores  # noqa: E402

PEERS = ("kinematic", "oscillator", "hmm")


def ms(value: float) -> str:
    return "-" if math.isinf(value) else f"{value:.1f} ms"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data" / "walking")
    parser.add_argument("--train-start", type=float, default=5.0)
    parser.add_argument("--train-duration", type=float, default=20.0)
    args = parser.parse_args()
    try:
        result = run_benchmark(args.data, methods={name: METHODS[name] for name in ("ncd", *PEERS)},
                               train_start=args.train_start, train_duration=args.train_duration)
    except NcdError as error:
        print(f"results_table.py: error: {error}", file=sys.stderr)
        return 2
    print("| protocol | events | NCD FP | NCD FN | NCD MAE | NCD delay p95 | "
          + " | ".join(f"{peer} MAE (FP+FN)" for peer in PEERS) + " |")
    print("|---|---|---|---|---|---|" + "---|" * len(PEERS))
    for protocol in result.protocols:
        by_method = {method: worst_scores([row for row in result.rows
                                           if (row["protocol"], row["train"], row["test"]) ==
                                           (protocol.name, protocol.train, protocol.test)
                                           and row["method"] == method])
                     for method in ("ncd", *PEERS)}
        ncd = by_method["ncd"]
        print(f"| {protocol.label} | {ncd['events']} | {ncd['fp_pct']:.1f} % | {ncd['fn_pct']:.1f} % | "
              f"{ms(ncd['mae_ms'])} | {ms(ncd['delay_p95_ms'])} | "
              + " | ".join(f"{ms(by_method[peer]['mae_ms'])} ({by_method[peer]['errors']})" for peer in PEERS) + " |")
    for note in result.skipped:
        print(f"skipped: {note}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
