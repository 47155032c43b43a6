"""The multirotor: its rotors, mixer, allocation with rotor limits, Newton-Euler dynamics (1), reduced model
(5)-(6).

All parameters are in SI units and come from :class:`flyinghand_sym.params.QuadrotorParams`.

Frames: F_i with z down (gravity +g e_z), F_b at the c.g. (x forward, y right, z down).

The vehicle is its list of rotors (``quadrotor.rotors``, in the vocabulary of PX4's ``CA_ROTORn_*``): rotor i
at p_i thrusts f_i along the unit axis a_i and turns about it with spin_i = +1 (counter-clockwise seen from
the tip of a_i) or -1, so its reaction torque on the body is -spin_i k_m f_i a_i. Its unit thrust's wrench
about the c.g. is the column [a_i; p_i x a_i - spin_i k_m a_i] of the effectiveness matrix E (6 x N, PX4's
name); the mixer B (4 x N) is its upward thrust -E_z and its three moments. The paper's platform (Sec. II-C)
is the '+' layout with arm d and torque ratio c::

                 x_b
                  ^   1 (d, 0)  cw
                  |
     4 (0, -d) ---+--- 2 (0, d)  ccw  -> y_b
        ccw       |
                  3 (-d, 0)  cw

with every axis -z_b: a thrust f_i at r_i gives the moment r_i x (-f_i e_z) = (-f_i r_iy, f_i r_ix, 0) and
the reaction torque s_i c f_i about z_b, s = spin = (-1, +1, -1, +1): the paper's mixer's columns.

Newton-Euler (derived in F_b for the rotation, F_i for the translation; the manipulator's wrench
(f_man_m, M_man_m) acts at the F_m origin p_m_b, expressed in F_m):
  m v' = m g e_z + R_b_i (sum_i f_i a_i) + R_b_i R_m_b f_man_m
  J w' = -w x J w + M_gy + M_p + R_m_b M_man_m + p_m_b x (R_m_b f_man_m)
with M_p the rotors' moments (E's lower rows times f), M_gy = -w x h_r and h_r = J_r sum_i spin_i Omega_i a_i
the rotors' angular momentum (for the '+': -J_r (sum_i s_i Omega_i) e_z), Omega_i = sqrt(f_i / k_f,i).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import sympy as sp

from ..frames import cross, quat_rate, quat_to_rot, rpy_matrix, vec
from ..params import Params, QuadrotorParams, rotor_value
from ..symbolic import Chain, Port, SymbolicFunction
from .delta import num

SPIN = (-1, 1, -1, 1)  # the paper's mixer (Sec. II-C): the sign of rotor i's reaction torque about z_b


def _snap(x: float):
    """A matrix entry as SymPy: an integer below 1e-12 of it as that Integer (0, 1, -1 exactly), else its
    Float, so that a layout's zeros and unit thrusts vanish from the generated code."""
    r = round(x)
    return sp.Integer(r) if abs(x - r) < 1e-12 and abs(r) <= 1 else num(float(x))


def rotor_geometry(q: QuadrotorParams) -> dict:
    """The rotors of ``quadrotor.rotors`` as arrays, one row per rotor.

    Parameters
    ----------
    q : QuadrotorParams
        The vehicle.

    Returns
    -------
    dict
        ``position`` (m, N x 3) and ``axis`` (-, N x 3, the thrust's direction) in F_b; ``spin`` (N, +1 for a
        rotor turning counter-clockwise about its axis, -1 clockwise: its angular velocity is ``spin * axis``);
        ``moment`` (m, N: the signed reaction torque per newton of thrust, -spin k_m, along the axis);
        ``k_f`` (N*s^2, N), ``min`` and ``max`` (N, N).
    """
    rs = q.rotors
    spin = np.array([1.0 if r.direction == "ccw" else -1.0 for r in rs])

    def each(name):
        return np.array([rotor_value(q, r, name) for r in rs], float)
    return {"position": np.array([r.position for r in rs], float), "axis": np.array([r.axis for r in rs], float),
            "spin": spin, "moment": -spin * each("torque_ratio"), "k_f": each("thrust_coefficient"),
            "min": each("min_rotor_thrust"), "max": each("max_rotor_thrust")}


def _pure_thrust(q: QuadrotorParams) -> np.ndarray:
    """c = B^-1 e_1: the rotor thrusts (N) of one newton of upward thrust with no torque."""
    return np.linalg.solve(np.array(_mixer_rows(q), float), [1.0, 0.0, 0.0, 0.0])


MAX_REDUNDANT = 2   # rotors beyond four the allocation takes: its closed form eliminates that many free thrusts
ROTOR_SLOTS = 4 + MAX_REDUNDANT  # the simulation's rotor inputs: a vehicle of fewer rotors leaves the rest at 0


@cache
def wrench_set(q: QuadrotorParams) -> dict:
    """The wrenches [f_p, M_x, M_y, M_z] the rotors give within their limits, as half-spaces: the zonotope
    B [f_min, f_max] has its facets' normals orthogonal to three independent columns of B, and its support
    in a direction nu is nu . B c + sum_j r_j |nu . b_j| (c the limits' middle, r their half-widths).
    Every such normal is taken (both signs, parallel ones once), so the half-spaces are exactly the set
    also when the columns are not in general position (a hexarotor's opposite rotors: b_j + b_j+3 = 2 e_1).

    Parameters
    ----------
    q : QuadrotorParams
        The vehicle.

    Returns
    -------
    dict
        ``normal`` (K x 4, unit), ``support`` (K, about the centre: nu . (w - ``centre_w``) <= support),
        ``centre_f`` (N, N) and ``centre_w`` (4, N and N*m).
    """
    from itertools import combinations

    B = np.array(_mixer_rows(q), float)
    g = rotor_geometry(q)
    c, r = (g["min"] + g["max"]) / 2, (g["max"] - g["min"]) / 2
    seen, normals = set(), []
    for S in combinations(range(B.shape[1]), 3):
        u, sv, _ = np.linalg.svd(B[:, S])
        if sv[-1] < 1e-9 * sv[0]:
            continue
        nu = u[:, 3]
        nu = nu / np.linalg.norm(nu)
        key = tuple(np.round(nu * np.sign(nu[np.argmax(np.abs(nu) > 1e-9)]), 9))
        if key in seen:
            continue
        seen.add(key)
        normals += [nu, -nu]
    N = np.array(normals)
    support = np.abs(N @ B) @ r
    return {"normal": N, "support": support, "centre_f": c, "centre_w": B @ c}


