"""The generic impedance law and its gain design (paper (10), (13)).

Every controlled subsystem of the flying hand closes to the generalised loop (13)
    m p'' + D p' + K (p - p*) = d
with the law u = -K (p - p*) - D p' - u_FF once the internal dynamics eta are cancelled.
Gains are designed per axis from a natural frequency w (rad/s) and a damping ratio z (-):
    K = m w^2 (N/m),  D = 2 z m w (N*s/m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import sympy as sp

from ..models.environment import STATES, Mode
from ..params import LoopGains, Params


@dataclass(frozen=True)
class DesignedGains:
    """Stiffness and damping designed for one loop, with what they were designed from."""

    mass: float  # kg
    natural_frequency: float  # rad/s
    damping_ratio: float  # -
    stiffness: float  # N/m
    damping: float  # N*s/m

    def as_dict(self) -> dict:
        return {"mass_kg": self.mass, "natural_frequency_rad_s": self.natural_frequency,
                "damping_ratio": self.damping_ratio, "stiffness_N_per_m": self.stiffness,
                "damping_N_s_per_m": self.damping}


def design_gains(mass: float, gains: LoopGains) -> DesignedGains:
    """K = m w^2, D = 2 z m w for a loop of mass ``mass`` (kg).

    References
    ----------
    Paper (13): m p'' + D p' + K (p - p*) = d.

    Parameters
    ----------
    mass : float
        Loop mass (kg).
    gains : LoopGains
        Natural frequency w (rad/s) and damping ratio z (-).

    Returns
    -------
    DesignedGains
        Mass (kg), w, z, K (N/m) and D (N*s/m).
    """
    w, z = gains.natural_frequency, gains.damping_ratio
    return DesignedGains(mass, w, z, mass * w * w, 2.0 * z * mass * w)


HALF = sp.Rational(1, 2)

@dataclass(frozen=True)
class Loop:
    """One impedance loop of the flying hand: what it moves, what runs it and how fast."""

    name: str  # its gains' table, ``params.gains.<name>``
    title: str  # its name for people
    mass_key: str  # the parameter that is its mass (kg) or inertia (kg*m^2)
    mass_unit: str  # kg or kg*m^2
    rate_key: str  # the parameter that is its controller's rate (Hz)
    clock: str  # the simulation's controller clock that samples it (``sim.timing.controller_timing``)
    on_board: bool  # the Arduino runs it: its readings a sample late, its rates through firmware.rate_filter
    avr_function: str | None  # the generated function the flight firmware runs every tick for it, None off the board
    translational: bool  # a loop (13) of one mass, K = m w^2 (the attitude loop is per body axis)
    avr_background: str | None = None  # the one it runs in the background every firmware.core_ticks() ticks
    carries: str = ""  # what it moves besides its own mass: "payload" (the gripper, and the object grasped),
    #                    "stack" (the manipulator and its payload), "" nothing that changes with the state

    @property
    def stiffness_unit(self) -> str:
        """K's unit: N/m for a mass, N*m/rad for an inertia."""
        return "N/m" if self.mass_unit == "kg" else "N*m/rad"

    @property
    def damping_unit(self) -> str:
        """D's unit (and its OFP index's): N*s/m for a mass, N*m*s/rad for an inertia."""
        return "N*s/m" if self.mass_unit == "kg" else "N*m*s/rad"


# THE registry of the loops (13): their masses, gains, rates and where they run. Everything that lists the
# loops (their design, verification, sampled forms, the simulation's clocks, the notebooks) reads it.
LOOPS = (
    Loop("manipulator", "manipulator", "manipulator.mass", "kg", "firmware.loop_rate", "firmware", True,
         "fh_manipulator_impedance", True, "fh_manipulator_kinematics", "payload"),
    Loop("uav", "UAV position", "quadrotor.mass", "kg", "quadrotor.control_rate", "uav", False, None, True,
         carries="stack"),
    Loop("attitude", "attitude", "quadrotor.inertia[1]", "kg*m^2", "quadrotor.attitude_rate", "attitude", False, None,
         False),
    Loop("gripper", "gripper", "gripper.actuator_mass", "kg", "firmware.loop_rate", "firmware", True,
         "fh_gripper_control", True),
)
LOOP = {loop.name: loop for loop in LOOPS}


def parameter_value(params: Params, key: str) -> float:
    """The value of a parameter named by its file key (``table.field``, or ``table.field[i]``).

    Parameters
    ----------
    params : Params
        The parameter set.
    key : str
        E.g. ``"quadrotor.mass"``, ``"quadrotor.inertia[1]"``.

    Returns
    -------
    float
        Its value.
    """
    table, name = key.split(".")
    index = None
    if name.endswith("]"):
        name, index = name[:-1].split("[")
    v = getattr(getattr(params, table), name)
    return float(v[int(index)] if index is not None else v)


