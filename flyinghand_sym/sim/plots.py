"""Plots of a mission in the style of the paper's Figs. 3 and 4 (the three states shaded), the loops'
storage functions against the energy supplied at their ports, and the contacts."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..models.environment import NAMES
from ..models.gripper import hand_shape

SHADE = {0: "#ffffff", 1: "#fde9c9", 2: "#d7ecd9"}
LABEL = {0: "free flight", 1: "dock", 2: "aerial grasp"}


def _shade(ax, t, state):
    if t.size == 0:
        return
    k0 = 0
    for k in range(1, t.size + 1):
        if k == t.size or state[k] != state[k0]:
            s = int(state[k0])
            if s:
                ax.axvspan(t[k0], t[k - 1], color=SHADE[s], zorder=0, lw=0)
            k0 = k


def _legend_states(ax, above: bool = False):
    from matplotlib.patches import Patch
    handles = ax.get_legend_handles_labels()[0]
    handles += [Patch(color=SHADE[s], label=LABEL[s]) for s in (1, 2)]
    if above:   # over the axes, never over the data (the detach's transient, the events)
        return ax.legend(handles=handles, fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.02, 1.0, 0.2),
                         mode="expand", ncol=3, borderaxespad=0.0)
    return ax.legend(handles=handles, fontsize=7, loc="best", ncol=2)


def axis_label(i: int, frame: str, unit: str) -> str:
    """A tracking panel's axis label: F_i's z says it points down (NED).

    Parameters
    ----------
    i : int
        The axis (0 x, 1 y, 2 z).
    frame : str
        ``F_i`` or ``F_m``.
    unit : str
        The plotted unit.

    Returns
    -------
    str
        The label.
    """
    down = ", NED: down" if frame == "F_i" and i == 2 else ""
    return f"{'xyz'[i]} in {frame} ({unit}{down})"


def small_beside_others(values, others, rel: float = 1e-3) -> bool:
    """Whether a panel's motion is small beside its neighbours': its range below ``rel`` of the largest range
    of the panels beside it (Fig. 3's y moves some 1e-5 m, following the events, where x and z move metres),
    so that the panel says its own scale is not theirs.

    Parameters
    ----------
    values : array_like
        The panel's series.
    others : sequence of array_like
        Every panel's series (this one included).
    rel : float, default 1e-3
        The share.

    Returns
    -------
    bool
        True when the panel's range is below rel times the largest.
    """
    import numpy as np

    span = float(np.ptp(values))
    top = max(float(np.ptp(o)) for o in others)
    return top > 0 and span < rel * top


def tracking_window(res) -> tuple | None:
    """When the ground station's object tracking was on (``object tracking enabled`` to ``disabled``, or the
    run's end), from the run's events.

    Parameters
    ----------
    res : Result
        A run.

    Returns
    -------
    (float, float) or None
        (start, end) in s; None when tracking never started.
    """
    on = next((e["time_s"] for e in res.events if e["reason"] == "object tracking enabled"), None)
    if on is None:
        return None
    off = next((e["time_s"] for e in res.events if e["reason"] == "object tracking disabled" and e["time_s"] >= on),
               float(res.t[-1]) if res.t.size else on)
    return on, off


def tracking_figure(res, title: str, actual, ref, frame: str, scale: float, unit: str, window: tuple | None = None):
    """A tracking figure (Fig. 3, Fig. 4): per axis the setpoint and the actual, the hybrid states shaded, the
    events marked, the legend above the plots (never over the data).

    Parameters
    ----------
    res : Result
        A run.
    title : str
        The figure's title.
    actual, ref : array_like
        3 x ticks: the position and its setpoint.
    frame : str
        ``F_i`` or ``F_m``.
    scale : float
        The factor to the unit.
    unit : str
        The plotted unit.
    window : (float, float), optional
        The object tracking's window (s), hatched.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (the caller saves and closes it).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True, layout="constrained")
    for i, ax in enumerate(axes):
        _shade(ax, res.t, res.state)
        ax.plot(res.t, ref[i] * scale, "--", color="tab:red", lw=1, label="setpoint")
        ax.plot(res.t, actual[i] * scale, color="tab:blue", lw=1.2, label="actual")
        ax.set_ylabel(axis_label(i, frame, unit))
        if small_beside_others(actual[i], actual):
            span = float(max(actual[i]) - min(actual[i])) * scale
            ax.text(0.01, 0.05, f"small beside the other axes: {span:.1e} {unit} over the mission (its own scale)",
                    transform=ax.transAxes, fontsize=8, color="0.3")
        ax.grid(alpha=0.3)
        if window:
            ax.axvspan(*window, facecolor="none", edgecolor="tab:purple", hatch="//", lw=0, alpha=0.35,
                       label="object tracking (the setpoint follows the object)")
    for e in res.events:
        if e["after"]:
            for ax in axes:
                ax.axvline(e["time_s"], color="0.4", lw=0.6, ls=":")
    _legend_states(axes[0], above=True)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title, fontsize=10)
    return fig