def _redundant_thrust_range(q: QuadrotorParams) -> tuple:
    """[T_lo, T_hi]: the thrusts T with T e_1 in ``wrench_set`` (no torque); T_lo > T_hi when there is none."""
    z = wrench_set(q)
    nu0, room = z["normal"][:, 0], z["support"] + z["normal"] @ z["centre_w"]
    lo = max([room[k] / nu0[k] for k in range(len(nu0)) if nu0[k] < -1e-12], default=-np.inf)
    hi = min([room[k] / nu0[k] for k in range(len(nu0)) if nu0[k] > 1e-12], default=np.inf)
    if any(room[k] < -1e-9 for k in range(len(nu0)) if abs(nu0[k]) <= 1e-12):
        return np.inf, -np.inf
    return float(lo), float(hi)


def _symmetric(q: QuadrotorParams) -> bool:
    """Four rotors, each carrying the same share of a pure thrust, with the same limits (the '+', an X)."""
    if len(q.rotors) != 4:
        return False
    g, c = rotor_geometry(q), _pure_thrust(q)
    n = len(c)
    return bool(np.all(np.abs(c - 1.0 / n) < 1e-12) and np.all(g["min"] == g["min"][0])
                and np.all(g["max"] == g["max"][0]))


def thrust_range(q: QuadrotorParams) -> tuple:
    """The least and the most upward thrust the rotors give with no torque: for four rotors T c within every
    rotor's limits, c = B^-1 e_1 the pure thrust's share of each rotor, so T in [max_i f_min,i / c_i,
    min_i f_max,i / c_i] (N f_min and N f_max when every rotor carries an equal share); for more, the thrust
    axis's stretch inside ``wrench_set``.

    Parameters
    ----------
    q : QuadrotorParams
        The vehicle (``check_vehicle`` passed: every c_i > 0).

    Returns
    -------
    (float, float)
        (N), (N).
    """
    g = rotor_geometry(q)
    n = len(q.rotors)
    if n > 4:
        return _redundant_thrust_range(q)
    if _symmetric(q):
        return float(n * g["min"][0]), float(n * g["max"][0])
    return _share_range(_pure_thrust(q), g)


def rotor_reach(q: QuadrotorParams) -> float:
    """The farthest rotor centre from the z_b axis (m): how far the rotors reach out sideways.

    Parameters
    ----------
    q : QuadrotorParams
        The vehicle.

    Returns
    -------
    float
        max_i sqrt(p_i,x^2 + p_i,y^2) (m).
    """
    return float(np.hypot(*rotor_geometry(q)["position"][:, :2].T).max())


@cache
def effectiveness_matrix(q: QuadrotorParams) -> sp.Matrix:
    """The wrench of unit rotor thrusts: column i is [a_i; p_i x a_i + m_i a_i] for rotor i at p_i thrusting
    along a_i with the signed reaction torque m_i per newton (``rotor_geometry``), as PX4's control allocator
    builds its effectiveness matrix from ``CA_ROTORn_*``.

    Parameters
    ----------
    q : QuadrotorParams
        The vehicle (``rotors``).

    Returns
    -------
    sympy.Matrix
        E (6 x N): force (N) and moment about the c.g. (N*m) in F_b per newton of each rotor's thrust.

    References
    ----------
    Paper Sec. II-C (the mixer is rows 3, 4, 5, 6 of E with the force row negated, for rotors along -z_b).
    """
    g = rotor_geometry(q)
    cols = []
    for p, a, m in zip(g["position"], g["axis"], g["moment"]):
        cols.append([*a, *(np.cross(p, a) + m * a)])
    return sp.Matrix(6, len(cols), lambda i, j: _snap(cols[j][i]))


def allocation_rank(q: QuadrotorParams) -> int:
    """The rank of the effectiveness matrix: the number of independent wrench directions the rotors make,
    4 for a coplanar multirotor (thrust and three torques), up to 6 for a fully actuated one.

    Parameters
    ----------
    q : QuadrotorParams
        The vehicle.

    Returns
    -------
    int
        rank E (-).
    """
    return int(np.linalg.matrix_rank(np.array(effectiveness_matrix(q), float), tol=1e-9))


def fully_actuated(q: QuadrotorParams) -> bool:
    """Whether the rotors make every wrench direction (rank E = 6): the vehicle then holds its attitude and
    its position independently (``control.uav.uav_control``'s force law, ``quad_allocate`` of the whole
    wrench) instead of tilting to move.

    Parameters
    ----------
    q : QuadrotorParams
        The vehicle.

    Returns
    -------
    bool
        rank E = 6.
    """
    return allocation_rank(q) == 6


