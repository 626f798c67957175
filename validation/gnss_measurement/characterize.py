"""Character of the measurement-level GNSS model, driven by a recorded run's truth.

    python validation/gnss_measurement/characterize.py RUN_DIR [--scenario NAME] [--out DIR]
                                                       [--sensitivity-days D]

RUN_DIR is a ``taff run`` directory (its time series holds the orbit unit's ECEF truth
of both satellites every 10 s).  The script feeds that truth to the gnss unit's model
(:class:`gnss_fmu.model.GnssModel`, ``model = "measurement"``, the scenario's other [gnss]
parameters), epoch by epoch as the FMU would, and writes into ``--out``:

- ``stats.json``: the relative navigation error (leader minus chaser solution error, chaser
  R/T/N) mean and standard deviation against Table 2, each receiver's own error, PDOP,
  satellites used and shared, how often the two sets differ, invalid epochs, the
  autocorrelation, the cost per epoch, and the sensitivity runs;
- ``error_timeseries.png``: two hours of the relative error with every change of either
  receiver's satellite set marked, and the satellites used and shared;
- ``autocorrelation.png``: autocorrelation of the relative error, with the statistical model's;
- ``error_vs_shared.png``: relative error against the number of shared satellites;
- ``characterization.md``: the figures as a table, for docs/gnss.md.

Sensitivity runs (``--sensitivity-days``, default 1): the same truth, one parameter changed at a
time, to show which parameters set the level of the relative error.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import replace
from datetime import date
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))

from bench_orbit import cpu_name  # noqa: E402
from gnss_fmu.config import GnssConfig  # noqa: E402
from gnss_fmu.model import GnssModel, TruthEcef  # noqa: E402
from master.results.timeseries import read_time_series, series_path  # noqa: E402
from master.experiment.plan import RunPlan  # noqa: E402
from master.experiment.scenario import load_scenario  # noqa: E402
from master.truth.geometry import inertial_velocity_ecef  # noqa: E402
from orbit_fmu.elements import hill_rows  # noqa: E402

TABLE2_GPS_STD_M = np.array([13.3, 5.6, 5.1])
"""The paper's Table 2 'GPS navigation' standard deviations of the relative position (R, T, N), m."""
TABLE2_GPS_MEAN_M = np.array([0.0, 0.1, 0.1])
ACF_LAGS_STEPS = np.arange(0, 61)
SENSITIVITY = (
    ("defaults", {}),
    ("code loop 1 Hz (dll_bandwidth = 1)", {"dll_bandwidth": 1.0}),
    ("C/N0 at zenith 45 dB-Hz", {"cn0_zenith_dbhz": 45.0}),
    ("code loop 1 Hz and 45 dB-Hz", {"dll_bandwidth": 1.0, "cn0_zenith_dbhz": 45.0}),
    ("narrow correlator (dll_spacing_chips = 0.5)", {"dll_spacing_chips": 0.5}),
    ("code errors white (code_tau = 0)", {"code_tau": 0.0}),
    ("multipath x 3", {"mp_sigma_floor": 0.39, "mp_sigma_low": 1.59}),
    ("ionosphere x 3", {"iono_vtec_day": 24e16, "iono_vtec_night": 9e16}),
    ("broadcast orbit and clock x 2", {"eph_sigma_r": 0.8, "eph_sigma_t": 3.0, "eph_sigma_n": 1.6, "sat_clock_sigma": 1.6}),
    ("random channel assignment", {"selection": "random"}),
    ("12 channels", {"channels": 12}),
    ("mask 10 deg", {"mask_deg": 10.0}),
    ("mask 0 deg", {"mask_deg": 0.0}),
)


def load_truth(run_dir: Path) -> dict[str, np.ndarray]:
    """time (s) and the ECEF truth of both satellites from a run's time series (cached as truth_ecef.npz)."""
    cache = run_dir / "truth_ecef.npz"
    if cache.exists() and cache.stat().st_mtime >= series_path(run_dir).stat().st_mtime:
        return dict(np.load(cache))
    series = read_time_series(run_dir)
    keep = {"time": series["time"]}
    for who in ("leader", "chaser"):
        for q in ("r", "v"):
            keep[f"{who}_{q}"] = np.column_stack([series[f"{who}_{q}_ecef_{a}"] for a in "xyz"])
    np.savez(cache, **keep)
    return keep


