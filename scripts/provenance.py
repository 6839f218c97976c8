"""What a printed table is stamped with: the repository's commit (shared by the scripts that print tables)."""

from __future__ import annotations

import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def short_commit() -> str:
    """The repository's commit (``unknown`` outside a git checkout), wherever the script is run from."""
    return subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True).stdout.strip() or "unknown"
