"""Impedance control of the delta manipulator (paper (8)-(10)).

With f_act the force the arms apply to the lumped effector mass, choosing f_act = u_man - eta_man
(eta_man = m (g_m - a_base), models.delta) turns the effector into the mass of (13):
m p'' = u_man + d. The impedance law u_man = -K (p - p*) - D p' - u_FF, u_FF = m_payload g_m (the
gravity of the gripper and, when attached, the object) is mapped to the motors by tau = J^T f_act.
"""

from __future__ import annotations

from functools import cache

import sympy as sp

from ..frames import vec
from ..models import delta as dm
from ..params import Params
from ..status import KinStatus
from ..symbolic import Chain, Port, SymbolicFunction
from .impedance import impedance_law, prove_storage_identity


def _feed_forward(ch: Chain, m, m_pl, g_m, a_base) -> sp.Matrix:
    """-(m + m_pl) g_m + m a_base: paper (8)'s -eta_man with (10)'s -u_FF, as one force (N) per axis."""
    mt = ch.let("mt", m + m_pl)
    return ch.let_matrix("ff", sp.Matrix([-mt * g_m[i] + m * a_base[i] for i in range(3)]))


def _force(K, D, p, dp, p_ref, ff) -> sp.Matrix:
    """f_act = -K (p - p*) - D p' + ff (paper (8), (10)), per axis (N)."""
    return sp.Matrix([-K[i] * (p[i] - p_ref[i]) - D[i] * dp[i] + ff[i] for i in range(3)])


def _impedance_force(ch: Chain, K, D, p, dp, p_ref, ff) -> sp.Matrix:
    """``_force`` as the chain's intermediates f0..f2."""
    return ch.let_matrix("f", _force(K, D, p, dp, p_ref, ff))


def _clipped(tau_raw, tau_max):
    """The torques clipped to +-tau_max and the flag of a clip (1 or 0)."""
    tau = sp.Matrix([sp.Min(sp.Max(t, -tau_max), tau_max) for t in tau_raw])
    saturated = sp.Piecewise((1, sp.Max(*[sp.Abs(t) for t in tau_raw]) > tau_max), (0, True))
    return tau, saturated


def _kinematic_status(kin, jac):
    return sp.Piecewise((KinStatus.NO_ASSEMBLY.value, kin.no_assembly), (KinStatus.SINGULAR.value, jac.singular),
                        (KinStatus.OK.value, True))


@cache
def manipulator_control(params: Params) -> SymbolicFunction:
    """The manipulator's impedance controller as a generated function, ``fh_manipulator_control``.

    Parameters
    ----------
    params : Params
        The parameter set (``manipulator`` geometry in m, mass in kg, ``max_motor_torque`` in N*m).

    Returns
    -------
    SymbolicFunction
        theta (rad), theta' (rad/s), p_ref (m), K (N/m), D (N*s/m), base motion, m_payload (kg) -> tau (N*m),
        p_e_m (m), its rate (m/s), saturated, status (``KinStatus``).

    References
    ----------
    Paper (8), (9), (10).
    """
    d = params.manipulator
    g = dm.Geometry(d)
    m = dm.num(d.mass)
    tau_max = dm.num(d.max_motor_torque)
    theta, dtheta, p_ref = vec("theta"), vec("dtheta"), vec("p_ref")
    K, D = vec("K"), vec("D")
    bm = dm.base_motion_ports()
    g_m, a_m, w, dw = (x.value for x in bm)
    m_pl = sp.Symbol("m_payload", real=True)
    ch = Chain("mc_")
    kin = dm.fk_chain(g, ch, theta)
    jac = dm.jacobian_chain(g, ch, kin)
    p = kin.p
    dp = jac.times(ch, "dp", dtheta)                                     # p' = J theta'
    # f_act = u_man - eta_man (paper (8)) with u_man = -K (p - p*) - D p' - m_pl g_m (paper (10)) and
    # eta_man = m (g_m - a_base), grouped as -K (p - p*) - D p' - (m + m_pl) g_m + m a_base
    a_base = dm.base_acceleration(p, dp, a_m, w, dw, ch)
    f_act = _impedance_force(ch, K, D, p, dp, p_ref, _feed_forward(ch, m, m_pl, g_m, a_base))
    tau, saturated = _clipped(jac.transpose_times(ch, "tr", f_act), tau_max)       # tau = J^T f
    return SymbolicFunction(
        name="fh_manipulator_control",
        inputs=(Port("theta", theta, "measured joint angles (rad)"),
                Port("dtheta", dtheta, "measured joint rates (rad/s)"),
                Port("p_ref", p_ref, "end-effector setpoint p*_e_m in F_m (m)"),
                Port("K", K, "per-axis stiffness K (N/m)"),
                Port("D", D, "per-axis damping D (N*s/m)")) + bm +
               (Port("m_payload", sp.Matrix([m_pl]), "gripper + attached object mass for the feed-forward (kg)"),),
        outputs=(Port("tau", tau, "motor torques, clipped to +-max_motor_torque (N*m)"),
                 Port("p_e_m", p, "effector position from FK (m)"),
                 Port("dp_e_m", dp, "effector velocity J theta' (m/s)"),
                 Port("saturated", sp.Matrix([saturated]), "1 if a torque was clipped, else 0"),
                 Port("status", sp.Matrix([_kinematic_status(kin, jac)]),
                      "0 ok; 1 no assembly; 2 parallel singularity")),
        doc="Manipulator impedance controller: FK, p' = J theta', u = -K (p - p*) - D p' - m_payload g_m, "
            "f = u - eta_man, tau = J^T f.",
        paper_ref="paper (8), (9), (10)", intermediates=ch.as_tuple(), angle_domain=dm.angle_domain(d),
        status_doc="1: no assembly; 2: parallel singularity (outputs zeroed)")


