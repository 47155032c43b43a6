"""Our compiled plant and MuJoCo side by side, contacts off (``write_mjcf``'s model).

The free-flying hand under recorded (or random smooth) rotor thrusts and joint torques has no feedback: its
flight is unstable (the UAV's attitude, the offset manipulator and the arms under constant torques diverge
at some 10 to 20 1/s), so two integrations of the same flight part ways from their rounding within a
second. The engines are therefore compared tick by tick: at every tick of the flight MuJoCo is put in our
plant's state (the UAV's pose and rates, the joint angles and rates, the effector's position and rate from
our FK, the forearms' ball joints from the loop closure), run through the tick with the same inputs, and
its state compared with ours at the tick's end; the local errors summed over the flight bound what a
neutrally stable flight would accumulate. The open-loop flights are compared too, over their first
``open_loop_s``, with the divergence rate of each.

Where the models differ: MuJoCo's arm links have a mass (``arm_mass``; ours are massless) and its loop
closure is a soft constraint (``SOLREF``, ``SOLIMP``); the differences they make shrink with the arm mass
(``cross_check``'s ``arm_masses``). The rotors' gyroscopic moment of model (1) has no MuJoCo element and is
applied to the UAV body each MuJoCo step from the thrusts and the body rate (``xfrc_applied``).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..extras import ExtraMissing, require
from ..frames import rpy_matrix
from ..models.quadrotor import ROTOR_SLOTS, rotor_geometry
from ..params import ParameterError, Params
from ..sim.integrators import initial_state, integrator
from ..sim.plant import OUTPUT, STATE, build_plant, tick_par
from . import model as mjm

MujocoMissing = ExtraMissing  # the MuJoCo package is not installed: exit 2


def require_mujoco():
    """The ``mujoco`` module, or ExtraMissing naming what to install.

    Returns
    -------
    module
        ``mujoco``.
    """
    return require("mujoco", "the MuJoCo cross-check")


# the parameters that decide each body of the written model (``model.write_mjcf``), for MuJoCo's refusals
BODY_KEYS = (("object", ("payload.object_mass", "object.radius")), ("uav", ("quadrotor.mass", "quadrotor.inertia")),
             ("effector", ("manipulator.mass", "payload.gripper_mass")), ("upper", ("manipulator.upper_arm",)),
             ("fore", ("manipulator.forearm",)))


def _shown(params: Params, key: str) -> str:
    import dataclasses

    table, name = key.split(".")
    t = getattr(params, table)
    unit = next(f.metadata.get("unit", "") for f in dataclasses.fields(t) if f.name == name)
    v = getattr(t, name)
    v = "[" + ", ".join(f"{x:g}" for x in v) + "]" if isinstance(v, tuple | list) else f"{v:g}"
    return f"{key} = {v} {unit}".rstrip()


def load_model(xml: str, params: Params | None = None):
    """MuJoCo's model of ``xml``, or one line naming what MuJoCo refuses and the parameters behind the element
    with their values (ParameterError, exit 2) where MuJoCo raises ValueError (a mass below its mjMINVAL, an
    inertia that breaks the triangle inequality).

    Parameters
    ----------
    xml : str
        The MJCF.
    params : Params, optional
        The parameters it was written from (their values are named).

    Returns
    -------
    mujoco.MjModel
        The model.
    """
    import re

    mujoco = require_mujoco()
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as e:
        why = re.sub(r"^Error:\s*", "", " ".join(str(e).split()))
        why = why.replace("mjMINVAL", f"MuJoCo's mjMINVAL ({mujoco.mjMINVAL:g})")
        el = re.search(r"Element name '([^']*)'", why)
        keys = next((k for prefix, k in BODY_KEYS if el and el.group(1).startswith(prefix)), ())
        set_by = "; ".join(_shown(params, k) if params is not None else k for k in keys)
        raise ParameterError(f"MuJoCo refuses the model of these parameters: {why[:200]}"
                             + (f" (set by {set_by})" if set_by else "")) from None


def quat_R(q) -> np.ndarray:
    """The rotation of a quaternion (w, x, y, z), normalised.

    Parameters
    ----------
    q : sequence of 4
        The quaternion.

    Returns
    -------
    numpy.ndarray
        3 x 3.
    """
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def rotation_angle(Ra, Rb) -> float:
    """The angle of Ra^T Rb (rad).

    Parameters
    ----------
    Ra, Rb : (3, 3) array_like
        Rotations.

    Returns
    -------
    float
        rad.
    """
    R = np.asarray(Ra).T @ np.asarray(Rb)
    s = 0.5 * np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])   # sin, exact when small
    return float(math.atan2(s, (np.trace(R) - 1.0) / 2.0))


def mechanical_energy(params: Params, p_b, v_b, R_b, w_b, p_e, dp_e) -> float:
    """The UAV's and the lumped effector's kinetic energy and their gravity (F_i z down) (J).

    Parameters
    ----------
    params : Params
        The parameter set.
    p_b, v_b : 3-vectors
        The UAV's position and velocity in F_i (m, m/s).
    R_b : (3, 3) array_like
        Its attitude.
    w_b : 3-vector
        Its body rate (rad/s).
    p_e, dp_e : 3-vectors
        The effector's position and rate in F_m (m, m/s).

    Returns
    -------
    float
        J.

    References
    ----------
    Paper (1), (7).
    """
    q, d, pl = params.quadrotor, params.manipulator, params.payload
    g = params.environment.gravity
    m_t = d.mass + pl.gripper_mass
    R_m_b, p_m_b = rpy_matrix(params.mount.rpy_m_b), np.asarray(params.mount.p_m_b, float)
    r_b = p_m_b + R_m_b @ np.asarray(p_e)
    v_e = np.asarray(v_b) + R_b @ (np.cross(w_b, r_b) + R_m_b @ np.asarray(dp_e))
    z_e = (np.asarray(p_b) + R_b @ r_b)[2]
    w_b = np.asarray(w_b, float)
    return float(0.5 * q.mass * np.dot(v_b, v_b) + 0.5 * w_b @ (np.asarray(q.inertia) * w_b)
                 + 0.5 * m_t * v_e @ v_e - g * (q.mass * p_b[2] + m_t * z_e))


def recorded_inputs(params: Params, mission, duration: float):
    """The rotor thrusts, joint torques and gripper torque of a mission's first ``duration`` s (free flight), as
    the compiled mission's controllers drove the plant, tick by tick.

    Parameters
    ----------
    params : Params
        The parameter set.
    mission : Mission
        The mission.
    duration : float
        Seconds.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, Timing)
        The start state, the inputs (ticks x the plant's inputs: N, N*m) and the run's timing.
    """
    from ..sim.run import simulate

    res = simulate(params, mission, duration=duration)
    U = np.vstack([res.hold("f"), res.hold("tau_man"), res.hold("tau_m")]).T
    return initial_state(params, mission), U, res.timing


def smooth_inputs(U_base: np.ndarray, tick: float, rng: np.random.Generator, thrust_n: float = 0.05,
                  torque_nm: float = 1e-3, n_rotors: int = 4) -> np.ndarray:
    """Random smooth inputs about ``U_base`` (the recorded ones): three sines added to each input, of random
    frequency (0.5 to 5 Hz) and phase.

    Parameters
    ----------
    U_base : numpy.ndarray
        The inputs about which (ticks x the plant's inputs: N, N*m).
    tick : float
        The tick (s).
    rng : numpy.random.Generator
        The draws.
    thrust_n, torque_nm : float
        Each sine's amplitude for the thrusts (N) and the joint torques (N*m).
    n_rotors : int, default 4
        The vehicle's rotors (the first of the rotor slots).

    Returns
    -------
    numpy.ndarray
        The inputs, as ``U_base``.
    """
    U = np.array(U_base, float)
    t = np.arange(len(U)) * tick
    # the plant's inputs: the rotor slots (the vehicle's rotors, then unused ones), the delta's three
    # torques, the gripper's
    amp = np.r_[[thrust_n] * n_rotors, [0.0] * (ROTOR_SLOTS - n_rotors), [torque_nm] * 3, 0.0]
    for j in range(len(amp)):
        if amp[j] == 0.0:
            continue
        for _ in range(3):
            U[:, j] += amp[j] * np.sin(2 * np.pi * rng.uniform(0.5, 5.0) * t + rng.uniform(0, 2 * np.pi))
    return U


def ours(params: Params, x0, U, timing):
    """Our compiled plant through the inputs, open loop (the clip holding the object on the wall).

    Parameters
    ----------
    params : Params
        The parameter set.
    x0 : numpy.ndarray
        The start (``sim.plant.STATE``).
    U : numpy.ndarray
        Inputs per tick.
    timing : Timing
        The integrator, its steps per tick and the tick.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, float)
        States (ticks + 1), the plant outputs at them, wall seconds of the integration.
    """
    plant = build_plant(params)
    adv = integrator(plant, timing.method, timing.substeps, timing.step)
    par = tick_par(params)
    xs = [np.asarray(x0, float)]
    t0 = time.perf_counter()
    for u in U:
        xs.append(np.asarray(adv(xs[-1], u, par)).ravel())
    wall = time.perf_counter() - t0
    X = np.array(xs)
    O = np.array([np.asarray(plant.rhs(x, U[min(i, len(U) - 1)], par)[1]).ravel() for i, x in enumerate(X)])
    return X, O, wall


def _minimal_rotation(a, b) -> np.ndarray:
    a, b = np.asarray(a) / np.linalg.norm(a), np.asarray(b) / np.linalg.norm(b)
    q = np.r_[1.0 + float(a @ b), np.cross(a, b)]
    return q / np.linalg.norm(q)


class MujocoPlant:
    """The exported model in MuJoCo: put in our plant's state, run a tick with the same inputs, read back.

    Parameters
    ----------
    params : Params
        The parameter set.
    x0 : numpy.ndarray
        Our start state (the UAV's pose the model is written at).
    arm_mass : float, default model.ARM_MASS
        Each arm link's mass (kg).
    timestep : float, default model.TIMESTEP
        MuJoCo's step (s); the loop closure's time constant is twice it.
    """

    def __init__(self, params: Params, x0, arm_mass: float = mjm.ARM_MASS, timestep: float = mjm.TIMESTEP):
        mujoco = require_mujoco()
        self.mj, self.params = mujoco, params
        self.rotors = rotor_geometry(params.quadrotor)
        self.ex = mjm.write_mjcf(params, start_p=np.asarray(x0)[STATE["p_b_i"]], arm_mass=arm_mass,
                                 solref=(2 * timestep, 1.0), timestep=timestep)
        self.m = load_model(self.ex.xml, params)
        self.d = mujoco.MjData(self.m)
        m, d = self.m, params.manipulator
        ju = m.joint("uav")
        self.qa, self.va = int(ju.qposadr[0]), int(ju.dofadr[0])
        self.th = [m.joint(f"theta{k + 1}") for k in range(3)]
        self.ball = [m.joint(f"elbow{k + 1}") for k in range(3)]
        self.pe = [m.joint(f"p_{c}") for c in "xyz"]
        self.uav = m.body("uav").id
        self.u = mjm.arm_vectors()
        self.axes = [np.cross(u, [0.0, 0.0, 1.0]) for u in self.u]
        # the forearms' directions in F_m as the XML writes them (the upper arms' frames there are F_m's)
        self.n_home = []
        for k in range(3):
            arm = mjm.rotation(self.axes[k], self.ex.theta_home[k]) @ (d.upper_arm * self.u[k])
            e = d.base_radius * self.u[k] + arm
            self.n_home.append((self.ex.p_home + d.effector_radius * self.u[k] - e) / d.forearm)

    def set_state(self, x, p_e, dp_e) -> None:
        """MuJoCo's joints from our state x and our FK's effector position and rate p_e, p_e' (m, m/s, F_m).

        Parameters
        ----------
        x : numpy.ndarray
            Our state (``sim.plant.STATE``).
        p_e, dp_e : 3-vectors
            The effector's position and rate (m, m/s).
        """
        d, P = self.d, self.params.manipulator
        p_e, dp_e = np.asarray(p_e, float), np.asarray(dp_e, float)
        d.qpos[self.qa:self.qa + 3] = x[STATE["p_b_i"]]
        d.qpos[self.qa + 3:self.qa + 7] = x[STATE["q_b_i"]]
        d.qvel[self.va:self.va + 3] = x[STATE["v_b_i"]]
        d.qvel[self.va + 3:self.va + 6] = x[STATE["omega_b"]]
        th, dth = x[STATE["theta"]], x[STATE["dtheta"]]
        for k in range(3):
            d.qpos[self.pe[k].qposadr[0]], d.qvel[self.pe[k].dofadr[0]] = p_e[k], dp_e[k]
            d.qpos[self.th[k].qposadr[0]], d.qvel[self.th[k].dofadr[0]] = th[k], dth[k]
            arm = mjm.rotation(self.axes[k], th[k]) @ (P.upper_arm * self.u[k])
            n = (p_e + P.effector_radius * self.u[k] - P.base_radius * self.u[k] - arm) / P.forearm
            R_up = mjm.rotation(self.axes[k], th[k] - self.ex.theta_home[k])     # the upper arm from its XML pose
            q = _minimal_rotation(self.n_home[k], R_up.T @ n)
            a = int(self.ball[k].qposadr[0])
            d.qpos[a:a + 4] = q
            # the forearm's angular velocity n x n' (none about itself) less the upper arm's, in its own frame
            dn = (dp_e - dth[k] * np.cross(self.axes[k], arm)) / P.forearm
            w_rel = np.cross(n, dn) - dth[k] * self.axes[k]
            v = int(self.ball[k].dofadr[0])
            d.qvel[v:v + 3] = (R_up @ quat_R(q)).T @ w_rel
        self.mj.mj_forward(self.m, d)

    def closure(self) -> float:
        """The loop closure's largest gap (m): a forearm's end from its effector point."""
        return max(float(np.linalg.norm(self.d.site(f"fore_end{k + 1}").xpos - self.d.site(f"attach{k + 1}").xpos))
                   for k in range(3))

    def step(self, u, tick: float) -> None:
        """One tick of the inputs u (4 rotor thrusts N, 3 joint torques N*m), the rotors' gyroscopic moment
        applied each MuJoCo step.

        Parameters
        ----------
        u : sequence
            The inputs (the gripper's torque, u[7], has no counterpart: the gripper is rigid here).
        tick : float
            Seconds.
        """
        m, d, qp = self.m, self.d, self.params.quadrotor
        n = len(self.params.quadrotor.rotors)
        d.ctrl[:n] = u[:n]                                        # the rotors, then the delta's three torques
        d.ctrl[n:n + 3] = u[ROTOR_SLOTS:ROTOR_SLOTS + 3]
        omega = np.sqrt(np.maximum(np.asarray(u[:n], float), 0.0) / self.rotors["k_f"])
        h_r = qp.rotor_inertia * (self.rotors["spin"] * omega) @ self.rotors["axis"]   # angular momentum in F_b
        for _ in range(int(round(tick / m.opt.timestep))):
            w_b = d.qvel[self.va + 3:self.va + 6]
            d.xfrc_applied[self.uav, 3:] = d.xmat[self.uav].reshape(3, 3) @ -np.cross(w_b, h_r)
            self.mj.mj_step(m, d)

    def read(self) -> dict:
        """The UAV's position (m), attitude (3 x 3), velocity, body rate; the joint angles and rates; the
        effector's position and rate (F_m); the loop closure's gap (m)."""
        d = self.d
        return {"p_b": d.qpos[self.qa:self.qa + 3].copy(), "R_b": quat_R(d.qpos[self.qa + 3:self.qa + 7]),
                "v_b": d.qvel[self.va:self.va + 3].copy(), "w_b": d.qvel[self.va + 3:self.va + 6].copy(),
                "theta": np.array([d.qpos[j.qposadr[0]] for j in self.th]),
                "dtheta": np.array([d.qvel[j.dofadr[0]] for j in self.th]),
                "p_e": np.array([d.qpos[j.qposadr[0]] for j in self.pe]),
                "dp_e": np.array([d.qvel[j.dofadr[0]] for j in self.pe]), "closure": self.closure()}


def _ours_read(params, x, o) -> dict:
    return {"p_b": x[STATE["p_b_i"]], "R_b": quat_R(x[STATE["q_b_i"]]), "v_b": x[STATE["v_b_i"]],
            "w_b": x[STATE["omega_b"]], "theta": x[STATE["theta"]], "dtheta": x[STATE["dtheta"]],
            "p_e": o[OUTPUT["p_e_m"]], "dp_e": o[OUTPUT["dp_e_m"]]}


def _energy(params, r) -> float:
    return mechanical_energy(params, r["p_b"], r["v_b"], r["R_b"], r["w_b"], r["p_e"], r["dp_e"])


def tickwise(params: Params, X, O, U, tick: float, mp: MujocoPlant) -> dict:
    """Every tick from our state: MuJoCo's state after the tick against ours (see the module's text).

    Parameters
    ----------
    params : Params
        The parameter set.
    X, O : numpy.ndarray
        Our states and outputs (``ours``).
    U : numpy.ndarray
        The inputs.
    tick : float
        Seconds.
    mp : MujocoPlant
        The engine.

    Returns
    -------
    dict
        Per tick (arrays): the UAV's position error (m), attitude error (rad), the joint angles' and rates'
        largest errors (rad, rad/s), the energy's (J) and the loop closure's gap (m) at the tick's end; and
        their largest values and sums over the flight.

    References
    ----------
    Paper (1), (7).
    """
    rows = []
    for k in range(len(U)):
        mp.set_state(X[k], O[k, OUTPUT["p_e_m"]], O[k, OUTPUT["dp_e_m"]])
        mp.step(U[k], tick)
        a, b = mp.read(), _ours_read(params, X[k + 1], O[k + 1])
        rows.append((np.linalg.norm(a["p_b"] - b["p_b"]), rotation_angle(a["R_b"], b["R_b"]),
                     np.max(np.abs(a["theta"] - b["theta"])), np.max(np.abs(a["dtheta"] - b["dtheta"])),
                     _energy(params, a) - _energy(params, b), a["closure"]))
    r = np.array(rows)
    out = {k: r[:, i] for i, k in enumerate(("position_m", "attitude_rad", "theta_rad", "dtheta_rad_s", "energy_J",
                                              "closure_m"))}
    summary = {f"max_{k}": float(np.max(np.abs(v))) for k, v in out.items()}
    summary.update({f"sum_{k}": float(np.sum(np.abs(out[k]))) for k in ("position_m", "attitude_rad", "theta_rad")})
    return {"ticks": out, **summary}


def open_loop(params: Params, X, O, U, tick: float, mp: MujocoPlant) -> dict:
    """Both engines through the same inputs from the same start, without resynchronising.

    Parameters
    ----------
    params : Params
        The parameter set.
    X, O : numpy.ndarray
        Our open-loop states and outputs (``ours``).
    U : numpy.ndarray
        The inputs.
    tick : float
        Seconds.
    mp : MujocoPlant
        The engine.

    Returns
    -------
    dict
        Per tick: the UAV's position difference (m), the joint angles' largest (rad); each engine's joint
        angles' departure from the start (rad).
    """
    mp.set_state(X[0], O[0, OUTPUT["p_e_m"]], O[0, OUTPUT["dp_e_m"]])
    dp, dth = [0.0], [0.0]
    for k in range(len(U)):
        mp.step(U[k], tick)
        a = mp.read()
        dp.append(float(np.linalg.norm(a["p_b"] - X[k + 1, STATE["p_b_i"]])))
        dth.append(float(np.max(np.abs(a["theta"] - X[k + 1, STATE["theta"]]))))
    return {"position_m": np.array(dp), "theta_rad": np.array(dth)}


def cross_check(params: Params, mission=None, duration: float = 2.0, arm_masses=(1e-3, 1e-4, 1e-5),
                seed: int = 0, open_loop_s: float = 0.2, random_s: float = 0.3, progress=None) -> dict:
    """The side-by-side check: the mission's free-flight inputs and random smooth ones, tick by tick, at each
    arm mass; the open-loop flights over ``open_loop_s``; the speed of both engines on the same flight.

    The random smooth inputs are the recorded ones with smooth random thrusts (3 x 0.05 N) and joint torques
    (3 x 1 mN*m) added: without the controllers' feedback they tip the UAV and drop the effector out of its
    workspace within some 0.3 to 0.7 s (the delta then reaches a singularity), so they are flown for
    ``random_s``.

    Parameters
    ----------
    params : Params
        The parameter set.
    mission : Mission, optional
        The mission whose free flight gives the inputs (the default mission).
    duration : float, default 2.0
        Seconds of flight.
    arm_masses : sequence of float
        MuJoCo's arm link masses (kg); the first of ``model.ARM_MASS`` among them is the reference run.
    seed : int, default 0
        The random inputs' seed.
    open_loop_s : float, default 0.2
        Seconds of the open-loop comparison.
    random_s : float, default 0.3
        Seconds of the random smooth inputs.
    progress : callable, optional
        Called with one line per step.

    Returns
    -------
    dict
        JSON-ready: per input set and arm mass the tickwise summary; the open-loop differences; the speeds
        (steps/s, real-time factor) of our compiled plant and of MuJoCo on the recorded flight (the contacts
        are ``squeeze.squeeze_check``'s).

    References
    ----------
    Paper (1), (2), (7).
    """
    from ..sim.mission import load_mission

    say = progress or (lambda msg: None)
    mission = mission or load_mission()
    say(f"the mission's first {duration:g} s flown by its controllers: the inputs")
    x0, U, timing = recorded_inputs(params, mission, duration)
    tick = timing.tick
    n = int(round(duration / tick))
    U = U[:n]
    n_r = min(n, int(round(random_s / tick)))
    sets = {"recorded": U, "random smooth": smooth_inputs(U[:n_r], tick, np.random.default_rng(seed),
                                                             n_rotors=len(params.quadrotor.rotors))}
    out = {"duration_s": n * tick, "tick_s": tick, "mujoco_timestep_s": mjm.TIMESTEP, "arm_masses_kg": list(arm_masses),
           "inputs": {}}
    series = {}
    for name, UU in sets.items():
        say(f"{name} inputs: our plant, open loop")
        X, O, wall = ours(params, x0, UU, timing)
        rows = {}
        for am in arm_masses:
            say(f"{name} inputs: MuJoCo with {am:g} kg arm links, tick by tick")
            mp = MujocoPlant(params, x0, arm_mass=am)
            tw = tickwise(params, X, O, UU, tick, mp)
            series[(name, am)] = tw.pop("ticks")
            rows[f"{am:g}"] = tw
        mp = MujocoPlant(params, x0)
        k_ol = min(len(UU), int(round(open_loop_s / tick)))
        ol = open_loop(params, X[:k_ol + 1], O[:k_ol + 1], UU[:k_ol], tick, mp)
        out["inputs"][name] = {"seconds": len(UU) * tick, "tickwise": rows,
                               "open_loop": {"seconds": k_ol * tick, "max_position_m": float(ol["position_m"].max()),
                                             "max_theta_rad": float(ol["theta_rad"].max())},
                               "ours_wall_s": wall}
    # speed: the same recorded flight, open loop, each engine alone
    say("speed: our compiled plant and MuJoCo on the recorded flight")
    X, O, wall_ours = ours(params, x0, U, timing)
    mp = MujocoPlant(params, x0)
    mp.set_state(X[0], O[0, OUTPUT["p_e_m"]], O[0, OUTPUT["dp_e_m"]])
    t0 = time.perf_counter()
    for u in U:
        mp.step(u, tick)
    wall_mj = time.perf_counter() - t0
    sim_s = n * tick
    out["speed"] = {"ours": {"steps_per_s": n * timing.substeps / wall_ours, "real_time_factor": sim_s / wall_ours,
                             "method": timing.method, "step_s": timing.step},
                    "mujoco": {"steps_per_s": n * round(tick / mjm.TIMESTEP) / wall_mj,
                               "real_time_factor": sim_s / wall_mj, "method": "RK4", "step_s": mjm.TIMESTEP}}
    out["_series"] = series
    return out


def convergence_plot(result: dict) -> bytes:
    """The tickwise errors against MuJoCo's arm mass (log-log), one line per quantity and input set: the
    joint rates' error falls with the arm mass (ours are massless); where the loop closure's softness takes
    over, the angles' does not.

    Parameters
    ----------
    result : dict
        ``cross_check``'s result.

    Returns
    -------
    bytes
        PNG.
    """
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=110)
    masses = result["arm_masses_kg"]
    for name, r in result["inputs"].items():
        for key, unit, style in (("max_dtheta_rad_s", "rad/s", "o-"), ("max_theta_rad", "rad", "s--"),
                                 ("max_position_m", "m", "^:")):
            ax.loglog(masses, [r["tickwise"][f"{m:g}"][key] for m in masses], style,
                      label=f"{name}: {key[4:].replace('_', ' ')} ({unit})")
    ax.set_xlabel("MuJoCo's arm link mass (kg); ours: massless")
    ax.set_ylabel("largest error after one tick from the same state")
    ax.set_title(f"MuJoCo against our plant, every {1e3 * result['tick_s']:g} ms tick of "
                 f"{result['duration_s']:g} s", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def markdown(result: dict) -> str:
    """The side-by-side check as Markdown (the tables ``flyinghand export-mjcf --check`` writes).

    Parameters
    ----------
    result : dict
        ``cross_check``'s result.

    Returns
    -------
    str
        Markdown.
    """
    lines = [f"Every {1e3 * result['tick_s']:g} ms tick MuJoCo ({result['mujoco_timestep_s']:g} s RK4 steps) starts "
             "from our plant's state and runs the tick with the same inputs; its state at the tick's end against "
             "ours (the largest over the flight, and the sum over it):", "",
             "| inputs | MuJoCo arm link (kg) | UAV position (m) | attitude (rad) | joint angles (rad) | "
             "joint rates (rad/s) | energy (J) | loop closure (m) | summed: position (m), angles (rad) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, r in result["inputs"].items():
        for m, t in r["tickwise"].items():
            lines.append(f"| {name} ({r['seconds']:g} s) | {m} | {t['max_position_m']:.2e} | "
                         f"{t['max_attitude_rad']:.2e} | {t['max_theta_rad']:.2e} | {t['max_dtheta_rad_s']:.2e} | "
                         f"{t['max_energy_J']:.2e} | {t['max_closure_m']:.2e} | {t['sum_position_m']:.2e}, "
                         f"{t['sum_theta_rad']:.2e} |")
    lines += ["", "Open loop from the same start (no resynchronising; the flight has no feedback and diverges, so "
              "rounding alone parts the two within a second):", ""]
    for name, r in result["inputs"].items():
        o = r["open_loop"]
        lines.append(f"- {name}: over {o['seconds']:g} s the UAV positions differ by at most "
                     f"{o['max_position_m']:.2e} m, the joint angles by {o['max_theta_rad']:.2e} rad.")
    s = result["speed"]
    lines += ["", "| engine | integrator, step | steps/s | real-time factor |", "|---|---|---|---|"]
    for name, v in (("our compiled plant (the whole flying hand)", s["ours"]), ("MuJoCo (this model)", s["mujoco"])):
        lines.append(f"| {name} | {v['method']}, {v['step_s'] * 1e3:.3g} ms | {v['steps_per_s']:,.0f} | "
                     f"{v['real_time_factor']:.3g} |")
    return "\n".join(lines) + "\n"
