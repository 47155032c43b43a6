"""The closed grasp in MuJoCo beside ours: the steady squeeze and the frictionless pull-off.

The hand alone (the palm fixed, gravity off, as ``numeric.grasp.close_on_object`` takes it): its fingers
(``[[gripper.fingers]]``), a hinge per phalanx (about u_k x e_z, closing positive, at the finger bases
r_b u_k and between the phalanges), capsules of ``gripper.phalanx_radius`` along the phalanges, the palm a
disc of radius r_b whose face is z_e = 0, the object a sphere held at c_o. Each joint carries its return
spring and the tendon's torque r_j T / N over the N fingers (the whiffletree's equal split;
``qfrc_applied``), so that MuJoCo finds its own rest of the fingers against the object.

The contact models differ:

- ours is Hunt-Crossley, f_n = k d^n (n = ``contact.exponent``); MuJoCo's is a soft constraint whose force
  at rest is f = K d / ((1 - imp) A) (``efc_KBIP``: k = K / imp^2, a_ref = -k imp r, R = (1 - imp) A / imp;
  MuJoCo's ``solref`` (-K, -B), ``solimp`` imp): linear in d, and scaled by the inverse of A, the
  contact's effective inverse mass in its normal (``efc_diagA``), so one ``solref`` is a different
  stiffness on each phalanx. "Matched stiffness" here: each contact's K set so that its slope
  K / ((1 - imp) A) is our law's secant k d^(n-1) at our squeeze (A of MuJoCo's own pose); then a
  difference left is the laws' shapes (linear against d^n) and the engines' geometry and statics.
- the squeeze is frictionless in both (``condim`` 1): our statics has no friction (a closed grasp at rest
  needs none), and MuJoCo's soft friction cone creeps where our elastoplastic bristles stick, so friction
  is not compared.
- the pull-off: the object moved out of the hand along +z_e step by step, the fingers resting at each
  step; the pull that holds it there is -(the hand's force on it)_z, and the pull-off force the largest
  pull along the way (beyond it no rest exists and the object leaves), frictionless in both.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from ..models.gripper import contact_names, hand_shape, joint_pulleys, n_contacts
from ..numeric.grasp import close_on_object, default_grasp
from ..params import Params
from .compare import load_model, require_mujoco

IMPEDANCE = 0.9  # MuJoCo's solimp (constant): the share of the reference acceleration a contact takes
STEP = 1e-4  # s
SETTLE = 0.6  # s: the fingers' rest (their slowest mode, I / b = 10 ms with the defaults)
PHALANX_MASS = 1e-3  # kg at each phalanx's middle (ours neglects the fingers' masses: statics does not see it)


def pairs(params: Params) -> tuple:
    """The hand's contact geoms in our contacts' order (``models.gripper.contact_names``).

    Parameters
    ----------
    params : Params
        The parameter set (``gripper.fingers``).

    Returns
    -------
    tuple of str
        Finger k's phalanx i is ``ph{k}_{i}`` (from 0), then ``palm``.
    """
    return tuple(f"ph{k}_{i}" for k, f in enumerate(hand_shape(params.gripper)) for i in range(f.n)) + ("palm",)


def _v(x) -> str:
    return " ".join(f"{float(c):.12g}" for c in x)


def grasp_mjcf(params: Params, c_o, stiffness, damping=None) -> str:
    """The hand and the object held at ``c_o`` as MJCF, a contact pair per phalanx and the palm with the given K.

    Parameters
    ----------
    params : Params
        The parameter set (``gripper``, ``object.radius``).
    c_o : 3-vector
        The object's centre in F_e (m).
    stiffness : sequence
        Each pair's K (MuJoCo's ``solref[0] = -K``; acceleration per metre of the reference), in ``pairs``'s order.
    damping : sequence, optional
        Each pair's B (``solref[1] = -B``): critical on the reference by default, 2 sqrt(K imp).

    Returns
    -------
    str
        The MJCF text (the object is a mocap body: ``data.mocap_pos`` moves it).
    """
    gp = params.gripper
    K = np.maximum(np.asarray(stiffness, float), 1e-9)
    B = 2 * np.sqrt(K * IMPEDANCE) if damping is None else np.asarray(damping, float)
    root = ET.Element("mujoco", model="flying_hand_grasp")
    ET.SubElement(root, "option", timestep=f"{STEP:g}", gravity="0 0 0", integrator="implicitfast")
    world = ET.SubElement(root, "worldbody")
    h = 0.002
    ET.SubElement(world, "geom", name="palm", type="cylinder", size=f"{gp.finger_base_radius:.12g} {h:g}",
                  pos=_v([0, 0, -h]), contype="0", conaffinity="0")
    ball = ET.SubElement(world, "body", name="object", pos=_v(c_o), mocap="true")
    ET.SubElement(ball, "geom", name="object", type="sphere", size=f"{params.object.radius:.12g}",
                  contype="0", conaffinity="0")
    # the phalanges: their inertia about their joints (ours), a small mass at each phalanx's middle (MuJoCo's
    # soft contacts scale with the bodies' inverse weights at their centres of mass: a body whose mass sat on
    # its fixed joint would have none there, and its contacts would be rigid whatever their solref)
    def inertial(body, length):
        i_c = gp.phalanx_inertia - PHALANX_MASS * (length / 2) ** 2
        ET.SubElement(body, "inertial", pos=_v([0, 0, length / 2]), mass=f"{PHALANX_MASS:g}",
                      diaginertia=f"{i_c:.12g} {i_c:.12g} {i_c:.12g}")
    for k, f in enumerate(hand_shape(gp)):
        u = np.array(f.u, dtype=float)
        axis = np.cross(u, [0.0, 0.0, 1.0])
        parent, pos = world, gp.finger_base_radius * u
        for i in range(f.n):
            body = ET.SubElement(parent, "body", name=f"phalanx{k}_{i}", pos=_v(pos))
            inertial(body, f.lengths[i])
            ET.SubElement(body, "joint", name=f"q{k}_{i}", type="hinge", axis=_v(axis),
                          stiffness=f"{f.springs[i]:.12g}", damping=f"{gp.joint_damping:.12g}")
            ET.SubElement(body, "geom", name=f"ph{k}_{i}", type="capsule", fromto=_v([0, 0, 0, 0, 0, f.lengths[i]]),
                          size=f"{gp.phalanx_radius:.12g}", contype="0", conaffinity="0")
            parent, pos = body, [0, 0, f.lengths[i]]
    contact = ET.SubElement(root, "contact")
    for i, g in enumerate(pairs(params)):
        ET.SubElement(contact, "pair", geom1=g, geom2="object", condim="1",
                      solref=f"{-K[i]:.12g} {-B[i]:.12g}", solimp=f"{IMPEDANCE:g} {IMPEDANCE:g} 0.001 0.5 2")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


class GraspModel:
    """The grasp in MuJoCo (``grasp_mjcf``): rest of the fingers under a tension, the contacts read by pair."""

    def __init__(self, params: Params, c_o, stiffness):
        mujoco = require_mujoco()
        self.mujoco, self.params = mujoco, params
        self.m = load_model(grasp_mjcf(params, c_o, stiffness), params)
        self.d = mujoco.MjData(self.m)
        self.pair_of = {mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_GEOM, g): i
                        for i, g in enumerate(pairs(params))}
        self.nc = n_contacts(params.gripper)

    def torques(self, tension: float) -> np.ndarray:
        """The tendon's joint torques r_j T / N (N*m, N the fingers), in qpos order (finger by finger,
        proximal first: our joints' order)."""
        return np.array(joint_pulleys(self.params.gripper)) * tension / len(self.params.gripper.fingers)

    def rest(self, tension: float, c_o=None, seconds: float = SETTLE) -> dict:
        """Let the fingers come to rest under ``tension`` (N) with the object at ``c_o`` (m, F_e).

        Parameters
        ----------
        tension : float
            The tendon's tension (N).
        c_o : 3-vector, optional
            The object's centre (m), the model's by default.
        seconds : float
            Simulated time (s).

        Returns
        -------
        dict
            ``q`` (rad, per joint), ``penetration`` (m, per contact, 0 where apart), ``f_n`` (N), ``f_obj`` (N,
            the hand's force on the object in F_e), ``A`` (1/kg: ``efc_diagA`` of each contact's normal, nan
            where apart), ``speed`` (rad/s, the largest joint rate at the end).
        """
        mj, m, d = self.mujoco, self.m, self.d
        if c_o is not None:
            d.mocap_pos[0] = c_o
        d.qfrc_applied[:] = self.torques(tension)
        for _ in range(int(round(seconds / m.opt.timestep))):
            mj.mj_step(m, d)
        mj.mj_forward(m, d)
        pen, fn, A = np.zeros(self.nc), np.zeros(self.nc), np.full(self.nc, np.nan)
        f_obj = np.zeros(3)
        out = np.zeros(6)
        obj = mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, "object")
        for j in range(d.ncon):
            c = d.contact[j]
            if c.efc_address < 0:          # found by the collision, not active (apart, or touching at 0)
                continue
            hand = c.geom1 if c.geom2 == obj else c.geom2
            i = self.pair_of[hand]
            mj.mj_contactForce(m, d, j, out)
            frame = np.asarray(c.frame).reshape(3, 3)     # row 0: the normal, from geom1 to geom2
            towards_object = 1.0 if c.geom2 == obj else -1.0
            pen[i], fn[i] = max(-c.dist, 0.0), out[0]
            f_obj += towards_object * out[0] * frame[0]
            A[i] = d.efc_diagA[c.efc_address]
        return {"q": d.qpos.copy(), "penetration": pen, "f_n": fn, "f_obj": f_obj, "A": A,
                "speed": float(np.max(np.abs(d.qvel)))}


