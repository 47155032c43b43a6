"""The plant's fixed-step integrators and the choice between them.

- ``rk4``: classical explicit RK4, its step set by the stiffest mode;
- ``ros2``: the two-stage Rosenbrock-W method of Verwer et al. (1999), gamma = 1 + 1/sqrt(2), with
  W = I - gamma h J where J is the Jacobian of the grasp's fast velocities (the phalanges' rates and the
  object's velocity, ``FAST``) at the start of each tick, frozen over it. The bristles' damping at the
  grasp's contacts makes those velocities decay at up to about 15,000 rad/s; W takes them implicitly
  (L-stable), the rest is explicit. A W-method is of order 2 for any W, so freezing J or leaving out the
  slow states costs stability margin only, which the step choice checks, not order (the friction's
  flow switch, continuous but not smooth, brings the order seen in the grasp to about 1.4). Its fixed
  points are those of the plant (a held object does not creep because of the integrator).

``choose_step`` takes the cheaper that resolves the plant linearised at the closed grasp. A stiffness that
arises elsewhere (a contact closing while it slides, its bristle's rate v sigma_0 / (mu f_n) unbounded as
f_n builds up) is met by ``sim.run``: a frame whose state turns non-finite is run again with its step
halved and W taken at every step (``refresh_w``).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..control.uav import stack_mass
from ..frames import rpy_matrix
from ..numeric.grasp import close_on_object, closing_setpoint
from ..numeric.workspace import Delta
from ..params import FlyingHandError, ParameterError, Params
from .mission import Mission
from .plant import (
    INPUT,
    N_INPUT,
    N_PARAM,
    STATE,
    build_plant,
    layout_for,
    layout_of,
    tick_par,
)


def grasp_state(params: Params, mission: Mission) -> dict:
    """The docked, closed configuration (for the step choice and the gripper's closing setpoint).

    Parameters
    ----------
    params : Params
        The parameter set.
    mission : Mission
        The mission (its grasp point).

    Returns
    -------
    dict
        ``q`` (rad, one per joint), ``s`` (m, the tendon's closing setpoint), ``c_e`` (m), ``converged``.
    """
    gp = params.gripper
    c = np.array(mission.grasp_point_e)
    r = close_on_object(params, gp.closing_tension, c)
    q = r["q"]
    return {"q": q, "s": closing_setpoint(params, q), "c_e": c, "converged": r["converged"]}


def docked_state(params: Params, mission: Mission, g: dict) -> np.ndarray:
    """Level hover with the effector at home and the object at the grasp point, fingers closed.

    Parameters
    ----------
    params : Params
        The parameter set.
    mission : Mission
        The mission (its grasp point).
    g : dict
        ``grasp_state``'s result.

    Returns
    -------
    numpy.ndarray
        The plant state (``plant.STATE``).
    """
    R_m_b, p_m_b = rpy_matrix(params.mount.rpy_m_b), np.array(params.mount.p_m_b)
    home = np.array(params.manipulator.home)
    L = layout_of(params)
    x = np.zeros(L.n_state)
    p_obj = np.array(params.object.position_i)
    x[STATE["p_b_i"]] = p_obj - (p_m_b + R_m_b @ (home + g["c_e"]))
    x[STATE["q_b_i"]] = [1, 0, 0, 0]
    x[STATE["theta"]] = Delta(params.manipulator).ik(home)
    x[STATE["s"]] = g["s"]
    x[L.state["q"]] = g["q"]
    x[STATE["p_o_i"]] = p_obj
    return x


def initial_state(params: Params, mission: Mission) -> np.ndarray:
    """The mission's start: the UAV at its start point and yaw, the delta at home, the object on its clip
    (sagged by its weight).

    Parameters
    ----------
    params : Params
        The parameter set.
    mission : Mission
        The mission (its grasp point).

    Returns
    -------
    numpy.ndarray
        The plant state (``plant.STATE``).
    """
    x = np.zeros(layout_of(params).n_state)
    x[STATE["p_b_i"]] = mission.start_p
    c, s = math.cos(mission.yaw / 2), math.sin(mission.yaw / 2)
    x[STATE["q_b_i"]] = [c, 0, 0, s]
    x[STATE["theta"]] = Delta(params.manipulator).ik(params.manipulator.home)
    x[STATE["p_o_i"]] = params.object.position_i
    # the object rests on its clip: sagged by its weight
    x[STATE["p_o_i"]][2] += params.payload.object_mass * params.environment.gravity / params.object.holder_stiffness
    return x


# the grasp's fast states, taken implicitly by ros2
FAST = ("dq", "v_o_i", "omega_o_i")
GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
# cost of one tick in plant evaluations: rk4 4 per step; ros2 2 per step plus the fast block's Jacobian
# and the inverse of W once per tick (measured: about 4 evaluations)
ROS2_TICK_COST = 4.0


def fast_index(n_state: int) -> np.ndarray:
    """The indices of the grasp's fast states (``FAST``) in the plant state, the block ros2 takes implicitly.

    Parameters
    ----------
    n_state : int
        The plant state's size (``plant.Layout.n_state``: the hand's).

    Returns
    -------
    numpy.ndarray
        Integer indices.
    """
    st = layout_for(n_state).state
    return np.concatenate([np.arange(st[k].start, st[k].stop) for k in FAST])


def linearised_grasp(params: Params, mission: Mission) -> np.ndarray:
    """A = dx'/dx of the plant at the docked, closed grasp on its clip, hovering (central differences: the
    contact laws' d^n has no derivative at first touch, AD would give NaN).

    Parameters
    ----------
    params : Params
        The parameter set.
    mission : Mission
        The mission (its grasp point).

    Returns
    -------
    numpy.ndarray
        n x n, n the hand's state (``plant.Layout.n_state``) (1/s).
    """
    plant = build_plant(params)
    x0 = docked_state(params, mission, grasp_state(params, mission))
    u, par = grasp_hover_inputs(params)
    n = len(x0)
    A = np.zeros((n, n))
    for j in range(n):
        dx = np.zeros(n)
        dx[j] = 1e-7 * max(1.0, abs(x0[j]))
        up, down = np.asarray(plant.rhs(x0 + dx, u, par)[0]), np.asarray(plant.rhs(x0 - dx, u, par)[0])
        A[:, j] = (up - down).ravel() / (2 * dx[j])
    return A


FRICTION = ("z_c", "z_w")  # the friction's bristle states


def mode_shares(A: np.ndarray, names) -> tuple[np.ndarray, np.ndarray]:
    """The eigenvalues of A and the share each mode has in the states ``names``, from its participation
    factors |l_i r_i| / |l^H r| (left and right eigenvectors; scale-free, Perez-Arriaga et al. 1982).

    Parameters
    ----------
    A : numpy.ndarray
        n x n over the plant's state (1/s).
    names : sequence of str
        State names (``plant.Layout.state``).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        lambda (1/s) and the shares in [0, 1] (0 for a defective mode, whose factors are undefined).
    """
    from scipy.linalg import eig

    lam, L, R = eig(A, left=True, right=True)
    P = np.abs(L.conj() * R)
    total = P.sum(axis=0)
    st = layout_for(len(A)).state
    idx = np.concatenate([np.arange(st[k].start, st[k].stop) for k in names])
    defective = np.abs(np.sum(L.conj() * R, axis=0)) < 1e-12
    share = np.where(defective | (total == 0), 0.0, P[idx].sum(axis=0) / np.where(total == 0, 1.0, total))
    return lam, share


def friction_mode(A: np.ndarray) -> float:
    """The fastest mode (|lambda|, rad/s) of the linearised plant that lives mostly (participation above
    one half) in the friction's bristle states (``FRICTION``): the stiffest mode the friction state adds.

    Parameters
    ----------
    A : numpy.ndarray
        The plant linearised at the closed grasp (1/s).

    Returns
    -------
    float
        |lambda| (rad/s), 0 when no mode is mostly friction.
    """
    lam, share = mode_shares(A, FRICTION)
    return float(np.max(np.abs(lam[share > 0.5]), initial=0.0))


def grasp_hover_inputs(params: Params) -> tuple[np.ndarray, np.ndarray]:
    """Plant inputs and tick parameters of the docked hover: equal rotor thrusts carrying the UAV and
    its stack, the gripper's motor at the closing tension, the object on its clip.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        u (``plant.INPUT``: N, N*m) and par (``plant.PARAM``).
    """
    u = np.zeros(N_INPUT)
    n = len(params.quadrotor.rotors)
    u[INPUT["f"].start:INPUT["f"].start + n] = ((stack_mass(params, 0) + params.quadrotor.mass)
                                                * params.environment.gravity / n)
    u[INPUT["tau_m"]] = params.gripper.closing_tension * params.gripper.motor_pulley
    return u, tick_par(params)


def ros2_amplification(A: np.ndarray, h: float) -> np.ndarray:
    """One ros2 step on x' = A x: x -> R x (W from the fast block of A).

    Parameters
    ----------
    A : numpy.ndarray
        n x n over the plant's state (1/s).
    h : float
        Step (s).

    Returns
    -------
    numpy.ndarray
        R, the step's amplification matrix.

    References
    ----------
    Verwer et al. (1999).
    """
    F = fast_index(len(A))
    J = np.zeros_like(A)
    J[np.ix_(F, F)] = A[np.ix_(F, F)]
    Wi = np.linalg.inv(np.eye(len(A)) - GAMMA * h * J)
    K1 = Wi @ A
    K2 = Wi @ (A @ (np.eye(len(A)) + h * K1) - 2 * K1)
    return np.eye(len(A)) + 1.5 * h * K1 + 0.5 * h * K2


def ros2_resolves(A: np.ndarray, h: float, lam: np.ndarray, share: float = 0.05, floor: float = 1e-7) -> bool:
    """True when one ros2 step of h on the linearisation A (eigenvalues lam) is stable (no eigenvalue of its
    amplification above the largest of the exact propagator, + floor) and resolves every oscillating mode
    (|Im| > 0.1 |Re|): h |lambda| <= 1, and the per-step amplitude error of a second-order explicit step,
    (h w)^4 / 8 (Heun's), at most ``share`` of the mode's physical decay per step, zeta w h, + ``floor``.
    An undamped mode therefore needs a very short step (with no damping to hide it, the error would show
    in the energy) and rk4 wins there.

    Parameters
    ----------
    A : numpy.ndarray
        The linearisation (1/s).
    h : float
        Step (s).
    lam : numpy.ndarray
        Eigenvalues of A (1/s).
    share : float, default 0.05
        The accuracy budget as a share of the physical decay.
    floor : float, default 1e-7
        Absolute slack of both tests.

    Returns
    -------
    bool
        Stable and accurate (False also for a singular W).
    """
    try:
        R = ros2_amplification(A, h)
    except np.linalg.LinAlgError:        # W singular at this step: not a usable step
        return False
    if not np.all(np.isfinite(R)):
        return False
    mu = np.linalg.eigvals(R)
    with np.errstate(over="ignore"):
        exact = np.max(np.abs(np.exp(h * lam)))
    if np.max(np.abs(mu)) > exact + floor:
        return False
    for lk in lam[np.abs(lam.imag) > 0.1 * np.abs(lam.real)]:
        w = abs(lk)
        if h * w > 1.0 or (h * w) ** 4 / 8 > share * max(0.0, -lk.real) * h + floor:
            return False
    return True


def _rk4_steps(lam: np.ndarray, tick: float, stability: float, oscillation: float) -> int:
    osc = np.abs(lam.imag) > 0.1 * np.abs(lam.real)
    need = [tick * np.max(np.abs(lam[~osc]), initial=0.0) / (stability * 2.78),
            tick * np.max(np.abs(lam[osc]), initial=0.0) / oscillation]
    return max(1, math.ceil(max(need)))


def rk4_steps(params: Params, mission: Mission, tick: float, stability: float = 0.5, oscillation: float = 0.2) -> int:
    """The RK4 steps per tick the closed grasp needs (``choose_step``'s rk4 rule).

    Parameters
    ----------
    params : Params
        The parameter set.
    mission : Mission
        The mission (its grasp point).
    tick : float
        The tick (s).
    stability : float, default 0.5
        Share of RK4's real-axis stability bound.
    oscillation : float, default 0.2
        h |lambda| allowed on an oscillating mode.

    Returns
    -------
    int
        Steps per tick.
    """
    return _rk4_steps(np.linalg.eigvals(linearised_grasp(params, mission)), tick, stability, oscillation)


# per tick: at about 24 us an RK4 step (measured here, compiled), 1,000 steps of the default 2 ms tick are 12 s
# of wall time per simulated second (4 minutes for the default mission); beyond, a run would take hours
MAX_RK4_STEPS = 1000


def choose_step(params: Params, mission: Mission, tick: float, stability: float = 0.5,
                oscillation: float = 0.2, max_steps: int = 200,
                A: np.ndarray | None = None) -> tuple[str, int, float, float]:
    """The integrator and its steps per tick from the eigenvalues lambda of the plant linearised at the
    closed grasp on the wall (contacts loaded: the stiffest configuration of the mission).

    rk4: decaying modes (|Im| <= 0.1 |Re|) need stability only: h |lambda| <= stability * 2.78 (RK4's
    bound on the real axis); oscillating modes (contact, tendon, clip) need accuracy: h |lambda| <=
    oscillation, where RK4 loses about (h |lambda|)^6 / 144 of a mode's energy per step (3e-7 at 0.2).
    ros2: the fewest steps that ``ros2_resolves``. The cheaper in plant evaluations per tick wins.
    Returns (method, steps, h, the |lambda| max of the plant).

    Parameters
    ----------
    params : Params
        The parameter set.
    mission : Mission
        The mission (its grasp point).
    tick : float
        The tick (s).
    stability : float, default 0.5
        Share of RK4's real-axis stability bound.
    oscillation : float, default 0.2
        h |lambda| allowed on an oscillating mode.
    max_steps : int, default 200
        The most ros2 steps per tick tried.
    A : numpy.ndarray, optional
        The plant linearised at the closed grasp (``linearised_grasp``), when already at hand.

    Returns
    -------
    (str, int, float, float)
        The method, steps per tick, the step h (s), max |lambda| (1/s). Raises ParameterError when neither
        resolves the plant within MAX_RK4_STEPS.
    """
    A = linearised_grasp(params, mission) if A is None else A
    if not np.all(np.isfinite(A)):
        bad = sorted({name for name, sl in layout_for(len(A)).state.items() if not np.all(np.isfinite(A[sl]))})
        raise ParameterError(f"the plant linearised at the closed grasp is not finite (in {', '.join(bad)}): the "
                             "parameters are outside the range its models can be evaluated in")
    lam = np.linalg.eigvals(A)
    n_rk4 = _rk4_steps(lam, tick, stability, oscillation)
    n_ros2 = next((n for n in range(1, max_steps + 1) if ros2_resolves(A, tick / n, lam)), None)
    fastest = float(np.max(np.abs(lam)))
    if n_ros2 is not None and 2 * n_ros2 + ROS2_TICK_COST < 4 * n_rk4:
        return "ros2", n_ros2, tick / n_ros2, fastest
    if n_rk4 > MAX_RK4_STEPS:
        k = int(np.argmax(np.abs(lam)))
        vec = np.abs(np.linalg.eig(A)[1][:, k])
        st = layout_for(len(A)).state
        part = max(st, key=lambda name: float(np.max(vec[st[name]], initial=0.0)))
        raise ParameterError(
            f"the plant's fastest mode at the closed grasp, {abs(lam[k]):.3g} rad/s (mostly {part}), would need "
            f"{n_rk4:.3g} explicit integration steps per {tick * 1e3:g} ms tick (more than {MAX_RK4_STEPS:,}), and the "
            f"implicit step does not resolve it in {max_steps}: a mass, inertia, stiffness or damping in the "
            "parameters is far outside the flying hand's range")
    return "rk4", n_rk4, tick / n_rk4, fastest


def integrator(plant, method: str, substeps: int, h: float, refresh_w: bool = False) -> ca.Function:
    """(x, u, par) -> x after ``substeps`` steps of ``method`` ("rk4" or "ros2", see the module's text).

    Parameters
    ----------
    plant : Plant
        The plant (``build_plant``).
    method : {"rk4", "ros2"}
        The integrator.
    substeps : int
        Steps per call.
    h : float
        Step (s).
    refresh_w : bool, default False
        ros2's W from the Jacobian at every step, not once a call (a frame run again because a stiffness
        arose within it: a contact closing while it slides).

    Returns
    -------
    casadi.Function
        (x, u, par) -> x.
    """
    n = plant.rhs.size1_in(0)
    xs, us, ps = ca.SX.sym("x", n), ca.SX.sym("u", N_INPUT), ca.SX.sym("p", N_PARAM)

    def f(x):
        return plant.rhs(x, us, ps)[0]

    if method == "rk4":
        k1 = f(xs)
        k2 = f(xs + h / 2 * k1)
        k3 = f(xs + h / 2 * k2)
        k4 = f(xs + h * k3)
        rk4 = ca.Function("rk4", [xs, us, ps], [xs + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)], {"cse": True})
        return rk4.fold(substeps)
    if method != "ros2":
        raise FlyingHandError(f"unknown integrator {method!r} (rk4 or ros2)")
    F = fast_index(n).tolist()
    J = ca.jacobian(f(xs)[F], xs[F])
    J = ca.if_else(J - J == 0, J, 0)      # a non-finite derivative (a contact's first touch) -> explicit
    w_inv = ca.Function("ros2_w", [xs, us, ps], [ca.inv(ca.SX.eye(len(F)) - GAMMA * h * J)], {"cse": True})
    Wi = ca.SX.sym("Wi", len(F), len(F))

    def solve(k):
        out = ca.SX(k)
        out[F] = ca.mtimes(Wi, k[F])
        return out
    k1 = solve(f(xs))
    k2 = solve(f(xs + h * k1) - 2 * k1)
    step = ca.Function("ros2", [xs, us, ps, Wi], [xs + 1.5 * h * k1 + 0.5 * h * k2], {"cse": True})
    xm, um, pm = ca.MX.sym("x", n), ca.MX.sym("u", N_INPUT), ca.MX.sym("p", N_PARAM)
    if refresh_w:
        fresh = ca.Function("ros2_fresh", [xm, um, pm], [step(xm, um, pm, w_inv(xm, um, pm))])
        return fresh.fold(substeps)
    steps = step.fold(substeps)
    return ca.Function("ros2_tick", [xm, um, pm], [steps(xm, um, pm, w_inv(xm, um, pm))])


