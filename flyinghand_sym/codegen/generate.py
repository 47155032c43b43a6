"""``flyinghand generate``: the whole ``generated/`` tree, deterministic, and its MANIFEST.json.

The tree is computed fully in memory (including the AVR figures, which need a real avr-gcc and simavr
build) before anything is written, so a failure leaves the previous tree intact.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..cache import source_digest, tool_versions
from ..fileio import write_tree
from ..params import Params
from ..symbolic import SymbolicFunction
from . import avr
from .arduino import arduino_files
from .c_export import library_files, op_counts
from .catalogue import entries
from .fit import firmware_fit
from .target import HOST


def representative_vectors(params: Params, sf: SymbolicFunction, n: int = 8) -> list[dict]:
    """Deterministic inputs for the cycle figures: points of the stroke box around home (seeded).

    Parameters
    ----------
    params : Params
        The parameter set.
    sf : SymbolicFunction
        The function.
    n : int, default 8
        How many.

    Returns
    -------
    list of dict
        Inputs by port name, in the ports' units.
    """
    from ..control.impedance import loop_gains
    from ..control.manipulator import manipulator_kinematics
    from ..models.delta import delta_ik
    from ..numeric.bridge import evaluate

    rng = np.random.default_rng(2024)
    home = np.array(params.manipulator.home)
    g = loop_gains(params, "manipulator")
    ik = delta_ik(params.manipulator)
    out = []
    while len(out) < n:
        p = home + rng.uniform([-0.02, -0.02, -0.05], [0.02, 0.02, 0.05])
        r = evaluate(ik, p_e_m=p)
        if r["status"][0] != 0:
            continue
        th = r["theta"]
        pool = {"p_e_m": p, "theta": th, "dtheta": rng.uniform(-1, 1, 3), "p_ref": home,
                "K": np.full(3, g.stiffness), "D": np.full(3, g.damping),
                "g_m": np.array([0.0, 0.0, params.environment.gravity]) + rng.normal(0, 0.5, 3),
                "a_m": rng.normal(0, 0.5, 3), "omega_m": rng.normal(0, 0.3, 3), "domega_m": rng.normal(0, 0.3, 3),
                "m_payload": np.array([params.payload.gripper_mass]),
                "state": np.array([float(len(out) % 3)])}   # the hybrid states in turn
        if any(q.name == "theta_k" for q in sf.inputs):
            # the multi-rate law's fast half: the kinematics of a sample a few ticks before (0.02 rad away)
            pool["theta_k"] = th + rng.uniform(-0.02, 0.02, 3)
            k = evaluate(manipulator_kinematics(params), theta=pool["theta_k"], dtheta=pool["dtheta"],
                         **{n: pool[n] for n in ("g_m", "a_m", "omega_m", "domega_m", "m_payload")})
            pool.update(p_k=k["p_k"], J_k=k["J_k"], ff=k["ff"])
        out.append({p.name: pool[p.name] if p.name in pool else rng.normal(0.0, 0.5, p.size) for p in sf.inputs})
    return out


def avr_figures(params: Params, build_dir: Path | None = None) -> dict:
    """Build the Arduino library and the bench firmware, run the representative vectors in simavr.

    Parameters
    ----------
    params : Params
        The parameter set.
    build_dir : Path, optional
        The build folder (a temporary one when omitted).

    Returns
    -------
    dict
        Per function: cycles (max and per vector), microseconds at the CPU clock, flash and stack bytes;
        the library's, the bench firmware's and the flight firmware's (``examples/FlyingHandFirmware``, built
        against the Arduino core) flash and SRAM.
    """
    tmp = None
    if build_dir is None:
        tmp = tempfile.mkdtemp(prefix="fh_avr_")
        build_dir = Path(tmp)
    try:
        bench = avr.build_bench(params, build_dir)
        flash = avr.function_flash(bench)
        fw_flash, fw_sram = avr.firmware_size(bench.elf)
        flight = firmware_fit(params)
        tick = flight["tick"]
        funcs = {}
        for sf in bench.fns:
            res = avr.run_vectors(bench, sf.name, representative_vectors(params, sf))
            cyc = [r.cycles for r in res]
            funcs[sf.name] = {"flash_bytes": flash[sf.name], "sram_bytes": 0,
                              "cycles_mean": int(round(float(np.mean(cyc)))), "cycles_max": int(max(cyc)),
                              "stack_peak_bytes": int(max(r.stack_bytes for r in res)),
                              "us_per_call_at_16MHz": round(max(cyc) / params.firmware.cpu_frequency * 1e6, 1)}
        return {
            "mcu": avr.MCU,
            "cflags": " ".join(avr.CFLAGS + ["-std=c99"] + avr.WARN),
            "library_flash_bytes": bench.library.flash_bytes,
            "library_sram_bytes": bench.library.sram_bytes,
            "bench_firmware_flash_bytes": fw_flash,
            "bench_firmware_sram_bytes": fw_sram,
            "flight_firmware_flash_bytes": flight["flash_bytes"],
            "flight_firmware_sram_bytes": flight["sram_bytes"],
            "marker_overhead_cycles": bench.overhead_cycles,
            "functions": funcs,
            "flight_firmware_tick": tick,
            "budget": (budget := flight["budget"]),
            "within_budget": {
                "flight_firmware_tick_cycles": tick["worst_cycles"] <= budget["flight_firmware_tick_cycles"],
                "fh_manipulator_control_cycles": funcs["fh_manipulator_control"]["cycles_max"]
                <= budget["fh_manipulator_control_cycles"],
                "library_flash_bytes": bench.library.flash_bytes <= budget["library_flash_bytes"],
                "library_sram_bytes": bench.library.sram_bytes <= budget["library_sram_bytes"],
                "flight_firmware_flash_bytes": flight["flash_bytes"] <= budget["flight_firmware_flash_bytes"],
                "flight_firmware_sram_bytes": flight["sram_bytes"] <= budget["flight_firmware_sram_bytes"],
            },
        }
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)


def arduino_figures(params: Params, build: Path, say=None) -> dict:
    """The ``flyinghand arduino`` figures: the library and the bench firmware built and every function run
    in simavr (``avr_figures``), then the two example sketches built against the Arduino core and run.

    Parameters
    ----------
    params : Params
        The parameter set.
    build : Path
        The build folder (``bench/``, ``sketch/``, ``sketch_gripper/`` inside).
    say : callable, optional
        Called with one line per step.

    Returns
    -------
    dict
        ``avr_figures``'s keys plus ``sketch`` and ``gripper_sketch``: flash and SRAM bytes and the serial
        output of 2 s (manipulator) and 1 s (gripper) simulated.
    """
    say = say or (lambda msg: None)
    say("building the Arduino library (-Werror) and the bench firmware; running every function in simavr")
    figs = avr_figures(params, build / "bench")
    say("building the example sketch against the Arduino core and running it in simavr (2 s simulated)")
    lib = build / "sketch" / "FlyingHand"
    write_tree(lib, arduino_files(params))
    harness = avr.build_harness(build / "bench")
    sketches = (("sketch", "ManipulatorImpedance", "sketch", 2.0, {0: 2500, 1: 2500, 2: 2500}),
                ("gripper_sketch", "GripperImpedance", "sketch_gripper", 1.0, {3: 2000}))
    for key, name, folder, seconds, adc in sketches:
        elf = avr.build_sketch(lib, build / folder, name)
        flash, sram = avr.firmware_size(elf)
        out = avr.run_sketch(elf, harness, seconds, adc)
        figs[key] = {"name": name, "flash_bytes": flash, "sram_bytes": sram, "serial_output": out.strip().splitlines()}
    return figs


def generated_tree(params: Params, build_dir: Path | None = None) -> dict[str, str]:
    """Relative path (under generated/) -> text for the whole generated tree.

    Parameters
    ----------
    params : Params
        The parameter set.
    build_dir : Path, optional
        The AVR build folder.

    Returns
    -------
    dict of str to str
        The host C, the Arduino library and ``MANIFEST.json``.
    """
    files = {}
    for rel, text in library_files(HOST, params).items():
        files["c/" + rel] = text
    for rel, text in arduino_files(params).items():
        files["arduino/FlyingHand/" + rel] = text
    ops = op_counts(params)
    manifest = {
        "_generated_by": "flyinghand_sym (flyinghand generate). Do not edit: edit the model and regenerate.",
        "input_hash": hashlib.sha256((source_digest() + params.digest()).encode()).hexdigest(),
        "source_digest": source_digest(),
        "params_digest": params.digest(),
        "tools": tool_versions(),
        "functions": {e.name: {"targets": list(e.targets), "paper": e.function(params).paper_ref,
                               "ops": ops[e.name]} for e in entries()},
        "files": {rel: hashlib.sha256(text.encode()).hexdigest() for rel, text in sorted(files.items())},
        "arduino": avr_figures(params, build_dir),
    }
    files["MANIFEST.json"] = json.dumps(manifest, indent=2, sort_keys=True) + "\n"
    return files
