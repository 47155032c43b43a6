"""UAV control: the position impedance law (paper (5), (6) and the law of Sec. III-A) and an SO(3)
attitude controller that makes the paper's "high attitude control authority" real.

Position: with the thrust vector chosen as f_p R_b_i (-e_z) = u_uav - m g e_z (6), the reduced model (5)
becomes m v' = u_uav + F_ext, and u_uav = -K (p - p*) - D p' - u_FF with u_FF = m_stack g e_z, m_stack the
manipulator, the gripper and, in the aerial-grasp state, the object (their weight reaches the UAV as part
of F_ext). The thrust magnitude is f_p = |u_uav - m g e_z| and the desired body z axis
b_3 = -(u_uav - m g e_z) / f_p; with the yaw setpoint psi, b_1 is the projection of (cos psi, sin psi, 0)
orthogonal to b_3 (R_des = [b_1, b_2, b_3]).

Thrust limit (not in the paper, which leaves it to the autopilot): rotors push only upwards along their
axis, so F = u_uav - m g e_z is limited before (6) to an upward part of at least the rotors' least total
thrust, F_up = max(-F_z, 4 f_min), and a horizontal part of at most F_up tan(quadrotor.max_tilt) (scaled,
its direction kept). Inside that cone (the paper's mission, every hover) F is unchanged and so is the
loop (13); outside it the law asks for what the UAV cannot do upright, and the ``limited`` output says
so. Without it a large disturbance could command the UAV upside down.

Attitude (geometric, on SO(3)): e_R = 1/2 vee(R_d^T R - R^T R_d), e_w = w (rest setpoint),
M_p = -K_R e_R - K_w e_w + w x J w. About hover it is J e'' + K_w e' + K_R e = 0 per axis, so
K_R = J w_a^2, K_w = 2 z_a J w_a.
"""

from __future__ import annotations

import math
from functools import cache

import sympy as sp

from ..frames import cross, quat_to_rot, vec, vee
from ..models.delta import num
from ..models.environment import STATES, Mode
from ..models.quadrotor import fully_actuated, thrust_range
from ..params import Params
from ..status import UavStatus
from ..symbolic import Chain, Port, SymbolicFunction
from .impedance import impedance_law, stack_mass

__all__ = ["STATES", "attitude_control", "stack_mass", "uav_control"]


def _position_law(params: Params):
    """The position impedance law's symbols, chain and force: u_uav = -K (p - p*) - D p' - m_stack g e_z and
    F = u_uav - m g e_z, the force the rotors are to give in F_i (paper (5), (6))."""
    q = params.quadrotor
    m, g = num(q.mass), num(params.environment.gravity)
    p, v, p_ref = vec("p_b_i"), vec("v_b_i"), vec("p_ref")
    K, D = vec("K"), vec("D")
    yaw, state = sp.Symbol("yaw_ref", real=True), sp.Symbol("state", real=True)
    m_stack = sp.Piecewise((num(stack_mass(params, Mode.AERIAL_GRASP)), state > Mode.AERIAL_GRASP - 0.5),
                           (num(stack_mass(params, Mode.FREE_FLIGHT)), True))
    ch = Chain("uc_")
    e_z = sp.Matrix([0, 0, 1])
    u = ch.let_matrix("u", impedance_law(p, v, p_ref, K, D, m_stack * g * e_z))
    Fu = ch.let_matrix("Fu", u - m * g * e_z)     # = f_p R_b_i (-e_z), paper (6), before the limit
    return p, v, p_ref, K, D, yaw, state, ch, u, Fu


def _position_ports(p, v, p_ref, K, D, yaw, state) -> tuple:
    """The position law's inputs, as both UAV laws take them."""
    return (Port("p_b_i", p, "UAV position in F_i (m)"), Port("v_b_i", v, "UAV velocity in F_i (m/s)"),
            Port("p_ref", p_ref, "position setpoint p*_b_i (m)"), Port("K", K, "per-axis stiffness (N/m)"),
            Port("D", D, "per-axis damping (N*s/m)"), Port("yaw_ref", sp.Matrix([yaw]), "yaw setpoint (rad)"),
            Port("state", sp.Matrix([state]), "hybrid state: 0 free flight, 1 dock, 2 aerial grasp"))


