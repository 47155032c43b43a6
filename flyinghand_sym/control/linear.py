"""Linear analysis of the generalised closed loop (13): poles, damping, the sampled-data loop.

The loop m p'' + D p' + K (p - p*) = d, per axis, with input d (N) and output p' (m/s), in state space
x = [p - p*, p'] (n axes): A = [[0, I], [-K/m, -D/m]], B = [[0], [I/m]], C = [0, I].

Sampled loop: the plant (the mass m p'' = u + d) held by a zero-order hold at sample time T, the law
u_k = -K (p_{k-1} - p*) - D p'_{k-1} applied one sample late (computation delay), so the closed-loop
state is [p, p', u] and its spectral radius decides stability. With a rate filter a, the law as the
flight firmware runs it: its reading r_k = p_{k-1} (the ADC sweep of the sample before), the rate from two
readings through its filter, v_k = (1 - a) v_{k-1} + a (r_k - r_{k-1}) / T, and u_k = -K (r_k - p*) - D v_k;
the closed-loop state is [p, p', r_k, r_{k-1}, v_{k-1}].
"""

from __future__ import annotations

import control as ct
import numpy as np

from .impedance import LOOPS, loop_rate


def loop_ss(m: float, K, D) -> ct.StateSpace:
    """State space of (13) for per-axis stiffness K (N/m) and damping D (N*s/m), mass m (kg).

    Parameters
    ----------
    m : float
        Loop mass (kg).
    K, D : float or sequence
        Per-axis stiffness (N/m) and damping (N*s/m).

    Returns
    -------
    control.StateSpace
        States (p - p*, p'), input d (N), output p' (m/s).

    References
    ----------
    Paper (13).
    """
    K, D = np.atleast_1d(np.asarray(K, float)), np.atleast_1d(np.asarray(D, float))
    n = K.size
    Z, I = np.zeros((n, n)), np.eye(n)
    A = np.block([[Z, I], [-np.diag(K) / m, -np.diag(D) / m]])
    B = np.vstack([Z, I / m])
    C = np.hstack([Z, I])
    return ct.ss(A, B, C, np.zeros((n, n)))


def poles(sys: ct.StateSpace) -> np.ndarray:
    """Poles sorted by (real, imag) so they compare element by element.

    Parameters
    ----------
    sys : control.StateSpace
        A linear system.

    Returns
    -------
    numpy.ndarray
        Its poles (rad/s, complex).
    """
    p = np.asarray(ct.poles(sys), dtype=complex)
    return p[np.lexsort((p.imag, p.real))]


