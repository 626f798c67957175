"""validation/compare_timeseries.py: the largest difference per column, limits on the estimates, discrete columns exact."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "validation"))

from compare_timeseries import compare, failures, main  # noqa: E402
import pytest

pytestmark = pytest.mark.unit

HEADER = "time,roe_est_da,cmd_epoch,cmd_id,nav_flags\n"


def _write(path: Path, rows: list[str]) -> Path:
    path.write_text(HEADER + "".join(r + "\n" for r in rows))
    return path


def test_identical_files_pass(tmp_path):
    rows = ["10.0,1.5,0.0,0,0", "20.0,-2.0,4894.5,1,512"]
    a, b = _write(tmp_path / "a.csv", rows), _write(tmp_path / "b.csv", rows)
    assert all(c.max_abs == 0.0 and c.changed_rows == 0 for c in compare(a, b))
    assert main([str(a), str(b)]) == 0


def test_last_bit_differences_are_measured_and_within_the_limits(tmp_path):
    a = _write(tmp_path / "a.csv", ["10.0,1.5,0.0,0,0", "20.0,-2.0,4894.5,1,0"])
    b = _write(tmp_path / "b.csv", ["10.0,1.5000000000000002,0.0,0,0", "20.0,-2.0,4894.500000000001,1,0"])
    by_name = {c.name: c for c in compare(a, b)}
    assert by_name["roe_est_da"].max_abs == 1.5000000000000002 - 1.5  # 2.2e-16 m, one unit in the last place
    assert by_name["roe_est_da"].scale == 2.0  # the column's largest magnitude in BASE
    assert by_name["cmd_epoch"].changed_rows == 1 and not by_name["cmd_epoch"].discrete
    assert by_name["cmd_id"].discrete and by_name["nav_flags"].discrete
    assert failures(compare(a, b), limited=["roe_est_*"], abs_limit=1e-6, rel_limit=1e-9) == []


def test_an_estimate_beyond_the_limits_and_a_changed_decision_fail(tmp_path):
    a = _write(tmp_path / "a.csv", ["10.0,1.5,0.0,0,0", "20.0,-2.0,4894.5,1,0", "30.0,-2.0,4894.5,1,0"])
    b = _write(tmp_path / "b.csv", ["10.0,1.500002,0.0,0,0", "20.0,-2.0,4894.5,0,0", "30.0,-2.0,4894.5,1,0"])
    why = failures(compare(a, b), limited=["roe_est_*"], abs_limit=1e-6, rel_limit=1e-9)
    assert len(why) == 2 and why[0].startswith("roe_est_da") and why[1].startswith("cmd_id: discrete column changed in 1 rows (first at t = 20 s)")
    assert main([str(a), str(b)]) == 1
