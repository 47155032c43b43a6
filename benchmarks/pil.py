"""The default 20 s mission with the flight firmware in the loop (``flyinghand simulate --firmware``), beside
the plain simulation in the same run: the side-by-side figures, the board's ticks, and the speed of both
against real time (the goal: the run in the loop at least 2x faster than real time), with simavr's own
speed on the same firmware alone (no lock-step) as the baseline of what the loop can reach.

``python benchmarks/run.py --pil`` re-measures this section only (about 5 minutes here).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from flyinghand_sym.codegen import avr
from flyinghand_sym.pil.board import build_firmware
from flyinghand_sym.pil.compare import EVENT_BOUND_S, PATH_BOUND_M, TRANSIENT_S, compare, fly_both
from flyinghand_sym.sim.mission import load_mission
from flyinghand_sym.sim.run import simulate

ALONE_S = 2.0  # simulated seconds of the firmware alone in simavr (its batch mode)
# the order the section shows them in (results.json keeps its keys sorted)
STATES = ("free flight", "dock", "aerial grasp")
CHECKS = ("events_within_s", "path_rms_m", "goal_as_simulated", "overruns", "diverged")
MID = {0: 2500, 1: 2500, 2: 2500, 3: 100}


def pil_bench(params) -> dict:
    """Fly the default mission both ways and time them; time simavr alone on the same firmware.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    dict
        The side-by-side figures (``pil.compare.compare``), the walls (s) and real-time factors, simavr's
        speed alone and in the loop (simulated MHz).
    """
    mission = load_mission()
    simulate(params, mission)                       # warm: the plant compiled and cached
    warm = min(simulate(params, mission).wall_time_s for _ in range(3))
    print("  the mission with the firmware in the loop ...", flush=True)
    ref, pil, board = fly_both(params, mission)
    r = compare(ref, pil)
    rq = compare(simulate(params, mission, quantised=True), pil)    # the model with the hardware's resolution
    with tempfile.TemporaryDirectory() as tmp:
        elf = build_firmware(params, Path(tmp))
        harness = avr.build_harness(Path(tmp) / "h")
        t0 = time.perf_counter()
        avr.run_firmware(elf, harness, ALONE_S, MID)
        alone = time.perf_counter() - t0
    f_cpu = params.firmware.cpu_frequency
    sim_s = float(pil.t[-1])
    return {"compare": r, "compare_quantised": {k: rq[k] for k in ("events", "paths", "met")},
            "simulated_s": sim_s, "sim_warm_wall_s": warm, "sim_rtf": sim_s / warm,
            "pil_wall_s": pil.wall_time_s, "pil_rtf": sim_s / pil.wall_time_s,
            "simavr_wall_s": r["board"]["simavr_wall_s"],
            "simavr_mhz_in_loop": sim_s * f_cpu / r["board"]["simavr_wall_s"] / 1e6,
            "alone_s": ALONE_S, "alone_wall_s": alone, "simavr_mhz_alone": ALONE_S * f_cpu / alone / 1e6,
            "busy_share": r["board"]["mean_load"]}


def pil_section(r: dict) -> str:
    """BENCHMARKS.md's section of the mission in the loop.

    Parameters
    ----------
    r : dict
        ``pil_bench``'s result.

    Returns
    -------
    str
        Markdown.
    """
    c, b = r["compare"], r["compare"]["board"]
    ev = "\n".join(f"| {e['event']} | {_s(e['simulation_s'])} | {_s(e['firmware_s'])} | {_ms(e['difference_s'])} |"
                   for e in c["events"])
    q = r["compare_quantised"]["paths"]
    paths = "\n".join(f"| {k} | {1e3 * v['rms_m']:.2f} | {1e3 * v['max_m']:.2f} | {v['ticks']:,} | "
                      f"{_tr(v)} | "
                      f"{1e3 * v['all_rms_m']:.2f} | "
                      f"{1e3 * q[k]['rms_m']:.2f} / {1e3 * q[k]['all_rms_m']:.2f} |"
                      for k, v in sorted(c["paths"].items(), key=lambda kv: STATES.index(kv[0])))
    qev = "; ".join(f"{e['event']} {_ms(e['difference_s'])} ms" for e in r["compare_quantised"]["events"]
                    if e["difference_s"])
    checks = ", ".join(f"{k} {'met' if c['checks'][k]['met'] else '**not met**'}" for k in CHECKS if k in c["checks"])
    need = 2.0 * r["simavr_mhz_in_loop"] / r["pil_rtf"]
    slower, idle = r["sim_rtf"] / r["pil_rtf"], 100 - 100 * r["busy_share"]
    return f"""
