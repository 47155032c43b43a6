"""The simulation's vectors, each a named layout: the frame's commands (set once per frame by Python),
its constants (gains and the tracking target), the zero-order-hold registers carried from tick to tick,
and the log (state, plant outputs, registers and the loops' storage functions per tick). The plant's
own state, input and parameter layouts are ``sim.plant``'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

from ..models.quadrotor import ROTOR_SLOTS
from ..params import ParameterError
from .mission import MissionError
from .plant import N_RUNTIME, _slices, layout, layout_of

NOISE_SAMPLES = 64  # firmware samples a frame can carry readings' noise for
LINK_SAMPLES = 32  # firmware samples the link's delay can span (firmware.link_delay)
# what a ground-station frame carries to the firmware, in the link's delay line: the effector setpoint (m),
# the gripper's (m), the tendon's feed-forward (N), the payload (kg), the base motion
LINK_VALUES = (("p_ref_m", 3), ("s_ref", 1), ("T_ff", 1), ("m_payload_ff", 1), ("g_m", 3), ("a_m", 3),
               ("omega_m", 3), ("domega_m", 3))
N_LINK = sum(n for _, n in LINK_VALUES)

# the frame's command vector (set by Python once per frame)
_CMD = (("p_ref_i", 3), ("dp_ref_i", 3), ("yaw", 1), ("state", 1), ("m_stack_ff", 1), ("track", 1), ("dtrack", 1),
        ("s_ref", 1), ("T_ff", 1), ("m_payload_ff", 1), ("release", 1), ("on", 1),
        # a frame with the firmware outside (``build_frame(..., external=True)``, one tick): which controllers
        # sample this tick, and the torques the firmware drives
        ("due_uav", 1), ("due_attitude", 1), ("due_firmware", 1), ("tau_man_ext", 3), ("tau_m_ext", 1),
        # and whether the ground station's base-motion frame goes out this tick (not at the start: it has none)
        ("due_base", 1),
        # the readings' noise (firmware.adc_noise) at the frame's firmware samples: 3 joints (rad) and the
        # tendon (m) per sample
        ("noise", 4 * NOISE_SAMPLES))
# constant through a run: gains, the tracking target and its geometry, the plant's physical parameters
_CONST = (("K_u", 3), ("D_u", 3), ("K_R", 3), ("K_w", 3), ("K_m", 3), ("D_m", 3), ("K_h", 1), ("D_h", 1),
          ("p_obj_i", 3), ("grasp_e", 3), ("home_m", 3), ("stroke", 3),
          # the plant's run-time physical parameters (``plant.RUNTIME``, ``plant.physical_values``)
          ("physical", N_RUNTIME),
          # the link's delay: one-hot over the delay line's slots, 1 at the delay in firmware samples
          ("link_slot", LINK_SAMPLES + 1))
# the zero-order-hold registers and accumulators carried from tick to tick
_HOLD = (("f", ROTOR_SLOTS), ("tau_man", 3), ("tau_m", 1), ("thrust", 1), ("R_des", 9),
         # a fully actuated vehicle's force command in F_i (the cascade's is thrust along R_des)
         ("F_i", 3),
         # the base motion in F_m as the ground station last sent it to the firmware (at the UAV loop's rate)
         ("g_m", 3), ("a_m", 3), ("omega_m", 3), ("domega_m", 3),
         ("p_ref_m", 3), ("p_ref_i", 3), ("s_ref", 1), ("J_uav", 1), ("J_man", 1), ("J_grip", 1),
         ("attached", 1), ("alloc_sat", 1), ("man_status", 1),
         # the firmware's sensing: the readings it takes a sample late, the last one, the filtered rates
         ("theta_s", 3), ("theta_prev", 3), ("dtheta_est", 3), ("s_s", 1), ("s_prev", 1), ("ds_est", 1),
         # the effector's position and rate as the manipulator's law saw them (its FK and J of its readings)
         ("p_law", 3), ("dp_law", 3),
         # the law's kinematic core (``CORE``): the one the law runs on, the one computed from the last
         # sample handed over, and the firmware samples until the next hand-over
         ("core", 19), ("core_next", 19), ("core_count", 1),
         # not logged (after the logged ones): the link's delay line, the ground station's frames of the last
         # LINK_SAMPLES + 1 firmware samples, newest first, and the base motion the ground station last sampled
         ("link_line", N_LINK * (LINK_SAMPLES + 1)), ("gs_base", 12))
UNLOGGED = ("link_line", "gs_base")
# a kinematic core's registers: its sample's angles and fh_manipulator_kinematics's outputs
_CORE = (("theta_k", 3), ("p_k", 3), ("J_k", 9), ("ff", 3), ("status", 1))
# the base motion the firmware's law holds (HOLD registers named as the plant's outputs)
BASE_MOTION = ("g_m", "a_m", "omega_m", "domega_m")
# logged per tick, after the state and the plant outputs
_LOG_EXTRA = (("V_uav", 1), ("V_man", 1), ("V_grip", 1), ("V_fric", 1))


CMD, N_CMD = _slices(_CMD)
CORE, N_CORE = _slices(_CORE)
CONST, N_CONST = _slices(_CONST)
HOLD, N_HOLD = _slices(_HOLD)
LINK, _ = _slices(LINK_VALUES)
N_HOLD_LOGGED = min(HOLD[k].start for k in UNLOGGED)
LOGGED = tuple(k for k in HOLD if k not in UNLOGGED)
_EX, N_EX = _slices(_LOG_EXTRA)
LOG_BUDGET_GIB = 4.0  # the in-memory time series of one run (N_LOG values, time and hybrid state per tick)


@dataclass(frozen=True)
class LogLayout:
    """The log's rows for one hand (``plant.Layout``): the state, the plant outputs, the logged registers and
    the loops' storage functions, in this order."""

    x: slice
    out: slice
    hold: slice
    extra: dict   # name -> slice
    n: int        # rows


