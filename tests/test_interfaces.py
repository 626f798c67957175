"""One declarative interface per unit, and everything generated from it agreeing with it.

- each slave registers exactly its interface (names, order, types, causality, variability, start);
- the scenario schema's unit sections are the interfaces' variables, and for every bounded key the
  loader accepts a value exactly when the unit does (both ends, just outside them): the five
  disagreements found in review (leader_i_deg 0 and 180, orbit max_dv 0, rx_correlation < 0,
  isl_max_range 0) and a too-early first ground burn now stop the load with exit code 2;
- the Monte Carlo defaults and clips are the interfaces';
- docs/interfaces.md is what master/export/interface_doc.py generates (a stale doc fails here);
- the connection table is checked against the interfaces at import.
No FMU is built: slaves are instantiated in plain Python (pythonfmu allows it).
"""

from __future__ import annotations

import math
import textwrap

import pytest

from fmu_support.interface import INPUT, OUTPUT, PARAMETER, Range
from master.cli import main as taff_main
from master.experiment.connections import CONNECTIONS, Connection, ConnectionTableError, check_table
from master.experiment.schema import INTERFACES, SCHEMA, SECTION_UNIT
from master.experiment.scenario import ScenarioError, load_scenario

pytestmark = pytest.mark.unit

SLAVES = {
    "orbit": ("orbit_fmu.orbit_slave", "Orbit"),
    "gnss": ("gnss_fmu.gnss_slave", "Gnss"),
    "taff": ("taff_fmu.taff_slave", "Taff"),
}


def _slave(unit: str):
    import importlib

    module, cls = SLAVES[unit]
    return getattr(importlib.import_module(module), cls)(instance_name=unit, resources=".")


@pytest.mark.parametrize("unit", list(SLAVES))
def test_the_slave_registers_exactly_its_interface(unit):
    slave = _slave(unit)
    registered = [(v.name, type(v).__name__, v.causality.name, v.variability.name) for v in slave.vars.values()]
    declared = [(v.name, v.type, v.causality, v.variability) for v in INTERFACES[unit]]
    assert registered == declared
    for v in INTERFACES[unit]:
        value = getattr(slave, v.name)
        assert type(value) is v.py_type and (value == v.default or (v.type == "Real" and math.isnan(value) and math.isnan(v.default))), v.name


def test_config_defaults_are_the_interface_defaults():
    """The typed configs take their defaults from the interfaces: one place for each number."""
    from gnss_fmu.config import GnssConfig
    from orbit_fmu.config import OrbitConfig
    from taff_fmu.flight import ControllerConfig
    from taff_fmu.observer import ObserverConfig
    from taff_fmu.telecommands import Telecommands

    assert OrbitConfig().fmu_values() == INTERFACES["orbit"].defaults(PARAMETER)
    assert GnssConfig().fmu_values() == INTERFACES["gnss"].defaults(PARAMETER)
    taff = INTERFACES["taff"].defaults()
    obs = ObserverConfig()
    assert obs.measurement_sigma_rtn_m == tuple(taff[f"meas_sigma_{c}"] for c in "rtn")
    assert obs.process_noise_m2_s == tuple(taff[f"process_noise_{c}"] for c in ("da", "dex", "dey", "dix", "diy", "du"))
    assert obs.gate_sigma == taff["gate_sigma"] and ControllerConfig().max_dv_m_s == taff["max_dv"]
    assert Telecommands().to_inputs() == {n: v.default for n, v in INTERFACES["taff"].section("telecommands").items()}


def test_schema_unit_sections_are_the_interfaces():
    for section, unit in SECTION_UNIT.items():
        assert SCHEMA[section] == INTERFACES[unit].section(section), section
    # what a scenario cannot set: outputs, wired inputs and the seeds (derived from [scenario] seed)
    settable = {n for s in SECTION_UNIT for n in SCHEMA[s]}
    outputs = {v.name for u in INTERFACES.values() for v in u.of(OUTPUT)}
    assert not settable & outputs
    assert not settable & {"seed", "cmd_id", "leader_nav_valid", "apriori_leader_man_count"}


# ---------------------------------------------------------------- the loader accepts what the unit accepts

def _raises_nothing(build, error: type) -> bool:
    try:
        build()
    except error:
        return False
    return True


def _unit_accepts(section: str, key: str, value) -> bool:
    """The unit's own verdict, by the code the unit runs at initialisation."""
    if section == "orbit":
        from orbit_fmu.config import OrbitConfig, OrbitConfigError

        return _raises_nothing(lambda: OrbitConfig.from_fmu_values({key: value}), OrbitConfigError)
    if section == "gnss":
        from gnss_fmu.config import GnssConfig, GnssConfigError

        return _raises_nothing(lambda: GnssConfig.from_fmu_values({key: value}), GnssConfigError)
    if section == "taff":
        slave = _slave("taff")
        setattr(slave, key, value)
        slave.exit_initialization_mode()
        return slave.init_error == ""
    if section == "telecommands":
        from taff_fmu.telecommands import Telecommands, telecommand_problems

        return not telecommand_problems(Telecommands.from_inputs({key: value}))
    raise AssertionError(section)


