"""The flight firmware: ``examples/FlyingHandFirmware`` of the Arduino library, generated from the parameters.

One sketch runs, every ``firmware.loop_rate`` period, in this order:

1. the link: every byte the serial port holds into the generated receiver (``fh_link.c``), each accepted
   frame applied whole (setpoint, base motion, gains, arm); a frame the board cannot take (a setpoint
   outside ``manipulator.setpoint_box``, which the IK reaches everywhere within the stops, gains outside
   ``[gain_min_factor, gain_max_factor]`` times the designed ones, a board-to-ground message) is counted as
   rejected for its range or id and changes nothing;
2. sensing: the joint angles and the tendon (``readJoints``, ``readTendon``) from the ADC's sweep started a
   tick before (in the background: no tick waits for a conversion), rates by a first-order filter;
3. the hybrid state (paper Sec. II-F): the ground station's commanded state, except the board's own guard,
   the tendon's load (the gripper motor's force on the tendon, tau_m / r_m) below its feed-forward by
   ``states.grasp_lost_load`` for ``states.lost_dwell`` in the aerial grasp: the grasp is lost, the object's
   payload and hold tension are dropped until the ground station commands another state;
4. the fail-safes (``link.messages.Failsafe``): no torque while disarmed or before the first valid setpoint
   after arming; no valid setpoint for ``firmware.link_timeout``: the last pose is held for
   ``firmware.link_hold``, then the effector's setpoint ramps to ``manipulator.home`` over
   ``firmware.home_ramp`` (minimum jerk); from the timeout on, the base motion's
   accelerations and rates are zeroed (gravity kept); the gripper keeps its setpoint, and in the aerial grasp a
   setpoint never opens it; a library status other than 0 zeroes that law's outputs;
5. the manipulator law's kinematic core (``fh_manipulator_kinematics``: the FK p_k, the Jacobian J_k and the
   feed-forward at a sample theta_k, paper (2), (7), (8)), multi-rate: every ceil(loop_rate / kinematics_rate) ticks
   the tick takes the core ``loop()`` has finished and hands it this tick's sample (the readings, the rates,
   the base motion and the payload); ``loop()`` computes it in the time the ticks leave (a core not done
   in its ticks is counted with the overruns, and the last one stays in use);
6. both impedance laws (``fh_manipulator_impedance`` on the last core: p = p_k + J_k (theta - theta_k),
   p' = J_k theta', tau = J_k^T f, paper (8)-(10); ``fh_gripper_control``, (11)-(12)) with the payload and the
   tendon's feed-forward of the state, the motors written (``writeMotors``, ``writeGripper``);
7. telemetry every round(loop_rate / telemetry_rate) ticks: the tick takes its values, ``loop()`` frames it and
   runs its CRC (no tick pays for them), and the ticks hand it to the serial port a few bytes a tick
   (1.5x its mean share: a tick never waits for the port, and no tick pays for a whole frame).

The tick is Timer 5's compare interrupt, with interrupts enabled inside it (the serial port's bytes are never
held up by a tick); a tick that runs past the next one's start drops that one (counted as an overrun, never a
burst). The hardware watchdog (60 ms) is reset once a tick. GPIOR0 is written 1 at a tick's start and 2 at its end,
GPIOR1 holds the fail-safe code (low nibble) and the hybrid state (high nibble) at a tick's end (one
instruction each; general-purpose I/O registers nothing else uses): simavr's harness measures every tick in
cycles and reads the board's state from them. The worst tick in the telemetry comes from Timer 1 counting
the CPU clock.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..control.impedance import loop_gains
from ..frames import hover_gravity_m
from ..link.messages import BAUD, BY_NAME, MAX_FRAME
from ..numeric.grasp import closing_setpoint, default_grasp, weight_feedforward
from ..numeric.workspace import setpoint_box_refusal
from ..params import ParameterError, Params
from .c_export import stamp
from .render import float_keys
from .render import render as _render
from .sketch_parts import adc_sweep, joint_io, out_pins, tendon_io

SKETCH = "FlyingHandFirmware"
WATCHDOG_MS = 60


TIMER_PRESCALERS = ((1, "_BV(CS50)"), (8, "_BV(CS51)"), (64, "_BV(CS51) | _BV(CS50)"), (256, "_BV(CS52)"),
                    (1024, "_BV(CS52) | _BV(CS50)"))


@dataclass(frozen=True)
class TickTimer:
    """Timer 5's set-up for the tick interrupt."""

    prescaler: int  # the timer's clock divider
    cs: str  # its clock-select bits (C)
    ocr: int  # the CTC compare value
    rate_error: float  # the achieved rate's relative error (0: the period is a whole number of counts)