def check_vehicle(q: QuadrotorParams) -> None:
    """Refuse a rotor list the cascade cannot fly: the thrust along -z_b and the three torques must be
    independent (rank 4), every thrust must point up, some thrust within the limits must be free of torque,
    and the allocation takes 4 to ``4 + MAX_REDUNDANT`` rotors.

    Parameters
    ----------
    q : QuadrotorParams
        The vehicle.

    Raises
    ------
    ParameterError
        One line naming the wrench the rotors cannot make, or the count.
    """
    from ..params import ParameterError

    g = rotor_geometry(q)
    n = len(q.rotors)
    B = np.array(_mixer_rows(q), float)
    rank = int(np.linalg.matrix_rank(B, tol=1e-9))
    if rank < 4:
        _, _, vt = np.linalg.svd(B.T)
        lost = vt[-1] / np.abs(vt[-1]).max()
        names = ("thrust", "roll torque", "pitch torque", "yaw torque")
        what = " + ".join(f"{c:.3g} {nm}" for c, nm in zip(lost, names) if abs(c) > 1e-6)
        raise ParameterError(f"quadrotor.rotors: the {n} rotors' thrust and torques have rank {rank}, not 4: "
                             f"no thrusts make {what} (move a rotor off the line or plane of the others, or turn "
                             "a rotor the other way)")
    up = -g["axis"][:, 2]
    if np.any(up <= 0):
        i = int(np.argmin(up))
        raise ParameterError(f"quadrotor.rotors[{i}].axis = {list(g['axis'][i])}: must thrust upward (a negative z "
                             "component in F_b, z down)")
    if n > 4 + MAX_REDUNDANT:
        raise ParameterError(f"quadrotor.rotors: {n} rotors; the allocation with rotor limits (fh_quad_allocate) "
                             f"takes at most {4 + MAX_REDUNDANT}: its closed form eliminates the {n - 4} thrusts "
                             f"beyond the four wrench components, and grows as the power 2^{n - 4} of the "
                             "constraints (give 4 to 6 rotors)")
    if n > 4:
        lo, hi = _redundant_thrust_range(q)
        if not lo < hi:
            raise ParameterError(f"quadrotor.rotors: no thrust within the {n} rotors' limits is free of torque "
                                 "(move the rotors so that the c.g. is nearer their middle, or widen the limits)")
        return
    c = _pure_thrust(q)
    if np.any(c <= 1e-9):
        i = int(np.argmin(c))
        raise ParameterError(f"quadrotor.rotors[{i}]: a thrust with no torque needs {c[i]:.3g} N of this rotor per "
                             "newton, and a rotor cannot pull (place the rotors around the c.g.)")
    lo, hi = _share_range(c, g)
    if lo >= hi:
        i, j = int(np.argmax(g["min"] / c)), int(np.argmin(g["max"] / c))
        raise ParameterError(f"quadrotor.rotors: no thrust is free of torque within the limits: rotor {i} at its "
                             f"least gives at least {lo:.3g} N, rotor {j} at its most at most {hi:.3g} N (move the "
                             "rotors so that the c.g. is nearer their middle, or widen the limits)")


def _mixer_rows(q: QuadrotorParams) -> sp.Matrix:
    """[f_p, M_x, M_y, M_z] per newton of each rotor's thrust: E's upward force and its three moments."""
    E = effectiveness_matrix(q)
    return sp.Matrix.vstack(-E[2, :], E[3:, :])


def mixer_matrix(q: QuadrotorParams | None = None) -> sp.Matrix:
    """[f_p, M_x, M_y, M_z]^T = B [f_1..f_N]^T: the upward thrust along -z_b and the torques of the rotor
    thrusts (paper, Sec. II-C); the paper's symbolic '+' mixer in d and c when q is None.

    Parameters
    ----------
    q : QuadrotorParams, optional
        The vehicle (``rotors``); the paper's mixer with symbols d (arm length, m) and c (torque ratio, m)
        when omitted.

    Returns
    -------
    sympy.Matrix
        B (4 x N): thrust (N) and torques (N*m) per newton of each rotor's thrust.

    Raises
    ------
    ParameterError
        The rotors cannot fly the cascade (``check_vehicle``).
    """
    if q is None:
        d, c = sp.symbols("d c", positive=True)
        return sp.Matrix([[1, 1, 1, 1], [0, -d, 0, d], [d, 0, -d, 0], [-c, c, -c, c]])
    check_vehicle(q)
    return _mixer_rows(q)


@cache
def quad_mixer(q: QuadrotorParams) -> SymbolicFunction:
    """The mixer as a generated function, ``fh_quad_mixer``: rotor thrusts to total thrust and body torques.

    Parameters
    ----------
    q : QuadrotorParams
        The vehicle (``rotors``).

    Returns
    -------
    SymbolicFunction
        f (N, one per rotor) -> wrench [f_p (N), M_x, M_y, M_z (N*m)] in F_b.

    References
    ----------
    Paper Sec. II-C.
    """
    B = mixer_matrix(q)
    f = vec("f", B.shape[1])
    return SymbolicFunction(
        name="fh_quad_mixer",
        inputs=(Port("f", f, f"rotor thrusts f_1..f_{B.shape[1]} (N)"),),
        outputs=(Port("wrench", B * f, "total thrust f_p (N) and torques M_x, M_y, M_z (N*m) in F_b"),),
        doc="Quadrotor mixer: rotor thrusts to total thrust and body torques.", paper_ref="paper Sec. II-C (mixer)")


def _feasible_fraction(g0, dg, flat: bool = False):
    """Largest a in [0, 1] with g0_k + a dg_k <= 0 for every k, given g0_k <= 0 (a = 0 feasible).
    ``flat``: one Min of all the candidates, left unevaluated (SymPy's pairwise simplification of a Min
    grows as the square of its arguments: hundreds of them for five or six rotors)."""
    if flat:
        cands = [sp.Piecewise((-a / b, b > 0), (1, True)) for a, b in zip(g0, dg) if b != 0]
        return sp.Max(sp.Min(sp.Integer(1), *cands, evaluate=False), 0, evaluate=False)
    out = sp.Integer(1)
    for a, b in zip(g0, dg):
        if b == 0:
            continue
        out = sp.Min(out, sp.Piecewise((-a / b, b > 0), (1, True)))
    return sp.Max(out, 0)


def _limit_symbols(geo: dict) -> tuple:
    """The rotor limits as SymPy numbers for the allocations: (lo, hi) and the same widened by 1e-12 f_max
    (lw, hw), so that a wrench made by thrusts on a limit, rounded, still counts as feasible; one number
    for every rotor when every rotor has it (one constant in the generated code)."""
    n = len(geo["min"])

    def each(xs):
        v = [num(float(x)) for x in xs]
        return [v[0]] * n if all(x == xs[0] for x in xs) else v
    lo, hi = each(geo["min"]), each(geo["max"])
    tol = each(1e-12 * geo["max"])
    return lo, hi, [a - b for a, b in zip(lo, tol)], [a + b for a, b in zip(hi, tol)]


