"""The coupled plant of the flying hand, assembled from the subsystem models (no second copy of them).

Bodies and their models:
- the quadrotor 6-DoF, ``models.quadrotor.quad_dynamics`` (rotor thrusts within their limits come from
  the allocation of the controller), loaded at the F_m origin by the manipulator's base wrench;
- the delta on its moving base, ``models.delta.delta_forward_dynamics`` (lumped effector mass plus the
  gripper's mass): the arms push the effector with f_act = J^-T tau, the UAV feels -f_act at the
  effector point and the hand's contact moment through the parallelograms;
- the gripper, ``models.gripper.gripper_dynamics``: motor, tendon, six finger joints and the seven
  Hunt-Crossley contacts with elastoplastic friction (a bristle deflection per contact) against the
  object, whose reaction loads the effector;
- the object, a solid sphere: on the wall it is held by a stiff clip (spring-damper to its mount) and
  touches the wall (``models.contact.contact_force``, the same Hunt-Crossley law with friction); once the
  clip lets go it is a free body carried by the grasp.

The phalanges' inertia is taken about their joints relative to the palm (the paper neglects the finger
masses); the effector does not rotate relative to the UAV (the delta's parallelograms), so F_e is F_m
translated to the effector.

State x (``STATE``): UAV p_b_i, v_b_i, q_b_i, omega_b; delta theta, theta'; gripper s, s', q, q'; object
p_o_i, v_o_i, omega_o_i; the bristle deflections of the seven hand contacts (z_c, F_e) and of the wall
contact (z_w, its tangent plane); three port-work integrals W (J) used by the passivity check along the
trajectory and the work the friction took from the bodies (W_fric, J). Inputs u: rotor thrusts (4),
delta torques (3), gripper motor torque (1). Parameters held per control tick: the clip's state (1
holds, 0 let go), the feed-forward masses/tension the controllers use and the base motion the manipulator's
law holds (they define the ports' external forces).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from ..frames import quat_rotation_rows, rpy_matrix
from ..models import contact, delta, gripper, quadrotor
from ..numeric.bridge import to_casadi
from ..params import Params, default_params

# the state: the bodies' entries and the integrals, the same for every hand (``STATE``), then the hand's own,
# whose sizes follow its fingers (``Layout``: the joints q, q' and the contacts' bristles z_c)
_FIXED_STATE = (("p_b_i", 3), ("v_b_i", 3), ("q_b_i", 4), ("omega_b", 3), ("theta", 3), ("dtheta", 3),
                ("s", 1), ("ds", 1), ("p_o_i", 3), ("v_o_i", 3), ("omega_o_i", 3),
                ("z_w", 2), ("z_g", 2), ("z_f", 8), ("W_uav", 1), ("W_man", 1), ("W_grip", 1), ("W_fric", 1))
INPUTS = (("f", quadrotor.ROTOR_SLOTS), ("tau_man", 3), ("tau_m", 1))
@dataclass(frozen=True)
class RuntimeParameter:
    """A physical parameter the compiled plant takes at run time (in its ``par``), not compiled into it."""

    key: str  # the parameter file's key
    slot: str  # the plant's par entry it fills (``PARAMS``; entries of one slot follow one another)
    size: int  # its values
    unit: str  # their unit


# THE table of the run-time physical parameters: the plant's inputs (its par from the first slot on, in this
# order), the frame's ``physical`` constants (``layout.CONST``), the keys a campaign varies without a second
# build (``plant_structure``). The contact law's entries are ``models.contact.RUNTIME_COEFFICIENTS``.
RUNTIME = (RuntimeParameter("payload.object_mass", "m_object", 1, "kg"),
           *(RuntimeParameter(f"contact.{name}", "coef", 1, unit)
             for name, unit in zip(contact.RUNTIME_COEFFICIENTS, contact.RUNTIME_UNITS)),
           RuntimeParameter("object.position_i", "mount_i", 3, "m"))
RUNTIME_PARAMETERS = tuple(r.key for r in RUNTIME)
N_RUNTIME = sum(r.size for r in RUNTIME)
PARAMS = (("attached", 1), ("m_stack_ff", 1), ("m_payload_ff", 1), ("T_ff", 1),
          # the feed-forward force the manipulator's law applies, -(m + m_payload) g_m + m a_base (N, F_m), of the
          # base motion it holds (the ground station's last frame)
          ("ff_law", 3),
          # the run-time physical parameters (``RUNTIME``), one slot each, in the table's order
          *((slot, sum(r.size for r in RUNTIME if r.slot == slot)) for slot in dict.fromkeys(r.slot for r in RUNTIME)))


def _slices(layout):
    out, k = {}, 0
    for name, n in layout:
        out[name] = slice(k, k + n)
        k += n
    return out, k


STATE, _ = _slices(_FIXED_STATE)  # the entries every hand's state has, at these places (``Layout.state``: all)
INPUT, N_INPUT = _slices(INPUTS)
PARAM, N_PARAM = _slices(PARAMS)
RUNTIME_SLICE = slice(PARAM[RUNTIME[0].slot].start, N_PARAM)  # the run-time parameters' part of par


def _value(params: Params, key: str):
    table, name = key.split(".")
    return getattr(getattr(params, table), name)


def sphere_inertia(params: Params, mass=None):
    """Solid sphere about its centre, 2/5 m R^2 (kg*m^2).

    Parameters
    ----------
    params : Params
        The parameter set (``payload.object_mass``, ``object.radius``).
    mass : float or symbol, optional
        The object's mass (kg), ``payload.object_mass`` by default.

    Returns
    -------
    float or symbol
        The object's inertia (kg*m^2).
    """
    m = params.payload.object_mass if mass is None else mass
    return 0.4 * m * params.object.radius ** 2


def physical_values(params: Params) -> np.ndarray:
    """The values of ``RUNTIME`` as the plant's ``par`` takes them (``RUNTIME_SLICE``).

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    numpy.ndarray
        ``N_RUNTIME`` values in the table's order: m_o (kg), k (N/m^n), lambda (s/m), mu (-), the object's
        mount (m, 3).
    """
    return np.concatenate([np.atleast_1d(np.asarray(_value(params, r.key), float)) for r in RUNTIME])


def tick_par(params: Params, attached: float = 1.0, m_stack_ff: float = 0.0, m_payload_ff: float = 0.0,
             T_ff: float = 0.0, ff_law=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The plant's ``par`` (``PARAMS``) with the run-time physical parameters of ``params``.

    Parameters
    ----------
    params : Params
        The parameter set.
    attached : float, default 1
        The clip holds (1) or has let go (0).
    m_stack_ff, m_payload_ff : float, default 0
        The feed-forward masses of the UAV's and the manipulator's loops (kg).
    T_ff : float, default 0
        The tendon's feed-forward tension (N).
    ff_law : 3-vector, default 0
        The manipulator law's feed-forward force (N, F_m).

    Returns
    -------
    numpy.ndarray
        N_PARAM values.
    """
    par = np.zeros(N_PARAM)
    par[PARAM["attached"]], par[PARAM["m_stack_ff"]] = attached, m_stack_ff
    par[PARAM["m_payload_ff"]], par[PARAM["T_ff"]], par[PARAM["ff_law"]] = m_payload_ff, T_ff, ff_law
    par[RUNTIME_SLICE] = physical_values(params)
    return par


