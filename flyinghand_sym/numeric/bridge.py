"""The one SymPy -> CasADi bridge.

``to_casadi(sf)`` turns a :class:`~flyinghand_sym.symbolic.SymbolicFunction` into a CasADi SX
``Function`` with the same ordered, named inputs and outputs. The translation walks the SymPy
expression DAG with memoisation, so a subexpression shared in SymPy is one SX node (common
subexpressions survive), intermediates are translated once each, integer powers become products,
and Piecewise / Min / Max / Abs / relations / logic become CasADi's branch-free ``if_else`` / ``fmin`` /
``fmax`` / ``fabs`` / comparisons. Every numeric evaluation in the toolkit (tests, verification,
simulation, notebooks) and the generated C go through this one translation.
"""

from __future__ import annotations

import functools
from functools import lru_cache

import casadi as ca
import numpy as np
import sympy as sp

from ..symbolic import ANGLE_DOMAIN_STATUS, SymbolicFunction
from .approx import horner, sincos_poly

_UNARY = {
    sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan, sp.asin: ca.asin, sp.acos: ca.acos, sp.atan: ca.atan,
    sp.exp: ca.exp, sp.log: ca.log, sp.sinh: ca.sinh, sp.cosh: ca.cosh, sp.tanh: ca.tanh,
    sp.Abs: ca.fabs, sp.sign: ca.sign, sp.floor: ca.floor, sp.ceiling: ca.ceil,
}


def _sq(x):
    """x*x as CasADi's OP_SQ (one multiply in C)."""
    return x ** 2


