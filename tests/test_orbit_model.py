"""Fast tests of the orbit unit's model code (no FMI): orbit_fmu.{config,elements,forces,thrusters,model}."""

from __future__ import annotations

import math

import brahe as bh
import numpy as np
import pytest
import tolerances as tol

from orbit_fmu import forces
from orbit_fmu.config import OrbitConfig, OrbitConfigError, SpacecraftConfig
from orbit_fmu.elements import chaser_elements_from_roe, roe_from_elements, rtn_basis
from orbit_fmu.model import Command, OrbitModel, brahe_epoch, initial_states
from orbit_fmu.thrusters import (Refusal, RefusalReason, plan_command_burn, plan_ground_burn,
                                 spawn_streams, tilt)

pytestmark = pytest.mark.unit

D2R = math.pi / 180.0
CONSERVATIVE_OFF = dict(drag_enabled=False, srp_enabled=False, third_body_enabled=False,
                        relativity_enabled=False, ground_man_interval=0.0)


@pytest.fixture(scope="module")
def default_cfg() -> OrbitConfig:
    return OrbitConfig()


def leader_elements(cfg: OrbitConfig) -> np.ndarray:
    return np.array([cfg.leader_a, cfg.leader_e, cfg.leader_i_deg * D2R, cfg.leader_raan_deg * D2R,
                     cfg.leader_argp_deg * D2R, cfg.leader_mean_anomaly_deg * D2R])


# -- configuration ---------------------------------------------------------------------
@pytest.mark.parametrize("changes, field", [
    (dict(leader_e=1.5), "leader_e"),
    (dict(gravity_degree=121), "gravity_degree"),
    (dict(epoch_utc="yesterday"), "epoch_utc"),
    (dict(epoch_utc="2012-06-01T02:00:00+02:00"), "epoch_utc"),
    (dict(max_dv=0.0), "max_dv"),
    (dict(thrust_n=float("nan")), "thrust_n"),
    (dict(chaser=SpacecraftConfig(mass=-1.0)), "chaser_mass"),
    (dict(roe0_du=1.0e6), "roe0_du"),
])
def test_config_errors_name_the_field(changes, field):
    with pytest.raises(OrbitConfigError, match=f"'{field}'"):
        OrbitConfig(**changes)


def test_ground_plan_starting_before_t0_is_rejected():
    with pytest.raises(OrbitConfigError, match="ground_man_first"):
        OrbitModel(OrbitConfig(ground_man_first=0.0))


# -- Eq. (4) ---------------------------------------------------------------------------
def test_roe_inverse_round_trip(default_cfg):
    leader = leader_elements(default_cfg)
    roe = np.array([12.0, -150.0, -259.0, 30.0, 500.0, 65.0])
    back = roe_from_elements(leader, chaser_elements_from_roe(leader, roe))
    assert np.allclose(back, roe, rtol=0.0, atol=1e-6)  # m; exact inverse up to rounding


def test_initial_states_reproduce_roe0_through_brahe_elements(default_cfg):
    """Independent path: brahe's Cartesian -> Keplerian conversion of both initial states."""
    x_l, x_c = initial_states(default_cfg)
    oe_l = np.asarray(bh.state_eci_to_koe(x_l, bh.AngleFormat.RADIANS))
    oe_c = np.asarray(bh.state_eci_to_koe(x_c, bh.AngleFormat.RADIANS))
    roe = roe_from_elements(oe_l, oe_c)
    cfg = default_cfg
    expected = [cfg.roe0_da, cfg.roe0_dex, cfg.roe0_dey, cfg.roe0_dix, cfg.roe0_diy, cfg.roe0_du]
    assert np.allclose(roe, expected, rtol=0.0, atol=1e-3)  # 1 mm: conversion round-off


