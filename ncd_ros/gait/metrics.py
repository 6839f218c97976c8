"""Scoring emitted gait events against contact truth (docs/interfaces.md, ``ncd evaluate --json``), pure numpy/scipy.

Matching is one-to-one per event name: among all pairings of emitted and truth events of that name with
``|time - truth| <= tolerance``, the one with the most pairs, and among those the smallest total ``|dt|``
(an assignment problem, solved exactly by ``scipy.optimize.linear_sum_assignment``). A greedy nearest
match can steal the partner of a neighbouring event; the assignment cannot.

Window edges: the truth events with times in ``[start, end)`` are scored (matched or false negative).
Truth events up to one tolerance outside the window still take part in the matching, so an emitted event
near an edge that belongs to an out-of-window truth event is neither a match nor a false positive. An
in-window truth event may be matched by an emitted event just outside the window; an unmatched emitted
event is a false positive only if its estimated time is in ``[start, end)``.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Collection, Iterable, Mapping, Sequence
from typing import NamedTuple

import numpy as np
from scipy.optimize import linear_sum_assignment

from ncd_ros.vocabulary import DEFAULT_TOLERANCE_S, Event


def match_events(emitted: np.ndarray, truth: np.ndarray, tolerance_s: float) -> list[tuple[int, int]]:
    """Optimal one-to-one pairs ``(emitted_index, truth_index)`` with ``|emitted - truth| <= tolerance_s``.

    Maximises the number of pairs first, then minimises the summed ``|dt|``: each feasible pair costs
    ``|dt| - bonus`` with a bonus larger than any possible total of ``|dt|``, infeasible pairs cost 0. No pair
    can span a gap of more than ``tolerance_s`` between consecutive event times (emitted and truth together),
    so each stretch between such gaps is its own small assignment problem: an hour of walking costs a few
    thousand tiny problems instead of one dense matrix of emitted x truth events.
    """
    emitted = np.asarray(emitted, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    if emitted.size == 0 or truth.size == 0:
        return []
    times = np.concatenate([emitted, truth])
    order = np.argsort(times, kind="stable")
    ends = [*(np.flatnonzero(np.diff(times[order]) > tolerance_s) + 1).tolist(), order.size]
    order_list, n_emitted = order.tolist(), emitted.size
    pairs: list[tuple[int, int]] = []
    start = 0
    for end in ends:  # plain Python per block: most blocks are two events, where numpy's per-call cost dominates
        block, start = order_list[start:end], end
        rows_in = [i for i in block if i < n_emitted]
        cols_in = [i - n_emitted for i in block if i >= n_emitted]
        if not rows_in or not cols_in:
            continue
        if len(block) == 2:  # the usual block: one event near one truth event, no assignment problem
            if abs(emitted[rows_in[0]] - truth[cols_in[0]]) <= tolerance_s:  # false for a NaN, as below
                pairs.append((rows_in[0], cols_in[0]))
            continue
        distance = np.abs(emitted[rows_in, None] - truth[None, cols_in])
        feasible = distance <= tolerance_s
        bonus = (min(len(rows_in), len(cols_in)) + 1) * (tolerance_s + 1.0)
        rows, cols = linear_sum_assignment(np.where(feasible, distance - bonus, 0.0))
        pairs.extend((rows_in[r], cols_in[c]) for r, c in zip(rows.tolist(), cols.tolist(), strict=True)
                     if feasible[r, c])
    return sorted(pairs)


def calibrated_offset(times: np.ndarray, truth_times: np.ndarray, tolerance_s: float, *, start_s: float = 0.0,
                      reach_s: float | None = None) -> float | None:
    """The constant that, added to ``times``, leaves a median error of zero under this module's matching.

    The first round matches ``times + start_s`` within ``reach_s`` (default: the tolerance) and takes the median
    error; each later round re-matches the shifted times within the tolerance and re-centres, until stable. One
    round alone is biased toward ``start_s``: pairs that anticipate their event by more than the tolerance drop
    out. ``None`` when nothing pairs in the first round.
    """
    times = np.asarray(times, dtype=np.float64)
    truth_times = np.asarray(truth_times, dtype=np.float64)
    offset, reach = start_s, tolerance_s if reach_s is None else reach_s
    for round_ in range(10):  # converges in two or three rounds: a round only moves pairs across the tolerance
        pairs = match_events(times + offset, truth_times, reach)
        if not pairs:
            return None if round_ == 0 else offset
        # statistics.median: np.median's value to the last bit, at a fortieth of its cost on a stride's pairs
        step = statistics.median([float(truth_times[t] - times[e] - offset) for e, t in pairs])
        offset, reach = offset + step, tolerance_s
        if round_ > 0 and abs(step) < 1e-9:
            break
    return float(offset)


def _percentile_95(values: np.ndarray) -> float:
    """``np.percentile(values, 95)`` to the last bit (its default linear method), without its overhead: the
    training search scores tens of thousands of short event lists, where that call was a fifth of the time."""
    ordered = np.sort(values).tolist()
    position = (len(ordered) - 1) * 0.95
    below = math.floor(position)
    low, high = ordered[below], ordered[min(below + 1, len(ordered) - 1)]
    weight = position - below
    step = high - low
    return high - step * (1 - weight) if weight >= 0.5 else low + step * weight


def _ms_stats(values_s: np.ndarray) -> dict[str, float | None]:
    if values_s.size == 0:
        return {"mean": None, "std": None, "mae": None, "p95": None}
    values = values_s * 1000.0
    return {"mean": float(np.mean(values)), "std": float(np.std(values)),
            "mae": float(np.mean(np.abs(values))), "p95": _percentile_95(values)}


def _rate(count: int, truth_count: int) -> float | None:
    return count / truth_count if truth_count else None


class _Pairing(NamedTuple):
    """One event name's emitted events paired with the truth events near [start, end) (the module docstring)."""

    near: np.ndarray  # truth times within one tolerance of the window, sorted
    scored_truth: np.ndarray  # which of them lie in [start, end)
    times: np.ndarray  # emitted event times
    stamps: np.ndarray  # when each was emitted
    pairs: list[tuple[int, int]]  # (emitted index, near index)


