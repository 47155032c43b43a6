"""Contacts between the phalanges/palm and the object: Hunt-Crossley normal force, regularised Coulomb
friction, and the grasp matrix G of the paper's dock state (4).

Contact frame of contact i: [t1_i, t2_i, n_i] with n_i the inward normal of the object surface at the
contact (pointing into the object). f_ci = (f_t1, f_t2, f_n) is the force the hand applies to the object
there, f_n >= 0 (a contact pushes, it never pulls). Then the wrench on the object about the F_o origin is

    w = sum_i [R_i f_ci ; p_i x R_i f_ci] = G f_c,   G = [G_1 .. G_7], G_i = [R_i ; [p_i]x R_i]   (6 x 21)

and the paper's w_obj, the wrench the object exerts on the hand, is -G f_c.

Normal force (Hunt and Crossley 1975): f_n = k d^n (1 + lambda d') for penetration d > 0 (rate d' > 0
approaching), clipped at 0: the contact releases instead of pulling when it separates fast. Friction on
the object: f_t = mu f_n v_t / sqrt(|v_t|^2 + v_eps^2), v_t the finger's sliding velocity over the
surface: |f_t| < mu f_n always, -> mu f_n when sliding (>> v_eps).

For an impact of a mass m at speed v_in on this law the outgoing speed v_out solves (from integrating
m d'' = -k d^n (1 + lambda d') over the phase plane)
    -lambda v_out - ln(1 - lambda v_out) = lambda v_in - ln(1 + lambda v_in),
independent of m, k and n: the coefficient of restitution the model predicts for that speed.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import sympy as sp
from scipy.optimize import brentq

from ..frames import cross, skew, vec
from ..params import ContactParams
from ..status import GraspStatus
from ..symbolic import Chain, Port, SymbolicFunction
from .delta import num

N_CONTACTS = 7  # six phalanges (three fingers x proximal, distal) and the palm


def _exponent(n: float):
    """Half-integer exponents exact (so d^1.5 becomes d sqrt(d), no pow), others as floats."""
    return sp.Rational(round(2 * n), 2) if abs(2 * n - round(2 * n)) < 1e-12 else num(n)


def normal_force_law(k, n, lam, d, dd):
    """The Hunt-Crossley normal force max(k max(d, 0)^n (1 + lambda d'), 0) with the given coefficients.

    Parameters
    ----------
    k : SymPy scalar
        Stiffness (N/m^n).
    n : SymPy scalar
        Exponent (-).
    lam : SymPy scalar
        Damping lambda (s/m).
    d, dd : SymPy scalars
        Penetration d (m), > 0 in contact, and its rate d' (m/s), > 0 approaching.

    Returns
    -------
    sympy.Expr
        f_n (N), never negative: the contact pushes, it never pulls.

    References
    ----------
    Paper Sec. II-F (Hunt and Crossley 1975).
    """
    return sp.Max(k * sp.Max(d, 0) ** n * (1 + lam * dd), 0)


def normal_force_expr(c: ContactParams, d, dd):
    """``normal_force_law`` with the coefficients of ``c`` (half-integer exponents exact).

    Parameters
    ----------
    c : ContactParams
        Stiffness (N/m^n), exponent (-) and damping (s/m) of the contact.
    d, dd : SymPy scalars
        Penetration (m) and its rate (m/s).

    Returns
    -------
    sympy.Expr
        f_n (N).
    """
    return normal_force_law(num(c.stiffness), _exponent(c.exponent), num(c.damping), d, dd)


@cache
def contact_force(c: ContactParams) -> SymbolicFunction:
    """One Hunt-Crossley contact with regularised Coulomb friction as a generated function, ``fh_contact_force``.

    Parameters
    ----------
    c : ContactParams
        Stiffness (N/m^n), exponent, damping (s/m), friction (-) and slip velocity (m/s).

    Returns
    -------
    SymbolicFunction
        penetration (m), its rate (m/s), v_t (m/s) -> f_c (N) in (t1, t2, n).

    References
    ----------
    Paper (4), Sec. II-F.
    """
    d, dd = sp.symbols("penetration penetration_rate", real=True)
    v_t = vec("v_t", 2)
    ch = Chain("cf_")
    fn = ch.let("fn", normal_force_expr(c, d, dd))
    scale = ch.let("sc", num(c.friction) * fn / sp.sqrt(v_t[0] ** 2 + v_t[1] ** 2 + num(c.slip_velocity) ** 2))
    f = sp.Matrix([scale * v_t[0], scale * v_t[1], fn])
    return SymbolicFunction(
        name="fh_contact_force",
        inputs=(Port("penetration", sp.Matrix([d]), "penetration d of the phalanx into the object (m), <= 0: apart"),
                Port("penetration_rate", sp.Matrix([dd]), "d' (m/s), > 0 approaching"),
                Port("v_t", v_t, "sliding velocity of the phalanx over the surface, in (t1, t2) (m/s)")),
        outputs=(Port("f_c", f, "force of the hand on the object in the contact frame (t1, t2, n) (N)"),),
        doc="One contact: Hunt-Crossley normal force k d^n (1 + lambda d') (never pulling) and regularised "
            "Coulomb friction mu f_n v_t / sqrt(|v_t|^2 + v_eps^2).",
        paper_ref="paper (4), Sec. II-F (Hunt-Crossley contacts)", intermediates=ch.as_tuple())


def tangent_basis(n):
    """(t1, t2) orthonormal to the unit normal n: t1 from e_x x n, or e_y x n when n is near e_x.

    Parameters
    ----------
    n : 3-vector
        A unit normal (SymPy).

    Returns
    -------
    (sympy.Matrix, sympy.Expr)
        t1 before its normalisation, and the condition |n_x| > 0.9 that chose e_y.
    """
    ex, ey = sp.Matrix([1, 0, 0]), sp.Matrix([0, 1, 0])
    near_x = sp.Abs(n[0]) > num(0.9)
    a = cross(ex, n)
    b = cross(ey, n)
    raw = sp.Matrix([sp.Piecewise((b[i], near_x), (a[i], True)) for i in range(3)])
    return raw, near_x


@cache
def grasp_matrix(n_contacts: int = N_CONTACTS) -> SymbolicFunction:
    """The grasp matrix of the dock state as a generated function, ``fh_grasp_matrix``.

    Parameters
    ----------
    n_contacts : int, default 7
        The number of contacts (six phalanges and the palm).

    Returns
    -------
    SymbolicFunction
        p_c (m), n_c -> G (6 x 3 n_contacts: object wrench in N, N*m of the contact forces in N), status
        (``GraspStatus``).

    References
    ----------
    Paper (4).
    """
    p, nrm = vec("p_c", 3 * n_contacts), vec("n_c", 3 * n_contacts)
    ch = Chain("gm_")
    blocks, bad = [], []
    for i in range(n_contacts):
        pi = sp.Matrix(p[3 * i:3 * i + 3])
        # the normal scaled by its largest entry before its length is formed: no overflow of the squares
        # for any finite normal (1e300 included), no underflow for the smallest that count
        raw = sp.Matrix(nrm[3 * i:3 * i + 3])
        big = ch.let(f"nm{i}", sp.Max(sp.Abs(raw[0]), sp.Abs(raw[1]), sp.Abs(raw[2])))
        ni_raw = ch.let_matrix(f"ns{i}_", raw / sp.Piecewise((big, big >= num(1e-9)), (1, True)))
        ln = ch.let(f"ln{i}", sp.sqrt(ni_raw[0] ** 2 + ni_raw[1] ** 2 + ni_raw[2] ** 2))
        bad.append(big * ln < num(1e-9))
        ni = ch.let_matrix(f"n{i}_", ni_raw / sp.Piecewise((ln, big >= num(1e-9)), (1, True)))
        t_raw, _ = tangent_basis(ni)
        t_raw = ch.let_matrix(f"tr{i}_", t_raw)
        lt = ch.let(f"lt{i}", sp.sqrt(t_raw[0] ** 2 + t_raw[1] ** 2 + t_raw[2] ** 2))
        t1 = ch.let_matrix(f"t1{i}_", t_raw / sp.Piecewise((lt, lt >= num(1e-9)), (1, True)))
        t2 = ch.let_matrix(f"t2{i}_", cross(ni, t1))
        R = sp.Matrix.hstack(t1, t2, ni)
        blocks.append(sp.Matrix.vstack(R, skew(pi) * R))
    G = sp.Matrix.hstack(*blocks)
    status = sp.Piecewise((GraspStatus.ZERO_NORMAL.value, sp.Or(*bad)), (GraspStatus.OK.value, True))
    return SymbolicFunction(
        name="fh_grasp_matrix",
        inputs=(Port("p_c", p, f"positions of the {n_contacts} contacts in F_o (m), 3 per contact"),
                Port("n_c", nrm, "inward surface normals at the contacts in F_o (normalised inside), 3 per contact")),
        outputs=(Port("G", G, f"grasp matrix 6 x {3 * n_contacts}, column-major: object wrench = G f_c"),
                 Port("status", sp.Matrix([status]), "0 ok; 1 a normal of zero length")),
        doc="Grasp matrix of the dock state (paper (4)): the object wrench (force N, moment N*m about the F_o "
            "origin, in F_o) of contact forces given in their contact frames (t1, t2, inward normal).",
        paper_ref="paper (4)", intermediates=ch.as_tuple())


def restitution(damping: float, v_in: float) -> float:
    """Coefficient of restitution v_out / v_in of the Hunt-Crossley law for impact speed v_in (m/s).

    Parameters
    ----------
    damping : float
        lambda (s/m).
    v_in : float
        Impact speed (m/s), > 0.

    Returns
    -------
    float
        v_out / v_in (-): 1 without damping.

    References
    ----------
    Hunt and Crossley (1975); paper Sec. II-F.
    """
    a = damping
    if a == 0:
        return 1.0
    rhs = a * v_in - np.log1p(a * v_in)
    top = (1 - 1e-15) / a

    def h(v_out):
        return -a * v_out - np.log1p(-a * v_out) - rhs

    return brentq(h, 1e-300, min(top, v_in)) / v_in
