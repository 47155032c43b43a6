"""The MJCF model of the flying hand, written from the same parameters as our models.

Bodies (MuJoCo's world is F_i: x north, y east, z down, so gravity is +z):

- ``uav``: a free body, ``quadrotor.mass`` and the diagonal ``quadrotor.inertia`` at its c.g.; a site
  at each rotor of ``quadrotor.rotors`` (``models.quadrotor.rotor_geometry``: f_i along its axis a_i at
  p_i, its reaction torque m_i f_i a_i), each a ``motor`` actuator with gear (a_i, m_i a_i): the rotor
  thrust in N (for the paper's '+', (0, 0, -1, 0, 0, s_i c)). The rotors' gyroscopic moment of model (1)
  has no MuJoCo element: ``compare`` applies it to the body (``xfrc_applied``) from the thrusts and the
  body rate.
- ``mount``: F_m on the UAV at ``mount.p_m_b``, ``mount.rpy_m_b``.
- the delta: per arm k a shoulder hinge at R u_k about u_k x e_z (our theta_k: the XML's pose is the home
  pose, the hinge's ``ref`` its angle there, so MuJoCo's joint position is theta_k), an upper arm of length
  L_u, a ball joint at the elbow and a forearm of length L_f; the arms carry ``arm_mass`` each (our model's
  arms are massless: MuJoCo needs a positive mass, ``compare`` shows the difference shrink with it). The
  effector is a body on three slide joints along F_m's axes (the parallelograms keep its orientation), with
  the lumped ``manipulator.mass`` + ``payload.gripper_mass`` at its centre; each forearm's end is held to the
  effector at r u_k by a ``connect`` equality (MuJoCo's soft constraint, ``solref``), the loop closure.
  Each shoulder has a ``motor`` actuator: the joint torque in N*m.
- the gripper's palm as geometry on the effector (the fingers are ``mjcf.squeeze``'s hand; their mass is the
  lumped one, as ours),
  the object (a solid sphere of ``payload.object_mass`` on a free joint, held to its mount by a ``weld``,
  the clip) and the wall (a static box behind it).

Contacts are enabled between the hand's geometry and the object only when asked (``contacts=True``).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from ..frames import rpy_matrix
from ..models import delta as dm
from ..models.quadrotor import rotor_geometry, rotor_reach
from ..numeric.workspace import Delta
from ..params import Params

ARM_MASS = 1e-4  # kg, each upper arm and forearm (ours: massless; compare shows the difference shrink with it)
SOLREF = (5e-5, 1.0)  # the loop closure's time constant (s, twice the step) and damping ratio (MuJoCo's solref)
TIMESTEP = 2.5e-5  # s
SOLIMP = "0.9999 0.9999 0.001"  # the loop closure's impedance: the stiffest MuJoCo allows


@dataclass(frozen=True)
class Exported:
    """An MJCF model and what it was written from.

    Attributes
    ----------
    xml : str
        The MJCF text.
    theta_home : numpy.ndarray
        The joint angles of the pose written (rad): the hinges' ``ref``.
    p_home : numpy.ndarray
        The effector's position there (m, F_m).
    rotors : numpy.ndarray
        The rotors' centres in F_b (m), N x 3.
    arm_mass : float
        Each arm link's mass (kg).
    """
    xml: str
    theta_home: np.ndarray
    p_home: np.ndarray
    rotors: np.ndarray
    arm_mass: float


def _quat(R: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of a rotation matrix."""
    R = np.asarray(R, float)
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    q = np.array([w, x, y, z])
    return q / np.linalg.norm(q)


def arm_vectors() -> list[np.ndarray]:
    """The arms' directions u_k in F_m (``models.delta.arm_directions``) as arrays.

    Returns
    -------
    list of 3 numpy.ndarray
        Unit vectors.
    """
    return [np.array([float(c) for c in v]) for v in dm.arm_directions()]


def rotation(axis, angle: float) -> np.ndarray:
    """The rotation by angle (rad) about axis (Rodrigues).

    Parameters
    ----------
    axis : 3-vector
        The axis (normalised inside).
    angle : float
        rad.

    Returns
    -------
    numpy.ndarray
        3 x 3.
    """
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _v(x) -> str:
    return " ".join(f"{float(e):.12g}" for e in np.ravel(x))


