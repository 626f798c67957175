"""fmus/orbit.fmu driven through fmpy (marker ``fmu``): Kepler, energy, burns, refusals, determinism."""

from __future__ import annotations

import math
import shutil
import tempfile

import brahe as bh
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

pytestmark = pytest.mark.fmu

H = 10.0
D2R = math.pi / 180.0
TWO_BODY = dict(gravity_degree=0, drag_enabled=False, srp_enabled=False, third_body_enabled=False,
                relativity_enabled=False, ground_man_interval=0.0)
STATE = [f"{who}_{q}_eci_{a}" for who in ("leader", "chaser") for q in ("r", "v") for a in "xyz"]
REPORTS = ["chaser_cmd_exec_id", "chaser_cmd_exec_epoch", "chaser_cmd_exec_dv_rtn_r",
           "chaser_cmd_exec_dv_rtn_t", "chaser_cmd_exec_dv_rtn_n", "cmd_refused_count", "cmd_refused_id",
           "leader_ground_man_count", "chaser_ground_man_count", "leader_ground_man_dv_rtn_t",
           "chaser_ground_man_dv_rtn_t"]


@pytest.fixture(scope="module")
def orbit_fmu(built_fmu):
    path = built_fmu("orbit")
    unzipdir = extract(str(path), unzipdir=tempfile.mkdtemp(prefix="orbit_fmu_"))
    md = read_model_description(str(path))
    yield unzipdir, md
    shutil.rmtree(unzipdir, ignore_errors=True)


def run_orbit(orbit_fmu, *, n_steps: int, start: dict | None = None, commands: dict | None = None,
              sample_every: int | None = None) -> dict[str, np.ndarray]:
    """Step the FMU n_steps x 10 s (time from the step counter). ``commands`` maps a step
    index k to (cmd_id, cmd_epoch, dv_r, dv_t, dv_n) set before doStep(t_k). Returns the
    outputs after the last step (and every ``sample_every`` steps)."""
    unzipdir, md = orbit_fmu
    vr = {v.name: v.valueReference for v in md.modelVariables}
    types = {v.name: v.type for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="orbit")
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        for name, value in (start or {}).items():
            kind = types[name]
            if kind == "Real":
                fmu.setReal([vr[name]], [float(value)])
            elif kind == "Integer":
                fmu.setInteger([vr[name]], [int(value)])
            elif kind == "Boolean":
                fmu.setBoolean([vr[name]], [bool(value)])
            elif kind == "String":
                fmu.setString([vr[name]], [str(value)])
            else:
                raise ValueError(f"unknown variable type {kind} of {name}")
        fmu.exitInitializationMode()
        real_out = STATE + [n for n in REPORTS if types[n] == "Real"]
        int_out = [n for n in REPORTS if types[n] == "Integer"]
        samples = []

        def read():
            vals = dict(zip(real_out, fmu.getReal([vr[n] for n in real_out])))
            vals.update(zip(int_out, fmu.getInteger([vr[n] for n in int_out])))
            return vals

        for k in range(n_steps):
            if commands and k in commands:
                cid, epoch, r, t, n = commands[k]
                fmu.setInteger([vr["cmd_id"]], [cid])
                fmu.setReal([vr["cmd_epoch"], vr["cmd_dv_rtn_r"], vr["cmd_dv_rtn_t"], vr["cmd_dv_rtn_n"]],
                            [epoch, r, t, n])
            fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
            if sample_every and (k + 1) % sample_every == 0:
                samples.append(read())
        last = read()
        fmu.terminate()
    finally:
        fmu.freeInstance()
    result = {name: np.array(value) for name, value in last.items()}
    if sample_every:
        result["samples"] = samples
    return result


def state_of(out, who):
    return np.array([float(out[f"{who}_{q}_eci_{a}"]) for q in ("r", "v") for a in "xyz"])


def test_two_body_matches_kepler_after_one_day(orbit_fmu):
    """Analytic reference: the initial osculating elements with M advanced by n t
    (Kepler's equation solved by brahe's element conversion), GM = brahe's GM_EARTH."""
    out = run_orbit(orbit_fmu, n_steps=8640, start=TWO_BODY)
    from orbit_fmu.config import OrbitConfig
    from orbit_fmu.elements import chaser_elements_from_roe
    cfg = OrbitConfig(**TWO_BODY)
    leader = np.array([cfg.leader_a, cfg.leader_e, cfg.leader_i_deg * D2R, cfg.leader_raan_deg * D2R,
                       cfg.leader_argp_deg * D2R, cfg.leader_mean_anomaly_deg * D2R])
    roe = np.array([cfg.roe0_da, cfg.roe0_dex, cfg.roe0_dey, cfg.roe0_dix, cfg.roe0_diy, cfg.roe0_du])
    for who, oe in (("leader", leader), ("chaser", chaser_elements_from_roe(leader, roe))):
        oe = oe.copy()
        oe[5] += math.sqrt(bh.GM_EARTH / oe[0] ** 3) * 86400.0
        ref = np.asarray(bh.state_koe_to_eci(oe, bh.AngleFormat.RADIANS))
        err = np.linalg.norm(state_of(out, who)[:3] - ref[:3])
        assert err < 1e-3, f"{who}: {err:.2e} m from Kepler after one day"


