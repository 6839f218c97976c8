"""Decomposition presets of ``ncd train --preset`` (a light module: the CLI lists them without loading the ML stack).

Like the paper's decompositions: per-leg stance/swing (2 modes a leg, ``scopes=("legs",)``), or 4 / 6 modes of
the whole gait (one channel over all joints). ``auto`` lets the truth-guided search choose among both scopes and
any mode count; a preset's ``n_modes`` makes the search prefer candidates with that many modes per channel.
"""

PRESETS: dict[str, dict] = {
    "auto": {"scopes": ("legs", "joint"), "n_modes": None},
    "2-mode": {"scopes": ("legs",), "n_modes": 2},
    "4-mode": {"scopes": ("joint",), "n_modes": 4},
    "6-mode": {"scopes": ("joint",), "n_modes": 6},
}
