"""The Du window of the in-plane guidance (Eqs. 34-38, 43): the stationary excursion of the pair,
the J2 drift in the control law, and the band kept in closed loop with a differential inclination.

The paper's worked example (Sec. II.D): Di = 0.001 deg, i.e. a Dix = a x 1.745e-5 = 120 m at
a = 6892 km, and N = 5.  With the TanDEM-X formation (a de = 299 m) Eq. (34) as printed gives
a dDu_dv = -14.1 m and Eq. (35) a dDu_J2 = +5.4 m for a Dix = +120 m.
"""

import math

import numpy as np
import pytest
import tolerances as tol

from du_band import NOMINAL_M, measure_du_band
from synthetic import secular_j2_rates_rad_s
from synthetic import LEADER_DEFAULT
from taff_fmu import guidance
from taff_fmu.constants import GM_EARTH_M3_S2
from taff_fmu.control import along_track_pair_at_latitude, second_maneuver_dv_t
from taff_fmu.roe import DA, DEX, DEY, DU
from taff_fmu.telecommands import Telecommands

pytestmark = pytest.mark.unit

A_M = LEADER_DEFAULT["a"]
I_RAD = LEADER_DEFAULT["i"]
N_RAD_S = math.sqrt(GM_EARTH_M3_S2 / A_M**3)
ADIX_EXAMPLE_M = A_M * math.radians(0.001)  # 120.3 m


def simulate_law_du(*, adix_m: float, n_orbits: int, paper_du_law: bool, cycles: int = 40, samples_per_orbit: int = 400) -> tuple[np.ndarray, guidance.CycleGuidance]:
    """a Du over the last control cycle of ``cycles``, under the guidance law with the linear mean-ROE dynamics.

    Written independently of ``taff_fmu.dynamics``: Da constant between impulses, a Du drifting at
    -3/2 n Da (Eq. 19) plus the J2 rate of a differential inclination, d(u_dot)/di x a Dix with the
    secular rates of ``synthetic.secular_j2_rates_rad_s`` (numerical derivative); De turning at the perigee rate; an
    along-track impulse dv at u changing Da by -2 dv / n and a De by -(2 dv / n)(cos u, sin u)
    (Gauss, near-circular orbit).  The law under test: ``plan_cycle``, Eq. (43) ``target_da_m``,
    Eq. (29) at the location of Eq. (30), Eq. (44) for the second burn.  No noise, perfect knowledge.
    """
    n, orbit = N_RAD_S, 2.0 * math.pi / N_RAD_S
    period = n_orbits * orbit
    _, argp_dot, _ = secular_j2_rates_rad_s(A_M, 0.0, I_RAD)
    h = 1e-7
    u_dot = [sum(secular_j2_rates_rad_s(A_M, 0.0, I_RAD + s * h)[1:]) for s in (-1.0, 1.0)]
    du_j2_rate = (u_dot[1] - u_dot[0]) / (2.0 * h) * adix_m  # a Du drift of the differential inclination (m/s)
    nominal = np.array(NOMINAL_M)
    nominal[3] = adix_m
    g = guidance.plan_cycle(roe_nominal_m=nominal, n_orbits=n_orbits, n_rad_s=n, a_m=A_M, i_rad=I_RAD, paper_du_law=paper_du_law)

    x = nominal.copy()  # Da, a De, ..., a Du
    t = 0.0
    times, dus = [], []

    def coast(t_end: float, record: bool) -> None:
        nonlocal t
        rate = -1.5 * n * x[DA] + du_j2_rate
        if record:
            for tau in np.linspace(t, t_end, max(2, int((t_end - t) / orbit * samples_per_orbit))):
                times.append(tau)
                dus.append(x[DU] + rate * (tau - t))
        x[DU] += rate * (t_end - t)
        turn = argp_dot * (t_end - t)
        c, s = math.cos(turn), math.sin(turn)
        x[DEX], x[DEY] = c * x[DEX] - s * x[DEY], s * x[DEX] + c * x[DEY]
        t = t_end

    def impulse(dv_t: float, u: float) -> None:
        x[DA] -= 2.0 * dv_t / n
        x[DEX] -= 2.0 * dv_t / n * math.cos(u)
        x[DEY] -= 2.0 * dv_t / n * math.sin(u)

    t1 = 0.25 * orbit
    for k in range(cycles):
        record = k == cycles - 1
        coast(t1, False)
        dde = g.ade_desired_m - x[[DEX, DEY]]
        u1 = math.atan2(dde[1], dde[0])
        # the first burn at the passage of u1 nearest one period after the previous one (u = n t)
        t_burn = t1 + ((u1 - n * t1 + math.pi) % (2.0 * math.pi) - math.pi) / n
        coast(t_burn, False)
        dde = g.ade_desired_m - x[[DEX, DEY]]
        c = float(dde @ (math.cos(u1), math.sin(u1)))
        da_t = guidance.target_da_m(
            adu_target_m=g.adu_target_m, adu_now_m=x[DU], da_now_m=x[DA], ade_correction_norm_m=c, n_orbits=n_orbits, du_drift_other_m=g.du_drift_other_m
        )
        dv1, _, _ = along_track_pair_at_latitude(ade_correction_m=dde, da_correction_m=da_t - x[DA], u1_rad=u1, n_rad_s=n)
        impulse(dv1, u1)
        coast(t_burn + math.pi / n, record)
        impulse(second_maneuver_dv_t(da_target_m=da_t, da_now_m=x[DA], n_rad_s=n), u1 + math.pi)
        coast(t_burn + period, record)
        t1 = t_burn + period
    return np.array(dus) - nominal[DU], g