def plant_structure(params: Params) -> Params:
    """``params`` as the compiled plant depends on them: the ``RUNTIME_PARAMETERS`` set to the defaults'
    (they come in ``par``), except a frictionless contact, which is another law (``models.contact.
    contact_structure``), and the tables the plant does not read (the gains, the firmware, the supervisor's
    thresholds, the verification's) the defaults'. ``build_plant``'s cache key.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    Params
        The same with the defaults' run-time parameters.
    """
    d = default_params()
    tables: dict = {}
    for r in RUNTIME:
        table, name = r.key.split(".")
        if table != "contact":  # the law's coefficients: contact_structure, which keeps a frictionless law
            tables.setdefault(table, {})[name] = _value(d, r.key)
    return dataclasses.replace(
        params, source="", contact=contact.contact_structure(params.contact),
        **{t: dataclasses.replace(getattr(params, t), **v) for t, v in tables.items()},
        gains=d.gains, firmware=d.firmware, states=d.states, verify=d.verify)


class CasadiOps:
    """The operations the plant is assembled with, on CasADi symbols (the compiled simulation)."""

    const = staticmethod(lambda v: ca.DM(np.asarray(v, float)))
    mtimes, cross, dot, sqrt = (staticmethod(f) for f in (ca.mtimes, ca.cross, ca.dot, ca.sqrt))
    vcat = staticmethod(lambda *a: ca.vertcat(*a))
    rows = staticmethod(lambda *r: ca.vertcat(*[ca.horzcat(*x) for x in r]))


