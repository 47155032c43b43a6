"""Laws that hold whatever the formulas: action = -reaction at the hand-object interface and at the
manipulator's base, the power balance of the gripper with its contacts and of the manipulator, and the
momentum balance of the whole coupled plant. Each reference is computed here from rigid-body kinematics
(finite differences of the bodies' poses), not from the SymPy expressions the code was generated from.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import assert_rel

from flyinghand_sym.models import contact as cm
from flyinghand_sym.models import delta as dm
from flyinghand_sym.models import gripper as gm
from flyinghand_sym.numeric.bridge import evaluate, to_casadi
from flyinghand_sym.workspace import Delta


def _rot(axis, angle):
    """Rodrigues: rotation by ``angle`` (rad) about the unit ``axis``."""
    a = np.asarray(axis, float)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


MIXED = """[[gripper.fingers]]
angle = 0.0
lengths = [0.09]
pulleys = [0.012]
springs = [0.01]
[[gripper.fingers]]
angle = 120.0
[[gripper.fingers]]
angle = 240.0
lengths = [0.035, 0.03, 0.025]
pulleys = [0.012, 0.006, 0.003]
springs = [0.01, 0.012, 0.014]
"""


@pytest.fixture(scope="module", params=["paper", "four_finger", "mixed"])
def hand(request):
    """The paper's hand, examples/four_finger_gripper.toml (four fingers of three phalanges), and one of a
    single-phalanx, a two-phalanx and a three-phalanx finger."""
    from conftest import ROOT

    from flyinghand_sym.params import load_params, params_from_toml

    if request.param == "paper":
        return load_params()
    if request.param == "four_finger":
        return load_params(ROOT / "examples" / "four_finger_gripper.toml")
    return params_from_toml(MIXED, "mixed")


def _fingers(params):
    """Each finger's base point b_k, joint axis a_k (closing positive) and phalanx lengths, from the parameter
    file's angles and lengths (not the models' own)."""
    from flyinghand_sym.params import finger_phalanges

    gp = params.gripper
    out = []
    for f in gp.fingers:
        a = np.radians(f.angle)
        u = np.array([np.cos(a), np.sin(a), 0.0])
        out.append((gp.finger_base_radius * u, np.cross(u, [0.0, 0.0, 1.0]),
                    [ph[0] for ph in finger_phalanges(gp, f)]))
    return out


def _contact_of(params):
    """(finger, phalanx) of each contact but the palm, in the contacts' order."""
    return [(k, i) for k, (_, _, ls) in enumerate(_fingers(params)) for i in range(len(ls))]


def _phalanx_point_velocity(params, q, dq, k, i, p, h=1e-7):
    """Velocity (F_e, m/s) of the material point of finger k's phalanx i that is at p now: the phalanx as a
    rigid body turned about its joints, the point carried along, differentiated in time numerically."""
    b, a, lengths = _fingers(params)[k]
    ez = np.array([0.0, 0.0, 1.0])
    j0 = sum(len(f[2]) for f in _fingers(params)[:k])

    def pose(qq):
        o, R = b, np.eye(3)
        for m in range(i + 1):
            R = _rot(a, sum(qq[j0:j0 + m + 1]))
            if m < i:
                o = o + lengths[m] * R @ ez
        return o, R

    o0, R0 = pose(q)
    r = R0.T @ (p - o0)  # the material point in the phalanx's own frame
    op, Rp = pose(q + h * dq)
    om, Rm = pose(q - h * dq)
    return ((op + Rp @ r) - (om + Rm @ r)) / (2 * h)


def _loaded_states(params, rng, n):
    """Moving states with loaded contacts, the object sliding and turning: the closed grasp of the closing
    statics (its phalanges loaded, the object pressed a little further in) and, every third, the object
    pressed on the palm between open fingers."""
    from flyinghand_sym.numeric.grasp import default_grasp

    R = params.object.radius
    q_c = default_grasp(params)["closing"]["q"]
    nj, nc = len(q_c), len(q_c) + 1
    for i in range(n):
        if i % 3 == 2:
            q, c = rng.normal(0, 0.01, nj), np.r_[rng.normal(0, 1e-3, 2), R - 3e-4 + rng.normal(0, 1e-4)]
        else:
            q, c = q_c + rng.normal(0, 0.005, nj), np.array([0, 0, R + 5e-4]) + rng.normal(0, 2e-4, 3)
        yield dict(s=[0.02 + rng.uniform(0, 0.002)], ds=[rng.normal(0, 0.05)], q=q, dq=rng.normal(0, 0.5, nj),
                   tau_m=[rng.normal(0.2, 0.05)], c_o=c, dc_o=rng.normal(0, 0.02, 3), w_o=rng.normal(0, 1.0, 3),
                   z=rng.normal(0, 5e-5, 3 * nc))


