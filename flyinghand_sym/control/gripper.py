"""Impedance control of the gripper on its single actuator coordinate (paper (11), (12)).

The coordinate is the tendon excursion at the motor, s = r_m phi_m (m). With the motor and spool
reflected to the tendon as a mass m_h, m_h s'' = T_m - T_load: the fingers' load (springs, contacts,
the object) is the external force of (13). The law T_m = u_h - eta_h with u_h = -K_h (s - s*) - D_h s'
- u_FF (eta_h = 0: the phalanges' mass is neglected, as the paper neglects the palm's) gives
m_h s'' + D_h s' + K_h (s - s*) = -T_load + ... , the loop (13). The feed-forward u_FF = -T_FF adds the
tendon tension that holds the object's weight in the aerial-grasp state.

How the paper's pseudoinverse of G is read here: the contact forces that hold the object's weight with
the least effort are f_c = G^+ (-w_g) (w_g the weight wrench in F_o); the tendon tension that makes the
fingers apply them follows from the fingers' statics (joint torques J_c^T f_c = r t). That needs the
6 x 3n pseudoinverse (n contacts), which belongs on the host (see ``tendon_feedforward``); the firmware takes T_FF as
an input, as the manipulator takes its payload mass.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import sympy as sp

from ..models.delta import num
from ..params import Params
from ..symbolic import Chain, Port, SymbolicFunction


@cache
def gripper_control(params: Params) -> SymbolicFunction:
    """The gripper's tendon-coordinate impedance law as a generated function, ``fh_gripper_control``.

    Parameters
    ----------
    params : Params
        The parameter set (``gripper`` motor pulley radius in m, ``max_motor_torque`` in N*m).

    Returns
    -------
    SymbolicFunction
        s (m), s' (m/s), s_ref (m), K_h (N/m), D_h (N*s/m), T_ff (N) -> tau_m (N*m), saturated.

    References
    ----------
    Paper (11), (12).
    """
    gp = params.gripper
    s, ds, s_ref, K, D, T_ff = sp.symbols("s ds s_ref K_h D_h T_ff", real=True)
    u_h = -K * (s - s_ref) - D * ds + T_ff
    tau_max = num(gp.max_motor_torque)
    ch = Chain("gc_")
    # intermediates: the clip and the flag share tau_raw, and r_m multiplies u_h once
    tau_raw = ch.let("tau_raw", num(gp.motor_pulley) * ch.let("u_h", u_h))
    tau = sp.Min(sp.Max(tau_raw, -tau_max), tau_max)
    sat = sp.Piecewise((1, sp.Abs(tau_raw) > tau_max), (0, True))
    return SymbolicFunction(
        name="fh_gripper_control",
        inputs=(Port("s", sp.Matrix([s]), "tendon excursion at the motor, r_m phi_m (m), closing positive"),
                Port("ds", sp.Matrix([ds]), "its rate (m/s)"), Port("s_ref", sp.Matrix([s_ref]), "setpoint s* (m)"),
                Port("K_h", sp.Matrix([K]), "stiffness on the tendon coordinate (N/m)"),
                Port("D_h", sp.Matrix([D]), "damping (N*s/m)"),
                Port("T_ff", sp.Matrix([T_ff]), "feed-forward tendon tension, e.g. holding the object's weight (N)")),
        outputs=(Port("tau_m", sp.Matrix([tau]), "motor torque, clipped to +-max_motor_torque (N*m)"),
                 Port("saturated", sp.Matrix([sat]), "1 if the torque was clipped")),
        doc="Gripper impedance law on the actuator coordinate: tau_m = r_m (-K_h (s - s*) - D_h s' + T_FF).",
        paper_ref="paper (11), (12)", intermediates=ch.as_tuple())


def tendon_feedforward(G: np.ndarray, Jc_T: np.ndarray, r_T: np.ndarray, weight_wrench: np.ndarray):
    """T_FF from the paper's pseudoinverse.

    The least-effort contact forces f_c = G^+ (-w_g) that hold the weight wrench w_g, the joint torques
    tau = J_c^T f_c the fingers must apply for them, and the motor tension T with r_T T = tau in the
    least-squares sense.

    Parameters
    ----------
    G : (6, 3 n) numpy.ndarray
        The grasp matrix of the touching contacts.
    Jc_T : (6, 3 n) numpy.ndarray
        The contacts' Jacobian transposed (joint torque per contact force, m).
    r_T : (6,) numpy.ndarray
        Joint torque per newton of motor tension (m).
    weight_wrench : (6,) array_like
        The object's weight as a wrench (N, N*m).

    Returns
    -------
    (float, numpy.ndarray)
        T_FF (N, at least 0) and f_c (N).

    References
    ----------
    Paper (12).
    """
    f_c = np.linalg.pinv(G) @ (-np.asarray(weight_wrench, float))
    tau = Jc_T @ f_c
    T = float(r_T @ tau / (r_T @ r_T))
    return max(T, 0.0), f_c