def _quat_R(q, ops=CasadiOps):
    """R_b_i of the quaternion q (normalised inside), assembled with ``ops`` (frames.quat_rotation_rows)."""
    n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]
    return ops.rows(*quat_rotation_rows(q, 2 / n2))


@dataclass(frozen=True)
class Plant:
    """The plant's CasADi Functions: ``rhs(x, u, par) -> (x', out)`` and ``energy(x) -> E``."""

    rhs: ca.Function
    energy: ca.Function
    outputs: tuple  # names and sizes of ``out``
    params: Params


# the plant's outputs: those of every hand (``OUTPUT``), then the contacts' normal forces and penetrations
_FIXED_OUTPUTS = (("p_e_m", 3), ("dp_e_m", 3), ("g_m", 3), ("a_m", 3), ("omega_m", 3), ("domega_m", 3),
                  ("c_o_e", 3), ("f_hand_e", 3), ("tension", 1),
                  ("pull", 1), ("wall_pen", 1), ("p_e_i", 3), ("delta_status", 1), ("M_man_b", 3),
                  ("floor_pen", 5), ("f_floor", 5))
OUTPUT, _ = _slices(_FIXED_OUTPUTS)  # the outputs every hand's plant has, at these places (``Layout.output``: all)


@dataclass(frozen=True)
class Layout:
    """The plant's state and output vectors for one hand: the fixed entries (``STATE``, ``OUTPUT``) and the
    hand's, sized by its joints (one per phalanx) and contacts (one per phalanx and the palm)."""

    n_joints: int
    n_contacts: int
    state: dict      # name -> slice of x
    n_state: int
    output: dict     # name -> slice of out
    n_output: int
    outputs: tuple   # (name, size) of out, in order


@cache
def layout(n_joints: int, n_contacts: int) -> Layout:
    """The state and output layouts of a hand with ``n_joints`` finger joints and ``n_contacts`` contacts.

    Parameters
    ----------
    n_joints : int
        Finger joints (-).
    n_contacts : int
        Hand-object contacts (-).

    Returns
    -------
    Layout
        The slices.
    """
    st = _FIXED_STATE + (("q", n_joints), ("dq", n_joints), ("z_c", 3 * n_contacts))
    outs = _FIXED_OUTPUTS + (("f_n", n_contacts), ("penetration", n_contacts))
    state, n_state = _slices(st)
    output, n_output = _slices(outs)
    return Layout(n_joints, n_contacts, state, n_state, output, n_output, outs)


def layout_for(n_state: int) -> Layout:
    """The layout whose state has ``n_state`` entries: a hand's contacts are its joints and the palm, so the
    size gives the hand (for a state vector or a matrix over it without its parameters at hand).

    Parameters
    ----------
    n_state : int
        The state's entries (-).

    Returns
    -------
    Layout
        The slices.

    Raises
    ------
    ValueError
        No hand has a state of this size.
    """
    fixed = _slices(_FIXED_STATE)[1]
    n_joints, rest = divmod(n_state - fixed - 3, 5)        # q, q' and z_c: 2 n_j + 3 (n_j + 1)
    if rest or n_joints < 1:
        raise ValueError(f"a plant state of {n_state} entries is no hand's ({fixed} + 5 n_joints + 3)")
    return layout(n_joints, n_joints + 1)


