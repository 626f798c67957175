"""Bring your own FMU: ``taff check-fmu UNIT FILE.fmu`` and ``taff run --fmu UNIT=FILE.fmu``.

- A deliberately different flight software, "hold" (tests/foreign/hold_taff.py: estimates
  nothing, never commands, lacks the a-priori and telecommand inputs, has no FMU state), runs in
  the taff unit's place: summary.json and report.md say which FMU ran, the inputs it lacks are not
  fed, no checkpoint is written, and the formation drifts as physics says it must without control:
  the mean aDu follows the Keplerian drift of the mean Da under the differential drag and J2,
  computed here from the initial state, the NRLMSISE-00 density along the orbit and the secular
  J2 rates (not from the orbit unit), and the along-track control error grows with it;
- the project's own taff.fmu and gnss.fmu copied elsewhere and passed with ``--fmu`` give the default
  run's time series byte for byte, and its checkpoints resume bit for bit;
- FMUs that do not conform (a navigation input missing, an output of the wrong type, Model
  Exchange only, a corrupt zip) are refused by ``check-fmu`` and by ``run`` with exit 2 and one
  line per problem, and no FMU is instantiated;
- the details of the check (units, variabilities, start values, scenario values), ``[units]`` in
  a scenario file, and ``export-ssp`` with the foreign FMU inside.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import brahe
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.ssp.ssd import read_ssd

from foreign_fmus import corrupt, replace_member, rewrite_model_description, variable
from series_check import assert_same_records
from master.cli import main as taff_main
from master.experiment.connections import UNIT_ORDER
from master.engine.cosim import run_scenario
from master.fmutools.build import project_fmus
from master.engine.fmi import FmuUnit
from master.experiment.foreign import check_fmu, file_sha256
from master.results.provenance import shown_path
from master.experiment.plan import RunPlan
from master.results.timeseries import read_time_series
from master.experiment.scenario import ScenarioError, load_scenario
from master.experiment.schema import INTERFACES
from orbit_fmu.forces import use_bundled_data

pytestmark = pytest.mark.fmu

ORBIT_STEPS = 569
"""Steps in one orbit of the default leader (2 pi sqrt(a^3 / GM) = 5693 s at a = 6892 km)."""
NOT_REQUIRED_TAFF_INPUTS = [v.name for v in INTERFACES["taff"].of("input") if not v.required]
"""The taff inputs the interface lets a foreign FMU lack: the telecommands and the a-priori maneuvers."""


@pytest.fixture(scope="module")
def built(built_fmu):
    return {name: built_fmu(name) for name in UNIT_ORDER}


def _taff(capsys, *argv: str) -> tuple[int, list[str]]:
    """``taff ARGV`` in this process: (exit code, its stderr lines)."""
    capsys.readouterr()
    rc = taff_main([str(a) for a in argv])
    return rc, capsys.readouterr().err.splitlines()


# --------------------------------------------------------------------------- the hold controller

HOLD_SCENARIO = """extends = "tandemx_n3"
[scenario]
name = "hold"
days = 0.5

[units]
taff = "hold.fmu"

[[faults]]
kind = "stuck_solution"
target = "chaser"
start_s = 8000.0
end_s = 8100.0

