"""Campaign throughput: the same runs as a serial loop in one process, as two plain processes (the
machine's own parallelism, no Dask) and on a local Dask cluster of this machine's cores (``flyinghand
campaign``'s ``run_campaign``), measured in one run (``python benchmarks/run.py --campaign``).

The campaign: RUNS short missions (``mission_short.toml``, 9 s: dock, grasp, pull-off) with the
manipulator's and the gripper's gains, the gripper's closing delay, the object's mass and the contact law's
stiffness and friction drawn per run. All of them are run-time inputs of the compiled mission and the runs
share the campaign's integration step (``engine.common_step``), so each process builds the frame once.

This machine's second core is shared with its host's other guests: over a few seconds, two busy processes
get anything from 1.2x to 2.2x one process's throughput. So the three are interleaved: the runs go in
ROUNDS consecutive blocks, and each block is run by the serial loop, by the pair and by the cluster in
turn (the order rotating from block to block), so that a slow spell of the host falls on all three alike.
Each contestant keeps its processes over the rounds, as one campaign would, and is timed from its
processes' start: the serial loop's and the pair's processes (with the one BLAS / OpenMP thread Dask gives
its workers) with their imports, the campaign's step choice and their builds; the cluster with its start,
the workers' imports and builds, every block a ``run_campaign`` call on the same client (its step choice,
its Parquet writes and each block's tail, where one worker waits for the other's last run, included).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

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
ROUNDS = 10
BUILD_S = 5.0  # s: a run this long built the compiled mission (a run takes about 0.5 s here, a build some 10 s)
SERVER = """
import json, sys, time
from flyinghand_sym.campaign import engine
from flyinghand_sym.campaign.spec import load_campaign
from flyinghand_sym.params import params_from_dict
from flyinghand_sym.sim.frame import build_frame
c = load_campaign(sys.argv[1])
params = params_from_dict(json.loads(open(sys.argv[2]).read()), source="campaign base")
step, b0 = None, build_frame.cache_info().misses
print("ready", flush=True)
for line in sys.stdin:
    t0 = time.perf_counter()
    step = engine.common_step(c, params) if step is None else step
    rows = [engine.run_one(c, i, params, step=step) for i in json.loads(line)]
    print(json.dumps({"rows": rows, "s": time.perf_counter() - t0, "builds": build_frame.cache_info().misses - b0,
                      "step": list(step) if step else None}, default=float), flush=True)
