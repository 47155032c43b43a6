"""Verification results as JSON (machine-checked) and a Markdown report with plots (people read)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from .. import __version__
from ..fileio import write_atomic
from ..params import Params
from . import linear


def jsonable(x):
    """NumPy / complex values to JSON: complex as [re, im], arrays as lists, floats as floats."""
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [jsonable(v) for v in x.tolist()]
    if isinstance(x, (complex, np.complexfloating)):
        return [float(np.real(x)), float(np.imag(x))]
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if np.isfinite(v) else str(v)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def results_document(params: Params, subsystems: dict, manifest_hash: str | None) -> dict:
    return {
        "generator": f"flyinghand_sym {__version__} (flyinghand verify)",
        "params": params.source,
        "params_digest": params.digest(),
        "generated_manifest_input_hash": manifest_hash,
        "verdict": "pass" if all(s["verdict"] == "pass" for s in subsystems.values()) else "fail",
        "subsystems": jsonable(subsystems),
    }


def _fig_png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def loop_plots(res: dict, name: str) -> dict[str, bytes]:
    """Pole map, admittance Bode with the passive-port phase bound, step response (and the payload sweep
    when ``res`` has one) of a loop (13); files named ``<name>_*.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m, K, D = res["mass_kg"], res["stiffness"], res["damping"]
    T = res["discrete"]["sample_time_s"]
    sys1 = linear.loop_ss(m, [K], [D])
    out = {}

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.8))
    p = np.asarray(res["poles"], complex)
    ax[0].plot(p.real, p.imag, "x", ms=9, mew=2)
    ax[0].axvline(0, color="k", lw=0.8)
    ax[0].set(xlabel="Re (1/s)", ylabel="Im (rad/s)", title="continuous poles of (13)")
    ax[0].grid(alpha=0.3)
    zd = np.asarray(res["discrete"]["poles"], complex)
    t = np.linspace(0, 2 * np.pi, 400)
    ax[1].plot(np.cos(t), np.sin(t), "k", lw=0.8)
    ax[1].plot(zd.real, zd.imag, "x", ms=9, mew=2, color="C3")
    ax[1].set_aspect("equal")
    ax[1].set(xlabel="Re", ylabel="Im",
              title=f"sampled at {1 / T:g} Hz, ZOH + 1 delay\nspectral radius {res['discrete']['spectral_radius']:.4f}")
    ax[1].grid(alpha=0.3)
    out[f"{name}_poles.png"] = _fig_png(fig)
    plt.close(fig)

    w = np.logspace(-1, 4, 600)
    resp = sys1(1j * w)
    G = np.asarray(resp).reshape(-1)
    fig, ax = plt.subplots(2, 1, figsize=(7, 5.2), sharex=True)
    ax[0].loglog(w, np.abs(G))
    ax[0].axhline(1 / D, color="C2", ls="--", lw=1, label=f"1/D = {1 / D:.3g} m/(N s) (OFP bound on |Y|)")
    ax[0].set(ylabel="|p'/d| (m/(N s))", title="admittance d -> p' of one axis")
    ax[0].legend(fontsize=8)
    ax[0].grid(alpha=0.3, which="both")
    ax[1].semilogx(w, np.degrees(np.angle(G)))
    for b in (90, -90):
        ax[1].axhline(b, color="C3", ls="--", lw=1)
    ax[1].set(xlabel="frequency (rad/s)", ylabel="phase (deg)", ylim=(-100, 100))
    ax[1].text(w[0], 92, "passive port: |phase| <= 90 deg", color="C3", fontsize=8, va="bottom")
    ax[1].grid(alpha=0.3, which="both")
    out[f"{name}_bode.png"] = _fig_png(fig)
    plt.close(fig)

    import control as ct

    pos = ct.ss(sys1.A, sys1.B, np.array([[1.0, 0.0]]), 0)
    # about four periods of the loop, and at least 40 samples of the sampled one
    tt = np.linspace(0, max(8 / res["natural_frequency"] * 2 * np.pi / 2, 40 * T), 600)
    _, y = ct.step_response(pos, T=tt)
    sd = linear.sampled_loop(m, [K], [D], T, delay=1)
    ka = np.arange(int(tt[-1] / T) + 1)
    sdp = ct.ss(sd.A, sd.B, np.array([[1.0, 0.0, 0.0]]), 0, T)
    _, yd = ct.step_response(sdp, T=ka * T)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(tt, np.asarray(y).reshape(-1) * 1000, label="continuous")
    ax.step(ka * T, np.asarray(yd).reshape(-1) * 1000, where="post", label=f"sampled {1 / T:g} Hz + 1 delay")
    ax.axhline(1000 / K, color="k", lw=0.8, ls=":", label=f"1 N / K = {1000 / K:.3g} mm")
    ax.set(xlabel="time (s)", ylabel="p - p* (mm) for a 1 N step of d",
           title=f"step of the external force d (K = {K:.4g} N/m, D = {D:.4g} N s/m)")
    ax.legend()
    ax.grid(alpha=0.3)
    out[f"{name}_step.png"] = _fig_png(fig)
    plt.close(fig)

    pay = res.get("payload_sweep")
    if not pay:
        return out
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4))
    x = [r["payload_kg"] for r in pay]
    ax[0].plot(x, [r["damping_ratio"] for r in pay], "o-")
    ax[0].set(xlabel="payload (kg)", ylabel="damping ratio (-)", title="payload sweep")
    ax[0].grid(alpha=0.3)
    ax[1].plot(x, [1e3 * r["max_stable_sample_time_s"] for r in pay], "o-", label="largest stable T")
    ax[1].axhline(1e3 * T, color="C3", ls="--", label=f"firmware T = {1e3 * T:g} ms")
    ax[1].set(xlabel="payload (kg)", ylabel="sample time (ms)")
    ax[1].legend(fontsize=8)
    ax[1].grid(alpha=0.3)
    out[f"{name}_payload.png"] = _fig_png(fig)
    plt.close(fig)
    return out


def write_verification(params: Params, subsystems: dict, json_path: Path, manifest_hash: str | None) -> list[Path]:
    """Write the JSON to ``json_path`` and ``<stem>.md`` + PNGs next to it. Returns the written paths."""
    doc = results_document(params, subsystems, manifest_hash)
    json_path = Path(json_path)
    stem = json_path.with_suffix("")
    from .document import build_document, to_markdown

    report = build_document(params, subsystems, manifest_hash, "verification report")
    prefix = stem.name + "_"
    text = to_markdown(report, prefix)
    plots = report.figures
    written = []
    for name, data in plots.items():
        p = json_path.parent / f"{prefix}{name}"
        write_atomic(p, data)
        written.append(p)
    write_atomic(stem.with_suffix(".md"), text)
    write_atomic(json_path, json.dumps(doc, indent=2, sort_keys=True) + "\n")
    return written + [stem.with_suffix(".md"), json_path]


def write_report(params: Params, subsystems: dict, out: Path, manifest_hash: str | None) -> list[Path]:
    """The passivity check report in ``out``: report.html (self-contained), report.md with its PNGs and
    report.json (the verification results it was made from). Returns the written paths."""
    from .document import build_document, to_html, to_markdown

    out = Path(out)
    doc = results_document(params, subsystems, manifest_hash)
    report = build_document(params, subsystems, manifest_hash)
    files = {"report.html": to_html(report), "report.md": to_markdown(report),
             "report.json": json.dumps(doc, indent=2, sort_keys=True) + "\n", **report.figures}
    written = []
    for name, data in files.items():
        write_atomic(out / name, data)
        written.append(out / name)
    return written