[[faults]]
kind = "telecommand"
start_s = 7000.0
end_s = 7500.0
tc_control_period_orbits = 0
"""
"""Half a day of tandemx_n3 (no ground maneuver before day 1) with the hold FMU in the taff unit's
place (``[units]``, a path relative to the file), a fault on the gnss -> taff wires and a
telecommand fault on an input the hold FMU does not have."""


@pytest.fixture(scope="module")
def hold_run(tmp_path_factory, built, hold_fmu):
    """The hold scenario through the command line: (exit code, run directory, summary, time series)."""
    where = tmp_path_factory.mktemp("hold_run")
    shutil.copyfile(hold_fmu, where / "hold.fmu")
    (where / "hold.toml").write_text(HOLD_SCENARIO)
    out = where / "run"
    rc = taff_main(["run", str(where / "hold.toml"), "--quiet", "--out", str(out)])
    return rc, out, json.loads((out / "summary.json").read_text()), read_time_series(out)


def test_the_hold_fmu_passes_the_check_with_what_it_lacks_listed(capsys, hold_fmu):
    rc, err = _taff(capsys, "check-fmu", "taff", hold_fmu, "--scenario", "tandemx_n3")
    assert rc == 0, err
    check = check_fmu("taff", hold_fmu)
    assert list(check.not_fed) == NOT_REQUIRED_TAFF_INPUTS
    assert not check.can_checkpoint and "can run in the taff unit's place" in err[-1] and "without checkpoints" in err[-1]
    notes = {r.item: r.remark for r in check.rows if r.verdict == "note"}
    assert "keeps its start value" in notes["log_every_steps"]  # a parameter the testbed does not know
    assert "not recorded" in notes["valid_steps"]  # an output of its own


def test_the_testbed_runs_the_hold_fmu_and_says_which_fmu_ran(hold_run, hold_fmu):
    rc, out, summary, series = hold_run
    assert rc == 0 and summary["status"] == "completed"
    taff = summary["units"]["taff"]
    assert taff["foreign"] is True and taff["fmu"] == shown_path(out.parent / "hold.fmu")
    assert taff["sha256"] == file_sha256(hold_fmu) and taff["guid"] == read_model_description(str(hold_fmu)).guid
    assert taff["inputs_not_fed"] == NOT_REQUIRED_TAFF_INPUTS  # said once, in the summary
    assert not summary["units"]["orbit"]["foreign"] and summary["units"]["orbit"]["fmu"].endswith("fmus/orbit.fmu")
    report = (out / "report.md").read_text()
    assert taff["sha256"] in report and taff["guid"] in report and "foreign" in report
    # it estimated nothing and never commanded: no maneuver reached the thrusters
    assert np.all(series["cmd_id"] == 0) and summary["maneuvers"]["count"] == 0
    assert np.all(np.isnan(series["roe_est_da"])) and summary["filter_convergence_time_s"] is None
    assert "valid_steps" not in series  # its own output is not recorded
    # a run as complete as any other, except the checkpoints it cannot give
    for name in ("timeseries/part-0000000.parquet", "report.md", "fig7.png", "errors.png"):
        assert (out / name).stat().st_size > 0
    assert summary["checkpoints"].startswith("off:") and "canGetAndSetFMUstate" in summary["checkpoints"]
    assert not (out / "checkpoint").exists()
    # the faults were injected: the chaser's solution the hold FMU saw was the one before the window, held
    t, x = series["time"], series["chaser_nav_r_ecef_x"]
    window = (t >= 8000.0) & (t < 8100.0)
    assert np.count_nonzero(window) == 10 and np.all(x[window] == x[t == 7990.0]) and x[t == 8100.0] != x[t == 7990.0]


def _orbit_mean(x: np.ndarray, steps: int) -> np.ndarray:
    return x[: x.size // steps * steps].reshape(-1, steps).mean(axis=1)


def expected_mean_du_m(series: dict[str, np.ndarray], *, drag: bool = True) -> np.ndarray:
    """The mean aDu of an uncontrolled formation predicted from its initial mean Da and aDu (m).

    - differential drag: the chaser's ballistic coefficient exceeds the leader's by
      dB = cd (A_c/m_c - A_l/m_l) (the scenario's values); Gauss's equation for a under the
      along-track deceleration difference rho v^2 dB / 2 gives d(Da)/dt = rho v^2 dB / n
      (Da = a_l - a_c), with rho the NRLMSISE-00 density at the leader's true position (brahe, the
      space weather the truth model uses) and v its speed relative to the co-rotating atmosphere;
    - d(aDu)/dt = -(3/2 + 7/2 K) n Da - 12 gamma n sin(2i) aDix: the Keplerian drift (the paper's
      Eq. 19) and the derivatives in a and in i of the secular J2 rate of u = argp + M,
      du/dt = n (1 + K), K = 3/4 J2 (R/a)^2 (eta (3 cos^2 i - 1) + 5 cos^2 i - 1), gamma = J2/2 (R/a)^2
      (the e-terms are of second order in e = 0.001);
    - n from the leader's mean semimajor axis: the vis-viva a of the true states averaged over the
      first orbit (the J2 short-periodic terms of a, ~10 km, average out).
    """
    use_bundled_data()
    scn = load_scenario("tandemx_n3").orbit
    t = series["time"]
    r = np.stack([series[f"leader_r_eci_{c}"] for c in "xyz"], axis=1)
    v = np.stack([series[f"leader_v_eci_{c}"] for c in "xyz"], axis=1)
    a_osc = 1.0 / (2.0 / np.linalg.norm(r, axis=1) - np.sum(v * v, axis=1) / brahe.GM_EARTH)
    a = float(a_osc[:ORBIT_STEPS].mean())
    n = math.sqrt(brahe.GM_EARTH / a**3)
    i = math.radians(scn["leader_i_deg"])
    db = scn["chaser_cd"] * scn["chaser_drag_area"] / scn["chaser_mass"] - scn["leader_cd"] * scn["leader_drag_area"] / scn["leader_mass"]
    epoch = brahe.Epoch.from_datetime(2012, 6, 1, 0, 0, 0.0, 0.0, brahe.TimeSystem.UTC)
    assert scn["epoch_utc"] == "2012-06-01T00:00:00Z"
    dt = np.diff(t, prepend=t[0])
    da_rate = np.zeros_like(t)
    if drag:
        r_ecef = np.stack([series[f"leader_r_ecef_{c}"] for c in "xyz"], axis=1)
        speed = np.sqrt(sum(series[f"leader_v_ecef_{c}"] ** 2 for c in "xyz"))
        rho = np.array([brahe.density_nrlmsise00(epoch + float(tk), r_ecef[k]) for k, tk in enumerate(t)])
        da_rate = rho * speed**2 * db / n
    da = series["roe_mean_true_da"][0] + np.cumsum(da_rate * dt)
    ratio = (brahe.R_EARTH / a) ** 2
    k_j2 = 0.75 * brahe.J2_EARTH * ratio * ((3 * math.cos(i) ** 2 - 1) + (5 * math.cos(i) ** 2 - 1))
    gamma = 0.5 * brahe.J2_EARTH * ratio
    du_rate = -(1.5 + 3.5 * k_j2) * n * da - 12.0 * gamma * n * math.sin(2 * i) * series["roe_mean_true_dix"]
    return series["roe_mean_true_du"][0] + np.cumsum(du_rate * dt)


DRIFT_TOLERANCE_M = 0.5
"""The first-order mean ROE truth (master/truth/mean_elements.py) keeps part of the orbit-frequency
terms it removes from the osculating aDu (0.7 m, docs/validation.md): its own mean Da wobbles by
about 0.07 m here, which over an orbit is 0.5 m of aDu.  The drag adds 2.5 m over the half day
(checked below to be resolved), the J2 derivatives 0.3 m."""


def test_without_control_du_drifts_as_drag_and_j2_say(hold_run):
    _, _, _, series = hold_run
    measured = series["roe_mean_true_du"]
    predicted = expected_mean_du_m(series)
    assert measured[-1] - measured[0] > 50.0  # ~98 m in half a day: the drift of a mean Da of -1.4 m
    assert np.max(np.abs(measured - predicted)) < DRIFT_TOLERANCE_M
    # the differential drag is resolved: without it the prediction misses by several tolerances
    assert np.max(np.abs(measured - expected_mean_du_m(series, drag=False))) > 3 * DRIFT_TOLERANCE_M


def test_without_control_the_along_track_control_error_grows_with_du(hold_run):
    """Orbit-averaged, Eq. (8)'s along-track row is aDu + aDiy cot i (the e-terms average out);
    aDiy stays within centimetres here (Dix = 0.6 m), so the along-track control error grows by
    the predicted aDu drift, orbit mean to orbit mean."""
    _, _, _, series = hold_run
    ctrl = _orbit_mean(series["ctrl_err_t"], ORBIT_STEPS)
    du = _orbit_mean(expected_mean_du_m(series), ORBIT_STEPS)
    assert ctrl[-1] - ctrl[0] > 50.0
    assert (ctrl[-1] - ctrl[0]) == pytest.approx(du[-1] - du[0], abs=DRIFT_TOLERANCE_M)
    assert np.all(np.diff(ctrl) > 0)


def test_no_resume_without_fmu_state(capsys, tmp_path, hold_fmu, built):
    rc, err = _taff(capsys, "run", "--days", "0.1", "--fmu", f"taff={hold_fmu}", "--out", tmp_path, "--resume", tmp_path)
    assert rc == 2
    assert "cannot resume" in err[-1] and "canGetAndSetFMUstate" in err[-1]


# --------------------------------------------------------------------------- the project's own, copied

def test_the_own_fmus_copied_elsewhere_give_the_same_bytes_and_resume(capsys, tmp_path, built, monkeypatch):
    """taff.fmu and gnss.fmu copied and passed with two --fmu options; 1.1 orbits (one checkpoint)."""
    import master.fmutools.build

    copies = {unit: tmp_path / "elsewhere" / f"my_{unit}.fmu" for unit in ("taff", "gnss")}
    copies["taff"].parent.mkdir()
    for unit, copy in copies.items():
        shutil.copyfile(built[unit], copy)
    days = str(1.1 * ORBIT_STEPS * 10.0 / 86400.0)
    rc_a, _ = _taff(capsys, "run", "--days", days, "--quiet", "--out", tmp_path / "default")
    asked = []
    monkeypatch.setattr(master.fmutools.build, "ensure_built", lambda unit, **_: asked.append(unit) or built[unit])  # the command layer's build
    rc_b, err = _taff(capsys, "run", "--days", days, "--quiet", "--fmu", f"taff={copies['taff']}", "--fmu", f"gnss={copies['gnss']}",
                      "--out", tmp_path / "copy")
    assert rc_a == rc_b == 0
    assert asked == ["orbit"]  # the project's own build only for the unit no FMU replaces
    assert any("taff unit" in line and str(copies["taff"]) in line for line in err)
    assert_same_records(tmp_path / "default", tmp_path / "copy")
    units = json.loads((tmp_path / "copy" / "summary.json").read_text())["units"]
    for unit, copy in copies.items():
        assert units[unit]["foreign"] and units[unit]["fmu"] == shown_path(copy) and units[unit]["sha256"] == file_sha256(built[unit])
    assert not units["orbit"]["foreign"]
    # it can get and set its state: checkpoints, and a resumed run gives the same bytes
    assert (tmp_path / "copy" / "checkpoint" / "taff.fmustate").is_file()
    plan = RunPlan.from_scenario(load_scenario("tandemx_n3").with_days(float(days)).with_units({u: str(p) for u, p in copies.items()}))
    failed = run_scenario(plan, tmp_path / "resumed", quiet=True, fail_at_step=ORBIT_STEPS + 20, fmu_paths=project_fmus())
    assert failed.status == "failed"
    resumed = run_scenario(plan, tmp_path / "resumed", quiet=True, resume_from=tmp_path / "resumed", fmu_paths=project_fmus())
    assert resumed.status == "completed"
    assert_same_records(tmp_path / "resumed", tmp_path / "copy")


# --------------------------------------------------------------------------- FMUs that do not conform

def _rename_nav_valid(root: ET.Element) -> None:
    variable(root, "leader_nav_valid").set("name", "leader_nav_ok")


def _cmd_id_real(root: ET.Element) -> None:
    sv = variable(root, "cmd_id")
    sv.remove(sv.find("Integer"))
    ET.SubElement(sv, "Real")


def _model_exchange_only(root: ET.Element) -> None:
    cs = root.find("CoSimulation")
    index = list(root).index(cs)
    root.remove(cs)
    root.insert(index, ET.Element("ModelExchange", modelIdentifier=cs.get("modelIdentifier")))


NON_CONFORMING = {
    "missing_nav_input": (lambda src, dst: rewrite_model_description(src, dst, _rename_nav_valid),
                          "leader_nav_valid: missing (a required input, fed from gnss.leader_nav_valid)"),
    "output_wrong_type": (lambda src, dst: rewrite_model_description(src, dst, _cmd_id_real),
                          "cmd_id: type Real, the interface's is Integer"),
    "model_exchange_only": (lambda src, dst: rewrite_model_description(src, dst, _model_exchange_only),
                            "Co-Simulation: Model Exchange only: the master runs Co-Simulation FMUs (fmi2DoStep); "
                            "it has no solver for a Model Exchange FMU"),
    "corrupt_zip": (corrupt, "zip archive: cannot be read as a zip archive (File is not a zip file): corrupt, or not an FMU"),
}
"""Per case: how to make it from the project's taff.fmu, and the one problem line it must give."""


