"""Training a gait model: NCD per channel and the truth-guided search (events named by ``gait.naming``).

The method fixes no window, basis or clustering setting, so ``GaitNCD`` chooses them from the training window
alone: it fits each candidate's NCD on the first part of the window (``1 - validation_fraction``) and scores
the causal estimator's events with the same scorer as ``ncd evaluate`` by three folds in time: each third of
the window scored with names and offsets learned on the other two. The best candidate per channel wins; its names
and offsets are then learned on the whole training window, each offset re-centred on the switches the
estimator's own filter commits so that the emitted events have a median error of zero there. Per-leg channels
(``scope="legs"``, the paper's stance/swing decomposition for each leg) and one channel over all joints
(``scope="joint"``) compete in the same search. With truth and no preset, the four other candidates with the
lowest fold cost for each event become the model's voters: the estimator emits an event once three of its five
transitions agree (``estimator.Ballot``). Last, each event's offsets are shifted together until the estimator's own
events on the training window have a median error of zero (``GaitNCD._recentred``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.model_selection import ParameterGrid
from threadpoolctl import threadpool_limits

from ncd_ros.data.model_file import is_text
from ncd_ros.data.recording import Recording
from ncd_ros.data.units import sample_rate_hz
from ncd_ros.errors import InputDataError, brief
from ncd_ros.gait.cycle import cycle_cost
from ncd_ros.gait.estimator import (
    ModeFilter,
    StreamingEstimator,
    filter_lengths,
)
from ncd_ros.gait.features import (
    OFFSET_TIME_CONSTANT_S,
    VELOCITY_WINDOW_S,
    OffsetTracker,
    causal_velocities,
    channel_columns,
    tracked_state,
    velocity_taps,
)
from ncd_ros.gait.metrics import calibrated_offset, score_event_name
from ncd_ros.gait.model import (
    ALL_JOINTS,
    MAX_JOINTS,
    MAX_NAME,
    MAX_TIME_CONSTANT_S,
    Channel,
    GaitModel,
    Transition,
    channel_events,
    holdable_joint_names,
)
from ncd_ros.gait.naming import ALL_EDGES, ModeTrack, event_cost, learn_transitions, transition_events
from ncd_ros.gait.presets import PRESETS
from ncd_ros.method.basis import feature_count
from ncd_ros.method.ncd import NCD
from ncd_ros.vocabulary import DEFAULT_TOLERANCE_S, EVENT_KINDS, SIDES, joint_side

# Fold cost per truth event (gait.naming.event_cost: miss rate + false-alarm rate + small timing terms) at which a
# channel's events are at least as many errors as truth events (``unusable_channels``).
USELESS_COST_PER_EVENT = 1.0
SEARCH_FOLDS = 3  # folds in time of the truth-guided search (TrainingData.folds)
# Transitions that vote on each event: the chosen channel's and those of the next best candidates for that event
# (``estimator.Ballot``; an odd number, so a majority is more than half).
VOTERS_PER_EVENT = 5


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


@dataclass(frozen=True)
class Fitted:
    """A candidate fitted on one group: its indicator's output over the whole window, its fold cost per dwell (and
    per dwell and event: none without truth)."""

    group: Group
    candidate: Candidate
    channel: Channel
    track: ModeTrack
    costs: dict[float, float]
    n_modes: int
    event_costs: dict[float, dict[str, float]] = field(default_factory=dict)


@dataclass(frozen=True)
class TrainingData:
    """The training window as the search sees it: causal states, their stamps, the truth, the folds."""

    source: str
    joint_names: tuple[str, ...]
    stamps: np.ndarray
    states: np.ndarray  # [q, qdot] per sample, offsets tracked and velocities estimated as the estimator does
    position_reference: tuple[float, ...]  # each joint's mean angle over the window (the offset tracker's start)
    valid: np.ndarray  # samples with a finite state (the velocity warm-up is not)
    truth: dict[str, np.ndarray]
    sample_rate_hz: float
    velocity_taps: int
    measured: bool  # the recording's own velocities, not estimated ones
    split: float  # first stamp the candidates' NCD fits do not see

    @property
    def fit_mask(self) -> np.ndarray:
        return self.valid & (self.stamps < self.split)

    def folds(self) -> list[tuple[float, float]]:
        """``SEARCH_FOLDS`` folds in time, each a scoring block [start, end) of stamps; a candidate's names and
        offsets are learned on the rest of the window.

        Every stride is scored once, always against names learned elsewhere; three folds name on two thirds of
        the window, where two halves leave a ten-stride window five strides to name each edge from.
        """
        edges = np.linspace(float(self.stamps[0]), float(np.nextafter(self.stamps[-1], np.inf)), SEARCH_FOLDS + 1)
        return list(zip(edges[:-1].tolist(), edges[1:].tolist(), strict=True))


def _in_range(value: object, low: float, high: float, *, open_low: bool = False) -> bool:
    """A real number (not a bool) in [low, high], or (low, high] with ``open_low``; NaN never is."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        return False
    return bool((low < value if open_low else low <= value) and value <= high)


