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
from functools import lru_cache

import numpy as np
from numpy.polynomial import chebyshev as C

SIN_TERMS = 5  # x, x^3, ..., x^9
COS_TERMS = 5  # 1, x^2, ..., x^8


@dataclass(frozen=True)
class SinCosPoly:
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


@lru_cache(maxsize=None)
def sincos_poly(half_width: float) -> SinCosPoly:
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
    """scale * sum coef_k t^k by Horner (works on CasADi SX and floats)."""
    out = coef[-1] * scale
    for a in reversed(coef[:-1]):
        out = out * t + a * scale
    return out
