"""``gait_phase_node``: JointState in; gait mode, events, forecasts, phase per leg and diagnostics out
(docs/interfaces.md).

A thin ROS layer: every mode and event comes from :class:`~ncd_ros.gait.estimator.StreamingEstimator`, the code
``ncd evaluate`` scores, every forecast and phase from :class:`~ncd_ros.gait.phase.StridePhases`, the code it
scores the phase with. This module only maps messages and parameters onto them, and guards the input so that a
bad sample costs one ``255`` on ``mode``, a count and a throttled log line, never the node.

Start: ``ros2 run ncd_ros gait_phase_node --ros-args --params-file config/gait_phase.yaml -p model_path:=MODEL``
(or the ``gait_phase_node`` console script with the same arguments). The namespace defaults to ``/gait``; a
``-r __ns:=/other`` remap replaces it, as for any node.
"""

from __future__ import annotations

import argparse
import math
import time
import traceback
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, NoReturn

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.event_handler import QoSMessageLostInfo, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.qos_overriding_options import InvalidQosOverridesError, QosCallbackResult, QoSOverridingOptions
from sensor_msgs.msg import JointState, TimeReference
from std_msgs.msg import Float32, Header, UInt8

from ncd_ros.data.recording import check_joint_names
from ncd_ros.data.units import rate_mismatch
from ncd_ros.errors import InputDataError, ModelFileError, NcdError, names_shown, one_line
from ncd_ros.gait.estimator import UNKNOWN_MODE, InvalidSample, StreamingEstimator
from ncd_ros.gait.model import GaitModel
from ncd_ros.gait.phase import UNKNOWN_PHASE, StridePhases
from ncd_ros.ros.messages import (
    EVENTS_QOS,
    FORECASTS_QOS,
    INPUT_QOS,
    LATENCY_BUFFER,
    MODE_QOS,
    NODE_NAME,
    PHASE_QOS,
    fits_time_message,
    stamp_seconds,
    time_message,
)
from ncd_ros.ros.runtime import (
    EXECUTORS,
    DefaultText,
    create_node_or_exit,
    init_node_process,
    parse_node_arguments,
    recent_percentiles_us,
    spin,
    unless_shut_down,
)
from ncd_ros.vocabulary import JOINT_TOPIC, NS_PER_S, OFFSET_DRIFT_WARN_DEG, SIDES, event_source

DEFAULT_NAMESPACE = "/gait"
MODEL_DEFAULT = -1.0  # min_dwell_ms / max_gap_ms: "use the model's (estimator's) own value"
# Input layouts (JointState name tuple -> model columns) remembered: a publisher sends one or two layouts, so
# a few suffice; beyond that the cache starts over, so a stream of ever new name tuples costs no memory. A
# message of more names than a robot has joints is resolved but not remembered: sixteen of 100,000 names each
# would hold 100 MB.
MAX_LAYOUTS = 16
MAX_LAYOUT_NAMES = 256
MAX_QOS_DEPTH = 2**31 - 1  # DDS keeps a history depth in an int32
MIN_RATE_SAMPLES = 10  # samples in a diagnostics period before their stamps' rate is compared with the model's

# Parameters that define the model pipeline: setting any of them builds (and validates) a new one first.
PIPELINE_PARAMETERS = ("model_path", "joint_names", "min_dwell_ms", "max_gap_ms", "forecast_history")


def _descriptor(description: str, kind: int, *, read_only: bool = False,
                floating: tuple[float, float] | None = None,
                integer: tuple[int, int] | None = None) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=description, type=kind, read_only=read_only)
    if floating is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=floating[0], to_value=floating[1])]
    if integer is not None:
        descriptor.integer_range = [IntegerRange(from_value=integer[0], to_value=integer[1], step=1)]
    return descriptor


