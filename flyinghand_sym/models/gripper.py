"""The underactuated gripper: a list of fingers (``[[gripper.fingers]]``) on one tendon, contacts with the object.

All parameters are in SI units and come from :class:`flyinghand_sym.params.GripperParams`; the paper's hand has
three two-phalanx fingers at 120 deg.

Finger k stands at b_k = r_b u_k on the palm (F_e, palm plane z_e = 0), u_k at its angle about z_e from
x_e, in the plane of u_k and e_z; its phalanges (1 to 3) hinge one on the other about u_k x e_z::

        e_z ^        tip = j + l_2 d_2
            |       /  distal (q_1 + q_2 from e_z)
            |      j = b + l_1 d_1
            |     /  proximal (q_1 from e_z)
     axis --+----b_k ---> u_k        d_i = cos(q_1 + .. + q_i) e_z - sin(q_1 + .. + q_i) u_k: positive closes

The motor pulls one tendon (tension T = tau_m / r_m) split equally over the N fingers by a whiffletree
(t = T / N), routed over a pulley of radius r_i at each joint, against the return springs k_i:
    tau_i = r_i t - k_i q_i.
With stiffer outer springs the proximal phalanx closes first; once it touches, the tendon closes the
next one: the fingers wrap the object (self-adaptive). Phalanges are capsules of radius rho; a
phalanx touches a sphere (centre c, radius R) at its closest point x with penetration
d = R + rho - |c - x| and inward normal n = (c - x)/|c - x|. Every contact force acts at the point
c - R n of the object's surface on both bodies: the object pushes the phalanx back with -F there, which
reaches the joints through the transposed Jacobian of the phalanx's material point at that point (so
the hand's reaction is exactly the opposite of the object's wrench, friction included). The contacts are
the phalanges, finger by finger and proximal first, then the palm.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cache

import sympy as sp

from ..frames import cross, vec
from ..params import Params, finger_phalanges
from ..symbolic import Chain, Port, SymbolicFunction
from .contact import bristle_friction, normal_force_expr, runtime_contact
from .delta import num


@dataclass(frozen=True)
class Finger:
    """One finger as the models use it: its radial direction u (F_e, exact where its angle allows), its
    phalanges' lengths (m), pulleys (m) and springs (N*m/rad), proximal first, and where its joints and
    contacts start in the hand's vectors."""

    u: tuple
    lengths: tuple
    pulleys: tuple
    springs: tuple
    joint0: int
    contact0: int

    @property
    def n(self) -> int:
        """Its phalanges (= its joints, = its contacts)."""
        return len(self.lengths)


def _exact(x: sp.Expr):
    """A cosine or sine of a whole angle in degrees: exact when it is rational (0, 1, -1/2), else the double."""
    x = sp.nsimplify(x)
    return x if x.is_Rational else num(float(x))


def hand_shape(gp) -> tuple:
    """The fingers of ``gp`` in the models' terms (``Finger``), in the list's order.

    Parameters
    ----------
    gp : GripperParams
        The gripper (``fingers``, and the table's two-phalanx finger).

    Returns
    -------
    tuple of Finger
        Each finger's direction, phalanges and offsets: its joints q[joint0 : joint0 + n], its contacts'
        entries from contact0.
    """
    out, j = [], 0
    for f in gp.fingers:
        a = sp.nsimplify(f.angle) * sp.pi / 180
        u = (_exact(sp.cos(a)), _exact(sp.sin(a)), sp.Integer(0))
        ph = finger_phalanges(gp, f)
        out.append(Finger(u, *(tuple(x[i] for x in ph) for i in range(3)), joint0=j, contact0=j))
        j += len(ph)
    return tuple(out)


def n_joints(gp) -> int:
    """The hand's finger joints: one per phalanx.

    Parameters
    ----------
    gp : GripperParams
        The gripper.

    Returns
    -------
    int
        The joints (-): 6 on the paper's hand.
    """
    return sum(f.n for f in hand_shape(gp))


