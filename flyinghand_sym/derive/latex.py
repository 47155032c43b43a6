"""``flyinghand derive``: Markdown + LaTeX records of every derived equation, checked in under derivations/.

The equations are rendered from the same model code that the generator uses, called with symbolic
geometry (R, r, L_u, L_f) instead of the folded numbers, so the record cannot drift from the code.
"""

from __future__ import annotations

import re

import numpy as np
import sympy as sp

from ..control.impedance import impedance_law
from ..control.manipulator import multirate_at_sample, symbolic_closed_loop
from ..frames import vec
from ..models import delta as dm
from ..params import Params, load_params
from ..symbolic import Chain

_GREEK = {"rho": r"\rho", "beta": r"\beta", "th": r"\theta", "eta": r"\eta"}
_NAMES = {"c": r"\cos\theta", "s": r"\sin\theta", "ea": "a", "eb": "b", "ez": r"\Delta z", "ew": r"\Delta w", "lc": r"L_u\cos\theta", "zc": "z", "cx": "c_x", "cy": "c_y",
          "au": "(a u)", "d2": r"\det M", "id2": r"\det M^{-1}", "disc": r"\Delta", "idet": r"\det{}^{-1}", "det": r"\det A", "S2": "S^2", "tr": r"\tau^{raw}", "dp": r"\dot p",
          "fa": "f_{act}", "ddp": r"\ddot p", "bs": r"\beta^{safe}", "x": "x", "f": "f_{act}"}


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


    return f"""<!-- Generated by flyinghand_sym (flyinghand derive) from models/delta.py, control/manipulator.py,
     control/impedance.py and verify/manipulator.py. Do not edit: edit the model and regenerate. -->
# The delta manipulator: kinematics, Jacobian, dynamics and impedance control

Equation tags (k.n) refer to the paper's equation k ("Aerial Grasping: Modeling and Control of a Flying
Hand"); untagged steps are derived here. Geometry: base radius $R$, effector radius $r$, upper arm $L_u$,
forearm $L_f$; arm $k$ at $\\phi_k = 2\\pi(k-1)/3$ with $u_k = (\\cos\\phi_k, \\sin\\phi_k, 0)$; $p = p_e^m$ the
effector position in $F_m$. The generated code folds the numbers of `data/default.toml` into the
same expressions.

## Loop closure

Elbow of arm $k$: $E_k = (R + L_u\\cos\\theta_k) u_k + L_u \\sin\\theta_k e_z$; the forearm parallelogram joins it
to the wrist $p + r u_k$:

$$
\\Phi_k(p, \\theta_k) = |p + r u_k - E_k|^2 - L_f^2 = {constraint_tex} = 0
$$

With the sphere centre $c_k = E_k - r u_k$ this is $|p - c_k| = L_f$.

## Inverse kinematics (closed form, elbow-out)

Per arm $A_k\\cos\\theta_k + B\\sin\\theta_k = C_k$ with $B = z$; of the two roots the elbow-out one (larger
$\\cos\\theta_k$) is $\\theta_k = \\operatorname{{atan2}}(B C_k - \\sigma A_k S_k,\\; A_k C_k + \\sigma B S_k)$,
$\\sigma = \\operatorname{{sign}}(B)$ ($+1$ at $B = 0$), $S_k = \\sqrt{{A_k^2 + B^2 - C_k^2}}$. The point is out of
reach when $S_k^2 < 0$ for an arm (status 1) and beyond a stop when a root leaves
$[\\theta_{{min}}, \\theta_{{max}}]$ (status 2). As generated (the square root clamped at 0 so no NaN can arise):

{_chain_block(ik, names, "2.ik")}
## Forward kinematics (closed form, working side)

The three spheres $|p - c_k| = L_f$, $c_k = (\\rho_k u_k, z_k)$, $\\rho_k = R - r + L_u\\cos\\theta_k$,
$z_k = L_u \\sin\\theta_k$. Subtracting the first sphere's equation from the others leaves two equations
linear in $(x, y)$ for a given $z$ (using $|c_k|^2 = (R-r)^2 + L_u^2 + 2(R-r)L_u\\cos\\theta_k$):
$M (x, y)^T = \\Delta z\\, z + \\Delta w$ with rows $M_k = (c_k - c_1)_{{xy}}$,
$\\Delta z_k = z_1 - z_k$, $\\Delta w_k = (R - r) L_u (\\cos\\theta_k - \\cos\\theta_1)$. So $x = a_x z + b_x$,
$y = a_y z + b_y$, and the first sphere gives $q_a z^2 + 2 q_b z + q_c = 0$, whose larger root
$z = (-q_b + \\sqrt{{q_b^2 - q_a q_c}})/q_a$ ($q_a > 0$) is the solution further on the working side ($+z_m$).
No assembly when the discriminant is negative (status 1); $\\det M = \\tfrac{{\\sqrt 3}}{{2}}(\\rho_1\\rho_2 + \\rho_1\\rho_3 +
\\rho_2\\rho_3)$ vanishes only when the centres' projections are collinear (also status 1).

{_chain_block(fk, names, "2.fk")}
## Jacobian from the loop closure

Differentiating $|p - c_k|^2 = L_f^2$: $(p - c_k)^T (\\dot p - \\partial_{{\\theta_k}} E_k\\, \\dot\\theta_k) = 0$, i.e.
$A \\dot p = \\operatorname{{diag}}(\\beta)\\, \\dot\\theta$ with rows $A_k = (p - c_k)^T$ and
$\\beta_k = A_k\\, \\partial_{{\\theta_k}} E_k$, $\\partial_{{\\theta_k}} E_k = L_u(-\\sin\\theta_k u_k + \\cos\\theta_k e_z)$. Hence

$$ J = A^{{-1}} \\operatorname{{diag}}(\\beta), \\qquad \\dot p = J \\dot\\theta, \\qquad \\tau = J^T f \\;(\\text{{virtual work: }} \\tau^T\\dot\\theta = f^T \\dot p) \\tag{{7.J}}$$

$A^{{-1}} = \\operatorname{{adj}}(A)/\\det A$, the adjugate's columns being cross products of the rows of
$A$ (placeholders, never a symbolic inverse of the full expressions); $b_k = \\beta_k/\\det A$ so that
$\\dot p = \\sum_k \\operatorname{{adj}}(A)_{{:,k}}\\, b_k\\dot\\theta_k$ and $\\tau_k = b_k\\, \\operatorname{{adj}}(A)_{{:,k}}^T f$. Singularity measures: parallel (type II) $\\det A / L_f^3$ (status 2 below
`singularity_tolerance`), serial (type I) $\\prod_k \\beta_k / (L_u L_f)^3$.

{_chain_block(jac_only, names, "7.J")}
## Lumped-mass dynamics on the moving base (paper (7))

The manipulator mass $m$ sits at the effector. In $F_m$, with the origin's acceleration $a_m$, angular
velocity $\\omega$ and acceleration $\\dot\\omega$ of the base (the UAV), the effector's absolute acceleration is
$\\ddot p + a_{{base}}$, $a_{{base}} = a_m + \\dot\\omega \\times p + \\omega \\times (\\omega \\times p) + 2\\omega \\times \\dot p$, and

$$ m(\\ddot p + a_{{base}}) = f_{{act}} + m g^m + d \\tag{{7}}$$

so the paper's $\\eta_{{man}}$ (gravity, Coriolis, centrifugal, base motion) is

$$ \\eta_{{man}} = m(g^m - a_{{base}}) = {_tex(eta, dyn_names)} \\tag{{7.eta}}$$

## Base wrench on the UAV (paper (2))

The arms are massless, so the wrench the manipulator exerts on the UAV at the base, about the $F_m$
origin, is

$$ f_{{man}}^m = -f_{{act}} = m g^m + d - m(\\ddot p + a_{{base}}), \\qquad M_{{man}}^m = p \\times f_{{man}}^m + M_{{ext}} \\tag{{2}}$$

**Paper difference (2).** The paper prints the moment of the effector force as $R_e^m f_h^e \\times p_e^m$.
The moment about the base origin of a force $f$ acting at $p$ is $p \\times f = -(f \\times p)$: the printed
order flips its sign. With $p = (0, 0, 0.12)$ m and $f = (1, 0, 0)$ N: $p \\times f = ({ours[0]:g}, {ours[1]:g}, {ours[2]:g})$ N m,
the printed $f \\times p = ({paper[0]:g}, {paper[1]:g}, {paper[2]:g})$ N m. The code uses $p \\times f$.

**Paper notation (7)-(9).** In (7)-(9) the paper reuses $f_{{man}}^m$ for the force the actuators apply to
the effector, which in (2) is the base reaction; here the former is $f_{{act}}$ and $f_{{man}}^m = -f_{{act}}$
(massless arms). (8) is then $f_{{act}} = u_{{man}} - \\eta_{{man}}$.

## Impedance control (paper (8)-(10))

$$ u_{{man}} = -K(p - p^*) - D\\dot p - u_{{FF}}, \\quad u_{{FF}} = m_{{pl}} g^m \\tag{{10}}$$

$$ u_{{man}} = {_tex(u, dyn_names)} $$

$$ f_{{act}} = u_{{man}} - \\eta_{{man}}, \\qquad \\tau = J^T f_{{act}} = \\beta \\circ (A^{{-T}} f_{{act}}) \\tag{{8}}$$

with $K = m\\omega_n^2$, $D = 2\\zeta m \\omega_n$ per axis, and $m_{{pl}}$ the gripper's (and, attached, the object's)
mass. Substituting into (7) with the payload carried at the effector,
$(m + m_{{pl}})(\\ddot p + a_{{base}}) = f_{{act}} + (m + m_{{pl}}) g^m + d$, gives (SymPy, residual
zero: {cl['residual_is_zero']})

$$ (m + m_{{pl}})\\ddot p + D\\dot p + K(p - p^*) = d - m_{{pl}}\\, a_{{base}} \\tag{{9, 13}}$$

the generalised loop (13) with mass $m + m_{{pl}}$ and the uncompensated payload inertia as a disturbance.

## The law as the flight firmware runs it (multi-rate)

On the ATmega2560 the kinematic core runs at `firmware.kinematics_rate` in the background, on a sample
$(\\theta_k, \\dot\\theta_k)$ of the readings with the base motion and payload of that tick
(`fh_manipulator_kinematics`): $p_k = FK(\\theta_k)$, $J_k = A^{{-1}}(\\theta_k)\\,\\mathrm{{diag}}(\\beta(\\theta_k))$ and the
feed-forward $ff_k = -(m + m_{{pl}}) g^m + m\\, a_{{base}}(p_k, J_k \\dot\\theta_k)$. Every tick the impedance law runs on the
last finished core (`fh_manipulator_impedance`):

$$ \\hat p = p_k + J_k(\\theta - \\theta_k), \\quad \\dot{{\\hat p}} = J_k \\dot\\theta, \\quad
   f = -K \\circ (\\hat p - p^*) - D \\circ \\dot{{\\hat p}} + ff_k, \\quad \\tau = J_k^T f $$

At its own sample ($\\theta = \\theta_k$) $f$ is (8)-(10)'s $f_{{act}}$ at $p = p_k$, $\\dot p = J_k\\dot\\theta$ (SymPy, residual
zero: {mr['is_zero']}); away from it $\\hat p$ is the FK to second order in $\\theta - \\theta_k$ and $\\tau$ is $J^T f$ to
first order. The loop is periodic over the core's period; `verify` analyses it lifted over that period.

## Storage function and passivity (paper Sec. III-D)

$$ V = T + P = {_tex(proof.V, dyn_names)} $$

$$ \\dot V = {_tex(proof.dVdt, dyn_names)} $$

$$ \\dot V = \\dot p^T d_{{eff}} - \\dot p^T D \\dot p \\quad (\\text{{SymPy: }} {str(proof.holds).lower()}) $$

so the loop is output strictly passive from $d_{{eff}}$ to $\\dot p$ with index $\\min_i D_i$, and zero-state
observable ($\\dot p \\equiv 0$, $d = 0$ forces $K(p - p^*) = 0$): Khalil's Lemma 6.7 gives asymptotic
stability of $p = p^*$.
"""