DESCRIPTORS = {
    "model_path": _descriptor(
        "gait model file (`ncd train` output); setting it at run time loads and validates the new model "
        "first and keeps the running one if that fails", ParameterType.PARAMETER_STRING),
    "joint_names": _descriptor(
        "JointState names of the model's joints, in the model's joint order (default: the model's own "
        "names); other joints in the message are ignored", ParameterType.PARAMETER_STRING_ARRAY),
    "input_topic": _descriptor("JointState topic", ParameterType.PARAMETER_STRING, read_only=True),
    "stale_timeout_ms": _descriptor(
        "no sample for this long: publish mode 255 once and report WARN until samples return",
        ParameterType.PARAMETER_INTEGER, integer=(1, 60000)),
    "min_dwell_ms": _descriptor(
        "how long a new mode must hold before it is committed; -1: the model's trained value",
        ParameterType.PARAMETER_DOUBLE, floating=(MODEL_DEFAULT, 1000.0)),
    "max_gap_ms": _descriptor(
        "a stamp gap longer than this restarts the estimator (warm-up again; the tracked joint offsets are "
        "kept); -1: the estimator default",
        ParameterType.PARAMETER_DOUBLE, floating=(MODEL_DEFAULT, 10000.0)),
    "forecast_history": _descriptor(
        "recent event-to-event delays whose median forecasts the next event (a few strides)",
        ParameterType.PARAMETER_INTEGER, integer=(2, 100)),
    "diagnostics_period_s": _descriptor(
        "period of the /diagnostics status", ParameterType.PARAMETER_DOUBLE, read_only=True,
        floating=(0.1, 60.0)),
    "mode_names": _descriptor(
        "names of the mode ids published on `mode` (index = id), from the running model",
        ParameterType.PARAMETER_STRING_ARRAY, read_only=True),
}
DEFAULTS: dict[str, Any] = {
    "input_topic": JOINT_TOPIC,
    "stale_timeout_ms": 100,
    "min_dwell_ms": MODEL_DEFAULT,
    "max_gap_ms": MODEL_DEFAULT,
    "forecast_history": 8,
    "diagnostics_period_s": 1.0,
}


def _check_times(values: Mapping[str, Any], model: GaitModel) -> None:
    """InputDataError for a dwell or gap between -1 (the model's or estimator's own) and 0, or a gap shorter than
    two of the model's samples (every sample would restart the estimator: only 255 would come out)."""
    for name in ("min_dwell_ms", "max_gap_ms"):
        if MODEL_DEFAULT < values[name] < 0:
            raise InputDataError(f"{name} must be -1 (the model's own value) or >= 0, got {values[name]:g}")
    shortest_ms = 2000.0 / model.sample_rate_hz
    if 0 <= values["max_gap_ms"] < shortest_ms:
        raise InputDataError(f"max_gap_ms {values['max_gap_ms']:g} is shorter than two samples of the model "
                             f"({shortest_ms:g} ms at {model.sample_rate_hz:g} Hz): every sample would restart the "
                             "estimator")


def _optional_seconds(milliseconds: float) -> float | None:
    return None if milliseconds < 0 else milliseconds / 1000.0


@dataclass
class _Pipeline:
    """A model with everything built from it; replaced as a whole, so a swap is never half-done."""

    model_path: str
    model: GaitModel
    input_names: tuple[str, ...]  # JointState name of each model joint, in model order
    estimator: StreamingEstimator
    strides: StridePhases  # the phase and forecasts from the committed events, as `ncd evaluate` computes them
    layouts: dict[tuple[str, ...], tuple[int, ...] | None] = field(default_factory=dict)

    @cached_property
    def model_id(self) -> str:
        """The model's id, computed once: it hashes the whole model (0.6 ms), and the diagnostics report it."""
        return self.model.model_id

    @cached_property
    def mode_names(self) -> tuple[str, ...]:
        return self.model.mode_names

    def holds_no_model_joint(self, names: Sequence[str]) -> bool:
        """Whether a JointState names none of the model's joints: another publisher's on the same topic (a
        gripper, the other limb), not a sample of this stream. Cheap for this stream's own layout, cached."""
        return not self.layouts.get(tuple(names)) and not any(name in names for name in self.input_names)

    def select(self, msg: JointState) -> tuple[list[float], list[float] | None]:
        """Positions (and velocities, if given for every joint) in model joint order; InvalidSample if not.

        Plain lists, not numpy: the estimator's per-sample path works in plain floats (see ``Channel.mode``).
        """
        names = tuple(msg.name)
        try:
            columns = self.layouts[names]
        except KeyError:
            index = {name: column for column, name in enumerate(names)}
            columns = (tuple(index[name] for name in self.input_names)
                       if all(name in index and names.count(name) == 1 for name in self.input_names) else None)
            if len(names) <= MAX_LAYOUT_NAMES:
                if len(self.layouts) >= MAX_LAYOUTS:
                    self.layouts.clear()
                self.layouts[names] = columns
        if columns is None:
            self._refuse_layout(names)
        position, velocity = msg.position, msg.velocity
        if len(position) != len(names):
            raise InvalidSample("wrong_length", f"{len(position)} positions for {len(names)} names")
        if len(msg.effort) not in (0, len(names)):  # unused here, but refused offline: the same messages count
            raise InvalidSample("wrong_length", f"{len(msg.effort)} efforts for {len(names)} names")
        positions = [position[column] for column in columns]
        if len(velocity) == 0:
            return positions, None
        if len(velocity) != len(names):
            raise InvalidSample("wrong_length", f"{len(velocity)} velocities for {len(names)} names")
        return positions, [velocity[column] for column in columns]

    def _refuse_layout(self, names: tuple[str, ...]) -> NoReturn:
        """InvalidSample for names that miss a model joint, or list one twice (which of the two is it?). The
        message's names are shown escaped and bounded (:func:`names_shown`): any publisher's names reach the log."""
        shown = names_shown(names)
        missing = [name for name in self.input_names if name not in names]
        if missing:
            raise InvalidSample("missing_joint", f"joint {', '.join(missing)} missing (message has {shown})")
        repeated = [name for name in self.input_names if names.count(name) > 1]
        raise InvalidSample("duplicate_joint", f"joint {', '.join(repeated)} named twice (message has {shown})")


