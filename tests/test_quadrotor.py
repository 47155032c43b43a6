"""The quadrotor against independent evaluations: rotor geometry, allocation limits, hover, rigid-body
invariants, finite-difference linearisation, the paper's moment typo, and the SO(3) attitude loop."""

import numpy as np
import pytest
import sympy as sp
from conftest import assert_rel
from conftest import quat_R as _R
from conftest import rk4 as _rk4

from flyinghand_sym.control.impedance import attitude_gains, loop_gains
from flyinghand_sym.control.uav import STATES, attitude_control, stack_mass, uav_control
from flyinghand_sym.frames import rpy_matrix
from flyinghand_sym.models import quadrotor as qm
from flyinghand_sym.numeric.bridge import evaluate, to_casadi


def test_mixer_times_its_inverse_is_identity():
    B = qm.mixer_matrix()
    assert sp.simplify(B * B.inv() - sp.eye(4)) == sp.zeros(4, 4)


def test_each_rotor_gives_the_torque_of_its_position_and_spin(params):
    q = params.quadrotor
    B = np.array(qm.mixer_matrix(q), dtype=float)
    geo = qm.rotor_geometry(q)
    assert list(geo["spin"]) == list(qm.SPIN)       # the list in default.toml is the paper's '+'
    for i, (rx, ry, _) in enumerate(geo["position"]):
        f = 2.5
        force = np.array([0, 0, -f])  # thrust along -z_b
        moment = np.cross([rx, ry, 0.0], force) + np.array([0, 0, qm.SPIN[i] * q.torque_ratio * f])
        col = B[:, i] * f
        assert col[0] == pytest.approx(f)
        assert_rel(col[1:], moment, 1e-15, f"rotor {i + 1}", scale=1e-12)


def _allocate_many(q, W):
    """fh_quad_allocate on the rows of W (n x 4), vectorised through CasADi's map."""
    F = to_casadi(qm.quad_allocate(q)).map(W.shape[0])
    f, sat = F(W.T)
    return np.asarray(f).T, np.asarray(sat).reshape(-1)


def _box_samples(q, rng, n):
    """Rotor thrusts inside the limits: uniform, on the faces, edges and corners of the box."""
    lo, hi = q.min_rotor_thrust, q.max_rotor_thrust
    f = rng.uniform(lo, hi, (n, 4))
    pin = rng.integers(0, 3, (n, 4))             # 0 free, 1 at the minimum, 2 at the maximum
    f = np.where(pin == 1, lo, np.where(pin == 2, hi, f))
    corners = np.array(np.meshgrid(*[[lo, hi]] * 4)).reshape(4, -1).T
    return np.vstack([f, corners])


def test_allocation_is_exact_on_the_feasible_set(params, rng):
    """Every wrench that thrusts within the limits produce comes back exactly, with flag 0 (uniform
    inside, on the limits themselves, and the 16 corners)."""
    q = params.quadrotor
    f = _box_samples(q, rng, 4000)
    B = np.array(qm.mixer_matrix(q), dtype=float)
    got, sat = _allocate_many(q, f @ B.T)
    assert np.all(sat == 0), f"{int(np.sum(sat != 0))} feasible wrenches flagged, e.g. f = {f[np.argmax(sat != 0)]}"
    assert np.max(np.abs(got - f)) < 1e-9
    # the example: the yaw torque is what lifts rotor 4 above its minimum
    g1, s1 = _allocate_many(q, (B @ np.array([2.0, 7.0, 2.0, 1.0]))[None, :])
    assert s1[0] == 0 and g1[0] == pytest.approx([2.0, 7.0, 2.0, 1.0], abs=1e-12)


