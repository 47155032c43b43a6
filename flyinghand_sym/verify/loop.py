"""The analysis every impedance loop (13) gets: m x'' + D x' + K (x - x*) = d per axis, input d, output x'.

``analyse_loop`` proves the storage identity (SymPy), computes the OFP/IFP indices (python-control +
cvxopt), zero-state observability, poles, damping, bandwidth, the loop sampled at its implementation rate
(zero-order hold, one sample of delay), its largest stable sample time and a sample-time sweep; it
returns the keys the verification JSON uses for every loop and the failing criteria.
"""

from __future__ import annotations

import dataclasses
import math

import control as ct
import numpy as np
import sympy as sp

from ..control import linear
from ..params import Params
from . import passivity
from .results import DiscreteLoop, LoopAnalysis


def storage_proof(n_axes: int, names: tuple = ("p", "dp", "p_ref", "d", "K", "D", "m")):
    """The symbolic loop (13) on n axes and its proven storage identity.

    Parameters
    ----------
    n_axes : int
        Axes of the loop.
    names : tuple of 7 str
        The symbols' names: position, velocity, set point, force, stiffness, damping, mass.

    Returns
    -------
    StorageProof
        V, dV/dt and whether the identity holds.

    References
    ----------
    Paper (13).
    """
    x, dx, xr, d = (sp.Matrix(sp.symbols(f"{s}_0:{n_axes}", real=True)) for s in names[:4])
    K, D = (sp.Matrix(sp.symbols(f"{s}_0:{n_axes}", positive=True)) for s in names[4:6])
    m = sp.Symbol(names[6], positive=True)
    ddx = sp.Matrix([(d[i] - K[i] * (x[i] - xr[i]) - D[i] * dx[i]) / m for i in range(n_axes)])
    return passivity.prove_storage_identity(m, K, D, x, dx, xr, d, ddx)


def sample_time_sweep(m: float, K, D, T: float, t_max: float, n: int = 60, rate_filter: float | None = None) -> dict:
    """Spectral radius of the sampled loop over T from T/20 to 1.5 max(T, t_max) (log spaced).

    Parameters
    ----------
    m : float
        Loop mass (kg).
    K, D : sequences
        Stiffness (N/m) and damping (N*s/m).
    T : float
        The implementation's sample time (s).
    t_max : float
        The largest stable sample time (s).
    n : int, default 60
        Points.
    rate_filter : float, optional
        The firmware's law with this rate filter (``control.linear.sampled_loop``).

    Returns
    -------
    dict
        ``sample_time_s`` and ``spectral_radius`` arrays.
    """
    hi = 1.5 * max(T, t_max if np.isfinite(t_max) else T)
    ts = np.geomspace(T / 20, hi, n)
    return {"sample_time_s": ts, "spectral_radius": np.array([
        linear.spectral_radius(linear.sampled_loop(m, K, D, t, rate_filter=rate_filter)) for t in ts])}


def stability_margins(m: float, K: float, D: float, T: float, rate_filter: float | None = None) -> dict:
    """Gain, phase and delay margins of one axis of the loop (13), continuous and sampled every T (ZOH,
    one sample of delay; with ``rate_filter`` the law as the firmware runs it), from python-control's
    ``stability_margins`` on the loop broken at the plant's input (``control.linear.open_loop``).

    Parameters
    ----------
    m : float
        Loop mass (kg).
    K, D : float
        Stiffness (N/m) and damping (N*s/m).
    T : float
        Sample time (s).
    rate_filter : float, optional
        The firmware's rate filter.

    Returns
    -------
    dict
        ``continuous`` and ``sampled``: ``gain_margin`` (-, inf when the phase never crosses -180 deg),
        ``gain_margin_db``, ``phase_margin_deg``, ``gain_crossover_rad_s``, ``phase_crossover_rad_s`` (None
        without a crossing), ``delay_margin_s`` (the phase margin over the gain crossover: the extra delay the
        loop tolerates) and, sampled, ``delay_margin_samples``.

    References
    ----------
    Paper (13); python-control ``stability_margins``.
    """
    import warnings

    out = {}
    for key, L in (("continuous", linear.open_loop(m, K, D)), ("sampled", linear.open_loop(m, K, D, T, rate_filter))):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # python-control's note that it falls back to the 'frd' method
            gm, pm, _, w_pc, w_gc, _ = (float(v) for v in ct.stability_margins(L))
        dm = math.radians(pm) / w_gc if (math.isfinite(pm) and w_gc > 0) else math.inf
        out[key] = {"gain_margin": gm, "gain_margin_db": 20 * math.log10(gm) if 0 < gm < math.inf else math.inf,
                    "phase_margin_deg": pm, "gain_crossover_rad_s": w_gc,
                    "phase_crossover_rad_s": w_pc if math.isfinite(w_pc) else None, "delay_margin_s": dm}
    out["sampled"]["delay_margin_samples"] = out["sampled"]["delay_margin_s"] / T
    return out