def _loader_accepts(tmp_path, section: str, key: str, value) -> bool:
    path = tmp_path / "case.toml"
    path.write_text(f"[scenario]\nname = 'case'\ndays = 0.01\n[{section}]\n{key} = {value!r}\n")
    try:
        load_scenario(path)
    except ScenarioError:
        return False
    return True


def _edge_values(r: Range, kind: str) -> list:
    """Each finite end of ``r`` and the nearest value outside it (of the key's type)."""
    values = []
    for end, outward in ((r.lo, -1), (r.hi, +1)):
        if math.isfinite(end):
            if kind == "Integer":
                values += [int(end), int(end) + outward]
            else:
                values += [float(end), math.nextafter(end, outward * math.inf)]
    return values


CASES = [(section, key, value) for section in SECTION_UNIT for key, var in SCHEMA[section].items()
         if var.range is not None and var.type in ("Real", "Integer") for value in _edge_values(var.range, var.type)]


def test_every_bounded_key_has_edge_cases():
    assert len(CASES) > 150
    assert ("orbit", "leader_i_deg", 0.0) in CASES and ("gnss", "isl_max_range", 0.0) in CASES


@pytest.mark.parametrize("section, key, value", CASES, ids=[f"{s}.{k}={v!r}" for s, k, v in CASES])
def test_loader_and_unit_agree_at_both_ends_of_every_range(tmp_path, section, key, value):
    assert _loader_accepts(tmp_path, section, key, value) == _unit_accepts(section, key, value)


@pytest.mark.parametrize("body, message", [
    ("[orbit]\nleader_i_deg = 0.0\n", "[orbit] leader_i_deg: 0.0 out of range, expected number in (0, 180)"),
    ("[orbit]\nleader_i_deg = 180.0\n", "[orbit] leader_i_deg: 180.0 out of range"),
    ("[orbit]\nmax_dv = 0.0\n", "[orbit] max_dv: 0.0 out of range, expected number in (0, 10]"),
    ("[gnss]\nrx_correlation = -0.99\n", "[gnss] rx_correlation: -0.99 out of range, expected number in [0, 0.99]"),
    ("[gnss]\nisl_max_range = 0.0\n", "[gnss] isl_max_range: 0.0 out of range"),
    ("[orbit]\nground_man_first = 10.0\n", "[orbit] ground_man_first: must be >= half the ground burn (33.5 s for leader), got 10.0"),
    ("[gnss]\nisl_outages = \"100-50\"\n", "[gnss] isl_outages: gnss: parameter 'isl_outages': window '100-50' needs t0 < t1"),
    ("[telecommands]\ntc_control_period_orbits = -4\n", "[telecommands] tc_control_period_orbits: -4 out of range, expected integer in [1, 50]"),
    ("[telecommands]\ntc_cmd_lead_time = 5.0\n", "[telecommands] tc_cmd_lead_time: 5.0 out of range"),
    ("[telecommands]\ntc_exclusion_start = 500.0\ntc_exclusion_end = 100.0\n", "[telecommands] tc_exclusion_start: exclusion window: finite, end >= start required"),
    ("[telecommands]\ntc_roe_nominal_dex = 0.0\ntc_roe_nominal_dey = 0.0\n", "[telecommands] tc_roe_nominal_dex: roe_nominal_m: violates passive safety"),
])
def test_what_a_unit_would_refuse_stops_the_load_exit_2_no_fmu_started(tmp_path, capsys, body, message):
    """Each of these started the FMUs and exited 1 ("a unit failed") or ran with control refused
    before the schema was generated from the interfaces; now: one line, exit 2, nothing written."""
    path = tmp_path / "bad.toml"
    path.write_text("[scenario]\nname = 'bad'\ndays = 0.01\n" + body)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert message in str(info.value) and "\n" not in str(info.value)
    assert taff_main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_refused_telecommand_stays_injectable_through_a_fault(tmp_path):
    """[telecommands] is validated like any key; a telecommand fault is type-checked only, since
    a refused value is what such a fault tests."""
    path = tmp_path / "tc.toml"
    path.write_text(textwrap.dedent("""\
        [scenario]
        name = "tc"
        days = 0.01
        [[faults]]
        kind = "telecommand"
        start_s = 100.0
        end_s = 200.0
        tc_control_period_orbits = -4
        """))
    assert load_scenario(path).faults[0].telecommands == {"tc_control_period_orbits": -4}


