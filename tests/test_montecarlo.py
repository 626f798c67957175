"""Monte Carlo campaigns (master/campaigns/montecarlo.py, ``taff montecarlo``) on a local Dask cluster.

Fast tests of the seeds and dispersions in plain Python; then one module-scoped LocalCluster of
2 worker processes runs a 4-run campaign of a shortened tandemx_n3 (with one run forced to fail
through the ``overrides`` hook), which is checked against the per-run summary.json files,
resumed after a simulated interruption, and driven once through the command on ``--scheduler``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

import numpy as np
import pytest

from master.cli import main as taff_main
from master.reports.montecarlo_report import METRICS, PERCENTILES, run_name
from master.campaigns.dispersion import disperse, run_seed
from master.campaigns.montecarlo import run_campaign
from master.experiment.scenario import ScenarioError, load_scenario
from series_check import assert_same_records

pytestmark = pytest.mark.closedloop

DAYS = 0.08
"""1.2 orbits: long enough for the filter to converge and for control figures (taken after the
first orbit, master/results/summary.py), short enough for CI (~2 s a run)."""

DISPERSIONS = {"roe0_sigma_m": 5.0, "ballistic_sigma": 0.02, "srp_sigma": 0.05, "thrust_n_sigma": 0.05,
               "thrust_error_scale_sigma": 0.2, "gps_sigma_scale_sigma": 0.1}
FAILING_RUN = 2
"""Index of the run made to fail: max_dv = -1 makes taff.fmu refuse its parameters (Discard)."""


@pytest.fixture(scope="module")
def scenario():
    return dataclasses.replace(load_scenario("tandemx_n3").with_days(DAYS), montecarlo=dict(DISPERSIONS))


# ---------------------------------------------------------------- seeds and dispersions (no FMU)


def test_run_seeds_are_deterministic_distinct_and_in_range():
    seeds = [run_seed(1, i) for i in range(1000)]
    assert seeds == [run_seed(1, i) for i in range(1000)]
    assert len(set(seeds)) == 1000
    assert all(0 <= s < 2**31 - 1 for s in seeds)
    assert run_seed(2, 0) != run_seed(1, 0)


def test_without_montecarlo_section_only_the_seed_changes():
    base = dataclasses.replace(load_scenario("tandemx_n3"), montecarlo={})
    run, dispersed = disperse(base, 3)
    assert dispersed == {}
    assert run.seed == run_seed(base.seed, 3)
    assert run.orbit == base.orbit and run.gnss == base.gnss and run.taff == base.taff


def test_dispersion_statistics_match_the_sigmas(scenario):
    """Over 2000 runs the sample std of each dispersed offset is the configured sigma within
    4 standard errors (std of a sample std ~ sigma / sqrt(2 n)); the means are unbiased."""
    n = 2000
    runs = [disperse(scenario, i)[0] for i in range(n)]
    tol = 4.0 / math.sqrt(2 * n)
    da = np.array([r.orbit["roe0_da"] for r in runs]) - scenario.orbit["roe0_da"]
    assert np.std(da) == pytest.approx(5.0, rel=tol) and abs(np.mean(da)) < 4 * 5.0 / math.sqrt(n)
    cd = np.array([r.orbit["chaser_cd"] for r in runs]) / scenario.orbit["chaser_cd"] - 1.0
    assert np.std(cd) == pytest.approx(0.02, rel=tol)
    ratio = np.array([r.orbit["chaser_cd"] / r.orbit["leader_cd"] for r in runs])
    assert np.std(ratio) == pytest.approx(0.02 * math.sqrt(2), rel=2 * tol)  # independent per satellite
    log_gps = np.log(np.array([r.gnss["pos_sigma_rel_rtn_t"] for r in runs]) / 5.6)  # GnssConfig default (Table 2)
    assert np.std(log_gps) == pytest.approx(0.1, rel=tol)
    # one scale for the three axes of a run
    r0 = runs[0]
    assert r0.gnss["pos_sigma_rel_rtn_r"] / 13.3 == pytest.approx(r0.gnss["pos_sigma_rel_rtn_t"] / 5.6, rel=1e-12)


def test_setting_one_dispersion_leaves_the_other_draws_unchanged(scenario):
    only_roe = dataclasses.replace(scenario, montecarlo={"roe0_sigma_m": 5.0})
    for i in range(5):
        a, b = disperse(scenario, i)[0], disperse(only_roe, i)[0]
        assert all(a.orbit[f"roe0_{c}"] == b.orbit[f"roe0_{c}"] for c in ("da", "dex", "dey", "dix", "diy", "du"))
        assert b.orbit["chaser_cd"] == scenario.orbit["chaser_cd"]


def test_shipped_scenarios_disperse():
    for name in ("tandemx_n3", "tandemx_n15"):
        mc = load_scenario(name).montecarlo
        assert mc["roe0_sigma_m"] > 0 and mc["ballistic_sigma"] > 0 and mc["gps_sigma_scale_sigma"] > 0


def test_montecarlo_section_is_validated(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[scenario]\nname = 'bad'\ndays = 0.01\n[montecarlo]\nballistic_sigma = 2.0\n")
    with pytest.raises(ScenarioError, match=r"\[montecarlo\] ballistic_sigma: 2.0 out of range"):
        load_scenario(path)
    path.write_text("[scenario]\nname = 'bad'\ndays = 0.01\n[montecarlo]\nno_such = 1.0\n")
    with pytest.raises(ScenarioError, match="unknown key"):
        load_scenario(path)
    path.write_text("[scenario]\nname = 'ok'\ndays = 0.01\n[montecarlo]\nroe0_sigma_m = 3\n")
    assert load_scenario(path).montecarlo == {"roe0_sigma_m": 3.0}


# ---------------------------------------------------------------- campaigns on 2 worker processes


@pytest.fixture(scope="module")
def client():
    from master.campaigns.montecarlo import dask_client

    with dask_client(workers=2) as c:
        yield c


@pytest.fixture(scope="module")
def campaign(tmp_path_factory, scenario, client, built_fmu):
    for name in ("orbit", "gnss", "taff"):
        built_fmu(name)  # built once here, not raced by the workers
    out = tmp_path_factory.mktemp("campaign")
    result = run_campaign(scenario, out, runs=4, client=client, progress=False,
                          overrides={FAILING_RUN: {"taff": {"max_dv": -1.0}}})
    return out, result


def _summaries(out):
    return {p.parent.name: json.loads(p.read_text()) for p in sorted((out / "runs").glob("run_*/summary.json"))}


def test_failing_run_is_reported_with_its_seed_and_the_others_complete(campaign, scenario):
    out, result = campaign
    failing = run_name(FAILING_RUN)
    assert sorted(result.executed) == [run_name(i) for i in range(4)]
    assert [f["name"] for f in result.failed] == [failing]
    assert result.failed[0]["seed"] == run_seed(scenario.seed, FAILING_RUN)
    assert "max_dv" in result.failed[0]["message"]
    c = json.loads((out / "campaign.json").read_text())
    assert c["completed"] == 3 and [(f["name"], f["seed"]) for f in c["failed"]] == [(failing, run_seed(scenario.seed, FAILING_RUN))]
    summaries = _summaries(out)
    assert {k: v["status"] for k, v in summaries.items()} == {run_name(i): ("failed" if i == FAILING_RUN else "completed") for i in range(4)}
    assert all(s["seed"] == run_seed(scenario.seed, int(k[4:])) for k, s in summaries.items())
    md = (out / "campaign.md").read_text()
    assert f"{failing} (seed {run_seed(scenario.seed, FAILING_RUN)})" in md
    index = json.loads((out / "campaign_index.json").read_text())
    assert index["runs"][failing]["status"] == "failed"


def test_campaign_summary_matches_the_per_run_results(campaign):
    """Recomputed here from the completed runs' summary.json files, independently of the module."""
    out, _ = campaign
    done = [s for s in _summaries(out).values() if s["status"] == "completed"]
    c = json.loads((out / "campaign.json").read_text())

    def value(s, path):
        x = s
        for p in path:
            x = x[p]
        return x

    checked = 0
    for name, path, _unit in METRICS:
        xs = np.array([value(s, path) for s in done if value(s, path) is not None], dtype=float)
        m = c["metrics"][name]
        assert m["n"] == xs.size, name
        if xs.size == 0:
            continue
        assert m["mean"] == pytest.approx(xs.mean(), rel=1e-12, abs=1e-15), name
        assert m["std"] == pytest.approx(xs.std(ddof=1), rel=1e-12, abs=1e-15), name
        for p in PERCENTILES:
            assert m[f"p{p}"] == pytest.approx(np.percentile(xs, p), rel=1e-12, abs=1e-15), name
        checked += 1
    # the runs were long enough that Tables 1 and 2 and the dv budget all have 3 values
    for name in ("navigation_rms.du", "filtered.t.std", "control.t.std", "gps.r.std", "maneuvers.dv_total"):
        assert c["metrics"][name]["n"] == 3, name
    assert checked >= 25
    worst = c["worst_runs"]["control along-track RMS"]["runs"]
    rms = sorted(((math.hypot(*s["relative_position_error"]["control"]["t"]), s["seed"]) for s in done), reverse=True)
    assert [(w["value"], w["seed"]) for w in worst] == [pytest.approx(r) for r in rms]
    for png in ("hist_table1.png", "hist_table2_std.png", "hist_table2_mean.png", "hist_dv.png"):
        assert (out / png).stat().st_size > 1000


