"""The mission simulation: the coupled plant under the four sampled controllers, compiled to native code.

Time is cut into ticks of the fastest common rate of the controllers (attitude, UAV position, the
Arduino's manipulator and gripper loop) and frames of the slowest common period. One compiled CasADi
function advances a whole frame: at each tick it runs the controllers whose sample falls there (zero-order
hold in between), integrates the plant with a fixed step and logs the tick. Two integrators, the cheaper
that resolves the plant linearised at the closed grasp is used (``choose_step``):
- ``rk4``: classical explicit RK4, its step set by the stiffest mode;
- ``ros2``: the two-stage Rosenbrock-W method of Verwer et al. (1999), gamma = 1 + 1/sqrt(2), with
  W = I - gamma h J where J is the Jacobian of the grasp's fast velocities (the phalanges' rates and the
  object's velocity, ``FAST``) at the start of each tick, frozen over it. The regularised friction of the
  grasp makes those velocities decay at up to about 50,000 rad/s; W takes them implicitly (L-stable), the
  rest is explicit. A W-method is of order 2 for any W, so freezing J or leaving out the slow states costs
  stability margin only, which the step choice checks, not order. Its fixed points are those of the plant
  (a held object does not creep because of the integrator). Python runs once per frame:
the mission's setpoints, the hybrid-state supervisor (``models.environment.HybridState``), the event log
and the divergence checks.

The manipulator's setpoint in object tracking is computed at its samples from the measured UAV pose and
the object's position on the wall, limited to the stroke box; the base motion it compensates is the
ideal IMU of the last tick (zero-order hold).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from functools import cache

import casadi as ca
import numpy as np

from ..control.gripper import gripper_control
from ..control.impedance import design_attitude_gains, design_gains
from ..control.manipulator import manipulator_control
from ..control.uav import attitude_control, stack_mass, uav_control
from ..frames import rpy_matrix
from ..models import quadrotor
from ..models.delta import ANGLE_MARGIN, angle_domain
from ..models.environment import AERIAL_GRASP, DOCK, NAMES, HybridState
from ..numeric.bridge import to_casadi
from ..numeric.grasp import close_on_object, default_grasp, weight_feedforward
from ..numeric.workspace import Delta
from ..params import FlyingHandError, ParameterError, Params
from .compiled import native
from .mission import Mission, MissionError, check_feasible
from .plant import (
    INPUT,
    N_INPUT,
    N_OUTPUT,
    N_PARAM,
    N_STATE,
    OUTPUT,
    PARAM,
    STATE,
    _quat_R,
    _slices,
    build_plant,
)


class SimulationDiverged(FlyingHandError):
    exit_code = 4


# the frame's command vector (set by Python once per frame)
_CMD = (("p_ref_i", 3), ("dp_ref_i", 3), ("yaw", 1), ("state", 1), ("m_stack_ff", 1), ("track", 1),
        ("s_ref", 1), ("T_ff", 1), ("m_payload_ff", 1), ("release", 1), ("on", 1))
# constant through a run: gains, the tracking target and its geometry
_CONST = (("K_u", 3), ("D_u", 3), ("K_R", 3), ("K_w", 3), ("K_m", 3), ("D_m", 3), ("K_h", 1), ("D_h", 1),
          ("p_obj_i", 3), ("grasp_e", 3), ("home_m", 3), ("stroke", 3))
# the zero-order-hold registers and accumulators carried from tick to tick
_HOLD = (("f", 4), ("tau_man", 3), ("tau_m", 1), ("thrust", 1), ("R_des", 9), ("a_m", 3), ("domega_m", 3),
         ("p_ref_m", 3), ("p_ref_i", 3), ("s_ref", 1), ("J_uav", 1), ("J_man", 1), ("J_grip", 1),
         ("attached", 1), ("alloc_sat", 1), ("man_status", 1))
# logged per tick, after the state and the plant outputs
_LOG_EXTRA = (("V_uav", 1), ("V_man", 1), ("V_grip", 1))


CMD, N_CMD = _slices(_CMD)
CONST, N_CONST = _slices(_CONST)
HOLD, N_HOLD = _slices(_HOLD)
LOG_X = slice(0, N_STATE)
LOG_OUT = slice(N_STATE, N_STATE + N_OUTPUT)
LOG_HOLD = slice(N_STATE + N_OUTPUT, N_STATE + N_OUTPUT + N_HOLD)
_EX, N_EX = _slices(_LOG_EXTRA)
LOG_EXTRA = {k: slice(LOG_HOLD.stop + s.start, LOG_HOLD.stop + s.stop) for k, s in _EX.items()}
N_LOG = LOG_HOLD.stop + N_EX
LOG_BUDGET_GIB = 4.0  # the in-memory time series of one run (N_LOG values, time and hybrid state per tick)


def check_log_size(duration: float, tick: float) -> None:
    """Refuse, before anything runs, a duration whose time series would not fit LOG_BUDGET_GIB."""
    per_s = (N_LOG + 2) * 8 / tick
    need = duration * per_s / 2 ** 30
    if need > LOG_BUDGET_GIB:
        raise MissionError(f"mission duration = {duration:g}: its time series would take {need:.3g} GiB ({N_LOG} values "
                           f"every {tick * 1e3:g} ms tick), beyond the {LOG_BUDGET_GIB:g} GiB allowed; at most "
                           f"{math.floor(LOG_BUDGET_GIB * 2 ** 30 / per_s):,} s fit (s)")


def preflight(params: Params, mission: Mission, controllers: bool = True,
              duration: float | None = None) -> tuple[float, int, dict]:
    """Every check a mission passes before anything is built or written (MissionError / ParameterError,
    one line): it can be flown (``check_feasible``, with the controllers on), the controller rates share
    a tick, the duration holds at least one log frame and its time series fits. Returns
    ``controller_timing(params)``."""
    if controllers:
        check_feasible(mission, params)
    tick, n, every = controller_timing(params)
    total = mission.duration if duration is None else duration
    if round(total / (tick * n)) < 1:
        raise MissionError(f"mission duration = {total:g}: shorter than one frame of the controllers' common period "
                           f"({tick * n * 1e3:g} ms); give at least {tick * n:g} s (s)")
    check_log_size(total, tick)
    return tick, n, every


@dataclass(frozen=True)
class Timing:
    tick: float  # s
    ticks_per_frame: int
    every: dict  # controller -> ticks between its samples
    substeps: int  # integrator steps per tick
    step: float  # s
    fastest_mode: float  # rad/s, |lambda| max of the plant at the closed grasp
    method: str = "rk4"  # "rk4" or "ros2"


def _rate_int(name: str, r: float) -> int:
    k = round(r)
    if abs(r - k) > 1e-9 or k <= 0:
        raise ParameterError(f"{name} = {r:g}: the simulation needs whole-hertz controller rates, at least 1 (Hz)")
    return k


def controller_timing(params: Params) -> tuple[float, int, dict]:
    rates = {"attitude": _rate_int("quadrotor.attitude_rate", params.quadrotor.attitude_rate),
             "uav": _rate_int("quadrotor.control_rate", params.quadrotor.control_rate),
             "firmware": _rate_int("firmware.loop_rate", params.firmware.loop_rate)}
    lcm = math.lcm(*rates.values())
    gcd = math.gcd(*rates.values())
    if lcm > 20000:
        raise ParameterError(f"controller rates {rates} Hz share no tick of 50 us or more; choose rates with a "
                              "common multiple at or below 20 kHz")
    return 1.0 / lcm, lcm // gcd, {k: lcm // r for k, r in rates.items()}


def grasp_state(params: Params, mission: Mission) -> dict:
    """The docked, closed configuration (for the step choice and the gripper's closing setpoint)."""
    gp = params.gripper
    c = np.array(mission.grasp_point_e)
    r = close_on_object(params, gp.closing_tension, c)
    q = r["q"]
    exc = np.mean([gp.proximal_pulley * q[2 * k] + gp.distal_pulley * q[2 * k + 1] for k in range(3)])
    return {"q": q, "s": exc + gp.closing_tension / gp.tendon_stiffness, "c_e": c, "converged": r["converged"]}


# the grasp's fast states, taken implicitly by ros2
FAST = ("dq", "v_o_i", "omega_o_i")
GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
# cost of one tick in plant evaluations: rk4 4 per step; ros2 2 per step plus the fast block's Jacobian
# and the inverse of W once per tick (measured: about 4 evaluations)
ROS2_TICK_COST = 4.0


def fast_index() -> np.ndarray:
    return np.concatenate([np.arange(STATE[k].start, STATE[k].stop) for k in FAST])


def _linearised_grasp(params: Params, mission: Mission) -> np.ndarray:
    """A = dx'/dx of the plant at the docked, closed grasp on its clip, hovering (central differences: the
    contact laws' d^n has no derivative at first touch, AD would give NaN)."""
    plant = build_plant(params)
    x0 = docked_state(params, mission, grasp_state(params, mission))
    u, par = grasp_hover_inputs(params)
    A = np.zeros((N_STATE, N_STATE))
    for j in range(N_STATE):
        dx = np.zeros(N_STATE)
        dx[j] = 1e-7 * max(1.0, abs(x0[j]))
        A[:, j] = (np.asarray(plant.rhs(x0 + dx, u, par)[0]) - np.asarray(plant.rhs(x0 - dx, u, par)[0])).ravel() / (2 * dx[j])
    return A


def grasp_hover_inputs(params: Params) -> tuple[np.ndarray, np.ndarray]:
    """Plant inputs and tick parameters of the docked hover: equal rotor thrusts carrying the UAV and
    its stack, the gripper's motor at the closing tension, the object on its clip."""
    u = np.zeros(N_INPUT)
    u[INPUT["f"]] = (stack_mass(params, 0) + params.quadrotor.mass) * params.environment.gravity / 4
    u[INPUT["tau_m"]] = params.gripper.closing_tension * params.gripper.motor_pulley
    par = np.zeros(N_PARAM)
    par[PARAM["attached"]] = 1.0
    return u, par


def ros2_amplification(A: np.ndarray, h: float) -> np.ndarray:
    """One ros2 step on x' = A x: x -> R x (W from the fast block of A)."""
    F = fast_index()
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
    in the energy) and rk4 wins there."""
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
    """The RK4 steps per tick the closed grasp needs (``choose_step``'s rk4 rule)."""
    return _rk4_steps(np.linalg.eigvals(_linearised_grasp(params, mission)), tick, stability, oscillation)


# per tick: at about 24 us an RK4 step (measured here, compiled), 1,000 steps of the default 2 ms tick are 12 s
# of wall time per simulated second (4 minutes for the default mission); beyond, a run would take hours
MAX_RK4_STEPS = 1000


def choose_step(params: Params, mission: Mission, tick: float, stability: float = 0.5,
                oscillation: float = 0.2, max_steps: int = 200) -> tuple[str, int, float, float]:
    """The integrator and its steps per tick from the eigenvalues lambda of the plant linearised at the
    closed grasp on the wall (contacts loaded: the stiffest configuration of the mission).

    rk4: decaying modes (|Im| <= 0.1 |Re|) need stability only: h |lambda| <= stability * 2.78 (RK4's
    bound on the real axis); oscillating modes (contact, tendon, clip) need accuracy: h |lambda| <=
    oscillation, where RK4 loses about (h |lambda|)^6 / 144 of a mode's energy per step (3e-7 at 0.2).
    ros2: the fewest steps that ``ros2_resolves``. The cheaper in plant evaluations per tick wins.
    Returns (method, steps, h, the |lambda| max of the plant)."""
    A = _linearised_grasp(params, mission)
    if not np.all(np.isfinite(A)):
        bad = sorted({name for name, sl in STATE.items() if not np.all(np.isfinite(A[sl]))})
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
        part = max(STATE, key=lambda name: float(np.max(vec[STATE[name]], initial=0.0)))
        raise ParameterError(
            f"the plant's fastest mode at the closed grasp, {abs(lam[k]):.3g} rad/s (mostly {part}), would need "
            f"{n_rk4:.3g} explicit integration steps per {tick * 1e3:g} ms tick (more than {MAX_RK4_STEPS:,}), and the "
            f"implicit step does not resolve it in {max_steps}: a mass, inertia, stiffness or damping in the "
            "parameters is far outside the flying hand's range")
    return "rk4", n_rk4, tick / n_rk4, fastest


def docked_state(params: Params, mission: Mission, g: dict) -> np.ndarray:
    """Level hover with the effector at home and the object at the grasp point, fingers closed."""
    R_m_b, p_m_b = rpy_matrix(params.mount.rpy_m_b), np.array(params.mount.p_m_b)
    home = np.array(params.manipulator.home)
    x = np.zeros(N_STATE)
    p_obj = np.array(params.object.position_i)
    x[STATE["p_b_i"]] = p_obj - (p_m_b + R_m_b @ (home + g["c_e"]))
    x[STATE["q_b_i"]] = [1, 0, 0, 0]
    x[STATE["theta"]] = Delta(params.manipulator).ik(home)
    x[STATE["s"]] = g["s"]
    x[STATE["q"]] = g["q"]
    x[STATE["p_o_i"]] = p_obj
    return x


def initial_state(params: Params, mission: Mission) -> np.ndarray:
    x = np.zeros(N_STATE)
    x[STATE["p_b_i"]] = mission.start_p
    c, s = math.cos(mission.yaw / 2), math.sin(mission.yaw / 2)
    x[STATE["q_b_i"]] = [c, 0, 0, s]
    x[STATE["theta"]] = Delta(params.manipulator).ik(params.manipulator.home)
    x[STATE["p_o_i"]] = params.object.position_i
    # the object rests on its clip: sagged by its weight
    x[STATE["p_o_i"]][2] += params.payload.object_mass * params.environment.gravity / params.object.holder_stiffness
    return x


def integrator(plant, method: str, substeps: int, h: float) -> ca.Function:
    """(x, u, par) -> x after ``substeps`` steps of ``method`` ("rk4" or "ros2", see the module's text)."""
    xs, us, ps = ca.SX.sym("x", N_STATE), ca.SX.sym("u", N_INPUT), ca.SX.sym("p", N_PARAM)
    f = lambda x: plant.rhs(x, us, ps)[0]
    if method == "rk4":
        k1 = f(xs)
        k2 = f(xs + h / 2 * k1)
        k3 = f(xs + h / 2 * k2)
        k4 = f(xs + h * k3)
        rk4 = ca.Function("rk4", [xs, us, ps], [xs + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)], {"cse": True})
        return rk4.fold(substeps)
    if method != "ros2":
        raise FlyingHandError(f"unknown integrator {method!r} (rk4 or ros2)")
    F = fast_index().tolist()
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
    steps = step.fold(substeps)
    xm, um, pm = ca.MX.sym("x", N_STATE), ca.MX.sym("u", N_INPUT), ca.MX.sym("p", N_PARAM)
    return ca.Function("ros2_tick", [xm, um, pm], [steps(xm, um, pm, w_inv(xm, um, pm))])