def _share_range(share, geo: dict) -> tuple:
    """[max_i f_min,i / c_i, min_i f_max,i / c_i] (N): the thrusts T whose rotor thrusts T c (c the
    rotors' shares of a newton, those above 0) are within every limit."""
    on = share > 1e-12
    return float(np.max(geo["min"][on] / share[on])), float(np.min(geo["max"][on] / share[on]))


@cache
def quad_allocate(q: QuadrotorParams) -> SymbolicFunction:
    """Wrench -> rotor thrusts within [min, max]: keep the thrust, then as much roll/pitch as any yaw allows,
    then as much yaw as is left (paper Sec. II-C, the mixer inverse with rotor limits).

    With the thrust T clipped to what the rotors give with no torque (``thrust_range``: [4 f_min, 4 f_max]
    for the paper's '+'), so that f_T is within the limits, f = f_T + a f_rp + t u, where
    f_T = B^-1 (T, 0, 0, 0), f_rp = B^-1 (0, M_x, M_y, 0), u the yaw column of B^-1 scaled so that the
    rotor k of the largest entry has |u_k| = 1 (u = SPIN for the paper's '+') and t the yaw thrust of
    rotor k (t = (B^-1 M_z e_4)_k / u_k for the whole yaw torque), t between 0 and that. Each rotor limit
    bounds t from one side by a line in a: f_min,i <= f_T,i + a f_rp,i + u_i t <= f_max,i (a rotor with
    u_i = 0 bounds a alone). The largest a in [0, 1] for which some t is left is the least of the crossings
    of every lower bound with every upper bound (Fourier-Motzkin: 25 pairs of lines for four rotors), and t
    is then the whole yaw thrust clipped to what is left at that a. Every wrench that thrusts within the
    limits produce is returned exactly (a = 1, t whole). When the rotors' shares of a pure thrust or their
    limits differ, a wrench can be within the limits with more (or less) thrust than the rotors give with no
    torque: B^-1 w is then taken when it is within the limits, the priority otherwise (at the border
    between the two the thrusts may jump; for the paper's '+' and an X the two agree and only the priority
    is generated).

    Parameters
    ----------
    q : QuadrotorParams
        The vehicle (four rotors: geometry in m, limits in N).

    Returns
    -------
    SymbolicFunction
        ``fh_quad_allocate``: wrench [f_p (N), M (N*m)] -> f (N, one per rotor), saturation flags.
    """
    w = vec("wrench", 4)
    B = mixer_matrix(q)
    n = B.shape[1]
    if fully_actuated(q):
        return _allocate_full(q)
    if n > 4:
        return _allocate_redundant(q, w)
    geo = rotor_geometry(q)
    lo, hi, lw, hw = _limit_symbols(geo)
    Binv = B.inv()
    yaw = [float(Binv[i, 3]) for i in range(n)]
    k = max(range(n), key=lambda i: (round(abs(yaw[i]), 12), i))
    u = [_snap(y / abs(yaw[k])) for y in yaw]
    ch = Chain("al_")
    if _symmetric(q):                                  # N f_min .. N f_max
        T_lo, T_hi = n * lo[0], n * hi[0]
    else:
        T_lo, T_hi = (num(x) for x in thrust_range(q))
    T = ch.let("T", sp.Min(sp.Max(w[0], T_lo), T_hi))
    base = [ch.let(f"b{i}", e) for i, e in enumerate(Binv * sp.Matrix([T, 0, 0, 0]))]
    drp = [ch.let(f"r{i}", e) for i, e in enumerate(Binv * sp.Matrix([0, w[1], w[2], 0]))]
    t_full = ch.let("tz", (Binv * sp.Matrix([0, 0, 0, w[3]]))[k] / u[k])  # the yaw thrust t of the whole M_z
    # bounds on t as lines alpha + beta a: lower (t >= ...) and upper (t <= ...), on the widened limits
    lower, upper, alone = [(sp.Min(t_full, 0), 0)], [(sp.Max(t_full, 0), 0)], []
    for i in range(n):
        if u[i] == 0:                                  # no yaw from rotor i: its limits bound a alone (<= 0)
            alone += [(lw[i] - base[i], -drp[i]), (base[i] - hw[i], drp[i])]
        elif u[i] > 0:
            lower.append(((lw[i] - base[i]) / u[i], -drp[i] / u[i]))
            upper.append(((hw[i] - base[i]) / u[i], -drp[i] / u[i]))
        else:
            lower.append(((base[i] - hw[i]) / -u[i], drp[i] / -u[i]))
            upper.append(((base[i] - lw[i]) / -u[i], drp[i] / -u[i]))
    # a = 0 is feasible (T is clipped, t = 0): g0 <= 0 up to rounding, which the Min removes
    g0 = [ch.let(f"g{j}{k}", sp.Min(lb[0] - ub[0], 0)) for j, lb in enumerate(lower) for k, ub in enumerate(upper)]
    dg = [ch.let(f"h{j}{k}", lb[1] - ub[1]) for j, lb in enumerate(lower) for k, ub in enumerate(upper)]
    g0 += [ch.let(f"ga{j}", sp.Min(c[0], 0)) for j, c in enumerate(alone)]
    dg += [ch.let(f"ha{j}", c[1]) for j, c in enumerate(alone)]
    a_rp = ch.let("arp", _feasible_fraction(g0, dg))
    t_lo = ch.let("tlo", sp.Max(*[a + b * a_rp for a, b in lower]))
    t_hi = ch.let("thi", sp.Min(*[a + b * a_rp for a, b in upper]))
    t = ch.let("t", sp.Min(sp.Max(t_full, t_lo), t_hi))
    f = sp.Matrix([sp.Min(sp.Max(base[i] + a_rp * drp[i] + u[i] * t, lo[i]), hi[i]) for i in range(n)])
    eps = num(1e-9)
    sat = (sp.Piecewise((1, sp.Abs(t - t_full) > eps * (1 + sp.Abs(t_full))), (0, True))
           + sp.Piecewise((2, a_rp < 1 - eps), (0, True))
           + sp.Piecewise((4, sp.Abs(T - w[0]) > eps), (0, True)))
    if not _symmetric(q):
        # unequal shares or limits: a wrench the rotors give may thrust beyond what they give with no torque,
        # where the priority above would clip it; such a wrench is taken exactly, B^-1 w, first
        exact = [ch.let(f"x{i}", e) for i, e in enumerate(Binv * w)]
        inside = sp.And(*[sp.And(exact[i] >= lw[i], exact[i] <= hw[i]) for i in range(n)])
        f = sp.Matrix([sp.Piecewise((sp.Min(sp.Max(exact[i], lo[i]), hi[i]), inside), (f[i], True))
                       for i in range(n)])
        sat = sp.Piecewise((0, inside), (sat, True))
    return SymbolicFunction(
        name="fh_quad_allocate",
        inputs=(Port("wrench", w, "desired f_p (N), M_x, M_y, M_z (N*m)"),),
        outputs=(Port("f", f, "rotor thrusts within [min_rotor_thrust, max_rotor_thrust] (N)"),
                 Port("saturation", sp.Matrix([sat]),
                      "bit 1: yaw torque reduced, 2: roll/pitch reduced, 4: thrust clipped")),
        doc="Control allocation with rotor limits: the inverse mixer, exact for every wrench the rotors can give; "
            "otherwise the total thrust kept (clipped to what four rotors give), then the largest fraction of the "
            "roll/pitch torques for which some yaw torque fits, then the largest fraction of the yaw torque.",
        paper_ref="paper Sec. II-C (mixer inverse)", intermediates=ch.as_tuple())