def _loop(loop: str, translational: bool = False) -> Loop:
    names = [n for n, lp in LOOP.items() if lp.translational or not translational]
    if loop not in names:
        raise KeyError(f"no {'impedance ' if translational else ''}loop {loop!r}; the loops are {', '.join(names)}")
    return LOOP[loop]


def payload_mass(params: Params, state: int) -> float:
    """Mass the delta's effector carries in a hybrid state: the gripper, and the object when grasped (kg).

    Parameters
    ----------
    params : Params
        The parameter set (``payload``, kg).
    state : int or Mode
        The hybrid state.

    Returns
    -------
    float
        m_payload (kg).
    """
    return params.payload.gripper_mass + (params.payload.object_mass if state == Mode.AERIAL_GRASP else 0.0)


def stack_mass(params: Params, state: int) -> float:
    """Mass the UAV carries besides itself in a hybrid state: manipulator + gripper (+ object when grasped).

    Parameters
    ----------
    params : Params
        The parameter set (``manipulator.mass``, ``payload``, kg).
    state : int or Mode
        The hybrid state.

    Returns
    -------
    float
        m_stack (kg).
    """
    m = params.manipulator.mass + params.payload.gripper_mass     # summed in this order: the generated C's constant
    return m + (params.payload.object_mass if state == Mode.AERIAL_GRASP else 0.0)


def carried_mass(params: Params, loop: str, state: int) -> float:
    """The mass a loop moves in a hybrid state (kg, or kg*m^2 for the attitude loop): its own (the
    ``Loop.mass_key``) and what it carries there (``Loop.carries``). The UAV's position loop, slow beside the
    manipulator's, moves the whole stack with it; the manipulator's moves its effector with the gripper and,
    grasped, the object; the gripper's tendon and the attitude loop carry nothing that changes with the state.

    Parameters
    ----------
    params : Params
        The parameter set.
    loop : {"manipulator", "uav", "attitude", "gripper"}
        The loop.
    state : int or Mode
        The hybrid state.

    Returns
    -------
    float
        m (kg; kg*m^2 for the attitude loop).
    """
    lp = _loop(loop)
    extra = {"": 0.0, "payload": payload_mass, "stack": stack_mass}[lp.carries]
    return parameter_value(params, lp.mass_key) + (extra(params, state) if lp.carries else 0.0)


def loop_mass(params: Params, loop: str) -> float:
    """The design mass m of an impedance loop (kg): the geometric mean of the least and the most it carries over
    the hybrid states (``carried_mass``), so that the natural frequency and damping ratio it realises in every
    state, w sqrt(m / m_state) and z sqrt(m / m_state), are as close to the design above as below.

    Parameters
    ----------
    params : Params
        The parameter set.
    loop : {"uav", "manipulator", "gripper"}
        The loop (its gains are ``params.gains.<loop>``).

    Returns
    -------
    float
        m (kg) of the loop's (13), K = m w^2 and D = 2 z m w.

    References
    ----------
    Paper (13).
    """
    ms = [carried_mass(params, _loop(loop, translational=True).name, s) for s in STATES.values()]
    return float(math.sqrt(min(ms) * max(ms)))


def realised_design(params: Params, loop: str, state: int) -> tuple[float, float]:
    """The natural frequency (rad/s) and damping ratio (-) a loop's gains realise in a hybrid state, K and D
    designed on ``loop_mass`` acting on ``carried_mass``: w sqrt(m / m_state), z sqrt(m / m_state).

    Parameters
    ----------
    params : Params
        The parameter set.
    loop : {"uav", "manipulator", "gripper"}
        The loop.
    state : int or Mode
        The hybrid state.

    Returns
    -------
    (float, float)
        w (rad/s) and z (-) realised.
    """
    g = loop_gains(params, loop)
    m = carried_mass(params, loop, state)
    return math.sqrt(g.stiffness / m), g.damping / (2.0 * math.sqrt(g.stiffness * m))


def loop_rate(params: Params, loop: str) -> float:
    """The rate its controller runs at (Hz): the UAV's position loop, the attitude loop, or the Arduino's.

    Parameters
    ----------
    params : Params
        The parameter set.
    loop : {"uav", "attitude", "manipulator", "gripper"}
        The loop.

    Returns
    -------
    float
        ``quadrotor.control_rate``, ``quadrotor.attitude_rate`` or ``firmware.loop_rate`` (Hz).
    """
    return parameter_value(params, _loop(loop).rate_key)


def loop_gains(params: Params, loop: str) -> DesignedGains:
    """K = m w^2 and D = 2 z m w of a loop, from its mass and ``params.gains.<loop>``.

    Parameters
    ----------
    params : Params
        The parameter set.
    loop : {"uav", "manipulator", "gripper"}
        The loop.

    Returns
    -------
    DesignedGains
        Mass (kg), natural frequency (rad/s), damping ratio, K (N/m) and D (N*s/m).

    References
    ----------
    Paper (13).
    """
    return design_gains(loop_mass(params, loop), getattr(params.gains, loop))