def test_roe_sign_convention_leader_minus_chaser():
    """Du > 0: the leader is ahead of the chaser, Dr_T ~ +a Du (Eq. 8, row 2, at t0)."""
    cfg = OrbitConfig(roe0_dex=0.0, roe0_dey=0.0, roe0_diy=0.0, roe0_du=100.0, leader_e=0.0)
    x_l, x_c = initial_states(cfg)
    dr_rtn = rtn_basis(x_c).T @ (x_l[:3] - x_c[:3])
    assert dr_rtn[1] == pytest.approx(100.0, abs=0.01)
    assert abs(dr_rtn[0]) < 0.01 and abs(dr_rtn[2]) < 0.01
    # Da > 0: the leader's orbit is higher (Dr_R = +Da at t0, Eq. 8 row 1, e = 0)
    x_l, x_c = initial_states(cfg.replace(roe0_du=0.0, roe0_da=20.0))
    dr_rtn = rtn_basis(x_c).T @ (x_l[:3] - x_c[:3])
    assert dr_rtn[0] == pytest.approx(20.0, abs=0.01)


# -- Earth orientation -----------------------------------------------------------------
def test_ecef_matches_brahe_gcrf_to_itrf(default_cfg):
    forces.use_bundled_data()
    epoch0 = brahe_epoch(default_cfg)
    earth = forces.EarthOrientation(epoch0)
    x_l, _ = initial_states(default_cfg)
    for t in (0.0, 137.0, 599.99, 3600.0 * 5 + 17.5, 86400.0 * 3 + 1.0):
        mine = earth.gcrf_to_itrf(t, x_l)[0]
        ref = np.asarray(bh.state_gcrf_to_itrf(epoch0 + t, x_l))
        assert np.linalg.norm(mine[:3] - ref[:3]) < 1e-4   # 0.1 mm (BPN interpolation)
        assert np.linalg.norm(mine[3:] - ref[3:]) < 1e-7   # m/s


# -- thrusters -------------------------------------------------------------------------
def _plan(cfg, *, dv, epoch=1000.0, step_start=0.0, rng=None):
    return plan_command_burn(ident=7, epoch=epoch, dv_rtn=np.asarray(dv), step_start=step_start,
                             period_s=5700.0, cfg=cfg, mass=1340.0,
                             rng=rng if rng is not None else np.random.default_rng(0))


@pytest.mark.parametrize("kwargs, reason", [
    (dict(dv=[0.0, 0.2, 0.0]), RefusalReason.DV_TOO_LARGE),
    (dict(dv=[0.0, 0.001, 0.0], epoch=10.0, step_start=0.0), RefusalReason.PAST_START),  # T = 33.5 s
    (dict(dv=[0.0, float("nan"), 0.0]), RefusalReason.INVALID),
    (dict(dv=[0.0, 0.0, 0.0]), RefusalReason.INVALID),
])
def test_command_refusals(default_cfg, kwargs, reason):
    result = _plan(default_cfg, **kwargs)
    assert isinstance(result, Refusal) and result.reason is reason and result.ident == 7


def test_command_longer_than_half_an_orbit_is_refused(default_cfg):
    cfg = default_cfg.replace(max_dv=1.0)
    # 0.09 m/s at 40 mN and 1340 kg: 3015 s > 2850 s = half of 5700 s
    result = _plan(cfg, dv=[0.0, 0.09, 0.0], epoch=5000.0)
    assert isinstance(result, Refusal) and result.reason is RefusalReason.TOO_LONG


def test_burn_timing_centred_on_epoch(default_cfg):
    burn = _plan(default_cfg, dv=[0.0, 0.0015, 0.0], epoch=1000.0)
    duration = 0.0015 * 1340.0 / 0.040   # |dv| m / F
    assert burn.t_start == pytest.approx(1000.0 - duration / 2) and burn.t_end == pytest.approx(1000.0 + duration / 2)


