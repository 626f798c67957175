"""The truth does not borrow the code under test: the orbit unit, the gnss unit and the master's
truth geometry import nothing of ``taff_fmu`` (its spec aside), and their own conversions agree
with the flight software's, so a convention error in either would show here.

The truth-side functions are written from the paper's definitions (Eqs. 4, 5, 8, 45, 47-48);
over random near-circular formations they agree with ``taff_fmu``'s to rounding (a few ulp of
each quantity, tests/tolerances.py), and with an outside reference where one exists (brahe's Keplerian
elements, its rotation rate and GM).
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest
import tolerances as tol

from taff_fmu import frames as fsw_frames
from taff_fmu import roe as fsw_roe

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parents[1]
TRUTH_FILES = [*sorted((REPO / "orbit_fmu").glob("*.py")), *sorted((REPO / "gnss_fmu").glob("*.py")),
               *sorted((REPO / "master" / "truth").glob("*.py")), *sorted((REPO / "master" / "results").glob("*.py")),
               *sorted((REPO / "master" / "engine").glob("*.py"))]


def test_the_truth_side_imports_nothing_of_the_flight_software():
    for path in TRUTH_FILES:
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0 else [])
            assert not [n for n in names if n.split(".")[0] == "taff_fmu"], f"{path.relative_to(REPO)} imports {names}"


def _formations(n: int, seed: int = 5):
    """Random leader elements (514 km-ish, near-circular, near-polar) and ROE up to 2 km."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        leader = np.array([rng.uniform(6.7e6, 7.2e6), rng.uniform(0.0, 0.01), rng.uniform(0.3, 2.8),
                           rng.uniform(0, 2 * math.pi), rng.uniform(0, 2 * math.pi), rng.uniform(0, 2 * math.pi)])
        yield leader, rng.uniform(-2000.0, 2000.0, 6)


def test_orbit_units_eq4_and_its_inverse_agree_with_the_flight_softwares():
    from orbit_fmu.elements import chaser_elements_from_roe, roe_from_elements

    for leader, roe in _formations(200):
        chaser = chaser_elements_from_roe(leader, roe)
        fsw_chaser = fsw_roe.chaser_elements_from_roe(fsw_roe.KeplerianElements(*leader), roe)
        tol.assert_keplerian_close(chaser, np.array(fsw_chaser))
        truth = roe_from_elements(leader, chaser)
        fsw = fsw_roe.roe_from_elements(fsw_roe.KeplerianElements(*chaser), fsw_roe.KeplerianElements(*leader))
        np.testing.assert_allclose(truth, fsw, rtol=0, atol=tol.ROE_FROM_ELEMENTS_M)
        np.testing.assert_allclose(truth, roe, rtol=0, atol=1e-6)  # the inverse is exact up to rounding (m)


def _states(n: int, seed: int = 7):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        r = rng.normal(size=3)
        r *= rng.uniform(6.7e6, 7.2e6) / np.linalg.norm(r)
        v = np.cross(rng.normal(size=3), r)
        v *= 7.5e3 / np.linalg.norm(v)
        yield r, v + rng.normal(scale=10.0, size=3)


def test_the_units_hill_frames_agree_with_the_flight_softwares():
    from gnss_fmu.frames import rtn_basis_ecef
    from master.truth.geometry import hill_rows, inertial_velocity_ecef
    from orbit_fmu.elements import rtn_basis

    for r, v in _states(200):
        fsw_rows = np.array(fsw_frames.hill_frame(r, v))
        np.testing.assert_allclose(rtn_basis(np.concatenate((r, v))), fsw_rows.T, rtol=0, atol=tol.UNIT_VECTOR)
        np.testing.assert_allclose(hill_rows(r, v), fsw_rows, rtol=0, atol=tol.UNIT_VECTOR)
        np.testing.assert_allclose(inertial_velocity_ecef(r, v), fsw_frames.inertial_velocity_from_ecef(r, v),
                                   rtol=0, atol=tol.ORBIT_SPEED_M_S)
        np.testing.assert_allclose(rtn_basis_ecef(r, v), np.array(fsw_frames.hill_frame(r, fsw_frames.inertial_velocity_from_ecef(r, v))).T,
                                   rtol=0, atol=tol.UNIT_VECTOR)
        np.testing.assert_allclose(hill_rows(r, v) @ hill_rows(r, v).T, np.eye(3), rtol=0, atol=tol.UNIT_VECTOR)  # orthonormal


