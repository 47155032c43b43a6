"""A gripper as a list of fingers (``[[gripper.fingers]]``): the paper's three two-phalanx fingers from the
list, other hands (examples/four_finger_gripper.toml: four fingers of three phalanges), and the refusals of
hands that cannot grasp. The laws every hand obeys (action = -reaction at every contact, the power balance
with its contacts) are test_physics_laws's, run on each hand."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import sympy as sp
from conftest import ROOT, assert_refused

from flyinghand_sym.models import gripper as gm
from flyinghand_sym.models.delta import num
from flyinghand_sym.params import load_params, params_from_toml

FOUR = ROOT / "examples" / "four_finger_gripper.toml"


def _finger(angle, lengths=None, pulleys=None, springs=None) -> str:
    rows = [f"[[gripper.fingers]]\nangle = {angle}"]
    for k, v in (("lengths", lengths), ("pulleys", pulleys), ("springs", springs)):
        if v is not None:
            rows.append(f"{k} = {v}")
    return "\n".join(rows) + "\n"


def test_the_list_in_the_defaults_is_the_papers_hand_exactly(params):
    """The defaults' three fingers at 0, 120 and 240 deg: the exact directions (1, 0, 0), (-1/2, +-sqrt(3)/2, 0)
    as the hand had them, the table's two phalanges each, 6 joints and 7 contacts."""
    shape = gm.hand_shape(params.gripper)
    h = num(math.sqrt(3.0) / 2.0)
    assert [f.u for f in shape] == [(1, 0, 0), (-sp.Rational(1, 2), h, 0), (-sp.Rational(1, 2), -h, 0)]
    assert isinstance(shape[1].u[0], sp.Rational) and isinstance(shape[0].u[1], sp.Integer)
    g = params.gripper
    assert all(f.lengths == (g.proximal_length, g.distal_length) for f in shape)
    assert (gm.n_joints(g), gm.n_contacts(g)) == (6, 7)


def test_a_change_of_the_tables_phalanx_reaches_every_finger_that_gives_none():
    """A finger that gives no lists takes the [gripper] table's proximal and distal keys where they are used:
    a later file's proximal_length reaches it; a finger with its own lists keeps them."""
    p = params_from_toml("[gripper]\nproximal_length = 0.06\n" + _finger(0.0) + _finger(
        180.0, "[0.05, 0.04, 0.03]", "[0.012, 0.006, 0.003]", "[0.01, 0.01, 0.01]"), "two")
    a, b = gm.hand_shape(p.gripper)
    assert a.lengths == (0.06, p.gripper.distal_length) and b.lengths == (0.05, 0.04, 0.03)
    assert (a.joint0, b.joint0, b.contact0, gm.n_contacts(p.gripper)) == (0, 2, 2, 6)


def test_the_four_finger_hands_grasp_is_force_closure_and_holds_past_the_release():
    """examples/four_finger_gripper.toml at its closing tension: every finger's middle and distal phalanges
    touch the default sphere, the grasp is force closure and holds more than the clip's release force."""
    from flyinghand_sym.numeric.grasp import default_grasp
    from flyinghand_sym.verify.gripper import force_closure, max_pull

    p = load_params(FOUR)
    g = default_grasp(p)
    assert g["closing"]["converged"] and g["G"].shape == (6, 39)
    touching = g["in_contact"][:-1].reshape(4, 3)
    assert touching[:, 1:].all()
    assert force_closure(g["G"], g["in_contact"], p.contact.friction)["force_closure"]
    assert max_pull(g["G"], g["normal_forces"], p.contact.friction) > p.object.release_force


