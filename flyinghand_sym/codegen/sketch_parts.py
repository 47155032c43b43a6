"""The pieces every generated sketch shares: float literals, the joints' and the tendon's I/O a user adapts
to their hardware, and the fixed-rate loop's top. Written once here; the examples and the flight firmware
splice them in.
"""

from __future__ import annotations

from ..params import ADC_LEVELS, PWM_TOP, Params


def c_float(x: float) -> str:
    """A float literal of x for C (``1.0f``, ``2.5e-07f``).

    Parameters
    ----------
    x : float
        The value.

    Returns
    -------
    str
        C.
    """
    s = repr(float(x))
    if "e" not in s and "." not in s:
        s += ".0"
    return s + "f"


def c_floats(xs) -> str:
    """A brace list of float literals (``{0.0f, 0.12f}``).

    Parameters
    ----------
    xs : sequence of float
        The values.

    Returns
    -------
    str
        C.
    """
    return "{" + ", ".join(c_float(x) for x in xs) + "}"


# the default hardware's pins (Arduino Mega): the joints' PWM and direction pins, the gripper motor's
JOINT_PWM_PINS, JOINT_DIR_PINS = (2, 3, 5), (22, 24, 26)
GRIP_PWM_PIN, GRIP_DIR_PIN = 6, 28



def joint_io(params: Params, sweep: bool = False) -> str:
    """The delta's hardware: constants and ``readJoints`` / ``writeMotors`` (potentiometers on A0..A2 over
    [theta_min, theta_max], each count read at its centre, theta_min + (n + 1/2) (theta_max - theta_min) /
    1024: no bias of half a count; PWM with duty |tau| / max_motor_torque rounded to the nearest of 255
    counts on PWM_PIN[k], direction on DIR_PIN[k]).

    Parameters
    ----------
    params : Params
        The parameter set (``manipulator``).
    sweep : bool, default False
        Read the channels from ``adc_sweep()``'s last sweep instead of ``analogRead`` (which waits some
        1,700 cycles a channel for the conversion).

    Returns
    -------
    str
        C++.
    """
    d = params.manipulator
    read_k = "adcValue(k)" if sweep else "analogRead(A0 + k)"
    return f"""static const float THETA_MIN = {c_float(d.theta_min)};  // rad
static const float THETA_MAX = {c_float(d.theta_max)};  // rad
static const float TAU_MAX = {c_float(d.max_motor_torque)};  // N*m, each joint
static const float THETA_PER_COUNT = (THETA_MAX - THETA_MIN) / {ADC_LEVELS}.0f;  // rad per ADC count (folded)
static const float THETA_0 = THETA_MIN + 0.5f * THETA_PER_COUNT;  // rad: a count's centre, not its low edge
static const float DUTY_PER_TAU = {PWM_TOP}.0f / TAU_MAX;  // PWM counts per N*m: a multiply, not a division each call
static const uint8_t PWM_PIN[3] = {{{", ".join(map(str, JOINT_PWM_PINS))}}};
static const uint8_t DIR_PIN[3] = {{{", ".join(map(str, JOINT_DIR_PINS))}}};

// the joint angles (rad): adapt to your sensors
static void readJoints(float out[3]) {{
  for (uint8_t k = 0; k < 3; ++k) {{
    out[k] = THETA_0 + THETA_PER_COUNT * (float){read_k};
  }}
}}

{_WRITE_MOTORS_FAST if sweep else _WRITE_MOTORS}"""


_WRITE_MOTORS = f"""// the joint torques (N*m): adapt to your motor drivers
static void writeMotors(const float tau[3]) {{
  for (uint8_t k = 0; k < 3; ++k) {{
    float duty = fabs(tau[k]) * DUTY_PER_TAU + 0.5f;  // rounded to the nearest count, not down
    if (duty > {PWM_TOP}.0f) duty = {PWM_TOP}.0f;
    digitalWrite(DIR_PIN[k], tau[k] >= 0.0f ? HIGH : LOW);
    analogWrite(PWM_PIN[k], (int)duty);
  }}
}}
"""


