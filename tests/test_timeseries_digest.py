"""A speed-up changes no figure: short runs' time series against committed SHA-256 digests.

The cases and why they are enough are in tests/timeseries_digest.py; a figure changed on
purpose is recorded with ``python tests/timeseries_digest.py --write`` (and the evidence in
validation/ re-made).
"""

from __future__ import annotations

import pytest

from timeseries_digest import CASES, arithmetic_fingerprint, committed, run_digests


def test_digest_cases_are_recorded():
    recorded = committed()["timeseries_sha256"]
    assert sorted(recorded) == sorted(f"{name} {days:g} d" for name, days in CASES)


def test_short_runs_are_byte_identical_to_the_committed_digests(tmp_path, built_fmu):
    for name in ("orbit", "gnss", "taff"):  # built (or found fresh) before any run
        built_fmu(name)
    record = committed()
    if record["arithmetic_fingerprint"] != arithmetic_fingerprint():
        pytest.skip("this machine's floating-point libraries give other last bits than the machine the digests were "
                    "made on (tests/timeseries_digest.py); compare a change against its base commit with "
                    "validation/same_timeseries.py here")
    digests = run_digests(tmp_path)
    differ = {k: v for k, v in digests.items() if record["timeseries_sha256"][k] != v}
    assert not differ, (f"time series changed: {sorted(differ)}; if on purpose, record with "
                        "`python tests/timeseries_digest.py --write` and re-make the evidence in validation/")
