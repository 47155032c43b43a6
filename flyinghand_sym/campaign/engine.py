"""Running a campaign on Dask distributed: a local cluster on this machine's cores, or an existing one.

Runs go to the workers in batches (``Campaign.batch`` runs a task, by default enough for four tasks per
worker, at least 1 and at most 8 runs). A worker keeps the plant and frame it built (``sim.frame``'s cache
in its process, keyed by ``frame_params``) and the compiled library in the shared cache folder. The gains,
the readings' noise and the plant's run-time physical parameters (``sim.plant.RUNTIME_PARAMETERS``: the
object's mass, the contact law's stiffness, damping and friction, the object's mount) are inputs of the
compiled mission, and every run takes the campaign's integration step (``common_step``: the finest the
varied ranges' corners need) unless it needs a finer one, so such a campaign builds its mission once per
worker (or loads it from the cache), once more when its link delays include 0 (the frame without the delay
line). Any other varied physical parameter (the UAV's mass, the geometry) is compiled into the plant: each
distinct value costs a build (about 10 s here).

The local cluster (``connect``) has one single-threaded worker process per core, its statistical profiler
off and its housekeeping made rarer (``QUIET_CLUSTER``). From Python, ``run_campaign(..., client=client,
run_ids=...)`` runs chosen runs on a client the caller keeps open over several calls, its workers keeping
their builds.

Results: ``DIR/runs/batch-<first>-<last>.parquet`` (pyarrow), one file per finished task, written
atomically as it arrives; ``DIR/campaign.json`` records the campaign's file as run, the mission's text
that every run flies (read once, so that an edit of the file cannot reach a run) and the digests of
everything the runs depend on: the campaign file, the mission, the parameter files and the code
(``campaign_inputs``). A rerun of the same campaign into DIR skips the runs its files hold; a different
campaign there, or the same one whose inputs changed, is refused naming what changed (``--restart``
discards the runs and starts over), and a replay checks the same. Every check is made before DIR is
created or the cluster started. Ctrl-C or a killed worker loses no finished run. A task that fails (a
worker that died) is retried once by Dask; failing again, its runs go one by one, and a run that still
fails is recorded as failed with the reason.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
import sys
import time
import traceback
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..extras import require
from ..fileio import record_tree, write_atomic
from ..params import FlyingHandError, Params, load_params, params_from_dict, read_input_text
from .spec import Campaign, CampaignError, parse_campaign, run_seed, run_values

CAMPAIGN_FILE = "campaign.json"   # the campaign as run: its file's text and path, the parameters it varies
RUNS_DIR = "runs"
# the outcome's columns besides the varied values (v:<key>); times in s, lengths in mm or m, forces in N
COLUMNS = ("run_id", "seed_entropy", "spawn_key", "status", "failure", "goal_reached", "docked_s", "grasped_s",
           "detached_s", "held_to_end", "dropped_s", "slip_max_mm", "peak_contact_N", "uav_tracking_rms_m",
           "effector_tracking_rms_m", "diverged", "divergence_cause", "simulated_s", "wall_s", "attempts")
# the divergence message's cause, as a short kind for the report
CAUSES = (("non-finite state", "non-finite state"), ("contact penetration", "contact penetration"),
          ("penetration into the floor", "floor penetration"), ("joint angle", "joint beyond its stop"),
          ("rotor pinned", "rotor pinned"))


# the local cluster's housekeeping, made rarer: Dask's defaults (each server's event-loop health check every
# 20 ms, the nannies' and workers' memory check every 100 ms, the system monitor every 500 ms with the
# disk's and the GIL's statistics) kept an idle cluster of two workers at 10.8 % of a core here (5.8 % in
# the client's process, which holds the scheduler and the nannies), these settings at 1.7 %; on 2 cores
# that is some 4 % of a campaign's throughput. Memory is still checked every second, far within the time a
# run takes to grow.
QUIET_CLUSTER = {"distributed.admin.tick.interval": "500ms", "distributed.admin.tick.cycle": "5s",
                 "distributed.worker.memory.monitor-interval": "1s",
                 "distributed.admin.system-monitor.interval": "5s",
                 "distributed.admin.system-monitor.gil.enabled": False,
                 "distributed.admin.system-monitor.disk": False}


class SchedulerError(FlyingHandError):
    """The Dask scheduler named by --scheduler cannot be reached: exit 3, one line."""
    exit_code = 3


def _cause(msg: str) -> str:
    return next((kind for text, kind in CAUSES if text in msg), "other") if msg else ""


def _mission_file(c: Campaign) -> Path | None:
    """The campaign's mission file: the package's ``mission_short.toml`` for "short", None for the default
    mission (the package's ``mission.toml``, which no file overrides)."""
    from importlib import resources

    if c.mission == "default":
        return None
    if c.mission == "short":
        return Path(str(resources.files("flyinghand_sym.data") / "mission_short.toml"))
    return Path(c.mission)


def mission_text(c: Campaign) -> str:
    """The text of the campaign's mission (its file's, or the package's default mission), read once: the
    record keeps it and every run flies it, so an edit of the file during a campaign cannot reach a run.

    Parameters
    ----------
    c : Campaign
        The campaign.

    Returns
    -------
    str
        TOML (MissionError when the file cannot be read).
    """
    from ..sim.mission import MissionError, default_mission_text

    f = _mission_file(c)
    return default_mission_text() if f is None else read_input_text(f, "mission file", MissionError)


def _mission(c: Campaign, values: dict, text: str | None = None):
    from ..sim.mission import load_mission
    over: dict = {}
    for key, v in values.items():
        if key.startswith("mission."):
            *tables, name = key.split(".")[1:]
            t = over
            for tb in tables:
                t = t.setdefault(tb, {})
            t[name] = v
    f = _mission_file(c)
    return load_mission(None, over) if f is None else load_mission(f, over, text=text)


def _params(base: Params, values: dict) -> Params:
    d = base.to_dict()
    for key, v in values.items():
        if not key.startswith("mission."):
            *tables, name = key.split(".")
            t = d
            for tb in tables:
                t = t[tb]
            t[name] = int(v) if isinstance(t[name], int) and not isinstance(t[name], bool) and v == int(v) else v
    return params_from_dict(d, source=f"{base.source} + campaign")


def run_params(c: Campaign, run_id: int, values: dict, base: Params | None = None) -> Params:
    """The parameters of run ``run_id``: ``base`` with the run's values, and (unless the campaign varies
    ``firmware.noise_seed``) the readings' noise seeded from the run's own seed, so that every run draws its
    own noise and a replay the same.

    Parameters
    ----------
    c : Campaign
        The campaign.
    run_id : int
        The run.
    values : dict
        Its values (``run_values``).
    base : Params, optional
        The parameters the campaign varies (``data/default.toml`` by default).

    Returns
    -------
    Params
        The run's parameters (ParameterError for a value outside a parameter's range).
    """
    params = _params(base or load_params(), values)
    if "firmware.noise_seed" not in values:
        params = dataclasses.replace(params, firmware=dataclasses.replace(
            params.firmware, noise_seed=int(run_seed(c, run_id).generate_state(1)[0])))
    return params


def _span(v) -> tuple:
    """The ends of a varied key's values: its bounds, its choices' extremes, or (normal) mean -/+ 3 std."""
    if v.dist in ("uniform", "log-uniform"):
        return v.args
    if v.dist == "normal":
        return v.args[0] - 3 * v.args[1], v.args[0] + 3 * v.args[1]
    return min(v.args[0]), max(v.args[0])


def common_step(c: Campaign, base: Params | None = None) -> tuple | None:
    """The integration step a campaign's runs share (``sim.run.simulate``'s ``step_floor``): ``choose_step``
    at every corner of the ranges of the varied ``RUNTIME_PARAMETERS`` (the other keys at ``base``), the
    method most corners take with the most steps any of them needs. A run whose own need is finer keeps
    its own (a second build), so the corners only decide how often the mission is built, never how
    finely a run is integrated.

    Parameters
    ----------
    c : Campaign
        The campaign.
    base : Params, optional
        The parameters it varies (``data/default.toml`` by default).

    Returns
    -------
    (str, int) or None
        (method, steps per tick); None when no run-time physical parameter varies (every run's own step
        is then the same) or no corner can be flown.
    """
    return _common_step(c, base or load_params())


@lru_cache(maxsize=8)
def _common_step(c: Campaign, base: Params) -> tuple | None:
    """``common_step`` for a campaign and its parameters (both frozen: a rerun into the same folder, a round of
    a benchmark, a replay ask it again)."""
    import itertools

    from ..sim.integrators import choose_step
    from ..sim.plant import RUNTIME_PARAMETERS
    from ..sim.timing import controller_timing

    keys = [v for v in c.vary if v.key in RUNTIME_PARAMETERS]
    if not keys:
        return None
    mission = _mission(c, {})
    found = []
    for corner in itertools.product(*(_span(v) for v in keys)):
        try:
            params = _params(base, {v.key: x for v, x in zip(keys, corner)})
            found.append(choose_step(params, mission, controller_timing(params)[0])[:2])
        except FlyingHandError:      # a corner outside a parameter's range or beyond the models: the runs decide
            continue
    if not found:
        return None
    methods = [m for m, _ in found]
    method = max(sorted(set(methods)), key=methods.count)
    return method, max(n for m, n in found if m == method)


def run_one(c: Campaign, run_id: int, base: Params | None = None, keep: bool = False,
            step: tuple | None = None, mission: str | None = None):
    """One run of the campaign: its values, the compiled mission, its outcome (the columns of ``COLUMNS``
    and ``v:<key>`` for each varied key). An invalid value or a failing run is recorded, not raised.

    Parameters
    ----------
    c : Campaign
        The campaign.
    run_id : int
        The run.
    base : Params, optional
        The parameters the campaign varies (``data/default.toml`` by default).
    keep : bool, default False
        Return the run's ``sim.run.Result`` too (None when it did not run).
    step : (str, int), optional
        The campaign's integration step (``common_step``).
    mission : str, optional
        The mission's text as recorded (``mission_text``); its file is read when omitted.

    Returns
    -------
    dict or (dict, Result)
        The run's row (and its result with ``keep``).
    """
    from ..sim.output import outcome
    from ..sim.run import simulate

    row = _row_head(c, run_id)
    values = {k[2:]: v for k, v in row.items() if k.startswith("v:")}
    t0 = time.perf_counter()
    try:
        params = run_params(c, run_id, values, base)
        res = simulate(params, _mission(c, values, mission), step_floor=step)
    except FlyingHandError as e:        # a value outside a parameter's range, a mission it cannot fly
        row.update(status="failed", failure=f"{type(e).__name__}: {e}", wall_s=time.perf_counter() - t0)
        return (row, None) if keep else row
    o = outcome(res)
    g = o["goal"]
    f_n = res.out("f_n")
    err_uav = np.linalg.norm(res.x("p_b_i") - res.hold("p_ref_i"), axis=0)
    err_e = np.linalg.norm(res.out("p_e_m") - res.hold("p_ref_m"), axis=0)
    row.update(goal_reached=bool(g["reached"]), docked_s=g["docked"]["time_s"], grasped_s=g["grasped"]["time_s"],
               detached_s=g["detached"]["time_s"], held_to_end=bool(g["held_to_end"]["reached"]),
               dropped_s=o["object_dropped"]["time_s"],
               slip_max_mm=o["slip_in_hand"]["max_mm"] if o["slip_in_hand"] else None,
               peak_contact_N=float(f_n.sum(axis=0).max()) if f_n.size else 0.0,
               uav_tracking_rms_m=float(np.sqrt(np.nanmean(err_uav ** 2))) if err_uav.size else None,
               effector_tracking_rms_m=float(np.sqrt(np.nanmean(err_e ** 2))) if err_e.size else None,
               diverged=res.diverged, divergence_cause=_cause(res.diverged),
               simulated_s=float(res.t[-1]) if res.t.size else 0.0, wall_s=time.perf_counter() - t0)
    return (row, res) if keep else row


# the columns a replay must reproduce (everything but the wall time and the attempts)
OUTCOME = tuple(k for k in COLUMNS if k not in ("wall_s", "attempts"))


def replay(out: Path, run_id: int) -> tuple:
    """Run ``run_id`` of the campaign recorded in ``out`` again, alone, from its recorded seed, its recorded
    mission and parameters; refused (CampaignError, exit 2) when a recorded input that is still there (the
    campaign file, the mission file, a parameter file) or the code has changed since (``changed_input``).

    Parameters
    ----------
    out : Path
        The campaign's folder.
    run_id : int
        The run.

    Returns
    -------
    (dict, dict or None, Result or None, list of str)
        The new row, the recorded one (None if not recorded yet), the run's result and the outcome columns
        that differ from the recorded ones (floats to 1e-9 relative).
    """
    c, base = load_record(out)
    rec = json.loads((out / CAMPAIGN_FILE).read_text())
    changed = changed_input(rec, campaign_inputs(c, [p["path"] for p in rec["inputs"]["params"]], rec["mission_text"],
                                                 present_only=True))
    if changed:
        raise CampaignError(f"--replay {out}: {changed}: a replay would not fly what was recorded; replay it with "
                            "the inputs it was recorded with")
    row, res = run_one(c, run_id, base, keep=True, step=common_step(c, base), mission=rec["mission_text"])
    old = next((r for r in read_rows(out) if r["run_id"] == run_id), None)
    diff = []
    if old is not None:
        for k in OUTCOME + tuple(f"v:{v.key}" for v in c.vary):
            a, b = row.get(k), old.get(k)
            same = (a == b or (isinstance(a, float) and isinstance(b, float)
                               and math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)))
            if not same:
                diff.append(k)
    return row, old, res, diff


