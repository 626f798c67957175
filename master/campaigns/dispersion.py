"""Seeds and dispersions of a Monte Carlo campaign: scenario -> run i's scenario (pure).

Run ``i`` (``run_0000`` ... ) gets its own seed, derived deterministically from the scenario
seed and ``i`` (:func:`run_seed`), which seeds the orbit unit (thruster errors) and the gnss
unit (navigation errors) as ``taff run`` would, and a dispersion of the parameters the
scenario's ``[montecarlo]`` section names (:func:`disperse`, drawn from the run seed alone, so
a run is reproducible from its seed and its ``scenario.toml``).

``[montecarlo]`` keys (all optional; 0 or absent: not dispersed; z is a standard normal draw,
one per slot, drawn in a fixed order whether the key is set or not, so that setting one key
leaves the other draws unchanged):

| key | range | effect on run i |
|---|---|---|
| ``roe0_sigma_m`` | 0..1000 m | each of the six initial ROE ``roe0_*`` + sigma z (m): an initial formation-acquisition error |
| ``ballistic_sigma`` | 0..0.5 | each satellite's ``<who>_cd`` x (1 + sigma z), independently: the ballistic coefficients and their difference (differential drag) |
| ``srp_sigma`` | 0..0.5 | each satellite's ``<who>_cr`` x (1 + sigma z), independently |
| ``thrust_n_sigma`` | 0..0.5 | the cold-gas thrust level ``thrust_n`` x (1 + sigma z) (burn length) |
| ``thrust_error_scale_sigma`` | 0..1 | ``thrust_mag_sigma`` and ``thrust_dir_sigma_deg`` x exp(sigma z): the thruster's error level |
| ``gps_sigma_scale_sigma`` | 0..1 | ``pos_sigma_rel_rtn_{r,t,n}`` x exp(sigma z): the GNSS noise level |

A dispersed value is clipped to the range of the key it changes (the unit's interface range,
which is the scenario schema's); values the scenario leaves out are dispersed about the
unit's default (its interface's).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from fmu_support.interface import ROE, RTN, WHO
from master.experiment.scenario import Scenario
from master.experiment.schema import INT_MAX, INTERFACES, SCHEMA

DISPERSION_STREAM = 0x4D43
"""Spawn key of the dispersion random stream of a run (the FMUs use the run seed itself)."""



def run_seed(base_seed: int, index: int) -> int:
    """Seed of run ``index`` of a campaign of a scenario with seed ``base_seed`` (0..2**31-2).

    numpy's SeedSequence with the run index as spawn key: independent streams per run, the same
    seed for the same (base_seed, index) on every machine and numpy version.
    """
    state = np.random.SeedSequence(entropy=int(base_seed), spawn_key=(int(index),)).generate_state(1, dtype=np.uint32)[0]
    return int(state) % INT_MAX


def disperse(scenario: Scenario, index: int) -> tuple[Scenario, dict[str, dict[str, float]]]:
    """Run ``index``'s scenario: its seed, and its parameters dispersed as ``[montecarlo]`` says.

    Returns the scenario and the dispersed values ``{unit: {key: value}}`` (only the dispersed
    keys).  Explicit ``seed`` parameters of the orbit and gnss sections are dropped so that both
    units take theirs from the run seed.
    """
    seed = run_seed(scenario.seed, index)
    mc = scenario.montecarlo
    z = np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(DISPERSION_STREAM,))).standard_normal(13)
    orbit = {k: v for k, v in scenario.orbit.items() if k != "seed"}
    gnss = {k: v for k, v in scenario.gnss.items() if k != "seed"}
    changed: dict[str, dict[str, float]] = {"orbit": {}, "gnss": {}}

    def base(unit: str, params: dict, key: str) -> float:
        return float(params[key]) if key in params else float(INTERFACES[unit][key].default)

    def put(unit: str, params: dict, key: str, value: float) -> None:
        params[key] = SCHEMA[unit][key].range.clip(value)
        changed[unit][key] = params[key]

    # slot order is fixed: roe0 (6), cd (2), cr (2), thrust_n (1), thruster error scale (1), gps scale (1)
    sigma = mc.get("roe0_sigma_m", 0.0)
    if sigma > 0.0:
        for c, zk in zip(ROE, z[0:6]):
            put("orbit", orbit, f"roe0_{c}", base("orbit", orbit, f"roe0_{c}") + sigma * zk)
    for key, slots in (("ballistic_sigma", (6, 7)), ("srp_sigma", (8, 9))):
        sigma = mc.get(key, 0.0)
        if sigma > 0.0:
            q = "cd" if key == "ballistic_sigma" else "cr"
            for who, k in zip(WHO, slots):
                put("orbit", orbit, f"{who}_{q}", base("orbit", orbit, f"{who}_{q}") * (1.0 + sigma * z[k]))
    sigma = mc.get("thrust_n_sigma", 0.0)
    if sigma > 0.0:
        put("orbit", orbit, "thrust_n", base("orbit", orbit, "thrust_n") * (1.0 + sigma * z[10]))
    sigma = mc.get("thrust_error_scale_sigma", 0.0)
    if sigma > 0.0:
        f = math.exp(sigma * z[11])
        for key in ("thrust_mag_sigma", "thrust_dir_sigma_deg"):
            put("orbit", orbit, key, base("orbit", orbit, key) * f)
    sigma = mc.get("gps_sigma_scale_sigma", 0.0)
    if sigma > 0.0:
        f = math.exp(sigma * z[12])
        for c in RTN:
            key = f"pos_sigma_rel_rtn_{c}"
            put("gnss", gnss, key, base("gnss", gnss, key) * f)
    run = dataclasses.replace(scenario, seed=seed, orbit=orbit, gnss=gnss)
    return run, {u: d for u, d in changed.items() if d}


__all__ = ["DISPERSION_STREAM", "disperse", "run_seed"]