def matched_stiffness(params: Params, penetration, A) -> np.ndarray:
    """Each contact's MuJoCo K whose slope at rest, K / ((1 - imp) A), is our law's secant k d^(n-1) at
    penetration d (the mean of the loaded contacts' where a contact is apart or A unknown).

    Parameters
    ----------
    params : Params
        The parameter set (``contact``).
    penetration : sequence
        Our penetrations (m), one per contact.
    A : sequence
        MuJoCo's ``efc_diagA`` of each contact (1/kg).

    Returns
    -------
    numpy.ndarray
        K per contact (MuJoCo's acceleration per metre).
    """
    c = params.contact
    d = np.asarray(penetration, float)
    A = np.asarray(A, float)
    secant = np.where(d > 0, c.stiffness * np.maximum(d, 1e-300) ** (c.exponent - 1), np.nan)
    K = secant * (1 - IMPEDANCE) * A
    fill = np.nanmean(K)
    return np.where(np.isfinite(K), K, fill)


def squeeze_check(params: Params, pull_steps: int = 24, pull_span: float | None = None) -> dict:
    """The steady squeeze and the frictionless pull-off, ours (``default_grasp``, ``close_on_object``)
    against MuJoCo's at matched stiffness (see the module's text).

    Parameters
    ----------
    params : Params
        The parameter set.
    pull_steps : int, default 24
        Steps of the pull, the object moved out along +z_e.
    pull_span : float, optional
        How far it is moved (m), the object's radius by default.

    Returns
    -------
    dict
        ``squeeze``: per contact ours and MuJoCo's penetration (m) and normal force (N), the joint angles
        (rad), MuJoCo's A and K; ``pull``: z (m), ours and MuJoCo's pull (N) at each step, and MuJoCo's with
        its K matched again at each step's load (the laws' shapes taken away); ``pull_off_N``:
        ours and MuJoCo's largest pull (N); ``tension_N``, ``impedance``.
    """
    T = params.gripper.closing_tension
    g = default_grasp(params)
    cl = g["closing"]
    c0 = np.array([0.0, 0.0, params.object.radius])
    # MuJoCo's A at our pose (the fingers set at our q), then the matched K, then MuJoCo's own rest
    nc = n_contacts(params.gripper)
    probe = GraspModel(params, c0, np.ones(nc))
    probe.d.qpos[:] = cl["q"]
    first = probe.rest(T, seconds=0.0)
    K = matched_stiffness(params, cl["penetration"], first["A"])
    mj = GraspModel(params, c0, K)
    rest = mj.rest(T)         # from the open hand: MuJoCo closes the fingers itself
    # one solref for every pair (the mean K): MuJoCo's slope then follows each contact's inverse weight
    uniform = GraspModel(params, c0, np.full(nc, float(np.mean(K[:-1])))).rest(T)
    squeeze = {"contacts": contact_names(params.gripper), "ours_penetration_m": cl["penetration"].tolist(),
               "mujoco_penetration_m": rest["penetration"].tolist(), "ours_f_n_N": g["normal_forces"].tolist(),
               "mujoco_f_n_N": rest["f_n"].tolist(), "ours_q_rad": cl["q"].tolist(),
               "mujoco_q_rad": rest["q"].tolist(), "mujoco_A_per_kg": first["A"].tolist(), "mujoco_K": K.tolist(),
               "mujoco_joint_speed_rad_s": rest["speed"], "uniform_K": float(np.mean(K[:-1])),
               "uniform_penetration_m": uniform["penetration"].tolist(), "uniform_f_n_N": uniform["f_n"].tolist()}
    span = params.object.radius if pull_span is None else pull_span
    zs = c0[2] + np.linspace(0.0, span, pull_steps + 1)
    ours, theirs, rematched = [], [], []
    q = cl["q"]
    cp = params.contact
    for z in zs:
        c = np.array([0.0, 0.0, z])
        o = close_on_object(params, T, c, q0=q, steps=4)
        q = o["q"]
        fn = cp.stiffness * np.maximum(o["penetration"], 0) ** cp.exponent
        ours.append(-float(np.sum(fn * o["n_contact"].reshape(nc, 3)[:, 2])))
        theirs.append(-float(mj.rest(T, c_o=c, seconds=0.1)["f_obj"][2]))
        # the laws' shapes taken away: MuJoCo's K matched to our secant at this step's own load
        again = GraspModel(params, c, matched_stiffness(params, o["penetration"], first["A"]))
        again.d.qpos[:] = mj.d.qpos
        rematched.append(-float(again.rest(T, seconds=0.1)["f_obj"][2]))
    return {"tension_N": T, "impedance": IMPEDANCE, "squeeze": squeeze,
            "pull": {"z_m": zs.tolist(), "ours_N": ours, "mujoco_N": theirs, "mujoco_rematched_N": rematched},
            "pull_off_N": {"ours": max(ours), "mujoco": max(theirs)}}


