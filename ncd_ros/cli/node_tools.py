"""Node tools: ``ncd replay`` (a bag onto its topics) and ``ncd bench-node`` (the gait-phase node under load).

The ROS layer is imported inside the run functions, so the other subcommands never load ROS.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from ncd_ros.cli.arguments import non_negative, positive, positive_or_inf
from ncd_ros.cli.text import number
from ncd_ros.vocabulary import EXECUTOR_NAMES, LAST_STAMP_UTC

REPLAY_RATES = (1e-3, 1e3)  # speed factors: slower is a pause (a tiny one overflows the sleep), faster is inf


def _replay_rate(text: str) -> float:
    """``inf`` or a speed factor in :data:`REPLAY_RATES`."""
    value = positive_or_inf(text)
    if value != math.inf and not REPLAY_RATES[0] <= value <= REPLAY_RATES[1]:
        raise argparse.ArgumentTypeError(f"must be from {REPLAY_RATES[0]:g} to {REPLAY_RATES[1]:g} (or inf), "
                                         f"not {text}")
    return value


def run_replay(args: argparse.Namespace) -> int:
    from ncd_ros.ros.bag_player import replay

    sent, topics = replay(args.bag, args.topics, wait_s=args.wait, rate=args.rate, loop=args.loop)
    print(f"ncd replay: {sent} messages from {args.bag} on {', '.join(topics)}")
    return 0


def run_bench_node(args: argparse.Namespace) -> int:
    from ncd_ros.ros.bench import run_bench

    report = run_bench(args.model, args.recording, args.rate, args.seconds, ramp=not args.no_ramp,
                       ramp_seconds=args.ramp_seconds, executor=args.executor, baseline=args.baseline,
                       progress=lambda line: print(f"ncd bench-node: {line}", file=sys.stderr, flush=True),
                       recording_joints=args.joint_names)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print("\n".join(bench_lines(report)))
    return 0


def _percentiles(figures: dict | None, keys: tuple[str, ...], unit: str = "us") -> str:
    return "not measured" if figures is None else " / ".join(number(figures[key]) for key in keys) + f" {unit}"


def bench_lines(report: dict) -> list[str]:
    """The ``bench-node`` report for people: one figure per line, units, no ``None``."""
    lines = [f"{report['node']}, {number(report['rate_hz'])} Hz for {number(report['seconds'])} s "
             f"({report['executor']} executor): sent {report['sent']}, received {report['received']}, "
             f"lost {report['lost']}"]
    latency = ("not measured (samples were lost, so modes cannot be paired with samples)"
               if report["latency_us"] is None else _percentiles(report["latency_us"], ("p50", "p99", "max")))
    lines.append(f"  end-to-end latency p50 / p99 / max: {latency}")
    for key, label in (("compute_us", "in-callback compute"), ("callback_us", "whole callback")):
        figures = report[key]
        worst = "" if figures is None else f" (worst period p99 {number(figures['p99_worst_period'])} us)"
        lines.append(f"  {label} p50 / p99: {_percentiles(figures, ('p50', 'p99'))}{worst}")
    rss = report["node_rss_kb"]
    lines.append(f"  node CPU {number(report['node_cpu_percent'])} %, memory {number(rss['start'] / 1024, digits=3)}"
                 f" -> {number(rss['end'] / 1024, digits=3)} MB")
    if report["max_rate_no_loss_hz"] is None:
        lines.append("  highest rate with no lost sample: none (the main phase lost samples)")
    elif not report["ramp"]:
        lines.append(f"  no lost sample at the main phase's {number(report['max_rate_no_loss_hz'])} Hz (no ramp run: "
                     "no higher rate tried)")
    else:
        last = report["ramp"][-1]
        end = (f"first loss at {number(last['rate_hz'])} Hz" if last["lost"]
               else f"no loss up to the ramp's last {number(last['rate_hz'])} Hz")
        lines.append(f"  highest rate with no lost sample: {number(report['max_rate_no_loss_hz'])} Hz ({end})")
    return lines


def register(subparsers: argparse._SubParsersAction) -> None:
    replay = subparsers.add_parser(
        "replay", help="publish a bag's topics with their recorded timing (ros2 bag is not on PyPI)",
        description="Publish the messages of a bag (JointState, wrench, contact, ...) on their topics at real "
                    "time x --rate. Looping shifts the log times and stamps of later passes so they keep "
                    "increasing (a topic whose stamps are all zero stays unstamped); it is refused for a bag whose "
                    "messages share one log time, and stops before a pass would stamp past "
                    f"{LAST_STAMP_UTC}, the end of builtin_interfaces/Time.")
    replay.add_argument("bag", metavar="BAG", help="bag folder, .mcap or .db3")
    replay.add_argument("--rate", type=_replay_rate, default=1.0,
                        help="speed factor from 0.001 to 1000 (default 1 = real time; inf = as fast as possible)")
    replay.add_argument("--loop", action="store_true", help="repeat until interrupted (or 2038 in the stamps)")
    replay.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics (default: all)")
    replay.add_argument("--wait", type=non_negative, default=2.0, metavar="S",
                        help="wait up to S seconds for a subscriber on every topic first (default 2)")
    replay.set_defaults(run=run_replay)

    bench = subparsers.add_parser(
        "bench-node", help="measure the gait-phase node: loss, latency, compute, CPU at a JointState rate",
        description="Start the gait-phase node in its own process, send a real recording resampled to --rate "
                    "from another process, and measure sent/received, end-to-end latency (publish -> mode "
                    "received), in-callback compute, node CPU and memory; then ramp the rate up to find the "
                    "highest rate held with no lost sample.")
    bench.add_argument("--model", required=True, help="gait model file (`ncd train` output)")
    bench.add_argument("--recording", required=True, metavar="BAG_OR_CSV",
                       help="recording whose joint positions are sent (bag or canonical CSV)")
    bench.add_argument("--joint-names", nargs="+", metavar="NAME",
                       help="the recording's names of the model's joints, in the model's order (default: the "
                            "model's names); they are sent under the model's names")
    bench.add_argument("--rate", type=positive, default=500.0, help="JointState rate in Hz (default 500)")
    bench.add_argument("--seconds", type=positive, default=20.0, help="measured duration (default 20)")
    bench.add_argument("--no-ramp", action="store_true", help="skip the rate ramp (e.g. for a memory soak)")
    bench.add_argument("--ramp-seconds", type=positive, default=3.0,
                       help="duration of each ramp step (default 3)")
    bench.add_argument("--executor", choices=EXECUTOR_NAMES, default=EXECUTOR_NAMES[0],
                       help="the node's executor (default: events)")
    bench.add_argument("--baseline", action="store_true",
                       help="measure a relay node instead (same QoS and executor, no estimator, mode 0 per "
                            "sample): the floor the middleware sets on this machine")
    bench.add_argument("--json", action="store_true", help="print the report as one JSON object")
    bench.set_defaults(run=run_bench_node)
