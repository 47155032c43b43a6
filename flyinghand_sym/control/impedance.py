"""The generic impedance law and its gain design (paper (10), (13)).

Every controlled subsystem of the flying hand closes to the generalised loop (13)
    m p'' + D p' + K (p - p*) = d
with the law u = -K (p - p*) - D p' - u_FF once the internal dynamics eta are cancelled.
Gains are designed per axis from a natural frequency w (rad/s) and a damping ratio z (-):
    K = m w^2 (N/m),  D = 2 z m w (N*s/m).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..params import LoopGains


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
    """
    w, z = gains.natural_frequency, gains.damping_ratio
    return DesignedGains(mass, w, z, mass * w * w, 2.0 * z * mass * w)


def impedance_law(p, dp, p_ref, K, D, u_ff):
    """u = -K o (p - p*) - D o p' - u_FF, K and D per-axis (elementwise) gains (paper (10))."""
    n = len(p)
    return sp.Matrix([-K[i] * (p[i] - p_ref[i]) - D[i] * dp[i] - u_ff[i] for i in range(n)])


def closed_loop_storage(m, K, p, dp, p_ref):
    """Storage function V = T + P = 1/2 m |p'|^2 + 1/2 sum K_i (p_i - p*_i)^2 of the loop (13)."""
    n = len(p)
    T = sp.Rational(1, 2) * m * sum(dp[i] ** 2 for i in range(n))
    P = sp.Rational(1, 2) * sum(K[i] * (p[i] - p_ref[i]) ** 2 for i in range(n))
    return T, P


def design_attitude_gains(inertia, gains: LoopGains) -> tuple[list, list]:
    """K_R = J_i w^2 (N*m/rad), K_w = 2 z J_i w (N*m*s/rad) per body axis, J_i the principal inertias."""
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
    """Show dV/dt = p'^T d - p'^T D p' for V = T + P, given p'' of the closed loop (``ddp_closed``).

    ``m`` scalar mass, ``K``, ``D`` per-axis gains, ``p``, ``dp``, ``p_ref``, ``d`` symbol vectors,
    ``ddp_closed`` the closed-loop accelerations in terms of those symbols.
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