@pytest.mark.closedloop
def test_command_error_statistics(default_cfg):
    """2 % magnitude and 1 deg per-axis direction errors: sample statistics of 4000 draws."""
    rng = np.random.default_rng(123)
    dv = np.array([0.0005, 0.0012, -0.0003])
    ratios, angles = [], []
    for _ in range(4000):
        b = _plan(default_cfg, dv=dv, rng=rng)
        act = np.asarray(b.dv_act_rtn)
        ratios.append(np.linalg.norm(act) / np.linalg.norm(dv))
        angles.append(math.degrees(math.acos(np.clip(act @ dv / np.linalg.norm(act) / np.linalg.norm(dv), -1, 1))))
    ratios, angles = np.array(ratios), np.array(angles)
    # standard error of a std estimate with n = 4000 is ~1.1 %: 5 % bounds are > 4 sigma
    assert np.std(ratios) == pytest.approx(0.02, rel=0.05)
    assert np.mean(ratios) == pytest.approx(1.0, abs=4 * 0.02 / math.sqrt(4000))
    # total tilt of two independent 1-deg axes is Rayleigh: RMS = sqrt(2) deg
    assert math.sqrt(np.mean(angles ** 2)) == pytest.approx(math.sqrt(2.0), rel=0.05)


def test_tilt_is_a_rotation_by_the_given_angle():
    u = np.array([0.3, -0.4, 0.866])
    u /= np.linalg.norm(u)
    w = tilt(u, math.radians(3.0), math.radians(4.0))
    assert np.linalg.norm(w) == pytest.approx(1.0, abs=1e-15)
    assert math.degrees(math.acos(u @ w)) == pytest.approx(5.0, abs=1e-9)


def test_streams_are_reproducible_and_independent():
    a, b = spawn_streams(5), spawn_streams(5)
    for key in a:
        assert np.array_equal(a[key].standard_normal(4), b[key].standard_normal(4))
    c = spawn_streams(5)
    assert not np.array_equal(c["ground_leader"].standard_normal(4), c["ground_chaser"].standard_normal(4))


def test_ground_burn_is_along_track_magnitude_error_only(default_cfg):
    b = plan_ground_burn(who="leader", ordinal=2, cfg=default_cfg, mass=1340.0, rng=np.random.default_rng(1))
    assert b.epoch == default_cfg.ground_man_first + default_cfg.ground_man_interval
    assert b.dv_cmd_rtn == (0.0, 0.05, 0.0)
    assert b.dv_act_rtn[0] == 0.0 and b.dv_act_rtn[2] == 0.0 and b.dv_act_rtn[1] != 0.05
    assert b.duration == pytest.approx(0.05 * 1340.0 / 1.0)
    assert plan_ground_burn(who="leader", ordinal=1, cfg=default_cfg.replace(ground_man_interval=0.0),
                            mass=1340.0, rng=np.random.default_rng(1)) is None


# -- the model -------------------------------------------------------------------------
def _run(model: OrbitModel, t0: float, t1: float, commands=None, h=10.0):
    commands = commands or {}
    cmd = Command()
    k0, k1 = int(round(t0 / h)), int(round(t1 / h))
    for k in range(k0, k1):
        cmd = commands.get(k, cmd)
        model.update(k * h, (k + 1) * h, cmd)
    return dict(model.out)


def _state(out, who, frame="eci"):
    return np.array([out[f"{who}_{q}_{frame}_{a}"] for q in ("r", "v") for a in "xyz"])


def test_interpolated_outputs_match_exact_propagation():
    """Full force model: the output at step ends (interpolated) against brahe propagated
    exactly to the same epoch from the same initial state (same integrator settings)."""
    cfg = OrbitConfig(ground_man_interval=0.0)
    model = OrbitModel(cfg)
    x_l, _ = initial_states(cfg)
    worst = 0.0
    for t_check in (1230.0, 2000.0, 3570.0):
        out = _run(model, model.t, t_check)
        prop = bh.NumericalOrbitPropagator(model.epoch0, x_l, forces.propagation_config(cfg),
                                           forces.force_model(cfg), forces.spacecraft_params(cfg.leader))
        prop.propagate_to(model.epoch0 + t_check)
        worst = max(worst, np.linalg.norm(_state(out, "leader")[:3] - np.asarray(prop.current_state())[:3]))
    assert worst < 1e-3  # 1 mm: interpolation + step-sequence difference


