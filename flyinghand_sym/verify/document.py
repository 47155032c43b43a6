"""The passivity check report: one document built from the verification results, rendered as Markdown
(with PNGs next to it) and as a self-contained HTML page (plots and formulas embedded).

The document is a list of blocks (headings, paragraphs, tables, formulas, figures) so that both
renderings say exactly the same. At the top: the verdict table of every criterion of every subsystem
(criterion, value, limit, pass/fail); then per subsystem the closed loop (13) with its designed gains,
the storage function and its proven identity, the passivity indices with margins, zero-state
observability and the conclusion of Khalil's Lemma 6.7, poles, damping and bandwidth, the sampled loop
at its implementation rate, the loop in each hybrid state, and the sweeps as plots.
"""

from __future__ import annotations

import base64
import html
import io
from dataclasses import dataclass, field

import numpy as np

from .figures import fig_png, loop_plots

STATE_LABEL = {"free_flight": "free flight", "dock": "dock", "aerial_grasp": "aerial grasp"}
TITLES = {"uav": "UAV position loop (paper (5), (6), (13))",
          "attitude": "Attitude loop (paper Sec. III-A, (13) per body axis)",
          "manipulator": "Manipulator (paper (8)-(10), (13))",
          "gripper": "Gripper (paper (11), (12), (13), (4))"}
IDENTITY = {"uav": r"\dot V = \dot p^T d - \dot p^T D \dot p",
            "attitude": r"\dot V = \dot e\, M_{ext} - K_\omega \dot e^2",
            "manipulator": r"\dot V = \dot p^T d - \dot p^T D \dot p",
            "gripper": r"\dot V = \dot s\, d - D_h \dot s^2"}


@dataclass
class Document:
    """A report's content, rendering-neutral: headings, paragraphs, tables and figures (PNG bytes)."""
    blocks: list = field(default_factory=list)  # (kind, payload)
    figures: dict = field(default_factory=dict)  # file name -> PNG bytes

    def h(self, level: int, text: str):
        self.blocks.append(("h", (level, text)))

    def p(self, text: str):
        self.blocks.append(("p", text))

    def math(self, tex: str):
        self.blocks.append(("math", tex))

    def table(self, header: list, rows: list, status: list | None = None):
        self.blocks.append(("table", (header, rows, status)))

    def fig(self, name: str, png: bytes, caption: str):
        self.figures[name] = png
        self.blocks.append(("fig", (name, caption)))


def _c(z) -> str:
    z = complex(z)
    return f"{z.real:.4g} {'+' if z.imag >= 0 else '-'} {abs(z.imag):.4g}j"


def _poles(ps) -> str:
    return ", ".join(sorted({_c(p) for p in ps}))


def _ok(b) -> str:
    return "pass" if b else "FAIL"


IFP_ZERO_REASON = ("the admittance s / (m s^2 + D s + K) has no direct feedthrough, its real part goes to 0 at "
                   "high frequency, so no index above 0 exists, and the port is passive, so none below")


def ifp_text(ifp: float | None, tol: float, brief: bool = False) -> str:
    """The IFP index as the report shows it: 0 when it is zero to the solver's tolerance, with the reason
    (``brief``: a pointer to the report's one note on it, ``IFP_ZERO_REASON``).

    Parameters
    ----------
    ifp : float or None
        The index the LMI found (None: infeasible).
    tol : float
        The tolerance.
    brief : bool, default False
        Leave the reason to the report's note.

    Returns
    -------
    str
        The text.
    """
    if ifp is None:
        return "infeasible"
    if abs(ifp) <= tol:
        if brief:
            return f"0 within {tol:g} (computed {ifp:.2g}; see the note on the IFP index)"
        return f"0 within {tol:g} (computed {ifp:.2g}): {IFP_ZERO_REASON}"
    return f"{ifp:.3g}"


def loop_criteria(res: dict, unit_ofp: str) -> list:
    """(criterion, value, limit, ok) rows every loop (13) has.

    Parameters
    ----------
    res : Mapping
        A loop's verdict (``LoopVerdict``) or analysis.
    unit_ofp : str
        The unit of its OFP index (N*s/m or N*m*s/rad).

    Returns
    -------
    list of tuple
        The report's criteria rows.
    """
    d = res["discrete"]
    ofp, ifp = res["ofp_index"], res["ifp_index"]
    exp = res.get("ofp_expected")
    req = res.get("ofp_required", 0.0)
    max_re = max(complex(p).real for p in res["poles"])
    return [
        ("dV/dt identity (SymPy)", str(res["storage_identity_proven"]), "proven", bool(res["storage_identity_proven"])),
        ("OFP index against the requirement (requirements.min_ofp_share of D: the environment's input-feedforward "
         "shortage the loop tolerates)", "not output strictly passive" if ofp is None else
         f"{ofp:.6g} {unit_ofp} (margin {ofp - req:.4g} above the required {req:.4g}"
         + (f"; D = {exp:.6g})" if exp is not None else ")"),
         f">= {req:.4g}" if req > 0 else "> 0", ofp is not None and ofp >= req and ofp > 0),
        ("IFP index", ifp_text(ifp, res.get("ifp_tolerance", 1e-6), brief=True),
         f">= -{res.get('ifp_tolerance', 1e-6):g}",
         ifp is not None and ifp >= -res.get("ifp_tolerance", 1e-6)),
        ("zero-state observable", f"rank {res['observability_rank']}/{res['n_states']}", "full rank",
         bool(res["zero_state_observable"])),
        ("largest real part of the poles", f"{max_re:.4g} 1/s", "< 0", max_re < 0),
        (f"spectral radius at {d['loop_rate_hz']:g} Hz (ZOH, 1 delay"
         + (f", the firmware's rate filter {d['rate_filter']:g})" if d.get("rate_filter") else ")"),
         f"{d['spectral_radius']:.6f}", "< 1",
         d["spectral_radius"] < 1),
        ("largest stable sample time", f"{1e3 * d['max_stable_sample_time_s']:.4g} ms "
         f"({d['max_stable_sample_time_s'] / d['sample_time_s']:.3g} x)", f"> {1e3 * d['sample_time_s']:.4g} ms",
         d["max_stable_sample_time_s"] > d["sample_time_s"]),
    ]