def tick_timer(cpu_frequency: float, loop_rate: float) -> TickTimer:
    """Timer 5's set-up for the tick interrupt: the smallest prescaler whose compare value fits 16 bits.

    Parameters
    ----------
    cpu_frequency : float
        The AVR clock (Hz).
    loop_rate : float
        The tick rate (Hz).

    Returns
    -------
    TickTimer
        ``prescaler``, its clock-select bits ``cs`` (C), ``ocr`` (the CTC compare value) and ``rate_error``,
        the achieved rate's relative error (0 when the period is a whole number of timer counts).
    """
    cycles = cpu_frequency / loop_rate
    for div, cs in TIMER_PRESCALERS:
        counts = round(cycles / div)
        if counts <= 65536:
            return TickTimer(div, cs, int(counts) - 1, abs(counts * div - cycles) / cycles)
    raise ParameterError(f"firmware.loop_rate = {loop_rate:g}: its period is beyond Timer 5's 16 bits at a 1024 "
                         "prescaler (Hz)")


@dataclass(frozen=True)
class FirmwareConstants:
    """The numbers the firmware is built with, in SI units (the sketch's constants, also what tests drive
    it with); ``firmware_constants`` computes them from the parameters."""

    box_lo: tuple  # m, the setpoint box's low corner in F_m
    box_hi: tuple  # m, its high corner
    tx_per_tick: int  # telemetry bytes handed to the serial port a tick at most
    period_us: int  # us, the tick
    core_ticks: int  # ticks between two kinematic cores
    timer: TickTimer  # Timer 5's set-up
    link_timeout_us: int  # us
    link_hold_us: int  # us
    home_ramp_us: int  # us
    telemetry_ticks: int  # ticks between two telemetry frames
    lost_dwell_us: int  # us
    K: float  # N/m, the manipulator's designed stiffness
    D: float  # N*s/m, its damping
    K_h: float  # N/m, the gripper's
    D_h: float  # N*s/m
    K_range: tuple  # N/m, the stiffness the board accepts over the link
    D_range: tuple  # N*s/m
    K_h_range: tuple  # N/m
    D_h_range: tuple  # N*s/m
    s_grasp: float  # m, the tendon at the default grasp
    T_close: float  # N, gripper.closing_tension
    T_hold: float  # N, the tension that holds the object's weight (12)
    home: tuple  # m, manipulator.home in F_m
    g_hover: tuple  # m/s^2, gravity in F_m at level hover

    def as_dict(self) -> dict:
        """Field -> value (the timer as its own dict)."""
        return dataclasses.asdict(self)


