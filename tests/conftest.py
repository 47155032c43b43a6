"""Shared fixtures: seeded RNG, default parameters, tolerance helpers, tool requirements.

A test that needs a Debian tool skips locally with the package to install; under CI (CI=true) a
missing tool is a failure, never a skip.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(42)


@pytest.fixture(scope="session")
def params():
    from flyinghand_sym.params import load_params

    return load_params()


def require(what: str, ok: bool, install: str) -> None:
    """Skip (locally) or fail (CI) when a tool is missing."""
    if ok:
        return
    msg = f"{what} missing: {install}"
    if os.environ.get("CI"):
        pytest.fail(msg + " (CI must install it: see .ci/run)")
    pytest.skip(msg)


@pytest.fixture(scope="session")
def avr_tools():
    from flyinghand_sym.codegen import avr

    need = avr.missing_tools(sketch=False)
    require("AVR toolchain", not need, f"apt-get install -y {' '.join(need)}")


@pytest.fixture(scope="session")
def arduino_core():
    from flyinghand_sym.codegen import avr

    need = avr.missing_tools(sketch=True)
    require("Arduino AVR core", not need, f"apt-get install -y {' '.join(need)}")


@pytest.fixture(scope="session")
def host_cc():
    require("host C compiler", shutil.which(os.environ.get("CC", "gcc")) is not None, "apt-get install -y gcc")


def assert_rel(actual, expected, rtol: float, what: str = "", scale: float | None = None) -> None:
    """max |a - e| <= rtol * max(|e|_inf, scale): relative to the vector's size, not per component."""
    a, e = np.asarray(actual, float).reshape(-1), np.asarray(expected, float).reshape(-1)
    assert a.shape == e.shape, f"{what}: shape {a.shape} != {e.shape}"
    ref = max(float(np.max(np.abs(e))) if e.size else 0.0, scale or 0.0, 1e-300)
    err = float(np.max(np.abs(a - e))) if e.size else 0.0
    assert err <= rtol * ref, f"{what}: error {err:.3e} > {rtol:g} x {ref:.3e}"


def poisoned_inputs(params, sf, rng):
    """Inputs of ``sf`` (a representative point) with one element at a time set to NaN, +inf and -inf."""
    from flyinghand_sym.codegen.generate import representative_vectors

    base = representative_vectors(params, sf, 1)[0]
    for p in sf.inputs:
        base.setdefault(p.name, rng.normal(0, 0.5, p.size))
    for p in sf.inputs:
        for i in range(p.size):
            for bad in (np.nan, np.inf, -np.inf):
                v = {k: np.array(x, float).reshape(-1).copy() for k, x in base.items()}
                v[p.name][i] = bad
                yield f"{p.name}[{i}]={bad}", v


def rk4(f, x, dt: float, n: int):
    """``n`` classical Runge-Kutta steps of ``dt`` of x' = f(x): the independent integrator of the balance
    tests."""
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def quat_R(q) -> np.ndarray:
    """The rotation of the quaternion (w, x, y, z), normalised: written here, not taken from the toolkit."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def damper_power(result, params, loop: str) -> np.ndarray:
    """The power (W) the loop's law takes out beyond its spring on the true position: for the UAV's,
    D |p'|^2; for the manipulator's as the firmware runs it, p' . (D p'_law + K (p_law - p)) with p_law and
    p'_law its FK and J theta'_est of its readings a sample late (the rest of its force is the spring on the
    true position and the feed-forward)."""
    from flyinghand_sym.control.impedance import loop_gains

    g = loop_gains(params, "uav" if loop == "uav" else "manipulator")
    if loop == "uav":
        return g.damping * np.sum(result.x("v_b_i") ** 2, axis=0)
    v = result.out("dp_e_m")
    return np.sum(v * (g.damping * result.hold("dp_law") + g.stiffness * (result.hold("p_law") - result.out("p_e_m"))),
                  axis=0)


def assert_refused(tmp_path, text: str, says: str) -> None:
    """``simulate`` with the parameter file ``text``: one line containing ``says``, exit 2, nothing written."""
    import subprocess
    import sys

    f = tmp_path / "refused.toml"
    f.write_text(text)
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "simulate", "--params", str(f), "--out", str(out)],
                       capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], r.stderr
    assert not out.exists()