def _nz(x: float, tol: float = 1e-12):
    """A constant coefficient as SymPy, 0 below ``tol``."""
    return sp.Integer(0) if abs(x) < tol else num(float(x))


def _eliminate(rows: list, k: int) -> list:
    """Fourier-Motzkin: the constraints c . z <= e (c constant, e an expression) without z_k: every pair of
    a positive and a negative coefficient of z_k combined, those without z_k kept."""
    pos = [(c, e) for c, e in rows if c[k] > 1e-12]
    neg = [(c, e) for c, e in rows if c[k] < -1e-12]
    out = [(c, e) for c, e in rows if abs(c[k]) <= 1e-12]
    for cp, ep in pos:
        for cn, en in neg:
            a, b = -cn[k], cp[k]                       # a cp + b cn has no z_k
            c = a * cp + b * cn
            c[k] = 0.0
            out.append((c, a * ep + b * en))
    return out


def _preimage(ch: Chain, target: sp.Matrix, q: QuadrotorParams, lw: list, hw: list) -> list:
    """Thrusts f with B f = target within [lw, hw], for a target the rotors give: f = B^+ target + Z z with
    Z an orthonormal basis of B's null space, z found coordinate by coordinate: Fourier-Motzkin gives z_1's
    interval, z_1 is its middle, then z_2's interval at that z_1 and its middle, and so on. Each interval
    is not empty when the target is in ``wrench_set``, so f is within the limits (to rounding); the middles
    are continuous in the target."""
    B = _mixer_values(q)
    n = B.shape[1]
    P = np.linalg.pinv(B)
    Z = np.linalg.svd(B)[2][4:].T                      # n x (n - 4)
    m = Z.shape[1]
    fp = [ch.let(f"p{i}", sum(_nz(P[i, j]) * target[j] for j in range(4))) for i in range(n)]
    # lw_i <= fp_i + Z_i z <= hw_i as rows c . z <= e
    rows = [(Z[i].copy(), hw[i] - fp[i]) for i in range(n)] + [(-Z[i].copy(), fp[i] - lw[i]) for i in range(n)]
    systems = [rows]
    for k in range(m - 1, 0, -1):
        systems.append(_eliminate(systems[-1], k))
    z = []
    for k in range(m):
        sys_k = systems[m - 1 - k]                     # the rows in z_0 .. z_k only
        lows, highs = [], []
        for c, e in sys_k:
            known = e - sum(_nz(c[j]) * z[j] for j in range(k))
            if c[k] > 1e-12:
                highs.append(known / _nz(c[k]))
            elif c[k] < -1e-12:
                lows.append(known / _nz(c[k]))
        lo_k = ch.let(f"zl{k}", sp.Max(*lows, evaluate=False))
        hi_k = ch.let(f"zh{k}", sp.Min(*highs, evaluate=False))
        z.append(ch.let(f"z{k}", (lo_k + hi_k) / 2))
    return [fp[i] + sum(_nz(Z[i, k]) * z[k] for k in range(m)) for i in range(n)]


