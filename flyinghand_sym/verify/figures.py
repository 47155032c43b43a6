"""The verification's figures: each loop's poles, admittance Bode plot and step response, as PNG bytes
(shared by the verification report and the passivity check report)."""

from __future__ import annotations

import io

import numpy as np

from ..control import linear


def fig_png(fig) -> bytes:
    """A Matplotlib figure as PNG bytes (110 dpi, tight bounding box).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.

    Returns
    -------
    bytes
        PNG.
    """
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def plot_units(name: str) -> dict:
    """The words and units of a loop's plots: a translational loop (the UAV, the manipulator in p, the tendon
    in s) in N/m and m, an attitude loop (named ``attitude...``) in N*m/rad and rad.

    Parameters
    ----------
    name : str
        The loop's name as the plots' files are named.

    Returns
    -------
    dict
        ``K``, ``D`` (the gains' units), ``q`` (the coordinate), ``q_unit`` and ``scale`` (its plotted unit and
        the factor to it), ``d`` (the disturbance's name), ``d_unit``, ``rate`` (the output), ``Y`` (the
        admittance's unit).
    """
    if name.startswith("attitude"):
        return {"K": "N*m/rad", "D": "N*m*s/rad", "q": "attitude error", "q_unit": "mrad", "scale": 1e3,
                "d": "external moment", "d_unit": "N*m", "rate": "omega", "Y": "rad/(N*m*s)"}
    if name.startswith("gripper"):   # the tendon coordinate s at the motor, paper (11), (12)
        return {"K": "N/m", "D": "N*s/m", "q": "s - s*", "q_unit": "mm", "scale": 1e3, "d": "external force d",
                "d_unit": "N", "rate": "s'", "Y": "m/(N*s)"}
    return {"K": "N/m", "D": "N*s/m", "q": "p - p*", "q_unit": "mm", "scale": 1e3, "d": "external force d",
            "d_unit": "N", "rate": "p'", "Y": "m/(N*s)"}


