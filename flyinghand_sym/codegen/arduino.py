"""The Arduino library layout: library.properties, src/ (float C of the catalogue), examples/.

``generated/arduino/FlyingHand/`` is a real Arduino library: drop it into ``~/Arduino/libraries`` and
open ``examples/ManipulatorImpedance``. The example runs the manipulator impedance controller at the
firmware loop rate (``firmware.loop_rate``) with gains designed from ``[gains.manipulator]``.
"""

from __future__ import annotations

from ..control.impedance import loop_gains
from ..frames import hover_gravity_m
from ..link.messages import BAUD
from ..params import Params
from .c_export import library_files, stamp
from .firmware import firmware_files
from .link_c import link_files
from .sketch_parts import c_float, joint_io, tendon_io, wait_for_period

LIB = "FlyingHand"


def _report_header(params: Params) -> str:
    """End of loop(): the step time, and every 0.5 s the start of the status line."""
    every = max(1, int(round(params.firmware.loop_rate / 2)))
    return f"""  unsigned long dt = micros() - t0;
  if (dt > worst_us) worst_us = dt;
  if (++loops % {every}UL == 0) {{
    Serial.print(F("loops "));
    Serial.print(loops);
    Serial.print(F(" worst_us "));
    Serial.print(worst_us);
    Serial.print(F(" overruns "));
    Serial.print(overruns);
"""


def example_sketch(params: Params) -> str:
    """The ManipulatorImpedance example sketch: the manipulator's impedance controller at the firmware rate,
    gains designed from the parameters, joints read from the ADC, motors driven by PWM, a report on Serial.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    str
        The ``.ino`` text.

    References
    ----------
    Paper (8)-(10).
    """
    d = params.manipulator
    gains = loop_gains(params, "manipulator")
    period_us = int(round(1e6 / params.firmware.loop_rate))
    payload = params.payload.gripper_mass
    home = ", ".join(c_float(x) for x in d.home)
    g_m = ", ".join(c_float(x) for x in hover_gravity_m(params.mount.rpy_m_b, params.environment.gravity))
    design = (f"{gains.damping_ratio:g}: K = m w^2 = {gains.stiffness:.6g} N/m, "
              f"D = 2 z m w = {gains.damping:.6g} N*s/m (m = {d.mass:g} kg).")
    return stamp("the catalogue (example sketch) with the parameters of " + params.source, "//") + f"""//
// ManipulatorImpedance: the delta manipulator's impedance controller (paper (8)-(10)) at a fixed
// loop rate of {params.firmware.loop_rate:g} Hz ({period_us} us per step).
// Gains designed from natural_frequency = {gains.natural_frequency:g} rad/s, damping_ratio =
// {design}
//
// Hardware assumed by this example (adapt readJoints / writeMotors to yours):
//   joint k angle from a potentiometer on analog pin A0+k, 0..5 V spanning theta_min..theta_max;
//   motor k driven by PWM on pin PWM_PIN[k] (duty ~ |tau| / tau_max) and direction on DIR_PIN[k].
// Every 0.5 s it prints: loops run, worst step time (us), overruns (steps longer than a period), status,
// saturation, p_e_m (mm).

#include <Arduino.h>
#include <FlyingHand.h>

static const unsigned long PERIOD_US = {period_us}UL;
static const float K_GAIN[3] = {{{", ".join([c_float(gains.stiffness)] * 3)}}};  // N/m
static const float D_GAIN[3] = {{{", ".join([c_float(gains.damping)] * 3)}}};  // N*s/m
static const float P_REF[3] = {{{home}}};  // m, setpoint in F_m
static const float G_M[3] = {{{g_m}}};  // m/s^2, gravity in F_m at level hover
static const float ZERO3[3] = {{0.0f, 0.0f, 0.0f}};
static const float M_PAYLOAD = {c_float(payload)};  // kg, the gripper (no object)
static const float RATE_FILTER = {c_float(params.firmware.rate_filter)};  // first-order filter of the rate estimate
{joint_io(params)}
static float theta[3], theta_prev[3], dtheta[3];
static unsigned long next_us, loops, worst_us, overruns;
static int last_status;
static fh_real last_saturated;
static fh_real last_p[3];

void setup() {{
  Serial.begin({BAUD});
  for (uint8_t k = 0; k < 3; ++k) {{
    pinMode(PWM_PIN[k], OUTPUT);
    pinMode(DIR_PIN[k], OUTPUT);
  }}
  readJoints(theta_prev);
  next_us = micros() + PERIOD_US;
}}

void loop() {{
{wait_for_period()}  readJoints(theta);
  for (uint8_t k = 0; k < 3; ++k) {{
    float raw = (theta[k] - theta_prev[k]) * (1e6f / (float)PERIOD_US);
    dtheta[k] += RATE_FILTER * (raw - dtheta[k]);
    theta_prev[k] = theta[k];
  }}
  float tau[3], dp[3];
  last_status = fh_manipulator_control(theta, dtheta, P_REF, K_GAIN, D_GAIN, G_M, ZERO3, ZERO3, ZERO3,
                                       M_PAYLOAD, tau, last_p, dp, &last_saturated);
  writeMotors(tau);
{_report_header(params)}    Serial.print(F(" status "));
    Serial.print(last_status);
    Serial.print(F(" saturated "));
    Serial.print((int)last_saturated);
    Serial.print(F(" p_mm "));
    for (uint8_t k = 0; k < 3; ++k) {{
      Serial.print(1000.0f * last_p[k], 2);
      Serial.print(k < 2 ? ' ' : '\\n');
    }}
  }}
}}
"""