def test_resume_redoes_only_unfinished_runs(campaign, scenario, client):
    """Simulated interruption: run 3's directory lost, run 1 left 'interrupted'; the failed run 2
    is retried (now without the fault).  Run 0 is not touched (same summary.json mtime)."""
    import shutil

    out, _ = campaign
    runs = out / "runs"
    shutil.rmtree(runs / run_name(3))
    s1 = runs / run_name(1) / "summary.json"
    s1.write_text(json.dumps({**json.loads(s1.read_text()), "status": "interrupted"}))
    s0 = runs / run_name(0) / "summary.json"
    mtime0 = s0.stat().st_mtime_ns
    result = run_campaign(scenario, out, runs=4, client=client, progress=False)
    assert sorted(result.executed) == [run_name(1), run_name(2), run_name(3)]
    assert result.skipped == [run_name(0)]
    assert result.failed == []
    assert s0.stat().st_mtime_ns == mtime0
    c = json.loads((out / "campaign.json").read_text())
    assert c["completed"] == 4 and c["failed"] == []
    assert {k: v["seed"] for k, v in _summaries(out).items()} == {run_name(i): run_seed(scenario.seed, i) for i in range(4)}
    # nothing left to do: a third call runs nothing
    ran = c["execution"]
    assert ran["runs_executed"] == 3 and ran["runs_skipped"] == 1 and ran["runs_phase_s"] > 0.0 and ran["workers"] >= 1
    again = run_campaign(scenario, out, runs=4, client=client, progress=False)
    assert again.executed == [] and len(again.skipped) == 4
    # the summary rewritten by a call that ran nothing keeps the record of the call that ran the runs
    assert json.loads((out / "campaign.json").read_text())["execution"] == ran


