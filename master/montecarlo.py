"""Monte Carlo campaigns (``taff montecarlo``): M runs of one scenario on Dask distributed.

Run ``i`` (``run_0000`` ... ) gets its own seed, derived deterministically from the scenario
seed and ``i`` (:func:`run_seed`), which seeds the orbit unit (thruster errors) and the gnss
unit (navigation errors) as ``taff run`` would, and a dispersion of the parameters the
scenario's ``[montecarlo]`` section names (:func:`disperse`, drawn from the run seed alone, so
a run is reproducible from its seed and its ``scenario.toml``).

``[montecarlo]`` keys (all optional; 0 or absent: not dispersed; z is a standard normal draw,
one per slot, drawn in a fixed order whether the key is set or not, so that setting one key
leaves the other draws unchanged):

| key | range | effect on run i |
|---|---|---|
| ``roe0_sigma_m`` | 0..1000 m | each of the six initial ROE ``roe0_*`` + sigma z (m): an initial formation-acquisition error |
| ``ballistic_sigma`` | 0..0.5 | each satellite's ``<who>_cd`` x (1 + sigma z), independently: the ballistic coefficients and their difference (differential drag) |
| ``srp_sigma`` | 0..0.5 | each satellite's ``<who>_cr`` x (1 + sigma z), independently |
| ``thrust_n_sigma`` | 0..0.5 | the cold-gas thrust level ``thrust_n`` x (1 + sigma z) (burn length) |
| ``thrust_error_scale_sigma`` | 0..1 | ``thrust_mag_sigma`` and ``thrust_dir_sigma_deg`` x exp(sigma z): the thruster's error level |
| ``gps_sigma_scale_sigma`` | 0..1 | ``pos_sigma_rel_rtn_{r,t,n}`` x exp(sigma z): the GNSS noise level |

A factor 1 + sigma z is clipped to the scenario schema's range of the key it multiplies.
Values the scenario leaves out are dispersed about the unit's default.

Execution: a :class:`dask.distributed.LocalCluster` of W single-threaded worker *processes* by
default (the pythonfmu FMUs of one process share one interpreter, so runs need processes, not
threads), or an existing scheduler (``--scheduler tcp://host:8786``).  Each run instantiates its
own three FMUs in its worker (``master.cosim.run_scenario``); a worker builds any FMU that is
missing or stale (``master.build.ensure_built``, file-locked), so the project must be installed
on every worker (``pip install -e .`` of the same commit; the same Python and packages).  On a
remote cluster the run directories are written by the workers at the same path: give ``--out``
on a shared file system to get the time series back; the summaries come back to the client in
any case and are written by it.

What a campaign leaves in DIR:

- ``runs/run_XXXX/``: ``scenario.toml`` (the run's dispersed scenario, ``taff run`` can replay
  it), ``timeseries.csv`` and ``summary.json`` (as ``taff run``), ``run.json`` (seed, dispersed
  values, status, message), written as each run finishes;
- ``campaign_index.json``: the campaign (scenario, base seed, days, dispersions) and every
  finished run's status, rewritten after each run;
- ``campaign.json``, ``campaign.md``, ``hist_*.png``: the distributions (:func:`summarize_campaign`).

Resume: a run whose ``summary.json`` says ``completed`` (with the expected seed) is not redone;
failed, interrupted or missing runs are.  A failing run is reported with its seed and does not
stop the others.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import json
import math
import os
import socket
import sys
import time
import uuid
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from master.scenario import INT_MAX, SCHEMA, Scenario

RUNS_SUBDIR = "runs"
INDEX_NAME = "campaign_index.json"
DISPERSION_STREAM = 0x4D43
"""Spawn key of the dispersion random stream of a run (the FMUs use the run seed itself)."""

_ROE = ("da", "dex", "dey", "dix", "diy", "du")
_WHO = ("leader", "chaser")
_RTN = ("r", "t", "n")


class CampaignError(RuntimeError):
    """A campaign cannot start (e.g. DIR holds a different campaign); one line."""


def run_name(index: int) -> str:
    return f"run_{index:04d}"


def run_seed(base_seed: int, index: int) -> int:
    """Seed of run ``index`` of a campaign of a scenario with seed ``base_seed`` (0..2**31-2).

    numpy's SeedSequence with the run index as spawn key: independent streams per run, the same
    seed for the same (base_seed, index) on every machine and numpy version.
    """
    state = np.random.SeedSequence(entropy=int(base_seed), spawn_key=(int(index),)).generate_state(1, dtype=np.uint32)[0]
    return int(state) % INT_MAX


def _unit_default(unit: str, key: str) -> float:
    """The value a unit takes for ``key`` when the scenario leaves it out."""
    if unit == "orbit":
        from orbit_fmu.config import OrbitConfig

        cfg = OrbitConfig()
        who, _, rest = key.partition("_")
        if who in _WHO and rest in ("cd", "cr", "mass", "drag_area", "srp_area"):
            return float(getattr(getattr(cfg, who), rest))
        return float(getattr(cfg, key))
    if unit == "gnss":
        from gnss_fmu.config import GnssConfig

        return float(getattr(GnssConfig(), key))
    raise ValueError(f"no defaults for unit {unit!r}")


def _clip(section: str, key: str, value: float) -> float:
    spec = SCHEMA[section][key]
    lo = -math.inf if spec.lo is None else spec.lo
    hi = math.inf if spec.hi is None else spec.hi
    return float(min(max(value, lo), hi))


def disperse(scenario: Scenario, index: int) -> tuple[Scenario, dict[str, dict[str, float]]]:
    """Run ``index``'s scenario: its seed, and its parameters dispersed as ``[montecarlo]`` says.

    Returns the scenario and the dispersed values ``{unit: {key: value}}`` (only the dispersed
    keys).  Explicit ``seed`` parameters of the orbit and gnss sections are dropped so that both
    units take theirs from the run seed.
    """
    seed = run_seed(scenario.seed, index)
    mc = scenario.montecarlo
    z = np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(DISPERSION_STREAM,))).standard_normal(13)
    orbit = {k: v for k, v in scenario.orbit.items() if k != "seed"}
    gnss = {k: v for k, v in scenario.gnss.items() if k != "seed"}
    changed: dict[str, dict[str, float]] = {"orbit": {}, "gnss": {}}

    def base(unit: str, params: dict, key: str) -> float:
        return float(params[key]) if key in params else _unit_default(unit, key)

    def put(unit: str, params: dict, key: str, value: float) -> None:
        params[key] = _clip(unit, key, value)
        changed[unit][key] = params[key]

    # slot order is fixed: roe0 (6), cd (2), cr (2), thrust_n (1), thruster error scale (1), gps scale (1)
    sigma = mc.get("roe0_sigma_m", 0.0)
    if sigma > 0.0:
        for c, zk in zip(_ROE, z[0:6]):
            put("orbit", orbit, f"roe0_{c}", base("orbit", orbit, f"roe0_{c}") + sigma * zk)
    for key, slots in (("ballistic_sigma", (6, 7)), ("srp_sigma", (8, 9))):
        sigma = mc.get(key, 0.0)
        if sigma > 0.0:
            q = "cd" if key == "ballistic_sigma" else "cr"
            for who, k in zip(_WHO, slots):
                put("orbit", orbit, f"{who}_{q}", base("orbit", orbit, f"{who}_{q}") * (1.0 + sigma * z[k]))
    sigma = mc.get("thrust_n_sigma", 0.0)
    if sigma > 0.0:
        put("orbit", orbit, "thrust_n", base("orbit", orbit, "thrust_n") * (1.0 + sigma * z[10]))
    sigma = mc.get("thrust_error_scale_sigma", 0.0)
    if sigma > 0.0:
        f = math.exp(sigma * z[11])
        for key in ("thrust_mag_sigma", "thrust_dir_sigma_deg"):
            put("orbit", orbit, key, base("orbit", orbit, key) * f)
    sigma = mc.get("gps_sigma_scale_sigma", 0.0)
    if sigma > 0.0:
        f = math.exp(sigma * z[12])
        for c in _RTN:
            key = f"pos_sigma_rel_rtn_{c}"
            put("gnss", gnss, key, base("gnss", gnss, key) * f)
    run = dataclasses.replace(scenario, seed=seed, orbit=orbit, gnss=gnss)
    return run, {u: d for u, d in changed.items() if d}


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign, as sent to a worker (picklable)."""

    index: int
    name: str
    seed: int
    scenario: Scenario
    out_dir: str
    dispersed: dict = field(default_factory=dict)