@cache
def build_frame(params: Params, ticks_per_frame: int, every: tuple, substeps: int, step: float,
                method: str = "rk4"):
    """The compiled frame function (x, hold, cmd, const) -> (x, hold, log[N_LOG x ticks])."""
    every = dict(every)
    plant = build_plant(params)
    h = step
    advance = integrator(plant, method, substeps, step)

    uc, ac = to_casadi(uav_control(params)), to_casadi(attitude_control(params))
    al = to_casadi(quadrotor.quad_allocate(params.quadrotor))
    mc, gc = to_casadi(manipulator_control(params)), to_casadi(gripper_control(params))
    R_m_b, p_m_b = ca.DM(rpy_matrix(params.mount.rpy_m_b)), ca.DM(list(params.mount.p_m_b))
    m_u = params.quadrotor.mass
    m_t = params.manipulator.mass + params.payload.gripper_mass
    m_h = params.gripper.actuator_mass

    x0, hold = ca.MX.sym("x", N_STATE), ca.MX.sym("hold", N_HOLD)
    x = x0
    cmd, const = ca.MX.sym("cmd", N_CMD), ca.MX.sym("const", N_CONST)
    C = {k: cmd[s] for k, s in CMD.items()}
    K = {k: const[s] for k, s in CONST.items()}
    H = {k: hold[s] for k, s in HOLD.items()}
    tick = h * substeps

    def storages(xx, out, Hc):
        X = {k: xx[s] for k, s in STATE.items()}
        O = {k: out[s] for k, s in OUTPUT.items()}
        e_u = X["p_b_i"] - Hc["p_ref_i"]
        e_m = O["p_e_m"] - Hc["p_ref_m"]
        V_u = 0.5 * m_u * ca.sumsqr(X["v_b_i"]) + 0.5 * ca.dot(K["K_u"], e_u * e_u)
        V_m = 0.5 * m_t * ca.sumsqr(O["dp_e_m"]) + 0.5 * ca.dot(K["K_m"], e_m * e_m)
        V_g = 0.5 * m_h * X["ds"] ** 2 + 0.5 * K["K_h"] * (X["s"] - Hc["s_ref"]) ** 2
        return V_u, V_m, V_g

    par_fixed = {"m_stack_ff": C["m_stack_ff"], "m_payload_ff": C["m_payload_ff"], "T_ff": C["T_ff"]}
    logs = []
    Hc = dict(H)
    for k in range(ticks_per_frame):
        X = {n: x[s] for n, s in STATE.items()}
        par = ca.vertcat(Hc["attached"], par_fixed["m_stack_ff"], par_fixed["m_payload_ff"], par_fixed["T_ff"])
        out = plant.rhs(x, ca.vertcat(Hc["f"], Hc["tau_man"], Hc["tau_m"]), par)[1]
        O = {n: out[s] for n, s in OUTPUT.items()}
        V_before = storages(x, out, Hc)
        t_k = k * tick
        if k % every["uav"] == 0:
            p_ref = C["p_ref_i"] + t_k * C["dp_ref_i"]
            thrust, R_des, _, _, _ = uc(X["p_b_i"], X["v_b_i"], p_ref, K["K_u"], K["D_u"], C["yaw"], C["state"])
            Hc["thrust"], Hc["R_des"], Hc["p_ref_i"] = thrust, R_des, p_ref
        if k % every["attitude"] == 0:
            # the paper's high attitude authority: the manipulator's moment on the UAV (known on board
            # from the delta's torques and pose) is compensated by feed-forward
            M_p = ac(X["q_b_i"], X["omega_b"], Hc["R_des"], K["K_R"], K["K_w"])[0] - C["on"] * O["M_man_b"]
            f_rot, sat = al(ca.vertcat(Hc["thrust"], M_p))
            Hc["f"], Hc["alloc_sat"] = C["on"] * f_rot, sat
        if k % every["firmware"] == 0:
            # inertial object tracking: the object centre at grasp_e in F_e, from the measured UAV pose
            R_b = _quat_R(X["q_b_i"])
            target = ca.mtimes(R_m_b.T, ca.mtimes(R_b.T, K["p_obj_i"] - X["p_b_i"]) - p_m_b) - K["grasp_e"]
            target = ca.fmin(ca.fmax(target, K["home_m"] - K["stroke"]), K["home_m"] + K["stroke"])
            p_ref_m = C["track"] * target + (1 - C["track"]) * K["home_m"]
            tau, _, _, _, st = mc(X["theta"], X["dtheta"], p_ref_m, K["K_m"], K["D_m"], O["g_m"], Hc["a_m"],
                                 O["omega_m"], Hc["domega_m"], C["m_payload_ff"])
            tau_m = gc(X["s"], X["ds"], C["s_ref"], K["K_h"], K["D_h"], C["T_ff"])[0]
            Hc["tau_man"], Hc["tau_m"] = C["on"] * tau, C["on"] * tau_m
            Hc["p_ref_m"], Hc["s_ref"], Hc["man_status"] = p_ref_m, C["s_ref"], st
        V_after = storages(x, out, Hc)
        Hc["J_uav"] = Hc["J_uav"] + V_after[0] - V_before[0]
        Hc["J_man"] = Hc["J_man"] + V_after[1] - V_before[1]
        Hc["J_grip"] = Hc["J_grip"] + V_after[2] - V_before[2]
        par = ca.vertcat(Hc["attached"], par_fixed["m_stack_ff"], par_fixed["m_payload_ff"], par_fixed["T_ff"])
        x = advance(x, ca.vertcat(Hc["f"], Hc["tau_man"], Hc["tau_m"]), par)
        out = plant.rhs(x, ca.vertcat(Hc["f"], Hc["tau_man"], Hc["tau_m"]), par)[1]
        O = {n: out[s] for n, s in OUTPUT.items()}
        Hc["a_m"], Hc["domega_m"] = O["a_m"], O["domega_m"]   # the IMU of this tick, for the next samples
        # the clip lets go once the pull exceeds the release force (and stays open)
        Hc["attached"] = Hc["attached"] * (O["pull"] < C["release"])
        V = storages(x, out, Hc)
        hold_now = ca.vertcat(*[Hc[n] for n, _ in _HOLD])
        logs.append(ca.vertcat(x, out, hold_now, *V))
    hold_end = ca.vertcat(*[Hc[n] for n, _ in _HOLD])
    F = ca.Function("fh_sim_frame", [x0, hold, cmd, const],
                    [ca.densify(x), ca.densify(hold_end), ca.densify(ca.horzcat(*logs))],
                    ["x", "hold", "cmd", "const"], ["x_end", "hold_end", "log"])
    return native(F)


