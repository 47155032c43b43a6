"""Parameters: TOML in, frozen SI dataclasses out, validated.

Numbers enter the toolkit only here. ``load_params(path)`` reads the packaged defaults
(``data/default.toml``), overrides them with a user file, and validates every value against the
schema below (type, sign, range, unit). Any problem raises :class:`ParameterError` whose message is
one line naming the key, the value, what is allowed and the unit.

A user file overrides any subset of keys, written either as a plain value (``forearm = 0.16``) or as a
table (``forearm = { value = 0.16, unit = "m" }``; the unit, when given, must be the key's own: nothing
is converted). A file with the top-level key ``base = "none"``
stands alone: every key must be present.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import hashlib
import json
import math
import stat
import tomllib
import types
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any


class FlyingHandError(Exception):
    """An error with a one-line message for the user (the CLI prints it and exits non-zero)."""

    exit_code = 1


# the default hardware's resolutions (the Arduino Mega 2560): the 10-bit ADC's levels (ADC = 1024 V_in / V_ref)
# and analogWrite's largest duty (8 bits); the firmware's sketch and the simulation's model of it share them
ADC_LEVELS, PWM_TOP = 1024, 255


class ParameterError(FlyingHandError):
    """A parameter file or value is invalid."""

    exit_code = 2


def _p(unit: str, kind: str = "positive", doc: str = "", lo: float | None = None,
       hi: float | None = None, typ: type = float, length: int | None = None):
    """Field metadata: unit, constraint kind ('positive', 'nonneg', 'range', 'any', 'int_min'), doc."""
    return field(metadata={"unit": unit, "kind": kind, "doc": doc, "lo": lo, "hi": hi, "typ": typ,
                           "length": length})


@dataclass(frozen=True)
class EnvironmentParams:
    """The ``[environment]`` table of a parameter file: gravity and the floor. Each field's unit and meaning are in its
    metadata (``dataclasses.fields``) and in ``data/default.toml``.
    """
    gravity: float = _p("m/s^2", doc="gravitational acceleration, +z of F_i (z down)")
    floor_height: float = _p("m", "any", doc="height of the floor above F_i's origin: the floor is the plane "
                             "z_i = -floor_height (F_i z down)")


ROTOR_DIRECTIONS = ("ccw", "cw")
MAX_ROTORS = 12  # the allocation's closed form grows with the square of the rotor count


@dataclass(frozen=True)
class RotorParams:
    """One rotor of a ``[[quadrotor.rotors]]`` list, in the vocabulary of PX4's ``CA_ROTORn_*`` parameters:
    where it is (``position``, PX, PY, PZ), where it thrusts (``axis``, AX, AY, AZ), which way it turns
    (``direction``; PX4 folds it into the sign of KM) and its coefficients and limits. The four last keys may
    be left out of a rotor's table: they are then None here, and the ``[quadrotor]`` table's keys of the same
    names are its own (``rotor_value``), so that a change of the table's value reaches every such rotor.
    """
    position: tuple = _p("m", "any", typ=tuple, length=3, doc="the rotor's centre in F_b")
    axis: tuple = _p("-", "any", typ=tuple, length=3, doc="the direction of its thrust in F_b, a unit vector "
                     "([0, 0, -1]: up, F_b's z pointing down)")
    direction: str = _p("-", "choice", typ=str, doc="'ccw': it turns counter-clockwise seen from the tip of its "
                        "axis, so its reaction torque on the body is -k_m f axis; 'cw': +k_m f axis")
    thrust_coefficient: float = _p("N*s^2", doc="k_f: f = k_f Omega^2")
    torque_ratio: float = _p("m", "nonneg", doc="k_m: the reaction torque per newton of thrust")
    min_rotor_thrust: float = _p("N", "nonneg", doc="lowest thrust")
    max_rotor_thrust: float = _p("N", doc="highest thrust")


# a rotor's keys that the [quadrotor] table gives every rotor which does not give its own
ROTOR_DEFAULTS = ("thrust_coefficient", "torque_ratio", "min_rotor_thrust", "max_rotor_thrust")


def rotor_value(q, rotor: RotorParams, name: str) -> float:
    """A rotor's coefficient or limit: its own, or the ``[quadrotor]`` table's when it gives none.

    Parameters
    ----------
    q : QuadrotorParams
        The vehicle.
    rotor : RotorParams
        One of its rotors.
    name : str
        One of ``ROTOR_DEFAULTS``.

    Returns
    -------
    float
        The value (its unit: N*s^2, m or N).
    """
    v = getattr(rotor, name)
    return getattr(q, name) if v is None else v


@dataclass(frozen=True)
class QuadrotorParams:
    """The ``[quadrotor]`` table of a parameter file: mass, inertia, the rotors, their limits, tilt limit and
    the controllers' rates. Each field's unit and meaning are in its metadata (``dataclasses.fields``) and
    in ``data/default.toml``.
    """
    mass: float = _p("kg", doc="m_uav")
    inertia: tuple = _p("kg*m^2", "positive_vec", typ=tuple, length=3, doc="diagonal of J_uav in F_b")
    rotors: tuple = _p("-", "rotors", typ=RotorParams, doc="the rotors, a list of tables [[quadrotor.rotors]] "
                       "(RotorParams)")
    torque_ratio: float = _p("m", "nonneg", doc="k_m: rotor reaction torque per thrust (every rotor's unless "
                             "its own)")
    min_rotor_thrust: float = _p("N", "nonneg", doc="lowest rotor thrust (every rotor's unless its own)")
    max_rotor_thrust: float = _p("N", doc="highest rotor thrust (every rotor's unless its own)")
    rotor_inertia: float = _p("kg*m^2", "nonneg", doc="J_r of one rotor (gyroscopic moment)")
    thrust_coefficient: float = _p("N*s^2", doc="k_f: f_i = k_f Omega_i^2 (every rotor's unless its own)")
    # the rates: sampled loops of at least 1 Hz, the simulation's common tick at most 20 kHz
    control_rate: float = _p("Hz", "range", lo=1.0, hi=1e4, doc="position loop rate")
    attitude_rate: float = _p("Hz", "range", lo=1.0, hi=2e4, doc="attitude loop rate (on board)")
    max_tilt: float = _p("rad", "range", lo=1e-3, hi=math.pi / 2 - 1e-3,
                         doc="largest angle of the commanded thrust axis from the vertical")
    gear_radius: float = _p("m", doc="the four landing feet's distance from the z_b axis, at 45 deg between the "
                            "arms")
    gear_depth: float = _p("m", "nonneg", doc="the landing feet's depth below the c.g. along z_b")


@dataclass(frozen=True)
class DeltaParams:
    """The ``[manipulator]`` table of a parameter file: the delta's geometry, joint stops, lumped mass, motor
    torque and home point. Each field's unit and meaning are in its metadata (``dataclasses.fields``) and in
    ``data/default.toml``.
    """
    base_radius: float = _p("m", doc="R: base joint circle radius")
    effector_radius: float = _p("m", doc="r: effector joint circle radius")
    upper_arm: float = _p("m", doc="L_u: upper arm length")
    forearm: float = _p("m", doc="L_f: forearm (parallelogram) length")
    theta_min: float = _p("rad", "range", lo=-math.pi, hi=math.pi, doc="lower joint stop")
    theta_max: float = _p("rad", "range", lo=-math.pi, hi=math.pi, doc="upper joint stop")
    mass: float = _p("kg", doc="m_man: manipulator + palm mass lumped at the end effector")
    max_motor_torque: float = _p("N*m", doc="motor torque limit")
    singularity_tolerance: float = _p("-", "range", lo=0.0, hi=1.0, doc="|det A|/L_f^3 threshold")
    home: tuple = _p("m", "any", typ=tuple, length=3, doc="home end-effector position p_e_m")
    setpoint_box: tuple = _p("m", "positive_vec", typ=tuple, length=3,
                             doc="half-widths of the box about home the firmware takes setpoints in (inside the "
                                 "workspace)")


@dataclass(frozen=True)
class MountParams:
    """The ``[mount]`` table of a parameter file: where and how the manipulator sits on the UAV. Each field's
    unit and meaning are in its metadata (``dataclasses.fields``) and in ``data/default.toml``.
    """
    rpy_m_b: tuple = _p("rad", "any", typ=tuple, length=3, doc="roll, pitch, yaw of F_m w.r.t. F_b (R_m_b = Rz Ry Rx)")
    p_m_b: tuple = _p("m", "any", typ=tuple, length=3, doc="position of the F_m origin in F_b")


@dataclass(frozen=True)
class ContactParams:
    """The ``[contact]`` table of a parameter file: the Hunt-Crossley law and the friction of the contacts.
    Each field's unit and meaning are in its metadata (``dataclasses.fields``) and in ``data/default.toml``.
    """
    stiffness: float = _p("N/m^n", doc="Hunt-Crossley k")
    exponent: float = _p("-", "range", lo=1.0, hi=3.0, doc="Hunt-Crossley n")
    damping: float = _p("s/m", "nonneg", doc="Hunt-Crossley lambda")
    friction: float = _p("-", "nonneg", doc="Coulomb mu")
    bristle_stiffness: float = _p("N/m", doc="sigma_0 of the elastoplastic friction: tangential stiffness before "
                                  "sliding")
    bristle_damping: float = _p("s/m", "nonneg", doc="c_1: the bristle's damping per newton of normal force, "
                                "sigma_1 = c_1 f_n")
    breakaway: float = _p("-", "range", lo=0.05, hi=0.95,
                          doc="z_ba / z_ss: below this share of the sliding deflection the contact sticks exactly")
    bristle_relaxation: float = _p("1/s", doc="rate at which a deflection beyond mu f_n / sigma_0 relaxes (the "
                                   "normal force fell, the contact opened)")


MAX_FINGERS, MAX_PHALANGES = 5, 3
# a finger's per-phalanx lists that the [gripper] table gives a two-phalanx finger which gives none
FINGER_LISTS = ("lengths", "pulleys", "springs")


@dataclass(frozen=True)
class FingerParams:
    """One finger of a ``[[gripper.fingers]]`` list: where it stands on the palm (``angle`` about z_e from
    x_e, its base at ``gripper.finger_base_radius``) and its phalanges, proximal first: their lengths, the
    tendon's moment arm at each joint and each joint's return spring. The three lists may be left out
    together: the finger then has two phalanges, and the ``[gripper]`` table's proximal and distal keys are
    its own (None here; ``finger_phalanges``), so that a change of the table's value reaches every such finger.
    """
    angle: float = _p("deg", "range", lo=0.0, hi=360.0, doc="the finger's place on the palm, about z_e from x_e")
    lengths: tuple = _p("m", "positive_vec", typ=tuple, doc="its phalanges' lengths, proximal first (1 to 3)")
    pulleys: tuple = _p("m", "positive_vec", typ=tuple, doc="the tendon's moment arm at each of its joints")
    springs: tuple = _p("N*m/rad", "positive_vec", typ=tuple, doc="the return spring of each of its joints")


def finger_phalanges(gp, finger: FingerParams) -> tuple:
    """A finger's phalanges as (length (m), pulley (m), spring (N*m/rad)), proximal first: its own lists, or
    the ``[gripper]`` table's proximal and distal keys when it gives none.

    Parameters
    ----------
    gp : GripperParams
        The gripper.
    finger : FingerParams
        One of its fingers.

    Returns
    -------
    tuple of (float, float, float)
        One entry per phalanx.
    """
    if finger.lengths is None:
        return ((gp.proximal_length, gp.proximal_pulley, gp.proximal_spring),
                (gp.distal_length, gp.distal_pulley, gp.distal_spring))
    return tuple(zip(finger.lengths, finger.pulleys, finger.springs))


@dataclass(frozen=True)
class GripperParams:
    """The ``[gripper]`` table of a parameter file: fingers, tendon, springs, motor and the closing tension.
    Each field's unit and meaning are in its metadata (``dataclasses.fields``) and in ``data/default.toml``.
    """
    fingers: tuple = _p("-", "fingers", typ=FingerParams, doc="the fingers, a list of tables [[gripper.fingers]] "
                        "(FingerParams), 2 to 5")
    finger_base_radius: float = _p("m", doc="radius of the finger bases on the palm")
    proximal_length: float = _p("m", doc="proximal phalanx length (every two-phalanx finger's unless its own)")
    distal_length: float = _p("m", doc="distal phalanx length (every two-phalanx finger's unless its own)")
    phalanx_radius: float = _p("m", doc="phalanx capsule radius")
    proximal_pulley: float = _p("m", doc="tendon moment arm, base joint (every two-phalanx finger's unless its own)")
    distal_pulley: float = _p("m", doc="tendon moment arm, middle joint (every two-phalanx finger's unless its own)")
    proximal_spring: float = _p("N*m/rad", doc="return spring, base joint (every two-phalanx finger's unless its own)")
    distal_spring: float = _p("N*m/rad", doc="return spring, middle joint (every two-phalanx finger's unless its own)")
    motor_pulley: float = _p("m", doc="motor spool radius")
    actuator_mass: float = _p("kg", doc="motor and spool inertia reflected to the tendon coordinate")
    max_motor_torque: float = _p("N*m", doc="gripper motor torque limit")
    phalanx_inertia: float = _p("kg*m^2", doc="each phalanx about its joint")
    joint_damping: float = _p("N*m*s/rad", "nonneg", doc="viscous friction per finger joint")
    tendon_stiffness: float = _p("N/m", doc="tendon and bowden cable stiffness")
    closing_tension: float = _p("N", doc="tendon tension of the default grasp")


@dataclass(frozen=True)
class ObjectParams:
    """The ``[object]`` table of a parameter file: the sphere on the wall and its clip. Each field's unit and
    meaning are in its metadata (``dataclasses.fields``) and in ``data/default.toml``.
    """
    radius: float = _p("m", doc="object radius (sphere)")
    release_force: float = _p("N", doc="pull at which the wall's holder lets the object go")
    wall_normal_i: tuple = _p("-", "any", typ=tuple, length=3,
                              doc="unit normal of the wall, pointing away from it, in F_i")
    position_i: tuple = _p("m", "any", typ=tuple, length=3,
                           doc="object centre on the wall, in F_i (it touches the wall)")
    holder_stiffness: float = _p("N/m", doc="stiffness of the wall's holder until it lets go")
    holder_damping: float = _p("N*s/m", "nonneg", doc="damping of the wall's holder")


@dataclass(frozen=True)
class StatesParams:
    """The ``[states]`` table of a parameter file: the hybrid states' guards. Each field's unit and meaning are
    in its metadata (``dataclasses.fields``) and in ``data/default.toml``.
    """
    dock_on_force: float = _p("N", doc="contact force entering the dock state")
    dock_off_force: float = _p("N", doc="contact force below which contact is lost")
    lost_dwell: float = _p("s", "nonneg", doc="how long the contact force must stay below dock_off_force before "
                           "contact counts as lost (a bounce shorter than this is counted, not a transition)")
    grasp_lost_load: float = _p("N", doc="the board's guard: in the aerial grasp, the tendon's load below its "
                                "feed-forward by this much for lost_dwell is a lost grasp")


@dataclass(frozen=True)
class PayloadParams:
    """The ``[payload]`` table of a parameter file: the gripper's and the object's masses. Each field's unit
    and meaning are in its metadata (``dataclasses.fields``) and in ``data/default.toml``.
    """
    gripper_mass: float = _p("kg", "nonneg", doc="gripper mass carried by the end effector")
    object_mass: float = _p("kg", "nonneg", doc="object mass once attached")


@dataclass(frozen=True)
class LoopGains:
    # bounded where the verification's numerics (poles, LMIs, the sampled-loop limit) still hold: far
    # beyond, 1e20 rad/s or 1e-20, they broke down with a traceback instead of a verdict
    """One loop's design: natural frequency (rad/s) and damping ratio (-); K = m w^2, D = 2 z m w (paper (13))."""
    natural_frequency: float = _p("rad/s", "range", lo=1e-3, hi=1e5, doc="closed-loop natural frequency w")
    damping_ratio: float = _p("-", "range", lo=1e-3, hi=1e3, doc="closed-loop damping ratio z")


