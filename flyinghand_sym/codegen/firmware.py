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

import math

import numpy as np

from ..control.impedance import loop_gains
from ..frames import hover_gravity_m
from ..link.messages import BAUD, MAX_FRAME
from ..numeric.grasp import closing_setpoint, default_grasp, weight_feedforward
from ..numeric.workspace import box_reachable
from ..params import ParameterError, Params
from .c_export import stamp
from .link_c import float_key as _float_key
from .sketch_parts import adc_sweep, c_float, c_floats, joint_io, out_pins, tendon_io

SKETCH = "FlyingHandFirmware"
WATCHDOG_MS = 60


TIMER_PRESCALERS = ((1, "_BV(CS50)"), (8, "_BV(CS51)"), (64, "_BV(CS51) | _BV(CS50)"), (256, "_BV(CS52)"),
                    (1024, "_BV(CS52) | _BV(CS50)"))


def tick_timer(cpu_frequency: float, loop_rate: float) -> dict:
    """Timer 5's set-up for the tick interrupt: the smallest prescaler whose compare value fits 16 bits.

    Parameters
    ----------
    cpu_frequency : float
        The AVR clock (Hz).
    loop_rate : float
        The tick rate (Hz).

    Returns
    -------
    dict
        ``prescaler``, its clock-select bits ``cs`` (C), ``ocr`` (the CTC compare value) and ``rate_error``,
        the achieved rate's relative error (0 when the period is a whole number of timer counts).
    """
    cycles = cpu_frequency / loop_rate
    for div, cs in TIMER_PRESCALERS:
        counts = round(cycles / div)
        if counts <= 65536:
            return {"prescaler": div, "cs": cs, "ocr": int(counts) - 1,
                    "rate_error": abs(counts * div - cycles) / cycles}
    raise ParameterError(f"firmware.loop_rate = {loop_rate:g}: its period is beyond Timer 5's 16 bits at a 1024 "
                         "prescaler (Hz)")


def firmware_constants(params: Params) -> dict:
    """The numbers the firmware is built with, in SI units (the sketch's constants, also what tests drive it
    with).

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    dict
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
    if not box_reachable(d, box, 15):
        raise ParameterError(f"manipulator.setpoint_box = {list(d.setpoint_box)}: the box about manipulator.home = "
                             f"{list(d.home)} leaves the delta's workspace (the IK fails within the stops, or near a "
                             "singularity, on a 15^3 grid over it) (m)")
    period_s = 1.0 / fw.loop_rate
    telemetry_bytes = MAX_FRAME  # the largest frame: telemetry
    return {
        "box_lo": tuple(np.asarray(d.home) - box), "box_hi": tuple(np.asarray(d.home) + box),
        # the telemetry's bytes a tick: 1.5x its mean share, at least one, at most the port's 64-byte buffer
        "tx_per_tick": int(min(64, max(1, math.ceil(1.5 * telemetry_bytes * fw.telemetry_rate * period_s)))),
        "period_us": int(round(1e6 / fw.loop_rate)),
        "core_ticks": fw.core_ticks(),
        "timer": tick_timer(fw.cpu_frequency, fw.loop_rate),
        "link_timeout_us": int(round(fw.link_timeout * 1e6)),
        "link_hold_us": int(round(fw.link_hold * 1e6)),
        "home_ramp_us": int(round(fw.home_ramp * 1e6)),
        "telemetry_ticks": max(1, int(round(fw.loop_rate / fw.telemetry_rate))),
        "lost_dwell_us": int(round(params.states.lost_dwell * 1e6)),
        "K": gm.stiffness, "D": gm.damping, "K_h": gh.stiffness, "D_h": gh.damping,
        "K_range": (lo * gm.stiffness, hi * gm.stiffness), "D_range": (lo * gm.damping, hi * gm.damping),
        "K_h_range": (lo * gh.stiffness, hi * gh.stiffness), "D_h_range": (lo * gh.damping, hi * gh.damping),
        "s_grasp": closing_setpoint(params, grasp["closing"]["q"]),
        "T_close": params.gripper.closing_tension,
        "T_hold": float(weight_feedforward(params, grasp)["T_ff_N"]),
        "home": tuple(params.manipulator.home),
        "g_hover": tuple(float(x) for x in hover_gravity_m(params.mount.rpy_m_b, params.environment.gravity)),
    }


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
    wdt = next((wd[ms] for ms in sorted(wd) if ms >= max(WATCHDOG_MS, 4e-3 * c["period_us"])), "WDTO_2S")
    kr, dr, khr, dhr = c["K_range"], c["D_range"], c["K_h_range"], c["D_h_range"]

    def keys(lo, hi):
        return f"{{{_float_key(lo)}L, {_float_key(hi)}L}}"

    box_keys = ", ".join(keys(lo, hi) for lo, hi in zip(c["box_lo"], c["box_hi"]))
    head = stamp("the catalogue (flight firmware) with the parameters of " + params.source, "//")
    return head + f"""//
