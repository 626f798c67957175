"""Short runs whose ``timeseries.csv`` must stay byte for byte the same: the CI guard of "a
speed-up changes no figure" (issue 14's rule).

    python tests/timeseries_digest.py            # run them, compare with the committed digests
    python tests/timeseries_digest.py --write    # record the digests (a figure changed on purpose)

Each case is a scenario shortened to a fraction of a day that still holds what it is there
for: the first in-plane pair of ``tandemx_n3`` (M1 at 4895 s, M2 at 7744 s), an ISL outage
ending just before that M2 (``faults/pair_events``), the measurement-level GNSS model.  The
SHA-256 of each ``timeseries.csv`` is kept in ``tests/data/timeseries_digest.json`` with the
fingerprint of the arithmetic it was made with (:func:`arithmetic_fingerprint`).

The last bits of a run rest on the machine's floating-point libraries: OpenBLAS's kernels
(fused multiply-adds on CPUs that have them), numpy's and libm's transcendental functions and
brahe.  On a machine where those give other bits the digests cannot match and say nothing
about the change; there the test is skipped with the reason, and a change is checked the way
it always is, against its base commit on that machine (``validation/same_timeseries.py``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DIGESTS = ROOT / "tests" / "data" / "timeseries_digest.json"

CASES = (
    ("tandemx_n3", 0.1),
    ("faults/pair_events", 0.1),
    ("tandemx_n3_gnss_measurement", 0.03),
)
"""(scenario, days): what each short run covers is in the module docstring."""


def arithmetic_fingerprint() -> str:
    """SHA-256 of results whose last bits depend on the libraries a run's bits depend on.

    Dot and matrix products of random 3-vectors and 6x6 matrices (OpenBLAS, FMA or not), a
    Cholesky factorisation, numpy's and libm's sine and exponential, brahe's osculating
    elements and Earth orientation; and the versions of numpy and brahe.
    """
    import math

    import brahe
    import numpy as np

    from orbit_fmu import forces

    rng = np.random.default_rng(20261215)
    a, b = rng.normal(size=(64, 3)), rng.normal(size=(64, 3))
    m = rng.normal(size=(6, 6))
    spd = m @ m.T + 6.0 * np.eye(6)
    x = rng.uniform(-10.0, 10.0, size=64)
    forces.use_bundled_data()
    epoch = brahe.Epoch.from_datetime(2008, 6, 1, 0, 0, 0.0, 0.0, brahe.TimeSystem.UTC)
    state = np.array([6.9e6, 1.2e5, -3.0e4, 10.0, 1.1e3, 7.5e3])
    parts = [
        np.__version__, getattr(brahe, "__version__", "?"),
        [float(p @ q) for p, q in zip(a, b)], (m @ m).tolist(), (m @ a[0:6, 0]).tolist(),
        np.linalg.cholesky(spd).tolist(), np.sin(x).tolist(), np.exp(x).tolist(),
        [math.sin(v) for v in x], [math.atan2(v, 3.0) for v in x],
        [float(v) for v in brahe.state_eci_to_koe(state, brahe.AngleFormat.RADIANS)],
        np.asarray(brahe.earth_rotation(epoch + 3600.0)).tolist(),
        np.asarray(brahe.bias_precession_nutation(epoch)).tolist(),
    ]
    return hashlib.sha256(repr(parts).encode()).hexdigest()


def run_digests(work: Path) -> dict[str, str]:
    """SHA-256 of each case's ``timeseries.csv``, run into ``work``."""
    from master.cosim import run_scenario
    from master.scenario import load_scenario

    out = {}
    for name, days in CASES:
        result = run_scenario(load_scenario(name).with_days(days), work / name.replace("/", "_"), quiet=True, checkpoints=False)
        if result.status != "completed":
            raise RuntimeError(f"{name}: {result.status}: {result.summary.get('message')}")
        out[f"{name} {days:g} d"] = hashlib.sha256((result.out_dir / "timeseries.csv").read_bytes()).hexdigest()
    return out


def committed() -> dict:
    return json.loads(DIGESTS.read_text())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="record the digests in tests/data/timeseries_digest.json")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="taff-digest-") as tmp:
        digests = run_digests(Path(tmp))
    record = {"made_with": "python tests/timeseries_digest.py --write", "arithmetic_fingerprint": arithmetic_fingerprint(),
              "timeseries_sha256": digests}
    if args.write:
        DIGESTS.write_text(json.dumps(record, indent=2) + "\n")
        print(f"wrote {DIGESTS.relative_to(ROOT)}")
        return 0
    old = committed()
    if old["arithmetic_fingerprint"] != record["arithmetic_fingerprint"]:
        print("this machine's arithmetic differs from the one the digests were made with: no verdict")
        return 2
    differ = [k for k, v in digests.items() if old["timeseries_sha256"].get(k) != v]
    for k, v in digests.items():
        print(f"{'DIFFERS' if k in differ else 'same   '} {k}: {v}")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
