"""What machine a measured figure comes from (benchmarks, campaign records)."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


def cpu_name() -> str:
    """The CPU's model name (Linux: /proc/cpuinfo), else what the platform says, else "unknown"."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def load_averages() -> str:
    """The 1 / 5 / 15 min load averages, e.g. "0.60 / 1.88 / 2.56"."""
    return " / ".join(f"{x:.2f}" for x in os.getloadavg())


def git(*args: str, repo: Path = REPO_ROOT) -> str:
    """The output of ``git -C repo ARGS`` without its trailing newline ("" when git or the
    repository is missing)."""
    try:
        return subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, check=True).stdout.rstrip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def commit(repo: Path = REPO_ROOT) -> str:
    """The short hash of the checked-out commit ("unknown" outside a git checkout)."""
    return git("rev-parse", "--short", "HEAD", repo=repo) or "unknown"


__all__ = ["REPO_ROOT", "commit", "cpu_name", "git", "load_averages"]
