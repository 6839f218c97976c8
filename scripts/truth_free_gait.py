#!/usr/bin/env python3
"""Training without truth: how close the truth-free choice of decomposition comes to the truth-guided one.

    .venv/bin/python scripts/truth_free_gait.py [--data ../shared/data/walking]

On each dev case (Moore pre protocol A, Moore post protocol B from the pre model, van der Zee protocol A) and
the bundled synthetic bag (``bags/synth_walk``, protocol A) the
default ``GaitNCD`` is trained on [5, 25) s three ways: with the contact truth (the truth-guided search); with
the truth removed (the search then chooses by the regularity of the switch cycle, ``ncd_ros.gait.cycle``); and, for
reference, the candidate an arbitrary pick takes (the search's first point, as when every candidate costs the
same). The truth-free models' transitions are then named after the fact from the training window's truth
(exactly as training names them), and all three are scored by ``ncd evaluate``'s scorer on the test window.
Prints a markdown table; asserts nothing.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from provenance import short_commit  # noqa: E402

from ncd_ros.data.bag_io import load_recording  # noqa: E402
from ncd_ros.data.recording import Recording  # noqa: E402
from ncd_ros.errors import InputDataError  # noqa: E402
from ncd_ros.evaluation.evaluation import evaluate, name_after_the_fact  # noqa: E402
from ncd_ros.gait.metrics import worst_scores  # noqa: E402
from ncd_ros.gait.model import GaitModel  # noqa: E402
from ncd_ros.gait.presets import PRESETS  # noqa: E402
from ncd_ros.gait.training import GaitNCD  # noqa: E402
from ncd_ros.vocabulary import TRAIN_DURATION_S, TRAIN_START_S  # noqa: E402

PRE, POST, VDZ, SYNTH = "moore2015_s15_pre", "moore2015_s15_post", "vanderzee2022_p10_t3", "synth_walk"
TEST_START_S = TRAIN_START_S + TRAIN_DURATION_S  # Protocol A
CASES = (("Moore pre A", PRE, PRE, TEST_START_S), ("Moore post B", PRE, POST, 0.0),
         ("van der Zee A", VDZ, VDZ, TEST_START_S), ("synthetic A", SYNTH, SYNTH, TEST_START_S))


def train(estimator: GaitNCD, recording: Recording, window: Recording) -> GaitModel | str:
    """The fitted model, its transitions named from ``window``'s truth; or why no model came out."""
    try:
        model = estimator.fit(recording).model_
    except InputDataError as error:
        return f"no model ({error})"
    return model if recording.truth is not None else name_after_the_fact(model, window)


def describe(model: GaitModel | str) -> str:
    if isinstance(model, str):
        return model
    chosen = model.training["chosen"]
    return "; ".join(f"{c['channel']}: {c['basis'].split(':')[0]}, {c['window_s'] * 1000:.0f} ms, "
                     f"{c['cluster_fraction']:g}, {c['n_modes']} modes" for c in chosen) + \
        f"; dwell {model.min_dwell_s * 1000:.0f} ms"


def worst(report: dict) -> str:
    figures = worst_scores(report["events"].values())
    return f"{figures['fp_pct']:.1f} / {figures['fn_pct']:.1f} / {figures['mae_ms']:.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data" / "walking")
    args = parser.parse_args()
    started = time.perf_counter()
    recordings = {name: load_recording(args.data / f"{name}.csv") for name in (PRE, POST, VDZ)}
    recordings[SYNTH] = load_recording(REPO / "bags" / SYNTH)
    preset = PRESETS["auto"]
    first_point = {"preset": "2-mode", "bases": preset["bases"][:1], "windows_s": preset["windows_s"][:1],
                   "cluster_fractions": preset["cluster_fractions"][:1], "dwell_options_s": (0.0,)}
    models: dict[str, dict[str, GaitModel | str]] = {}
    for name in (PRE, VDZ, SYNTH):
        window = recordings[name].window(TRAIN_START_S, TRAIN_DURATION_S)
        blind = Recording(window.joints, None, window.source)
        models[name] = {"truth-guided": train(GaitNCD(), window, window),
                        "truth-free": train(GaitNCD(), blind, window),
                        "arbitrary pick": train(GaitNCD(**first_point), blind, window)}
        for kind, model in models[name].items():
            print(f"{name} {kind}: {describe(model)}", file=sys.stderr, flush=True)
    print(f"Commit {short_commit()}, {time.strftime('%Y-%m-%d', time.gmtime())}, {time.perf_counter() - started:.0f} s "
          "(`scripts/truth_free_gait.py`). Cells: worst FP % / worst FN % / worst offset MAE ms over the four "
          "events.\n")
    kinds = ("truth-guided", "truth-free", "arbitrary pick")
    print("| case | " + " | ".join(kinds) + " |\n|---|" + "---|" * len(kinds))
    for label, source, test, start in CASES:
        cells = [worst(evaluate(model, recordings[test], start=start).report)
                 if isinstance(model := models[source][kind], GaitModel) else "no model" for kind in kinds]
        print(f"| {label} | " + " | ".join(cells) + " |")
    print("\n| recording | " + " | ".join(kinds) + " |\n|---|" + "---|" * len(kinds))
    for name in (PRE, VDZ, SYNTH):
        print(f"| {name} | " + " | ".join(describe(models[name][kind]) for kind in kinds) + " |")


if __name__ == "__main__":
    main()