def firmware_constants(params: Params) -> FirmwareConstants:
    """The numbers the firmware is built with, in SI units (the sketch's constants, also what tests drive it
    with).

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    FirmwareConstants
        ``period_us``, ``link_timeout_us``, ``link_hold_us``, ``home_ramp_us``, ``lost_dwell_us`` (us),
        ``telemetry_ticks``, ``tx_per_tick``, the setpoint box's corners ``box_lo`` and ``box_hi`` (m), the
        designed gains ``K``, ``D``, ``K_h``, ``D_h`` and their accepted ranges (``*_range``), ``s_grasp`` (m),
        ``T_close`` and ``T_hold`` (N), ``home`` (m), ``g_hover`` (m/s^2).

    References
    ----------
    Paper (8)-(12).
    """
    fw = params.firmware
    gm, gh = loop_gains(params, "manipulator"), loop_gains(params, "gripper")
    grasp = default_grasp(params)
    lo, hi = fw.gain_min_factor, fw.gain_max_factor
    d = params.manipulator
    box = np.asarray(d.setpoint_box, float)
    refusal = setpoint_box_refusal(d)
    if refusal:
        raise ParameterError(refusal)
    s_grasp = closing_setpoint(params, grasp["closing"]["q"])
    f = next(f for f in BY_NAME["setpoint"].fields if f.name == "s_ref")
    if not f.lo <= s_grasp <= f.hi:
        gp = params.gripper
        stretch = gp.closing_tension / gp.tendon_stiffness
        exc = s_grasp - stretch
        fixes = []
        if 0 < exc < f.hi:
            fixes.append(f"gripper.tendon_stiffness of at least {gp.closing_tension / (f.hi - exc):.4g} N/m")
        if exc > 0 and stretch < f.hi:
            fixes.append(f"gripper.proximal_pulley and distal_pulley at most {(f.hi - stretch) / exc:.3g}x "
                         f"theirs ({gp.proximal_pulley:g}, {gp.distal_pulley:g} m), at these joint angles")
        q = np.abs(np.asarray(grasp["closing"]["q"], float))
        if q.max() > math.pi:      # a finger joint past a half turn: the closing went through the object
            fix = (f"; the closing's finger joints reach {q.max():.3g} rad, through the object: contact.stiffness "
                   f"= {params.contact.stiffness:g} is beyond what the closing resolves")
        else:
            fix = ("; within it: " + ", or ".join(fixes)) if fixes else ""
        raise ParameterError(
            f"the default grasp's closing setpoint is s = {s_grasp:.4g} m, beyond the link's setpoint.s_ref range "
            f"[{f.lo:g}, {f.hi:g}] m, so the ground station could not send it: the fingers' excursion at the grasp "
            f"is {exc:.4g} m and the tendon's stretch at gripper.closing_tension = {gp.closing_tension:g} N "
            f"(gripper.tendon_stiffness = {gp.tendon_stiffness:g} N/m) {stretch:.4g} m{fix} (m)")
    period_s = 1.0 / fw.loop_rate
    telemetry_bytes = MAX_FRAME  # the largest frame: telemetry
    return FirmwareConstants(
        box_lo=tuple(np.asarray(d.home) - box), box_hi=tuple(np.asarray(d.home) + box),
        # the telemetry's bytes a tick: 1.5x its mean share, at least one, at most the port's 64-byte buffer
        tx_per_tick=int(min(64, max(1, math.ceil(1.5 * telemetry_bytes * fw.telemetry_rate * period_s)))),
        period_us=int(round(1e6 / fw.loop_rate)),
        core_ticks=fw.core_ticks(),
        timer=tick_timer(fw.cpu_frequency, fw.loop_rate),
        link_timeout_us=int(round(fw.link_timeout * 1e6)),
        link_hold_us=int(round(fw.link_hold * 1e6)),
        home_ramp_us=int(round(fw.home_ramp * 1e6)),
        telemetry_ticks=max(1, int(round(fw.loop_rate / fw.telemetry_rate))),
        lost_dwell_us=int(round(params.states.lost_dwell * 1e6)),
        K=gm.stiffness, D=gm.damping, K_h=gh.stiffness, D_h=gh.damping,
        K_range=(lo * gm.stiffness, hi * gm.stiffness), D_range=(lo * gm.damping, hi * gm.damping),
        K_h_range=(lo * gh.stiffness, hi * gh.stiffness), D_h_range=(lo * gh.damping, hi * gh.damping),
        s_grasp=s_grasp,
        T_close=params.gripper.closing_tension,
        T_hold=float(weight_feedforward(params, grasp)["T_ff_N"]),
        home=tuple(params.manipulator.home),
        g_hover=tuple(float(x) for x in hover_gravity_m(params.mount.rpy_m_b, params.environment.gravity)),
    )


