"""Values the parameter and mission checks accept or refuse, at the extremes: one line and exit 2, or a
run (a verdict, a mission, exit 0, 1 or 4); never a traceback.

The full sweep (every scalar key at 1e-6x and 1e6x its default through every command, in fresh
processes) is ``benchmarks/fuzz_params.py``; here every such set goes through the checks every command
runs before its work, and the issue's cases and a sample of the sweep through the commands themselves.
"""

from __future__ import annotations

import numpy as np
import pytest

from flyinghand_sym import cli
from flyinghand_sym.params import (
    FlyingHandError,
    load_params,
    scalar_keys,
    scaled_params_text,
)

FACTORS = (1e-6, 1e6)


def _run(capsys, argv) -> tuple[int, str]:
    code = cli.main(argv)
    err = capsys.readouterr().err
    return code, err


def _one_line_error(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.startswith("flyinghand: error:")]
    assert len(lines) == 1, f"expected one error line, got: {err[-2000:]}"
    assert "Traceback" not in err
    return lines[0]


def test_the_sweep_covers_every_scalar_key():
    keys = scalar_keys()
    assert len(keys) >= 60 and "environment.gravity" in keys and "gains.uav.natural_frequency" in keys
    assert "verify.workspace_samples" in keys and "mount.p_m_b" not in keys
    text = scaled_params_text("verify.payload_steps", 1e-6)
    assert text == "[verify]\npayload_steps = 0\n"


@pytest.mark.slow
@pytest.mark.parametrize("factor", FACTORS)
def test_every_scalar_at_an_extreme_passes_or_fails_the_preflight_in_one_line(tmp_path, factor):
    """Every scalar key at 1e-6x and 1e6x its default through the checks each command makes before any
    work (the parameter schema, the delta's workspace, the mission's pre-flight: hover trim, the hand
    against the wall and the object, the stroke box, the segments, the controller rates and the log):
    refused with a FlyingHandError of one line, or accepted; nothing else is raised."""
    from flyinghand_sym.sim.mission import load_mission
    from flyinghand_sym.sim.run import preflight
    from flyinghand_sym.workspace import require_workspace

    mission = load_mission()
    outcomes = {"refused": 0, "accepted": 0}
    for key in scalar_keys():
        f = tmp_path / "p.toml"
        f.write_text(scaled_params_text(key, factor))
        try:
            p = load_params(f)
            require_workspace(p)
            preflight(p, mission)
        except FlyingHandError as e:
            msg = str(e)
            assert "\n" not in msg and 0 < len(msg) < 600, f"{key} x{factor:g}: {msg!r}"
            outcomes["refused"] += 1
        else:
            outcomes["accepted"] += 1
    assert outcomes["refused"] > 10 and outcomes["accepted"] > 10, outcomes


# the cases: (section, key = value) and the command; each ends in one line and exit 2, or runs
PARAM_CASES = [
    ("environment", "gravity = 1e30", "simulate", 2, "cannot hover"),
    ("quadrotor", "mass = 10.0", "simulate", 2, "cannot hover"),
    ("mount", "p_m_b = [1e30, 0, 0]", "simulate", 2, "cannot hover"),
    ("mount", "p_m_b = [2, 0, 0.04]", "simulate", 2, "cannot hover"),
    # a contact so stiff the default grasp's closing goes through the object: its setpoint beyond the link's
    ("contact", "stiffness = 1e30", "simulate", 2, "the closing's finger joints reach"),
    ("quadrotor", "control_rate = 1e-30", "simulate", 2, "quadrotor.control_rate"),
    ("quadrotor", "control_rate = 1e-30", "verify", 2, "quadrotor.control_rate"),
    ("firmware", "cpu_frequency = 1e30", "arduino", 2, "firmware.cpu_frequency"),
    ("quadrotor", "control_rate = 100.5", "simulate", 2, "whole-hertz"),
    # the sweep's 1e-6x: a 50 ug tendon actuator, 6,325 RK4 steps a tick (about an hour); refused before it runs
    ("gripper", "actuator_mass = 5e-8", "simulate", 2, "fastest mode"),
]


@pytest.mark.slow
@pytest.mark.parametrize("section,assignment,command,code,says", PARAM_CASES)
def test_extreme_parameters_give_one_line_and_exit_2(tmp_path, capsys, section, assignment, command, code, says):
    f = tmp_path / "p.toml"
    f.write_text(f"[{section}]\n{assignment}\n")
    out = {"simulate": ["--out", str(tmp_path / "sim"), "--quiet"], "verify": ["--json", str(tmp_path / "v.json")],
           "arduino": ["--json", str(tmp_path / "a.json")]}[command]
    got, err = _run(capsys, [command, "--params", str(f), *out])
    line = _one_line_error(err)
    assert got == code and says in line, line
    assert not (tmp_path / "sim").exists() and not (tmp_path / "v.json").exists()


