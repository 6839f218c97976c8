"""The main job (``make demo`` / ``ncd demo``): the whole chain on the bundled bags, plus the dev data if present.

For each walking recording: train on [5, 25) s, evaluate on [25 s, end) with the node's estimator, write the
model, the evaluation JSON and the figures (segmentation, offset histograms, transition graph); for the dev pair
also Protocol B. Then the SLIP chain briefly: the learned guard's accuracy and a closed-loop hop on the learned
model. Everything lands in one folder with a ``summary.md`` (Table-I style) that says what each file is.
The SLIP training run is simulated with the seed of the bundled ``bags/slip_train`` bag, so it is that run.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ncd_ros.data.bag_io import import_walking_csv, load_recording
from ncd_ros.evaluation.evaluation import Evaluation, evaluate, table_rows
from ncd_ros.evaluation.plots import plot_offsets, plot_segmentation, plot_transition_graph
from ncd_ros.gait.model import GaitModel
from ncd_ros.gait.training import GaitNCD

TRAIN_START_S, TRAIN_DURATION_S, TEST_START_S = 5.0, 20.0, 25.0


@dataclass(frozen=True)
class WalkingCase:
    """One recording to train on, and the recordings (with their scored start) to evaluate that model on."""

    name: str
    train: Path
    tests: tuple[tuple[str, Path, float], ...]


def _write_json(path: Path, content: dict) -> None:
    path.write_text(json.dumps(content, indent=2) + "\n")


def run_walking_case(case: WalkingCase, out: Path, say: Callable[[str], None]) -> list[str]:
    """Train, evaluate, plot; returns the summary lines for this case."""
    folder = out / case.name
    folder.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    recording = load_recording(case.train)
    model = GaitNCD().fit(recording.window(TRAIN_START_S, TRAIN_DURATION_S)).model_
    model_path = folder / "model.npz"
    model.save(model_path)
    say(f"  {case.name}: trained {model.n_modes} modes on [{TRAIN_START_S:g}, "
        f"{TRAIN_START_S + TRAIN_DURATION_S:g}) s of {case.train} in {time.perf_counter() - started:.1f} s")
    plot_transition_graph(model, folder / "transitions.png")
    lines = [f"### {case.name}", "", f"Model `{model_path.relative_to(out)}` ({model.model_id}, {model.n_modes} "
             f"modes; `ncd info` shows it), trained on [{TRAIN_START_S:g}, {TRAIN_START_S + TRAIN_DURATION_S:g}) s "
             f"of `{case.train}`. Transition graph: `{case.name}/transitions.png`.", ""]
    for label, path, start in case.tests:
        result = evaluate(GaitModel.load(model_path), load_recording(path), model_path=str(model_path), start=start)
        _write_json(folder / f"{label}.json", result.report)
        plot_segmentation(model, result, folder / f"{label}_segmentation.png")
        plot_offsets(result, folder / f"{label}_offsets.png")
        say(f"    {label}: {_headline(result)}")
        lines += [f"**{label}**: `{path}` from {start:g} s. Figures: `{case.name}/{label}_segmentation.png`, "
                  f"`{case.name}/{label}_offsets.png`; scores: `{case.name}/{label}.json`.", "", "```",
                  *table_rows(result.report), "```", ""]
    return lines


def _headline(result: Evaluation) -> str:
    scores = result.report["events"].values()
    truth = sum(s["truth"] for s in scores)
    fp = sum(s["false_positives"] for s in scores)
    fn = sum(s["false_negatives"] for s in scores)
    mae = max((s["offset_ms_mae"] for s in scores if s["offset_ms_mae"] is not None), default=float("nan"))
    return f"{truth} true events, {fp} false positives, {fn} false negatives, worst offset MAE {mae:.1f} ms"


def walking_cases(bags: Path, walking_dir: Path | None, out: Path) -> list[WalkingCase]:
    """The bundled synthetic bag, and the dev pair (imported to bags first: the bag path end to end)."""
    cases = []
    synthetic = bags / "synth_walk"
    if synthetic.exists():
        cases.append(WalkingCase("synthetic", synthetic, (("test", synthetic, TEST_START_S),)))
    if walking_dir is not None and (walking_dir / "moore2015_s15_pre.csv").is_file():
        imported = out / "bags"
        imported.mkdir(parents=True, exist_ok=True)
        paths = {}
        for name in ("pre", "post"):
            paths[name] = imported / f"moore2015_s15_{name}"
            if not paths[name].exists():
                import_walking_csv(walking_dir / f"moore2015_s15_{name}.csv", paths[name])
        cases.append(WalkingCase("dev", paths["pre"], (("protocol_a", paths["pre"], TEST_START_S),
                                                       ("protocol_b", paths["post"], 0.0))))
    return cases


def run_slip(out: Path, say: Callable[[str], None], seconds: float = 20.0) -> list[str]:
    """The SLIP chain, briefly: train on 30 s of true-model hopping (the run in ``bags/slip_train``), score the
    learned guard on held-out runs, hop ``seconds`` with the MPC on the learned model only, plot it."""
    from ncd_ros.slip.control import CostWeights, SamplingMPC, run_closed_loop
    from ncd_ros.slip.expert import evaluation_trajectories, simulate_raibert
    from ncd_ros.slip.learn import indicator_accuracy, train
    from ncd_ros.slip.plots import plot_run

    folder = out / "slip"
    folder.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    model = train(simulate_raibert(30.0, seed=0))
    model.save(folder / "model.npz")
    accuracy = {f"accuracy_{name}": indicator_accuracy(model, run) for name, run in evaluation_trajectories().items()}
    run = run_closed_loop(SamplingMPC(model, CostWeights(target=(0.0, 0.4, 1.6, 0.0, 0.0))), seconds)
    summary = {**accuracy, **run.summary()}
    _write_json(folder / "control.json", summary)
    plot_run(run, folder / "trajectory.png")
    say(f"  slip: guard accuracy {100 * accuracy['accuracy_constant']:.2f} % / "
        f"{100 * accuracy['accuracy_varying']:.2f} % (constant / varying speed), {seconds:g} s hop at "
        f"{summary['mean_speed']:.3f} m/s, fell: {summary['fell']} ({time.perf_counter() - started:.1f} s)")
    return ["### SLIP hopper", "",
            f"Learned guard vs the analytic one on held-out runs: {100 * accuracy['accuracy_constant']:.2f} % at "
            f"constant speed, {100 * accuracy['accuracy_varying']:.2f} % at varying speed. MPC on the learned model "
            f"only, {seconds:g} s from z = 2 m at rest, target 0.4 m/s: mean speed after 5 s "
            f"{summary['mean_speed']:.3f} m/s, lowest height {summary['min_height']:.2f} m, fell: {summary['fell']}, "
            f"controller step p50 / p99 {summary['step_ms_p50']:.2f} / {summary['step_ms_p99']:.2f} ms. Figure: "
            "`slip/trajectory.png` (trajectory coloured by mode, control history); numbers: `slip/control.json`.", ""]


def run_demo(out: Path, bags: Path, walking_dir: Path | None, say: Callable[[str], None] = print,
             slip_seconds: float = 20.0) -> Path:
    """Run everything into ``out``; returns the summary's path."""
    started = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    lines = ["# ncd_ros demo results", "", "Gait: trained on [5, 25) s, scored on [25 s, end) (and Protocol B on "
             "the other dev file) with the node's causal estimator; tolerance 150 ms; offsets and delays in ms "
             "(negative delay: announced before the event).", ""]
    cases = walking_cases(bags, walking_dir, out)
    if not cases:
        say(f"  no walking recordings: neither {bags / 'synth_walk'} nor the dev data in {walking_dir}")
    for case in cases:
        lines += run_walking_case(case, out, say)
    if slip_seconds > 0:
        lines += run_slip(out, say, slip_seconds)
    summary = out / "summary.md"
    lines.append(f"Total time: {time.perf_counter() - started:.1f} s.")
    summary.write_text("\n".join(lines) + "\n")
    return summary