def _allocate_redundant(q: QuadrotorParams, w: sp.Matrix) -> SymbolicFunction:
    """``fh_quad_allocate`` for five or six rotors (see ``quad_allocate``): the same priority on the wrench
    set's half-spaces (``wrench_set``) instead of the four rotors' limits, then the thrusts by ``_preimage``."""
    z = wrench_set(q)
    geo = rotor_geometry(q)
    n = len(q.rotors)
    Nrm, sup, wc = z["normal"], z["support"], z["centre_w"]
    lo, hi, lw, hw = _limit_symbols(geo)
    ch = Chain("al_")
    T_lo, T_hi = thrust_range(q)
    T = ch.let("T", sp.Min(sp.Max(w[0], num(T_lo)), num(T_hi)))
    # half-space k: nu . (T e1 + a (0, M_x, M_y, 0) + t e4 - w_c) <= support: a line in (a, t)
    room = [num(float(sup[k] + Nrm[k] @ wc)) for k in range(len(sup))]
    t_full = w[3]
    lower, upper, alone = [(sp.Min(t_full, 0), 0)], [(sp.Max(t_full, 0), 0)], []
    for k, nu in enumerate(Nrm):
        rest = ch.let(f"q{k}", room[k] - _nz(nu[0]) * T)          # nu . (...) <= room - nu_0 T
        d = ch.let(f"d{k}", _nz(nu[1]) * w[1] + _nz(nu[2]) * w[2])
        if abs(nu[3]) <= 1e-12:
            alone.append((-rest, d))
        elif nu[3] > 0:
            upper.append((rest / _nz(nu[3]), -d / _nz(nu[3])))
        else:
            lower.append((rest / _nz(nu[3]), -d / _nz(nu[3])))
    g0 = [ch.let(f"g{j}_{k}", sp.Min(lb[0] - ub[0], 0)) for j, lb in enumerate(lower) for k, ub in enumerate(upper)]
    dg = [ch.let(f"h{j}_{k}", lb[1] - ub[1]) for j, lb in enumerate(lower) for k, ub in enumerate(upper)]
    g0 += [ch.let(f"ga{j}", sp.Min(c[0], 0)) for j, c in enumerate(alone)]
    dg += [c[1] for c in alone]
    a_rp = ch.let("arp", _feasible_fraction(g0, dg, flat=True))
    t_lo = ch.let("tlo", sp.Max(*[a + b * a_rp for a, b in lower], evaluate=False))
    t_hi = ch.let("thi", sp.Min(*[a + b * a_rp for a, b in upper], evaluate=False))
    t = ch.let("t", sp.Min(sp.Max(t_full, t_lo), t_hi))
    # a wrench the rotors give is taken as it is (its thrust may lie beyond the torque-free range)
    worst = sp.Max(*[sum(_nz(nu[j]) * w[j] for j in range(4)) - room[k] for k, nu in enumerate(Nrm)],
                   evaluate=False)
    inside = ch.let("inside", sp.Piecewise((1, worst <= num(1e-9)), (0, True)))
    target = sp.Matrix([ch.let(f"w{j}", sp.Piecewise((w[j], inside > 0.5), (v, True)))
                        for j, v in enumerate((T, a_rp * w[1], a_rp * w[2], t))])
    f = sp.Matrix([sp.Min(sp.Max(e, lo[i]), hi[i]) for i, e in enumerate(_preimage(ch, target, q, lw, hw))])
    eps = num(1e-9)
    sat = sp.Piecewise((0, inside > 0.5), (
        sp.Piecewise((1, sp.Abs(t - t_full) > eps * (1 + sp.Abs(t_full))), (0, True))
        + sp.Piecewise((2, a_rp < 1 - eps), (0, True))
        + sp.Piecewise((4, sp.Abs(T - w[0]) > eps), (0, True)), True))
    return SymbolicFunction(
        name="fh_quad_allocate",
        inputs=(Port("wrench", w, "desired f_p (N), M_x, M_y, M_z (N*m)"),),
        outputs=(Port("f", f, "rotor thrusts within [min_rotor_thrust, max_rotor_thrust] (N)"),
                 Port("saturation", sp.Matrix([sat]),
                      "bit 1: yaw torque reduced, 2: roll/pitch reduced, 4: thrust clipped")),
        doc=f"Control allocation with rotor limits for {n} rotors: exact for every wrench the rotors can give "
            f"(the {len(sup)} half-spaces of the wrench set); otherwise the thrust kept (clipped to what the rotors "
            "give with no torque), then the largest fraction of the roll/pitch torques for which some yaw torque "
            "fits, then the largest fraction of the yaw torque; the thrusts the middle of the free ones that "
            "make that wrench within the limits.",
        paper_ref="paper Sec. II-C (mixer inverse), generalised", intermediates=ch.as_tuple())


def _allocate_full(q: QuadrotorParams) -> SymbolicFunction:
    """``fh_quad_allocate`` of a fully actuated vehicle (six rotors, rank E = 6): the whole wrench
    [F (N, F_b); M (N*m)] -> f = E^-1 w when that is within the limits (every wrench the rotors give,
    exactly); otherwise the thrust -F_z clipped to what the rotors give with no other force or torque, then
    the largest fraction c of the rest of the force (F_x, F_y) and then the largest fraction a of the torque
    that keep every rotor within its limits (c sized with no torque, a with what c leaves)."""
    E = np.array(effectiveness_matrix(q), float)
    Ei = np.linalg.inv(E)
    geo = rotor_geometry(q)
    n = len(q.rotors)
    w = vec("wrench", 6)
    lo, hi, lw, hw = _limit_symbols(geo)
    ch = Chain("al_")
    # the pure thrust T (0, 0, -1, 0, 0, 0): its rotor shares and range within the limits
    share = -Ei[:, 2]
    T_lo, T_hi = _share_range(share, geo)
    T = ch.let("T", sp.Min(sp.Max(-w[2], num(T_lo)), num(T_hi)))
    base = [ch.let(f"b{i}", _nz(share[i]) * T) for i in range(n)]
    lat = [ch.let(f"r{i}", _nz(Ei[i, 0]) * w[0] + _nz(Ei[i, 1]) * w[1]) for i in range(n)]
    tq = [ch.let(f"m{i}", sum(_nz(Ei[i, 3 + j]) * w[3 + j] for j in range(3))) for i in range(n)]
    g0 = [ch.let(f"g{i}", sp.Min(base[i] - hw[i], 0)) for i in range(n)] + \
         [ch.let(f"gl{i}", sp.Min(lw[i] - base[i], 0)) for i in range(n)]
    c = ch.let("c", _feasible_fraction(g0, lat + [-x for x in lat], flat=True))
    mid = [ch.let(f"k{i}", base[i] + c * lat[i]) for i in range(n)]
    g1 = [ch.let(f"e{i}", sp.Min(mid[i] - hw[i], 0)) for i in range(n)] + \
         [ch.let(f"el{i}", sp.Min(lw[i] - mid[i], 0)) for i in range(n)]
    a = ch.let("a", _feasible_fraction(g1, tq + [-x for x in tq], flat=True))
    exact = [ch.let(f"x{i}", sum(_nz(Ei[i, j]) * w[j] for j in range(6))) for i in range(n)]
    inside = ch.let("inside", sp.Piecewise((1, sp.And(*[sp.And(exact[i] >= lw[i], exact[i] <= hw[i])
                                                          for i in range(n)])), (0, True)))
    f = sp.Matrix([sp.Min(sp.Max(sp.Piecewise((exact[i], inside > 0.5), (mid[i] + a * tq[i], True)), lo[i]), hi[i])
                   for i in range(n)])
    eps = num(1e-9)
    sat = sp.Piecewise((0, inside > 0.5), (
        sp.Piecewise((1, a < 1 - eps), (0, True)) + sp.Piecewise((2, c < 1 - eps), (0, True))
        + sp.Piecewise((4, sp.Abs(T + w[2]) > eps), (0, True)), True))
    return SymbolicFunction(
        name="fh_quad_allocate",
        inputs=(Port("wrench", w, "desired force F_x, F_y, F_z in F_b (N) and torques M_x, M_y, M_z (N*m)"),),
        outputs=(Port("f", f, "rotor thrusts within [min_rotor_thrust, max_rotor_thrust] (N)"),
                 Port("saturation", sp.Matrix([sat]),
                      "bit 1: torque reduced, 2: sideways force reduced, 4: thrust clipped")),
        doc=f"Control allocation of the whole wrench for {n} rotors (fully actuated, E invertible): E^-1 w, exact "
            "for every wrench the rotors can give; otherwise the thrust kept (clipped to what the rotors give "
            "alone), then the largest fraction of the sideways force, then the largest fraction of the torque.",
        paper_ref="paper Sec. II-C (mixer inverse), generalised to a fully actuated vehicle",
        intermediates=ch.as_tuple())


