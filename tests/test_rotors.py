"""A vehicle as a list of rotors (``[[quadrotor.rotors]]``): the paper's '+' from the list, other four-rotor
layouts (the X of examples/quad_x.toml, an asymmetric one with a weaker rotor, one with tilted rotors), the
laws every layout obeys (each rotor's wrench acts on its line, the allocation exact on its feasible set and
following its priority, linear and angular momentum balance with every rotor), and the refusals of
descriptions that cannot fly."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest
import sympy as sp
from conftest import ROOT, assert_refused, damper_power, quat_R, rk4

from flyinghand_sym.models import quadrotor as qm
from flyinghand_sym.numeric.bridge import to_casadi
from flyinghand_sym.params import ParameterError, load_params, params_from_toml

ASYMMETRIC = """[quadrotor]
min_rotor_thrust = 0.25
[[quadrotor.rotors]]
position = [0.25, 0.02, 0.0]
direction = "cw"
[[quadrotor.rotors]]
position = [-0.01, 0.18, -0.01]
direction = "ccw"
max_rotor_thrust = 7.0            # a weaker motor
torque_ratio = 0.014
[[quadrotor.rotors]]
position = [-0.20, 0.0, 0.0]
direction = "cw"
[[quadrotor.rotors]]
position = [0.02, -0.22, 0.01]
direction = "ccw"
min_rotor_thrust = 0.4
"""


def _tilted(deg: float) -> str:
    """The '+' with each rotor tilted ``deg`` about its arm, alternately (rotors 1 and 3 one way, 2 and 4 the
    other): the thrusts gain sideways parts that cancel at equal thrust."""
    s, c = math.sin(math.radians(deg)), math.cos(math.radians(deg))
    rows = []
    for (x, y), d, k in zip(((0.21, 0), (0, 0.21), (-0.21, 0), (0, -0.21)), ("cw", "ccw", "cw", "ccw"), (1, -1, 1, -1)):
        # about the arm (x, y): the axis turns in the plane normal to the arm
        ax = (-y / 0.21 * s * k, x / 0.21 * s * k, -c)
        rows.append(f"[[quadrotor.rotors]]\nposition = [{x}, {y}, 0.0]\naxis = [{ax[0]!r}, {ax[1]!r}, {ax[2]!r}]\n"
                    f"direction = \"{d}\"\n")
    return "\n".join(rows)


VEHICLES = {
    "plus": None,
    "x": (ROOT / "examples" / "quad_x.toml").read_text(),
    "asymmetric": ASYMMETRIC,
    "tilted": _tilted(10.0),
}


@pytest.fixture(scope="module", params=list(VEHICLES))
def vehicle(request):
    text = VEHICLES[request.param]
    return load_params() if text is None else params_from_toml(text, request.param)


def _hexa(weak: bool = False) -> str:
    """examples/hexarotor_x.toml, or it with rotor 3 weaker (6 N) and its least thrust higher."""
    text = (ROOT / "examples" / "hexarotor_x.toml").read_text()
    if not weak:
        return text
    parts = text.split("[[quadrotor.rotors]]")
    parts[3] = parts[3].rstrip() + "\nmax_rotor_thrust = 6.0\nmin_rotor_thrust = 0.5\n\n"
    return "[[quadrotor.rotors]]".join(parts)


REDUNDANT = {"hexa": _hexa(), "hexa_weak": _hexa(weak=True)}
TILTED_HEXA = (ROOT / "examples" / "tilted_hexarotor.toml").read_text()


@pytest.fixture(scope="module", params=list(REDUNDANT))
def redundant(request):
    return params_from_toml(REDUNDANT[request.param], request.param)


@pytest.fixture(scope="module", params=list(VEHICLES) + list(REDUNDANT) + ["tilted_hexa"])
def any_vehicle(request):
    text = {**VEHICLES, **REDUNDANT, "tilted_hexa": TILTED_HEXA}[request.param]
    return load_params() if text is None else params_from_toml(text, request.param)


def test_the_list_in_the_defaults_is_the_papers_mixer_exactly(params):
    """The '+' of default.toml gives the paper's mixer (Sec. II-C) with d = 0.21 m and c = 0.016 m entry for
    entry, zeros and ones exact: so every generated function is the one the paper's mixer gave."""
    d, c = sp.symbols("d c", positive=True)
    paper = qm.mixer_matrix().subs({d: qm.num(0.21), c: qm.num(0.016)})
    B = qm.mixer_matrix(params.quadrotor)
    assert B.shape == (4, 4)
    for i in range(4):
        for j in range(4):
            assert B[i, j] == paper[i, j] and type(B[i, j]) is type(paper[i, j]), (i, j, B[i, j], paper[i, j])
    assert qm.allocation_rank(params.quadrotor) == 4