def quadrotor_markdown() -> str:
    """The quadrotor's derivation: the Newton-Euler model (1) with the corrected moment term, the mixer and its
    inverse, the reduced model and input transform (5), (6), the UAV and attitude laws.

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

    def v3(x):
        return "(" + ", ".join(f"{y:.4g}" for y in x) + ")"

    return rf"""<!-- Generated by flyinghand_sym (flyinghand derive) from models/quadrotor.py and control/uav.py.
     Do not edit: edit the model and regenerate. -->
# The quadrotor: mixer, Newton-Euler dynamics, reduced model and control

Frames: $F_i$ with $z$ down (gravity $+g\,e_z$), $F_b$ at the c.g. ($x$ forward, $y$ right, $z$ down), thrust
along $-z_b$. Tags refer to the paper's equations.

## Mixer (paper Sec. II-C)

$$ \begin{{bmatrix}} f_p \\ M_x \\ M_y \\ M_z \end{{bmatrix}} = {sp.latex(B)} \begin{{bmatrix}} f_1 \\ f_2 \\ f_3 \\ f_4 \end{{bmatrix}},
\qquad B^{{-1}} = {sp.latex(Binv)} $$

A thrust $f_i$ at $r_i$ along $-z_b$ has the moment $r_i \times (-f_i e_z) = (-f_i r_{{iy}}, f_i r_{{ix}}, 0)$ and the rotor
reaction torque $s_i c f_i$ about $z_b$; the mixer's columns are those of the rotor positions and spins:
{chr(10).join("- " + x for x in cols)}

