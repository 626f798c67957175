"""Monte Carlo campaigns (``taff montecarlo``): M runs of one scenario on Dask distributed.

Run ``i`` is the scenario with its own seed and dispersion (master/campaigns/dispersion.py).

Execution: a :class:`dask.distributed.LocalCluster` of W single-threaded worker *processes* by
default (the pythonfmu FMUs of one process share one interpreter, so runs need processes, not
threads), or an existing scheduler (``--scheduler tcp://host:8786``).  Each run instantiates its
own three FMUs in its worker (``master.engine.cosim.run_scenario``); a worker builds any FMU that is
missing or stale (``master.fmutools.build.ensure_built``, file-locked), so the project must be installed
on every worker (``pip install -e .`` of the same commit; the same Python and packages).  On a
remote cluster the run directories are written by the workers at the same path: give ``--out``
on a shared file system to get the time series back; the summaries come back to the client in
any case and are written by it.

What a campaign leaves in DIR:

- ``runs/run_XXXX/``: ``scenario.toml`` (the run's dispersed scenario with its faults: ``taff run``
  replays it), ``timeseries/`` and ``summary.json`` (as ``taff run``), ``run.json`` (seed, dispersed
  values, status, message), written as each run finishes;
- ``campaign_index.json``: the campaign's fingerprint (scenario, base seed, days, dispersions and
  the run plan's fingerprint: every start value, the ground links, the faults) and every
  finished run's status, rewritten after each run;
- ``campaign.json``, ``campaign.md``, ``hist_*.png``: the distributions
  (master/reports/montecarlo_report.py).

Resume: a run whose ``summary.json`` says ``completed`` (with the expected seed) is not redone;
failed, interrupted or missing runs are.  A failing run is reported with its seed and does not
stop the others.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import socket
import sys
import time
import uuid
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from master.fmutools.build import UNITS, ensure_built, project_fmus
from master.reports.montecarlo_report import INDEX_NAME, RUNS_SUBDIR, now_utc, read_json, run_name, summarize_campaign, write_json
from master.engine.cosim import run_scenario
from master.campaigns.dispersion import disperse
from master.results.provenance import cpu_name
from master.experiment.plan import RunPlan
from master.results.provenance import shown_path
from master.experiment.scenario import Scenario


class CampaignError(RuntimeError):
    """A campaign cannot start (e.g. DIR holds a different campaign); one line."""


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
    where = f"{socket.gethostname()}:{os.getpid()}"
    t0 = time.perf_counter()
    try:
        project = project_fmus(u for u in UNITS if u not in spec.scenario.units)
        result = run_scenario(spec.scenario, Path(spec.out_dir), quiet=True, fmu_paths=project)
        summary, status = result.summary, result.status
    except Exception as exc:  # a defect of the master or a build failure: this run failed, the campaign goes on
        status = "failed"
        summary = {"scenario": spec.scenario.name, "status": status, "seed": spec.seed, "message": f"{type(exc).__name__}: {exc}"}
    return {"index": spec.index, "name": spec.name, "seed": spec.seed, "status": status, "message": summary.get("message", ""),
            "wall_time_s": time.perf_counter() - t0, "worker": where, "summary": summary}


def prepare_worker(foreign: tuple[str, ...] = ()) -> dict:
    """Worker side, once per worker before the runs: build or check the FMUs (``client.run``),
    but those of the units a foreign FMU replaces (the scenario's ``[units]``)."""
    return {name: str(ensure_built(name)) for name in UNITS if name not in foreign}


# --------------------------------------------------------------------------------------------
# files


def campaign_fingerprint(plan: RunPlan) -> dict:
    """What must match for a DIR to be resumed: the scenario's content (faults included), not its file."""
    scenario = plan.scenario
    return {"scenario": scenario.name, "base_seed": scenario.seed, "days": scenario.days,
            "montecarlo": dict(sorted(scenario.montecarlo.items())), "plan": plan.fingerprint()}


def replay_file(run: Scenario, *, campaign_of: str, path: Path) -> str:
    """The text of a run's ``scenario.toml``: the dispersed scenario with its faults and without
    ``[montecarlo]`` (one run), which ``taff run`` replays."""
    comment = f"a run of a campaign of {campaign_of}, seed {run.seed}\nreplay: taff run {path}"
    return RunPlan.from_scenario(dataclasses.replace(run, montecarlo={})).to_toml(comment=comment)


def is_completed(run_dir: Path, seed: int) -> bool:
    """Whether a run directory holds a finished run of this seed (its summary says completed)."""
    s = read_json(run_dir / "summary.json")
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


TLS_CLIENT_CONFIG = ("distributed.comm.tls.ca-file", "distributed.comm.tls.client.cert", "distributed.comm.tls.client.key")
"""The Dask configuration a client needs to reach a ``tls://`` scheduler (file paths or PEM texts;
from a Dask config file or the DASK_DISTRIBUTED__COMM__TLS__... environment variables)."""


def scheduler_security(scheduler: str) -> Any:
    """Dask's own security configuration for ``scheduler`` (``distributed.security.Security()``,
    read from the Dask config); for a ``tls://`` address, :class:`CampaignError` naming the
    settings that are missing.  Nothing of this project's: the cluster's certificates are Dask's."""
    import dask
    from distributed.security import Security

    if scheduler.startswith("tls://"):
        missing = [key for key in TLS_CLIENT_CONFIG if not dask.config.get(key, None)]
        if missing:
            raise CampaignError(f"scheduler {scheduler}: TLS needs Dask's configuration {', '.join(missing)} "
                                "(a Dask config file or DASK_DISTRIBUTED__COMM__TLS__... variables; docs/montecarlo.md)")
    return Security()


@contextlib.contextmanager
def dask_client(*, workers: int = 2, scheduler: str | None = None) -> Iterator[Any]:
    """A Dask client: on an existing scheduler, or on a new LocalCluster of ``workers`` processes."""
    import logging

    import dask
    from dask.distributed import Client, LocalCluster

    # a run that kills its worker is retried at most once, then reported as failed
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        if scheduler:
            client = Client(scheduler, timeout="30s", security=scheduler_security(scheduler))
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
    if client is None and scheduler:
        scheduler_security(scheduler)  # a tls:// scheduler without Dask's TLS settings: said before anything is written
    out = Path(out_dir)
    runs_dir = out / RUNS_SUBDIR
    runs_dir.mkdir(parents=True, exist_ok=True)
    index_path = out / INDEX_NAME
    plan = RunPlan.from_scenario(scenario)
    fingerprint = campaign_fingerprint(plan)
    index = read_json(index_path)
    if index is not None and index.get("fingerprint") != fingerprint:
        raise CampaignError(f"{out} holds a campaign of another scenario or dispersion ({index.get('fingerprint', {}).get('scenario')}); "
                            "use another --out, or delete it")
    if index is None:
        index = {"fingerprint": fingerprint, "source": shown_path(scenario.source), "created_utc": now_utc(), "runs": {}}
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
        (run_dir / "scenario.toml").write_text(replay_file(run_scn, campaign_of=shown_path(scenario.source) or scenario.name, path=run_dir / "scenario.toml"))
        specs.append(RunSpec(index=i, name=name, seed=run_scn.seed, scenario=run_scn, out_dir=str(run_dir.resolve()), dispersed=dispersed))

    result = CampaignResult(out_dir=out, runs=runs, status="completed", skipped=skipped)
    workers_used: int | str = 0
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
                workers_used = _worker_count(client)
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
        write_json(index_path, index)
    t0 = time.perf_counter()
    execution = execution_record(result, workers_used)
    if not result.executed:  # nothing run by this call: the record of the call that ran the runs stays
        execution = (read_json(out / "campaign.json") or {}).get("execution") or execution
    result.campaign = summarize_campaign(out, runs=runs, plan=plan, command=command, execution=execution)
    result.summary_phase_s = time.perf_counter() - t0
    return result


def _worker_count(client: Any) -> int | str:
    try:
        return len(client.scheduler_info()["workers"])
    except Exception:  # noqa: BLE001 - the count is only reported: unknown is said as such
        return "unknown"


def execution_record(result: CampaignResult, workers: int | str) -> dict:
    """How this call ran, for campaign.json: runs executed and kept, wall time, workers, machine
    (a call that runs nothing, e.g. to rewrite the summary, keeps the record of the one that ran them)."""
    import platform

    cpu = cpu_name()
    return {"runs_executed": len(result.executed), "runs_skipped": len(result.skipped), "runs_phase_s": result.runs_phase_s,
            "workers": workers, "machine": f"{cpu}, {os.cpu_count()} logical CPUs, {platform.system()} {platform.release()}"}


def _submit_and_collect(client, specs: Sequence[RunSpec], index: dict, index_path: Path, result: CampaignResult, bar) -> None:
    from dask.distributed import as_completed

    try:  # best effort: a worker that joins later builds on its first run
        client.run(prepare_worker, tuple(specs[0].scenario.units) if specs else ())
    except Exception as exc:  # said, not hidden: each worker then builds on its first run
        print(f"taff montecarlo: preparing the workers failed ({type(exc).__name__}: {exc}); each builds its FMUs on its first run", file=sys.stderr)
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
    write_json(run_dir / "summary.json", summary)
    entry = {"index": spec.index, "seed": spec.seed, "status": record["status"], "message": record["message"],
             "wall_time_s": record["wall_time_s"], "worker": record["worker"], "dispersed": spec.dispersed, "finished_utc": now_utc()}
    write_json(run_dir / "run.json", {"name": spec.name, **entry})
    index["runs"][spec.name] = entry
    write_json(index_path, index)
    result.executed.append(spec.name)
    if record["status"] != "completed":
        result.failed.append({"name": spec.name, "seed": spec.seed, "message": record["message"]})
        line = f"taff montecarlo: {spec.name} (seed {spec.seed}) {record['status']}: {record['message']}"
        if bar is not None:
            bar.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr)


__all__ = ["CampaignError", "CampaignResult", "RunSpec", "TLS_CLIENT_CONFIG", "campaign_fingerprint", "dask_client", "execute_run",
           "is_completed", "replay_file", "run_campaign"]
