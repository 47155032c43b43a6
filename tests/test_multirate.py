"""The flight firmware's multi-rate manipulator law (``fh_manipulator_kinematics`` in the background,
``fh_manipulator_impedance`` every tick) against the single-rate law it replaces on the board, and the lifted
sampled-data analysis of ``verify`` against a step-by-step run of the nonlinear loop."""

import dataclasses

import numpy as np
import pytest

from flyinghand_sym.codegen.generate import representative_vectors
from flyinghand_sym.control.impedance import loop_gains
from flyinghand_sym.control.manipulator import manipulator_control, manipulator_impedance, manipulator_kinematics
from flyinghand_sym.frames import hover_gravity_m
from flyinghand_sym.models import delta as dm
from flyinghand_sym.numeric.bridge import evaluate, to_casadi
from flyinghand_sym.params import ParameterError, load_params
from flyinghand_sym.verify.manipulator import _sampled_joint_loop, lifted_maps, multirate_sweep

MOTION = ("g_m", "a_m", "omega_m", "domega_m", "m_payload")


def _core(params, v, theta_k):
    return evaluate(manipulator_kinematics(params), theta=theta_k, dtheta=v["dtheta"], **{n: v[n] for n in MOTION})


def _fast(params, v, theta_k, k):
    return evaluate(manipulator_impedance(params), theta=v["theta"], dtheta=v["dtheta"], p_ref=v["p_ref"], K=v["K"],
                    D=v["D"], theta_k=theta_k, p_k=k["p_k"], J_k=k["J_k"], ff=k["ff"])


def test_at_its_sample_the_multirate_law_is_the_single_rate_law(params):
    """theta = theta_k: the two halves give fh_manipulator_control's torques, position and rate exactly,
    with a moving base (a_m, omega_m, domega_m) and the payload's feed-forward."""
    sf = manipulator_control(params)
    for v in representative_vectors(params, sf, 8):
        ref = evaluate(sf, **v)
        k = _core(params, v, v["theta"])
        out = _fast(params, v, v["theta"], k)
        assert k["status"][0] == ref["status"][0] == 0
        for name in ("tau", "p_e_m", "dp_e_m"):
            np.testing.assert_allclose(out[name], ref[name], rtol=0, atol=1e-12 * (1 + np.max(np.abs(ref[name]))))
        np.testing.assert_allclose(k["p_k"], ref["p_e_m"], atol=1e-15)


def test_away_from_its_sample_the_position_is_second_order_and_the_torque_first_order(params):
    """p = p_k + J_k (theta - theta_k) is the FK to second order in theta - theta_k (the error quarters when the
    offset halves); J_k^T f is J(theta)^T f to first order (halves); the FK's own J_k (finite differences)."""
    sf = manipulator_control(params)
    v = representative_vectors(params, sf, 1)[0]
    ref = evaluate(sf, **v)
    step = np.array([1.0, -0.6, 0.8])
    err_p, err_t = [], []
    for e in (8e-3, 4e-3, 2e-3):
        k = _core(params, v, v["theta"] - e * step)
        out = _fast(params, v, v["theta"] - e * step, k)
        err_p.append(np.max(np.abs(out["p_e_m"] - ref["p_e_m"])))
        err_t.append(np.max(np.abs(out["tau"] - ref["tau"])))
    for a, b in zip(err_p, err_p[1:]):
        assert 3.6 < a / b < 4.4
    for a, b in zip(err_t, err_t[1:]):
        assert 1.8 < a / b < 2.2
    fk = dm.delta_fk(params.manipulator)
    k = _core(params, v, v["theta"])
    J = np.array(k["J_k"]).reshape(3, 3)
    h = 1e-6
    for j in range(3):
        d = np.zeros(3)
        d[j] = h
        col = (evaluate(fk, theta=v["theta"] + d)["p_e_m"] - evaluate(fk, theta=v["theta"] - d)["p_e_m"]) / (2 * h)
        np.testing.assert_allclose(J[:, j], col, rtol=1e-6, atol=1e-9)


def test_the_core_runs_at_most_at_kinematics_rate(tmp_path):
    """Every ceil(loop_rate / kinematics_rate) ticks: 2 at 250 Hz, 4 at 500 Hz, every tick at or below the
    core's rate, and a core rate that does not divide the loop's rounds down (400 Hz: every 4 ticks, 100 Hz)."""
    def fw(text):
        f = tmp_path / "p.toml"
        f.write_text("[firmware]\n" + text)
        return load_params(f).firmware
    assert fw("").core_ticks() == 2
    assert fw("loop_rate = 500.0\n").core_ticks() == 4
    assert fw("loop_rate = 100.0\n").core_ticks() == 1
    assert fw("loop_rate = 125.0\n").core_ticks() == 1
    assert fw("loop_rate = 400.0\n").core_ticks() == 4
    assert fw("loop_rate = 500.0\nkinematics_rate = 50.0\n").core_ticks() == 10
    with pytest.raises(ParameterError, match="firmware.kinematics_rate"):
        fw("kinematics_rate = 0.0\n")


