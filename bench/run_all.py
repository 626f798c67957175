"""Every benchmark of the project, one command; writes bench/RESULTS.md (machine, date, commit).

    python bench/run_all.py [--campaign-days 0.5] [--campaign-runs 8] [--loop-days 10] [--quick]

1. flight-core call: ``bench_flight_core.measure`` (median and p95 of one TaffFlightSoftware.step);
2. orbit unit against bare brahe: ``bench_orbit.bare`` / ``unit`` / ``fmu``, one simulated day;
3. one closed loop of tandemx_n3 (10 days) through ``master.cosim.run_scenario``: wall time and
   the shares of ``unit_time_s`` (orbit, gnss, taff, master);
4. a campaign of 8 runs (``master.montecarlo.run_campaign``) on a LocalCluster of 1 and of 2
   worker processes: wall time from submission to the last result (cluster start-up reported
   apart), throughput, speed-up and scaling efficiency.  The runs are shortened (default 0.5
   day each, ``--campaign-days``): 8 x 10 days would take ~15 min on one core.

The load averages of the machine before and after each part are recorded: on a shared machine
other processes compete for the cores, and the figures are only as clean as the load says.
``--quick`` (orbit 0.1 day, loop 0.2 day, campaign 0.05 day) checks the script, not the product.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

GOAL_SCALING = 1.8
GOAL_LOOP_S = 60.0


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f} / {five:.2f} / {fifteen:.2f}"


class CpuProbe:
    """CPU used by the machine and by this process tree over a part of the benchmark (psutil).

    ``other_cores``: the average number of cores that other processes kept busy meanwhile
    (machine busy time minus this process tree's, over the wall time): 0 on an idle machine.
    """

    def __init__(self) -> None:
        import psutil

        self._psutil = psutil
        self.t0 = time.perf_counter()
        self.busy0, self.own0 = self._busy(), self._own()

    def _busy(self) -> float:
        c = self._psutil.cpu_times()
        return c.user + c.nice + c.system + getattr(c, "irq", 0.0) + getattr(c, "softirq", 0.0)

    def _own(self) -> float:
        me = self._psutil.Process()
        t = me.cpu_times()
        total = t.user + t.system + t.children_user + t.children_system
        for child in me.children(recursive=True):
            try:
                ct = child.cpu_times()
                total += ct.user + ct.system
            except self._psutil.Error:
                pass
        return total

    def stop(self) -> dict:
        wall = time.perf_counter() - self.t0
        busy, own = self._busy() - self.busy0, self._own() - self.own0
        return {"wall_s": wall, "own_cores": own / wall, "other_cores": max(0.0, busy - own) / wall}


def bench_flight_core(calls: int) -> dict:
    import bench_flight_core

    load0 = _load()
    probe = CpuProbe()
    median, p95 = bench_flight_core.measure(calls)
    return {"calls": calls, "median_us": median, "p95_us": p95, "load_before": load0, "load_after": _load(), "cpu": probe.stop()}


def bench_orbit(days: float) -> dict:
    import bench_orbit
    from orbit_fmu.config import OrbitConfig

    load0 = _load()
    probe = CpuProbe()
    cfg = OrbitConfig()
    n = int(round(days * 86400.0 / bench_orbit.H))
    t_bare = bench_orbit.bare(cfg, n * bench_orbit.H)
    t_unit = bench_orbit.unit(cfg, n)
    t_fmu = bench_orbit.fmu(n)
    return {"days": days, "steps": n, "bare_s": t_bare, "unit_s": t_unit, "fmu_s": t_fmu, "load_before": load0, "load_after": _load(), "cpu": probe.stop()}


def bench_closed_loop(days: float, work: Path) -> dict:
    from master.cosim import run_scenario
    from master.scenario import load_scenario

    scenario = load_scenario("tandemx_n3").with_days(days)
    load0 = _load()
    probe = CpuProbe()
    t0 = time.perf_counter()
    result = run_scenario(scenario, work / "closed_loop", quiet=True)
    wall = time.perf_counter() - t0
    cpu = probe.stop()
    s = result.summary
    return {"days": days, "status": result.status, "wall_s": wall, "run_wall_time_s": s.get("wall_time_s"),
            "unit_time_s": s.get("unit_time_s", {}), "load_before": load0, "load_after": _load(), "cpu": cpu}


def bench_campaign(runs: int, days: float, workers: int, work: Path) -> dict:
    from master.montecarlo import dask_client, run_campaign
    from master.scenario import load_scenario

    scenario = load_scenario("tandemx_n3").with_days(days)
    out = work / f"campaign_{workers}w"
    shutil.rmtree(out, ignore_errors=True)
    load0 = _load()
    t0 = time.perf_counter()
    with dask_client(workers=workers) as client:
        t_up = time.perf_counter() - t0
        probe = CpuProbe()
        t1 = time.perf_counter()
        result = run_campaign(scenario, out, runs=runs, client=client, progress=False)
        wall = time.perf_counter() - t1
        cpu = probe.stop()
    c = result.campaign
    run_walls = c["metrics"]["wall_time_s"]
    return {"workers": workers, "runs": runs, "days": days, "cluster_start_s": t_up, "wall_s": wall,
            "runs_phase_s": result.runs_phase_s, "summary_phase_s": result.summary_phase_s,
            "throughput_runs_per_min": 60.0 * runs / result.runs_phase_s, "completed": c["completed"], "failed": len(c["failed"]),
            "run_wall_mean_s": run_walls["mean"], "load_before": load0, "load_after": _load(), "cpu": cpu}


def _markdown(r: dict, args: argparse.Namespace) -> str:
    fc, orb, loop, camp = r["flight_core"], r["orbit"], r["closed_loop"], r["campaign_all"]
    lines = [
        "# Benchmarks",
        "",
        f"Written by `{r['command']}`; every figure below was measured by that one run.",
        "",
        f"- date: {r['date']}",
        f"- commit: {r['commit']}{' (working tree with uncommitted changes: ' + r['dirty'] + ')' if r['dirty'] else ''}",
        f"- machine: `{r['uname']}`, {os.cpu_count()} logical CPUs, CPU {r['cpu']}",
        f"- Python {platform.python_version()}; load averages (1/5/15 min) at the start: {r['load_start']}, at the end: {r['load_end']}",
        f"- total time of the command: {r['total_s']:.0f} s",
        "",
        "## 1. Flight-core call (`bench/bench_flight_core.py`)",
        "",
        "| calls | median (us) | p95 (us) | goal | other processes' cores |",
        "|---:|---:|---:|---|---:|",
        f"| {fc['calls']} | {fc['median_us']:.1f} | {fc['p95_us']:.1f} | median < 100 us: {'met' if fc['median_us'] < 100 else 'MISSED'} (paper LEON-3: 14 ms) | {fc['cpu']['other_cores']:.2f} |",
        "",
        f"## 2. Orbit unit against bare brahe (`bench/bench_orbit.py`), {orb['days']:g} day, {orb['steps']} steps of 10 s",
        "",
        "| what | wall (s) | ratio to bare |",
        "|---|---:|---:|",
        f"| brahe bare propagation, 2 satellites | {orb['bare_s']:.2f} | 1.00 |",
        f"| orbit model, update every 10 s | {orb['unit_s']:.2f} | {orb['unit_s'] / orb['bare_s']:.2f} |",
        f"| fmus/orbit.fmu through fmpy | {orb['fmu_s']:.2f} | {orb['fmu_s'] / orb['bare_s']:.2f} |",
        "",
        f"Goal <= 1.5x bare: model {'met' if orb['unit_s'] / orb['bare_s'] <= 1.5 else 'MISSED'}, FMU {'met' if orb['fmu_s'] / orb['bare_s'] <= 1.5 else 'MISSED'}. Other processes kept {orb['cpu']['other_cores']:.2f} cores busy meanwhile.",
        "",
        f"## 3. Closed loop, tandemx_n3, {loop['days']:g} days (`master.cosim.run_scenario`)",
        "",
    ]
    ut = loop["unit_time_s"] or {}
    total = sum(ut.values()) or float("nan")
    lines += [
        f"Wall time {loop['wall_s']:.1f} s (status {loop['status']}); goal < {GOAL_LOOP_S:g} s for 10 days: "
        + (("met" if loop["wall_s"] < GOAL_LOOP_S else "MISSED") if loop["days"] == 10 else f"not judged ({loop['days']:g} days run)")
        + f". Other processes kept {loop['cpu']['other_cores']:.2f} of the {os.cpu_count()} cores busy meanwhile (this run: {loop['cpu']['own_cores']:.2f}).",
        "",
        "| part | time (s) | share |",
        "|---|---:|---:|",
        *(f"| {k} | {v:.1f} | {100 * v / total:.0f} % |" for k, v in ut.items()),
        "",
        "(`unit_time_s` of summary.json: each unit's set-inputs + doStep + get-outputs; master = the rest: time-series row,"
        " truth geometry, CSV writing.)",
        "",
        f"## 4. Campaign of {camp[0]['runs']} runs of {camp[0]['days']:g} day (tandemx_n3 with its [montecarlo] dispersions) on 1 and 2 workers",
        "",
        "Throughput = runs / runs phase (first submission to last result, cluster already started; each worker's first"
        " run includes its imports and FMU loading, as in any campaign).  The summary phase (campaign.json, campaign.md,"
        " histograms; serial, in the client) and the cluster start-up are given apart; the whole call is 'campaign wall'.",
        "",
        "| workers | cluster start (s) | runs phase (s) | summary phase (s) | campaign wall (s) | runs/min | mean run wall inside the worker (s) | completed | failed | campaign's cores | other processes' cores |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        *(f"| {c['workers']} | {c['cluster_start_s']:.1f} | {c['runs_phase_s']:.1f} | {c['summary_phase_s']:.1f} | {c['wall_s']:.1f} | {c['throughput_runs_per_min']:.2f} | {c['run_wall_mean_s']:.2f} | {c['completed']} | {c['failed']} | {c['cpu']['own_cores']:.2f} | {c['cpu']['other_cores']:.2f} |" for c in camp),
        "",
    ]
    camp = r["campaign"]
    speedup = camp[1]["throughput_runs_per_min"] / camp[0]["throughput_runs_per_min"]
    whole = camp[0]["wall_s"] / camp[1]["wall_s"]
    per_core = (camp[1]["throughput_runs_per_min"] / camp[1]["cpu"]["own_cores"]) / (camp[0]["throughput_runs_per_min"] / camp[0]["cpu"]["own_cores"])
    lines += [
        f"Campaigns run interleaved (1, 2, 1, 2 ... workers, {len(r['campaign_all']) // 2} of each); the speed-up uses the fastest of each"
        f" worker count (runs phase {camp[0]['runs_phase_s']:.1f} s on 1, {camp[1]['runs_phase_s']:.1f} s on 2).",
        "",
        f"Whole call (runs + summary) 1 -> 2 workers: {whole:.2f}x. Throughput per core the campaign obtained"
        f" (runs/min divided by the campaign's cores): 2 workers / 1 worker = {per_core:.2f} (1.0 = no parallel overhead).",
        f"Throughput speed-up 1 -> 2 workers: **{speedup:.2f}x**, scaling efficiency {100 * speedup / 2:.0f} %; goal >= {GOAL_SCALING}x: "
        f"{'met' if speedup >= GOAL_SCALING else 'MISSED'}.",
        "",
        "## Notes",
        "",
        f"- The machine has {os.cpu_count()} logical CPUs shared with other sessions. \"Other processes' cores\" is the machine's"
        " busy CPU time minus this benchmark's process tree's, over the part's wall time (psutil): the average number of cores"
        " others took meanwhile. Where it is not near 0 the part competed for the cores and its figures are pessimistic;"
        " where it differs between the 1- and 2-worker campaigns, the speed-up is distorted by it.",
        "- Goals: flight-core call < 100 us; orbit unit <= 1.5x bare brahe; 10-day closed loop < 60 s; campaign throughput"
        " >= 1.8x from 1 to 2 workers.",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=5000, help="flight-core calls timed")
    ap.add_argument("--orbit-days", type=float, default=1.0)
    ap.add_argument("--loop-days", type=float, default=10.0)
    ap.add_argument("--campaign-runs", type=int, default=8)
    ap.add_argument("--campaign-days", type=float, default=0.5)
    ap.add_argument("--campaign-repeats", type=int, default=2, help="campaigns per worker count, interleaved; the best is used")
    ap.add_argument("--quick", action="store_true", help="tiny lengths: checks the script, not the product")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "RESULTS.md")
    args = ap.parse_args(argv)
    if args.quick:
        args.calls, args.orbit_days, args.loop_days, args.campaign_days = 500, 0.1, 0.2, 0.05
    from master.build import UNITS, ensure_built

    for name in UNITS:  # built before any timing
        ensure_built(name)
    from bench_orbit import cpu_name

    t_start = time.perf_counter()
    dirty = _git("status", "--porcelain", "--untracked-files=no")
    r = {
        "command": " ".join(["python bench/run_all.py", *(argv if argv is not None else sys.argv[1:])]),
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "commit": _git("rev-parse", "--short", "HEAD") or "unknown",
        "dirty": ", ".join(line[3:] for line in dirty.splitlines()),
        "uname": " ".join(platform.uname()),
        "cpu": cpu_name(),
        "load_start": _load(),
    }
    with tempfile.TemporaryDirectory(prefix="taff-bench-") as tmp:
        work = Path(tmp)
        print("1/4 flight-core call ...", file=sys.stderr, flush=True)
        r["flight_core"] = bench_flight_core(args.calls)
        print(f"    median {r['flight_core']['median_us']:.1f} us\n2/4 orbit unit vs bare brahe ({args.orbit_days:g} day) ...", file=sys.stderr, flush=True)
        r["orbit"] = bench_orbit(args.orbit_days)
        print(f"    bare {r['orbit']['bare_s']:.2f} s, unit {r['orbit']['unit_s']:.2f} s, fmu {r['orbit']['fmu_s']:.2f} s\n"
              f"3/4 closed loop ({args.loop_days:g} days) ...", file=sys.stderr, flush=True)
        r["closed_loop"] = bench_closed_loop(args.loop_days, work)
        print(f"    {r['closed_loop']['wall_s']:.1f} s\n4/4 campaign of {args.campaign_runs} x {args.campaign_days:g} day on 1 and 2 workers ...", file=sys.stderr, flush=True)
        # interleaved 1, 2, 1, 2 ... workers: contention by other sessions drifts over minutes, and the
        # best of each count is the least disturbed measurement of it
        r["campaign_all"] = [bench_campaign(args.campaign_runs, args.campaign_days, w, work)
                             for _ in range(args.campaign_repeats) for w in (1, 2)]
        r["campaign"] = [min((c for c in r["campaign_all"] if c["workers"] == w), key=lambda c: c["runs_phase_s"]) for w in (1, 2)]
    r["load_end"] = _load()
    r["total_s"] = time.perf_counter() - t_start
    text = _markdown(r, args)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
