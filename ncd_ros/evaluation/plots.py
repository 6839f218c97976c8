"""Figures of a gait model at work, written to files (matplotlib's Agg backend: no display needed)."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from ncd_ros.data.atomic import atomic_output
from ncd_ros.evaluation.evaluation import Evaluation
from ncd_ros.gait.estimator import UNKNOWN_MODE
from ncd_ros.gait.metrics import match_events
from ncd_ros.gait.model import GaitModel, Transition
from ncd_ros.vocabulary import EVENT_NAMES

EVENT_STYLE = {"heel_strike": ("v", "tab:red"), "toe_off": ("^", "tab:blue")}


def _save(figure: plt.Figure, path: str | os.PathLike) -> None:
    suffix = os.path.splitext(os.fspath(path))[1].lstrip(".") or "png"
    with atomic_output(path) as tmp:
        figure.savefig(tmp, format=suffix, dpi=120, bbox_inches="tight")
    plt.close(figure)


def _recording_name(evaluation: Evaluation) -> str:
    return Path(evaluation.report["bag"]).name or evaluation.report["bag"]


def _window_text(evaluation: Evaluation, end_s: float | None = None) -> str:
    """Where the shown span lies in the recording, in seconds from its first sample (as ``--start`` counts)."""
    first = float(evaluation.recording.joints.stamps[0])
    start = evaluation.report["start_s"] - first
    end = (evaluation.report["end_s"] if end_s is None else end_s) - first
    return f"{start:.1f}-{end:.1f} s of the recording"


def channel_modes(model: GaitModel, modes: np.ndarray) -> np.ndarray:
    """Per-channel modes (T, channels) of combined mode ids (the ``mode`` topic); -1 where the mode is unknown."""
    known = modes != UNKNOWN_MODE
    split = np.full((len(modes), len(model.channels)), -1, dtype=np.int64)
    split[known] = np.column_stack(np.unravel_index(modes[known], model.channel_sizes))
    return split


def _event_legend() -> list[Line2D]:
    """What the markers and the vertical lines mean, for the legend."""
    handles = []
    for kind, (marker, colour) in EVENT_STYLE.items():
        label = kind.replace("_", " ")
        handles.append(Line2D([], [], marker=marker, color=colour, markeredgecolor="k", linestyle="none",
                              markersize=8, label=f"emitted {label} ({marker})"))
        handles.append(Line2D([], [], color=colour, alpha=0.35, linewidth=2, label=f"true {label} (contact)"))
    return handles


def plot_segmentation(model: GaitModel, evaluation: Evaluation, path: str | os.PathLike,
                      seconds: float | None = 8.0, title: str | None = None) -> None:
    """Joint angles coloured by the estimator's mode, emitted events (markers) and true events (lines), per joint.

    ``seconds`` limits the plot to the first seconds of the scored window so single strides stay readable; the
    title says which span that is. Each joint is coloured by the mode of the channel that reads it (per-leg
    channels: each leg by its own modes), with one legend per channel beside its first panel.
    """
    joints = evaluation.recording.joints
    origin = evaluation.report["start_s"]
    stamps = joints.stamps - origin
    end = min(seconds or np.inf, float(stamps[-1]))
    shown = (stamps >= 0) & (stamps <= end)
    per_channel = channel_modes(model, evaluation.output.modes)
    channel_of = {name: index for index, names in enumerate(model.channel_joint_names) for name in names}
    figure, axes = plt.subplots(len(joints.joint_names), 1, sharex=True, figsize=(12, 2.2 * len(joints.joint_names)))
    axes = np.atleast_1d(axes)
    truth = evaluation.recording.truth.events if evaluation.recording.truth is not None else {}

    def visible(t: float) -> bool:
        return 0 <= t - origin <= end

    legend_done: set[int] = set()
    for row, (axis, name) in enumerate(zip(axes, joints.joint_names, strict=True)):
        angle = np.degrees(joints.positions[:, row])
        axis.plot(stamps[shown], angle[shown], color="0.85", linewidth=3, zorder=0)
        index = channel_of.get(name, 0)
        channel, modes = model.channels[index], per_channel[:, index]
        colours = plt.get_cmap("tab10" if channel.n_modes <= 10 else "tab20")
        for mode in range(channel.n_modes):
            points = shown & (modes == mode)
            axis.scatter(stamps[points], angle[points], s=4, color=colours(mode % colours.N),
                         label=channel.mode_name(mode))
        side = name.split("_", 1)[0]
        for event_name, times in truth.items():
            if event_name.startswith(side):
                kind = event_name.split("_", 1)[1]
                for t in filter(visible, times):
                    axis.axvline(t - origin, color=EVENT_STYLE[kind][1], alpha=0.35, linewidth=1)
        for event in evaluation.output.events:
            event_kind = (event.name.split("_", 1)[1] if event.name in EVENT_NAMES and event.name.startswith(side)
                          else None)
            if event_kind in EVENT_STYLE and visible(event.time):
                marker, colour = EVENT_STYLE[event_kind]
                axis.plot(event.time - origin, np.interp(event.time, joints.stamps, angle), marker, color=colour,
                          markersize=8, markeredgecolor="k")
        axis.set_ylabel(f"{name} (deg)")
        if index not in legend_done:  # the modes of this channel, outside the panels so no marker is hidden
            legend_done.add(index)
            axis.legend(title=f"mode ({channel.name})", loc="upper left", bbox_to_anchor=(1.01, 1.02), fontsize=7,
                        title_fontsize=8, ncol=1 + (channel.n_modes - 1) // 12, markerscale=3, frameon=False)
    axes[-1].legend(handles=_event_legend(), loc="upper left", bbox_to_anchor=(1.01, 1.02), fontsize=7,
                    title="events", title_fontsize=8, frameon=False)
    heading = f"{title}: " if title else ""
    figure.suptitle(f"{heading}{_recording_name(evaluation)}, the first {end:.0f} s of the scored window "
                    f"({_window_text(evaluation, origin + end)}); colour: estimated mode", fontsize=11)
    axes[-1].set_xlabel("time since the start of the scored window (s)")
    figure.tight_layout()
    _save(figure, path)


def plot_offsets(evaluation: Evaluation, path: str | os.PathLike, title: str | None = None) -> None:
    """Histogram of the emitted-minus-true time of each matched event type in the scored window."""
    start, end = evaluation.report["start_s"], evaluation.report["end_s"]
    truth = {name: times[(times >= start) & (times < end)] for name, times in
             (evaluation.recording.truth.events.items() if evaluation.recording.truth is not None else ())}
    names = [n for n in truth if any(e.name == n for e in evaluation.output.events)]
    figure, axes = plt.subplots(1, max(1, len(names)), figsize=(3.4 * max(1, len(names)), 3.2), sharey=True,
                                squeeze=False)
    axes = axes[0]
    tolerance = evaluation.report["tolerance_ms"] / 1000.0
    matched = 0
    for axis, name in zip(axes, names, strict=False):
        times = np.array([e.time for e in evaluation.output.events if e.name == name and start <= e.time < end])
        pairs = match_events(times, truth[name], tolerance)
        offsets = np.array([times[e] - truth[name][t] for e, t in pairs]) * 1000.0
        matched += len(offsets)
        low = min(-60.0, 5 * np.floor(offsets.min() / 5)) if offsets.size else -60.0
        high = max(60.0, 5 * np.ceil(offsets.max() / 5)) if offsets.size else 60.0
        axis.hist(offsets, bins=np.arange(low, high + 5, 5), color="tab:purple")
        axis.axvline(0, color="k", linewidth=0.8)
        axis.set_title(f"{name.replace('_', ' ')}\n{len(offsets)} matched of {len(truth[name])} true", fontsize=9)
        axis.set_xlabel("emitted - true (ms)\n< 0: early", fontsize=9)
        axis.yaxis.set_major_locator(MaxNLocator(integer=True))
    axes[0].set_ylabel("events")
    heading = f"{title}: " if title else ""
    figure.suptitle(f"{heading}{_recording_name(evaluation)}, {_window_text(evaluation)}: emitted event time "
                    f"minus contact truth, n = {matched} matched events", fontsize=10)
    figure.tight_layout()
    _save(figure, path)


def _crossings(order: list[int], edges: set[tuple[int, int]]) -> tuple[int, int]:
    """(crossing edge pairs, summed ring distance of the edges) of the placed modes in ``order`` on a circle."""
    position = {mode: index for index, mode in enumerate(order)}
    chords = [tuple(sorted((position[a], position[b]))) for a, b in edges if a in position and b in position]
    crossings = sum(1 for i, (a, b) in enumerate(chords) for c, d in chords[i + 1:]
                    if len({a, b, c, d}) == 4 and (a < c < b) != (a < d < b))
    length = sum(min(b - a, len(order) - (b - a)) for a, b in chords)
    return crossings, length


def cycle_order(n_modes: int, transitions: list[Transition]) -> list[int]:
    """The modes in the order the gait runs through them, so the graph's edges cross as little as possible.

    Follows the most frequent outgoing transition from the most frequent transition's source until a mode
    repeats (the main cycle, drawn without crossings); each mode left over goes where its edges cross fewest
    others, then where they are shortest.
    """
    if not transitions:
        return list(range(n_modes))
    best: dict[int, Transition] = {}
    for transition in sorted(transitions, key=lambda t: -t.count):
        best.setdefault(transition.source, transition)
    order = [max(transitions, key=lambda t: t.count).source]
    while (following := best.get(order[-1])) is not None and following.target not in order:
        order.append(following.target)
    edges = {(t.source, t.target) for t in transitions}
    traffic = {mode: sum(t.count for t in transitions if mode in (t.source, t.target)) for mode in range(n_modes)}
    for mode in sorted(set(range(n_modes)) - set(order), key=lambda m: -traffic[m]):
        order = min(([*order[:index], mode, *order[index:]] for index in range(1, len(order) + 1)),
                    key=lambda candidate: _crossings(candidate, edges))
    return order


def plot_transition_graph(model: GaitModel, path: str | os.PathLike) -> None:
    """The learned mode-transition graph of each channel: modes on a circle in gait order, edges with their
    event names (red, with the calibrated offset) or how often they occurred in training (grey)."""
    figure, axes = plt.subplots(1, len(model.channels), figsize=(6 * len(model.channels), 5.4), squeeze=False,
                                layout="constrained")
    for index, (axis, channel) in enumerate(zip(axes[0], model.channels, strict=True)):
        transitions = [t for t in model.transitions if t.channel == index]
        edges = {(t.source, t.target) for t in transitions}
        order = cycle_order(channel.n_modes, transitions)
        angles = np.empty(channel.n_modes)
        angles[order] = np.pi / 2 - 2 * np.pi * np.arange(channel.n_modes) / channel.n_modes
        xy = np.column_stack([np.cos(angles), np.sin(angles)])
        node = min(0.17, 0.9 * np.pi / channel.n_modes / 2)  # node radius: neighbours never overlap
        for transition in transitions:
            start, end = xy[transition.source], xy[transition.target]
            named = bool(transition.event)
            colour = "tab:red" if named else "0.5"
            gap = node / max(float(np.linalg.norm(end - start)), 1e-9)  # arrows from node edge to node edge
            axis.annotate("", xy=end + (start - end) * gap * 1.1, xytext=start + (end - start) * gap * 1.1,
                          arrowprops={"arrowstyle": "->", "color": colour, "linewidth": 2 if named else 1,
                                      "connectionstyle": "arc3,rad=0.15", "shrinkA": 0, "shrinkB": 0})
            label = (f"{transition.event.replace('_', ' ')}\n{transition.offset_s * 1000:+.0f} ms" if named
                     else f"n={transition.count}")
            middle = (start + end) / 2
            radius = np.linalg.norm(middle)
            reverse = (transition.target, transition.source) in edges
            if radius > 0.5 and not reverse:  # an edge along the ring: its label outside, reading away from it
                where = middle / radius * 1.28
                ha = "left" if where[0] > 0.15 else "right" if where[0] < -0.15 else "center"
            else:  # a chord, or one of two opposite edges: the label beside its own arc (they bow apart)
                bow = np.array([end[1] - start[1], start[0] - end[0]])
                where, ha = middle + 0.075 * bow + 0.12 * bow / max(float(np.linalg.norm(bow)), 1e-9), "center"
            axis.text(*where, label, fontsize=7, ha=ha, va="center", color="tab:red" if named else "0.35")
        for mode, (x, y) in enumerate(xy):
            axis.add_patch(plt.Circle((x, y), node, color=plt.get_cmap("tab10")(mode % 10), alpha=0.85, zorder=3))
            name = channel.mode_name(mode)
            axis.text(x, y, name, ha="center", va="center", fontsize=min(8.0, 40 * node * 6 / max(len(name), 4)),
                      color="white", zorder=4)
        axis.set_xlim(-1.9, 1.9)
        axis.set_ylim(-1.6, 1.6)
        axis.set_aspect("equal")
        axis.axis("off")
        axis.set_title(f"channel {channel.name}: {channel.n_modes} modes, {len(transitions)} learned transitions")
    figure.suptitle("learned mode transitions, modes in the order the gait runs through them\n"
                    "red: named event with its calibrated offset; grey: unnamed, times seen in training", fontsize=10)
    _save(figure, path)