@pytest.fixture()
def no_instance(monkeypatch):
    """Fail the test if any FMU is loaded for running (FmuUnit: extraction and instantiation)."""
    def refuse(*_args, **_kwargs):
        raise AssertionError("an FMU was loaded although the check refused one")

    monkeypatch.setattr(FmuUnit, "__init__", refuse)


@pytest.mark.parametrize("case", sorted(NON_CONFORMING))
def test_a_non_conforming_fmu_is_refused_one_line_per_problem(case, capsys, tmp_path, built, no_instance):
    make, expected = NON_CONFORMING[case]
    bad = make(built["taff"], tmp_path / f"{case}.fmu")
    rc, err = _taff(capsys, "check-fmu", "taff", bad)
    assert rc == 2
    assert err[:-1] == [f"taff check-fmu: {bad}: {expected}"]  # one line per problem, then the count
    assert err[-1].endswith("cannot run in the taff unit's place: 1 problem(s)")
    out = tmp_path / "run"
    rc, err = _taff(capsys, "run", "--days", "0.01", "--fmu", f"taff={bad}", "--out", out)
    assert rc == 2
    assert err[:-1] == [f"taff run: taff unit, {bad}: {expected}"]
    assert "nothing was started" in err[-1] and not out.exists()


def test_a_modified_taff_under_the_projects_package_name_is_refused(tmp_path, built):
    """pythonfmu imports the FMU's code by name in the master's interpreter, which holds the
    testbed's taff_fmu already: a modified copy of the package would never run."""
    member = "resources/taff_fmu/control.py"
    with zipfile.ZipFile(built["taff"]) as zf:
        code = zf.read(member)
    modified = replace_member(built["taff"], tmp_path / "modified.fmu", member, code + b"\n# re-tuned\n")
    assert check_fmu("taff", modified).problems == [
        "resources/taff_fmu/: this process imports the testbed's own taff_fmu, and pythonfmu would run that, not the FMU's: "
        "rename the package (or module)"]