def _priority_by_lp(q, w):
    """The documented priority solved independently by two linear programs (SciPy's HiGHS): the thrust
    clipped to [4 f_min, 4 f_max]; the largest roll/pitch fraction a in [0, 1] for which some yaw fraction
    b in [0, 1] keeps every rotor within its limits; then the largest b at that a."""
    from scipy.optimize import linprog

    B = np.array(qm.mixer_matrix(q), dtype=float)
    Bi = np.linalg.inv(B)
    lo, hi = q.min_rotor_thrust, q.max_rotor_thrust
    T = min(max(w[0], 4 * lo), 4 * hi)
    f0, frp, fy = Bi @ [T, 0, 0, 0], Bi @ [0, w[1], w[2], 0], Bi @ [0, 0, 0, w[3]]
    A = np.vstack([np.c_[frp, fy], -np.c_[frp, fy]])
    ub = np.concatenate([hi - f0, f0 - lo]) + 1e-12
    r1 = linprog([-1, 0], A_ub=A, b_ub=ub, bounds=[(0, 1), (0, 1)], method="highs")
    a = r1.x[0]
    r2 = linprog([0, -1], A_ub=A, b_ub=ub, bounds=[(a - 1e-10, a), (0, 1)], method="highs")
    return f0 + a * frp + r2.x[1] * fy, a, r2.x[1]


@pytest.mark.slow
def test_allocation_follows_its_priority_against_an_independent_solve(params, rng):
    """Wrenches the rotors cannot give (and some they can): the same priority solved by linear programs."""
    q = params.quadrotor
    n = 1500
    W = np.c_[rng.uniform(0, 5 * q.max_rotor_thrust, n), rng.uniform(-4, 4, (n, 2)), rng.uniform(-0.6, 0.6, n)]
    W[:100, 0] = 4 * q.min_rotor_thrust          # the thrust at the limits themselves
    W[100:200, 0] = 4 * q.max_rotor_thrust
    W[200:300, 3] = 0.0                          # no yaw asked
    got, sat = _allocate_many(q, W)
    B = np.array(qm.mixer_matrix(q), dtype=float)
    for w, f, s in zip(W, got, sat):
        ref, a, b = _priority_by_lp(q, w)
        assert np.max(np.abs(f - ref)) < 1e-6, f"wrench {w}: {f} against the LP's {ref}"
        assert q.min_rotor_thrust - 1e-12 <= f.min() and f.max() <= q.max_rotor_thrust + 1e-12
        assert bool(int(s) & 2) == (a < 1 - 1e-6) or abs(a - (1 - 1e-9)) < 1e-6
        if w[3] != 0 and a > 0:
            assert bool(int(s) & 1) == (b < 1 - 1e-6) or abs(b - 1) < 1e-5
        assert (B @ f)[0] == pytest.approx(min(max(w[0], 4 * q.min_rotor_thrust), 4 * q.max_rotor_thrust), abs=1e-9)


def test_allocation_keeps_thrust_and_gives_up_yaw_first(params):
    q = params.quadrotor
    alloc, mix = qm.quad_allocate(q), qm.quad_mixer(q)
    # a yaw demand too large: thrust and roll/pitch kept, yaw reduced (bit 1)
    w = np.array([20.0, 0.2, -0.1, 2.0])
    r = evaluate(alloc, wrench=w)
    got = evaluate(mix, f=r["f"])["wrench"]
    assert r["saturation"][0] == 1
    assert got[0] == pytest.approx(20.0) and got[1:3] == pytest.approx(w[1:3])
    assert 0 < got[3] < 2.0
    assert np.all(r["f"] >= q.min_rotor_thrust - 1e-12) and np.all(r["f"] <= q.max_rotor_thrust + 1e-12)
    # roll too large as well: yaw dropped entirely, roll scaled, thrust still kept (bits 1 + 2)
    r = evaluate(alloc, wrench=[20.0, 5.0, 0.0, 0.5])
    got = evaluate(mix, f=r["f"])["wrench"]
    assert r["saturation"][0] == 3 and got[0] == pytest.approx(20.0) and got[3] == pytest.approx(0.0, abs=1e-12)
    assert 0 < got[1] < 5.0
    # more thrust than four rotors give: clipped (bit 4)
    r = evaluate(alloc, wrench=[50.0, 0, 0, 0])
    assert int(r["saturation"][0]) & 4 and r["f"] == pytest.approx([q.max_rotor_thrust] * 4)


