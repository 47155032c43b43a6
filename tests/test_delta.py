"""The delta model against independent evaluations: round trips, the raw constraint, finite
differences, virtual work, and Newton's law for the forward dynamics."""

import numpy as np
import pytest
from conftest import assert_rel

from flyinghand_sym.control.manipulator import manipulator_control
from flyinghand_sym.models import delta as dm
from flyinghand_sym.numeric.bridge import evaluate
from flyinghand_sym.workspace import Delta, UnreachableError, sample_workspace


def _raw_constraint(d, p, theta):
    """|p + r u_k - elbow_k| - L_f per arm, straight from DESIGN.md's convention (NumPy)."""
    out = []
    for k in range(3):
        phi = 2 * np.pi * k / 3
        u = np.array([np.cos(phi), np.sin(phi), 0.0])
        e_z = np.array([0, 0, 1.0])
        elbow = (d.base_radius + d.upper_arm * np.cos(theta[k])) * u + d.upper_arm * np.sin(theta[k]) * e_z
        out.append(np.linalg.norm(p + d.effector_radius * u - elbow) - d.forearm)
    return np.array(out)


def _box_grid(params, n=5):
    home = np.array(params.manipulator.home)
    ax = [np.linspace(-0.025, 0.025, n), np.linspace(-0.025, 0.025, n), np.linspace(-0.06, 0.06, n)]
    return np.array(np.meshgrid(*ax, indexing="ij")).reshape(3, -1).T + home


def test_stroke_box_is_in_the_workspace(params):
    """The paper's stroke (120 mm forward, 50 mm in height) fits: every box point is reachable within
    the joint stops and away from singularities."""
    delta = Delta(params.manipulator)
    for p in _box_grid(params):
        th = delta.ik(p)
        par, ser = delta.singularity(th)
        assert abs(par) > 0.1 and abs(ser) > 0.01


def test_fk_of_ik_is_identity_and_closes_the_loops(params):
    delta = Delta(params.manipulator)
    for p in _box_grid(params):
        th = delta.ik(p)
        assert np.max(np.abs(_raw_constraint(params.manipulator, p, th))) < 1e-13
        assert_rel(delta.fk(th), p, 1e-12, "FK(IK(p))")


def test_ik_of_fk_is_identity_elbow_out(params, rng):
    d = params.manipulator
    delta = Delta(d)
    ws = sample_workspace(d, per_axis=9)
    idx = rng.choice(len(ws.theta), 200, replace=False)
    n_out = 0
    for th in ws.theta[idx]:
        p = delta.fk(th)
        assert np.max(np.abs(_raw_constraint(d, p, th))) < 1e-13
        assert p[2] > 0  # the working-side FK branch
        r = evaluate(dm.delta_ik(d), p_e_m=p)
        # IK lands on a configuration that reaches p (status 2 when its elbow-out root is beyond a stop
        # while this theta, elbow-in somewhere, is not) ...
        assert r["status"][0] in (0, 2)
        assert np.max(np.abs(_raw_constraint(d, p, r["theta"]))) < 1e-12
        # ... and it is theta itself whenever theta is elbow-out (the other root 2 alpha - theta has the
        # smaller cosine, alpha = atan2(B, A) of that arm's equation)
        other = []
        for k in range(3):
            phi = 2 * np.pi * k / 3
            u = np.array([np.cos(phi), np.sin(phi), 0])
            c = p + (d.effector_radius - d.base_radius) * u
            other.append(2 * np.arctan2(c[2], c @ u) - th[k])
        if np.all(np.cos(th) > np.cos(other) + 1e-9):
            n_out += 1
            assert r["status"][0] == 0
            assert_rel(r["theta"], th, 1e-10, "IK(FK(theta))", scale=1.0)
    assert n_out >= 30


def test_ik_picks_the_elbow_out_root(params):
    d = params.manipulator
    p = np.array([0.01, -0.015, 0.13])
    th = Delta(d).ik(p)
    for k in range(3):
        # both roots of A cos + B sin = C: the chosen one has the larger cos
        phi = 2 * np.pi * k / 3
        u = np.array([np.cos(phi), np.sin(phi), 0])
        c = p + (d.effector_radius - d.base_radius) * u
        A, B = c @ u, c[2]
        C = (c @ c + d.upper_arm ** 2 - d.forearm ** 2) / (2 * d.upper_arm)
        roots = np.arctan2(B, A) + np.array([1, -1]) * np.arccos(C / np.hypot(A, B))
        assert np.cos(th[k]) == pytest.approx(np.max(np.cos(roots)), abs=1e-12)