def test_each_rotor_wrench_acts_on_its_line_with_the_reaction_along_its_axis(any_vehicle):
    """Column i of E is the wrench of a newton of rotor i's thrust: the force is its axis; about any point of
    its line of action p_i + s a_i the force has no moment, so what is left is the reaction torque, along
    the axis, of size k_m, against the rotor's turning (ccw about a_i: -k_m a_i)."""
    q = any_vehicle.quadrotor
    E = np.array(qm.effectiveness_matrix(q), float)
    for i, r in enumerate(q.rotors):
        a, p = np.array(r.axis), np.array(r.position)
        assert np.allclose(E[:3, i], a, atol=1e-15)
        k_m = r.torque_ratio if r.torque_ratio is not None else q.torque_ratio
        for s in (-0.3, 0.0, 0.7):
            on_line = p + s * a
            M = E[3:, i] - np.cross(on_line, E[:3, i])        # the moment about a point of the line
            assert np.allclose(M, (-k_m if r.direction == "ccw" else k_m) * a, atol=1e-15), (i, s, M)


def _limits(q):
    g = qm.rotor_geometry(q)
    return g["min"], g["max"]


def _allocate_many(q, W):
    F = to_casadi(qm.quad_allocate(q)).map(W.shape[0])
    f, sat = F(W.T)
    return np.asarray(f).T, np.asarray(sat).reshape(-1)


def _box_thrusts(q, rng, n=3000):
    """Thrusts inside each rotor's own limits, uniform, on the faces and edges of the box, and its corners."""
    lo, hi = _limits(q)
    k = len(lo)
    f = rng.uniform(lo, hi, (n, k))
    pin = rng.integers(0, 3, (n, k))
    f = np.where(pin == 1, lo, np.where(pin == 2, hi, f))
    corners = np.array([[(lo, hi)[(c >> i) & 1][i] for i in range(k)] for c in range(2 ** k)])
    return np.vstack([f, corners])


def test_allocation_is_exact_on_the_feasible_set_of_every_layout(vehicle, rng):
    """Thrusts inside each rotor's own limits, on its faces and the 16 corners: their wrench comes back
    exactly, with flag 0."""
    q = vehicle.quadrotor
    f = _box_thrusts(q, rng)
    B = np.array(qm.mixer_matrix(q), float)
    got, sat = _allocate_many(q, f @ B.T)
    assert np.all(sat == 0), f"{int(np.sum(sat != 0))} feasible wrenches flagged, e.g. f = {f[np.argmax(sat != 0)]}"
    assert np.max(np.abs(got - f)) < 1e-9


def test_allocation_follows_its_priority_against_linear_programs(vehicle, rng):
    """Wrenches beyond the rotors: the thrust clipped to what the rotors give with no torque, then the
    largest roll/pitch fraction a for which some yaw fraction b fits, then the largest b, solved by SciPy's
    HiGHS."""
    from scipy.optimize import linprog

    q = vehicle.quadrotor
    lo, hi = _limits(q)
    B = np.array(qm.mixer_matrix(q), float)
    Bi = np.linalg.inv(B)
    n = 250
    W = np.c_[rng.uniform(0, 5 * hi.max(), n), rng.uniform(-4, 4, (n, 2)), rng.uniform(-0.6, 0.6, n)]
    got, _ = _allocate_many(q, W)
    c = Bi[:, 0]                                       # the rotors' shares of a thrust with no torque
    for w, f in zip(W, got):
        if np.all(Bi @ w >= lo) and np.all(Bi @ w <= hi):    # a wrench the rotors give: exact
            assert np.max(np.abs(f - Bi @ w)) < 1e-9
            continue
        T = min(max(w[0], np.max(lo / c)), np.min(hi / c))   # the thrusts T c within every rotor's limits
        f0, frp, fy = Bi @ [T, 0, 0, 0], Bi @ [0, w[1], w[2], 0], Bi @ [0, 0, 0, w[3]]
        A = np.vstack([np.c_[frp, fy], -np.c_[frp, fy]])
        ub = np.concatenate([hi - f0, f0 - lo]) + 1e-12
        a = linprog([-1, 0], A_ub=A, b_ub=ub, bounds=[(0, 1), (0, 1)], method="highs").x[0]
        b = linprog([0, -1], A_ub=A, b_ub=ub, bounds=[(a - 1e-10, a), (0, 1)], method="highs").x[1]
        ref = f0 + a * frp + b * fy
        assert np.max(np.abs(f - ref)) < 1e-6, f"wrench {w}: {f} against the LP's {ref}"
        assert np.all(f >= lo - 1e-12) and np.all(f <= hi + 1e-12)