def test_uav_control_status_1_only_without_a_least_rotor_thrust(params):
    """Free fall asked (u_uav = m g e_z): with the default least rotor thrust the limit keeps 4 f_min upward
    (status 0, limited 1); only with min_rotor_thrust = 0 is there no thrust direction (status 1)."""
    import dataclasses

    q = params.quadrotor
    m, g = q.mass, params.environment.gravity
    # free fall asked through the stiffness: K (p* - p) = (m + m_stack) g e_z makes u_uav - m g e_z = 0
    k = 1.0
    dz = (m + stack_mass(params, 0)) * g / k
    for qq, status, thrust in ((q, 0, 4 * q.min_rotor_thrust), (dataclasses.replace(q, min_rotor_thrust=0.0), 1, 0.0)):
        p = dataclasses.replace(params, quadrotor=qq)
        r = evaluate(uav_control(p), p_b_i=[0, 0, -1], v_b_i=[0, 0, 0], p_ref=[0, 0, -1 + dz], K=[k] * 3, D=[0] * 3,
                     yaw_ref=[0.0], state=[0])
        assert r["status"][0] == status
        if status == 0:
            assert r["thrust"][0] == pytest.approx(thrust, rel=1e-9) and r["limited"][0] == 1


@pytest.mark.parametrize("state", list(STATES))
def test_hover_thrust_is_the_weight_of_the_stack(params, state):
    q = params.quadrotor
    g = loop_gains(params, "uav")
    r = evaluate(uav_control(params), p_b_i=[1, 2, -3], v_b_i=[0, 0, 0], p_ref=[1, 2, -3], K=[g.stiffness] * 3,
                 D=[g.damping] * 3, yaw_ref=[0.4], state=[STATES[state]])
    m = q.mass + stack_mass(params, STATES[state])
    assert r["thrust"][0] == pytest.approx(m * params.environment.gravity, rel=1e-12)
    R = r["R_des"].reshape(3, 3, order="F")
    assert_rel(R, rpy_matrix([0, 0, 0.4]), 1e-12, "level attitude with the yaw setpoint")
    # and the generated dynamics hover with that thrust split evenly and the manipulator's weight
    # the stack's weight, as the manipulator's base force in F_m
    weight = stack_mass(params, STATES[state]) * params.environment.gravity
    weight_m = rpy_matrix(params.mount.rpy_m_b).T @ np.array([0, 0, weight])
    x = evaluate(qm.quad_dynamics(params), p_b_i=[1, 2, -3], v_b_i=[0, 0, 0], q_b_i=[1, 0, 0, 0], omega_b=[0, 0, 0],
                 f=[r["thrust"][0] / 4] * 4, f_man_m=weight_m, M_man_m=np.zeros(3))
    assert np.max(np.abs(x["xdot"][3:6])) < 1e-12


@pytest.mark.slow
def test_free_rotation_conserves_angular_momentum_and_energy(params):
    J = np.diag(params.quadrotor.inertia)
    F = to_casadi(qm.quad_dynamics(params))
    zero3, zero4 = np.zeros(3), np.zeros(4)

    def f(x):
        return np.asarray(F(x[0:3], x[3:6], x[6:10], x[10:13], zero4, zero3, zero3)).reshape(-1)

    w0 = np.array([3.0, -1.0, 2.0])
    x = np.concatenate([zero3, zero3, [1, 0, 0, 0], w0])
    L0, E0 = _R(x[6:10]) @ J @ w0, 0.5 * w0 @ J @ w0
    x = _rk4(f, x, 1e-3, 10000)  # 10 s of tumbling (an intermediate-axis-free case: J_x = J_y)
    w = x[10:13]
    assert np.linalg.norm(_R(x[6:10]) @ J @ w - L0) / np.linalg.norm(L0) < 1e-8
    assert abs(0.5 * w @ J @ w - E0) / E0 < 1e-8
    assert abs(np.linalg.norm(x[6:10]) - 1) < 1e-8


def _rotor_momentum(q, f):
    """The rotors' angular momentum in F_b from the mixer alone: rotor i's reaction torque on the body is
    its yaw coefficient B[3, i] f_i, and the rotor spins the other way: h_i = -sign(B[3, i]) J_r Omega_i z_b."""
    B = np.array(qm.mixer_matrix(q), dtype=float)
    omega = np.sqrt(np.asarray(f) / q.thrust_coefficient)
    return np.array([0.0, 0.0, -q.rotor_inertia * np.sum(np.sign(B[3]) * omega)])


