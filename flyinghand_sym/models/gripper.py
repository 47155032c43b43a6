"""The underactuated gripper: three two-phalanx fingers on one tendon, contacts with the object.

All parameters are in SI units and come from :class:`flyinghand_sym.params.GripperParams`.

Finger k (k = 0, 1, 2) stands at b_k = r_b u_k on the palm (F_e, palm plane z_e = 0), u_k at 120 deg
about z_e, in the plane of u_k and e_z::

        e_z ^        tip = j + l_2 d_2
            |       /  distal (q_1 + q_2 from e_z)
            |      j = b + l_1 d_1
            |     /  proximal (q_1 from e_z)
     axis --+----b_k ---> u_k        d_i = cos(angle) e_z - sin(angle) u_k: positive angles close inwards

The motor pulls one tendon (tension T = tau_m / r_m) split equally over the fingers (t = T / 3), routed
over pulleys of radii r_1, r_2 at the joints, against return springs k_1, k_2:
    tau_1 = r_1 t - k_1 q_1,  tau_2 = r_2 t - k_2 q_2.
With a stiffer distal spring the proximal phalanx closes first; once it touches, the tendon closes the
distal one: the fingers wrap the object (self-adaptive). Phalanges are capsules of radius rho; a
phalanx touches a sphere (centre c, radius R) at its closest point x with penetration
d = R + rho - |c - x| and inward normal n = (c - x)/|c - x|; the object pushes back with -f_n n, which
reaches the joints through the transposed contact Jacobian (the material point held fixed).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import sympy as sp
from scipy.optimize import root

from ..frames import vec
from ..params import Params
from ..symbolic import Chain, Port, SymbolicFunction
from .contact import normal_force_expr
from .delta import num

N_FINGERS = 3


def _dot(a, b):
    return (a.T * b)[0, 0]


def finger_frames():
    """(u_k, e_z) for the three fingers (u_k exact at 0, 120, 240 deg)."""
    h = num(math.sqrt(3.0) / 2.0)
    u = [sp.Matrix([1, 0, 0]), sp.Matrix([-sp.Rational(1, 2), h, 0]), sp.Matrix([-sp.Rational(1, 2), -h, 0])]
    return u, sp.Matrix([0, 0, 1])


def _segment_contact(ch: Chain, name: str, a, b, c, R, rho, c_params):
    """Closest point parameter s on segment a-b to the sphere centre c, penetration, normal, force."""
    ab = ch.let_matrix(f"{name}ab", b - a)
    s = ch.let(f"{name}s", sp.Min(sp.Max(_dot(c - a, ab) / _dot(ab, ab), 0), 1))
    x = ch.let_matrix(f"{name}x", a + s * ab)
    w = ch.let_matrix(f"{name}w", c - x)
    dist = ch.let(f"{name}dist", sp.sqrt(_dot(w, w)))
    n = ch.let_matrix(f"{name}n", w / sp.Max(dist, num(1e-12)))
    pen = ch.let(f"{name}pen", R + rho - dist)
    fn = ch.let(f"{name}fn", normal_force_expr(c_params, pen, 0))
    return s, x, n, pen, fn


def statics_chain(params: Params, ch: Chain, q, T, c):
    """Joint torques (tendon - springs + contacts), penetrations, contact points and inward normals."""
    gp, cp = params.gripper, params.contact
    R, rho = num(params.object.radius), num(gp.phalanx_radius)
    l1, l2, rb = num(gp.proximal_length), num(gp.distal_length), num(gp.finger_base_radius)
    u, ez = finger_frames()
    t = T / N_FINGERS
    residual, pens, points, normals = [], [], [], []
    for k in range(N_FINGERS):
        q1, q2 = q[2 * k], q[2 * k + 1]
        b = rb * u[k]
        d1 = sp.cos(q1) * ez - sp.sin(q1) * u[k]
        d1p = -sp.sin(q1) * ez - sp.cos(q1) * u[k]
        d2 = sp.cos(q1 + q2) * ez - sp.sin(q1 + q2) * u[k]
        d2p = -sp.sin(q1 + q2) * ez - sp.cos(q1 + q2) * u[k]
        d1, d1p = ch.let_matrix(f"d1{k}_", d1), ch.let_matrix(f"d1p{k}_", d1p)
        d2, d2p = ch.let_matrix(f"d2{k}_", d2), ch.let_matrix(f"d2p{k}_", d2p)
        j = ch.let_matrix(f"j{k}_", b + l1 * d1)
        tip = j + l2 * d2
        s1, x1, n1, p1, f1 = _segment_contact(ch, f"p{k}", b, j, c, R, rho, cp)
        s2, x2, n2, p2, f2 = _segment_contact(ch, f"t{k}", j, tip, c, R, rho, cp)
        F1, F2 = -f1 * n1, -f2 * n2  # the object's push on the phalanges
        Q1 = _dot(s1 * l1 * d1p, F1) + _dot(l1 * d1p + s2 * l2 * d2p, F2)
        Q2 = _dot(s2 * l2 * d2p, F2)
        residual += [num(gp.proximal_pulley) * t - num(gp.proximal_spring) * q1 + Q1,
                     num(gp.distal_pulley) * t - num(gp.distal_spring) * q2 + Q2]
        pens += [p1, p2]
        points += list(c - R * n1) + list(c - R * n2)
        normals += list(n1) + list(n2)
    # the palm (plane z_e = 0) pushes along +z_e
    pens.append(R - c[2])
    points += [c[0], c[1], c[2] - R]
    normals += [0, 0, 1]
    return residual, pens, points, normals


@lru_cache(maxsize=None)
def gripper_statics(params: Params) -> SymbolicFunction:
    """Joint-torque balance of the three fingers against the tendon, the springs and the contacts."""
    q, T, c = vec("q", 6), sp.Symbol("tension", real=True), vec("c_o")
    ch = Chain("gs_")
    residual, pens, points, normals = statics_chain(params, ch, q, T, c)
    return SymbolicFunction(
        name="fh_gripper_statics",
        inputs=(Port("q", q, "joint angles q_1, q_2 of fingers 1..3 (rad), closing positive"),
                Port("tension", sp.Matrix([T]), "tendon tension at the motor, T = tau_m / r_m (N)"),
                Port("c_o", c, "object (sphere) centre in F_e (m)")),
        outputs=(Port("residual", sp.Matrix(residual), "joint torque balance per joint (N*m): 0 at equilibrium"),
                 Port("penetration", sp.Matrix(pens), "penetrations of phalanges 1..6 and the palm (m), > 0 in contact"),
                 Port("p_contact", sp.Matrix(points), "contact points on the object surface, in F_e (m)"),
                 Port("n_contact", sp.Matrix(normals), "inward normals at the contacts, in F_e")),
        doc="Gripper statics: tendon torques r_i T/3, return springs, and the Hunt-Crossley contact forces "
            "of the six phalanges on a sphere mapped to the joints.",
        paper_ref="paper (3), (11)", intermediates=ch.as_tuple())


def close_on_object(params: Params, tension: float, c_o, q0=None, steps: int = 40) -> dict:
    """Quasi-static closing: the joint angles where the fingers rest under ``tension`` (N) against the
    object at ``c_o`` (m, F_e), by symmetry one finger's two angles. Returns q, residual, penetrations."""
    from ..codegen.to_casadi import to_casadi

    sf = gripper_statics(params)
    F = to_casadi(sf)
    c_o = np.asarray(c_o, float)

    def res(x):
        qq = np.tile(x, N_FINGERS)
        return np.asarray(F(qq, tension, c_o)[0]).reshape(-1)[:2]

    gp = params.gripper
    t = tension / N_FINGERS
    free = np.array([gp.proximal_pulley * t / gp.proximal_spring, gp.distal_pulley * t / gp.distal_spring])
    # continuation in the tension from the open hand: the quasi-static closing, robust with stiff contacts
    x = np.zeros(2) if q0 is None else np.asarray(q0, float)
    for T_k in np.linspace(0.0, tension, steps + 1)[1:]:
        def res_k(xx, T_k=T_k):
            return np.asarray(F(np.tile(xx, N_FINGERS), T_k, c_o)[0]).reshape(-1)[:2]
        x = root(res_k, x, method="hybr", options={"xtol": 1e-13}).x
    del res
    qq = np.tile(x, N_FINGERS)
    out = F(qq, tension, c_o)
    scale = max(gp.proximal_pulley, gp.distal_pulley) * max(t, 1e-9)
    ok = bool(np.max(np.abs(np.asarray(out[0]))) < 1e-9 * scale)
    return {"q": qq, "residual": np.asarray(out[0]).reshape(-1), "penetration": np.asarray(out[1]).reshape(-1),
            "p_contact": np.asarray(out[2]).reshape(-1), "n_contact": np.asarray(out[3]).reshape(-1),
            "converged": ok, "free_closing": free}


