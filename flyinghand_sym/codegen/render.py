"""codegen's templates (``codegen/templates/``) and the filters their C reads numbers through.

Every generated sketch, the link's C, the library's README and the bench sources are Jinja2 templates
rendered from a typed context (``flyinghand_sym.templating``). The filters:

- ``c_float``: a float literal for C (``1.0f``, ``2.5e-07f``), the value's shortest round-trip repr;
- ``c_floats``: a brace list of them (``{0.0f, 0.12f}``); ``c_list`` one of integers (``{2, 3, 5}``);
- ``float_keys``: a (lo, hi) pair as the link's float keys, ``{lo_keyL, hi_keyL}`` (``link_c.float_key``).
"""

from __future__ import annotations

import numpy as np

from ..templating import renderer

FLT_MAX = float(np.finfo(np.float32).max)


def float_key(v: float) -> int:
    """The float32 nearest v as the integer its bits are in sign-magnitude order (``fh_link_out``'s): for
    finite floats, key(x) <= key(y) exactly when x <= y, with -0 and +0 both 0.

    Parameters
    ----------
    v : float
        The bound.

    Returns
    -------
    int
        Its key.
    """
    bits = int(np.float32(v).view(np.uint32))
    return -(bits & 0x7FFFFFFF) if bits & 0x80000000 else bits


def c_float(x: float) -> str:
    """A float literal of x for C (``1.0f``, ``2.5e-07f``).

    Parameters
    ----------
    x : float
        The value.

    Returns
    -------
    str
        C.
    """
    s = repr(float(x))
    if "e" not in s and "." not in s:
        s += ".0"
    return s + "f"


def c_floats(xs) -> str:
    """A brace list of float literals (``{0.0f, 0.12f}``).

    Parameters
    ----------
    xs : sequence of float
        The values.

    Returns
    -------
    str
        C.
    """
    return "{" + ", ".join(c_float(x) for x in xs) + "}"


def c_list(xs) -> str:
    """A brace list of integers or names (``{2, 3, 5}``).

    Parameters
    ----------
    xs : sequence
        The values (each as ``str`` gives it).

    Returns
    -------
    str
        C.
    """
    return "{" + ", ".join(map(str, xs)) + "}"


def bytes3(v: int) -> str:
    """A 24-bit constant as the AVR assembler's three bytes, low first (``0x56, 0x34, 0x12``).

    Parameters
    ----------
    v : int
        The constant.

    Returns
    -------
    str
        Assembly.
    """
    return f"0x{v & 0xFF:02X}, 0x{(v >> 8) & 0xFF:02X}, 0x{(v >> 16) & 0xFF:02X}"


def float_keys(bounds) -> str:
    """A (lo, hi) pair of bounds as the link's float keys, a C initialiser ``{lo_keyL, hi_keyL}``.

    Parameters
    ----------
    bounds : (float, float)
        The bounds.

    Returns
    -------
    str
        C.
    """
    lo, hi = bounds
    return f"{{{float_key(lo)}L, {float_key(hi)}L}}"


render = renderer("codegen", {"c_float": c_float, "c_floats": c_floats, "c_list": c_list,
                                "float_keys": float_keys, "bytes3": bytes3})
"""``render(name, context)``: a template under ``codegen/templates/`` rendered from its typed context."""