def test_gyroscopic_moment_turns_the_body_the_way_the_rotors_momentum_does(params):
    """Thrusts (9, 0.3, 9, 0.3) N, omega = (1, 0, 0) rad/s, level: domega_y = +2.533 rad/s^2."""
    q = params.quadrotor
    f, w = np.array([9.0, 0.3, 9.0, 0.3]), np.array([1.0, 0.0, 0.0])
    J = np.array(q.inertia)
    x = evaluate(qm.quad_dynamics(params), p_b_i=np.zeros(3), v_b_i=np.zeros(3), q_b_i=[1, 0, 0, 0], omega_b=w, f=f,
                 f_man_m=np.zeros(3), M_man_m=np.zeros(3))["xdot"]
    B = np.array(qm.mixer_matrix(q), dtype=float)
    M = -np.cross(w, J * w) - np.cross(w, _rotor_momentum(q, f)) + B[1:] @ f
    assert_rel(x[10:13], M / J, 1e-12, "omega'")
    assert x[11] == pytest.approx(2.5327, abs=1e-3)


@pytest.mark.slow
def test_body_and_rotors_angular_momentum_balance(params):
    """L = R (J w + h_r) of the body and its spinning rotors changes only by the external moment: the air's
    drag torque on the rotors (M_z of the mixer), integrated; the thrusts pass the c.g. (M_x = M_y = 0)."""
    q = params.quadrotor
    J = np.diag(q.inertia)
    F = to_casadi(qm.quad_dynamics(params))
    f = np.array([7.0, 1.5, 7.0, 1.5])
    B = np.array(qm.mixer_matrix(q), dtype=float)
    Mz = (B @ f)[3]
    h = _rotor_momentum(q, f)
    zero3 = np.zeros(3)

    def rhs(y):
        x = y[:13]
        xd = np.asarray(F(x[0:3], x[3:6], x[6:10], x[10:13], f, zero3, zero3)).reshape(-1)
        return np.concatenate([xd, _R(x[6:10]) @ [0.0, 0.0, Mz]])  # + the impulse of the external moment

    x0 = np.concatenate([zero3, zero3, [1, 0, 0, 0], [4.0, -3.0, 0.5]])
    y = _rk4(rhs, np.concatenate([x0, zero3]), 2e-4, 5000)  # 1 s of tumbling with the rotors spinning
    L0 = J @ x0[10:13] + h
    L1 = _R(y[6:10]) @ (J @ y[10:13] + h) - y[13:16]
    assert np.linalg.norm(L1 - L0) / np.linalg.norm(L0) < 1e-8


@pytest.mark.slow
def test_linearisation_at_hover_matches_finite_differences(params, tmp_path, host_cc):
    """SymPy's Jacobian of (1) at hover against central differences of the generated host C."""
    from conftest import ROOT

    from flyinghand_sym.testing.host import HostLibrary, build_host_library

    lib = HostLibrary(build_host_library(ROOT / "generated" / "c", tmp_path))
    sf = qm.quad_dynamics(params)

    def F(p, v, q, w, f, fm, mm):
        st, out = lib.call(sf, p_b_i=p, v_b_i=v, q_b_i=q, omega_b=w, f=f, f_man_m=fm, M_man_m=mm)
        assert st == 0
        return out["xdot"]
    state = [p.value for p in sf.inputs[:4]]
    xs = sp.Matrix.vstack(*state)
    fh = params.quadrotor.mass * params.environment.gravity / 4
    x0 = np.array([0, 0, -2, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0], float)
    u = ([fh] * 4, np.zeros(3), np.zeros(3))
    # analytic: SymPy's Jacobian of the closed form at hover
    xdot = sf.expanded("xdot")
    sub = {s: v for s, v in zip(list(xs), x0)}
    sub.update({s: fh for s in sf.input("f").value})
    sub.update({s: 0 for s in list(sf.input("f_man_m").value) + list(sf.input("M_man_m").value)})
    A = np.array(xdot.jacobian(xs).xreplace(sub).evalf(), dtype=float)
    h = 1e-6
    An = np.column_stack([(np.asarray(F(*np.split(x0 + h * e, [3, 6, 10]), *u)).reshape(-1)
                           - np.asarray(F(*np.split(x0 - h * e, [3, 6, 10]), *u)).reshape(-1)) / (2 * h)
                          for e in np.eye(13)])
    assert_rel(A, An, 1e-7, "A at hover")
    # a positive roll (about x_b, right side down) tilts the thrust (-z_b) towards +y: d v_y / d q_x = 2 g
    g = params.environment.gravity
    assert A[4, 7] == pytest.approx(2 * g, rel=1e-9)


