"""The mission simulation: events against the paper, the grasp through the pull, tracking, passivity
along the nonlinear trajectory, the integrator's energy drift, divergence handling, bad missions."""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import damper_power

from flyinghand_sym.sim import integrators, run
from flyinghand_sym.sim.mission import load_mission
from flyinghand_sym.sim.plant import layout_of
from flyinghand_sym.sim.plots import passivity_excess


@pytest.fixture(scope="module")
def mission():
    return load_mission()


@pytest.fixture(scope="module")
def result(params, mission):
    return run.simulate(params, mission)


def _first(res, state):
    return next((e["time_s"] for e in res.events if e["after"] == state), None)


@pytest.mark.slow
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
    # the object stays in the hand while the UAV flies away with it: the contacts stick
    assert np.max(np.linalg.norm(c - c[:, :1], axis=0)) < 5e-4
    p_o, p_b = result.x("p_o_i")[:, k], result.x("p_b_i")[:, k]
    assert np.ptp(p_b[0]) > 0.5 and np.ptp(p_o[0]) > 0.5                # carried, not left on the wall
    assert np.max(result.out("f_n")[:6, k].sum(axis=0)) > 1.0


def test_the_detach_event_names_the_measured_pull(result, params):
    """The number in the detach event is the logged pull at the tick the clip let go (>= the release force)."""
    import re

    ev = next(e for e in result.events if e["after"] == "aerial_grasp")
    said = float(re.search(r"pull of ([0-9.]+) N", ev["reason"]).group(1))
    k = int(np.argmax(result.hold("attached")[0] < 0.5))
    measured = result.out("pull")[0][k]
    assert measured >= params.object.release_force
    assert said == pytest.approx(measured, rel=1e-3)
    assert np.max(result.out("pull")[0]) == pytest.approx(measured, rel=1e-9)


def test_uav_tracking_error_converges_when_the_setpoint_is_held(result, mission):
    t_last = mission.waypoints[-1][0]
    err = np.linalg.norm(result.x("p_b_i") - result.hold("p_ref_i"), axis=0)
    k0, k1 = np.searchsorted(result.t, t_last), result.t.size - 1
    assert err[k1] < 0.2 * np.max(err[k0 - 500:k0])
    assert err[k1] < 0.02


@pytest.mark.parametrize("loop", ["uav", "man", "grip", "fric"])
def test_storage_never_rises_faster_than_the_supplied_power(result, loop):
    """V(t) - V(0) <= energy supplied at the port (contacts, base motion, setpoint moves) along the whole
    nonlinear, sampled trajectory, across the state switches; the sampled-data loop may exceed it only
    by 1 % of what its damping dissipated."""
    exc = passivity_excess(result, loop)
    dissipated = -np.min(exc)
    assert dissipated > 0
    assert np.max(exc) <= 0.01 * dissipated


def test_the_friction_dissipates_at_every_tick_of_the_mission(result):
    """The contacts' friction along the whole mission: the bristles' energy sigma_0 |z|^2 / 2 gained
    beyond the work the friction took from the bodies falls: it rises from one tick to the next only by
    the integration's error where contacts open within a step (the dock's bounces: at most 1.3e-4 of the
    total a tick, at 7.0 s, and 7.1e-4 in all, measured with the tuned gains; 1.4e-5 and 3.9e-5 with the
    earlier, stiffer ones), so the friction only dissipates (1.5 mJ)."""
    exc = passivity_excess(result, "fric")
    total = -exc[-1]
    rise = np.diff(exc)
    assert total > 1e-4
    assert np.max(rise) <= 3e-4 * total and np.sum(rise[rise > 0]) <= 1e-3 * total, np.max(rise)


@pytest.mark.slow
def test_energy_drift_with_controllers_off_and_damping_removed(params, mission):
    """The docked hand pushed into the object on its clip (0.1 m/s towards the wall, a slight roll rate;
    0.1 s, before the unpowered delta folds), without gravity, control, damping or friction: contacts, clip,
    tendon, springs and bodies trade energy; the integrator chosen (RK4 here: undamped modes leave
    nothing to hide a second-order error) at the step chosen for the contact stiffness keeps the total
    within 1e-4 of the kinetic energy it started with."""
    p = dataclasses.replace(
        params, environment=dataclasses.replace(params.environment, gravity=0.0),
        contact=dataclasses.replace(params.contact, damping=0.0, friction=0.0),
        gripper=dataclasses.replace(params.gripper, joint_damping=0.0),
        object=dataclasses.replace(params.object, holder_damping=0.0))
    g = run.grasp_state(p, mission)
    x0 = integrators.docked_state(p, mission, g)
    x0[run.STATE["v_b_i"]] = [0.1, 0.0, 0.0]
    x0[run.STATE["omega_b"]] = [0.2, 0.0, 0.0]
    res = run.simulate(p, mission, controllers=False, x0=x0, release=False, duration=0.1)
    assert not res.diverged and res.timing.method == "rk4"
    from flyinghand_sym.sim.plant import build_plant, tick_par
    E_fn = build_plant(p).energy.map(res.t.size)
    par = np.tile(tick_par(p)[:, None], (1, res.t.size))
    E = np.asarray(E_fn(res.log[res.layouts[1].x], par)).ravel()
    E_0 = float(build_plant(p).energy(x0, par[:, 0]))
    scale = 0.5 * p.quadrotor.mass * 0.1 ** 2

    assert np.ptp(res.out("f_n").sum(axis=0)) > 1.0        # it really hit: the contacts took load
    assert np.max(np.abs(E - E_0)) < 1e-4 * scale, (np.max(np.abs(E - E_0)), scale)



