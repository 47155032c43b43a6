"""Numeric face of the delta model: IK/FK/Jacobian with clear errors, and the workspace sampler.

Everything here evaluates the catalogue's SymbolicFunctions through the one CasADi bridge, so the
numbers are those of the generated C.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..models import delta as dm
from ..params import DeltaParams, FlyingHandError, ParameterError, Params
from ..status import IkStatus, KinStatus
from .bridge import evaluate, to_casadi


class UnreachableError(FlyingHandError):
    """A setpoint outside the delta's workspace, or joint angles with no assembly."""

    exit_code = 2


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in np.asarray(v).reshape(-1)) + "]"


def _finite(name: str, v, unit: str) -> np.ndarray:
    """``v`` as three floats; ValueError naming it unless all are finite (the model's compares would
    otherwise pass a NaN through as a result)."""
    x = np.asarray(v, float).reshape(-1)
    if x.size != 3 or not np.all(np.isfinite(x)):
        raise ValueError(f"{name} = {_fmt(x)} {unit}: must be 3 finite numbers")
    return x


class Delta:
    """The delta of one parameter set. Methods take and return NumPy arrays in SI units."""

    def __init__(self, d: DeltaParams):
        self.params = d
        self._ik, self._fk = dm.delta_ik(d), dm.delta_fk(d)
        self._jac, self._sing = dm.delta_jacobian(d), dm.delta_singularity(d)

    def ik(self, p_e_m) -> np.ndarray:
        """Joint angles (rad) for effector position p_e_m (m, F_m). Raises UnreachableError."""
        p_e_m = _finite("p_e_m", p_e_m, "m")
        r = evaluate(self._ik, p_e_m=p_e_m)
        st = IkStatus(int(r["status"][0]))
        if st == IkStatus.UNREACHABLE:
            raise UnreachableError(f"p_e_m = {_fmt(p_e_m)} m is out of the delta's reach")
        if st == IkStatus.BEYOND_STOP:
            raise UnreachableError(f"p_e_m = {_fmt(p_e_m)} m needs theta = {_fmt(r['theta'])} rad, beyond the "
                                   f"joint stops [{self.params.theta_min:.4g}, {self.params.theta_max:.4g}] rad")
        return r["theta"]

    def fk(self, theta) -> np.ndarray:
        """Effector position p_e_m (m, F_m) for joint angles theta (rad). Raises UnreachableError."""
        r = evaluate(self._fk, theta=_finite("theta", theta, "rad"))
        if KinStatus(int(r["status"][0])) != KinStatus.OK:
            raise UnreachableError(f"theta = {_fmt(theta)} rad: the forearms cannot close (no assembly)")
        return r["p_e_m"]

    def jacobian(self, theta) -> np.ndarray:
        """3x3 J with p' = J theta' (m/rad)."""
        r = evaluate(self._jac, theta=_finite("theta", theta, "rad"))
        st = KinStatus(int(r["status"][0]))
        if st == KinStatus.NO_ASSEMBLY:
            raise UnreachableError(f"theta = {_fmt(theta)} rad: no assembly")
        if st == KinStatus.SINGULAR:
            raise UnreachableError(f"theta = {_fmt(theta)} rad: parallel singularity (|det A|/L_f^3 < "
                                   f"{self.params.singularity_tolerance:g})")
        return r["J"].reshape(3, 3, order="F")

    def singularity(self, theta) -> tuple[float, float]:
        """(det A / L_f^3, prod beta / (L_u L_f)^3): parallel and serial singularity measures (-)."""
        r = evaluate(self._sing, theta=_finite("theta", theta, "rad"))
        return float(r["parallel"][0]), float(r["serial"][0])

    def condition(self, theta) -> float:
        """2-norm condition number of J (-)."""
        return float(np.linalg.cond(self.jacobian(theta)))