def _burn_case(kind: str):
    """A config and commands with one chaser burn of about 67 s centred at 1000 s: the ground
    plan's (1 N, 5 cm/s, both satellites) or a TAFF command's (40 mN, 2 mm/s)."""
    if kind == "ground":
        return OrbitConfig(ground_man_first=1000.0, ground_man_interval=1.0e7, seed=5), {}
    return (OrbitConfig(ground_man_interval=0.0, seed=5),
            {0: Command(cmd_id=1, cmd_epoch=1000.0, cmd_dv_rtn=(0.0, 0.002, 0.0))})


def _constant_rtn_thrust(a_rtn_m_s2: np.ndarray):
    """brahe control input: a constant acceleration in the satellite's own RTN frame (R = r/|r|,
    N = r x v/|r x v|, T = N x R), written here apart from the orbit unit's."""
    def control(_t, x, _params):
        r, v = np.asarray(x[:3]), np.asarray(x[3:6])
        e_r = r / np.linalg.norm(r)
        h = np.cross(r, v)
        e_n = h / np.linalg.norm(h)
        out = np.zeros(6)
        out[3:6] = np.column_stack((e_r, np.cross(e_n, e_r), e_n)) @ a_rtn_m_s2
        return out
    return control


@pytest.mark.parametrize("kind", ["ground", "command"])
def test_outputs_inside_a_burn_are_exact_states(kind):
    """Step ends inside a finite burn: the outputs against brahe integrated exactly to each of
    them, by fresh propagators of this test's own (no interpolation): from the initial state to
    the burn's start without thrust, then with the burn's constant RTN acceleration.  brahe's
    stored accelerations leave the control input out, so a Hermite interpolation inside a burn
    is off by the thrust (3 cm and 2 mm/s inside the 7.4e-4 m/s^2 ground burn); the model
    integrates to every step end inside a burn instead."""
    cfg, commands = _burn_case(kind)
    model = OrbitModel(cfg)
    outputs, cmd = {}, Command()
    for k in range(0, 120):
        cmd = commands.get(k, cmd)
        outputs[(k + 1) * 10.0] = _state(model.update(k * 10.0, (k + 1) * 10.0, cmd), "chaser")
    (burn,) = [b for b in model.executed if b.who == "chaser"]
    inside = [t for t in outputs if burn.t_start < t < burn.t_end]
    assert len(inside) >= 5

    def propagator(t0, x0, control=None):
        return bh.NumericalOrbitPropagator(model.epoch0 + t0, x0, forces.propagation_config(cfg), forces.force_model(cfg),
                                           forces.spacecraft_params(cfg.chaser), control_input=control)
    before = propagator(0.0, initial_states(cfg)[1])
    before.propagate_to(model.epoch0 + burn.t_start)
    x_start = np.asarray(before.current_state())
    thrust = _constant_rtn_thrust(np.asarray(burn.dv_act_rtn) / (burn.t_end - burn.t_start))
    worst_r = worst_v = 0.0
    for t in inside:
        ref = propagator(burn.t_start, x_start, thrust)
        ref.propagate_to(model.epoch0 + t)
        x = np.asarray(ref.current_state())
        worst_r = max(worst_r, np.linalg.norm(outputs[t][:3] - x[:3]))
        worst_v = max(worst_v, np.linalg.norm(outputs[t][3:] - x[3:]))
    # integration noise only; interpolated, as before, 3e-2 m and 2e-3 m/s inside the ground burn,
    # 1e-3 m and 9e-5 m/s inside the command burn
    assert worst_r < 1e-6 and worst_v < 1e-9


@pytest.mark.parametrize("kind", ["ground", "command"])
def test_a_state_taken_inside_a_burn_continues_bit_for_bit(kind):
    """OrbitModel.snapshot at a step end inside a burn, restored into a fresh model: the steps
    after it give the same bits as the model that went on (the FMU state and the checkpoints)."""
    cfg, commands = _burn_case(kind)
    going, cmd = OrbitModel(cfg), Command()
    for k in range(0, 99):   # t = 990 s: inside the burn
        cmd = commands.get(k, cmd)
        going.update(k * 10.0, (k + 1) * 10.0, cmd)
    assert any(b.t_start < 990.0 < b.t_end for b in going.pending)
    restored = OrbitModel(cfg)
    restored.restore(going.snapshot())
    for k in range(99, 130):
        a = dict(going.update(k * 10.0, (k + 1) * 10.0, cmd))
        b = dict(restored.update(k * 10.0, (k + 1) * 10.0, cmd))
        assert a == b, f"step {k}"


