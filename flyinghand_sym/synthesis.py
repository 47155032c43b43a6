"""Gains from stated requirements: ``tune`` finds, for every loop of a plant, the natural frequency and
damping ratio nearest the parameters' own that meet every requirement of ``[requirements]``.

The problem, over x = (ln w, ln z) of each loop (SciPy's SLSQP):

    minimise    sum over loops of (ln w - ln w_0)^2 + (ln z - ln z_0)^2      (the user's design, moved least)
    subject to  margin_i(x) >= BACKOFF for every requirement i

where margin_i is the room a check leaves as a share of its bound (``verify.requirements.Check.margin``), from
``verify.requirements.loop_checks`` and ``separation_checks``: the same functions ``verify`` runs, on the same
sampled loops. A loop's checks depend only on its own gains, the separations on two loops' frequencies, so a
finite-difference Jacobian costs two evaluations of each loop. When no gains meet every requirement, the same
checks decide the least violation instead (maximise t subject to margin_i(x) >= t): the requirement that
binds there, and by how much, is the answer. The result is then verified as ``flyinghand verify`` verifies
(``tuning.write_gains``'s gate), before a file is written.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from .control.impedance import LOOPS
from .params import FlyingHandError, LoopGains, ParameterError, Params
from .verify.requirements import Check, LoopRequirements, loop_checks, separation_checks

# the optimiser aims this share inside every bound, so the checks, made again by the verification, are met
BACKOFF = 0.01
# the gains' search box about the parameters' own: w within a factor of W_SPAN, z in Z_RANGE
W_SPAN = 10.0
Z_RANGE = (0.3, 2.0)
# checks that no gain moves: the realised poles' spread is the masses' (K and D scale together)
GAIN_FREE = ("requirements.pole_tolerance", "requirements.min_ofp_share")
# a margin is clipped to this, so an infinite one (no phase crossover: no gain margin to lose) stays finite
CLIP = 5.0


class Infeasible(FlyingHandError):
    """No gains meet every requirement: exit 7, naming the requirement that binds and by how much."""

    exit_code = 7


@dataclass(frozen=True)
class TuneResult:
    """What ``tune`` found.

    Attributes
    ----------
    gains : dict
        Loop -> LoopGains found (rad/s, -).
    start : dict
        Loop -> LoopGains of the parameters.
    loops : dict
        Loop -> ``LoopRequirements`` at the gains found.
    separations : list of Check
        The time-scale separations at the gains found.
    feasible : bool
        Every requirement is met.
    binding : Check
        The requirement with the least margin (the one that fails by most when infeasible).
    evaluations : int
        Loop evaluations (``loop_checks`` calls).
    iterations : int
        SLSQP's iterations.
    seconds : float
        Wall time of the search (s).
    message : str
        The optimiser's.
    """

    gains: dict
    start: dict
    loops: dict
    separations: list
    feasible: bool
    binding: Check
    evaluations: int
    iterations: int
    seconds: float
    message: str = ""
    fixed: list = field(default_factory=list)

    @property
    def checks(self) -> list[Check]:
        """Every check: each loop's, then the separations."""
        return [c for lr in self.loops.values() for c in lr.checks] + list(self.separations)

    def choices(self) -> dict:
        """Loop -> (natural_frequency rad/s, damping_ratio), as ``tuning.write_gains`` takes them."""
        return {k: (g.natural_frequency, g.damping_ratio) for k, g in self.gains.items()}

    def as_dict(self) -> dict:
        return {"feasible": self.feasible, "binding": self.binding.as_dict(), "evaluations": self.evaluations,
                "iterations": self.iterations, "seconds": self.seconds, "message": self.message,
                "gains": {k: {"natural_frequency_rad_s": g.natural_frequency, "damping_ratio": g.damping_ratio,
                              "start_natural_frequency_rad_s": self.start[k].natural_frequency,
                              "start_damping_ratio": self.start[k].damping_ratio} for k, g in self.gains.items()},
                "checks": [c.as_dict() for c in self.checks]}


