"""The one SymPy -> CasADi bridge.

``to_casadi(sf)`` turns a :class:`~flyinghand_sym.symbolic.SymbolicFunction` into a CasADi SX
``Function`` with the same ordered, named inputs and outputs. The translation walks the SymPy
expression DAG with memoisation, so a subexpression shared in SymPy is one SX node (common
subexpressions survive), intermediates are translated once each, integer powers become products,
and Piecewise / Min / Max / Abs / relations / logic become CasADi's branch-free ``if_else`` / ``fmin`` /
``fmax`` / ``fabs`` / comparisons. Every numeric evaluation in the toolkit (tests, verification,
simulation, notebooks) and the generated C go through this one translation. A consumer may inject a
rewrite of chosen nodes (the embedded build's polynomial sin/cos, ``numeric.approx.EmbeddedTrig``, which
codegen passes in); the bridge itself knows no target.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np
import sympy as sp

from ..symbolic import SymbolicFunction

_UNARY = {
    sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan, sp.asin: ca.asin, sp.acos: ca.acos, sp.atan: ca.atan,
    sp.exp: ca.exp, sp.log: ca.log, sp.sinh: ca.sinh, sp.cosh: ca.cosh, sp.tanh: ca.tanh,
    sp.Abs: ca.fabs, sp.sign: ca.sign, sp.floor: ca.floor, sp.ceiling: ca.ceil,
}


def _sq(x):
    """x*x as CasADi's OP_SQ (one multiply in C)."""
    return x ** 2


class _Translator:
    def __init__(self, env: dict, rewrite=None):
        self.memo: dict = dict(env)
        self.rewrite = rewrite  # a bound rewrite (see ``translate``) or None

    def _rewritten(self, e) -> bool:
        return self.rewrite is not None and self.rewrite.applies(e)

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
            if len(e.args) == 2 and e.args[0].is_Number and self._rewritten(e.args[1]):
                return self.rewrite(self, e.args[1], float(e.args[0]))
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
        if self._rewritten(e):
            return self.rewrite(self, e)
        fn = _UNARY.get(e.func)
        if fn is not None:
            return fn(self(e.args[0]))
        raise NotImplementedError(f"no CasADi translation for {e.func.__name__}: {e}")


def translate(sf: SymbolicFunction, rewrite=None):
    """SX input symbols and SX outputs (lists, in port order) of a SymbolicFunction.

    Parameters
    ----------
    sf : SymbolicFunction
        The function.
    rewrite : object, optional
        A rewrite a consumer injects (the embedded build's ``numeric.approx.EmbeddedTrig``): its
        ``bind(sf, sx_in)`` returns None (nothing to rewrite in ``sf``) or an object with
        ``applies(e)`` (this SymPy node is rewritten), ``__call__(translator, e, factor=1.0)`` (the SX of
        ``factor * e``; ``translator(sub)`` translates a sub-expression) and ``output(port, sx)`` (the
        output port's final SX).

    Returns
    -------
    (list of casadi.SX, list of casadi.SX)
        One SX input per input port, one SX column per output port (matrices column-major).
    """
    env, sx_in = {}, []
    for port in sf.inputs:
        x = ca.SX.sym(port.name, port.size)
        flat = list(port.value.T) if port.value.cols > 1 else list(port.value)
        for i, s in enumerate(flat):
            env[s] = x[i]
        sx_in.append(x)
    bound = rewrite.bind(sf, sx_in) if rewrite is not None else None
    tr = _Translator(env, bound)
    for s, e in sf.intermediates:
        tr.memo[s] = tr(e)
    sx_out = []
    for port in sf.outputs:
        m = port.value
        # column-major flattening, as CasADi and the C API store matrices
        cells = [m[i, j] for j in range(m.cols) for i in range(m.rows)]
        out = ca.vertcat(*[tr(c) for c in cells]) if cells else ca.SX(0, 1)
        sx_out.append(bound.output(port, out) if bound is not None else out)
    return sx_in, sx_out


@functools.cache
def to_casadi(sf: SymbolicFunction, name: str | None = None, rewrite=None) -> ca.Function:
    """CasADi SX Function of ``sf``, inputs and outputs named by port.

    Parameters
    ----------
    sf : SymbolicFunction
        The function.
    name : str, optional
        The Function's name (``sf.name`` when omitted).
    rewrite : hashable object, optional
        Injected into ``translate`` (the embedded build's rewrite).

    Returns
    -------
    casadi.Function
        With CSE; cached per (sf, name, rewrite).
    """
    sx_in, sx_out = translate(sf, rewrite)
    return ca.Function(name or sf.name, sx_in, sx_out, [p.name for p in sf.inputs], [p.name for p in sf.outputs],
                       {"cse": True})


def evaluate(sf: SymbolicFunction, rewrite=None, **inputs) -> dict[str, np.ndarray]:
    """Evaluate ``sf`` numerically (double) through its CasADi Function.

    Parameters
    ----------
    sf : SymbolicFunction
        The function.
    rewrite : hashable object, optional
        A rewrite injected into the translation (``numeric.approx.EmbeddedTrig()``: the embedded
        build's math, polynomial sin/cos, in double).
    **inputs : array_like
        One value per input port, in the port's unit.

    Returns
    -------
    dict of str to numpy.ndarray
        Every output port as a flat float array (matrices column-major).
    """
    f = to_casadi(sf, None, rewrite)
    missing = [p.name for p in sf.inputs if p.name not in inputs]
    if missing:
        raise TypeError(f"{sf.name}: missing inputs {missing}")
    args = [np.asarray(inputs[p.name], dtype=float).reshape(-1) for p in sf.inputs]
    res = f(*args)
    res = res if isinstance(res, (tuple, list)) else [res]
    return {p.name: np.asarray(r).reshape(-1, order="F") for p, r in zip(sf.outputs, res)}


def op_count(f: ca.Function) -> int:
    """Number of SX instructions that are arithmetic operations (inputs/outputs/constants excluded).

    Parameters
    ----------
    f : casadi.Function
        An SX Function.

    Returns
    -------
    int
        The number of operations (the generated C's size, one per instruction).
    """
    n = 0
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        if op not in (ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_PARAMETER):
            n += 1
    return n
