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
from ..models.gripper import in_words
from ..models.quadrotor import rotor_geometry
from ..numeric.grasp import default_grasp, weight_feedforward
from ..params import ADC_LEVELS, FlyingHandError, Params
from .frame import build_frame, frame_params
from .integrators import choose_step, friction_mode, grasp_state, initial_state, linearised_grasp
from .layout import (
    CMD,
    CONST,
    HOLD,
    LINK,
    LINK_SAMPLES,
    N_CMD,
    N_CONST,
    N_HOLD,
    N_LINK,
    link_delay_samples,
    log_layout,
    log_layout_for,
)
from .mission import Mission
from .plant import STATE, layout_of, physical_values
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
    log: np.ndarray  # the log's rows (``layout.log_layout``) x ticks
    state: np.ndarray  # hybrid state per tick
    events: list
    timing: Timing
    wall_time_s: float
    diverged: str = ""
    mission: Mission | None = None
    params: Params | None = None
    extra: dict = field(default_factory=dict)

    @property
    def layouts(self) -> tuple:
        """(plant.Layout, layout.LogLayout) of this run's hand, from its log's size."""
        return log_layout_for(self.log.shape[0])

    def x(self, name: str) -> np.ndarray:
        pl, lg = self.layouts
        return self.log[lg.x][pl.state[name]]

    def out(self, name: str) -> np.ndarray:
        pl, lg = self.layouts
        return self.log[lg.out][pl.output[name]]

    def hold(self, name: str) -> np.ndarray:
        return self.log[self.layouts[1].hold][HOLD[name]]

    def storage(self, name: str) -> np.ndarray:
        return self.log[self.layouts[1].extra[name]][0]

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
    total = mission.duration if duration is None else duration
    if progress is not None:
        progress(0.0, total, NAMES[0])
    timing = run_timing(params, mission, tick, n, every, integrator, step_floor)
    run = _Run(params, mission, timing, total, controllers, release, firmware, quantised)
    run.start(x0)
    for i in range(run.frames):
        if not run.frame(i, progress):
            break
    return run.result()


def run_timing(params: Params, mission: Mission, tick: float, n: int, every: dict,
               integrator: tuple[str, int] | None = None, step_floor: tuple[str, int] | None = None) -> Timing:
    """The run's time base with its integrator: ``choose_step``'s, a campaign's shared ``step_floor`` where
    it is the same method with no fewer steps, or the ``integrator`` asked for.

    Parameters
    ----------
    params : Params
        The parameter set.
    mission : Mission
        The mission.
    tick : float
        The tick (s).
    n : int
        Ticks per frame.
    every : dict
        Controller clock -> ticks between its samples.
    integrator : (str, int), optional
        (method, steps per tick).
    step_floor : (str, int), optional
        A campaign's (method, steps per tick).

    Returns
    -------
    Timing
        The tick, the frame, the clocks, the integrator and its step, the plant's fastest modes.
    """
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
    return Timing(tick, n, every, sub, h, lam, method, friction_mode(A))


def frame_constants(params: Params, mission: Mission, controllers: bool = True) -> np.ndarray:
    """The frame's ``const`` (``layout.CONST``), every slot filled by its name: the gains (the attitude's,
    the manipulator's and the gripper's zero with the controllers off), the tracking target and its
    geometry, the plant's run-time physical parameters, the link's delay as a one-hot slot.

    Parameters
    ----------
    params : Params
        The parameter set.
    mission : Mission
        The mission (the grasp point and the stroke box).
    controllers : bool, default True
        The controllers on.

    Returns
    -------
    numpy.ndarray
        ``N_CONST`` values.
    """
    gu, gm, gh = (loop_gains(params, name) for name in ("uav", "manipulator", "gripper"))
    K_R, K_w = attitude_gains(params)
    on = 1.0 if controllers else 0.0
    values = {"K_u": [gu.stiffness] * 3, "D_u": [gu.damping] * 3, "K_R": np.asarray(K_R) * on,
              "K_w": np.asarray(K_w) * on, "K_m": [gm.stiffness * on] * 3, "D_m": [gm.damping * on] * 3,
              "K_h": gh.stiffness * on, "D_h": gh.damping * on, "p_obj_i": params.object.position_i,
              "grasp_e": mission.grasp_point_e, "home_m": params.manipulator.home, "stroke": mission.stroke,
              "physical": physical_values(params), "link_slot": np.eye(LINK_SAMPLES + 1)[link_delay_samples(params)]}
    if set(values) != set(CONST):
        raise AssertionError(f"frame_constants fills {sorted(values)}, the layout has {sorted(CONST)}")
    const = np.zeros(N_CONST)
    for name, v in values.items():
        const[CONST[name]] = v
    return const