def test_linear_and_angular_momentum_balance_with_every_rotor(any_vehicle):
    """Constant, unequal thrusts on a tumbling body: m v changes by the impulse of gravity and the rotors'
    forces R sum f_i a_i; L = R (J w + h_r), the body's and its spinning rotors' angular momentum about the
    c.g. (h_r = J_r sum spin_i Omega_i a_i), by the impulse of the rotors' moments R sum f_i (p_i x a_i +
    reaction): the gyroscopic term moves momentum between body and rotors and makes none."""
    q = any_vehicle.quadrotor
    geo = qm.rotor_geometry(q)
    F = to_casadi(qm.quad_dynamics(any_vehicle))
    E = np.array(qm.effectiveness_matrix(q), float)
    f = np.array([6.0, 2.5, 5.0, 3.5, 4.5, 3.0])[:len(q.rotors)]
    J = np.diag(q.inertia)
    h = q.rotor_inertia * (geo["spin"] * np.sqrt(f / geo["k_f"])) @ geo["axis"]
    m, g = q.mass, any_vehicle.environment.gravity
    z3 = np.zeros(3)

    def rhs(y):
        x = y[:13]
        xd = np.asarray(F(x[0:3], x[3:6], x[6:10], x[10:13], f, z3, z3)).reshape(-1)
        R = quat_R(x[6:10])
        return np.concatenate([xd, m * g * np.array([0, 0, 1.0]) + R @ (E[:3] @ f), R @ (E[3:] @ f)])

    x0 = np.concatenate([z3, z3, [1, 0, 0, 0], [3.0, -2.0, 1.5]])
    y = rk4(rhs, np.concatenate([x0, z3, z3]), 2e-4, 2500)     # 0.5 s
    x = y[:13]
    P0, P1 = m * x0[3:6], m * x[3:6]
    assert np.linalg.norm(P1 - P0 - y[13:16]) < 1e-8 * np.linalg.norm(y[13:16])
    L0 = quat_R(x0[6:10]) @ (J @ x0[10:13] + h)
    L1 = quat_R(x[6:10]) @ (J @ x[10:13] + h)
    assert np.linalg.norm(L1 - L0 - y[16:19]) < 1e-7 * max(np.linalg.norm(L0), np.linalg.norm(y[16:19]))


def test_hover_trim_balances_the_stack_at_each_rotors_place(any_vehicle):
    """The trim's thrusts along their axes at their places carry the weight and cancel the stack's moment
    about the c.g. (force and moment from the rotor list, not from the mixer); the margin names the rotor
    nearest its limit."""
    q = any_vehicle.quadrotor
    g, m_s, p = any_vehicle.environment.gravity, 0.5, np.array([0.2, -0.1, 0.05])
    room, i, f = qm.hover_margin(any_vehicle, m_s, p)
    force = sum(fi * np.array(r.axis) for fi, r in zip(f, q.rotors))
    assert abs(-force[2] - (q.mass + m_s) * g) < 1e-9
    moment = np.cross(p, [0.0, 0.0, m_s * g])
    for fi, r in zip(f, q.rotors):                      # each thrust at its place, and its reaction torque
        k_m = q.torque_ratio if r.torque_ratio is None else r.torque_ratio
        moment = moment + np.cross(r.position, fi * np.array(r.axis))
        moment = moment + (-k_m if r.direction == "ccw" else k_m) * fi * np.array(r.axis)
    assert np.allclose(moment, 0.0, atol=1e-9)          # level, no yaw torque either
    if qm.fully_actuated(q):                            # and no sideways force: it hovers level
        assert np.allclose(force[:2], 0.0, atol=1e-9), force
    lo, hi = _limits(q)
    assert room == pytest.approx(min(np.min(f - lo), np.min(hi - f))) and 0 <= i < len(q.rotors)
    assert room > 0


