"""Verification of the manipulator's impedance loop (paper (8)-(10), (13)).

1. Symbolic: substituting the controller of ``control.manipulator`` into the lumped-mass dynamics of
   ``models.delta`` gives (m + m_pl) p'' + D p' + K (p - p*) = d - m_pl a_base (13), and the storage
   function V = T + P satisfies dV/dt = p'^T d_eff - p'^T D p' (SymPy proves both).
2. python-control + cvxopt: OFP / IFP indices, zero-state observability, poles, damping.
3. The sampled loop at the firmware rate as the firmware runs it (ZOH, its readings a sample late, the rate
   from two readings through ``firmware.rate_filter``): spectral radius and the largest
   stable sample time.
4. Sweeps: the payload range (poles, damping, sampled stability) and the workspace (the nonlinear
   loop built from the generated functions, linearised at sampled setpoints, against the design).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..control import linear
from ..control.impedance import loop_gains, loop_rate
from ..control.manipulator import manipulator_control, symbolic_closed_loop  # noqa: F401  (re-exported)
from ..control.uav import STATES, stack_mass
from ..frames import hover_gravity_m
from ..models import delta as dm
from ..models.environment import Mode
from ..numeric.bridge import to_casadi
from ..numeric.workspace import Delta, sample_workspace
from ..params import Params
from . import passivity
from .loop import analyse_loop, lemma_6_7, range_reasons, requirements
from .requirements import loop_checks, multirate_check
from .results import ManipulatorVerdict

IFP_TOL = passivity.IFP_TOL
POLE_RTOL = 1e-6  # workspace linearisation vs design


def _loop_summary(m_eff: float, K: float, D: float, T: float, rate_filter: float | None = None) -> dict:
    sys = linear.loop_ss(m_eff, [K] * 3, [D] * 3)
    wn, zeta, _ = linear.damping(sys)
    sd = linear.sampled_loop(m_eff, [K] * 3, [D] * 3, T, delay=1, rate_filter=rate_filter)
    return {"poles": linear.poles(sys), "natural_frequency": float(wn[0]), "damping_ratio": float(zeta[0]),
            "spectral_radius": linear.spectral_radius(sd), "discrete_poles": np.linalg.eigvals(sd.A),
            "max_stable_sample_time_s": linear.max_stable_sample_time(m_eff, [K] * 3, [D] * 3, delay=1,
                                                                      rate_filter=rate_filter)}


def pole_set_distance(a, b) -> float:
    """Largest distance from a pole of either set to the nearest pole of the other (rad/s).

    Parameters
    ----------
    a, b : array_like
        Two pole sets (rad/s, complex).

    Returns
    -------
    float
        The distance (rad/s).
    """
    a, b = np.asarray(a, complex), np.asarray(b, complex)
    dist = np.abs(a[:, None] - b[None, :])
    return float(max(dist.min(axis=1).max(), dist.min(axis=0).max()))


def workspace_sweep(params: Params, n: int, rng: np.random.Generator) -> dict:
    """Linearise the nonlinear closed loop (generated controller + delta forward dynamics, gravity on,
    gripper carried) at ``n`` sampled setpoints and compare its poles with the design of (13).

    Parameters
    ----------
    params : Params
        The parameter set.
    n : int
        Setpoints.
    rng : numpy.random.Generator
        The sampler (seeded by the caller).

    Returns
    -------
    dict
        Per setpoint: p_ref_m (m), theta (rad), the poles; the largest relative deviation and real pole.

    References
    ----------
    Paper (8)-(10), (13).
    """
    d = params.manipulator
    g_m = hover_gravity_m(params.mount.rpy_m_b, params.environment.gravity)
    gains = loop_gains(params, "manipulator")
    m_pl = params.payload.gripper_mass
    ctrl = to_casadi(manipulator_control(params))
    fd = to_casadi(dm.delta_forward_dynamics(params))
    th, dth, pref = ca.SX.sym("th", 3), ca.SX.sym("dth", 3), ca.SX.sym("pref", 3)
    zero = ca.DM.zeros(3)
    K, D = ca.DM([gains.stiffness] * 3), ca.DM([gains.damping] * 3)
    tau = ctrl(th, dth, pref, K, D, g_m, zero, zero, zero, m_pl)[0]
    ddth = fd(th, dth, tau, g_m, zero, zero, zero, m_pl, zero)[0]
    x = ca.vertcat(th, dth)
    F = ca.vertcat(dth, ddth)
    lin = ca.Function("lin", [x, pref], [ca.jacobian(F, x), F, tau])
    design = linear.poles(linear.loop_ss(d.mass + m_pl, [gains.stiffness] * 3, [gains.damping] * 3))
    ws = sample_workspace(d, per_axis=11)
    delta = Delta(d)
    pick = rng.choice(len(ws.points), size=min(n, len(ws.points)), replace=False)
    rows = []
    for i in sorted(pick):
        p_ref = ws.points[i]
        theta = ws.theta[i]
        Jx, F0, tau0 = (np.asarray(v) for v in lin(np.concatenate([theta, np.zeros(3)]), p_ref))
        ev = np.linalg.eigvals(Jx)
        saturated = bool(np.max(np.abs(tau0)) >= d.max_motor_torque)
        dev = pole_set_distance(ev, design) / float(np.max(np.abs(design)))
        rows.append({"p_ref_m": p_ref.tolist(), "theta_rad": theta.tolist(),
                     "condition_J": delta.condition(theta), "parallel_measure": float(ws.parallel[i]),
                     "hold_torque_max_Nm": float(np.max(np.abs(tau0))), "saturated": saturated,
                     "equilibrium_residual": float(np.max(np.abs(F0))), "pole_deviation_rel": dev,
                     "max_real_pole": float(np.max(ev.real))})
    ok = [r for r in rows if not r["saturated"]]
    return {"points": rows, "design_poles": design,
            "max_pole_deviation_rel": max((r["pole_deviation_rel"] for r in ok), default=float("nan")),
            "max_real_pole": max(r["max_real_pole"] for r in rows),
            "condition_J_range": [min(r["condition_J"] for r in rows), max(r["condition_J"] for r in rows)],
            "saturated_points": sum(r["saturated"] for r in rows), "n_points": len(rows)}


def _sampled_joint_loop(Phi, Gam, T: float, a: float, G_th, G_v, G_k=None, G_kd=None, core_ticks: int = 1):
    """The joint-space loop over one kinematic-core period as the firmware runs it: the readings a sample
    late, the rate from two readings through the filter, the core handed its sample every ``core_ticks``
    samples and taken ``core_ticks`` samples later (``G_k``, ``G_kd``: the torques' Jacobians in the core's
    sample; None for the single-rate law). Returns the monodromy matrix (the map over ``core_ticks`` samples).
    """
    n = 3
    I = np.eye(n)
    multi = G_k is not None
    blocks = ["x", "rs", "rp", "e"] + (["act", "pend"] if multi else [])
    size = {"x": 2 * n, "rs": n, "rp": n, "e": n, "act": 2 * n, "pend": 2 * n}
    at, k = {}, 0
    for b in blocks:
        at[b] = slice(k, k + size[b])
        k += size[b]
    dim = k

    def sample(core: bool) -> np.ndarray:
        # rows: each register's next value as a linear map of the state
        th = np.zeros((n, dim))
        th[:, at["rs"]] = I
        dth = np.zeros((n, dim))
        dth[:, at["e"]] = (1 - a) * I
        dth[:, at["rs"]] += a / T * I
        dth[:, at["rp"]] -= a / T * I
        M = np.zeros((dim, dim))
        tau = G_th @ th + G_v @ dth
        if multi:
            sample_now = np.vstack([th, dth])
            act = np.zeros((2 * n, dim))
            act[:, at["pend" if core else "act"]] = np.eye(2 * n)
            tau = tau + G_k @ act[:n] + G_kd @ act[n:]
            M[at["act"]] = act
            M[at["pend"]] = sample_now if core else np.eye(2 * n, dim, at["pend"].start)
        X = np.zeros((2 * n, dim))
        X[:, at["x"]] = np.eye(2 * n)
        M[at["x"]] = Phi @ X + Gam @ tau
        M[at["rs"]] = X[:n]
        M[at["rp"]] = th
        M[at["e"]] = dth
        return M

    mono = sample(True)
    plain = sample(False)
    for _ in range(core_ticks - 1):
        mono = plain @ mono
    return mono


def lifted_maps(params: Params):
    """The joint-space sampled loop of the manipulator's law as the firmware runs it, linearised at rest: a
    function of the joint angles theta (rad), the setpoint p_ref (m) and the gains K (N/m), D (N*s/m) giving
    the map over one kinematic-core period of the multi-rate law (``multirate``), the single-rate law's map
    over one sample (``single_rate``), and the pieces (``parts``: the ZOH plant Phi, Gam, the sample time, the
    rate filter and the torques' Jacobians in the readings, the rates and the core's sample).

    Parameters
    ----------
    params : Params
        The parameter set (the hover gravity, the gripper carried, no base motion).

    Returns
    -------
    callable
        ``maps(theta, p_ref, K, D) -> dict``.

    References
    ----------
    Paper (7)-(10), (13); sampled at the firmware's rates.
    """
    from scipy.linalg import expm

    from ..control.manipulator import manipulator_impedance, manipulator_kinematics

    fw = params.firmware
    T, a, N = 1.0 / loop_rate(params, "manipulator"), fw.rate_filter, fw.core_ticks()
    g_m = hover_gravity_m(params.mount.rpy_m_b, params.environment.gravity)
    m_pl = params.payload.gripper_mass
    mk, mi = to_casadi(manipulator_kinematics(params)), to_casadi(manipulator_impedance(params))
    mc, fd = to_casadi(manipulator_control(params)), to_casadi(dm.delta_forward_dynamics(params))
    th, dth, thk, dthk = (ca.SX.sym(s, 3) for s in ("th", "dth", "thk", "dthk"))
    pref, K, D, tau = (ca.SX.sym(s, 3) for s in ("pref", "K", "D", "tau"))
    zero = ca.DM.zeros(3)
    p_k, J_k, ff, _ = mk(thk, dthk, g_m, zero, zero, zero, m_pl)
    t_mr = mi(th, dth, pref, K, D, thk, p_k, J_k, ff)[0]
    t_ex = mc(th, dth, pref, K, D, g_m, zero, zero, zero, m_pl)[0]
    dd = fd(th, dth, tau, g_m, zero, zero, zero, m_pl, zero)[0]
    law = ca.Function("law", [th, dth, thk, dthk, pref, K, D],
                      [ca.jacobian(t_mr, th), ca.jacobian(t_mr, dth), ca.jacobian(t_mr, thk), ca.jacobian(t_mr, dthk),
                       ca.jacobian(t_ex, th), ca.jacobian(t_ex, dth), t_ex])
    plant = ca.Function("plant", [th, dth, tau], [ca.jacobian(dd, th), ca.jacobian(dd, dth), ca.jacobian(dd, tau)])

    def maps(theta, p_ref, Kv, Dv) -> dict:
        Gt, Gv, Gk, Gkd, Et, Ev, tau0 = (np.asarray(v) for v in law(theta, zero, theta, zero, p_ref, Kv, Dv))
        Ft, Fv, Fu = (np.asarray(v) for v in plant(theta, zero, tau0))
        Ac = np.block([[np.zeros((3, 3)), np.eye(3), np.zeros((3, 3))], [Ft, Fv, Fu], [np.zeros((3, 9))]])
        E = expm(Ac * T)
        Phi, Gam = E[:6, :6], E[:6, 6:]
        return {"multirate": _sampled_joint_loop(Phi, Gam, T, a, Gt, Gv, Gk, Gkd, N),
                "single_rate": _sampled_joint_loop(Phi, Gam, T, a, Et, Ev),
                "parts": {"Phi": Phi, "Gam": Gam, "T": T, "rate_filter": a, "G_th": Gt, "G_v": Gv, "G_k": Gk,
                          "G_kd": Gkd}}
    return maps


def multirate_sweep(params: Params, n: int, rng: np.random.Generator) -> dict:
    """The manipulator's law sampled exactly as the flight firmware runs it, multi-rate, against the same law
    single-rate: the delta's joint dynamics (``fh_delta_forward_dynamics``) linearised at seeded setpoints of
    ``manipulator.setpoint_box`` (the setpoints the firmware takes), ZOH at the loop rate, the readings a sample
    late, the rates through ``firmware.rate_filter``, and ``fh_manipulator_impedance`` on the core
    ``fh_manipulator_kinematics`` computed from the sample handed over ``firmware.core_ticks()`` samples
    before: the loop is periodic, so its stability is that of the map over a core's period (lifted). Each point
    at the designed gains and at the corners of the range the firmware accepts.

    Parameters
    ----------
    params : Params
        The parameter set.
    n : int
        Setpoints.
    rng : numpy.random.Generator
        The sampler (seeded by the caller).

    Returns
    -------
    dict
        ``core_ticks``, the worst per-sample spectral radius (the lifted map's radius to the power 1 / core_ticks)
        of the multi-rate and of the single-rate law over points and gains, the largest difference between the
        two, and per point its setpoint (m) and the worst of both.

    References
    ----------
    Paper (8)-(10), (13); sampled at the firmware's rates.
    """
    d, fw = params.manipulator, params.firmware
    N = fw.core_ticks()
    gains = loop_gains(params, "manipulator")
    maps = lifted_maps(params)
    ws = sample_workspace(d, per_axis=11)
    # the setpoints the firmware takes: within manipulator.setpoint_box about home
    box = np.flatnonzero(np.all(np.abs(ws.points - np.asarray(d.home)) <= np.asarray(d.setpoint_box), axis=1))
    pick = sorted(rng.choice(box, size=min(n, box.size), replace=False))
    lo, hi = fw.gain_min_factor, fw.gain_max_factor
    gain_sets = [(1.0, 1.0), (lo, lo), (lo, hi), (hi, lo), (hi, hi)]
    rows, worst_mr, worst_ex, worst_diff = [], 0.0, 0.0, 0.0
    for i in pick:
        theta, p_ref = ws.theta[i], ws.points[i]
        point_mr = point_ex = 0.0
        for fk, fdd in gain_sets:
            lm = maps(theta, p_ref, [fk * gains.stiffness] * 3, [fdd * gains.damping] * 3)
            rho_mr = max(abs(np.linalg.eigvals(lm["multirate"]))) ** (1 / N)
            rho_ex = max(abs(np.linalg.eigvals(lm["single_rate"])))
            point_mr, point_ex = max(point_mr, rho_mr), max(point_ex, rho_ex)
            worst_diff = max(worst_diff, abs(rho_mr - rho_ex))
        worst_mr, worst_ex = max(worst_mr, point_mr), max(worst_ex, point_ex)
        rows.append({"p_ref_m": p_ref.tolist(), "spectral_radius_multirate": float(point_mr),
                     "spectral_radius_single_rate": float(point_ex)})
    rate = loop_rate(params, "manipulator")
    return {"core_ticks": N, "loop_rate_hz": rate, "kinematics_rate_hz": rate / N,
            "gain_factors": [lo, hi], "n_points": len(rows), "points": rows,
            "max_spectral_radius": float(worst_mr), "max_spectral_radius_single_rate": float(worst_ex),
            "max_difference": float(worst_diff), "stable": bool(worst_mr < 1)}


def payload_sweep(params: Params) -> list[dict]:
    """The manipulator's loop over payloads from 0 to ``verify.max_payload`` (``verify.payload_steps``).

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    list of dict
        Per payload (kg): natural frequency (rad/s), damping ratio, largest real pole, OFP index, spectral
        radius and the largest stable sample time (s).
    """
    d = params.manipulator
    gains = loop_gains(params, "manipulator")
    T = 1.0 / loop_rate(params, "manipulator")
    out = []
    for m_pl in np.linspace(0.0, params.verify.max_payload, params.verify.payload_steps):
        s = _loop_summary(d.mass + m_pl, gains.stiffness, gains.damping, T, params.firmware.rate_filter)
        idx = passivity.passivity_indices(linear.loop_ss(d.mass + m_pl, [gains.stiffness] * 3, [gains.damping] * 3))
        out.append({"payload_kg": float(m_pl), "natural_frequency_rad_s": s["natural_frequency"],
                    "damping_ratio": s["damping_ratio"], "max_real_pole": float(np.max(s["poles"].real)),
                    "ofp_index": idx.ofp_index, "spectral_radius": s["spectral_radius"],
                    "max_stable_sample_time_s": s["max_stable_sample_time_s"]})
    return out


def verify_manipulator(params: Params, progress=None) -> ManipulatorVerdict:
    """All checks of the manipulator loop: the closed loop derived, (13) per state, payload and workspace.

    Parameters
    ----------
    params : Params
        The parameter set.
    progress : callable, optional
        Called with one line per step.

    Returns
    -------
    ManipulatorVerdict
        Numbers in SI units, a verdict with its reasons.

    References
    ----------
    Paper (8), (9), (10), (13).
    """
    say = progress or (lambda msg: None)
    d = params.manipulator
    gains = loop_gains(params, "manipulator")
    T = 1.0 / loop_rate(params, "manipulator")
    say("manipulator: symbolic closed loop and storage function")
    sym = symbolic_closed_loop()
    say("manipulator: passivity indices (python-control + cvxopt), poles, sampled loop")
    loop = analyse_loop(gains.mass, [gains.stiffness] * 3, [gains.damping] * 3, T, 1.0 / T, sym["proof"],
                        rate_filter=params.firmware.rate_filter, **requirements(params))
    say("manipulator: the loop per hybrid state (the payload it carries)")
    states = {}
    for name, st in STATES.items():
        m_pl = stack_mass(params, st) - d.mass
        ls = _loop_summary(d.mass + m_pl, gains.stiffness, gains.damping, T, params.firmware.rate_filter)
        idx_s = passivity.passivity_indices(linear.loop_ss(d.mass + m_pl, [gains.stiffness] * 3, [gains.damping] * 3))
        states[name] = {"payload_kg": m_pl, "poles": ls["poles"], "natural_frequency": ls["natural_frequency"],
                        "damping_ratio": ls["damping_ratio"], "ofp_index": idx_s.ofp_index,
                        "spectral_radius": ls["spectral_radius"],
                        "max_stable_sample_time_s": ls["max_stable_sample_time_s"],
                        "contact": ("the object on the wall through the grasp (external force d)" if st == Mode.DOCK
                                    else "")}
    say("manipulator: payload sweep")
    pay = payload_sweep(params)
    say("manipulator: workspace sweep (nonlinear loop linearised)")
    ws = workspace_sweep(params, params.verify.workspace_samples, np.random.default_rng(42))
    say("manipulator: the multi-rate law as the firmware runs it, lifted over the kinematic core's period")
    mr = multirate_sweep(params, params.verify.workspace_samples, np.random.default_rng(7))
    say("manipulator: its requirements, and the loop over the gains the firmware accepts")
    rq = loop_checks(params, "manipulator")
    gr = rq.gain_range
    mr_check = multirate_check(params, mr)
    reasons = [] if sym["residual_is_zero"] else ["closed loop does not reduce to (13)"]
    reasons += range_reasons(gr, "manipulator", stability=False)
    reasons += [c.reason() for c in rq.failing]
    reasons += loop["reasons"]
    if np.max(loop["poles"].real) >= 0:
        reasons.append("continuous loop unstable")
    if any(r["spectral_radius"] >= 1 for r in pay):
        worst = max(pay, key=lambda r: r["spectral_radius"])
        reasons.append(f"sampled loop unstable with payload {worst['payload_kg']:.3g} kg")
    if not ws["max_pole_deviation_rel"] <= POLE_RTOL:
        reasons.append(f"workspace linearisation deviates from the design by {ws['max_pole_deviation_rel']:.3g}")
    if ws["max_real_pole"] >= 0:
        reasons.append("unstable linearised loop somewhere in the workspace")
    if not mr["stable"]:
        reasons.append(f"the multi-rate law as the firmware runs it is unstable (spectral radius "
                       f"{mr['max_spectral_radius']:.5f} a sample)")
    elif not mr_check.ok:
        reasons.append(mr_check.reason())
    return ManipulatorVerdict(
        paper="(8), (9), (10), (13)", closed_loop="m p'' + D p' + K (p - p*) = d  (per axis, F_m)",
        gains=gains, loop=loop, lemma_6_7=lemma_6_7(loop, "p = p*, p' = 0"),
        reasons=reasons, storage_identity="dV/dt = p'^T d - p'^T D p'",
        closed_loop_derived=sym["residual_is_zero"], states=states, payload_sweep=pay, workspace_sweep=ws,
        gain_range=gr, multirate=mr, requirements=list(rq.checks) + [mr_check])
