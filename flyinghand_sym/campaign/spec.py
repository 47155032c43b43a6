"""A robustness campaign's file: which parameter or mission keys vary, how, how many runs, and the seed.

A campaign file (TOML)::

    runs = 200              # the number of missions
    seed = 2026             # numpy.random.SeedSequence's entropy: run i draws from SeedSequence(seed, spawn_key=(i,))
    mission = "short"       # "default", "short" (the package's mission_short.toml) or a mission file's path
    batch = 4               # runs per task sent to a worker (optional; see campaign.engine)
    sampling = "random"     # or "morris" / "sobol": the runs are SALib's design for global sensitivity indices

    [[vary]]
    key = "payload.object_mass"           # a parameter key (data/default.toml), or mission.<key>
    dist = "uniform"                      # uniform (low, high), normal (mean, std), log-uniform (low, high),
    low = 0.05                            # choice (values) or grid (values)
    high = 0.15

With ``sampling = "morris"`` (r trajectories of D + 1 runs, uniform and log-uniform keys) or ``"sobol"``
(Saltelli's N (2 D + 2) runs, N a power of 2; normal keys too) run i flies row i of SALib's design, drawn
from the seed; the report then gives Morris's mu* and sigma or Sobol's S1 and ST per key.

Otherwise run i's values: first the grid keys (their Cartesian product, enumerated by i in the order of the file,
the last key fastest), then every other key drawn from ``numpy.random.default_rng(SeedSequence(seed,
spawn_key=(i,)))`` in the order of the file. The same file and run id give the same values on any
machine; the run's seed (entropy and spawn key) is recorded with its values.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..extras import require
from ..params import FlyingHandError, read_input_text, scalar_keys, shown
from ..sim.mission import default_mission_text

DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "log-uniform": ("low", "high"),
                 "choice": ("values",), "grid": ("values",)}
TOP_KEYS = {"runs", "seed", "mission", "batch", "vary", "sampling"}
# "random": every run draws its own values; "morris" / "sobol": the runs are SALib's design for the
# global sensitivity indices (Morris's elementary effects, r trajectories of D + 1 runs; Saltelli's
# scheme for Sobol's indices, N (2 D + 2) runs with N a power of 2), each run a row of it
SAMPLINGS = {"random": None, "morris": ("uniform", "log-uniform"), "sobol": ("uniform", "log-uniform", "normal")}
MAX_RUNS = 1_000_000


class CampaignError(FlyingHandError):
    """A campaign file that cannot be run as written: exit 2, one line."""
    exit_code = 2


@dataclass(frozen=True)
class Vary:
    """One varied key: its name (a parameter key or ``mission.<key>``), its distribution and arguments."""
    key: str
    dist: str
    args: tuple  # the distribution's arguments in DISTRIBUTIONS order (values as a tuple)


@dataclass(frozen=True)
class Campaign:
    """A parsed campaign file."""
    runs: int
    seed: int
    mission: str  # "default", "short" or a mission file's path (absolute)
    batch: int | None
    vary: tuple
    text: str  # the file's text, recorded with the results
    source: str
    sampling: str = "random"

    @property
    def digest(self) -> str:
        """SHA-256 of the file's text (its results belong to it)."""
        return hashlib.sha256(self.text.encode()).hexdigest()

    @property
    def grid_size(self) -> int:
        """The number of points of the grid keys' Cartesian product (1 without grid keys)."""
        return math.prod(len(v.args[0]) for v in self.vary if v.dist == "grid")


def _mission_keys() -> set:
    out = set()

    def walk(t: dict, prefix: str) -> None:
        for k, v in t.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            elif k != "waypoint" and isinstance(v, (int, float)) and not isinstance(v, bool):
                out.add(prefix + k)
    walk(tomllib.loads(default_mission_text()), "")
    return out