def test_hand_reaction_is_the_opposite_of_the_object_wrench(params, hand, rng):
    """Newton's third law at the grasp (paper (3)), on every hand: the moment of the object on the hand about
    the F_e origin is -(M_obj + c_o x f_obj), friction included."""
    sf = gm.gripper_dynamics(hand)
    if hand == params:
        r = evaluate(sf, s=[0.01], ds=[0], q=[0.9, 0.7] * 3, dq=np.zeros(6), tau_m=[0], c_o=[0, 0, 0.067],
                     dc_o=[0.01, 0, 0], w_o=np.zeros(3), z=np.zeros(21))
        assert_rel(r["M_hand"], -(r["M_obj"] + np.cross([0, 0, 0.067], r["f_obj"])), 1e-12, "M_hand", scale=1e-9)
        assert abs(r["M_hand"][1]) > 1e-3  # friction included: the sliding object loads the hand
    for st in _loaded_states(hand, rng, 20):
        r = evaluate(sf, **st)
        assert np.count_nonzero(r["f_n"]) >= 1
        ref = -(r["M_obj"] + np.cross(st["c_o"], r["f_obj"]))
        assert_rel(r["M_hand"], ref, 1e-12, "M_hand = -(M_obj + c x f_obj)", scale=1e-9)


def _tangents(n):
    """Two unit vectors completing the unit normal n to a right-handed frame (t1, t2, n)."""
    t1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def test_gripper_power_balance_with_its_contacts(hand, rng):
    """Motor power - power given to the object = dE/dt + dissipation, on every hand, E the actuator's and the
    fingers' kinetic energy, the tendon's, the springs', the contacts' potential energy and the bristles'
    sigma_0 |z|^2 / 2; the dissipation of the joints, of Hunt-Crossley's damping and of friction,
    F_i . v_t,i - sigma_0 z_i . z'_i at each contact, with F_i from the single-contact law
    (``fh_contact_force``) at the sliding velocity of the phalanges' material points over the object's
    surface (rigid-body kinematics of the parameter file's fingers). Each contact's friction dissipates
    (D_i >= 0)."""
    from flyinghand_sym.numeric.grasp import default_grasp
    from flyinghand_sym.params import finger_phalanges

    params = hand
    gp, cp = params.gripper, params.contact
    sf, st_sf = gm.gripper_dynamics(params), gm.gripper_statics(params)
    one = cm.contact_force(cp)
    n_hc, s0 = cp.exponent, cp.bristle_stiffness
    phal = [finger_phalanges(gp, f) for f in gp.fingers]
    pulleys = np.array([r for ph in phal for _, r, _ in ph])
    springs = np.array([k for ph in phal for _, _, k in ph])
    where = _contact_of(params)
    nc = len(where) + 1
    loaded = np.zeros(nc, int)
    for st in _loaded_states(params, rng, 24):
        r = evaluate(sf, **st)
        q, dq, c, dc, w_o, z = st["q"], st["dq"], st["c_o"], st["dc_o"], st["w_o"], st["z"]
        h = 1e-7
        pen = r["penetration"]
        pen_rate = (evaluate(st_sf, q=q + h * dq, tension=[0], c_o=c + h * dc)["penetration"]
                    - evaluate(st_sf, q=q - h * dq, tension=[0], c_o=c - h * dc)["penetration"]) / (2 * h)
        geo = evaluate(st_sf, q=q, tension=[0], c_o=c)
        T = r["tension"][0]
        exc_rate = np.sum(pulleys * dq) / len(phal)         # the mean of the fingers' sum_i r_i q_i'

        dE = (gp.actuator_mass * st["ds"][0] * r["dds"][0] + gp.phalanx_inertia * dq @ r["ddq"]
              + (T * (st["ds"][0] - exc_rate) if T > 0 else 0.0)
              + np.sum(springs * q * dq)
              + np.sum(cp.stiffness * np.maximum(pen, 0) ** n_hc * pen_rate)
              + s0 * z @ r["dz"])
        P_motor = st["tau_m"][0] / gp.motor_pulley * st["ds"][0]
        P_obj = r["f_obj"] @ dc + r["M_obj"] @ w_o
        D = gp.joint_damping * dq @ dq
        for i in range(nc):
            zi, dzi = z[3 * i:3 * i + 3], r["dz"][3 * i:3 * i + 3]
            if pen[i] <= 0:  # open: no force, the bristle relaxes
                D_i = -s0 * zi @ dzi
                assert D_i >= 0
                D += D_i
                continue
            p_i, n_i = geo["p_contact"][3 * i:3 * i + 3], geo["n_contact"][3 * i:3 * i + 3]
            v_h = (np.zeros(3) if i == nc - 1 else _phalanx_point_velocity(params, q, dq, *where[i], p_i))
            v_rel = v_h - (dc + np.cross(w_o, p_i - c))
            rate = n_i @ v_rel if i < nc - 1 else pen_rate[i]
            v_t = v_rel - (n_i @ v_rel) * n_i
            t1, t2 = _tangents(n_i)
            law = evaluate(one, penetration=[pen[i]], penetration_rate=[rate], v_t=[v_t @ t1, v_t @ t2],
                           z=[zi @ t1, zi @ t2])
            fn = r["f_n"][i]
            assert law["f_c"][2] == pytest.approx(fn, rel=1e-9, abs=1e-12)
            F_i = law["f_c"][0] * t1 + law["f_c"][1] * t2
            D += (fn - cp.stiffness * pen[i] ** n_hc) * rate
            D_i = F_i @ v_t - s0 * zi @ dzi
            assert D_i >= -1e-9 * (abs(F_i @ v_t) + 1e-12), f"contact {i}: friction gives power {D_i:.3g} W"
            D += D_i
        scale = abs(P_motor) + abs(P_obj) + abs(D) + abs(dE)
        assert abs(P_motor - P_obj - dE - D) < 1e-6 * scale, (P_motor, P_obj, dE, D)
        loaded += pen > 0
    grasped = default_grasp(params)["in_contact"]
    grasped[-1] = True                                      # the palm: the object pressed on it
    assert np.all(loaded[grasped] >= 8), f"contacts loaded in {loaded.tolist()} of 24 states"


