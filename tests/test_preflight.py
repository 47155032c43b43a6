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
    assert [c for c, _ in found] == ["workspace", "firmware", "fit", "mission"]
    assert found[0][1] is None and found[1][1] is None and found[2][1] is None
    assert "cannot hover level" in found[3][1]
    v = PreflightVerdict(tuple(found), "default mission")
    assert v.verdict == "fail" and v.reasons == [found[3][1]]
    rows = criteria("preflight", v)
    assert [r[3] for r in rows] == [True, True, True, False] and rows[3][1] == found[3][1]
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
    ("the board at 1 kHz (its tick does not fit)", "[firmware]\nloop_rate = 1000.0\n"),
]


@pytest.mark.slow
@pytest.mark.parametrize("name, text", SWEEP, ids=[s[0] for s in SWEEP])
def test_verify_and_every_command_agree(tmp_path, name, text):
    """Over parameter sets around the defaults (geometry, home, the box, the payload, the rotors, the board's
    rate): where the pre-flight checks pass, generate's whole text (host C and the Arduino library, the
    firmware among it) is made, the firmware built from it fits (its measured tick and sizes against the
    budgets) and the default mission flies its first ticks; where they refuse, the board's refusal is the one
    generate raises and the mission's the one simulate raises."""
    from flyinghand_sym.codegen.arduino import arduino_files
    from flyinghand_sym.codegen.c_export import library_files
    from flyinghand_sym.codegen.fit import firmware_fit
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
        # the firmware's fit: the measured tick against the budget, and generate's refusal the same line
        fit = firmware_fit(p)
        fits = (fit["tick"]["worst_cycles"] <= p.requirements.max_tick_share * p.firmware.cpu_frequency
                / p.firmware.loop_rate and fit["sram_bytes"] <= 4096 and fit["flash_bytes"] <= 253_952)
        assert (found["fit"] is None) == fits, name
        if not fits:
            assert main(["generate", "--params", str(f), "--out", str(tmp_path / "g")]) == 2
            assert not (tmp_path / "g").exists()
    if board is None and found["fit"] is None:
        try:
            res = simulate(p, load_mission(), duration=0.02)
            sim = None
            assert not res.diverged
        except ParameterError as e:
            sim = str(e)
        assert sim == found["mission"], name


def _share(params, share):
    return dataclasses.replace(params, requirements=dataclasses.replace(params.requirements, max_tick_share=share))


def test_the_firmwares_fit_just_inside_and_just_outside_its_tick_budget(arduino_core):
    """The fit check against the measured worst tick: a share of the period 0.1 % above the tick's passes,
    0.1 % below refuses, naming both numbers and the key; the budget is the requirement's share of the
    period at firmware.loop_rate."""
    from flyinghand_sym.codegen.fit import firmware_fit, fit_refusal

    p = load_params()
    fit = firmware_fit(p)
    period = p.firmware.cpu_frequency / p.firmware.loop_rate
    assert fit["budget"]["flight_firmware_tick_cycles"] == p.requirements.max_tick_share * period
    load = fit["tick"]["worst_cycles"] / period
    assert fit_refusal(_share(p, load * 1.001)) is None
    msg = fit_refusal(_share(p, load * 0.999))
    assert msg and f"{fit['tick']['worst_cycles']:,} cycles" in msg and "requirements.max_tick_share" in msg
    assert "lower firmware.loop_rate to" in msg


@pytest.mark.slow
def test_a_board_whose_tick_does_not_fit_is_refused_by_every_command_with_a_rate_that_fits(tmp_path, capsys):
    """At 1 kHz the flight firmware's measured tick is over its budget: verify fails (exit 1) naming it,
    generate and arduino refuse (exit 2) with the same line before writing anything, and the loop rate the
    line names was measured to fit (the fix fixes it)."""
    from flyinghand_sym.codegen.fit import fit_refusal

    f = tmp_path / "fast.toml"
    f.write_text("[firmware]\nloop_rate = 1000.0\n")
    assert main(["verify", "--params", str(f), "--json", str(tmp_path / "v" / "v.json")]) == 1
    line = _err(capsys)[0]
    assert "max_tick_share" in line
    for argv in (["generate", "--out", str(tmp_path / "g")], ["arduino", "--json", str(tmp_path / "a.json")]):
        assert main([argv[0], "--params", str(f), *argv[1:]]) == 2, argv
        err = _err(capsys)
        assert len(err) == 1 and err[0].split("error: ")[1] in line, (argv, err)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["fast.toml", "v"]
    rate = float(re.search(r"lower firmware.loop_rate to ([\d.]+) Hz", line).group(1))
    assert rate < 1000.0
    p = load_params(f)
    assert fit_refusal(dataclasses.replace(p, firmware=dataclasses.replace(p.firmware, loop_rate=rate))) is None


def test_what_does_not_fit_names_each_figure_against_its_budget():
    """Flash and static SRAM over the board's (the Mega 2560's 253,952 B beside its bootloader; half its
    8 KiB for static data) are each named with both numbers; within them nothing is."""
    from flyinghand_sym.codegen.fit import avr_budget, fit_problems

    p = load_params()
    b = avr_budget(p)
    tick = {"worst_cycles": 1000, "period_cycles": 64000.0}
    assert fit_problems({"flash_bytes": 253_952, "sram_bytes": 4096, "tick": tick}, b, p) == []
    out = fit_problems({"flash_bytes": 253_953, "sram_bytes": 4097, "tick": tick}, b, p)
    assert len(out) == 2 and "253,953 B of flash" in out[0] and "by 1 B" in out[0] and "4,097 B" in out[1]


def test_a_closing_setpoint_the_link_cannot_carry_is_refused_with_a_tendon_that_fixes_it(tmp_path):
    """A soft tendon stretches the default grasp's closing setpoint beyond the link's setpoint.s_ref range:
    every command's firmware check refuses it in one line (not the codec's error from inside the fit's
    traffic), and the tendon stiffness it names brings the setpoint within the range (1 % more)."""
    from flyinghand_sym.codegen.firmware import firmware_constants
    from flyinghand_sym.params import ParameterError

    f = tmp_path / "soft.toml"
    f.write_text("[gripper]\ntendon_stiffness = 200.0\n")
    p = load_params(f)
    with pytest.raises(ParameterError, match=r"beyond the link's setpoint.s_ref range \[-0.1, 0.1\] m") as e:
        firmware_constants(p)
    k = float(re.search(r"tendon_stiffness of at least ([\d.]+) N/m", str(e.value)).group(1))
    fixed = dataclasses.replace(p, gripper=dataclasses.replace(p.gripper, tendon_stiffness=1.01 * k))
    assert firmware_constants(fixed).s_grasp <= 0.1
    assert [c for c, r in checks(p) if r] == ["firmware"]