// FlyingHandFirmware: the flying hand's manipulator and gripper at {fw.loop_rate:g} Hz, flown from the
// ground station over the serial link (docs/LINK.md of flyinghand_sym; `flyinghand link`).
//
// Every tick (Timer 5's interrupt): the link's frames applied whole, the joints and the tendon read, the
// hybrid state (free flight 0, dock 1, aerial grasp 2) from the ground station's command and the board's
// own guard (the tendon's load), the fail-safes, both impedance laws (paper (8)-(12)), the motors written,
// and the telemetry sent a few bytes at a time. The manipulator's law is multi-rate: its kinematic core
// (fh_manipulator_kinematics: the FK, the Jacobian and the feed-forward at a sample theta_k) runs in
// loop(), in the time the ticks leave, on the sample a tick hands it every {c["core_ticks"]} ticks
// ({fw.loop_rate / c["core_ticks"]:g} Hz); the tick runs the impedance law on the last finished core
// (fh_manipulator_impedance), which it takes {c["core_ticks"]} ticks after handing over its sample.
//
// Fail-safes: no torque while disarmed or before the first valid setpoint after arming; no valid setpoint
// for {fw.link_timeout:g} s: hold the last pose {fw.link_hold:g} s, then ramp home over {fw.home_ramp:g} s; the gripper
// keeps its setpoint (in the aerial grasp no setpoint opens it); a library status other than 0 zeroes
// that law's outputs; the hardware watchdog resets the board if a tick hangs. The telemetry's `failsafe`
// says which applies (0 none, 1 disarmed, 2 no setpoint yet, 3 link lost: holding, 4 link lost: going
// home, 5 a library status, 6 the grasp lost).
//
// Adapt to your hardware: readJoints, readTendon, writeMotors, writeGripper and the pins below (the
// defaults: potentiometers on A0..A2 over [theta_min, theta_max] and on A3 over one spool turn; PWM on 2,
// 3, 5 and 6 with direction on 22, 24, 26 and 28). UART0 (Serial's port: USB or a WiFi module's serial
// bridge) at {BAUD} baud carries the link, driven by this sketch itself: do not use Serial. Timer 1
// counts the CPU clock for the worst tick: do not use analogWrite on pins 11 and 12. Timer 5 paces the
// ticks: do not use analogWrite on pins 44 to 46.

#include <Arduino.h>
#include <avr/interrupt.h>
#include <avr/wdt.h>
#include <string.h>
#include <FlyingHand.h>
#include <fh_link.h>