def _pairing(emitted: Sequence[Event], truth_times: np.ndarray, start: float, end: float,
             tolerance_s: float) -> _Pairing:
    truth_times = np.sort(np.asarray(truth_times, dtype=np.float64))
    near = truth_times[(truth_times >= start - tolerance_s) & (truth_times <= end + tolerance_s)]
    times = np.array([event.time for event in emitted], dtype=np.float64)
    stamps = np.array([event.stamp for event in emitted], dtype=np.float64)
    return _Pairing(near, (near >= start) & (near < end), times, stamps, match_events(times, near, tolerance_s))


def score_event_name(emitted: Sequence[Event], truth_times: np.ndarray, *, start: float, end: float,
                     tolerance_s: float = DEFAULT_TOLERANCE_S, emitted_by_model: bool = True) -> dict:
    """The ``events`` entry of one event name; ``emitted`` holds only events of that name."""
    near, scored_truth, times, stamps, pairs = _pairing(emitted, truth_times, start, end, tolerance_s)
    in_window = (times >= start) & (times < end)
    matched_emitted = np.zeros(times.size, dtype=bool)
    matched_emitted[[e for e, _ in pairs]] = True
    kept = [(e, t) for e, t in pairs if scored_truth[t]]
    truth_count = int(scored_truth.sum())
    matched = len(kept)
    false_positives = int((in_window & ~matched_emitted).sum())
    false_negatives = truth_count - matched
    emitted_index = np.array([e for e, _ in kept], dtype=int)
    truth_index = np.array([t for _, t in kept], dtype=int)
    offset = _ms_stats(times[emitted_index] - near[truth_index])
    delay = _ms_stats(stamps[emitted_index] - near[truth_index])
    return {
        "emitted": emitted_by_model,
        "truth": truth_count,
        "matched": matched,
        "false_positives": false_positives,
        "false_negatives": false_negatives,
        "false_positive_rate": _rate(false_positives, truth_count),
        "false_negative_rate": _rate(false_negatives, truth_count),
        "offset_ms_mean": offset["mean"],
        "offset_ms_std": offset["std"],
        "offset_ms_mae": offset["mae"],
        "delay_ms_mean": delay["mean"],
        "delay_ms_p95": delay["p95"],
    }


def _of_name(emitted: Sequence[Event], name: str, named: Collection[str]) -> list[Event]:
    """The events of ``name`` in ``emitted``; none for a name the model never emits (``named``: the ones it does)."""
    return [event for event in emitted if event.name == name] if name in named else []