def execute_run(spec: RunSpec) -> dict:
    """Worker side: run one scenario into its directory; never raises (a failure is a record).

    Runs in a Dask worker process; the FMUs are built there if missing (``ensure_built``) and
    instantiated for this run only (``run_scenario`` frees them on every path).
    """
    from master.cosim import run_scenario

    where = f"{socket.gethostname()}:{os.getpid()}"
    t0 = time.perf_counter()
    try:
        result = run_scenario(spec.scenario, Path(spec.out_dir), quiet=True)
        summary, status = result.summary, result.status
    except Exception as exc:  # a defect of the master or a build failure: this run failed, the campaign goes on
        status = "failed"
        summary = {"scenario": spec.scenario.name, "status": status, "seed": spec.seed, "message": f"{type(exc).__name__}: {exc}"}
    return {"index": spec.index, "name": spec.name, "seed": spec.seed, "status": status, "message": summary.get("message", ""),
            "wall_time_s": time.perf_counter() - t0, "worker": where, "summary": summary}


def prepare_worker() -> dict:
    """Worker side, once per worker before the runs: build or check the FMUs (``client.run``)."""
    from master.build import UNITS, ensure_built

    return {name: str(ensure_built(name)) for name in UNITS}


# --------------------------------------------------------------------------------------------
# files


