"""A campaign's report: JSON, Markdown and HTML with plots, from the recorded runs.

The success rate (the mission's goal reached: docked, grasped, detached, held to the end) with its 95 %
Wilson score interval (scipy's ``binomtest(...).proportion_ci(method="wilson")``), the success against each
varied key (per value for a choice or a grid, per quintile of the drawn values otherwise, each with its
interval), the empirical CDFs of the event times, the slip in the hand and the peak contact force, and the
failure types, each with the command that replays an example.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np

from ..extras import require
from ..fileio import write_atomic
from .spec import Campaign

ECDF_COLUMNS = (("docked_s", "dock (s)"), ("detached_s", "pull-off (s)"), ("slip_max_mm", "slip in the hand (mm)"),
                ("peak_contact_N", "peak contact force (N)"))


def wilson(k: int, n: int) -> tuple:
    """The 95 % Wilson score interval of k successes in n trials.

    Parameters
    ----------
    k, n : int
        Successes and trials (n >= 1).

    Returns
    -------
    (float, float)
        Low and high.
    """
    from scipy.stats import binomtest
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    return float(ci.low), float(ci.high)


def failure_kind(r: dict) -> str:
    """What kept a run from its goal: the run's failure, its divergence's cause, or the first goal step missed
    ('' for a run that reached the goal).

    Parameters
    ----------
    r : dict
        A run's row (``engine.COLUMNS``).

    Returns
    -------
    str
        The kind.
    """
    if r["status"] != "ok":
        return "failed: " + (r["failure"] or "").split(":")[0]
    if r["goal_reached"]:
        return ""
    if r["diverged"]:
        return "diverged: " + (r["divergence_cause"] or "other")
    for col, what in (("docked_s", "not docked"), ("grasped_s", "not grasped"), ("detached_s", "not detached")):
        if r[col] is None:
            return what
    return "dropped" if r["dropped_s"] is not None else "not held to the end"


# the outputs the sensitivity indices are computed for (each where every run of the design has it)
SENS_OUTPUTS = (("goal_reached", "goal reached (0/1)"), ("detached_s", "pull-off time (s)"),
                ("peak_contact_N", "peak contact force (N)"), ("slip_max_mm", "slip in the hand (mm)"))


def _num(x):
    return float(x) if x is not None and np.isfinite(x) else None


def sensitivity(c: Campaign, rows: list) -> dict | None:
    """Global sensitivity indices of a Morris or Sobol campaign (SALib): Morris's mu* (its 95 % bootstrap
    half-width) and sigma, or Sobol's first-order S1 and total ST (with theirs), per varied key, for each
    output of ``SENS_OUTPUTS`` every run has. None for a campaign of independent draws.

    Parameters
    ----------
    c : Campaign
        The campaign.
    rows : list of dict
        Its recorded runs (all of them: the indices need the whole design).

    Returns
    -------
    dict or None
        ``method``, ``outputs`` ({output: {key: indices}} or {output: {"note": ...}}) or a ``note``.
    """
    if c.sampling == "random":
        return None
    from .spec import design, salib_problem
    if len(rows) != c.runs:
        return {"method": c.sampling, "note": f"{len(rows)} of {c.runs} runs recorded: the indices need the whole "
                                              "design (run the campaign again to finish it)"}
    X, _ = design(c)
    prob = salib_problem(c)
    outs = {}
    for col, _label in SENS_OUTPUTS:
        y = [r[col] for r in rows]
        if any(v is None for v in y):
            outs[col] = {"note": f"not defined for {sum(v is None for v in y)} of the runs"}
            continue
        Y = np.asarray(y, float)
        if c.sampling == "morris":
            morris = require("SALib.analyze.morris", "global sensitivity analyses")
            res = morris.analyze(prob, X, Y, num_levels=4, seed=c.seed)
            outs[col] = {k: {"mu_star": _num(res["mu_star"][j]), "mu_star_conf": _num(res["mu_star_conf"][j]),
                             "sigma": _num(res["sigma"][j])} for j, k in enumerate(prob["names"])}
        else:
            sobol = require("SALib.analyze.sobol", "global sensitivity analyses")
            res = sobol.analyze(prob, Y, calc_second_order=True, seed=c.seed)
            outs[col] = {k: {"S1": _num(res["S1"][j]), "S1_conf": _num(res["S1_conf"][j]), "ST": _num(res["ST"][j]),
                             "ST_conf": _num(res["ST_conf"][j])} for j, k in enumerate(prob["names"])}
    return {"method": c.sampling, "outputs": outs}


def summarise(c: Campaign, rows: list, out: Path) -> dict:
    """The report's numbers.

    Parameters
    ----------
    c : Campaign
        The campaign.
    rows : list of dict
        Its recorded runs.
    out : Path
        Its folder (for the replay commands).

    Returns
    -------
    dict
        ``runs``, ``recorded``, ``success`` ({k, n, rate, wilson_95}), ``by_key``, ``failures``, ``ecdf``.
    """
    n = len(rows)
    ok = [bool(r["goal_reached"]) and r["status"] == "ok" for r in rows]
    k = int(sum(ok))
    success = {"k": k, "n": n, "rate": k / n if n else None, "wilson_95": list(wilson(k, n)) if n else None}
    by_key = {}
    for v in c.vary:
        x = np.array([r[f"v:{v.key}"] for r in rows], float)
        s = np.array(ok)
        if v.dist in ("choice", "grid"):
            groups = [(f"{val:g}", x == val) for val in v.args[0]]
        else:
            edges = np.quantile(x, np.linspace(0, 1, 6)) if n else np.array([])
            groups = []
            for j in range(len(edges) - 1):
                sel = (x >= edges[j]) & ((x < edges[j + 1]) if j < len(edges) - 2 else (x <= edges[j + 1]))
                groups.append((f"[{edges[j]:.4g}, {edges[j + 1]:.4g}]", sel))
        by_key[v.key] = [{"values": name, "n": int(sel.sum()), "k": int(s[sel].sum()),
                          "rate": float(s[sel].mean()) if sel.any() else None,
                          "wilson_95": list(wilson(int(s[sel].sum()), int(sel.sum()))) if sel.any() else None}
                         for name, sel in groups]
    kinds: dict = {}
    for r in rows:
        kind = failure_kind(r)
        if kind:
            e = kinds.setdefault(kind, {"count": 0, "example_run": r["run_id"],
                                        "replay": f"flyinghand campaign --replay {out} {r['run_id']}",
                                        "example_reason": r["failure"] or r["diverged"] or kind})
            e["count"] += 1
    ecdf = {col: sorted(float(r[col]) for r in rows if r[col] is not None) for col, _ in ECDF_COLUMNS}
    return {"campaign": c.source, "campaign_sha256": c.digest, "runs": c.runs, "recorded": n, "success": success,
            "by_key": by_key, "failures": dict(sorted(kinds.items(), key=lambda kv: -kv[1]["count"])), "ecdf": ecdf,
            "sensitivity": sensitivity(c, rows)}


def _plots(s: dict, out: Path) -> list:
    import io

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = []
    for key, groups in s["by_key"].items():
        fig, ax = plt.subplots(figsize=(6, 3.2))
        xs = np.arange(len(groups))
        rate = np.array([g["rate"] if g["rate"] is not None else np.nan for g in groups])
        lo = np.array([g["wilson_95"][0] if g["wilson_95"] else np.nan for g in groups])
        hi = np.array([g["wilson_95"][1] if g["wilson_95"] else np.nan for g in groups])
        ax.errorbar(xs, rate, yerr=[rate - lo, hi - rate], fmt="o", capsize=4)
        ax.set_xticks(xs, [g["values"] for g in groups], rotation=20, fontsize=7)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(key)
        ax.set_ylabel("goal reached (95 % Wilson)")
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        plt.close(fig)
        name = f"success_vs_{key.replace('.', '_')}.png"
        write_atomic(out / name, buf.getvalue())
        names.append(name)
    fig, axes = plt.subplots(1, len(ECDF_COLUMNS), figsize=(12, 3))
    for ax, (col, label) in zip(axes, ECDF_COLUMNS):
        v = s["ecdf"][col]
        if v:
            ax.step(v, np.arange(1, len(v) + 1) / len(v), where="post")
        ax.set_xlabel(label)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("fraction of runs")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_atomic(out / "ecdf.png", buf.getvalue())
    return names + ["ecdf.png"]


def _g(x) -> str:
    return "-" if x is None else f"{x:.3g}"


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def write_report(c: Campaign, rows: list, out: Path) -> list:
    """``report.json``, ``report.md``, ``report.html`` and the plots in ``out`` (each written atomically).

    Parameters
    ----------
    c : Campaign
        The campaign.
    rows : list of dict
        Its recorded runs.
    out : Path
        Its folder.

    Returns
    -------
    list of Path
        The files written.
    """
    s = summarise(c, rows, out)
    pngs = _plots(s, out)
    sc = s["success"]
    ci = sc["wilson_95"]
    head = (f"{sc['k']} of {sc['n']} runs reached the mission's goal: {_pct(sc['rate'])} "
            f"(95 % Wilson interval {_pct(ci[0]) if ci else '-'} to {_pct(ci[1]) if ci else '-'})")
    md = [f"# Campaign `{c.source}`", "", f"{s['recorded']} of {c.runs} runs recorded; campaign file SHA-256 "
          f"{c.digest[:12]}.", "", head + ".", "", "## Success against each varied key", ""]
    for key, groups in s["by_key"].items():
        md += [f"### `{key}`", "", "| values | runs | goal reached | 95 % Wilson |", "|---|---|---|---|"]
        md += [f"| {g['values']} | {g['n']} | {_pct(g['rate'])} | "
               f"{_pct(g['wilson_95'][0]) + ' to ' + _pct(g['wilson_95'][1]) if g['wilson_95'] else '-'} |"
               for g in groups]
        md += ["", f"![success against {key}](success_vs_{key.replace('.', '_')}.png)", ""]
    md += ["## Failure types", ""]
    if s["failures"]:
        md += ["| kind | runs | example | replay |", "|---|---|---|---|"]
        md += [f"| {k} | {v['count']} | run {v['example_run']}: {v['example_reason'][:120]} | `{v['replay']}` |"
               for k, v in s["failures"].items()]
    else:
        md.append("None: every recorded run reached the goal.")
    md += ["", "## Distributions", "", "![empirical CDFs](ecdf.png)", ""]
    sens = s["sensitivity"]
    if sens:
        name = {"morris": "Morris's elementary effects", "sobol": "Sobol's indices (Saltelli's scheme)"}
        md += [f"## Global sensitivity: {name[sens['method']]} (SALib)", "",
               ("mu* is the mean absolute elementary effect: the output's change, in its unit, over the key's "
                "whole range (a log-uniform key's in its logarithm); sigma their spread (interactions, "
                "nonlinearity)." if sens["method"] == "morris" else
                "S1 is the share of the output's variance the key explains alone, ST with all its interactions."),
               ""]
        if "note" in sens:
            md += [sens["note"] + ".", ""]
        for col, label in SENS_OUTPUTS:
            res = sens.get("outputs", {}).get(col)
            if res is None:
                continue
            md += [f"### {label}", ""]
            if "note" in res:
                md += [res["note"] + ".", ""]
                continue
            if sens["method"] == "morris":
                md += ["| key | mu* (95 % half-width) | sigma |", "|---|---|---|"]
                md += [f"| {k} | {_g(v['mu_star'])} ({_g(v['mu_star_conf'])}) | {_g(v['sigma'])} |"
                       for k, v in res.items()]
            else:
                md += ["| key | S1 (95 % half-width) | ST (95 % half-width) |", "|---|---|---|"]
                md += [f"| {k} | {_g(v['S1'])} ({_g(v['S1_conf'])}) | {_g(v['ST'])} ({_g(v['ST_conf'])}) |"
                       for k, v in res.items()]
            md.append("")
    body = []
    for line in md:
        if line.startswith("#"):
            lvl = len(line) - len(line.lstrip("#"))
            body.append(f"<h{lvl}>{html.escape(line.lstrip('#').strip())}</h{lvl}>")
        elif line.startswith("!["):
            src = line[line.index("(") + 1:-1]
            body.append(f'<p><img src="{html.escape(src)}" alt="{html.escape(src)}"></p>')
        elif line.startswith("|---"):
            continue
        elif line.startswith("|"):
            cells = [html.escape(x.strip().strip("`")) for x in line.strip("|").split("|")]
            body.append("<tr>" + "".join(f"<td>{x}</td>" for x in cells) + "</tr>")
        elif line:
            body.append(f"<p>{html.escape(line)}</p>")
    page, in_table = [], False
    for b in body:
        if b.startswith("<tr>") and not in_table:
            page.append("<table border='1' cellspacing='0' cellpadding='3'>")
            in_table = True
        if not b.startswith("<tr>") and in_table:
            page.append("</table>")
            in_table = False
        page.append(b)
    if in_table:
        page.append("</table>")
    doc = ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>flyinghand campaign</title></head><body>"
           + "\n".join(page) + "</body></html>\n")
    write_atomic(out / "report.json", json.dumps(s, indent=2, sort_keys=True) + "\n")
    write_atomic(out / "report.md", "\n".join(md) + "\n")
    write_atomic(out / "report.html", doc)
    return [out / "report.json", out / "report.md", out / "report.html"] + [out / p for p in pngs]