def run_batch(campaign_text: str, source: str, base: dict, run_ids: list, step: tuple | None = None,
              mission: str | None = None) -> list:
    """The rows of ``run_ids`` (a worker's task: the campaign travels as its text, the parameters as a dict).

    Parameters
    ----------
    campaign_text : str
        The campaign file's text.
    source : str
        Its path (for relative mission files).
    base : dict
        The parameters it varies (``Params.to_dict``).
    run_ids : list of int
        The runs.
    step : (str, int), optional
        The campaign's integration step (``common_step``).
    mission : str, optional
        The mission's text as recorded (``mission_text``).

    Returns
    -------
    list of dict
        Their rows.
    """
    c = _from_text(campaign_text, source)
    p = params_from_dict(base, source="campaign base")
    return [run_one(c, i, p, step=step, mission=mission) for i in run_ids]


def _from_text(text: str, source: str) -> Campaign:
    return parse_campaign(text, source, Path(source).parent)


def _table(rows: list, c: Campaign):
    pa = require("pyarrow", "campaigns")
    cols = list(COLUMNS) + [f"v:{v.key}" for v in c.vary]
    types = {"run_id": pa.int64(), "attempts": pa.int64(), "goal_reached": pa.bool_(), "held_to_end": pa.bool_()}
    str_cols = {"seed_entropy", "spawn_key", "status", "failure", "diverged", "divergence_cause"}
    arrays = []
    for k in cols:
        t = types.get(k, pa.string() if k in str_cols else pa.float64())
        arrays.append(pa.array([r.get(k) for r in rows], type=t))
    return pa.table(arrays, names=cols)