def _tracking_figure(res, path: Path, title: str, actual, ref, frame: str, scale: float, unit: str,
                     window: tuple | None = None):
    import matplotlib.pyplot as plt

    fig = tracking_figure(res, title, actual, ref, frame, scale, unit, window)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_uav(res, path: Path) -> None:
    """Fig. 3: the UAV's path tracking in F_i, written as a PNG.

    Parameters
    ----------
    res : Result
        A run.
    path : Path
        The PNG.
    """
    _tracking_figure(res, path, "UAV path tracking in F_i (paper Fig. 3)", res.x("p_b_i"), res.hold("p_ref_i"),
                     "F_i", 1.0, "m")


def plot_manipulator(res, path: Path) -> None:
    """Fig. 4: the end effector's tracking in F_m, written as a PNG.

    Parameters
    ----------
    res : Result
        A run.
    path : Path
        The PNG.
    """
    _tracking_figure(res, path, "End-effector tracking in F_m (paper Fig. 4)", res.out("p_e_m"),
                     res.hold("p_ref_m"), "F_m", 1e3, "mm", window=tracking_window(res))


# the storage checks along a run: the three loops and the contacts' friction
STORAGES = ("uav", "man", "grip", "fric")


def passivity_excess(res, loop: str) -> np.ndarray:
    """V(t) - V(0) - (W(t) - W(0)) - (setpoint jumps): the storage gained beyond the energy supplied at
    the loop's port (J). The designed loop keeps it <= 0 (it falls by the damping's dissipation). For
    "fric", the contacts' friction: V the bristles' sigma_0 |z|^2 / 2 and W the work the friction took
    from the bodies; it falls by what the friction dissipated.

    Parameters
    ----------
    res : Result
        A run.
    loop : {"uav", "man", "grip", "fric"}
        The loop, or the friction.

    Returns
    -------
    numpy.ndarray
        Per tick (J).

    References
    ----------
    Paper (13), Lemma 6.
    """
    V = res.storage(f"V_{loop}")
    W = res.x(f"W_{loop}")[0]
    if loop == "fric":
        return (V - V[0]) - (W - W[0])
    J = res.hold(f"J_{loop}")[0]
    return (V - V[0]) - (W - W[0]) - (J - J[0])


def reading_work(res, loop: str) -> np.ndarray | None:
    """The work the firmware law's reading error does on its port, cumulated per tick (J): the law acts on
    its readings (a sample late, the rate through its filter, the kinematic core's linearisation: ``p_law``,
    ``p'_law``; the tendon's ``s_s``, ``s'_est``), not on the state, so its force differs from (13)'s by
    e = -K (x_law - x) - D (x'_law - x'), and e . x' is power the storage identity does not count. None for
    a loop the firmware does not run (the UAV's) and for the friction.

    Parameters
    ----------
    res : Result
        A run.
    loop : {"uav", "man", "grip", "fric"}
        The loop.

    Returns
    -------
    numpy.ndarray or None
        Per tick (J), 0 at the start.
    """
    return _law_work(res, loop)[0]


def damper_work(res, loop: str) -> np.ndarray | None:
    """What the loop's damper D |x'|^2 on the true rate took out, cumulated per tick (J); None for the UAV's
    loop and the friction (``reading_work``'s loops).

    Parameters
    ----------
    res : Result
        A run.
    loop : {"uav", "man", "grip", "fric"}
        The loop.

    Returns
    -------
    numpy.ndarray or None
        Per tick (J), 0 at the start.
    """
    return _law_work(res, loop)[1]