# ---------------------------------------------------------------- Monte Carlo defaults and clips

def test_monte_carlo_disperses_about_the_interface_defaults_and_clips_to_the_ranges():
    import dataclasses

    from master.campaigns.dispersion import disperse

    bare = load_scenario("tandemx_n3")
    bare = dataclasses.replace(bare, orbit={}, gnss={}, montecarlo={"thrust_n_sigma": 0.5, "gps_sigma_scale_sigma": 1.0})
    lo_thrust = SCHEMA["orbit"]["thrust_n"].range.lo
    seen_clip = False
    for i in range(300):
        run, dispersed = disperse(bare, i)
        thrust = dispersed["orbit"]["thrust_n"]
        assert SCHEMA["orbit"]["thrust_n"].range.contains(thrust)
        seen_clip |= thrust == lo_thrust
        # the three axes scaled by one factor about the interface's defaults (Table 2)
        g = dispersed["gnss"]
        f = g["pos_sigma_rel_rtn_r"] / INTERFACES["gnss"]["pos_sigma_rel_rtn_r"].default
        assert g["pos_sigma_rel_rtn_t"] == pytest.approx(f * INTERFACES["gnss"]["pos_sigma_rel_rtn_t"].default, rel=1e-12)
    assert seen_clip  # 0.5 sigma: about 2 % of the draws fall below 0 and are clipped to 1e-4 N


def test_clip_stays_inside_an_open_end():
    r = Range.parse("(0, 10]")
    assert r.clip(-3.0) > 0.0 and r.contains(r.clip(-3.0)) and r.clip(11.0) == 10.0 and r.clip(5.0) == 5.0


# ---------------------------------------------------------------- generated doc, connection table

def test_interfaces_doc_is_generated_and_current():
    """docs/interfaces.md is master/export/interface_doc.py's output: regenerate with
    ``python -m master.export.interface_doc --write`` after changing an interface."""
    from master.export.interface_doc import DOC_PATH, generate

    text = generate()
    assert DOC_PATH.read_text(encoding="utf-8") == text, "docs/interfaces.md is stale: python -m master.export.interface_doc --write"
    for unit in INTERFACES.values():  # every variable by its full name, none by a family pattern
        for v in unit:
            assert f"| `{v.name}` |" in text, v.name
    from master.results.summary import SUMMARY_KEYS
    from master.truth.geometry import DERIVED

    assert all(f"| `{name}` |" in text for name in (*DERIVED, *SUMMARY_KEYS))


def test_summary_keys_are_the_documented_ones(tmp_path):
    """SUMMARY_KEYS (the doc's table) lists exactly the keys summarize() writes."""
    import numpy as np

    from master.results.summary import SUMMARY_KEYS, RunInfo, summarize
    from master.truth.geometry import DERIVED

    t = 10.0 * np.arange(1, 11)
    series = {n: np.zeros_like(t) for u in INTERFACES.values() for n in u.names(OUTPUT)}
    series.update({n: np.zeros_like(t) for n in DERIVED}, time=t)
    info = RunInfo(scenario="x", days_planned=1.0, control_period_orbits=3, orbit_s=50.0, wall_time_s=1.0, status="completed",
                   stopped_at_s=100.0, seed=1)
    assert set(summarize(series, info)) == set(SUMMARY_KEYS)


def test_hil_doc_packet_table_is_generated_and_current():
    """docs/hil.md's packet table is taff_target/layout.py's, between its markers."""
    from master.export.interface_doc import HIL_DOC_PATH, hil_doc
    from taff_target.layout import packet_table

    text = HIL_DOC_PATH.read_text(encoding="utf-8")
    assert text == hil_doc(text), "docs/hil.md's packet table is stale: python -m master.export.interface_doc --write"
    assert packet_table() in text


def test_the_connection_table_fits_the_interfaces_and_a_bad_row_is_refused():
    check_table(CONNECTIONS, INTERFACES)  # what the import of master.experiment.connections did
    for c in CONNECTIONS:
        assert INTERFACES[c.src_unit][c.src].causality == OUTPUT and INTERFACES[c.dst_unit][c.dst].causality == INPUT
    bad = [Connection("gnss", "leader_nav_r_ecef_q", "taff", "leader_nav_r_ecef_x", "navigation"),
           Connection("taff", "cmd_id", "orbit", "cmd_epoch", "command")]
    with pytest.raises(ConnectionTableError, match=r"gnss.leader_nav_r_ecef_q is not an output.*taff.cmd_id \(Integer\) feeds orbit.cmd_epoch \(Real\)"):
        check_table(bad, INTERFACES)