@dataclass(frozen=True)
class GainsParams:
    """The ``[gains]`` table of a parameter file: the design of each loop. Each field's unit and meaning are in
    its metadata (``dataclasses.fields``) and in ``data/default.toml``.
    """
    manipulator: LoopGains
    gripper: LoopGains
    uav: LoopGains
    attitude: LoopGains


@dataclass(frozen=True)
class FirmwareParams:
    """The ``[firmware]`` table of a parameter file: the Arduino's loop rate and CPU clock, the link's
    timeout and telemetry rate, the fail-safe's ramp home and the gains the board accepts. Each field's unit
    and meaning are in its metadata (``dataclasses.fields``) and in ``data/default.toml``.
    """
    loop_rate: float = _p("Hz", "range", lo=1.0, hi=1e4, doc="manipulator/gripper loop rate on the Arduino")
    kinematics_rate: float = _p("Hz", "range", lo=0.1, hi=1e4,
                                doc="the highest rate of the manipulator law's kinematic core (fh_manipulator_"
                                    "kinematics, run in the background): every ceil(loop_rate / kinematics_rate) "
                                    "ticks")
    # simavr takes the clock as a 32-bit integer; an AVR runs at 1 .. 32 MHz
    cpu_frequency: float = _p("Hz", "range", lo=1e5, hi=1e9, doc="AVR clock")
    link_timeout: float = _p("s", "range", lo=1e-3, hi=60.0,
                             doc="no valid setpoint for this long: the link is lost (the last pose is held)")
    link_hold: float = _p("s", "range", lo=0.0, hi=60.0,
                          doc="after the link timeout, how long the last pose is held before the ramp home")
    home_ramp: float = _p("s", "range", lo=1e-3, hi=60.0,
                          doc="the fail-safe's minimum-jerk ramp of the effector setpoint to manipulator.home")
    telemetry_rate: float = _p("Hz", "range", lo=0.1, hi=1e4,
                               doc="telemetry frames per second (every round(loop_rate / telemetry_rate) ticks)")
    gain_min_factor: float = _p("-", "range", lo=1e-3, hi=1.0,
                                doc="the smallest gain the board accepts, as a factor of the designed K and D")
    gain_max_factor: float = _p("-", "range", lo=1.0, hi=1e3,
                                doc="the largest gain the board accepts, as a factor of the designed K and D")
    rate_filter: float = _p("-", "range", lo=1e-3, hi=1.0,
                            doc="the first-order filter weight of the board's rate estimates (1: the raw difference)")
    def core_ticks(self) -> int:
        """The ticks between two kinematic cores: ceil(loop_rate / kinematics_rate), at least 1.

        Returns
        -------
        int
            Ticks (the core's rate is loop_rate / this, at most ``kinematics_rate``).
        """
        return max(1, math.ceil(self.loop_rate / self.kinematics_rate - 1e-9))

    adc_reference: float = _p("V", "range", lo=1.0, hi=5.5,
                              doc="the ADC's reference (AVcc): the potentiometers span 0 V to it over their range")
    adc_noise: float = _p("LSB", "range", lo=0.0, hi=100.0,
                          doc="white noise on every potentiometer reading, RMS in counts of the 10-bit ADC")
    noise_seed: int = _p("-", "int_min", lo=0, hi=2 ** 63 - 1, typ=int,
                         doc="the seed of the readings' noise (numpy's default generator)")
    link_delay: float = _p("s", "range", lo=0.0, hi=1.0,
                           doc="the ground station's frames reach the board this long after they are sent (to the "
                               "board's tick)")