def n_contacts(gp) -> int:
    """The hand's contacts with the object: one per phalanx and the palm.

    Parameters
    ----------
    gp : GripperParams
        The gripper.

    Returns
    -------
    int
        The contacts (-): 7 on the paper's hand.
    """
    return n_joints(gp) + 1


def joint_springs(gp) -> list:
    """Every finger joint's return spring in the joints' order.

    Parameters
    ----------
    gp : GripperParams
        The gripper.

    Returns
    -------
    list of float
        k_i (N*m/rad), finger by finger, proximal first.
    """
    return [k for f in hand_shape(gp) for k in f.springs]


def joint_pulleys(gp) -> list:
    """Every finger joint's tendon moment arm in the joints' order.

    Parameters
    ----------
    gp : GripperParams
        The gripper.

    Returns
    -------
    list of float
        r_i (m), finger by finger, proximal first.
    """
    return [r for f in hand_shape(gp) for r in f.pulleys]


def check_hand(params: Params) -> None:
    """Refuse a hand that cannot grasp: two fingers whose capsules touch at rest (their bases closer than
    2 ``phalanx_radius``), a motor that cannot pull the closing tension, or a finger that closes past the
    object (the default sphere on the palm) without touching it at ``closing_tension``.

    Parameters
    ----------
    params : Params
        The parameter set (``gripper``, ``object.radius``).

    Raises
    ------
    ParameterError
        One line naming the finger or key, with the numbers and what to change.
    """
    import numpy as np

    from ..params import ParameterError

    gp, R = params.gripper, params.object.radius
    rb, rho = gp.finger_base_radius, gp.phalanx_radius
    fingers = hand_shape(gp)
    for i, a in enumerate(gp.fingers):
        for j, b in enumerate(gp.fingers[:i]):
            gap = math.radians(abs((a.angle - b.angle + 180.0) % 360.0 - 180.0))
            apart = 2 * rb * math.sin(gap / 2)
            if apart < 2 * rho:
                need = math.degrees(2 * math.asin(min(1.0, rho / rb)))
                raise ParameterError(f"gripper.fingers[{i}].angle = {a.angle:g}: at rest finger {i} stands "
                                     f"{apart * 1e3:.3g} mm from finger {j}, closer than their capsules' 2 x "
                                     f"phalanx_radius = {2 * rho * 1e3:.3g} mm: place them at least {need:.3g} deg "
                                     "apart, or widen gripper.finger_base_radius (deg)")
    pull = gp.max_motor_torque / gp.motor_pulley
    if gp.closing_tension > pull:
        raise ParameterError(f"gripper.closing_tension = {gp.closing_tension:g}: the motor pulls at most "
                             f"max_motor_torque / motor_pulley = {pull:.3g} N: lower it, or raise "
                             "gripper.max_motor_torque (N)")
    t = gp.closing_tension / len(fingers)
    c = np.array([0.0, 0.0, R])
    for k, f in enumerate(fingers):
        u, ez = np.array(f.u, float), np.array([0.0, 0.0, 1.0])
        q = np.array(f.pulleys) * t / np.array(f.springs)      # the free closing: no object in the way
        closest = np.inf
        for share in np.linspace(0.0, 1.0, 401):              # along it as the tension rises (linear springs)
            p, a = rb * u, 0.0
            for i in range(f.n):
                a += share * q[i]
                end = p + f.lengths[i] * (math.cos(a) * ez - math.sin(a) * u)
                ab = end - p
                s_ = min(max(float((c - p) @ ab / (ab @ ab)), 0.0), 1.0)
                closest = min(closest, float(np.linalg.norm(c - (p + s_ * ab))))
                p = end
        if closest > R + rho:
            raise ParameterError(f"gripper.fingers[{k}]: at closing_tension = {gp.closing_tension:g} N ({t:.3g} N on "
                                 f"each of the {len(fingers)} fingers) it would close to q = "
                                 f"[{', '.join(f'{x:.3g}' for x in q)}] rad, and on the way it passes "
                                 f"{(closest - R - rho) * 1e3:.3g} mm clear of the object (radius {R:g} m on the "
                                 "palm): the tendon cannot close it on the object; raise closing_tension or its "
                                 "pulleys, or lengthen its phalanges (m)")