"""


class _Loop:
    """Processes running ``engine.run_one`` over the blocks they are sent, a share each (1: the serial loop)."""

    def __init__(self, n: int, args: list, env: dict):
        import subprocess
        import sys
        import time
        t0 = time.perf_counter()
        self.procs = [subprocess.Popen([sys.executable, "-c", SERVER, *args], env=env, stdin=subprocess.PIPE,
                                       stdout=subprocess.PIPE, text=True) for _ in range(n)]
        for p in self.procs:
            if p.stdout.readline().strip() != "ready":
                raise RuntimeError("a benchmark process did not start: " + (p.communicate()[1] or ""))
        self.start_s = time.perf_counter() - t0      # the processes' start and imports, counted as the cluster's
        self.s, self.rows, self.builds, self.step = self.start_s, [], 0, None

    def block(self, ids: list) -> float:
        import json
        import time
        t0 = time.perf_counter()
        n = len(self.procs)
        for k, p in enumerate(self.procs):
            p.stdin.write(json.dumps(ids[k::n]) + "\n")
            p.stdin.flush()
        replies = []
        for p in self.procs:
            line = p.stdout.readline()
            if not line:
                raise RuntimeError("a benchmark process died")
            replies.append(json.loads(line))
        dt = time.perf_counter() - t0
        self.s += dt
        self.rows += [r for d in replies for r in d["rows"]]
        self.builds = sum(d["builds"] for d in replies)
        self.step = replies[0]["step"]
        return dt

    def close(self) -> None:
        for p in self.procs:
            p.stdin.close()
            p.wait()


def _cpu_s(procs) -> float:
    """The CPU seconds (user + system) of these processes so far (those gone count 0)."""
    import psutil
    total = 0.0
    for p in procs:
        try:
            t = p.cpu_times()
            total += t.user + t.system
        except psutil.Error:
            pass
    return total


def campaign_bench(params) -> dict:
    """The serial loop, the pair of plain processes and the cluster over the same RUNS runs, interleaved in
    ROUNDS blocks; their rows must agree.

    Parameters
    ----------
    params : Params
        The parameters the campaign varies.

    Returns
    -------
    dict
        ``runs``, ``rounds``, ``workers``, ``batch``, ``serial_s``, ``pair_s``, ``cluster_s`` (its start
        included), ``cluster_start_s``, ``serial_start_s``, ``pair_start_s`` (the loops' imports),
        ``speedup`` (serial / cluster), ``pair_speedup`` (serial / pair: what
        the machine gave two processes), ``dask_share`` (pair / cluster), ``round_speedups`` and
        ``round_pair_speedups`` (per block), ``overhead_per_run_s`` (over the whole campaign, its start
        included) and ``block_overheads_per_run_s`` (each block's, its tail included), ``run_s_median`` (serial loop),
        ``pair_run_s_median`` and ``cluster_run_s_median``, ``idle_cluster_cpu`` (the idle cluster's CPU use
        while the others ran, in cores), ``goal_reached``, ``same_outcomes``, ``step``, ``serial_builds`` and
        ``cluster_builds`` (the cluster's runs of more than BUILD_S: those that built).
    """
    import json
    import time

    import dask
    import distributed  # noqa: F401  (its configuration: the workers' environment)
    import psutil

    from flyinghand_sym.campaign import engine
    from flyinghand_sym.campaign.spec import load_campaign

    workers = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "campaign.toml"
        f.write_text(SPEC)
        c = load_campaign(f)
        # the loops' processes with the environment Dask gives its workers (one BLAS / OpenMP thread:
        # distributed.nanny.pre-spawn-environ), so that all three run the same single-threaded runs
        env = {**os.environ, **{k: str(v) for k, v in dask.config.get("distributed.nanny.pre-spawn-environ").items()}}
        (Path(tmp) / "params.json").write_text(json.dumps(params.to_dict()))
        args = [str(f), str(Path(tmp) / "params.json")]
        serial, pair = _Loop(1, args, env), _Loop(workers, args, env)
        out = Path(tmp) / "out"
        t0 = time.perf_counter()
        client, cluster = engine.connect(None, workers)
        start_s = time.perf_counter() - t0
        me = psutil.Process()
        loops = {p.pid for p in serial.procs + pair.procs}
        dask_procs = [me] + [p for p in me.children(recursive=True) if p.pid not in loops]
        cluster_s, work_s, idle_cpu, idle_s = start_s, 0.0, 0.0, 0.0
        rounds, round_pairs, block_overheads = [], [], []
        try:
            blocks = np.array_split(np.arange(RUNS), ROUNDS)
            for r, ids in enumerate(blocks):
                ids = [int(i) for i in ids]
                times = {}
                for who in (["serial", "pair", "cluster"] * 2)[r % 3:r % 3 + 3]:
                    if who == "cluster":
                        s = engine.run_campaign(c, params, out, quiet=True, client=client, run_ids=ids)
                        times[who] = s["wall_s"]
                        cluster_s += s["wall_s"]
                        work_s += s["work_s"]
                        block_overheads.append(max(0.0, s["wall_s"] * workers - s["work_s"]) / len(ids))
                    else:
                        cpu0 = _cpu_s(dask_procs)
                        times[who] = (serial if who == "serial" else pair).block(ids)
                        idle_cpu += _cpu_s(dask_procs) - cpu0
                        idle_s += times[who]
                rounds.append(times["serial"] / times["cluster"])
                round_pairs.append(times["serial"] / times["pair"])
                print(f"  block {r + 1}/{ROUNDS}: serial {times['serial']:.1f} s, pair {times['pair']:.1f} s, "
                      f"cluster {times['cluster']:.1f} s", flush=True)
        finally:
            client.close()
            cluster.close()
            serial.close()
            pair.close()
        rows = engine.read_rows(out)
        batch = engine.batch_size(c, len(blocks[0]), workers)
    srows = sorted(serial.rows, key=lambda r: r["run_id"])
    prows = sorted(pair.rows, key=lambda r: r["run_id"])
    same = all(all(a[k] == b[k] == d[k] for k in engine.OUTCOME if k != "wall_s")
               for a, b, d in zip(srows, rows, prows)) and len(srows) == len(rows) == len(prows) == RUNS
    return {"runs": RUNS, "rounds": ROUNDS, "workers": workers, "batch": batch, "serial_s": serial.s,
            "pair_s": pair.s, "cluster_s": cluster_s, "cluster_start_s": start_s, "serial_start_s": serial.start_s,
            "pair_start_s": pair.start_s,
            "speedup": serial.s / cluster_s, "pair_speedup": serial.s / pair.s, "dask_share": pair.s / cluster_s,
            "round_speedups": rounds, "round_pair_speedups": round_pairs,
            "overhead_per_run_s": max(0.0, cluster_s * workers - work_s) / RUNS,
            "block_overheads_per_run_s": block_overheads,
            "run_s_median": float(np.median([r["wall_s"] for r in srows])),
            "pair_run_s_median": float(np.median([r["wall_s"] for r in prows])),
            "cluster_run_s_median": float(np.median([r["wall_s"] for r in rows])),
            "idle_cluster_cpu": idle_cpu / idle_s if idle_s else 0.0,
            "goal_reached": sum(1 for r in rows if r["goal_reached"]), "same_outcomes": bool(same),
            "step": serial.step, "serial_builds": serial.builds,
            "cluster_builds": sum(1 for r in rows if (r["wall_s"] or 0.0) > BUILD_S)}


def history_entry(r: dict, measured: dict) -> dict:
    """One interleaved measurement as the history keeps it.

    Parameters
    ----------
    r : dict
        ``campaign_bench``'s result.
    measured : dict
        The machine and date (``run.machine``).

    Returns
    -------
    dict
        ``date``, ``cpu``, ``runs``, ``speedup``, ``pair_speedup``, ``dask_share``, ``serial_s``, ``pair_s``,
        ``cluster_s``, ``overhead_per_run_s``, ``loops_imports`` (whether the loops' imports were timed).
    """
    return {"date": measured.get("date"), "cpu": measured.get("cpu"), "runs": r["runs"], "speedup": r["speedup"],
            "pair_speedup": r["pair_speedup"], "dask_share": r["dask_share"], "serial_s": r["serial_s"],
            "pair_s": r["pair_s"], "cluster_s": r["cluster_s"], "overhead_per_run_s": r["overhead_per_run_s"],
            "loops_imports": "serial_start_s" in r}


def keep_history(before: dict, new: dict, measured: dict) -> list:
    """Every interleaved measurement so far, the new one last: a single run on this shared machine is not the
    whole story, so none is dropped for a better one.

    Parameters
    ----------
    before : dict
        The results file before this measurement (its ``campaign_history`` and ``campaign``).
    new : dict
        This measurement (``campaign_bench``).
    measured : dict
        Its machine and date.

    Returns
    -------
    list of dict
        ``history_entry`` per measurement.
    """
    hist = list(before.get("campaign_history", []))
    old = before.get("campaign")
    if old and "pair_s" in old and not any(h["serial_s"] == old["serial_s"] for h in hist):
        hist.append(history_entry(old, before.get("campaign_measured", {})))
    return hist + [history_entry(new, measured)]


def campaign_section(r: dict, history: list = ()) -> str:
    """BENCHMARKS.md's campaign section.

    Parameters
    ----------
    r : dict
        ``campaign_bench``'s result.
    history : list of dict, optional
        Every interleaved measurement (``keep_history``), this one last.

    Returns
    -------
    str
        Markdown.
    """
    met = "met in this run" if r["speedup"] >= 1.8 else "**not met** in this run"
    above = (" (above 100 %: the pair splits each block in halves beforehand, so when the host slows one core "
             "the other waits at the block's end; Dask hands out batches as its workers free up)"
             if r["dask_share"] > 1 else "")
    if "pair_s" not in r:       # measured before the interleaving: no pair, no blocks
        return ""
    lo, med, hi = np.percentile(r["round_pair_speedups"], [0, 50, 100])
    clo, cmed, chi = np.percentile(r["round_speedups"], [0, 50, 100])
    return f"""
## Campaigns (`flyinghand campaign`, Dask distributed)

{r['runs']} short missions (9 s each: dock, grasp, pull-off) with the manipulator's and the gripper's gains,
the gripper's closing delay, the object's mass and the contact law's stiffness and friction drawn per run
(`benchmarks/campaign.py`), run three ways in the same run: a serial loop in one process; two plain processes
each taking half of every block's runs, split beforehand (no Dask: what this machine gives two processes);
and `run_campaign` on a local Dask cluster of {r['workers']} workers (one per core, batches of at most
{r['batch']} runs shrinking to single runs at each block's end). All three use the one BLAS / OpenMP thread
Dask gives its workers. This machine's second core is shared with its host's other guests, so the three
are interleaved: the runs go in
{r['rounds']} blocks of {r['runs'] // r['rounds']}, each block run by the three in turn (the order rotating),
and each keeps its processes from block to block. Each is timed from its processes' start: the loops' with
their imports ({r['serial_start_s']:.1f} s and {r['pair_start_s']:.1f} s), the cluster's with its start
({r['cluster_start_s']:.1f} s), the workers' imports and builds, each block's step choice, Parquet writes and
tail. All the varied keys are run-time inputs of the compiled mission and every run takes the campaign's
integration step ({r['step'][0] if r['step'] else 'each its own'}, {r['step'][1] if r['step'] else ''} steps
a tick, the finest the ranges' corners need): the serial loop's process built the mission
{r['serial_builds']} time(s), and {r['cluster_builds']} of the cluster's runs took over {BUILD_S:g} s (a build)
for its {r['workers']} workers.

| | wall time (s) | runs per s | a run's median wall time (s) |
|---|---|---|---|
| serial loop | {r['serial_s']:.1f} | {r['runs'] / r['serial_s']:.2f} | {r['run_s_median']:.3f} |
| two plain processes | {r['pair_s']:.1f} | {r['runs'] / r['pair_s']:.2f} | {r['pair_run_s_median']:.3f} |
| Dask, {r['workers']} workers | {r['cluster_s']:.1f} | {r['runs'] / r['cluster_s']:.2f} | \
{r['cluster_run_s_median']:.3f} |

**Throughput {r['speedup']:.2f}x the serial loop** (goal 1.8x on this machine's 2 cores: {met}). The two plain
processes reached {r['pair_speedup']:.2f}x, so Dask delivered {100 * r['dask_share']:.0f} % of what the machine
gave two processes{above}. Block by block the plain pair ranged from {lo:.2f}x to {hi:.2f}x (median {med:.2f}x) and the
cluster from {clo:.2f}x to {chi:.2f}x (median {cmed:.2f}x): the host's share of the second core, not the
engine, sets the spread.

The scheduling overhead (the cluster's worker-seconds beyond the runs' own wall time, a run's share):
{_overheads(r)}; the idle cluster used {100 * r['idle_cluster_cpu']:.1f} % of a core
while the loops ran. {r['goal_reached']} of {r['runs']} runs reached the goal; the three agree run for run on
every outcome:
{r['same_outcomes']}.
{_history_table(history)}"""


def _overheads(r: dict) -> str:
    run = r["cluster_run_s_median"]
    whole = f"over the whole campaign, the cluster's start included, {r['overhead_per_run_s']:.3f} s a run " \
            f"({100 * r['overhead_per_run_s'] / run:.1f} % of a run's median wall time)"
    b = r.get("block_overheads_per_run_s")
    if not b or len(b) < 2:
        return whole
    steady = float(np.median(b[1:]))
    return (f"{whole}; in the first block, with the workers' imports, {b[0]:.3f} s a run; in the blocks after it, "
            f"each with its own tail (one worker waiting for the other's last run) and its own step choice and "
            f"resume check, a median {steady:.3f} s a run ({100 * steady / run:.1f} %; from {min(b[1:]):.3f} to "
            f"{max(b[1:]):.3f} s)")


UNTIMED = "the loops' imports (1.7 s) not timed"


def _history_table(history: list) -> str:
    if len(history) < 2:
        return ""
    rows = "\n".join(f"| {h['date']} | {h['runs']} | {h['speedup']:.2f}x | {h['pair_speedup']:.2f}x | "
                     f"{100 * h['dask_share']:.0f} % | {h['overhead_per_run_s']:.3f} | "
                     f"{'' if h['loops_imports'] else UNTIMED} |" for h in history)
    ds = [h["speedup"] for h in history]
    return f"""
Every interleaved measurement of this benchmark, the one above last (none left out: on this shared machine
the throughput of a whole run moves by more than the goal's margin, from {min(ds):.2f}x to {max(ds):.2f}x so
far):

| date | runs | Dask / serial | two plain processes / serial | Dask / plain processes | overhead (s a run) | note |
|---|---|---|---|---|---|---|
{rows}
"""