@pytest.mark.parametrize("text, says", [
    (_finger(0.0) + _finger(10.0) + _finger(180.0),
     "gripper.fingers[1].angle = 10: at rest finger 1 stands 6.97 mm from finger 0, closer than their capsules' "
     "2 x phalanx_radius = 12 mm: place them at least 17.3 deg apart"),
    (_finger(0.0) + _finger(120.0, "[0.01]", "[0.012]", "[0.01]") + _finger(240.0),
     "gripper.fingers[1]: at closing_tension = 28 N (9.33 N on each of the 3 fingers) it would close to q = [11.2] "
     "rad, and on the way it passes 4 mm clear of the object"),
    ("[gripper]\nclosing_tension = 45.0\n",
     "gripper.closing_tension = 45: the motor pulls at most max_motor_torque / motor_pulley = 40 N"),
    (_finger(0.0), "gripper.fingers: 1 fingers; give 2 to 5"),
    ("".join(_finger(60.0 * k) for k in range(6)), "gripper.fingers: 6 fingers; give 2 to 5"),
    (_finger(0.0, "[0.03, 0.03]", "[0.01]", "[0.01, 0.01]") + _finger(180.0),
     "gripper.fingers[0]: lengths has 2 entries, pulleys 1, springs 2: give one of each per phalanx"),
    (_finger(0.0, "[0.02, 0.02, 0.02, 0.02]", "[0.01, 0.01, 0.01, 0.01]", "[0.01, 0.01, 0.01, 0.01]")
     + _finger(180.0), "must be a list of 1 to 3 values, one per phalanx"),
    (_finger(0.0, "[0.03, 0.03, 0.03]") + _finger(180.0), "gripper.fingers[0].pulleys: missing key"),
    (_finger(0.0) + _finger(360.0), "gripper.fingers[1].angle = 360: must be in [0, 360) (deg)"),
    (_finger(0.0) + _finger(0.0), "gripper.fingers[1].angle = 0: the place of finger 0 as well (deg)"),
    (_finger(0.0, "[0.03, -0.01]", "[0.01, 0.01]", "[0.01, 0.01]") + _finger(180.0),
     "gripper.fingers[0].lengths = [0.03, -0.01]: every entry must be > 0 (m)"),
    ("[[gripper.fingers]]\nlengths = [0.05]\n[[gripper.fingers]]\nangle = 180.0\n",
     "gripper.fingers[0].angle: missing key"),
])
def test_a_hand_that_cannot_grasp_is_one_line_and_exit_2(tmp_path, text, says):
    """From the command line: one line naming the finger or the key and the numbers, exit 2, nothing written."""
    assert_refused(tmp_path, text, says)


def _run(args, cwd, timeout=900):
    return subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


