"""Missions: the UAV waypoints and timing, the object tracking window, the gripper's closing, the limits.

A mission is a TOML file (the default is ``data/mission.toml``, the paper's scenario). A user file
overrides any subset of its keys (``waypoint`` as a whole). Every problem is one line naming the key,
the value and what is allowed (exit code 2), as for parameter files.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..params import ParameterError


class MissionError(ParameterError):
    """A mission file or value is invalid."""


@dataclass(frozen=True)
class Mission:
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

    def setpoint(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """UAV setpoint p*_b_i and its rate at time t (s): rest at the start until the first waypoint,
        minimum-jerk segments between waypoints, rest after the last."""
        pts = [(0.0, np.asarray(self.start_p, float))] + [(tw, np.asarray(p, float)) for tw, p in self.waypoints]
        if t <= pts[0][0]:
            return pts[0][1].copy(), np.zeros(3)
        for (t0, p0), (t1, p1) in zip(pts, pts[1:]):
            if t <= t1:
                T = t1 - t0
                if T <= 0:
                    return p1.copy(), np.zeros(3)
                s = (t - t0) / T
                h = s ** 3 * (10 - 15 * s + 6 * s * s)
                dh = 30 * s * s * (1 - s) ** 2 / T
                return p0 + h * (p1 - p0), dh * (p1 - p0)
        return pts[-1][1].copy(), np.zeros(3)

    def tracking(self, t: float) -> bool:
        return self.track_on <= t < self.track_off


def _num(key: str, v, kind: str = "nonneg", unit: str = "s") -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise MissionError(f"mission {key} = {v!r}: must be a finite number ({unit})")
    if kind == "positive" and not v > 0:
        raise MissionError(f"mission {key} = {v!r}: must be > 0 ({unit})")
    if kind == "nonneg" and not v >= 0:
        raise MissionError(f"mission {key} = {v!r}: must be >= 0 ({unit})")
    return float(v)


def _vec(key: str, v, unit: str = "m", kind: str = "any") -> tuple:
    if not isinstance(v, list) or len(v) != 3:
        raise MissionError(f"mission {key} = {v!r}: must be a list of 3 numbers ({unit})")
    return tuple(_num(key, x, kind, unit) for x in v)


def _get(d: dict, key: str, path: str):
    if key not in d:
        raise MissionError(f"mission {path}{key} is missing (see the default mission, flyinghand_sym/data/mission.toml)")
    return d[key]


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def default_mission_text() -> str:
    return resources.files("flyinghand_sym").joinpath("data/mission.toml").read_text()


def load_mission(path: str | Path | None = None) -> Mission:
    data = tomllib.loads(default_mission_text())
    source = "default mission"
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise MissionError(f"mission file {p}: not found")
        try:
            over = tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError as e:
            raise MissionError(f"mission file {p}: not valid TOML ({e})") from None
        known = set(data)
        for k in over:
            if k not in known:
                raise MissionError(f"mission key {k!r} is unknown; known: {', '.join(sorted(known))}")
        data = _merge(data, over)
        source = str(p)
    duration = _num("duration", _get(data, "duration", ""), "positive")
    st = _get(data, "start", "")
    start_p = _vec("start.p_b_i", _get(st, "p_b_i", "start."))
    yaw = _num("start.yaw", _get(st, "yaw", "start."), "any", "rad")
    wps, last = [], 0.0
    raw = _get(data, "waypoint", "")
    if not isinstance(raw, list) or not raw:
        raise MissionError("mission waypoint: must be a list of [[waypoint]] tables with t (s) and p (m)")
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
    gr = _get(data, "gripper", "")
    delay = _num("gripper.close_delay", _get(gr, "close_delay", "gripper."))
    ctime = _num("gripper.close_time", _get(gr, "close_time", "gripper."), "positive")
    lim = _get(data, "limits", "")
    pen = _num("limits.max_penetration", _get(lim, "max_penetration", "limits."), "positive", "m")
    pinned = _num("limits.rotor_pinned", _get(lim, "rotor_pinned", "limits."), "positive")
    return Mission(duration, start_p, yaw, tuple(wps), on, off, grasp, stroke, delay, ctime, pen, pinned, source)