def test_burn_changes_velocity_by_the_reported_dv():
    """Burn through the model vs. the same model without it: the velocity difference right
    after the burn, in the chaser's RTN frame, equals the reported actual dv (to 1 %
    of |dv|: gravity-gradient and frame-rotation effects over a 40 s burn are ~1e-4)."""
    cfg = OrbitConfig(ground_man_interval=0.0, seed=3)
    dv = (0.0002, 0.0015, -0.0004)
    with_burn, without = OrbitModel(cfg), OrbitModel(cfg)
    cmd = {10: Command(cmd_id=1, cmd_epoch=700.0, cmd_dv_rtn=dv)}
    out_b = _run(with_burn, 0.0, 800.0, cmd)
    x_centre = _state(_run(without, 0.0, 700.0), "chaser")   # RTN frame at the burn centre
    out_n = _run(without, 700.0, 800.0)
    assert out_b["chaser_cmd_exec_id"] == 1 and out_b["chaser_cmd_exec_epoch"] == 700.0
    act = np.array([out_b[f"chaser_cmd_exec_dv_rtn_{a}"] for a in "rtn"])
    x_b, x_n = _state(out_b, "chaser"), _state(out_n, "chaser")
    dv_seen = rtn_basis(x_centre).T @ (x_b[3:] - x_n[3:])
    # 100 s after the burn centre the inertial velocity difference has changed by the gravity
    # gradient only, n^2 |dr| t ~ 1e-8 m/s; the thrust turning with RTN over the 40 s burn
    # differs from fixed centre axes by (n T)^2 / 24 ~ 1e-4 of |dv|: both well inside 1 %
    assert np.linalg.norm(dv_seen - act) < 0.01 * np.linalg.norm(dv)
    # the actual dv against the command, within 4 sigma of the error model
    assert abs(np.linalg.norm(act) / np.linalg.norm(dv) - 1.0) < 4 * 0.02
    angle = math.degrees(math.acos(act @ np.asarray(dv) / np.linalg.norm(act) / np.linalg.norm(dv)))
    assert angle < 4 * math.sqrt(2.0)
    assert _state(out_b, "leader").tolist() == _state(out_n, "leader").tolist()  # leader untouched


def test_command_arriving_inside_integrated_span_cuts_back():
    """A command whose burn starts before the integration horizon is still executed exactly:
    the cut-back run equals (to integration precision) a run whose command came early."""
    cfg = OrbitConfig(ground_man_interval=0.0, seed=4)
    dv = (0.0, 0.001, 0.0)
    late, early = OrbitModel(cfg), OrbitModel(cfg)
    # issued at t = 400 s for a burn centred at 450 s (starts at 433 s < horizon ~1000 s)
    out_late = _run(late, 0.0, 900.0, {40: Command(cmd_id=1, cmd_epoch=450.0, cmd_dv_rtn=dv)})
    out_early = _run(early, 0.0, 900.0, {0: Command(cmd_id=1, cmd_epoch=450.0, cmd_dv_rtn=dv)})
    assert out_late["chaser_cmd_exec_id"] == out_early["chaser_cmd_exec_id"] == 1
    assert np.linalg.norm(_state(out_late, "chaser")[:3] - _state(out_early, "chaser")[:3]) < 1e-3


def _outputs_each_step(model, h, steps, commands):
    cmd, rows, ahead = Command(), [], 0
    for k in range(steps):
        cmd = commands.get(k, cmd)
        rows.append(dict(model.update(k * h, (k + 1) * h, cmd)))
        ahead = max(ahead, len(model._ahead))
    return rows, ahead