def test_the_papers_moment_typo_is_not_reproduced(params, rng):
    sf = qm.quad_dynamics(params)
    R_m_b, p_m_b = rpy_matrix(params.mount.rpy_m_b), np.array(params.mount.p_m_b)
    J = np.diag(params.quadrotor.inertia)
    f_man = np.array([1.0, -2.0, 3.0])
    q = np.array([0.9, 0.3, -0.2, 0.1])
    q /= np.linalg.norm(q)
    r = evaluate(sf, p_b_i=np.zeros(3), v_b_i=np.zeros(3), q_b_i=q, omega_b=np.zeros(3), f=np.zeros(4),
                 f_man_m=f_man, M_man_m=np.zeros(3))
    wdot = r["xdot"][10:13]
    assert_rel(J @ wdot, qm.derived_moment_term(R_m_b, f_man, p_m_b), 1e-12, "derived moment")
    paper = qm.paper_moment_term(_R(q), R_m_b, f_man, p_m_b)
    assert np.linalg.norm(J @ wdot - paper) > 0.1 * np.linalg.norm(paper)


@pytest.mark.slow
def test_attitude_loop_converges_from_60_degrees_without_flipping(params, rng):
    q_p = params.quadrotor
    J = np.diag(q_p.inertia)
    K_R, K_w = attitude_gains(params)
    ctrl = to_casadi(attitude_control(params))
    R_des = rpy_matrix([0, 0, 0.3]).reshape(-1, order="F")
    for _ in range(4):
        axis = rng.normal(size=3)
        axis[2] *= 0.2
        axis /= np.linalg.norm(axis)
        ang = np.radians(60)
        q = np.concatenate([[np.cos(ang / 2)], np.sin(ang / 2) * axis])

        def f(x):
            M = np.asarray(ctrl(x[:4], x[4:], R_des, K_R, K_w)[0]).reshape(-1)
            w = x[4:]
            qw, qx, qy, qz = x[:4]
            qd = 0.5 * np.array([-qx * w[0] - qy * w[1] - qz * w[2], qw * w[0] + qy * w[2] - qz * w[1],
                                 qw * w[1] - qx * w[2] + qz * w[0], qw * w[2] + qx * w[1] - qy * w[0]])
            return np.concatenate([qd, np.linalg.solve(J, M - np.cross(w, J @ w))])

        x = np.concatenate([q, np.zeros(3)])
        tilt_max = 0.0
        for _ in range(150):  # 1.5 s
            x = _rk4(f, x, 1e-3, 10)
            tilt = np.degrees(np.arccos(np.clip(_R(x[:4])[2, 2], -1, 1)))
            tilt_max = max(tilt_max, tilt)
        assert tilt_max <= 60.5, "the body z axis moved away from vertical"
        err = np.asarray(ctrl(x[:4], x[4:], R_des, K_R, K_w)[1]).reshape(-1)
        assert np.linalg.norm(err) < 1e-3 and np.linalg.norm(x[4:]) < 1e-2


def _paper_law(params, p, v, p_ref, K, D, state):
    """Paper (6) without a limit, in NumPy: u, F = u - m g e_z, f_p = |F|, b_3 = -F / f_p."""
    q, g = params.quadrotor, params.environment.gravity
    u = -np.asarray(K) * (np.asarray(p) - p_ref) - np.asarray(D) * v - np.array([0, 0, stack_mass(params, state) * g])
    F = u - np.array([0.0, 0.0, q.mass * g])
    return u, F


