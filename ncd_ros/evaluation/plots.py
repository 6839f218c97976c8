"""Figures of a gait model at work, written to files (matplotlib's Agg backend: no display needed)."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ncd_ros.data.atomic import atomic_output
from ncd_ros.evaluation.evaluation import Evaluation
from ncd_ros.gait.estimator import UNKNOWN_MODE
from ncd_ros.gait.metrics import match_events
from ncd_ros.gait.model import GaitModel
from ncd_ros.vocabulary import EVENT_NAMES

EVENT_STYLE = {"heel_strike": ("v", "tab:red"), "toe_off": ("^", "tab:blue")}


def _save(figure: plt.Figure, path: str | os.PathLike) -> None:
    suffix = os.path.splitext(os.fspath(path))[1].lstrip(".") or "png"
    with atomic_output(path) as tmp:
        figure.savefig(tmp, format=suffix, dpi=120, bbox_inches="tight")
    plt.close(figure)


def plot_segmentation(model: GaitModel, evaluation: Evaluation, path: str | os.PathLike,
                      seconds: float | None = 8.0) -> None:
    """Joint angles coloured by the estimator's mode, emitted events (markers) and true events (lines), per joint.

    ``seconds`` limits the plot to the first seconds of the scored window so single strides stay readable.
    """
    joints = evaluation.recording.joints
    origin = evaluation.report["start_s"]
    stamps = joints.stamps - origin
    shown = (stamps >= 0) & (stamps <= (seconds or np.inf))
    modes = evaluation.output.modes
    colours = plt.get_cmap("tab10" if model.n_modes <= 10 else "tab20")
    figure, axes = plt.subplots(len(joints.joint_names), 1, sharex=True, figsize=(12, 2.2 * len(joints.joint_names)))
    truth = evaluation.recording.truth.events if evaluation.recording.truth is not None else {}

    def visible(t: float) -> bool:
        return 0 <= t - origin <= (seconds or np.inf)

    for row, (axis, name) in enumerate(zip(np.atleast_1d(axes), joints.joint_names, strict=True)):
        angle = np.degrees(joints.positions[:, row])
        axis.plot(stamps[shown], angle[shown], color="0.8", linewidth=3, zorder=0)
        for mode in np.unique(modes[shown]):
            if mode == UNKNOWN_MODE:
                continue
            points = shown & (modes == mode)
            axis.scatter(stamps[points], angle[points], s=4, color=colours(mode % colours.N),
                         label=model.mode_names[mode] if row == 0 else None)
        side = name.split("_", 1)[0]
        for event_name, times in truth.items():
            if event_name.startswith(side):
                kind = event_name.split("_", 1)[1]
                for t in filter(visible, times):
                    axis.axvline(t - origin, color=EVENT_STYLE[kind][1], alpha=0.35, linewidth=1)
        for event in evaluation.output.events:
            kind = event.name.split("_", 1)[1] if event.name in EVENT_NAMES and event.name.startswith(side) else None
            if kind in EVENT_STYLE and visible(event.time):
                marker, colour = EVENT_STYLE[kind]
                axis.plot(event.time - origin, np.interp(event.time, joints.stamps, angle), marker, color=colour,
                          markersize=8, markeredgecolor="k")
        axis.set_ylabel(f"{name} (deg)")
    first = np.atleast_1d(axes)[0]
    first.set_title("mode (colour), emitted events (v heel strike, ^ toe-off), true events (vertical lines)")
    first.legend(loc="upper right", fontsize=7, ncol=min(model.n_modes, 8), markerscale=3)
    np.atleast_1d(axes)[-1].set_xlabel("time in window (s)")
    _save(figure, path)


def plot_offsets(evaluation: Evaluation, path: str | os.PathLike) -> None:
    """Histogram of the emitted-minus-true time of each matched event type in the scored window."""
    start, end = evaluation.report["start_s"], evaluation.report["end_s"]
    truth = {name: times[(times >= start) & (times < end)] for name, times in
             (evaluation.recording.truth.events.items() if evaluation.recording.truth is not None else ())}
    names = [n for n in truth if any(e.name == n for e in evaluation.output.events)]
    figure, axes = plt.subplots(1, max(1, len(names)), figsize=(3.2 * max(1, len(names)), 2.8), sharey=True)
    tolerance = evaluation.report["tolerance_ms"] / 1000.0
    for axis, name in zip(np.atleast_1d(axes), names, strict=False):
        times = np.array([e.time for e in evaluation.output.events if e.name == name and start <= e.time < end])
        pairs = match_events(times, truth[name], tolerance)
        offsets = np.array([times[e] - truth[name][t] for e, t in pairs]) * 1000.0
        axis.hist(offsets, bins=np.arange(-60, 62.5, 5), color="tab:purple")
        axis.axvline(0, color="k", linewidth=0.8)
        axis.set_title(name, fontsize=9)
        axis.set_xlabel("offset (ms)")
    np.atleast_1d(axes)[0].set_ylabel("events")
    _save(figure, path)


def plot_transition_graph(model: GaitModel, path: str | os.PathLike) -> None:
    """The learned mode-transition graph of each channel: modes on a circle, edges with their event names."""
    figure, axes = plt.subplots(1, len(model.channels), figsize=(5 * len(model.channels), 5))
    for index, (axis, channel) in enumerate(zip(np.atleast_1d(axes), model.channels, strict=True)):
        angles = np.pi / 2 - 2 * np.pi * np.arange(channel.n_modes) / channel.n_modes
        xy = np.column_stack([np.cos(angles), np.sin(angles)])
        for transition in (t for t in model.transitions if t.channel == index):
            start, end = xy[transition.source], xy[transition.target]
            named = bool(transition.event)
            axis.annotate("", xy=end * 0.85, xytext=start * 0.85,
                          arrowprops={"arrowstyle": "->", "color": "tab:red" if named else "0.5",
                                      "linewidth": 2 if named else 1, "connectionstyle": "arc3,rad=0.15"})
            label = (f"{transition.event}\n{transition.offset_s * 1000:+.0f} ms" if named
                     else f"n={transition.count}")
            middle = (start + end) / 2 * 1.22  # outside the ring, clear of the arrow
            axis.text(*middle, label, fontsize=7, ha="center", color="tab:red" if named else "0.4")
        for mode, (x, y) in enumerate(xy):
            axis.add_patch(plt.Circle((x, y), 0.13, color=plt.get_cmap("tab10")(mode % 10), alpha=0.8))
            axis.text(x, y, channel.mode_name(mode), ha="center", va="center", fontsize=8, color="white")
        axis.set_xlim(-1.4, 1.4)
        axis.set_ylim(-1.4, 1.4)
        axis.set_aspect("equal")
        axis.axis("off")
        axis.set_title(f"channel {channel.name}: {channel.n_modes} modes")
    _save(figure, path)