def test_resume_refuses_a_directory_of_another_campaign(campaign, scenario, client):
    from master.campaigns.montecarlo import CampaignError

    out, _ = campaign
    other = dataclasses.replace(scenario, montecarlo={"roe0_sigma_m": 50.0})
    with pytest.raises(CampaignError, match="another scenario or dispersion"):
        run_campaign(other, out, runs=4, client=client, progress=False)


def test_command_on_an_existing_scheduler(tmp_path, client, built_fmu, capsys):
    out = tmp_path / "mc"
    address = client.scheduler.address
    code = taff_main(["montecarlo", "tandemx_n3", "--runs", "2", "--days", "0.02", "--scheduler", address, "--out", str(out), "--quiet"])
    assert code == 0
    c = json.loads((out / "campaign.json").read_text())
    assert c["completed"] == 2 and c["days"] == 0.02
    assert c["command"] == f"taff montecarlo tandemx_n3 --runs 2 --scheduler {address} --days 0.02 --out {out}"
    assert "2 of 2 runs completed" in capsys.readouterr().err
    assert os.path.exists(out / "campaign.md")


def test_a_campaign_runs_the_fmu_given_with_fmu_in_every_run(tmp_path, client, built_fmu, capsys):
    """``taff montecarlo --fmu taff=FILE``: every run's summary names FILE as the taff unit that ran;
    with the project's own taff.fmu copied elsewhere, the runs' time series are byte for byte those
    of the same campaign on the project's build."""
    import shutil

    from master.results.provenance import shown_path

    for name in ("orbit", "gnss", "taff"):
        built_fmu(name)
    copy = tmp_path / "elsewhere" / "taff.fmu"
    copy.parent.mkdir()
    shutil.copyfile(built_fmu("taff"), copy)
    address = client.scheduler.address
    common = ["montecarlo", "tandemx_n3", "--runs", "2", "--days", "0.02", "--scheduler", address, "--quiet"]
    assert taff_main([*common, "--out", str(tmp_path / "own")]) == 0
    assert taff_main([*common, "--fmu", f"taff={copy}", "--out", str(tmp_path / "given")]) == 0
    c = json.loads((tmp_path / "given" / "campaign.json").read_text())
    assert c["completed"] == 2 and f"--fmu taff={copy}" in c["command"]
    for i in range(2):
        run = f"runs/{run_name(i)}"
        units = json.loads((tmp_path / "given" / run / "summary.json").read_text())["units"]
        assert units["taff"]["foreign"] is True and units["taff"]["fmu"] == shown_path(copy)
        assert not units["orbit"]["foreign"] and not units["gnss"]["foreign"]
        assert_same_records(tmp_path / "given" / run, tmp_path / "own" / run)


