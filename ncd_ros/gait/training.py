"""Training a gait model: NCD per channel, event naming from contact truth, and the truth-guided search.

The method fixes no window, basis or clustering setting, so ``GaitNCD`` chooses them from the training window
alone: it fits each candidate on the first part of the window (``1 - validation_fraction``), names its
transitions there, and scores the causal estimator's events on the held-out rest with the same scorer as
``ncd evaluate``. The best candidate per channel wins; its names and offsets are then re-estimated on the
whole training window. Per-leg channels (``scope="legs"``, the paper's stance/swing decomposition for each
leg) and one channel over all joints (``scope="joint"``) compete in the same search.
"""

from __future__ import annotations

import itertools
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from sklearn.base import BaseEstimator
from threadpoolctl import threadpool_limits

from ncd_ros.data.recording import Recording
from ncd_ros.errors import InputDataError
from ncd_ros.gait.estimator import ModeFilter, StreamingEstimator, filter_lengths
from ncd_ros.gait.features import causal_velocities, channel_columns, velocity_taps
from ncd_ros.gait.metrics import match_events, score_event_name
from ncd_ros.gait.model import Channel, GaitModel, Transition
from ncd_ros.gait.presets import PRESETS
from ncd_ros.method.ncd import NCD
from ncd_ros.vocabulary import SIDES, Event

TOLERANCE_S = 0.150


class _AllEdges:
    """A transition graph that holds every edge: naming looks at all switches before the graph is known."""

    def __contains__(self, edge: object) -> bool:
        return True


ALL_EDGES = _AllEdges()


@dataclass(frozen=True)
class Candidate:
    """One point of the search space, in rate-independent units (seconds, fractions of the window count)."""

    basis: str
    window_s: float
    cluster_fraction: float


@dataclass(frozen=True)
class Group:
    """A channel to fit: its name, joint columns and the truth events it is responsible for."""

    name: str
    joints: tuple[int, ...]
    events: tuple[str, ...]


@dataclass
class Fitted:
    """A candidate fitted on one group, with its validation cost for each dwell setting."""

    group: Group
    candidate: Candidate
    channel: Channel
    raw_modes: np.ndarray
    costs: dict[float, float]
    n_modes: int


def event_cost(score: dict) -> float:
    """One number per event: miss and false-alarm rates dominate; timing error and lateness break ties.

    Lateness beyond 15 ms (the controller must learn of an event within 20 ms) costs as much per 20 ms as
    10 % of missed events, so transitions that precede their event win over late ones.
    """
    if not score["truth"]:
        return 0.0
    rates = score["false_negatives"] / score["truth"] + score["false_positives"] / score["truth"]
    if score["matched"] == 0:
        return rates + 1.0
    lateness = max(0.0, score["delay_ms_p95"] - 15.0) / 20.0
    return rates + 0.02 * score["offset_ms_mae"] / 15.0 + 0.1 * lateness


