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
    p, no_assembly, singular = kin.p, kin.no_assembly, jac.singular
    dp = jac.times(ch, "dp", dtheta)                                     # p' = J theta'
    # f_act = u_man - eta_man (paper (8)) with u_man = -K (p - p*) - D p' - m_pl g_m (paper (10)) and
    # eta_man = m (g_m - a_base), grouped as -K (p - p*) - D p' - (m + m_pl) g_m + m a_base
    a_base = dm.base_acceleration(p, dp, a_m, w, dw, ch)
    mt = ch.let("mt", m + m_pl)
    f_act = ch.let_matrix("f", sp.Matrix([-K[i] * (p[i] - p_ref[i]) - D[i] * dp[i] - mt * g_m[i] + m * a_base[i]
                                          for i in range(3)]))
    tau_raw = jac.transpose_times(ch, "tr", f_act)                        # tau = J^T f
    tau = sp.Matrix([sp.Min(sp.Max(t, -tau_max), tau_max) for t in tau_raw])
    saturated = sp.Piecewise((1, sp.Max(*[sp.Abs(t) for t in tau_raw]) > tau_max), (0, True))
    status = sp.Piecewise((KinStatus.NO_ASSEMBLY.value, no_assembly), (KinStatus.SINGULAR.value, singular),
                          (KinStatus.OK.value, True))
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
                 Port("status", sp.Matrix([status]), "0 ok; 1 no assembly; 2 parallel singularity")),
        doc="Manipulator impedance controller: FK, p' = J theta', u = -K (p - p*) - D p' - m_payload g_m, "
            "f = u - eta_man, tau = J^T f.",
        paper_ref="paper (8), (9), (10)", intermediates=ch.as_tuple(), angle_domain=dm.angle_domain(d),
        status_doc="1: no assembly; 2: parallel singularity (outputs zeroed)")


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
