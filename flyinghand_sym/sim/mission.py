"""Missions: the UAV waypoints and timing, the object tracking window, the gripper's closing, the limits.

A mission is a TOML file (the default is ``data/mission.toml``, the paper's scenario). A user file
overrides any subset of its keys (``waypoint`` as a whole). Every problem is one line naming the key,
the value and what is allowed (exit code 2), as for parameter files.
"""

from __future__ import annotations

import bisect
import difflib
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..models.gripper import finger_length
from ..params import ParameterError, read_input_text, shown


class MissionError(ParameterError):
    """A mission file or value is invalid."""


@dataclass(frozen=True)
class Mission:
    """A validated mission: the start, the waypoints (s, m), the yaw, the grasp point, the tracking and
    closing times and the duration (s).
    """
    duration: float
    start_p: tuple
    yaw: float
    waypoints: tuple  # ((t, (x, y, z)), ...) increasing in t
    track_on: float
    track_off: float
    grasp_point_e: tuple
    stroke: tuple
    close_delay: float
    close_time: float
    max_penetration: float
    rotor_pinned: float
    source: str
    track_blend: float  # s: the minimum-jerk blend at each edge of the tracking window
    max_floor_penetration: float  # m: the object or a landing foot into the floor

    def setpoint(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """UAV setpoint p*_b_i (m) and its rate (m/s) at time t (s): rest at the start until the first
        waypoint, minimum-jerk segments between waypoints, rest after the last (a bisection: the cost does
        not grow with the number of waypoints)."""
        times = self._times()
        if t <= 0.0:
            return np.asarray(self.start_p, float), np.zeros(3)
        i = bisect.bisect_left(times, t)          # the first waypoint at or after t
        if i == len(times):
            return np.asarray(self.waypoints[-1][1], float), np.zeros(3)
        t1, p1 = self.waypoints[i][0], np.asarray(self.waypoints[i][1], float)
        t0, p0 = (0.0, np.asarray(self.start_p, float)) if i == 0 else (
            self.waypoints[i - 1][0], np.asarray(self.waypoints[i - 1][1], float))
        T = t1 - t0
        if T <= 0:
            return p1, np.zeros(3)
        s = (t - t0) / T
        h = s ** 3 * (10 - 15 * s + 6 * s * s)
        dh = 30 * s * s * (1 - s) ** 2 / T
        return p0 + h * (p1 - p0), dh * (p1 - p0)

    def _times(self) -> list:
        times = self.__dict__.get("_wp_times")
        if times is None:
            times = [tw for tw, _ in self.waypoints]
            object.__setattr__(self, "_wp_times", times)
        return times

    def tracking(self, t: float) -> bool:
        """Whether t (s) is inside the object-tracking window [enable_at, disable_at).

        Parameters
        ----------
        t : float
            Time (s).

        Returns
        -------
        bool
            Inside the window.
        """
        return self.track_on <= t < self.track_off

    def tracking_weight(self, t: float, detached_at: float | None = None) -> float:
        """The share w of the object tracking in the manipulator's setpoint, p* = w target + (1 - w) home.

        0 before enable_at, rising to 1 over ``track_blend`` by a minimum-jerk blend (10 s^3 - 15 s^4 +
        6 s^5: continuous with its first two derivatives), 1 until disable_at, and back to 0 over the
        same blend: the setpoint never steps at the window's edges. Once the object is off the wall
        (``detached_at``) there is nothing to track: w blends from its value then to 0 over the same time.

        Parameters
        ----------
        t : float
            Time (s).
        detached_at : float, optional
            When the object came off the wall (s).

        Returns
        -------
        float
            w in [0, 1].
        """
        T = self.track_blend

        def mj(x):
            x = min(max(x, 0.0), 1.0)
            return x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)

        def window(s):
            if T <= 0:
                return 1.0 if self.tracking(s) else 0.0
            return mj((s - self.track_on) / T) * (1.0 - mj((s - self.track_off) / T))

        if detached_at is None or t < detached_at:
            return window(t)
        if T <= 0:
            return 0.0
        return min(window(t), window(detached_at) * (1.0 - mj((t - detached_at) / T)))


