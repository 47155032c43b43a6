"""Contacts between the phalanges/palm and the object: Hunt-Crossley normal force, elastoplastic friction
with stiction, and the grasp matrix G of the paper's dock state (4).

Contact frame of contact i: [t1_i, t2_i, n_i] with n_i the inward normal of the object surface at the
contact (pointing into the object). f_ci = (f_t1, f_t2, f_n) is the force the hand applies to the object
there, f_n >= 0 (a contact pushes, it never pulls). Then the wrench on the object about the F_o origin is

    w = sum_i [R_i f_ci ; p_i x R_i f_ci] = G f_c,   G = [G_1 .. G_n], G_i = [R_i ; [p_i]x R_i]   (6 x 3n)

and the paper's w_obj, the wrench the object exerts on the hand, is -G f_c (n = 7 on the paper's hand: six phalanges and
the palm).

Normal force (Hunt and Crossley 1975): f_n = k d^n (1 + lambda d') for penetration d > 0 (rate d' > 0
approaching), clipped at 0: the contact releases instead of pulling when it separates fast. Friction on
the object: the elastoplastic model of Dupont et al. (2002) with a bristle deflection z per contact
(``bristle_friction``): below breakaway the contact is a spring sigma_0 z and holds exactly, without
drift under a constant or vibrating load; sliding, its force is Coulomb's mu f_n. The paper's friction
cone |f_t| <= mu f_n (Sec. II-F) is the law's sliding limit. The paper gives no friction law; a
regularised Coulomb law (no state) lets every loaded contact creep, so that a held object slides out of
the hand within tens of seconds.

For an impact of a mass m at speed v_in on this law the outgoing speed v_out solves (from integrating
m d'' = -k d^n (1 + lambda d') over the phase plane)
    -lambda v_out - ln(1 - lambda v_out) = lambda v_in - ln(1 + lambda v_in),
independent of m, k and n: the coefficient of restitution the model predicts for that speed.
"""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
import sympy as sp
from scipy.optimize import brentq

from ..frames import cross, skew, vec
from ..params import ContactParams
from ..status import GraspStatus
from ..symbolic import Chain, Port, SymbolicFunction
from .delta import num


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


BRISTLE_TINY = 1e-12  # m: the deflection scale below which a bristle counts as undeflected
# m: guards only the division by the breakaway-to-sliding band's width (1 - beta) z_ss where it vanishes, an
# unloaded contact (f_n = 0: z_ss = 0, where alpha is 1 whatever the band); at every load above some 1e-25 N the
# band is the law's own, so alpha is continuous in z at every normal force (a floor of 1 um once widened the band
# below about 28 mN of load, and alpha jumped to 1 at z_ss there)
BRISTLE_BAND_GUARD = 1e-30


def _dot(a, b):
    return sum(a[i] * b[i] for i in range(len(a)))