@cache
def manipulator_kinematics(params: Params) -> SymbolicFunction:
    """The multi-rate law's slow half, ``fh_manipulator_kinematics``: what depends on the joint angles alone
    (the FK, the Jacobian) and the feed-forward, at a sample theta_k.

    The flight firmware runs it every ``loop_rate / kinematics_rate`` ticks in the background and
    ``fh_manipulator_impedance`` every tick with its result: at theta = theta_k, theta' = theta'_k the two
    give ``fh_manipulator_control``'s torques exactly.

    Parameters
    ----------
    params : Params
        The parameter set (``manipulator`` geometry in m, mass in kg).

    Returns
    -------
    SymbolicFunction
        theta_k (rad), theta'_k (rad/s), base motion, m_payload (kg) -> p_k (m), J_k (m/rad, 9 row-major),
        ff (N), status (``KinStatus``).

    References
    ----------
    Paper (2), (7), (8), (10).
    """
    d = params.manipulator
    g = dm.Geometry(d)
    m = dm.num(d.mass)
    theta, dtheta = vec("theta"), vec("dtheta")
    bm = dm.base_motion_ports()
    g_m, a_m, w, dw = (x.value for x in bm)
    m_pl = sp.Symbol("m_payload", real=True)
    ch = Chain("mk_")
    kin = dm.fk_chain(g, ch, theta)
    jac = dm.jacobian_chain(g, ch, kin)
    J = jac.matrix(ch)
    dp = ch.let_matrix("dp", J * dtheta)
    ff = _feed_forward(ch, m, m_pl, g_m, dm.base_acceleration(kin.p, dp, a_m, w, dw, ch))
    return SymbolicFunction(
        name="fh_manipulator_kinematics",
        inputs=(Port("theta", theta, "joint angles theta_k at the sample (rad)"),
                Port("dtheta", dtheta, "joint rates theta'_k at the sample (rad/s)")) + bm +
               (Port("m_payload", sp.Matrix([m_pl]), "gripper + attached object mass for the feed-forward (kg)"),),
        outputs=(Port("p_k", kin.p, "effector position from FK at theta_k, p_k (m)"),
                 Port("J_k", J.reshape(9, 1), "the Jacobian dp/dtheta at theta_k, row-major: J_k[3 i + j] = "
                      "dp_i / dtheta_j (m/rad)"),
                 Port("ff", ff, "the feed-forward force -(m + m_payload) g_m + m a_base(p_k, J_k theta'_k) (N)"),
                 Port("status", sp.Matrix([_kinematic_status(kin, jac)]),
                      "0 ok; 1 no assembly; 2 parallel singularity")),
        doc="The manipulator law's kinematic core at theta_k: FK p_k, the Jacobian J_k = A^-1 diag(beta) and the "
            "feed-forward -(m + m_payload) g_m + m a_base.",
        paper_ref="paper (2), (7), (8), (10)", intermediates=ch.as_tuple(), angle_domain=dm.angle_domain(d),
        status_doc="1: no assembly; 2: parallel singularity (outputs zeroed)")