def _num(key: str, v, kind: str = "nonneg", unit: str = "s") -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise MissionError(f"mission {key} = {shown(repr(v))}: must be a finite number ({unit})")
    if kind == "positive" and not v > 0:
        raise MissionError(f"mission {key} = {shown(repr(v))}: must be > 0 ({unit})")
    if kind == "nonneg" and not v >= 0:
        raise MissionError(f"mission {key} = {shown(repr(v))}: must be >= 0 ({unit})")
    if kind == "angle" and not -math.pi <= v <= math.pi:
        raise MissionError(f"mission {key} = {shown(repr(v))}: must be in [-pi, pi] ({unit})")
    return float(v)


def _vec(key: str, v, unit: str = "m", kind: str = "any") -> tuple:
    if not isinstance(v, list) or len(v) != 3:
        raise MissionError(f"mission {key} = {shown(repr(v))}: must be a list of 3 numbers ({unit})")
    return tuple(_num(key, x, kind, unit) for x in v)


def _get(d: dict, key: str, path: str):
    if not isinstance(d, dict):
        raise MissionError(f"mission {path.rstrip('.')} = {shown(repr(d))}: must be a table (see the default mission, "
                           "flyinghand_sym/data/mission.toml)")
    if key not in d:
        raise MissionError(f"mission {path}{key} is missing "
                           "(see the default mission, flyinghand_sym/data/mission.toml)")
    return d[key]


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def _unknown(key: str, path: str, known) -> MissionError:
    near = difflib.get_close_matches(key, list(known), n=1)
    hint = f" (did you mean '{path}{near[0]}'?)" if near else ""
    return MissionError(f"mission key '{path}{shown(key)}' is unknown{hint}; known: {', '.join(sorted(known))}")


def _check_keys(over: dict, base: dict, path: str) -> None:
    """Every key of a user's mission file, in every table and waypoint, must be one of the default's
    (a misspelt key would otherwise be ignored and its default used)."""
    for k, v in over.items():
        if k not in base:
            raise _unknown(k, path, base)
        if isinstance(v, dict) and isinstance(base[k], dict):
            _check_keys(v, base[k], f"{path}{k}.")
        elif k == "waypoint" and isinstance(v, list):
            for i, w in enumerate(v):
                for kk in (w if isinstance(w, dict) else {}):
                    if kk not in ("t", "p"):
                        raise _unknown(kk, f"waypoint[{i}].", ("t", "p"))


MAX_WAYPOINTS = 10000  # a mission is minutes of flight; each waypoint is a rest, so this is plenty


def default_mission_text() -> str:
    """The text of the default mission, ``data/mission.toml``.

    Returns
    -------
    str
        TOML.
    """
    return resources.files("flyinghand_sym").joinpath("data/mission.toml").read_text()