def write_rows(out: Path, rows: list, c: Campaign) -> Path:
    """One finished task's rows as ``runs/batch-<first>-<last>.parquet``, written atomically.

    Parameters
    ----------
    out : Path
        The campaign's folder.
    rows : list of dict
        The rows.
    c : Campaign
        The campaign.

    Returns
    -------
    Path
        The file.
    """
    import io

    pq = require("pyarrow.parquet", "campaigns")
    ids = sorted(r["run_id"] for r in rows)
    f = out / RUNS_DIR / f"batch-{ids[0]:07d}-{ids[-1]:07d}.parquet"
    buf = io.BytesIO()
    pq.write_table(_table(rows, c), buf)
    record_tree(out, [f], "campaign")        # owned before it exists: an interrupted write leaves no foreign file
    write_atomic(f, buf.getvalue())
    return f


def read_rows(out: Path) -> list:
    """Every recorded row of the campaign in ``out`` (sorted by run id).

    Parameters
    ----------
    out : Path
        The campaign's folder.

    Returns
    -------
    list of dict
        The rows.
    """
    pq = require("pyarrow.parquet", "campaigns")
    rows = []
    for f in sorted((out / RUNS_DIR).glob("batch-*.parquet")):
        try:
            rows += pq.read_table(f).to_pylist()
        except Exception as e:  # noqa: BLE001 - a damaged file is named, never half-read
            raise CampaignError(f"{f}: not a readable Parquet file ({e}); remove it to run its runs again") from None
    return sorted(rows, key=lambda r: r["run_id"])


