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
d = R + rho - |c - x| and inward normal n = (c - x)/|c - x|. Every contact force acts at the point
c - R n of the object's surface on both bodies: the object pushes the phalanx back with -F there, which
reaches the joints through the transposed Jacobian of the phalanx's material point at that point (so
the hand's reaction is exactly the opposite of the object's wrench, friction included).
"""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import sympy as sp

from ..frames import cross, vec
from ..params import Params
from ..symbolic import Chain, Port, SymbolicFunction
from .contact import N_CONTACTS, bristle_friction, normal_force_expr, runtime_contact
from .delta import num

N_FINGERS = 3


def _dot(a, b):
    return (a.T * b)[0, 0]


def finger_frames():
    """(u_k, e_z) for the three fingers (u_k exact at 0, 120, 240 deg).

    Returns
    -------
    (list of 3 sympy.Matrix, sympy.Matrix)
        The fingers' radial directions u_k and the palm normal e_z, in F_e.
    """
    h = num(math.sqrt(3.0) / 2.0)
    u = [sp.Matrix([1, 0, 0]), sp.Matrix([-sp.Rational(1, 2), h, 0]), sp.Matrix([-sp.Rational(1, 2), -h, 0])]
    return u, sp.Matrix([0, 0, 1])


def _slide_force(ch: Chain, name: str, c_params, fn, n, v_slide, z):
    """The elastoplastic friction on the object (``models.contact.bristle_friction``) for the tangential
    part of the phalanx's sliding velocity over the surface, with the contact's bristle deflection z
    (F_e): the force, z' and the friction's power F . v_t (W)."""
    vn = _dot(v_slide, n)
    vt = ch.let_matrix(f"{name}vt", v_slide - vn * n)
    ft, dz = bristle_friction(ch, name, c_params, fn, vt, z, n)
    return ft, dz, _dot(ft, vt)


def _segment_contact(ch: Chain, name: str, a, b, c, R, rho, c_params, rel=None, z=None):
    """Closest point parameter s on segment a-b to the sphere centre c, penetration, normal, force.

    The contact point is p = c - R n on the object's surface; the force acts there on both bodies (so that
    the hand's reaction is exactly the opposite of the object's wrench). ``rel`` = (v_mat_a, v_mat_ab, dc,
    w_o, w_ph): the material velocities of a and of the segment vector (s held fixed), the centre's
    velocity, the object's and the phalanx's angular velocities (all in F_e). Then the phalanx's material
    point at p moves at v_h = v_mat_a + s v_mat_ab + w_ph x (p - x), the penetration rate
    d' = n . (v_h - c') (> 0 approaching) feeds the Hunt-Crossley damping and the sliding velocity
    v_h - (c' + w_o x (-R n)) the friction. Without ``rel`` both are zero (statics).
    ``z`` is the contact's bristle deflection (F_e) with ``rel``.
    Returns s, p, n, penetration, f_n, the friction force on the object, z' and the friction's power (None
    in statics).
    """
    ab = ch.let_matrix(f"{name}ab", b - a)
    s = ch.let(f"{name}s", sp.Min(sp.Max(_dot(c - a, ab) / _dot(ab, ab), 0), 1))
    x = ch.let_matrix(f"{name}x", a + s * ab)
    w = ch.let_matrix(f"{name}w", c - x)
    dist = ch.let(f"{name}dist", sp.sqrt(_dot(w, w)))
    n = ch.let_matrix(f"{name}n", w / sp.Max(dist, num(1e-12)))
    pen = ch.let(f"{name}pen", R + rho - dist)
    p = ch.let_matrix(f"{name}pc", c - R * n)
    if rel is None:
        return s, p, n, pen, ch.let(f"{name}fn", normal_force_expr(c_params, pen, 0)), sp.zeros(3, 1), None, None
    va, vab, dc, w_o, w_ph = rel
    v_mat = ch.let_matrix(f"{name}vm", va + s * vab + cross(w_ph, p - x))
    rate = ch.let(f"{name}dd", _dot(v_mat - dc, n))
    fn = ch.let(f"{name}fn", normal_force_expr(c_params, pen, rate))
    v_surf = dc + cross(w_o, -R * n)
    ft, dz, power = _slide_force(ch, name, c_params, fn, n, v_mat - v_surf, z)
    return s, p, n, pen, fn, ft, dz, power


def hand_contacts(params: Params, ch: Chain, q, T, c, dq=None, dc=None, w_o=None, z=None):
    """The seven hand-object contacts (six phalanges, the palm) and the finger joint balance.

    Returns the joint torque balance (tendon - springs + contacts), penetrations, contact points and
    inward normals, the force of the hand on the object (F_e, N), its moment about the object centre
    (N*m), the hand's reaction moment about the F_e origin (N*m) and the seven normal forces (N). With
    ``dq``, ``dc`` (object centre velocity relative to F_e, in F_e), ``w_o`` (object angular velocity
    relative to F_e) and ``z`` (the seven contacts' bristle deflections, F_e) the contacts have
    Hunt-Crossley damping and elastoplastic friction; without them they are the elastic statics.

    Parameters
    ----------
    params : Params
        The parameter set (``gripper``, ``contact``, ``object.radius``).
    ch : Chain
        The chain the intermediates go into.
    q : sequence of 6
        Joint angles (rad), closing positive.
    T : sympy.Expr
        Tendon tension at the motor (N).
    c : 3-vector
        Object (sphere) centre in F_e (m).
    dq : sequence of 6, optional
        Joint rates (rad/s).
    dc : 3-vector, optional
        Object centre velocity relative to F_e, in F_e (m/s).
    w_o : 3-vector, optional
        Object angular velocity relative to F_e (rad/s).
    z : sequence of 21, optional
        The bristle deflections of the six phalanges and the palm, 3 each, in F_e (m).

    Returns
    -------
    tuple
        (residual (N*m), penetrations (m), contact points (m), normals, f_obj (N), M_obj (N*m), M_hand (N*m),
        normal forces (N), z' (m/s, 21; empty in statics), the friction's power (W, 0 in statics)).

    References
    ----------
    Paper (3), (4), (11).
    """
    gp, cp = params.gripper, params.contact
    R, rho = num(params.object.radius), num(gp.phalanx_radius)
    l1, l2, rb = num(gp.proximal_length), num(gp.distal_length), num(gp.finger_base_radius)
    u, ez = finger_frames()
    moving = dq is not None
    zero = sp.zeros(3, 1)
    t = T / N_FINGERS
    residual, pens, points, normals, fns, dzs = [], [], [], [], [], []
    power = 0
    f_obj, m_obj, m_hand = sp.zeros(3, 1), sp.zeros(3, 1), sp.zeros(3, 1)

    def on_object(F, n, p):
        """The hand's push F on the object at the contact point p = c - R n; the hand feels -F there."""
        nonlocal f_obj, m_obj, m_hand
        f_obj += F
        m_obj += cross(-R * n, F)
        m_hand += cross(p, -F)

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
        axis = cross(u[k], ez)                 # the joints' axis: d_i' = axis x d_i (closing positive)
        rel1 = rel2 = None
        if moving:
            dq1, dq12 = dq[2 * k], dq[2 * k] + dq[2 * k + 1]
            vj = ch.let_matrix(f"vj{k}_", l1 * d1p * dq1)
            rel1 = (zero, vj, dc, w_o, dq1 * axis)
            rel2 = (vj, ch.let_matrix(f"vt{k}_", l2 * d2p * dq12), dc, w_o, dq12 * axis)
        z1 = sp.Matrix(z[6 * k:6 * k + 3]) if moving else None
        z2 = sp.Matrix(z[6 * k + 3:6 * k + 6]) if moving else None
        s1, pc1, n1, p1, f1, t1, dz1, w1 = _segment_contact(ch, f"p{k}", b, j, c, R, rho, cp, rel1, z1)
        s2, pc2, n2, p2, f2, t2, dz2, w2 = _segment_contact(ch, f"t{k}", j, tip, c, R, rho, cp, rel2, z2)
        if moving:
            dzs += list(dz1) + list(dz2)
            power += w1 + w2
        F1, F2 = f1 * n1 + t1, f2 * n2 + t2  # the hand's push on the object; the phalanges feel -F
        # joint torques of -F at the contact points pc1, pc2: the virtual work of the material point there,
        # d(x)/dq_1 = axis x (x - b) on both phalanges, d(pc2)/dq_2 = axis x (pc2 - j)
        Q1 = -_dot(cross(axis, pc1 - b), F1) - _dot(cross(axis, pc2 - b), F2)
        Q2 = -_dot(cross(axis, pc2 - j), F2)
        residual += [num(gp.proximal_pulley) * t - num(gp.proximal_spring) * q1 + Q1,
                     num(gp.distal_pulley) * t - num(gp.distal_spring) * q2 + Q2]
        pens += [p1, p2]
        fns += [f1, f2]
        points += list(pc1) + list(pc2)
        normals += list(n1) + list(n2)
        on_object(F1, n1, pc1)
        on_object(F2, n2, pc2)
    # the palm, the disc z_e = 0 of radius r_b (the fingers stand on its rim), pushes along +z_e: the
    # penetration R - c_z, capped by (r_b^2 - c_x^2 - c_y^2) / (2 r_b) (about r_b - |c_xy| near the rim)
    # so that an object beside the hand, e.g. one falling past it, does not meet the palm's plane
    face, rim = R - c[2], (rb ** 2 - c[0] ** 2 - c[1] ** 2) / (2 * rb)
    pen_palm = ch.let("palm_pen", sp.Min(face, rim))
    pens.append(pen_palm)
    points += [c[0], c[1], c[2] - R]
    normals += [0, 0, 1]
    if moving:
        rate = sp.Piecewise((-dc[2], face <= rim), (-(c[0] * dc[0] + c[1] * dc[1]) / rb, True))
        fn = ch.let("palm_fn", normal_force_expr(cp, pen_palm, rate))
        ftp, dzp, wp = _slide_force(ch, "palm", cp, fn, ez, -(dc + cross(w_o, -R * ez)), sp.Matrix(z[18:21]))
        Fp = fn * ez + ftp
        dzs += list(dzp)
        power += wp
    else:
        fn = normal_force_expr(cp, pen_palm, 0)
        Fp = fn * ez
    fns.append(fn)
    on_object(Fp, ez, c - R * ez)
    return residual, pens, points, normals, f_obj, m_obj, m_hand, fns, dzs, power


def statics_chain(params: Params, ch: Chain, q, T, c):
    """Joint torques (tendon - springs + contacts), penetrations, contact points and inward normals.

    Parameters
    ----------
    params : Params
        The parameter set.
    ch : Chain
        The chain the intermediates go into.
    q : sequence of 6
        Joint angles (rad).
    T : sympy.Expr
        Tendon tension (N).
    c : 3-vector
        Object centre in F_e (m).

    Returns
    -------
    tuple
        (residual (N*m), penetrations (m), contact points (m), inward normals): ``hand_contacts`` at rest.
    """
    return hand_contacts(params, ch, q, T, c)[:4]


@cache
def gripper_statics(params: Params, runtime: bool = False) -> SymbolicFunction:
    """Joint-torque balance of the three fingers against the tendon, the springs and the contacts.

    Parameters
    ----------
    params : Params
        The parameter set (``gripper``, ``contact``, ``object.radius``).
    runtime : bool, default False
        The contact law's k, lambda and mu an input (``coef``, ``models.contact.runtime_contact``).

    Returns
    -------
    SymbolicFunction
        ``fh_gripper_statics``: q (rad), tension (N), c_o (m)[, coef] -> residual (N*m), penetrations (m),
        contact points (m), normals.

    References
    ----------
    Paper (3), (11).
    """
    extra = ()
    if runtime:
        cp, coef = runtime_contact(params.contact)
        params, extra = dataclasses.replace(params, contact=cp), (coef,)
    q, T, c = vec("q", 6), sp.Symbol("tension", real=True), vec("c_o")
    ch = Chain("gs_")
    residual, pens, points, normals = statics_chain(params, ch, q, T, c)
    return SymbolicFunction(
        name="fh_gripper_statics",
        inputs=(Port("q", q, "joint angles q_1, q_2 of fingers 1..3 (rad), closing positive"),
                Port("tension", sp.Matrix([T]), "tendon tension at the motor, T = tau_m / r_m (N)"),
                Port("c_o", c, "object (sphere) centre in F_e (m)")) + extra,
        outputs=(Port("residual", sp.Matrix(residual), "joint torque balance per joint (N*m): 0 at equilibrium"),
                 Port("penetration", sp.Matrix(pens),
                      "penetrations of phalanges 1..6 and the palm (m), > 0 in contact"),
                 Port("p_contact", sp.Matrix(points), "contact points on the object surface, in F_e (m)"),
                 Port("n_contact", sp.Matrix(normals), "inward normals at the contacts, in F_e")),
        doc="Gripper statics: tendon torques r_i T/3, return springs, and the Hunt-Crossley contact forces "
            "of the six phalanges on a sphere mapped to the joints.",
        paper_ref="paper (3), (11)", intermediates=ch.as_tuple())


def tendon_excursion(params: Params, q) -> list:
    """Tendon length each finger takes in, r_1 q_1 + r_2 q_2 (m).

    Parameters
    ----------
    params : Params
        The parameter set (``gripper`` pulley radii, m).
    q : sequence of 6
        Joint angles (rad).

    Returns
    -------
    list of 3
        The tendon length per finger (m).

    References
    ----------
    Paper (11).
    """
    gp = params.gripper
    return [num(gp.proximal_pulley) * q[2 * k] + num(gp.distal_pulley) * q[2 * k + 1] for k in range(N_FINGERS)]


@cache
def gripper_dynamics(params: Params, runtime: bool = False) -> SymbolicFunction:
    """Motor, elastic tendon, whiffletree and the six finger joints against the object.

    m_h s'' = tau_m / r_m - T,  T = k_t max(s - mean_k(r_1 q_1k + r_2 q_2k), 0)  (a tendon only pulls),
    I q_j'' = r_j T/3 - k_j q_j - b q_j' + Q_j(contacts), with the seven Hunt-Crossley contacts with
    friction of ``hand_contacts`` (the object moving relative to the hand at c_o', w_o).

    Parameters
    ----------
    params : Params
        The parameter set (``gripper``, ``contact``, ``object.radius``).
    runtime : bool, default False
        The contact law's k, lambda and mu an input (``coef``, ``models.contact.runtime_contact``), not
        numbers of ``params.contact``.

    Returns
    -------
    SymbolicFunction
        ``fh_gripper_dynamics``: s (m), s' (m/s), q (rad), q' (rad/s), tau_m (N*m), the object's motion
        relative to the hand[, coef] -> s'', q'', the tension (N), penetrations (m), normal forces (N) and the wrench
        between hand and object.

    References
    ----------
    Paper (3), (4), (11).
    """
    gp = params.gripper
    extra = ()
    if runtime:
        cp, coef = runtime_contact(params.contact)
        params, extra = dataclasses.replace(params, contact=cp), (coef,)
    s, ds, tau_m = sp.symbols("s ds tau_m", real=True)
    q, dq, c, dc, w_o, z = vec("q", 6), vec("dq", 6), vec("c_o"), vec("dc_o"), vec("w_o"), vec("z", 3 * N_CONTACTS)
    ch = Chain("gd_")
    exc = tendon_excursion(params, q)
    T = ch.let("T", num(gp.tendon_stiffness) * sp.Max(s - sum(exc) / N_FINGERS, 0))
    residual, pens, _, _, f_obj, m_obj, m_hand, fns, dz, p_fric = hand_contacts(params, ch, q, T, c, dq, dc, w_o, z)
    dds = (tau_m / num(gp.motor_pulley) - T) / num(gp.actuator_mass)
    ddq = [(residual[j] - num(gp.joint_damping) * dq[j]) / num(gp.phalanx_inertia) for j in range(6)]
    return SymbolicFunction(
        name="fh_gripper_dynamics",
        inputs=(Port("s", sp.Matrix([s]), "tendon excursion at the motor (m)"), Port("ds", sp.Matrix([ds]),
                                                                                     "its rate (m/s)"),
                Port("q", q, "finger joint angles (rad)"), Port("dq", dq, "joint rates (rad/s)"),
                Port("tau_m", sp.Matrix([tau_m]), "motor torque (N*m)"),
                Port("c_o", c, "object centre in F_e (m)"),
                Port("dc_o", dc, "object centre velocity relative to F_e, in F_e (m/s)"),
                Port("w_o", w_o, "object angular velocity relative to F_e, in F_e (rad/s)"),
                Port("z", z, "bristle deflections of phalanges 1..6 and the palm, 3 each, in F_e (m)")) + extra,
        outputs=(Port("dds", sp.Matrix([dds]), "s'' (m/s^2)"), Port("ddq", sp.Matrix(ddq), "q'' (rad/s^2)"),
                 Port("tension", sp.Matrix([T]), "tendon tension at the motor (N)"),
                 Port("penetration", sp.Matrix(pens), "contact penetrations, phalanges 1..6 and palm (m)"),
                 Port("f_n", sp.Matrix(fns), "Hunt-Crossley normal forces of the seven contacts (N)"),
                 Port("f_obj", f_obj, "force of the hand on the object, in F_e (N)"),
                 Port("M_obj", m_obj, "moment of the hand on the object about its centre, in F_e (N*m)"),
                 Port("M_hand", m_hand, "moment of the object on the hand about the F_e origin, in F_e (N*m)"),
                 Port("dz", sp.Matrix(dz), "the bristle deflections' rates z' (m/s)"),
                 Port("P_fric", sp.Matrix([p_fric]), "the seven contacts' friction power sum F_i . v_t,i, taken from "
                      "the hand and the object (W)")),
        doc="Gripper dynamics: motor and spool on an elastic tendon split over three two-phalanx fingers with "
            "return springs, joint damping and seven Hunt-Crossley contacts with elastoplastic friction (a bristle "
            "deflection per contact: stiction below breakaway) "
            "against the object; the hand-object wrench for the coupled plant.",
        paper_ref="paper (3), (4), (11)", intermediates=ch.as_tuple())
