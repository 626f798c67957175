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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=5000, help="steps of each round-trip measurement (default 5000)")
    p.add_argument("--repeat", type=int, default=3, help="repetitions of each measurement (default 3; closed loop: 2)")
    p.add_argument("--days", type=float, default=10.0, help="simulated days of each closed-loop run (default 10)")
    p.add_argument("--no-closed-loop", action="store_true")
    args = p.parse_args(argv)
    fmu = REPO / "fmus" / "taff-standalone.fmu"
    print(f"# bench_link, {time.strftime('%Y-%m-%d %H:%M')} UTC, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"load {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        host = _c_host(work)
        folder, guid = _unzip(fmu, work)
        proc, address = start_target("--quiet")
        try:
            py = [_python_client(address, args.steps) for _ in range(args.repeat)]
            own = [_run_host(host, folder, guid, args.steps) for _ in range(args.repeat)]
            tcp = [_run_host(host, folder, guid, args.steps, f"tcp://{address}") for _ in range(args.repeat)]
            fsw = statistics.median(r["fsw_us_median"] for r in py)
            print(f"flight software CPU per call (these inputs, median of medians): {fsw:.1f} us")
            print("| path | step median (us) | p99 (us) | added on top of the flight software (median, us) | start-up (s) |")
            print("|---|---|---|---|---|")
            for name, runs, key_m, key_p in (("Python client -> taff target (TCP)", py, "rt_us_median", "rt_us_p99"),
                                             ("standalone FMU, its own frozen target (socketpair)", own, "step_us_median", "step_us_p99"),
                                             ("standalone FMU -> taff target (TCP, target_address)", tcp, "step_us_median", "step_us_p99")):
                med = statistics.median(r[key_m] for r in runs)
                p99 = statistics.median(r[key_p] for r in runs)
                start = ", ".join(f"{r['startup_s']:.2f}" for r in runs) if "startup_s" in runs[0] else "-"
                print(f"| {name} | {med:.1f} | {p99:.1f} | {med - fsw:.1f} | {start} |")
            if not args.no_closed_loop:
                loop = _closed_loop(args.days, max(1, min(args.repeat, 2)), address, work)
                print(f"closed loop, {args.days:g} days: in-process {loop['walls_s']['in-process']} s, with --target "
                      f"{loop['walls_s']['target']} s; ratio of the medians {loop['ratio']:.3f}")
        finally:
            proc.kill()
    return 0


if __name__ == "__main__":
    sys.exit(main())
