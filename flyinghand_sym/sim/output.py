"""What ``flyinghand simulate`` writes: the time series (CSV and NPZ), the events, a summary, the plots.

Everything is computed first and written through atomic renames, so a run that stops (a divergence)
still leaves complete files of what it computed up to then, and a failure never leaves a half file.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from ..fileio import write_atomic
from ..models.environment import NAMES, Mode
from ..models.gripper import hand_shape, n_joints
from .plots import STORAGES, damper_work, passivity_excess, reading_work, write_plots
from .run import grasp_closed
from .scene import plot_side_view

PAPER_EVENTS = {"dock": 6.7, "aerial_grasp": 11.0}


def series(res) -> dict[str, np.ndarray]:
    """The named time series of a run (SI units).

    Parameters
    ----------
    res : Result
        A run.

    Returns
    -------
    dict of str to numpy.ndarray
        Column name (with its unit) -> values per tick; ``state`` the hybrid state's name (free_flight,
        dock, aerial_grasp), ``state_code`` its number (``models.environment.Mode``).
    """
    cols = {"t_s": res.t, "state": np.array([NAMES[int(s)] for s in res.state], dtype=str),
            "state_code": res.state.astype(float)}

    def add(prefix, arr, names):
        for i, n in enumerate(names):
            cols[f"{prefix}_{n}"] = arr[i]

    xyz = ("x", "y", "z")
    add("p_b_i_m", res.x("p_b_i"), xyz)
    add("p_ref_i_m", res.hold("p_ref_i"), xyz)
    add("v_b_i_mps", res.x("v_b_i"), xyz)
    add("q_b_i", res.x("q_b_i"), ("w", "x", "y", "z"))
    add("p_e_m_m", res.out("p_e_m"), xyz)
    add("p_ref_m_m", res.hold("p_ref_m"), xyz)
    add("theta_rad", res.x("theta"), ("1", "2", "3"))
    add("tau_man_Nm", res.hold("tau_man"), ("1", "2", "3"))
    cols["tau_grip_Nm"] = res.hold("tau_m")[0]
    n_rot = len(res.params.quadrotor.rotors)
    add("rotor_N", res.hold("f")[:n_rot], [str(i + 1) for i in range(n_rot)])
    cols["s_m"] = res.x("s")[0]
    shape = hand_shape(res.params.gripper)
    add("q_finger_rad", res.x("q"), [f"{k + 1}{j + 1}" for k, f in enumerate(shape) for j in range(f.n)])
    add("p_o_i_m", res.x("p_o_i"), xyz)
    add("f_n_N", res.out("f_n"), [f"phalanx{k}" for k in range(1, n_joints(res.params.gripper) + 1)] + ["palm"])
    add("f_floor_N", res.out("f_floor"), ["object"] + [f"foot{k}" for k in range(1, 5)])
    cols["tension_N"] = res.out("tension")[0]
    cols["pull_N"] = res.out("pull")[0]
    cols["attached"] = res.hold("attached")[0]
    for loop in STORAGES:
        cols[f"V_{loop}_J"] = res.storage(f"V_{loop}")
        cols[f"excess_{loop}_J"] = passivity_excess(res, loop)
    return cols


def outcome(res) -> dict:
    """Whether the mission reached its goal, and how well the hand kept the object.

    The goal is four steps, each with the time it was reached: docked (the first dock), grasped (the
    grasp closed: ``run.grasp_closed``), detached (the clip let go, the aerial grasp), held to the end
    (the run ends in the aerial grasp, the supervisor's grasp force above ``states.dock_off_force``: the
    object never dropped, no divergence). How many of the seven contacts are loaded at the end is
    reported beside it.

    Parameters
    ----------
    res : Result
        A run.

    Returns
    -------
    dict
        ``goal`` (``docked``, ``grasped``, ``detached``, ``held_to_end``: {reached, time_s}; ``reached``),
        ``object_dropped`` ({dropped, time_s}), ``slip_in_hand`` (the object's displacement in F_e from
        the grasp's closing: ``max_mm``, ``end_mm``, ``from_s``; None before it closed) and ``grasp_at_end``
        (``closed`` and the contacts loaded, of all the hand's).
    """
    def first(pred):
        return next((e["time_s"] for e in res.events if pred(e)), None)

    t = res.t
    dock_t = first(lambda e: e["after"] == "dock")
    detach_t = first(lambda e: e["after"] == "aerial_grasp")
    drop_t = first(lambda e: e["before"] == "aerial_grasp" and e["after"] == "free_flight")
    closed = grasp_closed(res) if t.size else np.zeros(0, bool)
    k0 = int(np.argmax(closed)) if closed.any() else None
    grasp_t = float(t[k0]) if k0 is not None else None
    slip = None
    if k0 is not None:
        c = res.out("c_o_e")
        d = np.linalg.norm(c[:, k0:] - c[:, [k0]], axis=0) * 1e3
        slip = {"max_mm": float(d.max()), "end_mm": float(d[-1]), "from_s": grasp_t}
    end_closed = bool(closed[-1]) if t.size else False
    held = (detach_t is not None and drop_t is None and not res.diverged and t.size > 0
            and int(res.state[-1]) == Mode.AERIAL_GRASP)
    goal = {"docked": {"reached": dock_t is not None, "time_s": dock_t},
            "grasped": {"reached": grasp_t is not None, "time_s": grasp_t},
            "detached": {"reached": detach_t is not None, "time_s": detach_t},
            "held_to_end": {"reached": bool(held), "time_s": float(t[-1]) if held else None}}
    goal["reached"] = all(g["reached"] for g in goal.values())
    return {"goal": goal, "object_dropped": {"dropped": drop_t is not None, "time_s": drop_t},
            "slip_in_hand": slip,
            "grasp_at_end": {"closed": end_closed,
                             "contacts_loaded": int(np.sum(res.out("f_n")[:, -1] > 0)) if t.size else 0}}


def goal_line(res) -> str:
    """One line saying which steps of the goal a run missed, with the times of those it reached.

    Parameters
    ----------
    res : Result
        A run.

    Returns
    -------
    str
        Empty when the goal was reached.
    """
    o = outcome(res)
    g = o["goal"]
    if g["reached"]:
        return ""
    steps = ("docked", "grasped", "detached", "held_to_end")
    missed = [k.replace("_", " ") for k in steps if not g[k]["reached"]]
    done = [f"{k.replace('_', ' ')} at {g[k]['time_s']:.3f} s" for k in steps if g[k]["reached"]]
    why = f"; the object was dropped at {o['object_dropped']['time_s']:.3f} s" if o["object_dropped"]["dropped"] else ""
    return (f"mission goal not reached: not {', not '.join(missed)}" + (f" ({', '.join(done)})" if done else "")
            + why)


def summary(res) -> dict:
    """The run in numbers: the events against the paper's, the timing and the integrator.

    Parameters
    ----------
    res : Result
        A run.

    Returns
    -------
    dict
        ``events_vs_paper`` (s), ``simulated_s``, ``wall_s``, ``real_time_factor``, ``integrator``,
        ``step_s``, the ``outcome`` (goal, drop, slip in the hand, the grasp at the end) and the rest of
        ``summary.json``.
    """
    first = {}
    for e in res.events:
        if e["after"] and e["after"] not in first:
            first[e["after"]] = e["time_s"]
    ev = {k: {"simulated_s": first.get(k), "paper_s": v,
              "difference_s": (first[k] - v) if k in first else None} for k, v in PAPER_EVENTS.items()}
    exc = storage_check(res)
    tm = res.timing
    return {"mission": res.mission.source, "params_digest": res.params.digest(),
            "simulated_s": float(res.t[-1]) if res.t.size else 0.0, "wall_s": res.wall_time_s,
            "real_time_factor": res.real_time_factor, "diverged": res.diverged or None,
            "tick_s": tm.tick, "integrator": tm.method, "step_s": tm.step, "steps_per_tick": tm.substeps,
            "fastest_mode_rad_s": tm.fastest_mode,
            "friction_fastest_mode_rad_s": tm.friction_mode, "controller_ticks": tm.every,
            "events_vs_paper": ev, "passivity_along_trajectory": exc, **outcome(res),
            "contact_bounces": res.extra.get("bounces", 0),
            # the frames run again with finer steps (a stiffness the chosen step does not resolve)
            "refined_frames": [{"t_s": t, "steps_per_tick": n} for t, n in res.extra.get("refined_frames", [])]}


EXCESS_FLOOR_J = 1e-9  # an excess below this is rounding (J)


def storage_check(res) -> dict:
    """The storage check along the run (``plots.passivity_excess``), per loop: the largest excess, when, what
    came before it, and what explains it: for the loops the firmware runs, the work its reading error did
    up to then (``plots.reading_work``: it acts on readings a sample late and its filtered rates, not on the
    state) less what its damper had dissipated (``plots.damper_work``): the power balance's two terms, whose
    difference is the excess up to the integration's error.

    Parameters
    ----------
    res : Result
        A run.

    Returns
    -------
    dict
        Loop -> ``max_excess_J``, ``at_s``, ``dissipated_J``, ``after_event`` (the last event before, or None),
        ``reading_work_J`` and ``damper_work_J`` (None where not measured), ``unexplained_J`` (the excess less
        their difference) and ``explanation`` (a sentence).
    """
    out = {}
    for loop in STORAGES:
        e = passivity_excess(res, loop) if res.t.size else np.zeros(1)
        k = int(np.argmax(e))
        mx, t = float(e[k]), float(res.t[k]) if res.t.size else 0.0
        before = [x for x in res.events if x["time_s"] <= t + 1e-12]
        last = before[-1] if before else None
        w, d = (reading_work(res, loop), damper_work(res, loop)) if res.t.size else (None, None)
        wk, dk = (float(w[k]), float(d[k])) if w is not None else (None, None)
        row = {"max_excess_J": max(mx, 0.0), "at_s": t, "dissipated_J": float(-np.min(e)),
               "after_event": None if last is None else {"time_s": last["time_s"], "reason": last["reason"]},
               "reading_work_J": wk, "damper_work_J": dk, "unexplained_J": (mx - (wk - dk)) if wk is not None else None}
        when = "" if last is None else f", {1e3 * (t - last['time_s']):.0f} ms after: {last['reason']}"
        when += f" ({mx / max(row['dissipated_J'], 1e-300):.1e} of the energy dissipated)" if mx > 0 else ""
        if mx <= EXCESS_FLOOR_J:
            text = "no excess: the storage never rose above the work supplied (passive along the trajectory)"
        elif loop == "fric":
            text = f"{mx:.3g} J at {t:.3f} s{when}: the step's integration error in the bristles' stiff states"
        elif wk is None:
            text = (f"{mx:.3g} J at {t:.3f} s{when}: the UAV's law is sampled at its control rate and held, so its "
                    "force between samples differs from (13)'s (not measured along the run)")
        else:
            text = (f"{mx:.3g} J at {t:.3f} s{when}: the firmware law acts on its readings (a sample late, the rate "
                    f"through its filter), not on the state; that difference had done {wk:.3g} J of work by then, "
                    f"against {dk:.3g} J its damper had taken out: {wk - dk:.3g} J, the excess to "
                    f"{abs(mx - (wk - dk)):.1g} J")
        row["explanation"] = text
        out[loop] = row
    return out


def events_record(res) -> list[dict]:
    """``events.json``: the run's events in time order, each at its tick (the time rounded to the tick) with
    its ``kind``: ``transition`` (a hybrid-state change, with ``before`` and ``after``) or ``event`` (tracking
    on or off, the grasp closed, the object detached).

    Parameters
    ----------
    res : Result
        A run.

    Returns
    -------
    list of dict
        time_s (s), kind, before, after (empty for an event), reason.
    """
    tick = res.timing.tick
    digits = max(0, -int(math.floor(math.log10(tick))) + 3)
    rows = []
    for e in res.events:
        k = "transition" if e.get("before") else "event"
        rows.append({"time_s": round(round(e["time_s"] / tick) * tick, digits), "kind": k,
                     "before": e.get("before", ""), "after": e.get("after", ""), "reason": e["reason"]})
    return sorted(rows, key=lambda r: r["time_s"])


def write_outputs(res, out: Path) -> list[Path]:
    """A run's files into ``out``: the time series, the summary, the events and the plots, each written atomically.

    Parameters
    ----------
    res : Result
        A run.
    out : Path
        The folder.

    Returns
    -------
    list of Path
        The files written.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cols = series(res)
    names = [n for n in cols if n != "state"]          # the numbers; the state's name goes in the second column
    data = np.column_stack([cols[n] for n in names]) if res.t.size else np.zeros((0, len(names)))
    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", comments="", fmt="%.9g")
    lines = buf.getvalue().splitlines()
    rows = [f"{t},{s},{rest}" for (t, _, rest), s in zip((ln.partition(",") for ln in lines), cols["state"])]
    write_atomic(out / "timeseries.csv", "\n".join([",".join(["t_s", "state", *names[1:]]), *rows]) + "\n")
    nb = io.BytesIO()
    np.savez_compressed(nb, **cols, log=res.log)
    write_atomic(out / "timeseries.npz", nb.getvalue())
    write_atomic(out / "events.json", json.dumps(events_record(res), indent=2) + "\n")
    write_atomic(out / "summary.json", json.dumps(summary(res), indent=2, default=float) + "\n")
    paths = [out / "timeseries.csv", out / "timeseries.npz", out / "events.json", out / "summary.json"]
    if res.t.size:
        paths += write_plots(res, out)
        plot_side_view(res, out / "side_view.png")
        paths.append(out / "side_view.png")
    return paths