@dataclass(frozen=True)
class VerifyParams:
    # the upper bounds keep a verification within about a minute each (3 ms a point, 50 ms a step here)
    """The ``[verify]`` table of a parameter file: the verification's sweeps and the ports' physical damping.
    Each field's unit and meaning are in its metadata (``dataclasses.fields``) and in ``data/default.toml``.
    """
    workspace_samples: int = _p("-", "int_min", lo=4, hi=20000, typ=int, doc="points of the workspace sweep")
    payload_steps: int = _p("-", "int_min", lo=2, hi=1001, typ=int, doc="steps of the payload sweep")
    max_payload: float = _p("kg", doc="top of the payload sweep")
    port_damping_share: float = _p(
        "-", "nonneg", doc="the physical damping at a sampled port the law may count on (joint friction, the "
                          "motor's), as a share of the loop's D: with it the sampled port is passive while its OFP "
                          "index is above minus this damping")


@dataclass(frozen=True)
class RequirementsParams:
    """The ``[requirements]`` table of a parameter file: what every impedance loop must meet, checked by
    ``verify`` (``verify.requirements``) and met by ``tune`` (``synthesis``). Each field's unit and meaning
    are in its metadata (``dataclasses.fields``) and its source in ``data/default.toml``.
    """
    min_phase_margin: float = _p("deg", "range", lo=0.0, hi=90.0,
                                 doc="least phase margin of each loop sampled as it runs (one axis, broken at the "
                                     "plant's input)")
    min_gain_margin: float = _p("dB", "range", lo=0.0, hi=60.0,
                                doc="least gain margin of each loop sampled as it runs")
    min_delay_margin: float = _p("samples", "range", lo=0.0, hi=1e3,
                                 doc="least delay margin of each loop sampled as it runs, in its own samples (the "
                                     "extra delay it tolerates)")
    pole_tolerance: float = _p("-", "range", lo=0.0, hi=1.0,
                               doc="the realised natural frequency and damping ratio of each loop within this "
                                   "share of the design in every hybrid state (the mass it carries there against "
                                   "its design mass)")
    max_spectral_radius: float = _p("-", "range", lo=0.5, hi=1.0,
                                    doc="every sampled loop over the gains the board accepts, and the multi-rate "
                                        "manipulator law over the workspace, has a spectral radius below this")
    attitude_over_position: float = _p(
        "-", doc="least attitude / UAV position natural frequency: the reduced model (5) takes the attitude as "
                 "instantaneous, which holds while the attitude loop's phase lag at the position loop's frequency "
                 "stays small (about 18 deg at 5x with z = 0.8)")
    attitude_over_manipulator: float = _p(
        "-", doc="least attitude / manipulator natural frequency: the attitude loop absorbs the manipulator's "
                 "reaction moments (paper Sec. III-A) with the measured moment fed forward; what is left must be "
                 "within its bandwidth, so at least as fast (a phase lag below 90 deg at the manipulator's frequency)")
    gripper_over_manipulator: float = _p(
        "-", doc="least gripper / manipulator natural frequency: the tendon loop settles the grasp force while the "
                 "manipulator moves the object (paper Sec. III-C), so at least as fast as the manipulator loop")
    max_tick_share: float = _p(
        "-", "range", lo=0.05, hi=1.0,
        doc="most of a period at firmware.loop_rate that the flight firmware's worst tick may take, measured in "
            "simavr under the ground station's traffic (generate, arduino and verify refuse more)")
    min_ofp_share: float = _p(
        "-", "range", lo=0.0, hi=1.0,
        doc="least OFP index of a loop as a share of its damping D: by the passivity theorem the loop then stays "
            "stable against any environment whose input-feedforward shortage is below it; the report's OFP margin "
            "is the index less this")