// ---- the parameters this firmware was generated with
static const uint8_t CORE_TICKS = {c["core_ticks"]};  // ticks between two cores: ceil(loop_rate / kinematics_rate)
static const unsigned long LINK_TIMEOUT_US = {c["link_timeout_us"]}UL;
static const unsigned long LINK_HOLD_US = {c["link_hold_us"]}UL;
static const unsigned long HOME_RAMP_US = {c["home_ramp_us"]}UL;
static const unsigned long LOST_DWELL_US = {c["lost_dwell_us"]}UL;
static const uint16_t TELEMETRY_TICKS = {c["telemetry_ticks"]};
static const float HOME[3] = {c_floats(c["home"])};  // m, manipulator.home in F_m
static const float BOX_LO[3] = {c_floats(c["box_lo"])};  // m, the setpoint box's low corner in F_m
static const float BOX_HI[3] = {c_floats(c["box_hi"])};  // m, its high corner
static const uint8_t TX_PER_TICK = {c["tx_per_tick"]};  // telemetry bytes handed to the port a tick at most
static const float G_HOVER[3] = {c_floats(c["g_hover"])};  // m/s^2, gravity in F_m at level hover
static const float M_GRIPPER = {c_float(pl.gripper_mass)};  // kg
static const float M_OBJECT = {c_float(pl.object_mass)};  // kg
static const float S_GRASP = {c_float(c["s_grasp"])};  // m, the tendon at the default grasp
static const float T_CLOSE = {c_float(c["T_close"])};  // N, gripper.closing_tension
static const float T_HOLD = {c_float(c["T_hold"])};  // N, the tension that holds the object's weight (12)
static const float GRASP_LOST_LOAD = {c_float(params.states.grasp_lost_load)};  // N
static const float K_DESIGN = {c_float(c["K"])}, D_DESIGN = {c_float(c["D"])};  // N/m, N*s/m
static const float K_H_DESIGN = {c_float(c["K_h"])}, D_H_DESIGN = {c_float(c["D_h"])};  // N/m, N*s/m
static const float K_LO = {c_float(kr[0])}, K_HI = {c_float(kr[1])};  // N/m, accepted
static const float D_LO = {c_float(dr[0])}, D_HI = {c_float(dr[1])};  // N*s/m, accepted
static const float K_H_LO = {c_float(khr[0])}, K_H_HI = {c_float(khr[1])};  // N/m, accepted
static const float D_H_LO = {c_float(dhr[0])}, D_H_HI = {c_float(dhr[1])};  // N*s/m, accepted
// the same bounds as the keys fh_link_out compares (the floats' bits in sign-magnitude order: a few cycles
// where a float compare costs some 70)
static const int32_t BOX_KEY[3][2] = {{{box_keys}}};
static const int32_t K_KEY[2] = {keys(*kr)}, D_KEY[2] = {keys(*dr)};
static const int32_t K_H_KEY[2] = {keys(*khr)}, D_H_KEY[2] = {keys(*dhr)};
// the rates' first-order filter x += a ((y - y_prev) / T - x), as x = (1 - a) x + (a / T) (y - y_prev)
static const float RATE_KEEP = {c_float(1.0 - params.firmware.rate_filter)};  // 1 - a
static const float RATE_GAIN = {c_float(params.firmware.rate_filter * params.firmware.loop_rate)};  // a / T (1/s)

static const uint8_t FREE_FLIGHT = 0, DOCK = 1, AERIAL_GRASP = 2;  // the hybrid states

// ---- the hardware: adapt these four to yours
{adc_sweep()}
{out_pins()}
{joint_io(params, sweep=True)}
{tendon_io(params, sweep=True)}
// ---- the serial port, UART0 (Serial's: USB, or a WiFi module's serial bridge on pins 0 and 1) at
// FH_LINK_BAUD, driven here by its own two interrupts into two rings (Serial is not used: its calls and
// interrupt cost some 170 cycles a byte, these about 50)
static const uint8_t RX_RING = 128, TX_RING = 64;  // bytes, powers of two
static volatile uint8_t rx_ring[RX_RING], rx_head, rx_tail;
static volatile uint8_t tx_ring[TX_RING], tx_head, tx_tail;

ISR(USART0_RX_vect) {{
  uint8_t c = UDR0;
  uint8_t h = (uint8_t)((rx_head + 1) & (RX_RING - 1));
  if (h != rx_tail) {{  // a full ring drops the byte: its frame then fails its checks, counted
    rx_ring[rx_head] = c;
    rx_head = h;
  }}
}}

ISR(USART0_UDRE_vect) {{
  uint8_t t = tx_tail;
  if (t == tx_head) {{
    UCSR0B &= (uint8_t)~_BV(UDRIE0);  // nothing left: this interrupt off until the next byte
    return;
  }}
  UDR0 = tx_ring[t];
  tx_tail = (uint8_t)((t + 1) & (TX_RING - 1));
}}