def test_payload_x3_is_refused_by_the_pre_flight_and_fails_verification(tmp_path, capsys):
    """Three times the payload (with the sweep's top raised to it) tips the UAV beyond its front rotor
    with the hand at home: the mission's hover trim refuses it before anything runs, and verify's hover
    trim criterion fails (the mission used to diverge at 6.8 s and verify to pass)."""
    f = tmp_path / "p.toml"
    f.write_text("[payload]\ngripper_mass = 0.3\nobject_mass = 0.15\n[verify]\nmax_payload = 0.45\n")
    code, err = _run(capsys, ["simulate", "--params", str(f), "--out", str(tmp_path / "sim"), "--quiet"])
    line = _one_line_error(err)
    assert code == 2 and "cannot hover level" in line and "rotor 1" in line, line
    from flyinghand_sym.verify.uav import hover_equilibria

    h = hover_equilibria(load_params(f))
    assert h["free_flight"]["within_rotor_limits"] and not h["aerial_grasp"]["within_rotor_limits"]
    assert max(h["aerial_grasp"]["trim_rotor_N"]) > 9.0


def test_hover_trim_balances_force_and_moment(params):
    """The trim's thrusts carry the weight and cancel the stack's moment about the c.g. exactly (the mixer
    applied to them), and a stack on the c.g. needs equal thrusts."""
    from flyinghand_sym.models.quadrotor import hover_thrusts, mixer_matrix

    B = np.array(mixer_matrix(params.quadrotor).evalf(), dtype=float)
    g, m = params.environment.gravity, params.quadrotor.mass
    for m_s, p in ((0.4, [0.24, 0.0, 0.04]), (0.7, [-0.1, 0.2, 0.3]), (1.0, [0.0, 0.0, 0.0])):
        f = hover_thrusts(params, m_s, p)
        w = B @ f
        assert abs(w[0] - (m + m_s) * g) < 1e-12
        assert np.allclose(w[1:3], -np.cross(p, [0.0, 0.0, m_s * g])[:2], atol=1e-12) and abs(w[3]) < 1e-12
    assert np.ptp(hover_thrusts(params, 1.0, [0.0, 0.0, 0.0])) < 1e-12


@pytest.mark.parametrize("arm", [1.0, 1.7])
def test_hover_trim_rotor_forces_balance_the_stack_at_the_rotors_places(params, arm):
    """Force and moment balance from the rotors' places (``quadrotor.rotors``, not the mixer): the four
    thrusts at (x_i, y_i) carry the weight and their moment about the c.g. cancels the stack's, for the
    defaults' arms and for longer ones asked after them (the trim's mixer is kept per quadrotor)."""
    import dataclasses

    from flyinghand_sym.models.quadrotor import hover_thrusts

    rotors = tuple(dataclasses.replace(r, position=tuple(arm * x for x in r.position))
                   for r in params.quadrotor.rotors)
    q = dataclasses.replace(params.quadrotor, rotors=rotors)
    pq = dataclasses.replace(params, quadrotor=q)
    g, m_s, p = params.environment.gravity, 0.5, np.array([0.2, -0.1, 0.05])
    f = hover_thrusts(pq, m_s, p)
    r = np.array([[x, y, 0.0] for x, y, _ in (rr.position for rr in rotors)])
    assert abs(f.sum() - (q.mass + m_s) * g) < 1e-12
    moment = sum(np.cross(ri, [0.0, 0.0, fi]) for ri, fi in zip(r, f)) + np.cross(p, [0.0, 0.0, -m_s * g])
    assert np.allclose(moment[:2], 0.0, atol=1e-12)


MISSION_CASES = [
    ("waypoint = [1, 2]\n", "waypoint[0] = 1: must be a table"),
    ("start = 5\n", "start = 5: must be a table"),
    ("tracking = 3\n", "tracking = 3: must be a table"),
    ("duration = 0.01\n", "shorter than one frame"),
    ("[start]\np_b_i = [-0.3, 0.0, -1.04]\n", "the hand starts touching the object"),
    ("[[waypoint]]\nt = 1.0\np = [-0.18, 0.0, -1.04]\n", "through the wall"),
    ("[start]\np_b_i = [-1.5, 0.0, -0.1]\n", "puts the landing feet 0.02 m into the floor"),
    ("".join(f"[[waypoint]]\nt = {i * 1e-3:.3f}\np = [-1.5, 0.0, -1.04]\n" for i in range(10001)),
     "more than the 10000"),
]


