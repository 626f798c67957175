"""What ``taff run`` costs after the last step: the summary and the report (bench/profile-master.md).

Runs ``taff run SCENARIO --days D --out DIR --quiet`` in this process (master.cli.main) with
timers around the functions that act on the whole time series once the stepping is done:
reading the record back (``read_time_series``, wherever it is called from), the series from
memory (``Recorder.series``), ``summarize``,
``write_summary``, the two plots and ``write_report`` as a whole.  Prints the CPU time
(``time.process_time``: the machine's cores are shared, wall time counts the waits) and the
wall time of each, of the run and of the whole command, and the digest of the time series
(:func:`master.results.timeseries.series_digest`) and the SHA-256 of summary.json without its
wall-time keys (equal before and after a change: same values).

    python bench/bench_end_of_run.py [--scenario tandemx_n3] [--days 2] [--out DIR]

``--rows N --from-run DIR`` instead times, without a run, the record of an N-row series (DIR's rows
repeated: e.g. 86 400 rows, a 10-day run): :class:`master.results.timeseries.SeriesWriter` taking
the rows and writing a part every 360 rows, its compaction, and ``read_time_series`` of it; checks
that the series read back is the one kept, bit for bit, and prints the record's size beside the CSV's.

    python bench/bench_end_of_run.py --rows 86400 --from-run RUN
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

import numpy as np  # noqa: E402

import master.engine.cosim  # noqa: E402
import master.reports.run_report  # noqa: E402
import master.results.summary  # noqa: E402
from master.cli import main as taff_main  # noqa: E402
from master.results.timeseries import read_time_series, series_digest  # noqa: E402

TIMED = {
    master.engine.cosim: ("read_time_series", "summarize", "write_summary", "run_scenario"),
    master.reports.run_report: ("read_time_series", "summarize", "plot_fig7", "plot_errors", "write_report"),
    master.engine.cosim.Recorder: ("series",),  # the series from memory (since the summary is computed from memory)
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


def series_without_a_run(run_dir: Path, n_rows: int) -> int:
    """CPU time of the record of an ``n_rows`` series: kept and written in parts, compacted, read back (see the module doc)."""
    from master.results.timeseries import PART_ROWS, SeriesWriter, columns_of, read_table, write_csv

    table = read_table(run_dir)
    columns = columns_of(table.schema)
    base = np.column_stack(list(read_time_series(run_dir).values()))
    rows = base[np.arange(n_rows) % len(base)]
    print(f"{n_rows} rows of {len(columns)} columns (from {len(base)} rows of {run_dir}); load "
          + " / ".join(f"{x:.2f}" for x in os.getloadavg()))
    with tempfile.TemporaryDirectory() as tmp:
        writer = SeriesWriter(Path(tmp) / "ts", columns, rows_expected=n_rows)
        c0 = time.process_time()
        writer.start()
        for row in rows.tolist():
            writer.put(row)
            if writer.rows % PART_ROWS == 0:
                writer.cut()
        write_s = time.process_time() - c0
        c0 = time.process_time()
        writer.compact()
        compact_s = time.process_time() - c0
        c0 = time.process_time()
        read = read_time_series(Path(tmp) / "ts")
        read_s = time.process_time() - c0
        size = sum(p.stat().st_size for p in (Path(tmp) / "ts").iterdir())
        c0 = time.process_time()
        csv_size = write_csv(Path(tmp) / "ts.csv", Path(tmp) / "ts").stat().st_size
        csv_s = time.process_time() - c0
        kept = writer.series()
    same = list(kept) == list(read) and all(kept[h].tobytes() == read[h].tobytes() for h in kept)
    print(f"rows kept and written in parts          CPU {write_s:7.3f} s ({write_s / n_rows * 1e6:.1f} us per row)")
    print(f"compaction into one file                CPU {compact_s:7.3f} s")
    print(f"read_time_series of the record ({size / 1e6:.1f} MB)  CPU {read_s:7.3f} s")
    print(f"CSV export ({csv_size / 1e6:.1f} MB)                  CPU {csv_s:7.3f} s; record / CSV size {size / csv_size:.2f}")
    print(f"same bits: {same}")
    return 0 if same else 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="tandemx_n3")
    ap.add_argument("--days", type=float, default=2.0)
    ap.add_argument("--out", type=Path, default=None, help="run directory (default: a temporary one)")
    ap.add_argument("--rows", type=int, default=0, help="with --from-run: time the record of a series of this many rows, no run")
    ap.add_argument("--from-run", type=Path, default=None, help="a run directory whose rows are repeated")
    args = ap.parse_args(argv)
    if args.rows:
        return series_without_a_run(args.from_run, args.rows)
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
        print(f"digest of the time series {series_digest(read_time_series(out))}")
        print(f"sha256 summary.json without {', '.join(WALL_KEYS)} {hashlib.sha256(facts).hexdigest()}")
        print("load " + " / ".join(f"{x:.2f}" for x in os.getloadavg()))
    return rc


if __name__ == "__main__":
    sys.exit(main())