class GaitNCD(BaseEstimator):
    """Learn a gait model from a recording; ``model_`` is the deployable :class:`GaitModel`.

    ``preset``: a decomposition from ``PRESETS``; ``bases``, ``windows_s`` and ``cluster_fractions`` span the
    search (None: the preset's; one value each means no search); ``dwell_options_s``: candidate minimum dwell times;
    ``transition_names``: names for transitions when the recording has no truth (``{"left0->left1":
    "left_heel_strike"}``).
    """

    def __init__(
        self,
        preset: str = "auto",
        bases: Sequence[str] | None = None,
        windows_s: Sequence[float] | None = None,
        cluster_fractions: Sequence[float] | None = None,
        step_s: float = 0.02,
        ridge: float = 1e-3,
        velocity_window_s: float = 0.02,
        dwell_options_s: Sequence[float] = (0.0, 0.01, 0.02),
        validation_fraction: float = 0.3,
        tolerance_s: float = TOLERANCE_S,
        transition_names: dict[str, str] | None = None,
        random_state: int = 0,
        progress: Callable[[str], None] | None = None,
    ) -> None:
        self.preset = preset
        self.bases = bases
        self.windows_s = windows_s
        self.cluster_fractions = cluster_fractions
        self.step_s = step_s
        self.ridge = ridge
        self.velocity_window_s = velocity_window_s
        self.dwell_options_s = dwell_options_s
        self.validation_fraction = validation_fraction
        self.tolerance_s = tolerance_s
        self.transition_names = transition_names
        self.random_state = random_state
        self.progress = progress

    # --- fit ------------------------------------------------------------------------------------------------
    def fit(self, recording: Recording) -> GaitNCD:
        """Search, choose and build ``model_`` from ``recording`` (its contact truth, if any, names events)."""
        # The fits are many small matrix problems, where BLAS threads cost more than they give.
        with threadpool_limits(limits=1, user_api="blas"):
            return self._fit(recording)

    def _fit(self, recording: Recording) -> GaitNCD:
        if self.preset not in PRESETS:
            raise InputDataError(f"unknown preset {self.preset!r}; choose one of {', '.join(PRESETS)}")
        started = time.perf_counter()
        joints = recording.joints
        stamps = joints.stamps
        self._check_trainable(recording)
        rate = float(1.0 / np.median(np.diff(stamps)))
        self.sample_rate_hz_ = rate
        taps = velocity_taps(rate, self.velocity_window_s)
        measured = joints.velocities is not None
        velocities = joints.velocities if measured else causal_velocities(stamps, joints.positions, taps)
        self._check_moving(recording, velocities)
        states = np.hstack([joints.positions, velocities])
        valid = np.isfinite(states).all(axis=1)
        truth = self._truth_events(recording)
        split = stamps[0] + (1.0 - self.validation_fraction) * (stamps[-1] - stamps[0])
        fit_mask = valid & (stamps < split)
        groups = self._groups(joints.joint_names, truth)

        results: list[Fitted] = []
        candidates = list(itertools.product(*self._search_space()))
        total = sum(len(g) for g in groups.values()) * len(candidates)
        for scope, scope_groups in groups.items():
            for group in scope_groups:
                for basis, window_s, fraction in candidates:
                    fitted = self._fit_candidate(group, Candidate(basis, window_s, fraction), states, stamps,
                                                 fit_mask, valid, rate, truth, split)
                    if fitted is not None:
                        results.append(fitted)
                    self._report(f"[{len(results):3d}/{total}] {scope:5s} {group.name:5s} {basis:36s} "
                                 f"window {window_s * 1000:4.0f} ms  clusters {fraction:.2f}  "
                                 + (f"modes {fitted.n_modes}  cost {min(fitted.costs.values()):.3f}"
                                    if fitted else "no modes"))
        if not results:
            raise InputDataError(
                f"{recording.source}: no candidate setting found distinct gait modes in the training window "
                "(is the subject walking? try a longer window)"
            )
        chosen, dwell = self._choose(results, groups)
        self.search_results_ = results
        self.model_ = self._build_model(chosen, dwell, states, stamps, valid, truth,
                                        joints.joint_names, rate, taps, measured, recording,
                                        time.perf_counter() - started)
        return self

    def _report(self, line: str) -> None:
        if self.progress is not None:
            self.progress(line)

    def _search_space(self) -> tuple[Sequence[str], Sequence[float], Sequence[float]]:
        """Bases, window lengths and cluster fractions: the given ones, else the preset's."""
        preset = PRESETS[self.preset]
        return (self.bases or preset["bases"], self.windows_s or preset["windows_s"],
                self.cluster_fractions or preset["cluster_fractions"])

    def _check_trainable(self, recording: Recording) -> None:
        """Errors that name the problem: too short, or a joint with no finite sample."""
        joints = recording.joints
        longest = max(self._search_space()[1])
        if len(joints) < 3 or joints.duration < longest:
            raise InputDataError(
                f"{recording.source}: the training window holds {len(joints)} samples ({joints.duration:.3f} s), "
                f"shorter than one analysis window ({longest * 1000:.0f} ms); give a longer window (--duration)"
            )
        for column, name in enumerate(joints.joint_names):
            if not np.isfinite(joints.positions[:, column]).any():
                raise InputDataError(f"{recording.source}: joint {name!r} has no finite position in the training "
                                     "window (all NaN/inf): check the encoder or the joint names")
        if not np.isfinite(joints.positions).all():
            row = int(np.flatnonzero(~np.isfinite(joints.positions).all(axis=1))[0])
            raise InputDataError(f"{recording.source}: non-finite joint position at t={joints.stamps[row]:.3f} s in "
                                 "the training window; train on a window without dropouts")

    @staticmethod
    def _check_moving(recording: Recording, velocities: np.ndarray) -> None:
        """A standing subject gives no gait modes: say so instead of clustering sensor noise."""
        speed = np.nanpercentile(np.abs(velocities), 90, axis=0)
        if not np.isfinite(speed).any() or np.nanmax(speed) < 0.2:  # rad/s; walking joints move at >1 rad/s
            raise InputDataError(
                f"{recording.source}: the joints barely move in the training window (90th percentile speed "
                f"{np.nanmax(speed):.3f} rad/s): no gait to learn; choose a window where the subject walks"
            )

    @staticmethod
    def _truth_events(recording: Recording) -> dict[str, np.ndarray]:
        if recording.truth is None:
            return {}
        return {name: times for name, times in recording.truth.events.items() if len(times)}

    def _groups(self, joint_names: Sequence[str], truth: dict[str, np.ndarray]) -> dict[str, list[Group]]:
        """Channel groupings per scope the preset allows (per-leg needs ``left_*`` / ``right_*`` joints)."""
        groups: dict[str, list[Group]] = {}
        for scope in PRESETS[self.preset]["scopes"]:
            if scope == "joint":
                groups[scope] = [Group("all", tuple(range(len(joint_names))), tuple(sorted(truth)))]
                continue
            legs = []
            for side in SIDES:
                columns = tuple(i for i, name in enumerate(joint_names) if name.startswith(f"{side}_"))
                if columns:
                    legs.append(Group(side, columns, tuple(n for n in sorted(truth) if n.startswith(f"{side}_"))))
            if len(legs) == len(SIDES) and sum(len(g.joints) for g in legs) == len(joint_names):
                groups[scope] = legs
        if not groups:
            raise InputDataError(
                f"preset {self.preset!r} needs joints named left_* and right_*, got {list(joint_names)}")
        return groups

    def _fit_candidate(self, group, candidate, states, stamps, fit_mask, valid, rate, truth, split
                       ) -> Fitted | None:
        columns = channel_columns(group.joints, states.shape[1] // 2)
        window = max(2, round(candidate.window_s * rate))
        step = max(1, round(self.step_s * rate))
        n_windows = int(fit_mask.sum()) // step
        ncd = NCD(basis=candidate.basis, window=window, step=step, ridge=self.ridge,
                  min_cluster_size=max(5, round(candidate.cluster_fraction * n_windows)),
                  random_state=self.random_state)
        try:
            ncd.fit(states[fit_mask][:, columns])
        except InputDataError:
            return None
        channel = Channel(group.name, group.joints, candidate.basis, ncd.scaler_.mean_, ncd.scaler_.scale_,
                          ncd.indicator_.weights, ncd.indicator_.bias)
        raw = np.full(len(stamps), -1)
        raw[valid] = channel.modes(states[valid][:, columns])
        costs = {}
        for dwell_s in self.dwell_options_s:
            dwell, resync = filter_lengths(dwell_s, rate)
            naming = channel_switches(stamps, raw, valid & (stamps < split), ModeFilter(dwell, dwell, ALL_EDGES))
            transitions = name_transitions(0, naming, {e: truth[e] for e in group.events}, self.tolerance_s)
            events = transition_events(stamps, raw, valid, transitions, dwell, resync)
            costs[dwell_s] = sum(
                event_cost(score_event_name([e for e in events if e.name == name], truth[name], start=split,
                                            end=stamps[-1], tolerance_s=self.tolerance_s))
                for name in group.events
            )
        wanted = PRESETS[self.preset]["n_modes"]
        if wanted is not None:  # a preset's decomposition first, the best events among those second
            costs = {d: c + 10.0 * abs(ncd.n_modes_ - wanted) for d, c in costs.items()}
        return Fitted(group, candidate, channel, raw, costs, ncd.n_modes_)

    def _choose(self, results: list[Fitted], groups: dict[str, list[Group]]) -> tuple[list[Fitted], float]:
        """Best candidate per group, best scope and dwell by total held-out cost."""
        best: tuple[float, list[Fitted], float] | None = None
        for dwell in self.dwell_options_s:
            for scope_groups in groups.values():
                picks = []
                for group in scope_groups:
                    options = [r for r in results if r.group == group]
                    if not options:
                        break
                    picks.append(min(options, key=lambda r: r.costs[dwell]))
                else:
                    cost = sum(r.costs[dwell] for r in picks)
                    if best is None or cost < best[0] - 1e-12:
                        best = (cost, picks, dwell)
        if best is None:
            raise InputDataError("no channel grouping produced modes for every channel")
        return best[1], best[2]

    def _build_model(self, chosen, dwell_s, states, stamps, valid, truth, joint_names, rate, taps,
                     measured, recording, seconds) -> GaitModel:
        channels, transitions = [], []
        dwell, _ = filter_lengths(dwell_s, rate)
        for index, fitted in enumerate(chosen):
            switches = channel_switches(stamps, fitted.raw_modes, valid, ModeFilter(dwell, dwell, ALL_EDGES))
            group_truth = {e: truth[e] for e in fitted.group.events}
            transitions.extend(name_transitions(index, switches, group_truth, self.tolerance_s,
                                                self.transition_names, fitted.channel))
            channels.append(fitted.channel)
        training = {
            "source": recording.source,
            "start_s": float(stamps[0]), "end_s": float(stamps[-1]),
            "samples": len(stamps), "sample_rate_hz": rate,
            "preset": self.preset,
            "validation_fraction": self.validation_fraction,
            "chosen": [{"channel": f.group.name, "basis": f.candidate.basis, "window_s": f.candidate.window_s,
                        "cluster_fraction": f.candidate.cluster_fraction, "n_modes": f.n_modes,
                        "validation_cost": f.costs[dwell_s]} for f in chosen],
            "min_dwell_s": dwell_s,
            "candidates": len(self.search_results_),
            "seconds": round(seconds, 3),
            "random_state": self.random_state,
        }
        return GaitModel(tuple(joint_names), rate, taps, dwell_s, tuple(channels), tuple(transitions),
                         "measured" if measured else "estimated", training)

    # --- predict --------------------------------------------------------------------------------------------
    def predict(self, recording: Recording) -> np.ndarray:
        """Combined mode per sample by the causal estimator (255 while warming up)."""
        joints = recording.joints
        return StreamingEstimator(self.model_).run(joints.stamps, joints.positions, joints.velocities).modes


def channel_switches(stamps: np.ndarray, raw: np.ndarray, mask: np.ndarray, mode_filter: ModeFilter
                     ) -> list[tuple[int, int, float, float]]:
    """(source, target, switch stamp, commit stamp) of the switches ``mode_filter`` commits on ``raw[mask]``."""
    rows = np.flatnonzero(mask)
    _, switches = mode_filter.run(raw[rows])
    return [(s.source, s.target, float(stamps[rows[int(s.switch)]]), float(stamps[rows[int(s.commit)]]))
            for s in switches]


def transition_events(stamps: np.ndarray, raw: np.ndarray, mask: np.ndarray, transitions: Sequence[Transition],
                      dwell: int, resync: int) -> list[Event]:
    """The named events the estimator's filter (dwell, the transitions' graph) commits on ``raw[mask]``."""
    named = {(t.source, t.target): t for t in transitions if t.event}
    graph = ModeFilter(dwell, resync, {(t.source, t.target) for t in transitions})
    return [Event(named[(a, b)].event, switch + named[(a, b)].offset_s, commit)
            for a, b, switch, commit in channel_switches(stamps, raw, mask, graph) if (a, b) in named]


def name_transitions(channel: int, switches: list[tuple[int, int, float, float]], truth: dict[str, np.ndarray],
                     tolerance_s: float, names: dict[str, str] | None = None,
                     model_channel: Channel | None = None) -> list[Transition]:
    """The transition graph of a channel, each event named after the switch that recurs with it most consistently.

    Edges seen at least a fifth as often as the most frequent one form the graph (rarer ones are indicator
    noise, taken silently by the estimator). Each truth event is assigned, greedily by cost, to a distinct edge;
    its offset is the median of (truth - switch) over the matched pairs.
    """
    counts = Counter((source, target) for source, target, _, _ in switches)
    if not counts:
        return []
    floor = max(2, 0.2 * max(counts.values()))
    edges = sorted(edge for edge, count in counts.items() if count >= floor)
    options = []
    for event, times in truth.items():
        for edge in edges:
            switch_times = np.array([s for a, b, s, _ in switches if (a, b) == edge])
            commits = np.array([c for a, b, _, c in switches if (a, b) == edge])
            pairs = match_events(switch_times, times, tolerance_s)
            if not pairs:
                continue
            offset = float(np.median([times[t] - switch_times[e] for e, t in pairs]))
            emitted = [Event(event, s + offset, c) for s, c in zip(switch_times, commits, strict=True)]
            score = score_event_name(emitted, times, start=-np.inf, end=np.inf, tolerance_s=tolerance_s)
            options.append((event_cost(score), event, edge, offset))
    named: dict[tuple[int, int], tuple[str, float]] = {}
    for _, event, edge, offset in sorted(options):
        if edge not in named and event not in {e for e, _ in named.values()}:
            named[edge] = (event, offset)
    if names and model_channel is not None:
        for edge in edges:
            generic = f"{model_channel.mode_name(edge[0])}->{model_channel.mode_name(edge[1])}"
            if edge not in named and generic in names:
                named[edge] = (names[generic], 0.0)
    return [Transition(channel, a, b, *named.get((a, b), ("", 0.0)), count=counts[(a, b)]) for a, b in edges]
