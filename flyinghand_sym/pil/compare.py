"""The mission flown twice, side by side: with the controllers as the simulation models them (double
precision, at their sample times, no computation delay) and with the flight firmware in the loop
(``pil.board``: float arithmetic, the 10-bit ADC, the rates estimated on the board, the link's frames, the
motor pins); the differences in numbers against the bounds and in one figure.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..fileio import write_atomic
from ..params import Params
from ..sim.output import outcome
from ..sim.plots import LABEL, _shade
from ..sim.run import simulate

EVENT_BOUND_S = 0.05  # s: an event of the run in the loop within this of the simulation's
PATH_BOUND_M = 1e-3   # m: the effector's path within this RMS in each hybrid state
# s after each transition whose distance is the transition's transient (``path_rms``): the UAV position
# loop's settling after the pull-off's jolt, about 1 s at its 3 rad/s (measured on the default mission: the
# two runs' paths 36 ms apart at the release differ by up to 14 mm in it, by 0.4 mm RMS after it)
TRANSIENT_S = 1.0


def _key(e: dict) -> tuple:
    """An event's identity across the two runs and its name: its transition, or its reason with the numbers
    taken out."""
    if e.get("before") or e.get("after"):
        return (f"{e['before']} -> {e['after']}",)
    return (re.sub(r"[-+]?\d[\d.e+-]*", "#", e["reason"]),)


def _ordinal(n: int) -> str:
    return f"{n}{'th' if 10 <= n % 100 <= 20 else {1: 'st', 2: 'nd', 3: 'rd'}.get(n % 10, 'th')}"


def pair_events(ref: list, pil: list) -> list[dict]:
    """The two runs' events paired by identity and order (the k-th dock with the k-th dock).

    Parameters
    ----------
    ref, pil : list of dict
        Events (``time_s``, ``before``, ``after``, ``reason``).

    Returns
    -------
    list of dict
        ``event`` (its transition, or the simulation's reason with its numbers and the firmware's where they
        differ), ``simulation_s``, ``firmware_s`` (None when the run has no such event) and ``difference_s``.
    """
    def numbered(evs):
        seen, out = {}, {}
        for e in evs:
            k = _key(e)
            seen[k] = seen.get(k, 0) + 1
            out[(k, seen[k])] = e
        return out
    a, b = numbered(ref), numbered(pil)
    rows = []
    for k in list(a) + [k for k in b if k not in a]:
        ea, eb = a.get(k), b.get(k)
        # named by the simulation's own words and numbers (the firmware's beside them where they differ)
        said = [e["reason"] for e in (ea, eb) if e is not None and not (e.get("before") or e.get("after"))]
        text = k[0][0] if not said else said[0] + (f"; in the loop: {said[1]}" if len(said) > 1 and said[1] != said[0]
                                                    else "")
        name = text + (f" (the {_ordinal(k[1])})" if k[1] > 1 else "")
        ta, tb = (ea or {}).get("time_s"), (eb or {}).get("time_s")
        rows.append({"event": name, "simulation_s": ta, "firmware_s": tb,
                     "difference_s": None if ta is None or tb is None else round(tb - ta, 6)})
    return sorted(rows, key=lambda r: min(v for v in (r["simulation_s"], r["firmware_s"]) if v is not None))


def path_rms(ref, pil) -> dict:
    """The distance (m) between the two runs' effector paths in F_i at the same times, per hybrid state (the
    simulation's), over the ticks both ran. (The UAV follows the mission's timed setpoints in both runs:
    comparing at the same time keeps the UAV's motion out of the distance.) The first ``TRANSIENT_S`` after
    each entry into a state (in either run) is the transition's transient: two runs whose transition
    differs by dt differ there by about the transient's slope times dt, which the event bound covers; the
    RMS bound applies to the rest of the state, and the transient's own RMS and largest distance are
    reported beside it.

    Parameters
    ----------
    ref, pil : Result
        The runs (the same tick).

    Returns
    -------
    dict
        State name -> {"rms_m" (outside the transients), "max_m", "ticks", "transient_rms_m",
        "transient_max_m", "all_rms_m" (every tick of the state)}.
    """
    n = min(ref.t.size, pil.t.size)
    t = np.asarray(ref.t[:n])
    d = np.linalg.norm(ref.out("p_e_i")[:, :n] - pil.out("p_e_i")[:, :n], axis=0)
    s_ref, s_pil = np.asarray(ref.state[:n]), np.asarray(pil.state[:n])
    entries = np.r_[t[np.flatnonzero(np.diff(s_ref)) + 1], t[np.flatnonzero(np.diff(s_pil)) + 1]]
    transient = np.zeros(n, bool)
    for t0 in entries:
        transient |= (t >= t0 - 1e-9) & (t < t0 + TRANSIENT_S)
    out = {}
    for s, name in LABEL.items():
        sel = s_ref == s
        if not sel.any():
            continue
        calm, tr = sel & ~transient, sel & transient
        out[name] = {"rms_m": float(np.sqrt(np.mean(d[calm] ** 2))) if calm.any() else 0.0,
                     "max_m": float(d[calm].max()) if calm.any() else 0.0, "ticks": int(calm.sum()),
                     "transient_rms_m": float(np.sqrt(np.mean(d[tr] ** 2))) if tr.any() else 0.0,
                     "transient_max_m": float(d[tr].max()) if tr.any() else 0.0,
                     "all_rms_m": float(np.sqrt(np.mean(d[sel] ** 2)))}
    return out


def compare(ref, pil) -> dict:
    """The side-by-side figures of two runs of one mission and whether they meet the bounds (events within
    ``EVENT_BOUND_S``, paths within ``PATH_BOUND_M`` RMS in each state, the grasp held in both, no overrun).

    Parameters
    ----------
    ref : Result
        The simulation's run.
    pil : Result
        The run with the firmware in the loop (``extra["firmware"]``: the board's summary).

    Returns
    -------
    dict
        ``events``, ``paths``, ``goal`` of each, ``board`` and ``checks`` (each bound: value, bound, met).
    """
    events = pair_events(ref.events, pil.events)
    paths = path_rms(ref, pil)
    o_ref, o_pil = outcome(ref), outcome(pil)
    board = pil.extra.get("firmware", {})
    worst_ev = max((abs(r["difference_s"]) for r in events if r["difference_s"] is not None), default=0.0)
    unpaired = [r["event"] for r in events if r["difference_s"] is None]
    worst_path = max((v["rms_m"] for v in paths.values()), default=0.0)
    checks = {
        "events_within_s": {"value": worst_ev, "bound": EVENT_BOUND_S, "unpaired": unpaired,
                            "met": worst_ev <= EVENT_BOUND_S and not unpaired},
        "path_rms_m": {"value": worst_path, "bound": PATH_BOUND_M, "met": worst_path <= PATH_BOUND_M},
        "goal_as_simulated": {"simulation": o_ref["goal"]["reached"], "firmware": o_pil["goal"]["reached"],
                              "met": o_pil["goal"]["reached"] == o_ref["goal"]["reached"]
                              and not o_pil["object_dropped"]["dropped"]},
        "overruns": {"value": board.get("overruns", 0) + board.get("ticks_over_period", 0), "bound": 0,
                     "met": board.get("overruns", 0) + board.get("ticks_over_period", 0) == 0},
        "diverged": {"simulation": ref.diverged or None, "firmware": pil.diverged or None,
                     "met": not pil.diverged and not ref.diverged},
    }
    return {"simulated_s": float(min(ref.t[-1], pil.t[-1])) if ref.t.size and pil.t.size else 0.0,
            "events": events, "paths": paths, "goal": {"simulation": o_ref["goal"], "firmware": o_pil["goal"]},
            "slip_in_hand": {"simulation": o_ref["slip_in_hand"], "firmware": o_pil["slip_in_hand"]},
            "board": board, "checks": checks, "met": all(c["met"] for c in checks.values()),
            "wall_s": {"simulation": ref.wall_time_s, "firmware": pil.wall_time_s},
            "real_time_factor": {"simulation": ref.real_time_factor, "firmware": pil.real_time_factor}}


def fly_both(params: Params, mission, duration: float | None = None, faults=None, progress=None):
    """The mission as simulated and with the firmware in the loop.

    Parameters
    ----------
    params : Params
        The parameter set (the firmware is generated from it).
    mission : Mission
        The mission.
    duration : float, optional
        Simulated time (s); the mission's by default.
    faults : pil.board.Faults, optional
        What goes wrong in the run in the loop.
    progress : callable, optional
        progress(t, total, state) of the run in the loop.

    Returns
    -------
    (Result, Result, Board)
        The simulation's run, the run in the loop and its board (``run_log``: every tick and telemetry).
    """
    from .board import Board

    ref = simulate(params, mission, duration=duration)
    board = Board(params, faults)
    pil = simulate(params, mission, duration=duration, firmware=board, progress=progress)
    return ref, pil, board


def plot_side_by_side(ref, pil, board, path: Path) -> None:
    """One figure: the effector's path in F_i of both runs (x and z), their distance, the board's CPU load per
    tick against its period, and its fail-safe.

    Parameters
    ----------
    ref, pil : Result
        The runs.
    board : Board
        The board of ``pil`` (its ``run_log``).
    path : Path
        The PNG.
    """
    import io

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = min(ref.t.size, pil.t.size)
    t = ref.t[:n]
    fig, axs = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    for ax, k, name in ((axs[0], 0, "x"), (axs[1], 2, "z (NED, down)")):
        _shade(ax, t, ref.state[:n])
        ax.plot(t, ref.out("p_e_i")[k, :n], label="simulation (double, modelled controllers)", lw=1.2)
        ax.plot(t, pil.out("p_e_i")[k, :n], "--", label="FlyingHandFirmware in simavr", lw=1.0)
        ax.set_ylabel(f"effector {name} in F_i (m)")
    axs[0].legend(fontsize=7)
    d = np.linalg.norm(ref.out("p_e_i")[:, :n] - pil.out("p_e_i")[:, :n], axis=0)
    _shade(axs[2], t, ref.state[:n])
    axs[2].plot(t, d * 1e3, color="0.55", lw=0.7, label="distance at each tick")
    # the bound is on each state's RMS (outside its entry transient): drawn against those RMS, not the distance
    rms = path_rms(ref, pil)
    first = True
    for code, name in LABEL.items():
        sel = np.asarray(ref.state[:n]) == code
        if name not in rms or not sel.any():
            continue
        axs[2].hlines(rms[name]["rms_m"] * 1e3, t[sel][0], t[sel][-1], color="k", lw=2.0,
                      label="RMS in each state (the bound's measure)" if first else None)
        first = False
    axs[2].axhline(PATH_BOUND_M * 1e3, color="r", ls=":", lw=0.8, label="bound on each state's RMS")
    axs[2].set_ylabel("distance (mm)")
    axs[2].legend(fontsize=7)
    log = board.run_log
    ts = log.tick_start / board.f_cpu
    axs[3].plot(ts, 100 * log.tick_cycles / log.period_cycles, ".", ms=1.5)
    axs[3].axhline(100, color="r", ls=":", lw=0.8, label=f"the period ({log.period_cycles:,.0f} cycles)")
    axs[3].set_ylabel("CPU load per tick (%)")
    axs[3].set_xlabel("t (s)")
    axs[3].set_ylim(0, 110)
    axs[3].legend(fontsize=7, loc="lower right")
    fig.suptitle("The mission with the firmware in the loop, beside the simulation")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=110)
    plt.close(fig)
    write_atomic(path, buf.getvalue())
