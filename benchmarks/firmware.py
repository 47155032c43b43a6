"""The flight firmware in simavr at full size: 10,000 corrupted frames at the link's full rate on its real
UART0 (the board must count exactly what the Python decoder counts in the same bytes), and its ticks in
cycles (GPIOR0 markers) under that traffic and under the ground station's own stream of the default
mission; the same firmware generated for 500 Hz under both against the 500 Hz goal (80 % of 2 ms: 25,600
cycles at 16 MHz), with the census of its tick.

``python benchmarks/run.py --firmware`` re-measures this section only (about 20 minutes here).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from flyinghand_sym.codegen import avr
from flyinghand_sym.codegen.firmware import SKETCH, firmware_constants
from flyinghand_sym.link import codec
from flyinghand_sym.link.messages import BAUD, Reject
from flyinghand_sym.testing.link_frames import TEST_SESSION, corrupted_stream, session_start

ROOT = Path(__file__).resolve().parents[1]
F_CPU = 16e6
GOAL_CYCLES = 25600  # 80 % of a 500 Hz period at 16 MHz
MID = {0: 2500, 1: 2500, 2: 2500, 3: 100}
N_CORRUPT = 10000


def _ticks(run, period_cycles: float, core_ticks: int) -> dict:
    """The ticks' cycles, and the least time they leave the background's kinematic core in any core_ticks
    consecutive periods (their sum from the first tick's start to the last one's end, against the periods)."""
    c = run.tick_cycles
    k = core_ticks
    busy = np.convolve(c, np.ones(k, dtype=np.int64), "valid") if c.size >= k else np.zeros(0)
    return {"ticks": int(c.size), "max_cycles": int(c.max()), "p99_cycles": int(np.percentile(c, 99)),
            "median_cycles": int(np.median(c)), "over_period": int(np.sum(c > period_cycles)),
            "over_goal": int(np.sum(c > GOAL_CYCLES)),
            "least_free_for_core_cycles": int(k * period_cycles - busy.max()) if busy.size else 0}


def _mission_stream(params) -> list[tuple[float, str, dict]]:
    """The ground station's messages for the default mission's first 3 s (``flyinghand link``'s)."""
    from flyinghand_sym.sim.mission import load_mission
    from flyinghand_sym.sim.run import simulate
    from flyinghand_sym.sim.stream import ground_station_messages

    res = simulate(params, load_mission(), duration=3.0)
    msgs = ground_station_messages(res, params)
    return msgs


def _framed(msgs, challenge: int) -> list[tuple[float, bytes]]:
    """The messages as the ground station's frames in its session, which answers the board's challenge at
    15 ms (``boot_challenge``), each message 20 ms after its time."""
    return [(0.015, session_start(challenge))] + [(t + 0.02, codec.encode(name, i + 2, int(t * 1e6), TEST_SESSION, **v))
                                                  for i, (t, name, v) in enumerate(msgs)]


def firmware_bench(params) -> dict:
    """Build the shipped FlyingHandFirmware and fly it in simavr under the two traffics, then the same
    firmware generated for 500 Hz (the goal), its tick's census and its laws' pieces.

    Parameters
    ----------
    params : Params
        The parameter set the shipped library was generated with.

    Returns
    -------
    dict
        Flash and SRAM (B), the corrupted-frame run (counts by reason, the board's and the decoder's, wall
        time), the tick statistics (cycles) of both runs, and the 500 Hz build's.
    """
    c = firmware_constants(params)
    period = c.period_us * 1e-6 * F_CPU
    with tempfile.TemporaryDirectory() as tmp:
        elf = avr.build_sketch(ROOT / "generated" / "arduino" / "FlyingHand", Path(tmp) / "build", SKETCH)
        harness = avr.build_harness(Path(tmp) / "harness")
        flash, sram = avr.firmware_size(elf)
        print("  the ground station's stream of the default mission (3 s) ...", flush=True)
        msgs = _mission_stream(params)
        challenge = avr.boot_challenge(elf, harness, MID)
        stream = _framed(msgs, challenge)
        t0 = time.perf_counter()
        mission_run = avr.run_firmware(elf, harness, stream[-1][0] + 0.1, MID, stream)
        wall_mission = time.perf_counter() - t0
        print(f"  {N_CORRUPT:,} corrupted frames at the link's full rate ...", flush=True)
        wire = corrupted_stream(N_CORRUPT, c, np.random.default_rng(7), challenge)
        seconds = 0.02 + len(wire) * 10 / BAUD * 1.3 + 0.1
        t0 = time.perf_counter()
        run = avr.run_firmware(elf, harness, seconds, MID, [(0.02, wire)])
        wall = time.perf_counter() - t0
        print(f"  the same firmware generated for 500 Hz: the stream, {N_CORRUPT_500:,} corrupted frames, the "
              "census ...", flush=True)
        fast = _at_500_hz(params, msgs, Path(tmp) / "fast", harness)
    expect = codec.Decoder(board=True, challenge=challenge)
    expect.feed(wire)
    tel = [f.values for f in codec.Decoder().feed(run.uart)]
    tel_mission = [f.values for f in codec.Decoder().feed(mission_run.uart)]
    board = dict(zip((r.name for r in Reject), tel[-1]["rejected"]))
    decoder = {r.name: expect.rejected[r] for r in Reject}
    return {"flash_bytes": flash, "sram_bytes": sram, "loop_rate_hz": params.firmware.loop_rate,
            "core_ticks": c.core_ticks, "kinematics_rate_hz": params.firmware.loop_rate / c.core_ticks,
            "period_cycles": int(period), "goal_cycles": GOAL_CYCLES,
            "corrupted": {"frames": N_CORRUPT, "bytes": len(wire), "simulated_s": seconds, "wall_s": wall,
                          "board": board, "decoder": decoder, "same": board == decoder,
                          "ticks": _ticks(run, period, c.core_ticks), "overruns": tel[-1]["overruns"]},
            "mission": {"frames": len(stream), "simulated_s": stream[-1][0] + 0.1, "wall_s": wall_mission,
                        "ticks": _ticks(mission_run, period, c.core_ticks),
                        "rejected": int(sum(tel_mission[-1]["rejected"])),
                        "overruns": tel_mission[-1]["overruns"]},
            "at_500_hz": fast}


# the census's variants: the firmware with a piece of its tick taken out (the text replaced)
_LAW_M = ("  int st_i = fh_manipulator_impedance(", "  int st_i = 0;\n  if (0) fh_manipulator_impedance(")
_LAW_G = ("  int st_g = fh_gripper_control(", "  int st_g = 0;\n  if (0) fh_gripper_control(")
_LINK = ("for (uint8_t t = rx_tail; t != rx_head; t = rx_tail) {",
         "for (uint8_t t = rx_tail; 0 && t != rx_head; t = rx_tail) {")
CENSUS = {"the whole tick": (), "without the manipulator's law": (_LAW_M,), "without both laws": (_LAW_M, _LAW_G),
          "without both laws and the link's bytes": (_LAW_M, _LAW_G, _LINK)}
N_CORRUPT_500 = 2000


def _census(p500, files: dict, out: Path, harness: Path) -> dict:
    """The tick's median and worst cycles with pieces taken out, under the same stream (a setpoint and a
    base motion every 10 ms, the docked state): the differences are what each piece costs in the firmware."""
    from flyinghand_sym.fileio import write_tree

    c = firmware_constants(p500)
    frames, seq = [], 2                 # 1 the session start, 2 the arm
    for i in range(80):
        t = 0.03 + 0.01 * i
        for name, values in (("setpoint", {"p_ref": [0.01, 0.0, 0.12], "s_ref": 0.5 * c.s_grasp, "state": 1}),
                             ("base_motion", {"g_m": list(c.g_hover), "a_m": [0.1, 0.0, 0.0],
                                              "omega_m": [0.0, 0.1, 0.0], "domega_m": [0.0, 0.0, 0.0]})):
            seq += 1
            frames.append((t + 0.002 * (name == "base_motion"),
                           codec.encode(name, seq, int(t * 1e6), TEST_SESSION, **values)))
    frames.insert(0, (0.02, codec.encode("arm", 2, 0, TEST_SESSION, armed=1)))
    key = f"examples/{SKETCH}/{SKETCH}.ino"
    rows = {}
    for k, (label, cuts) in enumerate(CENSUS.items()):
        variant = dict(files)
        for old, new in cuts:
            if old not in variant[key]:
                raise RuntimeError(f"the census cannot take out {old.strip()!r}: the sketch changed")
            variant[key] = variant[key].replace(old, new)
        write_tree(out / str(k) / "FlyingHand", variant)
        elf = avr.build_sketch(out / str(k) / "FlyingHand", out / str(k) / "build", SKETCH)
        run = avr.run_firmware(elf, harness, 0.85, MID, [(0.015, session_start(avr.boot_challenge(elf, harness, MID)))]
                               + frames)
        cyc = run.tick_cycles[10:]
        rows[label] = {"median_cycles": int(np.median(cyc)), "max_cycles": int(cyc.max())}
    return rows


def _at_500_hz(params, msgs, out: Path, harness: Path) -> dict:
    """The firmware generated with firmware.loop_rate = 500 Hz (all else the same), flown under the default
    mission's stream and under corrupted frames at the line's full rate, against the 32,000-cycle period and
    the goal; its census."""
    import dataclasses

    from flyinghand_sym.codegen.arduino import arduino_files
    from flyinghand_sym.fileio import write_tree

    p = dataclasses.replace(params, firmware=dataclasses.replace(params.firmware, loop_rate=500.0))
    files = arduino_files(p)
    write_tree(out / "FlyingHand", files)
    elf = avr.build_sketch(out / "FlyingHand", out / "build", SKETCH)
    c = firmware_constants(p)
    period = F_CPU / 500
    challenge = avr.boot_challenge(elf, harness, MID)
    stream = _framed(msgs, challenge)
    mission_run = avr.run_firmware(elf, harness, stream[-1][0] + 0.1, MID, stream)
    wire = corrupted_stream(N_CORRUPT_500, c, np.random.default_rng(8), challenge)
    run = avr.run_firmware(elf, harness, 0.02 + len(wire) * 10 / BAUD * 1.3 + 0.1, MID, [(0.02, wire)])
    tel = [f.values for f in codec.Decoder().feed(run.uart)]
    tel_m = [f.values for f in codec.Decoder().feed(mission_run.uart)]
    return {"period_cycles": int(period), "flash_bytes": avr.firmware_size(elf)[0],
            "core_ticks": c.core_ticks,
            "mission": {"ticks": _ticks(mission_run, period, c.core_ticks), "overruns": tel_m[-1]["overruns"],
                        "rejected": int(sum(tel_m[-1]["rejected"]))},
            "corrupted": {"frames": N_CORRUPT_500, "ticks": _ticks(run, period, c.core_ticks),
                          "overruns": tel[-1]["overruns"]},
            "census": _census(p, files, out / "census", harness)}


def firmware_section(r: dict, fns: dict) -> str:
    """BENCHMARKS.md's section of the firmware.

    Parameters
    ----------
    r : dict
        ``firmware_bench``'s result.
    fns : dict
        The manifest's AVR figures per function (``MANIFEST.json``'s ``arduino.functions``).

    Returns
    -------
    str
        Markdown.
    """
    cr, ms, fa = r["corrupted"], r["mission"], r["at_500_hz"]
    cen = fa["census"]
    # in CENSUS's order (results.json keeps its keys sorted)
    census_rows = "\n".join(f"| {k} | {cen[k]['median_cycles']:,} | {cen[k]['max_cycles']:,} |" for k in CENSUS)
    med = [cen[k]["median_cycles"] for k in CENSUS]
    d_man, d_grip, d_link, rest = med[0] - med[1], med[1] - med[2], med[2] - med[3], med[3]
    single = fns["fh_manipulator_control"]["cycles_max"] + fns["fh_gripper_control"]["cycles_max"]
    tick_laws = fns["fh_manipulator_impedance"]["cycles_max"] + fns["fh_gripper_control"]["cycles_max"]
    core = fns["fh_manipulator_kinematics"]["cycles_max"]

    def row(name, t, core_ticks):
        return (f"| {name} | {t['ticks']:,} | {t['median_cycles']:,} | {t['p99_cycles']:,} | {t['max_cycles']:,} | "
                f"{t['over_period']:,} | {t['over_goal']:,} | {t['least_free_for_core_cycles']:,} ({core_ticks}) |")

    n0, n5 = r["core_ticks"], fa["core_ticks"]
    rows = [row(f"{r['loop_rate_hz']:g} Hz (shipped): the default mission's ground-station stream", ms["ticks"], n0),
            row(f"{r['loop_rate_hz']:g} Hz (shipped): {cr['frames']:,} corrupted frames, the line full", cr["ticks"],
                n0),
            row("500 Hz: the default mission's ground-station stream", fa["mission"]["ticks"], n5),
            row(f"500 Hz: {fa['corrupted']['frames']:,} corrupted frames, the line full", fa["corrupted"]["ticks"], n5)]
    by = ", ".join(f"{r.name} {cr['board'][r.name]:,}" for r in Reject if cr["board"][r.name])  # reasons' order
    worst = max(fa["mission"]["ticks"]["max_cycles"], fa["corrupted"]["ticks"]["max_cycles"])
    verdict = "met" if worst <= r["goal_cycles"] else "not met"
    late = fa["mission"]["overruns"] + fa["corrupted"]["overruns"]
    return f"""
## Flight firmware (`examples/FlyingHandFirmware`, simavr, the real UART)

The shipped firmware built with avr-gcc against the Arduino core: {r['flash_bytes']:,} B of flash and
{r['sram_bytes']:,} B of static SRAM (of 8 KB). Its tick is Timer 5's interrupt; the manipulator's law is
multi-rate: the kinematic core (`fh_manipulator_kinematics`, {core:,} cycles at worst) runs in `loop()`, in
the time the ticks leave, on the sample a tick hands it every ceil(`loop_rate / kinematics_rate`) ticks, and the
tick runs the impedance law on the last finished core (`fh_manipulator_impedance`,
{fns['fh_manipulator_impedance']['cycles_max']:,} cycles). Each tick is timed in cycles between its GPIOR0
markers, every interrupt inside it (the serial port's, the ADC's, Timer 0's) counted; the shipped build runs
at {r['loop_rate_hz']:g} Hz ({r['period_cycles']:,} cycles a period, the core every {n0} ticks), the same
firmware generated for 500 Hz (`firmware.loop_rate = 500`: {fa['period_cycles']:,} cycles, the core every
{n5} ticks, {fa['flash_bytes']:,} B of flash) is the goal's. The last column is the least time (cycles) any run
of that many consecutive periods leaves outside the ticks, where the core runs (the interrupts between the
ticks not subtracted); a core not done in its ticks would be counted with the overruns.

| traffic | ticks | median | 99 % | worst | over a period | over 25,600 | least left for the core (ticks) |
|---|---|---|---|---|---|---|---|
{chr(10).join(rows)}

The {cr['frames']:,} corrupted frames ({cr['bytes']:,} bytes, {cr['simulated_s']:.1f} s of simulated time in
{cr['wall_s']:.0f} s of wall time): the board counted {by} rejections, {'exactly' if cr['same'] else 'NOT'} what the
Python decoder counts in the same bytes, so every valid frame between them was taken; {cr['overruns']} ticks
overran or cores were late ({fa['corrupted']['overruns']} at 500 Hz).

**The 500 Hz goal (the whole tick within 80 % of the period, 25,600 cycles) is {verdict}**: the worst tick at
500 Hz is {worst:,} cycles ({100 * worst / fa['period_cycles']:.1f} % of the period), with {late} overruns or late
cores in both runs. The laws in the tick cost {tick_laws:,} cycles (the manifest's worst `fh_manipulator_impedance`
and `fh_gripper_control`), where the single-rate law with the gripper's took {single:,} (`fh_manipulator_control`
and `fh_gripper_control`), more than the goal's whole tick.

Where the cycles go at 500 Hz: the firmware with pieces of its tick taken out, under a setpoint and a base motion
frame every 10 ms (the docked state), as the ground station sends them:

| firmware | median tick | worst tick |
|---|---|---|
{census_rows}

The differences are what each piece costs in the tick (medians): the manipulator's impedance law {d_man:,} cycles,
the gripper's law {d_grip:,}, the link's bytes {d_link:,} (UART0's interrupt into a ring, the receiver, the frames'
checks), the rest {rest:,} (the ADC sweep, the rate filters, the core's hand-over, the motors' registers, the
telemetry's bytes and its CRC a piece a tick, the state logic).
"""
