"""The files of a Monte Carlo campaign and its summary: distributions, worst runs, histograms.

Reads only what the runs left on disk (each run's ``summary.json`` and ``run.json`` under
``DIR/runs/run_XXXX/``) and writes ``campaign.json``, ``campaign.md`` and ``hist_*.png``
(:func:`summarize_campaign`).
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fmu_support.interface import RTN
from master.experiment.plan import RunPlan
from master.reports.run_report import PAPER
from master.results.provenance import shown_path
from master.results.summary import write_summary

RUNS_SUBDIR = "runs"
INDEX_NAME = "campaign_index.json"


def run_name(index: int) -> str:
    return f"run_{index:04d}"


def write_json(path: Path, data: Any) -> None:
    """Atomic: a reader (or a resumed campaign) never sees half a file."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    write_summary(tmp, data)  # same JSON conventions as summary.json (NaN -> null)
    os.replace(tmp, path)


def read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def now_utc() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


METRICS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    *((f"navigation_rms.{c}", ("navigation_rms", c), "m") for c in ("da", "de", "di", "du")),
    *((f"navigation_rms_mean_truth.{c}", ("navigation_rms_mean_truth", c), "m") for c in ("da", "de", "di", "du")),
    *((f"{row}.{c}.{stat}", ("relative_position_error", row, c, k), "m")
      for row in ("gps", "filtered", "control") for c in RTN for k, stat in ((0, "mean"), (1, "std"))),
    *((f"maneuvers.{k}", ("maneuvers", k), u) for k, u in (("count", "1"), ("dv_mean", "m/s"), ("dv_max", "m/s"), ("dv_total", "m/s"), ("dv_per_day", "m/s/day"))),
    ("filter_convergence_time_s", ("filter_convergence_time_s",), "s"),
    ("wall_time_s", ("wall_time_s",), "s"),
)
"""Every figure whose distribution the campaign summary gives: name, path in summary.json, unit."""

PERCENTILES = (5, 50, 95)

WORST_BY = (
    ("control along-track RMS", "m", lambda s: math.hypot(*s["relative_position_error"]["control"]["t"])),
    ("control radial RMS", "m", lambda s: math.hypot(*s["relative_position_error"]["control"]["r"])),
    ("navigation RMS aDu", "m", lambda s: s["navigation_rms"]["du"]),
    ("dv total", "m/s", lambda s: s["maneuvers"]["dv_total"]),
)
"""Criteria of the worst-runs lists (largest first); RMS = hypot(mean, std) of the run's error."""


def _get(summary: dict, path: tuple) -> float:
    x: Any = summary
    for p in path:
        if x is None:
            return math.nan
        x = x[p] if isinstance(p, int) else x.get(p)
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) else math.nan


def distribution(values: Sequence[float]) -> dict:
    """n, mean, sample std (ddof 1), percentiles 5/50/95 (numpy linear), min and max of the finite values."""
    x = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    if x.size == 0:
        return {"n": 0, "mean": None, "std": None, **{f"p{p}": None for p in PERCENTILES}, "min": None, "max": None}
    pct = np.percentile(x, PERCENTILES)
    return {"n": int(x.size), "mean": float(x.mean()), "std": float(x.std(ddof=1)) if x.size > 1 else None,
            **{f"p{p}": float(v) for p, v in zip(PERCENTILES, pct)}, "min": float(x.min()), "max": float(x.max())}


def load_runs(out_dir: Path, runs: int) -> list[dict]:
    """Per-run records from disk: name, seed, status, message, summary (None when never run)."""
    records = []
    for i in range(runs):
        name = run_name(i)
        run_dir = Path(out_dir) / RUNS_SUBDIR / name
        s = read_json(run_dir / "summary.json")
        meta = read_json(run_dir / "run.json") or {}
        records.append({"name": name, "index": i, "seed": (s or {}).get("seed", meta.get("seed")),
                        "status": (s or {}).get("status", "missing"), "message": (s or {}).get("message", ""), "summary": s,
                        "dispersed": meta.get("dispersed", {})})
    return records


