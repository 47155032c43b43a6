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
from functools import lru_cache

import sympy as sp

from ..frames import E_Z, cross, vec
from ..params import DeltaParams, Params
from ..symbolic import Chain, Port, SymbolicFunction

PAPER_DELTA = "paper (2), (7)"
STOP_TOL = sp.Float("1e-6")  # rad


def num(x: float) -> sp.Float:
    return sp.Float(repr(float(x)), 17)


def arm_directions() -> list[sp.Matrix]:
    """u_k = (cos phi_k, sin phi_k, 0), phi_k = 2 pi (k-1)/3, as floats (folded constants)."""
    out = []
    for k in range(3):
        phi = 2.0 * math.pi * k / 3.0
        c, s = math.cos(phi), math.sin(phi)
        out.append(sp.Matrix([num(0.0 if abs(c) < 1e-15 else c), num(0.0 if abs(s) < 1e-15 else s), 0]))
    return out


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
    def symbolic(cls) -> "Geometry":
        return cls(None)


def fk_chain(g: Geometry, ch: Chain, theta: sp.Matrix):
    """Sphere centres c_k, elbow tangents dE_k, the assembled p (working side) and the FK status."""
    cth = [ch.let(f"c{k}", sp.cos(theta[k])) for k in range(3)]
    sth = [ch.let(f"s{k}", sp.sin(theta[k])) for k in range(3)]
    centres, tangents = [], []
    for k in range(3):
        rho = ch.let(f"rho{k}", g.R - g.r + g.Lu * cth[k])
        centres.append(sp.Matrix([rho * g.u[k][0], rho * g.u[k][1], g.Lu * sth[k]]))
        tangents.append(g.Lu * (-sth[k] * g.u[k] + cth[k] * E_Z))
    a = ch.let_matrix("ea", centres[1] - centres[0])
    b = ch.let_matrix("eb", centres[2] - centres[0])
    n = ch.let_matrix("n", cross(a, b))
    nn = ch.let("nn", _dot(n, n))
    # |n|^2 is (2 x triangle area)^2 of the sphere centres: never 0 for a real delta, guarded anyway.
    nn_floor = num(1e-12) * g.Lf ** 4
    nn_safe = ch.let("nns", sp.Max(nn, nn_floor))
    w = _dot(a, a) * b - _dot(b, b) * a
    q = ch.let_matrix("q", cross(w, n) / (2 * nn_safe))
    h2 = ch.let("h2", g.Lf ** 2 - _dot(q, q))
    t = ch.let("t", _sign_nonneg(n[2]) * sp.sqrt(sp.Max(h2, 0) / nn_safe))
    p = ch.let_matrix("p", centres[0] + q + t * n)
    no_assembly = sp.Or(h2 < 0, nn < nn_floor)
    return centres, tangents, p, no_assembly


def jacobian_chain(g: Geometry, ch: Chain, centres, tangents, p):
    """Constraint rows a_k, beta_k, adjugate of A, det A (guarded), and the parallel-singularity flag."""
    A = ch.let_matrix("A", sp.Matrix.vstack(*[(p - centres[k]).T for k in range(3)]))
    beta = [ch.let(f"beta{k}", _dot(A[k, :].T, tangents[k])) for k in range(3)]
    adj = ch.let_matrix("adj", A.adjugate())
    det = ch.let("det", sum(A[0, j] * adj[j, 0] for j in range(3)))
    det_safe = sp.Piecewise((det, sp.Abs(det) >= g.det_floor), (g.det_floor, True))
    inv_det = ch.let("idet", 1 / det_safe)
    singular = sp.Abs(det) < g.det_floor
    return A, beta, adj, det, inv_det, singular


def ik_chain(g: Geometry, ch: Chain, p: sp.Matrix):
    """Per arm: A_k cos th + B sin th = C_k, its discriminant S2_k and the elbow-out root; status."""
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
    status = sp.Piecewise((1, sp.Min(*s2) < 0), (2, sp.Min(*theta) < g.tmin - STOP_TOL),
                          (2, sp.Max(*theta) > g.tmax + STOP_TOL), (0, True))
    return theta, status


@lru_cache(maxsize=None)
def delta_ik(d: DeltaParams) -> SymbolicFunction:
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


@lru_cache(maxsize=None)
def delta_fk(d: DeltaParams) -> SymbolicFunction:
    g = Geometry(d)
    theta = vec("theta")
    ch = Chain("fk_")
    _, _, p, no_assembly = fk_chain(g, ch, theta)
    status = sp.Piecewise((1, no_assembly), (0, True))
    return SymbolicFunction(
        name="fh_delta_fk",
        inputs=(Port("theta", theta, "joint angles (rad)"),),
        outputs=(Port("p_e_m", p, "end-effector position in F_m, working-side branch (m)"),
                 Port("status", sp.Matrix([status]), "0 ok; 1 no assembly")),
        doc="Forward kinematics of the delta: intersection of the three forearm spheres, the solution further "
            "on the working side (+z_m).",
        paper_ref=PAPER_DELTA, intermediates=ch.as_tuple(),
        status_doc="1: the forearms cannot close (no assembly)")