def _write_json(path: Path, data: Any) -> None:
    """Atomic: a reader (or a resumed campaign) never sees half a file."""
    from master.results import write_summary

    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    write_summary(tmp, data)  # same JSON conventions as summary.json (NaN -> null)
    os.replace(tmp, path)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if not isinstance(v, float) or math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    return json.dumps(str(v))


def scenario_toml(scenario: Scenario, *, comment: str = "") -> str:
    """The scenario as a TOML file ``load_scenario`` reads back (no ``[montecarlo]``: one run)."""
    lines = [f"# {line}" for line in comment.splitlines()] + ["[scenario]"]
    lines += [f"name = {_toml_value(scenario.name)}", f"description = {_toml_value(scenario.description)}",
              f"days = {_toml_value(float(scenario.days))}", f"seed = {scenario.seed}"]
    for section in ("orbit", "gnss", "taff", "telecommands", "ground"):
        body = getattr(scenario, section)
        if body:
            lines += ["", f"[{section}]", *(f"{k} = {_toml_value(v)}" for k, v in body.items())]
    return "\n".join(lines) + "\n"


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _fingerprint(scenario: Scenario) -> dict:
    """What must match for a DIR to be resumed: the scenario's content, not its file."""
    return {"scenario": scenario.name, "base_seed": scenario.seed, "days": scenario.days,
            "montecarlo": dict(sorted(scenario.montecarlo.items())),
            "parameters": {s: dict(sorted(getattr(scenario, s).items())) for s in ("orbit", "gnss", "taff", "telecommands", "ground")}}


def is_completed(run_dir: Path, seed: int) -> bool:
    """Whether a run directory holds a finished run of this seed (its summary says completed)."""
    s = _read_json(run_dir / "summary.json")
    return bool(s) and s.get("status") == "completed" and s.get("seed") == seed


# --------------------------------------------------------------------------------------------
# the campaign


@dataclass
class CampaignResult:
    out_dir: Path
    runs: int
    status: str
    """``completed`` (every run finished, some may have failed) or ``interrupted``."""
    executed: list[str] = field(default_factory=list)
    """Runs executed by this call (not skipped)."""
    skipped: list[str] = field(default_factory=list)
    """Runs found completed on disk and not redone."""
    failed: list[dict] = field(default_factory=list)
    """``{"name", "seed", "message"}`` of each run that failed."""
    campaign: dict = field(default_factory=dict)
    """The content of campaign.json."""
    runs_phase_s: float = 0.0
    """Wall time from the first submission to the last result (0 when nothing was run), s."""
    summary_phase_s: float = 0.0
    """Wall time of writing the campaign summary and its plots, s."""


@contextlib.contextmanager
def dask_client(*, workers: int = 2, scheduler: str | None = None) -> Iterator[Any]:
    """A Dask client: on an existing scheduler, or on a new LocalCluster of ``workers`` processes."""
    import logging

    import dask
    from dask.distributed import Client, LocalCluster

    # a run that kills its worker is retried at most once, then reported as failed
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        if scheduler:
            client = Client(scheduler, timeout="30s")
            try:
                yield client
            finally:
                client.close()
            return
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
        try:
            client = Client(cluster)
            try:
                yield client
            finally:
                client.close()
        finally:
            cluster.close()


