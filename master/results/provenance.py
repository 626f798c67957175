"""Where a record comes from: the machine a measured figure was taken on (benchmarks, campaign
records) and paths as records show them."""

from __future__ import annotations

import os
import platform
import subprocess
import time
from pathlib import Path

from master import REPO_ROOT


def shown_path(path: str | Path) -> str:
    """A path as records show it: relative to the working directory when it lies below it (a
    run's summary then names ``fmus/taff.fmu``, not the machine's directories), else absolute;
    no path ("", a scenario made in code) stays ""."""
    if not str(path):
        return ""
    path = Path(path).resolve()
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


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



class CpuProbe:
    """CPU used by the machine and by this process tree over a part of the benchmark (psutil).

    ``other_cores``: the average number of cores that other processes kept busy meanwhile
    (machine busy time minus this process tree's, over the wall time): 0 on an idle machine.
    """

    def __init__(self) -> None:
        import psutil

        self._psutil = psutil
        self.t0 = time.perf_counter()
        self.busy0, self.own0 = self._busy(), self._own()

    def _busy(self) -> float:
        c = self._psutil.cpu_times()
        return c.user + c.nice + c.system + getattr(c, "irq", 0.0) + getattr(c, "softirq", 0.0)

    def _own(self) -> float:
        me = self._psutil.Process()
        t = me.cpu_times()
        total = t.user + t.system + t.children_user + t.children_system
        for child in me.children(recursive=True):
            try:
                ct = child.cpu_times()
                total += ct.user + ct.system
            except self._psutil.Error:
                pass
        return total

    def stop(self) -> dict:
        wall = time.perf_counter() - self.t0
        busy, own = self._busy() - self.busy0, self._own() - self.own0
        return {"wall_s": wall, "own_cores": own / wall, "other_cores": max(0.0, busy - own) / wall}


__all__ = ["REPO_ROOT", "CpuProbe", "commit", "shown_path", "cpu_name", "git", "load_averages"]
