"""The Arduino library layout: library.properties, src/ (float C of the catalogue), examples/.

``generated/arduino/FlyingHand/`` is a real Arduino library: drop it into ``~/Arduino/libraries`` and
open ``examples/ManipulatorImpedance``. The example runs the manipulator impedance controller at the
firmware loop rate (``firmware.loop_rate``) with gains designed from ``[gains.manipulator]``.
"""

from __future__ import annotations

from ..control.impedance import loop_gains
from ..frames import hover_gravity_m
from ..params import Params
from .c_export import library_files, stamp
from .link_c import link_files

LIB = "FlyingHand"


def _c_float(x: float) -> str:
    s = repr(float(x))
    if "e" not in s and "." not in s:
        s += ".0"
    return s + "f"


def _wait_for_period() -> str:
    """Top of loop(): resynchronise after an overrun (never burst), then wait for the next period."""
    return """  if ((long)(micros() - next_us) > (long)PERIOD_US) {
    ++overruns;  // the previous step ran longer than a period: resynchronise, never burst
    next_us = micros();
  }
  while ((long)(micros() - next_us) < 0) {
  }
  next_us += PERIOD_US;
  unsigned long t0 = micros();
"""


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
    home = ", ".join(_c_float(x) for x in d.home)
    g_m = ", ".join(_c_float(x) for x in hover_gravity_m(params.mount.rpy_m_b, params.environment.gravity))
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
static const float THETA_MIN = {_c_float(d.theta_min)};  // rad
static const float THETA_MAX = {_c_float(d.theta_max)};  // rad
static const float TAU_MAX = {_c_float(d.max_motor_torque)};  // N*m
static const float K_GAIN[3] = {{{", ".join([_c_float(gains.stiffness)] * 3)}}};  // N/m
static const float D_GAIN[3] = {{{", ".join([_c_float(gains.damping)] * 3)}}};  // N*s/m
static const float P_REF[3] = {{{home}}};  // m, setpoint in F_m
static const float G_M[3] = {{{g_m}}};  // m/s^2, gravity in F_m at level hover
static const float ZERO3[3] = {{0.0f, 0.0f, 0.0f}};
static const float M_PAYLOAD = {_c_float(payload)};  // kg, the gripper (no object)
static const float RATE_FILTER = 0.3f;  // first-order filter weight of the joint-rate estimate
static const uint8_t PWM_PIN[3] = {{2, 3, 5}};
static const uint8_t DIR_PIN[3] = {{22, 24, 26}};

static float theta[3], theta_prev[3], dtheta[3];
static unsigned long next_us, loops, worst_us, overruns;
static int last_status;
static fh_real last_saturated;
static fh_real last_p[3];

static void readJoints(float out[3]) {{
  for (uint8_t k = 0; k < 3; ++k) {{
    out[k] = THETA_MIN + (THETA_MAX - THETA_MIN) * (float)analogRead(A0 + k) / 1023.0f;
  }}
}}

static void writeMotors(const float tau[3]) {{
  for (uint8_t k = 0; k < 3; ++k) {{
    float duty = fabs(tau[k]) / TAU_MAX;
    if (duty > 1.0f) duty = 1.0f;
    digitalWrite(DIR_PIN[k], tau[k] >= 0.0f ? HIGH : LOW);
    analogWrite(PWM_PIN[k], (int)(255.0f * duty));
  }}
}}

void setup() {{
  Serial.begin(115200);
  for (uint8_t k = 0; k < 3; ++k) {{
    pinMode(PWM_PIN[k], OUTPUT);
    pinMode(DIR_PIN[k], OUTPUT);
  }}
  readJoints(theta_prev);
  next_us = micros() + PERIOD_US;
}}

void loop() {{
{_wait_for_period()}  readJoints(theta);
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
// Hardware assumed (adapt readTendon / writeMotor): a potentiometer on A3 reads the spool angle over
// 0..5 V = 0..2 pi rad; PWM on pin 6, direction on pin 28. Send '+' / '-' over Serial to close / open
// by 5 mm. Every 0.5 s it prints: loops, worst step time (us), overruns, s and s* (mm), torque (mN*m).

#include <Arduino.h>
#include <FlyingHand.h>

static const unsigned long PERIOD_US = {period_us}UL;
static const float R_M = {_c_float(gp.motor_pulley)};  // m, spool radius
static const float TAU_MAX = {_c_float(gp.max_motor_torque)};  // N*m
static const float K_H = {_c_float(gains.stiffness)};  // N/m
static const float D_H = {_c_float(gains.damping)};  // N*s/m
static const float RATE_FILTER = 0.3f;

static float s_prev, ds, s_ref;
static unsigned long next_us, loops, worst_us, overruns;

static float readTendon(void) {{
  return R_M * 6.2831853f * (float)analogRead(A3) / 1023.0f;
}}

static void writeMotor(float tau) {{
  float duty = fabs(tau) / TAU_MAX;
  if (duty > 1.0f) duty = 1.0f;
  digitalWrite(28, tau >= 0.0f ? HIGH : LOW);
  analogWrite(6, (int)(255.0f * duty));
}}

void setup() {{
  Serial.begin(115200);
  pinMode(6, OUTPUT);
  pinMode(28, OUTPUT);
  s_prev = s_ref = readTendon();
  next_us = micros() + PERIOD_US;
}}

void loop() {{
{_wait_for_period()}  if (Serial.available() > 0) {{
    int c = Serial.read();
    if (c == '+') s_ref += 0.005f;
    if (c == '-') s_ref -= 0.005f;
  }}
  float s = readTendon();
  ds += RATE_FILTER * ((s - s_prev) * (1e6f / (float)PERIOD_US) - ds);
  s_prev = s;
  fh_real tau, sat;
  int st = fh_gripper_control(s, ds, s_ref, K_H, D_H, 0.0f, &tau, &sat);
  writeMotor(st == 0 ? tau : 0.0f);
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
    from .. import __version__
    return stamp("the catalogue (library metadata)", "#") + "\n".join([
        f"name={LIB}",
        f"version={__version__}",
        "author=flyinghand_sym",
        "maintainer=flyinghand_sym",
        "sentence=Generated kinematics and impedance control of a flying hand's delta manipulator and gripper.",
        "paragraph=Float C generated from the flyinghand_sym SymPy models through CasADi: delta IK, FK, "
        "Jacobian, the manipulator and the gripper impedance controllers. No heap; every function returns a status.",
        "category=Device Control",
        "url=",
        "architectures=avr",
        "includes=FlyingHand.h",
    ]) + "\n"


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
    out = {"library.properties": library_properties(params)}
    for name, text in library_files("arduino", params, approx_trig, fast_float).items():
        out["src/" + name] = text
    for name, text in link_files().items():
        out["src/" + name] = text
    out["examples/ManipulatorImpedance/ManipulatorImpedance.ino"] = example_sketch(params)
    out["examples/GripperImpedance/GripperImpedance.ino"] = gripper_sketch(params)
    return out

