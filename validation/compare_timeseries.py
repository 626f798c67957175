"""How far apart are two time series?  Per column, the largest difference of two runs' time series.

    python validation/compare_timeseries.py BASE OTHER [--abs 1e-6] [--rel 1e-9]
                                            [--limited 'roe_est_*'] [--markdown]

For a change that may move last bits ("quantify the largest difference over 10 days and
keep it below 1 um and 1e-9 of every estimate"), where validation/same_timeseries.py can only say
"differs".  BASE and OTHER are run directories, their ``timeseries/`` records, Parquet or CSV
files (``taff export-csv``, validation/replay_taff.py); both must have the same columns and times.  For every column it prints the
largest absolute difference, the column's scale (its largest magnitude in BASE), their ratio, how
many rows differ at all and the first time one does.

A column of Integers or Booleans (a CSV's: whose every BASE value is written as an integer; states,
counters, ids, flags, valid bits) is *discrete*: any change in it is a changed decision (a maneuver commanded at another update, a
flag raised at another time) and fails the comparison.  The columns matching ``--limited`` (glob
patterns, default the estimate ``roe_est_*``) fail it when their largest difference exceeds
``--abs`` (in the column's unit) or ``--rel`` times the column's scale.  ``--common`` compares the
columns both files have (a run against validation/replay_taff.py's replay of it).  Exit status 1 on
a failure, 0 otherwise.  A NaN in both files is equal; in one only, it is an infinite difference.
"""

from __future__ import annotations

import argparse
import csv
import fnmatch
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the record's reader, for a non-CSV argument


@dataclass(frozen=True)
class ColumnDifference:
    """The comparison of one column: largest |OTHER - BASE|, BASE's largest |value|, changed rows."""

    name: str
    discrete: bool
    max_abs: float
    scale: float
    changed_rows: int
    first_changed_time: float

    @property
    def max_rel(self) -> float:
        """The largest difference relative to the column's scale (0 when both are 0)."""
        if self.max_abs == 0.0:
            return 0.0
        return self.max_abs / self.scale if self.scale > 0.0 else math.inf


def _is_integer_text(text: str) -> bool:
    return text.lstrip("-").isdigit() or text in ("True", "False")


_BOOLEAN = {"True": 1.0, "False": 0.0}


def _value(text: str) -> float:
    """A field as a number (booleans as 0 / 1, an empty field as NaN)."""
    if text in _BOOLEAN:
        return _BOOLEAN[text]
    return float(text) if text else math.nan


def read_timeseries(path: Path) -> tuple[list[str], np.ndarray, list[bool]]:
    """Header, values (rows x columns, float) and, per column, whether it is discrete (an Integer or
    Boolean of a record; of a CSV, every value written as an integer)."""
    path = Path(path)
    if path.suffix != ".csv":
        from master.results.timeseries import REAL, columns_of, read_table, table_series

        table = read_table(path)
        if table.num_columns and not table.num_rows:
            return list(table.column_names), np.zeros((0, table.num_columns)), [False] * table.num_columns
        series = table_series(table)
        return list(series), np.column_stack(list(series.values())), [c.kind != REAL for c in columns_of(table.schema)]
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        integer = [True] * len(header)
        rows = []
        for row in reader:
            if len(row) != len(header):
                raise SystemExit(f"{path}: a row of {len(row)} fields under a header of {len(header)}")
            for k, text in enumerate(row):
                if integer[k] and not _is_integer_text(text):
                    integer[k] = False
            rows.append([_value(text) for text in row])
    return header, np.array(rows, dtype=float).reshape(len(rows), len(header)), integer