@pytest.mark.parametrize("text, says", [
    ("[[quadrotor.rotors]]\nposition = [0.2, 0, 0]\ndirection = 'cw'\n[[quadrotor.rotors]]\nposition = [-0.2, 0, 0]\n"
     "direction = 'cw'\n[[quadrotor.rotors]]\nposition = [0.1, 0, 0]\ndirection = 'ccw'\n[[quadrotor.rotors]]\n"
     "position = [-0.1, 0, 0]\ndirection = 'ccw'\n", "rank 3, not 4: no thrusts make"),
    ("[[quadrotor.rotors]]\nposition = [0.2, 0, 0]\ndirection = 'cw'\n[[quadrotor.rotors]]\nposition = [0, 0.2, 0]\n"
     "direction = 'cw'\n[[quadrotor.rotors]]\nposition = [-0.2, 0, 0]\ndirection = 'cw'\n[[quadrotor.rotors]]\n"
     "position = [0, -0.2, 0]\ndirection = 'cw'\n", "rank 3, not 4: no thrusts make"),
    ("[[quadrotor.rotors]]\nposition = [0.2, 0, 0]\ndirection = 'up'\n",
     "direction = \"up\": must be \"ccw\" or \"cw\""),
    ("[[quadrotor.rotors]]\nposition = [0.2, 0, 0]\naxis = [0, 0, -2]\ndirection = 'cw'\n",
     "axis = [0.0, 0.0, -2.0]: must be a unit vector (its length is 2)"),
    ("[[quadrotor.rotors]]\nposition = [0.2, 0, 0]\ndirection = 'cw'\nmax_rotr_thrust = 3\n",
     "quadrotor.rotors[0].max_rotr_thrust: unknown key (did you mean 'max_rotor_thrust'?)"),
    ("[[quadrotor.rotors]]\ndirection = 'cw'\n", "quadrotor.rotors[0].position: missing key"),
    ("[[quadrotor.rotors]]\nposition = [0.2, 0, 0]\ndirection = 'cw'\n[[quadrotor.rotors]]\nposition = [0.2, 0, 0]\n"
     "direction = 'ccw'\n", "quadrotor.rotors[1].position = [0.2, 0.0, 0.0]: the place of rotor 0 as well"),
    ("[[quadrotor.rotors]]\nposition = [0.2, 0, 0]\ndirection = 'cw'\nmin_rotor_thrust = 5.0\nmax_rotor_thrust = 4.0\n",
     "quadrotor.rotors[0].min_rotor_thrust = 5: must be < quadrotor.rotors[0].max_rotor_thrust = 4 (N)"),
    ("[quadrotor]\narm_length = 0.3\n", "quadrotor.arm_length: no longer a key; the rotors are a list now"),
    ("[quadrotor]\nrotors = 3\n", "must be a list of tables, one per rotor"),
])
def test_a_vehicle_that_cannot_be_flown_is_one_line_and_exit_2(tmp_path, text, says):
    """From the command line: one line naming the problem, exit 2, nothing written."""
    assert_refused(tmp_path, text, says)


def test_a_vehicle_whose_rotors_cannot_hold_it_is_refused_with_the_rotor_and_the_numbers(tmp_path):
    """Rotors of 4 N at most under a 1.65 kg UAV and its stack: the hover trim names the rotor, what it would
    need and its limits."""
    f = tmp_path / "weak.toml"
    f.write_text("[quadrotor]\nmax_rotor_thrust = 4.0\n")
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "simulate", "--params", str(f), "--out",
                        str(tmp_path / "out")], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "the UAV cannot hover level" in r.stderr and "outside [0.3, 4] N" in r.stderr, r.stderr


def test_a_hexarotor_has_rank_4_a_tilted_one_6_and_seven_rotors_are_refused():
    """The hexarotor's effectiveness has rank 4 (coplanar) and with its rotors tilted 30 deg about their
    arms alternately rank 6 (fully actuated); seven rotors are refused with the allocation's limit."""
    hexa = params_from_toml(_hexa(), "hex")
    assert qm.allocation_rank(hexa.quadrotor) == 4
    tilted = []
    for k, r in enumerate(hexa.quadrotor.rotors):
        a = math.atan2(r.position[1], r.position[0])
        t = math.radians(30) * (1 if k % 2 else -1)
        axis = (-math.sin(a) * math.sin(t), math.cos(a) * math.sin(t), -math.cos(t))
        tilted.append(dataclasses.replace(r, axis=axis))
    assert qm.allocation_rank(dataclasses.replace(hexa.quadrotor, rotors=tuple(tilted))) == 6
    seven = hexa.quadrotor.rotors + (dataclasses.replace(hexa.quadrotor.rotors[0], position=(0.0, 0.0, -0.1)),)
    with pytest.raises(ParameterError, match="7 rotors; the allocation with rotor limits .* takes at most 6"):
        qm.quad_allocate(dataclasses.replace(hexa.quadrotor, rotors=seven))


