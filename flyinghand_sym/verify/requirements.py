"""The requirements every impedance loop must meet (the ``[requirements]`` table), as checks.

One code path for ``verify`` and ``tune``: ``loop_checks`` computes, for one loop at given gains, its
sampled margins (the loop as it runs: zero-order hold, a sample of delay, the board's rate filter), the
natural frequency and damping ratio it realises in every hybrid state against the design, its output-feedback
passivity index against the share of its damping required, and the spectral radius over the gains the board
accepts; ``separation_checks`` the time-scale separations between loops. Each result is a ``Check``: the
value, the bound, the requirement's key, its margin and, when it fails, how to fix it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from ..control import linear
from ..control.impedance import LOOP, STATES, carried_mass, design_gains, loop_mass, parameter_value
from ..params import LoopGains, Params
from . import passivity
from .loop import gain_range, separation, stability_margins


@dataclass(frozen=True)
class Check:
    """One requirement on one loop: ``value`` against ``bound`` in ``unit``, ``sense`` ">=" or "<" / "<=".

    Attributes
    ----------
    loop : str
        The loop (``control.impedance.LOOPS``), or two loops' names for a separation.
    name : str
        What is required, for people.
    key : str
        The requirement's parameter (``requirements.<field>``).
    value, bound : float
        What the loop has and what it must have, in ``unit``.
    sense : str
        ">=" (at least), "<=" (at most) or "<" (below).
    unit : str
        The unit of value and bound.
    where : str
        Where the value was found (the state, the gains), empty when it is the loop's own.
    fix : str
        What would meet it, said when it fails.
    """

    loop: str
    name: str
    key: str
    value: float
    bound: float
    sense: str
    unit: str
    where: str = ""
    fix: str = ""

    @property
    def ok(self) -> bool:
        """The requirement is met."""
        v, b = self.value, self.bound
        if not math.isfinite(v):
            return v > 0 if self.sense == ">=" else False
        return v >= b if self.sense == ">=" else (v < b if self.sense == "<" else v <= b)

    @property
    def margin(self) -> float:
        """The room left as a share of the bound (-): negative when it fails; inf for an infinite margin."""
        v, b = self.value, self.bound
        if not math.isfinite(v):
            return math.inf if v > 0 and self.sense == ">=" else -math.inf
        room = v - b if self.sense == ">=" else b - v
        return room / abs(b) if b else room

    def as_dict(self) -> dict:
        return {"loop": self.loop, "name": self.name, "key": self.key, "value": self.value, "bound": self.bound,
                "sense": self.sense, "unit": self.unit, "where": self.where, "ok": self.ok, "margin": self.margin,
                "fix": self.fix}

    def reason(self) -> str:
        """The failing check in one line: the value, the requirement and the fix."""
        word = {">=": "below the required", "<=": "above the allowed", "<": "not below the allowed"}[self.sense]
        where = f" ({self.where})" if self.where else ""
        fix = f": {self.fix}" if self.fix else ""
        return f"{self.loop} {self.name} {self.value:.4g} {self.unit}{where}, {word} {self.bound:.4g} ({self.key}){fix}"


@dataclass(frozen=True)
class LoopRequirements:
    """The checks of one loop and what they were computed from.

    Attributes
    ----------
    loop : str
        The loop.
    checks : tuple of Check
        Each requirement.
    margins : dict
        ``verify.loop.stability_margins``'s ``sampled`` entry.
    gain_range : dict or None
        ``verify.loop.gain_range`` over the gains the board accepts, None for a loop off the board.
    realised : dict
        Per hybrid state: the natural frequency (rad/s) and damping ratio (-) realised.
    """

    loop: str
    checks: tuple
    margins: dict
    gain_range: dict | None
    realised: dict

    @property
    def failing(self) -> list[Check]:
        return [c for c in self.checks if not c.ok]

    @property
    def binding(self) -> Check:
        """The check with the least margin."""
        return min(self.checks, key=lambda c: c.margin)


def range_masses(params: Params, loop: str) -> list[float]:
    """The loop masses the board's gain range is verified at (kg): the manipulator's lightest (no object)
    and its heaviest (``verify.max_payload`` at the effector); the gripper's tendon actuator.

    Parameters
    ----------
    params : Params
        The parameter set.
    loop : {"manipulator", "gripper"}
        A loop the board runs.

    Returns
    -------
    list of float
        Masses (kg).
    """
    if LOOP[loop].carries == "payload":
        m0 = parameter_value(params, LOOP[loop].mass_key)
        return [min(carried_mass(params, loop, s) for s in STATES.values()), m0 + params.verify.max_payload]
    return sorted({carried_mass(params, loop, s) for s in STATES.values()})


def _with_gains(params: Params, loop: str, gains: LoopGains | None) -> Params:
    if gains is None:
        return params
    return dataclasses.replace(params, gains=dataclasses.replace(params.gains, **{loop: gains}))


def loop_checks(params: Params, loop: str, gains: LoopGains | None = None, corners: bool = True) -> LoopRequirements:
    """Every requirement of ``[requirements]`` on one loop, at its gains (``params.gains.<loop>``, or ``gains``).

    The loop is sampled as it runs: at its controller's rate (``control.impedance.loop_rate``), a sample late,
    the board's loops with ``firmware.rate_filter``. Margins are of one axis (every axis has the same: K and D
    scale with the mass or inertia). The attitude loop carries nothing that changes with the state.

    Parameters
    ----------
    params : Params
        The parameter set (``requirements``, ``firmware`` gain range and rate filter).
    loop : {"manipulator", "uav", "attitude", "gripper"}
        The loop.
    gains : LoopGains, optional
        Natural frequency (rad/s) and damping ratio (-) to check instead of the parameters'.
    corners : bool, default True
        The gain range's passivity LMIs at its corners too (``verify.loop.gain_range``; no check reads them:
        the search leaves them to the final verification).

    Returns
    -------
    LoopRequirements
        The checks: sampled phase (deg), gain (dB) and delay (samples) margins, the realised natural frequency
        and damping ratio in every state (relative deviation), the OFP index (``Loop.damping_unit``), the spectral
        radius.

    References
    ----------
    Paper (13); Skogestad and Postlethwaite, Sec. 2.4.3 (margins); Colgate and Schenkel 1997 (sampled loops).
    """
    from ..control.impedance import loop_rate

    params = _with_gains(params, loop, gains)
    req, fw, lp = params.requirements, params.firmware, LOOP[loop]
    g = getattr(params.gains, loop)
    m = loop_mass(params, loop) if lp.translational else parameter_value(params, lp.mass_key)
    dg = design_gains(m, g)
    rate = loop_rate(params, loop)
    T, rf = 1.0 / rate, (fw.rate_filter if lp.on_board else None)
    mg = stability_margins(m, dg.stiffness, dg.damping, T, rf)["sampled"]
    slower = f"lower gains.{loop}.natural_frequency (now {g.natural_frequency:g} rad/s)"
    checks = [
        Check(loop, "sampled phase margin", "requirements.min_phase_margin", mg["phase_margin_deg"],
              req.min_phase_margin, ">=", "deg", f"at {rate:g} Hz",
              f"{slower}, raise gains.{loop}.damping_ratio (now {g.damping_ratio:g}), or run it faster than "
              f"{rate:g} Hz"),
        Check(loop, "sampled gain margin", "requirements.min_gain_margin", mg["gain_margin_db"], req.min_gain_margin,
              ">=", "dB", f"at {rate:g} Hz", f"{slower}, or run it faster than {rate:g} Hz"),
        Check(loop, "sampled delay margin", "requirements.min_delay_margin", mg["delay_margin_samples"],
              req.min_delay_margin, ">=", "samples", f"at {rate:g} Hz", f"{slower}, or run it faster"),
    ]
    realised = {}
    for name, s in STATES.items():
        ms = carried_mass(params, loop, s) if lp.translational else m
        realised[name] = {"mass": ms, "natural_frequency": math.sqrt(dg.stiffness / ms),
                          "damping_ratio": dg.damping / (2.0 * math.sqrt(dg.stiffness * ms))}
    dev_w = {n: abs(r["natural_frequency"] / g.natural_frequency - 1.0) for n, r in realised.items()}
    dev_z = {n: abs(r["damping_ratio"] / g.damping_ratio - 1.0) for n, r in realised.items()}
    worst_w, worst_z = max(dev_w, key=dev_w.get), max(dev_z, key=dev_z.get)
    lo, hi = min(r["mass"] for r in realised.values()), max(r["mass"] for r in realised.values())
    spread = (f"it carries {lo:.4g} to {hi:.4g} {lp.mass_unit} over the states, and one design on their geometric "
              f"mean is within +-{(hi / lo) ** 0.25 - 1:.1%} at best: a lighter payload, or a wider "
              "requirements.pole_tolerance")
    checks += [
        Check(loop, "realised natural frequency's deviation", "requirements.pole_tolerance", dev_w[worst_w],
              req.pole_tolerance, "<=", "-", f"in {worst_w.replace('_', ' ')}: "
              f"{realised[worst_w]['natural_frequency']:.4g} rad/s "
              f"against {g.natural_frequency:g}", spread),
        Check(loop, "realised damping ratio's deviation", "requirements.pole_tolerance", dev_z[worst_z],
              req.pole_tolerance, "<=", "-", f"in {worst_z.replace('_', ' ')}: "
              f"{realised[worst_z]['damping_ratio']:.4g} against "
              f"{g.damping_ratio:g}", spread),
    ]
    idx = passivity.passivity_indices(linear.loop_ss(m, [dg.stiffness], [dg.damping]))
    need = req.min_ofp_share * dg.damping
    checks.append(Check(loop, "OFP index", "requirements.min_ofp_share",
                        idx.ofp_index if idx.ofp_index is not None else -math.inf, need, ">=", lp.damping_unit,
                        f"{req.min_ofp_share:g} of D = {dg.damping:.4g} {lp.damping_unit}",
                        f"raise gains.{loop}.damping_ratio"))
    gr = None
    if lp.on_board:
        gr = gain_range(range_masses(params, loop), dg.stiffness, dg.damping, fw.gain_min_factor,
                        fw.gain_max_factor, T, rate_filter=rf, corners=corners)
        w = gr["worst"]
        checks.append(Check(loop, "spectral radius over the gains the board accepts",
                            "requirements.max_spectral_radius", gr["max_spectral_radius"],
                            req.max_spectral_radius, "<", "-",
                            f"K = {w['K_N_m']:.4g} {lp.stiffness_unit}, D = {w['D_N_s_m']:.4g} {lp.damping_unit}, "
                            f"m = {w['mass_kg']:.4g} {lp.mass_unit}",
                            "narrow firmware.gain_min_factor / gain_max_factor, or lower the gains"))
    else:
        rho = linear.spectral_radius(linear.sampled_loop(m, [dg.stiffness], [dg.damping], T, rate_filter=rf))
        checks.append(Check(loop, "sampled spectral radius", "requirements.max_spectral_radius", rho,
                            req.max_spectral_radius, "<", "-", f"at {rate:g} Hz", f"{slower}, or run it faster"))
    return LoopRequirements(loop, tuple(checks), mg, gr, realised)


# the time-scale separations: (faster, slower, the [requirements] key)
SEPARATIONS = (("attitude", "uav", "attitude_over_position"), ("attitude", "manipulator", "attitude_over_manipulator"),
               ("gripper", "manipulator", "gripper_over_manipulator"))


def loop_speed(gains: LoopGains) -> float:
    """How fast a loop (13) is: its slowest closed-loop pole's magnitude (rad/s), w for z <= 1 and
    w (z - sqrt(z^2 - 1)) for an overdamped loop (whose slow pole is slower than w).

    Parameters
    ----------
    gains : LoopGains
        Natural frequency w (rad/s) and damping ratio z (-).

    Returns
    -------
    float
        The slowest pole's magnitude (rad/s).
    """
    w, z = gains.natural_frequency, gains.damping_ratio
    return w if z <= 1 else w * (z - math.sqrt(z * z - 1))


def separations(params: Params, faster: str | None = None) -> list[dict]:
    """The time-scale separations between loops (``SEPARATIONS``, or those of the loop ``faster``), each
    ``verify.loop.separation`` on the loops' speeds (``loop_speed``).

    Parameters
    ----------
    params : Params
        The parameter set.
    faster : str, optional
        Only the separations where this loop is the faster.

    Returns
    -------
    list of dict
        ``verify.loop.separation``'s results.
    """
    names = {"uav": "position"}
    out = []
    for fast, slow, key in SEPARATIONS:
        if faster is None or fast == faster:
            gf, gs = getattr(params.gains, fast), getattr(params.gains, slow)
            out.append(separation(params, fast, loop_speed(gf), gf.damping_ratio, names.get(slow, slow),
                                  loop_speed(gs), key))
    return out


def separation_checks(params: Params) -> list[Check]:
    """The time-scale separations between loops (``separations``) as checks.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    list of Check
        The loops' speed ratios (-) against their requirements.
    """
    out = []
    for (fast, slow, _), s in zip(SEPARATIONS, separations(params)):
        wf, ws = s["faster_rad_s"], s["slower_rad_s"]
        out.append(Check(f"{fast} / {slow}", "natural frequency ratio", s["parameter"], s["ratio"], s["required"],
                         ">=", "-", f"{wf:.4g} / {ws:.4g} rad/s",
                         f"gains.{fast}.natural_frequency at least {s['required'] * ws:.4g} rad/s, "
                         f"or gains.{slow}.natural_frequency at most {wf / s['required']:.4g} rad/s"))
    return out


def multirate_check(params: Params, mr: dict) -> Check:
    """The multi-rate manipulator law's worst spectral radius (``verify.manipulator.multirate_sweep``, at the
    designed gains and the corners of the board's range) against ``requirements.max_spectral_radius``.

    Parameters
    ----------
    params : Params
        The parameter set.
    mr : dict
        ``multirate_sweep``'s result.

    Returns
    -------
    Check
        The spectral radius a sample (-).
    """
    return Check("manipulator", "multi-rate spectral radius", "requirements.max_spectral_radius",
                 mr["max_spectral_radius"], params.requirements.max_spectral_radius, "<", "-",
                 f"{mr['n_points']} setpoints, the core every {mr['core_ticks']} ticks",
                 "raise firmware.kinematics_rate, narrow the board's gain range, or lower the gains")

