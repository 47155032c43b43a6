"""The bench wiring (issue 40, part 7): the diagram and the library README's wiring and bring-up sections
name the pins the firmware is built with, the PWM frequency the core gives them, the potentiometers' ends,
the supplies, the serial bridge, and the checklist with the fail-safe's numbers."""

from __future__ import annotations

import re

import pytest
from conftest import ROOT

from flyinghand_sym.codegen import arduino, wiring
from flyinghand_sym.codegen.sketch_parts import GRIP_DIR_PIN, GRIP_PWM_PIN, JOINT_DIR_PINS, JOINT_PWM_PINS

LIB = ROOT / "generated" / "arduino" / "FlyingHand"


def _sketch_pins() -> dict:
    """The pins as the built firmware's sketch declares them (read from its text, not from sketch_parts)."""
    text = (LIB / "examples" / "FlyingHandFirmware" / "FlyingHandFirmware.ino").read_text()
    arr = {m.group(1): [int(x) for x in m.group(2).split(",")]
           for m in re.finditer(r"static const uint8_t (PWM_PIN|DIR_PIN)\[3\] = \{([^}]*)\}", text)}
    one = {m.group(1): int(m.group(2)) for m in re.finditer(r"static const uint8_t (GRIP_PWM_PIN|GRIP_DIR_PIN) = (\d+)",
                                                              text)}
    return {**arr, **one}


def test_the_diagram_names_the_pins_the_firmware_is_built_with(params):
    svg = wiring.wiring_svg(params)
    assert svg.startswith("<?xml") and "<svg" in svg
    pins = _sketch_pins()
    assert pins["PWM_PIN"] == list(JOINT_PWM_PINS) and pins["DIR_PIN"] == list(JOINT_DIR_PINS)
    for p in [*pins["PWM_PIN"], *pins["DIR_PIN"], pins["GRIP_PWM_PIN"], pins["GRIP_DIR_PIN"]]:
        assert f"D{p}" in svg, p
    for a in ("A0", "A1", "A2", "A3", "D0/D1", "common ground", "V_mot"):
        assert a in svg, a
    assert wiring.wiring_svg(params) == svg                   # the same bytes each time: generate --check holds
    assert (LIB / "extras" / "wiring.svg").read_text() == svg


def test_the_readme_wires_what_the_sketch_drives(params):
    """The README's wiring names the sketch's pins, the PWM frequency of the core's Timers 3 and 4 (which
    the firmware does not reconfigure), the potentiometers' ends at the joint stops, the separate supply,
    and the WiFi bridge sharing UART0 with USB; its bring-up list has the fail-safe's numbers."""
    readme = (LIB / "README.md").read_text()
    assert readme == arduino.library_readme(params)
    pins = _sketch_pins()
    for k in range(3):
        assert f"D{pins['PWM_PIN'][k]}" in readme and f"D{pins['DIR_PIN'][k]}" in readme
    assert f"D{GRIP_PWM_PIN} and D{GRIP_DIR_PIN}" in readme
    f_pwm = wiring.pwm_frequency(params)
    assert f_pwm == pytest.approx(16e6 / (64 * 510)) and f"{f_pwm:.1f} Hz" in readme
    ino = (LIB / "examples" / "FlyingHandFirmware" / "FlyingHandFirmware.ino").read_text()
    assert "TCCR3B" not in ino and "TCCR4B" not in ino            # the core's prescaler stays
    d, fw = params.manipulator, params.firmware
    assert f"{d.theta_min:.3g} rad at 0 V" in readme and f"{d.theta_max:.3g} rad at {fw.adc_reference:g} V" in readme
    assert "shares the port with" in readme and "common ground" in readme
    bring_up = readme[readme.index("## Bring-up on the bench"):readme.index("## Fly it")]
    for item in ("Props off", "direction", "limits", "link-loss fail-safe", "emergency stop"):
        assert item in bring_up, item
    assert f"within\n   {fw.link_timeout:g} s" in bring_up or f"{fw.link_timeout:g} s the board holds" in bring_up
