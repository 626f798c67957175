"""Does a change to the truth geometry keep its bits?  ``derive`` of a git revision against the working tree's.

    python bench/check_derive_bits.py BASE [--steps 3000] [--perturbed 20000] [--seed 1]

Collects ``--steps`` closed-loop rows of tandemx_n3 and of faults/pair_events (this tree's FMUs),
adds ``--perturbed`` copies of random rows with every true state, estimate and navigation value
moved at random (new rounding cases) and a random nominal formation, then evaluates
``TruthGeometry.derive`` on all of them with the ``master`` and ``orbit_fmu`` packages of BASE
(``git archive``) and with this tree's, each in its own process, and compares the reprs (the
bytes the CSV would get).  Prints the count of rows that differ; exits 1 if any.  Faster than
``validation/same_timeseries.py`` and wider (rows a run never reaches), not a substitute for it.
"""

from __future__ import annotations

import argparse
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("scenarios/tandemx_n3.toml", "scenarios/faults/pair_events.toml")
PERTURBED = ("_r_ecef_", "_v_ecef_", "_eci_", "roe_est_", "nav_r_ecef")


def _cases(steps: int, perturbed: int, seed: int) -> list[tuple[float, dict, tuple[float, ...]]]:
    """(t, row, nominal ROE) of the recorded rows and of their perturbed copies."""
    import numpy as np

    sys.path.insert(0, str(ROOT / "bench"))
    from profile_master import collect_rows

    rng = np.random.default_rng(seed)
    cases = []
    for scenario in SCENARIOS:
        rows, _, nominal = collect_rows(scenario, steps)
        cases += [(t, row, nominal) for t, row in rows]
        keys = [k for k in rows[0][1] if any(s in k for s in PERTURBED)]
        for _ in range(perturbed // len(SCENARIOS)):
            t, row = rows[rng.integers(len(rows))]
            row = dict(row)
            for k in keys:
                row[k] = float(row[k]) * (1.0 + rng.normal() * 1e-6) + rng.normal() * 10.0
            row["leader_nav_valid"], row["chaser_nav_valid"] = int(rng.integers(2)), 1
            cases.append((t, row, tuple(float(x) for x in np.array(nominal) * rng.uniform(0.5, 2.0, 6))))
    return cases


_EVALUATE = """
import pickle, sys
sys.path.insert(0, sys.argv[1])
import numpy as np
from master.truth.geometry import TruthGeometry
cases = pickle.loads(open(sys.argv[2], "rb").read())
out = [",".join(map(repr, TruthGeometry(roe_nominal_m=np.array(nom)).derive(t, row))) for t, row, nom in cases]
open(sys.argv[3], "wb").write(pickle.dumps(out))
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("base", help="git revision to compare with (e.g. main)")
    ap.add_argument("--steps", type=int, default=3000, help="closed-loop rows per scenario (default 3000)")
    ap.add_argument("--perturbed", type=int, default=20000, help="perturbed rows in all (default 20000)")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="derive-bits-") as tmp:
        tmp = Path(tmp)
        base = tmp / "base"
        base.mkdir()
        archive = subprocess.run(["git", "archive", args.base, "master", "orbit_fmu"], cwd=ROOT, capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(base)], input=archive, check=True)
        (tmp / "cases.pkl").write_bytes(pickle.dumps(_cases(args.steps, args.perturbed, args.seed)))
        results = {}
        for name, tree in (("base", base), ("head", ROOT)):
            subprocess.run([sys.executable, "-c", _EVALUATE, str(tree), str(tmp / "cases.pkl"), str(tmp / f"{name}.pkl")], check=True)
            results[name] = pickle.loads((tmp / f"{name}.pkl").read_bytes())
    differ = sum(a != b for a, b in zip(results["base"], results["head"]))
    print(f"{len(results['head'])} rows ({args.steps} recorded per scenario of {', '.join(SCENARIOS)}, {args.perturbed} perturbed): "
          f"{differ} differ from {args.base}'s derive")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
