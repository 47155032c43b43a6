"""fh_sincos: sin and cos of a joint angle in one AVR assembly routine, evaluated in fixed point.

As float operations the polynomials of :mod:`.approx` cost about 1,750 AVR cycles per angle (a square
and eight fused multiply-adds). Their range is known, so here they run on 24-bit integers:

* u = x^2 / 4^s in Q0.24 (s the least integer with h < 2^s): the top 24 bits of the squared mantissa,
  shifted by the exponent (the dropped m0^2 and the two floors: |u' - u| < 2.004 * 2^-24);
* each polynomial P(u) = sum_k (-1)^k b_k u^k (b_k = |c_k| 4^(s k), c_k of :mod:`.approx`) by the
  alternating Horner scheme a_n = b_n, a_k = b_k - u a_(k+1), with a_1..a_n scaled by 2^-sigma
  (sigma the least that keeps them below 2; the last step's product is shifted back), every a_k in
  Q1.23 unsigned: the generator checks that 0 < a_k < 2 for k >= 1 on the whole domain (and a_0 > 0
  for sin), so no step overflows; a product keeps the top 24 of its 48 bits, rounded (the dropped
  a0 u0 < 2^16: |error| < 0.504 * 2^-23);
* cos = a_0 (signed: the last step may cross zero), exact as a float; sin = x a_0, truncated to 24 bits
  after normalising;
* a scale L = lam 2^eps (lam in (1/2, 1]) that every use of the angles' sin and cos shares (the upper
  arm length: the kernels only need L_a sin and L_a cos) is folded in: lam into the b_k, eps into the
  exponents, so the kernels need no multiply for it.

The error bound is proven by propagating those per-step bounds through the scheme
(|E_k| <= |dB_k| + u_max |E_(k+1)| + |u' - u| max|a_(k+1)| + 0.504 * 2^-23, times 2^sigma into the
last step; the a_k bounded on a grid with a Lipschitz margin) and adding the polynomial's own bound.
``FixedSinCos.model`` reproduces the routine bit for bit (tests/test_avr.py runs both in simavr). The
routine is generated per parameter set: its constants depend on the joint stops and on L.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from ..numeric.approx import sincos_poly
from .render import render

FRAC = 23          # a_k in Q1.23
U_FRAC = 24        # u in Q0.24
STEP_ERR = 0.504 * 2.0 ** -FRAC    # one rounded product: 1/2 ulp + the dropped a0 u0 (< 2^16 of 2^47)
U_ERR = 2.004 * 2.0 ** -U_FRAC     # u: the floor of the square's top bits, m0^2 dropped, the shift's floor
SIN_ROUND = 1.02 * 2.0 ** -FRAC    # x a_0 truncated to 24 bits (relative)


@dataclass(frozen=True)
class FixedSinCos:
    """The fixed-point sin/cos routine for one angle domain and scale: its scheme, coefficients and proven
    error bounds, and its assembly (``assembly()``).
    """
    half_width: float
    s: int                  # u = x^2 / 4^s
    cos_b: tuple            # b_0, b_1 2^-sigma, ..., b_n 2^-sigma as Q1.23 integers (signs alternate)
    sin_b: tuple
    cos_shift: int          # sigma of each polynomial
    sin_shift: int
    cos_bound: float        # proven max |fh_sincos cos - L cos| on [-h, h]
    sin_bound: float
    u_max: float
    scale: float = 1.0      # L: the routine returns L sin x and L cos x (L = lam 2^eps, lam in (1/2, 1])
    eps: int = 0

    def model(self, x) -> tuple[np.ndarray, np.ndarray]:
        """The routine bit for bit on float32 inputs of [-h, h] (and 0): (L sin, L cos) as float32."""
        x = np.asarray(x, np.float32).reshape(-1)
        bits = x.view(np.uint32).astype(np.int64)
        e = (bits >> 23) & 0xFF
        m = (bits & 0x7FFFFF) | 0x800000
        m0, m1, m2 = m & 0xFF, (m >> 8) & 0xFF, m >> 16
        cross = (m1 * m0) + ((m2 * m0) << 8) + ((m2 * m1) << 16)
        sq = (cross << 1) + ((m1 * m1) << 8) + ((m2 * m2) << 24)     # (m^2 - m0^2) / 2^8
        t = sq >> 16                                                  # top 24 bits of m^2 (m0^2 dropped)
        k = 126 + self.s - e
        u = np.where(k >= 12, 0, t >> np.clip(2 * k, 0, 62))
        u = np.where(e >= 127 + self.s, 0xFFFFFF, u)

        def horner(b, shift):
            a = np.full_like(u, b[-1])
            for k in range(len(b) - 2, -1, -1):
                a = b[k] - _mul_hi_rounded(a, u, shift if k == 0 else 0)
            return a
        c = horner(self.cos_b, self.cos_shift)
        ps = horner(self.sin_b, self.sin_shift)
        cos = np.where(c < 0, -1.0, 1.0) * np.abs(c).astype(np.float64) * 2.0 ** (self.eps - FRAC)
        q = m * ps - (m & 0xFF) * (ps & 0xFF)    # < 2^47, a multiple of 2^8
        k = 48 - np.frexp(np.maximum(q, 1).astype(np.float64))[1]   # the shifts that set bit 47
        ex = e + 1 + self.eps - k
        r = (q << k) >> 24
        sin = np.where(x < 0, -1.0, 1.0) * r.astype(np.float64) * 2.0 ** (ex.astype(np.float64) - 150)
        tiny = e < max(1, -self.eps)   # zero, subnormal, or L sin x below the smallest normal (the zero path)
        sin = np.where(tiny | (ex <= 0) | (q <= 0), np.copysign(0.0, x), sin)
        cos = np.where(tiny, self.cos_at_zero, cos)
        return sin.astype(np.float32), cos.astype(np.float32)

    @property
    def cos_at_zero(self) -> float:
        return float(np.float32(self.cos_b[0] * 2.0 ** (self.eps - FRAC)))

    def assembly(self) -> str:
        return _assembly(self)


def _mul_hi_rounded(a, u, shift: int = 0):
    """floor((a u - a0 u0) 2^shift / 2^24 + 1/2) for 24-bit a, u, as the routine's products compute it."""
    a0, u0 = a & 0xFF, u & 0xFF
    return (((a * u - a0 * u0) << shift) + (1 << 23)) >> 24