class _Problem:
    """The loops' checks as functions of x = (ln w, ln z) per loop, each loop's evaluations kept."""

    def __init__(self, params: Params, loops: tuple, progress):
        self.params, self.loops, self.say = params, loops, progress
        self.cache: dict = {}
        self.evaluations = 0
        self.start = {lp: getattr(params.gains, lp) for lp in loops}
        self.x0 = np.array([v for lp in loops for v in (math.log(self.start[lp].natural_frequency),
                                                        math.log(self.start[lp].damping_ratio))])

    def gains(self, x) -> dict:
        return {lp: LoopGains(natural_frequency=float(math.exp(x[2 * i])), damping_ratio=float(math.exp(x[2 * i + 1])))
                for i, lp in enumerate(self.loops)}

    def loop(self, lp: str, g: LoopGains) -> LoopRequirements:
        key = (lp, round(g.natural_frequency, 12), round(g.damping_ratio, 12))
        if key not in self.cache:
            self.cache[key] = loop_checks(self.params, lp, g, corners=False)
            self.evaluations += 1
        return self.cache[key]

    def params_at(self, x) -> Params:
        g = dataclasses.replace(self.params.gains, **self.gains(x))
        return dataclasses.replace(self.params, gains=g)

    def checks(self, x) -> list[Check]:
        gains = self.gains(x)
        out = [c for lp in self.loops for c in self.loop(lp, gains[lp]).checks if c.key not in GAIN_FREE]
        return out + separation_checks(self.params_at(x))

    def margins(self, x) -> np.ndarray:
        return np.clip([c.margin for c in self.checks(x)], -CLIP, CLIP)

    def jacobian(self, x, h: float = 1e-4) -> np.ndarray:
        """d margins / d x by forward differences, one variable at a time (one loop re-evaluated each)."""
        base = self.margins(x)
        J = np.zeros((base.size, x.size))
        for j in range(x.size):
            xp = np.array(x, float)
            xp[j] += h
            J[:, j] = (self.margins(xp) - base) / h
        return J


def _rounded(g: LoopGains, start: LoopGains, digits: int = 4) -> LoopGains:
    """The gains to ``digits`` significant digits (well inside ``BACKOFF``), the start's own where unmoved."""
    def r(v, v0):
        return v0 if abs(v / v0 - 1.0) < 1e-9 else float(f"{v:.{digits}g}")
    return LoopGains(natural_frequency=r(g.natural_frequency, start.natural_frequency),
                     damping_ratio=r(g.damping_ratio, start.damping_ratio))