def test_ros2_amplification_is_the_closed_form_on_fast_and_slow_modes(params):
    """On x' = diag(lambda) x one ros2 step is R(z) = (1 + (1 - 2 gamma) z) / (1 - gamma z)^2 on the fast
    states (L-stable: R -> 0 as z -> -inf) and Heun's 1 + z + z^2 / 2 on the others (W = I there)."""
    rng = np.random.default_rng(3)
    n = layout_of(params).n_state
    lam = -rng.uniform(1.0, 6e4, n)
    F = integrators.fast_index(n)
    R = integrators.ros2_amplification(np.diag(lam), 3e-4)
    z = 3e-4 * lam
    g = integrators.GAMMA
    want = 1 + z + z ** 2 / 2
    want[F] = (1 + (1 - 2 * g) * z[F]) / (1 - g * z[F]) ** 2
    assert np.allclose(np.diag(R), want, rtol=1e-12, atol=1e-15)
    assert np.allclose(R - np.diag(np.diag(R)), 0.0)
    assert np.all(np.abs(want[F]) < 1) and abs((1 + (1 - 2 * g) * -1e9) / (1 + g * 1e9) ** 2) < 1e-8


def test_step_choice_takes_the_stiff_friction_implicitly_and_undamped_modes_with_rk4(params, mission):
    """The default grasp: ros2 at the fewest steps that resolve the linearised plant (one fewer does
    not), far fewer plant evaluations than RK4 at the step the grasp's 15,000 rad/s need (the bristles'
    damping on the phalanges); the undamped, frictionless grasp of the energy check: RK4."""
    method, n, h, fastest = run.choose_step(params, mission, 0.002)
    assert method == "ros2" and fastest > 1e4
    A = integrators.linearised_grasp(params, mission)
    lam = np.linalg.eigvals(A)
    assert integrators.ros2_resolves(A, 0.002 / n, lam) and not integrators.ros2_resolves(A, 0.002 / (n - 1), lam)
    n_rk4 = integrators.rk4_steps(params, mission, 0.002)
    assert 2 * n + integrators.ROS2_TICK_COST < 4 * n_rk4 / 4
    p = dataclasses.replace(params, contact=dataclasses.replace(params.contact, damping=0.0, friction=0.0),
                            gripper=dataclasses.replace(params.gripper, joint_damping=0.0),
                            object=dataclasses.replace(params.object, holder_damping=0.0))
    assert run.choose_step(p, mission, 0.002)[0] == "rk4"


def test_ros2_converges_to_the_fine_rk4_solution(params, mission):
    """The docked, closed grasp on its clip, the tendon at its closing tension, hover thrust, the UAV
    nudged (5 cm/s, 0.3 rad/s): the seven loaded contacts stick and slip. 10 ms of ros2 at 12, 24 and 48
    steps per tick against RK4 at twice the step the plant needs (8 times gives the same errors to 1e-9
    rad): the error falls 2.5 to 2.9 times per halving (measured; order 1.3 to 1.5, not 2: the
    friction's flow switches on at z . v_t = 0, where the law is continuous but not smooth); at the
    default step the object is within 0.1 mm."""
    from flyinghand_sym.sim.plant import build_plant

    plant = build_plant(params)
    x0 = integrators.docked_state(params, mission, run.grasp_state(params, mission))
    x0[run.STATE["v_b_i"]] = [0.05, 0.02, 0.0]
    x0[run.STATE["omega_b"]] = [0.3, 0.0, 0.2]
    u, par = integrators.grasp_hover_inputs(params)

    def run_for(method, n, ticks=5):
        f = integrators.integrator(plant, method, n, 0.002 / n)
        x = x0.copy()
        for _ in range(ticks):
            x = np.asarray(f(x, u, par)).ravel()
        return x
    ref = run_for("rk4", 2 * integrators.rk4_steps(params, mission, 0.002))
    th, q = run.STATE["theta"], layout_of(params).state["q"]
    angles = np.r_[np.arange(th.start, th.stop), np.arange(q.start, q.stop)]
    p_o = run.STATE["p_o_i"]
    err = {n: np.max(np.abs(run_for("ros2", n)[angles] - ref[angles])) for n in (12, 24, 48)}
    n_default = run.choose_step(params, mission, 0.002)[1]
    x_def = run_for("ros2", n_default)
    print("ros2 angle errors (rad) per steps per tick:", err)
    assert np.max(np.abs(ref[p_o] - x0[p_o])) > 1e-4                       # the object moved
    assert np.max(np.abs(x_def[p_o] - ref[p_o])) < 1e-4
    assert np.max(np.abs(x_def[angles] - ref[angles])) < 5e-3
    assert err[12] / err[24] > 2.3 and err[24] / err[48] > 2.3, err


