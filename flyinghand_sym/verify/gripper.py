"""Verification of the gripper: its impedance loop (13) on the tendon coordinate per hybrid state, and
the default grasp of the default object: rank and conditioning of G, force closure, and the largest pull
it holds before slipping.

Grasp: the fingers closed quasi-statically with ``gripper.closing_tension`` on the sphere seated on the
palm; the contact normal forces are those of the Hunt-Crossley contacts at that equilibrium.

Force closure (frictional point contacts, friction cones linearised by ``CONE_EDGES``-sided inscribed
pyramids, a conservative test): G has rank 6 and an internal force exists strictly inside every cone,
found by the LP  max s  s.t.  G f = 0,  f = sum_i sum_j a_ij e_ij,  a_ij >= s,  sum a_ij = 1.
Largest pull: with the normal forces of the closing fixed and the tangential forces free inside the
pyramids, the largest P such that the hand can apply -P e_z to the object (pulling it off the wall
towards the palm) while every other wrench component balances: an LP.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from ..control.impedance import loop_gains, loop_rate
from ..models.environment import NAMES
from ..numeric.grasp import (  # noqa: F401  (re-exported)
    closing_setpoint,
    default_grasp,
    held_tension,
    weight_feedforward,
)
from ..params import Params
from .loop import analyse_loop, lemma_6_7, range_reasons, requirements, storage_proof
from .passivity import friction_dissipation
from .requirements import loop_checks, separations
from .results import GripperVerdict

CONE_EDGES = 8


def _cone_edges(mu: float) -> np.ndarray:
    ang = 2 * np.pi * np.arange(CONE_EDGES) / CONE_EDGES
    r = mu * np.cos(np.pi / CONE_EDGES)  # inscribed pyramid
    return np.stack([r * np.cos(ang), r * np.sin(ang), np.ones(CONE_EDGES)], axis=1)  # (edges, 3) in (t1, t2, n)


def force_closure(G: np.ndarray, contacts: np.ndarray, mu: float) -> dict:
    """LP margin of an internal force strictly inside the (linearised) cones of the touching contacts.

    Parameters
    ----------
    G : numpy.ndarray
        The grasp matrix (6 x 3n, n the contacts).
    contacts : numpy.ndarray
        Which contacts touch (bool, n).
    mu : float
        Friction coefficient (-).

    Returns
    -------
    dict
        ``rank`` of G over the touching contacts, ``internal_force_margin``, ``force_closure``.

    References
    ----------
    Paper (4).
    """
    edges = _cone_edges(mu)
    if not np.any(contacts):
        return {"rank": 0, "internal_force_margin": 0.0, "force_closure": False}
    cols = []
    for i in np.flatnonzero(contacts):
        for e in edges:
            cols.append(G[:, 3 * i:3 * i + 3] @ e)
    W = np.array(cols).T  # 6 x m primitive wrenches
    m = W.shape[1]
    # variables [a (m), s]; maximise s
    c = np.zeros(m + 1)
    c[-1] = -1.0
    A_eq = np.zeros((7, m + 1))
    A_eq[:6, :m] = W
    A_eq[6, :m] = 1.0
    b_eq = np.r_[np.zeros(6), 1.0]
    A_ub = np.hstack([-np.eye(m), np.ones((m, 1))])  # s - a_ij <= 0
    res = linprog(c, A_ub=A_ub, b_ub=np.zeros(m), A_eq=A_eq, b_eq=b_eq, bounds=[(0, None)] * m + [(None, None)])
    margin = float(-res.fun) if res.status == 0 else 0.0
    rank = int(np.linalg.matrix_rank(G[:, np.repeat(contacts, 3)], tol=1e-9 * np.linalg.norm(G)))
    return {"rank": rank, "internal_force_margin": margin, "force_closure": bool(rank == 6 and margin > 1e-9)}


def max_pull(G: np.ndarray, fn: np.ndarray, mu: float) -> float:
    """Largest pull P (N) along -z of F_o the grasp holds with its normal forces fixed (LP).

    Parameters
    ----------
    G : numpy.ndarray
        The grasp matrix (6 x 3n, n the contacts).
    fn : numpy.ndarray
        The contacts' normal forces (N, n).
    mu : float
        Friction coefficient (-).

    Returns
    -------
    float
        P (N); NaN when the LP fails.
    """
    edges = _cone_edges(mu)
    touching = np.flatnonzero(fn > 0)
    if touching.size == 0:
        return 0.0
    # tangential force at contact i = fn_i * sum_j b_ij (e_ij,t), sum_j b_ij = 1, b >= 0 (inside the pyramid)
    cols, rows_sum = [], []
    const = np.zeros(6)
    for k, i in enumerate(touching):
        Gi = G[:, 3 * i:3 * i + 3]
        const += Gi @ np.array([0.0, 0.0, fn[i]])
        for e in edges:
            cols.append(Gi @ (fn[i] * np.array([e[0], e[1], 0.0])))
            rows_sum.append(k)
    W = np.array(cols).T
    m = W.shape[1]
    # variables [b (m), P]: W b + const = -P e_z (force), 0 for the other components; maximise P
    target = np.zeros((6, 1))
    target[2, 0] = 1.0
    A_eq = np.hstack([W, target])
    b_eq = -const
    A_ub = np.zeros((len(touching), m + 1))
    for j, k in enumerate(rows_sum):
        A_ub[k, j] = 1.0
    res = linprog(np.r_[np.zeros(m), -1.0], A_ub=A_ub, b_ub=np.ones(len(touching)), A_eq=A_eq, b_eq=b_eq,
                  bounds=[(0, None)] * m + [(None, None)])
    return float(res.x[-1]) if res.status == 0 else float("nan")


def guard_travel(params: Params, grasp: dict) -> dict:
    """Whether the board's guard can see a lost grasp (the fingers closing on nothing): its tendon's load, the
    impedance law's force K_h (s - s*), must fall ``states.grasp_lost_load`` below the feed-forward within the
    tendon the potentiometer reads (one spool turn, 2 pi r_m) beyond the grasp's setpoint s*.

    Parameters
    ----------
    params : Params
        The parameter set.
    grasp : dict
        ``numeric.grasp.default_grasp``'s result.

    Returns
    -------
    dict
        ``needed_m`` (grasp_lost_load / K_h), ``travel_m`` (2 pi r_m - s*), ``largest_load_N`` (K_h times the
        travel) and ``sees_a_lost_grasp``.
    """
    K_h = loop_gains(params, "gripper").stiffness
    travel = 2 * np.pi * params.gripper.motor_pulley - closing_setpoint(params, grasp["closing"]["q"])
    need = params.states.grasp_lost_load / K_h
    return {"needed_m": float(need), "travel_m": float(travel), "largest_load_N": float(K_h * travel),
            "sees_a_lost_grasp": bool(need < travel)}


def verify_gripper(params: Params, progress=None) -> GripperVerdict:
    """All checks of the gripper: the tendon loop (13), its separation, the default grasp and its pull.

    Parameters
    ----------
    params : Params
        The parameter set.
    progress : callable, optional
        Called with one line per step.

    Returns
    -------
    GripperVerdict
        Numbers in SI units, a verdict with its reasons.

    References
    ----------
    Paper (4), (11), (12), (13).
    """
    say = progress or (lambda msg: None)
    gp = params.gripper
    gains = loop_gains(params, "gripper")
    rate = loop_rate(params, "gripper")
    T = 1.0 / rate
    say("gripper: tendon-coordinate loop (13) per state")
    loop = analyse_loop(gp.actuator_mass, [gains.stiffness], [gains.damping], T, rate,
                        storage_proof(1, ("s", "ds", "s_ref", "d", "K_h", "D_h", "m_h")),
                        rate_filter=params.firmware.rate_filter, **requirements(params))
    say("gripper: default grasp (closing statics, G, force closure, largest pull)")
    grasp = default_grasp(params)
    G = grasp["G"]
    s = np.linalg.svd(G[:, np.repeat(grasp["in_contact"], 3)], compute_uv=False)
    fc = force_closure(G, grasp["in_contact"], params.contact.friction)
    pull = max_pull(G, grasp["normal_forces"], params.contact.friction)
    ff = weight_feedforward(params, grasp)
    sep = separations(params, "gripper")[0]
    say("gripper: the contacts' friction dissipates (sampled states of fh_contact_force)")
    fric = friction_dissipation(params.contact)
    say("gripper: its requirements, and the tendon loop over the gains the firmware accepts")
    rq = loop_checks(params, "gripper")
    gr = rq.gain_range
    reasons = list(loop["reasons"]) + range_reasons(gr, "gripper", stability=False) + [c.reason() for c in rq.failing]
    if not fric["dissipative"]:
        reasons.append(f"the contacts' friction gives energy ({fric['min_dissipation_W']:.3g} W at a sampled state)")
    if not sep["ok"]:
        reasons.append(f"gripper loop only {sep['ratio']:.3g}x faster than the manipulator loop "
                       f"(< {sep['required']:g}x, {sep['parameter']})")
    if not np.any(grasp["in_contact"]):
        reasons.append(f"the default grasp does not touch the object (gripper.closing_tension = {gp.closing_tension:g} "
                       "N)")
    if not fc["force_closure"]:
        reasons.append("the default grasp is not force closure")
    guard = guard_travel(params, grasp)
    if not guard["sees_a_lost_grasp"]:
        reasons.append(f"the board's guard cannot see a lost grasp: states.grasp_lost_load = "
                       f"{params.states.grasp_lost_load:g} N needs {1e3 * guard['needed_m']:.3g} mm of tendon beyond "
                       f"the grasp's setpoint at K_h = {gains.stiffness:.4g} N/m, and the potentiometer reads only "
                       f"{1e3 * guard['travel_m']:.3g} mm beyond it: lower states.grasp_lost_load below "
                       f"{guard['largest_load_N']:.3g} N, or raise gains.gripper.natural_frequency")
    if not (pull >= params.object.release_force):
        reasons.append(f"the grasp holds {pull:.3g} N before slipping, less than the release force "
                       f"{params.object.release_force:g} N")
    summary = {"stiffness": gains.stiffness, "damping": gains.damping, "ofp_index": loop["ofp_index"],
               "ifp_index": loop["ifp_index"], "poles": loop["poles"],
               "zero_state_observable": loop["zero_state_observable"],
               "discrete": {k: loop["discrete"][k] for k in ("sample_time_s", "spectral_radius",
                                                             "max_stable_sample_time_s")}}
    return GripperVerdict(
        paper="(11), (12), (13), (4)", closed_loop="m_h s'' + D_h s' + K_h (s - s*) = d  (tendon coordinate)",
        gains=gains, loop=loop, lemma_6_7=lemma_6_7(loop, "s = s*, s' = 0"), reasons=reasons, separation=sep,
        states={name: dict(summary, feed_forward_tension_N=held_tension(params, name, grasp))
                for name in NAMES.values()},
        weight_feedforward={k: v for k, v in ff.items() if k != "contact_forces"},
        grasp={"closing_tension_N": gp.closing_tension, "joint_angles_rad": grasp["closing"]["q"].tolist(),
               "contacts_touching": int(np.sum(grasp["in_contact"])),
               "normal_forces_N": grasp["normal_forces"].tolist(), "G_rank": fc["rank"],
               "G_singular_values": s.tolist(),
               "G_condition": float(s[0] / s[-1]) if len(s) and s[-1] > 0 else float("inf"),
               "force_closure": fc["force_closure"], "internal_force_margin": fc["internal_force_margin"],
               "max_pull_N": pull, "release_force_N": params.object.release_force,
               "friction": params.contact.friction},
        friction=fric, gain_range=gr, requirements=list(rq.checks))
