"""Native-code twins of the catalogue's CasADi Functions: same numbers, cached by content hash."""

import numpy as np

from flyinghand_sym.codegen.generate import representative_vectors
from flyinghand_sym.codegen.to_casadi import to_casadi
from flyinghand_sym.control.manipulator import manipulator_control
from flyinghand_sym.models.quadrotor import quad_dynamics
from flyinghand_sym.sim.compiled import compiled

from conftest import assert_rel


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