def _sha256(data: str | bytes) -> str:
    return hashlib.sha256(data.encode() if isinstance(data, str) else data).hexdigest()


def campaign_inputs(c: Campaign, params_files=(), mission: str | None = None, present_only: bool = False) -> dict:
    """Everything a campaign's runs depend on, by digest: the campaign file, the mission (its file's path,
    absolute, or ``default``), the parameter files in the order given and the code (the package's version and
    the SHA-256 of the sources the runs execute, ``cache.sources_of("campaign")``).

    Parameters
    ----------
    c : Campaign
        The campaign.
    params_files : sequence of str, optional
        The ``--params`` files, merged in this order.
    mission : str, optional
        The mission's text (``mission_text(c)`` when omitted).
    present_only : bool, default False
        Digest each file as it is now on disk, None for one that is not there (a replay's check), instead of
        the campaign's and the mission's texts as read.

    Returns
    -------
    dict
        ``campaign``, ``mission``, ``params`` (each ``path`` and ``sha256``) and ``code``.
    """
    from importlib import metadata

    from ..cache import source_digest, sources_of

    def now(path) -> str | None:
        try:
            return _sha256(Path(path).read_bytes())
        except OSError:
            return None

    mf = _mission_file(c)
    text = mission_text(c) if mission is None else mission
    return {"campaign": {"path": c.source, "sha256": now(c.source) if present_only else c.digest},
            "mission": {"path": "default" if mf is None else str(mf.resolve()),
                        "sha256": now(mf) if present_only and mf is not None else _sha256(text)},
            "params": [{"path": str(Path(f).resolve()), "sha256": now(f)} for f in params_files],
            "code": {"flyinghand_sym": metadata.version("flyinghand_sym"),
                     "sha256": source_digest(sources_of("campaign"))}}


