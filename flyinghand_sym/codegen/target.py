"""The build target of a generated library: which platform, and how it evaluates what costs the most.

One frozen :class:`Target` travels through the whole of codegen (``c_export``, ``c_api``, ``arduino``,
the AVR bench) in place of loose flags. The shipped builds are named here:

- :data:`HOST`: ``double``, libm's sin/cos, C's float operations (``generated/c``);
- :data:`ARDUINO`: ``float`` for the ATmega2560, polynomial sin/cos of the joint angles (with proven error
  bounds), the library's assembly float routines (``fh_fmul.S``, ``fh_fadd.S``, ...) and, where the angles'
  domain fits its scheme, the fixed-point ``fh_sincos`` (``generated/arduino/FlyingHand``);
- :data:`ARDUINO_LIBFLOAT` and :data:`ARDUINO_LIBM`: the benchmarks' baselines, the same library with
  avr-libc's float add and multiply (the polynomials kept), and with libm's sin/cos as well.
"""

from __future__ import annotations

from dataclasses import dataclass

PLATFORMS = ("host", "arduino")


@dataclass(frozen=True)
class Target:
    """A build of the C library.

    Parameters
    ----------
    platform : {"host", "arduino"}
        ``host``: ``fh_real`` is double, for the host's C compiler; ``arduino``: float, for avr-gcc.
    approx_trig : bool, default False
        sin/cos of the joint angles by polynomials with proven error bounds (``numeric.approx``), as SX
        operations or, with ``fixed_point``, as calls to ``fh_sincos``. Arduino only.
    fast_float : bool, default False
        Float multiplies, adds, reciprocals, square roots and compares through the library's assembly
        routines (``codegen/templates/fh_*.S``). Arduino only, with ``approx_trig``.
    fixed_point : bool, default False
        sin/cos of the joint angles by the fixed-point assembly ``fh_sincos`` (``fixed_trig``) where the
        angles' domain fits its Q1.23 scheme (else the polynomials stay float operations). Needs
        ``fast_float``.
    """

    platform: str = "host"
    approx_trig: bool = False
    fast_float: bool = False
    fixed_point: bool = False

    def __post_init__(self):
        if self.platform not in PLATFORMS:
            raise ValueError(f"target platform {self.platform!r}: must be one of {', '.join(PLATFORMS)}")
        if self.platform == "host" and (self.approx_trig or self.fast_float or self.fixed_point):
            raise ValueError("the host build has neither polynomial sin/cos nor the AVR float routines")
        if self.fast_float and not self.approx_trig:
            raise ValueError("the AVR float routines come with the polynomial sin/cos (approx_trig)")
        if self.fixed_point and not self.fast_float:
            raise ValueError("the fixed-point fh_sincos comes with the AVR float routines (fast_float)")

    @property
    def arduino(self) -> bool:
        """True for the Arduino (AVR) build."""
        return self.platform == "arduino"

    @property
    def real(self) -> str:
        """The C type of ``fh_real``: ``double`` on the host, ``float`` on the Arduino."""
        return "float" if self.arduino else "double"

    @property
    def header(self) -> str:
        """The public header's file name."""
        return "FlyingHand.h" if self.arduino else "flyinghand.h"

    @property
    def guard(self) -> str:
        """The public header's include guard."""
        return "FLYINGHAND_ARDUINO_H" if self.arduino else "FLYINGHAND_H"

    @property
    def catalogue(self) -> str:
        """The catalogue's target whose functions the library holds (``catalogue.entries``)."""
        return self.platform


HOST = Target("host")
ARDUINO = Target("arduino", approx_trig=True, fast_float=True, fixed_point=True)
ARDUINO_LIBFLOAT = Target("arduino", approx_trig=True)
ARDUINO_LIBM = Target("arduino")