def run_campaign(
    scenario: Scenario,
    out_dir: str | Path,
    *,
    runs: int,
    workers: int = 2,
    scheduler: str | None = None,
    client: Any = None,
    progress: bool = True,
    command: str = "",
    overrides: Mapping[int, Mapping[str, Mapping[str, Any]]] | None = None,
) -> CampaignResult:
    """Run (or resume) a campaign of ``runs`` runs of ``scenario`` into ``out_dir``.

    ``client``: an existing ``dask.distributed.Client`` to use (else one is made from
    ``scheduler`` or a LocalCluster of ``workers`` processes).  ``overrides`` is a test hook:
    ``{run index: {unit section: {key: value}}}`` forced into those runs' parameters after the
    dispersion, unvalidated (e.g. ``{2: {"taff": {"max_dv": -1.0}}}`` makes run 2 fail).
    """
    if runs < 1:
        raise CampaignError(f"--runs must be >= 1, got {runs}")
    out = Path(out_dir)
    runs_dir = out / RUNS_SUBDIR
    runs_dir.mkdir(parents=True, exist_ok=True)
    index_path = out / INDEX_NAME
    fingerprint = _fingerprint(scenario)
    index = _read_json(index_path)
    if index is not None and index.get("fingerprint") != fingerprint:
        raise CampaignError(f"{out} holds a campaign of another scenario or dispersion ({index.get('fingerprint', {}).get('scenario')}); "
                            "use another --out, or delete it")
    if index is None:
        index = {"fingerprint": fingerprint, "source": scenario.source, "created_utc": _now(), "runs": {}}
    index["runs_requested"] = max(int(index.get("runs_requested", 0)), runs)
    index["command"] = command or index.get("command", "")

    specs, skipped = [], []
    for i in range(runs):
        name = run_name(i)
        run_scn, dispersed = disperse(scenario, i)
        for section, values in (overrides or {}).get(i, {}).items():
            run_scn = dataclasses.replace(run_scn, **{section: {**getattr(run_scn, section), **values}})
            dispersed = {**dispersed, section: {**dispersed.get(section, {}), **values}}
        run_dir = runs_dir / name
        if is_completed(run_dir, run_scn.seed):
            skipped.append(name)
            continue
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "summary.json").unlink(missing_ok=True)
        (run_dir / "scenario.toml").write_text(scenario_toml(
            run_scn, comment=f"{name} of a campaign of {scenario.source or scenario.name}, seed {run_scn.seed}\nreplay: taff run {run_dir / 'scenario.toml'}"))
        specs.append(RunSpec(index=i, name=name, seed=run_scn.seed, scenario=run_scn, out_dir=str(run_dir.resolve()), dispersed=dispersed))

    result = CampaignResult(out_dir=out, runs=runs, status="completed", skipped=skipped)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=runs, initial=len(skipped), unit="run", desc="campaign", file=sys.stderr, dynamic_ncols=True)
        bar.set_postfix_str("failed 0", refresh=True)
    try:
        if specs:
            with contextlib.ExitStack() as stack:
                if client is None:
                    client = stack.enter_context(dask_client(workers=workers, scheduler=scheduler))
                t0 = time.perf_counter()
                try:
                    _submit_and_collect(client, specs, index, index_path, result, bar)
                finally:
                    result.runs_phase_s = time.perf_counter() - t0
    except KeyboardInterrupt:
        result.status = "interrupted"
    finally:
        if bar is not None:
            bar.close()
        _write_json(index_path, index)
    t0 = time.perf_counter()
    result.campaign = summarize_campaign(out, runs=runs, scenario=scenario, command=command)
    result.summary_phase_s = time.perf_counter() - t0
    return result


def _submit_and_collect(client, specs: Sequence[RunSpec], index: dict, index_path: Path, result: CampaignResult, bar) -> None:
    from dask.distributed import as_completed

    with contextlib.suppress(Exception):  # best effort: a worker that joins later builds on its first run
        client.run(prepare_worker)
    token = uuid.uuid4().hex[:8]
    by_key = {}
    futures = []
    for spec in specs:
        fut = client.submit(execute_run, spec, key=f"taff-mc-{token}-{spec.name}", pure=False)
        by_key[fut.key] = spec
        futures.append(fut)
    try:
        for fut in as_completed(futures):
            spec = by_key[fut.key]
            try:
                record = fut.result()
            except Exception as exc:  # the worker died (e.g. a crash inside an FMU) or the task was lost
                record = {"index": spec.index, "name": spec.name, "seed": spec.seed, "status": "failed",
                          "message": f"worker lost: {type(exc).__name__}: {exc}", "wall_time_s": None, "worker": None,
                          "summary": {"scenario": spec.scenario.name, "status": "failed", "seed": spec.seed,
                                      "message": f"worker lost: {type(exc).__name__}: {exc}"}}
            _record(spec, record, index, index_path, result, bar)
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"failed {len(result.failed)}", refresh=True)
    except KeyboardInterrupt:
        for fut in futures:
            fut.cancel()
        raise