def port_passivity(m: float, K: float, D: float, T: float, rate_filter: float | None = None,
                   port_damping: float = 0.0, n_t: int = 24) -> dict:
    """Passivity of one axis's sampled port (``control.linear.sampled_port``: the force held over a sample
    in, the mean velocity over it out, so that their product is the work done): its IFP and OFP indices at
    T, and the largest sample time at which it is passive with the physical damping ``port_damping`` at the
    port (passive while OFP + port_damping >= 0: the damper adds to the port's impedance).

    Parameters
    ----------
    m : float
        Loop mass (kg).
    K, D : float
        Stiffness (N/m) and damping (N*s/m).
    T : float
        Sample time (s).
    rate_filter : float, optional
        The firmware's rate filter.
    port_damping : float, default 0
        Physical damping at the port (N*s/m).
    n_t : int, default 24
        Sample times of the search, log-spaced from T / 100 to 20 T (the edge then bisected to 0.1 %).

    Returns
    -------
    dict
        ``ifp`` (m/(N*s)), ``ofp`` (N*s/m), ``passive`` (with the damping), ``port_damping``, the OFP as T
        falls (``ofp_small_T``, at T / 100) and ``max_passive_sample_time_s`` (None: passive at no T in the
        range; the range's top when passive over all of it).

    References
    ----------
    Colgate and Schenkel, "Passivity of a class of sampled-data systems: application to haptic interfaces",
    J. Robotic Systems 14(1), 1997.
    """
    def ofp(t):
        G = linear.sampled_port(m, [K], [D], t, rate_filter)
        if linear.spectral_radius(G) >= 1:
            return None, None
        r = passivity.discrete_indices(G, n=2000)
        return r["ofp"], r["ifp"]
    rho, nu = ofp(T)
    ts = np.geomspace(T / 100, 20 * T, n_t)
    ok = [r is not None and r + port_damping >= 0 for r, _ in (ofp(t) for t in ts)]
    t_max = None
    if ok[0]:
        k = next((i for i, v in enumerate(ok) if not v), len(ok))
        t_max = float(ts[k - 1])
        if k < len(ok):          # bisect between the last passive and the first that is not, to 0.1 %
            lo, hi = ts[k - 1], ts[k]
            while hi / lo > 1.001:
                mid = math.sqrt(lo * hi)
                r = ofp(mid)[0]
                lo, hi = (mid, hi) if r is not None and r + port_damping >= 0 else (lo, mid)
            t_max = float(lo)
    return {"ifp": nu, "ofp": rho, "port_damping": float(port_damping), "ofp_small_T": ofp(ts[0])[0],
            "passive": bool(rho is not None and rho + port_damping >= 0), "max_passive_sample_time_s": t_max}


def bandwidth(m: float, K: float, D: float) -> float:
    """-3 dB bandwidth (rad/s) of the setpoint-to-position response K / (m s^2 + D s + K).

    Parameters
    ----------
    m : float
        Mass (kg).
    K : float
        Stiffness (N/m).
    D : float
        Damping (N*s/m).

    Returns
    -------
    float
        The bandwidth (rad/s).
    """
    return float(ct.bandwidth(ct.tf([K], [m, D, K])))