def load_mission(path: str | Path | None = None, overrides: dict | None = None, text: str | None = None) -> Mission:
    """The default mission, overridden by the TOML file at ``path`` (if any) and then by ``overrides``,
    validated.

    Parameters
    ----------
    path : str or Path, optional
        A mission file.
    overrides : dict, optional
        Keys as the mission file's tables (``{"gripper": {"close_delay": 0.4}}``), applied last.
    text : str, optional
        The file's text as already read (a campaign's record, so that every run flies the same mission):
        ``path`` is then not read, only named.

    Returns
    -------
    Mission
        Raises MissionError (exit 2) with one line naming the key, the value and what is allowed.
    """
    data = tomllib.loads(default_mission_text())
    source = "default mission"
    if path is not None:
        p = Path(path)
        if text is None:
            if not p.exists() and not p.is_symlink():
                raise MissionError(f"mission file {p}: not found")
            text = read_input_text(p, "mission file", MissionError)
        try:
            over = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise MissionError(f"mission file {p}: not valid TOML ({shown(str(e), 200)})") from None
        _check_keys(over, data, "")
        data = _merge(data, over)
        source = str(p)
    if overrides:
        _check_keys(overrides, data, "")
        data = _merge(data, overrides)
    duration = _num("duration", _get(data, "duration", ""), "positive")
    st = _get(data, "start", "")
    start_p = _vec("start.p_b_i", _get(st, "p_b_i", "start."))
    yaw = _num("start.yaw", _get(st, "yaw", "start."), "angle", "rad")
    wps, last = [], 0.0
    raw = _get(data, "waypoint", "")
    if not isinstance(raw, list) or not raw:
        raise MissionError("mission waypoint: must be a list of [[waypoint]] tables with t (s) and p (m)")
    if len(raw) > MAX_WAYPOINTS:
        raise MissionError(f"mission waypoint: {len(raw)} waypoints, more than the {MAX_WAYPOINTS} a mission may have")
    for i, w in enumerate(raw):
        t = _num(f"waypoint[{i}].t", _get(w, "t", f"waypoint[{i}]."))
        if t < last:
            raise MissionError(f"mission waypoint[{i}].t = {t}: must not be before the previous waypoint ({last} s)")
        last = t
        wps.append((t, _vec(f"waypoint[{i}].p", _get(w, "p", f"waypoint[{i}]."))))
    tr = _get(data, "tracking", "")
    on = _num("tracking.enable_at", _get(tr, "enable_at", "tracking."))
    off = _num("tracking.disable_at", _get(tr, "disable_at", "tracking."))
    if off < on:
        raise MissionError(f"mission tracking.disable_at = {off}: must be >= tracking.enable_at = {on} (s)")
    grasp = _vec("tracking.grasp_point_e", _get(tr, "grasp_point_e", "tracking."))
    stroke = _vec("tracking.stroke", _get(tr, "stroke", "tracking."), kind="nonneg")
    blend = _num("tracking.blend", _get(tr, "blend", "tracking."), "nonneg")
    gr = _get(data, "gripper", "")
    delay = _num("gripper.close_delay", _get(gr, "close_delay", "gripper."))
    ctime = _num("gripper.close_time", _get(gr, "close_time", "gripper."), "positive")
    lim = _get(data, "limits", "")
    pen = _num("limits.max_penetration", _get(lim, "max_penetration", "limits."), "positive", "m")
    pinned = _num("limits.rotor_pinned", _get(lim, "rotor_pinned", "limits."), "positive")
    floor = _num("limits.max_floor_penetration", _get(lim, "max_floor_penetration", "limits."), "positive", "m")
    return Mission(duration, start_p, yaw, tuple(wps), on, off, grasp, stroke, delay, ctime, pen, pinned, source,
                   blend, floor)




def min_jerk_peak(dp: np.ndarray, T: float, n: int = 201) -> tuple[np.ndarray, np.ndarray]:
    """Times (as fractions of T) and accelerations (m/s^2) of the minimum-jerk segment dp over T (s).

    Parameters
    ----------
    dp : numpy.ndarray
        The segment's displacement (m, 3).
    T : float
        Its duration (s).
    n : int, default 201
        Samples.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        s (n,) and the accelerations (n x 3).
    """
    s = np.linspace(0.0, 1.0, n)
    return s, np.outer(60 * s - 180 * s ** 2 + 120 * s ** 3, dp) / T ** 2


def check_feasible(mission: Mission, params) -> None:
    """Raise MissionError, naming the key, when the mission cannot be flown with these parameters:

    - the UAV cannot hold its stack level (the hover trim, ``hover_thrusts``: the manipulator, gripper
      and, once grasped, the object at the effector anywhere in the tracking's stroke box, every rotor
      within [min_rotor_thrust, max_rotor_thrust]);
    - a waypoint is closer to the wall than the rotor arms, or puts the palm (the effector at home)
      through the wall; the hand starts touching the object (its open fingers, a sphere of
      finger_base_radius + the longest finger + phalanx_radius about the effector, at the start);
    - the start puts the landing feet (level, quadrotor.gear_depth below the c.g.) below the floor, or
      the object on its mount reaches into the floor (a waypoint below the floor lands the UAV: it
      presses on its feet);
    - the tracking's stroke box leaves the delta's workspace (its corners, edge and face centres), or
      ``manipulator.setpoint_box`` (the flight firmware would refuse those setpoints);
    - a minimum-jerk segment asks for an acceleration the rotors cannot give upright: total thrust at
      most 4 f_max for the UAV with the heaviest stack, its axis within quadrotor.max_tilt of the
      vertical (the UAV law's limit; a descent faster than free fall would turn the UAV over). A segment
      of zero duration is a step of the setpoint, which the impedance law takes as it can.

    Parameters
    ----------
    mission : Mission
        The mission.
    params : Params
        The parameter set.
    """
    from ..frames import rpy_matrix

    R_m_b, p_m_b = np.asarray(rpy_matrix(params.mount.rpy_m_b), float), np.asarray(params.mount.p_m_b, float)
    home, half = np.asarray(params.manipulator.home, float), np.asarray(mission.stroke, float)
    box = [home + corner * half for corner in np.array(np.meshgrid(*[[-1, 0, 1]] * 3)).reshape(3, -1).T]
    pts = [("start.p_b_i", 0.0, np.asarray(mission.start_p, float))]
    pts += [(f"waypoint[{i}].p", t, np.asarray(p, float)) for i, (t, p) in enumerate(mission.waypoints)]
    g = _Feasibility(R_m_b, p_m_b, home, half, box, pts)
    _check_hover(params, g)
    _check_clearances(mission, params, g)
    _check_stroke(params, g)
    _check_segments(params, g)