@dataclass
class Workspace:
    """Sampled workspace of the delta: points (m, F_m), their joint angles (rad) and singularity measures."""
    theta: np.ndarray  # (n, 3) rad
    points: np.ndarray  # (n, 3) m, in F_m
    parallel: np.ndarray  # (n,) det A / L_f^3
    serial: np.ndarray  # (n,)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.points.min(axis=0), self.points.max(axis=0)


def sample_workspace(d: DeltaParams, per_axis: int = 13) -> Workspace:
    """Joint-space grid over [theta_min, theta_max]^3 mapped through FK, kept where it assembles and is
    away from parallel singularities. Vectorised through CasADi's map.

    Parameters
    ----------
    d : DeltaParams
        The delta.
    per_axis : int, default 13
        Grid points per joint.

    Returns
    -------
    Workspace
        The points (m, F_m), their joint angles (rad) and singularity measures.
    """
    g = np.linspace(d.theta_min, d.theta_max, per_axis)
    th = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1)
    fk = to_casadi(dm.delta_fk(d)).map(th.shape[1])
    sg = to_casadi(dm.delta_singularity(d)).map(th.shape[1])
    p, st = (np.asarray(x) for x in fk(th))
    par, ser, st2 = (np.asarray(x) for x in sg(th))
    ok = (st.reshape(-1) == 0) & (np.abs(par.reshape(-1)) >= d.singularity_tolerance)
    return Workspace(th[:, ok].T, p[:, ok].T, par.reshape(-1)[ok], ser.reshape(-1)[ok])


def box_reachable(d: DeltaParams, half, n: int = 7) -> bool:
    """Every point of an n x n x n grid over the box manipulator.home +- half (m, F_m) is reached by the IK
    within the joint stops and at least singularity_tolerance away from a parallel singularity.

    Parameters
    ----------
    d : DeltaParams
        The delta.
    half : sequence of 3
        The box's half-widths (m).
    n : int, default 7
        Grid points per axis (odd: the centre is on it).

    Returns
    -------
    bool
        The whole grid is reachable.
    """
    g = np.linspace(-1.0, 1.0, n)
    pts = (np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1) * np.asarray(half, float)[:, None]
           + np.asarray(d.home, float)[:, None])
    return bool(np.all(_reached(d, pts)))


def _reached(d: DeltaParams, pts: np.ndarray) -> np.ndarray:
    """Which of the points (3 x n, m, F_m) the IK reaches within the stops, away from a parallel singularity."""
    th, st = (np.asarray(x) for x in to_casadi(dm.delta_ik(d)).map(pts.shape[1])(pts))
    par = np.asarray(to_casadi(dm.delta_singularity(d)).map(pts.shape[1])(th)[0]).reshape(-1)
    return (st.reshape(-1) == 0) & (np.abs(par) >= d.singularity_tolerance)


def reach_along(d: DeltaParams, axis: int, step: float = 1e-3) -> tuple[float, float] | None:
    """The interval of the line through ``manipulator.home`` along ``axis`` (0 x, 1 y, 2 z of F_m) that the
    delta reaches about home without a gap (``box_reachable``'s test), to ``step``.

    Parameters
    ----------
    d : DeltaParams
        The delta.
    axis : int
        0, 1 or 2.
    step : float, default 1e-3
        The scan's spacing (m).

    Returns
    -------
    (float, float) or None
        The coordinate's reachable interval (m), None when home itself is not reached.
    """
    span = 2.0 * (d.upper_arm + d.forearm + d.base_radius)
    c = float(d.home[axis])
    coords = np.arange(c - span, c + span + step / 2, step)
    pts = np.repeat(np.asarray(d.home, float)[:, None], coords.size, axis=1)
    pts[axis] = coords
    ok = _reached(d, pts)
    i0 = int(np.argmin(np.abs(coords - c)))
    if not ok[i0]:
        return None
    lo, hi = i0, i0
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < coords.size - 1 and ok[hi + 1]:
        hi += 1
    return float(coords[lo]), float(coords[hi])