def _margin_cells(m: dict) -> list:
    gm = m["gain_margin"]
    gm_txt = ("inf (the phase never reaches -180 deg)" if not np.isfinite(gm)
              else f"{gm:.3g} ({m['gain_margin_db']:.3g} dB)")
    dm = m["delay_margin_s"]
    dm_txt = f"{1e3 * dm:.3g}" + (f" ({m['delay_margin_samples']:.3g} samples)" if "delay_margin_samples" in m else "")
    return [gm_txt, f"{m['phase_margin_deg']:.3g}", f"{m['gain_crossover_rad_s']:.4g}", dm_txt]


def margins_rows(label: str, res: dict) -> list:
    """The margins table's rows of a loop (``verify.loop.stability_margins``): continuous and sampled.

    Parameters
    ----------
    label : str
        The loop (or axis) named in the rows.
    res : Mapping
        A loop's verdict or analysis.

    Returns
    -------
    list of list
        [loop, how, gain margin, phase margin (deg), gain crossover (rad/s), delay margin (ms)].
    """
    d = res["discrete"]
    mg = d.get("margins")
    if not mg:
        return []
    how = f"sampled at {d['loop_rate_hz']:g} Hz (ZOH, 1 delay" + (", rate filter)" if d.get("rate_filter") else ")")
    return [[label, "continuous", *_margin_cells(mg["continuous"])], [label, how, *_margin_cells(mg["sampled"])]]


MARGINS_HEADER = ["loop", "model", "gain margin", "phase margin (deg)", "gain crossover (rad/s)",
                  "delay margin (ms)"]
SUMMARY_HEADER = ["loop", "passive", "stable sampled", "phase margin (deg)", "gain margin (dB)",
                  "delay margin (samples)", "binding requirement", "verdict"]
_MARGIN_KEYS = {"phase_margin_deg": "requirements.min_phase_margin", "gain_margin_db": "requirements.min_gain_margin",
                "delay_margin_samples": "requirements.min_delay_margin"}


def _binding_text(checks: list) -> str:
    """The requirement with the least room (its share of the bound), or the one that fails by most."""
    if not checks:
        return "-"
    b = min(checks, key=lambda c: c["margin"])
    unit = "" if b["unit"] == "-" else f" {b['unit']}"
    return f"{b['name']} ({b['margin']:+.1%} of {b['sense']} {b['bound']:.4g}{unit})"


def _against(value: float, checks: list, key: str) -> str:
    """A margin's value with its requirement (``>= bound``) beside it."""
    c = next((c for c in checks if c["key"] == key), None)
    text = f"{value:.3g}"
    return text if c is None else f"{text} (>= {c['bound']:g})" + ("" if c["ok"] else " FAILS")


def summary_table(subsystems: dict) -> tuple[list, list]:
    """The report's one-screen summary: per loop (the attitude per axis), passive, stable as sampled, the
    sampled phase, gain and delay margins each against its requirement (``[requirements]``), the requirement
    with least room (``verify.requirements``: its margin as a share of its bound), the verdict.

    Parameters
    ----------
    subsystems : dict
        ``verify_all``'s result.

    Returns
    -------
    (list of list, list of bool)
        The rows and each row's verdict.
    """
    loops = []
    for name in ("uav", "attitude", "manipulator", "gripper"):
        r = subsystems.get(name)
        if r is None:
            continue
        checks = [c if isinstance(c, dict) else c.as_dict() for c in r.get("requirements", [])]
        if name == "attitude":
            loops += [(f"attitude {ax}", a, r["verdict"], checks) for ax, a in r["axes"].items()]
        else:
            loops.append(({"uav": "UAV position"}.get(name, name), r, r["verdict"], checks))
    rows, ok = [], []
    for label, r, verdict, checks in loops:
        d = r["discrete"]
        m = (d.get("margins") or {}).get("sampled")
        ofp = r["ofp_index"]
        cells = [label, "yes" if ofp is not None and ofp > 0 else "no",
                 f"yes (radius {d['spectral_radius']:.3f})" if d["spectral_radius"] < 1 else
                 f"no (radius {d['spectral_radius']:.3f})"]
        if m:
            cells += [_against(m[k], checks, key) for k, key in _MARGIN_KEYS.items()] + [_binding_text(checks)]
        else:
            cells += ["-", "-", "-", "-"]
        rows.append(cells + [verdict.upper()])
        ok.append(verdict == "pass")
    return rows, ok