def finger_length(gp) -> float:
    """The longest finger, straight: the sum of its phalanges' lengths.

    Parameters
    ----------
    gp : GripperParams
        The gripper.

    Returns
    -------
    float
        m.
    """
    return max(sum(f.lengths) for f in hand_shape(gp))


def contact_names(gp) -> list:
    """Each contact's name in the contacts' order.

    Parameters
    ----------
    gp : GripperParams
        The gripper.

    Returns
    -------
    list of str
        'finger k phalanx i' (from 1), finger by finger, then 'palm'.
    """
    return [f"finger {k + 1} phalanx {i + 1}" for k, f in enumerate(hand_shape(gp)) for i in range(f.n)] + ["palm"]


_WORDS = ("no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "eleven", "twelve",
          "thirteen", "fourteen", "fifteen", "sixteen")


def in_words(n: int) -> str:
    """A count as the docs write it.

    Parameters
    ----------
    n : int
        The count (-).

    Returns
    -------
    str
        'seven' for 7; the digits from 17 on.
    """
    return _WORDS[n] if n < len(_WORDS) else str(n)


def _hand_words(gp) -> dict:
    """How the generated functions' docs name the hand's parts: its fingers, joints and contacts."""
    fingers = hand_shape(gp)
    counts = {f.n for f in fingers}
    kind = f"{in_words(counts.pop())}-phalanx" if len(counts) == 1 else "one- to three-phalanx"
    n = max(f.n for f in fingers)
    joints = ", ".join(f"q_{i + 1}" for i in range(n))
    nj = sum(f.n for f in fingers)
    return {"fingers": f"{in_words(len(fingers))} {kind} fingers", "n_fingers": len(fingers),
            "joints": f"{joints} of fingers 1..{len(fingers)}", "phalanges": f"phalanges 1..{nj}",
            "n_phalanges": in_words(nj), "contacts": in_words(nj + 1)}


def _dot(a, b):
    return (a.T * b)[0, 0]


def _slide_force(ch: Chain, name: str, c_params, fn, n, v_slide, z):
    """The elastoplastic friction on the object (``models.contact.bristle_friction``) for the tangential
    part of the phalanx's sliding velocity over the surface, with the contact's bristle deflection z
    (F_e): the force, z' and the friction's power F . v_t (W)."""
    vn = _dot(v_slide, n)
    vt = ch.let_matrix(f"{name}vt", v_slide - vn * n)
    ft, dz = bristle_friction(ch, name, c_params, fn, vt, z, n)
    return ft, dz, _dot(ft, vt)


def _segment_contact(ch: Chain, name: str, a, b, c, R, rho, c_params, rel=None, z=None):
    """Closest point parameter s on segment a-b to the sphere centre c, penetration, normal, force.

    The contact point is p = c - R n on the object's surface; the force acts there on both bodies (so that
    the hand's reaction is exactly the opposite of the object's wrench). ``rel`` = (v_mat_a, v_mat_ab, dc,
    w_o, w_ph): the material velocities of a and of the segment vector (s held fixed), the centre's
    velocity, the object's and the phalanx's angular velocities (all in F_e). Then the phalanx's material
    point at p moves at v_h = v_mat_a + s v_mat_ab + w_ph x (p - x), the penetration rate
    d' = n . (v_h - c') (> 0 approaching) feeds the Hunt-Crossley damping and the sliding velocity
    v_h - (c' + w_o x (-R n)) the friction. Without ``rel`` both are zero (statics).
    ``z`` is the contact's bristle deflection (F_e) with ``rel``.
    Returns s, p, n, penetration, f_n, the friction force on the object, z' and the friction's power (None
    in statics).
    """
    ab = ch.let_matrix(f"{name}ab", b - a)
    s = ch.let(f"{name}s", sp.Min(sp.Max(_dot(c - a, ab) / _dot(ab, ab), 0), 1))
    x = ch.let_matrix(f"{name}x", a + s * ab)
    w = ch.let_matrix(f"{name}w", c - x)
    dist = ch.let(f"{name}dist", sp.sqrt(_dot(w, w)))
    n = ch.let_matrix(f"{name}n", w / sp.Max(dist, num(1e-12)))
    pen = ch.let(f"{name}pen", R + rho - dist)
    p = ch.let_matrix(f"{name}pc", c - R * n)
    if rel is None:
        return s, p, n, pen, ch.let(f"{name}fn", normal_force_expr(c_params, pen, 0)), sp.zeros(3, 1), None, None
    va, vab, dc, w_o, w_ph = rel
    v_mat = ch.let_matrix(f"{name}vm", va + s * vab + cross(w_ph, p - x))
    rate = ch.let(f"{name}dd", _dot(v_mat - dc, n))
    fn = ch.let(f"{name}fn", normal_force_expr(c_params, pen, rate))
    v_surf = dc + cross(w_o, -R * n)
    ft, dz, power = _slide_force(ch, name, c_params, fn, n, v_mat - v_surf, z)
    return s, p, n, pen, fn, ft, dz, power