def _number(where: str, v, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CampaignError(f"{where} = {shown(v)}: must be a finite number")
    if positive and v <= 0:
        raise CampaignError(f"{where} = {shown(v)}: must be > 0")
    return float(v)


def _vary(i: int, t) -> Vary:
    where = f"vary[{i}]"
    if not isinstance(t, dict):
        raise CampaignError(f"{where}: must be a [[vary]] table with key and dist")
    key, dist = t.get("key"), t.get("dist")
    if not isinstance(key, str):
        raise CampaignError(f"{where}.key: missing or not a string (a parameter key such as "
                            "'contact.friction', or 'mission.gripper.close_delay')")
    known = ({f"mission.{k}" for k in _mission_keys()} if key.startswith("mission.") else set(scalar_keys()))
    if key not in known:
        import difflib
        near = difflib.get_close_matches(key, sorted(known), n=1)
        raise CampaignError(f"{where}.key = '{shown(key)}': not a scalar parameter or mission key"
                            + (f" (did you mean '{near[0]}'?)" if near else ""))
    if dist not in DISTRIBUTIONS:
        raise CampaignError(f"{where}.dist = {shown(dist)}: must be one of {', '.join(DISTRIBUTIONS)}")
    names = DISTRIBUTIONS[dist]
    extra = set(t) - {"key", "dist", *names}
    if extra:
        raise CampaignError(f"{where}.{sorted(extra)[0]}: not an argument of {dist} (takes {', '.join(names)})")
    if names == ("values",):
        vals = t.get("values")
        if not isinstance(vals, list) or not vals:
            raise CampaignError(f"{where}.values: must be a non-empty list of numbers")
        return Vary(key, dist, (tuple(_number(f"{where}.values[{j}]", v) for j, v in enumerate(vals)),))
    for n in names:
        if n not in t:
            raise CampaignError(f"{where}.{n}: missing ({dist} takes {', '.join(names)})")
    a, b = (_number(f"{where}.{n}", t[n]) for n in names)
    if dist == "normal" and b <= 0:
        raise CampaignError(f"{where}.std = {b:g}: must be > 0")
    if dist in ("uniform", "log-uniform") and not a < b:
        raise CampaignError(f"{where}: low = {a:g} must be below high = {b:g}")
    if dist == "log-uniform" and a <= 0:
        raise CampaignError(f"{where}.low = {a:g}: a log-uniform range must be positive")
    return Vary(key, dist, (a, b))


def load_campaign(path: str | Path) -> Campaign:
    """Parse and check a campaign file.

    Parameters
    ----------
    path : str or Path
        The TOML file.

    Returns
    -------
    Campaign
        Raises CampaignError (exit 2) with one line naming the key and what is allowed.
    """
    p = Path(path)
    if not p.is_file():
        raise CampaignError(f"campaign file {p}: not found")
    # its absolute path: the workers and a later --replay, elsewhere, find a mission file it names beside it
    p = p.resolve()
    return parse_campaign(read_input_text(p, "campaign file", CampaignError), str(p), p.parent)


def parse_campaign(text: str, source: str, base: Path) -> Campaign:
    """Parse and check a campaign file's text (``load_campaign``; a worker gets the text).

    Parameters
    ----------
    text : str
        The TOML text.
    source : str
        Where it came from (error lines name it).
    base : Path
        The folder a relative mission path is taken from.

    Returns
    -------
    Campaign
        Raises CampaignError (exit 2).
    """
    p = Path(source)
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise CampaignError(f"campaign file {p}: not valid TOML ({shown(str(e), 200)})") from None
    extra = set(d) - TOP_KEYS
    if extra:
        raise CampaignError(f"campaign key '{sorted(extra)[0]}' is unknown; known: {', '.join(sorted(TOP_KEYS))}")
    runs, seed = d.get("runs"), d.get("seed")
    if isinstance(runs, bool) or not isinstance(runs, int) or not 1 <= runs <= MAX_RUNS:
        raise CampaignError(f"campaign runs = {shown(runs)}: must be a whole number in [1, {MAX_RUNS:,}]")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise CampaignError(f"campaign seed = {shown(seed)}: must be a whole number >= 0")
    batch = d.get("batch")
    if batch is not None and (isinstance(batch, bool) or not isinstance(batch, int) or batch < 1):
        raise CampaignError(f"campaign batch = {shown(batch)}: must be a whole number >= 1")
    mission = d.get("mission", "default")
    if not isinstance(mission, str):
        raise CampaignError(f"campaign mission = {shown(mission)}: 'default', 'short' or a mission file's path")
    if mission not in ("default", "short"):
        m = (Path(base) / mission).resolve()
        if not m.is_file():
            raise CampaignError(f"campaign mission = '{shown(mission)}': no such file ({m})")
        mission = str(m)
    raw = d.get("vary", [])
    if not isinstance(raw, list) or not raw:
        raise CampaignError("campaign vary: needs at least one [[vary]] table (key, dist and its arguments)")
    vary = tuple(_vary(i, t) for i, t in enumerate(raw))
    seen = [v.key for v in vary]
    dup = next((k for k in seen if seen.count(k) > 1), None)
    if dup:
        raise CampaignError(f"campaign vary: the key '{dup}' is varied twice")
    sampling = d.get("sampling", "random")
    if sampling not in SAMPLINGS:
        raise CampaignError(f"campaign sampling = {shown(sampling)}: must be one of {', '.join(SAMPLINGS)}")
    c = Campaign(runs, seed, mission, batch, vary, text, str(p), sampling)
    if runs < c.grid_size:
        raise CampaignError(f"campaign runs = {runs}: fewer than the grid's {c.grid_size} points")
    if sampling != "random":
        bad = next((v for v in vary if v.dist not in SAMPLINGS[sampling]), None)
        if bad:
            raise CampaignError(f"campaign sampling = '{sampling}': vary key '{bad.key}' is {bad.dist}; its design "
                                f"takes {', '.join(SAMPLINGS[sampling])}")
        n_d = len(vary)
        per = n_d + 1 if sampling == "morris" else 2 * n_d + 2
        base = runs // per
        if runs % per or (sampling == "sobol" and base & (base - 1)):
            ok = (f"a multiple of {per} (r trajectories of D + 1 = {per} runs)" if sampling == "morris" else
                  f"N (2 D + 2) = {per} N with N a power of 2 ({per}, {2 * per}, {4 * per}, {8 * per}, ...)")
            raise CampaignError(f"campaign runs = {runs}: sampling = '{sampling}' over {n_d} keys needs {ok}")
    return c


def run_seed(c: Campaign, run_id: int) -> np.random.SeedSequence:
    """The run's own seed: SeedSequence(seed, spawn_key=(run_id,)), the run_id-th child of SeedSequence(seed).

    Parameters
    ----------
    c : Campaign
        The campaign.
    run_id : int
        The run (0 to runs - 1).

    Returns
    -------
    numpy.random.SeedSequence
        Its seed.
    """
    return np.random.SeedSequence(c.seed, spawn_key=(run_id,))


def run_values(c: Campaign, run_id: int) -> dict:
    """The values of run ``run_id``: its grid point, then its draws (see the module's text).

    Parameters
    ----------
    c : Campaign
        The campaign.
    run_id : int
        The run (0 to runs - 1).

    Returns
    -------
    dict
        key -> value (in the key's unit of data/default.toml or the mission file).
    """
    if not 0 <= run_id < c.runs:
        raise CampaignError(f"run {run_id}: not in this campaign (runs 0 to {c.runs - 1})")
    if c.sampling != "random":
        row = design(c)[1][run_id]
        return {v.key: float(x) for v, x in zip(c.vary, row)}
    out, k = {}, run_id % c.grid_size
    for v in reversed([v for v in c.vary if v.dist == "grid"]):
        k, j = divmod(k, len(v.args[0]))
        out[v.key] = v.args[0][j]
    rng = np.random.default_rng(run_seed(c, run_id))
    for v in c.vary:
        if v.dist == "uniform":
            out[v.key] = float(rng.uniform(*v.args))
        elif v.dist == "normal":
            out[v.key] = float(rng.normal(*v.args))
        elif v.dist == "log-uniform":
            out[v.key] = float(math.exp(rng.uniform(math.log(v.args[0]), math.log(v.args[1]))))
        elif v.dist == "choice":
            out[v.key] = float(v.args[0][int(rng.integers(len(v.args[0])))])
    return {v.key: out[v.key] for v in c.vary}


def salib_problem(c: Campaign) -> dict:
    """SALib's problem of a Morris or Sobol campaign: its keys, their bounds and distributions (a log-uniform
    key sampled uniformly in its logarithm).

    Parameters
    ----------
    c : Campaign
        The campaign.

    Returns
    -------
    dict
        ``num_vars``, ``names``, ``bounds`` and ``dists``.
    """
    bounds, dists = [], []
    for v in c.vary:
        if v.dist == "log-uniform":
            bounds.append([math.log(v.args[0]), math.log(v.args[1])])
        else:
            bounds.append(list(v.args))
        dists.append("norm" if v.dist == "normal" else "unif")
    return {"num_vars": len(c.vary), "names": [v.key for v in c.vary], "bounds": bounds, "dists": dists}


_DESIGNS: dict = {}


def design(c: Campaign) -> tuple:
    """The SALib design of a Morris or Sobol campaign, from its seed: (the matrix in SALib's space, the
    values per run in the keys' units), runs x keys.

    Parameters
    ----------
    c : Campaign
        The campaign (``sampling`` morris or sobol).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        X as SALib analyses it and the values each run flies.
    """
    key = (c.digest, c.source)
    if key not in _DESIGNS:
        morris = require("SALib.sample.morris", "global sensitivity designs")
        sobol = require("SALib.sample.sobol", "global sensitivity designs")
        prob = salib_problem(c)
        n_d = prob["num_vars"]
        if c.sampling == "morris":
            X = morris.sample(prob, N=c.runs // (n_d + 1), num_levels=4, seed=c.seed)
        else:
            X = sobol.sample(prob, c.runs // (2 * n_d + 2), calc_second_order=True, seed=c.seed)
        vals = X.copy()
        for j, v in enumerate(c.vary):
            if v.dist == "log-uniform":
                vals[:, j] = np.exp(X[:, j])
        _DESIGNS[key] = (X, vals)
    return _DESIGNS[key]
