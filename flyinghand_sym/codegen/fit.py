"""The flight firmware's fit on the board, measured: its flash and static SRAM against the ATmega2560's, and
its worst tick in simavr, under the ground station's traffic, against ``requirements.max_tick_share`` of the
period at ``firmware.loop_rate``.

``generate`` and ``arduino`` refuse parameters whose firmware does not fit, before they write anything, and
``verify`` shows the same check as a criterion (``preflight``). The measurement builds the firmware with the
real avr-gcc and the Arduino core and runs it in simavr (about 4 s); it is cached by everything that decides
it (the generated library's text, the traffic, the rates, the code and the tools), its entry verified before
it is used (``cache``). A refusal of the tick names the fastest loop rate at which the tick was measured to
fit, measured there, not extrapolated: the link's bytes per tick grow as the rate falls.
"""

from __future__ import annotations

import hashlib
import json
import math
import tempfile
from pathlib import Path

import numpy as np

from ..fileio import write_tree
from ..params import ParameterError, Params

# The Arduino Mega 2560: 256 KiB of flash less its 8 KiB bootloader (the core's boards.txt:
# mega.menu.cpu.atmega2560.upload.maximum_size), 8 KiB of SRAM (maximum_data_size).
BOARD_FLASH_BYTES = 253_952
BOARD_SRAM_BYTES = 8192
# The budgets the AVR figures are held to (bytes): the library's, and the flight firmware's static SRAM (the
# other half of the board's is its stack's: the laws' locals and the interrupts' frames)
AVR_BUDGET = {"library_flash_bytes": 32 * 1024, "library_sram_bytes": 1024,
              "flight_firmware_flash_bytes": BOARD_FLASH_BYTES, "flight_firmware_sram_bytes": BOARD_SRAM_BYTES // 2}
# the ground station's traffic the flight firmware's tick is measured under (s of simulated time)
TICK_STREAM_S = 0.6
# how many loop rates a refusal measures to find one at which the tick fits
FIX_TRIES = 4


def avr_budget(params: Params) -> dict:
    """The budgets the AVR figures are held to: flash and SRAM (bytes), the flight firmware's worst tick
    (``requirements.max_tick_share`` of the period at ``firmware.loop_rate``) and the example sketch's law,
    which it runs once a tick (the period).

    Parameters
    ----------
    params : Params
        The parameter set (``firmware.cpu_frequency``, ``loop_rate``, ``requirements.max_tick_share``).

    Returns
    -------
    dict
        The budgets by figure (bytes or cycles).
    """
    period = params.firmware.cpu_frequency / params.firmware.loop_rate
    return {**AVR_BUDGET, "flight_firmware_tick_cycles": params.requirements.max_tick_share * period,
            "fh_manipulator_control_cycles": period}


SESSION = 0x5E55  # the traffic's link session


def _traffic(params: Params, challenge: int) -> list[tuple[float, bytes]]:
    """The ground station's frames (arrival time s, bytes): its session start (the board's ``challenge``),
    the gains, the arm and, at ``quadrotor.control_rate``, a setpoint in the aerial grasp with its base
    motion."""
    from ..link import codec
    from .firmware import firmware_constants

    c = firmware_constants(params)
    frames = []

    def send(t, name, **values):
        frames.append((t, codec.encode(name, len(frames) + 1, int(t * 1e6), SESSION, **values)))
    send(0.015, "session", challenge=challenge)
    send(0.02, "gains", K=[c.K] * 3, D=[c.D] * 3, K_h=c.K_h, D_h=c.D_h)
    send(0.04, "arm", armed=1)
    dt = 1.0 / params.quadrotor.control_rate
    for i in range(int((TICK_STREAM_S - 0.05) / dt)):
        t = 0.05 + i * dt
        send(t, "setpoint", p_ref=list(c.home), s_ref=c.s_grasp, state=2)
        send(t + 0.002, "base_motion", g_m=list(c.g_hover), a_m=[0.0] * 3, omega_m=[0.0] * 3, domega_m=[0.0] * 3)
    return frames


def firmware_tick(params: Params, elf: Path, harness: Path) -> dict:
    """The flight firmware's ticks in simavr under the ground station's traffic: its gains, the arm and, at
    ``quadrotor.control_rate``, a setpoint in the aerial grasp (both laws running, the tendon closing) with its
    base motion, for ``TICK_STREAM_S`` of simulated time, the potentiometers mid-range.

    Parameters
    ----------
    params : Params
        The parameter set.
    elf : Path
        The flight firmware (``examples/FlyingHandFirmware``, built against the Arduino core).
    harness : Path
        The simavr harness (``simavr.build_harness``).

    Returns
    -------
    dict
        ``ticks``, ``worst_cycles``, ``median_cycles``, ``period_cycles``, ``load`` (worst / period), ``traffic``.
    """
    from .simavr import boot_challenge, run_firmware

    mv = {0: 2500, 1: 2500, 2: 2500, 3: 100}
    frames = _traffic(params, boot_challenge(elf, harness, mv))
    run = run_firmware(elf, harness, TICK_STREAM_S, mv, frames)
    cyc = run.tick_cycles
    period = params.firmware.cpu_frequency / params.firmware.loop_rate
    dt = 1.0 / params.quadrotor.control_rate
    return {"ticks": int(cyc.size), "worst_cycles": int(cyc.max()), "median_cycles": int(np.median(cyc)),
            "period_cycles": period, "load": float(cyc.max() / period),
            "traffic": f"{len(frames)} frames: the session start, gains, arm, then a setpoint and its base motion "
                       f"every {1e3 * dt:g} ms "
                       f"in the aerial grasp, {TICK_STREAM_S:g} s simulated"}


def measure(params: Params, build: Path) -> dict:
    """Build the flight firmware in ``build`` and measure it (no cache).

    Parameters
    ----------
    params : Params
        The parameter set.
    build : Path
        The build folder (``FlyingHand/``, ``flight/``, ``harness/`` inside).

    Returns
    -------
    dict
        ``flash_bytes``, ``sram_bytes`` and ``tick`` (``firmware_tick``).
    """
    from .arduino import arduino_files
    from .firmware import SKETCH
    from .simavr import build_harness
    from .toolchain import build_sketch, firmware_size

    write_tree(build / "FlyingHand", arduino_files(params))
    elf = build_sketch(build / "FlyingHand", build / "flight", SKETCH)
    flash, sram = firmware_size(elf)
    tick = firmware_tick(params, elf, build_harness(build / "harness"))
    return {"flash_bytes": flash, "sram_bytes": sram, "tick": tick}


def fit_key(params: Params) -> str:
    """The cache key of the measurement: the generated library's text, the traffic, the rates, the code that
    builds and runs it and the tools (``cache.key``).

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    str
        The SHA-256 hex key.
    """
    from .. import cache
    from .arduino import arduino_files

    h = hashlib.sha256()
    for rel, text in sorted(arduino_files(params).items()):
        h.update(rel.encode() + b"\0" + text.encode() + b"\0")
    for t, frame in _traffic(params, 1):      # the traffic's frames; the board's challenge follows from its build
        h.update(repr(t).encode() + frame)
    fw = params.firmware
    h.update(json.dumps([fw.cpu_frequency, fw.loop_rate, TICK_STREAM_S]).encode())
    return cache.key("fit", h.hexdigest(), cache.sources_of("codegen"))


def firmware_fit(params: Params, no_cache: bool = False) -> dict:
    """The flight firmware's measured fit (``measure``), from the cache when its inputs are unchanged.

    Parameters
    ----------
    params : Params
        The parameter set (the workspace and the firmware's constants accepted: ``preflight``).
    no_cache : bool, default False
        Measure even when the cache holds it.

    Returns
    -------
    dict
        ``flash_bytes``, ``sram_bytes``, ``tick``; ``budget`` (``avr_budget``) and ``problems`` (``fit_problems``).
    """
    from .. import cache
    from .toolchain import require_tools

    require_tools(sketch=True)
    k = fit_key(params)
    got = None if no_cache else cache.load("fit", k)
    if got is not None:
        figs = json.loads(got["fit.json"])
    else:
        with tempfile.TemporaryDirectory(prefix="fh_fit_") as tmp:
            figs = measure(params, Path(tmp))
        cache.store("fit", k, {"fit.json": json.dumps(figs, sort_keys=True)})
    budget = avr_budget(params)
    return {**figs, "budget": budget, "problems": fit_problems(figs, budget, params)}


def fit_problems(figs: dict, budget: dict, params: Params) -> list[str]:
    """What does not fit: each figure over its budget, in words with both numbers.

    Parameters
    ----------
    figs : dict
        ``flash_bytes``, ``sram_bytes`` and ``tick`` (``measure``).
    budget : dict
        ``avr_budget``.
    params : Params
        The parameter set (its keys' values, named in the lines).

    Returns
    -------
    list of str
        Empty when everything fits.
    """
    out = []
    if figs["flash_bytes"] > budget["flight_firmware_flash_bytes"]:
        out.append(f"the flight firmware takes {figs['flash_bytes']:,} B of flash, over the "
                   f"{budget['flight_firmware_flash_bytes']:,} B the Mega 2560 holds beside its bootloader "
                   f"(by {figs['flash_bytes'] - budget['flight_firmware_flash_bytes']:,} B)")
    if figs["sram_bytes"] > budget["flight_firmware_sram_bytes"]:
        out.append(f"the flight firmware's static SRAM is {figs['sram_bytes']:,} B, over its "
                   f"{budget['flight_firmware_sram_bytes']:,} B (half the board's 8 KiB; the rest is the stack's)")
    t = figs["tick"]
    if t["worst_cycles"] > budget["flight_firmware_tick_cycles"]:
        out.append(f"the flight firmware's worst tick takes {t['worst_cycles']:,} cycles, over "
                   f"{budget['flight_firmware_tick_cycles']:,.0f} (requirements.max_tick_share = "
                   f"{params.requirements.max_tick_share:g} of the {t['period_cycles']:,.0f}-cycle period at "
                   f"firmware.loop_rate = {params.firmware.loop_rate:g} Hz)")
    return out


def _rate_below(params: Params, cycles: float) -> float | None:
    """The fastest whole loop rate (Hz), a whole number of cycles a period, below ``firmware.loop_rate``, whose
    tick budget holds ``cycles`` with 2 % to spare, and that the firmware accepts (Timer 5, the kinematic core's
    ticks)."""
    import dataclasses

    from .firmware import firmware_constants

    fw = params.firmware
    share = params.requirements.max_tick_share
    top = min(fw.loop_rate * (1 - 1e-9), share * fw.cpu_frequency / (1.02 * cycles))
    for rate in range(math.floor(top), 0, -1):
        if fw.cpu_frequency % rate == 0:    # a whole number of cycles a period: Timer 5 keeps the rate exactly
            p = dataclasses.replace(params, firmware=dataclasses.replace(fw, loop_rate=float(rate)))
            try:
                p.firmware.core_ticks()
                firmware_constants(p)
            except (ParameterError, ValueError):
                continue
            return float(rate)
    return None


def fit_refusal(params: Params, fit: dict | None = None) -> str | None:
    """The refusal of a flight firmware that does not fit, with the fix in numbers; None when it fits. For the
    tick, the fastest loop rate at which it was measured to fit (up to ``FIX_TRIES`` rates measured).

    Parameters
    ----------
    params : Params
        The parameter set.
    fit : dict, optional
        ``firmware_fit(params)`` when already measured.

    Returns
    -------
    str or None
        One line.
    """
    import dataclasses

    fit = firmware_fit(params) if fit is None else fit
    if not fit["problems"]:
        return None
    msg = "; ".join(fit["problems"])
    if fit["tick"]["worst_cycles"] <= fit["budget"]["flight_firmware_tick_cycles"]:
        return msg
    worst = fit["tick"]["worst_cycles"]
    for _ in range(FIX_TRIES):
        rate = _rate_below(params, worst)
        if rate is None:
            break
        trial = dataclasses.replace(params, firmware=dataclasses.replace(params.firmware, loop_rate=rate))
        there = firmware_fit(trial)
        t = there["tick"]
        if t["worst_cycles"] <= there["budget"]["flight_firmware_tick_cycles"]:
            return (f"{msg}: lower firmware.loop_rate to {rate:g} Hz (measured there: a worst tick of "
                    f"{t['worst_cycles']:,} of {there['budget']['flight_firmware_tick_cycles']:,.0f} cycles), "
                    f"or shorten the tick")
        worst, params = t["worst_cycles"], trial
    return f"{msg}: no loop rate measured below it fits; shorten the tick"
