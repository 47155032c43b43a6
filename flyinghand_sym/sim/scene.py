"""The mission seen from the side: the x-z plane of F_i (z down, drawn as height), with the wall, the object
on it, the floor, the UAV (its arms through the rotors along x_b) and the hand (the mount, the effector and
the palm), at a few instants (``plot_side_view``) or as an animation (``animate``, GIF with matplotlib's
Pillow writer).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..fileio import write_atomic
from ..frames import rpy_matrix
from ..models.environment import NAMES
from ..models.gripper import finger_length
from ..models.quadrotor import rotor_reach
from .plant import STATE, _quat_R

ANIMATION_FPS = 10           # frames per second of the animation
ANIMATION_EVERY_S = 0.1      # simulated seconds a frame


def _R(q) -> np.ndarray:
    class _Np:
        rows = staticmethod(lambda *r: np.array(r, float))
    return _quat_R(np.asarray(q, float), _Np)


def scene_at(res, k: int) -> dict:
    """What the side view draws at tick k, in F_i (m).

    Parameters
    ----------
    res : Result
        A run.
    k : int
        The tick.

    Returns
    -------
    dict
        ``uav`` (its c.g.), ``rotors`` (the two ends of its x_b arm), ``mount`` (F_m's origin), ``effector``,
        ``object``, ``state`` (its name) and ``t`` (s).
    """
    p = res.params
    xs = res.log[res.layouts[1].x, k]
    p_b, R = xs[STATE["p_b_i"]], _R(xs[STATE["q_b_i"]])
    arm = rotor_reach(p.quadrotor)
    ex = R[:, 0]
    return {"t": float(res.t[k]), "state": NAMES[int(res.state[k])], "uav": p_b,
            "rotors": np.array([p_b - arm * ex, p_b + arm * ex]), "mount": p_b + R @ np.asarray(p.mount.p_m_b),
            "effector": res.out("p_e_i")[:, k], "object": xs[STATE["p_o_i"]],
            "R_m": R @ rpy_matrix(p.mount.rpy_m_b)}


def _draw(ax, res, k: int, alpha: float = 1.0, label: bool = True):
    """One instant into ``ax`` (x_i right, height -z_i up)."""
    s = scene_at(res, k)
    p = res.params

    def xz(v):
        v = np.atleast_2d(v)
        return v[:, 0], -v[:, 2]
    ax.plot(*xz(s["rotors"]), "-", color="tab:blue", lw=3, alpha=alpha, solid_capstyle="round",
            label="UAV (arms along x_b)" if label else None)
    ax.plot(*xz(np.array([s["uav"], s["mount"], s["effector"]])), "-o", color="tab:orange", ms=3, lw=1.5,
            alpha=alpha, label="mount and effector" if label else None)
    palm = s["R_m"] @ np.array([0.0, 0.0, 1.0])          # z_e = z_m: the fingers point along it
    r_b = p.gripper.finger_base_radius
    side = s["R_m"] @ np.array([1.0, 0.0, 0.0])
    ax.plot(*xz(np.array([s["effector"] - r_b * side, s["effector"] + r_b * side])), color="tab:orange", lw=2.5,
            alpha=alpha)
    tip = finger_length(p.gripper)
    for sign in (-1, 1):
        base = s["effector"] + sign * r_b * side
        ax.plot(*xz(np.array([base, base + 0.8 * tip * palm - 0.3 * sign * tip * side])), color="tab:orange",
                lw=1.2, alpha=alpha, label="fingers" if (label and sign == 1) else None)
    from matplotlib.patches import Circle

    ax.add_patch(Circle((s["object"][0], -s["object"][2]), p.object.radius, color="tab:green", alpha=0.7 * alpha,
                        label="object" if label else None))
    return s


def _frame_axes(ax, res):
    p = res.params
    n_w = np.asarray(p.object.wall_normal_i, float)
    wall_x = p.object.position_i[0] - p.object.radius * n_w[0]        # the object's back touches the wall
    xs, zs = res.x("p_b_i")[0], -res.x("p_b_i")[2]
    lo, hi = min(xs.min(), wall_x) - 0.3, wall_x + 0.15
    ax.axvspan(wall_x, hi, color="0.75", label="wall")
    floor = p.environment.floor_height                                # the plane z_i = -floor_height
    ax.axhspan(floor - 0.1, floor, color="0.85", label="floor")
    ax.set(xlim=(lo, hi), ylim=(floor - 0.1, max(zs.max(), -p.object.position_i[2]) + 0.4),
           xlabel="x in F_i (m), towards the wall", ylabel="height -z in F_i (m; NED z down)")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)


def instants(res) -> list[int]:
    """The ticks the side view draws: the start, each transition, the grasp's closing and the end.

    Parameters
    ----------
    res : Result
        A run.

    Returns
    -------
    list of int
        Ticks, in time order.
    """
    times = [0.0] + [e["time_s"] for e in res.events if e["after"] or "grasp closed" in e["reason"]]
    if res.t.size:
        times.append(float(res.t[-1]))
    ks = sorted({int(np.clip(np.searchsorted(res.t, t), 0, res.t.size - 1)) for t in times})
    return ks


def plot_side_view(res, path: Path) -> None:
    """The side view at ``instants`` (the later the darker), written as a PNG.

    Parameters
    ----------
    res : Result
        A run.
    path : Path
        The PNG.
    """
    import matplotlib.pyplot as plt

    fig = side_view_figure(res)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def side_view_figure(res):
    """The side view at ``instants`` (the later the darker), each numbered where it is drawn and listed in
    time order in the corner.

    Parameters
    ----------
    res : Result
        A run.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (the caller saves and closes it).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5))
    _frame_axes(ax, res)
    ks = instants(res)
    # each instant numbered at the UAV, the numbers of instants near one another side by side above it, and the
    # list in time order beside the picture: long labels of instants at one place would overlap
    placed, lines = [], []
    for j, k in enumerate(ks):
        s = _draw(ax, res, k, alpha=0.25 + 0.75 * (j + 1) / len(ks), label=j == len(ks) - 1)
        at = np.array([s["uav"][0], -s["uav"][2]])
        near = sum(1 for q in placed if np.linalg.norm(q - at) < 0.15)
        placed.append(at)
        ax.annotate(str(j + 1), at, textcoords="offset points", xytext=(9 * near, 8), fontsize=8,
                    ha="center", weight="bold")
        lines.append(f"{j + 1}  {s['t']:6.2f} s  {s['state'].replace('_', ' ')}")
    ax.text(0.99, 0.99, "\n".join(lines), transform=ax.transAxes, ha="right", va="top", multialignment="left",
            fontsize=7, family="monospace", bbox={"facecolor": "white", "alpha": 0.85, "lw": 0.5})
    ax.plot(res.x("p_b_i")[0], -res.x("p_b_i")[2], ":", color="tab:blue", lw=0.8, label="UAV path")
    ax.set_title("The mission from the side (x-z of F_i)", fontsize=10)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