def _odd_details(root: ET.Element) -> None:
    units = root.find("UnitDefinitions")
    ET.SubElement(ET.SubElement(units, "Unit", name="m.s-1"), "BaseUnit", m="1", s="-1")
    ET.SubElement(ET.SubElement(units, "Unit", name="km"), "BaseUnit", m="1", factor="1000")
    variable(root, "leader_nav_v_ecef_x").find("Real").set("unit", "m.s-1")  # the same unit, spelled otherwise
    variable(root, "roe_est_da").find("Real").set("unit", "km")  # another factor
    variable(root, "safety_alarm").set("variability", "constant")  # an output that can never change
    variable(root, "safety_alarm").find("Boolean").set("start", "false")
    variable(root, "tc_control_period_orbits").find("Integer").set("start", "15")  # another default
    variable(root, "meas_sigma_r").set("name", "sigma_r_m")  # a parameter under another name


def test_the_check_compares_units_variabilities_start_values_and_scenario_values(tmp_path, built):
    odd = rewrite_model_description(built["taff"], tmp_path / "odd.fmu", _odd_details)
    check = check_fmu("taff", odd, start_values={"meas_sigma_r": 30.0, "tc_inplane_enabled": True})
    assert check.problems == [
        "meas_sigma_r: the scenario sets [taff] meas_sigma_r = 30.0, the FMU has no such parameter",
        "roe_est_da: unit 'km', the interface's is 'm'",
        "safety_alarm: variability constant: the master needs an output to be discrete or continuous",
    ]
    assert dict(check.defaults_set) == {"tc_control_period_orbits": 3}  # the testbed sets the interface default
    rows = {r.item: r for r in check.rows}
    assert rows["leader_nav_v_ecef_x"].verdict == "fits" and rows["sigma_r_m"].verdict == "note"


