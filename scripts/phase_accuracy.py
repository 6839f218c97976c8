"""Gait phase error against the contact-truth phase, NCD (what the node publishes) beside the adaptive oscillator.

    .venv/bin/python scripts/phase_accuracy.py [--data DIR] [--json]

The protocols of ``ncd benchmark`` on the recording folder (default ``../shared/data/walking``): A trains on
[5, 25) s of a recording and scores [25 s, end), B scores the ``_pre`` model on all of ``_post``. NCD: the
default ``GaitNCD`` model, run as ``ncd evaluate`` runs it (from the recording's first sample), its phase from
``ncd_ros.gait.phase`` (the node's code). Oscillator: the benchmark's ``AdaptiveOscillatorPhase`` peer fitted on the
same window, its phase 0 at its learned heel-strike phase. Error: RMSE around the circle, % of the stride.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from ncd_ros.data.bag_io import load_recording
from ncd_ros.evaluation.benchmark import plan_protocols, recording_name, recording_paths
from ncd_ros.evaluation.evaluation import evaluate, score_phase
from ncd_ros.evaluation.peers.oscillator import AdaptiveOscillatorPhase
from ncd_ros.gait.training import GaitNCD

WALKING = Path(os.environ.get("NCD_WALKING_DIR", Path(__file__).resolve().parents[2] / "shared/data/walking"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=WALKING, help="recording folder (default: %(default)s)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    recordings = {recording_name(path): load_recording(path) for path in recording_paths(args.data)}
    protocols, skipped = plan_protocols(recordings)
    rows, fitted = [], {}
    for protocol in protocols:
        if protocol.train not in fitted:
            window = recordings[protocol.train].window(protocol.train_start, protocol.train_duration)
            fitted[protocol.train] = (GaitNCD().fit(window).model_, AdaptiveOscillatorPhase().fit(window))
        model, oscillator = fitted[protocol.train]
        test = recordings[protocol.test]
        result = evaluate(model, test, start=protocol.test_start)
        ncd, stamps, scored = result.report["phase"], test.joints.stamps, test.window(protocol.test_start)
        peer_phases = oscillator.stride_phase(test)
        peer = score_phase(peer_phases, stamps, test, scored)
        # the oscillator on the samples NCD has a phase for (NCD has none until it has seen two strides)
        same = score_phase({side: np.where(np.isfinite(result.phases[side]), phase, np.nan)
                            for side, phase in peer_phases.items()}, stamps, test, scored)
        for side in ncd:
            rows.append({"protocol": protocol.label, "side": side, "ncd": ncd[side], "oscillator": peer[side],
                         "oscillator_same_samples": same[side],
                         "stride_s": float(np.median(np.diff(test.truth.events[f"{side}_heel_strike"])))})
    if args.json:
        print(json.dumps({"rows": rows, "skipped": skipped}, indent=2))
        return
    print("| protocol | leg | samples | NCD RMSE / MAE (% stride) | NCD coverage | oscillator RMSE / MAE "
          "| oscillator RMSE on NCD's samples | median stride |")
    print("|---|---|---|---|---|---|---|---|")
    for row in rows:
        ncd, peer = row["ncd"], row["oscillator"]
        print(f"| {row['protocol']} | {row['side']} | {ncd['samples']} | {ncd['rmse_pct']:.2f} / {ncd['mae_pct']:.2f} "
              f"| {100 * ncd['coverage']:.1f} % | {peer['rmse_pct']:.2f} / {peer['mae_pct']:.2f} "
              f"| {row['oscillator_same_samples']['rmse_pct']:.2f} | {row['stride_s']:.2f} s |")
    for note in skipped:
        print(f"skipped {note}")


if __name__ == "__main__":
    main()