def layout_of(params: Params) -> Layout:
    """The plant's layout for ``params``'s hand (``layout``).

    Parameters
    ----------
    params : Params
        The parameter set (``gripper.fingers``).

    Returns
    -------
    Layout
        The slices.
    """
    return layout(gripper.n_joints(params.gripper), gripper.n_contacts(params.gripper))


def subsystem_models(params: Params) -> dict:
    """The SymbolicFunctions the plant is assembled from.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    dict of str to SymbolicFunction
        ``quad``, ``fd``, ``gd``, ``wall``; the contact law's k, lambda and mu an input of ``gd`` and ``wall``
        (``coef``, the plant's ``par``).
    """
    return {"quad": quadrotor.quad_dynamics(params), "fd": delta.delta_forward_dynamics(params),
            "gd": gripper.gripper_dynamics(params, runtime=True),
            "wall": contact.contact_force(params.contact, runtime=True)}


def assemble(params: Params, ops, fns: dict, x, u, par):
    """x' and the plant outputs for state x, inputs u and tick parameters par, with the subsystem
    functions ``fns`` (name -> callable returning the outputs in port order) and the operations ``ops``
    (``CasadiOps``, or ``flyinghand_sym.testing.numpy_ops.NumpyOps`` for the plain-Python baseline).
    Returns (x', out, quantities the energy needs).

    Parameters
    ----------
    params : Params
        The parameter set.
    ops : class
        The arithmetic.
    fns : dict
        The subsystems' functions.
    x, u, par : vectors
        State (``STATE``), inputs (``INPUT``: N, N*m) and tick parameters (``PARAM``).

    Returns
    -------
    tuple
        (x', out (``PLANT_OUTPUTS``), dict of the quantities the energy needs).

    References
    ----------
    Paper (1), (2), (3), (4), (7), (11).
    """
    o = params.object
    g = params.environment.gravity
    P = {k: par[s] for k, s in PARAM.items()}
    m_o, R_o, coef = P["m_object"], o.radius, P["coef"]
    m_grip = params.payload.gripper_mass
    quad, fd, gd, wall = fns["quad"], fns["fd"], fns["gd"], fns["wall"]
    R_m_b = ops.const(rpy_matrix(params.mount.rpy_m_b))
    p_m_b = ops.const(list(params.mount.p_m_b))
    n_w = ops.const(list(o.wall_normal_i))
    mount = P["mount_i"]
    wall_point = mount - R_o * n_w          # the object's back touches the wall at its mount
    t1 = np.cross([0.0, 0.0, 1.0], list(o.wall_normal_i))
    if np.linalg.norm(t1) < 1e-6:
        t1 = np.cross([1.0, 0.0, 0.0], list(o.wall_normal_i))
    t1 = t1 / np.linalg.norm(t1)
    t2 = ops.const(np.cross(list(o.wall_normal_i), t1))
    t1 = ops.const(t1)
    e_z = ops.const([0.0, 0.0, 1.0])
    zero3 = ops.const([0.0, 0.0, 0.0])

    L = layout_of(params)
    X = {k: x[s] for k, s in L.state.items()}
    U = {k: u[s] for k, s in INPUT.items()}
    R_b = _quat_R(X["q_b_i"], ops)
    R_e = ops.mtimes(R_b, R_m_b)
    w_b = X["omega_b"]
    g_m = ops.mtimes(R_e.T, g * e_z)
    # the delta's kinematics and arm force (independent of the base acceleration)
    _, p_e, dp_e, f_act, st = fd(X["theta"], X["dtheta"], U["tau_man"], g_m, zero3, zero3, zero3, m_grip, zero3)
    r_b = p_m_b + ops.mtimes(R_m_b, p_e)
    p_e_i = X["p_b_i"] + ops.mtimes(R_b, r_b)
    v_e_i = X["v_b_i"] + ops.mtimes(R_b, ops.cross(w_b, r_b) + ops.mtimes(R_m_b, dp_e))
    w_e = ops.mtimes(R_m_b.T, w_b)
    # the object relative to the hand, the contacts
    c_e = ops.mtimes(R_e.T, X["p_o_i"] - p_e_i)
    dc_e = ops.mtimes(R_e.T, X["v_o_i"] - v_e_i) - ops.cross(w_e, c_e)
    w_rel = ops.mtimes(R_e.T, X["omega_o_i"]) - w_e
    dds, ddq, tension, pens, f_n, f_obj, M_obj, M_hand, dz_c, p_hand = gd(X["s"], X["ds"], X["q"], X["dq"], U["tau_m"],
                                                                  c_e, dc_e, w_rel, X["z_c"], coef)
    # the UAV under the manipulator's base wrench: -f_act at the effector and the hand's moment
    f_man = -f_act
    M_man = ops.cross(p_e, f_man) + M_hand
    # the floor (z_i = z_floor) under the four landing feet, through the same contact law as the hand's
    z_floor = -params.environment.floor_height
    feet = landing_feet(params)
    F_feet, M_feet_b, dz_f, p_feet, pen_f, fn_f = zero3, zero3, [], 0, [], []
    for k in range(4):
        r_k = ops.const(list(feet[k]))
        p_k = X["p_b_i"] + ops.mtimes(R_b, r_k)
        v_k = X["v_b_i"] + ops.mtimes(R_b, ops.cross(w_b, r_k))
        pen_f.append(p_k[2] - z_floor)
        F_k, dz_k, pw_k, fn_k = _on_floor(ops, wall, pen_f[-1], v_k, X["z_f"][2 * k:2 * k + 2], coef)
        F_feet, p_feet = F_feet + F_k, p_feet + pw_k
        M_feet_b = M_feet_b + ops.cross(r_k - p_m_b, ops.mtimes(R_b.T, F_k))
        dz_f.append(dz_k)
        fn_f.append(fn_k)
    # the floor's wrench on the UAV, at the F_m origin in F_m as the manipulator's
    f_floor_m = ops.mtimes(R_m_b.T, ops.mtimes(R_b.T, F_feet))
    M_floor_m = ops.mtimes(R_m_b.T, M_feet_b)
    f_rot = U["f"][:len(params.quadrotor.rotors)]            # the vehicle's rotors; the other slots unused
    xq = quad(X["p_b_i"], X["v_b_i"], X["q_b_i"], w_b, f_rot, f_man + f_floor_m, M_man + M_floor_m)[0]
    dv_b, dw_b = xq[3:6], xq[10:13]
    a_b = ops.mtimes(R_b.T, dv_b) + ops.cross(dw_b, p_m_b) + ops.cross(w_b, ops.cross(w_b, p_m_b))
    a_m = ops.mtimes(R_m_b.T, a_b)
    dw_m = ops.mtimes(R_m_b.T, dw_b)
    f_ext = -f_obj
    ddth = fd(X["theta"], X["dtheta"], U["tau_man"], g_m, a_m, w_e, dw_m, m_grip, f_ext)[0]
    # the object: gravity, the hand, the wall (Hunt-Crossley with friction), the clip while it holds
    gap = ops.dot(X["p_o_i"] - wall_point, n_w)
    wall_pen = R_o - gap
    v_surf = X["v_o_i"] + ops.cross(X["omega_o_i"], -R_o * n_w)
    f_wall_c, dz_w, p_wall = wall(wall_pen, -ops.dot(X["v_o_i"], n_w),
                                  ops.vcat(ops.dot(v_surf, t1), ops.dot(v_surf, t2)), X["z_w"], coef)
    # fh_contact_force gives the wall's force on the object along (t1, t2, n) for the sliding velocity
    # of the wall over the object, which is -v_surf
    f_wall = f_wall_c[2] * n_w - f_wall_c[0] * t1 - f_wall_c[1] * t2
    f_clip = P["attached"] * (-o.holder_stiffness * (X["p_o_i"] - mount) - o.holder_damping * X["v_o_i"])
    # the object on the floor: its lowest point R_o e_z from the centre
    pen_o = X["p_o_i"][2] + R_o - z_floor
    F_g, dz_g, p_g, fn_g = _on_floor(ops, wall, pen_o, X["v_o_i"] + ops.cross(X["omega_o_i"], R_o * e_z), X["z_g"],
                                     coef)
    F_o = m_o * g * e_z + ops.mtimes(R_e, f_obj) + f_wall + f_clip + F_g
    M_o = ops.mtimes(R_e, M_obj) + ops.cross(-R_o * n_w, f_wall - f_wall_c[2] * n_w) + ops.cross(R_o * e_z, F_g)
    pull = ops.dot(f_clip, -n_w)
    # port work (paper (13) per loop): d_uav = R R_m_b f_man - m_stack_ff g e_z; d_man = f_ext -
    # (m_payload_ff - m_grip) g_m - m_grip a_base + what the law's feed-forward misses of the true one,
    # ff_law - (-(m + m_payload_ff) g_m + m a_base) (the held base motion's, and the kinematic core's sample's);
    # d_grip = T_ff - T
    a_base = delta.base_acceleration(p_e, dp_e, a_m, w_e, dw_m, cross=ops.cross)
    m_d = params.manipulator.mass
    d_uav = ops.mtimes(R_e, f_man) + F_feet - P["m_stack_ff"] * g * e_z
    d_man = (f_ext - (P["m_payload_ff"] - m_grip) * g_m - m_grip * a_base
             + P["ff_law"] + (m_d + P["m_payload_ff"]) * g_m - m_d * a_base)
    rates = {"p_b_i": xq[0:3], "v_b_i": xq[3:6], "q_b_i": xq[6:10], "omega_b": xq[10:13], "theta": X["dtheta"],
             "dtheta": ddth, "s": X["ds"], "ds": dds, "q": X["dq"], "dq": ddq, "p_o_i": X["v_o_i"],
             "v_o_i": F_o / m_o, "omega_o_i": M_o / sphere_inertia(params, m_o), "z_c": dz_c, "z_w": dz_w,
             "z_g": dz_g, "z_f": ops.vcat(*dz_f), "W_uav": ops.dot(X["v_b_i"], d_uav), "W_man": ops.dot(dp_e, d_man),
             "W_grip": X["ds"] * (P["T_ff"] - tension), "W_fric": p_hand + p_wall + p_g + p_feet}
    xdot = ops.vcat(*(rates[k] for k in L.state))
    floor_pen = ops.vcat(pen_o, *pen_f)
    outs = {"p_e_m": p_e, "dp_e_m": dp_e, "g_m": g_m, "a_m": a_m, "omega_m": w_e, "domega_m": dw_m, "c_o_e": c_e,
            "f_n": f_n, "f_hand_e": f_ext, "penetration": pens, "tension": tension, "pull": pull,
            "wall_pen": wall_pen, "p_e_i": p_e_i, "delta_status": st,
            "M_man_b": ops.mtimes(R_m_b, M_man) + ops.cross(p_m_b, ops.mtimes(R_m_b, f_man)), "floor_pen": floor_pen,
            "f_floor": ops.vcat(fn_g, *fn_f)}
    out = ops.vcat(*(outs[k] for k in L.output))
    return xdot, out, {"v_e_i": v_e_i, "p_e_i": p_e_i, "pens": pens, "tension": tension, "wall_pen": wall_pen,
                       "mount": mount, "floor_pen": floor_pen}