def test_the_plan_sets_a_differing_default_and_feeds_only_what_the_fmu_has(tmp_path, built, hold_fmu):
    other = rewrite_model_description(built["taff"], tmp_path / "other.fmu",
                                      lambda root: variable(root, "tc_control_period_orbits").find("Integer").set("start", "15"))
    scenario = load_scenario("tandemx_n3")
    # without [telecommands], so that the FMU's start value of tc_control_period_orbits is the testbed's to mend
    plan = RunPlan.from_scenario(dataclasses.replace(scenario, telecommands={}).with_units({"taff": str(other)}))
    assert plan.start_values["taff"]["tc_control_period_orbits"] == 3 and plan.control_period_orbits == 3
    hold = RunPlan.from_scenario(scenario.with_units({"taff": str(hold_fmu)}))
    assert hold.start_values["taff"] == {}  # it has none of the telecommand inputs the scenario sets
    assert not [c for c in hold.connections() if c.dst_unit == "taff" and c.dst.startswith("apriori_")]
    assert hold.fingerprint() != RunPlan.from_scenario(scenario).fingerprint()


# --------------------------------------------------------------------------- scenarios and SSP

def test_units_in_a_scenario_file_relative_to_it_and_validated(tmp_path, hold_fmu):
    shutil.copyfile(hold_fmu, tmp_path / "hold.fmu")
    (tmp_path / "mine.toml").write_text('extends = "tandemx_n3"\n[scenario]\nname = "mine"\ndays = 0.1\n[units]\ntaff = "hold.fmu"\n')
    assert load_scenario(tmp_path / "mine.toml").units == {"taff": str((tmp_path / "hold.fmu").resolve())}
    (tmp_path / "typo.toml").write_text('extends = "tandemx_n3"\n[units]\nflight = "hold.fmu"\n')
    with pytest.raises(ScenarioError, match=r"\[units\] flight: unknown key \(allowed in \[units\]: gnss, orbit, taff\)"):
        load_scenario(tmp_path / "typo.toml")
    (tmp_path / "gone.toml").write_text('extends = "tandemx_n3"\n[units]\ntaff = "nowhere.fmu"\n')
    with pytest.raises(ScenarioError, match=r"\[units\] taff: no such file .*nowhere.fmu"):
        load_scenario(tmp_path / "gone.toml")