def damping(sys: ct.StateSpace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(natural frequencies rad/s, damping ratios, poles) via python-control's damp (no printing).

    Parameters
    ----------
    sys : control.StateSpace
        A linear system.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, numpy.ndarray)
        Natural frequencies (rad/s), damping ratios (-) and poles.
    """
    wn, zeta, p = ct.damp(sys, doprint=False)
    return np.asarray(wn), np.asarray(zeta), np.asarray(p)


def zero_state_observable(sys: ct.StateSpace) -> tuple[bool, int, int]:
    """Rank test of (A, C): with d = 0 and p' = 0, only the equilibrium remains (Khalil Lemma 6.7).

    Parameters
    ----------
    sys : control.StateSpace
        A loop (``loop_ss``).

    Returns
    -------
    (bool, int, int)
        Observable, the rank of the observability matrix, the number of states.
    """
    O = ct.obsv(sys.A, sys.C)
    r = int(np.linalg.matrix_rank(O))
    return r == sys.nstates, r, sys.nstates


def sampled_loop(m: float, K, D, T: float, delay: int = 1, rate_filter: float | None = None) -> ct.StateSpace:
    """Closed loop of the ZOH-sampled mass with the impedance law, ``delay`` samples late (0 or 1); with
    ``rate_filter`` the law as the firmware runs it (the module's text: its readings a sample late, the
    rate from two readings through the filter).

    Input: the force d held over the sample (N); output: p' (m/s).

    Parameters
    ----------
    m : float
        Loop mass (kg).
    K, D : float or sequence
        Per-axis stiffness (N/m) and damping (N*s/m).
    T : float
        Sample time (s).
    delay : {0, 1}, default 1
        Samples between the measurement and the force it commands.
    rate_filter : float, optional
        The firmware's rate filter weight a in (0, 1] (``firmware.rate_filter``); needs ``delay`` 1.

    Returns
    -------
    control.StateSpace
        The discrete closed loop (sample time T).

    References
    ----------
    Paper (13), sampled at the implementation's rate.
    """
    K, D = np.atleast_1d(np.asarray(K, float)), np.atleast_1d(np.asarray(D, float))
    n = K.size
    Z, I = np.zeros((n, n)), np.eye(n)
    plant = ct.ss(np.block([[Z, I], [Z, Z]]), np.vstack([Z, I / m]), np.eye(2 * n), np.zeros((2 * n, n)))
    plant_d = ct.c2d(plant, T, "zoh")
    if rate_filter is not None:
        if delay != 1 or not 0 < rate_filter <= 1:
            raise ValueError("the firmware's law reads a sample late (delay 1) with a rate filter in (0, 1]")
        Phi, Gam, a, Kd, Dd = plant_d.A, plant_d.B, rate_filter / T, np.diag(K), np.diag(D)
        O = np.zeros((n, 2 * n))
        A = np.block([[Phi, -Gam @ (Kd + a * Dd), a * Gam @ Dd, -(1 - rate_filter) * Gam @ Dd],
                      [np.hstack([I, Z]), Z, Z, Z],
                      [O, I, Z, Z],
                      [O, a * I, -a * I, (1 - rate_filter) * I]])
        B = np.vstack([Gam, np.zeros((3 * n, n))])
        C = np.hstack([Z, I, Z, Z, Z])
        return ct.ss(A, B, C, np.zeros((n, n)), T)
    gain = np.hstack([-np.diag(K), -np.diag(D)])
    if delay == 0:
        ctrl = ct.ss(np.zeros((0, 0)), np.zeros((0, 2 * n)), np.zeros((n, 0)), gain, T)
    elif delay == 1:
        ctrl = ct.ss(np.zeros((n, n)), gain, I, np.zeros((n, 2 * n)), T)
    else:
        raise ValueError("delay must be 0 or 1 sample")
    cl = ct.feedback(plant_d, ctrl, sign=1)
    # output p' only
    return ct.ss(cl.A, cl.B, cl.C[n:2 * n, :], cl.D[n:2 * n, :], T)


def open_loop(m: float, K: float, D: float, T: float | None = None,
              rate_filter: float | None = None) -> ct.TransferFunction:
    """One axis of the impedance loop (13) broken at the plant's input: the law's force back to itself, so
    that the closed loop is ``feedback(L, 1)`` (negative feedback).

    Continuous: L(s) = (D s + K) / (m s^2). Sampled every T (the loop as ``sampled_loop`` runs it, one
    sample of delay): L(z) = z^-1 (K P_x(z) + D P_v(z)) with the ZOH plant's force-to-position and
    -velocity P_x, P_v; with ``rate_filter`` the firmware's law, L(z) = z^-1 (K + D F(z)) P_x(z), F(z) =
    a (1 - z^-1) / (T (1 - (1 - a) z^-1)) its filtered rate from two readings.

    Parameters
    ----------
    m : float
        Loop mass (kg).
    K, D : float
        Stiffness (N/m) and damping (N*s/m) of the axis.
    T : float, optional
        Sample time (s); continuous without it.
    rate_filter : float, optional
        The firmware's rate filter weight a in (0, 1].

    Returns
    -------
    control.TransferFunction
        L, dimensionless (N/N).

    References
    ----------
    Paper (13).
    """
    s_x = ct.tf([1.0], [m, 0.0, 0.0])
    if T is None:
        return ct.tf([D, K], [m, 0.0, 0.0])
    z_inv = ct.tf([1.0], [1.0, 0.0], T)
    p_x = ct.c2d(s_x, T, "zoh")
    if rate_filter is not None:
        if not 0 < rate_filter <= 1:
            raise ValueError("the rate filter weight is in (0, 1]")
        F = ct.tf([rate_filter, -rate_filter], [T, -T * (1 - rate_filter)], T)
        return ct.minreal(z_inv * (K + D * F) * p_x, verbose=False)
    p_v = ct.c2d(ct.tf([1.0], [m, 0.0]), T, "zoh")
    return ct.minreal(z_inv * (K * p_x + D * p_v), verbose=False)


def sampled_port(m: float, K, D, T: float, rate_filter: float | None = None) -> ct.StateSpace:
    """The sampled loop as a discrete port: input the force d held over the sample (N), output the mean
    velocity over it, (p_{k+1} - p_k) / T (m/s), so that d_k (p_{k+1} - p_k) is exactly the work d does
    in the sample: passive in this pairing is passive in energy.

    Parameters
    ----------
    m : float
        Loop mass (kg).
    K, D : float or sequence
        Per-axis stiffness (N/m) and damping (N*s/m).
    T : float
        Sample time (s).
    rate_filter : float, optional
        The firmware's law (``sampled_loop``).

    Returns
    -------
    control.StateSpace
        The discrete port (sample time T).

    References
    ----------
    Paper (13), sampled; Colgate and Schenkel, "Passivity of a class of sampled-data systems", 1997.
    """
    cl = sampled_loop(m, K, D, T, rate_filter=rate_filter)   # its states: the positions first
    n = np.atleast_1d(K).size
    Cx = np.eye(n, cl.A.shape[0])      # the positions, the state's first n
    A, B = cl.A, cl.B
    return ct.ss(A, B, Cx @ (A - np.eye(A.shape[0])) / T, Cx @ B / T, T)


def spectral_radius(sys: ct.StateSpace) -> float:
    """The largest |eigenvalue| of a discrete system's A (0 for a static gain).

    Parameters
    ----------
    sys : control.StateSpace
        A discrete system.

    Returns
    -------
    float
        max |z| (-): stable below 1.
    """
    return float(np.max(np.abs(np.linalg.eigvals(sys.A)))) if sys.nstates else 0.0


def max_stable_sample_time(m: float, K, D, delay: int = 1, t_hi: float = 1.0, rtol: float = 1e-9,
                           rate_filter: float | None = None) -> float:
    """Largest T (s) with spectral radius < 1: scan up by factors of 1.25 from a stable T, then bisect.

    Parameters
    ----------
    m : float
        Loop mass (kg).
    K, D : float or sequence
        Per-axis stiffness (N/m) and damping (N*s/m).
    delay : {0, 1}, default 1
        Samples of delay.
    t_hi : float, default 1.0
        The largest T searched (s).
    rtol : float, default 1e-9
        Relative tolerance of the bisection.
    rate_filter : float, optional
        The firmware's law with this rate filter (``sampled_loop``).

    Returns
    -------
    float
        T_max (s); inf when stable up to ``t_hi``.
    """
    def rho(T):
        return spectral_radius(sampled_loop(m, K, D, T, delay, rate_filter))

    wmax = np.sqrt(np.max(np.asarray(K, float)) / m) + np.max(np.asarray(D, float)) / m
    lo = 1e-3 / wmax
    if rho(lo) >= 1.0:
        return 0.0
    hi = lo
    while rho(hi) < 1.0:
        lo, hi = hi, hi * 1.25
        if hi > t_hi:
            return float("inf")
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if rho(mid) < 1.0:
            lo = mid
        else:
            hi = mid
    return lo


def unstable_sampled_loops(params) -> list[str]:
    """The loops whose sampled form (ZOH, one sample late, as verify checks it) the gains make unstable.

    With K = m w^2 and D = 2 z m w the spectral radius depends on w, z and the rate alone (the mass
    cancels), so each loop is checked on a unit mass: the UAV position loop at quadrotor.control_rate,
    the attitude at quadrotor.attitude_rate, the manipulator and the gripper at firmware.loop_rate as the
    firmware runs them (its rate filter, ``firmware.rate_filter``).

    Parameters
    ----------
    params : Params
        The parameter set (``gains``, the controllers' rates).

    Returns
    -------
    list of str
        One line per unstable loop, naming its gains, rate and spectral radius (empty: all stable).
    """
    out = []
    for lp in sorted(LOOPS, key=lambda lp: lp.on_board):  # the UAV's loops first, then the board's
        gains, rate = getattr(params.gains, lp.name), loop_rate(params, lp.name)
        rf = params.firmware.rate_filter if lp.on_board else None
        w, z = gains.natural_frequency, gains.damping_ratio
        rho = spectral_radius(sampled_loop(1.0, [w * w], [2.0 * z * w], 1.0 / rate, delay=1, rate_filter=rf))
        if rho >= 1.0:
            out.append(f"{lp.title} loop (gains.{lp.name}.natural_frequency = {w:g} rad/s at "
                       f"{rate:g} Hz: spectral radius {rho:.3g})")
    return out