def gnss_config(scenario_name: str, **changes) -> GnssConfig:
    """The scenario's [gnss] parameters as the FMU gets them, with model = "measurement" and ``changes``."""
    params = dict(RunPlan.from_scenario(load_scenario(scenario_name)).start_values["gnss"])
    config = GnssConfig.from_fmu_values({**params, "model": "measurement"})
    return replace(config, measurement=replace(config.measurement, **changes))


def drive(truth: dict[str, np.ndarray], config: GnssConfig, n_steps: int | None = None) -> dict[str, np.ndarray]:
    """Run the model over the truth; per epoch the relative and own errors (RTN), counts, PDOP, sets."""
    t = truth["time"]
    n = t.size if n_steps is None else min(n_steps, t.size)
    model = GnssModel(config)
    rel = np.full((n, 3), np.nan)
    own = np.full((n, 2, 3), np.nan)
    used = np.zeros((n, 2, 24), dtype=bool)
    counts = np.zeros((n, 3), dtype=int)
    pdop = np.full((n, 2), np.nan)
    wall = 0.0
    for k in range(n):
        tr = TruthEcef(truth["leader_r"][k], truth["leader_v"][k], truth["chaser_r"][k], truth["chaser_v"][k])
        c0 = time.perf_counter()
        out = model.update(float(t[k]), tr)
        wall += time.perf_counter() - c0
        counts[k] = out.leader_sats_used, out.chaser_sats_used, out.shared_sats
        pdop[k] = out.leader_pdop, out.chaser_pdop
        for i, fix in enumerate((out.fixes.leader, out.fixes.chaser)):
            if fix is not None:
                used[k, i] = fix.used
        own[k, 0], own[k, 1] = out.leader_err_pos_rtn_m, out.chaser_err_pos_rtn_m
        if out.leader_nav_valid and out.chaser_nav_valid:
            rows = hill_rows(tr.chaser_r_ecef_m, inertial_velocity_ecef(tr.chaser_r_ecef_m, tr.chaser_v_ecef_m_s))
            rel[k] = rows @ ((out.leader_nav_r_ecef_m - out.chaser_nav_r_ecef_m) - (tr.leader_r_ecef_m - tr.chaser_r_ecef_m))
    return dict(t=t[:n], rel=rel, own=own, used=used, counts=counts, pdop=pdop, wall_s=wall)


def autocorrelation(x: np.ndarray, lags: np.ndarray) -> np.ndarray:
    """Sample autocorrelation at integer ``lags`` of a series with NaN gaps (pairs with both finite)."""
    ok = np.isfinite(x)
    y = np.where(ok, x - np.nanmean(x), 0.0)
    var = np.sum(y * y) / ok.sum()
    out = [1.0]
    for lag in lags[1:]:
        pairs = ok[:-lag] & ok[lag:]
        out.append(float(np.sum(y[:-lag] * y[lag:]) / pairs.sum() / var))
    return np.array(out)


def set_changes(used: np.ndarray) -> np.ndarray:
    """Epochs (index k >= 1) at which either receiver's set of satellites differs from epoch k - 1."""
    change = np.zeros(used.shape[0], dtype=bool)
    change[1:] = np.any(used[1:] != used[:-1], axis=(1, 2))
    return change