def gripper_sketch(params: Params) -> str:
    """The GripperImpedance example sketch: the gripper's tendon impedance controller at the firmware rate.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    str
        The ``.ino`` text.

    References
    ----------
    Paper (11), (12).
    """
    gp = params.gripper
    gains = loop_gains(params, "gripper")
    period_us = int(round(1e6 / params.firmware.loop_rate))
    return stamp("the catalogue (example sketch) with the parameters of " + params.source, "//") + f"""//
// GripperImpedance: the gripper's impedance controller on its tendon coordinate (paper (11), (12)) at
// {params.firmware.loop_rate:g} Hz. Gains from natural_frequency = {gains.natural_frequency:g} rad/s, damping_ratio =
// {gains.damping_ratio:g}: K_h = m_h w^2 = {gains.stiffness:.6g} N/m, D_h = 2 z m_h w = {gains.damping:.6g} N*s/m
// (m_h = {gp.actuator_mass:g} kg, the motor and spool reflected to the tendon).
//
// Hardware assumed (adapt readTendon / writeGripper): a potentiometer on A3 reads the spool angle over
// 0..5 V = 0..2 pi rad; PWM on pin 6, direction on pin 28. Send '+' / '-' over Serial to close / open
// by 5 mm. Every 0.5 s it prints: loops, worst step time (us), overruns, s and s* (mm), torque (mN*m).

#include <Arduino.h>
#include <FlyingHand.h>

static const unsigned long PERIOD_US = {period_us}UL;
static const float K_H = {c_float(gains.stiffness)};  // N/m
static const float D_H = {c_float(gains.damping)};  // N*s/m
static const float RATE_FILTER = {c_float(params.firmware.rate_filter)};
{tendon_io(params)}
static float s_prev, ds, s_ref;
static unsigned long next_us, loops, worst_us, overruns;

void setup() {{
  Serial.begin({BAUD});
  pinMode(GRIP_PWM_PIN, OUTPUT);
  pinMode(GRIP_DIR_PIN, OUTPUT);
  s_prev = s_ref = readTendon();
  next_us = micros() + PERIOD_US;
}}

void loop() {{
{wait_for_period()}  if (Serial.available() > 0) {{
    int c = Serial.read();
    if (c == '+') s_ref += 0.005f;
    if (c == '-') s_ref -= 0.005f;
  }}
  float s = readTendon();
  ds += RATE_FILTER * ((s - s_prev) * (1e6f / (float)PERIOD_US) - ds);
  s_prev = s;
  fh_real tau, sat;
  int st = fh_gripper_control(s, ds, s_ref, K_H, D_H, 0.0f, &tau, &sat);
  writeGripper(st == 0 ? tau : 0.0f);
{_report_header(params)}    Serial.print(F(" status "));
    Serial.print(st);
    Serial.print(F(" s_mm "));
    Serial.print(1000.0f * s, 2);
    Serial.print(F(" s_ref_mm "));
    Serial.print(1000.0f * s_ref, 2);
    Serial.print(F(" tau_mNm "));
    Serial.println(1000.0f * tau, 2);
  }}
}}
"""