def test_manipulator_power_balance(params, rng):
    """On a fixed base: tau . theta' + (m g + f_ext) . p' = d/dt (m |p'|^2 / 2), along a trajectory of the
    generated forward dynamics, with p from the workspace's forward kinematics."""
    d = params.manipulator
    fd = to_casadi(dm.delta_forward_dynamics(params))
    delta = Delta(d)
    m_pl = 0.07
    m = d.mass + m_pl
    g, fe = np.array([0.3, -0.2, 9.81]), np.array([0.2, -0.1, 0.3])
    z3 = np.zeros(3)
    for _ in range(3):
        th = delta.ik(np.array(d.home) + rng.uniform(-0.01, 0.01, 3))
        x = np.concatenate([th, rng.normal(0, 0.5, 3)])
        tau = rng.normal(0, 0.2, 3)

        def rhs(x):
            dd = np.asarray(fd(x[:3], x[3:], tau, g, z3, z3, z3, m_pl, fe)[0]).reshape(-1)
            return np.concatenate([x[3:], dd])

        def energy(x):
            dp = delta.jacobian(x[:3]) @ x[3:]
            return 0.5 * m * dp @ dp - m * g @ delta.fk(x[:3]) - fe @ delta.fk(x[:3])

        dt, E0 = 1e-4, energy(x)
        x_start = x.copy()
        for _ in range(200):  # 20 ms by RK4
            k1 = rhs(x)
            k2 = rhs(x + dt / 2 * k1)
            k3 = rhs(x + dt / 2 * k2)
            k4 = rhs(x + dt * k3)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        W = tau @ (x[:3] - x_start[:3])  # the work of constant motor torques
        dE = energy(x) - E0
        assert abs(dE - W) < 1e-8 * (abs(W) + 0.5 * m * np.sum((delta.jacobian(x_start[:3]) @ x_start[3:]) ** 2))


