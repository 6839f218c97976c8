"""The main job (``make demo`` / ``ncd demo``): the whole chain on the bundled bags, plus the dev data if present.

For each walking recording: train on [5, 25) s, evaluate on [25 s, end) with the node's estimator, write the
model, the evaluation JSON and the figures (segmentation, offset histograms, transition graph); for the dev pair
also Protocol B. Then the SLIP chain briefly: the learned guard's accuracy and a closed-loop hop on the learned
model. Everything lands in one folder with a ``summary.md`` (Table-I style) that says what each file is.
The SLIP training run is simulated with the seed of the bundled ``bags/slip_train`` bag, so it is that run.
Nothing is left out silently: a case that cannot run (no dev data, SLIP switched off) is named with its reason
on the console and in the summary; without the bundled bags (run from another folder) the synthetic walk is
generated again, with the seed and settings of ``make bags``, so the synthetic case always runs.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ncd_ros.data.atomic import write_text
from ncd_ros.data.bag_io import import_walking_csv, load_recording, write_recording_bag
from ncd_ros.data.paths import enclosing_bag
from ncd_ros.data.synth import synthesize_walk, walker_params
from ncd_ros.errors import InputDataError
from ncd_ros.evaluation.evaluation import Evaluation, evaluate, table_rows
from ncd_ros.evaluation.plots import plot_offsets, plot_segmentation, plot_transition_graph
from ncd_ros.gait.model import GaitModel
from ncd_ros.gait.training import GaitNCD
from ncd_ros.vocabulary import DEFAULT_TOLERANCE_S, TRAIN_DURATION_S, TRAIN_START_S

TEST_START_S = TRAIN_START_S + TRAIN_DURATION_S
# The bundled bags/synth_walk (`make bags`): 45 s at 100 Hz, seed 0, the normal walker.
SYNTH_SECONDS, SYNTH_RATE_HZ, SYNTH_SEED, SYNTH_PRESET = 45.0, 100.0, 0, "normal"
DEV_FILES = ("moore2015_s15_pre.csv", "moore2015_s15_post.csv")


# what each test of a case is, in the figures' titles
TEST_TITLES = {"test": "held out", "protocol_a": "Protocol A (held out)", "protocol_b": "Protocol B (other recording)"}


@dataclass(frozen=True)
class WalkingCase:
    """One recording to train on, and the recordings (with their scored start) to evaluate that model on."""

    name: str
    train: Path
    tests: tuple[tuple[str, Path, float], ...]


def _write_json(path: Path, content: dict) -> None:
    write_text(path, json.dumps(content, indent=2) + "\n")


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
        title = TEST_TITLES.get(label, label)
        plot_segmentation(model, result, folder / f"{label}_segmentation.png", title=title)
        plot_offsets(result, folder / f"{label}_offsets.png", title=title)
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


def synthetic_bag(bags: Path, out: Path, say: Callable[[str], None]) -> Path:
    """The bundled ``synth_walk`` bag, or the same walk generated into ``out/bags`` when it is not there."""
    bundled = bags / "synth_walk"
    if bundled.exists():
        return bundled
    generated = _without_previous_run(out / "bags" / "synth_walk")
    say(f"  synthetic: no bundled bag {bundled} (run from another folder?): generating the same walk into {generated}")
    generated.parent.mkdir(parents=True, exist_ok=True)
    walk = synthesize_walk(SYNTH_SECONDS, SYNTH_RATE_HZ, SYNTH_SEED, walker_params(SYNTH_PRESET))
    write_recording_bag(walk.joints, generated, force=walk.force)
    return generated


def _without_previous_run(bag: Path) -> Path:
    """``bag``, a previous run's copy removed: the demo's folder is rewritten on every run, and a recording edited
    since, or another ``--data``, was scored from the old copy without a word. A link is removed, not followed."""
    if bag.is_symlink() or bag.is_file():
        bag.unlink()
    elif bag.exists():
        shutil.rmtree(bag)
    return bag


def walking_cases(bags: Path, walking_dir: Path | None, out: Path,
                  say: Callable[[str], None] = print) -> tuple[list[WalkingCase], list[str]]:
    """The synthetic walk, and the dev pair (imported to bags first: the bag path end to end); with a line
    for each case that cannot run, saying why."""
    synthetic = synthetic_bag(bags, out, say)
    cases = [WalkingCase("synthetic", synthetic, (("test", synthetic, TEST_START_S),))]
    missing = [name for name in DEV_FILES if walking_dir is None or not (walking_dir / name).is_file()]
    if walking_dir is None:
        return cases, ["dev (Protocols A and B on the Moore recordings): --no-dev-data"]
    if missing:
        return cases, [f"dev (Protocols A and B on the Moore recordings): {', '.join(missing)} not found in "
                       f"{walking_dir.resolve()} (give the folder with --data, or DATA= to make demo)"]
    imported = out / "bags"
    imported.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, file in zip(("pre", "post"), DEV_FILES, strict=True):
        paths[name] = _without_previous_run(imported / Path(file).stem)
        import_walking_csv(walking_dir / file, paths[name])
    cases.append(WalkingCase("dev", paths["pre"], (("protocol_a", paths["pre"], TEST_START_S),
                                                   ("protocol_b", paths["post"], 0.0))))
    return cases, []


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
    run = run_closed_loop(SamplingMPC(model, CostWeights()), seconds)
    summary = {**accuracy, **run.summary()}
    _write_json(folder / "control.json", summary)
    # a run that ends within the 5 s of settling has no mean speed
    speed = "n/a" if summary["mean_speed"] is None else f"{summary['mean_speed']:.3f}"
    plot_run(run, folder / "trajectory.png")
    say(f"  slip: guard accuracy {100 * accuracy['accuracy_constant']:.2f} % / "
        f"{100 * accuracy['accuracy_varying']:.2f} % (constant / varying speed), {seconds:g} s hop at "
        f"{speed} m/s, fell: {summary['fell']} ({time.perf_counter() - started:.1f} s)")
    return ["### SLIP hopper", "",
            f"Learned guard vs the analytic one on held-out runs: {100 * accuracy['accuracy_constant']:.2f} % at "
            f"constant speed, {100 * accuracy['accuracy_varying']:.2f} % at varying speed. MPC on the learned model "
            f"only, {seconds:g} s from z = 2 m at rest, target 0.4 m/s: mean speed after 5 s "
            f"{speed} m/s, lowest height {summary['min_height']:.2f} m, fell: {summary['fell']}, "
            f"controller step p50 / p99 {summary['step_ms_p50']:.2f} / {summary['step_ms_p99']:.2f} ms. Figure: "
            "`slip/trajectory.png` (trajectory coloured by mode, control history); numbers: `slip/control.json`.", ""]


def run_demo(out: Path, bags: Path, walking_dir: Path | None, say: Callable[[str], None] = print,
             slip_seconds: float = 20.0) -> Path:
    """Run everything into ``out``; returns the summary's path. ``out`` is the demo's own folder, rewritten on every
    run, so it may not be (or be inside) a bag folder."""
    started = time.perf_counter()
    if (bag := enclosing_bag(out / "summary.md")) is not None:
        raise InputDataError(f"{out}: is inside the bag folder {bag}; give the demo a folder of its own")
    out.mkdir(parents=True, exist_ok=True)
    lines = ["# ncd_ros demo results", "", "Gait: trained on [5, 25) s, scored on [25 s, end) (and Protocol B on "
             "the other dev file) with the node's causal estimator; "
             f"tolerance {DEFAULT_TOLERANCE_S * 1000:g} ms; offsets and delays in ms "
             "(negative delay: announced before the event).", ""]
    cases, skipped = walking_cases(bags, walking_dir, out, say)
    if walking_dir is not None and any(case.name == "dev" for case in cases):
        lines += [f"Dev recordings: {', '.join(str(walking_dir.resolve() / name) for name in DEV_FILES)}.", ""]
    for case in cases:
        lines += run_walking_case(case, out, say)
    if slip_seconds > 0:
        lines += run_slip(out, say, slip_seconds)
    else:
        skipped.append("SLIP hopper: --slip-seconds 0")
    for note in skipped:
        say(f"  skipped {note}")
    if skipped:
        lines += ["### Skipped", "", *(f"- {note}" for note in skipped), ""]
    summary = out / "summary.md"
    lines.append(f"Total time: {time.perf_counter() - started:.1f} s.")
    write_text(summary, "\n".join(lines) + "\n")
    return summary