def _record(spec: RunSpec, record: dict, index: dict, index_path: Path, result: CampaignResult, bar=None) -> None:
    run_dir = Path(spec.out_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    summary = dict(record["summary"])
    summary.setdefault("seed", spec.seed)
    _write_json(run_dir / "summary.json", summary)
    entry = {"index": spec.index, "seed": spec.seed, "status": record["status"], "message": record["message"],
             "wall_time_s": record["wall_time_s"], "worker": record["worker"], "dispersed": spec.dispersed, "finished_utc": _now()}
    _write_json(run_dir / "run.json", {"name": spec.name, **entry})
    index["runs"][spec.name] = entry
    _write_json(index_path, index)
    result.executed.append(spec.name)
    if record["status"] != "completed":
        result.failed.append({"name": spec.name, "seed": spec.seed, "message": record["message"]})
        line = f"taff montecarlo: {spec.name} (seed {spec.seed}) {record['status']}: {record['message']}"
        if bar is not None:
            bar.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr)


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


# --------------------------------------------------------------------------------------------
# the campaign summary

METRICS: tuple[tuple[str, tuple[str, ...], str], ...] = (
    *((f"navigation_rms.{c}", ("navigation_rms", c), "m") for c in ("da", "de", "di", "du")),
    *((f"{row}.{c}.{stat}", ("relative_position_error", row, c, k), "m")
      for row in ("gps", "filtered", "control") for c in _RTN for k, stat in ((0, "mean"), (1, "std"))),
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
        s = _read_json(run_dir / "summary.json")
        meta = _read_json(run_dir / "run.json") or {}
        records.append({"name": name, "index": i, "seed": (s or {}).get("seed", meta.get("seed")),
                        "status": (s or {}).get("status", "missing"), "message": (s or {}).get("message", ""), "summary": s,
                        "dispersed": meta.get("dispersed", {})})
    return records


def summarize_campaign(out_dir: str | Path, *, runs: int, scenario: Scenario, command: str = "", worst: int = 5) -> dict:
    """campaign.json, campaign.md and the histograms of DIR, from the per-run summary.json files.

    Distributions are over the completed runs only; failed and missing runs are listed.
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
    campaign = {
        "scenario": scenario.name,
        "source": scenario.source,
        "base_seed": scenario.seed,
        "days": scenario.days,
        "control_period_orbits": scenario.control_period_orbits,
        "montecarlo": dict(scenario.montecarlo),
        "command": command,
        "written_utc": _now(),
        "runs": runs,
        "completed": len(done),
        "failed": [{"name": r["name"], "seed": r["seed"], "status": r["status"], "message": r["message"]} for r in records if r["status"] not in ("completed", "missing")],
        "missing": [r["name"] for r in records if r["status"] == "missing"],
        "statistics": "mean, sample std (ddof 1), numpy linear percentiles over the completed runs",
        "metrics": metrics,
        "worst_runs": worst_runs,
        "run_seeds": {r["name"]: r["seed"] for r in records},
    }
    _write_json(out / "campaign.json", campaign)
    plots = _plot_histograms(out, done)
    (out / "campaign.md").write_text(_campaign_markdown(campaign, plots))
    return json.loads((out / "campaign.json").read_text())


_HIST_FIGURES = (
    ("hist_table1.png", "Table 1: navigation RMS (m)", [[f"navigation_rms.{c}" for c in ("da", "de", "di", "du")]]),
    ("hist_table2_std.png", "Table 2: relative-position error, 1-sigma of each run (m)",
     [[f"{row}.{c}.std" for c in _RTN] for row in ("gps", "filtered", "control")]),
    ("hist_table2_mean.png", "Table 2: relative-position error, mean of each run (m)",
     [[f"{row}.{c}.mean" for c in _RTN] for row in ("gps", "filtered", "control")]),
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


def _fmt(v, scale=1.0, digits=2) -> str:
    return "n/a" if v is None else f"{v * scale:.{digits}f}"


def _campaign_markdown(c: dict, plots: list[str]) -> str:
    from master.report import PAPER

    n_orb = c["control_period_orbits"]
    paper = {f"navigation_rms.{k}": f"{v}" for k, v in PAPER["navigation_rms"].items()}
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


__all__ = ["CampaignError", "CampaignResult", "RunSpec", "dask_client", "disperse", "distribution", "execute_run",
           "is_completed", "load_runs", "run_campaign", "run_name", "run_seed", "scenario_toml", "summarize_campaign"]