@pytest.mark.slow
def test_divergence_stops_the_run_and_keeps_what_was_computed(params, mission, tmp_path):
    m = dataclasses.replace(mission, max_penetration=1e-5)
    res = run.simulate(params, m)
    assert "penetration" in res.diverged and "diverged at t =" in res.diverged
    t_stop = float(res.diverged.split("t = ")[1].split(" s")[0])
    assert 6.0 < t_stop < 7.5 and res.t[-1] == pytest.approx(t_stop)
    from flyinghand_sym.sim.output import write_outputs
    write_outputs(res, tmp_path)
    data = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1, usecols=(0, 2))
    assert data.shape[0] == res.t.size and data[-1, 0] == pytest.approx(t_stop)


@pytest.mark.slow
def test_a_divergence_under_unstable_sampled_gains_names_the_loop(params, mission):
    """The UAV position loop at w = 300 rad/s and 100 Hz (spectral radius 3.2): the run stops early, and
    the message says which sampled loop the gains make unstable; the default gains' divergence above
    (a penetration limit) names none."""
    from flyinghand_sym.params import params_from_dict

    d = params.to_dict()
    d["gains"]["uav"]["natural_frequency"] = 300.0
    res = run.simulate(params_from_dict(d), dataclasses.replace(mission, duration=2.0))
    assert "diverged at t =" in res.diverged and res.t[-1] < 1.0
    assert "these gains make the sampled UAV position loop (gains.uav.natural_frequency = 300 rad/s at 100 Hz: " \
           "spectral radius 3.2) unstable" in res.diverged
    res = run.simulate(params, dataclasses.replace(mission, max_penetration=1e-5))
    assert res.diverged and "sampled" not in res.diverged


@pytest.mark.slow
def test_a_joint_beyond_its_stop_stops_the_run_and_names_the_joint(params, mission):
    """A UAV of 0.12 kg under the 0.25 kg delta: the base is thrown about, a joint leaves its range and the
    run stops at the first tick it does, naming the joint, its angle and the stop, before the state turns
    non-finite (within the same frame it may). (The delta is
    mounted with its home over the c.g., so that the pre-flight's hover trim holds: 0.12 m ahead, the
    stack's moment would need a negative rear thrust and the mission would be refused before it runs.)"""
    from flyinghand_sym.params import params_from_dict

    d = params.to_dict()
    d["quadrotor"]["mass"] = 0.12     # at 0.1 kg (its gains on the carried 0.45 kg) the state turns non-finite
    d["mount"]["p_m_b"] = [-0.12, 0.0, 0.04]     # within the tick the joint leaves its range
    import re

    res = run.simulate(params_from_dict(d), dataclasses.replace(mission, duration=2.0))
    m = re.search(r"diverged at t = ([0-9.]+) s .*: joint angle theta_([123]) = (-?[0-9.]+) rad beyond "
                  r"manipulator\.theta_(min|max) = (-?[0-9.]+) rad by more than 0\.1 rad", res.diverged)
    assert m, res.diverged
    t_at, j, said, side = float(m[1]), int(m[2]) - 1, float(m[3]), m[4]
    k = int(np.argmin(np.abs(res.t - t_at)))
    th = res.log[res.layouts[1].x][run.STATE["theta"]]
    stop = getattr(params.manipulator, "theta_" + side)
    assert th[j, k] == pytest.approx(said, abs=1e-3)
    assert (said < stop - 0.1) if side == "min" else (said > stop + 0.1)
    assert np.all(np.isfinite(th[:, :k + 1]))               # named before anything turned non-finite
    assert np.all((th[:, :k] >= params.manipulator.theta_min - 0.1) & (th[:, :k] <= params.manipulator.theta_max + 0.1))


@pytest.mark.slow
@pytest.mark.parametrize("loop_rate", [None, 500.0])
def test_a_large_position_error_is_flown_at_the_tilt_limit(params, tmp_path, loop_rate):
    """The UAV released 3 m from its setpoint, on the wall's side (a mission may not step its setpoint: the
    pre-flight refuses two waypoints at one time, so the error is in the initial state): the commanded
    thrust axis stays within quadrotor.max_tilt (reached, 45 deg), the attitude follows it to within a
    degree and the UAV arrives with little overshoot. (Without the limit the law asked for a near-horizontal
    thrust and the UAV turned over.) With the firmware at 500 Hz too: when its law read the base motion from
    each tick's plant, not the ground station's 100 Hz frames, the UAV turned over 1.7 s after a 3 m step."""
    from flyinghand_sym.sim.integrators import initial_state

    if loop_rate is not None:
        from flyinghand_sym.params import params_from_dict

        d = params.to_dict()
        d["firmware"]["loop_rate"] = loop_rate
        params = params_from_dict(d)
    f = tmp_path / "away.toml"
    f.write_text("duration = 7.0\n[start]\np_b_i = [-4.5, 0.0, -1.04]\n[[waypoint]]\nt = 1.0\n"
                 "p = [-4.5, 0.0, -1.04]\n[[waypoint]]\nt = 7.0\np = [-4.5, 0.0, -1.04]\n")
    m = load_mission(f)
    x0 = initial_state(params, m)
    x0[run.STATE["p_b_i"]] = [-1.5, 0.0, -1.04]
    res = run.simulate(params, m, x0=x0)
    assert not res.diverged
    x = res.log[res.layouts[1].x]
    R_des = res.log[res.layouts[1].hold][run.HOLD["R_des"]]
    q = x[run.STATE["q_b_i"]] / np.linalg.norm(x[run.STATE["q_b_i"]], axis=0)
    tilt_cmd = np.arccos(np.clip(R_des[8], -1, 1))             # R_des column-major: b_3 . e_z at index 8
    tilt = np.arccos(np.clip(1 - 2 * (q[1] ** 2 + q[2] ** 2), -1, 1))
    assert tilt_cmd.max() == pytest.approx(params.quadrotor.max_tilt, abs=1e-9)
    assert tilt.max() < params.quadrotor.max_tilt + np.radians(1.0)
    p_b = x[run.STATE["p_b_i"]]
    assert np.abs(p_b[:, -1] - [-4.5, 0.0, -1.04]).max() < 0.01 and p_b[0].min() > -4.6 and p_b[0].max() < -1.49