@pytest.mark.parametrize("text,says", MISSION_CASES, ids=[c[1][:24] for c in MISSION_CASES])
def test_hostile_missions_give_one_line_and_exit_2(tmp_path, capsys, text, says):
    m = tmp_path / "m.toml"
    m.write_text(text)
    code, err = _run(capsys, ["simulate", "--mission", str(m), "--out", str(tmp_path / "sim"), "--quiet"])
    line = _one_line_error(err)
    assert code == 2 and says in line, line
    assert not (tmp_path / "sim").exists(), "a refused mission left its output folder"


def test_the_start_may_stand_on_the_floor_but_not_in_it(params):
    """The landing feet gear_depth (0.12 m) below the c.g., the floor at z_i = 0: a start 0.5 mm above
    it is flown, 0.5 mm into it is refused, as is an object mount that puts the object into the floor."""
    import dataclasses

    from flyinghand_sym.sim.mission import MissionError, check_feasible, load_mission

    m = load_mission()
    depth = params.quadrotor.gear_depth
    check_feasible(dataclasses.replace(m, start_p=(-1.5, 0.0, -depth - 5e-4)), params)
    with pytest.raises(MissionError, match="landing feet 0.0005 m into the floor"):
        check_feasible(dataclasses.replace(m, start_p=(-1.5, 0.0, -depth + 5e-4)), params)
    low = dataclasses.replace(params, environment=dataclasses.replace(params.environment, floor_height=0.98))
    with pytest.raises(MissionError, match="object.position_i .* reaches 0.01 m into the floor"):
        check_feasible(m, low)


def test_many_waypoints_cost_what_few_do():
    """The setpoint is found by bisection: 10,000 waypoints (the most a mission may have) and the default
    few give the same setpoints where they describe the same path."""
    from dataclasses import replace

    from flyinghand_sym.sim.mission import load_mission

    m = load_mission()
    wps = list(m.waypoints)
    dense = []
    for t in np.linspace(0.001, 0.999, 9990):          # rests at the start before the first waypoint
        dense.append((float(t), m.start_p))
    dense += wps
    md = replace(m, waypoints=tuple(dense))
    for t in (0.5, 1.0, 3.0, 6.0, 8.0, 12.0, 16.0, 19.0, 25.0):
        a, da = m.setpoint(t)
        b, db = md.setpoint(t)
        assert np.allclose(a, b) and np.allclose(da, db), t


def test_the_hand_inside_the_object_fails_verification_too(tmp_path):
    """mount.p_m_b = [2, 0, 0.04] (the hand 2 m ahead of the c.g.) cannot be trimmed: verify's hover
    criterion fails in every state."""
    from flyinghand_sym.verify.uav import hover_equilibria

    f = tmp_path / "p.toml"
    f.write_text("[mount]\np_m_b = [2.0, 0.0, 0.04]\n")
    h = hover_equilibria(load_params(f))
    assert not any(v["within_rotor_limits"] for v in h.values())


SWEEP_SAMPLE = [("contact.stiffness", 1e6), ("gripper.joint_damping", 1e6), ("manipulator.mass", 1e-6)]


@pytest.mark.slow
@pytest.mark.parametrize("key,factor", SWEEP_SAMPLE)
def test_a_sample_of_the_sweep_runs_every_heavy_command_without_a_traceback(tmp_path, capsys, key, factor):
    """A sample of the extreme-value sweep through verify and a short mission: exit 0, 1, 2, 4 or 5 and, when
    not 0, one error line (the full sweep over every key and command is benchmarks/fuzz_params.py)."""
    f = tmp_path / "p.toml"
    f.write_text(scaled_params_text(key, factor))
    m = tmp_path / "m.toml"
    m.write_text("duration = 3.0\n")
    for argv in (["verify", "--json", str(tmp_path / "v.json")],
                 ["simulate", "--mission", str(m), "--out", str(tmp_path / "sim"), "--quiet"]):
        code, err = _run(capsys, [argv[0], "--params", str(f), *argv[1:]])
        assert code in (0, 1, 2, 4, 5) and "Traceback" not in err, (argv[0], code, err[-1500:])
        if code:
            _one_line_error(err)
