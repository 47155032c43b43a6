"""Robustness campaigns (flyinghand campaign): the file, the runs' seeds and values, a small campaign on a
local Dask cluster of two workers with a run that diverges on purpose, Ctrl-C and the resume, the replay of
one run, the report's numbers."""

from __future__ import annotations

import json
import math
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from flyinghand_sym.campaign import engine
from flyinghand_sym.campaign.report import summarise, wilson
from flyinghand_sym.campaign.spec import CampaignError, load_campaign, run_seed, run_values
from flyinghand_sym.params import load_params

SMALL = """runs = 4
seed = 7
mission = "short"
batch = 1
[[vary]]
key = "gains.manipulator.natural_frequency"
dist = "uniform"
low = 15.0
high = 25.0
[[vary]]
key = "gains.uav.natural_frequency"   # 300 rad/s at 100 Hz: the sampled UAV loop is unstable, the run diverges
dist = "grid"
values = [3.0, 300.0]
"""

# SMALL with one of its two converging runs flying 150 s instead of 9 s (several seconds of wall time, when every
# other run takes under a second or two): whichever run finishes first, that one is still flying, so a Ctrl-C
# sent at the first finished run always leaves work for the resume
UNEVEN = SMALL + """[[vary]]
key = "mission.duration"
dist = "grid"
values = [9.0, 150.0]
"""


def _cli(*args, cwd, timeout=600):
    return subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


def test_run_values_come_from_the_runs_own_seed(tmp_path):
    """Run i draws from SeedSequence(seed, spawn_key=(i,)), the i-th child of SeedSequence(seed): the same
    values whatever else runs, the grid enumerated by the run id."""
    f = tmp_path / "c.toml"
    f.write_text(SMALL)
    c = load_campaign(f)
    kids = np.random.SeedSequence(7).spawn(4)
    for i in range(4):
        assert np.array_equal(run_seed(c, i).generate_state(4), kids[i].generate_state(4))
        v = run_values(c, i)
        assert v["gains.uav.natural_frequency"] == (3.0, 300.0)[i % 2]
        assert v == run_values(c, i)
        assert 15.0 <= v["gains.manipulator.natural_frequency"] <= 25.0
        assert v["gains.manipulator.natural_frequency"] == np.random.default_rng(kids[i]).uniform(15.0, 25.0)
    with pytest.raises(CampaignError, match="run 4: not in this campaign"):
        run_values(c, 4)


@pytest.mark.parametrize("text, says", [
    ("runs = 2\nseed = 1\n", "needs at least one [[vary]]"),
    ("runs = 2\nseed = 1\nrun = 3\n[[vary]]\nkey = 'contact.friction'\ndist = 'choice'\nvalues = [0.5]\n",
     "campaign key 'run' is unknown"),
    ("runs = 0\nseed = 1\n[[vary]]\nkey = 'contact.friction'\ndist = 'choice'\nvalues = [0.5]\n",
     "campaign runs = 0: must be a whole number"),
    ("runs = 2\nseed = 1\n[[vary]]\nkey = 'contact.fricton'\ndist = 'uniform'\nlow = 0.1\nhigh = 0.2\n",
     "did you mean 'contact.friction'?"),
    ("runs = 2\nseed = 1\n[[vary]]\nkey = 'contact.friction'\ndist = 'uniform'\nlow = 0.3\nhigh = 0.2\n",
     "low = 0.3 must be below high = 0.2"),
    ("runs = 2\nseed = 1\n[[vary]]\nkey = 'contact.friction'\ndist = 'gamma'\n", "must be one of uniform"),
    ("runs = 2\nseed = 1\n[[vary]]\nkey = 'contact.friction'\ndist = 'normal'\nmean = 0.5\n", "vary[0].std: missing"),
    ("runs = 2\nseed = 1\n[[vary]]\nkey = 'mission.gripper.close_delay'\ndist = 'grid'\nvalues = [0.1, 0.2, 0.3]\n",
     "fewer than the grid's 3 points"),
    ("runs = 2\nseed = 1\nmission = 'nowhere.toml'\n[[vary]]\nkey = 'contact.friction'\ndist = 'choice'\n"
     "values = [0.5]\n", "campaign mission = 'nowhere.toml': no such file"),
])
def test_a_bad_campaign_file_is_one_line_and_exit_2(tmp_path, text, says):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    r = _cli("campaign", str(f), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], r.stderr
    assert not (tmp_path / "out").exists()            # refused before anything is written