Allocation with limits $f_{{min}} \le f_i \le f_{{max}}$: the total thrust $T$ is kept (clipped to
$[4f_{{min}}, 4f_{{max}}]$), then the largest fraction $\alpha_{{rp}} \in [0, 1]$ of the roll/pitch torques for which
some fraction of the yaw torque fits, then the largest fraction $\alpha_y \in [0, 1]$ of the yaw torque at that
$\alpha_{{rp}}$; the saturation flag reports which were reduced. With $f = T/4 + \alpha_{{rp}} f_{{rp}} + t\, s$
($f_{{rp}} = B^{{-1}}(0, M_x, M_y, 0)$, $s_i$ the spins, $t = \alpha_y M_z / (4c)$) every rotor limit bounds $t$ from
one side by a line in $\alpha_{{rp}}$; the largest $\alpha_{{rp}}$ at which the highest lower bound still lies below
the lowest upper bound is the least crossing of the 25 pairs (Fourier-Motzkin elimination of $t$), and $t$
is then $M_z/(4c)$ clipped to what is left. So every wrench that thrusts within the limits produce comes
back exactly ($\alpha_{{rp}} = \alpha_y = 1$, flag 0): sizing $\alpha_{{rp}}$ without the yaw torque would lose the
wrenches where the yaw torque is what keeps a rotor inside its limits (about 11 % of thrusts drawn
uniformly within the limits).