@lru_cache(maxsize=None)
def delta_jacobian(d: DeltaParams) -> SymbolicFunction:
    g = Geometry(d)
    theta = vec("theta")
    ch = Chain("jc_")
    centres, tangents, p, fk_status = fk_chain(g, ch, theta)
    A, beta, adj, det, inv_det, singular = jacobian_chain(g, ch, centres, tangents, p)
    J = sp.Matrix(3, 3, lambda i, j: adj[i, j] * beta[j] * inv_det)
    status = sp.Piecewise((1, fk_status), (2, singular), (0, True))
    return SymbolicFunction(
        name="fh_delta_jacobian",
        inputs=(Port("theta", theta, "joint angles (rad)"),),
        outputs=(Port("J", J, "Jacobian p_e_m' = J theta' (m/rad), 3x3 column-major"),
                 Port("status", sp.Matrix([status]), "0 ok; 1 no assembly; 2 parallel singularity")),
        doc="Delta Jacobian from the loop-closure constraints: J = A^-1 diag(beta).",
        paper_ref=PAPER_DELTA, intermediates=ch.as_tuple(),
        status_doc="1: no assembly; 2: |det A|/L_f^3 below manipulator.singularity_tolerance")


@lru_cache(maxsize=None)
def delta_singularity(d: DeltaParams) -> SymbolicFunction:
    """det A / L_f^3 (parallel, type II), prod beta_k / (L_u L_f)^3 (serial, type I), and FK status."""
    g = Geometry(d)
    theta = vec("theta")
    ch = Chain("sg_")
    centres, tangents, p, fk_status = fk_chain(g, ch, theta)
    A, beta, adj, det, inv_det, singular = jacobian_chain(g, ch, centres, tangents, p)
    return SymbolicFunction(
        name="fh_delta_singularity",
        inputs=(Port("theta", theta, "joint angles (rad)"),),
        outputs=(Port("parallel", sp.Matrix([det / g.Lf ** 3]), "det A / L_f^3 (-), 0 at a parallel singularity"),
                 Port("serial", sp.Matrix([beta[0] * beta[1] * beta[2] / (g.Lu * g.Lf) ** 3]),
                      "prod beta_k / (L_u L_f)^3 (-), 0 at a serial singularity"),
                 Port("status", sp.Matrix([sp.Piecewise((1, fk_status), (0, True))]), "0 ok; 1 no assembly")),
        doc="Singularity measures of the delta: normalised determinants of the two constraint matrices.",
        paper_ref=PAPER_DELTA, intermediates=ch.as_tuple())


def base_motion_ports():
    """Inputs describing the moving base (the UAV), all in F_m."""
    return (Port("g_m", vec("g_m"), "gravity acceleration in F_m, R_i_m [0,0,g] (m/s^2)"),
            Port("a_m", vec("a_m"), "acceleration of the F_m origin in F_m (m/s^2)"),
            Port("omega_m", vec("omega_m"), "angular velocity of F_m w.r.t. F_i, in F_m (rad/s)"),
            Port("domega_m", vec("domega_m"), "angular acceleration of F_m, in F_m (rad/s^2)"))


def base_acceleration(p, dp, a_m, w, dw):
    """a_base = a_m + w' x p + w x (w x p) + 2 w x p' (all in F_m)."""
    return a_m + cross(dw, p) + cross(w, cross(w, p)) + 2 * cross(w, dp)


def eta_man(mass, p, dp, g_m, a_m, w, dw):
    """Paper's eta_man for the lumped mass: m (g_m - a_base) (gravity, Coriolis, centrifugal, base motion)."""
    return mass * (g_m - base_acceleration(p, dp, a_m, w, dw))


@lru_cache(maxsize=None)
def delta_base_wrench(params: Params) -> SymbolicFunction:
    """Reaction wrench the manipulator exerts on the UAV at its base, in F_m (paper (2), (7))."""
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


@lru_cache(maxsize=None)
def delta_forward_dynamics(params: Params) -> SymbolicFunction:
    """theta'' of the lumped-mass delta (mass m + carried payload) under motor torques and base motion."""
    d = params.manipulator
    g = Geometry(d)
    theta, dtheta, tau = vec("theta"), vec("dtheta"), vec("tau")
    bm = base_motion_ports()
    g_m, a_m, w, dw = (x.value for x in bm)
    m_pl, f_ext = sp.Symbol("m_payload", real=True), vec("f_ext")
    ch = Chain("fd_")
    centres, tangents, p, fk_status = fk_chain(g, ch, theta)
    A, beta, adj, det, inv_det, singular = jacobian_chain(g, ch, centres, tangents, p)
    # p' = A^-1 (beta o theta');  f_act = J^-T tau = A^T (tau / beta)
    bdt = sp.Matrix([beta[k] * dtheta[k] for k in range(3)])
    dp = ch.let_matrix("dp", adj * bdt * inv_det)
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
    status = sp.Piecewise((1, fk_status), (2, singular), (0, True))
    return SymbolicFunction(
        name="fh_delta_forward_dynamics",
        inputs=(Port("theta", theta, "joint angles (rad)"), Port("dtheta", dtheta, "joint rates (rad/s)"),
                Port("tau", tau, "motor torques (N*m)")) + bm +
               (Port("m_payload", sp.Matrix([m_pl]), "payload mass carried at the effector (kg)"),
                Port("f_ext", f_ext, "external force on the effector in F_m (N)")),
        outputs=(Port("ddtheta", sp.Matrix(ddtheta), "joint accelerations (rad/s^2)"),
                 Port("p_e_m", p, "effector position (m)"), Port("dp_e_m", dp, "effector velocity (m/s)"),
                 Port("status", sp.Matrix([status]), "0 ok; 1 no assembly; 2 parallel singularity")),
        doc="Forward dynamics of the lumped-mass delta on a moving base: "
            "(m + m_payload)(p'' + a_base) = J^-T tau + (m + m_payload) g_m + f_ext, mapped to theta'' through "
            "the differentiated loop closure.",
        paper_ref="paper (7)", intermediates=ch.as_tuple())