def _law_work(res, loop: str):
    from ..control.impedance import loop_gains

    if loop == "man":
        g = loop_gains(res.params, "manipulator")
        x, dx, x_l, dx_l = res.out("p_e_m"), res.out("dp_e_m"), res.hold("p_law"), res.hold("dp_law")
    elif loop == "grip":
        g = loop_gains(res.params, "gripper")
        x, dx, x_l, dx_l = res.x("s"), res.x("ds"), res.hold("s_s"), res.hold("ds_est")
    else:
        return None, None
    e = -g.stiffness * (x_l - x) - g.damping * (dx_l - dx)
    dt = np.diff(res.t, prepend=0.0)
    return np.cumsum(np.sum(e * dx, axis=0) * dt), np.cumsum(g.damping * np.sum(dx * dx, axis=0) * dt)


def plot_storage(res, path: Path) -> None:
    """The three loops' storage functions against the work supplied at their ports, and the contacts'
    friction (the bristles' energy against the work the friction took), written as a PNG.

    Parameters
    ----------
    res : Result
        A run.
    path : Path
        The PNG.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(4, 1, figsize=(7, 8.5), sharex=True)
    for ax, loop, name in zip(axes, STORAGES, ("UAV", "manipulator", "gripper", "friction")):
        _shade(ax, res.t, res.state)
        V = res.storage(f"V_{loop}")
        ax.plot(res.t, V, color="tab:blue", lw=1.1, label="storage V")
        ax.plot(res.t, passivity_excess(res, loop), color="tab:red", lw=1.1,
                label="V - V(0) - supplied (<= 0: passive)")
        ax.axhline(0, color="0.3", lw=0.6)
        ax.set_ylabel(f"{name} (J)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title("Storage functions along the trajectory, against the energy supplied at each port", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_contacts(res, path: Path) -> None:
    """The contacts' normal forces, the tendon tension and the pull on the object, written as a PNG.

    Parameters
    ----------
    res : Result
        A run.
    path : Path
        The PNG.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    for ax in axes:
        _shade(ax, res.t, res.state)
        ax.grid(alpha=0.3)
    fn = res.out("f_n")
    names = ("proximal", "middle", "distal")
    for k, f in enumerate(hand_shape(res.params.gripper)):
        for i in range(f.n):
            name = names[0] if i == 0 else names[2] if i == f.n - 1 else names[1]
            axes[0].plot(res.t, fn[f.contact0 + i], lw=0.8, ls=("-", "--", ":")[names.index(name)], color=f"C{k}",
                         label=f"finger {k + 1} {name}")
    axes[0].plot(res.t, fn[-1], "k", lw=1.0, label="palm")
    axes[0].set_ylabel("normal forces (N)")
    axes[0].legend(fontsize=6, ncol=4)
    axes[1].plot(res.t, res.out("tension")[0], label="tendon tension")
    axes[1].plot(res.t, res.out("pull")[0], label="pull on the wall's clip")
    floor = res.out("f_floor")
    none = "" if np.any(floor > 0) else " (no contact in this run)"
    axes[1].plot(res.t, floor[0], label=f"floor under the object{none}")
    axes[1].plot(res.t, floor[1:].sum(axis=0), label=f"floor under the UAV's feet{none}")
    axes[1].set_ylabel("tension, pull, floor (N)")
    axes[1].legend(fontsize=7)
    # penetrations where there is contact (apart, the gap is up to a metre: it would hide them)
    axes[2].plot(res.t, np.maximum(np.max(res.out("penetration"), axis=0), 0) * 1e3,
                 label="largest penetration in the hand (0 apart)")
    axes[2].plot(res.t, np.maximum(np.max(res.out("floor_pen"), axis=0), 0) * 1e3,
                 label=f"largest into the floor (0 apart){none}")
    axes[2].set_ylabel("penetration (mm)")
    axes[2].set_xlabel("time (s)")
    axes[2].legend(fontsize=7)
    axes[0].set_title(f"Contacts: the {fn.shape[0]} Hunt-Crossley contacts, the tendon, the wall's clip and the floor",
                      fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_plots(res, out: Path) -> list[Path]:
    """Every figure of a run into ``out``.

    Parameters
    ----------
    res : Result
        A run.
    out : Path
        The folder.

    Returns
    -------
    list of Path
        Figs. 3 and 4, the storage and the contacts (PNG).
    """
    paths = [out / "fig3_uav_tracking.png", out / "fig4_manipulator_tracking.png", out / "storage.png",
             out / "contacts.png"]
    for fn, p in zip((plot_uav, plot_manipulator, plot_storage, plot_contacts), paths):
        fn(res, p)
    return paths


__all__ = ["NAMES", "STORAGES", "passivity_excess", "write_plots"]