_WRITE_MOTORS_FAST = """// the joint torques (N*m): adapt to your motor drivers (the pins set up by motorsBegin)
static OutPin joint_out[3];

static void motorsBegin(void) {
  for (uint8_t k = 0; k < 3; ++k) joint_out[k] = outPin(PWM_PIN[k], DIR_PIN[k]);
}

static void writeMotors(const float tau[3]) {
  for (uint8_t k = 0; k < 3; ++k) writeOut(joint_out[k], tau[k], DUTY_PER_TAU);
}
"""


def tendon_io(params: Params, sweep: bool = False) -> str:
    """The gripper's hardware: constants and ``readTendon`` / ``writeGripper`` (a potentiometer on A3 over
    one spool turn, s = r_m phi, each count read at its centre; PWM on GRIP_PWM_PIN with duty |tau_m| /
    max_motor_torque rounded to the nearest count, direction on GRIP_DIR_PIN).

    Parameters
    ----------
    params : Params
        The parameter set (``gripper``).
    sweep : bool, default False
        Read A3 from ``adc_sweep()``'s last sweep instead of ``analogRead``.

    Returns
    -------
    str
        C++.
    """
    gp = params.gripper
    read = "adcValue(3)" if sweep else "analogRead(A3)"
    return f"""static const float R_M = {c_float(gp.motor_pulley)};  // m, the gripper's spool radius
static const float TAU_M_MAX = {c_float(gp.max_motor_torque)};  // N*m, the gripper motor
static const float S_PER_COUNT = R_M * 6.2831853f / {ADC_LEVELS}.0f;  // m per ADC count (folded)
static const float S_0 = 0.5f * S_PER_COUNT;  // m: a count's centre
static const float DUTY_PER_TAU_M = {PWM_TOP}.0f / TAU_M_MAX;  // PWM counts per N*m
static const uint8_t GRIP_PWM_PIN = {GRIP_PWM_PIN};
static const uint8_t GRIP_DIR_PIN = {GRIP_DIR_PIN};

// the tendon at the motor, s = r_m phi (m, closing positive): adapt to your sensor
static float readTendon(void) {{
  return S_0 + S_PER_COUNT * (float){read};
}}

{_WRITE_GRIPPER_FAST if sweep else _WRITE_GRIPPER}"""


_WRITE_GRIPPER = f"""// the gripper motor's torque (N*m): adapt to your motor driver
static void writeGripper(float tau_m) {{
  float duty = fabs(tau_m) * DUTY_PER_TAU_M + 0.5f;  // rounded to the nearest count
  if (duty > {PWM_TOP}.0f) duty = {PWM_TOP}.0f;
  digitalWrite(GRIP_DIR_PIN, tau_m >= 0.0f ? HIGH : LOW);
  analogWrite(GRIP_PWM_PIN, (int)duty);
}}
"""

_WRITE_GRIPPER_FAST = """// the gripper motor's torque (N*m): adapt to your motor driver (gripperBegin sets its pins)
static OutPin grip_out;

static void gripperBegin(void) {
  grip_out = outPin(GRIP_PWM_PIN, GRIP_DIR_PIN);
}

static void writeGripper(float tau_m) {
  writeOut(grip_out, tau_m, DUTY_PER_TAU_M);
}
"""


