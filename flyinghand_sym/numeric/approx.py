"""Polynomial sin/cos for the embedded target, with a proven error bound.

On the ATmega2560 a float ``sin`` costs about 1755 cycles and ``cos`` 1827 (about 12 multiplies
each). For joint angles, whose range is known (the joint stops plus a margin), an odd polynomial for sin
and an even one for cos sharing x^2 cost 18 float operations for both. The coefficients are Chebyshev
interpolants of sin(sqrt t)/sqrt t and cos(sqrt t) in t = x^2 on [0, h^2] (near minimax), and the error
bound is rigorous: the error e(x) is sampled on a grid of spacing dx and bounded between samples by
|e| <= max_i |e(x_i)| + dx/2 * (max_i |e'(x_i)| + dx/2 * sup |e''|), sup |e''| <= sum_k |c_k| k (k-1) h^(k-2) + 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np
import sympy as sp
from numpy.polynomial import chebyshev as C

from ..status import KinStatus
from .bridge import translate

SIN_TERMS = 5  # x, x^3, ..., x^9
COS_TERMS = 5  # 1, x^2, ..., x^8


@dataclass(frozen=True)
class SinCosPoly:
    """The polynomials for sin and cos on [-h, h] (rad) with their proven error bounds (``sincos_poly``)."""
    half_width: float  # the polynomials hold on [-h, h] (rad)
    sin_coef: tuple  # c1, c3, c5, ...: sin x ~ x (c1 + c3 x^2 + ...)
    cos_coef: tuple  # d0, d2, d4, ...: cos x ~ d0 + d2 x^2 + ...
    sin_bound: float  # proven max |poly - sin| on [-h, h]
    cos_bound: float

    def sin(self, x):
        t = np.asarray(x, float) ** 2
        return np.asarray(x, float) * np.polynomial.polynomial.polyval(t, self.sin_coef)

    def cos(self, x):
        return np.polynomial.polynomial.polyval(np.asarray(x, float) ** 2, self.cos_coef)


def _fit(f, h: float, n: int) -> np.ndarray:
    """Power-basis coefficients (in t = x^2) of the degree n-1 Chebyshev interpolant of f on [0, h^2]."""
    cheb = C.Chebyshev.interpolate(f, n - 1, domain=[0.0, h * h])
    return cheb.convert(kind=np.polynomial.Polynomial).coef


def _bound(err, derr, coef_x: np.ndarray, h: float, samples: int = 400001) -> float:
    x = np.linspace(-h, h, samples)
    dx = x[1] - x[0]
    k = np.arange(coef_x.size)
    d2 = float(np.sum(np.abs(coef_x) * k * np.maximum(k - 1, 0) * h ** np.maximum(k - 2, 0))) + 1.0
    return float(np.max(np.abs(err(x))) + dx / 2 * (np.max(np.abs(derr(x))) + dx / 2 * d2))


@cache
def sincos_poly(half_width: float) -> SinCosPoly:
    """The polynomials for sin and cos on [-half_width, half_width] with their proven error bounds (cached).

    Parameters
    ----------
    half_width : float
        h (rad), in (0, 3.2].

    Returns
    -------
    SinCosPoly
        The coefficients and the bounds max |poly - sin|, max |poly - cos| (-).
    """
    h = float(half_width)
    if not 0 < h <= 3.2:
        raise ValueError(f"polynomial sin/cos half width {h} rad outside (0, 3.2]")
    with np.errstate(invalid="ignore", divide="ignore"):
        s = _fit(lambda t: np.where(t > 0, np.sin(np.sqrt(t)) / np.sqrt(np.where(t > 0, t, 1)), 1.0), h, SIN_TERMS)
    c = _fit(lambda t: np.cos(np.sqrt(t)), h, COS_TERMS)
    P = np.polynomial.polynomial
    sx = np.zeros(2 * SIN_TERMS)
    sx[1::2] = s
    cx = np.zeros(2 * COS_TERMS - 1)
    cx[0::2] = c
    ds, dc = P.polyder(sx), P.polyder(cx)
    sb = _bound(lambda x: P.polyval(x, sx) - np.sin(x), lambda x: P.polyval(x, ds) - np.cos(x), sx, h)
    cb = _bound(lambda x: P.polyval(x, cx) - np.cos(x), lambda x: P.polyval(x, dc) + np.sin(x), cx, h)
    return SinCosPoly(h, tuple(float(v) for v in s), tuple(float(v) for v in c), sb, cb)


def horner(t, coef, scale: float = 1.0):
    """scale * sum coef_k t^k by Horner (works on CasADi SX and floats).

    Parameters
    ----------
    t : float or casadi.SX
        The variable (x^2 for sin/cos).
    coef : sequence of float
        c_0, c_1, ...
    scale : float, default 1.0
        A factor folded into the coefficients.

    Returns
    -------
    float or casadi.SX
        The polynomial's value.
    """
    out = coef[-1] * scale
    for a in reversed(coef[:-1]):
        out = out * t + a * scale
    return out


@dataclass(frozen=True)
class EmbeddedTrig:
    """The embedded build's rewrite, injected into ``numeric.bridge.translate`` by codegen.

    Sin and cos of the input named in a function's ``angle_domain`` become the polynomials of
    ``sincos_poly`` on that domain, and its ``status`` output reports ``KinStatus.ANGLE_DOMAIN`` for an
    angle outside the domain. With ``calls`` they stay sin/cos calls of the angle itself, each standing
    for ``scale`` sin (cos), for the C pass that routes them through fh_sincos (the same polynomials in
    fixed point, which returns them scaled).

    Attributes
    ----------
    calls : bool
        Keep sin/cos as calls (the fixed-point fh_sincos build).
    scale : float
        The factor such a call stands for (-).
    """

    calls: bool = False
    scale: float = 1.0

    def bind(self, sf, sx_in):
        """The rewrite of one function (None when it has no angle domain)."""
        if sf.angle_domain is None:
            return None
        return _BoundTrig(self, sf, sx_in)


class _BoundTrig:
    """EmbeddedTrig bound to one function: its polynomials, its angles and the scales they appear with."""

    def __init__(self, rw: EmbeddedTrig, sf, sx_in):
        port_name, lo, hi = sf.angle_domain
        self.rw, self.poly = rw, sincos_poly(max(abs(lo), abs(hi)))
        self.angles = set(sf.input(port_name).value)
        x = sx_in[[p.name for p in sf.inputs].index(port_name)]
        self.outside = ca.logic_or(ca.mmin(x) < lo, ca.mmax(x) > hi)
        self.scales: set = set()
        self._x2: dict = {}

    def applies(self, e) -> bool:
        return isinstance(e, (sp.sin, sp.cos)) and e.args[0] in self.angles

    def __call__(self, tr, e, factor: float = 1.0):
        x = tr(e.args[0])
        self.scales.add(factor)
        if self.rw.calls:
            y = ca.sin(x) if isinstance(e, sp.sin) else ca.cos(x)
            f = factor / self.rw.scale
            return y if f == 1.0 else f * y
        if e.args[0] not in self._x2:
            self._x2[e.args[0]] = x * x
        t = self._x2[e.args[0]]
        if isinstance(e, sp.sin):
            return x * horner(t, self.poly.sin_coef, factor)
        return horner(t, self.poly.cos_coef, factor)

    def output(self, port, out):
        if port.name == "status":
            return ca.if_else(self.outside, float(KinStatus.ANGLE_DOMAIN.value), out)
        return out


def angle_trig_scales(sf) -> set:
    """The constant factors that multiply sin/cos of a function's joint angles (1.0 for a bare one).

    Parameters
    ----------
    sf : SymbolicFunction
        The function.

    Returns
    -------
    set of float
        Empty without an angle domain.
    """
    if sf.angle_domain is None:
        return set()
    rec = _Recording(EmbeddedTrig(calls=True))
    translate(sf, rec)
    return set(rec.bound.scales)


class _Recording:
    """A rewrite that keeps the bound rewrite of the one function it was bound to."""

    def __init__(self, rw: EmbeddedTrig):
        self.rw, self.bound = rw, None

    def bind(self, sf, sx_in):
        self.bound = self.rw.bind(sf, sx_in)
        return self.bound
