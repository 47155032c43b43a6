"""The mission simulation: the coupled plant under the four sampled controllers, compiled to native code.

Time is cut into ticks of the fastest common rate of the controllers (attitude, UAV position, the
Arduino's manipulator and gripper loop) and frames of the slowest common period (``sim.timing``). One
compiled CasADi function advances a whole frame (``sim.frame``): at each tick it runs the controllers whose
sample falls there (zero-order hold in between), integrates the plant with a fixed step of the integrator
``choose_step`` picks (``sim.integrators``: explicit RK4 or the Rosenbrock-W ros2) and logs the tick
(``sim.layout``). Python runs once per frame (this module): the mission's setpoints, the hybrid-state
supervisor (``models.environment.HybridState``), the event log and the divergence checks.

The manipulator's setpoint in object tracking is computed at its samples from the measured UAV pose and
the object's position on the wall, limited to the stroke box; the base motion it compensates is the one
the ground station sends over the link with the UAV loop's setpoint (the plant's at the UAV loop's samples,
held between them), as the firmware receives it.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import numpy as np

from ..control.impedance import attitude_gains, loop_gains
from ..control.uav import stack_mass
from ..frames import hover_gravity_m
from ..models.delta import ANGLE_MARGIN, angle_domain
from ..models.environment import AERIAL_GRASP, DOCK, NAMES, HybridState
from ..numeric.grasp import default_grasp, weight_feedforward
from ..params import ADC_LEVELS, FlyingHandError, Params
from .frame import build_frame, frame_params
from .integrators import choose_step, friction_mode, grasp_state, initial_state, linearised_grasp
from .layout import (
    CMD,
    HOLD,
    LINK,
    LINK_SAMPLES,
    LOG_EXTRA,
    LOG_HOLD,
    LOG_OUT,
    LOG_X,
    N_CMD,
    N_HOLD,
    N_LINK,
    N_LOG,
    link_delay_samples,
)
from .mission import Mission
from .plant import OUTPUT, STATE, physical_values
from .timing import Timing, preflight


class GoalNotReached(FlyingHandError):
    """The mission ran but did not reach its goal (docked, grasped, detached, held to the end): exit 5,
    after every result is written."""
    exit_code = 5


class SimulationDiverged(FlyingHandError):
    """The simulation left its valid range (a non-finite state, a contact penetration beyond the mission's
    limit, a joint beyond its stops, a rotor pinned at its limit): exit 4."""
    exit_code = 4


# a frame whose state turns non-finite is run again with its step halved, at most this many times (1/4 of it)
REFINE_LEVELS = 2


@dataclass
class Result:
    """A run: time (s) and the log per tick (state, plant outputs, registers, storage functions), the hybrid
    state, the events, the timing, the wall time (s) and where it diverged, if it did.
    """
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



def first_core(params: Params, theta) -> np.ndarray:
    """The flight firmware's first kinematic core (``sim.layout.CORE``), as its set-up computes it: at the
    joint angles theta (rad) at rest, in level hover, the gripper carried.

    Parameters
    ----------
    params : Params
        The parameter set.
    theta : array_like
        The joint angles (rad).

    Returns
    -------
    numpy.ndarray
        theta_k (rad), p_k (m), J_k (m/rad, row-major), ff (N), status.

    References
    ----------
    Paper (2), (7), (8).
    """
    from ..control.manipulator import manipulator_kinematics
    from ..numeric.bridge import evaluate

    zero = np.zeros(3)
    k = evaluate(manipulator_kinematics(params), theta=np.asarray(theta, float), dtheta=zero,
                 g_m=hover_gravity_m(params.mount.rpy_m_b, params.environment.gravity), a_m=zero, omega_m=zero,
                 domega_m=zero, m_payload=np.array([params.payload.gripper_mass]))
    return np.concatenate([np.asarray(theta, float), k["p_k"], k["J_k"], k["ff"], k["status"]])

def progress_bar(stream=None, every_s: float = 10.0):
    """The simulation's progress: on a terminal a bar redrawn in place; otherwise (a log, a pipe) a whole line
    every ``every_s`` of wall time and at the end, with the simulated time and the hybrid state.

    Parameters
    ----------
    stream : file, optional
        Where (standard error by default).
    every_s : float, default 10.0
        Wall seconds between two lines off a terminal.

    Returns
    -------
    callable
        ``show(t, total, state)``: simulated seconds so far, in all, and the hybrid state's name.
    """
    stream = stream or sys.stderr
    tty = hasattr(stream, "isatty") and stream.isatty()
    last, t_wall = [-1], [time.monotonic()]

    def show(t: float, total: float, state: str):
        k = int(40 * t / total)
        if tty:
            if k != last[0]:
                last[0] = k
                stream.write(f"\r  simulate [{'#' * k}{'.' * (40 - k)}] {t:5.2f} / {total:.2f} s  {state:<12}")
                if k == 40:
                    stream.write("\n")
                stream.flush()
            return
        now = time.monotonic()
        if k == 40 or now - t_wall[0] >= every_s:
            t_wall[0] = now
            stream.write(f"[flyinghand] simulate: {t:.2f} / {total:.2f} s simulated, {state}\n")
            stream.flush()
    return show


def simulate(params: Params, mission: Mission, progress=None, controllers: bool = True,
             x0: np.ndarray | None = None, release: bool = True, duration: float | None = None,
             integrator: tuple[str, int] | None = None, firmware=None, quantised: bool = False,
             step_floor: tuple[str, int] | None = None) -> Result:
    """Run ``mission``; ``progress(t, total, state)`` is called once the mission has passed its pre-flight
    checks (t = 0, before the frame is compiled) and then once per frame. With ``controllers=False``
    every actuator is off (rotors, motors) and the mission's commands are ignored (integrator checks).
    ``integrator`` = (method, steps per tick) overrides ``choose_step`` (comparisons, convergence).
    With ``firmware`` (a board in the loop, ``pil.board.Board``) the manipulator's and the gripper's
    controllers are the board's: the plant goes one tick a call, and before each tick
    ``firmware.run(t, t + tick, x, hold, out, state)`` runs the board through it (its sensors read the
    plant at t, the ground station's messages go to it) and returns the torques it drives at t.

    Parameters
    ----------
    params : Params
        The parameter set.
    mission : Mission
        The mission.
    progress : callable, optional
        progress(t (s), total (s), hybrid state).
    controllers : bool, default True
        The controllers on.
    x0 : numpy.ndarray, optional
        The initial plant state (``initial_state`` by default).
    release : bool, default True
        The clip lets go at the release force.
    duration : float, optional
        Simulated time (s).
    integrator : (str, int), optional
        (method, steps per tick).
    firmware : object, optional
        A board in the loop (``run`` as above); the controllers must be on.
    quantised : bool, default False
        The firmware's model with its hardware's resolution: its readings through the 10-bit ADC and its
        torques through the 8-bit PWM (``frame.quantise_reading``, ``quantise_torque``).
    step_floor : (str, int), optional
        (method, steps per tick) that runs share (a campaign's, ``campaign.engine.common_step``): taken
        instead of ``choose_step``'s when that is the same method with no more steps, so that the runs
        share one compiled frame; a run that needs a finer step keeps its own.

    Returns
    -------
    Result
        The log per tick, the hybrid state, the events, the timing; ``diverged`` says where a run stopped.
    """
    tick, n, every = preflight(params, mission, controllers, duration)
    if firmware is not None:
        if not controllers:
            raise FlyingHandError("a firmware in the loop needs the controllers on")
        n = 1       # the board and the plant meet at every tick
    if progress is not None:
        progress(0.0, mission.duration if duration is None else duration, NAMES[0])
    fp = frame_params(params)           # the plant and the frame as they depend on the parameters (not the gains)
    A = linearised_grasp(params, mission)
    method, sub, h, lam = choose_step(params, mission, tick, A=A)
    if integrator is None and step_floor is not None and step_floor[0] == method and int(step_floor[1]) >= sub:
        sub = int(step_floor[1])
        h = tick / sub
    if integrator is not None:
        method, sub = integrator
        if method not in ("rk4", "ros2") or int(sub) != sub or sub < 1:
            raise FlyingHandError(f"integrator {integrator!r}: needs ('rk4' or 'ros2', a whole number of steps >= 1)")
        sub, h = int(sub), tick / int(sub)
    timing = Timing(tick, n, every, sub, h, lam, method, friction_mode(A))
    frame_args = (fp, n, tuple(sorted(every.items())))
    frame_kw = {"external": firmware is not None, "quantised": quantised and firmware is None}
    frame = build_frame(*frame_args, sub, h, method, **frame_kw)
    refined = []       # (t, substeps) of the frames run again with finer steps
    gp = params.gripper
    grasp = grasp_state(params, mission)
    T_hold = weight_feedforward(params, default_grasp(params))["T_ff_N"] if controllers else 0.0
    gu, gm = loop_gains(params, "uav"), loop_gains(params, "manipulator")
    gh = loop_gains(params, "gripper")
    K_R, K_w = attitude_gains(params)
    on = 1.0 if controllers else 0.0
    const = np.concatenate([[gu.stiffness] * 3, [gu.damping] * 3, np.asarray(K_R) * on, np.asarray(K_w) * on,
                            [gm.stiffness * on] * 3, [gm.damping * on] * 3, [gh.stiffness * on], [gh.damping * on],
                            params.object.position_i, mission.grasp_point_e, params.manipulator.home, mission.stroke,
                            physical_values(params), np.eye(LINK_SAMPLES + 1)[link_delay_samples(params)]])
    x = initial_state(params, mission) if x0 is None else np.asarray(x0, float).copy()
    hold = np.zeros(N_HOLD)
    hold[HOLD["R_des"]] = np.eye(3).ravel()
    hold[HOLD["attached"]] = 1.0
    hold[HOLD["p_ref_m"]] = params.manipulator.home
    hold[HOLD["p_ref_i"]] = x[STATE["p_b_i"]]
    hold[HOLD["g_m"]] = hover_gravity_m(params.mount.rpy_m_b, params.environment.gravity)   # the firmware's start
    for reading, last, now in (("theta_s", "theta_prev", "theta"), ("s_s", "s_prev", "s")):
        hold[HOLD[reading]] = hold[HOLD[last]] = x[STATE[now]]     # at rest before the start
    # the firmware's first kinematic core, from its set-up: at rest at the first reading, level hover, the
    # gripper carried (the first tick takes it and hands over its own sample)
    hold[HOLD["core"]] = hold[HOLD["core_next"]] = first_core(params, x[STATE["theta"]])
    # the link's delay line before the first frame: the firmware's own start (home, the gripper open, level
    # hover)
    boot = np.zeros(N_LINK)
    boot[LINK["p_ref_m"]], boot[LINK["m_payload_ff"]] = params.manipulator.home, params.payload.gripper_mass
    boot[LINK["g_m"]] = hold[HOLD["g_m"]]
    hold[HOLD["link_line"]] = np.tile(boot, LINK_SAMPLES + 1)
    hold[HOLD["gs_base"]] = boot[LINK["g_m"].start:]
    # the readings' noise (firmware.adc_noise counts RMS of the 10-bit ADC), per firmware sample
    fw_per_frame = n // every["firmware"]
    noise_rng = np.random.default_rng(params.firmware.noise_seed)
    d = params.manipulator
    noise_sd = params.firmware.adc_noise * np.array([(d.theta_max - d.theta_min) / ADC_LEVELS] * 3
                                                    + [2 * np.pi * params.gripper.motor_pulley / ADC_LEVELS])
    sup = HybridState(params)
    total = mission.duration if duration is None else duration
    frames = int(round(total / (tick * n)))
    logs, states, ts = [], [], []
    close_at, detached_at, events, diverged = None, None, [], ""
    pinned_since = None
    release_pull = None
    f_n_rows = slice(LOG_OUT.start + OUTPUT["f_n"].start, LOG_OUT.start + OUTPUT["f_n"].stop)
    pull_row = LOG_OUT.start + OUTPUT["pull"].start
    attached_row = LOG_HOLD.start + HOLD["attached"].start
    pen_rows = np.r_[np.arange(LOG_OUT.start + OUTPUT["penetration"].start, LOG_OUT.start + OUTPUT["penetration"].stop),
                     LOG_OUT.start + OUTPUT["wall_pen"].start]
    floor_rows = slice(LOG_OUT.start + OUTPUT["floor_pen"].start, LOG_OUT.start + OUTPUT["floor_pen"].stop)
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
        if state == DOCK and close_at is None:   # close_delay after the dock, at the tick it was seen on
            close_at = next(e.time_s for e in sup.events if e.after == NAMES[DOCK]) + mission.close_delay
        closing = controllers and close_at is not None and t >= close_at and state != 0
        cmd = np.zeros(N_CMD)
        cmd[CMD["p_ref_i"]], cmd[CMD["dp_ref_i"]] = p_ref, dp_ref
        cmd[CMD["yaw"]] = mission.yaw
        cmd[CMD["state"]] = state
        cmd[CMD["m_stack_ff"]] = stack_mass(params, state) if controllers else 0.0
        if state == AERIAL_GRASP and detached_at is None:
            detached_at = t
        # the blend sampled at the frame's ends, interpolated inside it
        w0, w1 = mission.tracking_weight(t, detached_at), mission.tracking_weight(t + n * tick, detached_at)
        cmd[CMD["track"]], cmd[CMD["dtrack"]] = w0, (w1 - w0) / (n * tick)
        ramp = min(1.0, (t - close_at) / mission.close_time) if closing else 0.0
        cmd[CMD["s_ref"]] = ramp * grasp["s"]
        cmd[CMD["T_ff"]] = ramp * gp.closing_tension + (T_hold if closing and state == AERIAL_GRASP else 0.0)
        m_payload = params.payload.gripper_mass + (params.payload.object_mass if state == AERIAL_GRASP else 0.0)
        cmd[CMD["m_payload_ff"]] = m_payload if controllers else 0.0
        cmd[CMD["release"]] = params.object.release_force if release else np.inf
        cmd[CMD["on"]] = on
        if params.firmware.adc_noise > 0:
            cmd[CMD["noise"]][:4 * fw_per_frame] = (noise_rng.standard_normal((fw_per_frame, 4)) * noise_sd).ravel()
        if not controllers:
            cmd[CMD["state"]] = 0.0
        if firmware is not None:
            for name in ("uav", "attitude"):
                cmd[CMD["due_" + name]] = float(i % every[name] == 0)
            cmd[CMD["due_base"]] = float(i % every["uav"] == 0 and i > 0)
            cmd[CMD["due_firmware"]] = 1.0       # the ground station's setpoint, from the tracked pose
            tau_ext, tau_m_ext = firmware.run(t, t + tick, x, hold, logs[-1][LOG_OUT, -1] if logs else None,
                                              sup.state, cmd)
            cmd[CMD["tau_man_ext"]], cmd[CMD["tau_m_ext"]] = tau_ext, tau_m_ext
        xe, hold_e, log = frame(x, hold, cmd, const)
        level = 0
        while not np.isfinite(log).all() and level < REFINE_LEVELS:
            # a stiffness the step chosen at the closed grasp does not resolve (a contact closing while it
            # slides: its bristle's rate v sigma_0 / (mu f_n)): the frame again from its start (a pure function
            # of its inputs), its step halved and ros2's W taken at every step (compiled on first use)
            level += 1
            finer = build_frame(*frame_args, sub * 2 ** level, h / 2 ** level, method, **frame_kw,
                                refresh_w=True)
            xe, hold_e, log = finer(x, hold, cmd, const)
        if level:
            refined.append((round(t, 9), sub * 2 ** level))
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
        # divergence: non-finite state, penetration beyond the bound, a joint beyond its stops (the first
        # tick of the frame where one holds, so that a joint leaving its range is named before the state
        # it throws about turns non-finite), a rotor pinned at a limit
        bad, col = "", n - 1
        finite = np.all(np.isfinite(log), axis=0)
        with np.errstate(invalid="ignore"):
            pen, floor, th = log[pen_rows].max(axis=0), log[floor_rows].max(axis=0), log[th_rows]
            over = np.maximum(th_lo - th, th - th_hi)        # > 0 beyond the widened stops
            flags = ~finite | (pen > mission.max_penetration) | (floor > mission.max_floor_penetration) | \
                (over.max(axis=0) > 0)
        if flags.any():
            col = int(np.argmax(flags))
            if not finite[col]:
                names = [nm for nm, s in STATE.items() if not np.all(np.isfinite(log[LOG_X][s, col]))]
                bad = f"non-finite state ({', '.join(names) or 'outputs'})"
            elif pen[col] > mission.max_penetration:
                bad = f"contact penetration {pen[col] * 1e3:.2f} mm > limit {mission.max_penetration * 1e3:.2f} mm"
            elif floor[col] > mission.max_floor_penetration:
                bad = (f"penetration into the floor {floor[col] * 1e3:.2f} mm > limit "
                       f"{mission.max_floor_penetration * 1e3:.2f} mm")
            else:
                k = int(np.argmax(over[:, col]))
                side = "min" if th[k, col] < th_lo else "max"
                bad = (f"joint angle theta_{k + 1} = {th[k, col]:.3f} rad beyond manipulator.theta_{side} = "
                       f"{getattr(params.manipulator, 'theta_' + side):g} rad by more than {ANGLE_MARGIN:g} rad")
        else:
            f_r = log[f_rows]
            at = ((f_r <= qp.min_rotor_thrust + 1e-9) | (f_r >= qp.max_rotor_thrust - 1e-9)).any(axis=0)
            if controllers and (at.any() or pinned_since is not None):
                for k in range(n):
                    if at[k]:
                        pinned_since = ts[-n + k] if pinned_since is None else pinned_since
                        if ts[-n + k] - pinned_since > mission.rotor_pinned and not bad:
                            bad, col = f"a rotor pinned at its thrust limit for {ts[-n + k] - pinned_since:.2f} s", k
                    else:
                        pinned_since = None
        if bad:
            p_b = log[LOG_X][STATE["p_b_i"], col]
            p_b = p_b if np.all(np.isfinite(p_b)) else None
            diverged = f"diverged at t = {ts[-n + col]:.3f} s in {NAMES[sup.state]}: {bad}" + (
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
    extra = {"bounces": sup.bounces, "refined_frames": refined}
    if firmware is not None:
        extra["firmware"] = firmware.finish()
    res = Result(np.asarray(ts), np.concatenate(logs, axis=1) if logs else np.zeros((N_LOG, 0)),
                 np.asarray(states), events, timing, wall, diverged, mission, params, extra=extra)
    # every event at the tick it was seen on (the gripper's closing and the tracking window included)
    res.events = sorted(({**e, "time_s": round(round(e["time_s"] / tick) * tick, 9)}
                         for e in events + mission_events(res)), key=lambda e: e["time_s"])
    return res


def grasp_closed(res: Result) -> np.ndarray:
    """Per tick, whether the grasp is closed: the tendon's tension within 10 % of the closing tension and
    all seven contacts loaded.

    Parameters
    ----------
    res : Result
        A run.

    Returns
    -------
    numpy.ndarray of bool
        One per tick.
    """
    T = res.out("tension")[0]
    return (T > 0.9 * res.params.gripper.closing_tension) & np.all(res.out("f_n") > 0, axis=0)


def mission_events(res: Result) -> list:
    """Tracking on/off and the grasp closing (tension within 10 % of the closing tension, all seven
    contacts loaded) as events, from the logged ticks.

    Parameters
    ----------
    res : Result
        A run.

    Returns
    -------
    list of dict
        time_s, before, after, reason.
    """
    m, out = res.mission, []
    if res.t.size == 0:
        return out
    for t_e, what in ((m.track_on, "object tracking enabled"), (m.track_off, "object tracking disabled")):
        if t_e <= res.t[-1]:
            out.append({"time_s": t_e, "before": "", "after": "", "reason": what})
    ok = grasp_closed(res)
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