def out_pins() -> str:
    """A motor output (a PWM pin and a direction pin) written straight into its timer's compare register
    and its port: ``outPin`` looks the pins up once (the Arduino core's tables) and connects the PWM pin
    to its timer, ``writeOut`` writes the duty |tau| * duty_per_tau rounded to the nearest of 255 counts and
    the direction, what ``analogWrite`` and ``digitalWrite`` do after their lookups at some 250 cycles less a
    motor. A pin on no timer the firmware leaves free goes through ``analogWrite``.

    Returns
    -------
    str
        C++.
    """
    timers = [("TIMER0A", "OCR0A", None), ("TIMER0B", "OCR0B", None), ("TIMER2A", "OCR2A", None),
              ("TIMER2B", "OCR2B", None)] + [(f"TIMER{t}{c}", f"OCR{t}{c}L", f"OCR{t}{c}H")
                                              for t in (3, 4, 5) for c in "ABC"]
    cases = "\n".join(f"    case {t}: o.lo = &{lo};{f' o.hi = &{hi};' if hi else ''} break;" for t, lo, hi in timers)
    return f"""struct OutPin {{
  volatile uint8_t *lo, *hi;  // the compare register (a 16-bit timer's low and high bytes), or none
  volatile uint8_t *dir;      // the direction pin's port
  uint8_t bit, pin;
}};

static void writeOut(const OutPin &o, float tau, float duty_per_tau);

static OutPin outPin(uint8_t pwm, uint8_t dir) {{
  OutPin o = {{0, 0, portOutputRegister(digitalPinToPort(dir)), digitalPinToBitMask(dir), pwm}};
  pinMode(pwm, OUTPUT);
  pinMode(dir, OUTPUT);
  analogWrite(pwm, 1);  // the core connects the pin to its timer; from here on only the register is written
  switch (digitalPinToTimer(pwm)) {{
{cases}
    default: break;  // Timer 1 counts the cycles: its pins, and pins on no timer, through analogWrite
  }}
  writeOut(o, 0.0f, 0.0f);
  return o;
}}

static void writeOut(const OutPin &o, float tau, float duty_per_tau) {{
  uint16_t duty = (uint16_t)(fabs(tau) * duty_per_tau + 0.5f);  // rounded to the nearest count, not down
  if (duty > {PWM_TOP}) duty = {PWM_TOP};
  uint8_t b[4];
  memcpy(b, &tau, 4);  // the sign bit: no float compare
  if (b[3] & 0x80) *o.dir &= (uint8_t)~o.bit;
  else *o.dir |= o.bit;
  if (!o.lo) {{
    analogWrite(o.pin, duty);
    return;
  }}
  if (o.hi) *o.hi = 0;  // a 16-bit register: its high byte first (into the timer's TEMP), then the low byte
  *o.lo = (uint8_t)duty;
}}
"""


def adc_sweep(channels: int = 4) -> str:
    """A conversion sweep of A0 .. A(channels - 1) in the background: ``adcStart()`` starts it, the ADC's
    interrupt stores each result and starts the next channel (about 110 us each at the core's 125 kHz ADC
    clock), ``adcValue(k)`` reads channel k's last result. Started at a tick's start, the sweep is done long
    before the next tick reads it: the joints are read one tick old, the delay the sampled-data analysis
    takes (one sample), and no tick waits for a conversion.

    Parameters
    ----------
    channels : int, default 4
        Channels swept (A0 up).

    Returns
    -------
    str
        C++ (needs ``<avr/interrupt.h>``).
    """
    return f"""static const uint8_t ADC_CHANNELS = {channels};
static volatile uint16_t adc_raw[ADC_CHANNELS];
static volatile uint8_t adc_ch;

ISR(ADC_vect) {{
  adc_raw[adc_ch] = ADC;
  if (++adc_ch < ADC_CHANNELS) {{
    ADMUX = (uint8_t)(_BV(REFS0) | adc_ch);  // AVcc reference, the next channel
    ADCSRA |= _BV(ADSC);
  }}
}}

static void adcStart(void) {{
  adc_ch = 0;
  ADCSRB = 0;
  ADMUX = _BV(REFS0);
  ADCSRA = _BV(ADEN) | _BV(ADIE) | _BV(ADSC) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0);  // clk / 128
}}

static uint16_t adcValue(uint8_t k) {{
  uint8_t s = SREG;
  cli();
  uint16_t v = adc_raw[k];
  SREG = s;
  return v;
}}
"""


def wait_for_period() -> str:
    """Top of loop(): resynchronise after an overrun (never burst), then wait for the next period; leaves
    the tick's start in ``t0`` (us).

    Returns
    -------
    str
        C++.
    """
    return """  if ((long)(micros() - next_us) > (long)PERIOD_US) {
    ++overruns;  // the previous step ran longer than a period: resynchronise, never burst
    next_us = micros();
  }
  while ((long)(micros() - next_us) < 0) {
  }
  next_us += PERIOD_US;
  unsigned long t0 = micros();
"""
