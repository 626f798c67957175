"""The testbed: the closed loop of the three units, their runs, records, reports and campaigns."""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
"""The directory that holds ``master/`` (the repository's root in a checkout)."""
