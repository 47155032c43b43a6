"""The 3-DoF delta parallel manipulator: kinematics, Jacobian, lumped-mass dynamics (paper (2), (7)).

All parameters are in SI units and come from :class:`flyinghand_sym.params.DeltaParams`.

Geometry (DESIGN.md)::

          z_m (working side, towards the wall)
           ^        p_e_m + r u_k  (wrist k on the effector)
           |       /
           |      / L_f  (forearm, a parallelogram: the effector stays parallel to the base)
           |     /
           |   elbow_k = (R + L_u cos th_k) u_k + L_u sin th_k e_z
           |  / L_u
     ------+-R--o-----------> u_k = (cos phi_k, sin phi_k, 0),  phi_k = 2 pi (k-1)/3
          base plane z_m = 0

Loop closure of arm k: |p_e_m + r u_k - elbow_k|^2 = L_f^2. With the sphere centre
c_k = elbow_k - r u_k this reads |p_e_m - c_k| = L_f: forward kinematics intersects three spheres,
inverse kinematics solves A_k cos th + B sin th = C_k per arm (one sqrt and one atan2 per arm).
Differentiating the closure gives A p' = diag(beta) th' with rows a_k = (p - c_k)^T and
beta_k = a_k . d elbow_k / d th_k, so J = A^-1 diag(beta) (p' = J th'), and by virtual work the motor
torques that hold an effector force f are tau = J^T f.

Lumped-mass dynamics: the manipulator mass m sits at the effector (as in the paper). In F_m, with the
base moving with the UAV (origin acceleration a_m, angular velocity w, angular acceleration w'), the
effector's absolute acceleration is p'' + a_base, a_base = a_m + w' x p + w x (w x p) + 2 w x p', and
  m (p'' + a_base) = f_act + m g_m + d,
f_act the force the arms apply, g_m gravity in F_m, d the external force on the effector. Hence the
paper's eta_man = m (g_m - a_base) (gravity, Coriolis, centrifugal and base-motion terms) and, the arms
being massless, the wrench on the UAV at the base is f_man_m = -f_act, M_man_m = p x f_man_m + M_ext.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import sympy as sp

from ..frames import E_Z, cross, vec
from ..params import DeltaParams, Params
from ..status import IkStatus, KinStatus
from ..symbolic import Chain, Port, SymbolicFunction

PAPER_DELTA = "paper (2), (7)"
STOP_TOL = sp.Float("1e-6")  # rad
ANGLE_MARGIN = 0.1  # rad: the embedded build's joint-angle domain is the stops widened by this


def angle_domain(d: DeltaParams) -> tuple:
    """The joint angles a valid call may carry: the stops widened by ANGLE_MARGIN.

    Parameters
    ----------
    d : DeltaParams
        The delta (``theta_min``, ``theta_max``, rad).

    Returns
    -------
    tuple
        ("theta", lo, hi) (rad): the input's name and its interval, the embedded build's sin/cos domain.
    """
    return ("theta", d.theta_min - ANGLE_MARGIN, d.theta_max + ANGLE_MARGIN)


def num(x: float) -> sp.Float:
    """A float as a SymPy Float of 17 significant digits (exactly the double it came from); a SymPy
    expression (a parameter taken at run time, ``models.contact.runtime_contact``) as it is.

    Parameters
    ----------
    x : float or sympy.Expr
        A parameter value (its unit).

    Returns
    -------
    sympy.Float or sympy.Expr
        The same number in SymPy.
    """
    if isinstance(x, sp.Basic):
        return x
    return sp.Float(repr(float(x)), 17)


def arm_directions() -> list[sp.Matrix]:
    """The directions u_k = (cos phi_k, sin phi_k, 0), phi_k = 2 pi (k - 1) / 3, of the three arms in F_m.

    Returns
    -------
    list of 3 sympy.Matrix
        Exact 1, 0 and -1/2 entries, sqrt(3)/2 folded to one number (paper (2)).
    """
    h = num(math.sqrt(3.0) / 2.0)
    half = sp.Rational(-1, 2)
    return [sp.Matrix([1, 0, 0]), sp.Matrix([half, h, 0]), sp.Matrix([half, -h, 0])]


def _dot(a, b):
    return (a.T * b)[0, 0]


def _sign_nonneg(x):
    """+1 for x >= 0, -1 otherwise (branch selector, never 0)."""
    return sp.Piecewise((1, x >= 0), (-1, True))


class Geometry:
    """Geometry constants of the delta: numbers folded from params, or symbols (for derivations)."""

    def __init__(self, d: DeltaParams | None):
        if d is None:
            self.R, self.r, self.Lu, self.Lf = sp.symbols("R r L_u L_f", positive=True)
            self.u = [sp.Matrix([1, 0, 0]), sp.Matrix([-sp.Rational(1, 2), sp.sqrt(3) / 2, 0]),
                      sp.Matrix([-sp.Rational(1, 2), -sp.sqrt(3) / 2, 0])]
            self.tmin, self.tmax = sp.symbols("theta_min theta_max", real=True)
            self.tol = sp.Symbol("epsilon_sing", positive=True)
            self.det_floor = self.tol * self.Lf ** 3
            return
        self.R, self.r = num(d.base_radius), num(d.effector_radius)
        self.Lu, self.Lf = num(d.upper_arm), num(d.forearm)
        self.u = arm_directions()
        self.tmin, self.tmax = num(d.theta_min), num(d.theta_max)
        self.tol = num(d.singularity_tolerance)
        self.det_floor = num(d.singularity_tolerance * d.forearm ** 3)

    @classmethod
    def symbolic(cls) -> Geometry:
        return cls(None)


@dataclass
class Kinematics:
    """Shared kinematic quantities of one configuration (symbols of a Chain)."""

    rho: list  # R - r + L_u cos theta_k: radial distance of sphere centre k
    z: list  # L_u sin theta_k: height of sphere centre k
    lc: list  # L_u cos theta_k
    centres: list  # c_k = elbow_k - r u_k (3-vectors)
    tangents: list  # d elbow_k / d theta_k (3-vectors)
    p: sp.Matrix  # effector position (working side)
    no_assembly: sp.Basic  # condition
    M: tuple  # (m11, m12, m21, m22): rows (c_k - c_1)_xy, k = 2, 3
    ez: tuple  # (z_1 - z_2, z_1 - z_3)
    idet2: sp.Symbol  # 1 / det M (guarded)
    ell: tuple  # (a_x, a_y): the FK line p(z) = (a_x z + b_x, a_y z + b_y, z) has direction (a_x, a_y, 1)
    det2: sp.Symbol


def fk_chain(g: Geometry, ch: Chain, theta: sp.Matrix) -> Kinematics:
    """Forward kinematics by elimination, as chain intermediates.

    The differences of the three sphere equations are linear in (x, y) for a given z, which leaves one
    quadratic in z; its larger root is the working side.

    Parameters
    ----------
    g : Geometry
        The delta's geometry (numbers or symbols).
    ch : Chain
        The chain the intermediates go into.
    theta : sympy.Matrix
        Joint angles (rad), 3 x 1.

    Returns
    -------
    Kinematics
        The effector position p_e_m (m), the elbow centres, the arms' terms and the no-assembly condition.

    References
    ----------
    Paper (2).
    """
    # L_u cos th_k and L_u sin th_k as single terms, so the embedded build folds L_u into its polynomials
    lc = [ch.let(f"lc{k}", g.Lu * sp.cos(theta[k])) for k in range(3)]
    zc = [ch.let(f"zc{k}", g.Lu * sp.sin(theta[k])) for k in range(3)]
    rho = [ch.let(f"rho{k}", (g.R - g.r) + lc[k]) for k in range(3)]
    cxy = [(rho[0], sp.Integer(0))]
    for k in (1, 2):
        cxy.append((ch.let(f"cx{k}", rho[k] * g.u[k][0]), ch.let(f"cy{k}", rho[k] * g.u[k][1])))
    centres = [sp.Matrix([cxy[k][0], cxy[k][1], zc[k]]) for k in range(3)]
    tangents = [-zc[k] * g.u[k] + lc[k] * E_Z for k in range(3)]
    # |p - c_k|^2 = L_f^2 minus the same for arm 1, with |c_k|^2 = (R - r)^2 + L_u^2 + 2 (R - r) L_u cos th_k:
    # (c_k - c_1)_xy . (x, y) = (R - r)(lc_k - lc_1) - (z_k - z_1) z,   k = 2, 3
    m11, m12 = ch.let("m11", cxy[1][0] - rho[0]), cxy[1][1]
    m21, m22 = ch.let("m21", cxy[2][0] - rho[0]), cxy[2][1]
    e2, e3 = ch.let("ez2", zc[0] - zc[1]), ch.let("ez3", zc[0] - zc[2])
    f2 = ch.let("ew2", (g.R - g.r) * ch.let("dl2", lc[1] - lc[0]))
    f3 = ch.let("ew3", (g.R - g.r) * ch.let("dl3", lc[2] - lc[0]))
    det2 = ch.let("d2", m11 * m22 - m12 * m21)
    # det2 = sqrt(3)/2 (rho1 rho2 + rho1 rho3 + rho2 rho3): 0 only when the centres' projections are collinear
    floor2 = num(1e-9) * g.Lf ** 2
    idet2 = ch.let("id2", 1 / sp.Piecewise((det2, sp.Abs(det2) >= floor2), (floor2, True)))
    ax = ch.let("ax", (m22 * e2 - m12 * e3) * idet2)
    bx = ch.let("bx", (m22 * f2 - m12 * f3) * idet2)
    ay = ch.let("ay", (m11 * e3 - m21 * e2) * idet2)
    by = ch.let("by", (m11 * f3 - m21 * f2) * idet2)
    gx = ch.let("gx", bx - rho[0])
    # (ax z + gx)^2 + (ay z + by)^2 + (z - z_1)^2 = L_f^2
    qa = ch.let("qa", ax ** 2 + ay ** 2 + 1)
    qb = ch.let("qb", ax * gx + ay * by - zc[0])
    qc = ch.let("qc", gx ** 2 + by ** 2 + zc[0] ** 2 - g.Lf ** 2)
    disc = ch.let("disc", qb ** 2 - qa * qc)
    z = ch.let("pz", (sp.sqrt(sp.Max(disc, 0)) - qb) / qa)
    p = sp.Matrix([ch.let("px", ax * z + bx), ch.let("py", ay * z + by), z])
    no_assembly = sp.Or(disc < 0, sp.Abs(det2) < floor2)
    return Kinematics(rho, zc, lc, centres, tangents, p, no_assembly, (m11, m12, m21, m22), (e2, e3),
                      idet2, (ax, ay), det2)


@dataclass
class Jacobian:
    """A p' = diag(beta) theta' with rows a_k = (p - c_k)^T, solved through the FK's elimination.

    Rows 2 and 3 of A differ from row 1 by d_k = c_k - c_1 = (M_k, -(z_1 - z_k)), whose null direction
    is the FK line's direction l = (a_x, a_y, 1). So A x = v reduces to the FK's 2x2 M and one scalar
    delta = a_1 . l, and det A = det M * delta: no 3x3 inverse is ever formed.
    """

    kin: Kinematics
    a1: sp.Matrix  # a_1 = p - c_1
    beta: list  # beta_k = a_k . d elbow_k / d theta_k
    delta: sp.Symbol  # a_1 . l
    idelta: sp.Symbol  # 1 / delta (guarded)
    det: sp.Expr  # det A = det M * delta
    singular: sp.Basic  # condition |det A| < tol L_f^3

    def solve(self, ch: Chain, name: str, v) -> sp.Matrix:
        """x = A^-1 v: M (x1, x2) = (v1 - v_k)_k + e x3, then a_1 . x = v1."""
        m11, m12, m21, m22 = self.kin.M
        ax, ay = self.kin.ell
        r2, r3 = ch.let(f"{name}r2", v[0] - v[1]), ch.let(f"{name}r3", v[0] - v[2])
        q1 = ch.let(f"{name}q1", (m22 * r2 - m12 * r3) * self.kin.idet2)
        q2 = ch.let(f"{name}q2", (m11 * r3 - m21 * r2) * self.kin.idet2)
        x3 = ch.let(f"{name}2", (v[0] - self.a1[0] * q1 - self.a1[1] * q2) * self.idelta)
        return sp.Matrix([ch.let(f"{name}0", q1 + ax * x3), ch.let(f"{name}1", q2 + ay * x3), x3])

    def solve_transpose(self, ch: Chain, name: str, f) -> list:
        """y = A^-T f: with s = y1 + y2 + y3, s a_1 - y2 d_2 - y3 d_3 = f."""
        m11, m12, m21, m22 = self.kin.M
        ax, ay = self.kin.ell
        s = ch.let(f"{name}s", (f[2] + ax * f[0] + ay * f[1]) * self.idelta)
        w1, w2 = ch.let(f"{name}w1", s * self.a1[0] - f[0]), ch.let(f"{name}w2", s * self.a1[1] - f[1])
        y2 = ch.let(f"{name}2", (m22 * w1 - m21 * w2) * self.kin.idet2)
        y3 = ch.let(f"{name}3", (m11 * w2 - m12 * w1) * self.kin.idet2)
        return [ch.let(f"{name}1", s - y2 - y3), y2, y3]

    def times(self, ch: Chain, name: str, v) -> sp.Matrix:
        """J v = A^-1 (beta o v)."""
        bv = [ch.let(f"{name}b{k}", self.beta[k] * v[k]) for k in range(3)]
        return self.solve(ch, name, bv)

    def transpose_times(self, ch: Chain, name: str, f) -> list:
        """J^T f = beta o (A^-T f)."""
        y = self.solve_transpose(ch, name + "y", f)
        return [ch.let(f"{name}{k}", self.beta[k] * y[k]) for k in range(3)]

    def matrix(self, ch: Chain) -> sp.Matrix:
        """J = A^-1 diag(beta), column by column."""
        cols = [self.solve(ch, f"J{j}", [self.beta[j] if i == j else 0 for i in range(3)]) for j in range(3)]
        return sp.Matrix.hstack(*cols)

    def rows(self) -> list:
        """a_k = p - c_k as column vectors (for the dynamics)."""
        return [self.kin.p - self.kin.centres[k] for k in range(3)]


def jacobian_chain(g: Geometry, ch: Chain, kin: Kinematics) -> Jacobian:
    """The velocity Jacobian of the delta from its constraints, as chain intermediates.

    beta_k = a_k . d elbow_k / d theta_k = -z_k (a_k . u_k) + L_u cos theta_k a_kz, A = [a_1 a_2 a_3]^T, and
    J = A^-1 diag(beta) with the scalar determinant of A.

    Parameters
    ----------
    g : Geometry
        The delta's geometry.
    ch : Chain
        The chain the intermediates go into.
    kin : Kinematics
        The forward kinematics (``fk_chain``) at the same angles.

    Returns
    -------
    Jacobian
        beta (m^2), det A (m^3), the singular condition and the matrix J (m/rad) on demand.

    References
    ----------
    Paper (7).
    """
    p = kin.p
    a1 = ch.let_matrix("a1", p - kin.centres[0])
    beta = [ch.let("beta0", -kin.z[0] * a1[0] + kin.lc[0] * a1[2])]
    # p . u_k for k = 2, 3 share -x/2 and (sqrt(3)/2) y
    hx, hy = ch.let("hx", p[0] * g.u[1][0]), ch.let("hy", p[1] * g.u[1][1])
    pu = {1: hx + hy, 2: hx - hy}
    for k in (1, 2):
        # a_k . u_k = p . u_k - rho_k  (c_k . u_k = rho_k)
        au = ch.let(f"au{k}", pu[k] - kin.rho[k])
        beta.append(ch.let(f"beta{k}", -kin.z[k] * au + kin.lc[k] * ch.let(f"az{k}", p[2] - kin.z[k])))
    ax, ay = kin.ell
    delta = ch.let("delta", a1[0] * ax + a1[1] * ay + a1[2])
    det = ch.let("det", kin.det2 * delta)
    singular = sp.Abs(det) < g.det_floor
    idelta = ch.let("idelta", 1 / sp.Piecewise((delta, sp.Abs(det) >= g.det_floor), (1, True)))
    return Jacobian(kin, a1, beta, delta, idelta, det, singular)


def ik_chain(g: Geometry, ch: Chain, p: sp.Matrix):
    """Inverse kinematics per arm, as chain intermediates.

    Per arm A_k cos theta + B sin theta = C_k; its discriminant S2_k and the elbow-out root.

    Parameters
    ----------
    g : Geometry
        The delta's geometry.
    ch : Chain
        The chain the intermediates go into.
    p : sympy.Matrix
        Effector position p_e_m (m), 3 x 1.

    Returns
    -------
    (list of 3 sympy.Expr, sympy.Expr)
        The joint angles (rad) and the status (``IkStatus``: out of reach, beyond a stop).

    References
    ----------
    Paper (2).
    """
    theta, s2 = [], []
    for k in range(3):
        A = ch.let(f"A{k}", _dot(p, g.u[k]) + g.r - g.R)
        B = p[2]
        # |c_k|^2 = A_k^2 + |p|^2 - (p . u_k)^2 with c_k = p + (r - R) u_k
        cc = A ** 2 + _dot(p, p) - _dot(p, g.u[k]) ** 2
        C = ch.let(f"C{k}", (cc + g.Lu ** 2 - g.Lf ** 2) / (2 * g.Lu))
        S2 = ch.let(f"S2{k}", A ** 2 + B ** 2 - C ** 2)
        S = ch.let(f"S{k}", sp.sqrt(sp.Max(S2, 0)))
        sg = _sign_nonneg(B)
        # elbow-out branch: the root with the larger cos(theta)
        theta.append(ch.let(f"th{k}", sp.atan2(B * C - sg * A * S, A * C + sg * B * S)))
        s2.append(S2)
    # stops checked with a 1e-6 rad allowance (float round-off of a point exactly at a stop)
    status = sp.Piecewise((IkStatus.UNREACHABLE.value, sp.Min(*s2) < 0),
                          (IkStatus.BEYOND_STOP.value, sp.Min(*theta) < g.tmin - STOP_TOL),
                          (IkStatus.BEYOND_STOP.value, sp.Max(*theta) > g.tmax + STOP_TOL), (IkStatus.OK.value, True))
    return theta, status


@cache
def delta_ik(d: DeltaParams) -> SymbolicFunction:
    """The delta's inverse kinematics as a generated function, ``fh_delta_ik``.

    Parameters
    ----------
    d : DeltaParams
        The delta's geometry (m) and joint stops (rad).

    Returns
    -------
    SymbolicFunction
        p_e_m (m) -> theta (rad), status (``IkStatus``).

    References
    ----------
    Paper (2).
    """
    g = Geometry(d)
    p = vec("p_e_m")
    ch = Chain("ik_")
    theta, status = ik_chain(g, ch, p)
    return SymbolicFunction(
        name="fh_delta_ik",
        inputs=(Port("p_e_m", p, "end-effector position p_e_m in F_m (m)"),),
        outputs=(Port("theta", sp.Matrix(theta), "joint angles theta_1..3, elbow-out branch (rad)"),
                 Port("status", sp.Matrix([status]), "0 ok; 1 out of reach; 2 beyond a joint stop")),
        doc="Inverse kinematics of the delta: joint angles (rad) that place the effector at p_e_m (m) in F_m, "
            "elbow-out branch, closed form (one sqrt and one atan2 per arm).",
        paper_ref=PAPER_DELTA, intermediates=ch.as_tuple(),
        status_doc="1: unreachable (an arm cannot reach); 2: the solution lies beyond theta_min/theta_max")


@cache
def delta_fk(d: DeltaParams) -> SymbolicFunction:
    """The delta's forward kinematics as a generated function, ``fh_delta_fk``.

    Parameters
    ----------
    d : DeltaParams
        The delta's geometry (m).

    Returns
    -------
    SymbolicFunction
        theta (rad) -> p_e_m (m), status (``KinStatus``: no assembly).

    References
    ----------
    Paper (2).
    """
    g = Geometry(d)
    theta = vec("theta")
    ch = Chain("fk_")
    kin = fk_chain(g, ch, theta)
    p, no_assembly = kin.p, kin.no_assembly
    status = sp.Piecewise((KinStatus.NO_ASSEMBLY.value, no_assembly), (KinStatus.OK.value, True))
    return SymbolicFunction(
        name="fh_delta_fk",
        inputs=(Port("theta", theta, "joint angles (rad)"),),
        outputs=(Port("p_e_m", p, "end-effector position in F_m, working-side branch (m)"),
                 Port("status", sp.Matrix([status]), "0 ok; 1 no assembly")),
        doc="Forward kinematics of the delta: intersection of the three forearm spheres, the solution further "
            "on the working side (+z_m).",
        paper_ref=PAPER_DELTA, intermediates=ch.as_tuple(), angle_domain=angle_domain(d),
        status_doc="1: the forearms cannot close (no assembly)")


@cache
def delta_jacobian(d: DeltaParams) -> SymbolicFunction:
    """The delta's velocity Jacobian as a generated function, ``fh_delta_jacobian``.

    Parameters
    ----------
    d : DeltaParams
        The delta's geometry (m) and ``singularity_tolerance`` (-).

    Returns
    -------
    SymbolicFunction
        theta (rad) -> J (m/rad, p' = J theta', column-major), status (``KinStatus``: no assembly, singular).

    References
    ----------
    Paper (7).
    """
    g = Geometry(d)
    theta = vec("theta")
    ch = Chain("jc_")
    kin = fk_chain(g, ch, theta)
    jac = jacobian_chain(g, ch, kin)
    J = jac.matrix(ch)
    status = sp.Piecewise((KinStatus.NO_ASSEMBLY.value, kin.no_assembly), (KinStatus.SINGULAR.value, jac.singular),
                          (KinStatus.OK.value, True))
    return SymbolicFunction(
        name="fh_delta_jacobian",
        inputs=(Port("theta", theta, "joint angles (rad)"),),
        outputs=(Port("J", J, "Jacobian p_e_m' = J theta' (m/rad), 3x3 column-major"),
                 Port("status", sp.Matrix([status]), "0 ok; 1 no assembly; 2 parallel singularity")),
        doc="Delta Jacobian from the loop-closure constraints: J = A^-1 diag(beta).",
        paper_ref=PAPER_DELTA, intermediates=ch.as_tuple(), angle_domain=angle_domain(d),
        status_doc="1: no assembly; 2: |det A|/L_f^3 below manipulator.singularity_tolerance")


@cache
def delta_singularity(d: DeltaParams) -> SymbolicFunction:
    """The delta's singularity measures as a generated function, ``fh_delta_singularity``.

    det A / L_f^3 (parallel, type II) and prod beta_k / (L_u L_f)^3 (serial, type I), with the FK status.

    Parameters
    ----------
    d : DeltaParams
        The delta's geometry (m).

    Returns
    -------
    SymbolicFunction
        theta (rad) -> parallel (-), serial (-), status (``KinStatus``).

    References
    ----------
    Paper (7).
    """
    g = Geometry(d)
    theta = vec("theta")
    ch = Chain("sg_")
    kin = fk_chain(g, ch, theta)
    jac = jacobian_chain(g, ch, kin)
    det, beta, fk_status = jac.det, jac.beta, kin.no_assembly
    return SymbolicFunction(
        name="fh_delta_singularity",
        inputs=(Port("theta", theta, "joint angles (rad)"),),
        outputs=(Port("parallel", sp.Matrix([det / g.Lf ** 3]), "det A / L_f^3 (-), 0 at a parallel singularity"),
                 Port("serial", sp.Matrix([beta[0] * beta[1] * beta[2] / (g.Lu * g.Lf) ** 3]),
                      "prod beta_k / (L_u L_f)^3 (-), 0 at a serial singularity"),
                 Port("status", sp.Matrix([sp.Piecewise((KinStatus.NO_ASSEMBLY.value, fk_status),
                                                        (KinStatus.OK.value, True))]),
                      "0 ok; 1 no assembly")),
        doc="Singularity measures of the delta: normalised determinants of the two constraint matrices.",
        paper_ref=PAPER_DELTA, intermediates=ch.as_tuple())


def base_motion_ports():
    """The inputs describing the moving base (the UAV), all in F_m.

    Returns
    -------
    tuple of 4 Port
        g_m (m/s^2), a_m (m/s^2), omega_m (rad/s), domega_m (rad/s^2).
    """
    return (Port("g_m", vec("g_m"), "gravity acceleration in F_m, R_i_m [0,0,g] (m/s^2)"),
            Port("a_m", vec("a_m"), "acceleration of the F_m origin in F_m (m/s^2)"),
            Port("omega_m", vec("omega_m"), "angular velocity of F_m w.r.t. F_i, in F_m (rad/s)"),
            Port("domega_m", vec("domega_m"), "angular acceleration of F_m, in F_m (rad/s^2)"))


def base_acceleration(p, dp, a_m, w, dw, ch: Chain | None = None, cross=cross):
    """The acceleration of the base frame at the effector, a_base = a_m + w' x p + w x (w x p + 2 p').

    Parameters
    ----------
    p, dp : 3-vectors
        Effector position (m) and velocity (m/s) in F_m.
    a_m : 3-vector
        Acceleration of the F_m origin, in F_m (m/s^2).
    w, dw : 3-vectors
        Angular velocity (rad/s) and acceleration (rad/s^2) of F_m, in F_m.
    ch : Chain, optional
        With a chain (SymPy only) the pieces become shared intermediates.
    cross : callable, default frames.cross
        The cross product of the arithmetic in use (CasADi's for the compiled plant).

    Returns
    -------
    3-vector
        a_base (m/s^2) in F_m; the effector's absolute acceleration is p'' + a_base (paper's eta_man).
    """
    if ch is None:
        return a_m + cross(dw, p) + cross(w, cross(w, p) + 2 * dp)
    q = ch.let_matrix("wp", cross(w, p))
    r = ch.let_matrix("wr", q + dp + dp)
    return ch.let_matrix("ab", a_m + cross(dw, p) + cross(w, r))


def eta_man(mass, p, dp, g_m, a_m, w, dw):
    """The paper's eta_man for the lumped mass: m (g_m - a_base), gravity with the Coriolis, centrifugal and
    base-motion terms.

    Parameters
    ----------
    mass : scalar
        The lumped effector mass (kg).
    p, dp : 3-vectors
        Effector position (m) and velocity (m/s) in F_m.
    g_m : 3-vector
        Gravity in F_m (m/s^2).
    a_m : 3-vector
        Acceleration of the F_m origin, in F_m (m/s^2).
    w, dw : 3-vectors
        Angular velocity (rad/s) and acceleration (rad/s^2) of F_m.

    Returns
    -------
    3-vector
        eta_man (N) in F_m.

    References
    ----------
    Paper (7), (8).
    """
    return mass * (g_m - base_acceleration(p, dp, a_m, w, dw))


@cache
def delta_base_wrench(params: Params) -> SymbolicFunction:
    """The reaction wrench the manipulator exerts on the UAV at its base, in F_m, ``fh_delta_base_wrench``.

    Parameters
    ----------
    params : Params
        The parameter set (``manipulator.mass``, kg).

    Returns
    -------
    SymbolicFunction
        Effector motion, base motion and the external wrench -> f_man_m (N), M_man_m (N*m).

    References
    ----------
    Paper (2), (7).
    """
    m = num(params.manipulator.mass)
    p, dp, ddp = vec("p_e_m"), vec("dp_e_m"), vec("ddp_e_m")
    bm = base_motion_ports()
    g_m, a_m, w, dw = (x.value for x in bm)
    f_ext, M_ext = vec("f_ext"), vec("M_ext")
    f_man = m * g_m + f_ext - m * (ddp + base_acceleration(p, dp, a_m, w, dw))
    M_man = cross(p, f_man) + M_ext
    return SymbolicFunction(
        name="fh_delta_base_wrench",
        inputs=(Port("p_e_m", p, "effector position in F_m (m)"), Port("dp_e_m", dp, "effector velocity (m/s)"),
                Port("ddp_e_m", ddp, "effector acceleration relative to F_m (m/s^2)")) + bm +
               (Port("f_ext", f_ext, "external force on the effector, in F_m (N)"),
                Port("M_ext", M_ext, "external moment on the effector, in F_m (N*m)")),
        outputs=(Port("f_man_m", f_man, "force the manipulator exerts on the UAV at the base, in F_m (N)"),
                 Port("M_man_m", M_man, "moment about the F_m origin on the UAV, in F_m (N*m)")),
        doc="Reaction wrench of the lumped-mass delta on its base: f_man_m = m g_m + f_ext - m (p'' + a_base), "
            "M_man_m = p_e_m x f_man_m + M_ext.",
        paper_ref="paper (2), (7)")


@cache
def delta_forward_dynamics(params: Params) -> SymbolicFunction:
    """theta'' of the lumped-mass delta (its mass plus the carried payload) under motor torques and base
    motion, ``fh_delta_forward_dynamics``.

    Parameters
    ----------
    params : Params
        The parameter set (``manipulator``: geometry in m, mass in kg).

    Returns
    -------
    SymbolicFunction
        theta (rad), theta' (rad/s), tau (N*m), base motion, m_payload (kg), f_ext (N) -> theta'' (rad/s^2),
        p_e_m (m), its rate (m/s), the arms' force f_act (N), status (``KinStatus``).

    References
    ----------
    Paper (7).
    """
    d = params.manipulator
    g = Geometry(d)
    theta, dtheta, tau = vec("theta"), vec("dtheta"), vec("tau")
    bm = base_motion_ports()
    g_m, a_m, w, dw = (x.value for x in bm)
    m_pl, f_ext = sp.Symbol("m_payload", real=True), vec("f_ext")
    ch = Chain("fd_")
    kin = fk_chain(g, ch, theta)
    jac = jacobian_chain(g, ch, kin)
    p, beta, tangents = kin.p, jac.beta, kin.tangents
    A = sp.Matrix.hstack(*jac.rows()).T
    # p' = J theta';  f_act = J^-T tau = A^T (tau / beta)
    dp = jac.times(ch, "dp", dtheta)
    beta_safe = [ch.let(f"bs{k}", sp.Piecewise((beta[k], sp.Abs(beta[k]) >= num(1e-9)), (num(1e-9), True)))
                 for k in range(3)]
    f_act = ch.let_matrix("fa", A.T * sp.Matrix([tau[k] / beta_safe[k] for k in range(3)]))
    mt = num(d.mass) + m_pl
    ddp = ch.let_matrix("ddp", (f_act + f_ext) / mt + g_m - base_acceleration(p, dp, a_m, w, dw))
    ddtheta = []
    for k in range(3):
        ck_dot = tangents[k] * dtheta[k]
        da = dp - ck_dot
        d2E = g.Lu * (-sp.cos(theta[k]) * g.u[k] - sp.sin(theta[k]) * E_Z)
        dbeta = _dot(da, tangents[k]) + _dot(A[k, :].T, d2E) * dtheta[k]
        ddtheta.append((_dot(da, dp) + _dot(A[k, :].T, ddp) - dbeta * dtheta[k]) / beta_safe[k])
    status = sp.Piecewise((KinStatus.NO_ASSEMBLY.value, kin.no_assembly), (KinStatus.SINGULAR.value, jac.singular),
                          (KinStatus.OK.value, True))
    return SymbolicFunction(
        name="fh_delta_forward_dynamics",
        inputs=(Port("theta", theta, "joint angles (rad)"), Port("dtheta", dtheta, "joint rates (rad/s)"),
                Port("tau", tau, "motor torques (N*m)")) + bm +
               (Port("m_payload", sp.Matrix([m_pl]), "payload mass carried at the effector (kg)"),
                Port("f_ext", f_ext, "external force on the effector in F_m (N)")),
        outputs=(Port("ddtheta", sp.Matrix(ddtheta), "joint accelerations (rad/s^2)"),
                 Port("p_e_m", p, "effector position (m)"), Port("dp_e_m", dp, "effector velocity (m/s)"),
                 Port("f_act", f_act, "force the arms apply to the effector, J^-T tau, in F_m (N); the base "
                      "feels -f_act at the effector point"),
                 Port("status", sp.Matrix([status]), "0 ok; 1 no assembly; 2 parallel singularity")),
        doc="Forward dynamics of the lumped-mass delta on a moving base: "
            "(m + m_payload)(p'' + a_base) = J^-T tau + (m + m_payload) g_m + f_ext, mapped to theta'' through "
            "the differentiated loop closure.",
        paper_ref="paper (7)", intermediates=ch.as_tuple())
