"""The attitude loop as a loop (13) per body axis, and what it must carry in each hybrid state.

About hover (small attitude errors) the geometric law M = -K_R e_R - K_w w + w x J w on J w' + w x J w =
M + M_ext gives per body axis J_i e_i'' + K_w,i e_i' + K_R,i e_i = M_ext,i: the loop (13) with the
inertia as the mass, the attitude error as the position and the external moment as the port force
(the w x J w term of the law cancels the gyroscopic coupling exactly; e_R = vee(R_d^T R - R^T R_d)/2 is
the rotation vector to first order). It runs at ``quadrotor.attitude_rate``.

Per hybrid state the manipulator, the gripper and (in the aerial grasp) the object hang in front of the
c.g.: their weight makes a static pitch moment. The simulation's attitude loop cancels it by
feed-forward (the paper's "high attitude control authority"); without it the loop would hold an
attitude error M / K_R, which tilts the thrust and shifts the UAV in position by about
f_p (M / K_R) / K_uav. Both are reported.
"""

from __future__ import annotations

import numpy as np

from ..control.impedance import attitude_gains, loop_gains
from ..control.uav import STATES, stack_mass
from ..frames import rpy_matrix
from ..params import Params
from .loop import analyse_loop, requirements, storage_proof
from .requirements import loop_checks
from .results import AttitudeVerdict

AXES = ("roll", "pitch", "yaw")


def static_moment(params: Params, state: int) -> np.ndarray:
    """Moment (N*m, F_b) of the carried masses' weight about the c.g. at level hover, the effector at home
    (the object and the gripper at the effector in this lumped picture).

    Parameters
    ----------
    params : Params
        The parameter set.
    state : int or Mode
        The hybrid state.

    Returns
    -------
    numpy.ndarray
        The moment (N*m, F_b).
    """
    R_m_b, p_m_b = rpy_matrix(params.mount.rpy_m_b), np.array(params.mount.p_m_b)
    r = p_m_b + R_m_b @ np.array(params.manipulator.home)
    w = np.array([0.0, 0.0, stack_mass(params, state) * params.environment.gravity])
    return np.cross(r, w)


def verify_attitude(params: Params, progress=None) -> AttitudeVerdict:
    """The attitude loop per body axis about hover, and the manipulator's static moment per state.

    Parameters
    ----------
    params : Params
        The parameter set.
    progress : callable, optional
        Called with one line per step.

    Returns
    -------
    AttitudeVerdict
        Numbers in SI units, a verdict with its reasons.

    References
    ----------
    Paper Sec. III-A, (13) per body axis.
    """
    say = progress or (lambda msg: None)
    q = params.quadrotor
    K_R, K_w = attitude_gains(params)
    T = 1.0 / q.attitude_rate
    say("attitude: per-axis loop (13): storage function, passivity, poles, sampled loop")
    proof = storage_proof(1, ("e", "de", "e_ref", "M_ext", "K_R", "K_w", "J"))
    axes = {name: analyse_loop(J, [kr], [kw], T, q.attitude_rate, proof, **requirements(params))
            for name, J, kr, kw in zip(AXES, q.inertia, K_R, K_w)}
    gu = loop_gains(params, "uav")
    states = {}
    for name, s in STATES.items():
        M = static_moment(params, s)
        thrust = (q.mass + stack_mass(params, s)) * params.environment.gravity
        err = M / np.array(K_R)
        states[name] = {"static_moment_Nm": M, "attitude_error_without_feedforward_rad": err,
                        "position_shift_without_feedforward_m": float(thrust * np.max(np.abs(err)) / gu.stiffness),
                        "feedforward": "the manipulator's moment on the UAV, from the delta's torques and pose"}
    rq = loop_checks(params, "attitude")
    reasons = [f"{a}: {r}" for a, res in axes.items() for r in res["reasons"]] + [c.reason() for c in rq.failing]
    return AttitudeVerdict(
        paper="Sec. III-A (high attitude control authority), (13) per body axis",
        closed_loop="J_i e'' + K_w,i e' + K_R,i e = M_ext,i  (per body axis, about hover)",
        inertia_kg_m2=list(q.inertia), natural_frequency_rad_s=params.gains.attitude.natural_frequency,
        damping_ratio_design=params.gains.attitude.damping_ratio, stiffness=K_R, damping=K_w,
        storage_identity_proven=proof.holds, axes=axes, states=states, reasons=reasons,
        requirements=list(rq.checks))
