"""The mission simulation: events against the paper, the grasp through the pull, tracking, passivity
along the nonlinear trajectory, the integrator's energy drift, divergence handling, bad missions."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from flyinghand_sym.sim import run
from flyinghand_sym.sim.mission import load_mission
from flyinghand_sym.sim.plots import passivity_excess


@pytest.fixture(scope="module")
def mission():
    return load_mission()


@pytest.fixture(scope="module")
def result(params, mission):
    return run.simulate(params, mission)


def _first(res, state):
    return next((e["time_s"] for e in res.events if e["after"] == state), None)


def test_events_come_near_the_papers_times(result):
    assert not result.diverged
    dock, detach = _first(result, "dock"), _first(result, "aerial_grasp")
    closed = next(e["time_s"] for e in result.events if e["reason"].startswith("grasp closed"))
    assert dock == pytest.approx(6.7, abs=0.5)       # paper: contact at 6.7 s
    assert detach == pytest.approx(11.0, abs=1.0)    # paper: detached at 11 s
    assert dock < closed < detach


def test_object_is_held_through_the_pull_and_carried(result, params, mission):
    assert not any(e["before"] == "aerial_grasp" for e in result.events)   # never dropped
    k = result.t > _first(result, "aerial_grasp") + 0.5
    c = result.out("c_o_e")[:, k]
    # the object stays in the hand while the UAV flies away with it: it creeps (the regularised Coulomb
    # law lets a loaded contact slide at a fraction of contact.slip_velocity) but by less than 2 cm
    assert np.max(np.linalg.norm(c - np.array(mission.grasp_point_e)[:, None], axis=0)) < 0.02
    p_o, p_b = result.x("p_o_i")[:, k], result.x("p_b_i")[:, k]
    assert np.ptp(p_b[0]) > 0.5 and np.ptp(p_o[0]) > 0.5                # carried, not left on the wall
    assert np.max(result.out("f_n")[:6, k].sum(axis=0)) > 1.0


def test_uav_tracking_error_converges_when_the_setpoint_is_held(result, mission):
    t_last = mission.waypoints[-1][0]
    err = np.linalg.norm(result.x("p_b_i") - result.hold("p_ref_i"), axis=0)
    k0, k1 = np.searchsorted(result.t, t_last), result.t.size - 1
    assert err[k1] < 0.2 * np.max(err[k0 - 500:k0])
    assert err[k1] < 0.02


@pytest.mark.parametrize("loop", ["uav", "man", "grip"])
def test_storage_never_rises_faster_than_the_supplied_power(result, loop):
    """V(t) - V(0) <= energy supplied at the port (contacts, base motion, setpoint moves) along the whole
    nonlinear, sampled trajectory, across the state switches; the sampled-data loop may exceed it only
    by 1 % of what its damping dissipated."""
    exc = passivity_excess(result, loop)
    dissipated = -np.min(exc)
    assert dissipated > 0
    assert np.max(exc) <= 0.01 * dissipated


def test_energy_drift_with_controllers_off_and_damping_removed(params, mission):
    """The docked hand pushed into the object on its clip (0.1 m/s towards the wall, a slight roll rate; 0.1 s, before the unpowered delta folds),
    without gravity, control, damping or friction: contacts, clip, tendon, springs and bodies trade
    energy; the RK4 step chosen for the contact stiffness keeps the total within 1e-4 of the kinetic
    energy it started with."""
    p = dataclasses.replace(
        params, environment=dataclasses.replace(params.environment, gravity=0.0),
        contact=dataclasses.replace(params.contact, damping=0.0, friction=0.0),
        gripper=dataclasses.replace(params.gripper, joint_damping=0.0),
        object=dataclasses.replace(params.object, holder_damping=0.0))
    g = run.grasp_state(p, mission)
    x0 = run.docked_state(p, mission, g)
    x0[run.STATE["v_b_i"]] = [0.1, 0.0, 0.0]
    x0[run.STATE["omega_b"]] = [0.2, 0.0, 0.0]
    res = run.simulate(p, mission, controllers=False, x0=x0, release=False, duration=0.1)
    assert not res.diverged
    from flyinghand_sym.sim.plant import build_plant
    E_fn = build_plant(p).energy.map(res.t.size)
    par = np.tile(np.array([1.0, 0, 0, 0])[:, None], (1, res.t.size))
    E = np.asarray(E_fn(res.log[run.LOG_X], par)).ravel()
    E_0 = float(build_plant(p).energy(x0, par[:, 0]))
    scale = 0.5 * p.quadrotor.mass * 0.1 ** 2

    assert np.ptp(res.out("f_n").sum(axis=0)) > 1.0        # it really hit: the contacts took load
    assert np.max(np.abs(E - E_0)) < 1e-4 * scale, (np.max(np.abs(E - E_0)), scale)



def test_divergence_stops_the_run_and_keeps_what_was_computed(params, mission, tmp_path):
    m = dataclasses.replace(mission, max_penetration=1e-5)
    res = run.simulate(params, m)
    assert "penetration" in res.diverged and "diverged at t =" in res.diverged
    t_stop = float(res.diverged.split("t = ")[1].split(" s")[0])
    assert 6.0 < t_stop < 7.5 and res.t[-1] == pytest.approx(t_stop)
    from flyinghand_sym.sim.output import write_outputs
    write_outputs(res, tmp_path)
    data = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1)
    assert data.shape[0] == res.t.size and data[-1, 0] == pytest.approx(t_stop)


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("text, key", [("duration = -1.0\n", "duration"),
                                       ("[start]\nyaw = 0.0\np_b_i = [0, 0]\n", "start.p_b_i"),
                                       ("[tracking]\nenable_at = 9.0\ndisable_at = 5.0\n", "tracking.disable_at"),
                                       ("speed = 3\n", "speed")])
def test_bad_mission_is_one_line_and_writes_nothing(tmp_path, text, key):
    f = tmp_path / "m.toml"
    f.write_text(text)
    out = tmp_path / "out"
    r = _cli("simulate", "--mission", str(f), "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in r.stderr
    assert not out.exists()


def test_cli_simulate_writes_series_events_and_plots(tmp_path):
    m = tmp_path / "short.toml"
    m.write_text("duration = 1.0\n")
    r = _cli("simulate", "--mission", str(m), "--out", str(tmp_path / "o"), "--quiet", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["simulated_s"] == pytest.approx(1.0) and s["rk4_steps_per_tick"] >= 1
    npz = np.load(tmp_path / "o" / "timeseries.npz")
    assert npz["t_s"].size == 500 and np.all(np.isfinite(npz["p_b_i_m_x"]))
    for png in ("fig3_uav_tracking.png", "fig4_manipulator_tracking.png", "storage.png", "contacts.png"):
        assert (tmp_path / "o" / png).read_bytes()[:4] == b"\x89PNG"
