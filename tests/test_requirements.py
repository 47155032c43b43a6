"""The requirements every loop must meet ([requirements]): each check against the function that measures it,
its boundary just inside and just outside, verify naming it, and the design being what runs in every
hybrid state (the coupled nonlinear loop, from the generated functions, against the design)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from flyinghand_sym.control.impedance import (
    LOOPS,
    STATES,
    carried_mass,
    loop_gains,
    loop_mass,
    loop_rate,
    realised_design,
)
from flyinghand_sym.params import ParameterError, load_params
from flyinghand_sym.verify.loop import stability_margins
from flyinghand_sym.verify.requirements import Check, loop_checks, loop_speed, separation_checks


def _with_req(params, **kw):
    return dataclasses.replace(params, requirements=dataclasses.replace(params.requirements, **kw))


def test_the_defaults_meet_every_requirement(params):
    for lp in LOOPS:
        r = loop_checks(params, lp.name)
        assert r.failing == [], [c.reason() for c in r.failing]
    assert all(c.ok for c in separation_checks(params))


def test_each_loops_rows_speak_its_own_units(params):
    """The attitude loop is of an inertia: its OFP row is in N*m*s/rad with its inertia, never the
    manipulator's mass units; the loops of a mass are in N*s/m and kg."""
    for lp in LOOPS:
        ofp = next(c for c in loop_checks(params, lp.name).checks if c.key == "requirements.min_ofp_share")
        row = str(ofp.as_dict())
        want, wrong = (("N*m*s/rad", "N*s/m") if lp.name == "attitude" else ("N*s/m", "N*m*s/rad"))
        assert want in row and wrong not in row, (lp.name, row)


@pytest.mark.parametrize("loop", [lp.name for lp in LOOPS])
def test_each_margin_is_the_sampled_loops_and_its_boundary_decides(params, loop):
    """The check's margins are python-control's on the loop as it runs (its rate, the board's rate filter);
    a requirement 0.1 % below the value passes it, 0.1 % above fails it, and the failure names the key,
    the value and the fix."""
    r = loop_checks(params, loop)
    lp = next(x for x in LOOPS if x.name == loop)
    g = loop_gains(params, loop) if lp.translational else None
    if g is not None:
        m = stability_margins(g.mass, g.stiffness, g.damping, 1.0 / loop_rate(params, loop),
                              params.firmware.rate_filter if lp.on_board else None)["sampled"]
        assert r.margins == m
    for key, field in (("requirements.min_phase_margin", "min_phase_margin"),
                       ("requirements.min_gain_margin", "min_gain_margin"),
                       ("requirements.min_delay_margin", "min_delay_margin")):
        value = next(c for c in r.checks if c.key == key).value
        inside = loop_checks(_with_req(params, **{field: value * 0.999}), loop)
        outside = loop_checks(_with_req(params, **{field: value * 1.001}), loop)
        assert next(c for c in inside.checks if c.key == key).ok
        bad = next(c for c in outside.checks if c.key == key)
        assert not bad.ok and bad.margin < 0 and bad in outside.failing
        assert key in bad.reason() and f"gains.{loop}.natural_frequency" in bad.reason()


def test_a_check_reads_its_sense_and_an_infinite_margin():
    c = Check("x", "gain margin", "requirements.min_gain_margin", math.inf, 6.0, ">=", "dB")
    assert c.ok and c.margin == math.inf
    c = Check("x", "spectral radius", "requirements.max_spectral_radius", 1.0, 1.0, "<", "-")
    assert not c.ok and c.margin == 0.0
    c = Check("x", "deviation", "requirements.pole_tolerance", 0.05, 0.1, "<=", "-")
    assert c.ok and c.margin == pytest.approx(0.5)


def test_the_design_mass_is_what_each_loop_carries_over_the_states(params):
    """K = m w^2 on the geometric mean of the least and the most a loop carries (the manipulator: its
    effector with the gripper, and the object grasped; the UAV: the whole stack), so that the natural
    frequency and damping ratio it realises in every state are as far above the design as below."""
    for loop in ("manipulator", "uav", "gripper"):
        ms = [carried_mass(params, loop, s) for s in STATES.values()]
        assert loop_mass(params, loop) == pytest.approx(math.sqrt(min(ms) * max(ms)))
        w0 = getattr(params.gains, loop).natural_frequency
        w = [realised_design(params, loop, s)[0] / w0 for s in STATES.values()]
        assert max(w) * min(w) == pytest.approx(1.0)
    pl = params.payload
    assert carried_mass(params, "manipulator", STATES["free_flight"]) == pytest.approx(
        params.manipulator.mass + pl.gripper_mass)
    assert carried_mass(params, "manipulator", STATES["aerial_grasp"]) == pytest.approx(
        params.manipulator.mass + pl.gripper_mass + pl.object_mass)
    assert carried_mass(params, "uav", STATES["dock"]) == pytest.approx(
        params.quadrotor.mass + params.manipulator.mass + pl.gripper_mass)