def test_the_hexarotors_allocation_is_exact_on_its_feasible_set(redundant, rng):
    """Thrusts inside each rotor's limits, on its faces, and the 64 corners: their wrench comes back
    exactly (the thrusts need not: six rotors make four wrench components), flag 0, within the limits."""
    q = redundant.quadrotor
    lo, hi = _limits(q)
    f = _box_thrusts(q, rng)
    B = np.array(qm.mixer_matrix(q), float)
    W = f @ B.T
    got, sat = _allocate_many(q, W)
    assert np.all(sat == 0), f"{int(np.sum(sat != 0))} feasible wrenches flagged, e.g. f = {f[np.argmax(sat != 0)]}"
    assert np.max(np.abs(got @ B.T - W)) < 1e-9
    assert np.all(got >= lo - 1e-12) and np.all(got <= hi + 1e-12)


def test_the_hexarotors_allocation_follows_its_priority_against_linear_programs(redundant, rng):
    """Wrenches beyond the rotors: the same priority as four rotors' (the thrust clipped to what the rotors
    give with no torque, then the largest roll/pitch fraction a for which some yaw fraction b fits, then the
    largest b), solved by HiGHS over the six thrusts themselves (no wrench set, no elimination)."""
    from scipy.optimize import linprog

    q = redundant.quadrotor
    lo, hi = _limits(q)
    B = np.array(qm.mixer_matrix(q), float)
    n = 200
    W = np.c_[rng.uniform(0, 5 * hi.max(), n), rng.uniform(-5, 5, (n, 2)), rng.uniform(-0.8, 0.8, n)]
    got, _ = _allocate_many(q, W)
    bounds_f = list(zip(lo, hi))
    # the torque-free thrust range: min and max of f_p with B f = (T, 0, 0, 0)
    Aeq0 = B[1:]
    T_lo = linprog(B[0], A_eq=Aeq0, b_eq=np.zeros(3), bounds=bounds_f, method="highs").fun
    T_hi = -linprog(-B[0], A_eq=Aeq0, b_eq=np.zeros(3), bounds=bounds_f, method="highs").fun
    for w, f in zip(W, got):
        assert np.all(f >= lo - 1e-12) and np.all(f <= hi + 1e-12)
        exact = linprog(np.zeros(6), A_eq=B, b_eq=w, bounds=bounds_f, method="highs")
        if exact.status == 0:                               # a wrench the rotors give: exact
            assert np.max(np.abs(B @ f - w)) < 1e-8, w
            continue
        T = min(max(w[0], T_lo), T_hi)
        # variables (f, a, b): B f - a (0, M_x, M_y, 0) - b (0, 0, 0, M_z) = (T, 0, 0, 0)
        Aeq = np.c_[B, -np.r_[0, w[1], w[2], 0], -np.r_[0, 0, 0, w[3]]]
        beq = np.r_[T, 0, 0, 0]
        r1 = linprog(np.r_[np.zeros(6), -1, 0], A_eq=Aeq, b_eq=beq, bounds=bounds_f + [(0, 1), (0, 1)],
                     method="highs")
        a = r1.x[6]
        r2 = linprog(np.r_[np.zeros(6), 0, -1], A_eq=Aeq, b_eq=beq, bounds=bounds_f + [(a - 1e-9, a), (0, 1)],
                     method="highs")
        b = r2.x[7]
        ref = np.r_[T, a * w[1], a * w[2], b * w[3]]
        assert np.max(np.abs(B @ f - ref)) < 1e-6, f"wrench {w}: {B @ f} against the LP's {ref}"