def _alternating(coef, scale: float) -> list[float]:
    b = [float(c) * scale ** k for k, c in enumerate(coef)]
    for k, v in enumerate(b):
        if (v > 0) != (k % 2 == 0):
            raise ValueError(f"fh_sincos: coefficient {k} ({v:+.3e}) breaks the alternating signs")
    return [abs(v) for v in b]


def _scheme_bound(b: list[float], B: list[int], shift: int, u_max: float) -> tuple[float, float, float, float]:
    """For the fixed-point scheme on u in [0, u_max] (module doc): (proven max |a_0' - P(u)|, and the least
    and the largest that a_1..a_n (scaled by 2^-shift) and then a_0 can take as computed: their exact
    ranges, margins and error bounds included)."""
    grid = np.linspace(0.0, u_max, 200001)
    du = grid[1] - grid[0]
    scaled = [b[0]] + [v * 2.0 ** -shift for v in b[1:]]
    a = np.full_like(grid, scaled[-1])
    amax, slope = scaled[-1], 0.0                   # max |a_(k+1)|, sup |d a_(k+1) / du|
    err = abs(B[-1] * 2.0 ** -FRAC - scaled[-1])    # |a_(k+1)' - a_(k+1)|
    lo_all, hi_all = scaled[-1] - err, scaled[-1] + err
    for k in range(len(b) - 2, -1, -1):
        f = 2.0 ** shift if k == 0 else 1.0
        err = abs(B[k] * 2.0 ** -FRAC - scaled[k]) + f * (u_max * err + U_ERR * amax) + STEP_ERR
        slope = f * (amax + u_max * slope)          # a_k = b_k - f u a_(k+1)
        a = scaled[k] - f * grid * a
        margin = du / 2 * slope                     # the grid misses an extremum by at most this
        lo, hi = float(np.min(a)) - margin - err, float(np.max(a)) + margin + err
        amax = max(abs(lo), abs(hi))
        if k >= 1:
            lo_all, hi_all = min(lo_all, lo), max(hi_all, hi)
    return err, lo_all, hi_all, lo, hi