## Newton-Euler dynamics (paper (1))

Translation in $F_i$, rotation in $F_b$, with the manipulator's wrench $(f_{{man}}^m, M_{{man}}^m)$ acting at the
$F_m$ origin $p_m^b$:

$$ m_{{uav}} \dot v^i = m_{{uav}} g\, e_z + R_b^i (-f_p e_z) + R_b^i R_m^b f_{{man}}^m \tag{{1a}}$$

$$ J \dot\omega_b = -\omega_b \times J\omega_b + M_{{gy}} + M_p^b + R_m^b M_{{man}}^m + p_m^b \times (R_m^b f_{{man}}^m) \tag{{1b}}$$

with $M_{{gy}} = -\omega_b \times h_r$ the rotors' gyroscopic moment, $h_r = -J_r \sum_i s_i \sqrt{{f_i / k_f}}\, e_z$ their
angular momentum (rotor $i$ spins opposite to its reaction torque $s_i c f_i$ on the body), and the attitude as a unit
quaternion $q = (q_w, q_x, q_y, q_z)$, normalised where $R_b^i$ is formed:

$$ R_b^i(q) = {sp.latex(quat_to_rot(qv), symbol_names=qn)}, \qquad \dot q = {sp.latex(quat_rate(qv, w), symbol_names=qn)} $$