def test_the_fully_actuated_allocation_is_exact_on_its_feasible_set_and_follows_its_priority(rng):
    """The tilted hexarotor (rank 6): every wrench [F_b; M] that thrusts within the limits make comes back as
    those thrusts (E is invertible), flag 0; beyond them, the priority solved by HiGHS over the six thrusts:
    the thrust -F_z clipped to what the rotors give alone, the largest fraction c of the sideways force with
    no torque, then the largest fraction a of the torque at that c."""
    from scipy.optimize import linprog

    p = params_from_toml(TILTED_HEXA, "tilted")
    q = p.quadrotor
    assert qm.fully_actuated(q)
    E = np.array(qm.effectiveness_matrix(q), float)
    lo, hi = _limits(q)
    f = _box_thrusts(q, rng)
    got, sat = _allocate_many(q, f @ E.T)
    assert np.all(sat == 0) and np.max(np.abs(got - f)) < 1e-9
    bounds = list(zip(lo, hi))
    up = -E[2]
    # the pure thrust's range: T with E f = (0, 0, -T, 0, 0, 0)
    A0 = np.delete(E, 2, axis=0)
    T_lo = linprog(up, A_eq=A0, b_eq=np.zeros(5), bounds=bounds, method="highs").fun
    T_hi = -linprog(-up, A_eq=A0, b_eq=np.zeros(5), bounds=bounds, method="highs").fun
    W = np.c_[rng.uniform(-25, 25, (200, 2)), rng.uniform(-70, 5, 200), rng.uniform(-3, 3, (200, 3))]
    got, _ = _allocate_many(q, W)
    Ei = np.linalg.inv(E)
    for w, fg in zip(W, got):
        assert np.all(fg >= lo - 1e-12) and np.all(fg <= hi + 1e-12)
        if np.all(Ei @ w >= lo) and np.all(Ei @ w <= hi):
            assert np.max(np.abs(E @ fg - w)) < 1e-8
            continue
        T = min(max(-w[2], T_lo), T_hi)
        side, tq = np.r_[w[0], w[1], 0, 0, 0, 0], np.r_[0, 0, 0, w[3:]]
        # max c with E f = (0, 0, -T, 0, 0, 0) + c side; then max a with + a tq at that c
        r1 = linprog(np.r_[np.zeros(6), -1], A_eq=np.c_[E, -side], b_eq=np.r_[0, 0, -T, 0, 0, 0],
                     bounds=bounds + [(0, 1)], method="highs")
        c = r1.x[6]
        r2 = linprog(np.r_[np.zeros(6), -1], A_eq=np.c_[E, -tq], b_eq=np.r_[0, 0, -T, 0, 0, 0] + c * side,
                     bounds=bounds + [(0, 1)], method="highs")
        a = r2.x[6]
        ref = np.r_[c * w[0], c * w[1], -T, a * w[3:]]
        assert np.max(np.abs(E @ fg - ref)) < 1e-6, f"wrench {w}: {E @ fg} against the LP's {ref}"


@pytest.mark.slow
def test_the_fully_actuated_hexarotor_flies_level_and_verify_passes_it(tmp_path):
    """The tilted hexarotor flies the short mission to the goal holding its attitude within 0.5 deg of level
    (the cascade's hexarotor tilts 7.5 deg), and verify passes it: the same loop (13), its passivity and
    margins, with the force given as it is."""
    import json

    f = ROOT / "examples" / "tilted_hexarotor.toml"
    r = _run(["simulate", "--params", str(f), "--mission", str(ROOT / "flyinghand_sym" / "data" / "mission_short.toml"),
              "--out", str(tmp_path / "s")], tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert s["goal"]["reached"] and s["diverged"] is None, s["goal"]
    z = np.load(tmp_path / "s" / "timeseries.npz")
    qv = np.c_[z["q_b_i_w"], z["q_b_i_x"], z["q_b_i_y"], z["q_b_i_z"]]
    tilt = 2 * np.arcsin(np.clip(np.hypot(qv[:, 1], qv[:, 2]) / np.linalg.norm(qv, axis=1), 0, 1))
    assert np.degrees(tilt.max()) < 0.5, np.degrees(tilt.max())
    r = _run(["verify", "--params", str(f), "--json", str(tmp_path / "v.json")], tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "v.json").read_text())["verdict"] == "pass"