@dataclass
class Result:
    t: np.ndarray  # s, per tick
    log: np.ndarray  # N_LOG x ticks
    state: np.ndarray  # hybrid state per tick
    events: list
    timing: Timing
    wall_time_s: float
    diverged: str = ""
    mission: Mission | None = None
    params: Params | None = None
    extra: dict = field(default_factory=dict)

    def x(self, name: str) -> np.ndarray:
        return self.log[LOG_X][STATE[name]]

    def out(self, name: str) -> np.ndarray:
        return self.log[LOG_OUT][OUTPUT[name]]

    def hold(self, name: str) -> np.ndarray:
        return self.log[LOG_HOLD][HOLD[name]]

    def storage(self, name: str) -> np.ndarray:
        return self.log[LOG_EXTRA[name]][0]

    @property
    def real_time_factor(self) -> float:
        return float(self.t[-1] / self.wall_time_s) if self.wall_time_s > 0 and self.t.size else 0.0


def _progress_bar(stream=None):
    stream = stream or sys.stderr
    last = [-1]

    def show(t: float, total: float, state: str):
        k = int(40 * t / total)
        if k != last[0]:
            last[0] = k
            stream.write(f"\r  simulate [{'#' * k}{'.' * (40 - k)}] {t:5.2f} / {total:.2f} s  {state:<12}")
            if k == 40:
                stream.write("\n")
            stream.flush()
    return show