def test_a_setpoint_step_is_refused_and_the_time_it_names_is_flyable(params, tmp_path):
    """Two waypoints at the same time 1 m apart (a step no controller follows: the mission diverged at
    1.66 s) are refused before the run naming both; the segment time the line names is flyable and 10 %
    less is not (the number is the boundary the rotors set, to its 5 % search step)."""
    from flyinghand_sym.sim.mission import MissionError, check_feasible, load_mission

    def at(t1):
        f = tmp_path / "m.toml"
        f.write_text(f"[[waypoint]]\nt = 1.0\np = [-1.5, 0, -1.04]\n[[waypoint]]\nt = {t1!r}\n"
                     "p = [-0.5, 0, -1.04]\n")
        return load_mission(f)

    with pytest.raises(MissionError, match=r"waypoint\[1\]\.p: at t = 1 s, the same time as waypoint\[0\]\.p") as e:
        check_feasible(at(1.0), params)
    T = float(re.search(r"needs about ([\d.]+) s", str(e.value)).group(1))
    check_feasible(at(1.0 + T * 1.02), params)      # 2 %: the line rounds to two digits
    with pytest.raises(MissionError, match="the minimum-jerk segment"):
        check_feasible(at(1.0 + 0.9 * T), params)


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.slow
@pytest.mark.parametrize("text, key", [("duration = -1.0\n", "duration"),
                                       ("[start]\nyaw = 0.0\np_b_i = [0, 0]\n", "start.p_b_i"),
                                       ("[tracking]\nenable_at = 9.0\ndisable_at = 5.0\n", "tracking.disable_at"),
                                       ("speed = 3\n", "speed"),
                                       ("[start]\nyaw = 1e300\n", "start.yaw = 1e+300: must be in [-pi, pi]"),
                                       ("[gripper]\nclose_dely = 0.5\n",
                                        "'gripper.close_dely' is unknown (did you mean 'gripper.close_delay'?)"),
                                       ("[[waypoint]]\nt = 1.0\np = [-1.5, 0, -1.04]\nspeed = 2.0\n",
                                        "'waypoint[0].speed' is unknown; known: p, t"),
                                       ("duration = 1e9\n", "mission duration = 1e+09: its time series would take"),
                                       ("[start]\np_b_i = [-1.5, 0, -5.0]\n", "needs about 1.8 s"),
                                       ("[tracking]\nstroke = [0.2, 0.0, 0.0]\n", "tracking.stroke = [0.2, 0, 0]"),
                                       ("[start]\np_b_i = [0.0, 0, -1.04]\n", "closer than the rotors reach (0.21 m"),
                                       ("[[waypoint]]\nt = 2.0\np = [-1.5, 0, -1.0]\n[[waypoint]]\nt = 2.5\n"
                                        "p = [-3.5, 0, -1.0]\n", "waypoint[1].p: the minimum-jerk segment"),
                                       ("[[waypoint]]\nt = 1.0\np = [-1.5, 0, -1.04]\n[[waypoint]]\nt = 1.0\n"
                                        "p = [-0.5, 0, -1.04]\n", "waypoint[1].p: at t = 1 s, the same time as "
                                        "waypoint[0].p, 1 m from it")])
