"""The seed table and the bit-exact model of ``fh_fsqrt`` (templates/fh_fsqrt.S.j2, its table rendered from
``sqrt_tables``), and its error bound.

The mantissa path: the radicand M in [1, 4) (Q2.22: m, or 2 m for an odd unbiased exponent) gets a
seed y0 of 1 / sqrt(M) (Q1.15) by linear interpolation in a 96-entry table over M's top 7 bits (an
8-bit offset within the interval), then one Goldschmidt step: g0 = M y0, r = 1/2 - g0 y0 / 2,
g1 = g0 (1 + r) (Q1.23), clipped to [1, 2). Every intermediate is an integer; ``model`` reproduces the
routine bit for bit, and evaluating it on every one of the 2^24 mantissas of both exponent parities
(``max_error_ulp``) bounds the error: below 2.3 units in the last place (tests/test_avr.py checks the
routine against the model in simavr and the bound on all mantissas).
"""

from __future__ import annotations

from functools import cache

import numpy as np

N_SEED = 96          # intervals of width 1/32 over M in [1, 4)
FIRST = 32           # the first interval's index: M's top 7 bits (M_i >> 17) run over 32 .. 127


@cache
def sqrt_tables() -> tuple[np.ndarray, np.ndarray]:
    """(A, B): y0 = A - (B delta) >> 8 on interval j (A in Q1.15, B the drop over the interval). The
    minimax line of the convex 1/sqrt on each interval (the chord lowered by half its sag); 1 exactly
    at M = 1, and on the last interval the line below the function (by its sag and the 8-bit offset's
    truncation) so that g0 = M y0 stays below 2.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        A (Q1.15) and B per interval of the seed table.
    """
    f = lambda x: 1.0 / np.sqrt(x)  # noqa: E731
    A, B = np.zeros(N_SEED, np.int64), np.zeros(N_SEED, np.int64)
    for k in range(N_SEED):
        a, b = (FIRST + k) / 32.0, (FIRST + k + 1) / 32.0
        s = (f(b) - f(a)) / (b - a)
        x = (-2.0 * s) ** (-2.0 / 3.0)          # where the slope of 1/sqrt equals the chord's
        sag = f(a) + s * (x - a) - f(x)
        A[k] = round((f(a) - sag / 2) * 2 ** 15)
        B[k] = round(-s * (b - a) * 2 ** 15)
        if k == N_SEED - 1:
            A[k] = int(np.floor((f(a) - sag) * 2 ** 15)) - int(np.ceil(B[k] / 256)) - 1
    A[0] = 2 ** 15
    return A, B


def sqrt_table_rows(per_row: int = 4) -> tuple[tuple[str, ...], ...]:
    """The seed table as ``fh_fsqrt.S`` holds it: per interval A then B, each 16 bits little-endian, as
    ``0x..`` bytes, ``per_row`` intervals a ``.byte`` line.

    Parameters
    ----------
    per_row : int, default 4
        Intervals per row.

    Returns
    -------
    tuple of tuple of str
        The rows' bytes.
    """
    A, B = sqrt_tables()
    flat = [f"0x{(int(v) >> s) & 0xFF:02X}" for a, b in zip(A, B) for v in (a, b) for s in (0, 8)]
    n = 4 * per_row
    return tuple(tuple(flat[i:i + n]) for i in range(0, len(flat), n))


def seed(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(y0, g0 = M y0) for radicands M (Q2.22 integers in [2^22, 2^24)): y0 in Q1.15, g0 in Q1.23.

    Parameters
    ----------
    M : numpy.ndarray
        Radicands (Q2.22 integers).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        y0 and g0.
    """
    A, B = sqrt_tables()
    M = np.asarray(M, np.int64)
    j = (M >> 17) - FIRST
    y0 = A[j] - ((B[j] * ((M >> 9) & 0xFF)) >> 8)
    return y0, (M * y0) >> 14


def model(M: np.ndarray) -> np.ndarray:
    """The result mantissa (Q1.23, hidden bit included) for radicands M (Q2.22 integers in [2^22, 2^24)).

    Parameters
    ----------
    M : numpy.ndarray
        Radicands (Q2.22 integers).

    Returns
    -------
    numpy.ndarray
        The mantissas fh_fsqrt.S returns, bit for bit.
    """
    y0, g0 = seed(M)
    r = (1 << 23) - ((g0 * y0) >> 15)
    g1 = g0 + ((g0 * r) >> 24)
    return np.clip(g1, 1 << 23, (1 << 24) - 1)


def radicand(m: np.ndarray, odd_exponent: bool) -> np.ndarray:
    """M (Q2.22) from the mantissa m (Q1.23 with its hidden bit): m for an odd biased exponent (an even
    unbiased one), its low bit dropped, else 2 m.

    Parameters
    ----------
    m : numpy.ndarray
        Mantissas (Q1.23 integers with the hidden bit).
    odd_exponent : bool
        The biased exponent is odd.

    Returns
    -------
    numpy.ndarray
        M (Q2.22).
    """
    m = np.asarray(m, np.int64)
    return m >> 1 if odd_exponent else m


def max_error_ulp() -> float:
    """The largest |error| of the result over every mantissa and both exponent parities, in units in the
    last place of the result (2^-23 of a mantissa in [1, 2)).

    Returns
    -------
    float
        The bound (ulp), measured over all 2^24 cases.
    """
    worst = 0.0
    for odd in (True, False):
        for lo in range(1 << 23, 1 << 24, 1 << 21):
            m = np.arange(lo, lo + (1 << 21), dtype=np.int64)
            exact = np.sqrt(m / 2.0 ** 23 * (1.0 if odd else 2.0)) * 2 ** 23
            worst = max(worst, float(np.max(np.abs(model(radicand(m, odd)) - exact))))
    return worst