def port_text(res: dict, unit: str) -> str:
    """What the sampled port's passivity (``verify.loop.port_passivity``) means, in one paragraph.

    Parameters
    ----------
    res : Mapping
        A loop's verdict or analysis.
    unit : str
        Its OFP unit (N*s/m or N*m*s/rad).

    Returns
    -------
    str
        Markdown.
    """
    d = res["discrete"]
    p = d.get("port")
    if not p:
        return "The sampled loop is unstable: its port has no passivity indices."
    T = d["sample_time_s"]
    t_max = p["max_passive_sample_time_s"]
    text = (f"Sampled port (the force held over a {1e3 * T:g} ms sample in, the mean velocity over it out, so that "
            f"their product is the work done): OFP index {p['ofp']:.4g} {unit}, IFP index {p['ifp']:.3g}; "
            f"{p['ofp_small_T']:.4g} {unit} at T / 100. ")
    if p["ofp"] < 0:
        text += (f"The sampled spring-damper law is not passive on its own: the port needs {-p['ofp']:.4g} {unit} of "
                 f"physical damping (joint friction, the motor's) to be passive at this rate. ")
    text += (f"With the physical damping stated ({p['port_damping']:.4g} {unit}, verify.port_damping_share of D) "
             + ("it is passive at no sample time (Colgate and Schenkel 1997: a sampled virtual spring-damper needs "
                "physical damping)." if t_max is None else
                f"it is passive up to T = {1e3 * t_max:.4g} ms ({t_max / T:.3g} x the implementation's)."))
    return text


def separation_row(sep: dict) -> tuple:
    """A criteria row of a time-scale separation (``verify.loop.separation``).

    Parameters
    ----------
    sep : dict
        ``verify.loop.separation``'s result.

    Returns
    -------
    tuple
        (criterion, value, limit, ok).
    """
    return (f"{sep['faster']} / {sep['slower']} natural frequency",
            f"{sep['ratio']:.3g} ({sep['faster_rad_s']:.3g} / {sep['slower_rad_s']:.3g} rad/s; lag "
            f"{sep['phase_lag_deg']:.0f} deg at {sep['slower_rad_s']:.3g} rad/s)",
            f">= {sep['required']:g} ({sep['parameter']})", sep["ok"])


def requirement_row(c: dict) -> tuple:
    """A requirement's row in a criteria table: the requirement and its key, the value (where it was found),
    the bound, met.

    Parameters
    ----------
    c : dict
        ``verify.requirements.Check.as_dict``.

    Returns
    -------
    tuple
        (criterion, value, limit, ok).
    """
    where = f" ({c['where']})" if c["where"] else ""
    unit = "" if c["unit"] == "-" else f" {c['unit']}"
    return (f"requirement: {c['name']} (`{c['key']}`)", f"{c['value']:.4g}{unit}{where}",
            f"{c['sense']} {c['bound']:.4g}{unit}", bool(c["ok"]))


