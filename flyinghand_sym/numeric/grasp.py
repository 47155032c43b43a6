"""The grasp solves: the quasi-static closing of the fingers on the object, the default grasp with its
grasp matrix, and the tendon feed-forward that holds the object's weight (paper (3), (4), (11))."""

from __future__ import annotations

import copy
import dataclasses
from functools import cache, lru_cache

import casadi as ca
import numpy as np
from scipy.optimize import root

from ..control.gripper import tendon_feedforward
from ..frames import hover_gravity_m
from ..models.contact import coefficients, contact_structure, grasp_matrix
from ..models.gripper import gripper_statics, hand_shape, joint_pulleys, n_contacts, n_joints, tendon_excursion
from ..params import Params, default_params
from .bridge import evaluate, to_casadi


@cache
def _statics(gripper, obj, contact) -> ca.Function:
    """``fh_gripper_statics`` in CasADi with the contact law's coefficients an input: built once for every
    value of them (and of everything the statics does not depend on)."""
    key = dataclasses.replace(default_params(), gripper=gripper, object=obj, contact=contact)
    return to_casadi(gripper_statics(key, runtime=True))


MAX_JUMP = 0.2  # rad: the largest change of a joint angle over one continuation step of the closing


def close_on_object(params: Params, tension: float, c_o, q0=None, steps: int = 40) -> dict:
    """Quasi-static closing: the joint angles where the fingers rest under ``tension`` (N) against the
    object at ``c_o`` (m, F_e), each finger's own (a finger's balance involves its joints only), fingers of
    one shape once when the object is on the palm's axis (where they see it alike). Returns q, residual,
    penetrations.

    Parameters
    ----------
    params : Params
        The parameter set (``gripper``, ``contact``, ``object.radius``).
    tension : float
        Motor tension (N).
    c_o : 3-vector
        Object centre in F_e (m).
    q0 : sequence, optional
        Starting angles of every joint (rad, ``models.gripper.n_joints``); the open hand by default.
    steps : int, default 40
        Continuation steps of the tension.

    Returns
    -------
    dict
        ``q`` (rad, one per joint), ``residual`` (N*m), ``penetration`` (m, one per contact), ``p_contact``
        (m), ``n_contact``, ``converged``, ``free_closing`` (rad, the joints with no object).

    References
    ----------
    Paper (3), (11).
    """
    key = (params.gripper, params.object, params.contact, float(tension), tuple(np.asarray(c_o, float).tolist()),
           None if q0 is None else tuple(np.asarray(q0, float).tolist()), int(steps))
    return copy.deepcopy(_closing(*key))


@lru_cache(maxsize=32)
def _closing(gripper, obj, contact, tension: float, c_o: tuple, q0: tuple | None, steps: int) -> dict:
    """``close_on_object`` for its arguments (a run asks it up to three times with the same ones: the
    step choice, the closing setpoint and the default grasp)."""
    statics = _statics(gripper, obj, contact_structure(contact))
    coef = coefficients(contact)

    def F(q, T, c):
        return statics(q, T, c, coef)
    c_o = np.asarray(c_o, float)

    gp = gripper
    fingers = hand_shape(gp)
    nj = n_joints(gp)
    if q0 is not None and len(q0) != nj:
        raise ValueError(f"q0 has {len(q0)} angles; the hand has {nj} joints")
    t = tension / len(fingers)
    springs = np.array([k for f in fingers for k in f.springs])
    free = np.array(joint_pulleys(gp)) * t / springs
    on_axis = abs(c_o[0]) + abs(c_o[1]) == 0.0
    # continuation in the tension from the open hand: the quasi-static closing. A step whose solution jumps
    # by more than MAX_JUMP rad (on a stiff contact the solver can leap through the object to the free
    # closing) is halved, down to 1/2^12 of a step, so the fingers follow the object's surface
    qq = np.zeros(nj) if q0 is None else np.asarray(q0, float).copy()
    done: dict = {}
    for f in fingers:
        sl = slice(f.joint0, f.joint0 + f.n)
        shape = (f.lengths, f.pulleys, f.springs)
        if on_axis and shape in done:
            qq[sl] = done[shape]
            continue

        def solve(x, T_k, sl=sl):
            def res_k(xx):
                full = qq.copy()
                full[sl] = xx
                return np.asarray(F(full, T_k, c_o)[0]).reshape(-1)[sl]
            return root(res_k, x, method="hybr", options={"xtol": 1e-13}).x

        x = qq[sl].copy()
        T_prev, dT = 0.0, tension / steps
        while T_prev < tension * (1 - 1e-12):
            T_k = min(tension, T_prev + dT)
            x_k = solve(x, T_k)
            if np.max(np.abs(x_k - x)) > MAX_JUMP and dT > tension / steps / 4096:
                dT /= 2
                continue
            x, T_prev, dT = x_k, T_k, min(2 * dT, tension / steps)
        qq[sl] = x
        done[shape] = x
    out = F(qq, tension, c_o)
    scale = max(joint_pulleys(gp)) * max(t, 1e-9)
    ok = bool(np.max(np.abs(np.asarray(out[0]))) < 1e-9 * scale)
    return {"q": qq, "residual": np.asarray(out[0]).reshape(-1), "penetration": np.asarray(out[1]).reshape(-1),
            "p_contact": np.asarray(out[2]).reshape(-1), "n_contact": np.asarray(out[3]).reshape(-1),
            "converged": ok, "free_closing": free}


