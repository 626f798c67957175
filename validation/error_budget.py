"""Error budget of the observer against the mean-ROE truth, from a run's time series.

    python validation/error_budget.py RUN_DIR

Prints (markdown) for each ROE component, after the filter's first convergence: the error's
mean, standard deviation and RMS against ``roe_mean_true_*``, the filter's median sigma, the RMS
in the first orbit after each ground maneuver and in steady state (more than 3 orbits after
one), the orbit-averaged and faster parts of the error; then the truth's own oscillation
(osculating minus mean) and the offset of the GCRF osculating truth from the same osculating
ROE in the true-of-date frame (ECEF axes).  docs/validation.md quotes it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from master.truth import mean_elements as te  # noqa: E402
from master.results.timeseries import read_time_series  # noqa: E402

ROE = ("da", "dex", "dey", "dix", "diy", "du")
ORBIT_S = 5677.0
"""Orbit period at a = 6892 km (s)."""


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def _time_since(events_s: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """Time since the latest event at or before each t (inf before the first)."""
    idx = np.searchsorted(events_s, t_s, side="right") - 1
    out = np.full(t_s.shape, np.inf)
    ok = idx >= 0
    out[ok] = t_s[ok] - events_s[idx[ok]]
    return out


def budget(run_dir: Path) -> str:
    s = read_time_series(Path(run_dir))
    t = s["time"]
    nav = t >= t[np.argmax(s["filter_converged"] > 0.5)]
    ground = np.diff(s["leader_ground_man_count"] + s["chaser_ground_man_count"], prepend=0.0) > 0
    since = _time_since(t[ground], t)
    first, steady = nav & (since < ORBIT_S), nav & (since >= 3 * ORBIT_S)
    err = np.stack([s[f"roe_est_{c}"] - s[f"roe_mean_true_{c}"] for c in ROE], axis=-1)
    avg = te.centred_orbit_average(t, err, period_s=ORBIT_S)
    both = nav & np.isfinite(avg[:, 0])
    vec = lambda who, q: np.stack([s[f"{who}_{q}_ecef_{a}"] for a in "xyz"], axis=-1)  # noqa: E731
    osc_tod = te.roe_from_nonsingular(
        te.nonsingular_elements(*te.inertial_state_from_ecef(vec("chaser", "r"), vec("chaser", "v"))),
        te.nonsingular_elements(*te.inertial_state_from_ecef(vec("leader", "r"), vec("leader", "v"))),
    )
    lines = [
        f"Run `{run_dir}`: {nav.sum()} rows after convergence, {int(ground.sum())} ground maneuvers;"
        f" first orbit after one {first.sum()} rows, steady state {steady.sum()} rows.",
        "",
        "| ROE (m) | mean | std | RMS | filter sigma (median) | RMS 1st orbit after ground man. | RMS steady state"
        " | std orbit-averaged | std faster | truth osc. - mean (mean / std) | GCRF osc. - true-of-date osc. |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for k, c in enumerate(ROE):
        e = err[nav, k]
        wobble = s[f"roe_true_{c}"] - s[f"roe_mean_true_{c}"]
        frame = s[f"roe_true_{c}"] - osc_tod[:, k]
        lines.append(
            f"| {c} | {e.mean():.3f} | {e.std():.3f} | {_rms(e):.3f} | {np.median(s[f'roe_sigma_{c}'][nav]):.3f}"
            f" | {_rms(err[first, k]):.3f} | {_rms(err[steady, k]):.3f}"
            f" | {np.std(avg[both, k]):.3f} | {np.std(err[both, k] - avg[both, k]):.3f}"
            f" | {wobble.mean():.3f} / {wobble.std():.3f} | {frame.mean():.3f} |"
        )
    est = np.stack([s[f"roe_est_{c}"] for c in ROE], axis=-1)
    tables = {
        "osculating, GCRF (`navigation_rms`)": np.stack([s[f"roe_true_{c}"] for c in ROE], axis=-1),
        "osculating, true-of-date": osc_tod,
        "mean, true-of-date (`navigation_rms_mean_truth`)": np.stack([s[f"roe_mean_true_{c}"] for c in ROE], axis=-1),
    }
    lines += ["", "| Table 1 against (m) | Da | a\\|De\\| | a\\|Di\\| | a Du |", "|---|---|---|---|---|"]
    for label, truth in tables.items():
        e = (est - truth)[nav]
        lines.append(f"| {label} | {_rms(e[:, 0]):.2f} | {_rms(np.hypot(e[:, 1], e[:, 2])):.2f} | {_rms(np.hypot(e[:, 3], e[:, 4])):.2f} | {_rms(e[:, 5]):.2f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    print(budget(Path(sys.argv[1])))
