"""Numbers for people: the text outputs of the CLI (the ``--json`` outputs keep the exact values)."""

from __future__ import annotations

import math


def number(value: object, unit: str = "", *, digits: int = 6) -> str:
    """``value`` to ``digits`` significant digits (100.00000000000213 -> 100), no ``-0``, booleans as yes/no,
    None and NaN as ``-``; ``unit`` follows after a space."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int | float):
        if isinstance(value, int):
            text = str(value)
        elif abs(value) >= 10**digits:
            text = f"{value:.0f}"
        else:
            text = f"{value:.{digits}g}"
        text = text.removeprefix("-") if float(text) == 0 else text
    else:
        text = str(value)
    return f"{text} {unit}" if unit else text


def fixed(value: float | None, decimals: int = 1) -> str:
    """``value`` with ``decimals`` decimals, ``-`` for None; never ``-0.0`` (a small negative rounds to 0.0)."""
    if value is None:
        return "-"
    return f"{round(value, decimals) + 0.0:.{decimals}f}"


def printable(text: str) -> str:
    """``text`` with every control character escaped (``\\x1b``, ``\\n``): a crafted model file's training record
    must not move the cursor, recolour or rewrite the user's terminal."""
    return "".join(char if char.isprintable() else repr(char)[1:-1] for char in text)