def initial_hold(params: Params, x: np.ndarray) -> np.ndarray:
    """The registers at the start (``layout.HOLD``): the firmware's own start (home, level hover, at rest at
    its first readings, its first kinematic core) and the link's delay line before the first frame.

    Parameters
    ----------
    params : Params
        The parameter set.
    x : numpy.ndarray
        The plant's initial state.

    Returns
    -------
    numpy.ndarray
        ``N_HOLD`` values.
    """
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
    return hold


class _LogRows:
    """The log's rows the run reads every frame (the supervisor's and the divergence checks')."""

    def __init__(self, params: Params):
        pl, lg = layout_of(params), log_layout(params)

        def out(name):
            return slice(lg.out.start + pl.output[name].start, lg.out.start + pl.output[name].stop)

        self.x, self.out_rows, self.state = lg.x, lg.out, pl.state
        self.f_n, self.floor = out("f_n"), out("floor_pen")
        self.pull = lg.out.start + pl.output["pull"].start
        self.attached = lg.hold.start + HOLD["attached"].start
        self.pen = np.r_[np.arange(out("penetration").start, out("penetration").stop), out("wall_pen").start]
        self.f = slice(lg.hold.start + HOLD["f"].start, lg.hold.start + HOLD["f"].stop)
        self.theta = slice(lg.x.start + STATE["theta"].start, lg.x.start + STATE["theta"].stop)
        self.n = lg.n