def test_jacobian_against_central_differences(params, rng):
    delta = Delta(params.manipulator)
    for p in _box_grid(params, 3):
        th = delta.ik(p)
        J = delta.jacobian(th)
        h = 1e-6
        Jn = np.column_stack([(delta.fk(th + h * e) - delta.fk(th - h * e)) / (2 * h) for e in np.eye(3)])
        assert_rel(J, Jn, 1e-8, "J vs finite differences")


def test_torques_satisfy_virtual_work(params, rng):
    """tau from the controller and the force it applies: tau . dtheta = f . dp for small motions."""
    d = params.manipulator
    sf = manipulator_control(params)
    delta = Delta(d)
    for _ in range(10):
        p = np.array(d.home) + rng.uniform(-0.02, 0.02, 3)
        th = delta.ik(p)
        r = evaluate(sf, theta=th, dtheta=np.zeros(3), p_ref=np.array(d.home), K=[50, 80, 120], D=[1, 2, 3],
                     g_m=[0, 0, 0], a_m=[0, 0, 0], omega_m=[0, 0, 0], domega_m=[0, 0, 0], m_payload=0.0)
        f = -np.array([50, 80, 120]) * (p - np.array(d.home))  # static, no gravity: f_act = u
        for e in np.eye(3):
            h = 1e-6
            dp = (delta.fk(th + h * e) - delta.fk(th - h * e)) / (2 * h)
            assert r["tau"] @ e == pytest.approx(f @ dp, rel=1e-6, abs=1e-12)


def test_unreachable_and_no_assembly_raise_clear_errors(params):
    import dataclasses

    delta = Delta(params.manipulator)
    with pytest.raises(UnreachableError, match=r"p_e_m = \[0, 0, 0.5\] m is out of the delta's reach"):
        delta.ik([0, 0, 0.5])
    short = Delta(dataclasses.replace(params.manipulator, forearm=0.11))
    with pytest.raises(UnreachableError, match="no assembly"):
        short.fk([1.57, -1.0, -1.0])
    # within reach of the arms but beyond a joint stop (needs 0.93 rad, stop at 0.3 rad)
    stopped = Delta(dataclasses.replace(params.manipulator, theta_max=0.3))
    with pytest.raises(UnreachableError, match=r"beyond the joint stops \[-1.047, 0.3\] rad"):
        stopped.ik([0.0, 0.0, 0.2])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_input_is_a_clear_error_not_a_nan_result(params, bad):
    """The model's compares are false on NaN, so its status would say 0 and the result be NaN: the
    numeric face refuses the input instead, naming it."""
    delta = Delta(params.manipulator)
    for call, name, v in ((delta.ik, "p_e_m", [0.0, bad, 0.12]), (delta.fk, "theta", [bad, 0.0, 0.0]),
                          (delta.jacobian, "theta", [0.0, 0.0, bad]), (delta.singularity, "theta", [bad, 0, 0])):
        with pytest.raises(ValueError, match=rf"^{name} = \[.*\] (m|rad): must be 3 finite numbers$"):
            call(v)


def test_singularity_status_in_jacobian(params):
    d = params.manipulator
    # search along a line for a parallel singularity (det A changes sign)
    sg = dm.delta_singularity(d)
    ths = np.linspace(-1.5, 1.5, 301)
    vals = [evaluate(sg, theta=[t, t, t]) for t in ths]
    ok = [(t, v["parallel"][0]) for t, v in zip(ths, vals) if v["status"][0] == 0]
    small = min(ok, key=lambda tv: abs(tv[1]))
    r = evaluate(dm.delta_jacobian(d), theta=[small[0]] * 3)
    if abs(small[1]) < d.singularity_tolerance:
        assert r["status"][0] == 2
    far = max(ok, key=lambda tv: abs(tv[1]))
    assert evaluate(dm.delta_jacobian(d), theta=[far[0]] * 3)["status"][0] == 0