def attitude_gains(params: Params) -> tuple[list, list]:
    """K_R (N*m/rad) and K_w (N*m*s/rad) per body axis of the attitude loop, from the UAV's inertia.

    Parameters
    ----------
    params : Params
        The parameter set (``quadrotor.inertia``, ``gains.attitude``).

    Returns
    -------
    (list of 3, list of 3)
        K_R and K_w.
    """
    return design_attitude_gains(params.quadrotor.inertia, params.gains.attitude)


def impedance_law(p, dp, p_ref, K, D, u_ff):
    """u = -K o (p - p*) - D o p' - u_FF, K and D per-axis (elementwise) gains (paper (10)).

    Parameters
    ----------
    p, dp, p_ref : sequences
        Position (m), velocity (m/s) and set point (m) per axis.
    K, D : sequences
        Per-axis stiffness (N/m) and damping (N*s/m).
    u_ff : sequence
        Feed-forward per axis (N).

    Returns
    -------
    sympy.Matrix
        u (N) per axis.

    References
    ----------
    Paper (10).
    """
    n = len(p)
    return sp.Matrix([-K[i] * (p[i] - p_ref[i]) - D[i] * dp[i] - u_ff[i] for i in range(n)])


def closed_loop_storage(m, K, p, dp, p_ref, half=HALF):
    """Storage function V = T + P of the impedance loop (13), in any arithmetic.

    Parameters
    ----------
    m : scalar
        Loop mass (kg).
    K : sequence
        Per-axis stiffness K_i (N/m).
    p, dp, p_ref : sequences
        Position (m), velocity (m/s) and set point (m), one entry per axis.
    half : scalar, default sympy.Rational(1, 2)
        The constant 1/2 in the arithmetic of the arguments (0.5 for CasADi or NumPy).

    Returns
    -------
    (T, P)
        Kinetic energy 1/2 m |p'|^2 and spring energy 1/2 sum K_i (p_i - p*_i)^2 (J).

    References
    ----------
    Paper (13), Lemma 6.7: dV/dt = p'^T d - p'^T D p'.
    """
    n = p.shape[0] if hasattr(p, "shape") else len(p)
    T = half * m * sum(dp[i] ** 2 for i in range(n))
    P = half * sum(K[i] * (p[i] - p_ref[i]) ** 2 for i in range(n))
    return T, P


def design_attitude_gains(inertia, gains: LoopGains) -> tuple[list, list]:
    """K_R = J_i w^2 (N*m/rad), K_w = 2 z J_i w (N*m*s/rad) per body axis, J_i the principal inertias.

    Parameters
    ----------
    inertia : sequence of 3
        Principal inertias J_i (kg*m^2).
    gains : LoopGains
        Natural frequency (rad/s) and damping ratio (-) of the attitude loop.

    Returns
    -------
    (list of 3, list of 3)
        K_R (N*m/rad), K_w (N*m*s/rad).

    References
    ----------
    Paper (13) per body axis about hover.
    """
    w, z = gains.natural_frequency, gains.damping_ratio
    return [j * w * w for j in inertia], [2.0 * z * j * w for j in inertia]


@dataclass(frozen=True)
class StorageProof:
    """dV/dt along the loop, the claimed identity, and whether SymPy reduced their difference to 0."""

    V: sp.Expr
    dVdt: sp.Expr
    claim: sp.Expr
    holds: bool


def prove_storage_identity(m, K, D, p, dp, p_ref, d, ddp_closed) -> StorageProof:
    """Show dV/dt = p'^T d - p'^T D p' for V = T + P, given p'' of the closed loop.

    Parameters
    ----------
    m : sympy.Expr
        Loop mass (kg).
    K, D : sequences of sympy.Expr
        Per-axis stiffness (N/m) and damping (N*s/m).
    p, dp, p_ref, d : sequences of sympy.Symbol
        Position (m), velocity (m/s), set point (m) and external force (N) per axis.
    ddp_closed : sequence of sympy.Expr
        The closed loop's accelerations (m/s^2) in those symbols.

    Returns
    -------
    StorageProof
        V, dV/dt, the claimed identity and whether SymPy reduced their difference to 0.

    References
    ----------
    Paper (13), Lemma 6.7.
    """
    T, P = closed_loop_storage(m, K, p, dp, p_ref)
    V = T + P
    n = len(p)
    grad = sum(sp.diff(V, p[i]) * dp[i] + sp.diff(V, dp[i]) * ddp_closed[i] for i in range(n))
    claim = sum(dp[i] * d[i] - D[i] * dp[i] ** 2 for i in range(n))
    # cancel (the canonical numerator / denominator) and expand decide a rational identity outright,
    # where simplify's heuristics can take far longer on an unlucky term order
    holds = sp.expand(sp.cancel(grad - claim)) == 0
    return StorageProof(V, sp.factor_terms(sp.expand(sp.cancel(grad))), claim, bool(holds))