@dataclass(frozen=True)
class Params:
    """A whole, validated parameter set (SI units), one field per table; ``source`` says where it came from."""
    environment: EnvironmentParams
    quadrotor: QuadrotorParams
    manipulator: DeltaParams
    mount: MountParams
    contact: ContactParams
    gripper: GripperParams
    object: ObjectParams
    states: StatesParams
    payload: PayloadParams
    gains: GainsParams
    firmware: FirmwareParams
    verify: VerifyParams
    requirements: RequirementsParams
    source: str = "default"

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("source")
        return d

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of all values (the parameter part of the manifest hash)."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()


def _fmt(v: Any) -> str:
    """A value as an error line quotes it (cut to a readable length)."""
    return shown(json.dumps(v) if isinstance(v, (str, list, tuple)) else repr(v))


_LEAF_KEYS = ("value", "unit", "source")


def _leaf_value(key: str, raw: Any, unit: str) -> Any:
    """The value of a plain value or a {value, unit, source} table; a table's unit must be the key's own:
    the toolkit converts nothing, so 0.1 with unit "mm" would otherwise be read as 0.1 m."""
    if isinstance(raw, dict):
        if "value" not in raw:
            raise ParameterError(f"{key}: missing key 'value' in its table (give e.g. {key.split('.')[-1]} = "
                                 f"{{ value = ..., unit = \"...\" }})")
        extra = [k for k in raw if k not in _LEAF_KEYS]
        if extra:
            raise ParameterError(f"{key}: unknown key '{shown(extra[0])}' in its table; allowed: "
                                 f"{', '.join(_LEAF_KEYS)}")
        given = raw.get("unit")
        if given is not None and str(given).replace(" ", "") != unit.replace(" ", ""):
            raise ParameterError(f"{key}: unit {_fmt(given)} given, but this key is in {unit} (give the value in "
                                 f"{unit}; units are not converted)")
        return raw["value"]
    return raw