def bristle_friction(ch: Chain, name: str, c: ContactParams, fn, v_t, z, n=None):
    """Elastoplastic friction with stiction (Dupont, Hayward, Armstrong and Altpeter 2002), isotropic in
    the contact's tangent plane, with a bristle deflection z per contact.

    With z_t the tangential part of z, |z| = sqrt(|z_t|^2 + eps^2), z_ss = mu f_n / sigma_0 (the sliding
    deflection) and z_ba = beta z_ss (breakaway)::

        alpha = 0 for |z| <= z_ba, 1 for |z| >= z_ss, 1/2 + 1/2 sin(pi ((|z| - z_ba) / (z_ss - z_ba) - 1/2))
        z'_el = v_t - alpha max(z_t . v_t, 0) / (|z| max(z_ss, |z|)) z_t
        z'    = z'_el - r max(|z| - z_ss, 0) / |z| z_t - r (z . n) n
        F     = sigma_0 min(1, z_ss / |z|) z_t + c_1 f_n z'_el

    (the band's width (1 - beta) z_ss exactly, at every load: only its vanishing at no load is guarded,
    BRISTLE_BAND_GUARD, where alpha is 1 before the band is read; so alpha, z' and F are continuous in z at
    every normal force). An open contact (f_n = 0) has no friction force and
    z' = -r z. Below breakaway the contact is elastic (F = sigma_0 z_t + c_1 f_n v_t: it holds exactly and does not
    drift under vibration); sliding, z_t settles at z_ss along v_t and |F| = mu f_n (Coulomb). The
    bristle's damping sigma_1 = c_1 f_n scales with the normal force (as Hunt-Crossley's does), so the
    whole force vanishes continuously as the contact unloads. A
    deflection beyond z_ss (the normal force fell, the contact opened: z_ss = 0) pushes with at most
    mu f_n and relaxes at the rate r, and so does a part of z along the normal. The dissipation
    D = F . v_t - d/dt(sigma_0 |z|^2 / 2) is never negative: below z_ss it is sigma_0 alpha
    max(z_t . v_t, 0) |z_t|^2 / |z|^2 + c_1 f_n z'_el . v_t + sigma_0 r (z . n)^2, with
    z'_el . v_t >= |v_t|^2 - (z_t . v_t)^2 / |z|^2 >= 0; beyond it the capped force and the relaxation
    only add to it. A frictionless contact (mu = 0) has no force and its z relaxes.

    Parameters
    ----------
    ch : Chain
        The chain the intermediates go into.
    name : str
        The contact's prefix in the chain.
    c : ContactParams
        mu (-), sigma_0 (N/m), c_1 (s/m), beta (-), r (1/s).
    fn : sympy.Expr
        The contact's normal force (N).
    v_t : sympy.Matrix
        The sliding velocity of the body that carries the bristle over the other (m/s), tangential.
    z : sympy.Matrix
        The bristle deflection (m), in the same coordinates as v_t.
    n : sympy.Matrix, optional
        The contact normal in those coordinates (3-D); without it z and v_t are 2-D in the tangent plane.

    Returns
    -------
    (sympy.Matrix, sympy.Matrix)
        F, the friction force on the other body (N), and z' (m/s).

    References
    ----------
    Dupont, Hayward, Armstrong, Altpeter, "Single state elastoplastic friction models", IEEE TAC 47(5),
    2002; the paper's Sec. II-F (contacts).
    """
    z, v_t = sp.Matrix(z), sp.Matrix(v_t)
    r = num(c.bristle_relaxation)
    zn = ch.let(f"{name}zn", _dot(z, n)) if n is not None else 0
    zt = ch.let_matrix(f"{name}zt", z - zn * n) if n is not None else z
    normal = r * zn * n if n is not None else sp.zeros(len(z), 1)
    if c.friction == 0:
        return sp.zeros(len(z), 1), -r * z
    s0, s1, beta = num(c.bristle_stiffness), num(c.bristle_damping), num(c.breakaway)
    tiny, guard = num(BRISTLE_TINY), num(BRISTLE_BAND_GUARD)
    zz = ch.let(f"{name}zz", sp.sqrt(_dot(zt, zt) + tiny ** 2))
    zss = ch.let(f"{name}zss", num(c.friction) * fn / s0)
    zba = beta * zss
    phase = (zz - zba) / sp.Max((1 - beta) * zss, guard) - sp.Rational(1, 2)
    alpha = ch.let(f"{name}al", sp.Piecewise((0, zz <= zba), (1, zz >= zss),
                                             (sp.Rational(1, 2) + sp.sin(sp.pi * phase) / 2, True)))
    flow = ch.let(f"{name}fl", alpha * sp.Max(_dot(zt, v_t), 0) / (zz * sp.Max(zss, zz)))
    dz_el = ch.let_matrix(f"{name}de", v_t - flow * zt)
    relax = ch.let(f"{name}rx", r * sp.Max(zz - zss, 0) / zz)
    cap = ch.let(f"{name}cp", sp.Min(1, zss / zz))
    closed = fn > 0
    force = (s0 * cap * zt + s1 * fn * dz_el).applyfunc(lambda e: sp.Piecewise((e, closed), (0, True)))
    rate = (dz_el - relax * zt - normal).applyfunc(lambda e: e)
    rate = sp.Matrix([sp.Piecewise((rate[i], closed), (-r * z[i], True)) for i in range(len(z))])
    return force, rate


def bristle_energy(c: ContactParams, z_squared):
    """The energy the bristles store, sigma_0 |z|^2 / 2 (J), in any arithmetic (0 without friction: the
    deflection of a frictionless contact only relaxes).

    Parameters
    ----------
    c : ContactParams
        sigma_0 (N/m) and mu.
    z_squared : expression
        The summed squares of the deflections (m^2).

    Returns
    -------
    expression
        J.
    """
    return 0.5 * c.bristle_stiffness * z_squared if c.friction > 0 else 0.0 * z_squared


# the contact law's coefficients a compiled simulation takes at run time (``runtime_contact``): a campaign
# over them builds its plant once
RUNTIME_COEFFICIENTS = ("stiffness", "damping", "friction")
RUNTIME_UNITS = ("N/m^n", "s/m", "-")  # theirs, in that order


