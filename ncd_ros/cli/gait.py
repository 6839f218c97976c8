"""Gait-model subcommands: ``train``, ``evaluate``, ``info``."""

from __future__ import annotations

import argparse
import inspect
import json
import math
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ncd_ros.cli.arguments import add_force, check_figure, check_output, check_outputs, non_negative, positive
from ncd_ros.cli.text import number, printable
from ncd_ros.data.paths import check_input_path
from ncd_ros.errors import InputDataError, brief
from ncd_ros.gait.presets import PRESETS
from ncd_ros.vocabulary import DEFAULT_TOLERANCE_S, JOINT_NAMES, JOINT_TOPIC, OFFSET_DRIFT_WARN_DEG, joint_side

DATA_KEYS = ("joint_names", "joint_topic")
# a number with an exponent that YAML 1.1 (PyYAML) reads as a string: 1e-6, -2E+3, .5e3 (it wants 1.0e-6)
EXPONENT_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$")
# `ncd info` lays out this many levels of a model's header; deeper ones (no model of ours has them, a crafted file
# may: the loader accepts what JSON nests) are printed as JSON on one line.
INFO_DEPTH = 8
# Share of an event's truth that ``ncd evaluate`` finds missed or falsely detected before it says what usually causes
# that much: a model that works misses a few percent; one fed other joints than it learnt, most.
MOSTLY_WRONG = 0.5

if TYPE_CHECKING:
    from ncd_ros.evaluation.evaluation import Evaluation, StreamedEvaluation
    from ncd_ros.gait.model import Channel


def _is_csv(path: str) -> bool:
    return Path(path).suffix.lower() == ".csv"


def _warn(command: str, message: str) -> None:
    print(f"ncd {command}: warning: {message}", file=sys.stderr, flush=True)


def _config(path: str | None) -> dict:
    """The YAML training config: GaitNCD parameters plus ``joint_names`` / ``joint_topic``; unknown keys are errors."""
    import yaml

    from ncd_ros.gait.training import GaitNCD

    if path is None:
        return {}
    class ConfigLoader(yaml.SafeLoader):
        """YAML 1.1 as PyYAML reads it, but ``1e-6`` is a number as in YAML 1.2 (1.1 wants ``1.0e-6``; the
        string then failed the parameter's check, as if the value were wrong)."""

    ConfigLoader.add_implicit_resolver("tag:yaml.org,2002:float", EXPONENT_FLOAT, list("-+0123456789."))
    check_input_path(path, "a YAML file")
    try:
        config = yaml.load(Path(path).read_text(), ConfigLoader) or {}  # a SafeLoader: no objects
    except yaml.YAMLError as error:
        raise InputDataError(f"{path}: not valid YAML ({str(error).splitlines()[0]})") from None
    except RecursionError:  # PyYAML's pure-Python parser recurses once per level of nesting
        raise InputDataError(f"{path}: nested thousands of levels deep; a config is a flat mapping") from None
    if not isinstance(config, dict) or not all(isinstance(key, str) for key in config):
        raise InputDataError(f"{path}: the config must be a mapping of parameter names to values")
    allowed = set(inspect.signature(GaitNCD).parameters) - {"progress"} | set(DATA_KEYS)
    unknown = sorted(set(config) - allowed)
    if unknown:
        raise InputDataError(f"{path}: unknown config key(s) {', '.join(unknown)}; known: {', '.join(sorted(allowed))}")
    names, topic = config.get("joint_names"), config.get("joint_topic")
    if not (names is None or (isinstance(names, list) and all(isinstance(name, str) and name for name in names))):
        raise InputDataError(f"{path}: joint_names must be a list of joint names, got {brief(names)}")
    if not (topic is None or (isinstance(topic, str) and topic)):
        raise InputDataError(f"{path}: joint_topic must be a topic name, got {brief(topic)}")
    return config