@cache
def _log_layout(n_state: int, n_output: int) -> LogLayout:
    hold = slice(n_state + n_output, n_state + n_output + N_HOLD_LOGGED)
    extra = {k: slice(hold.stop + s.start, hold.stop + s.stop) for k, s in _EX.items()}
    return LogLayout(slice(0, n_state), slice(n_state, n_state + n_output), hold, extra, hold.stop + N_EX)


def log_layout_for(n_rows: int) -> tuple:
    """The plant's and the log's layouts of a log with ``n_rows`` rows (its size gives the hand: each joint
    adds its q, q', a contact's bristle and normal force and penetration, ``plant.layout_for``).

    Parameters
    ----------
    n_rows : int
        The log's rows (-).

    Returns
    -------
    (plant.Layout, LogLayout)
        The slices.

    Raises
    ------
    ValueError
        No hand's log has this many rows.
    """
    one = layout(1, 2)
    base = _log_layout(one.n_state, one.n_output).n - 7       # rows without the hand's: 7 per joint
    n_joints, rest = divmod(n_rows - base, 7)
    if rest or n_joints < 1:
        raise ValueError(f"a log of {n_rows} rows is no hand's")
    pl = layout(n_joints, n_joints + 1)
    return pl, _log_layout(pl.n_state, pl.n_output)


def log_layout(params) -> LogLayout:
    """The log's rows for ``params``'s hand.

    Parameters
    ----------
    params : Params
        The parameter set (``gripper.fingers``: the sizes of the hand's state and outputs).

    Returns
    -------
    LogLayout
        The slices.
    """
    pl = layout_of(params)
    return _log_layout(pl.n_state, pl.n_output)


def link_delay_samples(params) -> int:
    """``firmware.link_delay`` in the firmware's samples (rounded), within the delay line's LINK_SAMPLES.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    int
        Samples (0: no delay).
    """
    fw = params.firmware
    n = int(round(fw.link_delay * fw.loop_rate))
    if n > LINK_SAMPLES:
        raise ParameterError(f"firmware.link_delay = {fw.link_delay:g}: at most {LINK_SAMPLES} samples of the "
                             f"{fw.loop_rate:g} Hz firmware loop ({LINK_SAMPLES / fw.loop_rate:g} s) can be "
                             "simulated (s)")
    return n


def check_log_size(duration: float, tick: float, n_log: int) -> None:
    """Refuse, before anything runs, a duration whose time series would not fit LOG_BUDGET_GIB.

    Parameters
    ----------
    duration : float
        Simulated time (s).
    tick : float
        The tick (s).
    n_log : int
        The log's rows (``log_layout(params).n``).
    """
    per_s = (n_log + 2) * 8 / tick
    need = duration * per_s / 2 ** 30
    if need > LOG_BUDGET_GIB:
        raise MissionError(f"mission duration = {duration:g}: its time series would take {need:.3g} GiB ({n_log} "
                           "values "
                           f"every {tick * 1e3:g} ms tick), beyond the {LOG_BUDGET_GIB:g} GiB allowed; at most "
                           f"{math.floor(LOG_BUDGET_GIB * 2 ** 30 / per_s):,} s fit (s)")


