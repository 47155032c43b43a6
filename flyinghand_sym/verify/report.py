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
    tt = np.linspace(0, 8 / res["natural_frequency"] * 2 * np.pi / 2, 600)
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


def _c(z) -> str:
    z = complex(*z) if isinstance(z, (list, tuple)) else complex(z)
    return f"{z.real:.4g} {'+' if z.imag >= 0 else '-'} {abs(z.imag):.4g}j"


def manipulator_markdown(res: dict) -> str:
    d = res["discrete"]
    ws = res["workspace_sweep"]
    poles = sorted({_c(p) for p in res["poles"]})
    ofp = "not output strictly passive" if res["ofp_index"] is None else f"{res['ofp_index']:.6g} N*s/m"
    ifp = "infeasible" if res["ifp_index"] is None else f"{res['ifp_index']:.3g} m/(N*s)"
    rows = [
        ("closed loop derived from the controller reduces to (13)", res["closed_loop_derived"], "true"),
        ("dV/dt = p'^T d - p'^T D p' (SymPy)", res["storage_identity_proven"], "true"),
        ("OFP index", ofp, f"> 0 (expected D = {res['ofp_expected']:.6g})"),
        ("IFP index", ifp, f">= -{res['ifp_tolerance']:g}"),
        ("zero-state observable", f"{res['zero_state_observable']} (rank {res['observability_rank']}/{res['n_states']})",
         "full rank"),
        ("largest real part of the poles", f"{max(complex(*p).real if isinstance(p, list) else p.real for p in res['poles']):.4g} 1/s", "< 0"),
        (f"spectral radius at {d['loop_rate_hz']:g} Hz (ZOH, 1 delay)", f"{d['spectral_radius']:.6f}", "< 1"),
        ("largest stable sample time", f"{1e3 * d['max_stable_sample_time_s']:.4g} ms "
         f"({d['sample_time_margin']:.3g} x the firmware's)", f"> {1e3 * d['sample_time_s']:g} ms"),
        ("workspace: linearised nonlinear loop vs design", f"{ws['max_pole_deviation_rel']:.2e} (relative)",
         "<= 1e-6"),
    ]
    table = "\n".join(f"| {a} | {b} | {c} |" for a, b, c in rows)
    pay = "\n".join(f"| {r['payload_kg']:.3g} | {r['natural_frequency_rad_s']:.4g} | {r['damping_ratio']:.4g} | "
                    f"{r['ofp_index'] if r['ofp_index'] is None else round(r['ofp_index'], 6)} | "
                    f"{r['spectral_radius']:.5f} | {1e3 * r['max_stable_sample_time_s']:.4g} |"
                    for r in res["payload_sweep"])
    reasons = "".join(f"\n- {r}" for r in res["reasons"]) or " none"
    return f"""## Manipulator (paper (8)-(10), (13)): verdict **{res['verdict'].upper()}**

Failing criteria:{reasons}

Closed loop: `{res['closed_loop']}` with m = {res['mass_kg']:g} kg (lumped at the effector),
designed from w = {res['natural_frequency_rad_s']:g} rad/s, z = {res['damping_ratio_design']:g}:
**K = {res['stiffness']:.6g} N/m, D = {res['damping']:.6g} N*s/m** per axis.

Storage function: $V = {res['storage_function']}$ ; {res['storage_identity']} (proven: {res['storage_identity_proven']}).

| criterion | value | limit |
|---|---|---|
{table}

Lemma 6.7 (Khalil): {res['lemma_6_7']}.

Poles: {', '.join(poles)} (natural frequency {res['natural_frequency']:.4g} rad/s, damping ratio {res['damping_ratio']:.4g}).

![poles](manipulator_poles.png)

![admittance](manipulator_bode.png)

![step](manipulator_step.png)

### Payload sweep (payload mass carried at the effector, its inertia not compensated)

| payload (kg) | w_n (rad/s) | damping ratio | OFP index (N*s/m) | spectral radius | largest stable T (ms) |
|---|---|---|---|---|---|
{pay}

![payload](manipulator_payload.png)

### Workspace sweep

{ws['n_points']} setpoints sampled from the workspace (seeded); at each, the nonlinear loop (generated
controller + delta forward dynamics, gravity on, gripper carried) linearised about its equilibrium.
Largest relative pole deviation from the design: {ws['max_pole_deviation_rel']:.2e}; condition number
of J in [{ws['condition_J_range'][0]:.3g}, {ws['condition_J_range'][1]:.3g}]; points where holding the
payload saturates a motor: {ws['saturated_points']}.
"""