**Paper difference (1).** The paper prints the moment of the manipulator force as
$R_b^i (R_m^b f_{{man}}^m \times p_m^b)$. Both factors are wrong: the rotational equation is written in $F_b$, so
no $R_b^i$ belongs there, and the moment about the c.g. of a force $f$ at $p$ is $p \times f$, not $f \times p$.
With the default mount ($F_m$ pitched by +90 deg, $p_m^b$ = {v3(p_m_b)} m), $f_{{man}}^m$ = {v3(f_man)} N and a
30 deg roll: derived $p_m^b \times R_m^b f$ = {v3(ours)} N m, printed {v3(paper)} N m.

## Reduced model and input transform (paper (5), (6))

With high attitude authority, $m_{{uav}} \dot v^i = m_{{uav}} g\, e_z + f_p R_b^i(-e_z) + F_{{ext}}$ (5), and choosing
$f_p R_b^i(-e_z) = u_{{uav}} - m_{{uav}} g\, e_z$ (6) leaves $m_{{uav}} \dot v^i = u_{{uav}} + F_{{ext}}$. Hence the thrust
$f_p = |u_{{uav}} - m_{{uav}} g e_z|$, the desired body axis $b_3 = -(u_{{uav}} - m_{{uav}} g e_z)/f_p$, and with the yaw
setpoint $\psi$: $b_2 = b_3 \times (\cos\psi, \sin\psi, 0) / |\cdot|$, $b_1 = b_2 \times b_3$, $R_{{des}} = [b_1, b_2, b_3]$.

Thrust limit (ours; the paper leaves it to the autopilot). Rotors push only upwards along their axis, so
$F = u_{{uav}} - m_{{uav}} g e_z$ is limited before (6): its upward part to
$F_{{up}} = \max(-F_z,\ 4 f_{{min}})$ and its horizontal part, direction kept, to $|F_{{xy}}| \le F_{{up}} \tan\theta_{{max}}$
(quadrotor.max_tilt). Inside that cone, which holds every hover and the paper's mission, $F$ and the loop (13)
are unchanged; outside it the output `limited` is 1.

## UAV impedance law and attitude control

$$ u_{{uav}} = -K_{{uav}}(p_b^i - p_b^{{*i}}) - D_{{uav}} \dot p_b^i - u_{{FF,uav}}, \qquad u_{{FF,uav}} = m_{{stack}}\, g\, e_z $$

$m_{{stack}}$ = manipulator + gripper (+ object in the aerial-grasp state): at rest $f_p = (m_{{uav}} + m_{{stack}}) g$.
The loop is (13) with $m = m_{{uav}}$, $K = m\omega^2$, $D = 2\zeta m\omega$.