def hand_contacts(params: Params, ch: Chain, q, T, c, dq=None, dc=None, w_o=None, z=None):
    """The seven hand-object contacts (six phalanges, the palm) and the finger joint balance.

    Returns the joint torque balance (tendon - springs + contacts), penetrations, contact points and
    inward normals, the force of the hand on the object (F_e, N), its moment about the object centre
    (N*m), the hand's reaction moment about the F_e origin (N*m) and the seven normal forces (N). With
    ``dq``, ``dc`` (object centre velocity relative to F_e, in F_e), ``w_o`` (object angular velocity
    relative to F_e) and ``z`` (the seven contacts' bristle deflections, F_e) the contacts have
    Hunt-Crossley damping and elastoplastic friction; without them they are the elastic statics.

    Parameters
    ----------
    params : Params
        The parameter set (``gripper``, ``contact``, ``object.radius``).
    ch : Chain
        The chain the intermediates go into.
    q : sequence of 6
        Joint angles (rad), closing positive.
    T : sympy.Expr
        Tendon tension at the motor (N).
    c : 3-vector
        Object (sphere) centre in F_e (m).
    dq : sequence of 6, optional
        Joint rates (rad/s).
    dc : 3-vector, optional
        Object centre velocity relative to F_e, in F_e (m/s).
    w_o : 3-vector, optional
        Object angular velocity relative to F_e (rad/s).
    z : sequence of 21, optional
        The bristle deflections of the six phalanges and the palm, 3 each, in F_e (m).

    Returns
    -------
    tuple
        (residual (N*m), penetrations (m), contact points (m), normals, f_obj (N), M_obj (N*m), M_hand (N*m),
        normal forces (N), z' (m/s, 21; empty in statics), the friction's power (W, 0 in statics)).

    References
    ----------
    Paper (3), (4), (11).
    """
    check_hand(params)
    gp, cp = params.gripper, params.contact
    R, rho, rb = num(params.object.radius), num(gp.phalanx_radius), num(gp.finger_base_radius)
    fingers = hand_shape(gp)
    nj = sum(f.n for f in fingers)
    ez = sp.Matrix([0, 0, 1])
    moving = dq is not None
    zero = sp.zeros(3, 1)
    t = T / len(fingers)
    residual, pens, points, normals, fns, dzs = [], [], [], [], [], []
    power = 0
    f_obj, m_obj, m_hand = sp.zeros(3, 1), sp.zeros(3, 1), sp.zeros(3, 1)

    def on_object(F, n, p):
        """The hand's push F on the object at the contact point p = c - R n; the hand feels -F there."""
        nonlocal f_obj, m_obj, m_hand
        f_obj += F
        m_obj += cross(-R * n, F)
        m_hand += cross(p, -F)

    for k, f in enumerate(fingers):
        u = sp.Matrix(f.u)
        qf = [q[f.joint0 + i] for i in range(f.n)]
        b = rb * u
        d, dp = [], []
        for i in range(f.n):          # phalanx i's direction at the sum of the angles up to its joint, and its rate
            a = sum(qf[:i + 1])
            d.append(ch.let_matrix(f"d{i + 1}{k}_", sp.cos(a) * ez - sp.sin(a) * u))
            dp.append(ch.let_matrix(f"d{i + 1}p{k}_", -sp.sin(a) * ez - sp.cos(a) * u))
        joints = [b]                  # the phalanges' joints: the base, then each phalanx's end but the last
        for i in range(f.n - 1):
            joints.append(ch.let_matrix("j" + ("" if i == 0 else str(i + 1)) + f"{k}_",
                                        joints[-1] + num(f.lengths[i]) * d[i]))
        tip = joints[-1] + num(f.lengths[-1]) * d[-1]
        ends = joints[1:] + [tip]
        axis = cross(u, ez)           # the joints' axis: d_i' = axis x d_i (closing positive)
        rels = [None] * f.n
        if moving:
            v_joint = zero
            for i in range(f.n):
                w = sum(dq[f.joint0 + m] for m in range(i + 1))
                v_seg = ch.let_matrix(("vj", "vt", "v3")[i] + f"{k}_", num(f.lengths[i]) * dp[i] * w)
                rels[i] = (v_joint, v_seg, dc, w_o, w * axis)
                v_joint = v_seg if i == 0 else v_joint + v_seg
        Fs, pcs, ns = [], [], []
        for i in range(f.n):
            c_i = f.contact0 + i
            zi = sp.Matrix(z[3 * c_i:3 * c_i + 3]) if moving else None
            name = ("p" if i == 0 else "t" if i == f.n - 1 else "m") + str(k)
            _, pc, n_c, pen, fn, ft, dz, w = _segment_contact(ch, name, joints[i], ends[i], c, R, rho, cp, rels[i], zi)
            if moving:
                dzs += list(dz)
                power += w
            Fs.append(fn * n_c + ft)  # the hand's push on the object; the phalanx feels -F
            pcs.append(pc)
            ns.append(n_c)
            pens.append(pen)
            fns.append(fn)
            points += list(pc)
            normals += list(n_c)
        # joint torques of -F at the contact points: the virtual work of the material point there,
        # d(x)/dq_m = axis x (x - joint_m) for every phalanx from joint m on
        for m in range(f.n):
            Q = sum(-_dot(cross(axis, pcs[i] - joints[m]), Fs[i]) for i in range(m, f.n))
            residual.append(num(f.pulleys[m]) * t - num(f.springs[m]) * qf[m] + Q)
        for i in range(f.n):
            on_object(Fs[i], ns[i], pcs[i])
    # the palm, the disc z_e = 0 of radius r_b (the fingers stand on its rim), pushes along +z_e: the
    # penetration R - c_z, capped by (r_b^2 - c_x^2 - c_y^2) / (2 r_b) (about r_b - |c_xy| near the rim)
    # so that an object beside the hand, e.g. one falling past it, does not meet the palm's plane
    face, rim = R - c[2], (rb ** 2 - c[0] ** 2 - c[1] ** 2) / (2 * rb)
    pen_palm = ch.let("palm_pen", sp.Min(face, rim))
    pens.append(pen_palm)
    points += [c[0], c[1], c[2] - R]
    normals += [0, 0, 1]
    if moving:
        rate = sp.Piecewise((-dc[2], face <= rim), (-(c[0] * dc[0] + c[1] * dc[1]) / rb, True))
        fn = ch.let("palm_fn", normal_force_expr(cp, pen_palm, rate))
        ftp, dzp, wp = _slide_force(ch, "palm", cp, fn, ez, -(dc + cross(w_o, -R * ez)),
                                    sp.Matrix(z[3 * nj:3 * nj + 3]))
        Fp = fn * ez + ftp
        dzs += list(dzp)
        power += wp
    else:
        fn = normal_force_expr(cp, pen_palm, 0)
        Fp = fn * ez
    fns.append(fn)
    on_object(Fp, ez, c - R * ez)
    return residual, pens, points, normals, f_obj, m_obj, m_hand, fns, dzs, power