@pytest.mark.parametrize("n_orbits", [3, 5, 15])
@pytest.mark.parametrize("adix_m", [0.0, ADIX_EXAMPLE_M, -ADIX_EXAMPLE_M])
def test_stationary_excursion_and_window_against_a_simulation_of_the_law(n_orbits, adix_m):
    """In the stationary cycle the pair's excursion is Eq. (34) times (1 - 1/(2N)), whatever the J2
    drift (docs/taff.md), and the window is centred on Du^n: the simulated band is
    [-|dDu_dv|/2, +|dDu_dv|/2].  Tolerance 1e-4 of the excursion: the derivation takes the pair as
    restoring De^man exactly, while De turns between the two burns (a term second order in
    delta phi_T; measured 6e-5 at N = 15, where delta phi_T = 0.06 rad)."""
    du, g = simulate_law_du(adix_m=adix_m, n_orbits=n_orbits, paper_du_law=False)
    dphi = guidance.eccentricity_phase_drift_rad(n_rad_s=N_RAD_S, a_m=A_M, i_rad=I_RAD, period_s=g.period_s)
    ade_n = np.array(NOMINAL_M[1:3])
    exact = guidance.du_excursion_stationary_m(ade_nominal_m=ade_n, phase_drift_rad=dphi, n_orbits=n_orbits)
    printed = guidance.du_excursion_maneuver_pair_m(ade_nominal_m=ade_n, phase_drift_rad=dphi)
    assert exact == pytest.approx((1.0 - 1.0 / (2 * n_orbits)) * printed, rel=1e-12)
    tol = 1e-4 * abs(exact)
    assert np.ptp(du) == pytest.approx(abs(exact), abs=tol)
    assert du.max() == pytest.approx(g.du_window_half_width_m, abs=tol)
    assert du.min() == pytest.approx(-g.du_window_half_width_m, abs=tol)


def test_the_papers_law_shifts_the_band_by_half_the_j2_drift():
    """The paper's law (Eq. 43 without the J2 drift, Eq. 38 with it): each period ends dDu_J2 beyond
    Du^t, the same Da cycle, so the same band width, shifted by dDu_J2 / 2 off the window's centre and
    by dDu_J2 beyond the promised edge ([-2.7, +10.2] m against a promised 4.4 m)."""
    du, g = simulate_law_du(adix_m=ADIX_EXAMPLE_M, n_orbits=5, paper_du_law=True)
    assert g.du_drift_j2_m == pytest.approx(5.4, abs=0.05)  # Eq. (35), the worked example's 5.8 m at 500 km
    printed = g.du_excursion_m - g.du_drift_j2_m
    tol = 1e-4 * abs(printed)  # as in the test above
    assert np.ptp(du) == pytest.approx(abs(printed) * 0.9, abs=tol)  # (1 - 1/(2N)) of Eq. (34) as printed
    assert 0.5 * (du.max() + du.min()) == pytest.approx(0.5 * g.du_drift_j2_m + 0.5 * (abs(printed) - abs(printed) * 0.9), abs=tol)
    assert du.max() - g.du_window_half_width_m == pytest.approx(g.du_drift_j2_m, abs=tol)