def criteria(name: str, res: dict) -> list:
    """A subsystem's criteria rows, as the report's tables list them.

    Parameters
    ----------
    name : str
        ``uav``, ``attitude``, ``manipulator``, ``gripper`` or ``preflight``.
    res : Mapping
        Its verdict.

    Returns
    -------
    list of tuple
        (criterion, value, limit, ok).
    """
    if name == "preflight":
        rows = [(c["check"], "accepted" if c["passed"] else c["refusal"], "accepted", c["passed"])
                for c in res["checks"]]
        fit = res.get("fit")
        if fit:
            b, t = fit["budget"], fit["tick"]
            rows = [(f"fit: the flight firmware's worst tick in simavr ({t['traffic']})",
                     f"{t['worst_cycles']:,} cycles ({t['load']:.1%} of the period)",
                     f"<= {b['flight_firmware_tick_cycles']:,.0f}", ok)
                    if c == "fit" else (c, v, lim, ok) for c, v, lim, ok in rows]
            rows += [("fit: the flight firmware's flash and static SRAM",
                      f"{fit['flash_bytes']:,} B; {fit['sram_bytes']:,} B",
                      f"<= {b['flight_firmware_flash_bytes']:,} B; <= {b['flight_firmware_sram_bytes']:,} B",
                      fit["flash_bytes"] <= b["flight_firmware_flash_bytes"]
                      and fit["sram_bytes"] <= b["flight_firmware_sram_bytes"])]
        return rows
    reqs = [requirement_row(c if isinstance(c, dict) else c.as_dict()) for c in res.get("requirements", [])]
    if name == "attitude":
        rows = []
        for axis, a in res["axes"].items():
            rows += [(f"{axis}: {c}", v, lim, ok) for c, v, lim, ok in loop_criteria(a, "N*m*s/rad")]
        return rows + reqs
    rows = loop_criteria(res, "N*s/m") + reqs
    gr = res.get("gain_range")
    if gr:
        rows.append((f"the gains the firmware accepts ({gr['factors'][0]:g}x to {gr['factors'][1]:g}x the design, "
                     f"{gr['points']} points): worst sampled spectral radius; passive at the corners",
                     f"{gr['max_spectral_radius']:.5f}; {'yes' if gr['corners_passive'] else 'no'}", "< 1; yes",
                     gr["stable"] and gr["corners_passive"]))
    if name == "manipulator":
        ws = res["workspace_sweep"]
        rows.insert(0, ("closed loop from the controller reduces to (13)", str(res["closed_loop_derived"]), "true",
                        bool(res["closed_loop_derived"])))
        rows.append(("workspace: linearised nonlinear loop vs design", f"{ws['max_pole_deviation_rel']:.2e}", "<= 1e-6",
                     ws["max_pole_deviation_rel"] <= 1e-6))
        mr = res.get("multirate")
        if mr:
            rows.append((f"the multi-rate law as the firmware runs it (the kinematic core at "
                         f"{mr['kinematics_rate_hz']:g} Hz, taken {mr['core_ticks']} samples after its sample; "
                         f"{mr['n_points']} setpoints of the box, the designed gains and the range's corners): worst "
                         f"spectral radius a sample (the single-rate law's "
                         f"{mr['max_spectral_radius_single_rate']:.5f})",
                         f"{mr['max_spectral_radius']:.5f}", "< 1", bool(mr["stable"])))
        worst = max(res["payload_sweep"], key=lambda r: r["spectral_radius"])
        rows.append((f"payload sweep to {res['payload_sweep'][-1]['payload_kg']:.3g} kg: worst spectral radius",
                     f"{worst['spectral_radius']:.5f}", "< 1", worst["spectral_radius"] < 1))
    if name == "uav":
        for sep in res["attitude"]["separations"]:
            rows.append(separation_row(sep))
        for s, h in res["hover"].items():
            rows.append((f"hover thrust in {STATE_LABEL[s]} = weight", f"{h['thrust_N']:.4g} N",
                         f"{h['weight_N']:.4g} N", h["relative_error"] < 1e-9))
            lo, hi = min(h["trim_rotor_N"]), max(h["trim_rotor_N"])
            limits = (min(h["rotor_limits_N"][0]), max(h["rotor_limits_N"][1]))
            rows.append((f"hover trim in {STATE_LABEL[s]} (stack at home): rotor thrusts", f"{lo:.3g} .. {hi:.3g} N",
                         f"within [{limits[0]:g}, {limits[1]:g}] N (rotor {h['tightest_rotor']}: "
                         f"{h['trim_margin_N']:.3g} N inside)", h["within_rotor_limits"]))
        for s, c in res["cascade"].items():
            rows.append((f"UAV + manipulator cascade in {STATE_LABEL[s]}",
                         f"max Re {c['max_real_pole']:.3g} 1/s; nonlinear "
                         f"{c['coupled_nonlinear']['max_real_pole']:.3g} 1/s",
                         "< 0", c["stable"] and c["coupled_nonlinear"]["stable"]))
    if name == "gripper":
        rows.append(separation_row(res["separation"]))
        g = res["grasp"]
        rows.append(("default grasp is force closure", f"rank G {g['G_rank']}, margin {g['internal_force_margin']:.3g}",
                     "rank 6, margin > 0", bool(g["force_closure"])))
        rows.append(("largest pull the grasp holds", f"{g['max_pull_N']:.3g} N",
                     f">= release force {g['release_force_N']:g} N",
                     g["max_pull_N"] >= g["release_force_N"]))
        fr = res.get("friction")
        if fr:
            rows.append(("contact friction dissipates: f_t . v_t - d/dt(sigma_0 z . z / 2)",
                         f"least {fr['min_dissipation_W']:.3g} W over {fr['states']:,} states", ">= 0",
                         fr["dissipative"]))
    return rows


