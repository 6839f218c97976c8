"""A synthetic walker: hip and knee angles of both legs with foot contact derived from the leg geometry.

Recordings by others cannot ship with the project, so the demo, the tests and labs without an exoskeleton need a
generator whose contact truth is *physically consistent* with the joint angles, not a phase threshold pasted on
top of them. Pure numpy/scipy.

Model (sagittal plane, one pelvis point carrying both hips):

* Joint curves: normative hip flexion, knee flexion and ankle dorsiflexion over the gait cycle (0 = heel
  strike), each a 6th-order Fourier series (:data:`HIP_FOURIER`, :data:`KNEE_FOURIER`, :data:`ANKLE_FOURIER`).
  The coefficients are a least-squares fit to key points read off the textbook normative curves (Perry &
  Burnfield, *Gait Analysis: Normal and Pathological Function*, 2nd ed. 2010, ch. 4-6; Winter, *Biomechanics and
  Motor Control of Human Movement*, 4th ed. 2009, appendix A), never to any recording:
  hip (relative to the pelvis) +30 deg at heel strike, 0 at 40 %, -10 deg at 55 %, +35 deg at 87 %;
  knee 5 deg at heel strike, 17 deg loading flexion at 12 %, 5 deg at 40 %, 37 deg at 60 %, 60 deg peak at
  73 %, 25 deg at 87 %; ankle 0 at heel strike, -5 deg at 7 %, +10 deg at 44 %, -18 deg at 64 %, 0 from 82 %.
  (The ankle is not an output; it places the foot.)
* Phase: strides of random length (stride-time CV ``stride_cv``, about 2 % in healthy adults), a slow
  sinusoidal cadence change, joined by a monotone (PCHIP) interpolation so the phase is smooth. Excursion
  amplitudes vary from stride to stride (``amplitude_cv``), smoothly in phase. The right leg runs
  ``contralateral_phase`` cycles behind the left (0.5 = symmetric).
* Geometry: thigh = hip - ``pelvic_tilt_deg`` from vertical, shank = thigh - knee, foot = shank + ankle;
  segment lengths from Winter's anthropometry (thigh 0.245 H, shank 0.246 H, ankle height 0.039 H, foot
  0.152 H). Contact points: the heel (0.2 foot length behind the ankle) and the ball of the foot (the
  metatarsal heads, 0.5 foot length ahead of it, where the foot pivots at push-off). The pelvis rides on the
  lowest foot point of either leg (the stance leg carries it); ``swing_hip_lift_m`` lifts a leg's hip during
  its swing (hip hiking, the usual compensation of a stiff knee). A foot is in contact while its lowest point
  is within ``contact_height_m`` of the ground (heel pad and shoe compliance).
* Force: during each contact a smooth double hump ``sin(pi s) + 0.25 sin(3 pi s)`` (s = fraction of that
  contact) peaking at ``peak_force_bw`` body weights, plus white noise, as the vertical force of a force plate.
* Measurement: constant per-joint offsets (uniform in +-``offset_deg``, like marker-based angles), white
  encoder noise, quantisation to ``encoder_counts`` per revolution.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ncd_ros.data.recording import JointSeries, Recording
from ncd_ros.errors import InputDataError
from ncd_ros.vocabulary import JOINT_NAMES, SIDES

if TYPE_CHECKING:  # scipy is imported where a walk is made: the CLI's parser needs only the presets
    from scipy.interpolate import CubicSpline, PchipInterpolator

# (a0, ((a_k, b_k) for k = 1..6)): angle(deg) = a0 + sum a_k cos(2 pi k p) + b_k sin(2 pi k p), p = cycle phase.
HIP_FOURIER = (15.12, ((19.30, -4.85), (-4.32, -3.34), (0.12, 1.76), (-0.04, -0.46), (-0.35, 0.37), (0.03, -0.01)))
KNEE_FOURIER = (21.85, ((-2.83, -19.84), (-13.39, 8.06), (0.49, 3.75), (-0.94, -0.13), (-0.01, 0.29),
                        (-0.06, -0.29)))
ANKLE_FOURIER = (-0.98, ((-0.32, 6.04), (1.22, -7.22), (-2.61, 1.07), (1.71, -0.50), (0.35, -0.49), (0.01, 0.21)))

GRAVITY = 9.81
SWING = (0.55, 1.0)  # cycle fractions
FORCE_THIRD_HARMONIC = 0.25  # valley between the humps at ~0.75 of the peak, as in normal walking


def fourier_curve(coefficients: tuple, phase: np.ndarray) -> np.ndarray:
    """A normative curve (deg) at ``phase`` (cycles; periodic, so any real value)."""
    a0, harmonics = coefficients
    phase = np.asarray(phase, dtype=np.float64)
    angle = np.full(phase.shape, a0)
    for k, (a, b) in enumerate(harmonics, start=1):
        angle += a * np.cos(2 * np.pi * k * phase) + b * np.sin(2 * np.pi * k * phase)
    return angle


_KNEE_EXTENSION_DEG = float(fourier_curve(KNEE_FOURIER, np.linspace(0.0, 1.0, 1000)).min())


@dataclass(frozen=True)
class WalkerParams:
    """Everything the walker does; ``(left, right)`` pairs allow asymmetry. Lengths in m, angles in deg."""

    stride_s: float = 1.1
    stride_cv: float = 0.02
    cadence_change: float = 0.04  # relative amplitude of the slow cadence change
    cadence_period_s: float = 40.0
    amplitude_cv: float = 0.03
    contralateral_phase: float = 0.5
    hip_scale: tuple[float, float] = (1.0, 1.0)  # excursion about the mean
    knee_scale: tuple[float, float] = (1.0, 1.0)  # flexion beyond full extension
    swing_hip_lift_m: tuple[float, float] = (0.0, 0.0)
    height_m: float = 1.75
    mass_kg: float = 70.0
    pelvic_tilt_deg: float = 10.0
    contact_height_m: float = 0.01
    peak_force_bw: float = 1.1
    force_noise_n: float = 5.0
    offset_deg: float = 3.0
    encoder_noise_deg: float = 0.05
    encoder_counts: int = 4096


WALKER_PRESETS: dict[str, WalkerParams] = {
    "normal": WalkerParams(),
    # Slow walking: longer strides, smaller excursions (Perry & Burnfield ch. 4, speed effects).
    "slow": WalkerParams(stride_s=1.45, hip_scale=(0.9, 0.9), knee_scale=(0.9, 0.9)),
    # Mild asymmetry: unequal step times and a smaller right excursion.
    "asymmetric": WalkerParams(contralateral_phase=0.46, hip_scale=(1.0, 0.85), knee_scale=(1.0, 0.85)),
    # Stiff right knee (peak swing flexion ~35 deg) with hip hiking to clear the foot, slower cadence.
    "impaired": WalkerParams(stride_s=1.35, stride_cv=0.035, knee_scale=(1.0, 0.55), swing_hip_lift_m=(0.0, 0.05)),
}


@dataclass(frozen=True, eq=False)
class SyntheticWalk:
    """The generated recording plus the geometry behind its truth (for checks and plots).

    ``force[side] = (stamps, vertical_force_N)``; ``contact[side]`` the geometric contact; ``heel_height`` and
    ``ball_height`` (m above ground) per side; ``true_angles`` the joint angles (rad) before offsets and noise.
    """

    joints: JointSeries
    force: dict[str, tuple[np.ndarray, np.ndarray]]
    contact: dict[str, np.ndarray]
    heel_height: dict[str, np.ndarray]
    ball_height: dict[str, np.ndarray]
    true_angles: np.ndarray
    params: WalkerParams


def walker_params(preset: str, **overrides: Any) -> WalkerParams:
    """The parameters of a named preset, with ``overrides`` of single fields."""
    if preset not in WALKER_PRESETS:
        raise InputDataError(f"unknown walker preset {preset!r}; choose one of {', '.join(WALKER_PRESETS)}")
    return replace(WALKER_PRESETS[preset], **overrides)


def _stride_phase(times: np.ndarray, params: WalkerParams, rng: np.random.Generator) -> PchipInterpolator:
    """Left-leg gait phase (cycles, integer = left heel strike) as a function of time, over [times[0], times[-1]],
    with stride-time jitter and slow cadence change."""
    from scipy.interpolate import PchipInterpolator

    cadence_phase = rng.uniform(0.0, 2 * np.pi)
    boundaries = [times[0] - rng.uniform(1.0, 2.0) * params.stride_s]
    while boundaries[-1] <= times[-1] + params.stride_s:
        slow = 1.0 + params.cadence_change * np.sin(2 * np.pi * boundaries[-1] / params.cadence_period_s
                                                    + cadence_phase)
        jitter = max(1.0 + params.stride_cv * rng.standard_normal(), 0.5)
        boundaries.append(boundaries[-1] + params.stride_s * slow * jitter)
    return PchipInterpolator(boundaries, np.arange(len(boundaries), dtype=np.float64))


def _leg_angles(phase: np.ndarray, side: int, params: WalkerParams, jitter: CubicSpline
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hip, knee, ankle (deg) of one leg at its own phase, scaled and jittered per stride."""
    factors = jitter(phase)  # (samples, 2): hip and knee amplitude factors of this leg's current stride
    hip_mean = HIP_FOURIER[0]
    hip = hip_mean + params.hip_scale[side] * factors[:, 0] * (fourier_curve(HIP_FOURIER, phase) - hip_mean)
    knee = _KNEE_EXTENSION_DEG + params.knee_scale[side] * factors[:, 1] * (
        fourier_curve(KNEE_FOURIER, phase) - _KNEE_EXTENSION_DEG)
    return hip, knee, fourier_curve(ANKLE_FOURIER, phase)


