"""What ``flyinghand simulate`` writes: the time series (CSV and NPZ), the events, a summary, the plots.

Everything is computed first and written through atomic renames, so a run that stops (a divergence)
still leaves complete files of what it computed up to then, and a failure never leaves a half file.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from ..fileio import write_atomic
from .plots import passivity_excess, write_plots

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
        Column name (with its unit) -> values per tick.
    """
    cols = {"t_s": res.t, "state": res.state.astype(float)}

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
    add("rotor_N", res.hold("f"), ("1", "2", "3", "4"))
    cols["s_m"] = res.x("s")[0]
    add("q_finger_rad", res.x("q"), [f"{k}{j}" for k in range(1, 4) for j in (1, 2)])
    add("p_o_i_m", res.x("p_o_i"), xyz)
    add("f_n_N", res.out("f_n"), [f"phalanx{k}" for k in range(1, 7)] + ["palm"])
    cols["tension_N"] = res.out("tension")[0]
    cols["pull_N"] = res.out("pull")[0]
    cols["attached"] = res.hold("attached")[0]
    for loop in ("uav", "man", "grip"):
        cols[f"V_{loop}_J"] = res.storage(f"V_{loop}")
        cols[f"excess_{loop}_J"] = passivity_excess(res, loop)
    return cols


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
        ``step_s`` and the rest of ``summary.json``.
    """
    first = {}
    for e in res.events:
        if e["after"] and e["after"] not in first:
            first[e["after"]] = e["time_s"]
    ev = {k: {"simulated_s": first.get(k), "paper_s": v,
              "difference_s": (first[k] - v) if k in first else None} for k, v in PAPER_EVENTS.items()}
    exc = {loop: {"max_excess_J": float(np.max(passivity_excess(res, loop))) if res.t.size else 0.0,
                  "dissipated_J": float(-np.min(passivity_excess(res, loop))) if res.t.size else 0.0}
           for loop in ("uav", "man", "grip")}
    tm = res.timing
    return {"mission": res.mission.source, "params_digest": res.params.digest(),
            "simulated_s": float(res.t[-1]) if res.t.size else 0.0, "wall_s": res.wall_time_s,
            "real_time_factor": res.real_time_factor, "diverged": res.diverged or None,
            "tick_s": tm.tick, "integrator": tm.method, "step_s": tm.step, "steps_per_tick": tm.substeps,
            "fastest_mode_rad_s": tm.fastest_mode, "controller_ticks": tm.every,
            "events_vs_paper": ev, "passivity_along_trajectory": exc,
            "object_dropped": any(e["after"] == "free_flight" and e["before"] == "aerial_grasp" for e in res.events)}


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
    names = list(cols)
    data = np.column_stack([cols[n] for n in names]) if res.t.size else np.zeros((0, len(names)))
    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", header=",".join(names), comments="", fmt="%.9g")
    write_atomic(out / "timeseries.csv", buf.getvalue())
    nb = io.BytesIO()
    np.savez_compressed(nb, **cols, log=res.log)
    write_atomic(out / "timeseries.npz", nb.getvalue())
    write_atomic(out / "events.json", json.dumps(res.events, indent=2) + "\n")
    write_atomic(out / "summary.json", json.dumps(summary(res), indent=2, default=float) + "\n")
    paths = [out / "timeseries.csv", out / "timeseries.npz", out / "events.json", out / "summary.json"]
    if res.t.size:
        paths += write_plots(res, out)
    return paths
