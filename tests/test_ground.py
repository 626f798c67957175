"""The ground plan announced ahead (``[ground] announce_lead_s``, master/engine/ground.py)."""

import dataclasses

import numpy as np
import pytest

from master.experiment.connections import UNIT_ORDER
from master.engine.ground import GroundAnnouncer
from master.experiment.scenario import ScenarioError, load_scenario
from master.experiment.schema import check_value

pytestmark = pytest.mark.unit

PLAN = dict(first_s=86400.0, interval_s=172800.0, dv_m_s=0.05)


def test_announcer_gives_each_maneuver_from_its_lead_before_the_epoch():
    g = GroundAnnouncer(**PLAN, lead_s=21600.0)
    assert [g.announced_ordinal(t) for t in (0.0, 64790.0, 64800.0, 86400.0, 237590.0, 237600.0)] == [0, 0, 1, 1, 1, 2]
    view = g.view(64800.0, {"chaser_ground_man_count": 0, "other": 1.5})
    assert view["other"] == 1.5
    for who in ("leader", "chaser"):
        assert view[f"{who}_ground_man_count"] == 1 and view[f"{who}_ground_man_epoch"] == 86400.0
        assert (view[f"{who}_ground_man_dv_cmd_rtn_r"], view[f"{who}_ground_man_dv_cmd_rtn_t"], view[f"{who}_ground_man_dv_cmd_rtn_n"]) == (0.0, 0.05, 0.0)


def test_announcer_without_a_plan_announces_nothing():
    assert GroundAnnouncer(first_s=86400.0, interval_s=0.0, dv_m_s=0.05, lead_s=3600.0).announced_ordinal(1e6) == 0


@pytest.mark.parametrize("value", [-1.0, float("nan"), "6 h", 2e7])
def test_a_bad_lead_is_refused_naming_the_key(value):
    with pytest.raises(ScenarioError, match=r"\[ground\] announce_lead_s"):
        check_value("x.toml", "ground", "announce_lead_s", value)


def _pairs(series):
    """(t_M1, t_M2) of every in-plane pair commanded (epochs of consecutive along-track commands)."""
    ids = series["cmd_id"]
    new = np.flatnonzero(np.diff(ids, prepend=0) > 0)
    epochs = [float(series["cmd_epoch"][k]) for k in new]
    return list(zip(epochs[0::2], epochs[1::2]))


@pytest.mark.closedloop
def test_announced_ahead_the_pairs_keep_clear_of_the_ground_burn(tmp_path, built_fmu):
    """Through the FMUs: a ground maneuver placed in the middle of where the first pair falls without one.
    Announced 6 h ahead, the pair is moved by whole orbits so that [t_M1 - lead, t_M2] does not hold it."""
    from master.engine.cosim import run_scenario
    from master.results.timeseries import read_time_series

    paths = {name: built_fmu(name) for name in UNIT_ORDER}
    base = load_scenario("tandemx_n3").with_days(0.3)
    calm = dataclasses.replace(base, orbit={**base.orbit, "ground_man_interval": 0.0})
    t1, t2 = _pairs(read_time_series(run_scenario(calm, tmp_path / "calm", quiet=True, fmu_paths=paths).out_dir))[0]
    epoch = 0.5 * (t1 + t2)
    ahead = dataclasses.replace(base, orbit={**base.orbit, "ground_man_first": epoch}, ground={**base.ground, "announce_lead_s": 21600.0})
    series = read_time_series(run_scenario(ahead, tmp_path / "ahead", quiet=True, fmu_paths=paths).out_dir)
    lead = 600.0
    pairs = _pairs(series)
    assert pairs and all(not a - lead <= epoch <= b for a, b in pairs)
    assert pairs[0][0] > epoch  # the first pair comes after the ground burn, not across it