@dataclass(frozen=True)
class FirmwareSketchContext:
    """What ``templates/firmware/FlyingHandFirmware.ino.j2`` reads."""

    params: Params  # the parameter set
    fw: object  # params.firmware
    pl: object  # params.payload
    c: FirmwareConstants  # the firmware's constants
    baud: int  # the link's baud rate
    wdt: str  # the watchdog's timeout (avr/wdt.h's WDTO_*)
    kr: tuple  # N/m, the accepted stiffness
    dr: tuple  # N*s/m, the accepted damping
    khr: tuple  # N/m, the gripper's
    dhr: tuple  # N*s/m
    box_keys: str  # the setpoint box's bounds as the link's float keys (C initialiser)
    adc_sweep: str  # the hardware's C: the ADC sweep,
    out_pins: str  # the motor pins,
    joint_io: str  # the joints' reading and writing,
    tendon_io: str  # the tendon's
    cal: dict  # the calibration's EEPROM block (``link.calibration``): magic, address, size, the accepted ranges


def firmware_sketch(params: Params) -> str:
    """``examples/FlyingHandFirmware/FlyingHandFirmware.ino``: the flight firmware (see the module's text).

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    str
        The sketch (C++ for the Arduino core).

    References
    ----------
    Paper (8)-(12), Sec. II-F.
    """
    c = firmware_constants(params)
    pl, fw = params.payload, params.firmware
    wd = {15: "WDTO_15MS", 30: "WDTO_30MS", 60: "WDTO_60MS", 120: "WDTO_120MS", 250: "WDTO_250MS",
          500: "WDTO_500MS", 1000: "WDTO_1S", 2000: "WDTO_2S"}
    # the watchdog: the shortest that is at least 60 ms and 4 periods
    wdt = next((wd[ms] for ms in sorted(wd) if ms >= max(WATCHDOG_MS, 4e-3 * c.period_us)), "WDTO_2S")
    box_keys = "{" + ", ".join(float_keys((lo, hi)) for lo, hi in zip(c.box_lo, c.box_hi)) + "}"
    head = stamp("the catalogue (flight firmware) with the parameters of " + params.source, "//")
    return head + _render("firmware/FlyingHandFirmware.ino.j2", FirmwareSketchContext(
        params=params, fw=fw, pl=pl, c=c, baud=BAUD, wdt=wdt, kr=c.K_range, dr=c.D_range, khr=c.K_h_range,
        dhr=c.D_h_range, box_keys=box_keys, adc_sweep=adc_sweep(), out_pins=out_pins(),
        joint_io=joint_io(params, sweep=True), tendon_io=tendon_io(params, sweep=True), cal=_calibration_block()))


def _calibration_block() -> dict:
    """The calibration's EEPROM block as the sketch lays it out (``link.calibration``)."""
    from ..link import calibration as cal
    from ..link.messages import BY_NAME

    off, gain = BY_NAME["calibration"].fields
    return {"magic": f"0x{cal.MAGIC:04X}", "address": cal.EEPROM_ADDRESS, "size": cal.BLOCK.size,
            "offset_range": (off.lo, off.hi), "gain_range": (gain.lo, gain.hi)}


def firmware_files(params: Params) -> dict[str, str]:
    """The firmware's files in the Arduino library.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    dict of str to str
        Relative path (under the library) -> text.
    """
    return {f"examples/{SKETCH}/{SKETCH}.ino": firmware_sketch(params)}