def test_bad_mission_is_one_line_and_writes_nothing(tmp_path, text, key):
    f = tmp_path / "m.toml"
    f.write_text(text)
    out = tmp_path / "out"
    r = _cli("simulate", "--mission", str(f), "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in r.stderr
    assert not out.exists()


@pytest.mark.parametrize("args, needle", [(("simulate", "--out", "taken"), "--out taken: exists and is not a folder"),
                                          (("simulate", "--out", "taken/sub"), "--out taken/sub: taken is a file"),
                                          (("verify", "--json", "folder"), "--json folder: exists and is a folder"),
                                          (("report", "--out", "taken"), "--out taken: exists and is not a folder")])
def test_an_output_that_cannot_be_written_is_one_line_before_any_work(tmp_path, args, needle):
    (tmp_path / "taken").write_text("keep me\n")
    (tmp_path / "folder").mkdir()
    r = _cli(*args, cwd=tmp_path)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith(f"flyinghand: error: {needle}"), r.stderr
    assert (tmp_path / "taken").read_text() == "keep me\n" and not any((tmp_path / "folder").iterdir())


def test_outputs_that_can_be_written_pass_the_check(tmp_path):
    """An existing file where a file goes is overwritten, an existing folder where a folder goes is
    written into, and missing folders on the way are made: none of them is refused."""
    from flyinghand_sym.cli import _check_output

    (tmp_path / "old.json").write_text("{}")
    (tmp_path / "dir").mkdir()
    _check_output(tmp_path / "old.json", "file", "--json")
    _check_output(tmp_path / "dir", "folder", "--out")
    _check_output(tmp_path / "new" / "deeper" / "v.json", "file", "--json")
    _check_output(tmp_path / "new" / "deeper", "folder", "--out")


@pytest.mark.slow
def test_cli_simulate_writes_series_events_and_plots(tmp_path):
    m = tmp_path / "short.toml"
    m.write_text("duration = 1.0\n")
    r = _cli("simulate", "--mission", str(m), "--out", str(tmp_path / "o"), "--quiet", cwd=tmp_path)
    # one second does not reach the wall: every result is written, the last line names the missed goal
    assert r.returncode == 5, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("flyinghand: error: mission goal not reached: not docked, not grasped, not detached")
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["goal"]["reached"] is False and s["goal"]["docked"] == {"reached": False, "time_s": None}
    assert s["simulated_s"] == pytest.approx(1.0) and s["steps_per_tick"] >= 1
    npz = np.load(tmp_path / "o" / "timeseries.npz")
    assert npz["t_s"].size == 500 and np.all(np.isfinite(npz["p_b_i_m_x"]))
    for png in ("fig3_uav_tracking.png", "fig4_manipulator_tracking.png", "storage.png", "contacts.png"):
        assert (tmp_path / "o" / png).read_bytes()[:4] == b"\x89PNG"


def test_the_summary_says_whether_the_goal_was_reached(result, params):
    """summary.json's goal: docked, grasped, detached, held to the end, each at the time of its event, in
    that order; the slip of the object in the hand from the grasp's closing (its displacement in F_e);
    event times on the tick."""
    from flyinghand_sym.sim.output import goal_line, summary

    s = json.loads(json.dumps(summary(result), default=float))
    g = s["goal"]
    assert g["reached"] and goal_line(result) == ""
    times = [g[k]["time_s"] for k in ("docked", "grasped", "detached", "held_to_end")]
    assert times == sorted(times) and times[0] == _first(result, "dock") and times[2] == _first(result, "aerial_grasp")
    assert times[3] == pytest.approx(result.t[-1])
    assert not s["object_dropped"]["dropped"] and s["object_dropped"]["time_s"] is None
    k0 = int(np.argmax(result.t >= g["grasped"]["time_s"] - 1e-9))
    c = result.out("c_o_e")
    assert s["slip_in_hand"]["end_mm"] == pytest.approx(1e3 * np.linalg.norm(c[:, -1] - c[:, k0]), rel=1e-9)
    assert s["slip_in_hand"]["max_mm"] >= s["slip_in_hand"]["end_mm"]
    assert 0 <= s["grasp_at_end"]["contacts_loaded"] <= 7
    tick = result.timing.tick
    for e in result.events:
        assert abs(e["time_s"] / tick - round(e["time_s"] / tick)) < 1e-6, e


@pytest.mark.slow
def test_the_grasp_holds_the_object_for_70_s(params, mission):
    """The default mission flown for 70 s (the object held in the air from 11.4 s on): from the grasp's
    closing to the end the object slips less than 0.5 mm in the hand (measured 0.106 mm, 0.089 mm at the
    end: the contacts stick), it is not dropped, the seven contacts stay loaded at every tick, and the
    dock and the detach come within 0.3 s of 6.86 s and 11.44 s."""
    from flyinghand_sym.sim.output import outcome

    res = run.simulate(params, dataclasses.replace(mission, duration=70.0))
    o = outcome(res)
    assert o["goal"]["reached"] and not o["object_dropped"]["dropped"]
    assert o["slip_in_hand"]["max_mm"] < 0.5 and o["grasp_at_end"] == {"closed": True, "contacts_loaded": 7}
    k = res.t >= o["slip_in_hand"]["from_s"]
    assert np.all(res.out("f_n")[:, k] > 0)
    assert o["goal"]["docked"]["time_s"] == pytest.approx(6.86, abs=0.3)
    assert o["goal"]["detached"]["time_s"] == pytest.approx(11.44, abs=0.3)


def slippery(params):
    """A slippery (mu = 0.03), heavier (100 g) object: pulled off the wall, it slides out of the hand."""
    return dataclasses.replace(params, contact=dataclasses.replace(params.contact, friction=0.03),
                               payload=dataclasses.replace(params.payload, object_mass=0.10))


@pytest.fixture(scope="module")
def dropped(params, mission):
    return run.simulate(slippery(params), mission)


@pytest.mark.slow
def test_a_dropped_object_is_a_missed_goal_with_its_time(dropped):
    """The slippery object is dropped just after it is pulled off (measured: detached 11.332 s, dropped
    11.610 s). The supervisor sees it dropped, the summary says when, and the goal is missed at 'held to
    end' with the drop named."""
    from flyinghand_sym.sim.output import goal_line, outcome

    res = dropped
    o = outcome(res)
    drop = next(e for e in res.events if e["before"] == "aerial_grasp" and e["after"] == "free_flight")
    assert o["object_dropped"] == {"dropped": True, "time_s": drop["time_s"]}
    g = o["goal"]
    assert not g["reached"] and not g["held_to_end"]["reached"] and g["detached"]["reached"]
    line = goal_line(res)
    assert line.startswith("mission goal not reached: not held to end") and f"dropped at {drop['time_s']:.3f} s" in line


def test_a_dropped_object_lands_on_the_floor_and_rests_there(dropped, params):
    """The dropped object falls about 1 m onto the floor (environment.floor_height, the contact law of
    the hand's contacts) and rests there: at the end its floor contact carries its weight (1 %) at the
    static penetration (m g / k)^(1 / n), and it neither sinks nor bounces."""
    p = dataclasses.replace(params, payload=dataclasses.replace(params.payload, object_mass=0.10))
    c = p.contact
    W = p.payload.object_mass * p.environment.gravity
    f, pen = dropped.out("f_floor")[0], dropped.out("floor_pen")[0]
    k = dropped.t > dropped.t[-1] - 0.5
    assert np.max(f) > 2 * W                              # it landed, with an impact
    assert f[-1] == pytest.approx(W, rel=0.01)
    assert pen[-1] == pytest.approx((W / c.stiffness) ** (1 / c.exponent), rel=0.01)
    assert np.max(np.abs(dropped.x("v_o_i")[2, k])) < 1e-3
    # the object slides out of the hand and lands sliding: frames where a contact closed
    # while it slid, beyond the step chosen at the closed grasp, were run again with finer steps (without,
    # the state turned non-finite; measured: the frame at 11.84 s, at mu = 0.03 and 100 g here: with 150 g
    # or at mu = 0.05 the same flight needs none)
    refined = dropped.extra["refined_frames"]
    assert refined and all(n > dropped.timing.substeps for _, n in refined)
    assert dropped.x("p_o_i")[2, -1] == pytest.approx(-p.environment.floor_height - p.object.radius, abs=1e-3)


def test_the_uav_lands_on_its_four_feet(params, mission):
    """A waypoint at the floor: the UAV comes down and stands on its landing feet, all four loaded, at
    rest; vertical momentum balance: the feet's normal forces and the rotors' thrust carry the weight of
    the UAV and its stack (0.5 %)."""
    from flyinghand_sym.control.uav import stack_mass

    m = dataclasses.replace(mission, start_p=(-1.5, 0.0, -0.5), waypoints=((1.0, (-1.5, 0.0, -0.5)),
                                                                           (4.0, (-1.5, 0.0, 0.0))), duration=6.0)
    res = run.simulate(params, m)
    assert not res.diverged
    feet = res.out("f_floor")[1:, -1]
    W = (params.quadrotor.mass + stack_mass(params, 0)) * params.environment.gravity
    assert np.all(feet > 0.1)
    assert np.sum(feet) + np.sum(res.hold("f")[:, -1]) == pytest.approx(W, rel=5e-3)
    assert np.linalg.norm(res.x("v_b_i")[:, -1]) < 1e-3
    assert np.all(res.out("floor_pen")[1:, -1] < 1e-3)


def test_the_manipulator_setpoint_never_steps_at_the_tracking_windows_edges(result, mission):
    """The tracking's share of the setpoint blends by minimum jerk over tracking.blend at enable_at and
    disable_at: the logged setpoint moves at most 2 mm a tick (it stepped 60 mm at 6 s before the
    blend), and the weight is 0 before the window, 1 inside it once blended, 0 after."""
    p_ref = result.hold("p_ref_m")
    assert np.max(np.linalg.norm(np.diff(p_ref, axis=1), axis=0)) < 2e-3
    T, on, off = mission.track_blend, mission.track_on, mission.track_off
    assert T > 0
    w = [mission.tracking_weight(t) for t in (on - 1e-9, on + T / 2, on + T, off - 1e-9, off + T / 2, off + T)]
    assert w == pytest.approx([0.0, 0.5, 1.0, 1.0, 0.5, 0.0], abs=1e-9)
    ts = np.linspace(on - 0.1, on + T + 0.1, 2001)
    ws = np.array([mission.tracking_weight(t) for t in ts])
    slope = np.diff(ws) / np.diff(ts)
    assert np.all(np.diff(ws) >= -1e-15) and np.max(slope) == pytest.approx(1.875 / T, rel=1e-3)


def test_the_tracking_blends_out_from_where_it_was_when_the_object_comes_off(mission):
    """Detached inside the blend-out (or the window), the tracking's share falls from its value then to
    0 over tracking.blend by minimum jerk: continuous at the detach, 0 a blend later, never above the
    window's own share."""
    T, off = mission.track_blend, mission.track_off
    for t_d in (off - 1.0, off + 0.3 * T):
        w_d = mission.tracking_weight(t_d)
        assert mission.tracking_weight(t_d, t_d) == pytest.approx(w_d)
        assert mission.tracking_weight(t_d + 1e-6, t_d) == pytest.approx(w_d, abs=1e-5)
        assert mission.tracking_weight(t_d + T / 2, t_d) == pytest.approx(min(mission.tracking_weight(t_d + T / 2),
                                                                              w_d / 2))
        assert mission.tracking_weight(t_d + T, t_d) == 0.0
        ts = np.linspace(t_d, t_d + T, 501)
        assert np.all(np.diff([mission.tracking_weight(t, t_d) for t in ts]) <= 1e-15)


def test_stiff_gains_detach_without_a_setpoint_step(params, mission):
    """Manipulator 40 rad/s, UAV 2 rad/s: the manipulator's own retraction to home pulls the object off
    inside the tracking's blend-out (measured 10.172 s); the setpoint stays continuous through the detach
    (at most 1.19 mm a tick measured; it stepped 42.6 mm when the share was cut to 0 at the detach)."""
    g = params.gains
    p = dataclasses.replace(params, gains=dataclasses.replace(
        g, manipulator=dataclasses.replace(g.manipulator, natural_frequency=40.0),
        uav=dataclasses.replace(g.uav, natural_frequency=2.0)))
    res = run.simulate(p, mission)
    detach = _first(res, "aerial_grasp")
    assert mission.track_off < detach < mission.track_off + mission.track_blend
    assert np.max(np.linalg.norm(np.diff(res.hold("p_ref_m"), axis=1), axis=0)) < 2e-3


def test_one_dock_for_the_impact_bounces(result):
    """The dock's impact bounces (the hand leaves the object for 26 to 68 ms three times) are one
    transition into the dock and a count of bounces in the summary."""
    from flyinghand_sym.sim.output import summary

    docks = [e for e in result.events if e["after"] == "dock"]
    assert len(docks) == 1 and not any(e["before"] == "dock" and e["after"] == "free_flight" for e in result.events)
    assert summary(result)["contact_bounces"] >= 1


@pytest.mark.parametrize("loop", ["man", "uav"])
def test_the_loops_power_balance_along_the_mission(result, params, loop):
    """Paper (13)'s power balance dV/dt = p' . d - (the law's dissipation) along the whole nonlinear, sampled
    mission: the storage gained beyond the port's work is minus what the law's damping took out, integrated
    from the logged velocities, to 5 % of it. The UAV's law: D |p'|^2 (measured 2.8 %). The manipulator's
    as the firmware runs it (its readings a sample late, its rates filtered): its damper on its own rate
    estimate and its spring's lag behind the true position, p' . (D p'_law + K (p_law - p)); D |p'|^2 alone
    misses by 16 % (the mutation: the damper on the true rate)."""
    from flyinghand_sym.sim.plots import passivity_excess

    dissipated = np.cumsum(damper_power(result, params, loop)) * result.timing.tick
    exc = passivity_excess(result, loop)
    assert dissipated[-1] > 0
    assert np.max(np.abs(exc + dissipated)) < 0.05 * dissipated[-1]


def test_one_frame_serves_every_gain_set(params, mission):
    """The gains are run-time inputs of the compiled frame (its ``const``): built for other gains, bypassing
    the shared key (``frame.frame_params``), the frame's generated C is the same library; flown, the
    other gains take effect."""
    from flyinghand_sym.params import params_from_dict
    from flyinghand_sym.sim.frame import build_frame, frame_params

    d = params.to_dict()
    for loop, w in (("manipulator", 31.0), ("gripper", 41.0), ("uav", 2.5), ("attitude", 22.0)):
        d["gains"][loop]["natural_frequency"] = w
        d["gains"][loop]["damping_ratio"] = 0.6
    other = params_from_dict(d, source="other gains")
    assert frame_params(other) == frame_params(params)
    every = (("attitude", 1), ("firmware", 2), ("uav", 5))
    a = build_frame.__wrapped__(params, 10, every, 6, 0.002 / 6, "ros2")
    b = build_frame.__wrapped__(other, 10, every, 6, 0.002 / 6, "ros2")
    assert a._lib._name == b._lib._name
    short = dataclasses.replace(mission, duration=1.0)
    ra, rb = run.simulate(params, short), run.simulate(other, short)
    assert np.abs(ra.x("p_b_i") - rb.x("p_b_i")).max() > 1e-4      # the UAV loop's other gains flew it


def test_events_json_gives_each_event_its_kind_at_its_tick(result):
    """events.json: in time order, every time a whole number of ticks, the hybrid-state changes as transitions
    with their states, the rest (tracking, the grasp closed, the detach) as events."""
    from flyinghand_sym.sim.output import events_record

    rec = events_record(result)
    tick = result.timing.tick
    assert [r["time_s"] for r in rec] == sorted(r["time_s"] for r in rec)
    for r in rec:
        assert abs(r["time_s"] / tick - round(r["time_s"] / tick)) < 1e-6
        assert r["kind"] == ("transition" if r["before"] else "event")
    kinds = {r["kind"] for r in rec}
    assert kinds == {"transition", "event"}
    assert any(r["after"] == "dock" for r in rec) and any("tracking enabled" in r["reason"] for r in rec)


def test_the_tracking_plots_say_ned_and_which_panel_is_only_noise(result):
    """Fig. 3's z label says NED (down); its y panel, where the UAV moves some 1e-5 m against metres in x and
    z, is marked as small beside the others (drawn to its own scale); x and z are not."""
    from flyinghand_sym.sim.plots import axis_label, small_beside_others

    assert axis_label(2, "F_i", "m") == "z in F_i (m, NED: down)" and axis_label(2, "F_m", "mm") == "z in F_m (mm)"
    p = result.x("p_b_i")
    assert [small_beside_others(p[i], p) for i in range(3)] == [False, True, False]


def test_the_manipulators_storage_falls_by_what_its_damping_dissipates(result, params):
    """The power balance both ways: V(t) - V(0) - supplied work = -(dissipated by D p'^2) to within 20 % of the
    dissipation over the mission (measured 16 %: the sampled law's delay, its filtered rates and its
    linearised kinematics are not the continuous loop); the one-sided test above cannot see a port term that
    supplies too much (mutation: the law's feed-forward left out of the port's work gives 29 %)."""
    from flyinghand_sym.control.impedance import loop_gains

    exc = passivity_excess(result, "man")
    D = loop_gains(params, "manipulator").damping
    dp = result.out("dp_e_m")
    diss = np.concatenate([[0.0], np.cumsum(D * np.sum(dp[:, 1:] ** 2, axis=0) * np.diff(result.t))])
    assert diss[-1] > 0.05
    assert np.max(np.abs(exc + diss)) <= 0.2 * diss[-1]


@pytest.mark.slow
def test_the_time_series_names_the_state_and_fig_4_marks_the_tracking(result, tmp_path):
    """timeseries.csv and .npz: the hybrid state by name (free_flight, dock, aerial_grasp) with its code
    beside it, in time order as the events say; the object-tracking window Fig. 4 marks is the events'
    (6 s to 10 s on the default mission)."""
    import csv

    from flyinghand_sym.sim.output import write_outputs
    from flyinghand_sym.sim.plots import tracking_window

    write_outputs(result, tmp_path)
    with open(tmp_path / "timeseries.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == result.t.size and list(rows[0])[:3] == ["t_s", "state", "state_code"]
    names = [r["state"] for r in rows]
    assert names[0] == "free_flight" and names[-1] == "aerial_grasp" and "dock" in names
    assert {(r["state"], float(r["state_code"])) for r in rows} == {("free_flight", 0.0), ("dock", 1.0),
                                                                     ("aerial_grasp", 2.0)}
    dock = next(e["time_s"] for e in result.events if e["after"] == "dock")
    first_dock = next(float(r["t_s"]) for r in rows if r["state"] == "dock")
    assert first_dock == pytest.approx(dock, abs=result.timing.tick * 1.01)
    npz = np.load(tmp_path / "timeseries.npz")
    assert list(npz["state"][:1]) == ["free_flight"] and npz["state_code"][-1] == 2.0
    assert tracking_window(result) == (pytest.approx(6.0), pytest.approx(10.0))


def test_each_excess_of_the_storage_check_is_explained_by_the_power_balance(result):
    """summary.json's storage check: for the loops the firmware runs, the largest excess of the storage over
    the supplied work is the work the law's reading error did (it acts on readings a sample late and its
    filtered rates) less what its damper took out by then, to within 5 % of the latter (the ticks'
    rectangle rule); each excess names the event before it; the friction's excess is none or rounding."""
    from flyinghand_sym.sim.output import storage_check

    sc = storage_check(result)
    assert set(sc) == {"uav", "man", "grip", "fric"}
    for loop in ("man", "grip"):
        r = sc[loop]
        assert r["reading_work_J"] is not None and r["damper_work_J"] > 0
        assert abs(r["unexplained_J"]) <= 0.05 * r["damper_work_J"], (loop, r)
        assert "the firmware law acts on its readings" in r["explanation"] or "no excess" in r["explanation"]
    for loop, r in sc.items():
        before = [e for e in result.events if e["time_s"] <= r["at_s"] + 1e-12]
        assert r["after_event"] == ({"time_s": before[-1]["time_s"], "reason": before[-1]["reason"]} if before
                                    else None), loop
        assert r["max_excess_J"] <= 1e-2 * r["dissipated_J"], loop       # small beside what was dissipated
    assert sc["man"]["max_excess_J"] > 0 and f"{sc['man']['at_s']:.3f} s" in sc["man"]["explanation"]
    assert sc["uav"]["reading_work_J"] is None and "sampled at its control rate" in sc["uav"]["explanation"]


def test_the_contacts_plot_names_every_contact_and_shows_penetrations_at_contact_scale(result, tmp_path,
                                                                                      monkeypatch):
    """contacts.png: the legend names the six phalanges and the palm; the penetration panel starts at 0 (the
    approach's metre-long gap is not drawn) and reaches the grasp's tenths of a millimetre."""
    import matplotlib.figure

    from flyinghand_sym.sim.plots import plot_contacts

    figs = []
    real = matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda self, *a, **k: (figs.append(self),
                                                                                     real(self, *a, **k)))
    plot_contacts(result, tmp_path / "contacts.png")
    ax = figs[0].axes
    names = [t.get_text() for t in ax[0].get_legend().get_texts()]
    assert names == [f"finger {f} {ph}" for f in (1, 2, 3) for ph in ("proximal", "distal")] + ["palm"]
    pen = ax[2].get_lines()[0].get_ydata()
    assert np.min(pen) == 0.0 and 0.1 < np.max(pen) < 5.0                   # mm
    assert ax[2].get_ylabel() == "penetration (mm)"
