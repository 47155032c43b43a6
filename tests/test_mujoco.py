"""The flying hand in MuJoCo (``flyinghand_sym.mjcf``): the exported model, and MuJoCo's engine against our
compiled plant on the mission's free flight, tick by tick (the full 2 s check is in benchmarks/)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from flyinghand_sym.models.quadrotor import mixer_matrix
from flyinghand_sym.sim.plant import OUTPUT

mujoco = pytest.importorskip("mujoco", reason="MuJoCo is not installed: pip install 'flyinghand_sym[mujoco]'")

from flyinghand_sym.mjcf import compare, model, squeeze  # noqa: E402


@pytest.fixture(scope="module")
def short_check(params):
    return compare.cross_check(params, duration=0.5, arm_masses=(1e-3, 1e-4), random_s=0.2, open_loop_s=0.1)


@pytest.fixture(scope="module")
def contact_check(params):
    return squeeze.squeeze_check(params, pull_steps=12)


def test_the_exported_model_is_the_parameters_with_its_loops_closed(params):
    """MuJoCo loads the export; at the pose written every forearm's end is on its effector point; the
    bodies carry the parameters' masses and inertia; gravity is +z (F_i, z down); and each rotor's
    actuator gives the UAV the wrench of our mixer's column (thrust along -z_b, its moments)."""
    ex = model.write_mjcf(params)
    m = mujoco.MjModel.from_xml_string(ex.xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for k in range(3):
        assert np.linalg.norm(d.site(f"fore_end{k + 1}").xpos - d.site(f"attach{k + 1}").xpos) < 1e-9
    assert m.body("uav").mass[0] == pytest.approx(params.quadrotor.mass)
    np.testing.assert_allclose(m.body("uav").inertia, params.quadrotor.inertia)
    assert m.body("effector").mass[0] == pytest.approx(params.manipulator.mass + params.payload.gripper_mass)
    np.testing.assert_allclose(m.opt.gravity, [0, 0, params.environment.gravity])
    assert [m.joint(f"theta{k + 1}").qpos0[0] for k in range(3)] == pytest.approx(list(ex.theta_home))
    B = np.array(mixer_matrix(params.quadrotor), dtype=float)
    va = m.joint("uav").dofadr[0]
    for i in range(4):
        d.ctrl[:] = 0.0
        d.ctrl[i] = 1.0
        mujoco.mj_forward(m, d)
        wrench = d.qfrc_actuator[va:va + 6]           # force in F_i, moment in F_b (here F_b = F_i's axes)
        np.testing.assert_allclose(wrench[:3], [0, 0, -B[0, i]], atol=1e-12)
        np.testing.assert_allclose(wrench[3:], B[1:, i], atol=1e-12)


@pytest.mark.slow
def test_mujoco_and_our_plant_agree_tick_by_tick(short_check):
    """The mission's free flight (0.5 s here) and random smooth inputs about it (0.2 s): from the same state,
    after each 2 ms tick, MuJoCo (0.1 g arm links) and our plant agree to 0.1 um in the UAV's position,
    1e-6 rad in attitude and joint angles, 1e-4 rad/s in the rates and 1 uJ in the energy, the loop closed to
    0.1 um; the errors summed over the flight stay a quarter of the issue's 2 s targets (1 mm, 1e-3 rad)."""
    for name, r in short_check["inputs"].items():
        t = r["tickwise"]["0.0001"]
        assert t["max_position_m"] < 1e-7 and t["max_attitude_rad"] < 1e-6, (name, t)
        assert t["max_theta_rad"] < 1e-6 and t["max_dtheta_rad_s"] < 1e-4, (name, t)
        assert t["max_energy_J"] < 1e-6 and t["max_closure_m"] < 1e-7, (name, t)
        assert t["sum_position_m"] < 0.25e-3 and t["sum_theta_rad"] < 0.25e-3, (name, t)


@pytest.mark.slow
def test_the_difference_shrinks_with_the_arms_mass(short_check):
    """Our arms are massless, MuJoCo's are not: the joint rates' error after a tick falls in proportion to
    MuJoCo's arm link mass (ten times lighter, some ten times smaller)."""
    for name, r in short_check["inputs"].items():
        a, b = r["tickwise"]["0.001"]["max_dtheta_rad_s"], r["tickwise"]["0.0001"]["max_dtheta_rad_s"]
        assert 6 < a / b < 14, (name, a, b)


def test_mujocos_fingers_rest_on_the_object_where_ours_do(contact_check):
    """The closed grasp at the closing tension, frictionless, each MuJoCo pair's K matched to our law's secant
    at our squeeze: closing from the open hand, MuJoCo's fingers come to rest (joint rates below 1e-6 rad/s)
    at our joint angles (1e-6 rad), with our penetrations and normal forces per contact (1e-4 relative,
    measured 1e-8): MuJoCo's collision geometry, Jacobians and joint statics against ours."""
    s = contact_check["squeeze"]
    assert s["mujoco_joint_speed_rad_s"] < 1e-6
    np.testing.assert_allclose(s["mujoco_q_rad"], s["ours_q_rad"], atol=1e-6)
    np.testing.assert_allclose(s["mujoco_penetration_m"], s["ours_penetration_m"], rtol=1e-4, atol=1e-9)
    np.testing.assert_allclose(s["mujoco_f_n_N"], s["ours_f_n_N"], rtol=1e-4, atol=1e-6)
    assert min(s["ours_f_n_N"][:6]) > 0.1           # every phalanx loaded: the comparison is of a real squeeze


def test_the_pull_off_differs_by_the_contact_laws_shape_only(contact_check):
    """Out of the hand along +z_e: ours and MuJoCo's pull-off agree within 2 % (measured 0.4 %); with MuJoCo's
    K matched again at each step's own load the pull agrees to 1e-4 N at every step (the linear law against
    Hunt-Crossley's d^n was the difference); one K for every pair is another stiffness on each phalanx
    (MuJoCo scales it by the contact's inverse weight), and the squeeze then rests elsewhere."""
    c = contact_check
    po, pl = c["pull_off_N"], c["pull"]
    assert po["mujoco"] == pytest.approx(po["ours"], rel=0.02)
    assert po["ours"] > 1.0
    np.testing.assert_allclose(pl["mujoco_rematched_N"], pl["ours_N"], atol=1e-4)
    assert np.max(np.abs(np.subtract(pl["mujoco_N"], pl["ours_N"]))) > 10 * 1e-4   # the shapes do differ
    s = c["squeeze"]
    assert abs(s["uniform_penetration_m"][0] / s["ours_penetration_m"][0] - 1) > 0.2


def test_mujocos_own_energy_is_ours(params):
    """MuJoCo's potential and kinetic energy (its own bookkeeping of every body) of a moving state equals our
    mechanical energy of the UAV and the lumped effector, less the object's gravity on its clip, to the
    (here 1 mg) arm links' share: the UAV moving at 1.2 m/s and turning at 0.6 rad/s, the joints at 1 rad/s."""
    from flyinghand_sym.sim.integrators import initial_state
    from flyinghand_sym.sim.mission import load_mission
    from flyinghand_sym.sim.plant import N_INPUT, STATE, build_plant, tick_par

    x = initial_state(params, load_mission())
    x[STATE["v_b_i"]] = [1.0, 0.5, -0.4]
    x[STATE["omega_b"]] = [0.4, -0.3, 0.3]
    x[STATE["dtheta"]] = [1.0, -0.6, 0.4]
    o = np.asarray(build_plant(params).rhs(x, np.zeros(N_INPUT), tick_par(params, attached=0.0))[1]).ravel()
    mp = compare.MujocoPlant(params, x, arm_mass=1e-6)
    mp.set_state(x, o[OUTPUT["p_e_m"]], o[OUTPUT["dp_e_m"]])
    mujoco.mj_energyPos(mp.m, mp.d)
    mujoco.mj_energyVel(mp.m, mp.d)
    r = mp.read()
    ours = compare.mechanical_energy(params, r["p_b"], r["v_b"], r["R_b"], r["w_b"], r["p_e"], r["dp_e"])
    obj = -params.payload.object_mass * params.environment.gravity * mp.d.body("object").xpos[2]
    assert abs(ours) > 1.0
    assert float(np.sum(mp.d.energy)) - obj == pytest.approx(ours, abs=1e-4)


@pytest.mark.slow
def test_export_mjcf_writes_the_model_and_refuses_a_bad_folder(tmp_path):
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "export-mjcf", "--out", str(tmp_path / "mj")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    xml = (tmp_path / "mj" / "flying_hand.xml").read_text()
    mujoco.MjModel.from_xml_string(xml)
    assert "loop closure" in r.stderr
    (tmp_path / "f").write_text("x")
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "export-mjcf", "--out", str(tmp_path / "f")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "not a folder" in r.stderr
    (tmp_path / "theirs").mkdir()
    (tmp_path / "theirs" / "notes.txt").write_text("a user's file")
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "export-mjcf", "--out", str(tmp_path / "theirs")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and "holds files flyinghand did not write (notes.txt)" in r.stderr
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "export-mjcf", "--out", str(tmp_path / "mj2"),
                        "--check", "--duration", "-1"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and r.stderr.strip() == "flyinghand: error: --duration -1: the check flies 0 to 20 s (s)"
    assert not (tmp_path / "mj2").exists()
    assert sorted(p.name for p in (tmp_path / "theirs").iterdir()) == ["notes.txt"]


@pytest.mark.parametrize("text, says", [
    ("[payload]\nobject_mass = 1e-28\n", "payload.object_mass = 1e-28 kg"),
    ("[quadrotor]\ninertia = [1e-20, 0.03, 0.055]\n", "quadrotor.inertia = [1e-20, 0.03, 0.055] kg*m^2"),
    ("[manipulator]\nmass = 1e-28\n", None),
    ("[payload]\ngripper_mass = 1e-28\n", None),
    ("[quadrotor]\nmass = 1e-28\n", None),
])
def test_values_mujoco_refuses_are_one_line_and_exit_2(tmp_path, capsys, text, says):
    """Values the parameter checks accept and MuJoCo does not (a mass below its mjMINVAL, an inertia that
    breaks the triangle inequality): one line naming MuJoCo's reason and the parameters with their values,
    exit 2, nothing written; never MuJoCo's traceback. Where MuJoCo takes them, the model is written."""
    from flyinghand_sym.cli import main

    f = tmp_path / "p.toml"
    f.write_text(text)
    rc = main(["export-mjcf", "--params", str(f), "--out", str(tmp_path / "mj")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc in (0, 2), err
    if rc == 2:
        assert len(err) == 1 and err[0].startswith("flyinghand: error: MuJoCo refuses the model of these parameters")
        assert not (tmp_path / "mj").exists()
    else:
        assert (tmp_path / "mj" / "flying_hand.xml").is_file()
    if says:
        assert rc == 2 and says in err[0], err