def _foot_points(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, params: WalkerParams
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Heights (m) of the heel and the ball of the foot relative to the hip joint."""
    height = params.height_m
    thigh_len, shank_len = 0.245 * height, 0.246 * height
    ankle_height, foot_len = 0.039 * height, 0.152 * height
    heel_back, ball_ahead = 0.2 * foot_len, 0.5 * foot_len
    thigh = np.radians(hip - params.pelvic_tilt_deg)  # from vertical, forward positive
    shank = thigh - np.radians(knee)
    foot = shank + np.radians(ankle)  # toes up positive
    ankle_z = -thigh_len * np.cos(thigh) - shank_len * np.cos(shank)
    heel = ankle_z - heel_back * np.sin(foot) - ankle_height * np.cos(foot)
    ball = ankle_z + ball_ahead * np.sin(foot) - ankle_height * np.cos(foot)
    return heel, ball


def _bump(phase: np.ndarray, begin: float, end: float) -> np.ndarray:
    """A raised cosine over [begin, end) of the cycle peaking at 1, 0 elsewhere."""
    within = np.mod(phase, 1.0)
    bump = 0.5 * (1.0 - np.cos(2 * np.pi * (within - begin) / (end - begin)))
    return np.where((within >= begin) & (within < end), bump, 0.0)


def _force_shape(times_at, contact: np.ndarray, lo: int, hi: int, first: int, total: int,
                 params: WalkerParams) -> np.ndarray:
    """Vertical force (N) without noise at global samples [lo, hi): a double hump over each contact run, zero in
    swing. ``contact`` covers global samples [first, first + len(contact)), enough around [lo, hi) to hold every
    run that reaches into it; ``times_at(k)`` is the time of global sample k."""
    force = np.zeros(hi - lo)
    change = np.flatnonzero(np.diff(contact.astype(np.int8))) + 1
    starts = np.r_[0, change] + first
    ends = np.r_[change, contact.size] + first
    shape_max = np.max(np.sin(np.pi * (grid := np.linspace(0, 1, 501)))
                       + FORCE_THIRD_HARMONIC * np.sin(3 * np.pi * grid))
    scale = params.peak_force_bw * params.mass_kg * GRAVITY / shape_max
    step = times_at(1) - times_at(0)
    for start, end in zip(starts.tolist(), ends.tolist(), strict=True):
        if not contact[start - first] or end <= lo or start >= hi:
            continue
        if (start == first and first > 0) or (end == first + contact.size and end < total):
            raise AssertionError("a contact run longer than the synthesis overlap")  # cannot happen for walking
        # Contact runs from half a sample before the first contact sample to half a sample after the last.
        inside = times_at(np.arange(max(start, lo), min(end, hi)))
        s = (inside - times_at(start) + 0.5 * step) / (times_at(end - 1) - times_at(start) + step)
        force[max(start, lo) - lo: min(end, hi) - lo] = scale * (np.sin(np.pi * s)
                                                               + FORCE_THIRD_HARMONIC * np.sin(3 * np.pi * s))
    return force


MAX_SAMPLES = 10**8  # about 55 h at 500 Hz
CHUNK_SAMPLES = 100_000  # synthesised at a time: memory does not grow with the duration


def iter_synthetic_walk(seconds: float = 60.0, rate_hz: float = 100.0, seed: int = 0,
                        params: WalkerParams | None = None,
                        chunk_samples: int = CHUNK_SAMPLES) -> Iterator[SyntheticWalk]:
    """:func:`synthesize_walk` in consecutive chunks of ``chunk_samples``: concatenated, exactly the same walk.

    Every random draw of the whole walk is made in the same order as in one piece (each noise stream from its own
    copy of the generator, advanced to where that stream starts), and every other quantity is computed per sample,
    with the contact runs found on an overlap of two strides around each chunk.
    """
    if not (seconds > 0 and rate_hz > 0 and seconds * rate_hz <= MAX_SAMPLES):
        raise InputDataError(f"synthetic walk needs positive duration and rate and at most {MAX_SAMPLES} samples "
                             f"(got {seconds} s at {rate_hz} Hz)")
    if seed < 0:
        raise InputDataError(f"synthetic walk needs a seed >= 0 (got {seed})")
    from scipy.interpolate import CubicSpline

    params = params or WALKER_PRESETS["normal"]
    rng = np.random.default_rng(seed)
    # Simulate a margin on both sides so that contacts cut by the recording's ends still get a full force hump.
    margin = int(np.ceil(2 * params.stride_s * rate_hz))
    samples = round(seconds * rate_hz)
    total = samples + 2 * margin

    def times_at(index):
        return (np.asarray(index) - margin) / rate_hz

    phase_of = _stride_phase(times_at(np.array([0, total - 1])), params, rng)
    strides = int(np.ceil(phase_of(times_at(total - 1)))) + 2
    factors = 1.0 + params.amplitude_cv * rng.standard_normal((strides + 1, len(SIDES), 2))
    jitters = [CubicSpline(np.arange(-1, strides), factors[:, side], axis=0) for side in range(len(SIDES))]
    # The draws after these, in the one-piece order: force noise of each side over all samples (margins
    # included), then the joint offsets, then the encoder noise of the kept samples.
    noise_rngs = []
    for _ in SIDES:
        noise_rngs.append(_copy(rng))
        _advance(rng, total)
    offsets = np.radians(rng.uniform(-params.offset_deg, params.offset_deg, len(JOINT_NAMES)))
    encoder_rng = rng
    for noise_rng in noise_rngs:
        _advance(noise_rng, margin)
    overlap = margin
    count = 2 * np.pi / params.encoder_counts
    origin = times_at(margin)
    for lo in range(margin, margin + samples, chunk_samples):
        hi = min(lo + chunk_samples, margin + samples)
        first, last = max(0, lo - overlap), min(total, hi + overlap)
        times = times_at(np.arange(first, last))
        left_phase = phase_of(times)
        angles, lowest, heels, balls = [], [], [], []
        for side in range(len(SIDES)):
            phase = left_phase - side * params.contralateral_phase
            hip, knee, ankle = _leg_angles(phase, side, params, jitters[side])
            heel, ball = _foot_points(hip, knee, ankle, params)
            lift = params.swing_hip_lift_m[side] * _bump(phase, *SWING)
            heels.append(heel + lift)
            balls.append(ball + lift)
            lowest.append(np.minimum(heel, ball) + lift)
            angles.extend([hip, knee])
        pelvis = -np.minimum(*lowest)  # the stance leg carries the pelvis
        keep = slice(lo - first, hi - first)
        stamps = times[keep] - origin
        true_angles = np.radians(np.column_stack(angles))[keep]  # JOINT_NAMES order
        contact, force, heel_height, ball_height = {}, {}, {}, {}
        for side, name in enumerate(SIDES):
            in_contact = lowest[side] + pelvis < params.contact_height_m
            contact[name] = in_contact[keep]
            shape = _force_shape(times_at, in_contact, lo, hi, first, total, params)
            force[name] = (stamps, shape + params.force_noise_n * noise_rngs[side].standard_normal(hi - lo))
            heel_height[name] = (heels[side] + pelvis)[keep]
            ball_height[name] = (balls[side] + pelvis)[keep]
        noise = np.radians(params.encoder_noise_deg) * encoder_rng.standard_normal(true_angles.shape)
        measured = np.round((true_angles + offsets + noise) / count) * count
        yield SyntheticWalk(JointSeries(stamps, JOINT_NAMES, measured), force, contact, heel_height, ball_height,
                            true_angles, params)


def _copy(rng: np.random.Generator) -> np.random.Generator:
    bit_generator = type(rng.bit_generator)()
    bit_generator.state = rng.bit_generator.state
    return np.random.Generator(bit_generator)


def _advance(rng: np.random.Generator, normals: int) -> None:
    """Draw and drop ``normals`` standard normals, in blocks."""
    for start in range(0, normals, CHUNK_SAMPLES):
        rng.standard_normal(min(CHUNK_SAMPLES, normals - start))


def synthesize_walk(seconds: float = 60.0, rate_hz: float = 100.0, seed: int = 0,
                    params: WalkerParams | None = None) -> SyntheticWalk:
    """Generate ``seconds`` of walking sampled at ``rate_hz``; the same seed gives the same walk."""
    chunks = list(iter_synthetic_walk(seconds, rate_hz, seed, params))
    if len(chunks) == 1:
        return chunks[0]

    def joined(pick) -> np.ndarray:
        return np.concatenate([pick(chunk) for chunk in chunks])

    joints = JointSeries(joined(lambda c: c.joints.stamps), JOINT_NAMES, joined(lambda c: c.joints.positions))
    per_side = {field: {side: joined(lambda c, f=field, s=side: getattr(c, f)[s]) for side in SIDES}
                for field in ("contact", "heel_height", "ball_height")}
    force = {side: (joints.stamps, joined(lambda c, s=side: c.force[s][1])) for side in SIDES}
    return SyntheticWalk(joints, force, per_side["contact"], per_side["heel_height"], per_side["ball_height"],
                         joined(lambda c: c.true_angles), chunks[0].params)


def gait_statistics(recording: Recording) -> dict[str, dict[str, float]]:
    """Per side: stride time, stance fraction, hip and knee ranges, and event timing relative to joint extrema.

    The realism check of the generator, computed the same way on real and synthetic recordings. Timing is in
    % of the stride: ``hs_after_hip_max`` = heel strike minus the preceding hip-flexion maximum;
    ``to_after_knee_onset`` = toe-off minus the onset of swing knee flexion (the knee minimum of late stance,
    between 20 % of the stride and the swing peak). Ranges are the 1-99 percentile spans (deg); knee
    angles at the events are above that 1st percentile, so constant offsets drop out.
    """
    if recording.truth is None:
        raise InputDataError(f"{recording.source}: no contact truth, so no gait events to compare")
    joints = recording.joints
    stamps = joints.stamps
    result = {}
    for side in SIDES:
        hip = np.degrees(joints.positions[:, joints.joint_names.index(f"{side}_hip")])
        knee = np.degrees(joints.positions[:, joints.joint_names.index(f"{side}_knee")])
        strikes = recording.truth.events[f"{side}_heel_strike"]
        toe_offs = recording.truth.events[f"{side}_toe_off"]
        strides, stances, hip_lead, knee_lag, knee_at_strike, knee_at_toe_off = [], [], [], [], [], []
        for begin, end in itertools.pairwise(strikes):
            period = end - begin
            toe_off = toe_offs[(toe_offs > begin) & (toe_offs < end)]
            if toe_off.size != 1:
                continue  # not one clean stance and swing: leave this stride out
            inside = (stamps >= begin) & (stamps < end)
            index = np.flatnonzero(inside)
            peak = index[np.argmax(knee[index])]
            late = index[(stamps[index] >= begin + 0.2 * period) & (index <= peak)]
            onset = late[np.argmin(knee[late])] if late.size else peak
            strides.append(period)
            stances.append((toe_off[0] - begin) / period)
            hip_lead.append((end - stamps[index[np.argmax(hip[index])]]) / period)
            knee_lag.append((toe_off[0] - stamps[onset]) / period)
            knee_at_strike.append(knee[index[0]])
            knee_at_toe_off.append(np.interp(toe_off[0], stamps, knee))
        if not strides:
            raise InputDataError(f"{recording.source}: no complete {side} stride with one toe-off")
        result[side] = {
            "strides": len(strides),
            "stride_s": float(np.mean(strides)),
            "stride_cv_pct": float(100 * np.std(strides) / np.mean(strides)),
            "stance_pct": float(100 * np.mean(stances)),
            "hip_range_deg": float(np.ptp(np.percentile(hip, [1, 99]))),
            "knee_range_deg": float(np.ptp(np.percentile(knee, [1, 99]))),
            "knee_at_strike_deg": float(np.mean(knee_at_strike) - np.percentile(knee, 1)),
            "knee_at_toe_off_deg": float(np.mean(knee_at_toe_off) - np.percentile(knee, 1)),
            "hs_after_hip_max_pct": float(100 * np.mean(hip_lead)),
            "to_after_knee_onset_pct": float(100 * np.mean(knee_lag)),
        }
    return result