def test_the_masters_truth_geometry_agrees_with_the_flight_softwares():
    from master.truth.geometry import argument_of_latitude_rad, hill_rows, hill_state_matrix

    for (r, v), (_, roe) in zip(_states(100), _formations(100)):
        e_n = hill_rows(r, v)[2]
        u, i = argument_of_latitude_rad(r, e_n), fsw_frames.inclination_rad(e_n)
        tol.assert_angles_close(u, fsw_frames.argument_of_latitude_rad(r, e_n))
        np.testing.assert_allclose(hill_state_matrix(u, i), fsw_roe.hill_state_matrix(u, i), rtol=0, atol=tol.SMALL_MATRIX)
        np.testing.assert_allclose(hill_state_matrix(u, i)[:3] @ roe, fsw_roe.position_jacobian(u, i) @ roe,
                                   rtol=0, atol=tol.FORMATION_M)


def test_the_truth_sides_constants_are_brahes():
    import brahe

    from gnss_fmu import constants as sensor
    from master.truth.geometry import OMEGA_EARTH_RAD_S as MASTER_OMEGA
    from orbit_fmu.interface import GM_EARTH_M3_S2
    from taff_fmu import constants as flight

    assert sensor.OMEGA_EARTH_RAD_S == MASTER_OMEGA == brahe.OMEGA_EARTH == flight.OMEGA_EARTH_RAD_S
    assert GM_EARTH_M3_S2 == sensor.GM_EARTH_M3_S2 == brahe.GM_EARTH == flight.GM_EARTH_M3_S2
    assert sensor.R_EARTH_M == brahe.R_EARTH == flight.R_EARTH_M
    # J2: the sensor's and the flight software's are EGM2008's; brahe's differs by 9e-6 in relative terms
    assert sensor.J2 == flight.J2 and abs(brahe.J2_EARTH / sensor.J2 - 1.0) < 1e-5


def test_roe_true_against_an_independent_definition():
    """Eq. (4) on brahe's osculating elements of two states built from known elements (tests/synthetic)."""
    from synthetic import elements_to_state

    from master.truth.geometry import osculating_elements
    from orbit_fmu.elements import chaser_elements_from_roe, roe_from_elements

    leader = np.array([6892e3, 0.001, math.radians(97.44), math.radians(159.6), math.radians(90.0), 0.3])
    roe = np.array([10.0, -150.0, -259.0, 20.0, 500.0, 65.0])
    chaser = chaser_elements_from_roe(leader, roe)
    row = {}
    for who, el in (("leader", leader), ("chaser", chaser)):
        r, v = elements_to_state(*el)
        row.update({f"{who}_{q}_eci_{a}": float(x) for q, vec in (("r", r), ("v", v)) for a, x in zip("xyz", vec)})
    got = roe_from_elements(osculating_elements(row, "leader"), osculating_elements(row, "chaser"))
    np.testing.assert_allclose(got, roe, rtol=0, atol=1e-3)  # 1 mm: the state round trip through brahe
    with pytest.raises(AssertionError):
        np.testing.assert_allclose(-got, roe, rtol=0, atol=1e-3)  # the sign convention is not symmetric


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_non_finite_solution_flagged_valid_gives_its_error_without_a_warning(bad):
    """The nan_solution fault hands taff a NaN or inf position flagged valid: the row's GPS
    error is then non-finite, as it is, and numpy prints no 'invalid value' warning; a finite
    row gives the same bits with and without the check."""
    import warnings

    from master.truth.geometry import TruthGeometry
    from orbit_fmu.model import OrbitModel

    truth = dict(OrbitModel().update(0.0, 10.0))
    row = {**truth, "leader_nav_valid": True, "chaser_nav_valid": True, **{f"roe_est_{c}": 0.0 for c in fsw_roe.ROE_NAMES}}
    for who in ("leader", "chaser"):
        for a in "xyz":
            row[f"{who}_nav_r_ecef_{a}"] = truth[f"{who}_r_ecef_{a}"] + (1.5 if who == "leader" else -0.5)
    geometry = TruthGeometry(roe_nominal_m=np.zeros(6))
    finite = geometry.derive(10.0, row)
    for a in "xyz":   # as the fault sets it: every component (inf - inf inside the rotation: numpy's 'invalid')
        row[f"chaser_nav_r_ecef_{a}"] = bad
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        faulty = geometry.derive(10.0, row)
    gps = slice(6, 9)   # DERIVED_COLUMNS: roe_true (6), gps_err_rtn (3), ...
    assert not any(map(math.isfinite, faulty[gps])) and all(map(math.isfinite, finite[gps]))
    assert faulty[:6] == finite[:6] and faulty[9:] == finite[9:]


