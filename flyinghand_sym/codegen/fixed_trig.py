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
from functools import lru_cache

import numpy as np

from ..numeric.approx import sincos_poly

FRAC = 23          # a_k in Q1.23
U_FRAC = 24        # u in Q0.24
STEP_ERR = 0.504 * 2.0 ** -FRAC    # one rounded product: 1/2 ulp + the dropped a0 u0 (< 2^16 of 2^47)
U_ERR = 2.004 * 2.0 ** -U_FRAC     # u: the floor of the square's top bits, m0^2 dropped, the shift's floor
SIN_ROUND = 1.02 * 2.0 ** -FRAC    # x a_0 truncated to 24 bits (relative)


@dataclass(frozen=True)
class FixedSinCos:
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


@lru_cache(maxsize=None)
def fixed_sincos(half_width: float, scale: float = 1.0) -> FixedSinCos:
    """The routine for angles of [-half_width, half_width] returning scale * (sin, cos) (scale folded
    into the coefficients and the exponents: no multiply)."""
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
_HEAD = """/* fh_sincos: L sin x and L cos x (L = {L:.9g}) for a joint angle x of [-{h:.6g}, {h:.6g}] rad in fixed point
 * (codegen/fixed_trig.py)
 * float x in r25:r22 -> {{float s; float c;}} in r21:r18 (sin) and r25:r22 (cos), avr-gcc's ABI for an
 * 8-byte struct. Proven |error|: L sin < {sb:.2e}, L cos < {cb:.2e}. x = 0, subnormal or below
 * 2^({sin_min_e} - 127) (where the exponent of L sin x would not reach the normal range): (+-0, L cos 0);
 * infinite or NaN: (NaN, NaN); |x| >= {lim:g} gives finite values (outside the joint stops the public
 * wrappers report the angle-domain status). Clobbers r0, r18-r27, r30, r31, clears r1; saves r2-r9.
 * Registers: m r24:r22, exponent r25, sign T; u r4:r2; zero r5; cos r8:r6 (sign r9); Horner a r20:r18;
 * products r31:r30:r27:r26:r21. */

#include "fh_mul24.inc"

        /* a = b - round(2^sigma a u) (Q1.23; sigma > 0 only in the last step); carry set if negative */
        .macro HSTEP sigma, b0, b1, b2
        MUL24HI r5, r18, r19, r20, r2, r3, r4
        .rept \\sigma
        lsl r21
        rol r26
        rol r27
        rol r30
        rol r31
        .endr
        lsl r26                 ; carry = the rounding bit
        ldi r18, \\b0
        ldi r19, \\b1
        ldi r20, \\b2
        sbc r18, r27
        sbc r19, r30
        sbc r20, r31
        .endm

        .macro HORNER0 b0, b1, b2
        ldi r18, \\b0
        ldi r19, \\b1
        ldi r20, \\b2
        .endm

        .section .text.fh_sincos,"ax",@progbits
        .global fh_sincos
        .type fh_sincos, @function
fh_sincos:
        push r2
        push r3
        push r4
        push r5
        push r6
        push r7
        push r8
        push r9
        clr r5
        bst r25, 7              ; T = sign of x
        lsl r24
        rol r25                 ; r25 = biased exponent
        sec
        ror r24                 ; r24:r22 = mantissa with its hidden bit
        cpi r25, 0xFF
        brne 1f
        rjmp .Lsc_nan
1:      cpi r25, {sin_min_e}
        brsh 2f
        rjmp .Lsc_zero          ; zero, subnormal, or so small that L sin x is below the smallest normal
2:      mul r23, r22            ; the square's cross terms m1 m0 + m2 m0 2^8 + m2 m1 2^16 ...
        movw r26, r0
        clr r30
        clr r31
        clr r21
        mul r24, r22
        add r27, r0
        adc r30, r1
        mul r24, r23
        add r30, r0
        adc r31, r1
        lsl r26                 ; ... doubled
        rol r27
        rol r30
        rol r31
        rol r21
        mul r23, r23            ; + m1^2 2^16 + m2^2 2^32 (m0^2 dropped)
        add r27, r0
        adc r30, r1
        adc r31, r5
        adc r21, r5
        mul r24, r24
        add r31, r0
        adc r21, r1             ; the top 24 bits of m^2: r21:r31:r30
        cpi r25, 127 + {s}
        brlo 3f
        ldi r26, 0xFF           ; |x| >= 2^s: u saturates (outside the joint stops)
        mov r2, r26
        mov r3, r26
        mov r4, r26
        rjmp 6f
3:      ldi r26, 126 + {s}
        sub r26, r25            ; k = 126 + s - e >= 0: u = top >> 2k
        cpi r26, 12
        brlo 4f
        clr r2
        clr r3
        clr r4
        rjmp 6f
4:      lsl r26
5:      cpi r26, 8
        brlo 51f
        mov r30, r31            ; by a byte
        mov r31, r21
        clr r21
        subi r26, 8
        rjmp 5b
51:     tst r26
        breq 53f
52:     lsr r21
        ror r31
        ror r30
        dec r26
        brne 52b
53:     mov r2, r30
        mov r3, r31
        mov r4, r21
6:
{cos_steps}
        clr r9
        brcc 7f
        com r20                 ; cos < 0: its magnitude, sign in r9
        com r19
        neg r18
        sbci r19, 0xFF
        sbci r20, 0xFF
        inc r9
7:      movw r6, r18
        mov r8, r20
{sin_steps}
        MUL24HI r5, r22, r23, r24, r18, r19, r20   ; sin = m a_0: 2^24 (m a_0 - m0 a0) / 2^48
        subi r25, -({sin_exp})           ; its exponent as it stands (r31 bit 7 clear: m a_0 < 2^47)
8:      lsl r21                 ; normalise: one place up, exponent - 1
        rol r26
        rol r27
        rol r30
        rol r31
        dec r25
        breq 81f
        sbrs r31, 7
        rjmp 8b
        rjmp 82f
81:     clr r31                 ; underflow: +-0
        clr r30
        clr r27
82:     mov r21, r25
8:      lsl r31                 ; pack sin into r21:r18
        lsr r21
        ror r31
        bld r21, 7
        mov r20, r31
        mov r19, r30
        mov r18, r27
        mov r22, r6             ; cos from r8:r6 (Q1.23) and r9
        mov r23, r7
        mov r24, r8
        ldi r25, {cos_exp}
        mov r0, r22
        or r0, r23
        or r0, r24
        breq 12f
9:      tst r24
        brne 10f
        mov r24, r23            ; normalise by a byte
        mov r23, r22
        clr r22
        subi r25, 8
        rjmp 9b
10:     sbrc r24, 7
        rjmp 11f
        lsl r22
        rol r23
        rol r24
        dec r25
        rjmp 10b
11:     lsl r24
        lsr r25
        ror r24
        sbrc r9, 0
        ori r25, 0x80
        rjmp .Lsc_out
12:     clr r25                 ; cos = +0
        rjmp .Lsc_out
.Lsc_zero:
        clr r18                 ; x = 0 or subnormal: sin = +-0, cos as at u = 0
        clr r19
        clr r20
        clr r21
        bld r21, 7
        ldi r25, {z3}
        ldi r24, {z2}
        ldi r23, {z1}
        ldi r22, {z0}
        rjmp .Lsc_out
.Lsc_nan:
        ldi r25, 0x7F           ; infinite or NaN: NaN, NaN
        ldi r24, 0xC0
        clr r23
        clr r22
        movw r18, r22
        movw r20, r24
.Lsc_out:
        pop r9
        pop r8
        pop r7
        pop r6
        pop r5
        pop r4
        pop r3
        pop r2
        clr r1
        ret
        .size fh_sincos, .-fh_sincos
"""