class _Run:
    """One run, frame by frame: the commands of a frame, the compiled frame (its step refined where the state
    turns non-finite), the hybrid-state supervisor, the divergence checks, and the Result."""

    def __init__(self, params: Params, mission: Mission, timing: Timing, total: float, controllers: bool,
                 release: bool, firmware, quantised: bool):
        self.params, self.mission, self.timing, self.total = params, mission, timing, total
        self.controllers, self.release, self.firmware = controllers, release, firmware
        self.frame_args = (frame_params(params), timing.ticks_per_frame, tuple(sorted(timing.every.items())))
        self.frame_kw = {"external": firmware is not None, "quantised": quantised and firmware is None}
        self.compiled = build_frame(*self.frame_args, timing.substeps, timing.step, timing.method, **self.frame_kw)
        self.const = frame_constants(params, mission, controllers)
        self.grasp = grasp_state(params, mission)
        self.T_hold = weight_feedforward(params, default_grasp(params))["T_ff_N"] if controllers else 0.0
        self.fw_per_frame = timing.ticks_per_frame // timing.every["firmware"]
        self.noise_rng = np.random.default_rng(params.firmware.noise_seed)
        d = params.manipulator
        self.noise_sd = params.firmware.adc_noise * np.array([(d.theta_max - d.theta_min) / ADC_LEVELS] * 3
                                                             + [2 * np.pi * params.gripper.motor_pulley / ADC_LEVELS])
        self.sup = HybridState(params)
        self.frames = int(round(total / (timing.tick * timing.ticks_per_frame)))
        self.rows = _LogRows(params)
        self.rotor_limits = rotor_geometry(params.quadrotor)
        self.th_lo, self.th_hi = angle_domain(params.manipulator)[1:]   # the stops widened by the embedded margin
        self.logs, self.states, self.ts, self.refined = [], [], [], []
        self.close_at = self.detached_at = self.pinned_since = self.release_pull = None
        self.diverged = ""

    def start(self, x0):
        """The initial state and registers; the wall clock starts."""
        self.x = initial_state(self.params, self.mission) if x0 is None else np.asarray(x0, float).copy()
        self.hold = initial_hold(self.params, self.x)
        self.wall0 = time.perf_counter()

    def command(self, i: int, t: float) -> np.ndarray:
        """The frame's ``cmd`` (``layout.CMD``) at t: the mission's setpoint, the hybrid state's feed-forward,
        the gripper's closing, the readings' noise, and with a board in the loop its torques."""
        params, mission, n, tick = self.params, self.mission, self.timing.ticks_per_frame, self.timing.tick
        gp, ctl, state = params.gripper, self.controllers, self.sup.state
        p_ref, dp_ref = mission.setpoint(t)
        if state == DOCK and self.close_at is None:   # close_delay after the dock, at the tick it was seen on
            self.close_at = next(e.time_s for e in self.sup.events if e.after == NAMES[DOCK]) + mission.close_delay
        closing = ctl and self.close_at is not None and t >= self.close_at and state != 0
        cmd = np.zeros(N_CMD)
        cmd[CMD["p_ref_i"]], cmd[CMD["dp_ref_i"]] = p_ref, dp_ref
        cmd[CMD["yaw"]] = mission.yaw
        cmd[CMD["state"]] = state if ctl else 0.0
        cmd[CMD["m_stack_ff"]] = stack_mass(params, state) if ctl else 0.0
        if state == AERIAL_GRASP and self.detached_at is None:
            self.detached_at = t
        # the blend sampled at the frame's ends, interpolated inside it
        w0, w1 = mission.tracking_weight(t, self.detached_at), mission.tracking_weight(t + n * tick, self.detached_at)
        cmd[CMD["track"]], cmd[CMD["dtrack"]] = w0, (w1 - w0) / (n * tick)
        ramp = min(1.0, (t - self.close_at) / mission.close_time) if closing else 0.0
        cmd[CMD["s_ref"]] = ramp * self.grasp["s"]
        cmd[CMD["T_ff"]] = ramp * gp.closing_tension + (self.T_hold if closing and state == AERIAL_GRASP else 0.0)
        m_payload = params.payload.gripper_mass + (params.payload.object_mass if state == AERIAL_GRASP else 0.0)
        cmd[CMD["m_payload_ff"]] = m_payload if ctl else 0.0
        cmd[CMD["release"]] = params.object.release_force if self.release else np.inf
        cmd[CMD["on"]] = 1.0 if ctl else 0.0
        if params.firmware.adc_noise > 0:
            draw = self.noise_rng.standard_normal((self.fw_per_frame, 4)) * self.noise_sd
            cmd[CMD["noise"]][:4 * self.fw_per_frame] = draw.ravel()
        if self.firmware is not None:
            every = self.timing.every
            for name in ("uav", "attitude"):
                cmd[CMD["due_" + name]] = float(i % every[name] == 0)
            cmd[CMD["due_base"]] = float(i % every["uav"] == 0 and i > 0)
            cmd[CMD["due_firmware"]] = 1.0       # the ground station's setpoint, from the tracked pose
            last = self.logs[-1][self.rows.out_rows, -1] if self.logs else None
            cmd[CMD["tau_man_ext"]], cmd[CMD["tau_m_ext"]] = self.firmware.run(t, t + tick, self.x, self.hold,
                                                                              last, state, cmd)
        return cmd

    def advance(self, cmd: np.ndarray, t: float) -> np.ndarray:
        """The frame run from the run's state: a frame whose state turns non-finite (a stiffness the step
        chosen at the closed grasp does not resolve: a contact closing while it slides, its bristle's rate
        v sigma_0 / (mu f_n)) again from its start (a pure function of its inputs), its step halved and ros2's
        W taken at every step (compiled on first use), at most ``REFINE_LEVELS`` times. Returns its log."""
        xe, hold_e, log = self.compiled(self.x, self.hold, cmd, self.const)
        level, tm = 0, self.timing
        while not np.isfinite(log).all() and level < REFINE_LEVELS:
            level += 1
            finer = build_frame(*self.frame_args, tm.substeps * 2 ** level, tm.step / 2 ** level, tm.method,
                                **self.frame_kw, refresh_w=True)
            xe, hold_e, log = finer(self.x, self.hold, cmd, self.const)
        if level:
            self.refined.append((round(t, 9), tm.substeps * 2 ** level))
        self.x, self.hold = xe.ravel().copy(), hold_e.ravel().copy()
        return log.copy()

    def supervise(self, log: np.ndarray, t: float):
        """The hybrid-state supervisor tick by tick over the frame's log (the contact forces, the pull, the
        clip), and the frame's times."""
        n, tick = self.timing.ticks_per_frame, self.timing.tick
        if self.controllers:
            r = self.rows
            fn_sum, pulls, att = log[r.f_n].sum(axis=0).tolist(), log[r.pull].tolist(), log[r.attached].tolist()
            for k in range(n):
                if att[k] < 0.5 and self.release_pull is None:
                    self.release_pull = pulls[k]     # the tick the clip let go logs the pull that opened it
                self.sup.step(t + (k + 1) * tick, fn_sum[k], pulls[k] if att[k] > 0.5 else self.release_pull,
                              released=att[k] < 0.5)
                self.states.append(self.sup.state)
        else:
            self.states.extend([self.sup.state] * n)
        self.ts.extend(t + (np.arange(n) + 1) * tick)
        self.logs.append(log)

    def frame(self, i: int, progress) -> bool:
        """One frame: its commands, its run, the supervisor, the checks. False once the run diverged."""
        n, tick = self.timing.ticks_per_frame, self.timing.tick
        t = i * n * tick
        log = self.advance(self.command(i, t), t)
        self.supervise(log, t)
        if progress:
            progress(min(t + n * tick, self.total), self.total, NAMES[self.sup.state])
        bad, col = self.limits(log)
        if not bad:
            bad, col = self.pinned(log)
        if bad:
            self.diverged = self.divergence(log, bad, col)
            drop = n - 1 - col           # the run stops at the tick it diverged at: the frame's later ticks go
            if drop:
                self.logs[-1] = self.logs[-1][:, :col + 1]
                del self.ts[-drop:]
                del self.states[-drop:]
        return not bad

    def limits(self, log: np.ndarray) -> tuple[str, int]:
        """The first tick of the frame where the state is non-finite, a penetration beyond its bound or a joint
        beyond its widened stops (so that a joint leaving its range is named before the state it throws about
        turns non-finite): what, and the tick (empty: none)."""
        m, r, n = self.mission, self.rows, self.timing.ticks_per_frame
        finite = np.all(np.isfinite(log), axis=0)
        with np.errstate(invalid="ignore"):
            pen, floor, th = log[r.pen].max(axis=0), log[r.floor].max(axis=0), log[r.theta]
            over = np.maximum(self.th_lo - th, th - self.th_hi)        # > 0 beyond the widened stops
            flags = ~finite | (pen > m.max_penetration) | (floor > m.max_floor_penetration) | (over.max(axis=0) > 0)
        if not flags.any():
            return "", n - 1
        col = int(np.argmax(flags))
        if not finite[col]:
            names = [nm for nm, s in self.rows.state.items() if not np.all(np.isfinite(log[self.rows.x][s, col]))]
            return f"non-finite state ({', '.join(names) or 'outputs'})", col
        if pen[col] > m.max_penetration:
            return f"contact penetration {pen[col] * 1e3:.2f} mm > limit {m.max_penetration * 1e3:.2f} mm", col
        if floor[col] > m.max_floor_penetration:
            return (f"penetration into the floor {floor[col] * 1e3:.2f} mm > limit "
                    f"{m.max_floor_penetration * 1e3:.2f} mm"), col
        k = int(np.argmax(over[:, col]))
        side = "min" if th[k, col] < self.th_lo else "max"
        return (f"joint angle theta_{k + 1} = {th[k, col]:.3f} rad beyond manipulator.theta_{side} = "
                f"{getattr(self.params.manipulator, 'theta_' + side):g} rad by more than {ANGLE_MARGIN:g} rad"), col

    def pinned(self, log: np.ndarray) -> tuple[str, int]:
        """A rotor at a thrust limit for longer than the mission's ``rotor_pinned``: what, and the tick."""
        n = self.timing.ticks_per_frame
        geo = self.rotor_limits
        f_r = log[self.rows.f][:len(geo["min"])]
        at = ((f_r <= geo["min"][:, None] + 1e-9) | (f_r >= geo["max"][:, None] - 1e-9)).any(axis=0)
        bad, col = "", n - 1
        if self.controllers and (at.any() or self.pinned_since is not None):
            for k in range(n):
                if at[k]:
                    t_k = self.ts[-n + k]
                    self.pinned_since = t_k if self.pinned_since is None else self.pinned_since
                    if t_k - self.pinned_since > self.mission.rotor_pinned and not bad:
                        bad, col = f"a rotor pinned at its thrust limit for {t_k - self.pinned_since:.2f} s", k
                else:
                    self.pinned_since = None
        return bad, col

    def divergence(self, log: np.ndarray, bad: str, col: int) -> str:
        """The line that says where and why the run stopped, with the sampled loops the gains make unstable."""
        n = self.timing.ticks_per_frame
        p_b = log[self.rows.x][STATE["p_b_i"], col]
        p_b = p_b if np.all(np.isfinite(p_b)) else None
        line = f"diverged at t = {self.ts[-n + col]:.3f} s in {NAMES[self.sup.state]}: {bad}" + (
            f" (UAV at {np.round(p_b, 3).tolist()} m)" if p_b is not None else "")
        from ..control.linear import unstable_sampled_loops
        loops = unstable_sampled_loops(self.params) if self.controllers else []
        if loops:
            line += f"; these gains make the sampled {' and '.join(loops)} unstable (see flyinghand verify)"
        return line

    def result(self) -> Result:
        """The Result: the log, the states, the events at the ticks they were seen on (the gripper's closing
        and the tracking window included), the timing, the wall time."""
        wall = time.perf_counter() - self.wall0
        events = [e.__dict__ for e in self.sup.events]
        if self.close_at is not None and self.controllers:
            events.append({"time_s": self.close_at, "before": "", "after": "",
                           "reason": "gripper closes (dock + close_delay)"})
        extra = {"bounces": self.sup.bounces, "refined_frames": self.refined}
        if self.firmware is not None:
            extra["firmware"] = self.firmware.finish()
        log = np.concatenate(self.logs, axis=1) if self.logs else np.zeros((self.rows.n, 0))
        res = Result(np.asarray(self.ts), log, np.asarray(self.states), events, self.timing, wall, self.diverged,
                     self.mission, self.params, extra=extra)
        tick = self.timing.tick
        res.events = sorted(({**e, "time_s": round(round(e["time_s"] / tick) * tick, 9)}
                             for e in events + mission_events(res)), key=lambda e: e["time_s"])
        return res