## The mission with the firmware in the loop (`flyinghand simulate --firmware`, simavr)

The default {r['simulated_s']:.0f} s mission flown by `FlyingHandFirmware` (built from the parameters with the
real Arduino core) in simavr in lock-step with the compiled plant, one 2 ms tick at a time (the board's
potentiometers through simavr's ADC, its PWM and direction pins read back as torques, the ground
station's frames on its UART), beside the plain simulation of the same mission in the same run.

| event | simulation (s) | firmware in the loop (s) | difference (ms) |
|---|---|---|---|
{ev}

| hybrid state | path distance, RMS (mm) | max (mm) | ticks | first {TRANSIENT_S:g} s after a transition, RMS / max \
(mm) | every tick, RMS (mm) | against the model at the hardware's resolution, RMS / every tick (mm) |
|---|---|---|---|---|---|---|
{paths}

Bounds: events within {EVENT_BOUND_S * 1e3:g} ms, paths within {PATH_BOUND_M * 1e3:g} mm RMS in each state outside
the first {TRANSIENT_S:g} s after a transition (a transition's transient: runs whose transition differs by dt
differ there by its slope times dt, which the event bound covers); {checks}. The simulation's model of
the firmware (its sensing a sample late, its rate filter) has ideal sensors and motors; run with
`quantised=True` (the 10-bit ADC's counts, the 8-bit PWM's) the differences shrink where the
resolution is what differs (the last column; its events against the loop's: {qev or 'all the same'}).
The board: {b['ticks']:,} ticks, worst {b['worst_tick_cycles']:,} cycles ({100 * b['worst_load']:.1f} % of the
{b['period_cycles']:,}-cycle period), median {b['median_tick_cycles']:,}, mean load {100 * b['mean_load']:.1f} %,
{b['overruns']} overruns, {b['ticks_over_period']} ticks over the period; {b['frames_sent']:,} frames sent to it,
{sum(b['rejected'].values())} rejected; {b['telemetry_frames']} telemetry frames back.

| run | wall time (s) | real-time factor |
|---|---|---|
| the plain simulation (warm, best of 3) | {r['sim_warm_wall_s']:.2f} | {r['sim_rtf']:.1f}x |
| with the firmware in the loop | {r['pil_wall_s']:.1f} | {r['pil_rtf']:.3f}x ({slower:.0f}x slower) |

Of the run in the loop's wall time, {r['simavr_wall_s']:.1f} s are simavr's steps: it runs the ATmega2560
at {r['simavr_mhz_in_loop']:.2f} MHz simulated in the loop, and at {r['simavr_mhz_alone']:.2f} MHz on the same firmware
alone in its batch mode ({r['alone_s']:g} s simulated in {r['alone_wall_s']:.1f} s) in the same run. The firmware
waits for its next tick by polling the timer, so every one of the 16 MHz is simulated; sleeping in the
idle time would spare only the {idle:.0f} % of the cycles it does not use. The goal of 2x faster than real time
needs simavr at about {need:.0f} MHz simulated here (the 16 MHz of real time twice over, the lock-step's
overhead as measured): **not met** ({r['pil_rtf']:.3f}x), by simavr's speed on this machine.
"""


def _s(v) -> str:
    return "-" if v is None else f"{v:.3f}"


def _tr(v: dict) -> str:
    if not v["transient_max_m"]:
        return "- (no transition into it)"
    return f"{1e3 * v['transient_rms_m']:.2f} / {1e3 * v['transient_max_m']:.2f}"


def _ms(v) -> str:
    return "-" if v is None else f"{1e3 * v:+.0f}"