def test_whole_plant_linear_momentum_balance(hand, rng):
    """On every hand (its plant's state sized by its fingers), the coupled plant with the object carried in
    the closed grasp, away from the wall, moving and
    turning: sum of m a over the UAV, the effector's lumped mass and the object equals gravity plus the
    rotors' thrust; every internal force (the manipulator's base wrench, the seven contacts) cancels.
    The effector's acceleration is rebuilt from rigid-body kinematics: the UAV's motion, the mount and
    the delta's forward kinematics and Jacobian (``workspace.Delta``) with theta'' of the plant."""
    params = hand
    from flyinghand_sym.frames import rpy_matrix
    from flyinghand_sym.sim import integrators, run
    from flyinghand_sym.sim.mission import load_mission
    from flyinghand_sym.sim.plant import INPUT, PARAM, STATE, build_plant, layout_of

    mission = load_mission()
    plant = build_plant(params)
    delta = Delta(params.manipulator)
    R_m_b, p_m_b = rpy_matrix(params.mount.rpy_m_b), np.array(params.mount.p_m_b)
    x0 = integrators.docked_state(params, mission, run.grasp_state(params, mission))
    away = np.array([-0.3, 0.0, 0.0])  # off the wall (its normal is -x_i): no wall force, the clip open
    x0[STATE["p_b_i"]] += away
    x0[STATE["p_o_i"]] += away
    u0, par = integrators.grasp_hover_inputs(params)
    par[PARAM["attached"]] = 0.0
    q, m_t, m_o = params.quadrotor, params.manipulator.mass + params.payload.gripper_mass, params.payload.object_mass
    g = params.environment.gravity
    for _ in range(6):
        x = x0.copy()
        qb = np.r_[1.0, rng.normal(0, 0.05, 3)]
        x[STATE["q_b_i"]] = qb / np.linalg.norm(qb)
        x[STATE["v_b_i"]] = rng.normal(0, 0.3, 3)
        x[STATE["omega_b"]] = rng.normal(0, 0.5, 3)
        x[STATE["dtheta"]] = rng.normal(0, 0.5, 3)
        dq = layout_of(params).state["dq"]
        x[dq] = rng.normal(0, 0.5, dq.stop - dq.start)
        x[STATE["v_o_i"]] = x[STATE["v_b_i"]] + rng.normal(0, 0.01, 3)
        x[STATE["omega_o_i"]] = rng.normal(0, 1.0, 3)
        u = u0.copy()
        u[INPUT["f"]] += rng.normal(0, 1.0, INPUT["f"].stop - INPUT["f"].start)   # the unused slots too
        u[INPUT["tau_man"]] = rng.normal(0, 0.2, 3)
        xd = np.asarray(plant.rhs(x, u, par)[0]).ravel()
        R_b = _quat_rot(x[STATE["q_b_i"]])
        th, dth, ddth = x[STATE["theta"]], x[STATE["dtheta"]], xd[STATE["dtheta"]]
        w, dw = x[STATE["omega_b"]], xd[STATE["omega_b"]]
        hh = 1e-6
        J = delta.jacobian(th)
        Jdot = (delta.jacobian(th + hh * dth) - delta.jacobian(th - hh * dth)) / (2 * hh)
        r = p_m_b + R_m_b @ delta.fk(th)
        v_rel, a_rel = R_m_b @ (J @ dth), R_m_b @ (J @ ddth + Jdot @ dth)
        a_rel_i = np.cross(dw, r) + np.cross(w, np.cross(w, r)) + 2 * np.cross(w, v_rel) + a_rel
        a_e = xd[STATE["v_b_i"]] + R_b @ a_rel_i
        thrust = -np.sum(u[INPUT["f"]][:len(q.rotors)]) * R_b[:, 2]      # the vehicle's four rotors only
        lhs = q.mass * xd[STATE["v_b_i"]] + m_t * a_e + m_o * xd[STATE["v_o_i"]]
        rhs = (q.mass + m_t + m_o) * g * np.array([0, 0, 1.0]) + thrust
        assert np.linalg.norm(lhs - rhs) < 1e-6 * np.linalg.norm(rhs), (lhs, rhs)


def _quat_rot(qv):
    w, x, y, z = np.asarray(qv) / np.linalg.norm(qv)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