def run_train(args: argparse.Namespace) -> int:
    from ncd_ros.data.bag_io import load_joint_recording
    from ncd_ros.data.truth import FORCE_THRESHOLD_N
    from ncd_ros.data.units import sample_rate_hz
    from ncd_ros.gait.training import GaitNCD, unusable_channels

    check_output(args.output, args.force, inputs=(args.bag, args.config))
    config = _config(args.config)
    if args.preset:
        config["preset"] = args.preset
    # the data keys leave the config whatever the flags say (they are no GaitNCD parameters); the flags win
    config_names, config_topic = (config.pop(key, None) for key in DATA_KEYS)
    joint_names = args.joint_names or config_names
    joint_topic = args.joint_topic or config_topic or JOINT_TOPIC
    progress = None if args.quiet else (lambda line: print(line, file=sys.stderr, flush=True))
    estimator = GaitNCD(**config, progress=progress)
    try:
        estimator.check_params()
    except InputDataError as error:
        raise InputDataError(f"{args.config or 'ncd train'}: {error}") from None
    names_from = "--joint-names" if args.joint_names else f"{args.config}: joint_names"
    window = load_joint_recording(args.bag, joint_names, joint_topic, args.start, args.duration, names_from)
    if len(window.joints) < 3:
        end = "the end" if args.duration is None else f"{args.start + args.duration:g} s"
        raise InputDataError(f"{args.bag}: {len(window.joints)} samples in the training window "
                             f"[{args.start:g} s, {end}) (s from the recording's first sample)")
    period = 1.0 / sample_rate_hz(window.joints.stamps)
    if args.duration is not None and window.joints.duration + 2 * period < args.duration:
        _warn("train", f"{args.bag}: the training window [{args.start:g} s, {args.start + args.duration:g} s) holds "
                       f"only {window.joints.duration:.1f} s of samples (the recording ends, or has a gap, inside "
                       "it): trained on those")
    model = estimator.fit(window).model_
    model.save(args.output)
    print(f"model {model.model_id} -> {args.output}: {len(model.channels)} channel(s), {model.n_modes} modes, "
          f"trained on {window.joints.duration:.1f} s at {model.sample_rate_hz:.0f} Hz in "
          f"{model.training['seconds']:.1f} s ({model.training['candidates']} candidates)")
    blind = model.training["criterion"] != "contact truth"
    for chosen in model.training["chosen"]:
        print(f"  channel {chosen['channel']}: basis {chosen['basis']}, window {chosen['window_s'] * 1000:.0f} ms, "
              f"cluster fraction {chosen['cluster_fraction']}, {chosen['n_modes']} modes, "
              f"{'cycle' if blind else 'fold'} cost {chosen['validation_cost']:.3f}")
    for transition in model.transitions:
        if transition.event:
            channel = model.channels[transition.channel]
            print(f"  {transition.event:18s} = {channel.mode_name(transition.source)}->"
                  f"{channel.mode_name(transition.target)}, offset {transition.offset_s * 1000:+.1f} ms")
    if model.voters:
        print(f"  {len(model.voters)} more channel(s) vote on the event times; an event is emitted once "
              + ", ".join(f"{needed} ({name})" for name, needed in model.votes_needed.items())
              + " of its transitions agree")
    if blind:
        # foot signals that make no event: a force in kN, or negative upward, never crosses the newton threshold
        signals = ("" if window.truth is None else
                   " (the recording has foot force or contact signals, but they make no heel strike or toe-off "
                   f"here: a force must be in N, positive upward, and cross {FORCE_THRESHOLD_N:g} N)")
        _warn("train", f"{args.bag}: no contact truth in the training window{signals}: the decomposition was chosen "
                       "by the regularity of its switch cycle, not by event scores, and no transition is named after "
                       "a gait event (the node publishes them as mode_a->mode_b); name them with transition_names "
                       "in --config, or train on a recording with contact truth to name and score them")
    if "legs" in PRESETS[estimator.preset]["scopes"] and "legs" not in estimator.scopes_:
        unsided = [name for name in model.joint_names if joint_side(name) is None]
        _warn("train", f"{args.bag}: no per-leg channel was searched, only one over all joints: joint "
                       f"{', '.join(unsided or model.joint_names)} does not say its leg in its name (a word left or "
                       "l, right or r, as in left_hip, l_hip_flexion, hip_r), or a leg has no joint")
    for chosen in unusable_channels(model):
        _warn("train", f"{args.bag}: channel {chosen['channel']}: scored on the folds of the window, the best "
                       "candidate's missed and false events are at least as many as the truth events (fold "
                       f"cost {chosen['validation_cost']:.2f} for {chosen['events']} events): the model is not "
                       "usable as is; check the joint names, units and contact truth, or train on a longer "
                       "window")
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    from ncd_ros.data.bag_io import WINDOW_MARGIN_S, BagRecordingStream, load_joint_recording
    from ncd_ros.data.units import UnitCheckedChunks, rate_mismatch, sample_rate_hz
    from ncd_ros.evaluation.evaluation import evaluate, evaluate_chunks, phase_line, table_rows, write_events_csv
    from ncd_ros.gait.model import GaitModel

    if args.end is not None and args.end <= args.start:
        raise InputDataError(f"--end {args.end:g} is not after --start {args.start:g}")
    model = GaitModel.load(args.model)
    joint_names = model.data_joint_names(args.joint_names)
    check_outputs(args.force, (args.plot, args.events_csv), inputs=(args.bag, args.model))
    check_figure(args.plot)
    joint_topic = args.joint_topic or JOINT_TOPIC
    options = {"model_path": args.model, "start": args.start, "end": args.end,
               "tolerance_s": args.tolerance_ms / 1000.0, "cold_start": args.cold_start}

    def warn_rate(rate_hz: float) -> None:
        if mismatch := rate_mismatch(model.sample_rate_hz, rate_hz):
            _warn("evaluate", f"{args.bag}: {mismatch}")

    result: Evaluation | StreamedEvaluation
    if args.plot or _is_csv(args.bag):  # the figure needs every sample: the fed span is read into memory
        # past --end by the stream's truth margin: the truth phase of the last stride needs the next heel strike
        span = None if args.end is None else args.end + WINDOW_MARGIN_S
        recording = load_joint_recording(args.bag, joint_names, joint_topic, 0.0, span)
        warn_rate(sample_rate_hz(recording.joints.stamps))
        result = evaluate(model, recording, **options)
        if args.plot:
            from ncd_ros.evaluation.plots import plot_segmentation  # matplotlib: 30 MB, only for a figure

            plot_segmentation(model, result, args.plot)
    else:  # a bag of any length in bounded memory
        stream = BagRecordingStream(args.bag, end=args.end, joint_topic=joint_topic, joint_names=joint_names)
        result = evaluate_chunks(model, UnitCheckedChunks(stream, on_rate=warn_rate), **options)
    events = result.scored_events
    if args.events_csv:
        write_events_csv(events, args.events_csv)
    drifted = {name: value for name, value in (result.report["offset_drift_deg"] or {}).items()
               if abs(value) > OFFSET_DRIFT_WARN_DEG}
    if drifted:
        _warn("evaluate", f"{args.bag}: joint offsets drifted from the training's by "
                          + ", ".join(f"{name} {value:+.0f} deg" for name, value in drifted.items())
                          + " (compensated, as in the node): beyond a sensor shift, check those joints' sign and "
                          "zero")
    if wrong := _mostly_wrong(result.report):
        _warn("evaluate", f"{args.bag}: {wrong}: a model this far off is usually fed other joints than it learnt; "
                          f"check that {', '.join(joint_names)} are, in this order, its "
                          f"{', '.join(model.joint_names)} (the side, sign and zero of each), or that it was "
                          "trained on this subject")
    if args.json:
        print(json.dumps(result.report, indent=2))
        return 0
    report = result.report
    print(f"{report['bag']}: {report['samples']} samples, {report['duration_s']:.1f} s, model "
          f"{model.model_id} ({report['n_modes']} modes), tolerance {report['tolerance_ms']:.0f} ms")
    # the scored window runs from its first sample to its last, both included (end_s is just after the last)
    window = f"[{number(report['start_s'])}, {number(report['end_s'])}] s"
    if report["events"]:
        print("\n".join(table_rows(report)))
        if report["other_events"]:
            print(f"{report['other_events']} other events emitted in {window} (transitions with no truth to "
                  "score against)")
    else:
        print(f"no contact truth to score against; {len(events)} events emitted in {window}")
    if (line := phase_line(report)) is not None:
        print(line)
    if args.events_csv:
        print(f"{len(events)} events in {window} -> {args.events_csv}")
    return 0