def _sweep_plot(loops: dict) -> bytes:
    """Spectral radius of every sampled loop against its sample time, the implementation rate marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4))
    # loops with one curve (the attitude's roll and pitch under its yaw): each its own dash, the first widest
    dashes = ["-", "--", ":", "-."]
    for k, (label, d) in enumerate(loops.items()):
        sw = d["sweep"]
        ax.semilogx(np.asarray(sw["sample_time_s"]) * 1e3, sw["spectral_radius"], color=f"C{k}", label=label,
                    ls=dashes[k % len(dashes)], lw=max(0.8, 2.6 - 0.3 * k))
        ax.plot(d["sample_time_s"] * 1e3, d["spectral_radius"], "o", color=f"C{k}", ms=max(3, 8 - k))
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set(xlabel="sample time (ms)", ylabel="spectral radius (ZOH, 1 delay)",
           title="sampled loops: stable below 1; dots at the implementation rates")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    png = fig_png(fig)
    plt.close(fig)
    return png


def _workspace_plot(ws: dict) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = ws["points"]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4))
    ax[0].semilogy([r["condition_J"] for r in pts], [max(r["pole_deviation_rel"], 1e-17) for r in pts], "o", ms=4)
    ax[0].axhline(1e-6, color="C3", ls="--", lw=1, label="limit 1e-6")
    ax[0].set(xlabel="condition number of J", ylabel="pole deviation (relative)",
              title="workspace: nonlinear loop linearised")
    ax[0].legend(fontsize=8)
    ax[0].grid(alpha=0.3)
    ax[1].plot([r["p_ref_m"][2] * 1e3 for r in pts], [r["hold_torque_max_Nm"] for r in pts], "o", ms=4)
    ax[1].set(xlabel="setpoint z_m (mm)", ylabel="largest holding torque (N*m)", title="torque to hold the payload")
    ax[1].grid(alpha=0.3)
    png = fig_png(fig)
    plt.close(fig)
    return png


def _cascade_plot(cascade: dict) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    # the states' poles may coincide: each its own marker and size, the largest first, so that none hides
    styles = [("o", 12, "none"), ("x", 8, None), ("+", 6, None)]
    for k, (s, c) in enumerate(cascade.items()):
        p = np.asarray(c["poles"], complex)
        marker, ms, mfc = styles[k % len(styles)]
        ax.plot(p.real, p.imag, marker, ms=ms, mew=1.5, mfc=mfc, color=f"C{k}", label=STATE_LABEL[s])
    ax.axvline(0, color="k", lw=0.8)
    ax.set(xlabel="Re (1/s)", ylabel="Im (rad/s)", title="UAV + manipulator cascade poles per hybrid state")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    png = fig_png(fig)
    plt.close(fig)
    return png


def _loop_section(doc: Document, name: str, res: dict, m_label: str, gains: str | None = None):
    """Heading with the verdict, the closed loop, the storage function and its identity, and (for a
    single loop) the designed gains, poles and the criteria table."""
    doc.h(2, f"{TITLES[name]}: verdict **{res['verdict'].upper()}**")
    doc.p(f"Closed loop: `{res['closed_loop']}` with {m_label}, designed from w = "
          f"{res['natural_frequency_rad_s']:g} rad/s, z = {res['damping_ratio_design']:g}.")
    doc.p("Storage function V = T + P and the identity SymPy proves along the closed loop "
          f"(proven: {res['storage_identity_proven']}):")
    doc.math("V = " + res["storage_function"])
    doc.math(IDENTITY[name])
    if gains is None:
        return
    doc.p(f"**{gains}**. Poles: {_poles(res['poles'])} (natural frequency {res['natural_frequency']:.4g} rad/s, "
          f"damping ratio {res['damping_ratio']:.4g}, bandwidth {res['bandwidth_rad_s']:.4g} rad/s). "
          f"OFP index {res['ofp_index']:.6g} N*s/m. Lemma 6.7 (Khalil): {res['lemma_6_7']}.")
    rows = criteria(name, res)
    doc.table(["criterion", "value", "limit", "result"], [[c, v, lim, _ok(ok)] for c, v, lim, ok in rows],
              [ok for *_, ok in rows])
    doc.p("Stability margins of one axis (python-control's `stability_margins`, the loop broken at the plant's "
          "input; the delay margin is the extra delay the loop tolerates):")
    doc.table(MARGINS_HEADER, margins_rows({"uav": "UAV position"}.get(name, name), res))
    doc.p(port_text(res, "N*s/m"))


LOOP_NAMES = {"uav": "UAV position", "man": "manipulator", "grip": "gripper", "fric": "contacts' friction"}


def _trajectory_section(doc: Document, tr: dict):
    """The mission's storage check along its trajectory: per loop the largest excess and what explains it."""
    doc.h(2, "Along the mission's trajectory")
    if tr.get("error"):
        doc.p(f"The mission `{tr['mission']}` could not be flown with these parameters: {tr['error']}.")
        return
    doc.p(f"The mission `{tr['mission']}` flown by the compiled simulation: each loop's storage V against the work "
          "supplied at its port W (and the setpoint's jumps), V(t) - V(0) - (W(t) - W(0)) <= 0 for a passive "
          "loop; for the contacts' friction the bristles' energy against the work the friction took."
          + (f" The run diverged ({tr['diverged']}): the check covers it up to there." if tr.get("diverged") else ""))
    rows = [[LOOP_NAMES[k], f"{v['max_excess_J']:.3g}", f"{v['at_s']:.3f}", f"{v['dissipated_J']:.3g}",
             v["explanation"]] for k, v in tr["loops"].items()]
    doc.table(["loop", "largest excess (J)", "at (s)", "dissipated (J)", "explanation"], rows)
    if tr.get("storage_png"):
        doc.fig("trajectory_storage.png", tr["storage_png"], "storage functions along the mission")


def provenance() -> dict:
    """Where a report comes from: the date (UTC), the package's version, the git commit of the checkout it
    runs from (with ``+changes`` when the tree differs from it; none outside a checkout) and the command line.

    Returns
    -------
    dict
        ``date``, ``version``, ``commit`` (or None), ``command``.
    """
    import datetime
    import shlex
    import subprocess
    import sys
    from pathlib import Path

    from .. import __version__

    root = Path(__file__).resolve().parents[2]
    commit = None
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode == 0:
            dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                   capture_output=True, text=True, timeout=10).stdout.strip()
            commit = head.stdout.strip() + ("+changes" if dirty else "")
    except (OSError, subprocess.SubprocessError):     # no git here: no commit to name
        commit = None
    argv = [Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "python"] + sys.argv[1:]
    return {"date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
            "version": __version__, "commit": commit, "command": shlex.join(argv)}


