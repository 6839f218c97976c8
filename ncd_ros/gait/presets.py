"""Decomposition presets of ``ncd train --preset`` (a light module: the CLI lists them without loading the ML stack).

Like the paper's decompositions: per-leg stance/swing (2 modes a leg, ``scopes=("legs",)``), or 4 / 6 modes of
the whole gait (one channel over all joints). ``auto`` lets the truth-guided search choose among both scopes and
any mode count; a preset's ``n_modes`` makes the search prefer candidates with that many modes per channel.

Each preset also sets the search space it needs: fewer modes means longer modes, so its windows (s) and its
minimum cluster sizes (as fractions of the window count) are larger. Explicit ``windows_s`` /
``cluster_fractions`` / ``bases`` given to ``GaitNCD`` (or in the YAML config) override the preset's.
"""

BASES = ("constant+linear", "constant+linear+quadratic:squares")

PRESETS: dict[str, dict] = {
    "auto": {"scopes": ("legs", "joint"), "n_modes": None, "bases": BASES,
             "windows_s": (0.05, 0.08, 0.12), "cluster_fractions": (0.01, 0.02, 0.04)},
    "2-mode": {"scopes": ("legs",), "n_modes": 2, "bases": BASES,
               "windows_s": (0.12, 0.2, 0.3), "cluster_fractions": (0.02, 0.05, 0.1)},
    "4-mode": {"scopes": ("joint",), "n_modes": 4, "bases": BASES,
               "windows_s": (0.08, 0.12, 0.2), "cluster_fractions": (0.02, 0.04, 0.08)},
    "6-mode": {"scopes": ("joint",), "n_modes": 6, "bases": BASES,
               "windows_s": (0.08, 0.12, 0.2), "cluster_fractions": (0.02, 0.04, 0.08)},
}
