"""The pieces every generated sketch shares: the joints' and the tendon's I/O a user adapts to their
hardware, the motor outputs, the ADC sweep and the fixed-rate loop's top (templates under
``templates/sketch/``). Written once here; the examples and the flight firmware splice them in.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..params import ADC_LEVELS, PWM_TOP, Params
from .render import render


@dataclass(frozen=True)
class HardwareContext:
    """What ``templates/sketch/joint_io.ino.j2`` and ``tendon_io.ino.j2`` read: the hardware a user adapts."""

    params: Params  # the parameter set
    sweep: bool  # the readings from the ADC's background sweep, the outputs by ``out_pins``'s writeOut
    adc_levels: int  # the ADC's counts
    pwm_top: int  # the PWM's counts
    d: object = None  # params.manipulator (the joints)
    gp: object = None  # params.gripper (the tendon)
    pwm_pins: tuple = ()  # the joints' PWM pins
    dir_pins: tuple = ()  # their direction pins
    pwm_pin: int = 0  # the gripper motor's PWM pin
    dir_pin: int = 0  # its direction pin


@dataclass(frozen=True)
class OutPinsContext:
    """What ``templates/sketch/out_pins.ino.j2`` reads."""

    timers: tuple  # (the core's timer name, its compare register's low byte, its high byte or None)
    pwm_top: int  # the PWM's counts


@dataclass(frozen=True)
class AdcSweepContext:
    """What ``templates/sketch/adc_sweep.ino.j2`` reads."""

    channels: int  # channels swept (A0 up)


@dataclass(frozen=True)
class NoContext:
    """A template that reads no name."""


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
    return render("sketch/joint_io.ino.j2", HardwareContext(
        params=params, sweep=sweep, adc_levels=ADC_LEVELS, pwm_top=PWM_TOP, d=params.manipulator,
        pwm_pins=JOINT_PWM_PINS, dir_pins=JOINT_DIR_PINS))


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
    return render("sketch/tendon_io.ino.j2", HardwareContext(
        params=params, sweep=sweep, adc_levels=ADC_LEVELS, pwm_top=PWM_TOP, gp=params.gripper,
        pwm_pin=GRIP_PWM_PIN, dir_pin=GRIP_DIR_PIN))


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
    return render("sketch/out_pins.ino.j2", OutPinsContext(timers=tuple(timers), pwm_top=PWM_TOP))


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
    return render("sketch/adc_sweep.ino.j2", AdcSweepContext(channels=channels))


def wait_for_period() -> str:
    """Top of loop(): resynchronise after an overrun (never burst), then wait for the next period; leaves
    the tick's start in ``t0`` (us).

    Returns
    -------
    str
        C++.
    """
    return render("sketch/wait_for_period.ino.j2", NoContext())
