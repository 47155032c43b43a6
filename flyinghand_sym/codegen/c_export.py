"""C export: the CasADi-generated kernels plus the public, documented ``fh_*`` API around them.

For a target (``host``: ``fh_real`` = double; ``arduino``: ``fh_real`` = float) this renders the
library as text: the kernels (``fh_kernels.c``, CasADi SX code, no heap, no work vector) after the
passes of :mod:`.c_passes`, the public header and the wrappers of :mod:`.c_api`, and on the Arduino the
assembly float routines. Every public function returns 0 on success and a non-zero status on failure,
in which case all its outputs are zeroed: no NaN ever leaves the library.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass

import casadi as ca

from ..numeric.approx import EmbeddedTrig, angle_trig_scales
from ..numeric.bridge import op_count, to_casadi
from ..params import Params
from ..symbolic import SymbolicFunction
from .c_api import header_source, kernel_name, stamp, wrappers_source
from .c_passes import (
    drop_null_checks,
    fast_float_ops,
    nan_propagating_minmax,
    route_sincos,
    silence_unused_work,
    strip_meta,
)
from .catalogue import entries
from .fast_sqrt import sqrt_table_rows
from .fixed_trig import fixed_sincos
from .render import render
from .target import HOST, Target


def kernel_function(sf: SymbolicFunction, target: Target = HOST, trig_calls: bool = False,
                    trig_scale: float = 1.0) -> ca.Function:
    """The CasADi kernel of ``sf``; a target with ``approx_trig`` uses polynomial sin/cos on the joint angles
    (as SX polynomials, or with ``trig_calls`` as calls, standing for ``trig_scale`` sin and cos, that
    ``route_sincos`` sends to fh_sincos).

    Parameters
    ----------
    sf : SymbolicFunction
        The function.
    target : Target, default HOST
        The build.
    trig_calls : bool, default False
        Keep sin/cos of the angles as calls (the fh_sincos build).
    trig_scale : float, default 1.0
        The factor each such call stands for.

    Returns
    -------
    casadi.Function
        Named ``fhk_...``.
    """
    rewrite = EmbeddedTrig(calls=trig_calls, scale=trig_scale) if target.approx_trig else None
    return to_casadi(sf, kernel_name(sf), rewrite)


FAST_FILES = ("fh_fmul.S", "fh_fadd.S", "fh_finv.S", "fh_fcmp.S", "fh_fsqrt.S", "fh_mul24.inc")
SINCOS_FILE = "fh_sincos.S"
SQRT_FILE = "fh_fsqrt.S"


@dataclass(frozen=True)
class SqrtTableContext:
    """What ``templates/fh_fsqrt.S.j2`` reads."""

    table: tuple  # the seed table's rows of 16 bytes (A low, A high, B low, B high per interval)
def angle_half_width(fns: list[SymbolicFunction]) -> float | None:
    """The one half width of the joint-angle domains of ``fns`` (None without any).

    Parameters
    ----------
    fns : list of SymbolicFunction
        The library's functions.

    Returns
    -------
    float or None
        The half width (rad).
    """
    widths = {max(abs(sf.angle_domain[1]), abs(sf.angle_domain[2])) for sf in fns if sf.angle_domain is not None}
    if len(widths) > 1:
        raise ValueError(f"the Arduino library's functions have different joint-angle domains: {sorted(widths)}")
    return widths.pop() if widths else None


def fixed_trig(fns: list[SymbolicFunction], target: Target) -> tuple[float, float] | None:
    """(joint-angle half width, scale L) when the build evaluates sin/cos of the angles by fh_sincos (a
    target with ``fixed_point``, a domain that fits its fixed-point scheme), else None (SX polynomials or
    libm). L is the one factor that multiplies every sin and cos of the angles in ``fns`` (else 1).

    Parameters
    ----------
    fns : list of SymbolicFunction
        The library's functions.
    target : Target
        The build.

    Returns
    -------
    (float, float) or None
        (h in rad, L in m).
    """
    h = angle_half_width(fns) if target.fixed_point else None
    if h is None:
        return None
    scales = set().union(*(angle_trig_scales(sf) for sf in fns))
    scale = scales.pop() if len(scales) == 1 else 1.0
    for L in dict.fromkeys((scale, 1.0)):
        try:
            fixed_sincos(h, L)
            return h, L
        except ValueError:
            continue
    return None


def sincos_source(half_width: float, scale: float = 1.0) -> str:
    """The assembly of ``fh_sincos`` for the joint angles, stamped.

    Parameters
    ----------
    half_width : float
        The angles' half width (rad).
    scale : float, default 1.0
        L: the routine returns L sin x and L cos x.

    Returns
    -------
    str
        ``fh_sincos.S``.
    """
    return stamp("codegen/fixed_trig.py") + fixed_sincos(half_width, scale).assembly()


def fast_float_sources() -> dict[str, str]:
    """The AVR float routines (``fh_fmul.S``, ``fh_fadd.S``, ...), stamped; ``fh_fsqrt.S`` with its seed
    table rendered from ``fast_sqrt.sqrt_tables`` (the bytes the model of the routine reads).

    Returns
    -------
    dict of str to str
        File name -> assembly.
    """
    from importlib import resources

    out = {}
    for name in FAST_FILES:
        if name == SQRT_FILE:
            text = render(name + ".j2", SqrtTableContext(table=sqrt_table_rows()))
            out[name] = stamp(f"codegen/templates/{name}.j2 and codegen/fast_sqrt.py") + text
        else:
            out[name] = (stamp(f"codegen/templates/{name}")
                         + resources.files("flyinghand_sym").joinpath("codegen/templates/" + name).read_text())
    return out


_UNSET = object()


def kernels_source(fns: list[SymbolicFunction], target: Target, fixed=_UNSET) -> str:
    """CasADi C of all kernels in one translation unit (deterministic); a target with ``fast_float``: see
    fast_float_ops (and with ``fixed_point``, sin/cos of the joint angles through fh_sincos: route_sincos;
    ``fixed`` is ``fixed_trig``'s answer when the caller has it).

    Parameters
    ----------
    fns : list of SymbolicFunction
        The functions.
    target : Target
        The build (its ``real`` is the C type).
    fixed : tuple or None, optional
        ``fixed_trig``'s answer.

    Returns
    -------
    str
        ``fh_kernels.c``.
    """
    opts = {"casadi_real": target.real, "casadi_int": "int", "with_header": False, "prefix": "fhk_",
            "with_export": False}
    cg = ca.CodeGenerator("fh_kernels.c", opts)
    if fixed is _UNSET:
        fixed = fixed_trig(fns, target)
    for sf in fns:
        cg.add(kernel_function(sf, target, fixed is not None, fixed[1] if fixed else 1.0))
    with tempfile.TemporaryDirectory() as tmp:
        cg.generate(tmp + os.sep)
        with open(os.path.join(tmp, "fh_kernels.c")) as fh:
            text = fh.read()
    fast = target.fast_float
    text = silence_unused_work(nan_propagating_minmax(drop_null_checks(strip_meta(text, [kernel_name(f) for f in fns])),
                                                      fast))
    if fixed:
        text = route_sincos(text, fns)
    return stamp("the catalogue (CasADi SX kernels)") + (fast_float_ops(text) if fast else text)


def library_files(target: Target, params: Params) -> dict[str, str]:
    """Relative path -> text of the C library for ``target``.

    Parameters
    ----------
    target : Target
        The build: ``HOST``, ``ARDUINO`` or a baseline (``codegen.target``).
    params : Params
        The parameter set.

    Returns
    -------
    dict of str to str
        Relative path -> text.
    """
    fns = [e.function(params) for e in entries(target.catalogue)]
    fixed = fixed_trig(fns, target)
    out = {
        target.header: header_source(target, params, fixed),
        "fh_api.c": wrappers_source(target, params),
        "fh_kernels.c": kernels_source(fns, target, fixed),
    }
    if target.fast_float:
        out.update(fast_float_sources())
    if fixed is not None:
        out[SINCOS_FILE] = sincos_source(*fixed)
    return out


def op_counts(params: Params) -> dict[str, int]:
    """The SX operations of every catalogue function's host kernel.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    dict of str to int
        Function -> operations.
    """
    return {e.name: op_count(kernel_function(e.function(params))) for e in entries()}