FLOAT_LIMIT = 1e30  # the Arduino build's float holds about 1.2e-38 .. 3.4e38; products need headroom


def _in_float_range(v: float) -> bool:
    return v == 0 or 1 / FLOAT_LIMIT <= abs(v) <= FLOAT_LIMIT


def check_field(key: str, f: dataclasses.Field, v: Any) -> Any:
    """One value against its schema field (type, finiteness, sign or range); ParameterError naming ``key``.

    Parameters
    ----------
    key : str
        The dotted key, named in the error.
    f : dataclasses.Field
        The schema field (unit, kind, type, bounds in its metadata).
    v : object
        The value read.

    Returns
    -------
    object
        The value as the field's type (a tuple for a list).
    """
    md = f.metadata
    unit, kind, typ = md["unit"], md["kind"], md["typ"]
    if typ is tuple:
        n = md["length"]
        if not isinstance(v, (list, tuple)) or len(v) != n or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            raise ParameterError(f"{key} = {_fmt(v)}: must be a list of {n} numbers ({unit})")
        vals = tuple(float(x) for x in v)
        if not all(math.isfinite(x) for x in vals):
            raise ParameterError(f"{key} = {_fmt(v)}: must be finite numbers ({unit})")
        if not all(_in_float_range(x) for x in vals):
            raise ParameterError(f"{key} = {_fmt(v)}: every entry must be 0 or of a size in [{1 / FLOAT_LIMIT:g}, "
                                 f"{FLOAT_LIMIT:g}] (the float range of the Arduino build) ({unit})")
        if kind == "positive_vec" and not all(x > 0 for x in vals):
            raise ParameterError(f"{key} = {_fmt(v)}: every entry must be > 0 ({unit})")
        return vals
    if typ is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ParameterError(f"{key} = {_fmt(v)}: must be an integer ({unit})")
        if v < md["lo"]:
            raise ParameterError(f"{key} = {shown(v)}: must be an integer >= {md['lo']} ({unit})")
        if md["hi"] is not None and v > md["hi"]:
            raise ParameterError(f"{key} = {shown(v)}: must be an integer in [{md['lo']}, {md['hi']}] ({unit})")
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ParameterError(f"{key} = {_fmt(v)}: must be a number ({unit})")
    v = float(v)
    if not math.isfinite(v):
        raise ParameterError(f"{key} = {shown(v)}: must be a finite number ({unit})")
    if not _in_float_range(v):
        raise ParameterError(f"{key} = {v:g}: must be 0 or of a size in [{1 / FLOAT_LIMIT:g}, {FLOAT_LIMIT:g}] "
                             f"(the float range of the Arduino build) ({unit})")
    if kind == "positive" and not v > 0:
        raise ParameterError(f"{key} = {shown(v)}: must be > 0 ({unit})")
    if kind == "nonneg" and not v >= 0:
        raise ParameterError(f"{key} = {shown(v)}: must be >= 0 ({unit})")
    if kind == "range" and not (md["lo"] <= v <= md["hi"]):
        text = f"{v:g}" if v != 0 and not 1e-4 <= abs(v) < 1e6 else shown(v)
        raise ParameterError(f"{key} = {text}: must be in [{md['lo']:.6g}, {md['hi']:.6g}] ({unit})")
    return v


# keys that moved to another table: a file that still gives one is told where it went
MOVED = {f"verify.{k}": f"requirements.{k}" for k in ("attitude_over_position", "attitude_over_manipulator",
                                                      "gripper_over_manipulator", "min_ofp_share")}
# keys that a description of another kind replaced: a file that still gives one is told what to write
REPLACED = {"quadrotor.arm_length": "the rotors are a list now: give each one's position (m), axis and direction "
                                    "in [[quadrotor.rotors]] (see data/default.toml)"}


