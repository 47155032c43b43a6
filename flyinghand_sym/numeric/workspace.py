"""Numeric face of the delta model: IK/FK/Jacobian with clear errors, and the workspace sampler.

Everything here evaluates the catalogue's SymbolicFunctions through the one CasADi bridge, so the
numbers are those of the generated C.
"""

from __future__ import annotations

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
    th, st = (np.asarray(x) for x in to_casadi(dm.delta_ik(d)).map(pts.shape[1])(pts))
    par = np.asarray(to_casadi(dm.delta_singularity(d)).map(pts.shape[1])(th)[0]).reshape(-1)
    return bool(np.all(st.reshape(-1) == 0) and np.all(np.abs(par) >= d.singularity_tolerance))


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