def uav_markdown(res: dict) -> str:
    d, a = res["discrete"], res["attitude"]
    ofp = "not output strictly passive" if res["ofp_index"] is None else f"{res['ofp_index']:.6g} N*s/m"
    rows = [
        ("dV/dt = p'^T d - p'^T D p' (SymPy)", res["storage_identity_proven"], "true"),
        ("OFP index", ofp, f"> 0 (expected D = {res['ofp_expected']:.6g})"),
        ("IFP index", f"{res['ifp_index']:.3g}" if res["ifp_index"] is not None else "infeasible", ">= -1e-06"),
        ("zero-state observable", f"{res['zero_state_observable']} (rank {res['observability_rank']}/{res['n_states']})", "full rank"),
        (f"spectral radius at {d['loop_rate_hz']:g} Hz (ZOH, 1 delay)", f"{d['spectral_radius']:.6f}", "< 1"),
        ("largest stable sample time", f"{1e3 * d['max_stable_sample_time_s']:.4g} ms", f"> {1e3 * d['sample_time_s']:g} ms"),
        ("attitude / position natural frequency", f"{a['time_scale_ratio']:.3g}", f">= {a['time_scale_required']:g}"),
    ]
    for name, h in res["hover"].items():
        rows.append((f"hover thrust, {name}", f"{h['thrust_N']:.5g} N ({h['per_rotor_N']:.4g} N per rotor)",
                     f"= weight {h['weight_N']:.5g} N"))
    for name, c in res["cascade"].items():
        rows.append((f"UAV + manipulator cascade, {name}", f"max Re = {c['max_real_pole']:.4g} 1/s", "< 0"))
        cn = c["coupled_nonlinear"]
        rows.append((f"coupled loop from the generated functions, linearised, {name}",
                     f"max Re = {cn['max_real_pole']:.4g} 1/s", "< 0"))
    table = "\n".join(f"| {x} | {y} | {z} |" for x, y, z in rows)
    reasons = "".join(f"\n- {r}" for r in res["reasons"]) or " none"
    return f"""## UAV (paper (5), (6), (13)): verdict **{res['verdict'].upper()}**

Failing criteria:{reasons}

Closed loop: `{res['closed_loop']}` with m_uav = {res['mass_kg']:g} kg, designed from
w = {res['natural_frequency_rad_s']:g} rad/s, z = {res['damping_ratio_design']:g}: **K = {res['stiffness']:.6g} N/m,
D = {res['damping']:.6g} N*s/m** per axis. Attitude (SO(3), per body axis J e'' + K_w e' + K_R e = M_d):
K_R = {', '.join(f'{x:.4g}' for x in a['K_R'])} N*m/rad, K_w = {', '.join(f'{x:.4g}' for x in a['K_w'])} N*m*s/rad.

| criterion | value | limit |
|---|---|---|
{table}

![poles](uav_poles.png)

![admittance](uav_bode.png)

![step](uav_step.png)
"""


def gripper_markdown(res: dict) -> str:
    d, g = res["discrete"], res["grasp"]
    ofp = "not output strictly passive" if res["ofp_index"] is None else f"{res['ofp_index']:.6g} N*s/m"
    rows = [
        ("OFP index", ofp, f"> 0 (expected D = {res['damping']:.6g})"),
        (f"spectral radius at {d['loop_rate_hz']:g} Hz (ZOH, 1 delay)", f"{d['spectral_radius']:.6f}", "< 1"),
        ("largest stable sample time", f"{1e3 * d['max_stable_sample_time_s']:.4g} ms", f"> {1e3 * d['sample_time_s']:g} ms"),
        ("contacts touching in the default grasp", g["contacts_touching"], "7 possible (palm at zero force)"),
        ("rank of G (touching contacts)", g["G_rank"], "6"),
        ("condition number of G", f"{g['G_condition']:.4g}", "finite"),
        ("force closure (linearised cones)", f"{g['force_closure']} (margin {g['internal_force_margin']:.3g})", "true"),
        ("largest pull before slipping", f"{g['max_pull_N']:.4g} N", f">= release force {g['release_force_N']:g} N"),
    ]
    table = "\n".join(f"| {x} | {y} | {z} |" for x, y, z in rows)
    reasons = "".join(f"\n- {r}" for r in res["reasons"]) or " none"
    return f"""## Gripper (paper (11), (12), (13), (4)): verdict **{res['verdict'].upper()}**

Failing criteria:{reasons}

Closed loop on the tendon coordinate: `{res['closed_loop']}`, m_h = {res['mass_kg']:g} kg:
**K_h = {res['stiffness']:.6g} N/m, D_h = {res['damping']:.6g} N*s/m**; the same loop in every hybrid state, with the
object's weight as feed-forward in the aerial grasp. Default grasp: tendon tension {g['closing_tension_N']:g} N,
joint angles {', '.join(f'{x:.3f}' for x in g['joint_angles_rad'])} rad, friction {g['friction']:g}.

| criterion | value | limit |
|---|---|---|
{table}

![poles](gripper_poles.png)

![admittance](gripper_bode.png)
"""


def write_verification(params: Params, subsystems: dict, json_path: Path, manifest_hash: str | None) -> list[Path]:
    """Write the JSON to ``json_path`` and ``<stem>.md`` + PNGs next to it. Returns the written paths."""
    doc = results_document(params, subsystems, manifest_hash)
    json_path = Path(json_path)
    stem = json_path.with_suffix("")
    plots = {}
    for name in ("manipulator", "uav", "gripper"):
        if name in subsystems:
            plots.update(loop_plots(doc["subsystems"][name], name))
    md = [f"# flyinghand_sym verification report\n\nParameters: `{params.source}` (digest `{params.digest()[:16]}`); "
          f"generated-code manifest input hash: `{(manifest_hash or 'none')[:16]}`. Overall verdict: "
          f"**{doc['verdict'].upper()}**.\n"]
    if "manipulator" in subsystems:
        md.append(manipulator_markdown(doc["subsystems"]["manipulator"]))
    if "uav" in subsystems:
        md.append(uav_markdown(doc["subsystems"]["uav"]))
    if "gripper" in subsystems:
        md.append(gripper_markdown(doc["subsystems"]["gripper"]))
    text = "\n".join(md)
    prefix = stem.name + "_"
    for name in plots:
        text = text.replace(f"({name})", f"({prefix}{name})")
    written = []
    for name, data in plots.items():
        p = json_path.parent / f"{prefix}{name}"
        write_atomic(p, data)
        written.append(p)
    write_atomic(stem.with_suffix(".md"), text)
    write_atomic(json_path, json.dumps(doc, indent=2, sort_keys=True) + "\n")
    return written + [stem.with_suffix(".md"), json_path]
