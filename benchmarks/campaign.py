"""Campaign throughput: the same runs as a serial loop in one process and on a local Dask cluster of this
machine's cores (``flyinghand campaign``), measured in one run (``python benchmarks/run.py --campaign``).

The campaign: RUNS short missions (``mission_short.toml``, 9 s: dock, grasp, pull-off) with the
manipulator's and the gripper's gains, the gripper's closing delay, the object's mass and the contact law's
stiffness and friction drawn per run. All of them are run-time inputs of the compiled mission and the runs
share the campaign's integration step (``engine.common_step``), so each process builds the frame once. The
serial loop is ``campaign.engine.run_one`` over the runs in this process (its first run builds, as a
worker's does);
the cluster's wall time counts its start, the workers' imports and builds, the scheduling and the Parquet
writes. The scheduling overhead per run is the cluster's worker-seconds beyond the runs' own wall time.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

RUNS = 640
SPEC = f"""runs = {RUNS}
seed = 2026
mission = "short"
[[vary]]
key = "gains.manipulator.natural_frequency"
dist = "uniform"
low = 15.0
high = 25.0
[[vary]]
key = "gains.gripper.natural_frequency"
dist = "uniform"
low = 25.0
high = 35.0
[[vary]]
key = "mission.gripper.close_delay"
dist = "uniform"
low = 0.2
high = 0.4
[[vary]]
key = "payload.object_mass"
dist = "uniform"
low = 0.03
high = 0.08
[[vary]]
key = "contact.stiffness"
dist = "log-uniform"
low = 1.0e5
high = 4.0e5
[[vary]]
key = "contact.friction"
dist = "normal"
mean = 0.6
std = 0.1
"""
BUILD_S = 5.0  # s: a run this long built the compiled mission (a run takes about 0.6 s here, a build some 10 s)
SERIAL = """
import json, sys, time
from flyinghand_sym.campaign import engine
from flyinghand_sym.campaign.spec import load_campaign
from flyinghand_sym.params import params_from_dict
from flyinghand_sym.sim.frame import build_frame
c = load_campaign(sys.argv[1])
params = params_from_dict(json.loads(open(sys.argv[2]).read()), source="campaign base")
t0 = time.perf_counter()
step = engine.common_step(c, params)
b0 = build_frame.cache_info().misses
rows = [engine.run_one(c, i, params, step=step) for i in range(int(sys.argv[4]))]
out = {"rows": rows, "serial_s": time.perf_counter() - t0, "builds": build_frame.cache_info().misses - b0,
       "step": list(step) if step else None}
open(sys.argv[3], "w").write(json.dumps(out, default=float))
"""


def campaign_bench(params) -> dict:
    """The serial loop and the cluster over the same RUNS runs; their rows must agree.

    Parameters
    ----------
    params : Params
        The parameters the campaign varies.

    Returns
    -------
    dict
        ``runs``, ``workers``, ``batch``, ``serial_s``, ``cluster_s``, ``speedup``, ``overhead_per_run_s``,
        ``run_s_median``, ``goal_reached``, ``same_outcomes``, ``step``, ``serial_builds`` (frames the loop's
        process built) and ``cluster_builds`` (the cluster's runs of more than BUILD_S: those that built).
    """
    import json
    import subprocess
    import sys

    import dask
    import distributed  # noqa: F401  (its configuration: the workers' environment)
    import numpy as np

    from flyinghand_sym.campaign import engine
    from flyinghand_sym.campaign.spec import load_campaign

    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "campaign.toml"
        f.write_text(SPEC)
        c = load_campaign(f)
        # the serial loop in a process of its own with the environment Dask gives its workers (one BLAS /
        # OpenMP thread: distributed.nanny.pre-spawn-environ), so that both run the same single-threaded runs
        env = {**os.environ, **{k: str(v) for k, v in dask.config.get("distributed.nanny.pre-spawn-environ").items()}}
        (Path(tmp) / "params.json").write_text(json.dumps(params.to_dict()))
        r = subprocess.run([sys.executable, "-c", SERIAL, str(f), str(Path(tmp) / "params.json"),
                            str(Path(tmp) / "serial.json"), str(RUNS)], env=env, capture_output=True, text=True)
        if r.returncode:
            raise RuntimeError(f"the serial loop failed: {r.stderr.strip()[-2000:]}")
        d = json.loads((Path(tmp) / "serial.json").read_text())
        serial, serial_s, builds, step = d["rows"], d["serial_s"], d["builds"], d["step"]
        out = Path(tmp) / "out"
        s = engine.run_campaign(c, params, out, workers=os.cpu_count(), quiet=True)
        rows = engine.read_rows(out)
    same = all(all(a[k] == b[k] for k in engine.OUTCOME if k != "wall_s") for a, b in zip(serial, rows))
    return {"runs": RUNS, "workers": s["workers"], "batch": s["batch"], "serial_s": serial_s,
            "cluster_s": s["wall_s"], "speedup": serial_s / s["wall_s"],
            "overhead_per_run_s": s["overhead_per_run_s"],
            "run_s_median": float(np.median([r["wall_s"] for r in serial])),
            "goal_reached": sum(1 for r in rows if r["goal_reached"]), "same_outcomes": bool(same),
            "step": step, "serial_builds": builds,
            "cluster_builds": sum(1 for r in rows if (r["wall_s"] or 0.0) > BUILD_S)}


def campaign_section(r: dict) -> str:
    """BENCHMARKS.md's campaign section.

    Parameters
    ----------
    r : dict
        ``campaign_bench``'s result.

    Returns
    -------
    str
        Markdown.
    """
    met = "met" if r["speedup"] >= 1.8 else "**not met**"
    rate = r["runs"] / r["cluster_s"]
    return f"""
## Campaigns (`flyinghand campaign`, Dask distributed)

{r['runs']} short missions (9 s each: dock, grasp, pull-off) with the manipulator's and the gripper's gains,
the gripper's closing delay, the object's mass and the contact law's stiffness and friction drawn per run
(`benchmarks/campaign.py`), as a serial loop in one process (with the one BLAS / OpenMP thread Dask gives
its workers) and on a local Dask cluster of {r['workers']} workers (one per core, batches of at most
{r['batch']} runs, shrinking to single runs at the end), in the same run. All the varied keys are run-time
inputs of the compiled mission and every run takes the campaign's integration step
({r['step'][0] if r['step'] else 'each its own'}, {r['step'][1] if r['step'] else ''} steps a tick, the
finest the ranges' corners need): the loop's process built the mission {r['serial_builds']} time(s), and
{r['cluster_builds']} of the cluster's runs took over {BUILD_S:g} s (a build) for its {r['workers']} workers.
A run's median wall time in the loop: {r['run_s_median']:.2f} s.

| | wall time (s) | runs per s |
|---|---|---|
| serial loop | {r['serial_s']:.1f} | {r['runs'] / r['serial_s']:.2f} |
| Dask, {r['workers']} workers (its start, imports and builds included) | {r['cluster_s']:.1f} | {rate:.2f} |

Throughput {r['speedup']:.2f}x the serial loop (goal 1.8x on this machine's 2 cores: {met}); the scheduling
overhead {r['overhead_per_run_s']:.3f} s a run (the cluster's worker-seconds beyond the runs' own wall
time: its start, the workers' imports and first builds, the Parquet writes). {r['goal_reached']} of
{r['runs']} runs reached the goal; the cluster's outcomes equal the loop's run for run: {r['same_outcomes']}.
"""