def tune(params: Params, loops=None, progress=None, max_iterations: int = 60) -> TuneResult:
    """Gains for every loop (or ``loops``) of the plant that meet every requirement of ``params.requirements``,
    the nearest to the parameters' own (in ln w and ln z), by SLSQP on the checks ``verify`` makes.

    Parameters
    ----------
    params : Params
        The plant, its requirements and its gains (the start, and what is moved least).
    loops : sequence of str, optional
        The loops to tune (default: all of ``control.impedance.LOOPS``); the others keep their gains and
        enter only through the separations.
    progress : callable, optional
        Called with one line per iteration.
    max_iterations : int, default 60
        SLSQP's limit.

    Returns
    -------
    TuneResult
        The gains, every check at them, whether all are met and which binds.

    References
    ----------
    Paper (13); Kraft, "A software package for sequential quadratic programming", DFVLR-FB 88-28, 1988 (SLSQP).
    """
    from scipy.optimize import minimize

    say = progress or (lambda msg: None)
    names = [lp.name for lp in LOOPS]
    loops = tuple(names if loops is None else loops)
    for lp in loops:
        if lp not in names:
            raise ParameterError(f"tune: no loop {lp!r}; the loops are {', '.join(names)}")
    t0 = time.perf_counter()
    pb = _Problem(params, loops, say)
    x0 = pb.x0
    w0 = [pb.start[lp].natural_frequency for lp in loops]
    lo = np.array([v for w in w0 for v in (math.log(w / W_SPAN), math.log(Z_RANGE[0]))])
    hi = np.array([v for w in w0 for v in (math.log(w * W_SPAN), math.log(Z_RANGE[1]))])
    x0 = np.clip(x0, lo, hi)
    bounds = list(zip(lo, hi))
    fixed = [c for lp in loops for c in pb.loop(lp, pb.gains(x0)[lp]).checks if c.key in GAIN_FREE and not c.ok]
    it, seen = [0], []

    def step(x):
        it[0] += 1
        worst = min(pb.checks(x), key=lambda c: c.margin)
        seen.append(worst.margin)
        if len(seen) > 3 and worst.margin < 0 and max(seen[-4:]) - min(seen[-4:]) < 1e-6:
            raise StopIteration      # stalled where no gains meet every requirement: the least violation next
        g = pb.gains(x)
        say(f"tune: iteration {it[0]}: " + ", ".join(f"{k} {v.natural_frequency:.4g} rad/s z {v.damping_ratio:.3g}"
                                                   for k, v in g.items())
            + f"; least margin {worst.margin:+.3f} ({worst.loop} {worst.name})")

    message = ""
    if not fixed:
        if np.all(pb.margins(x0) >= 0):
            x, message = x0, "the parameters' gains meet every requirement"
        else:
            res = minimize(lambda x: float(np.sum((x - pb.x0) ** 2)), x0, jac=lambda x: 2 * (x - pb.x0),
                           method="SLSQP", bounds=bounds, callback=step,
                           constraints=[{"type": "ineq", "fun": lambda x: pb.margins(x) - BACKOFF,
                                         "jac": pb.jacobian}],
                           options={"maxiter": max_iterations, "ftol": 1e-8})
            x, message = res.x, str(res.message)
            it_main = it[0]
            if not np.all(pb.margins(x) >= 0):
                # no feasible point found: the least violation, maximise t subject to margin_i >= t
                say("tune: no gains meet every requirement; finding the least violation")
                z0 = np.append(x, float(np.min(pb.margins(x))))
                res2 = minimize(lambda z: -z[-1], z0, jac=lambda z: np.append(np.zeros(z.size - 1), -1.0),
                                method="SLSQP", bounds=bounds + [(-CLIP, CLIP)],
                                constraints=[{"type": "ineq", "fun": lambda z: pb.margins(z[:-1]) - z[-1],
                                              "jac": lambda z: np.hstack([pb.jacobian(z[:-1]),
                                                                          -np.ones((pb.margins(z[:-1]).size, 1))])}],
                                options={"maxiter": max_iterations // 2, "ftol": 1e-6})
                if np.min(pb.margins(res2.x[:-1])) > np.min(pb.margins(x)):
                    x = res2.x[:-1]
                message = f"{message}; least violation: {res2.message}"
                it[0] = max(it[0], it_main)
    else:
        x, message = x0, "a requirement that no gain moves fails"
    gains = {lp: _rounded(g, pb.start[lp]) for lp, g in pb.gains(x).items()}
    loop_res = {lp: pb.loop(lp, gains[lp]) for lp in loops}
    seps = separation_checks(dataclasses.replace(params, gains=dataclasses.replace(params.gains, **gains)))
    every = [c for lr in loop_res.values() for c in lr.checks] + seps
    feasible = all(c.ok for c in every)
    binding = min(fixed or every, key=lambda c: c.margin)
    return TuneResult(gains=gains, start=pb.start, loops=loop_res, separations=seps, feasible=feasible,
                      binding=binding, evaluations=pb.evaluations, iterations=it[0],
                      seconds=time.perf_counter() - t0, message=message, fixed=fixed)


def tuned_params(params: Params, result: TuneResult) -> Params:
    """The plant with the gains ``tune`` found.

    Parameters
    ----------
    params : Params
        The plant.
    result : TuneResult
        ``tune``'s result.

    Returns
    -------
    Params
        ``params`` with ``result.gains``.
    """
    return dataclasses.replace(params, gains=dataclasses.replace(params.gains, **result.gains))


def report_lines(result: TuneResult) -> list[str]:
    """The result for a terminal: each loop's gains (from -> to), every requirement with its value, bound and
    margin, the binding one marked.

    Parameters
    ----------
    result : TuneResult
        ``tune``'s result.

    Returns
    -------
    list of str
        Lines.
    """
    out = ["loop          natural frequency (rad/s)   damping ratio (-)"]
    for lp, g in result.gains.items():
        s = result.start[lp]
        out.append(f"{lp:<13} {s.natural_frequency:8.4g} -> {g.natural_frequency:<8.4g}      "
                   f"{s.damping_ratio:6.3g} -> {g.damping_ratio:<6.3g}")
    out += ["", f"{'requirement':<58} {'value':>10} {'bound':>10} {'margin':>8}"]
    b = result.binding
    for c in result.checks:
        mark = "  <- binds" if c is b or c == b else ""
        flag = "" if c.ok else "  FAILS"
        name = f"{c.loop} {c.name}"
        out.append(f"{name[:58]:<58} {c.value:>10.4g} {c.sense}{c.bound:<9.4g} {c.margin:>+8.1%} {c.unit}{flag}{mark}")
    return out