def animate(res, path: Path, fps: int = ANIMATION_FPS, every_s: float = ANIMATION_EVERY_S, progress=None) -> Path:
    """The mission from the side as a GIF (matplotlib's Pillow writer), a frame every ``every_s`` simulated
    seconds at ``fps`` frames a second; written atomically.

    Parameters
    ----------
    res : Result
        A run.
    path : Path
        The GIF.
    fps : int, default 10
        Frames per second.
    every_s : float, default 0.1
        Simulated time a frame (s).
    progress : callable, optional
        progress(frame, frames).

    Returns
    -------
    Path
        ``path``.
    """
    import tempfile

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import PillowWriter

    if not res.t.size:
        raise ValueError("the run has no ticks to animate")
    ks = np.unique(np.searchsorted(res.t, np.arange(0.0, res.t[-1] + 1e-9, every_s)).clip(0, res.t.size - 1))
    fig, ax = plt.subplots(figsize=(6, 3.9))
    writer = PillowWriter(fps=fps)
    with tempfile.TemporaryDirectory() as tmp:
        gif = Path(tmp) / "mission.gif"
        with writer.saving(fig, str(gif), dpi=72):
            for j, k in enumerate(ks):
                ax.clear()
                _frame_axes(ax, res)
                s = _draw(ax, res, int(k))
                ax.plot(res.x("p_b_i")[0, :k + 1], -res.x("p_b_i")[2, :k + 1], ":", color="tab:blue", lw=0.8)
                ax.set_title(f"t = {s['t']:5.2f} s   {s['state'].replace('_', ' ')}", fontsize=9)
                writer.grab_frame()
                if progress is not None:
                    progress(j + 1, len(ks))
        plt.close(fig)
        data = gif.read_bytes()
    write_atomic(Path(path), data)
    return Path(path)
