"""Verification of the UAV loops: the translational impedance loop (13), the attitude loop, their
time-scale separation, the hover equilibrium of each hybrid state, and the UAV + manipulator cascade.

Cascade (linearised at hover, per axis of F_m, R_b_i = I, attitude held): the manipulator's controller
cancels eta_man with the measured base acceleration x_u'', so with the payload (gripper, object) carried
at the effector, m_e = m + m_pl:
    m_e e'' = -K e - D e' - m_pl x_u''                 (effector error e = p - p*)
    (m_uav + m) x_u'' = -K_u x_u - D_u x_u' + K e + D e'  (the base reaction f_man = -f_act)
The paper argues stability of the cascade from the stability of each loop; its poles say whether that
holds for the gains given. The same loop is also assembled from the generated functions (UAV law,
manipulator controller, delta forward dynamics, the base reaction -J^-T tau) and linearised by CasADi at
hover: an independent check of the hand-derived model.
"""

from __future__ import annotations

import numpy as np

from ..control import linear
from ..control.impedance import attitude_gains, loop_gains
from ..control.uav import STATES, stack_mass, uav_control
from ..frames import rpy_matrix
from ..models.quadrotor import hover_margin, rotor_geometry
from ..numeric.bridge import evaluate
from ..params import Params
from .loop import analyse_loop, lemma_6_7, requirements, storage_proof
from .requirements import loop_checks, separations
from .results import UavVerdict


def cascade_ss(m_uav, K_u, D_u, m, m_pl, K, D) -> np.ndarray:
    """A matrix of the linearised UAV + manipulator cascade, state [x_u, x_u', e, e'] (one axis).

    Parameters
    ----------
    m_uav : float
        UAV mass (kg).
    K_u, D_u : float
        The UAV loop's stiffness (N/m) and damping (N*s/m).
    m : float
        The delta's lumped mass (kg).
    m_pl : float
        Its payload (kg).
    K, D : float
        The manipulator loop's stiffness (N/m) and damping (N*s/m).

    Returns
    -------
    numpy.ndarray
        4 x 4 (1/s).
    """
    mu = m_uav + m
    me = m + m_pl
    A = np.zeros((4, 4))
    A[0, 1] = 1.0
    A[1] = [-K_u / mu, -D_u / mu, K / mu, D / mu]
    A[2, 3] = 1.0
    A[3] = -m_pl / me * A[1] + np.array([0.0, 0.0, -K / me, -D / me])
    return A


def coupled_closed_loop(params: Params, state: int):
    """The UAV (reduced model (5), attitude held at R_des: the paper's high-authority assumption, base
    rotation rates neglected) and the delta (generated controller and forward dynamics) coupled through
    the base reaction f_man_m = -J^-T tau and the base acceleration the manipulator's controller measures.
    Returns (vector field Function x -> x', hover state x0), x = [p_b_i, v_b_i, theta, theta'] (12).

    The UAV's acceleration and the manipulator's base force depend on each other; the loop is closed by
    a Newton rootfinder on the UAV's acceleration (exactly, inside the CasADi graph).

    Parameters
    ----------
    params : Params
        The parameter set.
    state : int or Mode
        The hybrid state (the stack's mass).

    Returns
    -------
    (casadi.Function, numpy.ndarray)
        The vector field and the hover state.

    References
    ----------
    Paper (5), (7)-(10).
    """
    import casadi as ca

    from ..control.manipulator import manipulator_control
    from ..frames import rpy_matrix
    from ..models import delta as dm
    from ..numeric.bridge import to_casadi
    from ..numeric.workspace import Delta

    q, d = params.quadrotor, params.manipulator
    g = params.environment.gravity
    gu = loop_gains(params, "uav")
    gm = loop_gains(params, "manipulator")
    m_pl = stack_mass(params, state) - d.mass
    R_m_b = ca.DM(rpy_matrix(params.mount.rpy_m_b))
    p_ref_i, p_ref_m = ca.DM([0.0, 0.0, -1.0]), ca.DM(list(d.home))
    uav, ctrl = to_casadi(uav_control(params)), to_casadi(manipulator_control(params))
    fd, jac = to_casadi(dm.delta_forward_dynamics(params)), to_casadi(dm.delta_jacobian(d))
    x, a = ca.MX.sym("x", 12), ca.MX.sym("a", 3)
    p, v, th, dth = x[0:3], x[3:6], x[6:9], x[9:12]
    zero = ca.DM.zeros(3)
    out = uav(p, v, p_ref_i, ca.DM([gu.stiffness] * 3), ca.DM([gu.damping] * 3), 0.0, float(state))
    names = [o.name for o in uav_control(params).outputs]      # the cascade's law, or a fully actuated one's
    R_des, u_uav = out[names.index("R_des")], out[names.index("u_uav")]
    R = ca.reshape(R_des, 3, 3)
    g_m = ca.mtimes(R_m_b.T, ca.mtimes(R.T, ca.DM([0.0, 0.0, g])))

    def manipulator(a_i):
        a_m = ca.mtimes(R_m_b.T, ca.mtimes(R.T, a_i))
        tau = ctrl(th, dth, p_ref_m, ca.DM([gm.stiffness] * 3), ca.DM([gm.damping] * 3), g_m, a_m, zero, zero,
                   m_pl)[0]
        J = ca.reshape(jac(th)[0], 3, 3)
        f_man_m = -ca.solve(J.T, tau)
        ddth = fd(th, dth, tau, g_m, a_m, zero, zero, m_pl, zero)[0]
        return f_man_m, ddth

    f_man_m, _ = manipulator(a)
    residual = q.mass * a - (u_uav + ca.mtimes(R, ca.mtimes(R_m_b, f_man_m)))
    rf = ca.rootfinder("rf", "newton", ca.Function("res", [a, x], [residual]))
    a_star = rf(ca.DM.zeros(3), x)
    _, ddth = manipulator(a_star)
    F = ca.Function("coupled", [x], [ca.vertcat(v, a_star, dth, ddth)])
    x0 = np.concatenate([[0.0, 0.0, -1.0], np.zeros(3), Delta(d).ik(d.home), np.zeros(3)])
    return F, x0


