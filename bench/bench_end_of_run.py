"""What ``taff run`` costs after the last step: the summary and the report (bench/profile-master.md).

Runs ``taff run SCENARIO --days D --out DIR --quiet`` in this process (master.cli.main) with
timers around the functions that act on the whole time series once the stepping is done:
reading the CSV back (``read_time_series``, wherever it is called from), the series from
memory (``Recorder.series``), ``summarize``,
``write_summary``, the two plots and ``write_report`` as a whole.  Prints the CPU time
(``time.process_time``: the machine's cores are shared, wall time counts the waits) and the
wall time of each, of the run and of the whole command, and the SHA-256 of timeseries.csv and
of summary.json without its wall-time keys (equal before and after a change: same bytes).

    python bench/bench_end_of_run.py [--scenario tandemx_n3] [--days 2] [--out DIR]
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import os
import platform
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import master.cosim  # noqa: E402
import master.report  # noqa: E402
import master.results  # noqa: E402
from master.cli import main as taff_main  # noqa: E402

TIMED = {
    master.cosim: ("read_time_series", "summarize", "write_summary", "run_scenario"),
    master.report: ("read_time_series", "summarize", "plot_fig7", "plot_errors", "write_report"),
    master.cosim.Recorder: ("series",),  # the series from memory (after issue 14's summary change)
}
"""Module -> the names it calls that are timed (patched where they are looked up)."""

WALL_KEYS = ("wall_time_s", "unit_time_s")


def _patch(spent: dict[str, list[float]]) -> None:
    for module, names in TIMED.items():
        for name in names:
            fn = getattr(module, name, None)
            if fn is None:
                continue

            @functools.wraps(fn)
            def timed(*args, _fn=fn, _key=f"{module.__name__.split('.')[-1]}.{name}", **kwargs):
                c0, w0 = time.process_time(), time.perf_counter()
                try:
                    return _fn(*args, **kwargs)
                finally:
                    spent[_key].append(time.process_time() - c0)
                    spent[_key + " (wall)"].append(time.perf_counter() - w0)

            setattr(module, name, timed)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="tandemx_n3")
    ap.add_argument("--days", type=float, default=2.0)
    ap.add_argument("--out", type=Path, default=None, help="run directory (default: a temporary one)")
    args = ap.parse_args(argv)
    spent: dict[str, list[float]] = defaultdict(list)
    _patch(spent)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp) / "run"
        print(f"{platform.node()} {platform.machine()}, Python {platform.python_version()}; load "
              + " / ".join(f"{x:.2f}" for x in os.getloadavg()))
        c0, w0 = time.process_time(), time.perf_counter()
        rc = taff_main(["run", args.scenario, "--days", f"{args.days:g}", "--out", str(out), "--quiet"])
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        for key in sorted(k for k in spent if not k.endswith("(wall)")):
            print(f"{key:26s} {len(spent[key])} call(s): CPU {sum(spent[key]):7.3f} s, wall {sum(spent[key + ' (wall)']):7.3f} s")
        print(f"{'taff run (whole command)':26s} rc {rc}: CPU {cpu:7.3f} s, wall {wall:7.3f} s")
        summary = json.loads((out / "summary.json").read_text())
        facts = json.dumps({k: v for k, v in summary.items() if k not in WALL_KEYS}, sort_keys=True).encode()
        print(f"sha256 timeseries.csv {hashlib.sha256((out / 'timeseries.csv').read_bytes()).hexdigest()}")
        print(f"sha256 summary.json without {', '.join(WALL_KEYS)} {hashlib.sha256(facts).hexdigest()}")
        print("load " + " / ".join(f"{x:.2f}" for x in os.getloadavg()))
    return rc


if __name__ == "__main__":
    sys.exit(main())