def _build(cls: type, data: dict, prefix: str) -> Any:
    if not isinstance(data, dict):
        raise ParameterError(f"{prefix.rstrip('.')} = {_fmt(data)}: must be a table")
    names = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
    for k in data:
        if prefix + k in REPLACED:
            raise ParameterError(f"{prefix}{k}: no longer a key; {REPLACED[prefix + k]}")
        if prefix + k in MOVED:
            raise ParameterError(f"{prefix}{k}: moved to {MOVED[prefix + k]} (write it in the "
                                 f"[{MOVED[prefix + k].rsplit('.', 1)[0]}] table)")
        if k not in names:
            _unknown_key(prefix, k, names)
    kwargs = {}
    for name, f in names.items():
        key = prefix + name
        if name not in data:
            unit = f.metadata.get("unit", "table") if f.metadata else "table"
            raise ParameterError(f"{key}: missing key ({unit})")
        if f.metadata and f.metadata["kind"] in ("rotors", "fingers"):
            continue                                   # below, once the table's own values are known
        if dataclasses.is_dataclass(f.type if isinstance(f.type, type) else _TYPES.get(f.type)):
            kwargs[name] = _build(_TYPES.get(f.type, f.type), data[name], key + ".")
        else:
            kwargs[name] = check_field(key, f, _leaf_value(key, data[name], f.metadata["unit"]))
    for name, f in names.items():
        if f.metadata and f.metadata["kind"] == "rotors":
            kwargs[name] = _build_rotors(prefix + name, data[name], kwargs)
        if f.metadata and f.metadata["kind"] == "fingers":
            kwargs[name] = _build_fingers(prefix + name, data[name], kwargs)
    return cls(**kwargs)


def _unknown_key(prefix: str, k: str, names, full: bool = True) -> None:
    """The one line for an unknown key: the nearest known one, if any, and every one allowed."""
    near = difflib.get_close_matches(k, names, n=1)
    hint = f" (did you mean '{prefix if full else ''}{near[0]}'?)" if near else ""
    raise ParameterError(f"{prefix}{shown(k)}: unknown key{hint}; allowed: {', '.join(names)}")


def _build_rotors(key: str, raw: Any, table: dict) -> tuple:
    """``[[quadrotor.rotors]]``: 1 to ``MAX_ROTORS`` tables, each a ``RotorParams`` whose left-out
    coefficients and limits are the table's (``ROTOR_DEFAULTS``); one line naming the rotor otherwise."""
    if not isinstance(raw, (list, tuple)) or not all(isinstance(r, dict) for r in raw):
        raise ParameterError(f"{key} = {_fmt(raw)}: must be a list of tables, one per rotor ([[{key}]] with "
                             "position, axis and direction)")
    if not 1 <= len(raw) <= MAX_ROTORS:
        raise ParameterError(f"{key}: {len(raw)} rotors; give 1 to {MAX_ROTORS}")
    fields = {f.name: f for f in dataclasses.fields(RotorParams)}
    out = []
    for i, r in enumerate(raw):
        at = f"{key}[{i}]"
        for k in r:
            if k not in fields:
                _unknown_key(f"{at}.", k, fields, full=False)
        vals = {}
        for name, f in fields.items():
            if name not in r or (r[name] is None and name in ROTOR_DEFAULTS):   # None: to_dict's "the table's"
                if name in ROTOR_DEFAULTS:
                    vals[name] = None                  # the table's, read where it is used (``rotor_value``)
                    continue
                if name == "axis":
                    vals[name] = (0.0, 0.0, -1.0)
                    continue
                raise ParameterError(f"{at}.{name}: missing key ({f.metadata['doc']})")
            v = _leaf_value(f"{at}.{name}", r[name], f.metadata["unit"])
            if name == "direction":
                if v not in ROTOR_DIRECTIONS:
                    raise ParameterError(f"{at}.direction = {_fmt(v)}: must be \"ccw\" or \"cw\" (seen from the "
                                         "tip of the rotor's axis)")
                vals[name] = v
            else:
                vals[name] = check_field(f"{at}.{name}", f, v)
        norm = math.sqrt(sum(x * x for x in vals["axis"]))
        if abs(norm - 1.0) > 1e-6:
            raise ParameterError(f"{at}.axis = {list(vals['axis'])}: must be a unit vector (its length is "
                                 f"{norm:.6g}) (-)")
        lo_v, hi_v = (table[k] if vals[k] is None else vals[k] for k in ("min_rotor_thrust", "max_rotor_thrust"))
        if lo_v >= hi_v:
            lo, hi = ((at if vals[k] is not None else key.rsplit(".", 1)[0]) + "." + k
                      for k in ("min_rotor_thrust", "max_rotor_thrust"))
            raise ParameterError(f"{lo} = {lo_v:g}: must be < {hi} = {hi_v:g} (N)")
        for j, other in enumerate(out):
            if math.dist(other.position, vals["position"]) < 1e-6:
                raise ParameterError(f"{at}.position = {list(vals['position'])}: the place of rotor {j} as well "
                                     "(m)")
        out.append(RotorParams(**vals))
    return tuple(out)