def build_document(params, subsystems: dict, manifest_hash: str | None,
                   title: str = "Passivity check report", trajectory: dict | None = None) -> Document:
    """The report's content, one structure for its Markdown and HTML renderings.

    Parameters
    ----------
    params : Params
        The parameter set.
    subsystems : dict
        ``verify_all``'s result.
    manifest_hash : str or None
        The input hash of ``generated/MANIFEST.json`` the report belongs to.
    title : str
        The report's title.
    trajectory : dict, optional
        The mission's storage check along its trajectory (``sim.output.storage_check``'s result, with
        ``mission``, ``storage_png``), a section of its own.

    Returns
    -------
    Document
        Headings, paragraphs, tables and the figures (PNG bytes).
    """
    doc = Document()
    verdict = all(r["verdict"] == "pass" for r in subsystems.values())
    doc.h(1, f"flyinghand_sym {title}")
    pv = provenance()
    doc.p(f"Made {pv['date']} by flyinghand_sym {pv['version']}"
          + (f" (commit `{pv['commit']}`)" if pv["commit"] else " (not from a git checkout)")
          + f" with `{pv['command']}`.")
    doc.p(f"Parameters: `{params.source}` (digest `{params.digest()[:16]}`); generated-code manifest input hash: "
          f"`{(manifest_hash or 'none')[:16]}`. Overall verdict: **{'PASS' if verdict else 'FAIL'}**.")
    summary_rows, summary_ok = summary_table(subsystems)
    if summary_rows:
        doc.h(2, "Summary")
        doc.p("Per loop, what a control engineer scans first: passive (the OFP index of its port), stable as it "
              "is sampled, its sampled margins (python-control's, the loop broken at the plant's input) and the "
              "one with least room, then the verdict. The details follow.")
        doc.table(SUMMARY_HEADER, summary_rows, summary_ok)
    rows, status = [], []
    for name, res in subsystems.items():
        for c, v, lim, ok in criteria(name, res):
            rows.append([name, c, v, lim, _ok(ok)])
            status.append(ok)
    doc.h(2, "Verdicts")
    doc.table(["subsystem", "criterion", "value", "limit", "result"], rows, status)
    failing = [f"{k}: {r}" for k, res in subsystems.items() for r in res["reasons"]]
    doc.p("Failing criteria: " + ("; ".join(failing) if failing else "none") + ".")
    doc.p(f"The note on the IFP index: an IFP index shown as 0 within the solver's tolerance is exact: "
          f"{IFP_ZERO_REASON}.")

    sweeps = {}
    if "uav" in subsystems:
        r = subsystems["uav"]
        _loop_section(doc, "uav", r, f"the design mass m = {r['mass_kg']:.4g} kg (the UAV with the stack it carries, "
                      "the geometric mean over the states)",
                      f"K = {r['stiffness']:.6g} N/m, D = {r['damping']:.6g} N*s/m per axis")
        doc.h(3, "Per hybrid state")
        doc.table(["state", "carried mass (kg)", "hover thrust (N)", "cascade max Re (1/s)",
                   "nonlinear coupled max Re (1/s)"],
                  [[STATE_LABEL[s], f"{r['cascade'][s]['payload_kg'] + params.manipulator.mass:.3g}",
                    f"{r['hover'][s]['thrust_N']:.4g}", f"{r['cascade'][s]['max_real_pole']:.4g}",
                    f"{r['cascade'][s]['coupled_nonlinear']['max_real_pole']:.4g}"] for s in r["cascade"]])
        for k, png in loop_plots(r, "uav").items():
            doc.fig(k, png, k.replace("uav_", "UAV ").replace(".png", ""))
        doc.fig("uav_cascade.png", _cascade_plot(r["cascade"]), "cascade poles per state")
        sweeps[f"UAV position ({r['discrete']['loop_rate_hz']:g} Hz)"] = r["discrete"]
    if "attitude" in subsystems:
        r = subsystems["attitude"]
        _loop_section(doc, "attitude", r,
                      "the principal inertias J = " + ", ".join(f"{j:g}" for j in r["inertia_kg_m2"])
                      + " kg*m^2")
        doc.p("K_R = " + ", ".join(f"{k:.4g}" for k in r["stiffness"]) + " N*m/rad, K_w = "
              + ", ".join(f"{k:.4g}" for k in r["damping"]) + " N*m*s/rad (roll, pitch, yaw).")
        doc.table(["axis", "poles", "w_n (rad/s)", "damping ratio", "bandwidth (rad/s)", "OFP (N*m*s/rad)",
                   f"spectral radius at {r['discrete']['loop_rate_hz']:g} Hz", "largest stable T (ms)", "Lemma 6.7"],
                  [[ax, _poles(a["poles"]), f"{a['natural_frequency']:.4g}", f"{a['damping_ratio']:.4g}",
                    f"{a['bandwidth_rad_s']:.4g}", f"{a['ofp_index']:.6g}", f"{a['discrete']['spectral_radius']:.5f}",
                    f"{1e3 * a['discrete']['max_stable_sample_time_s']:.4g}",
                    "asymptotically stable" if a["ofp_index"] and a["zero_state_observable"] else "not met"]
                   for ax, a in r["axes"].items()])
        doc.p("Stability margins per axis (python-control's `stability_margins`, the loop broken at the plant's "
              "input; the delay margin is the extra delay the loop tolerates):")
        doc.table(MARGINS_HEADER, [row for ax, a in r["axes"].items() for row in margins_rows(ax, a)])
        doc.p(" ".join(f"{ax}: " + port_text(a, "N*m*s/rad") for ax, a in r["axes"].items()))
        doc.h(3, "Per hybrid state")
        doc.p("The loop is the same in every state; what changes is the static moment of the carried masses, "
              "which the attitude loop cancels by feed-forward. Without it the loop would hold this error:")
        doc.table(["state", "static moment (N*m)", "pitch error without feed-forward (mrad)",
                   "UAV position shift without feed-forward (mm)"],
                  [[STATE_LABEL[s], f"{np.linalg.norm(v['static_moment_Nm']):.4g}",
                    f"{1e3 * np.max(np.abs(v['attitude_error_without_feedforward_rad'])):.4g}",
                    f"{1e3 * v['position_shift_without_feedforward_m']:.4g}"] for s, v in r["states"].items()])
        pitch = dict(r["axes"]["pitch"], mass_kg=r["inertia_kg_m2"][1], stiffness=r["stiffness"][1],
                     damping=r["damping"][1])
        for k, png in loop_plots(pitch, "attitude_pitch").items():
            doc.fig(k, png, k.replace(".png", "").replace("_", " "))
        for ax, a in r["axes"].items():
            sweeps[f"attitude {ax} ({a['discrete']['loop_rate_hz']:g} Hz)"] = a["discrete"]
    if "manipulator" in subsystems:
        r = subsystems["manipulator"]
        _loop_section(doc, "manipulator", r, f"the design mass m = {r['mass_kg']:.4g} kg at the effector (the "
                      "effector with the gripper and, grasped, the object: the geometric mean over the states)",
                      f"K = {r['stiffness']:.6g} N/m, D = {r['damping']:.6g} N*s/m per axis")
        doc.h(3, "Per hybrid state")
        doc.table(["state", "payload (kg)", "w_n (rad/s)", "damping ratio", "OFP (N*s/m)", "spectral radius",
                   "largest stable T (ms)"],
                  [[STATE_LABEL[s], f"{v['payload_kg']:.3g}", f"{v['natural_frequency']:.4g}",
                    f"{v['damping_ratio']:.4g}",
                    f"{v['ofp_index']:.6g}", f"{v['spectral_radius']:.5f}",
                    f"{1e3 * v['max_stable_sample_time_s']:.4g}"]
                   for s, v in r["states"].items()])
        for k, png in loop_plots(r, "manipulator").items():
            doc.fig(k, png, k.replace(".png", "").replace("_", " "))
        ws = r["workspace_sweep"]
        doc.p(f"Workspace sweep: {ws['n_points']} seeded setpoints, the nonlinear loop (generated controller + delta "
              f"forward dynamics) linearised at each; largest pole deviation from the design "
              f"{ws['max_pole_deviation_rel']:.2e}, condition number of J in [{ws['condition_J_range'][0]:.3g}, "
              f"{ws['condition_J_range'][1]:.3g}], points where holding the payload saturates a motor: "
              f"{ws['saturated_points']}.")
        doc.fig("manipulator_workspace.png", _workspace_plot(ws), "workspace sweep")
        mr = r.get("multirate")
        if mr:
            doc.p(f"The law as the flight firmware runs it is multi-rate: its kinematic core (the FK p_k, the Jacobian "
                  f"J_k and the feed-forward, `fh_manipulator_kinematics`) at {mr['kinematics_rate_hz']:g} Hz in the "
                  f"background, taken {mr['core_ticks']} samples after the sample it was computed from, and the "
                  f"impedance law on it (`fh_manipulator_impedance`: p = p_k + J_k (theta - theta_k), p' = J_k theta', "
                  f"tau = J_k^T f) every sample at {mr['loop_rate_hz']:g} Hz. The joint-space loop (the delta's "
                  f"forward "
                  f"dynamics, ZOH, the readings a sample late, the filtered rates, the core's hand-over) is periodic "
                  f"over the core's {mr['core_ticks']} samples; lifted over that period at {mr['n_points']} seeded "
                  f"setpoints of the setpoint box, at the designed gains and the corners of "
                  f"{mr['gain_factors'][0]:g}x to {mr['gain_factors'][1]:g}x, its worst spectral radius a sample is "
                  f"{mr['max_spectral_radius']:.5f}, against {mr['max_spectral_radius_single_rate']:.5f} for the "
                  f"single-rate law in the same model (largest difference {mr['max_difference']:.2e}).")
        sweeps[f"manipulator ({r['discrete']['loop_rate_hz']:g} Hz)"] = r["discrete"]
    if "gripper" in subsystems:
        r = subsystems["gripper"]
        _loop_section(doc, "gripper", r, f"m_h = {r['mass_kg']:g} kg (motor and spool at the tendon)",
                      f"K_h = {r['stiffness']:.6g} N/m, D_h = {r['damping']:.6g} N*s/m")
        doc.h(3, "Per hybrid state")
        doc.table(["state", "tendon feed-forward T_FF (N)", "OFP (N*s/m)", "spectral radius", "largest stable T (ms)"],
                  [[STATE_LABEL[s], f"{v['feed_forward_tension_N']:.4g}", f"{v['ofp_index']:.6g}",
                    f"{v['discrete']['spectral_radius']:.5f}", f"{1e3 * v['discrete']['max_stable_sample_time_s']:.4g}"]
                   for s, v in r["states"].items()])
        for k, png in loop_plots(r, "gripper").items():
            doc.fig(k, png, k.replace(".png", "").replace("_", " "))
        sweeps[f"gripper ({r['discrete']['loop_rate_hz']:g} Hz)"] = r["discrete"]
    if sweeps:
        doc.h(2, "Sampled loops and the cascade's time scales")
        rows = []
        for name in ("attitude", "uav", "manipulator", "gripper"):
            r = subsystems.get(name)
            if r is None:
                continue
            wn = r["natural_frequency_rad_s"]
            rate = r["discrete"]["loop_rate_hz"]
            rows.append([name, f"{wn:g}", f"{rate:g}", f"{2 * np.pi * rate / wn:.3g}"])
        doc.table(["loop", "natural frequency (rad/s)", "rate (Hz)", "samples per radian of the loop (2 pi f / w_n)"],
                  rows)
        if "uav" in subsystems:
            seps = list(subsystems["uav"]["attitude"]["separations"])
            if "gripper" in subsystems:
                seps.append(subsystems["gripper"]["separation"])
            doc.p("Time-scale separations, each against its requirement (a parameter of `[requirements]`, with its "
                  "reason):")
            doc.table(["faster loop", "slower loop", "ratio", "required", "lag of the faster loop at the slower's "
                       "frequency", "reason"],
                      [[s_["faster"], s_["slower"], f"{s_['ratio']:.3g}", f">= {s_['required']:g} ({s_['parameter']})",
                        f"{s_['phase_lag_deg']:.0f} deg", s_["reason"]] for s_ in seps])
        doc.fig("sample_time_sweep.png", _sweep_plot(sweeps), "sample-time sweep of every loop")
    if trajectory:
        _trajectory_section(doc, trajectory)
    return doc