static void uartBegin(void) {{
  UCSR0A = _BV(U2X0);  // as the Arduino core sets FH_LINK_BAUD: double speed, the same divisor
  UBRR0 = (uint16_t)((F_CPU / 4 / FH_LINK_BAUD - 1) / 2);
  UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);  // 8 data bits, no parity, 1 stop bit
  UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}}

// room in the send ring (bytes)
static uint8_t uartFree(void) {{
  return (uint8_t)((tx_tail - tx_head - 1) & (TX_RING - 1));
}}

static void uartPut(uint8_t b) {{
  uint8_t h = tx_head;
  tx_ring[h] = b;
  tx_head = (uint8_t)((h + 1) & (TX_RING - 1));
  UCSR0B |= _BV(UDRIE0);
}}

// ---- the board's state
static fh_link_rx rx;
static uint8_t armed, have_setpoint, commanded = FREE_FLIGHT, state = FREE_FLIGHT, grasp_lost, failsafe;
static float p_ref[3], s_ref, K[3], D[3], K_h, D_h;
static float g_m[3], a_m[3], omega_m[3], domega_m[3];
static unsigned long last_setpoint_us, low_since_us;
static uint8_t low_load;
static float theta[3], theta_prev[3], dtheta[3], s_meas, s_prev, ds;
static float tau[3], tau_m, p_e[3];
static uint8_t status_out, saturation;
static unsigned long overruns;  // ticks that ran over their period, and kinematic cores not done in time

// the manipulator law's kinematic core, shared by the tick and loop(): the tick hands a sample over in
// core_in and sets CORE_REQUESTED; loop() computes core_out from it and sets CORE_DONE; only then does
// the tick read core_out and write core_in again (each side touches them only in its own state)
struct fh_core {{
  fh_real theta_k[3], p_k[3], J_k[9], ff[3];
  int status;
}};
static const uint8_t CORE_DONE = 0, CORE_REQUESTED = 1;
static struct {{
  fh_real theta[3], dtheta[3], g_m[3], a_m[3], omega_m[3], domega_m[3], m_payload;
}} core_in;
static fh_core core_out, core;  // loop()'s result; the tick's copy, the one its law runs on
static volatile uint8_t core_state = CORE_DONE;
static uint8_t core_count;

static void runCore(void) {{
  core_out.status = fh_manipulator_kinematics(core_in.theta, core_in.dtheta, core_in.g_m, core_in.a_m, core_in.omega_m,
                                              core_in.domega_m, core_in.m_payload, core_out.p_k, core_out.J_k,
                                              core_out.ff);
  memcpy(core_out.theta_k, core_in.theta, sizeof core_out.theta_k);
}}
static uint32_t worst_cycles;
static uint16_t tx_seq, telemetry_count;
// the telemetry: the tick takes its values (tel_msg, tel_t) and sets TEL_REQUESTED; loop() frames it and runs its
// CRC (tx) and sets TEL_READY; the ticks hand its bytes to the port, then TEL_IDLE
static const uint8_t TEL_IDLE = 0, TEL_REQUESTED = 1, TEL_READY = 2;
static fh_link_msg tel_msg;
static unsigned long tel_t;
static volatile uint8_t tel_state = TEL_IDLE;
static fh_link_tx tx;

static void count_reject(uint8_t reason) {{
  if (rx.rejected[reason - 1] < 0xFFFF) rx.rejected[reason - 1]++;
}}

static bool within(float x, const int32_t key[2]) {{
  return !fh_link_out(x, key[0], key[1]);
}}

static bool gains_ok(const fh_link_gains &g) {{
  for (uint8_t k = 0; k < 3; ++k) {{
    if (!within(g.K[k], K_KEY) || !within(g.D[k], D_KEY)) return false;
  }}
  return within(g.K_h, K_H_KEY) && within(g.D_h, D_H_KEY);
}}