def _steps(b: tuple, shift: int) -> str:
    def args(v):
        return f"0x{v & 0xFF:02X}, 0x{(v >> 8) & 0xFF:02X}, 0x{(v >> 16) & 0xFF:02X}"
    out = [f"        HORNER0 {args(b[-1])}"]
    out += [f"        HSTEP 0, {args(v)}" for v in reversed(b[1:-1])]
    out.append(f"        HSTEP {shift}, {args(b[0])}")
    return "\n".join(out)


def _assembly(f: FixedSinCos) -> str:
    z = int(np.float32(f.cos_at_zero).view(np.uint32))
    return _HEAD.format(h=f.half_width, sb=f.sin_bound, cb=f.cos_bound, lim=2.0 ** f.s, s=f.s, L=f.scale,
                        sin_exp=1 + f.eps, cos_exp=127 + f.eps, sin_min_e=max(1, 1 - (1 + f.eps)),
                        z0=f"0x{z & 0xFF:02X}", z1=f"0x{(z >> 8) & 0xFF:02X}", z2=f"0x{(z >> 16) & 0xFF:02X}",
                        z3=f"0x{z >> 24:02X}",
                        cos_steps=_steps(f.cos_b, f.cos_shift), sin_steps=_steps(f.sin_b, f.sin_shift))