def grasp_contacts(params: Params) -> np.ndarray:
    """The contacts a closed grasp loads: those the closing statics loads (``default_grasp``; on the paper's
    hand every phalanx) and the palm, which the object sits on.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    numpy.ndarray of bool
        One per contact.
    """
    loaded = default_grasp(params)["in_contact"].copy()
    loaded[-1] = True
    return loaded


def _grasp_words(params: Params) -> str:
    loaded = grasp_contacts(params)
    n = int(loaded.sum())
    return f"all {in_words(n)} contacts loaded" if loaded.all() else \
        f"the {n} contacts of the closing statics loaded, of {loaded.size}"


def grasp_closed(res: Result) -> np.ndarray:
    """Per tick, whether the grasp is closed: the tendon's tension within 10 % of the closing tension and
    the grasp's contacts (``grasp_contacts``) loaded.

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
    want = grasp_contacts(res.params)
    return (T > 0.9 * res.params.gripper.closing_tension) & np.all(res.out("f_n")[want] > 0, axis=0)


def mission_events(res: Result) -> list:
    """Tracking on/off and the grasp closing (tension within 10 % of the closing tension, the grasp's
    contacts loaded: ``grasp_closed``) as events, from the logged ticks.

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
                    "reason": "grasp closed (tension within 10 % of the closing tension, "
                              f"{_grasp_words(res.params)})"})
    att = res.hold("attached")[0]
    if np.any(att < 0.5):
        k = int(np.argmax(att < 0.5))
        pull = float(res.out("pull")[0][k])
        tick = res.timing.tick
        if any(e.get("after") == NAMES[AERIAL_GRASP] and abs(e["time_s"] - res.t[k]) < tick / 2 for e in res.events):
            return out      # the supervisor's own transition to the aerial grasp says it, at this tick
        out.append({"time_s": float(res.t[k]), "before": "", "after": "",
                    "reason": f"object detached: the wall's clip let go at a pull of {pull:.4g} N "
                              f"(release force {res.params.object.release_force:g} N)"})
    return out