// one accepted frame, applied whole or not at all
static void apply(unsigned long now) {{
  const fh_link_msg &m = rx.msg;
  switch (rx.hdr.id) {{
  case FH_LINK_ID_SETPOINT: {{
    for (uint8_t k = 0; k < 3; ++k) {{
      if (!within(m.setpoint.p_ref[k], BOX_KEY[k])) {{  // outside manipulator.setpoint_box
        count_reject(FH_LINK_REJECT_RANGE);
        return;
      }}
    }}
    memcpy(p_ref, m.setpoint.p_ref, sizeof p_ref);
    commanded = m.setpoint.state;
    if (commanded != AERIAL_GRASP) grasp_lost = 0;  // the ground station has seen it
    // in the aerial grasp no setpoint opens the gripper: a release is a state change first
    if (!(state == AERIAL_GRASP && commanded == AERIAL_GRASP && m.setpoint.s_ref < s_ref)) s_ref = m.setpoint.s_ref;
    last_setpoint_us = now;
    have_setpoint = 1;
    break;
  }}
  case FH_LINK_ID_BASE_MOTION:
    memcpy(g_m, m.base_motion.g_m, sizeof g_m);
    memcpy(a_m, m.base_motion.a_m, sizeof a_m);
    memcpy(omega_m, m.base_motion.omega_m, sizeof omega_m);
    memcpy(domega_m, m.base_motion.domega_m, sizeof domega_m);
    break;
  case FH_LINK_ID_GAINS:
    if (!gains_ok(m.gains)) {{  // outside the verified range
      count_reject(FH_LINK_REJECT_RANGE);
      return;
    }}
    memcpy(K, m.gains.K, sizeof K);
    memcpy(D, m.gains.D, sizeof D);
    K_h = m.gains.K_h;
    D_h = m.gains.D_h;
    break;
  case FH_LINK_ID_ARM:
    if (m.arm.armed && !armed) have_setpoint = 0;  // no torque before a setpoint after arming
    armed = m.arm.armed;
    break;
  default:  // a message the board sends, not takes
    count_reject(FH_LINK_REJECT_ID);
    break;
  }}
}}

static float min_jerk(float x) {{
  if (x >= 1.0f) return 1.0f;
  return x * x * x * (10.0f + x * (-15.0f + 6.0f * x));
}}

// the telemetry's values at this tick (framed by loop())
static void take_telemetry(unsigned long now) {{
  fh_link_msg &m = tel_msg;
  memcpy(m.telemetry.theta, theta, sizeof theta);
  memcpy(m.telemetry.dtheta, dtheta, sizeof dtheta);
  memcpy(m.telemetry.p_e, p_e, sizeof p_e);
  memcpy(m.telemetry.tau, tau, sizeof tau);
  m.telemetry.s = s_meas;
  m.telemetry.tau_m = tau_m;
  m.telemetry.status = status_out;
  m.telemetry.saturation = saturation;
  m.telemetry.state = state;
  m.telemetry.armed = armed;
  m.telemetry.failsafe = failsafe;
  m.telemetry.worst_tick = worst_cycles;
  m.telemetry.overruns = (uint16_t)(overruns < 0xFFFFUL ? overruns : 0xFFFFUL);
  memcpy(m.telemetry.rejected, rx.rejected, sizeof m.telemetry.rejected);
  tel_t = now;
  worst_cycles = 0;
}}

void setup() {{
  MCUSR = 0;
  wdt_disable();
  uartBegin();
  motorsBegin();
  gripperBegin();
  TCCR1A = 0;  // Timer 1 counts the CPU clock (the worst tick in cycles)
  TCCR1B = _BV(CS10);
  fh_link_rx_init(&rx);
  for (uint8_t k = 0; k < 3; ++k) {{
    K[k] = K_DESIGN;
    D[k] = D_DESIGN;
    p_ref[k] = HOME[k];
    g_m[k] = G_HOVER[k];
  }}
  K_h = K_H_DESIGN;
  D_h = D_H_DESIGN;
  adcStart();
  delay(2);  // the first sweep
  readJoints(theta_prev);
  s_prev = readTendon();
  // the first kinematic core, at rest at the first reading, level hover, the gripper carried
  memcpy(core_in.theta, theta_prev, sizeof core_in.theta);
  memcpy(core_in.g_m, g_m, sizeof core_in.g_m);
  core_in.m_payload = M_GRIPPER;
  runCore();
  core_state = CORE_DONE;
  wdt_enable({wdt});
  TCCR5A = 0;  // Timer 5: CTC at the loop rate ({c["timer"]["prescaler"]}x prescaler), its compare interrupt the tick
  TCCR5B = _BV(WGM52) | {c["timer"]["cs"]};
  OCR5A = {c["timer"]["ocr"]};
  TCNT5 = 0;
  TIFR5 = _BV(OCF5A);
  TIMSK5 = _BV(OCIE5A);
}}