def landing_feet(params: Params) -> np.ndarray:
    """The four landing feet in F_b (m): at ``quadrotor.gear_radius`` from the z_b axis, 45 deg between the
    arms, ``quadrotor.gear_depth`` below the c.g.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    numpy.ndarray
        4 x 3 (m).
    """
    qp = params.quadrotor
    a = qp.gear_radius / np.sqrt(2.0)
    return np.array([[a, a, qp.gear_depth], [-a, a, qp.gear_depth], [-a, -a, qp.gear_depth],
                     [a, -a, qp.gear_depth]])


def _on_floor(ops, law, pen, v, z, coef):
    """One body on the floor through the contact law (``fh_contact_force``, the body's side carrying the
    bristle): penetration (m), the contact point's velocity in F_i (m/s), the bristle z (m, along
    x_i, y_i) and the law's coefficients. Returns the floor's force on the body in F_i (N), z', the
    friction's power (W) and f_n."""
    f_c, dz, power = law(pen, v[2], ops.vcat(v[0], v[1]), z, coef)
    # f_c is the body's force on the floor along (x_i, y_i, z_i): the floor pushes back
    return -ops.vcat(f_c[0], f_c[1], f_c[2]), dz, power, f_c[2]


def build_plant(params: Params) -> Plant:
    """The coupled plant as CasADi Functions, cached per ``plant_structure``: the ``RUNTIME_PARAMETERS``
    come in ``par`` (``tick_par``), so every value of them shares one plant.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    Plant
        ``rhs(x, u, par) -> (x', out)`` and ``energy(x, par) -> E`` (J); its ``params`` are the structure's.
    """
    return _build_plant(plant_structure(params))