def changed_input(record: dict, inputs: dict) -> str:
    """The first of a recorded campaign's inputs that differs from ``inputs`` (``campaign_inputs``), in words
    naming it ("" when none does; a file that is not there, None, is not a change).

    Parameters
    ----------
    record : dict
        ``CAMPAIGN_FILE``'s content.
    inputs : dict
        The inputs now.

    Returns
    -------
    str
        E.g. "the mission file /abs/m.toml changed since (sha256 3f2a9c1b0d4e to 77b0e5d1c2aa)".
    """
    old = record.get("inputs")
    if not isinstance(old, dict):
        return "the record predates the inputs' digests (an earlier version's)"

    def differs(what, a, b):
        if b.get("sha256") is None or a.get("sha256") == b["sha256"]:
            return ""
        return (f"{what} {b['path']} changed since (sha256 {str(a.get('sha256'))[:12]} to {b['sha256'][:12]})"
                if a.get("path") == b["path"] else f"{what} is {b['path']}, not {a.get('path')}")

    for what in ("campaign", "mission"):
        d = differs(f"the {what} file" if inputs[what]["path"] != "default" else "the default mission",
                    old.get(what, {}), inputs[what])
        if d:
            return d
    was, now = old.get("params", []), inputs["params"]
    if [p.get("path") for p in was] != [p["path"] for p in now]:
        return (f"the parameter files are {', '.join(p['path'] for p in now) or 'none'}, not "
                f"{', '.join(p.get('path', '?') for p in was) or 'none'}")
    for a, b in zip(was, now):
        d = differs("the parameter file", a, b)
        if d:
            return d
    a, b = old.get("code", {}), inputs["code"]
    if a != b:
        return (f"the code changed since (flyinghand_sym {a.get('flyinghand_sym')}, sources sha256 "
                f"{str(a.get('sha256'))[:12]}; now {b['flyinghand_sym']}, {b['sha256'][:12]})")
    return ""


def campaign_record(c: Campaign, base: Params, inputs: dict, mission: str) -> dict:
    """What ``CAMPAIGN_FILE`` holds: the campaign file's text and path, the parameters it varies, the
    mission's text every run flies and the digests of every input (``campaign_inputs``).

    Parameters
    ----------
    c : Campaign
        The campaign.
    base : Params
        Its parameters.
    inputs : dict
        ``campaign_inputs``.
    mission : str
        The mission's text.

    Returns
    -------
    dict
        ``text``, ``source``, ``sha256``, ``params``, ``mission_text``, ``inputs``.
    """
    return {"text": c.text, "source": c.source, "sha256": c.digest, "mission_text": mission, "inputs": inputs,
            "params": json.loads(json.dumps(base.to_dict()))}      # as JSON holds it (tuples as lists)


