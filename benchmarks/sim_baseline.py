"""The peer of the compiled mission simulation: the same plant (``sim.plant.assemble`` on NumPy, the
subsystem models through ``sympy.lambdify`` with their own intermediates as the CSE) integrated with
``scipy.integrate.solve_ivp`` (RK45, rtol 1e-6, atol 1e-9), tick by tick, under the inputs the compiled
run's controllers applied (its zero-order-hold log): the same plant, the same inputs, no Python-free loop.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from flyinghand_sym.sim import run
from flyinghand_sym.sim.integrators import rk4_steps
from flyinghand_sym.sim.plant import assemble, subsystem_models, tick_par
from flyinghand_sym.testing.numpy_ops import NumpyOps


def lambdified(sf):
    """sf as a NumPy callable returning its outputs in port order (flat, column-major)."""
    flat_in = [s for p in sf.inputs for s in p.value]
    sizes = [p.size for p in sf.inputs]
    outs = [p.value for p in sf.outputs]
    flat_out = [m[i, j] for m in outs for j in range(m.cols) for i in range(m.rows)]
    chain = list(sf.intermediates)
    lam = sp.lambdify(flat_in, flat_out, modules="math", cse=lambda exprs: (chain, list(exprs)))
    cuts = np.cumsum([0] + [m.rows * m.cols for m in outs])

    def call(*args):
        vals = []
        for a, n in zip(args, sizes):
            vals.extend(np.ravel(np.asarray(a, float))[:n] if n > 1 else [float(np.ravel(np.asarray(a, float))[0])])
        r = np.array(lam(*vals), float)
        return tuple(r[cuts[k]:cuts[k + 1]] for k in range(len(outs)))
    return call


def baseline_run(params, res, start: float, horizon: float) -> dict:
    """Replay the compiled run ``res`` from ``start`` for ``horizon`` seconds with the baseline, from
    the compiled run's state at ``start``."""
    t0 = time.perf_counter()
    fns = {k: lambdified(sf) for k, sf in subsystem_models(params).items()}
    build = time.perf_counter() - t0
    tick = res.timing.tick
    k0, n_ticks = int(round(start / tick)), int(round(horizon / tick))
    lg = res.layouts[1]
    hold, xs = res.log[lg.hold], res.log[lg.x]
    x = run.initial_state(params, res.mission) if k0 == 0 else xs[:, k0 - 1].copy()
    nfev = 0
    t0 = time.perf_counter()
    for k in range(k0, k0 + n_ticks):
        # the inputs held over tick k are the ones logged at its end (set at its start)
        u = np.concatenate([hold[run.HOLD["f"], k], hold[run.HOLD["tau_man"], k], hold[run.HOLD["tau_m"], k]])
        par = tick_par(params, attached=hold[run.HOLD["attached"], k - 1][0] if k else 1.0)
        sol = solve_ivp(lambda t, xx: assemble(params, NumpyOps, fns, xx, u, par)[0], (0.0, tick), x,
                        method="RK45", rtol=1e-6, atol=1e-9)
        nfev += sol.nfev
        x = sol.y[:, -1]
    wall = time.perf_counter() - t0
    ref = xs[:, k0 + n_ticks - 1]
    return {"start_s": start, "horizon_s": horizon, "wall_s": wall, "lambdify_build_s": build,
            "rhs_evaluations": nfev, "real_time_factor": horizon / wall,
            "uav_position_difference_m": float(np.linalg.norm(x[run.STATE["p_b_i"]] - ref[run.STATE["p_b_i"]])),
            "object_position_difference_m": float(np.linalg.norm(x[run.STATE["p_o_i"]] - ref[run.STATE["p_o_i"]]))}


WARM_RUNS = 5
_WARM = """
import json, sys
from flyinghand_sym.params import load_params
from flyinghand_sym.sim.mission import load_mission
from flyinghand_sym.sim import run
p, m = load_params(), load_mission()
run.simulate(p, m)
print(json.dumps({"duration": m.duration, "walls": [run.simulate(p, m).wall_time_s for _ in range(int(sys.argv[1]))]}))
"""