def _scheme(b: list[float], u_max: float, name: str, positive: bool):
    """The least shift sigma that keeps every step inside Q1.23 on the domain: (B, sigma, bound)."""
    top = 2.0 - 2.0 ** -FRAC
    for shift in range(0, 6):
        B = [int(round(b[0] * 2 ** FRAC))] + [int(round(v * 2.0 ** (FRAC - shift))) for v in b[1:]]
        err, lo, hi, lo0, hi0 = _scheme_bound(b, B, shift, u_max)
        if lo > 0.0 and hi < top and (lo0 > 0.0 or not positive) and max(abs(lo0), abs(hi0)) < top:
            return B, shift, err
    raise ValueError(f"fh_sincos: no {name} scaling keeps the Horner steps inside Q1.23 on u in [0, {u_max:.4f}] "
                     "(the joint range is too wide for the fixed-point routine)")


SCALE_RANGE = (2.0 ** -60, 2.0 ** 60)


@cache
def fixed_sincos(half_width: float, scale: float = 1.0) -> FixedSinCos:
    """The routine for angles of [-half_width, half_width] returning scale * (sin, cos) (scale folded
    into the coefficients and the exponents: no multiply).

    Parameters
    ----------
    half_width : float
        The angles' half width (rad).
    scale : float, default 1.0
        L (-), within SCALE_RANGE.

    Returns
    -------
    FixedSinCos
        The scheme, its coefficients and its proven error bounds (cached).
    """
    if not SCALE_RANGE[0] <= scale <= SCALE_RANGE[1]:
        raise ValueError(f"fh_sincos: scale {scale} outside [{SCALE_RANGE[0]:.1e}, {SCALE_RANGE[1]:.1e}]")
    poly = sincos_poly(half_width)
    h = poly.half_width
    s = 0
    while h >= 2.0 ** s:
        s += 1
    eps = int(np.ceil(np.log2(scale)))
    lam = scale / 2.0 ** eps                      # in (1/2, 1]
    if lam <= 0.5:
        eps, lam = eps - 1, lam * 2
    u_max = h * h / 4.0 ** s
    Bc, sc, ec = _scheme([lam * b for b in _alternating(poly.cos_coef, 4.0 ** s)], u_max, "cos", False)
    Bs, ss, es = _scheme([lam * b for b in _alternating(poly.sin_coef, 4.0 ** s)], u_max, "sin", True)
    return FixedSinCos(h, s, tuple(Bc), tuple(Bs), sc, ss, scale * poly.cos_bound + 2.0 ** eps * ec,
                       scale * (poly.sin_bound + SIN_ROUND) + 2.0 ** eps * h * es, u_max, scale, eps)


# ---------------------------------------------------------------------------------------------- asm
@dataclass(frozen=True)
class SinCosContext:
    """What ``templates/fh_sincos.S.j2`` reads: the routine's constants."""

    h: float  # rad, the angles' half width
    sb: float  # the proven bound of L sin
    cb: float  # of L cos
    lim: float  # rad, where the routine's range reduction ends
    s: int  # the halvings of the argument
    L: float  # the folded scale
    sin_exp: int  # the exponent of L sin's result as it stands
    cos_exp: int  # of L cos's
    sin_min_e: int  # the biased exponent below which x returns (+-0, L cos 0)
    z0: str  # L cos 0 as a float's four bytes (low to high)
    z1: str
    z2: str
    z3: str
    cos_b: tuple  # the cos polynomial's Q-coefficients (Horner, from the constant)
    cos_shift: int  # its last step's shift
    sin_b: tuple  # the sin polynomial's
    sin_shift: int


def _assembly(f: FixedSinCos) -> str:
    z = int(np.float32(f.cos_at_zero).view(np.uint32))
    return render("fh_sincos.S.j2", SinCosContext(
        h=f.half_width, sb=f.sin_bound, cb=f.cos_bound, lim=2.0 ** f.s, s=f.s, L=f.scale, sin_exp=1 + f.eps,
        cos_exp=127 + f.eps, sin_min_e=max(1, 1 - (1 + f.eps)), z0=f"0x{z & 0xFF:02X}", z1=f"0x{(z >> 8) & 0xFF:02X}",
        z2=f"0x{(z >> 16) & 0xFF:02X}", z3=f"0x{z >> 24:02X}", cos_b=tuple(f.cos_b), cos_shift=f.cos_shift,
        sin_b=tuple(f.sin_b), sin_shift=f.sin_shift))