def load_record(out: Path) -> tuple:
    """The campaign recorded in ``out`` and its parameters (for ``--replay`` and the report).

    Parameters
    ----------
    out : Path
        The campaign's folder.

    Returns
    -------
    (Campaign, Params)
        Raises CampaignError when ``out`` holds no campaign.
    """
    f = out / CAMPAIGN_FILE
    if not f.is_file():
        raise CampaignError(f"{out}: holds no campaign ({CAMPAIGN_FILE} missing)")
    try:
        d = json.loads(f.read_text())
        for k in ("mission_text", "inputs"):
            if k not in d:
                raise KeyError(f"{k!r}: an earlier version's record")
        return _from_text(d["text"], d["source"]), params_from_dict(d["params"], source=f"{f}")
    except (ValueError, KeyError, TypeError) as e:
        raise CampaignError(f"{f}: not a campaign record ({e})") from None


def check_out(c: Campaign, base: Params, out: Path, inputs: dict, restart: bool = False) -> set:
    """The run ids already recorded in ``out`` for this campaign, nothing written: a folder holding another
    campaign's results (another file, other parameters), or this one's made from other inputs
    (``changed_input``), is refused unless ``restart`` (its runs are then discarded by ``claim_out``).

    Parameters
    ----------
    c : Campaign
        The campaign.
    base : Params
        Its parameters.
    out : Path
        The folder.
    inputs : dict
        ``campaign_inputs``.
    restart : bool, default False
        Start over: no run recorded there counts.

    Returns
    -------
    set of int
        The runs recorded there.
    """
    f = out / CAMPAIGN_FILE
    if not f.exists() or restart:
        return set()
    try:
        old = json.loads(f.read_text())
    except ValueError:
        old = None
    if not isinstance(old, dict) or old.get("text") != c.text or old.get("params") != json.loads(
            json.dumps(base.to_dict())):
        raise CampaignError(f"--out {out}: holds the results of another campaign (its file or parameters "
                            f"differ from {c.source}'s); give another folder, or --restart to discard them")
    changed = changed_input(old, inputs)
    if changed:
        n = len(read_rows(out))
        raise CampaignError(f"--out {out}: {changed}: its {n} recorded runs flew other inputs; give another "
                            "folder, or --restart to discard them and run every run again")
    done = {r["run_id"] for r in read_rows(out)}
    bad = sorted(i for i in done if i >= c.runs)
    if bad:
        raise CampaignError(f"--out {out}: holds run {bad[0]}, beyond this campaign's {c.runs} runs")
    return done


def _discard(out: Path) -> None:
    """Remove every file a campaign wrote in ``out`` (its ownership list's), and the folders they leave empty;
    anything else there is kept."""
    from ..fileio import OWNED, owned_files

    mine = owned_files(out) or set()
    for rel in sorted(mine):
        p = out / rel
        if p.is_file() or p.is_symlink():
            p.unlink()
    for d in sorted({(out / rel).parent for rel in mine}, key=lambda x: len(x.parts), reverse=True):
        while d != out and d.is_dir() and not any(d.iterdir()):
            d.rmdir()
            d = d.parent
    if (out / OWNED).exists():
        (out / OWNED).unlink()


def claim_out(c: Campaign, base: Params, out: Path, inputs: dict, mission: str, restart: bool = False) -> None:
    """Claim ``out`` for the campaign (``check_out`` passed): with ``restart`` the files an earlier campaign
    wrote there are removed first, then its record is written (once).

    Parameters
    ----------
    c : Campaign
        The campaign.
    base : Params
        Its parameters.
    out : Path
        The folder.
    inputs : dict
        ``campaign_inputs``.
    mission : str
        The mission's text.
    restart : bool, default False
        Discard what is recorded there.
    """
    f = out / CAMPAIGN_FILE
    if restart and out.is_dir():
        _discard(out)
    if not f.exists():
        record_tree(out, [f], "campaign")
        write_atomic(f, json.dumps(campaign_record(c, base, inputs, mission), indent=1, sort_keys=True) + "\n")
    (out / RUNS_DIR).mkdir(parents=True, exist_ok=True)


def batches(todo: list, size: int, workers: int = 1) -> list:
    """``todo`` cut into consecutive batches of at most ``size`` runs, shrinking towards the end (each at most
    a (2 workers)-th of the runs left) so that the workers finish together: the last batches are single runs.

    Parameters
    ----------
    todo : list of int
        The runs.
    size : int
        Runs per batch at most.
    workers : int, default 1
        The workers they go to.

    Returns
    -------
    list of list of int
        The batches, in order.
    """
    out, i = [], 0
    while i < len(todo):
        s = max(1, min(size, math.ceil((len(todo) - i) / (2 * max(1, workers)))))
        out.append(todo[i:i + s])
        i += s
    return out


