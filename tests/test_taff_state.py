"""The flight software's FMU state through every phase of its state machines: taken at the first
update of each phase a closed loop visits, written into bytes, read back into a flight software
built anew and stepped on: bit for bit the run it was taken from (tests/test_fmu_state.py: the
built FMUs' states, and the refusal of a state of the layout before the phases)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fmu_support.state_format import decode_tree, encode_tree
from pair_events import GROUND_DV_M_S, LEADER_E, NOMINAL_ROE_M
from synthetic import run_flight, secular_formation
from taff_fmu.flight import AprioriManeuver, TaffFlightSoftware
from taff_fmu.state import FLIGHT_SOFTWARE
from taff_fmu.telecommands import Telecommands

pytestmark = pytest.mark.closedloop

ORBIT_S = 5690.0
N_AFTER = 200
"""Updates stepped on after each state is set back (2000 s: past a lead time)."""


DISABLED_ORBITS = {3: ((3.6, 4.5), (9.0, 9.3), (14.2, 14.9)), 15: ((9.0, 9.3), (14.2, 14.9))}
"""When in-plane control is disabled (orbits from the start): at N = 3 also during the reaction pair."""


def _schedule(t_s: float, tc: Telecommands) -> Telecommands:
    """In-plane control disabled by :data:`DISABLED_ORBITS`, an exclusion window from six orbits on."""
    if any(a * ORBIT_S < t_s < b * ORBIT_S for a, b in DISABLED_ORBITS[tc.control_period_orbits]):
        return replace(tc, inplane_enabled=False)
    if t_s > 6.0 * ORBIT_S:
        return replace(tc, exclusion_start_s=11.0 * ORBIT_S, exclusion_end_s=13.3 * ORBIT_S)
    return tc


def _inputs_and_outputs(n_orbits: int, hours: float):
    """The closed loop through a ground maneuver (2 mm/s execution error), Di 30 m off nominal (an
    out-of-plane maneuver), with the telecommands of :func:`_schedule`: each update's inputs and
    output, and the phases (the in-plane one with its pair's kind, the out-of-plane one)."""
    t_ground = 3.2 * ORBIT_S
    truth = secular_formation(roe0_m=NOMINAL_ROE_M[:4] + (NOMINAL_ROE_M[4] + 30.0, NOMINAL_ROE_M[5]), mean_anomaly_rad=0.3, leader_e=LEADER_E)
    truth.impulse(t_ground, 0, (0.0, GROUND_DV_M_S, 0.0))
    truth.impulse(t_ground, 1, (0.0, GROUND_DV_M_S + 0.002, 0.0))
    apriori = tuple(AprioriManeuver(leader, 1, t_ground, (0.0, GROUND_DV_M_S, 0.0)) for leader in (True, False))
    base = Telecommands(inplane_enabled=True, outofplane_enabled=True, control_period_orbits=n_orbits, ground_reaction=True,
                        midcycle_trim=n_orbits >= 6)
    fsw = TaffFlightSoftware(telecommands=base)
    rng = np.random.default_rng(3)
    inputs, outputs, phases = [], [], []
    original = fsw.step

    def recording(t_s, **kw):
        inputs.append((t_s, kw))
        return original(t_s, **kw)

    fsw.step = recording
    for k in range(1, int((t_ground + hours * 3600.0) / 10.0)):
        run_flight(fsw, truth, steps=1, rng=rng, tc=_schedule(10.0 * k, base), start_step=k, apriori=apriori)
        outputs.append(repr(fsw.snapshot()))
        phase = fsw.inplane.phase
        kind = phase.pair.kind if hasattr(phase, "pair") else None
        phases.append((type(phase), kind, type(fsw.outofplane.phase)))
    del fsw.step
    return inputs, outputs, phases, fsw


@pytest.fixture(scope="module", params=[3, 15])
def recorded(request):
    return _inputs_and_outputs(request.param, hours=30.0)




def _replayed(inputs, k0: int, k1: int, fsw: TaffFlightSoftware):
    outs = []
    for t_s, kw in inputs[k0:k1]:
        fsw.step(t_s, **kw)
        outs.append(repr(fsw.snapshot()))
    return outs, fsw


def test_the_state_taken_in_every_phase_continues_bit_for_bit(recorded):
    inputs, outputs, phases, _ = recorded
    firsts = {}
    for k, key in enumerate(phases):
        firsts.setdefault(key, k)
    assert len(firsts) >= 9
    fsw = TaffFlightSoftware(telecommands=inputs[0][1]["tc"])
    done = 0
    for k in sorted(firsts.values()):
        _, fsw = _replayed(inputs, done, k + 1, fsw)
        done = k + 1
        tree = decode_tree(encode_tree(FLIGHT_SOFTWARE.dump(fsw, "model")))
        FLIGHT_SOFTWARE.check(tree, "model")
        fresh = FLIGHT_SOFTWARE.restore(TaffFlightSoftware(telecommands=inputs[0][1]["tc"]), tree, "model")
        assert encode_tree(FLIGHT_SOFTWARE.dump(fresh, "model")) == encode_tree(tree)
        continued, _ = _replayed(inputs, k + 1, k + 1 + N_AFTER, fresh)
        assert continued == outputs[k + 1:k + 1 + N_AFTER], f"state taken in {phases[k]} at update {k}"

