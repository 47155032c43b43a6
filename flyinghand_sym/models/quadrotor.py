"""The quadrotor: mixer, allocation with rotor limits, Newton-Euler dynamics (1), reduced model (5)-(6).

All parameters are in SI units and come from :class:`flyinghand_sym.params.QuadrotorParams`.

Frames: F_i with z down (gravity +g e_z), F_b at the c.g. (x forward, y right, z down); thrust acts along
-z_b. Rotor positions implied by the paper's mixer (rows f_p, M_x, M_y, M_z)::

                 x_b
                  ^   1 (d, 0)
                  |
     4 (0, -d) ---+--- 2 (0, d)   -> y_b
                  |
                  3 (-d, 0)

A thrust f_i at r_i along -z_b gives the moment r_i x (-f_i e_z) = (-f_i r_iy, f_i r_ix, 0), and the rotor's
reaction torque s_i c f_i about z_b, s = (-1, +1, -1, +1): the mixer's columns.

Newton-Euler (derived in F_b for the rotation, F_i for the translation; the manipulator's wrench
(f_man_m, M_man_m) acts at the F_m origin p_m_b, expressed in F_m):
  m v' = m g e_z + R_b_i (-f_p e_z) + R_b_i R_m_b f_man_m
  J w' = -w x J w + M_gy + M_p + R_m_b M_man_m + p_m_b x (R_m_b f_man_m)
with M_gy = -w x h_r, h_r = -J_r (sum_i s_i Omega_i) e_z the rotors' angular momentum (rotor i spins
opposite to its reaction torque s_i c f_i on the body), Omega_i = sqrt(f_i / k_f).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import sympy as sp

from ..frames import cross, quat_rate, quat_to_rot, rpy_matrix, vec
from ..params import Params, QuadrotorParams
from ..symbolic import Chain, Port, SymbolicFunction
from .delta import num

SPIN = (-1, 1, -1, 1)  # s_i: the sign of rotor i's reaction torque about z_b


def rotor_positions(q: QuadrotorParams) -> list[tuple[float, float]]:
    """The rotors' positions in the body plane, the '+' configuration: front, left, back, right.

    Parameters
    ----------
    q : QuadrotorParams
        The quadrotor (``arm_length``, m).

    Returns
    -------
    list of 4 (float, float)
        (x, y) of rotors 1..4 in F_b (m).
    """
    d = q.arm_length
    return [(d, 0.0), (0.0, d), (-d, 0.0), (0.0, -d)]


def mixer_matrix(q: QuadrotorParams | None = None) -> sp.Matrix:
    """[f_p, M_x, M_y, M_z]^T = B [f_1..f_4]^T (paper, Sec. II-C); symbolic d, c when q is None.

    Parameters
    ----------
    q : QuadrotorParams, optional
        The quadrotor (``arm_length`` d in m, ``torque_ratio`` c in m); symbols d and c when omitted.

    Returns
    -------
    sympy.Matrix
        B (4 x 4): thrust (N) and torques (N*m) of the rotor thrusts (N).
    """
    d, c = (sp.symbols("d c", positive=True) if q is None else (num(q.arm_length), num(q.torque_ratio)))
    return sp.Matrix([[1, 1, 1, 1], [0, -d, 0, d], [d, 0, -d, 0], [-c, c, -c, c]])


@cache
def quad_mixer(q: QuadrotorParams) -> SymbolicFunction:
    """The mixer as a generated function, ``fh_quad_mixer``: rotor thrusts to total thrust and body torques.

    Parameters
    ----------
    q : QuadrotorParams
        The quadrotor (``arm_length``, ``torque_ratio``, m).

    Returns
    -------
    SymbolicFunction
        f (N, 4) -> wrench [f_p (N), M_x, M_y, M_z (N*m)] in F_b.

    References
    ----------
    Paper Sec. II-C.
    """
    f = vec("f", 4)
    return SymbolicFunction(
        name="fh_quad_mixer",
        inputs=(Port("f", f, "rotor thrusts f_1..f_4 (N)"),),
        outputs=(Port("wrench", mixer_matrix(q) * f, "total thrust f_p (N) and torques M_x, M_y, M_z (N*m) in F_b"),),
        doc="Quadrotor mixer: rotor thrusts to total thrust and body torques.", paper_ref="paper Sec. II-C (mixer)")


def _feasible_fraction(g0, dg):
    """Largest a in [0, 1] with g0_k + a dg_k <= 0 for every k, given g0_k <= 0 (a = 0 feasible)."""
    out = sp.Integer(1)
    for a, b in zip(g0, dg):
        if b == 0:
            continue
        out = sp.Min(out, sp.Piecewise((-a / b, b > 0), (1, True)))
    return sp.Max(out, 0)


@cache
def quad_allocate(q: QuadrotorParams) -> SymbolicFunction:
    """Wrench -> rotor thrusts within [min, max]: keep the thrust, then as much roll/pitch as any yaw allows,
    then as much yaw as is left (paper Sec. II-C, the mixer inverse with rotor limits).

    With the thrust T clipped to [4 f_min, 4 f_max], f = f_T + a f_rp + t s, where f_T = T/4 per rotor,
    f_rp the inverse mixer of (0, M_x, M_y, 0), s = SPIN and t the yaw thrust per rotor (t = M_z / (4 c)
    for the whole yaw torque), t between 0 and M_z / (4 c). Each rotor limit bounds t from one side by a
    line in a: f_min <= f_Ti + a f_rp,i + s_i t <= f_max. The largest a in [0, 1] for which some t is left
    is the least of the crossings of every lower bound with every upper bound (Fourier-Motzkin: 25 pairs
    of lines), and t is then the whole yaw thrust clipped to what is left at that a. Every wrench that
    thrusts within the limits produce is returned exactly (a = 1, t = M_z / (4 c)).

    Parameters
    ----------
    q : QuadrotorParams
        The quadrotor (geometry in m, rotor limits in N).

    Returns
    -------
    SymbolicFunction
        ``fh_quad_allocate``: wrench [f_p (N), M (N*m)] -> f (N, 4), saturation flags.
    """
    w = vec("wrench", 4)
    lo, hi = num(q.min_rotor_thrust), num(q.max_rotor_thrust)
    Binv = mixer_matrix(q).inv()
    ch = Chain("al_")
    T = ch.let("T", sp.Min(sp.Max(w[0], 4 * lo), 4 * hi))  # the thrust the rotors can give
    base = [ch.let(f"b{i}", e) for i, e in enumerate(Binv * sp.Matrix([T, 0, 0, 0]))]
    drp = [ch.let(f"r{i}", e) for i, e in enumerate(Binv * sp.Matrix([0, w[1], w[2], 0]))]
    t_full = ch.let("tz", (Binv * sp.Matrix([0, 0, 0, w[3]]))[3] / SPIN[3])  # the yaw thrust t of the whole M_z
    # bounds on t as lines alpha + beta a: lower (t >= ...) and upper (t <= ...); the limits widened by
    # 1e-12 f_max so that a wrench made by thrusts on a limit, rounded, still counts as feasible
    tol = num(1e-12 * q.max_rotor_thrust)
    lw, hw = lo - tol, hi + tol
    lower = [(sp.Min(t_full, 0), 0)] + [((lw - base[i]), -drp[i]) if SPIN[i] > 0
                                         else ((base[i] - hw), drp[i]) for i in range(4)]
    upper = [(sp.Max(t_full, 0), 0)] + [((hw - base[i]), -drp[i]) if SPIN[i] > 0
                                         else ((base[i] - lw), drp[i]) for i in range(4)]
    # a = 0 is feasible (T is clipped, t = 0): g0 <= 0 up to rounding, which the Min removes
    g0 = [ch.let(f"g{j}{k}", sp.Min(lw[0] - up[0], 0)) for j, lw in enumerate(lower) for k, up in enumerate(upper)]
    dg = [ch.let(f"h{j}{k}", lw[1] - up[1]) for j, lw in enumerate(lower) for k, up in enumerate(upper)]
    a_rp = ch.let("arp", _feasible_fraction(g0, dg))
    t_lo = ch.let("tlo", sp.Max(*[a + b * a_rp for a, b in lower]))
    t_hi = ch.let("thi", sp.Min(*[a + b * a_rp for a, b in upper]))
    t = ch.let("t", sp.Min(sp.Max(t_full, t_lo), t_hi))
    f = sp.Matrix([sp.Min(sp.Max(base[i] + a_rp * drp[i] + SPIN[i] * t, lo), hi) for i in range(4)])
    eps = num(1e-9)
    sat = (sp.Piecewise((1, sp.Abs(t - t_full) > eps * (1 + sp.Abs(t_full))), (0, True))
           + sp.Piecewise((2, a_rp < 1 - eps), (0, True))
           + sp.Piecewise((4, sp.Abs(T - w[0]) > eps), (0, True)))
    return SymbolicFunction(
        name="fh_quad_allocate",
        inputs=(Port("wrench", w, "desired f_p (N), M_x, M_y, M_z (N*m)"),),
        outputs=(Port("f", f, "rotor thrusts within [min_rotor_thrust, max_rotor_thrust] (N)"),
                 Port("saturation", sp.Matrix([sat]),
                      "bit 1: yaw torque reduced, 2: roll/pitch reduced, 4: thrust clipped")),
        doc="Control allocation with rotor limits: the inverse mixer, exact for every wrench the rotors can give; "
            "otherwise the total thrust kept (clipped to what four rotors give), then the largest fraction of the "
            "roll/pitch torques for which some yaw torque fits, then the largest fraction of the yaw torque.",
        paper_ref="paper Sec. II-C (mixer inverse)", intermediates=ch.as_tuple())


def hover_thrusts(params: Params, stack_kg: float, p_stack_b) -> np.ndarray:
    """Rotor thrusts (N) that hold the UAV level at rest with a point mass ``stack_kg`` (kg) at
    ``p_stack_b`` (m, F_b): the inverse mixer of [f_p, M_x, M_y, M_z] = [(m_uav + m_s) g, -(p x m_s g e_z), 0]
    (paper (1) at rest, level: the rotors carry the weight and cancel the stack's moment about the c.g.).
    No limits are applied: compare the result with the rotor limits to see whether the trim exists.

    Parameters
    ----------
    params : Params
        The parameter set (``quadrotor``, ``environment.gravity``).
    stack_kg : float
        The stack's mass (kg).
    p_stack_b : 3-vector
        Its position in F_b (m).

    Returns
    -------
    numpy.ndarray
        f_1..f_4 (N).

    References
    ----------
    Paper (1) at rest, Sec. II-C.
    """
    q, g = params.quadrotor, params.environment.gravity
    weight = stack_kg * g * np.array([0.0, 0.0, 1.0])
    moment = -np.cross(np.asarray(p_stack_b, float), weight)
    return np.linalg.solve(_mixer_values(q), np.array([(q.mass + stack_kg) * g, moment[0], moment[1], 0.0]))


@cache
def _mixer_values(q: QuadrotorParams) -> np.ndarray:
    """``mixer_matrix(q)`` as floats (read only: every trim of a campaign's runs asks it)."""
    B = np.array(mixer_matrix(q).evalf(), dtype=float)
    B.setflags(write=False)
    return B


def mount(params: Params):
    """The manipulator's mount on the UAV as SymPy numbers.

    Parameters
    ----------
    params : Params
        The parameter set (``mount.rpy_m_b`` in rad, ``mount.p_m_b`` in m).

    Returns
    -------
    (sympy.Matrix, sympy.Matrix)
        R_m_b (3 x 3, entries below 1e-15 exact zeros) and p_m_b (m).
    """
    R = sp.Matrix(rpy_matrix(params.mount.rpy_m_b))
    R = R.applyfunc(lambda x: 0 if abs(float(x)) < 1e-15 else num(float(x)))
    return R, sp.Matrix([num(x) for x in params.mount.p_m_b])


@cache
def quad_dynamics(params: Params) -> SymbolicFunction:
    """State derivative of the full model (1): x = [p_b_i, v_b_i, q_b_i (w,x,y,z), omega_b].

    Parameters
    ----------
    params : Params
        The parameter set (``quadrotor`` mass in kg and inertia in kg*m^2, ``mount``, gravity in m/s^2).

    Returns
    -------
    SymbolicFunction
        ``fh_quad_dynamics``: state, rotor thrusts f (N), the manipulator's base force f_man_m (N) and
        moment M_man_m (N*m) in F_m -> x' (the quaternion's rate normalising).

    References
    ----------
    Paper (1), with its moment term corrected (``derived_moment_term``).
    """
    qp = params.quadrotor
    m, g = num(qp.mass), num(params.environment.gravity)
    J = sp.diag(*[num(x) for x in qp.inertia])
    p, v, q, w = vec("p_b_i"), vec("v_b_i"), vec("q_b_i", 4), vec("omega_b")
    f, f_man, M_man = vec("f", 4), vec("f_man_m"), vec("M_man_m")
    R_m_b, p_m_b = mount(params)
    ch = Chain("qd_")
    # the rotation of q / |q| from s = 2 / |q|^2: no square root, one division
    s2 = ch.let("s2", 2 / (q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2))
    R = ch.let_matrix("R", quat_to_rot(list(q), s2))
    fp = ch.let("fp", f[0] + f[1] + f[2] + f[3])
    Mp = mixer_matrix(qp)[1:, :] * f
    f_b = ch.let_matrix("fb", R_m_b * f_man)                      # manipulator force in F_b
    e_z = sp.Matrix([0, 0, 1])
    vdot = g * e_z + R * ch.let_matrix("fm", (f_b - fp * e_z) / m)
    kf, Jr = num(qp.thrust_coefficient), num(qp.rotor_inertia)
    # rotor i spins opposite to its reaction torque on the body (s_i about z_b): its angular momentum is
    # h_i = -s_i J_r Omega_i z_b, and the rotors' gyroscopic moment on the body is -w x sum_i h_i
    h_r = -Jr * sum(SPIN[i] * sp.sqrt(sp.Max(f[i], 0) / kf) for i in range(4)) * e_z
    M_gy = -cross(w, h_r)
    M = -cross(w, J * w) + M_gy + Mp + R_m_b * M_man + cross(p_m_b, f_b)
    wdot = J.inv() * M
    qdot = quat_rate(q, w)
    xdot = sp.Matrix.vstack(v, vdot, qdot, wdot)
    return SymbolicFunction(
        name="fh_quad_dynamics",
        inputs=(Port("p_b_i", p, "UAV c.g. position in F_i (m)"), Port("v_b_i", v, "velocity in F_i (m/s)"),
                Port("q_b_i", q, "attitude quaternion (w, x, y, z) of F_b in F_i (normalised inside)"),
                Port("omega_b", w, "body rate of F_b w.r.t. F_i, in F_b (rad/s)"),
                Port("f", f, "rotor thrusts (N)"),
                Port("f_man_m", f_man, "force of the manipulator on the UAV at the F_m origin, in F_m (N)"),
                Port("M_man_m", M_man, "moment of the manipulator on the UAV, in F_m (N*m)")),
        outputs=(Port("xdot", xdot, "[p', v', q', omega'] (m/s, m/s^2, 1/s, rad/s^2)"),),
        doc="Quadrotor Newton-Euler dynamics with the manipulator's base wrench (paper (1), derived; the paper's "
            "moment term R_b^i (R_m^b f x p_m^b) is corrected to p_m^b x R_m^b f, in F_b).",
        paper_ref="paper (1)", intermediates=ch.as_tuple())


def paper_moment_term(R_b_i, R_m_b, f_man, p_m_b):
    """The paper's printed moment of f_man in (1): R_b^i (R_m^b f_man x p_m^b) (NumPy, for the record).

    Parameters
    ----------
    R_b_i, R_m_b : (3, 3) array_like
        The UAV's attitude and the mount's rotation (-).
    f_man : 3-vector
        The manipulator's force on the UAV in F_m (N).
    p_m_b : 3-vector
        The mount's position in F_b (m).

    Returns
    -------
    numpy.ndarray
        The printed term (N*m), of the opposite sign to the moment.

    References
    ----------
    Paper (1).
    """
    return R_b_i @ np.cross(R_m_b @ f_man, p_m_b)


def derived_moment_term(R_m_b, f_man, p_m_b):
    """The derived moment of f_man about the c.g., in F_b: p_m^b x (R_m^b f_man).

    Parameters
    ----------
    R_m_b : (3, 3) array_like
        The mount's rotation (-).
    f_man : 3-vector
        The manipulator's force on the UAV in F_m (N).
    p_m_b : 3-vector
        The mount's position in F_b (m).

    Returns
    -------
    numpy.ndarray
        The moment (N*m) in F_b.

    References
    ----------
    Paper (1), corrected.
    """
    return np.cross(p_m_b, R_m_b @ f_man)