// the background: a telemetry frame and the kinematic core whenever a tick has handed one over
void loop() {{
  if (tel_state == TEL_REQUESTED) {{
    fh_link_tx_load(&tx, FH_LINK_ID_TELEMETRY, ++tx_seq, tel_t, &tel_msg);  // COBS as it goes out
    while (tx.state == 4) fh_link_tx_crc(&tx, 255);  // its CRC, all at once
    tel_state = TEL_READY;
  }}
  if (core_state == CORE_REQUESTED) {{
    runCore();
    core_state = CORE_DONE;
  }}
}}

// the tick
ISR(TIMER5_COMPA_vect) {{
  TIMSK5 &= (uint8_t)~_BV(OCIE5A);  // no tick within a tick
  sei();  // the serial port's, the ADC's and Timer 0's interrupts run during the tick
  GPIOR0 = 1;
  uint16_t c0 = TCNT1;
  unsigned long t0 = micros();
  wdt_reset();

  // 1. the link
  for (uint8_t t = rx_tail; t != rx_head; t = rx_tail) {{
    uint8_t b = rx_ring[t];
    rx_tail = (uint8_t)((t + 1) & (RX_RING - 1));
    if (fh_link_push(&rx, b) == 1) apply(t0);
  }}

  // 2. sensing: the sweep started a tick ago, then the next one
  readJoints(theta);
  for (uint8_t k = 0; k < 3; ++k) {{
    dtheta[k] = RATE_KEEP * dtheta[k] + RATE_GAIN * (theta[k] - theta_prev[k]);
    theta_prev[k] = theta[k];
  }}
  s_meas = readTendon();
  adcStart();
  ds = RATE_KEEP * ds + RATE_GAIN * (s_meas - s_prev);
  s_prev = s_meas;

  // 3. the hybrid state: the command, unless the board's guard has seen the grasp lost
  state = grasp_lost ? FREE_FLIGHT : commanded;
  float ramp = S_GRASP > 0.0f ? s_ref * (1.0f / S_GRASP) : 1.0f;
  ramp = ramp < 0.0f ? 0.0f : (ramp > 1.0f ? 1.0f : ramp);
  // the closing tension as the ground station closes the gripper (kept when the grasp is lost), the
  // object's hold tension only while it is held
  float T_ff = (commanded != FREE_FLIGHT ? ramp * T_CLOSE : 0.0f) + (state == AERIAL_GRASP ? T_HOLD : 0.0f);
  float m_payload = M_GRIPPER + (state == AERIAL_GRASP ? M_OBJECT : 0.0f);

  // 4. the fail-safes
  float p_cmd[3];
  memcpy(p_cmd, p_ref, sizeof p_cmd);
  unsigned long silent = t0 - last_setpoint_us;
  failsafe = !armed ? FH_LINK_FAILSAFE_DISARMED
                    : (!have_setpoint ? FH_LINK_FAILSAFE_NO_SETPOINT : FH_LINK_FAILSAFE_NONE);
  if (failsafe == FH_LINK_FAILSAFE_NONE && silent > LINK_TIMEOUT_US) {{
    // hold the last pose, then ramp home; the base motion's accelerations and rates are stale: zeroed
    unsigned long lost = silent - LINK_TIMEOUT_US;
    float w = lost > LINK_HOLD_US ? min_jerk((float)(lost - LINK_HOLD_US) * (1.0f / (float)HOME_RAMP_US)) : 0.0f;
    for (uint8_t k = 0; k < 3; ++k) {{
      p_cmd[k] = p_ref[k] + w * (HOME[k] - p_ref[k]);
      a_m[k] = omega_m[k] = domega_m[k] = 0.0f;
    }}
    failsafe = lost > LINK_HOLD_US ? FH_LINK_FAILSAFE_LINK_HOME : FH_LINK_FAILSAFE_LINK_HOLD;
  }}

  // 5. the kinematic core: every CORE_TICKS ticks the finished one taken and this tick's sample handed over
  if (core_count == 0) {{
    if (core_state == CORE_DONE) {{
      memcpy(&core, &core_out, sizeof core);
      memcpy(core_in.theta, theta, sizeof core_in.theta);
      memcpy(core_in.dtheta, dtheta, sizeof core_in.dtheta);
      memcpy(core_in.g_m, g_m, sizeof core_in.g_m);
      memcpy(core_in.a_m, a_m, sizeof core_in.a_m);
      memcpy(core_in.omega_m, omega_m, sizeof core_in.omega_m);
      memcpy(core_in.domega_m, domega_m, sizeof core_in.domega_m);
      core_in.m_payload = m_payload;
      core_state = CORE_REQUESTED;
    }} else {{
      ++overruns;  // the core not done in its CORE_TICKS ticks: the last one stays in use
    }}
  }}
  if (++core_count >= CORE_TICKS) core_count = 0;

  // 6. both laws
  fh_real sat_g, dp[3];
  int st_i = fh_manipulator_impedance(theta, dtheta, p_cmd, K, D, core.theta_k, core.p_k, core.J_k, core.ff, tau, p_e,
                                      dp);
  int st_m = core.status != 0 ? core.status : st_i;
  int st_g = fh_gripper_control(s_meas, ds, s_ref, K_h, D_h, T_ff, &tau_m, &sat_g);
  status_out = (uint8_t)(st_m != 0 ? st_m : st_g);
  if (status_out != 0 && failsafe == FH_LINK_FAILSAFE_NONE) failsafe = FH_LINK_FAILSAFE_STATUS;
  // the board's guard: the tendon's load (the motor's force on it) below its feed-forward
  bool low = state == AERIAL_GRASP && st_g == 0 && tau_m < R_M * (T_ff - GRASP_LOST_LOAD);  // tau_m / r_m < ...
  if (low && !low_load) low_since_us = t0;
  low_load = low;
  if (low && t0 - low_since_us >= LOST_DWELL_US) {{
    grasp_lost = 1;
    state = FREE_FLIGHT;  // from the next tick on without the object's payload and hold tension
  }}
  if (grasp_lost && failsafe == FH_LINK_FAILSAFE_NONE) failsafe = FH_LINK_FAILSAFE_GRASP_LOST;
  bool out_on = armed && have_setpoint;
  saturation = 0;
  for (uint8_t k = 0; k < 3; ++k) {{
    if (!out_on || st_m != 0) tau[k] = 0.0f;
    if (fabs(tau[k]) >= TAU_MAX) saturation |= (uint8_t)(1u << k);
  }}
  if (!out_on || st_g != 0) tau_m = 0.0f;
  if (fabs(tau_m) >= TAU_M_MAX) saturation |= 8u;
  writeMotors(tau);
  writeGripper(tau_m);

  // 7. telemetry, as the port's ring takes it
  if (++telemetry_count >= TELEMETRY_TICKS && tel_state == TEL_IDLE) {{
    telemetry_count = 0;
    take_telemetry(t0);
    tel_state = TEL_REQUESTED;
  }}
  if (tel_state == TEL_READY) {{
    for (uint8_t k = 0; k < TX_PER_TICK && tx.state != 0 && uartFree() > 0; ++k) {{
      uartPut((uint8_t)fh_link_tx_next(&tx));
    }}
    if (tx.state == 0) tel_state = TEL_IDLE;
  }}

  unsigned long us = micros() - t0;
  uint32_t cycles = us >= 4000UL ? (uint32_t)us * (uint32_t)(F_CPU / 1000000UL) : (uint16_t)(TCNT1 - c0);
  if (cycles > worst_cycles) worst_cycles = cycles;
  GPIOR1 = (uint8_t)(failsafe | (state << 4));
  GPIOR0 = 2;
  cli();
  if (TIFR5 & _BV(OCF5A)) {{  // this tick ran past the next one's start: that one is dropped, never a burst
    TIFR5 = _BV(OCF5A);
    ++overruns;
  }}
  TIMSK5 |= _BV(OCIE5A);
}}
"""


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

