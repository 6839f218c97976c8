"""Figures like the paper's: the mass trajectory coloured by learned mode, and the control history."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ncd_ros.data.atomic import atomic_output
from ncd_ros.slip.control import ClosedLoopRun


def plot_run(run: ClosedLoopRun, path: str | Path) -> Path:
    """Three panels: height against forward position coloured by learned mode, speed, and both controls."""
    path = Path(path)
    figure, (trajectory, speed, control) = plt.subplots(3, 1, figsize=(10, 9), constrained_layout=True)
    for mode in np.unique(run.learned_modes):
        chosen = run.learned_modes == mode
        trajectory.scatter(run.states[chosen, 0], run.states[chosen, 2], s=2, label=f"learned mode {mode}")
    trajectory.set(xlabel="x_m (m)", ylabel="z_m (m)", title="mass trajectory, coloured by the learned indicator")
    trajectory.legend(loc="upper right", markerscale=5)
    speed.plot(run.times, run.states[:, 1], lw=0.8, label="xdot_m")
    speed.axhline(run.target_speed, color="k", ls="--", lw=0.8, label="target")
    speed.set(xlabel="t (s)", ylabel="m/s")
    speed.legend(loc="upper right")
    control.plot(run.times, run.controls[:, 0], lw=0.8, label="u_s thrust (N)")
    control.plot(run.times, run.controls[:, 1], lw=0.8, label="u_t toe speed (m/s)")
    control.set(xlabel="t (s)", ylabel="control")
    control.legend(loc="upper right")
    try:
        with atomic_output(path) as temporary:
            figure.savefig(temporary, dpi=110, format="png")
    finally:
        plt.close(figure)
    return path
