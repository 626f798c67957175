"""Does a change leave the figures alone?  The runs of a commit against the working tree's.

    python validation/same_timeseries.py BASE [--days 1] [SCENARIO ...]      # a refactor: the same bytes
    python validation/same_timeseries.py BASE --equivalence                  # any other change: the same results

Refactor mode (the default):
For each scenario (default: every one in scenarios/ and scenarios/faults/), runs
``taff run SCENARIO --days D`` twice: in a scratch checkout of the git revision BASE (``git
archive``, its own FMUs built there) and in this working tree, and compares the two
time series value for value, bit for bit (every column's float64 bytes; a revision that wrote
``timeseries.csv`` compares too).  Prints one line per scenario with both digests and exits 1
when any pair differs.  A refactor must pass it against its merge base with main:

    python validation/same_timeseries.py "$(git merge-base HEAD main)"

Equivalence mode (``--equivalence``): the numerical-equivalence rule of validation/equivalence.py,
for a change that may move last bits.  (a) Open loop: BASE runs ``tandemx_n3`` for
``--replay-days`` (default 1); this tree's taff.fmu replays that run's recorded inputs
(validation/replay_taff.py) and its estimates, commands and discrete outputs are compared with the
run's.  (b) Closed loop: both run ``tandemx_n3`` and ``tandemx_n15`` for ``--closed-days``
(default 10) and their maneuver epochs and summary figures are compared.  The first line says
which mode was applied; exit 1 when a check fails.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from master.results.timeseries import read_time_series, series_digest, series_path  # noqa: E402


def _scenarios(root: Path) -> list[str]:
    return [p.relative_to(root).as_posix() for p in (*sorted((root / "scenarios").glob("*.toml")),
                                                     *sorted((root / "scenarios" / "faults").glob("*.toml")))]


def _run(checkout: Path, scenario: str, days: float, out: Path) -> str:
    """Digest of the time series of ``taff run`` in ``checkout`` (its own packages: cwd first on sys.path):
    :func:`master.results.timeseries.series_digest`, of the record or of a revision's CSV alike."""
    cmd = [sys.executable, "-m", "master.cli", "run", scenario, "--days", repr(days), "--out", str(out), "--quiet"]
    proc = subprocess.run(cmd, cwd=checkout, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{checkout}: {' '.join(cmd[2:])} failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    return series_digest(read_time_series(out))


def _checkout(base_rev: str, where: Path) -> Path:
    """A scratch copy of revision ``base_rev`` (git archive) in ``where``."""
    where.mkdir(parents=True)
    archive = subprocess.run(["git", "archive", base_rev], cwd=REPO, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(where)], input=archive, check=True)
    return where


def equivalence(base_rev: str, tmp: Path, *, replay_days: float, closed_days: float) -> int:
    """The numerical-equivalence rule (validation/equivalence.py) of this tree against ``base_rev``."""
    sys.path.insert(0, str(REPO / "validation"))
    from compare_timeseries import compare
    from equivalence import epoch_differences, maneuver_epochs, read_summary, replay_differences, summary_differences

    base = _checkout(base_rev, tmp / "base")
    failed = 0
    run = tmp / "runs" / "base" / "replayed"
    _run(base, "tandemx_n3", replay_days, run)
    replayed = tmp / "replay.csv"
    proc = subprocess.run([sys.executable, str(REPO / "validation" / "replay_taff.py"), str(run), "--out", str(replayed)],
                          cwd=REPO, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"replay failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    problems = replay_differences(compare(series_path(run), replayed, common=True))
    failed += bool(problems)
    print(f"{'FAILS ' if problems else 'passes'} (a) open loop: this tree's taff.fmu on the inputs of base's tandemx_n3, "
          f"{replay_days:g} day(s)", flush=True)
    for line in problems:
        print(f"    {line}")
    for scenario in ("tandemx_n3", "tandemx_n15"):
        a, b = tmp / "runs" / "base" / scenario, tmp / "runs" / "head" / scenario
        _run(base, scenario, closed_days, a)
        _run(REPO, scenario, closed_days, b)
        problems = epoch_differences(maneuver_epochs(read_time_series(a)), maneuver_epochs(read_time_series(b)))
        problems += summary_differences(read_summary(a), read_summary(b))
        failed += bool(problems)
        print(f"{'FAILS ' if problems else 'passes'} (b) closed loop: {scenario}, {closed_days:g} day(s)", flush=True)
        for line in problems:
            print(f"    {line}")
    print(f"numerical equivalence: {'FAILS' if failed else 'holds'} ({failed} of 3 checks fail)")
    return 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("base", help="git revision to compare with (e.g. the merge base with main)")
    parser.add_argument("scenarios", nargs="*", help="scenario files relative to the repository root (default: all)")
    parser.add_argument("--days", type=float, default=1.0, help="simulated days of each run (default 1)")
    parser.add_argument("--equivalence", action="store_true",
                        help="apply the numerical-equivalence rule instead of byte identity (a change that moves last bits)")
    parser.add_argument("--replay-days", type=float, default=1.0, help="--equivalence: days of the open-loop replay (default 1)")
    parser.add_argument("--closed-days", type=float, default=10.0, help="--equivalence: days of the closed-loop runs (default 10)")
    args = parser.parse_args(argv)
    base_rev = subprocess.run(["git", "rev-parse", args.base], cwd=REPO, capture_output=True, text=True, check=True).stdout.strip()
    head_rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True, check=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO, capture_output=True, text=True).stdout.strip()
    against = f"base {base_rev[:12]} against the working tree at {head_rev[:12]}{' (with uncommitted changes)' if dirty else ''}"
    if args.equivalence:
        print(f"mode: numerical equivalence (validation/equivalence.py); {against}")
        with tempfile.TemporaryDirectory(prefix="same-timeseries-") as tmp:
            return equivalence(base_rev, Path(tmp), replay_days=args.replay_days, closed_days=args.closed_days)
    print(f"mode: refactor, byte-identical time series; {against}, {args.days:g} day(s)")
    differ = 0
    with tempfile.TemporaryDirectory(prefix="same-timeseries-") as tmp:
        tmp = Path(tmp)
        base = _checkout(base_rev, tmp / "base")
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