def markdown(result: dict) -> str:
    """``squeeze_check``'s result as Markdown: the squeeze per contact, the pull-off, the models' differences.

    Parameters
    ----------
    result : dict
        ``squeeze_check``'s result.

    Returns
    -------
    str
        Markdown.
    """
    s = result["squeeze"]
    lines = [f"The closed grasp at {result['tension_N']:g} N of tendon tension, the palm fixed and the object held "
             "at its grasp point, frictionless; MuJoCo closes the fingers from the open hand to its own rest "
             f"(joint rates {s['mujoco_joint_speed_rad_s']:.1e} rad/s at the end), each pair's K matched to our "
             "law's secant (see below):", "",
             "| contact | penetration ours (mm) | MuJoCo (mm) | normal force ours (N) | MuJoCo (N) | "
             "MuJoCo, one K for all: penetration (mm), force (N) |", "|---|---|---|---|---|---|"]
    for i, name in enumerate(s["contacts"]):
        lines.append(f"| {name} | {1e3 * s['ours_penetration_m'][i]:.5f} | {1e3 * s['mujoco_penetration_m'][i]:.5f} | "
                     f"{s['ours_f_n_N'][i]:.5f} | {s['mujoco_f_n_N'][i]:.5f} | "
                     f"{1e3 * s['uniform_penetration_m'][i]:.5f}, {s['uniform_f_n_N'][i]:.5f} |")
    dq = float(np.max(np.abs(np.subtract(s["ours_q_rad"], s["mujoco_q_rad"]))))
    po, pl = result["pull_off_N"], result["pull"]
    again = float(np.max(np.abs(np.subtract(pl["mujoco_rematched_N"], pl["ours_N"]))))
    once = float(np.max(np.abs(np.subtract(pl["mujoco_N"], pl["ours_N"]))))
    lines += ["", f"Joint angles: at most {dq:.1e} rad apart. Frictionless pull-off (the object moved out of the hand "
              f"along +z_e over {1e3 * (result['pull']['z_m'][-1] - result['pull']['z_m'][0]):g} mm, the fingers "
              f"resting at each step): ours {po['ours']:.3f} N, MuJoCo {po['mujoco']:.3f} N "
              f"({100 * (po['mujoco'] / po['ours'] - 1):+.2f} %); along the pull the two differ by at most "
              f"{once:.2e} N, and by {again:.2e} N with MuJoCo's K matched again at each step's load: the "
              "difference is the laws' shapes.", "",
              "The models' differences: ours is Hunt-Crossley, f = k d^n; MuJoCo's contact is a soft constraint, at "
              "rest f = K d / ((1 - imp) A) with A its approximation of the contact's inverse mass from the bodies' "
              f"weights (here {s['mujoco_A_per_kg'][0]:.3g} 1/kg on a proximal phalanx, "
              f"{s['mujoco_A_per_kg'][1]:.3g} on a distal one): linear in d, and one solref is a different "
              "stiffness on each body (the last column). Matched at our squeeze's load, the two rest at the same "
              "pose with the same forces; along the pull the loads change, and the laws' shapes (d^n against d) "
              "give the pull-off's difference. Friction is not compared: our elastoplastic contacts stick below "
              "breakaway, MuJoCo's soft cone creeps."]
    return "\n".join(lines) + "\n"


def pull_plot(result: dict) -> bytes:
    """The pull that holds the object at each step out of the hand, ours and MuJoCo's (PNG).

    Parameters
    ----------
    result : dict
        ``squeeze_check``'s result.

    Returns
    -------
    bytes
        PNG.
    """
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = result["pull"]
    z = 1e3 * (np.asarray(p["z_m"]) - p["z_m"][0])
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=110)
    ax.plot(z, p["ours_N"], "o-", label="ours (Hunt-Crossley)")
    ax.plot(z, p["mujoco_N"], "s--", label="MuJoCo (soft contact, K matched at the squeeze)")
    ax.plot(z, p["mujoco_rematched_N"], "x:", label="MuJoCo, K matched again at each step's load")
    ax.set_xlabel("object moved out of the hand along +z_e (mm)")
    ax.set_ylabel("pull holding it there (N)")
    ax.set_title(f"Frictionless pull-off at {result['tension_N']:g} N tendon tension: ours "
                 f"{result['pull_off_N']['ours']:.2f} N, MuJoCo {result['pull_off_N']['mujoco']:.2f} N", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()