def hover_thrusts(params: Params, stack_kg: float, p_stack_b) -> np.ndarray:
    """Rotor thrusts (N) that hold the UAV level at rest with a point mass ``stack_kg`` (kg) at
    ``p_stack_b`` (m, F_b): the inverse mixer of [f_p, M_x, M_y, M_z] = [(m_uav + m_s) g, -(p x m_s g e_z), 0]
    (paper (1) at rest, level: the rotors carry the weight and cancel the stack's moment about the c.g.).
    No limits are applied: compare the result with the rotor limits to see whether the trim exists. With
    more than four rotors the trim is not unique: the one farthest inside the limits (a linear program,
    SciPy's HiGHS) is returned, which is beyond them only when no trim is within them.

    Parameters
    ----------
    params : Params
        The parameter set (``quadrotor``, ``environment.gravity``).
    stack_kg : float
        The stack's mass (kg).
    p_stack_b : 3-vector
        Its position in F_b (m).

    Returns
    -------
    numpy.ndarray
        f_1..f_N (N).

    References
    ----------
    Paper (1) at rest, Sec. II-C.
    """
    q, g = params.quadrotor, params.environment.gravity
    weight = stack_kg * g * np.array([0.0, 0.0, 1.0])
    moment = -np.cross(np.asarray(p_stack_b, float), weight)
    w = np.array([(q.mass + stack_kg) * g, moment[0], moment[1], 0.0])
    if fully_actuated(q):                              # level with no sideways force either
        E = np.array(effectiveness_matrix(q), float)
        return np.linalg.solve(E, np.r_[0.0, 0.0, -w[0], w[1:]])
    B = _mixer_values(q)
    if B.shape[1] == 4:
        return np.linalg.solve(B, w)
    return _widest_preimage(q, w)


def _widest_preimage(q: QuadrotorParams, w) -> np.ndarray:
    """The thrusts f with B f = w farthest inside the limits: max s subject to f_min + s <= f <= f_max - s
    (HiGHS); s < 0 when w is beyond what the rotors give."""
    from scipy.optimize import linprog

    B = _mixer_values(q)
    g = rotor_geometry(q)
    n = B.shape[1]
    # variables (f, s): maximise s; f - f_max + s <= 0 and f_min - f + s <= 0
    A = np.block([[np.eye(n), np.ones((n, 1))], [-np.eye(n), np.ones((n, 1))]])
    res = linprog(np.r_[np.zeros(n), -1.0], A_ub=A, b_ub=np.r_[g["max"], -g["min"]],
                  A_eq=np.c_[B, np.zeros(4)], b_eq=w, bounds=[(None, None)] * (n + 1), method="highs")
    if res.status != 0:
        return np.linalg.pinv(B) @ w
    return res.x[:n]


def hover_margin(params: Params, stack_kg: float, p_stack_b) -> tuple:
    """How far the hover trim (``hover_thrusts``) is inside the rotor limits: the least of f_i - f_min,i and
    f_max,i - f_i, and the rotor where it is least.

    Parameters
    ----------
    params : Params
        The parameter set.
    stack_kg : float
        The stack's mass (kg).
    p_stack_b : 3-vector
        Its position in F_b (m).

    Returns
    -------
    (float, int, numpy.ndarray)
        The margin (N; negative: the trim is beyond a limit by that much), the rotor, the trim f (N).
    """
    geo = rotor_geometry(params.quadrotor)
    f = hover_thrusts(params, stack_kg, p_stack_b)
    room = np.minimum(f - geo["min"], geo["max"] - f)
    i = int(np.argmin(room))
    return float(room[i]), i, f


@cache
def _mixer_values(q: QuadrotorParams) -> np.ndarray:
    """``mixer_matrix(q)`` as floats (read only: every trim of a campaign's runs asks it)."""
    B = np.array(mixer_matrix(q).evalf(), dtype=float)
    B.setflags(write=False)
    return B


def mount(params: Params):
    """The manipulator's mount on the UAV as SymPy numbers.

    Parameters
    ----------
    params : Params
        The parameter set (``mount.rpy_m_b`` in rad, ``mount.p_m_b`` in m).

    Returns
    -------
    (sympy.Matrix, sympy.Matrix)
        R_m_b (3 x 3, entries below 1e-15 exact zeros) and p_m_b (m).
    """
    R = sp.Matrix(rpy_matrix(params.mount.rpy_m_b))
    R = R.applyfunc(lambda x: 0 if abs(float(x)) < 1e-15 else num(float(x)))
    return R, sp.Matrix([num(x) for x in params.mount.p_m_b])


