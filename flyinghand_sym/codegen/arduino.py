"""The Arduino library layout: library.properties, src/ (float C of the catalogue), examples/.

``generated/arduino/FlyingHand/`` is a real Arduino library: drop it into ``~/Arduino/libraries`` and
open ``examples/ManipulatorImpedance``. The example runs the manipulator impedance controller at the
firmware loop rate (``firmware.loop_rate``) with gains designed from ``[gains.manipulator]``.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..control.impedance import DesignedGains, loop_gains, loop_rate
from ..frames import hover_gravity_m
from ..link.messages import BAUD
from ..params import Params
from .c_export import library_files, stamp
from .firmware import firmware_files
from .link_c import link_files
from .render import render
from .sketch_parts import (
    GRIP_DIR_PIN,
    GRIP_PWM_PIN,
    JOINT_DIR_PINS,
    JOINT_PWM_PINS,
    joint_io,
    tendon_io,
    wait_for_period,
)
from .target import ARDUINO, Target
from .wiring import pwm_frequency, wiring_svg

LIB = "FlyingHand"


@dataclass(frozen=True)
class ReportHeaderContext:
    """What ``templates/examples/report_header.ino.j2`` reads: the end of an example's loop()."""

    every: int  # loops between two status lines (0.5 s)


@dataclass(frozen=True)
class ExampleSketchContext:
    """What the example sketches' templates (``templates/examples/*.ino.j2``) read."""

    params: Params  # the parameter set
    gains: DesignedGains  # the loop's designed gains
    period_us: int  # us, the loop's period
    baud: int  # the serial port's baud rate
    io: str  # the hardware's C a user adapts (the joints' or the tendon's I/O)
    wait_for_period: str  # the fixed-rate loop's top
    report_header: str  # the end of loop(): the status line's start
    design: str = ""  # the manipulator's gain design in words
    home: tuple = ()  # m, the manipulator's setpoint in F_m
    g_m: tuple = ()  # m/s^2, gravity in F_m at level hover
    payload: float = 0.0  # kg, the carried gripper


@dataclass(frozen=True)
class LibraryPropertiesContext:
    """What ``templates/library/library.properties.j2`` reads: the Arduino library's metadata."""

    stamp: str  # the generated-file notice
    name: str  # the library's name
    version: str  # the package's version
    maintainer: str  # its maintainers
    url: str  # its home page
    includes: tuple  # the headers a sketch includes


@dataclass(frozen=True)
class LibraryReadmeContext:
    """What ``templates/library/README.md.j2`` reads."""

    params: Params  # the parameter set
    fw: object  # params.firmware
    url: str  # the project's home page
    baud: int  # the link's baud rate
    pwm_hz: float  # the motors' PWM frequency (Hz)
    pins: dict  # the motors' pins as the README names them


def _report_header(params: Params) -> str:
    """End of loop(): the step time, and every 0.5 s the start of the status line."""
    every = max(1, int(round(loop_rate(params, "manipulator") / 2)))
    return render("examples/report_header.ino.j2", ReportHeaderContext(every=every))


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
    period_us = int(round(1e6 / loop_rate(params, "manipulator")))
    g_m = tuple(hover_gravity_m(params.mount.rpy_m_b, params.environment.gravity))
    design = (f"{gains.damping_ratio:g}: K = m w^2 = {gains.stiffness:.6g} N/m, "
              f"D = 2 z m w = {gains.damping:.6g} N*s/m (m = {d.mass:g} kg).")
    return stamp("the catalogue (example sketch) with the parameters of " + params.source, "//") + render(
        "examples/ManipulatorImpedance.ino.j2", ExampleSketchContext(
            params=params, gains=gains, period_us=period_us, baud=BAUD, io=joint_io(params),
            wait_for_period=wait_for_period(), report_header=_report_header(params), design=design,
            home=tuple(d.home), g_m=g_m, payload=params.payload.gripper_mass))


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
    gains = loop_gains(params, "gripper")
    period_us = int(round(1e6 / loop_rate(params, "gripper")))
    return stamp("the catalogue (example sketch) with the parameters of " + params.source, "//") + render(
        "examples/GripperImpedance.ino.j2", ExampleSketchContext(
            params=params, gains=gains, period_us=period_us, baud=BAUD, io=tendon_io(params),
            wait_for_period=wait_for_period(), report_header=_report_header(params)))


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
    return render("library/library.properties.j2", LibraryPropertiesContext(
        stamp=stamp("the catalogue (library metadata)", "#"), name=LIB, version=__version__,
        maintainer=__maintainer__, url=__url__, includes=("FlyingHand.h", "fh_link.h")))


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
    return stamp("the catalogue (library README) with the parameters of " + params.source, "html") + render(
        "library/README.md.j2", LibraryReadmeContext(params=params, fw=fw, url=__url__, baud=BAUD,
                                                      pwm_hz=pwm_frequency(params), pins=_pin_names()))


def _pin_names() -> dict:
    """The motors' pins (``sketch_parts``) as the library's README names them."""
    def names(pins):
        d = [f"D{p}" for p in pins]
        return ", ".join(d[:-1]) + " and " + d[-1]
    return {"joint_pwm": names(JOINT_PWM_PINS), "joint_dir": names(JOINT_DIR_PINS),
            "grip": names((GRIP_PWM_PIN, GRIP_DIR_PIN))}


def arduino_files(params: Params, target: Target = ARDUINO) -> dict[str, str]:
    """Relative path (under generated/arduino/FlyingHand/) -> text.

    Parameters
    ----------
    params : Params
        The parameter set.
    target : Target, default ARDUINO
        The library's build (``codegen.target``: the shipped one, or a benchmark's baseline).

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
    for name, text in library_files(target, params).items():
        out["src/" + name] = text
    for name, text in link_files().items():
        out["src/" + name] = text
    out["keywords.txt"] = keywords_txt({k: v for k, v in out.items() if k.endswith(".h")})
    out["examples/ManipulatorImpedance/ManipulatorImpedance.ino"] = example_sketch(params)
    out["examples/GripperImpedance/GripperImpedance.ino"] = gripper_sketch(params)
    out.update(firmware_files(params))
    out["extras/wiring.svg"] = wiring_svg(params)
    return out