def _build_fingers(key: str, raw: Any, table: dict) -> tuple:
    """``[[gripper.fingers]]``: 2 to ``MAX_FINGERS`` tables, each a ``FingerParams`` with 1 to ``MAX_PHALANGES``
    phalanges (its three lists of one length, or none of them: the table's two-phalanx finger); fingers at
    distinct angles. One line naming the finger otherwise."""
    if not isinstance(raw, (list, tuple)) or not all(isinstance(r, dict) for r in raw):
        raise ParameterError(f"{key} = {_fmt(raw)}: must be a list of tables, one per finger ([[{key}]] with its "
                             "angle in deg)")
    if not 2 <= len(raw) <= MAX_FINGERS:
        raise ParameterError(f"{key}: {len(raw)} fingers; give 2 to {MAX_FINGERS} (one tendon closes them all)")
    fields = {f.name: f for f in dataclasses.fields(FingerParams)}
    out = []
    for i, r in enumerate(raw):
        at = f"{key}[{i}]"
        for k in r:
            if k not in fields:
                _unknown_key(f"{at}.", k, fields, full=False)
        if "angle" not in r:
            raise ParameterError(f"{at}.angle: missing key ({fields['angle'].metadata['doc']}, deg)")
        vals = {"angle": check_field(f"{at}.angle", fields["angle"], _leaf_value(f"{at}.angle", r["angle"], "deg"))}
        if vals["angle"] >= 360.0:
            raise ParameterError(f"{at}.angle = {vals['angle']:g}: must be in [0, 360) (deg)")
        given = [k for k in FINGER_LISTS if r.get(k) is not None]
        if not given:
            vals.update(dict.fromkeys(FINGER_LISTS))  # the table's two-phalanx finger (``finger_phalanges``)
        else:
            for k in FINGER_LISTS:
                if k not in given:
                    raise ParameterError(f"{at}.{k}: missing key ({fields[k].metadata['doc']}, "
                                         f"{fields[k].metadata['unit']}); give lengths, pulleys and springs "
                                         "together, one entry per phalanx, or none of them for the [gripper] "
                                         "table's two-phalanx finger")
                v = _leaf_value(f"{at}.{k}", r[k], fields[k].metadata["unit"])
                if not isinstance(v, (list, tuple)) or not 1 <= len(v) <= MAX_PHALANGES:
                    raise ParameterError(f"{at}.{k} = {_fmt(v)}: must be a list of 1 to {MAX_PHALANGES} values, "
                                         "one per phalanx, proximal first")
                sized = types.SimpleNamespace(metadata={**fields[k].metadata, "length": len(v)})
                vals[k] = check_field(f"{at}.{k}", sized, v)
            n = {k: len(vals[k]) for k in FINGER_LISTS}
            if len(set(n.values())) > 1:
                raise ParameterError(f"{at}: lengths has {n['lengths']} entries, pulleys {n['pulleys']}, springs "
                                     f"{n['springs']}: give one of each per phalanx")
        for j, other in enumerate(out):
            gap = abs((vals["angle"] - other.angle + 180.0) % 360.0 - 180.0)
            if gap < 1e-6:
                raise ParameterError(f"{at}.angle = {vals['angle']:g}: the place of finger {j} as well (deg)")
        out.append(FingerParams(**vals))
    return tuple(out)


_TYPES = {c.__name__: c for c in (EnvironmentParams, QuadrotorParams, RotorParams, DeltaParams, MountParams,
                                  ContactParams, GripperParams, ObjectParams, StatesParams, PayloadParams, LoopGains,
                                  GainsParams, FirmwareParams, VerifyParams, FingerParams,
                                  RequirementsParams)}


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and "value" not in v and isinstance(out.get(k), dict) and "value" not in out[k]:
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _cross_checks(p: Params) -> None:
    q = p.quadrotor
    if q.min_rotor_thrust >= q.max_rotor_thrust:
        raise ParameterError(f"quadrotor.min_rotor_thrust = {q.min_rotor_thrust}: must be < "
                             f"quadrotor.max_rotor_thrust = {q.max_rotor_thrust} (N)")
    s = p.states
    if s.dock_off_force >= s.dock_on_force:
        raise ParameterError(f"states.dock_off_force = {s.dock_off_force}: must be < states.dock_on_force = "
                             f"{s.dock_on_force} (N)")
    n = p.object.wall_normal_i
    if abs(math.sqrt(sum(x * x for x in n)) - 1.0) > 1e-6:
        raise ParameterError(f"object.wall_normal_i = {list(n)}: must be a unit vector (-)")
    d = p.manipulator
    if d.theta_min >= d.theta_max:
        raise ParameterError(f"manipulator.theta_min = {d.theta_min}: must be < "
                             f"manipulator.theta_max = {d.theta_max} (rad)")
    f = p.firmware
    if f.loop_rate > f.cpu_frequency / 1000:
        raise ParameterError(
            f"firmware.loop_rate = {f.loop_rate:g}: must be <= firmware.cpu_frequency / 1000 = "
            f"{f.cpu_frequency / 1000:g} "
            "(Hz; a control step takes well over 1,000 cycles)")
    if p.verify.max_payload < (p.payload.gripper_mass + p.payload.object_mass) * (1 - 1e-12):
        raise ParameterError(
            f"verify.max_payload = {p.verify.max_payload}: must be >= payload.gripper_mass + payload.object_mass = "
            f"{p.payload.gripper_mass + p.payload.object_mass:.6g} (kg)")


def default_toml_text() -> str:
    """The text of the default parameters, ``data/default.toml``.

    Returns
    -------
    str
        TOML.
    """
    return resources.files("flyinghand_sym").joinpath("data/default.toml").read_text()


def params_from_dict(data: dict, source: str = "<dict>") -> Params:
    """Validate a complete nested dict (plain values or {value, unit, source} tables) into Params.

    Parameters
    ----------
    data : dict
        Every table and key of ``default.toml``.
    source : str, default "<dict>"
        Where it came from (reports quote it).

    Returns
    -------
    Params
        Validated, in SI units.
    """
    data = {k: v for k, v in data.items() if k != "base"}
    p = _build(Params, data, "")
    p = dataclasses.replace(p, source=source)
    _cross_checks(p)
    return p


INPUT_LIMIT = 1 << 20  # bytes: a parameter or mission file is kilobytes