@cache
def _build_plant(params: Params) -> Plant:
    qp, o = params.quadrotor, params.object
    g = params.environment.gravity
    m_grip = params.payload.gripper_mass

    def wrap(f):
        def call(*a):
            r = f(*a)
            return r if isinstance(r, tuple) else (r,)
        return call

    fns = {k: wrap(to_casadi(sf)) for k, sf in subsystem_models(params).items()}
    L = layout_of(params)
    x, u, par = ca.SX.sym("x", L.n_state), ca.SX.sym("u", N_INPUT), ca.SX.sym("par", N_PARAM)
    xdot, out, q = assemble(params, CasadiOps, fns, x, u, par)
    X = {k: x[s] for k, s in L.state.items()}
    P = {k: par[s] for k, s in PARAM.items()}
    m_o, k_c = P["m_object"], P["coef"][0]
    w_b = X["omega_b"]
    v_e_i, p_e_i, pens, tension, wall_pen, mount, floor_pen = (
        q[k] for k in ("v_e_i", "p_e_i", "pens", "tension", "wall_pen", "mount", "floor_pen"))
    rhs = ca.Function("fh_plant", [x, u, par], [xdot, out], ["x", "u", "par"], ["xdot", "out"], {"cse": True})

    # mechanical energy (J): kinetic, gravity (F_i z down), springs, contacts, the clip
    cp, gp = params.contact, params.gripper
    J_b = ca.diag(ca.DM(list(qp.inertia)))
    m_t = params.manipulator.mass + m_grip
    n_hc = cp.exponent
    E = (0.5 * qp.mass * ca.sumsqr(X["v_b_i"]) + 0.5 * ca.dot(w_b, ca.mtimes(J_b, w_b))
         - qp.mass * g * X["p_b_i"][2]
         + 0.5 * m_t * ca.sumsqr(v_e_i) - m_t * g * p_e_i[2]
         + 0.5 * gp.actuator_mass * X["ds"] ** 2 + 0.5 * gp.phalanx_inertia * ca.sumsqr(X["dq"])
         + 0.5 * m_o * ca.sumsqr(X["v_o_i"]) + 0.5 * sphere_inertia(params, m_o) * ca.sumsqr(X["omega_o_i"])
         - m_o * g * X["p_o_i"][2]
         + 0.5 * ca.dot(ca.DM(gripper.joint_springs(gp)), X["q"] ** 2)
         + 0.5 * tension ** 2 / gp.tendon_stiffness
         + k_c / (n_hc + 1) * (ca.sum1(ca.fmax(pens, 0) ** (n_hc + 1)) + ca.fmax(wall_pen, 0) ** (n_hc + 1)
                                        + ca.sum1(ca.fmax(floor_pen, 0) ** (n_hc + 1)))
         + P["attached"] * 0.5 * o.holder_stiffness * ca.sumsqr(X["p_o_i"] - mount)
         + contact.bristle_energy(cp, ca.sumsqr(X["z_c"]) + ca.sumsqr(X["z_w"]) + ca.sumsqr(X["z_g"])
                                  + ca.sumsqr(X["z_f"])))
    energy = ca.Function("fh_plant_energy", [x, par], [E], ["x", "par"], ["E"])
    return Plant(rhs, energy, L.outputs, params)