@cache
def manipulator_impedance(params: Params) -> SymbolicFunction:
    """The multi-rate law's fast half, ``fh_manipulator_impedance``: the impedance law of (10) at every tick on
    the kinematics of ``fh_manipulator_kinematics`` at an earlier sample theta_k.

    p = p_k + J_k (theta - theta_k) (first order in theta - theta_k), p' = J_k theta',
    f = -K (p - p*) - D p' + ff, tau = J_k^T f: 39 multiply-adds where the whole law takes some 180 operations.

    Parameters
    ----------
    params : Params
        The parameter set (``max_motor_torque`` in N*m).

    Returns
    -------
    SymbolicFunction
        theta (rad), theta' (rad/s), p_ref (m), K (N/m), D (N*s/m), theta_k (rad), p_k (m), J_k (m/rad), ff (N)
        -> tau (N*m, clipped to +-max_motor_torque: a clipped torque is at the limit), p_e_m (m), dp_e_m (m/s).

    References
    ----------
    Paper (8), (9), (10).
    """
    tau_max = dm.num(params.manipulator.max_motor_torque)
    theta, dtheta, p_ref = vec("theta"), vec("dtheta"), vec("p_ref")
    K, D = vec("K"), vec("D")
    theta_k, p_k, ff = vec("theta_k"), vec("p_k"), vec("ff")
    J = sp.Matrix(3, 3, list(vec("J_k", 9)))
    ch = Chain("mi_")
    dth = ch.let_matrix("dth", theta - theta_k)
    p = ch.let_matrix("p", p_k + J * dth)
    dp = ch.let_matrix("dp", J * dtheta)
    f_act = _impedance_force(ch, K, D, p, dp, p_ref, ff)
    tau, _ = _clipped(ch.let_matrix("tr", J.T * f_act), tau_max)
    return SymbolicFunction(
        name="fh_manipulator_impedance",
        inputs=(Port("theta", theta, "measured joint angles (rad)"),
                Port("dtheta", dtheta, "measured joint rates (rad/s)"),
                Port("p_ref", p_ref, "end-effector setpoint p*_e_m in F_m (m)"),
                Port("K", K, "per-axis stiffness K (N/m)"),
                Port("D", D, "per-axis damping D (N*s/m)"),
                Port("theta_k", theta_k, "the joint angles of the kinematics' sample (rad)"),
                Port("p_k", p_k, "fh_manipulator_kinematics's p_k (m)"),
                Port("J_k", J.reshape(9, 1), "fh_manipulator_kinematics's J_k, row-major (m/rad)"),
                Port("ff", ff, "fh_manipulator_kinematics's feed-forward (N)")),
        outputs=(Port("tau", tau, "motor torques, clipped to +-max_motor_torque (N*m)"),
                 Port("p_e_m", p, "effector position p_k + J_k (theta - theta_k) (m)"),
                 Port("dp_e_m", dp, "effector velocity J_k theta' (m/s)")),
        doc="Manipulator impedance law on sampled kinematics: p = p_k + J_k (theta - theta_k), p' = J_k theta', "
            "f = -K (p - p*) - D p' + ff, tau = J_k^T f.",
        paper_ref="paper (8), (9), (10)", intermediates=ch.as_tuple())


def multirate_at_sample() -> dict:
    """The multi-rate law's force at its own sample, symbolically: with theta = theta_k the fast half's
    p = p_k + J_k (theta - theta_k), p' = J_k theta' and f = -K (p - p*) - D p' + ff are (8)-(10)'s f_act at
    p = p_k, p' = J_k theta' (the single-rate law's FK and J at theta_k).

    Returns
    -------
    dict
        ``residual`` (3 x 1, zero when they agree) and ``is_zero``.

    References
    ----------
    Paper (8)-(10).
    """
    theta, theta_k, dtheta, p_k, p_ref, ff = (vec(n) for n in ("theta", "theta_k", "dtheta", "p_k", "p_ref", "ff"))
    K, D = vec("K"), vec("D")
    J = sp.Matrix(3, 3, list(vec("J_k", 9)))
    fast = _force(K, D, p_k + J * (theta - theta_k), J * dtheta, p_ref, ff)
    single = _force(K, D, p_k, J * dtheta, p_ref, ff)
    residual = (fast.subs(dict(zip(theta, theta_k))) - single).applyfunc(sp.expand)
    return {"residual": residual, "is_zero": residual == sp.zeros(3, 1), "single": single, "fast": fast}


def symbolic_closed_loop():
    """(13) derived from the controller and plant expressions; returns the pieces and the proof.

    Returns
    -------
    dict
        The symbols, the closed loop's accelerations ``ddp``, the residual against (13) and whether it is
        zero, and the storage proof.

    References
    ----------
    Paper (8)-(10), (13).
    """
    p, dp, p_ref, d = vec("p"), vec("dp"), vec("p_ref"), vec("d")
    K, D = vec("K"), vec("D")
    g_m, a_m, w, dw = vec("g_m"), vec("a_m"), vec("omega_m"), vec("domega_m")
    m, m_pl = sp.symbols("m m_pl", positive=True)
    u = impedance_law(p, dp, p_ref, K, D, m_pl * g_m)
    f_act = u - dm.eta_man(m, p, dp, g_m, a_m, w, dw)
    a_base = dm.base_acceleration(p, dp, a_m, w, dw)
    # plant: (m + m_pl) (p'' + a_base) = f_act + (m + m_pl) g_m + d
    ddp = (f_act + (m + m_pl) * g_m + d) / (m + m_pl) - a_base
    residual = ((m + m_pl) * ddp + sp.Matrix([D[i] * dp[i] + K[i] * (p[i] - p_ref[i]) for i in range(3)])
                - (d - m_pl * a_base)).applyfunc(lambda e: sp.expand(sp.cancel(e)))
    d_eff = d - m_pl * a_base
    proof = prove_storage_identity(m + m_pl, K, D, p, dp, p_ref, d_eff, ddp)
    return {"residual_is_zero": residual == sp.zeros(3, 1), "proof": proof, "ddp": ddp,
            "symbols": dict(m=m, m_pl=m_pl, K=K, D=D, p=p, dp=dp, p_ref=p_ref, d=d)}