def simulate(params: Params, mission: Mission, progress=None, controllers: bool = True,
             x0: np.ndarray | None = None, release: bool = True, duration: float | None = None,
             integrator: tuple[str, int] | None = None) -> Result:
    """Run ``mission``; ``progress(t, total, state)`` is called once per frame. With ``controllers=False``
    every actuator is off (rotors, motors) and the mission's commands are ignored (integrator checks).
    ``integrator`` = (method, steps per tick) overrides ``choose_step`` (comparisons, convergence)."""
    tick, n, every = preflight(params, mission, controllers, duration)
    method, sub, h, lam = choose_step(params, mission, tick)
    if integrator is not None:
        method, sub = integrator
        if method not in ("rk4", "ros2") or int(sub) != sub or sub < 1:
            raise FlyingHandError(f"integrator {integrator!r}: needs ('rk4' or 'ros2', a whole number of steps >= 1)")
        sub, h = int(sub), tick / int(sub)
    timing = Timing(tick, n, every, sub, h, lam, method)
    frame = build_frame(params, n, tuple(sorted(every.items())), sub, h, method)
    gp = params.gripper
    grasp = grasp_state(params, mission)
    T_hold = weight_feedforward(params, default_grasp(params))["T_ff_N"] if controllers else 0.0
    gu, gm = design_gains(params.quadrotor.mass, params.gains.uav), design_gains(params.manipulator.mass, params.gains.manipulator)
    gh = design_gains(gp.actuator_mass, params.gains.gripper)
    K_R, K_w = design_attitude_gains(params.quadrotor.inertia, params.gains.attitude)
    on = 1.0 if controllers else 0.0
    const = np.concatenate([[gu.stiffness] * 3, [gu.damping] * 3, np.asarray(K_R) * on, np.asarray(K_w) * on,
                            [gm.stiffness * on] * 3, [gm.damping * on] * 3, [gh.stiffness * on], [gh.damping * on],
                            params.object.position_i, mission.grasp_point_e, params.manipulator.home, mission.stroke])
    x = initial_state(params, mission) if x0 is None else np.asarray(x0, float).copy()
    hold = np.zeros(N_HOLD)
    hold[HOLD["R_des"]] = np.eye(3).ravel()
    hold[HOLD["attached"]] = 1.0
    hold[HOLD["p_ref_m"]] = params.manipulator.home
    hold[HOLD["p_ref_i"]] = x[STATE["p_b_i"]]
    sup = HybridState(params)
    total = mission.duration if duration is None else duration
    frames = int(round(total / (tick * n)))
    logs, states, ts = [], [], []
    close_at, events, diverged = None, [], ""
    pinned_since = None
    release_pull = None
    f_n_rows = slice(LOG_OUT.start + OUTPUT["f_n"].start, LOG_OUT.start + OUTPUT["f_n"].stop)
    pull_row = LOG_OUT.start + OUTPUT["pull"].start
    attached_row = LOG_HOLD.start + HOLD["attached"].start
    pen_rows = np.r_[np.arange(LOG_OUT.start + OUTPUT["penetration"].start, LOG_OUT.start + OUTPUT["penetration"].stop),
                     LOG_OUT.start + OUTPUT["wall_pen"].start]
    f_rows = slice(LOG_HOLD.start + HOLD["f"].start, LOG_HOLD.start + HOLD["f"].stop)
    th_rows = slice(LOG_X.start + STATE["theta"].start, LOG_X.start + STATE["theta"].stop)
    th_lo, th_hi = angle_domain(params.manipulator)[1:]   # the stops widened by the embedded build's margin
    qp = params.quadrotor
    wall0 = time.perf_counter()
    t = 0.0
    for i in range(frames):
        t = i * n * tick
        state = sup.state
        p_ref, dp_ref = mission.setpoint(t)
        if state == DOCK and close_at is None:
            close_at = t + mission.close_delay
        closing = controllers and close_at is not None and t >= close_at and state != 0
        cmd = np.zeros(N_CMD)
        cmd[CMD["p_ref_i"]], cmd[CMD["dp_ref_i"]] = p_ref, dp_ref
        cmd[CMD["yaw"]] = mission.yaw
        cmd[CMD["state"]] = state
        cmd[CMD["m_stack_ff"]] = stack_mass(params, state) if controllers else 0.0
        cmd[CMD["track"]] = 1.0 if mission.tracking(t) and state != AERIAL_GRASP else 0.0
        ramp = min(1.0, (t - close_at) / mission.close_time) if closing else 0.0
        cmd[CMD["s_ref"]] = ramp * grasp["s"]
        cmd[CMD["T_ff"]] = ramp * gp.closing_tension + (T_hold if closing and state == AERIAL_GRASP else 0.0)
        cmd[CMD["m_payload_ff"]] = (params.payload.gripper_mass +
                                    (params.payload.object_mass if state == AERIAL_GRASP else 0.0)) if controllers else 0.0
        cmd[CMD["release"]] = params.object.release_force if release else np.inf
        cmd[CMD["on"]] = on
        if not controllers:
            cmd[CMD["state"]] = 0.0
        xe, hold_e, log = frame(x, hold, cmd, const)
        log = log.copy()
        x, hold = xe.ravel().copy(), hold_e.ravel().copy()
        if controllers:
            fn_sum = log[f_n_rows].sum(axis=0).tolist()
            pulls = log[pull_row].tolist()
            att = log[attached_row].tolist()
            for k in range(n):
                if att[k] < 0.5 and release_pull is None:
                    release_pull = pulls[k]     # the tick the clip let go logs the pull that opened it
                sup.step(t + (k + 1) * tick, fn_sum[k], pulls[k] if att[k] > 0.5 else release_pull,
                         released=att[k] < 0.5)
                states.append(sup.state)
        else:
            states.extend([sup.state] * n)
        ts.extend(t + (np.arange(n) + 1) * tick)
        logs.append(log)
        if progress:
            progress(min(t + n * tick, total), total, NAMES[sup.state])
        # divergence: non-finite state, penetration beyond the bound, a rotor pinned at a limit
        bad = ""
        if not np.isfinite(log.sum()):
            col = int(np.argmax(~np.all(np.isfinite(log), axis=0)))
            names = [nm for nm, s in STATE.items() if not np.all(np.isfinite(log[LOG_X][s, col]))]
            bad = f"non-finite state ({', '.join(names) or 'outputs'})"
        else:
            pen = log[pen_rows].max()
            th = log[th_rows]
            if pen > mission.max_penetration:
                bad = f"contact penetration {pen * 1e3:.2f} mm > limit {mission.max_penetration * 1e3:.2f} mm"
            elif th.min() < th_lo or th.max() > th_hi:
                over = np.maximum(th_lo - th, th - th_hi)        # > 0 beyond the widened stops
                k, j = np.unravel_index(np.argmax(over), over.shape)
                side = "min" if th[k, j] < th_lo else "max"
                bad = (f"joint angle theta_{k + 1} = {th[k, j]:.3f} rad beyond manipulator.theta_{side} = "
                       f"{getattr(params.manipulator, 'theta_' + side):g} rad by more than {ANGLE_MARGIN:g} rad")
            f_r = log[f_rows]
            at = ((f_r <= qp.min_rotor_thrust + 1e-9) | (f_r >= qp.max_rotor_thrust - 1e-9)).any(axis=0)
            if controllers and (at.any() or pinned_since is not None):
                for k in range(n):
                    if at[k]:
                        pinned_since = ts[-n + k] if pinned_since is None else pinned_since
                        if ts[-n + k] - pinned_since > mission.rotor_pinned:
                            bad = f"a rotor pinned at its thrust limit for {ts[-n + k] - pinned_since:.2f} s"
                    else:
                        pinned_since = None
        if bad:
            p_b = x[STATE["p_b_i"]] if np.all(np.isfinite(x)) else None
            diverged = f"diverged at t = {t + n * tick:.3f} s in {NAMES[sup.state]}: {bad}" + (
                f" (UAV at {np.round(p_b, 3).tolist()} m)" if p_b is not None else "")
            from ..control.linear import unstable_sampled_loops
            loops = unstable_sampled_loops(params) if controllers else []
            if loops:
                diverged += f"; these gains make the sampled {' and '.join(loops)} unstable (see flyinghand verify)"
            break
    wall = time.perf_counter() - wall0
    events = [e.__dict__ for e in sup.events]
    if close_at is not None and controllers:
        events.append({"time_s": close_at, "before": "", "after": "", "reason": "gripper closes (dock + close_delay)"})
    res = Result(np.asarray(ts), np.concatenate(logs, axis=1) if logs else np.zeros((N_LOG, 0)),
                 np.asarray(states), events, timing, wall, diverged, mission, params)
    res.events = sorted(events + mission_events(res), key=lambda e: e["time_s"])
    return res


