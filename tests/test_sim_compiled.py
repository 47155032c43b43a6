"""Native-code twins of the catalogue's CasADi Functions: same numbers, cached by content hash."""

import numpy as np
from conftest import assert_rel

from flyinghand_sym.codegen.generate import representative_vectors
from flyinghand_sym.control.manipulator import manipulator_control
from flyinghand_sym.models.quadrotor import quad_dynamics
from flyinghand_sym.numeric.bridge import to_casadi
from flyinghand_sym.sim.compiled import compiled


def test_compiled_twins_match_and_are_cached(params, tmp_path, monkeypatch, host_cc):
    monkeypatch.setenv("FLYINGHAND_CACHE", str(tmp_path))
    for sf in (quad_dynamics(params), manipulator_control(params)):
        f = to_casadi(sf)
        g = compiled(f)
        for v in representative_vectors(params, sf, 5):
            args = [np.asarray(v[p.name], float).reshape(-1) for p in sf.inputs]
            a, b = f(*args), g(*args)
            a, b = (a if isinstance(a, tuple) else (a,)), (b if isinstance(b, tuple) else (b,))
            for x, y in zip(a, b):
                assert_rel(np.asarray(y), np.asarray(x), 1e-13, sf.name, scale=1e-12)
    libs = sorted(tmp_path.glob("*.so"))
    assert len(libs) == 2
    stamp = [p.stat().st_mtime_ns for p in libs]
    compiled(to_casadi(quad_dynamics(params)))
    assert [p.stat().st_mtime_ns for p in sorted(tmp_path.glob("*.so"))] == stamp


def test_native_ctypes_call_matches_the_casadi_function(params, tmp_path, monkeypatch, host_cc):
    """``native`` calls the same compiled library through ctypes: the same numbers as the CasADi
    Function at the representative inputs; a sparse output is refused with its name."""
    import casadi as ca
    import pytest

    from flyinghand_sym.sim.compiled import CompileError, native

    monkeypatch.setenv("FLYINGHAND_CACHE", str(tmp_path))
    sf = quad_dynamics(params)
    f = to_casadi(sf)
    syms = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    outs = f(*syms)
    outs = outs if isinstance(outs, tuple) else (outs,)
    dense = ca.Function("fh_quad_dense", syms, [ca.densify(o) for o in outs])
    nat = native(dense)
    for v in representative_vectors(params, sf, 5):
        args = [np.asarray(v[p.name], float).reshape(-1) for p in sf.inputs]
        want = dense(*args)
        want = want if isinstance(want, tuple) else (want,)
        for got, w in zip(nat(*args), want):
            assert_rel(got, np.asarray(w), 1e-13, sf.name, scale=1e-12)
    x = ca.SX.sym("x", 2)
    with pytest.raises(CompileError, match="output o0 is sparse"):
        native(ca.Function("fh_sparse_out", [x], [ca.vertcat(x[0], ca.SX(1, 1))]))