def test_the_truth_columns_of_many_rows_at_once_are_those_of_one_row_at_a_time():
    """``derive_rows`` (array arithmetic, what the recorder uses) against ``derive`` (one row in floats
    and BLAS): every column within the tolerance of its quantity, the same NaN where a solution is
    invalid or not finite, no numpy warning."""
    import warnings

    from master.truth.geometry import DERIVED_COLUMNS, INPUTS, TruthGeometry
    from orbit_fmu.model import OrbitModel
    from tolerances import ANGLE_RAD, FORMATION_M, ROE_FROM_ELEMENTS_M

    model, rng, rows = OrbitModel(), np.random.default_rng(5), []
    for k in range(300):
        truth = dict(model.update(10.0 * k, 10.0 * (k + 1)))
        row = {**truth, "leader_nav_valid": int(k % 17 != 3), "chaser_nav_valid": int(k % 23 != 5),
               **{f"roe_est_{c}": float(x) for c, x in zip(fsw_roe.ROE_NAMES, rng.normal(0.0, 300.0, 6))}}
        for who in ("leader", "chaser"):
            for a in "xyz":
                row[f"{who}_nav_r_ecef_{a}"] = truth[f"{who}_r_ecef_{a}"] + float(rng.normal(0.0, 3.0))
        if k == 40:
            row["chaser_nav_r_ecef_y"] = math.inf  # a non-finite solution flagged valid (a fault)
        rows.append(row)
    geometry = TruthGeometry(roe_nominal_m=np.array([0.0, 0.0, 300.0, 0.0, 400.0, 65.0]))
    one = np.array([geometry.derive(0.0, row) for row in rows])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        many = geometry.derive_rows({n: np.array([row[n] for row in rows], dtype=float) for n in INPUTS})
    assert many.shape == one.shape
    tolerance = {"roe_true": ROE_FROM_ELEMENTS_M, "roe_mean_true": ROE_FROM_ELEMENTS_M, "u_true": ANGLE_RAD}
    for k, name in enumerate(DERIVED_COLUMNS):
        a, b = one[:, k], many[:, k]
        assert np.array_equal(np.isnan(a), np.isnan(b)) and np.array_equal(np.isinf(a), np.isinf(b)), name
        finite = np.isfinite(a)
        limit = tolerance.get(name.rsplit("_", 1)[0], FORMATION_M)
        assert np.max(np.abs(a[finite] - b[finite])) <= limit, name
    assert np.isnan(many[3, 6]) and not np.all(np.isfinite(many[40, 6:9]))  # invalid leader; the inf solution