def _markdown_table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def to_markdown(doc: Document, prefix: str = "") -> str:
    """The document as Markdown, its figures referred to by file name.

    Parameters
    ----------
    doc : Document
        ``build_document``'s result.
    prefix : str
        The figures' file-name prefix.

    Returns
    -------
    str
        Markdown.
    """
    parts = []
    for kind, x in doc.blocks:
        if kind == "h":
            parts.append("#" * x[0] + " " + x[1])
        elif kind == "p":
            parts.append(x)
        elif kind == "math":
            parts.append(f"$$ {x} $$")
        elif kind == "table":
            parts.append(_markdown_table(x[0], x[1]))
        elif kind == "fig":
            parts.append(f"![{x[1]}]({prefix}{x[0]})")
    return "\n\n".join(parts) + "\n"


def _math_png(tex: str) -> bytes | None:
    """The formula rendered with matplotlib's mathtext (None if mathtext cannot parse it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # mathtext has no \left/\right: plain parentheses read the same here
    t = tex.replace(r"\left(", "(").replace(r"\right)", ")")
    try:
        fig = plt.figure(figsize=(0.01, 0.01))
        fig.text(0, 0, f"${t}$", fontsize=13)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=130, bbox_inches="tight", pad_inches=0.05)
        plt.close(fig)
        return buf.getvalue()
    except (ValueError, RuntimeError):
        plt.close("all")
        return None


def _inline(text: str) -> str:
    """**bold** and `code` of the Markdown paragraphs, escaped for HTML."""
    import re

    t = html.escape(text)
    t = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", t)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", t)


CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:0.8em 0;font-size:0.9em}
td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}
th{background:#f2f2f2}tr.pass td:last-child{color:#176b2c;font-weight:600}tr.fail td{background:#fde2e1}
tr.fail td:last-child{color:#b00020;font-weight:700}img{max-width:100%}figure{margin:1em 0}
figcaption{font-size:0.85em;color:#555}.math{margin:0.6em 0}.math code{font-size:0.8em;color:#555;display:block}"""


