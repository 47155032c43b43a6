"""``flyinghand derive``: Markdown + LaTeX records of every derived equation, checked in under derivations/.

The equations are rendered from the same model code that the generator uses, called with symbolic
geometry (R, r, L_u, L_f) instead of the folded numbers, so the record cannot drift from the code.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..control.impedance import impedance_law
from ..control.manipulator import multirate_at_sample, symbolic_closed_loop
from ..frames import vec
from ..models import delta as dm
from ..params import Params, load_params
from ..symbolic import Chain
from ..templating import renderer

_GREEK = {"rho": r"\rho", "beta": r"\beta", "th": r"\theta", "eta": r"\eta"}
_NAMES = {"c": r"\cos\theta", "s": r"\sin\theta", "ea": "a", "eb": "b", "ez": r"\Delta z", "ew": r"\Delta w",
          "lc": r"L_u\cos\theta", "zc": "z", "cx": "c_x", "cy": "c_y", "au": "(a u)", "d2": r"\det M",
          "id2": r"\det M^{-1}", "disc": r"\Delta", "idet": r"\det{}^{-1}", "det": r"\det A", "S2": "S^2",
          "tr": r"\tau^{raw}", "dp": r"\dot p", "fa": "f_{act}", "ddp": r"\ddot p", "bs": r"\beta^{safe}", "x": "x",
          "f": "f_{act}"}


def _vec3(x) -> str:
    return "(" + ", ".join(f"{y:.4g}" for y in x) + ")"


render = renderer("derive", {"vec3": _vec3})
"""``render(name, context)``: a template under ``derive/templates/`` rendered from its typed context."""


@dataclass(frozen=True)
class DeltaDerivationContext:
    """What ``templates/delta.md.j2`` reads: LaTeX of the delta's chains and laws, and the typo's numbers."""

    constraint_tex: str  # one arm's closure constraint
    ik_block: str  # the IK chain, (2)
    fk_block: str  # the FK chain, (2)
    jacobian_block: str  # the Jacobian's chain, (7)
    eta: str  # the internal dynamics eta
    law: str  # the impedance law (10)
    storage: str  # the storage function V of (13)
    storage_rate: str  # its rate along the loop
    proof_holds: str  # "true" when dV/dt = -p'^T D p' + p'^T d holds
    closed_loop_zero: bool  # the closed loop's residual against (13) is zero
    multirate_zero: bool  # the multi-rate law equals the single-rate one at its sample
    ours: tuple  # N*m, the moment of the example force about the mount, as derived
    paper: tuple  # N*m, as the paper's (2) writes it


@dataclass(frozen=True)
class QuadrotorDerivationContext:
    """What ``templates/quadrotor.md.j2`` reads."""

    mixer: str  # LaTeX of the mixer B
    mixer_inverse: str  # of its inverse
    rotor_columns: str  # the rotors' columns, a Markdown list
    rotation: str  # the quaternion's rotation matrix
    quaternion_rate: str  # the quaternion's rate
    p_m_b: tuple  # m, the example's mount offset
    f_man: tuple  # N, the example's force
    ours: tuple  # N*m, the moment term as derived
    paper: tuple  # N*m, as the paper's (1) writes it
    effectiveness_column: str  # LaTeX of one rotor's column of E, symbolic
    rotor_table: str  # the parameter set's rotors, Markdown table rows
    effectiveness: str  # LaTeX of the parameter set's E
    rank: int  # its rank
    n_rotors: int  # its rotors
    params_source: str  # where the parameters came from


@dataclass(frozen=True)
class GripperDerivationContext:
    """What ``templates/gripper.md.j2`` reads."""

    params: Params  # the parameter set (its contact values quoted)
    law: str  # LaTeX of the Hunt-Crossley law
    example: str  # the law with ``params.contact``'s values
    contacts: str  # how many contacts the hand has, and of what ("seven contacts (six phalanges, the palm)")


def _latex_name(sym: sp.Symbol, prefix: str) -> str:
    name = sym.name[len(prefix):] if sym.name.startswith(prefix) else sym.name
    if re.fullmatch(r"S2\d", name):
        return f"S^2_{{{name[2]}}}"
    m = re.match(r"([A-Za-z]+?)(\d*)$", name)
    if not m:
        return sp.latex(sym)
    base, idx = m.groups()
    if base == "A" and len(idx) == 2:
        return f"A_{{{idx[0]}{idx[1]}}}"
    if base == "adj" and len(idx) == 2:
        return rf"\mathrm{{adj}}(A)_{{{idx[1]}{idx[0]}}}"  # adj{j}{i}: entry i of column j
    tex = _GREEK.get(base, _NAMES.get(base, base if len(base) == 1 else rf"\mathrm{{{base}}}"))
    return f"{tex}_{{{idx}}}" if idx else tex


def _names(chains: list[tuple[Chain, str]], extra: dict | None = None) -> dict:
    out = {}
    for ch, prefix in chains:
        for s, _ in ch.items:
            out[s] = _latex_name(s, prefix)
    for v in ("theta", "p_e_m", "dtheta", "p_ref", "K", "D", "g_m", "a_m", "omega_m", "domega_m", "tau"):
        tex = {"theta": r"\theta", "p_e_m": "p", "dtheta": r"\dot\theta", "p_ref": "p^*", "K": "K", "D": "D",
               "g_m": "g^m", "a_m": "a_{m}", "omega_m": r"\omega", "domega_m": r"\dot\omega", "tau": r"\tau"}[v]
        for i in range(3):
            out[sp.Symbol(f"{v}_{i}", real=True)] = f"{tex}_{{{i}}}" if "^" not in tex else f"{tex}_{{{i}}}"
    out.update(extra or {})
    return out


def _tex(e, names) -> str:
    return sp.latex(e, symbol_names=names, mul_symbol=" ")


def _chain_block(ch: Chain, names: dict, numbered: str) -> str:
    lines = [f"{names[s]} &= {_tex(e, names)}" for s, e in ch.items]
    return "$$\n\\begin{aligned}\n" + " \\\\\n".join(lines) + "\n\\end{aligned}\n\\tag{" + numbered + "}\n$$\n"


def delta_markdown() -> str:
    """The delta's derivation: inverse and forward kinematics, the Jacobian, the dynamics, the closed loop (13)
    with its storage proof, and the paper's typo in (2) with numbers.

    Returns
    -------
    str
        Markdown with LaTeX.

    References
    ----------
    Paper (2), (7)-(10), (13).
    """
    g = dm.Geometry.symbolic()
    th, p = vec("theta"), vec("p_e_m")
    ik = Chain("ik_")
    _, ik_status = dm.ik_chain(g, ik, p)
    fk = Chain("fk_")
    kin = dm.fk_chain(g, fk, th)
    jc = Chain("fk_")
    jc.items = list(fk.items)
    dm.jacobian_chain(g, jc, kin)
    jac_only = Chain("fk_")
    jac_only.items = jc.items[len(fk.items):]
    names = _names([(ik, "ik_"), (fk, "fk_"), (jc, "fk_")])

    # constraint of one arm, generic

    Rs, rs, Lu, Lf = g.R, g.r, g.Lu, g.Lf
    x, y, z, t = sp.symbols("x y z theta_k", real=True)
    phi = sp.Symbol("phi_k", real=True)
    uk = sp.Matrix([sp.cos(phi), sp.sin(phi), 0])
    elbow = (Rs + Lu * sp.cos(t)) * uk + Lu * sp.sin(t) * sp.Matrix([0, 0, 1])
    pp = sp.Matrix([x, y, z])
    # sin^2 = 1 - cos^2 of both angles, then expand: the same form trigsimp finds, by a fixed procedure
    constraint = sp.expand(((pp + rs * uk - elbow).T * (pp + rs * uk - elbow))[0] - Lf ** 2)
    for a in (phi, t):
        constraint = sp.expand(constraint.subs(sp.sin(a) ** 2, 1 - sp.cos(a) ** 2))
    constraint = sp.collect(constraint, [Lu], evaluate=True)

    constraint_tex = _tex(constraint, {x: "x", y: "y", z: "z", t: r"\theta_k", phi: r"\phi_k", Lu: "L_u", Lf: "L_f"})

    # dynamics and control, generic
    m, m_pl = sp.symbols("m m_pl", positive=True)
    dp, gm, am, w, dw = vec("dp"), vec("g_m"), vec("a_m"), vec("omega_m"), vec("domega_m")
    dyn_names = {**{sp.Symbol(f"{a}_{i}", real=True): f"{b}_{{{i}}}" for a, b in
                    (("dp", r"\dot p"), ("ddp", r"\ddot p"), ("g_m", "g^m"), ("a_m", "a_m"), ("omega_m", r"\omega"),
                     ("domega_m", r"\dot\omega"), ("p", "p"), ("p_ref", "p^*"), ("d", "d"), ("K", "K"), ("D", "D"))
                    for i in range(3)}, m_pl: r"m_{pl}"}
    dyn_names.update({sp.Symbol(f"a_m_{i}", real=True): f"a_{{m,{i}}}" for i in range(3)})
    eta = dm.eta_man(m, vec("p"), dp, gm, am, w, dw)
    cl = symbolic_closed_loop()
    mr = multirate_at_sample()
    proof = cl["proof"]
    u = impedance_law(vec("p"), dp, vec("p_ref"), vec("K"), vec("D"), m_pl * gm)

    # the paper's moment typo, with numbers
    pn, fn = np.array([0.0, 0.0, 0.12]), np.array([1.0, 0.0, 0.0])
    ours, paper = np.cross(pn, fn), np.cross(fn, pn)


    return render("delta.md.j2", DeltaDerivationContext(
        constraint_tex=constraint_tex, ik_block=_chain_block(ik, names, "2.ik"),
        fk_block=_chain_block(fk, names, "2.fk"), jacobian_block=_chain_block(jac_only, names, "7.J"),
        eta=_tex(eta, dyn_names), law=_tex(u, dyn_names), storage=_tex(proof.V, dyn_names),
        storage_rate=_tex(proof.dVdt, dyn_names), proof_holds=str(proof.holds).lower(),
        closed_loop_zero=cl["residual_is_zero"], multirate_zero=mr["is_zero"], ours=tuple(ours), paper=tuple(paper)))


def quadrotor_markdown(params: Params | None = None) -> str:
    """The quadrotor's derivation: the vehicle's effectiveness matrix from its rotor list, the Newton-Euler model
    (1) with the corrected moment term, the mixer and its inverse, the reduced model and input transform (5),
    (6), the UAV and attitude laws.

    Parameters
    ----------
    params : Params, optional
        The parameter set whose rotor list is quoted (the defaults when omitted).

    Returns
    -------
    str
        Markdown with LaTeX.

    References
    ----------
    Paper (1), (5), (6), Sec. II-C, III-A.
    """
    from ..frames import quat_rate, quat_to_rot
    from ..models import quadrotor as qm

    params = load_params(None) if params is None else params
    q = params.quadrotor
    px, py, pz, ax, ay, az, km = sp.symbols("p_x p_y p_z a_x a_y a_z k_m", real=True)
    sigma = sp.Symbol("sigma", real=True)
    pv, av = sp.Matrix([px, py, pz]), sp.Matrix([ax, ay, az])
    column = sp.Matrix.vstack(av, pv.cross(av) - sigma * km * av)
    E = qm.effectiveness_matrix(q)
    rotors = "\n".join(f"| {i + 1} | {tuple(r.position)} | {tuple(r.axis)} | {r.direction} |"
                        for i, r in enumerate(q.rotors))
    B = qm.mixer_matrix()
    Binv = B.inv().applyfunc(lambda e: sp.factor(sp.cancel(e)))
    cols = []
    for i, (name, s) in enumerate(zip(("1 (d, 0)", "2 (0, d)", "3 (-d, 0)", "4 (0, -d)"), qm.SPIN)):
        cols.append(f"rotor {name}, spin sign {s:+d}: column $({', '.join(sp.latex(x) for x in B[:, i])})^T$")
    qv, w = vec("q", 4), vec("w")
    qn = {s: f"q_{{{n}}}" for s, n in zip(qv, "wxyz")}
    qn.update({s: rf"\omega_{{{n}}}" for s, n in zip(w, "xyz")})
    # the paper's typo, in numbers (default mount, a tilted attitude)
    R_m_b = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    p_m_b, f_man = np.array([0.12, 0.0, 0.04]), np.array([1.0, -2.0, 3.0])
    ang = np.radians(30)
    R_b_i = np.array([[1, 0, 0], [0, np.cos(ang), -np.sin(ang)], [0, np.sin(ang), np.cos(ang)]])
    ours = qm.derived_moment_term(R_m_b, f_man, p_m_b)
    paper = qm.paper_moment_term(R_b_i, R_m_b, f_man, p_m_b)

    return render("quadrotor.md.j2", QuadrotorDerivationContext(
        mixer=sp.latex(B), mixer_inverse=sp.latex(Binv), rotor_columns="\n".join("- " + x for x in cols),
        rotation=sp.latex(quat_to_rot(qv), symbol_names=qn),
        quaternion_rate=sp.latex(quat_rate(qv, w), symbol_names=qn),
        p_m_b=tuple(p_m_b), f_man=tuple(f_man), ours=tuple(ours), paper=tuple(paper),
        effectiveness_column=sp.latex(column), rotor_table=rotors,
        effectiveness=sp.latex(E.applyfunc(lambda x: sp.Float(x, 4) if isinstance(x, sp.Float) else x)),
        rank=qm.allocation_rank(q), n_rotors=len(q.rotors), params_source=params.source))


def gripper_markdown(params: Params) -> str:
    """The gripper's derivation: the contact law (with ``params.contact``'s values), G, the hybrid states.

    Parameters
    ----------
    params : Params
        The parameter set whose contact values are quoted.

    Returns
    -------
    str
        Markdown with LaTeX.

    References
    ----------
    Paper (3), (4), (11), (12), Sec. II-F.
    """
    from ..models.contact import normal_force_expr, normal_force_law
    from ..models.gripper import in_words, n_joints

    d, dd = sp.symbols("d d'", real=True)
    k, n, lam = sp.symbols("k n lambda", positive=True)
    hc = normal_force_law(k, n, lam, d, dd)
    example = normal_force_expr(params.contact, d, dd)
    nj = n_joints(params.gripper)
    contacts = f"{in_words(nj + 1)} contacts ({in_words(nj)} phalanges, the palm)"
    return render("gripper.md.j2", GripperDerivationContext(
        params=params, law=sp.latex(hc), example=sp.latex(example), contacts=contacts))


def derivation_files(params: Params | None = None) -> dict[str, str]:
    """The derivations of one parameter set.

    Parameters
    ----------
    params : Params, optional
        The parameters whose values the derivations quote (the contact law's example); the defaults
        (``data/default.toml``) when omitted.

    Returns
    -------
    dict of str to str
        Relative path under ``derivations/`` -> Markdown text.
    """
    params = load_params(None) if params is None else params
    return {"delta.md": delta_markdown(), "quadrotor.md": quadrotor_markdown(params),
            "gripper.md": gripper_markdown(params)}