def closing_setpoint(params: Params, q) -> float:
    """The gripper's closing setpoint for fingers at q: the tendon's excursion at the motor, the fingers' mean
    sum_i r_i q_i plus the tendon's stretch at ``gripper.closing_tension`` (m).

    Parameters
    ----------
    params : Params
        The parameter set.
    q : sequence
        Joint angles (rad), one per joint.

    Returns
    -------
    float
        s (m), closing positive.

    References
    ----------
    Paper (11).
    """
    gp = params.gripper
    exc = float(np.mean([float(e) for e in tendon_excursion(params, q)]))
    return exc + gp.closing_tension / gp.tendon_stiffness


def default_grasp(params: Params) -> dict:
    """The default grasp: the fingers closed at gripper.closing_tension on the object at its grasp
    point (its radius above the palm, F_e), with the grasp matrix G of its contacts (paper (4)),
    their Hunt-Crossley normal forces (N) and which of them touch.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    dict
        ``closing`` (``close_on_object``'s result), ``G`` (6 x 3 n, n the contacts), ``normal_forces`` (N, n),
        ``in_contact`` (bool, n).
    """
    R = params.object.radius
    c = np.array([0.0, 0.0, R])
    g = close_on_object(params, params.gripper.closing_tension, c)
    nc = n_contacts(params.gripper)
    p = g["p_contact"].reshape(nc, 3) - c  # contact points in F_o (origin at the centre, axes of F_e)
    n = g["n_contact"].reshape(nc, 3)
    G = evaluate(grasp_matrix(nc), p_c=p.reshape(-1), n_c=n.reshape(-1))["G"].reshape(6, 3 * nc, order="F")
    cp = params.contact
    pen = g["penetration"]
    fn = cp.stiffness * np.maximum(pen, 0) ** cp.exponent
    return {"closing": g, "G": G, "normal_forces": fn, "in_contact": pen > 0}


def held_tension(params: Params, state: str, grasp: dict | None = None) -> float:
    """The tendon's feed-forward tension the mission holds in a hybrid state once the grasp has closed (the
    commanded ``T_ff``, the firmware's ``T_CLOSE`` and ``T_HOLD``): 0 in free flight (the hand open), the
    closing tension in the dock, the closing tension and the weight's hold (``weight_feedforward``) in the
    aerial grasp.

    Parameters
    ----------
    params : Params
        The parameter set.
    state : {"free_flight", "dock", "aerial_grasp"}
        The hybrid state.
    grasp : dict, optional
        ``default_grasp(params)`` when the caller has it.

    Returns
    -------
    float
        T_FF (N).

    References
    ----------
    Paper (11), (12).
    """
    if state == "free_flight":
        return 0.0
    hold = float(weight_feedforward(params, grasp or default_grasp(params))["T_ff_N"]) if state == "aerial_grasp" \
        else 0.0
    return params.gripper.closing_tension + hold


def weight_feedforward(params: Params, grasp: dict) -> dict:
    """The aerial-grasp feed-forward: the tendon tension that holds the object's weight (G^+ route).

    Parameters
    ----------
    params : Params
        The parameter set.
    grasp : dict
        ``default_grasp``'s result.

    Returns
    -------
    dict
        ``T_ff_N`` (N), the contact forces (N) and the pieces of the pseudoinverse route.

    References
    ----------
    Paper (12).
    """
    gp = params.gripper
    F = _statics(params.gripper, params.object, contact_structure(params.contact))
    nj, nc = n_joints(gp), n_contacts(gp)
    q = ca.SX.sym("q", nj)
    c = np.array([0.0, 0.0, params.object.radius])
    x = F(q, gp.closing_tension, c, coefficients(params.contact))[2]
    J = np.asarray(ca.Function("J", [q], [ca.jacobian(x, q)])(grasp["closing"]["q"]))  # 3 nc x nj
    G = grasp["G"]
    Rblk = np.zeros((3 * nc, 3 * nc))
    for i in range(nc):
        Rblk[3 * i:3 * i + 3, 3 * i:3 * i + 3] = G[:3, 3 * i:3 * i + 3]
    Jc_T = -J.T @ Rblk  # joint torques of contact forces (given on the object, in contact frames)
    r_T = np.array(joint_pulleys(gp)) / len(gp.fingers)
    g_o = hover_gravity_m(params.mount.rpy_m_b, params.environment.gravity)  # F_e, F_o parallel to F_m
    w_g = np.r_[params.payload.object_mass * g_o, np.zeros(3)]
    T_ff, f_c = tendon_feedforward(G, Jc_T, r_T, w_g)
    return {"T_ff_N": T_ff, "tau_ff_Nm": T_ff * gp.motor_pulley, "contact_forces": f_c,
            "balance_residual": float(np.max(np.abs(G @ f_c + w_g)))}