def library_properties(params: Params) -> str:
    """The Arduino library's ``library.properties``.

    Parameters
    ----------
    params : Params
        The parameter set (its source is quoted).

    Returns
    -------
    str
        The file's text.
    """
    from .. import __maintainer__, __url__, __version__
    return stamp("the catalogue (library metadata)", "#") + "\n".join([
        f"name={LIB}",
        f"version={__version__}",
        f"author={__maintainer__}",
        f"maintainer={__maintainer__}",
        "sentence=Generated kinematics, impedance control and flight firmware of a flying hand's delta manipulator "
        "and gripper.",
        "paragraph=Float C generated from the flyinghand_sym SymPy models through CasADi: delta IK, FK, "
        "Jacobian, the manipulator and the gripper impedance controllers, the ground station's serial link "
        "(COBS, CRC-16/MCRF4XX) and the FlyingHandFirmware sketch with its fail-safes. No heap; every function "
        "returns a status.",
        "category=Device Control",
        f"url={__url__}",
        "architectures=avr",
        "includes=FlyingHand.h,fh_link.h",
    ]) + "\n"


def keywords_txt(headers: dict[str, str]) -> str:
    """The Arduino IDE's ``keywords.txt`` from the library's headers: their types (KEYWORD1), functions
    (KEYWORD2) and constants (LITERAL1), tab-separated as the IDE reads them.

    Parameters
    ----------
    headers : dict of str to str
        Header name -> text.

    Returns
    -------
    str
        The file's text.
    """
    import re

    types, funcs, consts = [], [], []
    for text in headers.values():
        types += re.findall(r"^typedef\s+[\w\s]+?\b(\w+);", text, re.M) + re.findall(r"^}\s*(\w+);", text, re.M)
        funcs += re.findall(r"^[\w][\w\s\*]*?\b(fh_\w+)\(", text, re.M)
        consts += [c for c in re.findall(r"^#define\s+(FH_\w+)", text, re.M) if not c.endswith("_H")]
    out = [stamp("the library's headers (the IDE's syntax colouring)", "#").rstrip("\n"), ""]
    for kind, names in (("KEYWORD1", types), ("KEYWORD2", funcs), ("LITERAL1", consts)):
        out += [f"{n}\t{kind}" for n in dict.fromkeys(names)]
    return "\n".join(out) + "\n"