@pytest.mark.slow
def test_the_four_finger_hand_flies_the_short_mission_and_every_command_takes_it(tmp_path):
    """simulate flies it to the goal with its thirteen contacts (the timeseries has a column per joint and per
    contact); verify passes it; generate writes its host C (the gripper's dynamics over 12 joints and 13
    contacts); derive names its contacts; export-mjcf --check flies it beside MuJoCo; tune finds gains verify
    passes; a campaign varying the closing
    tension flies it."""
    import csv

    mission = str(ROOT / "flyinghand_sym" / "data" / "mission_short.toml")
    r = _run(["simulate", "--params", str(FOUR), "--mission", mission, "--out", str(tmp_path / "sim")], tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "sim" / "summary.json").read_text())
    assert s["goal"]["reached"] and not s["object_dropped"]["dropped"], s["goal"]
    with open(tmp_path / "sim" / "timeseries.csv") as fh:
        head = next(csv.reader(fh))
    assert sum(h.startswith("q_finger_rad") for h in head) == 12 and sum(h.startswith("f_n_N") for h in head) == 13
    r = _run(["verify", "--params", str(FOUR), "--json", str(tmp_path / "v.json")], tmp_path)
    assert r.returncode == 0, r.stderr
    v = json.loads((tmp_path / "v.json").read_text())
    assert v["verdict"] == "pass", v["verdict"]
    r = _run(["generate", "--params", str(FOUR), "--out", str(tmp_path / "gen")], tmp_path)
    assert r.returncode == 0, r.stderr
    h = (tmp_path / "gen" / "c" / "flyinghand.h").read_text()
    assert "split over four three-phalanx fingers" in h and "penetration [13]" in h
    r = _run(["derive", "--params", str(FOUR), "--out", str(tmp_path / "der")], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "thirteen contacts (twelve phalanges, the palm)" in (tmp_path / "der" / "gripper.md").read_text()
    r = _run(["export-mjcf", "--params", str(FOUR), "--out", str(tmp_path / "mj"), "--check", "--duration", "0.5"],
             tmp_path)
    assert r.returncode == 0 and (tmp_path / "mj" / "crosscheck.json").exists(), r.stderr
    r = _run(["tune", "--params", str(FOUR), "--out", str(tmp_path / "gains.toml")], tmp_path)
    assert r.returncode == 0 and "verify passes with it" in r.stderr, r.stderr
    (tmp_path / "c.toml").write_text('runs = 2\nseed = 5\nmission = "short"\n[[vary]]\n'
                                     'key = "gripper.closing_tension"\ndist = "uniform"\nlow = 27.0\nhigh = 29.0\n')
    r = _run(["campaign", str(tmp_path / "c.toml"), "--params", str(FOUR), "--out", str(tmp_path / "camp"),
              "--workers", "2", "--quiet"], tmp_path)
    assert r.returncode == 0 and "2 reached the goal" in r.stderr, r.stderr


@pytest.mark.slow
def test_the_four_finger_hand_flies_with_the_firmware_in_the_loop(tmp_path):
    """simulate --firmware on its short mission: the board's firmware in simavr holds the four-finger grasp
    to the goal."""
    r = _run(["simulate", "--firmware", "--params", str(FOUR), "--mission",
              str(ROOT / "flyinghand_sym" / "data" / "mission_short.toml"), "--out", str(tmp_path / "fw")], tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "fw" / "summary.json").read_text())
    assert s["goal"]["reached"], s["goal"]


@pytest.mark.slow
def test_mujocos_four_fingers_rest_on_the_object_where_ours_do():
    """MuJoCo's hand of the four fingers (a hinge per phalanx, our springs and the tendon's torques) finds the
    same rest on the sphere as our closing statics, contact by contact, and the same frictionless pull-off."""
    pytest.importorskip("mujoco", reason="MuJoCo is not installed: pip install 'flyinghand_sym[mujoco]'")
    from flyinghand_sym.mjcf import squeeze

    r = squeeze.squeeze_check(load_params(FOUR), pull_steps=12)
    s = r["squeeze"]
    assert s["mujoco_joint_speed_rad_s"] < 1e-6 and len(s["contacts"]) == 13
    np.testing.assert_allclose(s["mujoco_q_rad"], s["ours_q_rad"], atol=1e-6)
    np.testing.assert_allclose(s["mujoco_f_n_N"], s["ours_f_n_N"], rtol=1e-4, atol=1e-6)
    assert r["pull_off_N"]["mujoco"] == pytest.approx(r["pull_off_N"]["ours"], rel=0.02)


@pytest.mark.slow
def test_mujoco_and_our_plant_agree_tick_by_tick_with_the_four_finger_hand():
    """The flying hand with the four-finger gripper (its plant's state sized by the hand: 12 joints, 13
    contacts' bristles): free flight (0.5 s) and random smooth inputs about it (0.2 s) agree with MuJoCo's
    after each tick as the paper's hand's do (test_mujoco)."""
    pytest.importorskip("mujoco", reason="MuJoCo is not installed: pip install 'flyinghand_sym[mujoco]'")
    from flyinghand_sym.mjcf import compare

    r = compare.cross_check(load_params(FOUR), duration=0.5, arm_masses=(1e-4,), random_s=0.2, open_loop_s=0.1)
    for name, res in r["inputs"].items():
        t = res["tickwise"]["0.0001"]
        assert t["max_position_m"] < 1e-7 and t["max_attitude_rad"] < 1e-6, (name, t)
        assert t["max_theta_rad"] < 1e-6 and t["max_dtheta_rad_s"] < 1e-4, (name, t)
        assert t["max_energy_J"] < 1e-6 and t["max_closure_m"] < 1e-7, (name, t)

