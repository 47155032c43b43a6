# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.7
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 05 Arduino export
#
# Regenerates the Arduino library (float C, the `fh_*` API, the example sketches and the flight firmware)
# with the parameters of `chosen_gains.toml`, which it reads from the folder the notebook runs in
# (written by notebooks 01-03; the defaults when it is missing), and builds and runs in simavr what you
# will flash: every function (flash, static SRAM, peak stack and cycles per call), the two example sketches against the
# Arduino core, and the flight firmware flown in the loop with the simulated plant. Needs the Debian
# packages `gcc-avr avr-libc binutils-avr simavr libsimavr-dev arduino-core-avr` (`scripts/setup.sh`
# installs them).
#
# The gains are run-time inputs of the library's functions (`fh_manipulator_impedance(..., K, D, ...)`,
# `fh_gripper_control(..., K_h, D_h, ...)`): the chosen ones are the sketches' and the firmware's
# constants at boot, and the ground station can send others over the link (the `gains` message) within the
# range the firmware accepts; changing them needs no new library.

# %%
from pathlib import Path

from IPython.display import Markdown, display

from flyinghand_sym import tuning
from flyinghand_sym.codegen.arduino import arduino_files
from flyinghand_sym.codegen.firmware import firmware_constants
from flyinghand_sym.codegen.generate import arduino_figures
from flyinghand_sym.fileio import write_tree
from flyinghand_sym.params import default_params
from flyinghand_sym.pil.compare import fly_both
from flyinghand_sym.sim.mission import load_mission

PARAMS_FILES = tuning.params_files()  # your plant's files, e.g. ["my_hand.toml"]; [] for the defaults
params = tuning.load_chosen("chosen_gains.toml", PARAMS_FILES)
display(Markdown(tuning.plant_markdown(params)))
library = Path("FlyingHand_chosen")

# %%
write_tree(library, arduino_files(params), prune=True)
print(f"wrote the Arduino library to {library}/ ({sum(1 for p in library.rglob('*') if p.is_file())} files)")
figs = arduino_figures(params, Path("avr_build"), say=print)

# %%
rate = params.firmware.loop_rate
period = params.firmware.cpu_frequency / rate
rows = "\n".join(
    f"| `{name}` | {f['cycles_max']} | {f['us_per_call_at_16MHz']:.0f} | {100 * f['cycles_max'] / period:.0f} % | "
    f"{f['flash_bytes']} | {f['stack_peak_bytes']} |" for name, f in figs["functions"].items())
display(Markdown(
    f"| function | cycles (worst) | us per call | of the {1e3 / rate:g} ms loop | flash (B) | peak stack (B) |\n"
    f"|---|---|---|---|---|---|\n{rows}\n\n"
    f"Library: {figs['library_flash_bytes']} B flash (budget {figs['budget']['library_flash_bytes']}), "
    f"{figs['library_sram_bytes']} B static SRAM (budget {figs['budget']['library_sram_bytes']})."))

# %% [markdown]
# The example sketches, built against the Arduino core and run in simavr (their first lines on the serial
# port):

# %%
for key in ("sketch", "gripper_sketch"):
    sk = figs[key]
    print(f"{sk['name']}: {sk['flash_bytes']} B flash, {sk['sram_bytes']} B SRAM; serial:")
    print("\n".join("    " + line for line in sk["serial_output"][:4]))

# %% [markdown]
# What the chosen parameters change in the flight firmware (`FlyingHandFirmware`), against the defaults:

# %%
mine, base = firmware_constants(params).as_dict(), firmware_constants(default_params()).as_dict()
changed = [f"| `{k}` | {base[k]} | {mine[k]} |" for k in mine if str(mine[k]) != str(base[k])]
display(Markdown("| constant | defaults | chosen |\n|---|---|---|\n" + "\n".join(changed) if changed
                 else "No constant of the firmware differs from the defaults'."))

# %% [markdown]
# The flight firmware built as you will flash it and flown in the loop: the mission's first 0.5 s with the
# plant simulated and the board in simavr, cycle by cycle (the whole mission: `flyinghand simulate --firmware`).

# %%
ref, pil, board = fly_both(params, load_mission(), duration=0.5)
b = pil.extra["firmware"]
display(Markdown(
    f"In the loop: {b['ticks']} ticks at {rate:g} Hz, the worst {b['worst_tick_cycles']} of the "
    f"{b['period_cycles']} cycles of a period ({100 * b['worst_load']:.1f} %), {b['overruns']} overruns, "
    f"{b['telemetry_frames']} telemetry frames back."))
