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

``--rows N --from-csv FILE`` instead times, without a run, the two ways to the series of an
N-row file (FILE's rows repeated: e.g. 86 400 rows, a 10-day run): ``read_time_series`` of the
file, against :class:`master.results.timeseries.TimeSeriesWriter` writing the rows and keeping them
(``write``, less the same rows written as bare CSV lines, is the cost of keeping them) and its
``series()``; and checks that both give the same bits.  It also times the CSV line itself against
one that reuses the previous row's text of a column whose value is unchanged (the same type, equal
and non-zero: no 0.0 / -0.0 or nan question), a variant measured and not taken (it costs more
than the reprs it saves).

    python bench/bench_end_of_run.py --rows 86400 --from-csv RUN/timeseries.csv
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

import master.engine.cosim  # noqa: E402
import master.reports.run_report  # noqa: E402
import master.results.summary  # noqa: E402
from master.cli import main as taff_main  # noqa: E402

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


def _typed(text: str):
    """A CSV cell as the value the master had: an int when written as one (repr), else a float."""
    try:
        return int(text)
    except ValueError:
        return float(text)


def series_without_a_run(csv: Path, n_rows: int) -> int:
    """CPU time of the series of an ``n_rows`` file: read back, or kept while writing (see the module doc)."""
    lines = csv.read_text().splitlines()
    header, body = lines[0].split(","), lines[1:]
    rows = [tuple(map(_typed, body[k % len(body)].split(","))) for k in range(n_rows)]
    print(f"{n_rows} rows of {len(header)} columns (from {len(body)} rows of {csv.name}); load "
          + " / ".join(f"{x:.2f}" for x in os.getloadavg()))
    with tempfile.TemporaryDirectory() as tmp:
        bare = Path(tmp) / "bare.csv"
        c0 = time.process_time()
        with bare.open("w", buffering=1 << 20) as fh:
            for values in rows:
                fh.write(",".join(map(repr, values)) + "\n")
        bare_s = time.process_time() - c0
        c0 = time.process_time()
        writer = master.results.timeseries.TimeSeriesWriter(Path(tmp) / "kept.csv", header, rows_expected=n_rows)
        for values in rows:
            writer.write(values)
        writer.close()
        write_s = time.process_time() - c0
        c0 = time.process_time()
        kept = writer.series()
        series_s = time.process_time() - c0
        c0 = time.process_time()
        read = master.results.timeseries.read_time_series(Path(tmp) / "kept.csv")
        read_s = time.process_time() - c0
        size = (Path(tmp) / "kept.csv").stat().st_size
    same = list(kept) == list(read) and all(kept[h].tobytes() == read[h].tobytes() for h in header)
    print(f"read_time_series of the file ({size / 1e6:.0f} MB)  CPU {read_s:7.3f} s")
    print(f"keeping the rows while writing          CPU {write_s - bare_s:7.3f} s ({(write_s - bare_s) / n_rows * 1e6:.1f} us per row; "
          f"write {write_s:.3f} s, bare CSV lines {bare_s:.3f} s)")
    print(f"TimeSeriesWriter.series()               CPU {series_s:7.3f} s")
    print(f"same bits: {same}")
    plain_us, reuse_us = _csv_line_us(rows[:min(n_rows, 20000)])
    print(f"CSV line: join of reprs {plain_us:.1f} us per row; reusing unchanged columns' text {reuse_us:.1f} us per row")
    return 0 if same else 1


def _csv_line_us(rows: list[tuple], repeat: int = 5) -> tuple[float, float]:
    """Median CPU time per row (us) of the CSV line as written, and with the unchanged columns' text reused."""
    def plain():
        return [",".join(map(repr, values)) for values in rows]

    def reuse():
        out, prev, prev_text = [], rows[0], list(map(repr, rows[0]))
        out.append(",".join(prev_text))
        for values in rows[1:]:
            text = [pt if (x == p and x and type(x) is type(p)) else repr(x) for x, p, pt in zip(values, prev, prev_text)]
            out.append(",".join(text))
            prev, prev_text = values, text
        return out

    assert plain() == reuse()
    passes = {plain: [], reuse: []}
    for _ in range(repeat):  # interleaved: both see the same load
        for fn, spent in passes.items():
            c0 = time.process_time()
            fn()
            spent.append((time.process_time() - c0) / len(rows) * 1e6)
    return tuple(sorted(spent)[repeat // 2] for spent in passes.values())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="tandemx_n3")
    ap.add_argument("--days", type=float, default=2.0)
    ap.add_argument("--out", type=Path, default=None, help="run directory (default: a temporary one)")
    ap.add_argument("--rows", type=int, default=0, help="with --from-csv: time the series of a file of this many rows, no run")
    ap.add_argument("--from-csv", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.rows:
        return series_without_a_run(args.from_csv, args.rows)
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
