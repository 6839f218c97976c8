"""Units and rates that cannot be right: joint angles beyond a full turn (degrees), sample times that are not
seconds (milliseconds, microseconds), data at another rate than the model was trained at.

Such data gives plausible output and exit 0 (a radian model on degree data misses every event; time in
milliseconds makes "the joints barely move"), so it is refused, or for the rate warned about, with the fix.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numpy as np

from ncd_ros.data.recording import ContactTruth, JointSeries, RecordingChunks
from ncd_ros.errors import InputDataError

MAX_RADIANS = 2 * math.pi  # no hip or knee angle reaches a full turn: larger values are degrees
SECONDS_RATE_RANGE_HZ = (1.0, 100_000.0)  # joint encoders sample at tens of Hz to tens of kHz
RATE_TOLERANCE = 1.25  # data within this factor of the model's rate is the same rate (jitter, resampling)


def sample_rate_hz(stamps: np.ndarray) -> float:
    """The median sample rate of ``stamps`` (s); NaN for fewer than two samples."""
    return 1.0 / float(np.median(np.diff(stamps))) if len(stamps) > 1 else math.nan


def unit_problems(joints: JointSeries) -> list[str]:
    """What in ``joints`` cannot be radians and seconds, each with the fix."""
    problems = []
    low, high = SECONDS_RATE_RANGE_HZ
    rate = sample_rate_hz(joints.stamps)
    if rate < low:
        step = 1.0 / rate
        problems.append(f"samples are {step:g} time units apart ({rate:.3g} Hz if seconds): the time is not in "
                        f"seconds (milliseconds would be {1000 / step:.0f} Hz); convert it to seconds")
    elif rate > high:
        problems.append(f"samples are {1 / rate:.3g} s apart ({rate:.3g} Hz): the time is not in seconds; "
                        "convert it to seconds")
    peak = np.nanmax(np.abs(joints.positions), axis=0) if len(joints) else np.zeros(len(joints.joint_names))
    beyond = [f"{name} reaches {value:.0f}" for name, value in zip(joints.joint_names, peak, strict=True)
              if value > MAX_RADIANS]
    if beyond:
        problems.append(f"joint angles beyond a full turn ({', '.join(beyond)}): they look like degrees; "
                        "convert them to radians (multiply by pi/180)")
    return problems


def check_units(joints: JointSeries, source: str) -> None:
    """InputDataError naming ``source`` and every unit problem of its joints, with the fix."""
    problems = unit_problems(joints)
    if problems:
        raise InputDataError(f"{source}: {'; '.join(problems)}")


def rate_mismatch(model_rate_hz: float, data_rate_hz: float) -> str | None:
    """The warning for data at another rate than the model's (its velocity window is a number of samples
    at the training rate), or None when the rates agree."""
    if not (math.isfinite(data_rate_hz) and data_rate_hz > 0):
        return None
    ratio = data_rate_hz / model_rate_hz
    if 1 / RATE_TOLERANCE <= ratio <= RATE_TOLERANCE:
        return None
    return (f"the data is at {data_rate_hz:.0f} Hz but the model was trained at {model_rate_hz:.0f} Hz (its "
            "velocity estimate counts samples of that rate): re-train the model on data at this rate, or "
            f"resample the data to {model_rate_hz:.0f} Hz")


class UnitCheckedChunks:
    """A recording read in chunks (:class:`~ncd_ros.data.recording.RecordingChunks`) whose every chunk is refused as
    :func:`check_units` refuses a whole recording; ``on_rate`` gets the sample rate of the first chunk of two
    samples or more as soon as it is read (a long bag is warned about before it has been evaluated)."""

    def __init__(self, chunks: RecordingChunks, on_rate: Callable[[float], None] | None = None) -> None:
        self.chunks = chunks
        self.source = chunks.source
        self.on_rate = on_rate

    @property
    def truth(self) -> ContactTruth | None:
        return self.chunks.truth

    def __iter__(self) -> Iterator[JointSeries]:
        rate_said = self.on_rate is None
        for chunk in self.chunks:
            check_units(chunk, self.source)
            if not rate_said and len(chunk) > 1:
                assert self.on_rate is not None
                self.on_rate(sample_rate_hz(chunk.stamps))
                rate_said = True
            yield chunk