def analyse_loop(m: float, K, D, T: float, rate_hz: float, proof=None, sweep: bool = True,
                 rate_filter: float | None = None, min_ofp_share: float = 0.5,
                 port_damping_share: float = 0.0) -> LoopAnalysis:
    """The loop (13) of mass ``m`` (kg) with per-axis K (N/m) and D (N*s/m), sampled every T (s).

    Parameters
    ----------
    m : float
        Loop mass (kg).
    K, D : float or sequence
        Per-axis stiffness (N/m) and damping (N*s/m).
    T : float
        Sample time of the implementation (s).
    rate_hz : float
        Its rate (Hz), reported.
    proof : StorageProof, optional
        The storage proof to report (``storage_proof(len(K))`` when omitted).
    sweep : bool, default True
        Add the spectral radius over a range of sample times.
    rate_filter : float, optional
        Sample the law as the firmware runs it, with this rate filter (``control.linear.sampled_loop``).
    min_ofp_share : float, default 0.5
        The OFP index required, as a share of min D (``requirements.min_ofp_share``).
    port_damping_share : float, default 0
        The physical damping at the sampled port, as a share of min D (``verify.port_damping_share``).

    Returns
    -------
    LoopAnalysis
        Storage proof, passivity indices against the requirement, observability, poles, bandwidth, the
        sampled loop (its margins and its port's passivity) and the failing criteria.

    References
    ----------
    Paper (13); Khalil, Lemma 6.7.
    """
    K, D = list(np.atleast_1d(np.asarray(K, float))), list(np.atleast_1d(np.asarray(D, float)))
    proof = proof if proof is not None else storage_proof(len(K))
    sys = linear.loop_ss(m, K, D)
    idx = passivity.passivity_indices(sys)
    obs, rank, n = linear.zero_state_observable(sys)
    wn, zeta, _ = linear.damping(sys)
    sd = linear.sampled_loop(m, K, D, T, rate_filter=rate_filter)
    rho = linear.spectral_radius(sd)
    t_max = linear.max_stable_sample_time(m, K, D, rate_filter=rate_filter)
    reasons = passivity.loop_reasons(proof, idx, obs)
    required = min_ofp_share * min(D)
    if idx.ofp_index is not None and idx.ofp_index < required:
        reasons.append(f"OFP index {idx.ofp_index:.6g} below the required {required:.6g} "
                       f"(requirements.min_ofp_share = {min_ofp_share:g} of D)")
    if rho >= 1:
        reasons.append(f"sampled loop unstable at T = {T:g} s (spectral radius {rho:.4g})")
    disc = DiscreteLoop(sample_time_s=T, loop_rate_hz=rate_hz, poles=np.linalg.eigvals(sd.A), spectral_radius=rho,
                        max_stable_sample_time_s=t_max, rate_filter=rate_filter,
                        sweep=sample_time_sweep(m, K, D, T, t_max, rate_filter=rate_filter) if sweep else None,
                        margins=stability_margins(m, K[0], D[0], T, rate_filter),
                        port=port_passivity(m, K[0], D[0], T, rate_filter, port_damping_share * D[0])
                        if rho < 1 else None)
    return LoopAnalysis(
        storage_function=sp.latex(proof.V), storage_identity_proven=proof.holds,
        ofp_index=idx.ofp_index, ofp_expected=min(D), ofp_required=required, ofp_note=idx.ofp_note,
        ifp_index=idx.ifp_index, ifp_note=idx.ifp_note, ifp_tolerance=passivity.IFP_TOL,
        passive=idx.passive, zero_state_observable=obs, observability_rank=rank, n_states=n,
        poles=linear.poles(sys), natural_frequency=float(wn[0]), damping_ratio=float(zeta[0]),
        bandwidth_rad_s=bandwidth(m, K[0], D[0]), discrete=disc, reasons=reasons)


def requirements(params: Params) -> dict:
    """``analyse_loop``'s requirement and port damping from the ``[requirements]`` and ``[verify]`` tables.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    dict
        ``min_ofp_share`` and ``port_damping_share`` (both -).
    """
    return {"min_ofp_share": params.requirements.min_ofp_share,
            "port_damping_share": params.verify.port_damping_share}


def lemma_6_7(loop: dict, origin: str) -> str:
    """Khalil's Lemma 6.7 applied to a loop: output strictly passive (OFP index > 0) and zero-state
    observable with a positive definite storage function make the origin asymptotically stable.

    Parameters
    ----------
    loop : Mapping
        A ``LoopAnalysis``.
    origin : str
        The equilibrium in words.

    Returns
    -------
    str
        The conclusion, or that the conditions are not met.
    """
    if loop["zero_state_observable"] and loop["ofp_index"] is not None and loop["ofp_index"] > 0:
        return ("output strictly passive and zero-state observable with a positive definite storage "
                f"function: the origin ({origin}) is asymptotically stable for d = 0")
    return "conditions of Lemma 6.7 not met"


def separation(params: Params, faster: str, w_fast: float, z_fast: float, slower: str, w_slow: float,
               key: str) -> dict:
    """Time-scale separation of two loops against the requirement ``verify.<key>`` (its reason the field's
    doc): the ratio of natural frequencies w_fast / w_slow (-) and the phase lag (deg) of the faster loop,
    a second-order loop with damping ratio z_fast, at the slower loop's natural frequency,
    atan2(2 z r, 1 - r^2) with r = w_slow / w_fast.

    Parameters
    ----------
    params : Params
        The parameter set.
    faster : str
        The faster loop's name.
    w_fast : float
        Its natural frequency (rad/s).
    z_fast : float
        Its damping ratio (-).
    slower : str
        The slower loop's name.
    w_slow : float
        Its natural frequency (rad/s).
    key : str
        The requirement's key in ``[requirements]``.

    Returns
    -------
    dict
        faster, slower, their frequencies (rad/s), ratio, required, parameter, reason, phase_lag_deg, ok.
    """
    required = float(getattr(params.requirements, key))
    reason = next(f.metadata["doc"] for f in dataclasses.fields(params.requirements) if f.name == key)
    ratio = float(w_fast / w_slow)
    r = 1.0 / ratio
    lag = math.degrees(math.atan2(2 * z_fast * r, 1 - r * r))
    return {"faster": faster, "slower": slower, "faster_rad_s": float(w_fast), "slower_rad_s": float(w_slow),
            "ratio": ratio, "required": required, "parameter": f"requirements.{key}", "reason": reason,
            "phase_lag_deg": lag, "ok": bool(ratio >= required)}