def statics_chain(params: Params, ch: Chain, q, T, c):
    """Joint torques (tendon - springs + contacts), penetrations, contact points and inward normals.

    Parameters
    ----------
    params : Params
        The parameter set.
    ch : Chain
        The chain the intermediates go into.
    q : sequence of 6
        Joint angles (rad).
    T : sympy.Expr
        Tendon tension (N).
    c : 3-vector
        Object centre in F_e (m).

    Returns
    -------
    tuple
        (residual (N*m), penetrations (m), contact points (m), inward normals): ``hand_contacts`` at rest.
    """
    return hand_contacts(params, ch, q, T, c)[:4]


@cache
def gripper_statics(params: Params, runtime: bool = False) -> SymbolicFunction:
    """Joint-torque balance of the three fingers against the tendon, the springs and the contacts.

    Parameters
    ----------
    params : Params
        The parameter set (``gripper``, ``contact``, ``object.radius``).
    runtime : bool, default False
        The contact law's k, lambda and mu an input (``coef``, ``models.contact.runtime_contact``).

    Returns
    -------
    SymbolicFunction
        ``fh_gripper_statics``: q (rad), tension (N), c_o (m)[, coef] -> residual (N*m), penetrations (m),
        contact points (m), normals.

    References
    ----------
    Paper (3), (11).
    """
    extra = ()
    if runtime:
        cp, coef = runtime_contact(params.contact)
        params, extra = dataclasses.replace(params, contact=cp), (coef,)
    w = _hand_words(params.gripper)
    q, T, c = vec("q", n_joints(params.gripper)), sp.Symbol("tension", real=True), vec("c_o")
    ch = Chain("gs_")
    residual, pens, points, normals = statics_chain(params, ch, q, T, c)
    return SymbolicFunction(
        name="fh_gripper_statics",
        inputs=(Port("q", q, f"joint angles {w['joints']} (rad), closing positive"),
                Port("tension", sp.Matrix([T]), "tendon tension at the motor, T = tau_m / r_m (N)"),
                Port("c_o", c, "object (sphere) centre in F_e (m)")) + extra,
        outputs=(Port("residual", sp.Matrix(residual), "joint torque balance per joint (N*m): 0 at equilibrium"),
                 Port("penetration", sp.Matrix(pens),
                      f"penetrations of {w['phalanges']} and the palm (m), > 0 in contact"),
                 Port("p_contact", sp.Matrix(points), "contact points on the object surface, in F_e (m)"),
                 Port("n_contact", sp.Matrix(normals), "inward normals at the contacts, in F_e")),
        doc=f"Gripper statics: tendon torques r_i T/{w['n_fingers']}, return springs, and the Hunt-Crossley contact "
            f"forces of the {w['n_phalanges']} phalanges on a sphere mapped to the joints.",
        paper_ref="paper (3), (11)", intermediates=ch.as_tuple())