def test_conservative_energy_drift(orbit_fmu):
    """Point-mass gravity only: the specific energy is a constant of motion. Over one day
    the relative drift must stay below 1e-12 (1e-12 dE/E = 1e-12 da/a: 7 micrometres of a)."""
    out = run_orbit(orbit_fmu, n_steps=8640, start=TWO_BODY, sample_every=864)
    energies = []
    for sample in out["samples"]:
        x = state_of(sample, "leader")
        energies.append(0.5 * x[3:] @ x[3:] - bh.GM_EARTH / np.linalg.norm(x[:3]))
    energies = np.array(energies)
    drift = np.max(np.abs(energies / energies[0] - 1.0))
    assert drift < 1e-12, f"relative energy drift {drift:.2e}"


BURN = (1, 700.0, 0.0003, -0.0012, 0.0005)   # issued at step 0 (600+ s ahead)


def test_burn_dv_against_command_within_error_model(orbit_fmu):
    start = dict(ground_man_interval=0.0, seed=11)
    out = run_orbit(orbit_fmu, n_steps=80, start=start, commands={0: BURN})
    ref = run_orbit(orbit_fmu, n_steps=80, start=start)
    dv_cmd = np.array(BURN[2:])
    act = np.array([float(out[f"chaser_cmd_exec_dv_rtn_{a}"]) for a in "rtn"])
    assert int(out["chaser_cmd_exec_id"]) == 1 and float(out["chaser_cmd_exec_epoch"]) == 700.0
    # error model: 2 % (1 sigma) magnitude, 1 deg (1 sigma) per axis; 4-sigma bounds
    assert abs(np.linalg.norm(act) / np.linalg.norm(dv_cmd) - 1.0) < 4 * 0.02
    tilt = math.degrees(math.acos(act @ dv_cmd / np.linalg.norm(act) / np.linalg.norm(dv_cmd)))
    assert tilt < 4 * math.sqrt(2.0)
    assert not np.array_equal(act, dv_cmd)  # the error model is active
    # the trajectory shows the reported dv: inertial velocity change (gravity-gradient part
    # over 100 s after the burn is ~1e-8 m/s) against the reported dv rotated to GCRF
    # with the RTN frame at the burn centre (rotation over the burn, (nT)^2/24 ~ 1e-4)
    from orbit_fmu.elements import rtn_basis
    centre = run_orbit(orbit_fmu, n_steps=70, start=start)
    dv_eci = rtn_basis(state_of(centre, "chaser")) @ act
    seen = state_of(out, "chaser")[3:] - state_of(ref, "chaser")[3:]
    assert np.linalg.norm(seen - dv_eci) < 0.01 * np.linalg.norm(dv_cmd)


def test_refused_commands(orbit_fmu):
    start = dict(ground_man_interval=0.0)
    too_big = (5, 900.0, 0.0, 0.2, 0.0)        # |dv| > max_dv = 0.1 m/s
    in_past = (6, 30.0, 0.0, 0.001, 0.0)       # issued at t = 100 s for a burn at 30 s
    out = run_orbit(orbit_fmu, n_steps=30, start=start, commands={2: too_big, 10: in_past})
    ref = run_orbit(orbit_fmu, n_steps=30, start=start)
    assert int(out["cmd_refused_count"]) == 2 and int(out["cmd_refused_id"]) == 6
    assert int(out["chaser_cmd_exec_id"]) == 0
    assert state_of(out, "chaser").tolist() == state_of(ref, "chaser").tolist()


def test_determinism_same_seed_same_bits(orbit_fmu):
    start = dict(ground_man_first=300.0, ground_man_interval=400.0, seed=21)
    cmds = {0: BURN, 20: (2, 900.0, 0.0, 0.001, -0.0002)}
    a = run_orbit(orbit_fmu, n_steps=100, start=start, commands=cmds)
    b = run_orbit(orbit_fmu, n_steps=100, start=start, commands=cmds)
    c = run_orbit(orbit_fmu, n_steps=100, start={**start, "seed": 22}, commands=cmds)
    assert int(a["leader_ground_man_count"]) == 2 and int(a["chaser_cmd_exec_id"]) == 2
    for name in STATE + REPORTS:
        assert np.asarray(a[name]).tobytes() == np.asarray(b[name]).tobytes(), name
    assert float(a["chaser_cmd_exec_dv_rtn_t"]) != float(c["chaser_cmd_exec_dv_rtn_t"])
    assert float(a["leader_ground_man_dv_rtn_t"]) != float(c["leader_ground_man_dv_rtn_t"])


def test_bad_parameter_fails_the_first_step(orbit_fmu):
    """An invalid parameter is logged at initialization and every doStep returns an error."""
    from fmpy.fmi1 import FMICallException
    with pytest.raises(FMICallException):
        run_orbit(orbit_fmu, n_steps=1, start=dict(leader_e=2.0))