def _named(emitted: Sequence[Event], model_events: Collection[str] | None) -> set[str]:
    return {event.name for event in emitted} if model_events is None else set(model_events)


def score_events(emitted: Sequence[Event], truth: Mapping[str, np.ndarray], *, start: float, end: float,
                 tolerance_s: float = DEFAULT_TOLERANCE_S,
                 model_events: Collection[str] | None = None) -> dict[str, dict]:
    """Per truth event name, the statistics of ``emitted`` against ``truth`` over [start, end).

    ``model_events``: the event names the model can emit; ``emitted`` is false for the others (their truth
    events are all false negatives). Default: the names that occur in ``emitted``. Statistics over no
    matches are ``None``; std is the population std; rates are per truth event (``None`` without truth).
    """
    named = _named(emitted, model_events)
    return {name: score_event_name(_of_name(emitted, name, named), truth_times, start=start, end=end,
                                   tolerance_s=tolerance_s, emitted_by_model=name in named)
            for name, truth_times in truth.items()}


def truth_errors(emitted: Sequence[Event], truth: Mapping[str, np.ndarray], *, start: float, end: float,
                 tolerance_s: float = DEFAULT_TOLERANCE_S,
                 model_events: Collection[str] | None = None) -> dict[str, list[float | None]]:
    """Per truth event name, each truth event of [start, end) in time order: its paired emitted event's time minus
    its own, in ms, or None when missed; paired as ``score_events`` pairs them (its MAE is the mean of their
    magnitudes, its ``truth`` their number).

    Per stride, so that detectors can be compared on the same truth events (``evaluation.benchmark`` resamples
    them)."""
    named = _named(emitted, model_events)
    errors = {}
    for name, truth_times in truth.items():
        near, scored_truth, times, _, pairs = _pairing(_of_name(emitted, name, named), truth_times, start, end,
                                                       tolerance_s)
        per_truth: list[float | None] = [None] * len(near)
        for e, t in pairs:
            per_truth[t] = 1000.0 * float(times[e] - near[t])
        errors[name] = [error for error, scored in zip(per_truth, scored_truth.tolist(), strict=True) if scored]
    return errors


def worst_scores(scores: Iterable[Mapping]) -> dict:
    """The worst of each acceptance figure over the events of a report (``report["events"].values()``, the events
    with truth): FP % and FN % of the truth, offset MAE and delay p95 (ms; inf when an event was never matched),
    the false + missed count, and the truth events in all. How the scripts' tables summarise a case."""
    scored = [score for score in scores if score["truth"]]
    if not scored:
        raise ValueError("no event with truth to summarise")

    def worst(key: str) -> float:
        return max(math.inf if score[key] is None else score[key] for score in scored)

    return {"fp_pct": max(100.0 * score["false_positives"] / score["truth"] for score in scored),
            "fn_pct": max(100.0 * score["false_negatives"] / score["truth"] for score in scored),
            "mae_ms": worst("offset_ms_mae"), "delay_p95_ms": worst("delay_ms_p95"),
            "errors": sum(score["false_positives"] + score["false_negatives"] for score in scored),
            "events": sum(score["truth"] for score in scored)}


def evaluation_report(*, model: str, bag: str, samples: int, duration_s: float, n_modes: int,
                      emitted: Sequence[Event], truth: Mapping[str, np.ndarray], start: float, end: float,
                      tolerance_s: float = DEFAULT_TOLERANCE_S,
                      model_events: Collection[str] | None = None) -> dict:
    """The whole ``ncd evaluate --json`` object (docs/interfaces.md).

    Beside the scores: ``start_s``/``end_s`` (the scored window) and ``other_events``, the number of
    in-window emitted events whose name has no truth (e.g. ``mode_a->mode_b`` transitions).
    """
    other = sum(1 for event in emitted if event.name not in truth and start <= event.time < end)
    return {
        "model": str(model),
        "bag": str(bag),
        "samples": int(samples),
        "duration_s": float(duration_s),
        "n_modes": int(n_modes),
        "tolerance_ms": tolerance_s * 1000.0,
        "start_s": float(start),
        "end_s": float(end),
        "other_events": other,
        "events": score_events(emitted, truth, start=start, end=end, tolerance_s=tolerance_s,
                               model_events=model_events),
    }