def _check_input_qos(qos: QoSProfile) -> QosCallbackResult:
    """A depth rmw cannot take (rclpy passes a negative one on as a huge unsigned one) is refused by name."""
    if not 1 <= qos.depth <= MAX_QOS_DEPTH:
        return QosCallbackResult(successful=False, reason=f"depth {qos.depth} is outside [1, {MAX_QOS_DEPTH}]")
    return QosCallbackResult(successful=True)


def load_model(path: str) -> GaitModel:
    """The model file ``path`` names; ModelFileError (or OSError) if there is none or it is unusable."""
    if not path:
        raise ModelFileError("model_path is not set: give the gait model file (`ncd train` output), as "
                             "`--ros-args -p model_path:=FILE.npz` or in a params file")
    return GaitModel.load(path)


def build_pipeline(values: Mapping[str, Any], model: GaitModel) -> _Pipeline:
    """Everything the parameter ``values`` describe around ``model``; ModelFileError if they do not fit it,
    InputDataError for ``joint_names`` the CLI refuses too (named twice, blank, not printable)."""
    input_names = tuple(values["joint_names"])
    if len(input_names) != len(model.joint_names):
        raise ModelFileError(
            f"{values['model_path']}: joint_names {names_shown(input_names)} must name the model's "
            f"{len(model.joint_names)} joints {names_shown(model.joint_names)} once each, in that order")
    check_joint_names(input_names, "joint_names")
    _check_times(values, model)
    estimator = StreamingEstimator(model, min_dwell_s=_optional_seconds(values["min_dwell_ms"]),
                                   max_gap_s=_optional_seconds(values["max_gap_ms"]))
    strides = StridePhases(model.event_names, history=values["forecast_history"])
    return _Pipeline(values["model_path"], model, input_names, estimator, strides)