def setpoint_box_refusal(d: DeltaParams, n: int = 15) -> str | None:
    """Why ``manipulator.setpoint_box`` about ``manipulator.home`` cannot be the flight firmware's box (the IK
    fails within the stops, or near a singularity, on an n^3 grid over it), with how to fix it in numbers:
    where the delta reaches along each axis through home, the home that would hold the box, or the largest
    box about this home; None when the box is reachable.

    Parameters
    ----------
    d : DeltaParams
        The delta.
    n : int, default 15
        Grid points per axis.

    Returns
    -------
    str or None
        The one-line refusal.
    """
    box = np.asarray(d.setpoint_box, float)
    if box_reachable(d, box, n):
        return None
    head = (f"manipulator.setpoint_box = {_fmt(box)}: the box about manipulator.home = {_fmt(d.home)} leaves the "
            f"delta's workspace (the IK fails within the stops, or near a singularity, on a {n}^3 grid over it)")
    fixes = []
    for axis, name in enumerate("xyz"):
        r = reach_along(d, axis)
        if r is None:
            continue
        lo, hi = r
        if d.home[axis] - box[axis] >= lo - 1e-12 and d.home[axis] + box[axis] <= hi + 1e-12:
            continue
        fixes.append(f"along {name}_m the delta reaches [{lo:.3f}, {hi:.3f}] m through home")
        if hi - lo >= 2 * box[axis]:
            lo_h, hi_h = lo + box[axis], hi - box[axis]
            home = list(d.home)
            home[axis] = min(max(home[axis], lo_h), hi_h)
            if box_reachable(dataclasses.replace(d, home=tuple(home)), box, n):
                fixes.append(f"move manipulator.home to {_fmt(home)}")
    if not any(f.startswith("move") for f in fixes):
        # the corners fail, not the axes: the homes along z_m (the delta's reach is longest there) that hold
        # the whole box, scanned at 1 mm
        r = reach_along(d, 2)
        if r is not None:
            zs = np.arange(r[0] + box[2], r[1] - box[2] + 5e-4, 1e-3)
            ok = [box_reachable(dataclasses.replace(d, home=(d.home[0], d.home[1], float(z))), box, n) for z in zs]
            if any(ok):
                i = min((k for k in range(len(zs)) if ok[k]), key=lambda k: abs(zs[k] - d.home[2]))
                lo, hi = i, i
                while lo > 0 and ok[lo - 1]:
                    lo -= 1
                while hi < len(zs) - 1 and ok[hi + 1]:
                    hi += 1
                fixes.append(f"move manipulator.home to z_m = {zs[i]:.3f} m (the whole box holds for z_m from "
                             f"{zs[lo]:.3f} to {zs[hi]:.3f} m)")
    s_lo, s_hi = 0.0, 1.0          # the largest uniform shrink of the box about this home that is reached
    for _ in range(20):
        mid = 0.5 * (s_lo + s_hi)
        if box_reachable(d, box * mid, n):
            s_lo = mid
        else:
            s_hi = mid
    if s_lo > 0:
        fixes.append(f"shrink manipulator.setpoint_box to {_fmt(np.floor(box * s_lo * 1e4) / 1e4)}")
    return head + ": " + "; or ".join(fixes) + " (m)" if fixes else head + " (m)"


def require_workspace(params: Params) -> None:
    """Raise ParameterError unless the geometry has a reachable workspace and the home point is in it.

    Parameters
    ----------
    params : Params
        The parameter set (``manipulator``).
    """
    d = params.manipulator
    ws = sample_workspace(d, per_axis=7)
    if len(ws.points) == 0:
        raise ParameterError(
            f"manipulator: geometry base_radius = {d.base_radius} m, effector_radius = {d.effector_radius} m, "
            f"upper_arm = {d.upper_arm} m, forearm = {d.forearm} m has no reachable workspace within the joint "
            f"stops [{d.theta_min}, {d.theta_max}] rad")
    try:
        Delta(d).ik(d.home)
    except UnreachableError as e:
        raise ParameterError(f"manipulator.home = {_fmt(d.home)}: not reachable ({e}) (m)") from None