def coupled_linearisation(params: Params, state: int) -> dict:
    """The coupled UAV + manipulator closed loop (``coupled_closed_loop``) linearised at hover by CasADi's
    Jacobian: its poles and stability.

    Parameters
    ----------
    params : Params
        The parameter set.
    state : int or Mode
        The hybrid state.

    Returns
    -------
    dict
        ``poles`` (rad/s), ``max_real_pole``, ``stable``, ``equilibrium_residual``, ``A``.
    """
    import casadi as ca

    F, x0 = coupled_closed_loop(params, state)
    xs = ca.MX.sym("xs", 12)
    A = np.asarray(ca.Function("A", [xs], [ca.jacobian(F(xs), xs)])(x0))
    ev = np.linalg.eigvals(A)
    return {"poles": ev[np.lexsort((ev.imag, ev.real))], "max_real_pole": float(np.max(ev.real)),
            "stable": bool(np.max(ev.real) < 0), "equilibrium_residual": float(np.max(np.abs(np.asarray(F(x0))))),
            "A": A}


def hover_equilibria(params: Params) -> dict:
    """Thrust of the UAV controller at rest on its setpoint, against (m_uav + m_stack) g, per state, and
    the rotor thrusts of the level hover trim with the stack at the effector's home (``hover_thrusts``):
    the stack's moment about the c.g. must be within the rotors' reach too.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    dict
        Per hybrid state: thrust_N, weight_N, relative_error, per_rotor_N, trim_rotor_N, rotor_limits_N,
        within_rotor_limits.

    References
    ----------
    Paper (1), (6).
    """
    R_m_b, p_m_b = np.asarray(rpy_matrix(params.mount.rpy_m_b), float), np.asarray(params.mount.p_m_b, float)
    p_home_b = p_m_b + R_m_b @ np.asarray(params.manipulator.home, float)
    sf = uav_control(params)
    g = params.environment.gravity
    q = params.quadrotor
    geo = rotor_geometry(q)
    gains = loop_gains(params, "uav")
    out = {}
    for name, s in STATES.items():
        r = evaluate(sf, p_b_i=[0, 0, -1], v_b_i=[0, 0, 0], p_ref=[0, 0, -1], K=[gains.stiffness] * 3,
                     D=[gains.damping] * 3, yaw_ref=[0.0], state=[s])
        weight = (q.mass + stack_mass(params, s)) * g
        # the cascade's thrust magnitude, or a fully actuated vehicle's upward force
        thrust = float(r["thrust"][0]) if "thrust" in r else float(-r["force"][2])
        room, i, trim = hover_margin(params, stack_mass(params, s), p_home_b)
        out[name] = {"thrust_N": thrust, "weight_N": weight, "relative_error": abs(thrust - weight) / weight,
                     "per_rotor_N": thrust / len(trim), "trim_rotor_N": trim.tolist(),
                     "rotor_limits_N": [geo["min"].tolist(), geo["max"].tolist()],
                     "trim_margin_N": room, "tightest_rotor": i + 1, "within_rotor_limits": room >= 0}
    return out


