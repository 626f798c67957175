"""Where the orbit unit's time goes beyond brahe's bare propagation (bench/profile-orbit.md).

Three views of ``OrbitModel.update`` (default configuration, 10 s steps, the loop of
bench/bench_orbit.py), CPU time of this process (other processes disturb it less than the wall
clock):

1. split (fastest of ``--repeat`` interleaved rounds, ``--days`` simulated): brahe's bare
   propagation of both satellites; the model's propagators advanced every 10 s without any
   output (its integration alone: look-ahead chunks, stored accelerations); the whole update;
2. per step: the median CPU time of the steps that integrate nothing (outputs and bookkeeping
   only) and the total of those that do;
3. cProfile of one simulated day of updates, top functions by own time (``--top``).

    python bench/profile_orbit.py [--days 0.5] [--repeat 4] [--top 15]

Runs against any revision of the model (the parts it times exist in every one): to profile a
base commit, extract it (``git archive``) and run this file with that tree first on PYTHONPATH.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from bench_orbit import H, bare, unit  # noqa: E402
from orbit_fmu.config import OrbitConfig  # noqa: E402
from orbit_fmu.model import OrbitModel  # noqa: E402

CLOCK = time.process_time


def integration_only(cfg: OrbitConfig, n: int) -> float:
    """CPU time of the model's propagators advanced as ``update`` advances them, no outputs."""
    t = CLOCK()
    model = OrbitModel(cfg)
    sats = list(model.sats.values())
    for k in range(n):
        for sat in sats:
            sat.advance_to((k + 1) * H)
    return CLOCK() - t


def split(cfg: OrbitConfig, n: int, repeat: int) -> None:
    times: dict[str, list[float]] = {"bare": [], "integration only": [], "update": []}
    bare(cfg, 100 * H)
    for _ in range(repeat):
        times["bare"].append(bare(cfg, n * H + cfg.lookahead_s, clock=CLOCK))  # as far as the model integrates
        times["integration only"].append(integration_only(cfg, n))
        times["update"].append(unit(cfg, n, clock=CLOCK))
    b = min(times["bare"])
    print(f"1. split, {n} steps, fastest of {repeat} rounds (CPU s):")
    for name, v in times.items():
        print(f"   {name:18s} {min(v):7.3f} s  {min(v) / b:6.3f}x bare  {min(v) / n * 1e6:6.1f} us/step")


def per_step(cfg: OrbitConfig, n: int) -> None:
    model = OrbitModel(cfg)
    sats = list(model.sats.values())
    quiet, busy = [], []
    for k in range(n):
        h0 = [s.horizon for s in sats]
        t0 = CLOCK()
        model.update(k * H, (k + 1) * H)
        dt = CLOCK() - t0
        (quiet if [s.horizon for s in sats] == h0 else busy).append(dt)
    print(f"2. per step: {len(quiet)} steps integrate nothing, median {statistics.median(quiet) * 1e6:.1f} us;"
          f" {len(busy)} steps integrate, {sum(busy):.3f} s in all")


def profile(cfg: OrbitConfig, top: int) -> None:
    model = OrbitModel(cfg)
    prof = cProfile.Profile()
    prof.enable()
    for k in range(8640):
        model.update(k * H, (k + 1) * H)
    prof.disable()
    print("3. cProfile, 1 day of updates:")
    pstats.Stats(prof).sort_stats("tottime").print_stats(top)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=float, default=0.5)
    ap.add_argument("--repeat", type=int, default=4)
    ap.add_argument("--top", type=int, default=15)
    args = ap.parse_args(argv)
    cfg = OrbitConfig()
    n = int(round(args.days * 86400.0 / H))
    split(cfg, n, args.repeat)
    per_step(cfg, n)
    profile(cfg, args.top)
    return 0


if __name__ == "__main__":
    sys.exit(main())
