"""One verdict: the checks every command makes before it works live in ``preflight``; verify shows them as a
criterion, generate, arduino, simulate and verify refuse with the same line, and a refusal says how to fix it
in numbers that do fix it."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from flyinghand_sym.cli import main
from flyinghand_sym.numeric.workspace import box_reachable, setpoint_box_refusal
from flyinghand_sym.params import load_params
from flyinghand_sym.preflight import checks

# a user's hand: a heavier object, longer arms (the setpoint box about home then leaves the workspace)
LONGER = "[payload]\nobject_mass = 0.075\n[manipulator]\nupper_arm = 0.11\nforearm = 0.165\n"


def _err(capsys):
    return [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("flyinghand: error:")]


def test_every_command_refuses_the_same_setpoint_box_before_any_work(tmp_path, capsys):
    """verify, generate, arduino and simulate: exit 2 and the one same line, nothing written."""
    f = tmp_path / "longer.toml"
    f.write_text(LONGER)
    lines = []
    for argv in (["verify", "--json", str(tmp_path / "v" / "v.json")], ["generate", "--out", str(tmp_path / "g")],
                 ["arduino", "--json", str(tmp_path / "a.json")], ["simulate", "--out", str(tmp_path / "s")]):
        assert main([argv[0], "--params", str(f), *argv[1:]]) == 2, argv
        err = _err(capsys)
        assert len(err) == 1, (argv, err)
        lines.append(err[0])
    assert len(set(lines)) == 1 and "manipulator.setpoint_box" in lines[0] and "move manipulator.home" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["longer.toml"]


def test_the_fix_a_refusal_names_does_fix_it():
    """The home and the shrunk box the refusal names are reached on the firmware's grid, and a box 1 % larger
    than the shrunk one is not (the number is the boundary, not a guess); the defaults are not refused."""
    d = load_params().manipulator
    assert setpoint_box_refusal(d) is None
    bad = dataclasses.replace(d, upper_arm=0.11, forearm=0.165)
    msg = setpoint_box_refusal(bad)
    z = float(re.search(r"move manipulator.home to z_m = ([\d.]+) m", msg).group(1))
    z_lo, z_hi = (float(x) for x in re.search(r"holds for z_m from ([\d.]+) to ([\d.]+) m", msg).groups())
    box = np.array([float(x) for x in re.search(r"shrink manipulator.setpoint_box to \[([^\]]+)\]", msg).group(1)
                    .split(",")])
    home = (bad.home[0], bad.home[1], z)
    assert box_reachable(dataclasses.replace(bad, home=home), bad.setpoint_box, 15)
    for zz in (z_lo, z_hi):
        assert box_reachable(dataclasses.replace(bad, home=(0.0, 0.0, zz)), bad.setpoint_box, 15)
    assert not box_reachable(dataclasses.replace(bad, home=(0.0, 0.0, z_lo - 0.002)), bad.setpoint_box, 15)
    assert box_reachable(bad, box, 15) and not box_reachable(bad, box * 1.01, 15)


def test_verify_shows_the_checks_as_a_criterion_and_fails_on_the_mission():
    """A mission the UAV cannot fly with these parameters (an object too heavy to hover with) passes the
    board's checks and fails the mission's: verify's preflight criterion names it."""
    from flyinghand_sym.verify.document import criteria
    from flyinghand_sym.verify.results import PreflightVerdict

    heavy = dataclasses.replace(load_params(), payload=dataclasses.replace(load_params().payload, object_mass=3.0))
    found = checks(heavy)
    assert [c for c, _ in found] == ["workspace", "firmware", "mission"]
    assert found[0][1] is None and found[1][1] is None and "cannot hover level" in found[2][1]
    v = PreflightVerdict(tuple(found), "default mission")
    assert v.verdict == "fail" and v.reasons == [found[2][1]]
    rows = criteria("preflight", v)
    assert [r[3] for r in rows] == [True, True, False] and rows[2][1] == found[2][1]
    assert PreflightVerdict(tuple(checks(load_params())), "default").verdict == "pass"


SWEEP = [
    ("defaults", ""),
    ("longer arms", LONGER),
    ("longer arms, home moved as the refusal says", LONGER + "home = [0.0, 0.0, 0.125]\n"),
    ("longer arms, the box shrunk as the refusal says", LONGER + "setpoint_box = [0.0325, 0.0325, 0.0557]\n"),
    ("a long forearm", "[manipulator]\nforearm = 0.2\n"),
    ("home high", "[manipulator]\nhome = [0.0, 0.0, 0.2]\n"),
    ("a wide setpoint box", "[manipulator]\nsetpoint_box = [0.08, 0.08, 0.06]\n"),
    ("an object too heavy to hover with", "[payload]\nobject_mass = 3.0\n[verify]\nmax_payload = 3.2\n"),
    ("weak rotors", "[quadrotor]\nmax_rotor_thrust = 4.0\n"),
]


@pytest.mark.slow
@pytest.mark.parametrize("name, text", SWEEP, ids=[s[0] for s in SWEEP])
def test_verify_and_every_command_agree(tmp_path, name, text):
    """Over parameter sets around the defaults (geometry, home, the box, the payload, the rotors): where the
    pre-flight checks pass, generate's whole text (host C and the Arduino library, the firmware among it) is
    made and the default mission flies its first ticks; where they refuse, the board's refusal is the one
    generate raises and the mission's the one simulate raises."""
    from flyinghand_sym.codegen.arduino import arduino_files
    from flyinghand_sym.codegen.c_export import library_files
    from flyinghand_sym.codegen.target import HOST
    from flyinghand_sym.params import ParameterError
    from flyinghand_sym.sim.mission import load_mission
    from flyinghand_sym.sim.run import simulate

    f = tmp_path / "p.toml"
    f.write_text(text)
    p = load_params(f)
    found = dict(checks(p))
    board = found.get("workspace") or found.get("firmware")
    try:
        library_files(HOST, p)
        arduino_files(p)
        generate = None
    except ParameterError as e:
        generate = str(e)
    assert generate == board, name
    if board is None:
        try:
            res = simulate(p, load_mission(), duration=0.02)
            sim = None
            assert not res.diverged
        except ParameterError as e:
            sim = str(e)
        assert sim == found["mission"], name