def batch_size(c: Campaign, n_todo: int, workers: int) -> int:
    """The campaign's batch, or four tasks per worker (at least 1, at most 8 runs a task).

    Parameters
    ----------
    c : Campaign
        The campaign.
    n_todo : int
        Runs to do.
    workers : int
        Workers.

    Returns
    -------
    int
        Runs per task.
    """
    return c.batch or max(1, min(8, math.ceil(n_todo / (4 * max(1, workers)))))


class Progress:
    """Runs done, failures and the time left: one line redrawn on a terminal, a line every 10 s otherwise."""

    def __init__(self, total: int, done: int, stream=None, quiet: bool = False):
        self.total, self.done, self.failed, self.new = total, done, 0, 0
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.quiet = quiet
        self.t0 = self.last = time.monotonic()

    def line(self) -> str:
        el = time.monotonic() - self.t0
        left = self.total - self.done
        eta = f", about {el / self.new * left:.0f} s left" if self.new and left else ""
        return (f"[flyinghand] campaign: {self.done}/{self.total} runs, {self.failed} not reaching the goal or "
                f"failed{eta}")

    def update(self, rows: list) -> None:
        self.done += len(rows)
        self.new += len(rows)
        self.failed += sum(1 for r in rows if r["status"] != "ok" or not r["goal_reached"])
        if self.quiet:
            return
        now = time.monotonic()
        if self.tty:
            self.stream.write("\r" + self.line() + "\033[K")
            self.stream.flush()
        elif now - self.last >= 10.0 or self.done == self.total:
            self.stream.write(self.line() + "\n")
            self.stream.flush()
            self.last = now

    def close(self) -> None:
        if self.tty and not self.quiet:
            self.stream.write("\n")


def connect(scheduler: str | None = None, workers: int | None = None) -> tuple:
    """A Dask client for campaigns: on the scheduler at ``scheduler``, or on a new local cluster of ``workers``
    single-threaded worker processes (this machine's cores by default) with the workers' profiler off and a
    task whose worker dies tried once more.

    Parameters
    ----------
    scheduler : str, optional
        An existing Dask scheduler's address (SchedulerError, exit 3, when it cannot be reached).
    workers : int, optional
        The local cluster's workers.

    Returns
    -------
    (distributed.Client, distributed.LocalCluster or None)
        The client and the cluster it started (None on an existing scheduler); the caller closes both.
    """
    dask = require("dask", "campaigns")
    distributed = require("distributed", "campaigns")
    Client, LocalCluster = distributed.Client, distributed.LocalCluster
    if scheduler:
        try:
            return Client(scheduler, timeout="20s"), None
        except (OSError, ValueError, TypeError) as e:     # refused, timed out, not an address
            raise SchedulerError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there "
                                 f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else e!r})") from None
    n = workers or os.cpu_count() or 1
    # the local workers' statistical profiler samples the task's stack every 10 ms under the GIL: the
    # runs are Python loops over frames, which it slowed by about a third (campaign.engine's note)
    # and a task whose worker dies is run once more (Dask's default is three times): a run that kills its
    # worker again comes back as KilledWorker, its batch then goes run by run and that run is recorded failed
    dask.config.set({"distributed.worker.profile.enabled": False, "distributed.scheduler.allowed-failures": 1})
    dask.config.set(QUIET_CLUSTER)
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=40)
    return Client(cluster), cluster