def _uav_force_control(params: Params) -> SymbolicFunction:
    """``fh_uav_control`` of a fully actuated vehicle: the same impedance law, its force F = u_uav - m g e_z
    given by the rotors as it is (no tilt: the allocation takes the whole wrench), the attitude held level at
    the yaw setpoint."""
    p, v, p_ref, K, D, yaw, state, ch, u, Fu = _position_law(params)
    R_des = sp.Matrix([[sp.cos(yaw), -sp.sin(yaw), 0], [sp.sin(yaw), sp.cos(yaw), 0], [0, 0, 1]])
    known = sp.Or(*[sp.Eq(state, v) for v in STATES.values()])
    status = sp.Piecewise((UavStatus.UNKNOWN_STATE.value, sp.Not(known)), (UavStatus.OK.value, True))
    return SymbolicFunction(
        name="fh_uav_control",
        inputs=_position_ports(p, v, p_ref, K, D, yaw, state),
        outputs=(Port("force", Fu, "the force the rotors are to give, u_uav - m g e_z, in F_i (N)"),
                 Port("R_des", R_des, "desired attitude R_b_i (level at the yaw setpoint), 3x3 column-major"),
                 Port("u_uav", u, "impedance force u_uav in F_i (N)"),
                 Port("status", sp.Matrix([status]), "0 ok; 3 state not 0, 1 or 2")),
        doc="UAV position impedance law u = -K (p - p*) - D p' - m_stack g e_z for a fully actuated vehicle: the "
            "rotors give F = u - m g e_z with the attitude held level at the yaw setpoint (the loop (13) as the "
            "cascade's, with no tilt in between).",
        paper_ref="paper (5), (6), Sec. III-A, for a fully actuated vehicle", intermediates=ch.as_tuple(),
        status_doc="3: the hybrid state is not 0, 1 or 2 (outputs zeroed)")


@cache
def uav_control(params: Params) -> SymbolicFunction:
    """The UAV's position impedance law and the input transform as a generated function, ``fh_uav_control``.

    Parameters
    ----------
    params : Params
        The parameter set (``quadrotor`` mass in kg, rotor limits in N, ``max_tilt`` in rad; the stack's
        masses).

    Returns
    -------
    SymbolicFunction
        p_b_i (m), v_b_i (m/s), p_ref (m), K (N/m), D (N*s/m), yaw_ref (rad), state -> thrust (N), R_des,
        u_uav (N), limited, status (``UavStatus``).

    References
    ----------
    Paper (5), (6), Sec. III-A.
    """
    q = params.quadrotor
    if fully_actuated(q):
        return _uav_force_control(params)
    n = len(q.rotors)
    p, v, p_ref, K, D, yaw, state, ch, u, Fu = _position_law(params)
    up_min = num(thrust_range(q)[0])               # every rotor at its least thrust
    up = ch.let("up", sp.Max(-Fu[2], up_min))     # the upward part, at least the rotors' least thrust
    h = ch.let("h", sp.sqrt(Fu[0] ** 2 + Fu[1] ** 2))
    h_max = ch.let("hmax", up * num(math.tan(q.max_tilt)))
    over = h > h_max                               # h > h_max >= 0: h > 0 wherever the scale divides by it
    sc = ch.let("sc", sp.Piecewise((h_max / sp.Piecewise((h, over), (1, True)), over), (1, True)))
    F = ch.let_matrix("F", sp.Matrix([sc * Fu[0], sc * Fu[1], -up]))
    limited = sp.Piecewise((1, sp.Or(over, -Fu[2] < up_min)), (0, True))
    fp = ch.let("fp", sp.sqrt(F[0] ** 2 + F[1] ** 2 + F[2] ** 2))
    ok = fp > num(1e-6)
    ifp = ch.let("ifp", 1 / sp.Piecewise((fp, ok), (1, True)))
    b3 = ch.let_matrix("b3", -F * ifp)
    b1c = sp.Matrix([sp.cos(yaw), sp.sin(yaw), 0])
    b2r = ch.let_matrix("b2r", cross(b3, b1c))
    n2 = ch.let("n2", sp.sqrt(b2r[0] ** 2 + b2r[1] ** 2 + b2r[2] ** 2))
    ok2 = n2 > num(1e-6)
    b2 = ch.let_matrix("b2", b2r / sp.Piecewise((n2, ok2), (1, True)))
    b1 = ch.let_matrix("b1", cross(b2, b3))
    R_des = sp.Matrix.hstack(b1, b2, b3)
    known = sp.Or(*[sp.Eq(state, v) for v in STATES.values()])
    status = sp.Piecewise((UavStatus.UNKNOWN_STATE.value, sp.Not(known)),
                          (UavStatus.NO_THRUST_DIRECTION.value, sp.Not(ok)),
                          (UavStatus.NO_YAW_DIRECTION.value, sp.Not(ok2)), (UavStatus.OK.value, True))
    return SymbolicFunction(
        name="fh_uav_control",
        inputs=_position_ports(p, v, p_ref, K, D, yaw, state),
        outputs=(Port("thrust", sp.Matrix([fp]), "total thrust f_p (N)"),
                 Port("R_des", R_des, "desired attitude R_b_i, 3x3 column-major"),
                 Port("u_uav", u, "impedance force u_uav in F_i (N)"),
                 Port("limited", sp.Matrix([limited]),
                      "1 if the thrust vector was limited (tilt beyond quadrotor.max_tilt, or less upward thrust "
                      f"than {n} min_rotor_thrust asked), else 0"),
                 Port("status", sp.Matrix([status]), "0 ok; 1 no thrust direction (the limited thrust below 1e-6 N: "
                      "only with quadrotor.min_rotor_thrust < 2.5e-7 N and free fall asked); 2 yaw undefined; "
                      "3 state not 0, 1 or 2")),
        doc="UAV position impedance law u = -K (p - p*) - D p' - m_stack g e_z and the input transform (6): "
            "thrust magnitude and desired attitude for a yaw setpoint, the thrust vector limited to an upward "
            f"part of at least {n} min_rotor_thrust and a tilt of at most quadrotor.max_tilt.",
        paper_ref="paper (5), (6), Sec. III-A", intermediates=ch.as_tuple(),
        status_doc="1: the thrust vector after the limit is shorter than 1e-6 N and has no direction; the limit "
                   f"keeps at least {n} min_rotor_thrust upward, so this happens only when min_rotor_thrust < 2.5e-7 N "
                   "and u_uav - m g e_z = 0 (free fall) is asked; otherwise free fall gives the least thrust, "
                   "level, with limited = 1. 2: the thrust axis is along the yaw heading. 3: the hybrid state is not "
                   "0, 1 or 2 (outputs zeroed)")