def test_without_gravity_the_lifted_analysis_is_the_single_rate_one(params):
    """No load on the arms and no base motion: the torques do not depend on the core's sample to first order
    (f = 0 at rest), so the multi-rate loop's spectral radius is the single-rate loop's, whatever the core's
    rate."""
    p = dataclasses.replace(params, environment=dataclasses.replace(params.environment, gravity=0.0),
                            firmware=dataclasses.replace(params.firmware, kinematics_rate=25.0))
    r = multirate_sweep(p, 4, np.random.default_rng(1))
    assert r["core_ticks"] == 10
    assert r["max_difference"] < 1e-9
    assert r["stable"]


def _nonlinear_core_period(params, theta0, K, D):
    """The firmware's loop as it runs, step by step (RK4, 20 steps a sample) on the nonlinear delta dynamics and
    the generated laws: the map over one core period, with its state (plant, readings, filtered rates, the
    core in use and the one handed over) in a flat vector."""
    fw = params.firmware
    T, a = 1.0 / fw.loop_rate, fw.rate_filter
    N = int(round(fw.loop_rate / fw.kinematics_rate))
    g_m = hover_gravity_m(params.mount.rpy_m_b, params.environment.gravity)
    m_pl = params.payload.gripper_mass
    mk, mi = to_casadi(manipulator_kinematics(params)), to_casadi(manipulator_impedance(params))
    fd = to_casadi(dm.delta_forward_dynamics(params))
    z3 = np.zeros(3)
    p_ref = np.asarray(evaluate(dm.delta_fk(params.manipulator), theta=theta0)["p_e_m"])

    def acc(th, dth, tau):
        return np.asarray(fd(th, dth, tau, g_m, z3, z3, z3, m_pl, z3)[0]).ravel()

    def run(z):
        th, dth, rs, rp, e = z[0:3], z[3:6], z[6:9], z[9:12], z[12:15]
        act, pend = z[15:21], z[21:27]
        for j in range(N):
            reading = rs
            rate = e + a * ((reading - rp) / T - e)
            if j == 0:
                act, pend = pend, np.concatenate([reading, rate])
            k = [np.asarray(v).ravel() for v in mk(act[:3], act[3:], g_m, z3, z3, z3, m_pl)]
            tau = np.asarray(mi(reading, rate, p_ref, K, D, act[:3], k[0], k[1], k[2])[0]).ravel()
            rs, rp, e = th.copy(), reading, rate
            h = T / 20
            for _ in range(20):
                k1 = (dth, acc(th, dth, tau))
                k2 = (dth + h / 2 * k1[1], acc(th + h / 2 * k1[0], dth + h / 2 * k1[1], tau))
                k3 = (dth + h / 2 * k2[1], acc(th + h / 2 * k2[0], dth + h / 2 * k2[1], tau))
                k4 = (dth + h * k3[1], acc(th + h * k3[0], dth + h * k3[1], tau))
                th = th + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
                dth = dth + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        return np.concatenate([th, dth, rs, rp, e, act, pend])

    z0 = np.concatenate([theta0, z3, theta0, theta0, z3, theta0, z3, theta0, z3])
    return run, z0


@pytest.mark.slow
@pytest.mark.parametrize("rate", [125.0, 25.0])
def test_the_lifted_analysis_is_the_nonlinear_loop_linearised(params, rate):
    """The spectral radius over a core period from verify's lifted model equals that of the step-by-step
    nonlinear loop (finite differences of its map over a core period at rest) at the fastest gains' corner,
    at the default core rate and at a tenth of the loop rate."""
    p = dataclasses.replace(params, firmware=dataclasses.replace(params.firmware, kinematics_rate=rate))
    g = loop_gains(p, "manipulator")
    K = np.full(3, g.stiffness * p.firmware.gain_max_factor)
    D = np.full(3, g.damping * p.firmware.gain_min_factor)
    theta0 = np.asarray(evaluate(dm.delta_ik(p.manipulator), p_e_m=np.asarray(p.manipulator.home)
                                 + [0.01, -0.005, 0.02])["theta"])
    run, z0 = _nonlinear_core_period(p, theta0, K, D)
    h = 1e-6
    Jz = np.column_stack([(run(z0 + h * e) - run(z0 - h * e)) / (2 * h) for e in np.eye(z0.size)])
    rho_nl = max(abs(np.linalg.eigvals(Jz)))
    # verify's lifted model at the same point and gains
    fw = p.firmware
    N = fw.core_ticks()
    p_ref = evaluate(dm.delta_fk(p.manipulator), theta=theta0)["p_e_m"]
    lm = lifted_maps(p)(theta0, p_ref, K, D)
    rho_lift = max(abs(np.linalg.eigvals(lm["multirate"])))
    assert abs(rho_lift - rho_nl) < 2e-3 * rho_nl, (rho_lift, rho_nl)
    # and a core taken a period early (no hand-over delay) is a different loop: the test tells them apart
    q = lm["parts"]
    swapped = _sampled_joint_loop(q["Phi"], q["Gam"], q["T"], q["rate_filter"], q["G_th"] + q["G_k"],
                                  q["G_v"] + q["G_kd"])
    assert abs(max(abs(np.linalg.eigvals(swapped))) ** N - rho_nl) > 10 * abs(rho_lift - rho_nl)
