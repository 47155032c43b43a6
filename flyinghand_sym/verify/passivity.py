"""Passivity of the closed loops: the symbolic storage-function identity and python-control's indices.

Output-feedback passivity index rho (OFP): the largest rho with  int d^T y >= rho int y^T y ; a system
is output strictly passive when rho > 0. Input-feedforward index nu (IFP): the largest nu with
int d^T y >= nu int d^T d. python-control computes both with an LMI (needs cvxopt).
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from ..control.impedance import StorageProof, prove_storage_identity  # noqa: F401  (re-exported)


@dataclass(frozen=True)
class PassivityIndices:
    """OFP and IFP indices of a loop (None when the LMI is infeasible), notes, and whether it is passive."""
    ofp_index: float | None  # None when not output strictly passive (LMI infeasible)
    ifp_index: float | None
    ofp_note: str
    ifp_note: str
    passive: bool  # python-control's ispassive at index 0


def _soft_import_cvxopt():
    try:
        import cvxopt  # noqa: F401
    except ModuleNotFoundError as e:  # pragma: no cover - cvxopt is a pinned dependency
        raise ModuleNotFoundError("passivity indices need cvxopt: pip install cvxopt") from e


def passivity_indices(sys: ct.StateSpace) -> PassivityIndices:
    """OFP and IFP indices of ``sys`` (square, d -> p'), an infeasible LMI reported, not raised.

    Parameters
    ----------
    sys : control.StateSpace
        A square system, input d (N), output p' (m/s).

    Returns
    -------
    PassivityIndices
        The OFP and IFP indices (None when an LMI is infeasible) with notes.

    References
    ----------
    Paper Lemma 6; python-control's ``get_output_fb_index``, ``get_input_ff_index``.
    """
    _soft_import_cvxopt()
    notes = {}
    vals = {}
    for key, fn in (("ofp", ct.get_output_fb_index), ("ifp", ct.get_input_ff_index)):
        try:
            vals[key] = float(fn(sys))
            notes[key] = "LMI solved"
            if key == "ofp" and vals[key] <= 0:
                notes[key] = f"LMI solved, index {vals[key]:.6g} <= 0: not output strictly passive"
        except RuntimeError as e:
            vals[key] = None
            notes[key] = ("not output strictly passive (LMI infeasible)" if key == "ofp"
                          else "not input feedforward passive (LMI infeasible)") + f": {e}"
    try:
        passive = bool(ct.ispassive(sys))
    except RuntimeError:
        passive = False
    except ValueError:
        # cvxopt failed on the LMI at index 0 (python-control: "probably ill conditioned", a loop far faster
        # than the others); passive is IFP with nu = 0, which the index's own LMI decides
        passive = vals["ifp"] is not None and vals["ifp"] >= -IFP_TOL
        notes["ifp"] += "; ispassive's LMI ill-conditioned: passive from this index"
    return PassivityIndices(vals["ofp"], vals["ifp"], notes["ofp"], notes["ifp"], passive)


def shifted_by_output_feedback(sys: ct.StateSpace, rho: float) -> ct.StateSpace:
    """sys with y fed back positively by rho (d = v + rho y): OFP with index rho_0 - rho.

    Parameters
    ----------
    sys : control.StateSpace
        A square system.
    rho : float
        The feedback gain.

    Returns
    -------
    control.StateSpace
        The shifted system.
    """
    n = sys.ninputs
    return ct.feedback(sys, rho * np.eye(n), sign=1)


def is_passive(sys: ct.StateSpace) -> bool:
    """Whether ``sys`` is passive (python-control's LMI with cvxopt); an infeasible LMI is False, an
    ill-conditioned one is decided by the IFP index's LMI.

    Parameters
    ----------
    sys : control.StateSpace
        A square system.

    Returns
    -------
    bool
        Passive.
    """
    _soft_import_cvxopt()
    try:
        return bool(ct.ispassive(sys))
    except RuntimeError:
        return False
    except ValueError:      # ill-conditioned at index 0: passive is IFP with nu = 0 (``passivity_indices``)
        return passivity_indices(sys).passive


IFP_TOL = 1e-6  # an IFP index above -IFP_TOL counts as passive (LMI round-off)


def loop_reasons(proof: StorageProof, idx: PassivityIndices, observable: bool) -> list[str]:
    """The failing passivity criteria of a loop (13): storage identity, OSP, IFP, zero-state observability.

    Parameters
    ----------
    proof : StorageProof
        The storage proof.
    idx : PassivityIndices
        The indices.
    observable : bool
        Zero-state observable.

    Returns
    -------
    list of str
        The failing criteria (empty: all hold).
    """
    reasons = []
    if not proof.holds:
        reasons.append("dV/dt identity not proven")
    if idx.ofp_index is None or idx.ofp_index <= 0:
        reasons.append("not output strictly passive")
    if idx.ifp_index is not None and idx.ifp_index < -IFP_TOL:
        reasons.append(f"IFP index {idx.ifp_index:.3g} < 0")
    if not observable:
        reasons.append("not zero-state observable")
    return reasons


def friction_dissipation(c, n: int = 20000, seed: int = 0) -> dict:
    """The contact friction's dissipation D = f_t . v_t - d/dt(sigma_0 |z|^2 / 2) (W) of the generated
    ``fh_contact_force`` over ``n`` sampled states: normal forces 1 mN to 10 N, bristle deflections from
    zero to 2.5 times the sliding deflection mu f_n / sigma_0 (stuck, breaking away, beyond it), sliding
    speeds 1 um/s to 1 m/s in any direction (a fixed seed: the same states every run). The element is
    passive when D >= 0 at every one.

    Parameters
    ----------
    c : ContactParams
        The contact law's parameters.
    n : int, default 20000
        States sampled.
    seed : int, default 0
        The sampling's seed.

    Returns
    -------
    dict
        states, min_dissipation_W (the least D, relative to |f_t . v_t| where that is larger than 1e-12 W),
        dissipative (bool).

    References
    ----------
    Dupont et al. (2002); paper Sec. II-F.
    """
    from ..models.contact import contact_force
    from ..numeric.bridge import to_casadi

    rng = np.random.default_rng(seed)
    F = to_casadi(contact_force(c))
    fn = 10 ** rng.uniform(-3, 1, n)
    d = (fn / c.stiffness) ** (1 / c.exponent)
    zss = c.friction * fn / c.bristle_stiffness if c.bristle_stiffness > 0 else np.zeros(n)
    z = rng.normal(0, 1, (2, n)) * zss * rng.uniform(0, 2.5, n)
    v = rng.normal(0, 1, (2, n)) * 10 ** rng.uniform(-6, 0, n)
    f, dz, power = (np.asarray(a) for a in F.map(n)(d, np.zeros(n), v, z))
    D = power.ravel() - c.bristle_stiffness * np.sum(z * dz.reshape(2, -1), axis=0)
    tol = 1e-12 * np.maximum(np.abs(power.ravel()), 1e-12)
    worst = int(np.argmin(D + tol))
    return {"states": n, "min_dissipation_W": float(D[worst]), "dissipative": bool(np.all(D >= -tol))}



def _circle_response(A, B, C, D, w) -> np.ndarray:
    """C (e^{jw} I - A)^-1 B + D of a SISO system at the angles w (rad per sample), batched."""
    n = A.shape[0]
    z = np.exp(1j * w)[:, None, None]
    X = np.linalg.solve(z * np.eye(n)[None] - A[None], np.broadcast_to(B, (len(w), n, 1)))
    return (C @ X)[:, 0, 0] + D[0, 0]


def discrete_indices(sys: ct.StateSpace, n: int = 4000) -> dict:
    """IFP and OFP indices of a stable single-input single-output discrete system from its frequency
    response on the unit circle: nu = min Re G(e^{jw}) and rho = min Re Z(e^{jw}), Z = 1 / G (evaluated as
    the inverse system, so that it stays accurate where G is small), over 0 <= w <= pi (a log-spaced grid
    denser towards both ends, and the ends themselves). For a SISO system these are the indices the LMIs
    give (``get_input_ff_index``, ``get_output_fb_index``), also when they are negative, where an LMI may
    not solve.

    Parameters
    ----------
    sys : control.StateSpace
        Discrete, SISO, stable (spectral radius < 1), with a feedthrough (for rho; without one rho is None).
    n : int, default 4000
        Frequencies.

    Returns
    -------
    dict
        ``ifp`` (output unit per input unit), ``ofp`` (input unit per output unit, None without a
        feedthrough), the frequencies where the minima fall (``ifp_at_rad``, ``ofp_at_rad``: w in rad per
        sample), and ``passive`` (nu >= 0).

    References
    ----------
    Kottenstette and Antsaklis, "Relationships between positive real, passive dissipative and positive
    systems", ACC 2010 (discrete positive realness).
    """
    if not sys.isdtime(strict=True) or sys.ninputs != 1 or sys.noutputs != 1:
        raise ValueError("discrete_indices takes a discrete SISO system")
    A, B, C, D = (np.asarray(x, float) for x in (sys.A, sys.B, sys.C, sys.D))
    if np.max(np.abs(np.linalg.eigvals(A)), initial=0.0) >= 1:
        raise ValueError("discrete_indices takes a stable system")
    half = np.geomspace(1e-6, np.pi / 2, n // 2)
    w = np.unique(np.concatenate([[0.0], half, np.pi - half, [np.pi]]))
    re = _circle_response(A, B, C, D, w).real
    k_i = int(np.argmin(re))
    out = {"ifp": float(re[k_i]), "ifp_at_rad": float(w[k_i]), "ofp": None, "ofp_at_rad": None,
           "passive": bool(re[k_i] >= 0)}
    if abs(D[0, 0]) > 0:
        Di = 1.0 / D[0, 0]
        # 1 / G may have poles on the circle, at z = 1 (a spring: G(1) = 0) and z = -1 (a port whose output
        # is a difference over the sample): Re Z is finite beside them, 0 / 0 on them
        wz = w[(w > 0) & (w < np.pi)]
        rz = _circle_response(A - B @ C * Di, B * Di, -Di * C, np.array([[Di]]), wz).real
        k_o = int(np.argmin(rz))
        out.update(ofp=float(rz[k_o]), ofp_at_rad=float(wz[k_o]))
    return out