def _list_of(values: object, accept: Callable[[object], bool], *, optional: bool = False) -> bool:
    """A non-empty list or tuple of accepted values (or None, when ``optional``)."""
    if values is None:
        return optional
    return isinstance(values, list | tuple) and len(values) > 0 and all(map(accept, values))


def _is_basis(spec: object) -> bool:
    try:
        return isinstance(spec, str) and feature_count(spec, 1) > 0
    except ValueError:
        return False


class GaitNCD(BaseEstimator):
    """Learn a gait model from a recording; ``model_`` is the deployable :class:`GaitModel`.

    ``preset``: a decomposition from ``PRESETS``; ``bases``, ``windows_s`` and ``cluster_fractions`` span the
    search (None: the preset's; one value each means no search); ``dwell_options_s``: candidate minimum dwell times;
    ``transition_names``: names for transitions when the recording has no truth (``{"left0->left1":
    "left_heel_strike"}``); ``offset_time_constant_s``: the joint-offset tracker's time constant
    (``features.OffsetTracker``; 0: angles as measured). After ``fit``: ``model_``, ``scopes_`` (the channel
    scopes searched: ``legs`` needs every joint's name to say its leg), ``search_results_``, ``sample_rate_hz_``.
    """

    def __init__(
        self,
        preset: str = "auto",
        bases: Sequence[str] | None = None,
        windows_s: Sequence[float] | None = None,
        cluster_fractions: Sequence[float] | None = None,
        step_s: float = 0.02,
        ridge: float = 1e-3,
        velocity_window_s: float = VELOCITY_WINDOW_S,
        offset_time_constant_s: float = OFFSET_TIME_CONSTANT_S,
        dwell_options_s: Sequence[float] = (0.0, 0.01, 0.02),
        validation_fraction: float = 0.3,
        tolerance_s: float = DEFAULT_TOLERANCE_S,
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
        self.offset_time_constant_s = offset_time_constant_s
        self.dwell_options_s = dwell_options_s
        self.validation_fraction = validation_fraction
        self.tolerance_s = tolerance_s
        self.transition_names = transition_names
        self.random_state = random_state
        self.progress = progress

    def check_params(self) -> None:
        """InputDataError naming every parameter that cannot work, before any data is touched (``fit`` calls it
        first; ``ncd train`` before it reads the recording, so a typo in a config costs no reading)."""
        checks = (
            ("preset", isinstance(self.preset, str) and self.preset in PRESETS, f"one of {', '.join(PRESETS)}"),
            ("bases", _list_of(self.bases, _is_basis, optional=True),
             "a list of basis specs such as constant+linear+quadratic:squares"),
            ("windows_s", _list_of(self.windows_s, lambda v: _in_range(v, 0, 10, open_low=True), optional=True),
             "a list of window lengths in (0, 10] s"),
            ("cluster_fractions", _list_of(self.cluster_fractions, lambda v: _in_range(v, 0, 1, open_low=True),
                                           optional=True), "a list of fractions in (0, 1]"),
            ("step_s", _in_range(self.step_s, 0, 10, open_low=True), "a step in (0, 10] s"),
            ("ridge", _in_range(self.ridge, 0, 1e6), "a number in [0, 1e6]"),
            ("velocity_window_s", _in_range(self.velocity_window_s, 0, 1, open_low=True), "a window in (0, 1] s"),
            ("offset_time_constant_s", _in_range(self.offset_time_constant_s, 0, MAX_TIME_CONSTANT_S),
             f"a time constant in [0, {MAX_TIME_CONSTANT_S:g}] s (0: no tracking)"),
            ("dwell_options_s", _list_of(self.dwell_options_s, lambda v: _in_range(v, 0, 1)),
             "a list of dwell times in [0, 1] s"),
            ("validation_fraction", _in_range(self.validation_fraction, 0, 0.9, open_low=True),
             "a fraction in (0, 0.9]"),
            ("tolerance_s", _in_range(self.tolerance_s, 0, 1, open_low=True), "a tolerance in (0, 1] s"),
            ("transition_names", self.transition_names is None or (
                isinstance(self.transition_names, dict)
                and all(isinstance(k, str) and is_text(v, MAX_NAME) for k, v in self.transition_names.items())),
             f"a mapping of transitions to printable event names (up to {MAX_NAME} characters, as a model file "
             'holds them), such as {"left0->left1": "left_heel_strike"}'),
            ("random_state", isinstance(self.random_state, int | np.integer)
             and _in_range(self.random_state, 0, 2**32 - 1), "an integer seed in [0, 2**32 - 1]"),
        )
        problems = [f"{name} must be {what}, got {brief(getattr(self, name))}" for name, ok, what in checks if not ok]
        if problems:
            raise InputDataError("GaitNCD: " + "; ".join(problems))

    # --- fit ------------------------------------------------------------------------------------------------
    def fit(self, recording: Recording) -> GaitNCD:
        """Search, choose and build ``model_`` from ``recording`` (its contact truth, if any, names events)."""
        self.check_params()
        # The fits are many small matrix problems, where BLAS threads cost more than they give.
        with threadpool_limits(limits=1, user_api="blas"):
            return self._fit(recording)

    def _fit(self, recording: Recording) -> GaitNCD:
        started = time.perf_counter()
        self._check_trainable(recording)
        data = self._training_data(recording)
        groups = self._groups(data.joint_names, data.truth)
        if not data.truth and "legs" in groups:  # without truth, only a leg's own channel tells which leg an event is
            groups = {"legs": groups["legs"]}

        self.scopes_ = tuple(groups)
        results: list[Fitted] = []
        candidates = [Candidate(**point) for point in ParameterGrid(self._search_space())]
        total = sum(len(g) for g in groups.values()) * len(candidates)
        for scope, scope_groups in groups.items():
            for group in scope_groups:
                for candidate in candidates:
                    fitted = self._fit_candidate(group, candidate, data)
                    if fitted is not None:
                        results.append(fitted)
                    self._report(f"[{len(results):3d}/{total}] {scope:5s} {group.name:5s} {candidate.basis:36s} "
                                 f"window {candidate.window_s * 1000:4.0f} ms  "
                                 f"clusters {candidate.cluster_fraction:.2f}  "
                                 + (f"modes {fitted.n_modes}  cost {min(fitted.costs.values()):.3f}"
                                    if fitted else "no modes"))
        if not results:
            raise InputDataError(
                f"{recording.source}: no candidate setting found distinct gait modes in the training window "
                "(is the subject walking? try a longer window)"
            )
        chosen, dwell = self._choose(results, groups)
        self.search_results_ = results
        self.sample_rate_hz_ = data.sample_rate_hz
        # A preset fixes the kind of decomposition (the paper's); voting would mix in others.
        voters = self._voters(results, chosen, dwell) if PRESETS[self.preset]["n_modes"] is None else []
        model = self._recentred(self._build_model(chosen, voters, dwell, data, len(results)), recording, data.truth)
        self.model_ = replace(model, training={**model.training, "seconds": round(time.perf_counter() - started, 3)})
        return self

    def _report(self, line: str) -> None:
        if self.progress is not None:
            self.progress(line)

    def _search_space(self) -> dict[str, Sequence]:
        """Bases, window lengths and cluster fractions (``Candidate`` fields): the given ones, else the preset's."""
        preset = PRESETS[self.preset]
        return {"basis": self.bases or preset["bases"], "window_s": self.windows_s or preset["windows_s"],
                "cluster_fraction": self.cluster_fractions or preset["cluster_fractions"]}

    def _training_data(self, recording: Recording) -> TrainingData:
        joints = recording.joints
        stamps = joints.stamps
        rate = sample_rate_hz(stamps)
        taps = velocity_taps(rate, self.velocity_window_s)
        measured = joints.velocities is not None
        velocities = (joints.velocities if joints.velocities is not None
                      else causal_velocities(stamps, joints.positions, taps))
        self._check_moving(recording, velocities)
        reference = tuple(joints.positions.mean(axis=0).tolist())
        tracker = OffsetTracker(reference, rate, self.offset_time_constant_s)
        states = tracked_state(tracker, stamps, joints.positions, velocities)
        return TrainingData(
            source=recording.source, joint_names=tuple(joints.joint_names), stamps=stamps, states=states,
            position_reference=reference,
            valid=np.isfinite(states).all(axis=1), truth=recording.truth_events, sample_rate_hz=rate,
            velocity_taps=taps, measured=measured,
            split=stamps[0] + (1.0 - self.validation_fraction) * (stamps[-1] - stamps[0]))

    def _check_trainable(self, recording: Recording) -> None:
        """Errors that name the problem: joints a model file cannot name, too short, a joint with no finite sample."""
        joints = recording.joints
        if not holdable_joint_names(joints.joint_names):  # else a model is saved that no loader takes
            unfit = [name for name in joints.joint_names if not is_text(name, MAX_NAME)]
            raise InputDataError(
                f"{recording.source}: a model holds at most {MAX_JOINTS} joints with printable names of up to "
                f"{MAX_NAME} characters, got {len(joints.joint_names)} joints"
                + (f", {brief(unfit[0])} among them too long or not printable" if unfit else ""))
        longest = max(self._search_space()["window_s"])
        if len(joints) < 3 or joints.duration < longest:
            raise InputDataError(
                f"{recording.source}: the training window holds {len(joints)} samples ({joints.duration:.3f} s), "
                f"shorter than one analysis window ({longest * 1000:.0f} ms); train on a longer window or "
                "recording"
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

    def _groups(self, joint_names: Sequence[str], truth: dict[str, np.ndarray]) -> dict[str, list[Group]]:
        """Channel groupings per scope the preset allows (per-leg needs every joint's leg in its name,
        ``vocabulary.joint_side``)."""
        groups: dict[str, list[Group]] = {}
        for scope in PRESETS[self.preset]["scopes"]:
            if scope == "joint":
                groups[scope] = [Group(ALL_JOINTS, tuple(range(len(joint_names))), channel_events(ALL_JOINTS, truth))]
                continue
            legs = []
            for side in SIDES:
                columns = tuple(i for i, name in enumerate(joint_names) if joint_side(name) == side)
                if columns:
                    legs.append(Group(side, columns, channel_events(side, truth)))
            if len(legs) == len(SIDES) and sum(len(g.joints) for g in legs) == len(joint_names):
                groups[scope] = legs
        if not groups:
            raise InputDataError(
                f"preset {self.preset!r} needs both legs' joints, each name saying its leg (a word left or l, "
                f"right or r: left_hip, l_hip_flexion, hip_r), got {list(joint_names)}")
        return groups

    def _fit_candidate(self, group: Group, candidate: Candidate, data: TrainingData) -> Fitted | None:
        """NCD of one candidate on the fit part; its cost for each dwell over the folds (``TrainingData.folds``)."""
        columns = channel_columns(group.joints, data.states.shape[1] // 2)
        rate = data.sample_rate_hz
        window = max(2, round(candidate.window_s * rate))
        step = max(1, round(self.step_s * rate))
        fit_mask = data.fit_mask
        n_windows = int(fit_mask.sum()) // step
        ncd = NCD(basis=candidate.basis, window=window, step=step, ridge=self.ridge,
                  min_cluster_size=max(5, round(candidate.cluster_fraction * n_windows)),
                  random_state=self.random_state)
        try:
            ncd.fit(data.states[fit_mask][:, columns])
        except InputDataError:
            return None
        channel = Channel(group.name, group.joints, candidate.basis, ncd.scaler_.mean_, ncd.scaler_.scale_,
                          ncd.indicator_.weights, ncd.indicator_.bias)
        track = ModeTrack.of_channel(channel, data.stamps, data.states[:, columns], data.valid)
        truth = {e: data.truth[e] for e in group.events}
        wanted = PRESETS[self.preset]["n_modes"]
        # a preset's decomposition first, the best events among those second
        penalty = 0.0 if wanted is None else 10.0 * abs(ncd.n_modes_ - wanted)
        if not group.events:  # no truth to score against: the decomposition's own regularity decides
            costs = truth_free_costs(group, track, self.dwell_options_s, rate)
            return Fitted(group, candidate, channel, track, {d: c + penalty for d, c in costs.items()}, ncd.n_modes_)
        event_costs = self._fold_costs(track, truth, data)
        return Fitted(group, candidate, channel, track,
                      {d: sum(per_event.values()) + penalty for d, per_event in event_costs.items()}, ncd.n_modes_,
                      {d: {e: c + penalty for e, c in per_event.items()} for d, per_event in event_costs.items()})

    def _fold_costs(self, track: ModeTrack, truth: dict[str, np.ndarray],
                    data: TrainingData) -> dict[float, dict[str, float]]:
        """A channel's cost per dwell and event, the mean over the folds in time (each scored with names learned
        on the rest of the window)."""
        costs = {}
        for dwell_s in self.dwell_options_s:
            lengths = filter_lengths(dwell_s, data.sample_rate_hz)
            fold_costs: dict[str, list[float]] = {name: [] for name in truth}
            for score_lo, score_hi in data.folds():
                transitions = learn_transitions(0, track.outside(score_lo, score_hi), truth, lengths,
                                                self.tolerance_s)
                events = transition_events(track, transitions, lengths)
                for name in truth:
                    fold_costs[name].append(event_cost(score_event_name(
                        [e for e in events if e.name == name], truth[name], start=score_lo, end=score_hi,
                        tolerance_s=self.tolerance_s)))
            costs[dwell_s] = {name: float(np.mean(values)) for name, values in fold_costs.items()}
        return costs

    def _choose(self, results: list[Fitted], groups: dict[str, list[Group]]) -> tuple[list[Fitted], float]:
        """Best candidate per group, best scope and dwell by the sum over the groups of their mean fold costs."""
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

    @staticmethod
    def _voters(results: list[Fitted], chosen: list[Fitted], dwell_s: float) -> list[tuple[Fitted, tuple[str, ...]]]:
        """Per event, the ``VOTERS_PER_EVENT - 1`` candidates after the chosen ones with the lowest fold cost for
        it at the chosen dwell; each with the events it votes on. The folds rank candidates that differ by a few ms
        of timing, less than the error after the window differs between them: averaging them holds better there
        than choosing one (docs/results.md, "What each change did")."""
        picked: dict[int, tuple[Fitted, list[str]]] = {}
        others = [r for r in results if all(r is not c for c in chosen)]
        for event in sorted({e for fitted in chosen for e in fitted.group.events}):
            ranked = sorted((r for r in others if event in r.event_costs.get(dwell_s, {})),
                            key=lambda r: r.event_costs[dwell_s][event])
            for fitted in ranked[:VOTERS_PER_EVENT - 1]:
                picked.setdefault(id(fitted), (fitted, []))[1].append(event)
        return [(fitted, tuple(events)) for fitted, events in picked.values()]

    def _build_model(self, chosen: list[Fitted], voters: list[tuple[Fitted, tuple[str, ...]]], dwell_s: float,
                     data: TrainingData, n_candidates: int) -> GaitModel:
        """The chosen channels and the voters, their transitions named and calibrated on the whole training
        window."""
        lengths = filter_lengths(dwell_s, data.sample_rate_hz)
        transitions = []
        for index, fitted in enumerate(chosen):
            transitions.extend(learn_transitions(index, fitted.track, {e: data.truth[e] for e in fitted.group.events},
                                                 lengths, self.tolerance_s, self.transition_names, fitted.channel))
        voter_transitions = []
        for index, (fitted, events) in enumerate(voters):
            voter_transitions.extend(learn_transitions(index, fitted.track, {e: data.truth[e] for e in events},
                                                       lengths, self.tolerance_s))
        training = {
            "source": data.source,
            "start_s": float(data.stamps[0]), "end_s": float(data.stamps[-1]),
            "samples": len(data.stamps), "sample_rate_hz": data.sample_rate_hz,
            "preset": self.preset,
            "validation_fraction": self.validation_fraction,
            "search_folds": len(data.folds()),
            "chosen": [{"channel": f.group.name, "basis": f.candidate.basis, "window_s": f.candidate.window_s,
                        "cluster_fraction": f.candidate.cluster_fraction, "n_modes": f.n_modes,
                        "events": len(f.group.events), "validation_cost": f.costs[dwell_s]} for f in chosen],
            "min_dwell_s": dwell_s,
            "criterion": "contact truth" if data.truth else "cycle regularity (no contact truth)",
            "candidates": n_candidates,
            "random_state": self.random_state,
        }
        return GaitModel(data.joint_names, data.sample_rate_hz, data.velocity_taps, dwell_s,
                         tuple(f.channel for f in chosen), tuple(transitions),
                         "measured" if data.measured else "estimated", data.position_reference,
                         self.offset_time_constant_s, training, tuple(f.channel for f, _ in voters),
                         tuple(voter_transitions))

    def _recentred(self, model: GaitModel, recording: Recording, truth: dict[str, np.ndarray]) -> GaitModel:
        """``model`` with each named event's offsets shifted alike, so that the events the estimator itself emits
        on the training window have a median error of zero there.

        Each transition's offset is already centred on its own switches, but a voted event is the mean of the
        first majority of votes to arrive, not of all votes (a vote whose switch came early arrives early): centred
        one by one, the fused events were off by up to 2.6 ms there. The same shift on every transition of an event
        moves the mean by as much (times the stride ratio, about 1 on the window) and changes neither the order of
        the votes nor any mode, so one round is enough. The shifts go into the training record (``recentred_ms``);
        without truth there is nothing to centre on, and the model is returned as it is.
        """
        if not truth:
            return model
        joints = recording.joints
        emitted = StreamingEstimator(model).run(joints.stamps, joints.positions, joints.velocities).events
        shifts = {}
        for event, truth_times in truth.items():
            times = np.array([e.time for e in emitted if e.name == event])
            if (shift := calibrated_offset(times, truth_times, self.tolerance_s)) is not None:
                shifts[event] = shift

        def shifted(transitions: tuple[Transition, ...]) -> tuple[Transition, ...]:
            return tuple(replace(t, offset_s=t.offset_s + shifts[t.event]) if t.event in shifts else t
                         for t in transitions)

        return replace(model, transitions=shifted(model.transitions),
                       voter_transitions=shifted(model.voter_transitions),
                       training={**model.training,
                                 "recentred_ms": {event: round(1000 * s, 3) for event, s in shifts.items()}})

    # --- predict --------------------------------------------------------------------------------------------
    def predict(self, recording: Recording) -> np.ndarray:
        """Combined mode per sample by the causal estimator (255 while warming up)."""
        joints = recording.joints
        return StreamingEstimator(self.model_).run(joints.stamps, joints.positions, joints.velocities).modes


def unusable_channels(model: GaitModel) -> list[dict]:
    """The chosen channels (``model.training["chosen"]`` entries) whose best candidate made at least as many missed
    and false events as there are truth events on the folds: the search found nothing usable there, and a model
    with such a channel needs other data (joint names, units, contact truth) or a longer window."""
    return [chosen for chosen in model.training["chosen"]
            if chosen.get("events") and chosen["validation_cost"] >= USELESS_COST_PER_EVENT * chosen["events"]]


def truth_free_costs(group: Group, track: ModeTrack, dwell_options_s: Sequence[float],
                     rate: float) -> dict[float, float]:
    """A channel's cost per dwell when it has no truth events: its :func:`ncd_ros.gait.cycle.cycle_cost` with that
    dwell, plus the worst cycle cost over all the dwell options.

    The cycle is measured over the whole window (a held-out part holds too few strides to measure regularity),
    with an edge required for every event kind of every leg the channel spans. The worst-dwell term ranks the
    decompositions by how well their cycle holds without relying on the filter: a mode boundary in a smooth
    stretch of the stride, where no dynamics change, chatters, and its cycle is regular only once a dwell hides
    that; a boundary at a change of dynamics (an impact, a lift-off) is crossed once per stride whatever the
    dwell. The own-dwell term then chooses the dwell.
    """
    needed = (1 if group.name in SIDES else len(SIDES)) * len(EVENT_KINDS)
    own = {}
    for dwell_s in dwell_options_s:
        dwell = filter_lengths(dwell_s, rate)[0]
        own[dwell_s] = cycle_cost(track.switches(ModeFilter(dwell, dwell, ALL_EDGES)), min_edges=needed)
    worst = max(own.values())
    return {dwell_s: cost + worst for dwell_s, cost in own.items()}