def _mostly_wrong(report: dict) -> str:
    """The events of ``report`` that the model names and gets mostly wrong (missed plus false at least
    ``MOSTLY_WRONG`` of their truth), as text; empty when there are none."""
    return ", ".join(f"{name} {scores['false_negatives']} of {scores['truth']} missed and "
                     f"{scores['false_positives']} false"
                     for name, scores in report["events"].items()
                     if scores["emitted"] and scores["truth"]
                     and scores["false_negatives"] + scores["false_positives"] >= MOSTLY_WRONG * scores["truth"])


def run_info(args: argparse.Namespace) -> int:
    from ncd_ros.gait.model import GaitModel

    model = GaitModel.load(args.model)

    def describe(channel: Channel) -> dict:
        return {"name": channel.name, "joints": [model.joint_names[i] for i in channel.joint_indices],
                "basis": channel.basis, "n_modes": channel.n_modes, "lifted_features": channel.lift.n_features}

    summary = {
        "model_id": model.model_id,
        "joint_names": list(model.joint_names),
        "sample_rate_hz": model.sample_rate_hz,
        "velocity": f"{model.velocity_source}, {model.velocity_taps}-sample causal slope",
        "min_dwell_s": model.min_dwell_s,
        "offset_tracking": (f"time constant {model.offset_time_constant_s:g} s, from the training means "
                            + " ".join(f"{math.degrees(v):.1f}" for v in model.position_reference) + " deg"
                            if model.tracks_offsets else "off"),
        "n_modes": model.n_modes,
        "channels": [describe(c) for c in model.channels],
        "transitions": [{"name": model.transition_name(t), "channel": model.channels[t.channel].name,
                         "from": model.channels[t.channel].mode_name(t.source),
                         "to": model.channels[t.channel].mode_name(t.target),
                         "offset_ms": t.offset_s * 1000, "count": t.count} for t in model.transitions],
        "voters": [{"voter": index, **describe(c)} for index, c in enumerate(model.voters)],  # as `votes` names them
        "votes": [{"event": t.event, "voter": t.channel, "offset_ms": t.offset_s * 1000, "count": t.count}
                  for t in model.voter_transitions if t.event],
        "training": model.training,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    for key, value in summary.items():
        print("\n".join(printable(line) for line in _info_lines(key, value)))
    return 0


def _inline(value: object, depth: int = 0) -> str:
    if depth >= INFO_DEPTH and isinstance(value, dict | list | tuple):
        return json.dumps(value)
    if isinstance(value, dict):
        return ", ".join(f"{key}={_inline(item, depth + 1)}" for key, item in value.items())
    if isinstance(value, list | tuple):
        return " ".join(_inline(item, depth + 1) for item in value)
    return number(value)


def _info_lines(key: str, value: object, indent: str = "", depth: int = 0) -> list[str]:
    """``key: value`` for people: numbers to 6 significant digits, a mapping or a list of records one per line."""
    if isinstance(value, dict) and depth < INFO_DEPTH:
        return [f"{indent}{key}:"] + [line for k, v in value.items()
                                      for line in _info_lines(k, v, indent + "  ", depth + 1)]
    if isinstance(value, list) and value and all(isinstance(item, dict) for item in value):
        return [f"{indent}{key}:"] + [f"{indent}  {_inline(item)}" for item in value]
    return [f"{indent}{key}: {_inline(value)}"]


def _topic(text: str) -> str:
    """A topic name: an empty one fell back to the default topic without a word."""
    if not text.strip() or not text.isprintable():
        raise argparse.ArgumentTypeError(f"must be a topic name, not {text!r}")
    return text


def _data_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--joint-names", nargs="+", metavar="NAME",
                        help="the recording's names of the joints, in the model's order: a bag's JointState "
                             f"names, or which of a CSV's joint columns ({' '.join(JOINT_NAMES)}, the only ones "
                             "it has) feed them (default: the model's own names; for training those four)")
    parser.add_argument("--joint-topic", type=_topic, help=f"JointState topic in the bag (default: {JOINT_TOPIC})")


