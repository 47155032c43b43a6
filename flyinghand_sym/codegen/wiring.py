"""The bench wiring of the flight firmware's default hardware, drawn from the pins the sketches are built with
(``sketch_parts``) and the parameters: the Arduino Mega 2560, the three joint motors' and the gripper
motor's drivers (PWM and direction), the four potentiometers on A0..A3, the motor supply with its common
ground, and the ground station's serial port (USB, or a WiFi bridge on pins 0 and 1: UART0 either way).

The figure is SVG with its text kept as text and no date or random id in it, so that ``flyinghand generate``
writes the same bytes for the same parameters (``generate --check`` compares them).
"""

from __future__ import annotations

import io

from ..params import Params
from .c_api import stamp
from .sketch_parts import GRIP_DIR_PIN, GRIP_PWM_PIN, JOINT_DIR_PINS, JOINT_PWM_PINS

# the Arduino core's set-up of Timers 3 and 4 (pins 2, 3, 5 and 6): prescaler 64, 8-bit phase-correct PWM
PWM_PRESCALER, PWM_STEPS = 64, 510


def pwm_frequency(params: Params) -> float:
    """The motors' PWM frequency (Hz): f_cpu / (64 * 510), the Arduino core's phase-correct 8-bit PWM on the
    Mega's Timers 3 and 4, which the firmware leaves as the core sets them.

    Parameters
    ----------
    params : Params
        The parameter set (``firmware.cpu_frequency``, Hz).

    Returns
    -------
    float
        Hz (490.2 at 16 MHz).
    """
    return params.firmware.cpu_frequency / (PWM_PRESCALER * PWM_STEPS)


def wiring_svg(params: Params) -> str:
    """The wiring diagram (see the module's text).

    Parameters
    ----------
    params : Params
        The parameter set (the joints' range, the ADC's reference, the CPU clock).

    Returns
    -------
    str
        SVG.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyBboxPatch

    d, fw = params.manipulator, params.firmware
    vref = fw.adc_reference
    with matplotlib.rc_context({"svg.hashsalt": "flyinghand", "svg.fonttype": "none", "font.size": 7}):
        fig, ax = plt.subplots(figsize=(10, 6.4))
        ax.set(xlim=(0, 100), ylim=(0, 64))
        ax.axis("off")

        def box(x, y, w, h, title, color, lines=()):
            ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.3", fc=color, ec="0.2", lw=0.8))
            ax.text(x + w / 2, y + h - 1.2, title, ha="center", va="top", weight="bold")
            for k, ln in enumerate(lines):
                ax.text(x + 0.8, y + h - 3.6 - 2.0 * k, ln, va="top", family="monospace", fontsize=6)

        def wire(x0, y0, x1, y1, color, label=None, xm=None, ls="-"):
            xm = (x0 + x1) / 2 if xm is None else xm
            ax.plot([x0, xm, xm, x1], [y0, y0, y1, y1], color=color, lw=1.0, ls=ls)
            if label:
                ax.text(x0 + 0.6, y0 + 0.7, label, fontsize=5.5, color=color)

        jp, jd = ",".join(f"D{x}" for x in JOINT_PWM_PINS), ",".join(f"D{x}" for x in JOINT_DIR_PINS)
        box(38, 14, 22, 38, "Arduino Mega 2560", "#dfe9f5",
            ["A0..A2  joints 1..3", "A3      tendon spool", f"{jp} joint PWM", f"{jd} joint DIR",
             f"D{GRIP_PWM_PIN}      gripper PWM", f"D{GRIP_DIR_PIN}     gripper DIR", "D0/D1   UART0 RX/TX",
             f"5V, GND (AVcc = {vref:g} V ref)", "", "keep analogWrite off", "D11, D12 (Timer 1: cycles)",
             "D44..D46 (Timer 5: tick)"])
        # the potentiometers
        for k in range(4):
            y = 52 - 9 * k
            name = f"joint {k + 1} pot" if k < 3 else "tendon pot"
            rng = (f"0 V at {d.theta_min:.3g} rad, {vref:g} V at {d.theta_max:.3g} rad" if k < 3 else
                   f"0 to {vref:g} V over one spool turn")
            box(2, y - 3, 24, 6.5, name, "#f6efd9", [rng])
            wire(26.3, y, 37.7, 48.4 - 2.0 * k, "#8a6d1f", f"wiper -> A{k}", xm=29.5 + 2.0 * k)
        ax.text(2, 15.5, "each pot: one end to 5V, the other to GND,\nthe wiper to its analog pin", fontsize=6)
        # the drivers
        pwm = pwm_frequency(params)
        for k in range(4):
            y = 54 - 10 * k
            name = f"driver, joint {k + 1}" if k < 3 else "driver, gripper motor"
            pins = (JOINT_PWM_PINS[k], JOINT_DIR_PINS[k]) if k < 3 else (GRIP_PWM_PIN, GRIP_DIR_PIN)
            box(72, y - 4, 16, 7.5, name, "#e4f2e2", [f"PWM <- D{pins[0]} ({pwm:.0f} Hz)", f"DIR <- D{pins[1]}"])
            wire(60.3, 44.4 - 2.0 * k, 71.7, y, "#2f6f2a", xm=63 + 2.0 * k)
            ax.plot([88.3, 90, 90], [y - 2.5, y - 2.5, 9.3], color="#a02020", lw=0.8, ls="--")
            ax.plot([88.3, 93], [y, y], color="0.2", lw=1.4)
            ax.text(93.3, y, "motor", va="center", fontsize=6)
        # the supplies and the serial port
        box(72, 2, 22, 7, "motor supply (its own battery)", "#f5dede", ["+ to every driver's V_mot",
                                                                        "- to the drivers and the Mega's GND"])
        wire(71.7, 5.5, 60.3, 16, "#a02020", xm=66)
        ax.text(61, 17.2, "common ground", color="#a02020", fontsize=5.5)
        ax.text(90.5, 12, "V_mot", color="#a02020", fontsize=5.5)
        box(38, 2, 22, 7, "ground station", "#ece4f5", ["USB, or a WiFi serial bridge", "on D0/D1: one UART0"])
        ax.plot([49, 49], [9.3, 13.7], color="#5a3d8a", lw=1.0)
        ax.set_title(f"FlyingHandFirmware's default wiring (parameters: {params.source})", fontsize=8)
        buf = io.StringIO()
        fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None})
        plt.close(fig)
    head, rest = buf.getvalue().split("\n", 1)              # the notice after the XML declaration
    return head + "\n" + stamp("codegen/wiring.py (the sketches' pins) with the parameters of " + params.source,
                               "html") + rest