def statistics(d: dict[str, np.ndarray]) -> dict:
    rel = d["rel"]
    ok = np.all(np.isfinite(rel), axis=1)
    lead, chase, shared = d["counts"].T
    same = ok & np.all(d["used"][:, 0] == d["used"][:, 1], axis=1)
    acf = {axis: autocorrelation(rel[:, i], ACF_LAGS_STEPS).tolist() for i, axis in enumerate("rtn")}
    by_shared = {}
    for s in range(int(shared[ok].min()) if ok.any() else 0, int(shared.max()) + 1):
        for label, sel in (("same set", ok & same & (shared == s)), ("sets differ", ok & ~same & (shared == s))):
            if sel.sum() >= 30:
                by_shared[f"{s} shared, {label}"] = {"epochs": int(sel.sum()), "rms_rtn_m": np.sqrt(np.mean(rel[sel] ** 2, axis=0)).round(3).tolist()}
    hours = (d["t"][-1] - d["t"][0]) / 3600.0
    return {
        "epochs": int(rel.shape[0]),
        "relative_error_mean_rtn_m": np.nanmean(rel, axis=0).round(3).tolist(),
        "relative_error_std_rtn_m": np.nanstd(rel, axis=0).round(3).tolist(),
        "relative_error_std_over_table2": (np.nanstd(rel, axis=0) / TABLE2_GPS_STD_M).round(3).tolist(),
        "leader_error_mean_rtn_m": np.nanmean(d["own"][:, 0], axis=0).round(3).tolist(),
        "leader_error_std_rtn_m": np.nanstd(d["own"][:, 0], axis=0).round(3).tolist(),
        "chaser_error_mean_rtn_m": np.nanmean(d["own"][:, 1], axis=0).round(3).tolist(),
        "chaser_error_std_rtn_m": np.nanstd(d["own"][:, 1], axis=0).round(3).tolist(),
        "chaser_error_3d_rms_m": round(float(np.sqrt(np.nanmean(np.sum(d["own"][:, 1] ** 2, axis=1)))), 3),
        "invalid_epochs": {"leader": int(np.sum(~np.isfinite(d["own"][:, 0, 0]))), "chaser": int(np.sum(~np.isfinite(d["own"][:, 1, 0])))},
        "sats_used_mean": [round(float(lead.mean()), 3), round(float(chase.mean()), 3)],
        "sats_used_histogram": np.bincount(chase, minlength=9).tolist(),
        "shared_mean": round(float(shared[ok].mean()), 3),
        "epochs_with_different_sets_fraction": round(float(np.mean(~same[ok])), 4),
        "set_changes_per_hour": round(float(set_changes(d["used"]).sum() / hours), 2),
        "pdop_percentiles_5_50_95_99": np.nanpercentile(d["pdop"][:, 1], [5, 50, 95, 99]).round(3).tolist(),
        "autocorrelation_lags_s": (10.0 * ACF_LAGS_STEPS).tolist(),
        "autocorrelation_rtn": {k: np.round(v, 4).tolist() for k, v in acf.items()},
        "rms_by_shared": by_shared,
        "model_cost_ms_per_epoch": round(1e3 * d["wall_s"] / rel.shape[0], 4),
    }