def runtime_contact(c: ContactParams) -> tuple[ContactParams, Port]:
    """``c`` with the coefficients of ``RUNTIME_COEFFICIENTS`` (k in N/m^n, lambda in s/m, mu) as SymPy
    symbols, and the input port that carries them. The friction's structure stays ``c``'s: a frictionless
    contact (mu = 0: no bristle force, its deflection only relaxes) is another law, not mu = 0 in this one.

    Parameters
    ----------
    c : ContactParams
        The contact's parameters (the exponent and the bristle's stay numbers).

    Returns
    -------
    (ContactParams, Port)
        The symbolic parameters and the port ``coef`` = (k, lambda, mu).
    """
    k, lam, mu = sp.symbols("k_contact lambda_contact mu_contact", real=True)
    port = Port("coef", sp.Matrix([k, lam, mu]),
                "the contact law's stiffness k (N/m^n), damping lambda (s/m) and friction mu (-)")
    return dataclasses.replace(c, stiffness=k, damping=lam, friction=mu if c.friction != 0 else 0.0), port


def contact_structure(c: ContactParams) -> ContactParams:
    """``c`` as a law whose ``RUNTIME_COEFFICIENTS`` come at run time depends on it: those set to 1 (a
    frictionless contact keeps mu = 0: another law). The cache key of the functions built with
    ``runtime=True``.

    Parameters
    ----------
    c : ContactParams
        The contact's parameters.

    Returns
    -------
    ContactParams
        The same with k = lambda = 1 and mu = 1 (or 0).
    """
    return dataclasses.replace(c, stiffness=1.0, damping=1.0, friction=1.0 if c.friction != 0 else 0.0)


def coefficients(c: ContactParams) -> list:
    """The values of the ``coef`` port (``runtime_contact``): k (N/m^n), lambda (s/m), mu (-).

    Parameters
    ----------
    c : ContactParams
        The contact's parameters.

    Returns
    -------
    list of 3 float
        [k, lambda, mu].
    """
    return [float(getattr(c, k)) for k in RUNTIME_COEFFICIENTS]


@cache
def contact_force(c: ContactParams, runtime: bool = False) -> SymbolicFunction:
    """One Hunt-Crossley contact with elastoplastic friction as a generated function, ``fh_contact_force``.

    Parameters
    ----------
    c : ContactParams
        Stiffness (N/m^n), exponent, damping (s/m), friction (-) and the bristle's parameters.
    runtime : bool, default False
        k, lambda and mu an input (``coef``, ``runtime_contact``), not numbers of ``c``.

    Returns
    -------
    SymbolicFunction
        penetration (m), its rate (m/s), v_t (m/s), z (m)[, coef] -> f_c (N) in (t1, t2, n), z' (m/s) and the
        friction's power f_t . v_t (W).

    References
    ----------
    Paper (4), Sec. II-F; Dupont et al. (2002).
    """
    d, dd = sp.symbols("penetration penetration_rate", real=True)
    v_t, z = vec("v_t", 2), vec("z", 2)
    c, extra = runtime_contact(c) if runtime else (c, None)
    ch = Chain("cf_")
    fn = ch.let("fn", normal_force_expr(c, d, dd))
    ft, dz = bristle_friction(ch, "f", c, fn, v_t, z)
    f = sp.Matrix([ft[0], ft[1], fn])
    return SymbolicFunction(
        name="fh_contact_force",
        inputs=(Port("penetration", sp.Matrix([d]), "penetration d of the phalanx into the object (m), <= 0: apart"),
                Port("penetration_rate", sp.Matrix([dd]), "d' (m/s), > 0 approaching"),
                Port("v_t", v_t, "sliding velocity of the phalanx over the surface, in (t1, t2) (m/s)"),
                Port("z", z, "the contact's bristle deflection, in (t1, t2) (m)")) + ((extra,) if extra else ()),
        outputs=(Port("f_c", f, "force of the hand on the object in the contact frame (t1, t2, n) (N)"),
                 Port("dz", dz, "the bristle deflection's rate z' (m/s)"),
                 Port("P_fric", sp.Matrix([_dot(ft, v_t)]),
                      "the friction's power f_t . v_t, taken from the bodies (W)")),
        doc="One contact: Hunt-Crossley normal force k d^n (1 + lambda d') (never pulling) and elastoplastic "
            "friction with stiction (a bristle deflection z: sticks below breakaway, slides at mu f_n).",
        paper_ref="paper (4), Sec. II-F (Hunt-Crossley contacts); Dupont et al. 2002", intermediates=ch.as_tuple())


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
def grasp_matrix(n_contacts: int) -> SymbolicFunction:
    """The grasp matrix of the dock state as a generated function, ``fh_grasp_matrix``.

    Parameters
    ----------
    n_contacts : int
        The number of contacts (``models.gripper.n_contacts``: one per phalanx and the palm; the paper's hand
        has 7).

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