def gain_range(masses, K: float, D: float, lo: float, hi: float, T: float, n: int = 7,
               rate_filter: float | None = None, corners: bool = True) -> dict:
    """The loop (13) over the gains a board accepts: K and D each from ``lo`` to ``hi`` times the design,
    independently, on an n x n geometric grid, for each loop mass; the loop sampled every T with one sample
    of delay must be stable everywhere (spectral radius < 1), and the continuous loop output-feedback
    passive (python-control + cvxopt) at the grid's four corners for the lightest and heaviest mass.

    Parameters
    ----------
    masses : sequence of float
        Loop masses (kg), e.g. without and with the heaviest payload.
    K, D : float
        The designed stiffness (N/m) and damping (N*s/m).
    lo, hi : float
        The accepted range as factors of the design (``firmware.gain_min_factor``, ``gain_max_factor``).
    T : float
        Sample time of the implementation (s).
    n : int, default 7
        Grid points per gain.
    rate_filter : float, optional
        Sample the law as the firmware runs it, with this rate filter (``control.linear.sampled_loop``).
    corners : bool, default True
        Also the passivity LMIs at the corners (``corners_passive`` and ``least_ofp_index`` None without).

    Returns
    -------
    dict
        ``factors``, ``K_N_m`` and ``D_N_s_m`` ([lo, hi]), ``masses_kg``, ``max_spectral_radius`` and where
        (``worst``: K, D, m), ``corners_passive``, ``least_ofp_index``, ``stable``, ``points``.

    References
    ----------
    Paper (13); Khalil, Lemma 6.7 (at every point of the range).
    """
    f = np.geomspace(lo, hi, n)
    worst = (-1.0, None)
    for m in masses:
        for fk in f:
            for fd in f:
                rho = linear.spectral_radius(linear.sampled_loop(m, [fk * K], [fd * D], T, delay=1,
                                                                 rate_filter=rate_filter))
                if rho > worst[0]:
                    worst = (rho, (fk * K, fd * D, m))
    ofp = []
    for m in (min(masses), max(masses)) if corners else ():
        for fk in (lo, hi):
            for fd in (lo, hi):
                idx = passivity.passivity_indices(linear.loop_ss(m, [fk * K], [fd * D]))
                ofp.append((idx.ofp_index, idx.passive))
    return {"factors": [lo, hi], "K_N_m": [lo * K, hi * K], "D_N_s_m": [lo * D, hi * D],
            "masses_kg": [float(m) for m in masses], "sample_time_s": T, "points": n * n * len(masses),
            "max_spectral_radius": worst[0],
            "worst": {"K_N_m": worst[1][0], "D_N_s_m": worst[1][1], "mass_kg": worst[1][2]},
            "corners_passive": all(p for _, p in ofp) if corners else None,
            "least_ofp_index": min(o for o, _ in ofp) if corners else None,
            "stable": worst[0] < 1}


def range_reasons(gr: dict, loop: str, stability: bool = True) -> list[str]:
    """The failing criteria of a ``gain_range`` result.

    Parameters
    ----------
    gr : dict
        ``gain_range``'s result.
    loop : str
        The loop's name, for the message.
    stability : bool, default True
        Name an unstable point of the range (the verification leaves that to its requirement,
        ``verify.requirements.loop_checks``'s spectral radius against ``requirements.max_spectral_radius``).

    Returns
    -------
    list of str
        Empty when the whole range is verified.
    """
    out = []
    w = gr["worst"]
    if stability and not gr["stable"]:
        out.append(f"{loop} loop unstable sampled at {gr['sample_time_s']:g} s within the accepted gains (spectral "
                   f"radius {gr['max_spectral_radius']:.4g} at K = {w['K_N_m']:.4g} N/m, D = {w['D_N_s_m']:.4g} N*s/m, "
                   f"m = {w['mass_kg']:.4g} kg): narrow firmware.gain_min_factor / gain_max_factor")
    if gr["corners_passive"] is False:
        out.append(f"{loop} loop not passive at a corner of the accepted gains")
    return out