def summarize_campaign(out_dir: str | Path, *, runs: int, plan: RunPlan, command: str = "", worst: int = 5,
                       execution: dict | None = None) -> dict:
    """campaign.json, campaign.md and the histograms of DIR, from the per-run summary.json files.

    Distributions are over the completed runs only; failed and missing runs are listed.
    ``execution``: how the call that wrote it ran (:func:`master.campaigns.montecarlo.execution_record`).
    """
    out = Path(out_dir)
    records = load_runs(out, runs)
    done = [r for r in records if r["status"] == "completed"]
    metrics = {name: {"unit": unit, **distribution([_get(r["summary"], path) for r in done])} for name, path, unit in METRICS}
    worst_runs = {}
    for label, unit, key in WORST_BY:
        scored = []
        for r in done:
            try:
                v = float(key(r["summary"]))
            except (TypeError, KeyError):
                continue
            if math.isfinite(v):
                scored.append({"name": r["name"], "seed": r["seed"], "value": v})
        worst_runs[label] = {"unit": unit, "runs": sorted(scored, key=lambda e: -e["value"])[:worst]}
    scenario = plan.scenario
    campaign = {
        "scenario": scenario.name,
        "source": shown_path(scenario.source),
        "base_seed": scenario.seed,
        "days": scenario.days,
        "control_period_orbits": plan.control_period_orbits,
        "montecarlo": dict(scenario.montecarlo),
        "command": command,
        "written_utc": now_utc(),
        "runs": runs,
        "completed": len(done),
        "failed": [{"name": r["name"], "seed": r["seed"], "status": r["status"], "message": r["message"]} for r in records if r["status"] not in ("completed", "missing")],
        "missing": [r["name"] for r in records if r["status"] == "missing"],
        "statistics": "mean, sample std (ddof 1), numpy linear percentiles over the completed runs",
        "metrics": metrics,
        "worst_runs": worst_runs,
        "run_seeds": {r["name"]: r["seed"] for r in records},
        "execution": dict(execution or {}),
    }
    write_json(out / "campaign.json", campaign)
    plots = _plot_histograms(out, done)
    (out / "campaign.md").write_text(_campaign_markdown(campaign, plots))
    return json.loads((out / "campaign.json").read_text())


_HIST_FIGURES = (
    ("hist_table1.png", "Table 1: navigation RMS (m); top: against the osculating truth, bottom: against the mean truth",
     [[f"{table}.{c}" for c in ("da", "de", "di", "du")] for table in ("navigation_rms", "navigation_rms_mean_truth")]),
    ("hist_table2_std.png", "Table 2: relative-position error, 1-sigma of each run (m)",
     [[f"{row}.{c}.std" for c in RTN] for row in ("gps", "filtered", "control")]),
    ("hist_table2_mean.png", "Table 2: relative-position error, mean of each run (m)",
     [[f"{row}.{c}.mean" for c in RTN] for row in ("gps", "filtered", "control")]),
    ("hist_dv.png", "Maneuvers", [["maneuvers.count", "maneuvers.dv_mean", "maneuvers.dv_max", "maneuvers.dv_total"]]),
)