@dataclass(frozen=True)
class _Feasibility:
    """What the pre-flight checks share: the mount, the stroke box about home (its corners, edge and face
    centres, the centre) and the mission's points (key, time, position)."""

    R_m_b: np.ndarray
    p_m_b: np.ndarray
    home: np.ndarray
    half: np.ndarray
    box: list
    pts: list


def _check_hover(params, g: _Feasibility) -> None:
    """The UAV holds its stack level (the hover trim) with the effector anywhere in the stroke box."""
    from ..control.uav import STATES, stack_mass
    from ..models.quadrotor import hover_margin, rotor_geometry

    q = params.quadrotor
    geo = rotor_geometry(q)
    for state in ("free_flight", "aerial_grasp"):
        m_s = stack_mass(params, STATES[state])
        for p_e in [g.home, *g.box]:
            room, i, f = hover_margin(params, m_s, g.p_m_b + g.R_m_b @ p_e)
            if room < 0:
                at_home = bool(np.allclose(p_e, g.home))
                where = "at manipulator.home" if at_home else f"at {_fmt(p_e)} m in F_m, a corner of the stroke box"
                raise MissionError(
                    f"{'parameters' if at_home else 'mission tracking.stroke'}: the UAV cannot hover level with its "
                    f"stack ({m_s:.3g} kg of manipulator, "
                    f"gripper{' and object' if state == 'aerial_grasp' else ''} at the effector, {where}): rotor "
                    f"{i + 1} "
                    f"would need {f[i]:.3g} N, outside [{geo['min'][i]:g}, {geo['max'][i]:g}] N "
                    f"(quadrotor.min_rotor_thrust, max_rotor_thrust; {(q.mass + m_s) * params.environment.gravity:.3g}"
                    " N of weight, payload and mount.p_m_b set the moment)")


def _check_clearances(mission: Mission, params, g: _Feasibility) -> None:
    """The hand starts clear of the object; the object and the landing feet above the floor; every point
    farther from the wall than the rotor arms, the palm not through it."""
    q, gp = params.quadrotor, params.gripper
    n = np.asarray(params.object.wall_normal_i, float)
    c = np.asarray(params.object.position_i, float)
    cy, sy = math.cos(mission.yaw), math.sin(mission.yaw)
    R0 = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    reach = gp.finger_base_radius + finger_length(gp) + gp.phalanx_radius
    palm = np.asarray(mission.start_p, float) + R0 @ (g.p_m_b + g.R_m_b @ g.home)
    clear = float(np.linalg.norm(palm - c)) - params.object.radius - reach
    if clear <= 0:
        raise MissionError(f"mission start.p_b_i = {_fmt(mission.start_p)}: the hand starts touching the object (the "
                           f"palm {_fmt(palm)} m, the open fingers reaching {reach:.3g} m, the object's centre "
                           f"{float(np.linalg.norm(palm - c)):.3g} m away; mount.p_m_b = {_fmt(g.p_m_b)}) (m)")
    z_floor = -params.environment.floor_height
    if c[2] + params.object.radius > z_floor:
        raise MissionError(f"parameters object.position_i = {_fmt(c)}: the object (radius {params.object.radius:g} m) "
                           f"reaches {c[2] + params.object.radius - z_floor:.3g} m into the floor at z_i = "
                           f"{z_floor:g} (environment.floor_height = {params.environment.floor_height:g}, F_i z "
                           "down) (m)")
    below = mission.start_p[2] + q.gear_depth - z_floor
    if below > 0:
        raise MissionError(f"mission start.p_b_i = {_fmt(mission.start_p)}: puts the landing feet {below:.3g} m into "
                           f"the floor (the feet quadrotor.gear_depth = {q.gear_depth:g} m below the c.g., the floor "
                           f"at z_i = {z_floor:g}, F_i z down) (m)")
    from ..models.quadrotor import rotor_reach

    arms = rotor_reach(q)
    for key, _, p in g.pts:
        gap = float(n @ (p - c)) + params.object.radius
        if gap < arms:
            raise MissionError(f"mission {key} = {_fmt(p)}: {gap:.3g} m from the wall (on its free side along "
                               f"object.wall_normal_i), closer than the rotors reach ({arms:g} m from the z_b "
                               "axis, quadrotor.rotors) (m)")
        palm_gap = float(n @ (p + R0 @ (g.p_m_b + g.R_m_b @ g.home) - c)) + params.object.radius
        if palm_gap < 0:
            raise MissionError(f"mission {key} = {_fmt(p)}: puts the palm {-palm_gap:.3g} m through the wall (the "
                               f"effector at manipulator.home, mount.p_m_b = {_fmt(g.p_m_b)}) (m)")