def read_input_text(path: Path, what: str, error: type, limit: int = INPUT_LIMIT) -> str:
    """The UTF-8 text of the regular file ``path``, at most ``limit`` bytes; anything else (missing, a
    folder, a FIFO or device, too large, not UTF-8) raises ``error`` with one line naming ``what``.

    Parameters
    ----------
    path : Path
        The file.
    what : str
        How the error line names it (``--params``).
    error : type
        The FlyingHandError subclass to raise.
    limit : int
        The largest size accepted (bytes).

    Returns
    -------
    str
        The file's text.
    """
    path = Path(path)
    try:
        st = path.stat()
    except OSError as e:
        raise error(f"{what} {path}: cannot read ({e.strerror})") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{what} {path}: a folder, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{what} {path}: not a regular file (a FIFO, socket or device is not read)")
    if st.st_size > limit:
        raise error(f"{what} {path}: {st.st_size} bytes, more than the {limit} a TOML file of this kind can need")
    try:
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as e:
        raise error(f"{what} {path}: cannot read ({e.strerror})") from None
    if len(data) > limit:
        raise error(f"{what} {path}: more than {limit} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{what} {path}: not UTF-8 text (byte {e.start}), so not a TOML file") from None


def shown(value, limit: int = 80) -> str:
    """``value`` as an error line quotes it: its text cut to ``limit`` characters, the length said.

    Parameters
    ----------
    value : object
        The value.
    limit : int, default 80
        The most characters quoted.

    Returns
    -------
    str
        The text to quote.
    """
    text = value if isinstance(value, str) else str(value)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} characters)"


def _leaf_keys(table: dict, prefix: str = "") -> list[str]:
    """The dotted keys a parsed parameter file sets (a ``{value = ..., unit = ...}`` table is one key)."""
    out = []
    for k, v in table.items():
        if isinstance(v, dict) and "value" not in v:
            out += _leaf_keys(v, f"{prefix}{k}.")
        else:
            out.append(prefix + k)
    return out


def _read_params_file(path: Path) -> dict:
    text = read_input_text(path, "--params", ParameterError)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"--params {path}: not valid TOML ({shown(str(e), 200)})") from None


def params_from_toml(text: str, source: str) -> Params:
    """The parameters of a parameter file's text (the defaults it overrides merged in, validated): what
    ``load_params`` does for a file, for text that is not (yet) one.

    Parameters
    ----------
    text : str
        TOML, full or partial (``base = "none"``: full).
    source : str
        Its name, in errors and in ``Params.source``.

    Returns
    -------
    Params
        Validated, in SI units.
    """
    try:
        user = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"--params {source}: not valid TOML ({shown(str(e), 200)})") from None
    return _params_of([(source, user)])


def _params_of(files: list) -> Params:
    defaults = tomllib.loads(default_toml_text())
    merged = defaults
    for name, user in files:
        base = user.get("base", "default")
        if base not in ("default", "none"):
            raise ParameterError(f"--params {name}: base = {_fmt(base)}: must be \"default\" or \"none\"")
        merged = user if base == "none" else _merge(merged, user)
    merged = {k: v for k, v in merged.items() if k != "base"} if len(files) > 1 else merged
    return params_from_dict(merged, source=" + ".join(name for name, _ in files))


def repeated_keys(paths) -> list[tuple[str, str, str]]:
    """The keys that two of the parameter files ``paths`` both set (the later one's value is taken).

    Parameters
    ----------
    paths : sequence of str or Path
        The files, in the order they are merged.

    Returns
    -------
    list of (str, str, str)
        (key, the earlier file, the later file), in the later files' order.
    """
    seen: dict[str, str] = {}
    out = []
    for path in map(Path, paths):
        for key in _leaf_keys(_read_params_file(path)):
            if key == "base":
                continue
            if key in seen:
                out.append((key, seen[key], str(path)))
            seen[key] = str(path)
    return out


def load_params(path=None) -> Params:
    """Load the defaults, override them with the TOML file at ``path`` (or the files, merged in order: a
    later file's key overrides an earlier one's, ``repeated_keys`` names them), validate.

    Raises
    ------
    ParameterError
        One line naming the file, the key, the value, what is allowed and the unit.

    Parameters
    ----------
    path : str, Path or sequence of them, optional
        TOML files overriding any of the defaults' keys (``base = "none"`` in a file: it is a whole set,
        the files before it are not merged in).

    Returns
    -------
    Params
        Validated, in SI units.
    """
    if path is None:
        return params_from_dict(tomllib.loads(default_toml_text()), source="default")
    paths = [Path(path)] if isinstance(path, (str, Path)) else [Path(x) for x in path]
    if not paths:
        return load_params(None)
    return _params_of([(str(x), _read_params_file(x)) for x in paths])


@functools.cache
def default_params() -> Params:
    """The defaults (``data/default.toml``), loaded once a process (``Params`` is immutable).

    Returns
    -------
    Params
        ``load_params()``.
    """
    return load_params()



def scalar_keys() -> list[str]:
    """Every scalar (number) key of the defaults, dotted (``quadrotor.mass``), in file order.

    Returns
    -------
    list of str
        The keys.
    """
    out: list[str] = []

    def walk(table: dict, prefix: str) -> None:
        for k, v in table.items():
            if isinstance(v, dict) and "value" not in v:
                walk(v, f"{prefix}{k}.")
            elif isinstance(v.get("value") if isinstance(v, dict) else v, (int, float)):
                out.append(prefix + k)

    walk(tomllib.loads(default_toml_text()), "")
    return out


def scaled_params_text(key: str, factor: float) -> str:
    """A parameter file (TOML text) setting the scalar ``key`` to its default times ``factor`` (an
    integer key rounded down, at least 0); the extreme-value sweeps are made of these.

    Parameters
    ----------
    key : str
        A dotted scalar key.
    factor : float
        The factor (-).

    Returns
    -------
    str
        TOML setting that one key.
    """
    table = tomllib.loads(default_toml_text())
    *path, name = key.split(".")
    for part in path:
        table = table[part]
    default = table[name]["value"] if isinstance(table[name], dict) else table[name]
    value = default * factor
    value = max(int(value), 0) if isinstance(default, int) else float(value)
    return f"[{'.'.join(path)}]\n{name} = {value!r}\n"