def test_the_papers_law_is_the_printed_eq38_and_eq43():
    """tc_paper_du_law: Eq. (34) as printed plus Eq. (35) in the window (Eqs. 37-38), nothing in Eq. (43);
    with the drift compensation J2 and drag in Eq. (43) and the window on Eq. (34) as printed."""
    nominal = np.array(NOMINAL_M)
    nominal[3] = 20.0
    g = guidance.plan_cycle(roe_nominal_m=nominal, n_orbits=3, n_rad_s=N_RAD_S, a_m=A_M, i_rad=I_RAD, paper_du_law=True)
    dphi = guidance.eccentricity_phase_drift_rad(n_rad_s=N_RAD_S, a_m=A_M, i_rad=I_RAD, period_s=g.period_s)
    du_dv = guidance.du_excursion_maneuver_pair_m(ade_nominal_m=nominal[[DEX, DEY]], phase_drift_rad=dphi)
    du_j2 = guidance.du_drift_j2_m(adix_m=20.0, n_rad_s=N_RAD_S, a_m=A_M, i_rad=I_RAD, period_s=g.period_s)
    assert g.adu_target_m == pytest.approx(65.0 - 0.5 * (du_dv + du_j2), abs=tol.GUIDANCE_M) and g.du_drift_other_m == 0.0
    rate = 1e-7
    gc = guidance.plan_cycle(
        roe_nominal_m=nominal, n_orbits=3, n_rad_s=N_RAD_S, a_m=A_M, i_rad=I_RAD, da_rate_m_s=rate, compensate_drift=True, paper_du_law=True
    )
    drag = guidance.du_drift_differential_drag_m(da_rate_m_s=rate, n_rad_s=N_RAD_S, period_s=gc.period_s)
    assert gc.adu_target_m == pytest.approx(65.0 - 0.5 * du_dv, abs=tol.GUIDANCE_M)
    assert gc.du_drift_other_m == pytest.approx(du_j2 + drag, abs=tol.GUIDANCE_M)
    # the default law: J2 always in Eq. (43), drag only when compensating
    d = guidance.plan_cycle(roe_nominal_m=nominal, n_orbits=3, n_rad_s=N_RAD_S, a_m=A_M, i_rad=I_RAD, da_rate_m_s=rate)
    assert d.du_drift_other_m == pytest.approx(du_j2, abs=tol.GUIDANCE_M) and d.adu_target_m == pytest.approx(65.0 - 0.5 * du_dv * (1 - 1 / 6), abs=1e-12)


CLOSED_LOOP_ALLOWANCE_M = 1.0
"""The acceptance bound: the promised window + 1 m + 5 %."""


def within_promise(band) -> bool:
    return band.peak_m <= 1.05 * band.promised_half_width_m + CLOSED_LOOP_ALLOWANCE_M


@pytest.mark.closedloop
@pytest.mark.parametrize("compensate", [False, True])
@pytest.mark.parametrize("adix_m", [120.0, -120.0])
def test_closed_loop_du_band_keeps_its_promised_window_with_a_differential_inclination(adix_m, compensate):
    """Closed loop on the mean-element J2 truth (tests/synthetic.py, SecularJ2Truth), N = 5, noise-free measurements
    (the law alone; with Table 2 noise the Da error at the second burn, ~0.02 m, adds ~1 m a period:
    docs/taff.md).  The band of a steady period stays within the promise + 1 m + 5 % and is centred on
    Du^n within 1 m (measured: [-5.9, +6.7] m against 6.35 m, whichever sign and compensation; the
    0.4 m offset is the filter's Du bias against the mean ROE)."""
    band = measure_du_band(adix_m=adix_m, compensate=compensate, noise_scale=0.0)
    assert band.promised_half_width_m == pytest.approx(6.35, abs=0.01)  # 0.9 x 14.1 / 2
    assert within_promise(band), band
    assert abs(band.centre_m) < 1.0, band


@pytest.mark.closedloop
def test_closed_loop_with_the_papers_law_breaks_its_promise():
    """The same closed loop with tc_paper_du_law: the band runs dDu_J2 = 5.4 m past the promised
    4.4 m (main before the pair and Du-law work: [-2.4, +10.1] m noise-free) and is off-centre by ~3 m."""
    band = measure_du_band(adix_m=120.0, compensate=False, paper_law=True, noise_scale=0.0)
    assert band.promised_half_width_m == pytest.approx(4.36, abs=0.01)  # (14.1 - 5.4) / 2
    assert not within_promise(band) and band.high_m > band.promised_half_width_m + 4.0, band
    assert band.centre_m > 2.5, band


def test_the_paper_law_telecommand_reaches_the_flight_software_through_the_fmu():
    from taff_fmu.interface import BOOLEAN, TELECOMMANDS
    from taff_fmu.taff_slave import Taff

    slave = Taff(instance_name="taff")
    assert slave.tc_paper_du_law is False and Telecommands().paper_du_law is False
    for name in (v.name for v in TELECOMMANDS if v.type == BOOLEAN):
        slave._last_tc_inputs = None
        before = getattr(slave._telecommands(), name[3:])
        setattr(slave, name, not before)
        assert getattr(slave._telecommands(), name[3:]) is (not before), name
        setattr(slave, name, before)