class _Translator:
    def __init__(self, env: dict, poly=None, approx_args=(), trig_calls: bool = False, trig_scale: float = 1.0):
        self.memo: dict = dict(env)
        self.poly = poly  # SinCosPoly or None
        self.approx_args = set(approx_args)
        self.trig_calls = trig_calls  # sin/cos of the angles stay calls (fh_sincos evaluates the polynomials)
        self.trig_scale = trig_scale  # ... and such a call stands for trig_scale * sin (or cos)
        self.scales: set = set()      # the scales the angles' sin/cos appear with
        self._x2: dict = {}

    def _trig_poly(self, e, scale: float = 1.0):
        """Polynomial sin/cos of an angle input (embedded build), ``scale`` folded into the coefficients."""
        x = self(e.args[0])
        self.scales.add(scale)
        if self.trig_calls:
            y = ca.sin(x) if isinstance(e, sp.sin) else ca.cos(x)
            f = scale / self.trig_scale
            return y if f == 1.0 else f * y
        if e.args[0] not in self._x2:
            self._x2[e.args[0]] = x * x
        t = self._x2[e.args[0]]
        if isinstance(e, sp.sin):
            return x * horner(t, self.poly.sin_coef, scale)
        return horner(t, self.poly.cos_coef, scale)

    def _approximable(self, e) -> bool:
        return self.poly is not None and isinstance(e, (sp.sin, sp.cos)) and e.args[0] in self.approx_args

    def __call__(self, e):
        try:
            return self.memo[e]
        except KeyError:
            pass
        except TypeError:  # unhashable
            return self._tr(e)
        r = self._tr(e)
        self.memo[e] = r
        return r

    def _pow(self, base, ex):
        b = self(base)
        if ex.is_Integer:
            n = int(ex)
            if n == 0:
                return ca.SX(1.0)
            if n < 0:
                return 1.0 / self._int_pow(b, -n)
            return self._int_pow(b, n)
        if ex == sp.Rational(1, 2):
            return ca.sqrt(b)
        if ex == sp.Rational(-1, 2):
            return 1.0 / ca.sqrt(b)
        if ex.is_Rational and ex.q == 2:
            return self._int_pow(ca.sqrt(b), int(ex.p)) if ex > 0 else 1.0 / self._int_pow(ca.sqrt(b), -int(ex.p))
        return ca.power(b, self(ex))

    @staticmethod
    def _int_pow(b, n: int):
        if n == 1:
            return b
        if n == 2:
            return _sq(b)
        half = _Translator._int_pow(b, n // 2)
        sq = _sq(half) if n // 2 > 0 else ca.SX(1.0)
        return sq * b if n % 2 else sq

    def _tr(self, e):
        if isinstance(e, (int, float)):
            return ca.SX(float(e))
        if e.is_Number:
            return ca.SX(float(e))
        if e is sp.true or e == sp.S.true:
            return ca.SX(1.0)
        if e is sp.false or e == sp.S.false:
            return ca.SX(0.0)
        if e.is_Symbol:
            raise KeyError(f"symbol {e} is neither an input nor an intermediate")
        if e is sp.pi:
            return ca.SX(float(sp.pi))
        if e.is_Add:
            return functools.reduce(lambda a, b: a + b, [self(a) for a in e.args])
        if e.is_Mul:
            if len(e.args) == 2 and e.args[0].is_Number and self._approximable(e.args[1]):
                return self._trig_poly(e.args[1], float(e.args[0]))
            num, den = [], []
            for a in e.args:
                if a.is_Pow and a.exp.is_Integer and a.exp < 0:
                    den.append(self._pow(a.base, -a.exp))
                else:
                    num.append(self(a))
            out = num[0] if num else ca.SX(1.0)
            for t in num[1:]:
                out = out * t
            for t in den:
                out = out / t
            return out
        if e.is_Pow:
            return self._pow(e.base, e.exp)
        if isinstance(e, sp.atan2):
            return ca.atan2(self(e.args[0]), self(e.args[1]))
        for cls, op in ((sp.Max, ca.fmax), (sp.Min, ca.fmin), (sp.Or, ca.logic_or), (sp.And, ca.logic_and)):
            if isinstance(e, cls):
                return functools.reduce(op, [self(a) for a in e.args])
        if isinstance(e, sp.Piecewise):
            out = None
            for val, cond in reversed(e.args):
                v = self(val)
                if out is None:
                    if cond != sp.true:
                        raise ValueError(f"Piecewise without a default branch: {e}")
                    out = v
                else:
                    out = ca.if_else(self(cond), v, out)
            return out
        if isinstance(e, sp.StrictLessThan):
            return self(e.lhs) < self(e.rhs)
        if isinstance(e, sp.LessThan):
            return self(e.lhs) <= self(e.rhs)
        if isinstance(e, sp.StrictGreaterThan):
            return self(e.lhs) > self(e.rhs)
        if isinstance(e, sp.GreaterThan):
            return self(e.lhs) >= self(e.rhs)
        if isinstance(e, sp.Eq):
            return self(e.lhs) == self(e.rhs)
        if isinstance(e, sp.Not):
            return ca.logic_not(self(e.args[0]))
        if self._approximable(e):
            return self._trig_poly(e)
        fn = _UNARY.get(e.func)
        if fn is not None:
            return fn(self(e.args[0]))
        raise NotImplementedError(f"no CasADi translation for {e.func.__name__}: {e}")


def translate(sf: SymbolicFunction, approx_trig: bool = False, trig_calls: bool = False, trig_scale: float = 1.0,
              _scales: set | None = None):
    """SX input symbols and SX outputs (lists, in port order) of a SymbolicFunction.

    With ``approx_trig`` (the embedded build) sin/cos of the input named in ``sf.angle_domain`` become
    the polynomials of :mod:`.approx`, and the status output reports ANGLE_DOMAIN_STATUS for an angle
    outside the domain. With ``trig_calls`` as well they stay sin/cos of the angle input itself, for the
    C pass that routes them through fh_sincos (:mod:`.fixed_trig`, the same polynomials in fixed point),
    each standing for ``trig_scale`` sin (cos): fh_sincos returns them scaled.
    """
    env, sx_in = {}, []
    for port in sf.inputs:
        x = ca.SX.sym(port.name, port.size)
        flat = list(port.value.T) if port.value.cols > 1 else list(port.value)
        for i, s in enumerate(flat):
            env[s] = x[i]
        sx_in.append(x)
    poly, angles, outside = None, (), None
    if approx_trig and sf.angle_domain is not None:
        port_name, lo, hi = sf.angle_domain
        port = sf.input(port_name)
        poly = sincos_poly(max(abs(lo), abs(hi)))
        angles = list(port.value)
        x = sx_in[[p.name for p in sf.inputs].index(port_name)]
        outside = ca.logic_or(ca.mmin(x) < lo, ca.mmax(x) > hi)
    tr = _Translator(env, poly, angles, trig_calls, trig_scale)
    for s, e in sf.intermediates:
        tr.memo[s] = tr(e)
    sx_out = []
    for port in sf.outputs:
        m = port.value
        # column-major flattening, as CasADi and the C API store matrices
        cells = [m[i, j] for j in range(m.cols) for i in range(m.rows)]
        out = ca.vertcat(*[tr(c) for c in cells]) if cells else ca.SX(0, 1)
        if outside is not None and port.name == "status":
            out = ca.if_else(outside, float(ANGLE_DOMAIN_STATUS), out)
        sx_out.append(out)
    if _scales is not None:
        _scales.update(tr.scales)
    return sx_in, sx_out


def angle_trig_scales(sf: SymbolicFunction) -> set:
    """The constant factors that multiply sin/cos of ``sf``'s joint angles in its expressions (1.0 for a
    bare one); empty without an angle domain."""
    out: set = set()
    if sf.angle_domain is not None:
        translate(sf, True, True, 1.0, out)
    return out


@lru_cache(maxsize=None)
def to_casadi(sf: SymbolicFunction, name: str | None = None, approx_trig: bool = False,
              trig_calls: bool = False, trig_scale: float = 1.0) -> ca.Function:
    """CasADi SX Function of ``sf`` (named ``name`` or ``sf.name``), inputs/outputs named by port
    (``approx_trig``, ``trig_calls``, ``trig_scale``: see translate)."""
    sx_in, sx_out = translate(sf, approx_trig, trig_calls, trig_scale)
    return ca.Function(name or sf.name, sx_in, sx_out, [p.name for p in sf.inputs], [p.name for p in sf.outputs],
                       {"cse": True})


def evaluate(sf: SymbolicFunction, approx_trig: bool = False, **inputs) -> dict[str, np.ndarray]:
    """Evaluate ``sf`` numerically (double) through its CasADi Function. Outputs as flat float arrays.

    ``approx_trig`` evaluates the embedded build's math (polynomial sin/cos) in double."""
    f = to_casadi(sf, None, approx_trig)
    missing = [p.name for p in sf.inputs if p.name not in inputs]
    if missing:
        raise TypeError(f"{sf.name}: missing inputs {missing}")
    args = [np.asarray(inputs[p.name], dtype=float).reshape(-1) for p in sf.inputs]
    res = f(*args)
    res = res if isinstance(res, (tuple, list)) else [res]
    return {p.name: np.asarray(r).reshape(-1, order="F") for p, r in zip(sf.outputs, res)}


def op_count(f: ca.Function) -> int:
    """Number of SX instructions that are arithmetic operations (inputs/outputs/constants excluded)."""
    n = 0
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        if op not in (ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER):
            n += 1
    return n