def warm_at(ref: str) -> dict:
    """The default mission's warm wall times (best of WARM_RUNS) at git ``ref`` of this repository: a
    temporary worktree of it (removed after, with only what it made), run in a fresh process with that
    tree first on the path.

    Parameters
    ----------
    ref : str
        A commit or branch.

    Returns
    -------
    dict
        The commit, its wall times (s) and best real-time factor.
    """
    root = Path(__file__).resolve().parents[1]
    sha = subprocess.run(["git", "-C", str(root), "rev-parse", ref], capture_output=True, text=True,
                         check=True).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "-C", str(root), "worktree", "add", "--detach", str(tree), sha], check=True,
                       capture_output=True)
        try:
            env = dict(os.environ, PYTHONPATH=str(tree))
            out = subprocess.run([sys.executable, "-c", _WARM, str(WARM_RUNS)], capture_output=True, text=True,
                                 env=env, cwd=tmp, check=True).stdout
        finally:
            subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force", str(tree)], capture_output=True)
    got = json.loads(out.strip().splitlines()[-1])
    return {"commit": sha[:7], "wall_s": got["walls"], "real_time_factor": got["duration"] / min(got["walls"])}


def sim_bench(params, against: tuple = ()) -> dict:
    """The compiled default mission (cold: build and compile; warm: the run) against the baseline on a
    free-flight window and a grasp window of the same run; the baseline's whole-mission time is
    projected from the two windows by the time the mission spends in contact. ``against``: git refs whose
    warm runs are measured in the same run (``before``, one entry each)."""
    from flyinghand_sym.sim.mission import load_mission

    mission = load_mission()
    t0 = time.perf_counter()
    res = run.simulate(params, mission)
    cold = time.perf_counter() - t0
    warm = [run.simulate(params, mission).wall_time_s for _ in range(WARM_RUNS)]  # best of 5: the machine is shared
    before = [warm_at(ref) for ref in against]
    # the previous integrator, same run: explicit RK4 at the step the grasp's friction needs
    n_rk4 = rk4_steps(params, mission, res.timing.tick)
    rk4 = run.simulate(params, mission, integrator=("rk4", n_rk4))
    rk4 = {"wall_s": rk4.wall_time_s, "steps_per_tick": n_rk4, "real_time_factor": rk4.real_time_factor,
           "object_position_difference_m": float(np.max(np.abs(rk4.x("p_o_i") - res.x("p_o_i")))),
           "events_s": [e["time_s"] for e in rk4.events if e["after"]]}
    free = baseline_run(params, res, 1.0, 1.0)
    grasp = baseline_run(params, res, 8.0, 0.2)
    in_contact = float(np.mean(np.max(res.out("f_n"), axis=0) > 0) * mission.duration)
    projected = (mission.duration - in_contact) / free["real_time_factor"] + in_contact / grasp["real_time_factor"]
    compiled_s = min(warm)
    return {"compiled": {"wall_s": compiled_s, "cold_s": cold, "real_time_factor": mission.duration / compiled_s,
                         "integrator": res.timing.method, "step_s": res.timing.step,
                         "steps_per_tick": res.timing.substeps,
                         "events_s": [e["time_s"] for e in res.events if e["after"]]},
            "compiled_rk4": rk4,
            "baseline_free_flight": free, "baseline_grasp": grasp, "contact_time_s": in_contact,
            "baseline_projected_wall_s": projected,
            "baseline_projected_real_time_factor": mission.duration / projected,
            "ratio": projected / compiled_s,
            **({"before": before} if before else {}),
            "friction_fastest_mode_rad_s": res.timing.friction_mode, "fastest_mode_rad_s": res.timing.fastest_mode,
            "slip_in_hand_max_mm": _slip(res)}


def _slip(res) -> float:
    from flyinghand_sym.sim.output import outcome

    s = outcome(res)["slip_in_hand"]
    return s["max_mm"] if s else float("nan")