def mission_events(res: Result) -> list:
    """Tracking on/off and the grasp closing (tension within 10 % of the closing tension, all seven
    contacts loaded) as events, from the logged ticks."""
    m, out = res.mission, []
    if res.t.size == 0:
        return out
    for t_e, what in ((m.track_on, "object tracking enabled"), (m.track_off, "object tracking disabled")):
        if t_e <= res.t[-1]:
            out.append({"time_s": t_e, "before": "", "after": "", "reason": what})
    T = res.out("tension")[0]
    fn = res.out("f_n")
    ok = (T > 0.9 * res.params.gripper.closing_tension) & np.all(fn > 0, axis=0)
    if np.any(ok):
        out.append({"time_s": float(res.t[int(np.argmax(ok))]), "before": "", "after": "",
                    "reason": "grasp closed (tension within 10 % of the closing tension, all seven contacts loaded)"})
    att = res.hold("attached")[0]
    if np.any(att < 0.5):
        k = int(np.argmax(att < 0.5))
        pull = float(res.out("pull")[0][k])
        out.append({"time_s": float(res.t[k]), "before": "", "after": "",
                    "reason": f"object detached: the wall's clip let go at a pull of {pull:.4g} N "
                              f"(release force {res.params.object.release_force:g} N)"})
    return out