@pytest.mark.parametrize("err, limited", [([0.3, -0.2, 0.1], 0), ([40.0, 0.0, 0.0], 1), ([3.0, -9.0, 1.0], 1),
                                          ([0.0, 0.0, 60.0], 1), ([5.0, 0.0, 60.0], 1), ([0.0, 0.0, -60.0], 0)])
def test_uav_thrust_vector_is_the_paper_law_inside_the_tilt_cone_and_limited_outside(params, err, limited):
    """Inside the cone (a modest error) the thrust and b_3 are paper (6) itself; a large horizontal error
    gives b_3 at exactly quadrotor.max_tilt from the vertical with the upward part kept; a setpoint far
    below (z down: F_i +z) that would need downward thrust gives the rotors' least thrust 4 f_min, upright
    (within the cone); ``limited`` says which."""
    q = params.quadrotor
    gains = loop_gains(params, "uav")
    K, D = [gains.stiffness] * 3, [gains.damping] * 3
    p, v = np.array([0.0, 0.0, -1.0]), np.array([0.2, -0.1, 0.05])
    p_ref = p + np.asarray(err)
    r = evaluate(uav_control(params), p_b_i=p, v_b_i=v, p_ref=p_ref, K=K, D=D, yaw_ref=[0.3], state=[0])
    u, F = _paper_law(params, p, v, p_ref, K, D, 0)
    assert r["u_uav"] == pytest.approx(u, rel=1e-12) and int(r["limited"][0]) == limited and r["status"][0] == 0
    b3 = r["R_des"].reshape(3, 3, order="F")[:, 2]
    tilt = np.arccos(b3[2])
    if not limited:
        assert r["thrust"][0] == pytest.approx(np.linalg.norm(F), rel=1e-12)
        assert_rel(b3, -F / np.linalg.norm(F), 1e-12, "b_3 of paper (6)")
        return
    up = max(-F[2], 4 * q.min_rotor_thrust)
    assert tilt <= q.max_tilt + 1e-12
    assert r["thrust"][0] * b3[2] == pytest.approx(up, rel=1e-12)          # the upward part
    h = np.hypot(F[0], F[1])
    if h > up * np.tan(q.max_tilt):
        assert tilt == pytest.approx(q.max_tilt, abs=1e-12)
        assert_rel(-b3[:2] / np.linalg.norm(b3[:2]), F[:2] / h, 1e-12, "the horizontal direction kept")


def test_the_loop_registry_is_the_one_list_of_the_loops():
    """``control.impedance.LOOPS`` is the only list of the impedance loops: each has its gains' table, its
    mass and rate keys name real parameters, the notebooks' loops, the board's AVR functions, the sampled
    check of every loop, the simulation's clocks and the verification's results all follow it (a loop added
    in one place only fails here)."""
    import dataclasses

    from flyinghand_sym import tuning
    from flyinghand_sym.control import impedance
    from flyinghand_sym.control.linear import unstable_sampled_loops
    from flyinghand_sym.params import LoopGains, load_params
    from flyinghand_sym.sim.timing import controller_timing

    params = load_params()
    names = [lp.name for lp in impedance.LOOPS]
    assert len(set(names)) == len(names) and set(names) == {f.name for f in dataclasses.fields(params.gains)}
    assert tuning.LOOPS == tuple(names)
    assert all((lp.avr_function is not None) == lp.on_board for lp in impedance.LOOPS)
    for lp in impedance.LOOPS:
        assert impedance.parameter_value(params, lp.mass_key) > 0 and impedance.loop_rate(params, lp.name) > 0
        assert tuning.loop_mass(params, lp.name)[1] == lp.mass_unit
    _, _, every = controller_timing(params)
    assert set(every) == {lp.clock for lp in impedance.LOOPS}
    # the sampled check covers every loop: each one made unstable in turn is named
    for lp in impedance.LOOPS:
        fast = dataclasses.replace(params.gains, **{lp.name: LoopGains(1e5, 0.7)})
        lines = unstable_sampled_loops(dataclasses.replace(params, gains=fast))
        assert len(lines) == 1 and f"gains.{lp.name}." in lines[0], (lp.name, lines)