@cache
def attitude_control(params: Params) -> SymbolicFunction:
    """The geometric attitude controller on SO(3) as a generated function, ``fh_attitude_control``.

    Parameters
    ----------
    params : Params
        The parameter set (``quadrotor.inertia``, kg*m^2).

    Returns
    -------
    SymbolicFunction
        q_b_i, omega_b (rad/s), R_des, K_R (N*m/rad), K_w (N*m*s/rad) -> M_p (N*m), e_R.

    References
    ----------
    Paper Sec. III-A (high attitude control authority).
    """
    J = sp.diag(*[num(x) for x in params.quadrotor.inertia])
    q, w, R_d = vec("q_b_i", 4), vec("omega_b"), sp.Matrix(3, 3, list(vec("R_des", 9)))
    R_d = R_d.T  # the input is column-major: element (i, j) at 3 j + i
    K_R, K_w = vec("K_R"), vec("K_w")
    ch = Chain("ac_")
    s2 = ch.let("s2", 2 / sum(x ** 2 for x in q))       # the rotation of q / |q|, no square root
    R = ch.let_matrix("R", quat_to_rot(list(q), s2))
    E = ch.let_matrix("E", R_d.T * R - R.T * R_d)
    e_R = ch.let_matrix("eR", vee(E) / 2)
    M = sp.Matrix([-K_R[i] * e_R[i] - K_w[i] * w[i] for i in range(3)]) + cross(w, J * w)
    return SymbolicFunction(
        name="fh_attitude_control",
        inputs=(Port("q_b_i", q, "attitude quaternion (w, x, y, z)"), Port("omega_b", w, "body rate (rad/s)"),
                Port("R_des", sp.Matrix(vec("R_des", 9)), "desired attitude R_b_i, 3x3 column-major"),
                Port("K_R", K_R, "attitude stiffness per body axis (N*m/rad)"),
                Port("K_w", K_w, "rate damping per body axis (N*m*s/rad)")),
        outputs=(Port("M_p", M, "control torque M_p in F_b (N*m)"),
                 Port("e_R", e_R, "attitude error vee(R_d^T R - R^T R_d)/2 (-)")),
        doc="Geometric attitude controller on SO(3): M = -K_R e_R - K_w w + w x J w.",
        paper_ref="paper Sec. III-A (high attitude control authority)", intermediates=ch.as_tuple())