def verify_uav(params: Params, progress=None) -> UavVerdict:
    """All checks of the UAV: its loop (13), the attitude loop's separation, hover and the cascade.

    Parameters
    ----------
    params : Params
        The parameter set.
    progress : callable, optional
        Called with one line per step.

    Returns
    -------
    UavVerdict
        Numbers in SI units, a verdict with its reasons.

    References
    ----------
    Paper (5), (6), (13), Sec. III-A.
    """
    say = progress or (lambda msg: None)
    q = params.quadrotor
    gains = loop_gains(params, "uav")
    T = 1.0 / q.control_rate
    say("uav: translational loop (13): storage function, passivity, poles, sampled loop")
    loop = analyse_loop(gains.mass, [gains.stiffness] * 3, [gains.damping] * 3, T, q.control_rate,
                        storage_proof(3, ("p", "dp", "p_ref", "d", "K", "D", "m_uav")), **requirements(params))

    say("uav: attitude loop and time-scale separation")
    K_R, K_w = attitude_gains(params)
    att = [linear.loop_ss(J, [kr], [kw]) for J, kr, kw in zip(q.inertia, K_R, K_w)]
    att_poles = np.concatenate([linear.poles(s) for s in att])

    say("uav: hover equilibria and the UAV + manipulator cascade")
    hover = hover_equilibria(params)
    mg = loop_gains(params, "manipulator")
    cascade = {}
    for name, s in STATES.items():
        m_pl = stack_mass(params, s) - params.manipulator.mass
        A = cascade_ss(q.mass, gains.stiffness, gains.damping, params.manipulator.mass, m_pl, mg.stiffness, mg.damping)
        ev = np.linalg.eigvals(A)
        lin = coupled_linearisation(params, s)
        cascade[name] = {"payload_kg": m_pl, "poles": ev[np.lexsort((ev.imag, ev.real))],
                         "max_real_pole": float(np.max(ev.real)), "stable": bool(np.max(ev.real) < 0),
                         "coupled_nonlinear": {k: v for k, v in lin.items() if k != "A"}}
    seps = separations(params, "attitude")
    say("uav: its requirements")
    rq = loop_checks(params, "uav")
    reasons = list(loop["reasons"]) + [c.reason() for c in rq.failing]
    for sp_ in seps:
        if not sp_["ok"]:
            reasons.append(f"{sp_['faster']} loop only {sp_['ratio']:.3g}x faster than the {sp_['slower']} loop "
                           f"(< {sp_['required']:g}x, {sp_['parameter']})")
    for name, h in hover.items():
        if h["relative_error"] > 1e-9:
            reasons.append(f"hover thrust in {name} is not the weight")
        if not h["within_rotor_limits"]:
            i = h["tightest_rotor"]
            reasons.append(f"hover in {name} needs rotor {i} at {h['trim_rotor_N'][i - 1]:.3g} N (the stack's "
                           f"weight and moment), {-h['trim_margin_N']:.3g} N beyond its limits "
                           f"[{h['rotor_limits_N'][0][i - 1]:g}, {h['rotor_limits_N'][1][i - 1]:g}] N")
    for name, c in cascade.items():
        if not c["stable"]:
            reasons.append(f"UAV + manipulator cascade unstable in {name}")
        if not c["coupled_nonlinear"]["stable"]:
            reasons.append(f"coupled UAV + manipulator (generated functions, linearised) unstable in {name}")
    return UavVerdict(
        paper="(5), (6), (13), Sec. III-A", closed_loop="m_uav p'' + D p' + K (p - p*) = d  (per axis, F_i)",
        gains=gains, loop=loop, lemma_6_7=lemma_6_7(loop, "p = p*, p' = 0"), reasons=reasons,
        attitude={"K_R": K_R, "K_R_unit": "N*m/rad", "K_w": K_w, "K_w_unit": "N*m*s/rad",
                  "natural_frequency_rad_s": params.gains.attitude.natural_frequency,
                  "damping_ratio": params.gains.attitude.damping_ratio, "poles": att_poles,
                  "time_scale_ratio": seps[0]["ratio"], "time_scale_required": seps[0]["required"],
                  "separations": seps},
        hover=hover, cascade=cascade, requirements=list(rq.checks))