def test_wilson_interval_is_the_score_interval():
    """The 95 % Wilson score interval, by its formula: centre (k + z^2/2) / (n + z^2), half-width
    z / (n + z^2) sqrt(k (n - k) / n + z^2 / 4)."""
    z = 1.959963984540054
    for k, n in ((2, 4), (0, 10), (37, 40)):
        c = (k + z * z / 2) / (n + z * z)
        h = z / (n + z * z) * math.sqrt(k * (n - k) / n + z * z / 4)
        assert wilson(k, n) == pytest.approx((c - h, c + h), abs=1e-12)


@pytest.mark.slow
def test_a_small_campaign_on_two_workers_interrupted_resumed_and_replayed(tmp_path):
    """Four short missions on a local cluster of two workers, the two at gains.uav.natural_frequency = 300
    rad/s diverging on purpose, one of the others flying 150 s. Ctrl-C after the first finished run: what
    finished is kept; the rerun does the rest, no run lost or done twice. One run replayed alone gives the
    recorded outcome. The report's success rate is the runs' with its Wilson interval, and its failure type
    is the divergence with a replay command."""
    f = tmp_path / "c.toml"
    f.write_text(UNEVEN)
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "flyinghand_sym.cli", "campaign", str(f), "--out", str(out),
                          "--workers", "2", "--quiet"], cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while not list((out / "runs").glob("*.parquet")) and time.monotonic() - t0 < 300 and p.poll() is None:
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    first = engine.read_rows(out)
    assert 1 <= len(first) <= 3, err                  # the 150 s run cannot have finished
    r = _cli("campaign", str(f), "--out", str(out), "--workers", "2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert f"({len(first)} before, {4 - len(first)} now on 2 workers" in r.stderr
    rows = engine.read_rows(out)
    assert [row["run_id"] for row in rows] == [0, 1, 2, 3]
    for row in first:                                   # the runs done before the interruption stay as they were
        assert rows[row["run_id"]] == row
    for row in rows:
        assert row["status"] == "ok"
        if row["v:gains.uav.natural_frequency"] == 300.0:
            assert not row["goal_reached"] and row["diverged"].startswith("diverged at t =")
            assert "gains.uav.natural_frequency = 300 rad/s" in row["diverged"]
        else:
            assert row["goal_reached"] and row["docked_s"] > 0 and row["detached_s"] > row["docked_s"]
            assert row["peak_contact_N"] > 1.0 and row["slip_max_mm"] is not None
    rep = json.loads((out / "report.json").read_text())
    assert rep["success"]["k"] == 2 and rep["success"]["n"] == 4
    assert rep["success"]["wilson_95"] == pytest.approx(list(wilson(2, 4)))
    assert sum(v["count"] for v in rep["failures"].values()) == 2
    for kind, fail in rep["failures"].items():        # the divergence's cause: penetration, non-finite, ...
        assert kind.startswith("diverged: ") and rows[fail["example_run"]]["v:gains.uav.natural_frequency"] == 300
        assert fail["replay"] == f"flyinghand campaign --replay {out} {fail['example_run']}"
    assert (out / "report.html").read_text().startswith("<!DOCTYPE html>")
    assert (out / "ecdf.png").read_bytes().startswith(b"\x89PNG")
    r = _cli("campaign", "--replay", str(out), "0", cwd=tmp_path)     # run 0: 3 rad/s, the 9 s mission
    assert r.returncode == 0 and "run 0 replayed: goal reached, the outcome recorded" in r.stderr, r.stderr
    assert (out / "replay-0" / "summary.json").is_file()
    # the same folder for another campaign is refused, its results kept
    g = tmp_path / "other.toml"
    g.write_text(SMALL.replace("seed = 7", "seed = 8"))
    r = _cli("campaign", str(g), "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2 and "holds the results of another campaign" in r.stderr
    assert engine.read_rows(out) == rows


def test_the_report_names_each_failure_and_bins_the_drawn_values(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text(SMALL.replace("runs = 4", "runs = 10"))
    c = load_campaign(f)
    rows = []
    for i in range(10):
        r = {k: None for k in engine.COLUMNS}
        r.update(run_id=i, status="ok", failure="", goal_reached=i % 3 != 0, docked_s=2.0, grasped_s=2.5,
                 detached_s=6.0 if i % 3 else None, diverged="", divergence_cause="")
        r.update({f"v:{k}": v for k, v in run_values(c, i).items()})
        rows.append(r)
    rows[9].update(status="failed", failure="ParameterError: gains out of range", goal_reached=False)
    s = summarise(c, rows, tmp_path)
    assert s["success"]["k"] == 6 and s["success"]["n"] == 10
    assert s["failures"]["not detached"]["count"] == 3 and s["failures"]["failed: ParameterError"]["count"] == 1
    groups = s["by_key"]["gains.manipulator.natural_frequency"]
    assert sum(g["n"] for g in groups) == 10 and len(groups) == 5
    assert [g["values"] for g in s["by_key"]["gains.uav.natural_frequency"]] == ["3", "300"]


TWO_KEYS = """runs = {runs}
seed = 3
sampling = "{sampling}"
[[vary]]
key = "contact.friction"
dist = "uniform"
low = 0.4
high = 0.8
[[vary]]
key = "contact.stiffness"
dist = "log-uniform"
low = 1.0e5
high = 4.0e5
"""


@pytest.mark.parametrize("sampling, runs, says", [
    ("morris", 10, "needs a multiple of 3"), ("sobol", 18, "N (2 D + 2) = 6 N with N a power of 2"),
    ("latin", 9, "must be one of random, morris, sobol")])
def test_a_sensitivity_design_needs_its_number_of_runs(tmp_path, sampling, runs, says):
    f = tmp_path / "c.toml"
    f.write_text(TWO_KEYS.format(runs=runs, sampling=sampling))
    with pytest.raises(CampaignError, match=re.escape(says)):
        load_campaign(f)
    f.write_text(TWO_KEYS.format(runs=9, sampling="morris") + "[[vary]]\nkey = 'mission.gripper.close_delay'\n"
                 "dist = 'grid'\nvalues = [0.2, 0.3]\n")
    with pytest.raises(CampaignError, match="is grid; its design takes uniform, log-uniform"):
        load_campaign(f)


def test_sensitivity_indices_rank_the_key_the_outcome_depends_on(tmp_path):
    """On outcomes of known form (no simulation: the indices' wiring): Morris's mu* and Sobol's S1 and ST
    find the key an output depends on and give ~0 to the one it does not; the runs fly SALib's design
    (a log-uniform key in its logarithm), the same on every call."""
    from SALib.sample import morris as morris_sample

    from flyinghand_sym.campaign.report import sensitivity
    from flyinghand_sym.campaign.spec import design, salib_problem

    for sampling, runs in (("morris", 3 * 8), ("sobol", 6 * 256)):
        f = tmp_path / f"{sampling}.toml"
        f.write_text(TWO_KEYS.format(runs=runs, sampling=sampling))
        c = load_campaign(f)
        X, vals = design(c)
        assert np.allclose(np.log(vals[:, 1]), X[:, 1]) and vals.shape == (runs, 2)
        assert run_values(c, 5) == {"contact.friction": vals[5, 0], "contact.stiffness": vals[5, 1]}
        if sampling == "morris":
            assert np.array_equal(X, morris_sample.sample(salib_problem(c), N=8, num_levels=4, seed=3))
        rows = []
        for i in range(runs):
            r = {k: None for k in engine.COLUMNS}
            mu, k = vals[i]
            r.update(run_id=i, status="ok", goal_reached=bool(mu > 0.6), peak_contact_N=10.0 + 5.0 * mu,
                     detached_s=6.0 + 1e-6 * k, slip_max_mm=None)
            rows.append(r)
        s = sensitivity(c, rows)
        force, pull = s["outputs"]["peak_contact_N"], s["outputs"]["detached_s"]
        assert "not defined for" in s["outputs"]["slip_max_mm"]["note"]
        if sampling == "morris":
            # a linear output: every elementary effect is its slope over the key's range, 5 N x 0.4
            assert force["contact.friction"]["mu_star"] == pytest.approx(5.0 * 0.4, rel=1e-9)
            assert force["contact.stiffness"]["mu_star"] == pytest.approx(0.0, abs=1e-9)
            assert pull["contact.friction"]["mu_star"] == pytest.approx(0.0, abs=1e-9)
        else:
            assert force["contact.friction"]["S1"] > 0.95 and force["contact.stiffness"]["ST"] < 0.02
            assert pull["contact.stiffness"]["S1"] > 0.9 and pull["contact.friction"]["ST"] < 0.02
    assert sensitivity(c, rows[:-1])["note"].startswith(f"{runs - 1} of {runs} runs recorded")


@pytest.mark.slow
def test_a_morris_campaign_reports_the_elementary_effects(tmp_path):
    """Six short missions, SALib's Morris design over the manipulator's stiffness and the closing delay (two
    trajectories), on two workers: the report gives mu* and sigma per key for each output every run has."""
    f = tmp_path / "m.toml"
    f.write_text('runs = 6\nseed = 5\nmission = "short"\nsampling = "morris"\n[[vary]]\n'
                 'key = "gains.manipulator.natural_frequency"\ndist = "uniform"\nlow = 15.0\nhigh = 25.0\n'
                 '[[vary]]\nkey = "mission.gripper.close_delay"\ndist = "uniform"\nlow = 0.2\nhigh = 0.4\n')
    out = tmp_path / "out"
    r = _cli("campaign", str(f), "--out", str(out), "--workers", "2", "--quiet", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    sens = rep["sensitivity"]
    assert sens["method"] == "morris"
    pull = sens["outputs"]["detached_s"]
    assert set(pull) == {"gains.manipulator.natural_frequency", "mission.gripper.close_delay"}
    assert all(v["mu_star"] >= 0 and v["sigma"] >= 0 for v in pull.values())
    assert "Morris's elementary effects" in (out / "report.md").read_text()


@pytest.mark.slow
def test_a_killed_worker_loses_no_run(tmp_path):
    """SIGKILL one of the two workers once the first batch is written: its nanny starts another, the task it
    held is run again (Dask's retry), and the campaign ends with every run recorded once, each with its
    outcome."""
    import psutil

    f = tmp_path / "c.toml"
    f.write_text(SMALL.replace("runs = 4", "runs = 8"))
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "flyinghand_sym.cli", "campaign", str(f), "--out", str(out),
                          "--workers", "2", "--quiet"], cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while not list((out / "runs").glob("*.parquet")) and time.monotonic() - t0 < 300 and p.poll() is None:
        time.sleep(0.1)
    workers = [c for c in psutil.Process(p.pid).children() if "resource_tracker" not in " ".join(c.cmdline())]
    assert len(workers) == 2, [c.cmdline() for c in workers]
    workers[0].kill()
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    rows = engine.read_rows(out)
    assert [r["run_id"] for r in rows] == list(range(8))
    assert all(r["status"] == "ok" and r["simulated_s"] > 0 for r in rows)


def test_a_relative_mission_file_is_found_from_anywhere(tmp_path, monkeypatch):
    """A campaign given by a relative path, naming a mission file beside it: the campaign as recorded (its
    text and source, what a worker or a later --replay parses) finds that file from another folder. The
    shipped example campaign loads."""
    from importlib import resources

    (tmp_path / "m.toml").write_text("duration = 3.0\n")
    (tmp_path / "c.toml").write_text(SMALL.replace('mission = "short"', 'mission = "m.toml"'))
    monkeypatch.chdir(tmp_path)
    c = load_campaign("c.toml")
    monkeypatch.chdir(tmp_path.parent)
    again = engine._from_text(c.text, c.source)
    assert again.mission == str((tmp_path / "m.toml").resolve()) == c.mission
    assert engine._mission(again, {}).duration == 3.0
    root = resources.files("flyinghand_sym").parent
    ex = load_campaign(root / "examples" / "campaign.toml")
    assert ex.runs == 64 and {v.key for v in ex.vary} >= {"payload.object_mass", "contact.friction",
                                                           "firmware.adc_noise", "firmware.link_delay"}


def test_each_run_draws_its_own_noise_unless_the_campaign_sets_its_seed(tmp_path):
    """firmware.noise_seed from the run's SeedSequence: another run, another seed; the same run (a replay),
    the same; a campaign that varies the key keeps its values."""
    f = tmp_path / "c.toml"
    f.write_text('runs = 3\nseed = 5\n[[vary]]\nkey = "firmware.adc_noise"\ndist = "uniform"\nlow = 0.0\n'
                 'high = 2.0\n')
    c = load_campaign(f)
    seeds = [engine.run_params(c, i, run_values(c, i)).firmware.noise_seed for i in range(3)]
    assert len(set(seeds)) == 3
    assert engine.run_params(c, 1, run_values(c, 1)).firmware.noise_seed == seeds[1]
    assert seeds[0] == int(np.random.SeedSequence(5, spawn_key=(0,)).generate_state(1)[0])
    f.write_text(f.read_text() + '[[vary]]\nkey = "firmware.noise_seed"\ndist = "choice"\nvalues = [7]\n')
    c = load_campaign(f)
    assert engine.run_params(c, 2, run_values(c, 2)).firmware.noise_seed == 7


@pytest.mark.slow
def test_a_campaign_runs_on_an_existing_scheduler(tmp_path):
    """--scheduler ADDRESS: the runs go to a cluster the user started (here one worker in this process);
    without a terminal the progress comes as whole lines."""
    from distributed import LocalCluster

    f = tmp_path / "c.toml"
    f.write_text(SMALL.replace("runs = 4", "runs = 2"))
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
                      dashboard_address=None) as cluster:
        r = _cli("campaign", str(f), "--out", str(tmp_path / "out"), "--scheduler", cluster.scheduler_address,
                 cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.splitlines()
    assert "[flyinghand] campaign: 2/2 runs, 1 not reaching the goal or failed" in lines
    assert "\r" not in r.stderr and "2 now on 1 workers" in lines[-1]
    assert [row["run_id"] for row in engine.read_rows(tmp_path / "out")] == [0, 1]
    r = _cli("campaign", str(f), "--out", str(tmp_path / "out2"), "--scheduler", "tcp://no-such-host.invalid:8786",
             cwd=tmp_path)
    assert r.returncode == 3 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "--scheduler tcp://no-such-host.invalid:8786: cannot reach a Dask scheduler there" in r.stderr
    assert not (tmp_path / "out2").exists()        # checked before anything is created


@pytest.mark.slow
def test_a_run_that_kills_its_worker_twice_is_recorded_failed_with_the_reason(tmp_path):
    """A run whose time series outgrows its worker's memory (a 2,000 s mission on workers limited to 400 MB):
    Dask's nanny kills the worker, the task goes to a new one once (allowed-failures 1), dies again, and the
    run is recorded failed with KilledWorker as its reason; the other run is recorded done."""
    import dask
    from distributed import LocalCluster

    f = tmp_path / "c.toml"
    f.write_text('runs = 2\nseed = 1\nmission = "short"\nbatch = 1\n[[vary]]\nkey = "mission.duration"\n'
                 'dist = "grid"\nvalues = [3.0, 2000.0]\n')
    with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                          "distributed.worker.profile.enabled": False}), \
            LocalCluster(n_workers=1, threads_per_worker=1, processes=True, memory_limit="400MB",
                         dashboard_address=None, silence_logs=50) as cluster:
        r = _cli("campaign", str(f), "--out", str(tmp_path / "out"), "--scheduler", cluster.scheduler_address,
                 cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rows = {row["run_id"]: row for row in engine.read_rows(tmp_path / "out")}
    assert rows[0]["status"] == "ok" and rows[0]["goal_reached"] is not None
    assert rows[1]["status"] == "failed" and rows[1]["attempts"] == 2
    assert rows[1]["failure"].startswith("KilledWorker"), rows[1]["failure"]


def test_batches_cover_every_run_once_and_shrink_to_single_runs_at_the_end():
    """The runs in order, each once; no batch above the size; the last ones single runs, each at most a
    (2 workers)-th of what is left, so that the workers finish together."""
    todo = list(range(3, 323))
    b = engine.batches(todo, 8, 2)
    assert [i for x in b for i in x] == todo
    assert max(len(x) for x in b) == 8 and [len(x) for x in b[-4:]] == [1, 1, 1, 1]
    left = len(todo)
    for x in b:
        assert len(x) <= max(1, math.ceil(left / 4))
        left -= len(x)
    assert engine.batches([], 8, 2) == [] and engine.batches([5], 8, 2) == [[5]]


@pytest.mark.slow
def test_a_campaign_runs_block_by_block_on_a_client_it_leaves_open(tmp_path):
    """``run_campaign(client=..., run_ids=...)``: the runs named, those recorded skipped, on the caller's
    client (left open, its workers' frames kept) with the local cluster's quiet housekeeping; the rows are
    the serial loop's; a run beyond the campaign is refused before anything runs."""
    import dask

    from flyinghand_sym.params import load_params

    f = tmp_path / "c.toml"
    f.write_text(SMALL.replace("runs = 4", "runs = 3").replace("values = [3.0, 300.0]", "values = [3.0]"))
    c, base, out = load_campaign(f), load_params(), tmp_path / "out"
    client, cluster = engine.connect(None, 1)
    try:
        assert client.run(lambda: dask.config.get("distributed.admin.tick.interval")) == \
            {w: "500ms" for w in client.scheduler_info()["workers"]}
        s = engine.run_campaign(c, base, out, quiet=True, client=client, run_ids=[2, 0])
        assert s["done_now"] == 2 and [r["run_id"] for r in engine.read_rows(out)] == [0, 2]
        s = engine.run_campaign(c, base, out, quiet=True, client=client, run_ids=[0, 1])
        assert s["done_before"] == 2 and s["done_now"] == 1 and s["wall_s"] < 60   # the worker's frame kept
        assert client.status == "running"
        with pytest.raises(CampaignError, match=r"run 3: not a run of this campaign \(0 to 2\)"):
            engine.run_campaign(c, base, out, quiet=True, client=client, run_ids=[1, 3])
    finally:
        client.close()
        cluster.close()
    rows = engine.read_rows(out)
    step = engine.common_step(c, base)
    for row in rows:
        alone = engine.run_one(c, row["run_id"], base, step=step)
        assert all(alone[k] == row[k] for k in engine.OUTCOME), row["run_id"]
        assert row["goal_reached"]


TINY = """runs = 2
seed = 3
mission = "MISSION"
batch = 1
[[vary]]
key = "gains.manipulator.natural_frequency"
dist = "uniform"
low = 14.0
high = 16.0
"""


def _tiny(tmp_path, mission_dir=None, duration=0.3):
    """A two-run campaign whose mission file (beside it, or in ``mission_dir``) flies ``duration`` s."""
    d = mission_dir or tmp_path
    d.mkdir(exist_ok=True)
    (d / "m.toml").write_text(f"duration = {duration}\n")
    f = tmp_path / "c.toml"
    f.write_text(TINY.replace("MISSION", str(d / "m.toml") if mission_dir else "m.toml"))
    return f, d / "m.toml"


@pytest.mark.slow
def test_a_resume_whose_inputs_changed_is_refused_naming_the_file(tmp_path):
    """The issue's case: a campaign killed after its first run, its mission file then edited. The resume is
    refused in one line naming the mission file (exit 2) and the recorded run is kept; a replay is refused
    the same; --restart discards the campaign's runs (and only its files) and flies every run with the new
    mission, so no campaign mixes runs of two missions. An edited parameter file and the code are inputs too."""
    f, m = _tiny(tmp_path)
    pf = tmp_path / "p.toml"
    pf.write_text("[payload]\nobject_mass = 0.05\n")
    out = tmp_path / "out"
    c = load_campaign(f)
    base = load_params(str(pf))
    engine.run_campaign(c, base, out, workers=1, quiet=True, run_ids=[0], params_files=[str(pf)])
    first = engine.read_rows(out)
    assert [r["simulated_s"] for r in first] == [pytest.approx(0.3, abs=0.01)]
    rec = json.loads((out / "campaign.json").read_text())
    assert rec["inputs"]["mission"] == {"path": str(m.resolve()), "sha256": engine._sha256(m.read_bytes())}
    assert rec["inputs"]["params"] == [{"path": str(pf.resolve()), "sha256": engine._sha256(pf.read_bytes())}]
    assert rec["mission_text"] == "duration = 0.3\n"
    (out / "notes.txt").write_text("mine")                  # a user's file in the folder
    m.write_text("duration = 0.2\n")
    args = ("campaign", str(f), "--out", str(out), "--params", str(pf), "--workers", "1", "--quiet", "--force")
    r = _cli(*args, cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert f"the mission file {m.resolve()} changed since" in r.stderr and "--restart" in r.stderr
    assert engine.read_rows(out) == first
    r = _cli("campaign", "--replay", str(out), "0", cwd=tmp_path)
    assert r.returncode == 2 and f"the mission file {m.resolve()} changed since" in r.stderr, r.stderr
    r = _cli(*args, "--restart", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rows = engine.read_rows(out)
    assert [r["run_id"] for r in rows] == [0, 1]
    assert [r["simulated_s"] for r in rows] == [pytest.approx(0.2, abs=0.01)] * 2
    assert (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / "campaign.json").read_text())["mission_text"] == "duration = 0.2\n"
    pf.write_text("[payload]\nobject_mass = 0.05   # the same value, another file\n")
    r = _cli(*args, cwd=tmp_path)
    assert r.returncode == 2 and f"the parameter file {pf.resolve()} changed since" in r.stderr, r.stderr


def test_what_changed_is_named_input_by_input(tmp_path):
    """changed_input names the first input whose digest moved: the campaign file, the mission, a parameter
    file, the list of parameter files, the code; a file no longer there is not a change; a record of an
    earlier version (no digests) is named as such."""
    f, m = _tiny(tmp_path, mission_dir=tmp_path / "elsewhere")
    pf = tmp_path / "p.toml"
    pf.write_text("[payload]\nobject_mass = 0.05\n")
    c = load_campaign(f)
    rec = {"inputs": engine.campaign_inputs(c, [str(pf)])}
    assert rec["inputs"]["mission"]["path"] == str(m.resolve())        # outside the campaign's folder: absolute
    assert engine.changed_input(rec, engine.campaign_inputs(c, [str(pf)])) == ""
    assert "the mission file" in engine.changed_input(rec, engine.campaign_inputs(c, [str(pf)], "duration = 1\n"))
    assert "the parameter files are none" in engine.changed_input(rec, engine.campaign_inputs(c, []))
    pf.write_text("[payload]\nobject_mass = 0.06\n")
    now = engine.campaign_inputs(c, [str(pf)])
    assert f"the parameter file {pf.resolve()} changed" in engine.changed_input(rec, now)
    pf.unlink()
    assert engine.changed_input(rec, engine.campaign_inputs(c, [str(pf)], present_only=True)) == ""
    now = engine.campaign_inputs(c, [str(pf)])
    now["code"] = {**now["code"], "sha256": "0" * 64}
    assert engine.changed_input(rec, now).startswith("the code changed since")
    f.write_text(f.read_text() + "# edited\n")
    assert "the campaign file" in engine.changed_input(rec, engine.campaign_inputs(load_campaign(f), [],
                                                                                      present_only=True))
    assert "predates" in engine.changed_input({}, now)


def test_a_mission_that_does_not_parse_creates_nothing(tmp_path):
    """The campaign's mission is read and parsed before --out is created: exit 2, one line, no folder."""
    f, m = _tiny(tmp_path)
    m.write_text("duration = [\n")
    r = _cli("campaign", str(f), "--out", str(tmp_path / "out"), "--quiet", cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "not valid TOML" in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()