def test_a_campaign_with_an_fmu_that_does_not_fit_starts_nothing(tmp_path, capsys):
    """``--fmu`` with a file that is no FMU: exit 2, the problem said, no campaign directory made."""
    bad = tmp_path / "not_an.fmu"
    bad.write_text("not a zip")
    out = tmp_path / "mc"
    assert taff_main(["montecarlo", "tandemx_n3", "--runs", "2", "--days", "0.02", "--fmu", f"taff={bad}", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "taff montecarlo:" in err and "nothing was started" in err
    assert not out.exists()


def test_command_on_a_tls_scheduler_with_dasks_own_security_configuration(tmp_path, built_fmu, capsys):
    """``--scheduler tls://...``: a LocalCluster secured by ``Security.temporary()``; the command,
    given the certificates only through Dask's configuration (as a Dask config file or the
    environment would), connects and completes; without them it says what is missing and exits 2
    before writing anything."""
    import logging

    import dask
    from dask.distributed import LocalCluster
    from distributed.security import Security

    from master.campaigns.montecarlo import TLS_CLIENT_CONFIG

    for name in ("orbit", "gnss", "taff"):
        built_fmu(name)
    security = Security.temporary()
    pem = {"distributed.comm.tls.ca-file": security.tls_ca_file, "distributed.comm.tls.client.cert": security.tls_client_cert,
           "distributed.comm.tls.client.key": security.tls_client_key}
    assert set(pem) == set(TLS_CLIENT_CONFIG)
    files = {}
    for key, text in pem.items():
        files[key] = tmp_path / (key.rsplit(".", 2)[-2] + "-" + key.rsplit(".", 1)[-1] + ".pem")
        files[key].write_text(text)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, protocol="tls", security=security,
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tls://")
        argv = ["montecarlo", "tandemx_n3", "--runs", "1", "--days", "0.01", "--scheduler", address, "--quiet"]
        capsys.readouterr()
        assert taff_main([*argv, "--out", str(tmp_path / "refused")]) == 2
        err = capsys.readouterr().err.splitlines()
        assert "distributed.comm.tls.client.cert" in err[-1], err
        assert not (tmp_path / "refused").exists()
        with dask.config.set({key: str(path) for key, path in files.items()}):
            assert taff_main([*argv, "--out", str(tmp_path / "mc")]) == 0
    c = json.loads((tmp_path / "mc" / "campaign.json").read_text())
    assert c["completed"] == 1