def register(subparsers: argparse._SubParsersAction) -> None:
    train = subparsers.add_parser(
        "train", help="train a gait model on a window of a bag or CSV",
        description="Train an NCD gait model on [START, START+DURATION) s of a recording (times relative to its "
                    "first sample). Contact truth in the window names the heel strike / toe-off transitions; the "
                    "search over lift, window and clustering settings is scored by three folds in time over the "
                    "window (each third with names learned on the other two).")
    train.add_argument("bag", metavar="BAG", help="bag (folder, .mcap, .db3) or canonical CSV")
    train.add_argument("-o", "--output", required=True, metavar="MODEL", help="model file to write (.npz)")
    train.add_argument("--config", metavar="YAML", help="training parameters (see config/train.yaml)")
    train.add_argument("--preset", choices=tuple(PRESETS), help="decomposition preset (default: auto)")
    train.add_argument("--start", type=non_negative, default=0.0, metavar="S", help="window start, s (default 0)")
    train.add_argument("--duration", type=positive, metavar="D", help="window length, s (default: to the end)")
    train.add_argument("--quiet", action="store_true", help="no per-candidate progress lines")
    add_force(train)
    _data_options(train)
    train.set_defaults(run=run_train)

    evaluate = subparsers.add_parser(
        "evaluate", help="run the causal estimator over a recording and score it against contact truth",
        description="Run the node's causal estimator over [START, END) s and score its events against the "
                    "recording's contact truth (false positives, false negatives, offset, delay).")
    evaluate.add_argument("bag", metavar="BAG", help="bag (folder, .mcap, .db3) or canonical CSV")
    evaluate.add_argument("--model", required=True, metavar="MODEL", help="model file from `ncd train`")
    evaluate.add_argument("--start", type=non_negative, default=0.0, metavar="S", help="window start, s (default 0)")
    evaluate.add_argument("--end", type=positive, metavar="E", help="window end, s (default: the end)")
    evaluate.add_argument("--tolerance-ms", type=positive, default=DEFAULT_TOLERANCE_S * 1000.0,
                          help=f"matching tolerance (default {DEFAULT_TOLERANCE_S * 1000.0:g})")
    evaluate.add_argument("--cold-start", action="store_true",
                          help="start the estimator at START (default: it runs from the first sample, as a node "
                               "that was already running, and only [START, END) is scored)")
    evaluate.add_argument("--json", action="store_true", help="one JSON object on stdout (see docs/interfaces.md)")
    evaluate.add_argument("--plot", metavar="PNG", help="write the segmentation figure")
    evaluate.add_argument("--events-csv", metavar="CSV",
                          help="write the events emitted in [START, END) as CSV: name, time_s (the event's "
                               "estimated time), stamp_s (the stamp of the sample that emitted it); with or "
                               "without contact truth")
    add_force(evaluate)
    _data_options(evaluate)
    evaluate.set_defaults(run=run_evaluate)

    info = subparsers.add_parser(
        "info", help="print what a model file contains",
        description="Print a gait model's joints, rate, channels, named transitions and training record "
                    "(numbers rounded for reading; --json gives the exact values).")
    info.add_argument("model", metavar="MODEL", help="gait model file from `ncd train`")
    info.add_argument("--json", action="store_true", help="print the summary as one JSON object, exact values")
    info.set_defaults(run=run_info)