def rotor_layout(params: Params) -> tuple[np.ndarray, np.ndarray]:
    """The rotors' positions in F_b and their actuators' gears, from ``models.quadrotor.rotor_geometry``.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The rotors' centres (m, N x 3) and, per rotor, the wrench of a newton of its thrust at its site in
        F_b's orientation: the force along its axis and its reaction torque (N and N*m per N, N x 6).
    """
    g = rotor_geometry(params.quadrotor)
    a = g["axis"]
    gear = np.hstack([a, g["moment"][:, None] * a]) + 0.0     # + 0.0: no negative zeros in the text
    return g["position"] + 0.0, gear


def write_mjcf(params: Params, start_p=(0.0, 0.0, -1.0), yaw: float = 0.0, arm_mass: float = ARM_MASS,
               solref=SOLREF, timestep: float = TIMESTEP, contacts: bool = False) -> Exported:
    """The flying hand as MJCF (see the module's text).

    Parameters
    ----------
    params : Params
        The parameter set.
    start_p : sequence of 3, default (0, 0, -1)
        The UAV's position in F_i (m, z down).
    yaw : float, default 0
        Its yaw (rad).
    arm_mass : float, default ARM_MASS
        Each arm link's mass (kg).
    solref : (float, float), default SOLREF
        The loop closure's MuJoCo solref: time constant (s) and damping ratio.
    timestep : float, default TIMESTEP
        MuJoCo's step (s).
    contacts : bool, default False
        The hand's and the object's contacts on.

    Returns
    -------
    Exported
        The text and the pose it was written at.

    References
    ----------
    Paper (1), (2), (7).
    """
    d, q, pl = params.manipulator, params.quadrotor, params.payload
    if not arm_mass > 0:
        raise ValueError(f"arm_mass = {arm_mass!r}: MuJoCo needs a positive mass (kg)")
    u = arm_vectors()
    e_z = np.array([0.0, 0.0, 1.0])
    p_home = np.array(d.home, float)
    th = np.asarray(Delta(d).ik(d.home), float)
    xyz, gears = rotor_layout(params)
    root = ET.Element("mujoco", model="flying_hand")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    opt = ET.SubElement(root, "option", timestep=f"{timestep:g}", gravity=_v([0, 0, params.environment.gravity]),
                        integrator="RK4")
    flag = ET.SubElement(opt, "flag", energy="enable")
    if not contacts:
        flag.set("contact", "disable")
    ET.SubElement(root, "size", memory="10M")
    world = ET.SubElement(root, "worldbody")
    # the wall and the object on its clip
    o = params.object
    n_w = np.asarray(o.wall_normal_i, float)
    R_o = o.radius
    mount_o = np.asarray(o.position_i, float)
    wall_c = mount_o - (R_o + 0.01) * n_w
    wall = ET.SubElement(world, "body", name="wall", pos=_v(wall_c), quat=_v(_quat(_frame_of_normal(n_w))))
    ET.SubElement(wall, "geom", name="wall", type="box", size="0.5 0.5 0.01", mass="0", rgba="0.7 0.7 0.7 1")
    obj = ET.SubElement(world, "body", name="object", pos=_v(mount_o))
    ET.SubElement(obj, "freejoint", name="object")
    I_o = 0.4 * pl.object_mass * R_o ** 2
    ET.SubElement(obj, "inertial", pos="0 0 0", mass=f"{pl.object_mass:.12g}", diaginertia=_v([I_o] * 3))
    ET.SubElement(obj, "geom", name="object", type="sphere", size=f"{R_o:.12g}", rgba="0.9 0.5 0.1 1",
                  contype="2", conaffinity="1")
    # the UAV
    c, s = math.cos(yaw / 2), math.sin(yaw / 2)
    uav = ET.SubElement(world, "body", name="uav", pos=_v(start_p), quat=_v([c, 0, 0, s]))
    ET.SubElement(uav, "freejoint", name="uav")
    ET.SubElement(uav, "inertial", pos="0 0 0", mass=f"{q.mass:.12g}", diaginertia=_v(q.inertia))
    ET.SubElement(uav, "geom", name="frame", type="box", size=_v([rotor_reach(q), 0.02, 0.01]),
                  contype="0", conaffinity="0", rgba="0.2 0.2 0.2 1")
    for i in range(len(xyz)):
        ET.SubElement(uav, "site", name=f"rotor{i + 1}", pos=_v(xyz[i]), size="0.02")
    R_m_b = rpy_matrix(params.mount.rpy_m_b)
    mount = ET.SubElement(uav, "body", name="mount", pos=_v(params.mount.p_m_b), quat=_v(_quat(R_m_b)))
    ET.SubElement(mount, "inertial", pos="0 0 0", mass=f"{arm_mass:.12g}", diaginertia=_v([arm_mass * 1e-4] * 3))
    eff = ET.SubElement(mount, "body", name="effector", pos=_v(p_home))
    for axis, name in zip(np.eye(3), "xyz"):
        ET.SubElement(eff, "joint", name=f"p_{name}", type="slide", axis=_v(axis),
                      ref=f"{p_home['xyz'.index(name)]:.12g}")
    m_e = d.mass + pl.gripper_mass
    ET.SubElement(eff, "inertial", pos="0 0 0", mass=f"{m_e:.12g}", diaginertia=_v([m_e * 1e-8] * 3))
    ET.SubElement(eff, "geom", name="palm", type="cylinder", size=f"{d.effector_radius:.12g} 0.005",
                  contype="1", conaffinity="2", mass="0", rgba="0.3 0.3 0.8 1")
    equality = ET.SubElement(root, "equality")
    I_arm = arm_mass * 1e-4
    for k in range(3):
        axis = np.cross(u[k], e_z)
        R_t = rotation(axis, th[k])
        shoulder = d.base_radius * u[k]
        elbow = R_t @ (d.upper_arm * u[k])                      # from the shoulder, at home
        attach = p_home + d.effector_radius * u[k]
        n_k = (attach - (shoulder + elbow)) / d.forearm
        up = ET.SubElement(mount, "body", name=f"upper{k + 1}", pos=_v(shoulder))
        ET.SubElement(up, "joint", name=f"theta{k + 1}", type="hinge", axis=_v(axis), ref=f"{th[k]:.12g}",
                      range=f"{d.theta_min - 0.5:.6g} {d.theta_max + 0.5:.6g}", limited="false")
        ET.SubElement(up, "inertial", pos=_v(elbow / 2), mass=f"{arm_mass:.12g}", diaginertia=_v([I_arm] * 3))
        ET.SubElement(up, "geom", type="capsule", fromto=_v(np.r_[np.zeros(3), elbow]), size="0.004",
                      contype="0", conaffinity="0", mass="0", rgba="0.8 0.8 0.8 1")
        fore = ET.SubElement(up, "body", name=f"fore{k + 1}", pos=_v(elbow))
        ET.SubElement(fore, "joint", name=f"elbow{k + 1}", type="ball")
        ET.SubElement(fore, "inertial", pos=_v(n_k * d.forearm / 2), mass=f"{arm_mass:.12g}",
                      diaginertia=_v([I_arm] * 3))
        ET.SubElement(fore, "geom", type="capsule", fromto=_v(np.r_[np.zeros(3), n_k * d.forearm]), size="0.003",
                      contype="0", conaffinity="0", mass="0", rgba="0.8 0.8 0.8 1")
        ET.SubElement(fore, "site", name=f"fore_end{k + 1}", pos=_v(n_k * d.forearm), size="0.003")
        ET.SubElement(eff, "site", name=f"attach{k + 1}", pos=_v(d.effector_radius * u[k]), size="0.003")
        ET.SubElement(equality, "connect", name=f"loop{k + 1}", site1=f"fore_end{k + 1}", site2=f"attach{k + 1}",
                      solref=_v(solref), solimp=SOLIMP)
    ET.SubElement(equality, "weld", name="clip", body1="object", solref="0.002 1")
    act = ET.SubElement(root, "actuator")
    for i in range(len(xyz)):
        ET.SubElement(act, "motor", name=f"f{i + 1}", site=f"rotor{i + 1}", gear=_v(gears[i]))
    for k in range(3):
        ET.SubElement(act, "motor", name=f"tau{k + 1}", joint=f"theta{k + 1}", gear="1")
    ET.indent(root)
    head = ("<!-- flyinghand_sym: the flying hand as MJCF, written from the parameters "
            f"({params.source}); regenerate with `flyinghand export-mjcf` rather than edit. -->\n")
    return Exported(head + ET.tostring(root, encoding="unicode") + "\n", th, p_home, xyz, arm_mass)


def _frame_of_normal(n) -> np.ndarray:
    """A rotation whose z axis is n."""
    n = np.asarray(n, float) / np.linalg.norm(n)
    t = np.cross([0.0, 0.0, 1.0], n)
    if np.linalg.norm(t) < 1e-6:
        t = np.cross([1.0, 0.0, 0.0], n)
    t /= np.linalg.norm(t)
    return np.column_stack([t, np.cross(n, t), n])