def test_export_ssp_carries_the_foreign_fmu(capsys, tmp_path, built, hold_fmu):
    out = tmp_path / "hold.ssp"
    rc, err = _taff(capsys, "export-ssp", "--fmu", f"taff={hold_fmu}", "--out", out)
    assert rc == 0, err
    with zipfile.ZipFile(out) as zf:
        assert zf.read("resources/taff.fmu") == hold_fmu.read_bytes()
    ssd = read_ssd(str(out), validate=True)
    into_taff = {c.endConnector for c in ssd.system.connections if c.endElement == "taff"}
    assert into_taff == {f"{who}_nav_{q}" for who in ("leader", "chaser") for q in
                         (*(f"r_ecef_{a}" for a in "xyz"), *(f"v_ecef_{a}" for a in "xyz"), "valid")}


@pytest.mark.parametrize("unit", UNIT_ORDER)
def test_the_projects_own_fmus_pass_their_own_check(unit, built):
    """The check is generated from the same interfaces the FMUs are built from: each fits, with
    nothing left unfed and no default to mend."""
    check = check_fmu(unit, built[unit])
    assert check.ok, check.problems
    assert check.can_checkpoint and not check.not_fed and not check.defaults_set


def test_a_campaign_with_a_foreign_unit_does_not_build_the_projects_one(built):
    from master.campaigns.montecarlo import prepare_worker

    assert set(prepare_worker(("taff",))) == {"orbit", "gnss"}


def test_records_name_an_fmu_below_the_working_directory_relative_to_it(tmp_path, monkeypatch):
    """summary.json and report.md name the FMUs that ran without the machine's directories when
    they lie below the directory the run was started in; elsewhere, by their absolute path."""
    (tmp_path / "fmus").mkdir()
    elsewhere = tmp_path.parent / "elsewhere.fmu"
    monkeypatch.chdir(tmp_path)
    assert shown_path(Path("fmus/taff.fmu")) == "fmus/taff.fmu"
    assert shown_path(tmp_path / "fmus" / "taff.fmu") == "fmus/taff.fmu"
    assert shown_path(elsewhere) == str(elsewhere)
    assert shown_path(Path("../elsewhere.fmu")) == str(elsewhere)   # above it: absolute, without ".."
    assert shown_path("") == ""   # no file (a scenario made in code)