@pytest.mark.parametrize("h", [10.0, 3.3])
def test_outputs_computed_ahead_are_those_of_one_epoch_at_a_time(h):
    """The state outputs of the steps ahead, formed in one batch per integrated span, are those of
    one epoch at a time (docs/orbit.md, Numerics) to rounding: positions within 1e-8 m and velocities
    within 1e-11 m/s (~10 ulp, tests/tolerances.py; the stacked products may round otherwise than
    one at a time on other BLAS kernels), every event output identical: with a command cutting
    the span back and a ground maneuver. With 3.3 s steps (ends not exactly t + h) the model
    falls back to one epoch at a time."""
    cfg = OrbitConfig(ground_man_first=900.0, ground_man_interval=5000.0, seed=5)
    # issued at ~650 s for a burn starting at 747 s, inside the span integrated to ~866 s (the ground burn's start)
    commands = {int(650.0 / h): Command(cmd_id=1, cmd_epoch=800.0, cmd_dv_rtn=(0.0, 0.003, 0.001))}
    single = OrbitModel(cfg)
    single._foresee = False
    steps = int(1500.0 / h)
    ahead_rows, ahead = _outputs_each_step(OrbitModel(cfg), h, steps, commands)
    single_rows, _ = _outputs_each_step(single, h, steps, commands)
    assert ahead_rows[-1]["chaser_cmd_exec_id"] == 1 and ahead_rows[-1]["leader_ground_man_count"] == 1
    assert [sorted(r) for r in ahead_rows] == [sorted(r) for r in single_rows]
    for k, (got, want) in enumerate(zip(ahead_rows, single_rows)):
        for name, value in want.items():
            atol = tol.ORBIT_RADIUS_M if "_r_ec" in name else tol.ORBIT_SPEED_M_S if "_v_ec" in name else 0.0
            assert abs(got[name] - value) <= atol, f"step {k}: {name} {got[name]!r} != {value!r}"
    if h == 10.0:
        assert ahead > 50  # the batches did serve the outputs (600 s look-ahead: ~60 steps each)


def test_refused_command_is_reported_and_not_executed():
    cfg = OrbitConfig(ground_man_interval=0.0)
    model, ref = OrbitModel(cfg), OrbitModel(cfg)
    out = _run(model, 0.0, 300.0, {5: Command(cmd_id=9, cmd_epoch=40.0, cmd_dv_rtn=(0.0, 0.001, 0.0))})
    out_ref = _run(ref, 0.0, 300.0)
    assert out["cmd_refused_count"] == 1 and out["cmd_refused_id"] == 9 and out["chaser_cmd_exec_id"] == 0
    assert _state(out, "chaser").tolist() == _state(out_ref, "chaser").tolist()


def test_ground_maneuvers_both_satellites_reported():
    cfg = OrbitConfig(ground_man_first=200.0, ground_man_interval=400.0, seed=2)
    model = OrbitModel(cfg)
    out = _run(model, 0.0, 700.0)
    # burns centred at 200 s and 600 s, 67 s long: both completed by 700 s
    for who in ("leader", "chaser"):
        assert out[f"{who}_ground_man_count"] == 2
        assert out[f"{who}_ground_man_epoch"] == 600.0
        assert out[f"{who}_ground_man_dv_cmd_rtn_t"] == 0.05
        assert abs(out[f"{who}_ground_man_dv_rtn_t"] / 0.05 - 1.0) < 4 * 0.02
    assert out["leader_ground_man_dv_rtn_t"] != out["chaser_ground_man_dv_rtn_t"]  # uncorrelated


def test_two_body_energy_is_conserved_over_an_orbit():
    cfg = OrbitConfig(gravity_degree=0, **CONSERVATIVE_OFF)
    model = OrbitModel(cfg)
    x0 = initial_states(cfg)[0]

    def energy(x):
        return 0.5 * x[3:] @ x[3:] - bh.GM_EARTH / np.linalg.norm(x[:3])

    out = _run(model, 0.0, 6000.0)
    # dE/E = da/a: 1e-11 of 6892 km is 0.07 mm of semimajor axis
    assert abs(energy(_state(out, "leader")) / energy(x0) - 1.0) < 1e-11