def run_campaign(c: Campaign, base: Params, out: Path, scheduler: str | None = None, workers: int | None = None,
                 quiet: bool = False, client=None, run_ids=None, params_files=(), restart: bool = False) -> dict:
    """Run every run of ``c`` not yet recorded in ``out`` on Dask (see the module's text).

    Parameters
    ----------
    c : Campaign
        The campaign.
    base : Params
        The parameters it varies.
    out : Path
        Its folder.
    scheduler : str, optional
        An existing Dask scheduler's address (a local cluster of ``workers`` processes by default).
    workers : int, optional
        The local cluster's workers (this machine's cores by default).
    quiet : bool, default False
        No progress line.
    client : distributed.Client, optional
        Run on this client (``connect``'s, say, kept open over several calls) and leave it open; ``scheduler``
        and ``workers`` are then not used.
    run_ids : iterable of int, optional
        Only these runs (each below ``c.runs``; those already recorded are skipped); all by default.
    params_files : sequence of str, optional
        The parameter files ``base`` was merged from, in order: their digests are recorded.
    restart : bool, default False
        Discard the runs recorded in ``out`` (the files the campaign wrote there) and run every run again.

    Returns
    -------
    dict
        ``runs``, ``done_before``, ``done_now``, ``failed_tasks``, ``workers``, ``batch``, ``step`` (the
        runs' shared integration step, ``common_step``), ``wall_s``, ``work_s`` (the runs' own wall time) and
        ``overhead_per_run_s``.
    """
    as_completed = require("distributed", "campaigns").as_completed
    # every check before anything is created: the mission parses, the folder takes this campaign, the runs
    # exist, the scheduler answers (``connect``); only then is ``out`` claimed
    mission = mission_text(c)
    _mission(c, {}, mission)
    inputs = campaign_inputs(c, params_files, mission)
    done = check_out(c, base, out, inputs, restart)
    bd = base.to_dict()
    wanted = range(c.runs) if run_ids is None else sorted({int(i) for i in run_ids})
    beyond = [i for i in wanted if not 0 <= i < c.runs]
    if beyond:
        raise CampaignError(f"run {beyond[0]}: not a run of this campaign (0 to {c.runs - 1})")
    todo = [i for i in wanted if i not in done]
    summary = {"runs": c.runs, "done_before": len(done), "done_now": 0, "failed_tasks": 0, "workers": 0,
               "batch": 0, "step": None, "wall_s": 0.0, "work_s": 0.0, "overhead_per_run_s": None}
    if not todo:
        return summary
    t0 = time.perf_counter()
    step = common_step(c, base)
    summary["step"] = list(step) if step else None
    own = client is None
    client, cluster = connect(scheduler, workers) if own else (client, None)
    try:
        claim_out(c, base, out, inputs, mission, restart)
        n_workers = max(1, len(client.scheduler_info()["workers"]))
        size = batch_size(c, len(todo), n_workers)
        summary.update(workers=n_workers, batch=size)
        prog = Progress(c.runs, len(done), quiet=quiet)
        futs = {client.submit(run_batch, c.text, c.source, bd, b, step, mission, retries=1, pure=False): b
                for b in batches(todo, size, n_workers)}
        pending = as_completed(list(futs))
        for fut in pending:
            ids = futs.pop(fut)
            try:
                rows = fut.result()
            except Exception as e:  # noqa: BLE001 - the task died twice: its runs one by one, then recorded
                if len(ids) > 1:
                    summary["failed_tasks"] += 1
                    for i in ids:
                        f = client.submit(run_batch, c.text, c.source, bd, [i], step, mission, retries=0,
                                          pure=False)
                        futs[f] = [i]
                        pending.add(f)
                    continue
                rows = [_failed_row(c, ids[0], e)]
            write_rows(out, rows, c)
            summary["done_now"] += len(rows)
            summary["work_s"] += sum(r["wall_s"] or 0.0 for r in rows)
            prog.update(rows)
        prog.close()
    finally:
        if own:
            import logging
            logging.getLogger("distributed").setLevel(logging.CRITICAL)   # the workers' goodbyes are not news
            client.close()
            if cluster is not None:
                cluster.close()
    summary["wall_s"] = time.perf_counter() - t0
    if summary["done_now"]:
        per_worker = summary["wall_s"] * summary["workers"]
        summary["overhead_per_run_s"] = max(0.0, per_worker - summary["work_s"]) / summary["done_now"]
    return summary


def _row_head(c: Campaign, run_id: int) -> dict:
    """A run's row before it runs: its id, seed and values, status ok, the outcome empty."""
    seed = run_seed(c, run_id)
    row = {k: None for k in COLUMNS}
    row.update({"run_id": run_id, "seed_entropy": str(seed.entropy), "spawn_key": ",".join(map(str, seed.spawn_key)),
                "status": "ok", "failure": "", "attempts": 1})
    row.update({f"v:{k}": v for k, v in run_values(c, run_id).items()})
    return row


def _failed_row(c: Campaign, run_id: int, e: BaseException) -> dict:
    row = _row_head(c, run_id)
    # the workers a dying task was tried on, as the scheduler reports them; else the task's own retry
    tried = re.search(r"on (\d+) different workers", str(e))
    row.update(status="failed", attempts=int(tried.group(1)) if tried else 2,
               failure=f"{type(e).__name__}: {''.join(traceback.format_exception_only(e)).strip()[:300]}")
    return row
