"""cProfile of the gnss unit's statistical model over one simulated day (bench/profile-gnss.md).

The loop of bench/bench_gnss.py (``GnssModel.update``, default configuration, 8640 steps of
10 s), profiled; prints the top functions by own time.

    python bench/profile_gnss.py [--top 18]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_gnss import H, formation_truth  # noqa: E402
from gnss_fmu.config import GnssConfig  # noqa: E402
from gnss_fmu.model import GnssModel  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=18)
    args = ap.parse_args(argv)
    truth = formation_truth(8640)
    model = GnssModel(GnssConfig())
    prof = cProfile.Profile()
    prof.enable()
    for k, tr in enumerate(truth):
        model.update(k * H, tr)
    prof.disable()
    pstats.Stats(prof).sort_stats("tottime").print_stats(args.top)
    return 0


if __name__ == "__main__":
    sys.exit(main())
