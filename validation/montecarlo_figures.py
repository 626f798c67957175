"""The Monte Carlo figures beyond summary.json, over a campaign's regenerated runs.

    python validation/montecarlo_figures.py CAMPAIGN_DIR        # e.g. runs/mc_n3_10d

Reads each completed run's time series (``master.api.load``) and summary, and the dispersed
initial Da of ``campaign_index.json``; prints what validation/montecarlo_n3.md quotes:

- the first day's share of the along-track control variance (about the run's control mean, control
  rows: after the first orbit) and the peak |along-track error| on that day;
- the along-track 1-sigma after day 1;
- the correlations over the runs of |initial Da| with the control along-track 1-sigma and with the
  total delta-v;
- the peaks of the along-track error in the 12 h after each ground maneuver (summary.json's
  ``after_ground_maneuvers``): median, p95, largest, the share at 30 m or less, the runs with every
  peak within 30 m.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from master import api  # noqa: E402

DAY_S = 86400.0
PEAK_LIMIT_M = 30.0


def run_figures(run_dir: Path) -> dict:
    """The per-run figures of one completed run."""
    run = api.load(run_dir)
    s = run.series()
    t, err = s["time"], s["ctrl_err_t"]
    ctl = (t >= run.summary["orbit_s"]) & np.isfinite(err)
    sq = (err[ctl] - err[ctl].mean()) ** 2
    day1 = t[ctl] < DAY_S
    return {
        "first_day_share": float(sq[day1].sum() / sq.sum()),
        "first_day_peak_m": float(np.max(np.abs(err[ctl][day1]))),
        "std_after_day1_m": float(np.std(err[ctl][~day1])),
        "control_t_std_m": run.summary["relative_position_error"]["control"]["t"][1],
        "dv_total_m_s": run.summary["maneuvers"]["dv_total"],
        "peaks_m": run.summary["after_ground_maneuvers"]["peak_t"],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("campaign", type=Path)
    args = ap.parse_args(argv)
    index = json.loads((args.campaign / "campaign_index.json").read_text())["runs"]
    rows, da0 = {}, {}
    for name, entry in sorted(index.items()):
        if entry["status"] != "completed":
            continue
        rows[name] = run_figures(args.campaign / "runs" / name)
        da0[name] = entry["dispersed"]["orbit"]["roe0_da"]
    names = list(rows)
    col = lambda key: np.array([rows[n][key] for n in names])  # noqa: E731
    peaks = np.concatenate([rows[n]["peaks_m"] for n in names])
    worst = names[int(np.argmax(col("first_day_peak_m")))]
    after = col("std_after_day1_m")
    print(f"{len(names)} completed runs of {args.campaign}")
    print(f"first day's share of the along-track variance: mean {col('first_day_share').mean():.0%}")
    print(f"peak |along-track error| on day 1: median {np.median(col('first_day_peak_m')):.0f} m, "
          f"largest {col('first_day_peak_m').max():.0f} m ({worst}, roe0_da {da0[worst]:.1f} m)")
    print(f"along-track 1-sigma after day 1: mean {after.mean():.2f} m, p95 {np.percentile(after, 95):.2f} m, largest {after.max():.2f} m")
    std_t = col("control_t_std_m")
    abs_da0 = np.abs([da0[n] for n in names])
    print(f"correlation with |roe0_da|: of the control along-track 1-sigma {np.corrcoef(std_t, abs_da0)[0, 1]:.2f}, "
          f"of the total dv {np.corrcoef(col('dv_total_m_s'), abs_da0)[0, 1]:.2f}; "
          f"of the control along-track 1-sigma with the total dv {np.corrcoef(std_t, col('dv_total_m_s'))[0, 1]:.2f}")
    within = sum(all(p <= PEAK_LIMIT_M for p in rows[n]["peaks_m"]) for n in names)
    print(f"{peaks.size} ground maneuvers, peak in 12 h: median {np.median(peaks):.1f} m, p95 {np.percentile(peaks, 95):.1f} m, "
          f"largest {peaks.max():.1f} m; {np.mean(peaks <= PEAK_LIMIT_M):.0%} at {PEAK_LIMIT_M:.0f} m or less; "
          f"{within} of {len(names)} runs keep every peak within {PEAK_LIMIT_M:.0f} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