def tendon_excursion(params: Params, q) -> list:
    """Tendon length each finger takes in, sum_i r_i q_i over its joints (m).

    Parameters
    ----------
    params : Params
        The parameter set (``gripper``: its fingers' pulleys, m).
    q : sequence
        Joint angles (rad), ``n_joints`` of them.

    Returns
    -------
    list
        The tendon length per finger (m).

    References
    ----------
    Paper (11).
    """
    return [sum(num(r) * q[f.joint0 + i] for i, r in enumerate(f.pulleys)) for f in hand_shape(params.gripper)]


@cache
def gripper_dynamics(params: Params, runtime: bool = False) -> SymbolicFunction:
    """Motor, elastic tendon, whiffletree and the six finger joints against the object.

    m_h s'' = tau_m / r_m - T,  T = k_t max(s - mean_k(r_1 q_1k + r_2 q_2k), 0)  (a tendon only pulls),
    I q_j'' = r_j T/3 - k_j q_j - b q_j' + Q_j(contacts), with the seven Hunt-Crossley contacts with
    friction of ``hand_contacts`` (the object moving relative to the hand at c_o', w_o).

    Parameters
    ----------
    params : Params
        The parameter set (``gripper``, ``contact``, ``object.radius``).
    runtime : bool, default False
        The contact law's k, lambda and mu an input (``coef``, ``models.contact.runtime_contact``), not
        numbers of ``params.contact``.

    Returns
    -------
    SymbolicFunction
        ``fh_gripper_dynamics``: s (m), s' (m/s), q (rad), q' (rad/s), tau_m (N*m), the object's motion
        relative to the hand[, coef] -> s'', q'', the tension (N), penetrations (m), normal forces (N) and the wrench
        between hand and object.

    References
    ----------
    Paper (3), (4), (11).
    """
    gp = params.gripper
    extra = ()
    if runtime:
        cp, coef = runtime_contact(params.contact)
        params, extra = dataclasses.replace(params, contact=cp), (coef,)
    s, ds, tau_m = sp.symbols("s ds tau_m", real=True)
    w, nj = _hand_words(gp), n_joints(gp)
    q, dq, c, dc, w_o = vec("q", nj), vec("dq", nj), vec("c_o"), vec("dc_o"), vec("w_o")
    z = vec("z", 3 * n_contacts(gp))
    ch = Chain("gd_")
    exc = tendon_excursion(params, q)
    T = ch.let("T", num(gp.tendon_stiffness) * sp.Max(s - sum(exc) / w["n_fingers"], 0))
    residual, pens, _, _, f_obj, m_obj, m_hand, fns, dz, p_fric = hand_contacts(params, ch, q, T, c, dq, dc, w_o, z)
    dds = (tau_m / num(gp.motor_pulley) - T) / num(gp.actuator_mass)
    ddq = [(residual[j] - num(gp.joint_damping) * dq[j]) / num(gp.phalanx_inertia) for j in range(nj)]
    return SymbolicFunction(
        name="fh_gripper_dynamics",
        inputs=(Port("s", sp.Matrix([s]), "tendon excursion at the motor (m)"), Port("ds", sp.Matrix([ds]),
                                                                                     "its rate (m/s)"),
                Port("q", q, "finger joint angles (rad)"), Port("dq", dq, "joint rates (rad/s)"),
                Port("tau_m", sp.Matrix([tau_m]), "motor torque (N*m)"),
                Port("c_o", c, "object centre in F_e (m)"),
                Port("dc_o", dc, "object centre velocity relative to F_e, in F_e (m/s)"),
                Port("w_o", w_o, "object angular velocity relative to F_e, in F_e (rad/s)"),
                Port("z", z, f"bristle deflections of {w['phalanges']} and the palm, 3 each, in F_e (m)")) + extra,
        outputs=(Port("dds", sp.Matrix([dds]), "s'' (m/s^2)"), Port("ddq", sp.Matrix(ddq), "q'' (rad/s^2)"),
                 Port("tension", sp.Matrix([T]), "tendon tension at the motor (N)"),
                 Port("penetration", sp.Matrix(pens), f"contact penetrations, {w['phalanges']} and palm (m)"),
                 Port("f_n", sp.Matrix(fns), f"Hunt-Crossley normal forces of the {w['contacts']} contacts (N)"),
                 Port("f_obj", f_obj, "force of the hand on the object, in F_e (N)"),
                 Port("M_obj", m_obj, "moment of the hand on the object about its centre, in F_e (N*m)"),
                 Port("M_hand", m_hand, "moment of the object on the hand about the F_e origin, in F_e (N*m)"),
                 Port("dz", sp.Matrix(dz), "the bristle deflections' rates z' (m/s)"),
                 Port("P_fric", sp.Matrix([p_fric]), f"the {w['contacts']} contacts' friction power sum F_i . v_t,i, "
                      "taken from the hand and the object (W)")),
        doc=f"Gripper dynamics: motor and spool on an elastic tendon split over {w['fingers']} with "
            f"return springs, joint damping and {w['contacts']} Hunt-Crossley contacts with elastoplastic friction "
            "(a bristle deflection per contact: stiction below breakaway) "
            "against the object; the hand-object wrench for the coupled plant.",
        paper_ref="paper (3), (4), (11)", intermediates=ch.as_tuple())