def to_html(doc: Document) -> str:
    """The document as one self-contained HTML page (figures inlined as data URIs).

    Parameters
    ----------
    doc : Document
        ``build_document``'s result.

    Returns
    -------
    str
        HTML.
    """
    out = ["<!DOCTYPE html>", "<html><head><meta charset='utf-8'>",
           "<title>flyinghand_sym passivity check report</title>",
           f"<style>{CSS}</style></head><body>"]
    for kind, x in doc.blocks:
        if kind == "h":
            out.append(f"<h{x[0]}>{_inline(x[1])}</h{x[0]}>")
        elif kind == "p":
            out.append(f"<p>{_inline(x)}</p>")
        elif kind == "math":
            png = _math_png(x)
            img = (f"<img alt='{html.escape(x)}' src='data:image/png;base64,{base64.b64encode(png).decode()}'>"
                   if png else "")
            out.append(f"<div class='math'>{img}<code>{html.escape(x)}</code></div>")
        elif kind == "table":
            header, rows, status = x
            out.append("<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>")
            for k, r in enumerate(rows):
                cls = "" if status is None else (" class='pass'" if status[k] else " class='fail'")
                out.append(f"<tr{cls}>" + "".join(f"<td>{_inline(str(c))}</td>" for c in r) + "</tr>")
            out.append("</table>")
        elif kind == "fig":
            data = base64.b64encode(doc.figures[x[0]]).decode()
            out.append(f"<figure><img alt='{html.escape(x[1])}' src='data:image/png;base64,{data}'>"
                       f"<figcaption>{html.escape(x[1])}</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


