"""FMU states keep their promise: through fmpy, each built FMU's state taken at one step (in memory
with fmi2GetFMUstate, and serialized into bytes) and set back (into the same instance, and
deserialized into fresh instances) continues bit for bit; the data-only format refuses what is not
declared; a declaration out of date makes the state unwritable rather than silently partial."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from fmu_support.state_format import (FLOAT, MAGIC, Array, Attrs, Keys, StateError, StateLayout, StateRefused, decode_tree,
                                      encode_tree)
from master.experiment.connections import UNIT_ORDER
from master.engine.cosim import CoSimulation
from master.engine.hooks import HOOKS_STATE
from master.experiment.plan import RunPlan
from master.experiment.scenario import load_scenario

pytestmark = pytest.mark.unit

K_STATE, N_AFTER = 700, 150
"""The state is taken at t = 7000 s and the run goes on 1500 s: the first maneuver of the default
scenario (~7740 s) is commanded, burnt and reported within them."""


@pytest.fixture(scope="module")
def plan_and_paths(built_fmu):
    plan = RunPlan.from_scenario(load_scenario("tandemx_n3").with_days(0.12))
    return plan, {name: built_fmu(name) for name in UNIT_ORDER}


def _rows(sim: CoSimulation, k0: int, n: int) -> str:
    rows = []
    for k in range(k0, k0 + n):
        sim.step(k)
        rows.append(sim.row())
    return repr(rows)  # every float by all its digits; NaN outputs compare equal


def _started(plan, paths, k: int) -> CoSimulation:
    sim = CoSimulation(plan, paths)
    sim.setup()
    for i in range(k):
        sim.step(i)
    return sim


def test_every_fmu_state_continues_bit_for_bit_in_memory_and_serialized_into_fresh_instances(plan_and_paths):
    plan, paths = plan_and_paths
    sim = _started(plan, paths, K_STATE)
    try:
        handles = {name: unit.fmu.getFMUstate() for name, unit in sim.units.items()}
        serialized = {name: unit.fmu.serializeFMUstate(handles[name]) for name, unit in sim.units.items()}
        master = copy.deepcopy(sim.latest), HOOKS_STATE.dump(sim.hooks, "hooks")
        first = _rows(sim, K_STATE, N_AFTER)
        assert "chaser_cmd_exec_id': 1" in first  # the maneuver was executed after the state was taken
        for name, unit in sim.units.items():  # in memory, into the same instances
            unit.fmu.setFMUstate(handles[name])
            unit.fmu.freeFMUstate(handles[name])
            unit._forget_sent()
        sim.latest = copy.deepcopy(master[0])
        HOOKS_STATE.restore(sim.hooks, master[1], "hooks")
        assert _rows(sim, K_STATE, N_AFTER) == first
    finally:
        sim.close()
    fresh = _started(plan, paths, 0)
    try:
        for name, unit in fresh.units.items():  # serialized, into instances that never stepped
            state = unit.fmu.deSerializeFMUstate(serialized[name])
            unit.fmu.setFMUstate(state)
            unit.fmu.freeFMUstate(state)
            unit._forget_sent()
            assert unit.get_state_bytes() == serialized[name]  # the state read back is the state written
        fresh.latest = copy.deepcopy(master[0])
        HOOKS_STATE.restore(fresh.hooks, master[1], "hooks")
        assert _rows(fresh, K_STATE, N_AFTER) == first
    finally:
        fresh.close()


# --------------------------------------------------------------------------- the format on its own
def test_a_value_tree_reads_back_to_the_same_bits():
    tree = {"x": [0.1, -0.0, float("nan"), float("inf"), 2**127 + 5, -3, True, None, "é"],
            "a": np.arange(6.0).reshape(2, 3), "b": np.array([True, False]), "i": np.array([-1, 2**62], dtype=np.int64)}
    back = decode_tree(encode_tree(tree))
    assert repr(back["x"]) == repr(tree["x"]) and [type(v) for v in back["x"]] == [type(v) for v in tree["x"]]
    for key in ("a", "b", "i"):
        assert back[key].dtype == tree[key].dtype and back[key].shape == tree[key].shape
        assert back[key].tobytes() == tree[key].tobytes()


@pytest.mark.parametrize("data, why", [
    (b"f\x00", "truncated"),
    (b"l\xff\xff\xff\x00", "exceeds"),
    (b"a\x03|O8\x01" + b"\x01" + b"\x00" * 7, "dtype"),
    (b"N?", "left over"),
    (b"d\x01\x00\x00\x00f" + b"\x00" * 8 + b"N", "dict key"),
    (b"l\x01\x00\x00\x00" * 40 + b"N", "nested deeper"),
    (b"X", "unknown value tag"),
])
def test_bytes_out_of_place_are_refused_naming_what(data, why):
    with pytest.raises(StateRefused, match=why):
        decode_tree(data)


def test_a_state_is_checked_field_by_field_and_refused_naming_the_field():
    layout = StateLayout("u", Keys({"v": FLOAT}), Keys({"m": Array("<f8", (2, 2))}))
    good = layout.encode({"v": 1.0}, {"m": np.eye(2)})
    assert good.startswith(MAGIC)
    assert layout.decode(good)["internal"]["m"].tolist() == [[1.0, 0.0], [0.0, 1.0]]
    wrong_shape = StateLayout("u", Keys({"v": FLOAT}), Keys({"m": Array("<f8", (2, None))})).encode({"v": 1.0}, {"m": np.eye(2)[:, :1]})
    with pytest.raises(StateRefused, match="digest"):  # another declaration, another digest
        layout.decode(wrong_shape)
    other_unit = StateLayout("w", layout.variables, layout.internal).encode({"v": 1.0}, {"m": np.eye(2)})
    with pytest.raises(StateRefused, match="a state of unit 'w'"):
        layout.decode(other_unit)
    header_len = len(layout.header())
    forged = layout.header() + encode_tree({"variables": {"v": 1}, "internal": {"m": np.eye(2)}})
    with pytest.raises(StateRefused, match=r"'variables.v' holds int, declared float"):
        layout.decode(forged)
    forged = layout.header() + encode_tree({"variables": {"v": 1.0}, "internal": {"m": np.eye(3)}})
    with pytest.raises(StateRefused, match=r"'internal.m' is an array <f8 of shape \(3, 3\)"):
        layout.decode(forged)
    newer = bytearray(good)
    newer[len(MAGIC)] += 1
    with pytest.raises(StateRefused, match="format version 2"):
        layout.decode(bytes(newer))
    assert header_len < len(good)


def test_an_attribute_not_declared_makes_the_state_unwritable():
    """The drift guard: a unit's object that gains an attribute its declaration lacks cannot be
    written (GetFMUstate then answers Error), so no state silently loses it."""
    from taff_fmu.state import FLIGHT_SOFTWARE
    from taff_fmu.flight import TaffFlightSoftware

    fsw = TaffFlightSoftware()
    FLIGHT_SOFTWARE.dump(fsw, "model")
    fsw.new_counter = 0
    with pytest.raises(StateError, match=r"attributes \['new_counter'\] not declared"):
        FLIGHT_SOFTWARE.dump(fsw, "model")
    spec = Attrs(type(fsw), {"_last_t_s": FLOAT})
    with pytest.raises(StateError, match="lacks"):
        Attrs(type(fsw), {**spec.fields, "ghost": FLOAT}).dump(TaffFlightSoftware(), "model")


@pytest.mark.parametrize("name", UNIT_ORDER)
def test_a_slave_refuses_a_state_without_raising_and_stays_as_it_was(name):
    """In plain Python (the code the FMUs run): a state of another unit and a mutated one are refused
    with the reason in the state handle, logged, and the slave keeps every attribute it had."""
    slave = _plain_slave(name)
    before = slave._get_fmu_state().data
    other = _plain_slave("taff" if name != "taff" else "gnss")._get_fmu_state().data
    for data, why in ((other, "a state of unit"), (before.replace(b"internal", b"INTERNAL"), "missing ['internal']")):
        state = type(slave)._fmu_state_from_bytes(data)
        assert why in state.refused
        slave._set_fmu_state(state)
        assert "FMU state refused" in slave.log_queue[-1].msg and why in slave.log_queue[-1].msg
        assert slave._get_fmu_state().data == before


def test_a_state_of_the_layout_before_the_phases_is_refused_by_its_digest():
    """tests/data/taff_state_before_phases.bin: the taff slave's state after three steps with its default
    parameters, in the layout where the in-plane machine was 32 loose fields (a state code, flags, the
    closing slot as a 5-tuple).  The layout's digest covers the declaration: the state is refused
    whole, with the reason logged, and the slave goes on as it was."""
    from taff_fmu.taff_slave import Taff

    data = (Path(__file__).parent / "data" / "taff_state_before_phases.bin").read_bytes()
    with pytest.raises(StateRefused, match="a state of another taff interface or state declaration"):
        Taff.STATE.decode(data)
    slave = Taff(instance_name="taff")
    slave.exit_initialization_mode()
    for k in range(3):
        assert slave.do_step(10.0 * k, 10.0)
    before = slave._get_fmu_state().data
    state = Taff._fmu_state_from_bytes(data)
    assert "digest" in state.refused
    slave._set_fmu_state(state)
    assert "FMU state refused" in slave.log_queue[-1].msg
    assert slave._get_fmu_state().data == before
    assert slave.do_step(30.0, 10.0)


def _plain_slave(name: str):
    from gnss_fmu.gnss_slave import Gnss
    from orbit_fmu.orbit_slave import Orbit
    from taff_fmu.taff_slave import Taff

    slave = {"orbit": Orbit, "gnss": Gnss, "taff": Taff}[name](instance_name=name)
    if name == "orbit":
        slave.gravity_degree = 4
    slave.exit_initialization_mode()
    for k in range(3):
        assert slave.do_step(10.0 * k, 10.0)
    return slave
