"""Does a change leave the figures alone?  The time series of a commit against the working tree's.

    python validation/same_timeseries.py BASE [--days 1] [SCENARIO ...]

For each scenario (default: every one in scenarios/ and scenarios/faults/), runs
``taff run SCENARIO --days D`` twice: in a scratch checkout of the git revision BASE (``git
archive``, its own FMUs built there) and in this working tree, and compares the two
``timeseries.csv`` byte for byte.  Prints one line per scenario with both SHA-256 and exits 1
when any pair differs.  A refactor must pass it against its merge base with main:

    python validation/same_timeseries.py "$(git merge-base HEAD main)"
"""

from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _scenarios(root: Path) -> list[str]:
    return [p.relative_to(root).as_posix() for p in (*sorted((root / "scenarios").glob("*.toml")),
                                                     *sorted((root / "scenarios" / "faults").glob("*.toml")))]


def _run(checkout: Path, scenario: str, days: float, out: Path) -> str:
    """SHA-256 of the time series of ``taff run`` in ``checkout`` (its own packages: cwd first on sys.path)."""
    cmd = [sys.executable, "-m", "master.cli", "run", scenario, "--days", repr(days), "--out", str(out), "--quiet"]
    proc = subprocess.run(cmd, cwd=checkout, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{checkout}: {' '.join(cmd[2:])} failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    return hashlib.sha256((out / "timeseries.csv").read_bytes()).hexdigest()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("base", help="git revision to compare with (e.g. the merge base with main)")
    parser.add_argument("scenarios", nargs="*", help="scenario files relative to the repository root (default: all)")
    parser.add_argument("--days", type=float, default=1.0, help="simulated days of each run (default 1)")
    args = parser.parse_args(argv)
    base_rev = subprocess.run(["git", "rev-parse", args.base], cwd=REPO, capture_output=True, text=True, check=True).stdout.strip()
    head_rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True, check=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO, capture_output=True, text=True).stdout.strip()
    print(f"base {base_rev[:12]} against the working tree at {head_rev[:12]}{' (with uncommitted changes)' if dirty else ''}, {args.days:g} day(s)")
    differ = 0
    with tempfile.TemporaryDirectory(prefix="same-timeseries-") as tmp:
        tmp = Path(tmp)
        base = tmp / "base"
        base.mkdir()
        archive = subprocess.run(["git", "archive", base_rev], cwd=REPO, capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(base)], input=archive, check=True)
        for scenario in args.scenarios or _scenarios(REPO):
            name = Path(scenario).stem
            a = _run(base, scenario, args.days, tmp / "runs" / "base" / name)
            b = _run(REPO, scenario, args.days, tmp / "runs" / "head" / name)
            same = a == b
            differ += not same
            print(f"{'same   ' if same else 'DIFFER '} {scenario}: {a[:16]} {b[:16]}", flush=True)
    print(f"{differ} of {len(args.scenarios or _scenarios(REPO))} time series differ")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