@pytest.mark.slow
@pytest.mark.parametrize("state", list(STATES))
def test_the_realised_poles_in_every_state_are_the_design_within_the_tolerance(params, state):
    """The UAV and the delta coupled through the base reaction, from the generated functions (UAV law,
    manipulator controller, delta forward dynamics; ``verify.uav.coupled_linearisation``), linearised at
    hover in each hybrid state: its manipulator and UAV modes have the design's natural frequency and
    damping ratio within requirements.pole_tolerance (measured: 15.88 rad/s, z 0.858 in free flight and
    dock, 15.03, 0.818 grasped, against 15, 0.8; the UAV 2.72, 0.804 and 2.69, 0.794 against 2.7, 0.8). With
    the design mass the effector's own (the paper's), the manipulator realised 16.9 rad/s and z 0.59
    against 20 and 0.7."""
    from flyinghand_sym.verify.uav import coupled_linearisation

    ev = coupled_linearisation(params, STATES[state])["poles"]
    ev = ev[ev.imag > 0]
    wn, z = np.abs(ev), -ev.real / np.abs(ev)
    tol = params.requirements.pole_tolerance
    for loop in ("manipulator", "uav"):
        g = getattr(params.gains, loop)
        near = np.abs(wn / g.natural_frequency - 1) < 0.5
        assert near.sum() == 3                       # one mode per axis
        assert np.all(np.abs(wn[near] / g.natural_frequency - 1) <= tol), (loop, wn[near])
        assert np.all(np.abs(z[near] / g.damping_ratio - 1) <= tol), (loop, z[near])


def test_a_payload_too_spread_for_one_design_fails_with_its_numbers(params):
    """A 0.4 kg object: the manipulator carries 0.35 kg free and 0.75 kg grasped, a spread no one design
    meets within 10 %: the check fails naming the states' masses and the best a design could do."""
    p = dataclasses.replace(params, payload=dataclasses.replace(params.payload, object_mass=0.4),
                            verify=dataclasses.replace(params.verify, max_payload=0.6))
    bad = [c for c in loop_checks(p, "manipulator").failing if c.key == "requirements.pole_tolerance"]
    assert bad and "0.35 to 0.75 kg" in bad[0].reason() and "+-21.0% at best" in bad[0].reason()
    # just inside: the tolerance the spread needs
    need = (0.75 / 0.35) ** 0.25 - 1
    assert not [c for c in loop_checks(_with_req(p, pole_tolerance=need * 1.001), "manipulator").failing
                if c.key == "requirements.pole_tolerance"]


def test_a_separation_is_of_the_loops_speeds(params):
    """The separations compare the loops' slowest poles: w for an underdamped loop, the slow real pole of an
    overdamped one (which is slower than w)."""
    from flyinghand_sym.params import LoopGains

    assert loop_speed(LoopGains(10.0, 0.8)) == 10.0
    assert loop_speed(LoopGains(10.0, 2.0)) == pytest.approx(10.0 * (2 - math.sqrt(3)))
    p = dataclasses.replace(params, gains=dataclasses.replace(params.gains, attitude=LoopGains(25.0, 2.0)))
    sep = next(c for c in separation_checks(p) if c.key == "requirements.attitude_over_position")
    assert sep.value == pytest.approx(25.0 * (2 - math.sqrt(3)) / params.gains.uav.natural_frequency) and not sep.ok


def test_verify_names_every_failing_requirement(params):
    """The gripper's earlier gains (30 rad/s, 0.9): verify fails on their sampled phase margin (24.3 deg) and
    delay margin (1.9 samples), each named with its key."""
    from flyinghand_sym.params import LoopGains
    from flyinghand_sym.verify.gripper import verify_gripper

    p = dataclasses.replace(params, gains=dataclasses.replace(params.gains, gripper=LoopGains(30.0, 0.9),
                                                              manipulator=LoopGains(15.0, 0.8)))
    r = verify_gripper(p)
    assert r.verdict == "fail"
    assert any("phase margin 24.28 deg" in x and "requirements.min_phase_margin" in x for x in r.reasons)
    assert any("delay margin 1.894 samples" in x and "requirements.min_delay_margin" in x for x in r.reasons)
    assert {c["key"] for c in r.as_dict()["requirements"]} >= {"requirements.min_phase_margin",
                                                                "requirements.max_spectral_radius"}


@pytest.mark.parametrize("text, message", [
    ("[verify]\nmin_ofp_share = 0.5\n", "verify.min_ofp_share: moved to requirements.min_ofp_share"),
    ("[requirements]\nmin_phase_margn = 45.0\n", "did you mean 'requirements.min_phase_margin'"),
    ("[requirements]\nmin_phase_margin = 120.0\n", "requirements.min_phase_margin = 120.0: must be in [0, 90] (deg)"),
    ("[requirements]\nmax_spectral_radius = 1.5\n", "must be in [0.5, 1] (-)"),
    ("[requirements]\npole_tolerance = \"ten\"\n", "must be a number (-)"),
])
def test_a_bad_requirement_is_one_line(tmp_path, text, message):
    f = tmp_path / "r.toml"
    f.write_text(text)
    with pytest.raises(ParameterError) as e:
        load_params(f)
    assert message in str(e.value) and "\n" not in str(e.value)