Attitude (geometric, on SO(3)): $e_R = \tfrac12 (R_d^T R - R^T R_d)^\vee$, $M_p = -K_R e_R - K_\omega \omega + \omega \times J\omega$;
about hover $J\ddot e + K_\omega \dot e + K_R e = 0$ per axis, so $K_R = J\omega_a^2$, $K_\omega = 2\zeta_a J \omega_a$. The
paper's high attitude authority made numbers: the verification requires $\omega_a \ge$ `verify.attitude_over_position`
$\omega_{{uav}}$ (the reduced model (5)) and $\omega_a \ge$ `verify.attitude_over_manipulator` $\omega_{{man}}$ (the
manipulator's moments, fed forward, absorbed by the attitude loop), each reported with the attitude loop's
phase lag $\arctan(2\zeta_a r / (1 - r^2))$, $r = \omega / \omega_a$, at the slower loop's frequency.
"""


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

    d, dd = sp.symbols("d d'", real=True)
    k, n, lam = sp.symbols("k n lambda", positive=True)
    hc = normal_force_law(k, n, lam, d, dd)
    example = normal_force_expr(params.contact, d, dd)
    return rf"""<!-- Generated by flyinghand_sym (flyinghand derive) from models/contact.py, models/gripper.py,
     models/environment.py and control/gripper.py. Do not edit: edit the model and regenerate. -->
# The gripper, its contacts, the object and the hybrid states

## Contacts (paper (4), Sec. II-F)

Each of the seven contacts (six phalanges, the palm) has the frame $[t_1, t_2, n]$, $n$ the inward normal
of the object surface. The hand's force on the object there, $f_c = (f_{{t1}}, f_{{t2}}, f_n)$:

$$ f_n = {sp.latex(hc)} $$

(penetration $d$, its rate $d'$; with this parameter set's `[contact]`, $f_n = {sp.latex(example)}$).
Friction is elastoplastic with stiction (Dupont, Hayward, Armstrong and Altpeter, IEEE TAC 47(5), 2002):
each contact carries a bristle deflection $z$ (3 states per hand contact in $F_e$, 2 at the wall), $z_t$
its tangential part, $v_t$ the sliding velocity of the phalanx over the surface,
$z_{{ss}} = \mu f_n / \sigma_0$ the sliding deflection and $z_{{ba}} = \beta z_{{ss}}$ breakaway:

$$ \alpha(|z|) = \begin{{cases}} 0 & |z| \le z_{{ba}} \\ \tfrac12 + \tfrac12 \sin\left(\pi \frac{{|z| - z_{{ba}}}}{{z_{{ss}} - z_{{ba}}}} - \tfrac\pi2\right) & z_{{ba}} < |z| < z_{{ss}} \\ 1 & |z| \ge z_{{ss}} \end{{cases}} $$

$$ \dot z_{{el}} = v_t - \alpha \frac{{\max(z_t \cdot v_t, 0)}}{{|z| \max(z_{{ss}}, |z|)}} z_t, \qquad
\dot z = \dot z_{{el}} - r \frac{{\max(|z| - z_{{ss}}, 0)}}{{|z|}} z_t - r (z \cdot n) n, \qquad
f_t = \sigma_0 \min\left(1, \frac{{z_{{ss}}}}{{|z|}}\right) z_t + c_1 f_n \dot z_{{el}} $$

and an open contact ($f_n = 0$) has $f_t = 0$, $\dot z = -r z$. With this parameter set: $\mu = {params.contact.friction:g}$,
$\sigma_0 = {params.contact.bristle_stiffness:g}$ N/m, $c_1 = {params.contact.bristle_damping:g}$ s/m,
$\beta = {params.contact.breakaway:g}$, $r = {params.contact.bristle_relaxation:g}$ 1/s. Below breakaway
the contact is elastic and holds exactly (no drift under a constant or vibrating load); sliding,
$|f_t| = \mu f_n$ (Coulomb). The bristle stores $\sigma_0 |z|^2 / 2$, and
$f_t \cdot v_t - \frac{{d}}{{dt}} \frac{{\sigma_0 |z|^2}}{{2}} \ge 0$: the friction dissipates. The paper
states the friction cone only (Sec. II-F); a stateless regularised Coulomb law lets a held object creep
out of the hand, which is why the state is here.
The normal force never pulls, and an impact at $v_{{in}}$ leaves at $v_{{out}}$ with
$-\lambda v_{{out}} - \ln(1 - \lambda v_{{out}}) = \lambda v_{{in}} - \ln(1 + \lambda v_{{in}})$ (integrating
$m \ddot d = -k d^n(1 + \lambda \dot d)$ over the phase plane): the model's coefficient of restitution.

## Grasp matrix (paper (4))

$$ w = \sum_i \begin{{bmatrix}} R_i f_{{ci}} \\ p_i \times R_i f_{{ci}} \end{{bmatrix}} = G f_c, \qquad
G_i = \begin{{bmatrix}} R_i \\ [p_i]_\times R_i \end{{bmatrix}}, \quad G \in \mathbb{{R}}^{{6 \times 21}} $$

$w$ is the wrench the hand applies to the object in $F_o$ (about its origin); the paper's
$[f_{{obj}}^o, M_{{obj}}^o]$, the wrench of the object on the hand, is $-G f_c$.

## Fingers and tendon (paper (3))

Finger $k$ at $b_k = r_b u_k$ on the palm, in the plane of $u_k$ and $e_z$: proximal direction
$d_1 = \cos q_1 e_z - \sin q_1 u_k$, distal $d_2 = \cos(q_1 + q_2) e_z - \sin(q_1+q_2) u_k$. One tendon,
tension $T$ at the motor, split equally ($t = T/3$), over pulleys $r_1$, $r_2$ against return springs:

$$ \tau_1 = r_1 t - k_1 q_1 + Q_1, \qquad \tau_2 = r_2 t - k_2 q_2 + Q_2 $$

$Q$ the contacts' generalised forces (capsule phalanges of radius $\rho$ on a sphere: closest point $x$ of
the phalanx's axis to the centre $c$, penetration $R + \rho - |c - x|$, inward normal $n = (c - x)/|c - x|$).
Every contact force acts at the object's surface point $p = c - R n$ on both bodies: the hand pushes the
object with $F$ there, the object pushes the phalanx back with $-F$ there, so that the moment of the
object on the hand about the $F_e$ origin is exactly $-(M_{{obj}} + c \times f_{{obj}})$ (Newton's third law,
friction included), and $Q_j = -\sum (a_k \times (p - o_j)) \cdot F$ over the contacts the joint carries
($a_k = u_k \times e_z$ the joint axis, $o_j$ the joint). The sliding velocity is that of the phalanx's
material point at $p$, $v_x + \omega_{{ph}} \times (p - x)$, against the object's surface point there.
Closing is quasi-static (continuation in $T$ from the open hand): the proximal phalanx stops on the
object and the tendon goes on closing the distal one, so the fingers wrap the object. The dynamics add
the motor and spool ($m_h \ddot s = \tau_m / r_m - T$), an elastic tendon
$T = k_t \max(s - \bar e, 0)$ ($\bar e$ the mean finger excursion $r_1 q_1 + r_2 q_2$: a whiffletree) and
phalanx inertia and joint damping.

## Gripper control (paper (11), (12)) and the pseudoinverse of G

On the actuator coordinate $s = r_m \phi_m$: $T_m = u_h - \eta_h$,
$u_h = -K_h (s - s^*) - D_h \dot s - u_{{FF}}$ with $\eta_h = 0$ (massless phalanges, as the paper neglects the
palm's mass in the gripper) gives (13) with $m = m_h$ and the fingers' load as the external force.

How the paper's remark is read: the least-effort contact forces that hold the object's weight wrench
$w_g$ are $f_c = G^+(-w_g)$; the joint torques they need are $J_c^T f_c$, and the feed-forward tension is
the least-squares $T_{{FF}}$ with $r_T T_{{FF}} = J_c^T f_c$. The $6 \times 21$ pseudoinverse runs on the host; the
firmware takes $T_{{FF}}$ as an input. Going the other way, finger displacements map to the object through
$G^{{+T}}$, which is how finger quantities ($p_f$, $\dot p_f$) and object-frame ones meet.

## The wall and the floor

The object's back meets the wall, and the object and the UAV's four landing feet meet the floor, through
the same law (one contact each, 2 bristle states): the floor is the plane $z_i = -h_f$ ($h_f$ =
`environment.floor_height` = {params.environment.floor_height:g} m, $F_i$ $z$ down), the object's lowest
point $c_o + R e_z$ penetrates by $(c_o + R e_z) \cdot e_z + h_f$ and each foot $p_b + R_b r_k$ ($r_k$ at
`quadrotor.gear_radius` from $z_b$, 45 deg between the arms, `gear_depth` below the c.g.) by its $z_i +
h_f$; the floor pushes back along $-e_z$ with friction against the contact point's sliding in $(x_i,
y_i)$. The feet's wrench loads the UAV at its c.g. (and is part of the UAV port's external force). The
paper's experiment has neither floor nor landing; they are here so that a dropped object, or a UAV that
comes down, stops instead of falling for ever.

## Hybrid states (Sec. II-F)

free flight $\to$ dock when the contact normal forces exceed `states.dock_on_force`; dock $\to$ free flight
when they stay below `states.dock_off_force` for `states.lost_dwell` (hysteresis in force and in time: a
shorter dip, an impact's bounce, is counted, not a transition); dock $\to$ aerial grasp when the pull on the
object exceeds `object.release_force` while the grasp holds; aerial grasp $\to$ free flight when the grasp
force stays below `dock_off_force` for `lost_dwell` (dropped).
"""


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
    return {"delta.md": delta_markdown(), "quadrotor.md": quadrotor_markdown(),
            "gripper.md": gripper_markdown(params)}
