"""The hardware-in-the-loop link's cost (docs/hil.md): what it adds per step, the standalone FMU's
start-up, and the closed loop with the flight software on a target beside the in-process loop.

    python bench/bench_link.py                 # all of it: a few minutes, then 2 x 2 ten-day runs
    python bench/bench_link.py --days 1        # a shorter closed loop
    python bench/bench_link.py --no-closed-loop

Needs fmus/taff-standalone.fmu with its frozen target (``taff build --standalone``) and a C compiler.

1. The flight software's own CPU time per call for the inputs the C host gives (the FMU's start
   values: no navigation solution), as the target measures it (the STEP reply), through the Python
   client against a ``taff target`` of this checkout; and that client's round trip.
2. The standalone FMU in a native host (bench/link_host.c): fmi2DoStep's wall time (median, p99)
   with the FMU's own frozen target and with target_address pointing at the ``taff target`` above,
   and the start-up from fmi2Instantiate to the end of fmi2ExitInitializationMode.  "Added" is the
   median minus (1)'s median CPU time (the same inputs take the same path in the flight core).
3. The closed loop ``taff run --days D``, in-process and with ``--target`` on localhost, run in
   turns, ``--repeat`` times each: the wall times and the ratio of their medians.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

from targets import start_target  # noqa: E402


def _python_client(address: str, steps: int) -> dict:
    from taff_target.client import TargetClient
    from taff_target.layout import INPUTS, PARAMETERS

    client = TargetClient(address)
    client.instantiate("taff")
    inputs = [v.py_type(v.default) for v in INPUTS.variables]
    client.initialize(0.0, None, [v.py_type(v.default) for v in PARAMETERS.variables], inputs)
    rt, cpu = [], []
    for k in range(steps):
        t0 = time.perf_counter_ns()
        _status, ns, _out = client.step(10.0 * k, 10.0, inputs)
        rt.append((time.perf_counter_ns() - t0) / 1e3)
        cpu.append(ns / 1e3)
    client.free()
    return {"fsw_us_median": statistics.median(cpu), "rt_us_median": statistics.median(rt), "rt_us_p99": sorted(rt)[int(0.99 * steps)]}


def _c_host(work: Path) -> Path:
    exe = work / "link_host"
    subprocess.run([os.environ.get("CC", "cc"), "-O2", "-o", str(exe), str(REPO / "bench" / "link_host.c"), "-ldl"], check=True)
    return exe


def _unzip(fmu: Path, work: Path) -> tuple[Path, str]:
    folder = work / "fmu"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(folder)
    exe = folder / "resources" / "target" / "taff-target"
    if not exe.is_file():
        raise SystemExit(f"{fmu} has no frozen target: build it with `taff build --standalone`")
    exe.chmod(0o755)
    guid = re.search(r'guid="([^"]+)"', (folder / "modelDescription.xml").read_text()).group(1)
    return folder, guid


def _run_host(host: Path, folder: Path, guid: str, steps: int, address: str | None = None) -> dict:
    out = subprocess.run([str(host), str(folder), guid, str(steps), *([address] if address else [])], check=True,
                         capture_output=True, text=True).stdout
    return {k: float(v) for k, v in (line.split() for line in out.splitlines())}


def _closed_loop(days: float, repeat: int, address: str, work: Path) -> dict:
    taff = [sys.executable, "-m", "master.cli", "run", "--days", str(days), "--quiet"]
    walls = {"in-process": [], "target": []}
    for i in range(repeat):
        for kind, extra in (("in-process", []), ("target", ["--target", address])):
            out = work / f"{kind}_{i}"
            subprocess.run([*taff, "--out", str(out), *extra], check=True, cwd=REPO, stderr=subprocess.DEVNULL)
            walls[kind].append(json.loads((out / "summary.json").read_text())["wall_time_s"])
            shutil.rmtree(out)
    med = {k: statistics.median(v) for k, v in walls.items()}
    return {"walls_s": walls, "median_s": med, "ratio": med["target"] / med["in-process"]}


PATHS = (("Python client -> taff target (TCP)", "python", "rt_us_median", "rt_us_p99"),
         ("standalone FMU, its own frozen target (socketpair)", "own", "step_us_median", "step_us_p99"),
         ("standalone FMU -> taff target (TCP, target_address)", "tcp", "step_us_median", "step_us_p99"))
"""Each measured path: its name, its key in :func:`measure`'s result, the keys of its median and p99."""


def measure(*, steps: int = 5000, repeat: int = 3, days: float | None = 10.0, fmu: Path = REPO / "fmus" / "taff-standalone.fmu") -> dict:
    """Every figure of the module docstring (``days`` None: no closed loop), as a dict."""
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        host = _c_host(work)
        folder, guid = _unzip(fmu, work)
        proc, address = start_target("--quiet")
        try:
            r = {"python": [_python_client(address, steps) for _ in range(repeat)],
                 "own": [_run_host(host, folder, guid, steps) for _ in range(repeat)],
                 "tcp": [_run_host(host, folder, guid, steps, f"tcp://{address}") for _ in range(repeat)]}
            r["fsw_us"] = statistics.median(x["fsw_us_median"] for x in r["python"])
            r["paths"] = {key: {"median_us": statistics.median(x[m] for x in r[key]), "p99_us": statistics.median(x[p] for x in r[key])}
                          for _name, key, m, p in PATHS}
            for key, fig in r["paths"].items():
                fig["added_us"] = fig["median_us"] - r["fsw_us"]
            r["startup_s"] = {key: [x["startup_s"] for x in r[key]] for key in ("own", "tcp")}
            r["closed_loop"] = _closed_loop(days, max(1, min(repeat, 2)), address, work) if days else None
        finally:
            proc.kill()
    return r


def markdown(r: dict) -> list[str]:
    """The figures as Markdown lines."""
    lines = [f"Flight software CPU per call for these inputs (median of medians): {r['fsw_us']:.1f} us.", "",
             "| path | step median (us) | p99 (us) | added on top of the flight software (median, us) | start-up (s) |",
             "|---|---:|---:|---:|---|"]
    for name, key, _m, _p in PATHS:
        fig = r["paths"][key]
        start = ", ".join(f"{x:.2f}" for x in r["startup_s"][key]) if key in r["startup_s"] else "-"
        lines.append(f"| {name} | {fig['median_us']:.1f} | {fig['p99_us']:.1f} | {fig['added_us']:.1f} | {start} |")
    loop = r["closed_loop"]
    if loop:
        lines += ["", f"Closed loop (`taff run --days D`, in turns): in-process {', '.join(f'{x:.1f}' for x in loop['walls_s']['in-process'])} s,"
                      f" with `--target` on localhost {', '.join(f'{x:.1f}' for x in loop['walls_s']['target'])} s; ratio of the medians"
                      f" {loop['ratio']:.3f}."]
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=5000, help="steps of each round-trip measurement (default 5000)")
    p.add_argument("--repeat", type=int, default=3, help="repetitions of each measurement (default 3; closed loop: 2)")
    p.add_argument("--days", type=float, default=10.0, help="simulated days of each closed-loop run (default 10)")
    p.add_argument("--no-closed-loop", action="store_true")
    args = p.parse_args(argv)
    print(f"# bench_link, {time.strftime('%Y-%m-%d %H:%M')} UTC, {platform.machine()}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}")
    print("\n".join(markdown(measure(steps=args.steps, repeat=args.repeat, days=None if args.no_closed_loop else args.days))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