def _plot_histograms(out: Path, done: list[dict]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = {name: path for name, path, _ in METRICS}
    scale = {"maneuvers.dv_mean": 1e3, "maneuvers.dv_max": 1e3, "maneuvers.dv_total": 1e3}
    written = []
    for filename, title, grid in _HIST_FIGURES:
        rows, cols = len(grid), len(grid[0])
        fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
        for i, row in enumerate(grid):
            for j, metric in enumerate(row):
                ax = axes[i][j]
                x = np.array([_get(r["summary"], paths[metric]) for r in done], dtype=float) * scale.get(metric, 1.0)
                x = x[np.isfinite(x)]
                if x.size:
                    ax.hist(x, bins=min(20, max(5, x.size // 3)), color="tab:blue", alpha=0.8)
                    for p, ls in zip(np.percentile(x, PERCENTILES), (":", "-", ":")):
                        ax.axvline(p, color="k", ls=ls, lw=0.8)
                unit = " (mm/s)" if metric in scale else ""
                ax.set_title(metric + unit, fontsize=8)
                ax.tick_params(labelsize=7)
        fig.suptitle(f"{title}: {len(done)} runs; lines: p5, p50, p95", fontsize=9)
        fig.tight_layout()
        fig.savefig(out / filename, dpi=90)
        plt.close(fig)
        written.append(filename)
    return written


def _execution_lines(e: dict) -> list[str]:
    if not e:
        return []
    return [f"- this call ran {e['runs_executed']} runs ({e['runs_skipped']} found completed and kept) in {e['runs_phase_s']:.0f} s of wall"
            f" time (first submission to last result) on {e['workers']} worker processes; machine: {e['machine']}"]


def _fmt(v, scale=1.0, digits=2) -> str:
    return "n/a" if v is None else f"{v * scale:.{digits}f}"


def _campaign_markdown(c: dict, plots: list[str]) -> str:
    n_orb = c["control_period_orbits"]
    paper = {f"{table}.{k}": f"{v}" for k, v in PAPER["navigation_rms"].items() for table in ("navigation_rms", "navigation_rms_mean_truth")}
    for row, table in (("gps", PAPER["gps"]), ("filtered", PAPER["filtered"]), ("control", PAPER["control"].get(n_orb, {}))):
        for axis, (mean, std) in table.items():
            paper[f"{row}.{axis}.mean"], paper[f"{row}.{axis}.std"] = f"{mean}", f"{std}"
    lines = [
        f"# Monte Carlo campaign: {c['scenario']}",
        "",
        f"- command: `{c['command']}`" if c["command"] else "- command: (library call)",
        f"- scenario: {c['source'] or c['scenario']}, {c['days']:g} days, N = {n_orb}, base seed {c['base_seed']}",
        f"- dispersions (`[montecarlo]`): {', '.join(f'{k} = {v:g}' for k, v in c['montecarlo'].items()) or 'none (seeds only)'}",
        f"- runs: {c['runs']}, completed {c['completed']}, failed {len(c['failed'])}, missing {len(c['missing'])}",
        f"- written {c['written_utc']}; {c['statistics']}; seeds of every run in campaign.json",
        *_execution_lines(c.get("execution") or {}),
        "",
        "## Distributions over the runs",
        "",
        "Each run's figure is that of its summary.json (Table 1: RMS of the run; Table 2: mean and 1-sigma of the run's error);"
        " the columns give its distribution over the runs.",
        "",
        "| figure | unit | paper | n | mean | std | p5 | p50 | p95 | max |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, m in c["metrics"].items():
        scale, unit = (1e3, "mm/s") if m["unit"] == "m/s" else ((1e3, "mm/s/day") if m["unit"] == "m/s/day" else (1.0, m["unit"]))
        cells = [_fmt(m[k], scale) for k in ("mean", "std", "p5", "p50", "p95", "max")]
        lines.append(f"| {name} | {unit} | {paper.get(name, '')} | {m['n']} | " + " | ".join(cells) + " |")
    lines += ["", "## Worst runs", ""]
    for label, w in c["worst_runs"].items():
        scale, unit = (1e3, "mm/s") if w["unit"] == "m/s" else (1.0, w["unit"])
        lines.append(f"- {label} ({unit}): " + (", ".join(f"{e['name']} (seed {e['seed']}) {e['value'] * scale:.2f}" for e in w["runs"]) or "none"))
    lines += ["", "## Failed runs", ""]
    lines += [f"- {f['name']} (seed {f['seed']}): {f['status']}: {f['message']}" for f in c["failed"]] or ["none"]
    if c["missing"]:
        lines += ["", f"Missing (not run yet: resume with the same command): {', '.join(c['missing'])}"]
    lines += ["", "## Histograms", "", *(f"![{p}]({p})" for p in plots), ""]
    return "\n".join(lines)


__all__ = ["INDEX_NAME", "METRICS", "PERCENTILES", "RUNS_SUBDIR", "distribution", "load_runs", "now_utc", "read_json",
           "run_name", "summarize_campaign", "write_json"]