@cache
def quad_dynamics(params: Params) -> SymbolicFunction:
    """State derivative of the full model (1): x = [p_b_i, v_b_i, q_b_i (w,x,y,z), omega_b].

    Parameters
    ----------
    params : Params
        The parameter set (``quadrotor`` mass in kg and inertia in kg*m^2, ``mount``, gravity in m/s^2).

    Returns
    -------
    SymbolicFunction
        ``fh_quad_dynamics``: state, rotor thrusts f (N), the manipulator's base force f_man_m (N) and
        moment M_man_m (N*m) in F_m -> x' (the quaternion's rate normalising).

    References
    ----------
    Paper (1), with its moment term corrected (``derived_moment_term``).
    """
    qp = params.quadrotor
    m, g = num(qp.mass), num(params.environment.gravity)
    J = sp.diag(*[num(x) for x in qp.inertia])
    p, v, q, w = vec("p_b_i"), vec("v_b_i"), vec("q_b_i", 4), vec("omega_b")
    check_vehicle(qp)
    n = len(qp.rotors)
    f, f_man, M_man = vec("f", n), vec("f_man_m"), vec("M_man_m")
    R_m_b, p_m_b = mount(params)
    ch = Chain("qd_")
    # the rotation of q / |q| from s = 2 / |q|^2: no square root, one division
    s2 = ch.let("s2", 2 / (q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2))
    R = ch.let_matrix("R", quat_to_rot(list(q), s2))
    E = effectiveness_matrix(qp)
    geo = rotor_geometry(qp)
    vertical = all(E[0, i] == 0 and E[1, i] == 0 and E[2, i] == -1 for i in range(n))
    Mp = E[3:, :] * f
    f_b = ch.let_matrix("fb", R_m_b * f_man)                      # manipulator force in F_b
    e_z = sp.Matrix([0, 0, 1])
    if vertical:                                                  # every rotor along -z_b: one sum
        fp = ch.let("fp", sum(f[i] for i in range(n)))
        vdot = g * e_z + R * ch.let_matrix("fm", (f_b - fp * e_z) / m)
    else:
        vdot = g * e_z + R * ch.let_matrix("fm", (f_b + E[:3, :] * f) / m)
    kf = [num(float(x)) for x in geo["k_f"]]
    if all(x == geo["k_f"][0] for x in geo["k_f"]):
        kf = [kf[0]] * n
    Jr = num(qp.rotor_inertia)
    # rotor i turns about its axis a_i with the angular velocity spin_i Omega_i a_i, opposite to its reaction
    # torque on the body: its angular momentum is h_i = spin_i J_r Omega_i a_i, and the rotors' gyroscopic
    # moment on the body is -w x sum_i h_i (for rotors along -z_b: h_r = -J_r sum_i spin_i Omega_i z_b)
    omega = [sp.sqrt(sp.Max(f[i], 0) / kf[i]) for i in range(n)]
    spin = [int(x) for x in geo["spin"]]
    if vertical:
        h_r = -Jr * sum(spin[i] * omega[i] for i in range(n)) * e_z
    else:
        h_r = Jr * sum((spin[i] * omega[i] * E[:3, i] for i in range(n)), sp.zeros(3, 1))
    M_gy = -cross(w, h_r)
    M = -cross(w, J * w) + M_gy + Mp + R_m_b * M_man + cross(p_m_b, f_b)
    wdot = J.inv() * M
    qdot = quat_rate(q, w)
    xdot = sp.Matrix.vstack(v, vdot, qdot, wdot)
    return SymbolicFunction(
        name="fh_quad_dynamics",
        inputs=(Port("p_b_i", p, "UAV c.g. position in F_i (m)"), Port("v_b_i", v, "velocity in F_i (m/s)"),
                Port("q_b_i", q, "attitude quaternion (w, x, y, z) of F_b in F_i (normalised inside)"),
                Port("omega_b", w, "body rate of F_b w.r.t. F_i, in F_b (rad/s)"),
                Port("f", f, "rotor thrusts (N)"),
                Port("f_man_m", f_man, "force of the manipulator on the UAV at the F_m origin, in F_m (N)"),
                Port("M_man_m", M_man, "moment of the manipulator on the UAV, in F_m (N*m)")),
        outputs=(Port("xdot", xdot, "[p', v', q', omega'] (m/s, m/s^2, 1/s, rad/s^2)"),),
        doc="Quadrotor Newton-Euler dynamics with the manipulator's base wrench (paper (1), derived; the paper's "
            "moment term R_b^i (R_m^b f x p_m^b) is corrected to p_m^b x R_m^b f, in F_b).",
        paper_ref="paper (1)", intermediates=ch.as_tuple())


def paper_moment_term(R_b_i, R_m_b, f_man, p_m_b):
    """The paper's printed moment of f_man in (1): R_b^i (R_m^b f_man x p_m^b) (NumPy, for the record).

    Parameters
    ----------
    R_b_i, R_m_b : (3, 3) array_like
        The UAV's attitude and the mount's rotation (-).
    f_man : 3-vector
        The manipulator's force on the UAV in F_m (N).
    p_m_b : 3-vector
        The mount's position in F_b (m).

    Returns
    -------
    numpy.ndarray
        The printed term (N*m), of the opposite sign to the moment.

    References
    ----------
    Paper (1).
    """
    return R_b_i @ np.cross(R_m_b @ f_man, p_m_b)


def derived_moment_term(R_m_b, f_man, p_m_b):
    """The derived moment of f_man about the c.g., in F_b: p_m^b x (R_m^b f_man).

    Parameters
    ----------
    R_m_b : (3, 3) array_like
        The mount's rotation (-).
    f_man : 3-vector
        The manipulator's force on the UAV in F_m (N).
    p_m_b : 3-vector
        The mount's position in F_b (m).

    Returns
    -------
    numpy.ndarray
        The moment (N*m) in F_b.

    References
    ----------
    Paper (1), corrected.
    """
    return np.cross(p_m_b, R_m_b @ f_man)
