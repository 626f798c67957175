"""Cost of the FMUs' native loader per step in the fmpy master: loader-packed against bare pythonfmu FMUs.

The loader-packed FMUs are ``fmus/*.fmu`` as ``taff build`` makes them; the bare ones are the same
files with pythonfmu's binary back as ``binaries/linux64/<id>.so`` (``master.fmutools.native_loader.unpack``),
so the two differ only in the binary the master loads.  Each run is one ``run_scenario`` of
tandemx_n3 for ``--days`` in a fresh process; the runs alternate loader, bare, loader, bare, ...
(``--pairs``) so that a drift of the machine's speed hits both alike.  Per run: the loop's wall
time per step and each unit's share per step (``summary.json``'s ``unit_time_s``: the time inside
that unit's FMI calls).  Reported: medians, and the median of the per-pair ratios loader/bare.
The two variants' time series must be byte-identical (checked on every pair).  Writes
bench/loader-results.md.

    python bench/bench_loader.py [--days 0.5] [--pairs 5]
    python bench/bench_loader.py --one loader|bare --days 0.5 --out DIR   # one run (what the pairs start)
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from master.results import provenance as machine  # noqa: E402
from master.results.timeseries import read_time_series, series_digest  # noqa: E402

UNITS = ("orbit", "gnss", "taff")


def bare_copies(fmu_dir: Path) -> dict[str, Path]:
    """Bare pythonfmu copies of the built FMUs in ``fmu_dir``."""
    from master.fmutools.build import ensure_built
    from master.fmutools.native_loader import unpack

    return {name: unpack(ensure_built(name), fmu_dir / f"{name}.fmu") for name in UNITS}


def one_run(variant: str, days: float, out: Path) -> dict:
    """One master run on the ``variant`` FMUs; returns the per-step figures."""
    import master.engine.cosim
    from master.fmutools.build import project_fmus
    from master.fmutools.build import ensure_built
    from master.experiment.scenario import load_scenario

    with tempfile.TemporaryDirectory(prefix="bench-loader-") as tmp:
        paths = {name: ensure_built(name) for name in UNITS} if variant == "loader" else bare_copies(Path(tmp))
        master.engine.cosim.ensure_built = lambda name: paths[name]  # the one difference between the variants
        scenario = load_scenario("tandemx_n3").with_days(days)
        result = master.engine.cosim.run_scenario(scenario, out, quiet=True, checkpoints=False, fmu_paths=project_fmus())
    steps = scenario.steps
    summary = result.summary
    return {"variant": variant, "steps": steps, "status": result.status,
            "wall_us_per_step": summary["wall_time_s"] / steps * 1e6,
            **{f"{unit}_us_per_step": t / steps * 1e6 for unit, t in summary["unit_time_s"].items()}}


def _pair_ratios(runs: list[dict], key: str) -> list[float]:
    loader = [r[key] for r in runs if r["variant"] == "loader"]
    bare = [r[key] for r in runs if r["variant"] == "bare"]
    return [a / b for a, b in zip(loader, bare)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=float, default=0.5)
    ap.add_argument("--pairs", type=int, default=5)
    ap.add_argument("--one", choices=("loader", "bare"), help="one run of this variant, JSON on stdout")
    ap.add_argument("--out", type=Path, help="with --one: the run directory")
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(one_run(args.one, args.days, args.out)))
        return 0

    from master.results.provenance import cpu_name
    from master.fmutools.build import UNITS, ensure_built

    for name in UNITS:
        ensure_built(name)
    runs: list[dict] = []
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench-loader-runs-") as tmp:
        for pair in range(args.pairs):
            series = {}
            for variant in ("loader", "bare"):
                out = Path(tmp) / f"{variant}{pair}"
                proc = subprocess.run([sys.executable, __file__, "--one", variant, "--days", str(args.days),
                                       "--out", str(out)], capture_output=True, text=True, check=True, cwd=ROOT)
                runs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
                series[variant] = series_digest(read_time_series(out))
                print(f"pair {pair + 1}/{args.pairs} {variant}: {runs[-1]['wall_us_per_step']:.1f} us/step", flush=True)
            if series["loader"] != series["bare"]:
                raise SystemExit(f"pair {pair + 1}: the loader's time series differs from the bare FMUs'")
    load_after = os.getloadavg()
    keys = ["wall_us_per_step", *(f"{u}_us_per_step" for u in (*UNITS, "master"))]
    rows = []
    for key in keys:
        med = {v: statistics.median(r[key] for r in runs if r["variant"] == v) for v in ("loader", "bare")}
        ratios = _pair_ratios(runs, key)
        rows.append(f"| {key.replace('_us_per_step', '')} | {med['loader']:.1f} | {med['bare']:.1f} | "
                    f"{statistics.median(ratios):.3f} | {min(ratios):.3f} - {max(ratios):.3f} |")
    commit = machine.commit()
    steps = runs[0]["steps"]
    text = f"""# Native loader: cost per step in the fmpy master

`python bench/bench_loader.py --days {args.days:g} --pairs {args.pairs}` at {commit}, {dt.date.today().isoformat()},
{cpu_name()}, {os.cpu_count()} cores, Python {platform.python_version()}; load average before
{load_before[0]:.2f}, after {load_after[0]:.2f} (1 min).

tandemx_n3, {steps} steps of 10 s per run, {args.pairs} pairs of runs (loader, bare, alternating, one
fresh process each).  Loader: `fmus/*.fmu` as built (the project's loader as `binaries/linux64/<id>.so`,
pythonfmu's binary beside it); bare: the same FMUs with pythonfmu's binary as `<id>.so`.  Time per
step in microseconds, medians; ratio: median of the per-pair ratios loader/bare, and their range
(the spread says how noisy the machine was).  The time series of the two variants were
byte-identical in every pair.

| per step | loader (us) | bare (us) | ratio | ratio range |
|---|---|---|---|---|
{chr(10).join(rows)}

`wall` is the master loop's wall time per step (all three units and the master); `orbit`, `gnss`,
`taff` the time inside each unit's FMI calls (every one of them goes through the loader's
forwarding function); `master` the rest.
"""
    (ROOT / "bench" / "loader-results.md").write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