def tendon_excursion(params: Params, q) -> list:
    """Tendon length each finger takes in, r_1 q_1 + r_2 q_2 (m)."""
    gp = params.gripper
    return [num(gp.proximal_pulley) * q[2 * k] + num(gp.distal_pulley) * q[2 * k + 1] for k in range(N_FINGERS)]


@lru_cache(maxsize=None)
def gripper_dynamics(params: Params) -> SymbolicFunction:
    """Motor, elastic tendon, whiffletree and the six finger joints on a fixed object.

    m_h s'' = tau_m / r_m - T,  T = k_t max(s - mean_k(r_1 q_1k + r_2 q_2k), 0)  (a tendon only pulls),
    I q_j'' = r_j T/3 - k_j q_j - b q_j' + Q_j(contacts)."""
    gp = params.gripper
    s, ds, tau_m = sp.symbols("s ds tau_m", real=True)
    q, dq, c = vec("q", 6), vec("dq", 6), vec("c_o")
    ch = Chain("gd_")
    exc = tendon_excursion(params, q)
    T = ch.let("T", num(gp.tendon_stiffness) * sp.Max(s - sum(exc) / N_FINGERS, 0))
    residual, pens, _, _ = statics_chain(params, ch, q, T, c)
    dds = (tau_m / num(gp.motor_pulley) - T) / num(gp.actuator_mass)
    ddq = [(residual[j] - num(gp.joint_damping) * dq[j]) / num(gp.phalanx_inertia) for j in range(6)]
    return SymbolicFunction(
        name="fh_gripper_dynamics",
        inputs=(Port("s", sp.Matrix([s]), "tendon excursion at the motor (m)"), Port("ds", sp.Matrix([ds]), "its rate (m/s)"),
                Port("q", q, "finger joint angles (rad)"), Port("dq", dq, "joint rates (rad/s)"),
                Port("tau_m", sp.Matrix([tau_m]), "motor torque (N*m)"),
                Port("c_o", c, "object centre in F_e (m)")),
        outputs=(Port("dds", sp.Matrix([dds]), "s'' (m/s^2)"), Port("ddq", sp.Matrix(ddq), "q'' (rad/s^2)"),
                 Port("tension", sp.Matrix([T]), "tendon tension at the motor (N)"),
                 Port("penetration", sp.Matrix(pens), "contact penetrations, phalanges 1..6 and palm (m)")),
        doc="Gripper dynamics: motor and spool on an elastic tendon split over three two-phalanx fingers with "
            "return springs, joint damping and Hunt-Crossley contacts with the object.",
        paper_ref="paper (3), (11)", intermediates=ch.as_tuple())