def test_a_change_of_the_tables_limit_reaches_every_rotor_that_gives_none():
    """A rotor that leaves out its limit takes the [quadrotor] table's, also when the table is changed
    later (a campaign's varied key, dataclasses.replace)."""
    p = load_params()
    q = dataclasses.replace(p.quadrotor, max_rotor_thrust=8.0)
    assert list(qm.rotor_geometry(q)["max"]) == [8.0] * 4
    a = params_from_toml(ASYMMETRIC, "asym").quadrotor
    assert list(qm.rotor_geometry(a)["max"]) == [9.0, 7.0, 9.0, 9.0]
    assert list(qm.rotor_geometry(a)["min"]) == [0.25, 0.25, 0.25, 0.4]


@pytest.mark.slow
@pytest.mark.parametrize("example", ["quad_x.toml", "hexarotor_x.toml"])
def test_each_example_vehicle_flies_the_short_mission_to_the_goal(tmp_path, example):
    """examples/quad_x.toml and examples/hexarotor_x.toml fly the short mission: each docks, grasps, pulls the
    object off and holds it to the end, its rotors' thrusts (as many columns as rotors) within their limits."""
    import csv
    import json

    out = tmp_path / "x"
    params_file = ROOT / "examples" / example
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "simulate", "--params", str(params_file),
                        "--mission", str(ROOT / "flyinghand_sym" / "data" / "mission_short.toml"), "--out", str(out)],
                       capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["goal"]["reached"] and s["diverged"] is None and not s["object_dropped"]["dropped"], s["goal"]
    for event in ("docked", "grasped", "detached", "held_to_end"):
        assert s["goal"][event]["reached"], event
    q = load_params(params_file).quadrotor
    lo, hi = _limits(q)
    with open(out / "timeseries.csv") as fh:
        rows = csv.reader(fh)
        head = next(rows)
        cols = [k for k, h in enumerate(head) if h.startswith("rotor_N")]
        assert len(cols) == len(q.rotors), head
        f = np.array([[float(row[k]) for k in cols] for row in rows])
    assert np.all(f >= lo - 1e-9) and np.all(f <= hi + 1e-9) and f.max() > f.min()


@pytest.fixture(scope="module", params=["quad_x.toml", "hexarotor_x.toml", "tilted_hexarotor.toml",
                                        "four_finger_gripper.toml"])
def example_flight(request):
    """Each shipped example's short mission (the vehicles, and the four-finger hand on the '+'), flown in this
    process: (its parameters, the run)."""
    from flyinghand_sym.sim import run
    from flyinghand_sym.sim.mission import load_mission

    p = load_params(ROOT / "examples" / request.param)
    return p, run.simulate(p, load_mission(ROOT / "flyinghand_sym" / "data" / "mission_short.toml"))


@pytest.mark.slow
@pytest.mark.parametrize("loop", ["man", "uav"])
def test_each_example_vehicles_loops_keep_their_power_balance(example_flight, loop):
    """Paper (13)'s power balance on each shipped example's mission, as on the paper's (test_sim): the storage
    gained beyond the port's work is minus what the law's damping took out, to 5 % of it, whether the UAV's
    law is the cascade (the X, the hexarotor) or the whole wrench (the tilted hexarotor), with the
    manipulator loaded by each vehicle's own motion and by the four-finger hand's grasp."""
    from flyinghand_sym.sim.output import goal_line
    from flyinghand_sym.sim.plots import passivity_excess

    params, result = example_flight
    assert goal_line(result) == ""
    dissipated = np.cumsum(damper_power(result, params, loop)) * result.timing.tick
    exc = passivity_excess(result, loop)
    assert dissipated[-1] > 0
    assert np.max(np.abs(exc + dissipated)) < 0.05 * dissipated[-1], (np.max(np.abs(exc + dissipated)),
                                                                       dissipated[-1])


