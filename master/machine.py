"""What machine a measured figure comes from (benchmarks, campaign records)."""

from __future__ import annotations

import os
import platform
from pathlib import Path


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


__all__ = ["cpu_name", "load_averages"]