# ----------------------------------------------------------------------------- plots
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_timeseries(d, path: Path, *, t0_s: float, hours: float = 2.0) -> None:
    plt = _pyplot()
    t = d["t"]
    sel = (t >= t0_s) & (t < t0_s + hours * 3600.0)
    th = (t[sel] - t0_s) / 60.0
    changes = set_changes(d["used"])[sel]
    differ = ~np.all(d["used"][sel, 0] == d["used"][sel, 1], axis=1)
    fig, axes = plt.subplots(4, 1, figsize=(11, 9), sharex=True, gridspec_kw={"height_ratios": [2, 2, 2, 1.4]})
    for i, (ax, name) in enumerate(zip(axes, ("radial R", "along-track T", "cross-track N"))):
        ax.plot(th, d["rel"][sel, i], lw=0.8, color="tab:blue")
        for x in th[changes]:
            ax.axvline(x, color="tab:red", lw=0.6, alpha=0.6)
        ax.fill_between(th, 0, 1, where=differ, transform=ax.get_xaxis_transform(), color="tab:orange", alpha=0.45, lw=0)
        ax.set_ylabel(f"{name} (m)")
        ax.grid(alpha=0.3)
    axes[0].set_title("relative navigation error (leader minus chaser solution error, chaser RTN); "
                      "red: a receiver's satellite set changes; shaded: the two sets differ", fontsize=9)
    lead, chase, shared = d["counts"][sel].T
    axes[3].step(th, lead, where="post", label="leader used")
    axes[3].step(th, chase, where="post", label="chaser used", ls="--")
    axes[3].step(th, shared, where="post", label="shared", lw=2, alpha=0.6)
    axes[3].set_ylabel("satellites")
    axes[3].set_xlabel(f"minutes after t = {t0_s:.0f} s")
    axes[3].legend(loc="lower right", fontsize=8, ncol=3)
    axes[3].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_autocorrelation(stats: dict, path: Path, *, stat_tau_s: float, stat_white: float) -> None:
    plt = _pyplot()
    lags = np.array(stats["autocorrelation_lags_s"])
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for axis, style in zip("rtn", ("-", "--", ":")):
        ax.plot(lags, stats["autocorrelation_rtn"][axis], style, lw=1.6, label=f"measurement model, {axis.upper()}")
    stat = np.where(lags == 0, 1.0, (1.0 - stat_white) * np.exp(-lags / stat_tau_s))
    ax.plot(lags, stat, "k-", lw=1.0, alpha=0.6, label=f"statistical model: {1 - stat_white:.1f} exp(-dt / {stat_tau_s:.0f} s)")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("lag (s)")
    ax.set_ylabel("autocorrelation")
    ax.set_title("autocorrelation of the relative navigation error", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_vs_shared(d, path: Path) -> None:
    plt = _pyplot()
    rel = d["rel"]
    ok = np.all(np.isfinite(rel), axis=1)
    same = np.all(d["used"][:, 0] == d["used"][:, 1], axis=1)
    shared = d["counts"][:, 2]
    values = sorted(set(shared[ok].tolist()))
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True, gridspec_kw={"height_ratios": [3, 1.2]})
    width = 0.13
    for j, (label, cond, marker) in enumerate((("same set", same, "o"), ("sets differ", ~same, "s"))):
        for i, (axis, color) in enumerate(zip("RTN", ("tab:blue", "tab:green", "tab:purple"))):
            xs, ys = [], []
            for s in values:
                sel = ok & cond & (shared == s)
                if sel.sum() >= 30:
                    xs.append(s + (i - 1) * width + (j - 0.5) * 3.2 * width)
                    ys.append(np.sqrt(np.mean(rel[sel, i] ** 2)))
            ax.plot(xs, ys, marker, color=color, mfc="none" if j else color, ms=7,
                    label=f"{axis}, {label}")
        n = [np.sum(ok & cond & (shared == s)) for s in values]
        ax2.bar(np.array(values) + (j - 0.5) * 0.35, n, width=0.35, label=label, alpha=0.7)
    for i, axis in enumerate("RTN"):
        ax.axhline(TABLE2_GPS_STD_M[i], color=("tab:blue", "tab:green", "tab:purple")[i], lw=0.7, ls=":")
    ax.set_ylabel("RMS relative error (m)")
    ax.set_title("relative navigation error against the satellites both receivers use\n"
                 "(filled: both use the same set; open: the sets differ; dotted: Table 2)", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    ax2.set_yscale("log")
    ax2.set_ylabel("epochs")
    ax2.set_xlabel("satellites shared by the two solutions")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------- report
def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def write_markdown(stats: dict, sens: list, path: Path, *, run_dir: Path, scenario: str, days: float, sens_days: float) -> None:
    s = stats
    lines = [
        "# Measurement-level GNSS model: character over the recorded truth",
        "",
        f"Made by `python validation/gnss_measurement/characterize.py RUN_DIR --scenario {scenario}` "
        f"at commit {_git_commit()} on {date.today().isoformat()} ({cpu_name()}, {os.cpu_count()} logical CPUs, shared); "
        f"RUN_DIR from `taff run {scenario.replace('_gnss_measurement', '')} --out RUN_DIR` (its ECEF truth, {days:.1f} days, "
        f"{s['epochs']} epochs of 10 s). Docs: docs/gnss.md, \"Measurement model\".",
        "",
        "| figure | value | Table 2 GPS row |",
        "|---|---|---|",
        f"| relative error std R / T / N | {' / '.join(f'{x:.2f}' for x in s['relative_error_std_rtn_m'])} m | 13.3 / 5.6 / 5.1 m |",
        f"| ... ratio to Table 2 | {' / '.join(f'{x:.3f}' for x in s['relative_error_std_over_table2'])} | target within 15 % |",
        f"| relative error mean R / T / N | {' / '.join(f'{x:.2f}' for x in s['relative_error_mean_rtn_m'])} m | 0.0 / 0.1 / 0.1 m |",
        f"| chaser receiver error mean R / T / N | {' / '.join(f'{x:.2f}' for x in s['chaser_error_mean_rtn_m'])} m | |",
        f"| chaser receiver error std R / T / N | {' / '.join(f'{x:.2f}' for x in s['chaser_error_std_rtn_m'])} m | |",
        f"| chaser receiver error, 3D RMS | {s['chaser_error_3d_rms_m']:.2f} m | |",
        f"| satellites used (mean, leader / chaser) | {s['sats_used_mean'][0]:.2f} / {s['sats_used_mean'][1]:.2f} | |",
        f"| satellites shared (mean) | {s['shared_mean']:.2f} | |",
        f"| epochs whose two sets differ | {100 * s['epochs_with_different_sets_fraction']:.1f} % | |",
        f"| satellite-set changes (either receiver) | {s['set_changes_per_hour']:.1f} per hour | |",
        f"| PDOP 5 / 50 / 95 / 99 % | {' / '.join(f'{x:.2f}' for x in s['pdop_percentiles_5_50_95_99'])} | |",
        f"| invalid epochs (leader, chaser) | {s['invalid_epochs']['leader']}, {s['invalid_epochs']['chaser']} of {s['epochs']} | |",
        f"| autocorrelation at 10 / 60 / 120 s (R) | {s['autocorrelation_rtn']['r'][1]:.3f} / {s['autocorrelation_rtn']['r'][6]:.3f} / {s['autocorrelation_rtn']['r'][12]:.3f} | statistical model 0.762 / 0.331 / 0.122 |",
        f"| model cost (both receivers, Python) | {s['model_cost_ms_per_epoch']:.3f} ms per epoch | |",
        "",
        "RMS relative error by the number of satellites both solutions use:",
        "",
        "| shared satellites, sets | epochs | RMS R / T / N (m) |",
        "|---|---|---|",
    ]
    for key, v in s["rms_by_shared"].items():
        lines.append(f"| {key} | {v['epochs']} | {' / '.join(f'{x:.2f}' for x in v['rms_rtn_m'])} |")
    lines += [
        "",
        f"Sensitivity: the first {sens_days:g} day(s) of the same truth, one change at a time "
        "(relative error std R / T / N, m; ratio of R to the defaults' R):",
        "",
        "| change | std R / T / N (m) | R / R(defaults) |",
        "|---|---|---|",
    ]
    r0 = sens[0][1][0]
    for label, std in sens:
        lines.append(f"| {label} | {' / '.join(f'{x:.2f}' for x in std)} | {std[0] / r0:.2f} |")
    lines += ["", "![relative error, two hours](error_timeseries.png)", "",
              "![autocorrelation](autocorrelation.png)", "", "![against shared satellites](error_vs_shared.png)", ""]
    path.write_text("\n".join(lines))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--scenario", default="tandemx_n3_gnss_measurement")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent)
    ap.add_argument("--sensitivity-days", type=float, default=1.0)
    ap.add_argument("--window-start-s", type=float, default=86400.0, help="start of the plotted two hours")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    truth = load_truth(args.run_dir)
    config = gnss_config(args.scenario)
    d = drive(truth, config)
    stats = statistics(d)
    n_sens = int(round(args.sensitivity_days * 8640))
    sens = []
    for label, changes in SENSITIVITY:
        ds = drive(truth, gnss_config(args.scenario, **changes), n_sens)
        sens.append((label, np.nanstd(ds["rel"], axis=0).round(2).tolist()))
        print(f"{label}: {sens[-1][1]}", flush=True)
    stats["sensitivity_days"] = args.sensitivity_days
    stats["sensitivity_std_rtn_m"] = dict(sens)
    (args.out / "stats.json").write_text(json.dumps(stats, indent=1) + "\n")
    plot_timeseries(d, args.out / "error_timeseries.png", t0_s=args.window_start_s)
    plot_autocorrelation(stats, args.out / "autocorrelation.png", stat_tau_s=GnssConfig().gm_tau,
                         stat_white=GnssConfig().white_fraction)
    plot_vs_shared(d, args.out / "error_vs_shared.png")
    days = (d["t"][-1] - d["t"][0] + 10.0) / 86400.0
    write_markdown(stats, sens, args.out / "characterization.md", run_dir=args.run_dir, scenario=args.scenario,
                   days=days, sens_days=args.sensitivity_days)
    print(json.dumps({k: stats[k] for k in ("relative_error_std_rtn_m", "relative_error_std_over_table2",
                                            "epochs_with_different_sets_fraction", "model_cost_ms_per_epoch")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