def test_the_mjcf_actuators_give_each_rotors_wrench(any_vehicle):
    """MuJoCo's actuator of each rotor gives the UAV the column of the effectiveness matrix: the force along
    the rotor's axis and its moment about the c.g. (the tilted layout's sideways forces too)."""
    mujoco = pytest.importorskip("mujoco", reason="MuJoCo is not installed: pip install 'flyinghand_sym[mujoco]'")
    from flyinghand_sym.mjcf import model

    m = mujoco.MjModel.from_xml_string(model.write_mjcf(any_vehicle).xml)
    d = mujoco.MjData(m)
    E = np.array(qm.effectiveness_matrix(any_vehicle.quadrotor), float)
    va = m.joint("uav").dofadr[0]
    for i in range(len(any_vehicle.quadrotor.rotors)):
        d.ctrl[:] = 0.0
        d.ctrl[i] = 1.0
        mujoco.mj_forward(m, d)
        wrench = d.qfrc_actuator[va:va + 6]           # force in F_i, moment in F_b (level, F_b = F_i's axes)
        np.testing.assert_allclose(wrench[:3], E[:3, i], atol=1e-12)
        np.testing.assert_allclose(wrench[3:], E[3:, i], atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("example", ["quad_x.toml", "hexarotor_x.toml", "tilted_hexarotor.toml"])
def test_mujoco_and_our_plant_agree_tick_by_tick_on_each_example_vehicle(example):
    """Each shipped vehicle's free flight (0.5 s) and random smooth inputs about it (0.2 s): MuJoCo (0.1 g arm
    links) and our plant agree after each tick as the paper's quadrotor's do (test_mujoco); the tilted
    hexarotor's rotors thrust sideways as well, so its actuators are the six rotors' full wrenches."""
    pytest.importorskip("mujoco", reason="MuJoCo is not installed: pip install 'flyinghand_sym[mujoco]'")
    from flyinghand_sym.mjcf import compare

    vehicle = params_from_toml((ROOT / "examples" / example).read_text(), example)
    r = compare.cross_check(vehicle, duration=0.5, arm_masses=(1e-4,), random_s=0.2, open_loop_s=0.1)
    for name, res in r["inputs"].items():
        t = res["tickwise"]["0.0001"]
        assert t["max_position_m"] < 1e-7 and t["max_attitude_rad"] < 1e-6, (name, t)
        assert t["max_theta_rad"] < 1e-6 and t["max_dtheta_rad_s"] < 1e-4, (name, t)
        assert t["max_energy_J"] < 1e-6 and t["max_closure_m"] < 1e-7, (name, t)


def _run(args, cwd, timeout=900):
    return subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


@pytest.mark.slow
def test_every_command_takes_the_hexarotor(tmp_path):
    """verify passes it, generate writes its host C (the allocation of six rotors among it), tune finds gains
    that verify passes, and a campaign varying the table's rotor limit flies it: the limit reaches every
    rotor that gives none."""
    import json

    hexa = str(ROOT / "examples" / "hexarotor_x.toml")
    r = _run(["verify", "--params", hexa, "--json", str(tmp_path / "v.json")], tmp_path)
    assert r.returncode == 0, r.stderr
    v = json.loads((tmp_path / "v.json").read_text())
    assert v["verdict"] == "pass", v["verdict"]
    r = _run(["generate", "--params", hexa, "--out", str(tmp_path / "gen")], tmp_path)
    assert r.returncode == 0, r.stderr
    api = (tmp_path / "gen" / "c" / "fh_api.c").read_text()
    assert "int fh_quad_allocate(const fh_real wrench[4], fh_real f[6]" in api      # six thrusts out
    assert "allocation with rotor limits for 6 rotors" in (tmp_path / "gen" / "c" / "flyinghand.h").read_text()
    r = _run(["tune", "--params", hexa, "--out", str(tmp_path / "gains.toml")], tmp_path)
    assert r.returncode == 0 and "verify passes with it" in r.stderr, r.stderr
    (tmp_path / "c.toml").write_text('runs = 2\nseed = 3\nmission = "short"\n[[vary]]\n'
                                     'key = "quadrotor.max_rotor_thrust"\ndist = "uniform"\nlow = 7.0\nhigh = 9.0\n')
    r = _run(["campaign", str(tmp_path / "c.toml"), "--params", hexa, "--out", str(tmp_path / "camp"),
              "--workers", "2", "--quiet"], tmp_path)
    assert r.returncode == 0 and "2 reached the goal" in r.stderr, r.stderr


@pytest.mark.slow
def test_the_hexarotor_flies_with_the_firmware_in_the_loop(tmp_path):
    """simulate --firmware on the hexarotor's short mission: the board's firmware in simavr, the goal reached,
    its events and paths within the bounds of the firmware check."""
    import json

    r = _run(["simulate", "--firmware", "--params", str(ROOT / "examples" / "hexarotor_x.toml"), "--mission",
              str(ROOT / "flyinghand_sym" / "data" / "mission_short.toml"), "--out", str(tmp_path / "fw")], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "0 overruns" in r.stderr, r.stderr
    s = json.loads((tmp_path / "fw" / "summary.json").read_text())
    assert s["goal"]["reached"], s["goal"]