def compare(base: Path, other: Path, *, common: bool = False) -> list[ColumnDifference]:
    """Every column's difference of OTHER against BASE (same header, or with ``common`` the columns
    of both, in BASE's order; same times required)."""
    header_a, a, integer = read_timeseries(base)
    header_b, b, _ = read_timeseries(other)
    if common:
        names = [n for n in header_a if n in header_b]
        a = a[:, [header_a.index(n) for n in names]]
        b = b[:, [header_b.index(n) for n in names]]
        integer = [integer[header_a.index(n)] for n in names]
        header_a = header_b = names
    elif header_a != header_b:
        raise SystemExit(f"the columns differ: only in {base}: {sorted(set(header_a) - set(header_b))}, only in {other}: {sorted(set(header_b) - set(header_a))}")
    if a.shape != b.shape:
        raise SystemExit(f"{base} has {a.shape[0]} rows, {other} {b.shape[0]}")
    times = a[:, header_a.index("time")] if "time" in header_a else np.arange(a.shape[0], dtype=float)
    if not np.array_equal(times, b[:, header_a.index("time")] if "time" in header_a else times):
        raise SystemExit("the two time series are not sampled at the same times")
    both_nan = np.isnan(a) & np.isnan(b)
    with np.errstate(invalid="ignore"):
        diff = np.where(both_nan, 0.0, np.abs(b - a))
    diff[np.isnan(diff)] = math.inf  # NaN in one file only
    out = []
    for k, name in enumerate(header_a):
        changed = np.flatnonzero(diff[:, k] != 0.0)
        finite = a[:, k][np.isfinite(a[:, k])]
        out.append(ColumnDifference(
            name=name,
            discrete=integer[k],
            max_abs=float(diff[:, k].max()) if diff.shape[0] else 0.0,
            scale=float(np.abs(finite).max()) if finite.size else 0.0,
            changed_rows=int(changed.size),
            first_changed_time=float(times[changed[0]]) if changed.size else math.nan,
        ))
    return out


def failures(columns: list[ColumnDifference], *, limited: list[str], abs_limit: float, rel_limit: float) -> list[str]:
    """Why the comparison fails: a changed discrete column, a limited column beyond a limit."""
    why = []
    for c in columns:
        if c.discrete and c.changed_rows:
            why.append(f"{c.name}: discrete column changed in {c.changed_rows} rows (first at t = {c.first_changed_time:g} s)")
        elif any(fnmatch.fnmatchcase(c.name, p) for p in limited) and (c.max_abs > abs_limit or c.max_rel > rel_limit):
            why.append(f"{c.name}: largest difference {c.max_abs:.3g} (relative {c.max_rel:.3g}) beyond {abs_limit:g} / {rel_limit:g}")
    return why


def table(columns: list[ColumnDifference], *, markdown: bool) -> str:
    """One line per column."""
    head = ("column", "kind", "max |diff|", "scale", "max |diff| / scale", "rows differing", "first at (s)")
    lines = []
    for c in columns:
        lines.append((c.name, "discrete" if c.discrete else "real", f"{c.max_abs:.3g}", f"{c.scale:.6g}", f"{c.max_rel:.3g}",
                      str(c.changed_rows), "" if math.isnan(c.first_changed_time) else f"{c.first_changed_time:g}"))
    if markdown:
        return "\n".join(["| " + " | ".join(head) + " |", "|" + "---|" * len(head), *("| " + " | ".join(line) + " |" for line in lines)])
    widths = [max(len(h), *(len(line[k]) for line in lines)) for k, h in enumerate(head)]
    return "\n".join("  ".join(text.ljust(w) for text, w in zip(line, widths)) for line in (head, *lines))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("base", type=Path, help="the reference time series (a run directory, its timeseries/, a .parquet or .csv file)")
    parser.add_argument("other", type=Path, help="the time series to compare with it (the same kinds)")
    parser.add_argument("--abs", type=float, default=1e-6, dest="abs_limit", help="largest absolute difference allowed in a limited column (default 1e-6)")
    parser.add_argument("--rel", type=float, default=1e-9, dest="rel_limit", help="largest difference allowed relative to a limited column's scale (default 1e-9)")
    parser.add_argument("--limited", action="append", help="glob pattern of the columns held to the limits (repeatable; default roe_est_*)")
    parser.add_argument("--markdown", action="store_true", help="print the table as markdown")
    parser.add_argument("--common", action="store_true", help="compare the columns both files have (e.g. a run and a replay of it)")
    args = parser.parse_args(argv)
    columns = compare(args.base, args.other, common=args.common)
    print(table(columns, markdown=args.markdown))
    why = failures(columns, limited=args.limited or ["roe_est_*"], abs_limit=args.abs_limit, rel_limit=args.rel_limit)
    changed = [c.name for c in columns if c.changed_rows]
    print(f"\n{len(changed)} of {len(columns)} columns differ; discrete columns changed: {sum(c.discrete and c.changed_rows > 0 for c in columns)}")
    for line in why:
        print(f"FAIL {line}")
    print("FAIL" if why else "PASS")
    return 1 if why else 0


if __name__ == "__main__":
    sys.exit(main())
