"""The compiled frame: one CasADi function that advances a whole frame of ticks, running at each tick the
controllers whose sample falls there (zero-order hold in between), integrating the plant and logging.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import casadi as ca

from ..control.gripper import gripper_control
from ..control.impedance import closed_loop_storage
from ..control.manipulator import manipulator_impedance, manipulator_kinematics
from ..control.uav import attitude_control, uav_control
from ..frames import rpy_matrix
from ..models import delta, quadrotor
from ..models.contact import bristle_energy
from ..models.quadrotor import ROTOR_SLOTS
from ..numeric.bridge import to_casadi
from ..params import ADC_LEVELS, PWM_TOP, Params, default_params
from .compiled import native
from .integrators import integrator
from .layout import (
    BASE_MOTION,
    CMD,
    CONST,
    CORE,
    HOLD,
    LINK,
    LINK_SAMPLES,
    LOGGED,
    N_CMD,
    N_CONST,
    N_HOLD,
    N_LINK,
    link_delay_samples,
)
from .plant import (
    _quat_R,
    build_plant,
    layout_of,
    plant_structure,
)


def quantise_reading(params: Params, theta, s):
    """The joint angles (rad) and the tendon (m) as the firmware reads them on its hardware: the 10-bit ADC's
    count of each potentiometer (``ADC_LEVELS`` over [theta_min, theta_max], the tendon's over one spool
    turn), read at the count's centre (``codegen.sketch_parts.joint_io``, ``tendon_io``).

    Parameters
    ----------
    params : Params
        The parameter set.
    theta, s : casadi.MX
        The true angles (rad, 3) and tendon (m).

    Returns
    -------
    (casadi.MX, casadi.MX)
        The readings.
    """
    d, r_m = params.manipulator, params.gripper.motor_pulley
    q_th, q_s = (d.theta_max - d.theta_min) / ADC_LEVELS, 2 * math.pi * r_m / ADC_LEVELS

    def count(share):
        return ca.fmin(ca.fmax(ca.floor(share), 0), ADC_LEVELS - 1) + 0.5
    return d.theta_min + count((theta - d.theta_min) / q_th) * q_th, count(s / q_s) * q_s


def quantise_torque(params: Params, tau, tau_m):
    """The torques (N*m) as the firmware's PWM drives them: |tau| / max_motor_torque rounded to the nearest of
    ``PWM_TOP`` counts (``codegen.sketch_parts.joint_io``, ``tendon_io``), the sign by the direction pin.

    Parameters
    ----------
    params : Params
        The parameter set.
    tau, tau_m : casadi.MX
        The laws' torques (N*m, 3 and 1).

    Returns
    -------
    (casadi.MX, casadi.MX)
        The torques the motors get.
    """
    def pwm(t, t_max):
        lsb = t_max / PWM_TOP
        return ca.if_else(t >= 0, 1, -1) * ca.fmin(ca.floor(ca.fabs(t) / lsb + 0.5), PWM_TOP) * lsb
    return pwm(tau, params.manipulator.max_motor_torque), pwm(tau_m, params.gripper.max_motor_torque)


def frame_params(params: Params) -> Params:
    """``params`` as the frame depends on them: the gains and the plant's run-time physical parameters
    (``plant.RUNTIME_PARAMETERS``: the object's mass, the contact law's k, lambda and mu, the object's
    mount) are inputs (``const``), so that every set of them shares one frame (a campaign over them builds
    it once), and the source is only a name; the readings' noise comes in ``cmd`` and the link's delay (in
    whole firmware samples) in ``const``: the frame depends only on whether there is any.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    Params
        The same with the defaults' gains and run-time physical parameters, and no source (``build_frame``'s
        cache key).
    """
    fw = params.firmware
    fw = dataclasses.replace(fw, adc_noise=float(fw.adc_noise > 0), noise_seed=0,
                             link_delay=float(link_delay_samples(params) > 0) / fw.loop_rate)
    return dataclasses.replace(plant_structure(params), gains=default_params().gains, firmware=fw)


@cache
def build_frame(params: Params, ticks_per_frame: int, every: tuple, substeps: int, step: float,
                method: str = "rk4", external: bool = False, quantised: bool = False, refresh_w: bool = False):
    """The compiled frame function (x, hold, cmd, const) -> (x, hold, log[N_LOG x ticks]).

    With ``external`` the frame is one tick with the manipulator's and the gripper's controllers outside
    it (a firmware in the loop): their torques come in ``cmd`` (``tau_man_ext``, ``tau_m_ext``, held from
    this tick on), the ground station's effector setpoint is still computed (when ``due_firmware``), and
    the UAV's loops sample when ``cmd`` says (``due_uav``, ``due_attitude``).

    Parameters
    ----------
    params : Params
        The parameter set.
    ticks_per_frame : int
        Ticks per call.
    every : tuple
        (controller, ticks per sample) pairs.
    substeps : int
        Integrator steps per tick.
    step : float
        The step (s).
    method : {"rk4", "ros2"}
        The integrator.
    external : bool, default False
        The manipulator's and the gripper's controllers outside the frame (one tick a call).
    quantised : bool, default False
        The firmware's readings and torques at its hardware's resolution (``quantise_io``).
    refresh_w : bool, default False
        ros2's W at every step (``integrators.integrator``).

    Returns
    -------
    Native
        The compiled frame (cached).
    """
    if external and ticks_per_frame != 1:
        raise ValueError("a frame with the firmware outside it is one tick")
    b = _FrameBuilder(params, dict(every), substeps, step, method, external, quantised, refresh_w)
    logs = [b.tick(k) for k in range(ticks_per_frame)]
    hold_end = ca.vertcat(*[b.H[n] for n in HOLD])
    F = ca.Function("fh_sim_frame", [b.x0, b.hold, b.cmd, b.const],
                    [ca.densify(b.x), ca.densify(hold_end), ca.densify(ca.horzcat(*logs))],
                    ["x", "hold", "cmd", "const"], ["x_end", "hold_end", "log"])
    return native(F)


class _FrameBuilder:
    """A frame's graph, tick by tick: the plant's state ``x`` and the registers ``H`` (CasADi MX) as the
    ticks built so far leave them. Each controller is a named step (``uav``, ``attitude``, the firmware's
    ``ground_station``, ``sense``, ``laws``), run at the ticks it samples in the order the hardware does."""

    def __init__(self, params: Params, every: dict, substeps: int, step: float, method: str, external: bool,
                 quantised: bool, refresh_w: bool):
        self.params, self.every, self.external, self.quantised = params, every, external, quantised
        self.L = layout_of(params)
        self.plant = build_plant(params)
        self.advance = integrator(self.plant, method, substeps, step, refresh_w)
        self.uc, self.ac = to_casadi(uav_control(params)), to_casadi(attitude_control(params))
        self.al = to_casadi(quadrotor.quad_allocate(params.quadrotor))
        self.n_rot = len(params.quadrotor.rotors)
        self.full = quadrotor.fully_actuated(params.quadrotor)
        self.mk, self.mi = to_casadi(manipulator_kinematics(params)), to_casadi(manipulator_impedance(params))
        self.gc = to_casadi(gripper_control(params))
        self.n_core = params.firmware.core_ticks()          # firmware samples between two kinematic cores
        self.n_delay = link_delay_samples(params)     # whether the ground station's frames are delayed (frame_params)
        self.noisy = params.firmware.adc_noise > 0
        self.R_m_b, self.p_m_b = ca.DM(rpy_matrix(params.mount.rpy_m_b)), ca.DM(list(params.mount.p_m_b))
        self.m_u, self.m_d = params.quadrotor.mass, params.manipulator.mass
        self.m_t = params.manipulator.mass + params.payload.gripper_mass
        self.m_h = params.gripper.actuator_mass
        self.x0, self.hold = ca.MX.sym("x", self.L.n_state), ca.MX.sym("hold", N_HOLD)
        self.x = self.x0
        self.cmd, self.const = ca.MX.sym("cmd", N_CMD), ca.MX.sym("const", N_CONST)
        self.C = {k: self.cmd[s] for k, s in CMD.items()}
        self.K = {k: self.const[s] for k, s in CONST.items()}
        self.H = {k: self.hold[s] for k, s in HOLD.items()}
        self.tick_s = step * substeps
        # the firmware's rate filter and its period
        self.alpha, self.T_fw = params.firmware.rate_filter, every["firmware"] * self.tick_s
        self.taken = self.arrived() if self.n_delay and not external else None  # the frame it last took

    # ---- what the controllers read
    def storages(self, xx, out):
        """The loops' storage functions (13) and the bristles' energy at the state xx."""
        K, Hc = self.K, self.H
        X = {k: xx[s] for k, s in self.L.state.items()}
        O = {k: out[s] for k, s in self.L.output.items()}
        return (sum(closed_loop_storage(self.m_u, K["K_u"], X["p_b_i"], X["v_b_i"], Hc["p_ref_i"], 0.5)),
                sum(closed_loop_storage(self.m_t, K["K_m"], O["p_e_m"], O["dp_e_m"], Hc["p_ref_m"], 0.5)),
                sum(closed_loop_storage(self.m_h, [K["K_h"]], [X["s"]], [X["ds"]], [Hc["s_ref"]], 0.5)),
                bristle_energy(self.params.contact, ca.sumsqr(X["z_c"]) + ca.sumsqr(X["z_w"])))

    def arrived(self):
        """The ground station's frame the firmware takes: the delay line's slot the run's delay names (the
        one-hot ``link_slot`` of ``const``: every delay shares the frame)."""
        return ca.mtimes(ca.reshape(self.H["link_line"], N_LINK, LINK_SAMPLES + 1), self.K["link_slot"])

    def link(self, key):
        """What the firmware last took from the link: the ground station's frame of the run's delay before."""
        if not self.n_delay or self.external:
            return self.C[key] if key in ("s_ref", "T_ff", "m_payload_ff") else self.H[key]
        return self.taken[LINK[key]]

    def fixed(self, key):
        """The plant's feed-forward parameters: the UAV's stack mass, and the payload and tension as the
        firmware holds them."""
        return self.C["m_stack_ff"] if key == "m_stack_ff" else self.link(key)

    def plant_par(self, O, ff=None):
        """The plant's parameters: the clip, the feed-forward masses and tension, and the manipulator law's
        feed-forward force: ``ff`` when given, else its kinematic core's, or (the firmware outside) that of
        the base motion the board holds at the effector's p, p' of the tick's start."""
        Hc = self.H
        if ff is None and self.external:
            a_law = delta.base_acceleration(O["p_e_m"], O["dp_e_m"], Hc["a_m"], Hc["omega_m"], Hc["domega_m"],
                                            cross=lambda a, b: ca.cross(a, b))
            ff = -(self.m_d + self.fixed("m_payload_ff")) * Hc["g_m"] + self.m_d * a_law
        elif ff is None:
            ff = Hc["core"][CORE["ff"]]
        return ca.vertcat(Hc["attached"], self.fixed("m_stack_ff"), self.fixed("m_payload_ff"), self.fixed("T_ff"),
                          ff, self.K["physical"])

    def due(self, name, k):
        """Whether the controller ``name`` samples at the frame's tick k: known when the frame is built, or
        (``external``) the flag in ``cmd``; None when it does not."""
        return self.C["due_" + name] if self.external else (1.0 if k % self.every[name] == 0 else None)

    def sample(self, name, k, values):
        """The registers ``values`` taken when the controller ``name`` samples at tick k."""
        d = self.due(name, k)
        for key, v in values.items():
            self.H[key] = ca.if_else(d > 0.5, v, self.H[key]) if self.external else v

    # ---- one tick
    def tick(self, k: int):
        """Tick k of the frame: the controllers that sample, the storages' supplied work, the plant's step, the
        ground station's base motion, the clip. Returns the tick's log column."""
        C, Hc, x = self.C, self.H, self.x
        X = {n: x[s] for n, s in self.L.state.items()}
        # the plant's outputs do not depend on the feed-forward parameter (only the port's work does)
        u = ca.vertcat(Hc["f"], Hc["tau_man"], Hc["tau_m"])
        out = self.plant.rhs(x, u, self.plant_par(None, ca.DM.zeros(3)))[1]
        O = {n: out[s] for n, s in self.L.output.items()}
        V_before = self.storages(x, out)
        t_k = k * self.tick_s
        if self.due("uav", k) is not None:
            self.uav(k, X, t_k)
        if self.external:
            # the board's base motion: the ground station's frame of this tick (the plant as last logged)
            for key in BASE_MOTION:
                Hc[key] = ca.if_else(C["due_base"] > 0.5, O[key], Hc[key])
        if self.due("attitude", k) is not None:
            self.attitude(k, X, O)
        if self.due("firmware", k) is not None:
            p_ref_m = self.ground_station(k, X, t_k)
            if not self.external:
                th, dth, s_h, ds_h = self.sense(k, X)
                self.laws(th, dth, s_h, ds_h, p_ref_m)
        if self.external:
            Hc["tau_man"], Hc["tau_m"] = C["on"] * C["tau_man_ext"], C["on"] * C["tau_m_ext"]
        V_after = self.storages(x, out)
        Hc["J_uav"] = Hc["J_uav"] + V_after[0] - V_before[0]
        Hc["J_man"] = Hc["J_man"] + V_after[1] - V_before[1]
        Hc["J_grip"] = Hc["J_grip"] + V_after[2] - V_before[2]
        par = self.plant_par(O)
        u = ca.vertcat(Hc["f"], Hc["tau_man"], Hc["tau_m"])
        x = self.x = self.advance(x, u, par)
        out = self.plant.rhs(x, u, par)[1]
        O = {n: out[s] for n, s in self.L.output.items()}
        if not self.external and (k + 1) % self.every["uav"] == 0:
            self.base_motion_out(O)
        # the clip lets go once the pull exceeds the release force (and stays open)
        Hc["attached"] = Hc["attached"] * (O["pull"] < C["release"])
        V = self.storages(x, out)
        return ca.vertcat(x, out, ca.vertcat(*[Hc[n] for n in LOGGED]), *V)

    # ---- the controllers
    def uav(self, k, X, t_k):
        """The UAV's position law (5), (6) on the mission's setpoint, linear within the frame."""
        C, K = self.C, self.K
        p_ref = C["p_ref_i"] + t_k * C["dp_ref_i"]
        if self.full:                                 # the force itself, the attitude level
            F_i, R_des, _, _ = self.uc(X["p_b_i"], X["v_b_i"], p_ref, K["K_u"], K["D_u"], C["yaw"], C["state"])
            self.sample("uav", k, {"F_i": F_i, "R_des": R_des, "p_ref_i": p_ref})
            return
        thrust, R_des, _, _, _ = self.uc(X["p_b_i"], X["v_b_i"], p_ref, K["K_u"], K["D_u"], C["yaw"], C["state"])
        self.sample("uav", k, {"thrust": thrust, "R_des": R_des, "p_ref_i": p_ref})

    def attitude(self, k, X, O):
        """The attitude law and the allocation: the paper's high attitude authority, the manipulator's moment
        on the UAV (known on board from the delta's torques and pose) compensated by feed-forward."""
        C, K, Hc = self.C, self.K, self.H
        M_p = self.ac(X["q_b_i"], X["omega_b"], Hc["R_des"], K["K_R"], K["K_w"])[0] - C["on"] * O["M_man_b"]
        if self.full:                                 # the whole wrench, the force turned into F_b
            R_b = _quat_R(X["q_b_i"])
            f_rot, sat = self.al(ca.vertcat(ca.mtimes(R_b.T, Hc["F_i"]), M_p))
        else:
            f_rot, sat = self.al(ca.vertcat(Hc["thrust"], M_p))
        if self.n_rot < ROTOR_SLOTS:
            f_rot = ca.vertcat(f_rot, ca.DM.zeros(ROTOR_SLOTS - self.n_rot))
        self.sample("attitude", k, {"f": C["on"] * f_rot, "alloc_sat": sat})

    def ground_station(self, k, X, t_k):
        """The effector's setpoint of this firmware sample: inertial object tracking (the object centre at
        grasp_e in F_e from the measured UAV pose, within the stroke box), blended with home; through the
        link's delay line when there is a delay (the firmware takes the frame sent n_delay samples before:
        its setpoints, the state's payload and tension, the base motion). Returns the setpoint it takes."""
        C, K, Hc = self.C, self.K, self.H
        R_b = _quat_R(X["q_b_i"])
        target = ca.mtimes(self.R_m_b.T, ca.mtimes(R_b.T, K["p_obj_i"] - X["p_b_i"]) - self.p_m_b) - K["grasp_e"]
        target = ca.fmin(ca.fmax(target, K["home_m"] - K["stroke"]), K["home_m"] + K["stroke"])
        w_track = C["track"] + t_k * C["dtrack"]   # the tracking's blend, linear within the frame
        p_ref_m = w_track * target + (1 - w_track) * K["home_m"]
        if self.external:
            self.sample("firmware", k, {"p_ref_m": p_ref_m, "s_ref": C["s_ref"]})
        elif self.n_delay:
            now = ca.vertcat(p_ref_m, C["s_ref"], C["T_ff"], C["m_payload_ff"], Hc["gs_base"])
            Hc["link_line"] = ca.vertcat(now, Hc["link_line"][:-N_LINK])
            self.taken = self.arrived()
            p_ref_m = self.link("p_ref_m")
            for key in BASE_MOTION:
                Hc[key] = self.link(key)
        return p_ref_m

    def sense(self, k, X):
        """The firmware's sensing (codegen.firmware): the readings of the sweep started a sample before, the
        rates from two readings through its first-order filter; this sample's readings (with their noise, at
        the ADC's resolution when quantised) kept for the next. Returns theta, theta', s, s' as it reads them."""
        Hc, a = self.H, self.alpha
        th, s_h = Hc["theta_s"], Hc["s_s"]
        dth = Hc["dtheta_est"] + a * ((th - Hc["theta_prev"]) / self.T_fw - Hc["dtheta_est"])
        ds_h = Hc["ds_est"] + a * ((s_h - Hc["s_prev"]) / self.T_fw - Hc["ds_est"])
        th_true, s_true = X["theta"], X["s"]
        if self.noisy:     # the readings' noise of this firmware sample (from cmd, drawn by the run)
            j = 4 * (k // self.every["firmware"])
            th_true, s_true = th_true + self.C["noise"][j:j + 3], s_true + self.C["noise"][j + 3]
        th_new, s_new = (quantise_reading(self.params, th_true, s_true) if self.quantised else (th_true, s_true))
        Hc["theta_prev"], Hc["dtheta_est"], Hc["theta_s"] = th, dth, th_new
        Hc["s_prev"], Hc["ds_est"], Hc["s_s"] = s_h, ds_h, s_new
        return th, dth, s_h, ds_h

    def laws(self, th, dth, s_h, ds_h, p_ref_m):
        """The board's two laws as the firmware runs them (codegen.firmware): the multi-rate manipulator law
        (every n_core samples the core computed from the last sample handed over is taken and this sample's
        is computed; the impedance law runs on the one taken, a status other than 0 zeroing its torques) and
        the gripper's, at the PWM's resolution when quantised."""
        C, K, Hc, link = self.C, self.K, self.H, self.link
        take = Hc["core_count"] < 0.5
        p_k, J_k, ff_k, st_k = self.mk(th, dth, Hc["g_m"], Hc["a_m"], Hc["omega_m"], Hc["domega_m"],
                                       link("m_payload_ff"))
        core = ca.if_else(take, Hc["core_next"], Hc["core"])
        Hc["core"] = core
        Hc["core_next"] = ca.if_else(take, ca.vertcat(th, p_k, J_k, ff_k, st_k), Hc["core_next"])
        Hc["core_count"] = ca.if_else(Hc["core_count"] + 1 > self.n_core - 0.5, 0, Hc["core_count"] + 1)
        st = core[CORE["status"]]
        tau, Hc["p_law"], Hc["dp_law"] = self.mi(th, dth, p_ref_m, K["K_m"], K["D_m"], core[CORE["theta_k"]],
                                                 core[CORE["p_k"]], core[CORE["J_k"]], core[CORE["ff"]])
        tau = ca.if_else(st == 0, tau, 0)   # a library status other than 0 zeroes the torques
        tau_m = self.gc(s_h, ds_h, link("s_ref"), K["K_h"], K["D_h"], link("T_ff"))[0]
        if self.quantised:
            tau, tau_m = quantise_torque(self.params, tau, tau_m)
        Hc["tau_man"], Hc["tau_m"] = C["on"] * tau, C["on"] * tau_m
        Hc["p_ref_m"], Hc["s_ref"], Hc["man_status"] = p_ref_m, link("s_ref"), st

    def base_motion_out(self, O):
        """The ground station sends the firmware the base motion it tracks (g_m, a_m, omega_m, domega_m in
        F_m) with the UAV loop's setpoint, as over the link (pil.board): the plant at the end of this tick,
        held by the firmware until the next frame (before the first, its level-hover start). (Read from every
        tick's plant instead, the manipulator's feed-forward m a_base closes a loop through the UAV's rotation
        with the attitude loop's moment compensation a tick behind it: at a 500 Hz firmware it grows, and the
        UAV turns over.)"""
        if self.n_delay:
            self.H["gs_base"] = ca.vertcat(*[O[key] for key in BASE_MOTION])   # sent, still on its way
        else:
            for key in BASE_MOTION:
                self.H[key] = O[key]