def _check_stroke(params, g: _Feasibility) -> None:
    """The tracking's stroke box within ``manipulator.setpoint_box`` and the delta's workspace."""
    from ..numeric.workspace import Delta, UnreachableError

    box_fw = np.asarray(params.manipulator.setpoint_box, float)
    if np.any(g.half > box_fw * (1 + 1e-12)):
        raise MissionError(f"mission tracking.stroke = {_fmt(g.half)}: exceeds manipulator.setpoint_box = "
                           f"{_fmt(box_fw)}, the box about home the firmware takes setpoints in (m)")
    delta = Delta(params.manipulator)
    for p in g.box:  # corners, edges, faces, centre
        try:
            delta.ik(p)
        except UnreachableError as e:
            raise MissionError(f"mission tracking.stroke = {_fmt(g.half)}: the stroke box about manipulator.home "
                               f"= {_fmt(g.home)} leaves the workspace: {e} (m)") from None


def _check_segments(params, g: _Feasibility) -> None:
    """Every minimum-jerk segment within the rotors' thrust upright, with the heaviest stack; a refusal says
    how long the segment needs."""
    from ..control.uav import STATES, stack_mass
    from ..models.quadrotor import thrust_range

    q, grav = params.quadrotor, params.environment.gravity
    m = q.mass + stack_mass(params, STATES["aerial_grasp"])
    f_max = thrust_range(q)[1]
    cos_tilt = math.cos(q.max_tilt)

    def worst(dp, T):
        s, a = min_jerk_peak(dp, T)
        F = m * (a - np.array([0.0, 0.0, grav]))            # thrust force, F_i z down
        norm = np.linalg.norm(F, axis=1)
        bad = (norm > f_max) | (-F[:, 2] < cos_tilt * norm)
        return s, a, bad

    def needs(dp, T):
        for _ in range(2000):     # hover is feasible (checked above): a slower segment is eventually flyable
            if not worst(dp, T)[2].any():
                break
            T *= 1.05
        return T

    for (k0, t0, p0), (key, t1, p1) in zip(g.pts, g.pts[1:]):
        T = t1 - t0
        if not np.any(p1 != p0):
            continue
        if T <= 0:     # a step of the setpoint: no controller follows it (the rotors saturate, it diverges)
            raise MissionError(
                f"mission {key}: at t = {t1:g} s, the same time as {k0}, {np.linalg.norm(p1 - p0):.4g} m from it "
                f"({_fmt(p1 - p0)} m): a step of the setpoint no controller can follow; give {key[:-2]}.t a later time "
                f"(the minimum-jerk segment needs about {needs(p1 - p0, 0.01):.2g} s or more) (s)")
        s, a, bad = worst(p1 - p0, T)
        if not bad.any():
            continue
        i = int(np.argmax(np.linalg.norm(a, axis=1) * bad))  # the largest of the accelerations it cannot give
        T_ok = needs(p1 - p0, T)
        raise MissionError(
            f"mission {key}: the minimum-jerk segment from {k0} ({_fmt(p1 - p0)} m in {T:g} s) asks for "
            f"{_fmt(a[i])} m/s^2 at t = {t0 + s[i] * T:.3g} s, which the rotors cannot give upright (thrust <= "
            f"{f_max:g} N for {m:g} kg, tilt <= quadrotor.max_tilt = {math.degrees(q.max_tilt):.3g} deg); it needs "
            f"about {T_ok:.2g} s or more (s)")


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x + 0.0:.4g}" for x in np.asarray(v, float).reshape(-1)) + "]"