class GaitPhaseNode(Node):
    """The gait-phase node; ``node_options`` (context, parameter_overrides, ...) go to :class:`Node`."""

    def __init__(self, **node_options: Any) -> None:
        node_options.setdefault("namespace", DEFAULT_NAMESPACE)
        super().__init__(NODE_NAME, **node_options)
        model_path = self.declare_parameter("model_path", "", DESCRIPTORS["model_path"]).value
        model = load_model(model_path)
        values: dict[str, Any] = {"model_path": model_path}
        for name, default in {**DEFAULTS, "joint_names": list(model.joint_names)}.items():
            values[name] = self.declare_parameter(name, default, DESCRIPTORS[name]).value
        self._pipeline = build_pipeline(values, model)
        self.declare_parameter("mode_names", list(self._pipeline.model.mode_names), DESCRIPTORS["mode_names"],
                               ignore_override=True)
        self._pending: _Pipeline | None = None

        self._mode_publisher = self.create_publisher(UInt8, "mode", MODE_QOS)
        self._events_publisher = self.create_publisher(TimeReference, "events", EVENTS_QOS)
        self._forecasts_publisher = self.create_publisher(TimeReference, "forecasts", FORECASTS_QOS)
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._mode_message = UInt8()
        # <side>/phase: the stride phase of each leg (ncd_ros.gait.phase), NaN when unknown, one per sample like mode
        self._phase_publishers = tuple(self.create_publisher(Float32, f"{side}/phase", PHASE_QOS) for side in SIDES)
        self._phase_messages = tuple(Float32() for _ in SIDES)
        self._unknown_phase = (UNKNOWN_PHASE,) * len(SIDES)

        self._received = 0
        self._dropped = 0
        self._rejected: dict[str, int] = {}
        self._resets = 0
        self._stamped_at_receipt = 0
        self._ignored = 0  # JointStates without any model joint: another publisher's
        self._ignored_said = False  # of the running pipeline: its joint names may be what the stream lacks
        self._rate_warned = False  # the stamps' rate is far from the model's, and that was logged
        self._previous_stamp_zero = False
        self._events = 0
        self._mode = UNKNOWN_MODE
        self._published_forecasts: dict[str, float] = {}
        # per sample: message to mode computed (translation + estimator), and the whole callback
        self._compute_ns: deque[int] = deque(maxlen=LATENCY_BUFFER)
        self._callback_ns: deque[int] = deque(maxlen=LATENCY_BUFFER)
        # (time, received, rejected, ignored) at the last diagnostics
        self._window_start = (time.monotonic(), 0, 0, 0)
        self._last_arrival: float | None = None  # None until the first sample: waiting is not stale
        self._window_stamps: list[float] = []  # [first, last] stamp of the samples accepted since then
        self._window_accepted = 0
        self._stale = False

        try:
            subscription = self.create_subscription(
                JointState, values["input_topic"], unless_shut_down(self, self._on_joint_state), INPUT_QOS,
                event_callbacks=SubscriptionEventCallbacks(message_lost=self._on_message_lost),
                qos_overriding_options=QoSOverridingOptions.with_default_policies(callback=_check_input_qos))
        except (InvalidQosOverridesError, RuntimeError) as error:  # rclpy reads the qos_overrides only here
            raise NcdError(f"qos_overrides.{values['input_topic']}.subscription: {one_line(error)}; give depth "
                           f"in [1, {MAX_QOS_DEPTH}], reliability reliable or best_effort, history keep_last or "
                           "keep_all") from error
        self._input_topic = subscription.topic_name  # as resolved: remapped, in the namespace
        self._stale_timer = self._create_stale_timer(values["stale_timeout_ms"])
        self.create_timer(values["diagnostics_period_s"], unless_shut_down(self, self._publish_diagnostics))
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        model = self._pipeline.model
        gait_events = sorted({transition.event for transition in model.transitions if transition.event})
        self.get_logger().info(
            f"model {model.model_id} ({model_path}): {len(model.mode_names)} modes, gait events "
            f"{', '.join(gait_events) or 'none'} and {len(model.event_names) - len(gait_events)} other "
            f"transitions (as mode_a->mode_b) on events; input {self._input_topic}")

    # --- parameters ----------------------------------------------------------------------------------------
    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Build the pipeline the new values describe before accepting them: a bad model is refused here.

        A new model with other joints than the running one needs ``joint_names`` in the same (atomic)
        request (unless ``joint_names`` already names the new model's joints), so a swap never silently feeds
        a joint into the wrong model column. Any accepted change
        restarts the estimator (warm-up) and the forecaster.
        """
        changes = {parameter.name: parameter.value for parameter in parameters}
        self._pending = None
        if not changes.keys() & set(PIPELINE_PARAMETERS):
            return SetParametersResult(successful=True)
        values = {name: self.get_parameter(name).value for name in PIPELINE_PARAMETERS} | changes
        running = self._pipeline
        try:
            # model_path set, even to the same path (a model re-trained in place): read the file again
            model = load_model(values["model_path"]) if "model_path" in changes else running.model
            if ("joint_names" not in changes and model.joint_names != running.model.joint_names
                    and tuple(values["joint_names"]) != model.joint_names):
                raise ModelFileError(
                    f"{values['model_path']}: the model's joints {list(model.joint_names)} differ from the "
                    f"running model's {list(running.model.joint_names)}; set joint_names together with model_path")
            self._pending = build_pipeline(values, model)
        except Exception as error:  # a parameter call must never stop the node: refuse it with the reason
            if isinstance(error, OSError):
                reason = one_line(error)
            elif isinstance(error, NcdError):
                reason = str(error)
            else:
                reason = f"internal error while building the pipeline ({type(error).__name__}: {error})"
            self.get_logger().error(f"parameter change refused: {reason}")
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        names = {parameter.name for parameter in parameters}
        if "stale_timeout_ms" in names:
            self.destroy_timer(self._stale_timer)
            self._stale_timer = self._create_stale_timer(self.get_parameter("stale_timeout_ms").value)
        if self._pending is None:
            return
        self._pipeline, self._pending = self._pending, None
        self._ignored_said = False
        self._mode = UNKNOWN_MODE
        self._published_forecasts.clear()
        model = self._pipeline.model
        if list(model.mode_names) != list(self.get_parameter("mode_names").value):
            self._set_read_only("mode_names", list(model.mode_names))
        self.get_logger().info(f"now running model {model.model_id} ({self._pipeline.model_path})")

    def _set_read_only(self, name: str, value: Any) -> None:
        """Update a read-only parameter from inside the node (it follows the running model).

        rclpy refuses read-only parameters in every public setter; passing the descriptor again is how
        rclpy itself sets them at declaration, and it still publishes the parameter event.
        """
        self._set_parameters_atomically_common([Parameter(name, value=value)], {name: DESCRIPTORS[name]})

    # --- input ---------------------------------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        started = time.perf_counter_ns()
        if self._pipeline.holds_no_model_joint(msg.name):
            self._ignore(msg)
            return
        self._last_arrival = time.monotonic()
        self._stale = False
        self._received += 1
        stamp_zero = msg.header.stamp.sec == 0 and msg.header.stamp.nanosec == 0
        if stamp_zero and self._previous_stamp_zero:  # as a bag is read: two zero stamps are not both sample times
            self._time_at_receipt(msg)
        stamp = stamp_seconds(msg.header.stamp)
        pipeline = self._pipeline
        try:
            if msg.header.stamp.nanosec >= NS_PER_S:  # not a time: it would read as up to 4.3 s in the future
                raise InvalidSample("invalid_stamp", f"header.stamp.nanosec is {msg.header.stamp.nanosec}, "
                                                     f"not below {NS_PER_S}")
            positions, velocities = pipeline.select(msg)
            output = pipeline.estimator.update(stamp, positions, velocities)
            self._compute_ns.append(time.perf_counter_ns() - started)
        except InvalidSample as rejected:
            self._rejected[rejected.reason] = self._rejected.get(rejected.reason, 0) + 1
            self.get_logger().warning(f"sample at t={stamp:.6f} rejected ({rejected.reason}): {rejected}",
                                      throttle_duration_sec=1.0)
            self._publish_mode(UNKNOWN_MODE)
            self._publish_phase(self._unknown_phase)
        except Exception:  # a fault in the estimator must cost one sample, not the node: restart from scratch
            self._rejected["internal_error"] = self._rejected.get("internal_error", 0) + 1
            self.get_logger().error(f"estimator failed at t={stamp:.6f}, restarting it:\n{traceback.format_exc()}",
                                    throttle_duration_sec=1.0)
            pipeline.estimator.reset()
            pipeline.strides.restart()
            self._published_forecasts.clear()
            self._publish_mode(UNKNOWN_MODE)
            self._publish_phase(self._unknown_phase)
        else:
            # from accepted samples only: a rejected one, or another publisher's JointState, says nothing of
            # whether this stream's driver stamps
            self._previous_stamp_zero = stamp_zero
            self._publish_mode(output.mode)
            if self._window_stamps:
                self._window_stamps[1] = stamp
            else:
                self._window_stamps = [stamp, stamp]
            self._window_accepted += 1
            if output.reset:
                self._resets += 1
                pipeline.strides.restart()
                self._published_forecasts.clear()
            for event in output.events:
                if self._fits(event.name, event.time):
                    self._events_publisher.publish(TimeReference(
                        header=msg.header, time_ref=time_message(event.time), source=event_source(event.name)))
            self._events += len(output.events)
            phases, forecasts = pipeline.strides.step(stamp, output.events)
            self._publish_phase(phases)
            self._publish_forecasts(msg, forecasts)
        self._callback_ns.append(time.perf_counter_ns() - started)

    def _ignore(self, msg: JointState) -> None:
        """Another publisher's JointState: no answer (a 255 between this stream's modes would read as a lost leg
        to a controller), and it does not keep the input from going stale. Counted, and said once per model
        pipeline, in case the leg's joints are named otherwise than ``joint_names`` (a period with no other
        JointState also makes the diagnostics say so)."""
        if not self._ignored_said:
            self.get_logger().warning(f"JointState on {self._input_topic} without any of the joints "
                                      f"{', '.join(self._pipeline.input_names)} ({len(msg.name)} others): ignored, "
                                      "counted as ignored_other_joints; if they are the leg's, set joint_names")
            self._ignored_said = True
        self._ignored += 1

    def _time_at_receipt(self, msg: JointState) -> None:
        """A message without a stamp is timed when it arrives, on the node's clock, as a bag without stamps is
        timed by its log time: the receipt jitter then counts as sample-time error, so the node says so once.
        One zero stamp alone is time 0 (a recording or a simulation that starts there): the second in a row
        tells a driver that never stamps."""
        if not self._stamped_at_receipt:
            self.get_logger().warning(f"JointState on {self._input_topic} without header.stamp: timing it at "
                                      "receipt; stamp the messages at the sensor for the model's timing")
        self._stamped_at_receipt += 1
        msg.header.stamp = self.get_clock().now().to_msg()

    def _on_message_lost(self, info: QoSMessageLostInfo) -> None:
        self._dropped += info.total_count_change

    def _publish_mode(self, mode: int) -> None:
        self._mode = mode
        self._mode_message.data = mode
        self._mode_publisher.publish(self._mode_message)

    def _publish_phase(self, phases: tuple[float, ...]) -> None:
        for publisher, message, phase in zip(self._phase_publishers, self._phase_messages, phases, strict=True):
            message.data = phase
            publisher.publish(message)

    def _publish_forecasts(self, msg: JointState, forecasts: dict[str, float]) -> None:
        """Publish the forecasts that changed; an unchanged forecast is not repeated every sample."""
        for name, expected in forecasts.items():
            if self._published_forecasts.get(name) != expected and self._fits(name, expected):
                self._published_forecasts[name] = expected
                self._forecasts_publisher.publish(TimeReference(
                    header=msg.header, time_ref=time_message(expected), source=event_source(name)))

    def _fits(self, name: str, seconds: float) -> bool:
        """Whether a time can be published: not past 2**31 s, where builtin_interfaces/Time ends (2038)."""
        if fits_time_message(seconds):
            return True
        self.get_logger().warning(f"{name} at t={seconds:.3f} s not published: beyond builtin_interfaces/Time",
                                  throttle_duration_sec=1.0)
        return False

    # --- stale input and diagnostics ----------------------------------------------------------------------
    def _create_stale_timer(self, timeout_ms: int):
        """Checks four times per timeout, so staleness is reported within 1.25 timeouts."""
        return self.create_timer(timeout_ms / 4000.0,
                                 unless_shut_down(self, lambda: self._check_stale(timeout_ms / 1000.0)))

    def _check_stale(self, timeout_s: float) -> None:
        if self._stale or self._last_arrival is None or time.monotonic() - self._last_arrival < timeout_s:
            return
        self._stale = True
        self._publish_mode(UNKNOWN_MODE)
        self._publish_phase(self._unknown_phase)
        self.get_logger().warning(f"no JointState for {timeout_s * 1000:.0f} ms: mode unknown (255)")

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        started, received_before, rejected_before, ignored_before = self._window_start
        rejected = sum(self._rejected.values())
        window = self._received - received_before
        self._window_start = (now, self._received, rejected, self._ignored)
        compute_p50, compute_p99 = recent_percentiles_us(self._compute_ns, window - (rejected - rejected_before))
        callback_p50, callback_p99 = recent_percentiles_us(self._callback_ns, window)
        pipeline = self._pipeline
        model = pipeline.model
        mode_names = pipeline.mode_names
        mode_name = mode_names[self._mode] if self._mode < len(mode_names) else "unknown"
        stamp_rate = (math.nan if self._window_accepted < MIN_RATE_SAMPLES or not self._window_stamps
                      or self._window_stamps[1] <= self._window_stamps[0]
                      else (self._window_accepted - 1) / (self._window_stamps[1] - self._window_stamps[0]))
        self._window_stamps, self._window_accepted = [], 0
        mismatch = rate_mismatch(model.sample_rate_hz, stamp_rate)
        if math.isfinite(stamp_rate):  # logged once per episode too: without `ros2` the diagnostics go unread
            if mismatch and not self._rate_warned:
                self.get_logger().warning(f"JointState stamps on {self._input_topic}: {mismatch}")
            self._rate_warned = bool(mismatch)
        drift = pipeline.estimator.offset_drift
        drift_deg = {name: math.degrees(value) for name, value in zip(model.joint_names, drift, strict=True)}
        worst = max(drift_deg, key=lambda name: abs(drift_deg[name]))
        ignored = self._ignored - ignored_before
        # JointStates came, none of this stream's: another publisher's alone, or joint_names the leg does not carry
        others = (f"; {ignored} without any of the joints {', '.join(pipeline.input_names)} came in the last "
                  "period: if they are the leg's, set joint_names to its joint names" if ignored and not window
                  else "")
        if self._last_arrival is None and others:
            level, message = DiagnosticStatus.WARN, (
                f"no JointState on {self._input_topic} with the model's joints{others}")
        elif self._last_arrival is None:
            level, message = DiagnosticStatus.OK, f"waiting for the first JointState on {self._input_topic}"
        elif self._stale:
            level, message = DiagnosticStatus.WARN, (
                f"stale: no JointState within stale_timeout_ms, mode unknown{others}")
        elif rejected > rejected_before:
            level, message = DiagnosticStatus.WARN, f"{rejected - rejected_before} samples rejected"
        elif mismatch:
            level, message = DiagnosticStatus.WARN, mismatch
        elif abs(drift_deg[worst]) > OFFSET_DRIFT_WARN_DEG:
            level, message = DiagnosticStatus.WARN, (
                f"{worst} offset drifted {drift_deg[worst]:+.1f} deg since training (compensated): check the "
                "sensor's mounting, or re-train")
        else:
            level, message = DiagnosticStatus.OK, "ok"
        values = {
            "input_rate_hz": f"{window / max(now - started, 1e-9):.1f}",
            "stamp_rate_hz": f"{stamp_rate:.1f}",
            "model_rate_hz": f"{model.sample_rate_hz:.1f}",
            "received": self._received,
            "dropped": self._dropped,
            "rejected": rejected,
            "stamped_at_receipt": self._stamped_at_receipt,
            "ignored_other_joints": self._ignored,
            **{f"rejected_{reason}": count for reason, count in sorted(self._rejected.items())},
            "estimator_resets": self._resets,
            "events": self._events,
            "compute_p50_us": f"{compute_p50:.1f}",
            "compute_p99_us": f"{compute_p99:.1f}",
            "callback_p50_us": f"{callback_p50:.1f}",
            "callback_p99_us": f"{callback_p99:.1f}",
            "model_id": pipeline.model_id,
            "model_path": pipeline.model_path,
            "mode": self._mode,
            "mode_name": mode_name,
            "offset_drift_deg": " ".join(f"{name}={value:+.1f}" for name, value in drift_deg.items()),
        }
        status = DiagnosticStatus(
            level=level, name=f"{self.get_name()}: gait phase", message=message, hardware_id=pipeline.model_id,
            values=[KeyValue(key=key, value=str(value)) for key, value in values.items()])
        self._diagnostics_publisher.publish(
            DiagnosticArray(header=Header(stamp=self.get_clock().now().to_msg()), status=[status]))


# The defaults --help shows: the declared ones, and in words those the node takes from the model.
HELP_DEFAULTS = {"model_path": "", **DEFAULTS, "joint_names": DefaultText("the model's joint names"),
                 "mode_names": DefaultText("the running model's mode names")}


def _options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--executor", choices=tuple(EXECUTORS), default="events",
                        help="rclpy executor (default: events)")


def main(args: list[str] | None = None) -> None:
    options = parse_node_arguments(NODE_NAME, __doc__, DESCRIPTORS, HELP_DEFAULTS, args, _options)
    init_node_process(args)
    spin(create_node_or_exit(NODE_NAME, GaitPhaseNode), options.executor)


if __name__ == "__main__":
    main()