def test_forward_dynamics_obeys_newton(params, rng):
    """(m + m_pl)(p'' + a_base) = J^-T tau + (m + m_pl) g + f_ext with p'' from theta'' by finite
    differences of the Jacobian (J'' theta' term) - an evaluation independent of the closed form."""
    d = params.manipulator
    fd = dm.delta_forward_dynamics(params)
    delta = Delta(d)
    m_pl = 0.07
    for _ in range(5):
        th = delta.ik(np.array(d.home) + rng.uniform(-0.02, 0.02, 3))
        dth, tau = rng.normal(0, 1.0, 3), rng.normal(0, 0.3, 3)
        g, am, w, dw, fe = (rng.normal(0, s, 3) for s in (5.0, 1.0, 0.5, 0.5, 0.2))
        r = evaluate(fd, theta=th, dtheta=dth, tau=tau, g_m=g, a_m=am, omega_m=w, domega_m=dw,
                     m_payload=m_pl, f_ext=fe)
        J = delta.jacobian(th)
        h = 1e-6
        Jdot = (delta.jacobian(th + h * dth) - delta.jacobian(th - h * dth)) / (2 * h)
        p, dp = delta.fk(th), J @ dth
        ddp = J @ r["ddtheta"] + Jdot @ dth
        a_base = am + np.cross(dw, p) + np.cross(w, np.cross(w, p)) + 2 * np.cross(w, dp)
        f_act = np.linalg.solve(J.T, tau)
        mt = d.mass + m_pl
        assert_rel(mt * (ddp + a_base), f_act + mt * g + fe, 1e-6, "Newton")
        assert_rel(r["f_act"], f_act, 1e-9, "f_act = J^-T tau")


def test_base_wrench_is_minus_actuator_force_and_moment_is_p_cross_f(params, rng):
    m = params.manipulator.mass
    sf = dm.delta_base_wrench(params)
    p, dp, ddp, g, am, w, dw, fe, Me = (rng.normal(0, 1, 3) for _ in range(9))
    r = evaluate(sf, p_e_m=p, dp_e_m=dp, ddp_e_m=ddp, g_m=g, a_m=am, omega_m=w, domega_m=dw, f_ext=fe, M_ext=Me)
    a_base = am + np.cross(dw, p) + np.cross(w, np.cross(w, p)) + 2 * np.cross(w, dp)
    f_act = m * (ddp + a_base) - m * g - fe
    assert_rel(r["f_man_m"], -f_act, 1e-13, "f_man_m")
    assert_rel(r["M_man_m"], np.cross(p, -f_act) + Me, 1e-13, "M_man_m")
    # the paper's printed order f x p has the opposite sign: the derivation must not reproduce it
    assert np.max(np.abs(r["M_man_m"] - (np.cross(-f_act, p) + Me))) > 1e-3


def test_controller_cancels_eta_at_rest_and_holds_weight(params):
    """At p = p*, p' = 0 on a level base the motors hold exactly the weight of effector and payload."""
    d = params.manipulator
    delta = Delta(d)
    th = delta.ik(d.home)
    g = np.array([-9.81, 0, 0])
    m_pl = 0.1
    r = evaluate(manipulator_control(params), theta=th, dtheta=np.zeros(3), p_ref=np.array(d.home), K=[100] * 3,
                 D=[7] * 3, g_m=g, a_m=np.zeros(3), omega_m=np.zeros(3), domega_m=np.zeros(3), m_payload=m_pl)
    J = delta.jacobian(th)
    assert_rel(r["tau"], J.T @ (-(d.mass + m_pl) * g), 1e-12, "holding torque")
    assert r["status"][0] == 0 and r["saturated"][0] == 0


def test_controller_force_is_the_papers_law_minus_eta(params):
    """The grouped force in the controller equals u_man - eta_man of control.impedance/models.delta."""
    import sympy as sp

    from flyinghand_sym.control.impedance import impedance_law
    from flyinghand_sym.frames import vec

    sf = manipulator_control(params)
    defs = dict(sf.intermediates)
    sym = {s.name: s for s in defs}
    p = sp.Matrix([sym["mc_px"], sym["mc_py"], sym["mc_pz"]])
    dp = sp.Matrix([sym[f"mc_dp{i}"] for i in range(3)])
    keep = set(p) | set(dp)
    f = sp.Matrix([sym[f"mc_f{i}"] for i in range(3)])
    for s, e in reversed(sf.intermediates):  # substitute everything but p and p'
        if s not in keep:
            f = f.xreplace({s: e})
    m_pl = sp.Symbol("m_payload", real=True)
    expected = impedance_law(p, dp, vec("p_ref"), vec("K"), vec("D"), m_pl * vec("g_m")) - dm.eta_man(
        dm.num(params.manipulator.mass), p, dp, vec("g_m"), vec("a_m"), vec("omega_m"), vec("domega_m"))
    assert sp.simplify(sp.expand(f - expected)) == sp.zeros(3, 1)
