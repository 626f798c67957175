"""Plots of a run in the style of the paper's Fig. 7 (Da, phase of De, Du, maneuvers over time)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from master.results.summary import RTN, executed_maneuvers


def _ground_epochs_days(series: dict[str, np.ndarray]) -> list[float]:
    counts = series["leader_ground_man_count"] + series["chaser_ground_man_count"]
    k = np.flatnonzero(np.diff(counts, prepend=0.0) > 0)
    return sorted({round(float(series["leader_ground_man_epoch"][i] if series["leader_ground_man_count"][i] > 0 else series["chaser_ground_man_epoch"][i]) / 86400.0, 4) for i in k})


def _pyplot():
    """matplotlib's pyplot on the file-only Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, ax, path: Path, title: str) -> Path:
    """Legend on the first panel, the title, and the PNG."""
    ax[0].legend(loc="upper right", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return Path(path)


def plot_fig7(series: dict[str, np.ndarray], path: Path, *, title: str = "") -> Path:
    """Fig. 7-style panels: a) Da, b) phase of De, c) a Du, d) tangential maneuvers; dashed: ground maneuvers."""
    plt = _pyplot()
    t = series["time"] / 86400.0
    fig, ax = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
    ax[0].plot(t, series["roe_true_da"], lw=0.6, label="true (osculating)")
    ax[0].plot(t, series["roe_est_da"], lw=0.6, alpha=0.7, label="estimated")
    if "roe_mean_true_da" in series:
        ax[0].plot(t, series["roe_mean_true_da"], lw=0.6, alpha=0.8, label="true (mean)")
    ax[0].set_ylabel("Δa [m]")
    phase_true = np.degrees(np.arctan2(series["roe_true_dey"], series["roe_true_dex"]))
    phase_est = np.degrees(np.arctan2(series["roe_est_dey"], series["roe_est_dex"]))
    ax[1].plot(t, phase_true, lw=0.6, label="true")
    ax[1].plot(t, phase_est, lw=0.6, alpha=0.7, label="estimated")
    ax[1].set_ylabel("phase of Δe [deg]")
    ax[2].plot(t, series["roe_true_du"], lw=0.6, label="true (osculating)")
    ax[2].plot(t, series["roe_est_du"], lw=0.6, alpha=0.7, label="estimated")
    if "roe_mean_true_du" in series:
        ax[2].plot(t, series["roe_mean_true_du"], lw=0.6, alpha=0.8, label="true (mean)")
    ax[2].set_ylabel("aΔu [m]")
    man = executed_maneuvers(series)
    if man:
        ax[3].stem([m["epoch_s"] / 86400.0 for m in man], [1000.0 * m["dv_rtn"][1] for m in man], markerfmt=".", basefmt=" ")
    ax[3].set_ylabel("δv_T [mm/s]")
    ax[3].set_xlabel("time [days]")
    for a in ax:
        for d in _ground_epochs_days(series):
            a.axvline(d, ls="--", color="gray", lw=0.8)
        a.grid(alpha=0.3)
    return _save(fig, ax, path, title)


def plot_errors(series: dict[str, np.ndarray], path: Path, *, title: str = "") -> Path:
    """Relative-position errors over time: GPS, filtered and control, R/T/N (Table 2's quantities)."""
    plt = _pyplot()
    t = series["time"] / 86400.0
    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for k, c in enumerate(RTN):
        ax[k].plot(t, series[f"gps_err_{c}"], lw=0.3, color="lightgray", label="GPS")
        ax[k].plot(t, series[f"filt_err_{c}"], lw=0.6, label="filtered")
        ax[k].plot(t, series[f"ctrl_err_{c}"], lw=0.6, label="control")
        ax[k].set_ylabel(f"{'RTN'[k]} error [m]")
        ax[k].grid(alpha=0.3)
    ax[-1].set_xlabel("time [days]")
    return _save(fig, ax, path, title)


def plot_fig8(timing: dict[str, np.ndarray], path: Path, *, title: str = "", paper_s: float = 0.014) -> Path:
    """The paper's Fig. 8 for this run: the flight software's execution time per call over the run (ms), its mean, the paper's 14 ms."""
    plt = _pyplot()
    t_days = timing["time"] / 86400.0
    ms = timing["fsw_cpu_time"] * 1e3
    fig, ax = plt.subplots(1, 1, figsize=(9, 3.5))
    ax.plot(t_days, ms, ".", ms=1.5, color="tab:blue", label="this run, per call")
    if ms.size:
        ax.axhline(float(np.nanmean(ms)), color="tab:blue", lw=1, ls="--", label=f"mean {np.nanmean(ms):.3f} ms")
    ax.axhline(paper_s * 1e3, color="tab:red", lw=1, label=f"paper, 24 MHz LEON-3: {paper_s * 1e3:g} ms")
    ax.set_yscale("log")
    ax.set_xlabel("time (days)")
    ax.set_ylabel("execution time per call (ms)")
    ax.grid(True, which="both", alpha=0.3)
    return _save(fig, [ax], path, title)