def library_readme(params: Params) -> str:
    """The library's ``README.md``: installing it in the Arduino IDE, uploading the flight firmware, what to
    adapt, and the build flags of the Debian Arduino core.

    Parameters
    ----------
    params : Params
        The parameter set (the loop rate, the link's timeout and the defaults quoted).

    Returns
    -------
    str
        Markdown.
    """
    from .. import __url__

    fw = params.firmware
    return stamp("the catalogue (library README) with the parameters of " + params.source, "html") + f"""
# FlyingHand: an Arduino library for a flying hand's manipulator and gripper

Generated by [flyinghand_sym]({__url__}) from its SymPy models and the parameter set `{params.source}`:
the delta manipulator's kinematics and impedance controller (paper (8)-(10)), the gripper's (paper
(11)-(12)), the ground station's serial link, and `FlyingHandFirmware`, the flight firmware that runs both
laws at {fw.loop_rate:g} Hz on an Arduino Mega 2560 (ATmega2560, 16 MHz). Every number in it comes from the
parameters: regenerate (`flyinghand generate`) rather than edit.

## Install in the Arduino IDE

1. Copy this folder (`FlyingHand`, with `library.properties` inside) into your sketchbook's `libraries`
   folder (`~/Arduino/libraries/FlyingHand`), or zip it and use *Sketch > Include Library > Add .ZIP
   Library...*. Restart the IDE.
2. *Tools > Board*: **Arduino Mega or Mega 2560**; *Tools > Processor*: **ATmega2560**; the port.
3. *File > Examples > FlyingHand > FlyingHandFirmware*, then *Upload*.

The examples `ManipulatorImpedance` and `GripperImpedance` are the minimal ones: one law each, a status
line on Serial, fixed setpoints (the gripper's moved by sending `+` / `-`).

## Adapt to your hardware

In `FlyingHandFirmware.ino` only these four functions and the pins above them touch the hardware:

| function | default | adapt when |
|---|---|---|
| `readJoints(theta)` | potentiometers on A0..A2, 0..5 V over [theta_min, theta_max] | encoders, another range or zero |
| `readTendon()` | a potentiometer on A3 over one spool turn, s = r_m phi | an encoder on the gripper motor |
| `writeMotors(tau)` | PWM on 2, 3, 5 (duty: the torque over max_motor_torque), direction on 22, 24, 26 | \
another driver, a torque constant |
| `writeGripper(tau_m)` | PWM on 6, direction on 28 | another driver |

Timer 1 counts the CPU clock for the telemetry's worst tick: keep `analogWrite` off pins 11 and 12.
Timer 5 paces the ticks (its compare interrupt is the tick): keep `analogWrite` off pins 44 to 46. `loop()`
is the background: it computes the manipulator law's kinematic core (`fh_manipulator_kinematics`, the FK,
the Jacobian and the feed-forward) every {fw.core_ticks()} ticks
({fw.loop_rate / fw.core_ticks():g} Hz) on the sample a tick hands it, and the ticks run the impedance law on it
(`fh_manipulator_impedance`); add nothing to `loop()` that could hold it up for that long. The
motors' PWM pins are looked up once (`outPin`) and then written straight into their timers' compare
registers.
The watchdog resets the board if a tick hangs for 60 ms; a board whose bootloader does not clear the
watchdog after a reset (some old Mega bootloaders) needs the current bootloader burnt first.

## Fly it

The ground station talks to the board's first serial port (UART0: USB, or a WiFi module's serial bridge
on pins 0 and 1) at {BAUD} baud; the firmware drives UART0 itself (its two interrupts into rings, cheaper a
byte than `Serial`), so a sketch built from it must not use `Serial` too. `flyinghand link --port PORT
--mission FILE` streams a mission's setpoints and the UAV's motion at the manipulator's base, and logs
the board's telemetry. The board gives no torque until it is armed and has a valid setpoint; with no
valid setpoint for {fw.link_timeout:g} s it holds its last pose for {fw.link_hold:g} s, then brings the
effector home over {fw.home_ramp:g} s; the gripper never opens on its own. The
protocol and the fail-safes are in flyinghand_sym's `docs/LINK.md`.

## Building outside the IDE

The library and the sketches build with no warning at the IDE's "All" level (`-Wall -Wextra`). The
Debian package `arduino-core-avr` (core 1.8.7) uses `DECIMAL_DIG` in `WString.cpp` without `<float.h>`
defining it there: pass `-DDECIMAL_DIG=9` (a float's) when you build that core with your own makefile or
toolchain. This library needs no flag of its own.

## License

BSD 3-Clause, as flyinghand_sym; see `LICENSE`.
"""


def arduino_files(params: Params, approx_trig: bool = True, fast_float: bool | None = None) -> dict[str, str]:
    """Relative path (under generated/arduino/FlyingHand/) -> text (``approx_trig``: polynomial sin/cos;
    ``fast_float``: fh_fmul/fh_fadd, by default with approx_trig).

    Parameters
    ----------
    params : Params
        The parameter set.
    approx_trig : bool, default True
        Polynomial sin/cos of the joint angles.
    fast_float : bool, optional
        The assembly float routines (default: as ``approx_trig``).

    Returns
    -------
    dict of str to str
        Relative path -> text.
    """
    from importlib import resources

    licence = resources.files("flyinghand_sym").joinpath("data/LICENSE").read_text()
    out = {"library.properties": library_properties(params), "README.md": library_readme(params),
           "LICENSE": "".join(ln.strip() + "\n" for ln in stamp("flyinghand_sym's LICENSE", "").splitlines()) + "\n"
           + licence}
    for name, text in library_files("arduino", params, approx_trig, fast_float).items():
        out["src/" + name] = text
    for name, text in link_files().items():
        out["src/" + name] = text
    out["keywords.txt"] = keywords_txt({k: v for k, v in out.items() if k.endswith(".h")})
    out["examples/ManipulatorImpedance/ManipulatorImpedance.ino"] = example_sketch(params)
    out["examples/GripperImpedance/GripperImpedance.ino"] = gripper_sketch(params)
    out.update(firmware_files(params))
    return out