def nyquist_png(m: float, K: float, D: float, T: float, rate_filter: float | None, margins: dict | None) -> bytes:
    """Nyquist plot of one axis's loop broken at the plant's input (``control.linear.open_loop``), continuous
    and sampled, near the critical point -1 with the unit circle (where the gain crossover lies).

    Parameters
    ----------
    m : float
        Loop mass (kg).
    K, D : float
        Stiffness and damping (N/m, N*s/m or the attitude's N*m/rad, N*m*s/rad).
    T : float
        Sample time (s).
    rate_filter : float or None
        The firmware's rate filter.
    margins : dict or None
        ``verify.loop.stability_margins``'s result, annotated.

    Returns
    -------
    bytes
        PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w_n = np.sqrt(K / m)
    w = np.geomspace(w_n / 30, np.pi / T, 3000)
    Lc = np.asarray(linear.open_loop(m, K, D)(1j * w)).reshape(-1)
    Ld = np.asarray(linear.open_loop(m, K, D, T, rate_filter)(np.exp(1j * w * T))).reshape(-1)
    fig, ax = plt.subplots(figsize=(6.2, 5.4))
    t = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(t), np.sin(t), color="0.6", lw=0.8, ls=":", label="|L| = 1")
    ax.plot(Lc.real, Lc.imag, label="continuous")
    ax.plot(Lc.real, -Lc.imag, color="C0", lw=0.6, alpha=0.5)
    ax.plot(Ld.real, Ld.imag,
            label=f"sampled at {1 / T:g} Hz (ZOH, 1 delay" + (", rate filter)" if rate_filter else ")"))
    ax.plot(Ld.real, -Ld.imag, color="C1", lw=0.6, alpha=0.5)
    ax.plot([-1], [0], "r+", ms=14, mew=2, label="-1")
    if margins:
        c, s = margins["continuous"], margins["sampled"]
        ax.set_title(f"Nyquist of one axis: phase margin {c['phase_margin_deg']:.3g} deg continuous, "
                     f"{s['phase_margin_deg']:.3g} deg sampled;\ngain margin sampled {s['gain_margin']:.3g} "
                     f"({s['gain_margin_db']:.3g} dB); delay margin {1e3 * s['delay_margin_s']:.3g} ms", fontsize=9)
    ax.set(xlim=(-3, 1.5), ylim=(-2.5, 2.5), xlabel="Re L", ylabel="Im L")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    png = fig_png(fig)
    plt.close(fig)
    return png


def loop_plots(res: dict, name: str) -> dict[str, bytes]:
    """Pole map, admittance Bode with the passive-port phase bound, step response (and the payload sweep
    when ``res`` has one) of a loop (13); files named ``<name>_*.png``.

    Parameters
    ----------
    res : Mapping
        A loop's verdict or ``tuning.design``'s result.
    name : str
        The files' prefix.

    Returns
    -------
    dict of str to bytes
        File name -> PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m, K, D = res["mass_kg"], res["stiffness"], res["damping"]
    u = plot_units(name)
    T = res["discrete"]["sample_time_s"]
    sys1 = linear.loop_ss(m, [K], [D])
    out = {}

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.8))
    p = np.asarray(res["poles"], complex)
    ax[0].plot(p.real, p.imag, "x", ms=9, mew=2)
    ax[0].axvline(0, color="k", lw=0.8)
    ax[0].set(xlabel="Re (1/s)", ylabel="Im (rad/s)", title="continuous poles of (13)")
    ax[0].grid(alpha=0.3)
    zd = np.asarray(res["discrete"]["poles"], complex)
    t = np.linspace(0, 2 * np.pi, 400)
    ax[1].plot(np.cos(t), np.sin(t), "k", lw=0.8)
    ax[1].plot(zd.real, zd.imag, "x", ms=9, mew=2, color="C3")
    ax[1].set_aspect("equal")
    ax[1].set(xlabel="Re", ylabel="Im",
              title=f"sampled at {1 / T:g} Hz, ZOH + 1 delay" + (" + rate filter" if res["discrete"].get("rate_filter")
                                                                 else "")
              + f"\nspectral radius {res['discrete']['spectral_radius']:.4f}")
    ax[1].grid(alpha=0.3)
    out[f"{name}_poles.png"] = fig_png(fig)
    plt.close(fig)

    w = np.logspace(-1, 4, 600)
    resp = sys1(1j * w)
    G = np.asarray(resp).reshape(-1)
    fig, ax = plt.subplots(2, 1, figsize=(7, 5.2), sharex=True)
    ax[0].loglog(w, np.abs(G))
    ax[0].axhline(1 / D, color="C2", ls="--", lw=1, label=f"1/D = {1 / D:.3g} {u['Y']} (OFP bound on |Y|)")
    ax[0].set(ylabel=f"|{u['rate']}/d| ({u['Y']})", title=f"admittance {u['d']} -> {u['rate']} of one axis")
    ax[0].legend(fontsize=8)
    ax[0].grid(alpha=0.3, which="both")
    ax[1].semilogx(w, np.degrees(np.angle(G)))
    for b in (90, -90):
        ax[1].axhline(b, color="C3", ls="--", lw=1)
    ax[1].set(xlabel="frequency (rad/s)", ylabel="phase (deg)", ylim=(-100, 100))
    ax[1].text(w[0], 92, "passive port: |phase| <= 90 deg", color="C3", fontsize=8, va="bottom")
    ax[1].grid(alpha=0.3, which="both")
    out[f"{name}_bode.png"] = fig_png(fig)
    plt.close(fig)

    import control as ct

    pos = ct.ss(sys1.A, sys1.B, np.array([[1.0, 0.0]]), 0)
    # about four periods of the loop, and at least 40 samples of the sampled one
    tt = np.linspace(0, max(8 / res["natural_frequency"] * 2 * np.pi / 2, 40 * T), 600)
    _, y = ct.step_response(pos, T=tt)
    rf = res["discrete"].get("rate_filter")
    sd = linear.sampled_loop(m, [K], [D], T, delay=1, rate_filter=rf)
    ka = np.arange(int(tt[-1] / T) + 1)
    sdp = ct.ss(sd.A, sd.B, np.eye(1, sd.A.shape[0]), 0, T)   # its position, the first state
    _, yd = ct.step_response(sdp, T=ka * T)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(tt, np.asarray(y).reshape(-1) * u["scale"], label="continuous")
    ax.step(ka * T, np.asarray(yd).reshape(-1) * u["scale"], where="post",
            label=f"sampled {1 / T:g} Hz + 1 delay" + (f", rate filter {rf:g} (the firmware's)" if rf else ""))
    ax.axhline(u["scale"] / K, color="k", lw=0.8, ls=":",
               label=f"1 {u['d_unit']} / K = {u['scale'] / K:.3g} {u['q_unit']}")
    ax.set(xlabel="time (s)", ylabel=f"{u['q']} ({u['q_unit']}) for a 1 {u['d_unit']} step",
           title=f"step of the {u['d']} (K = {K:.4g} {u['K']}, D = {D:.4g} {u['D']})")
    ax.legend()
    ax.grid(alpha=0.3)
    out[f"{name}_step.png"] = fig_png(fig)
    plt.close(fig)

    out[f"{name}_nyquist.png"] = nyquist_png(m, K, D, T, rf, res["discrete"].get("margins"))

    pay = res.get("payload_sweep")
    if not pay:
        return out
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4))
    x = [r["payload_kg"] for r in pay]
    ax[0].plot(x, [r["damping_ratio"] for r in pay], "o-")
    ax[0].set(xlabel="payload (kg)", ylabel="damping ratio (-)", title="payload sweep")
    ax[0].grid(alpha=0.3)
    ax[1].plot(x, [1e3 * r["max_stable_sample_time_s"] for r in pay], "o-", label="largest stable T")
    ax[1].axhline(1e3 * T, color="C3", ls="--", label=f"firmware T = {1e3 * T:g} ms")
    ax[1].set(xlabel="payload (kg)", ylabel="sample time (ms)")
    ax[1].legend(fontsize=8)
    ax[1].grid(alpha=0.3)
    out[f"{name}_payload.png"] = fig_png(fig)
    plt.close(fig)
    return out
