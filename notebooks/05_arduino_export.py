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
# Regenerates the Arduino library (float C, the `fh_*` API, the example sketches) with the parameters of
# `chosen_gains.toml` (the defaults when it is missing), builds it with avr-gcc for the ATmega2560 and
# runs every function in simavr: flash, static SRAM, peak stack and cycles per call. Needs the Debian
# packages `gcc-avr avr-libc binutils-avr simavr libsimavr-dev` (`scripts/setup.sh` installs them).

# %%
from pathlib import Path

from IPython.display import Markdown, display

from flyinghand_sym import tuning
from flyinghand_sym.codegen.arduino import arduino_files
from flyinghand_sym.codegen.generate import avr_figures
from flyinghand_sym.fileio import write_tree

params = tuning.load_chosen("chosen_gains.toml")
library = Path("FlyingHand_chosen")

# %%
write_tree(library, arduino_files(params), prune=True)
print(f"wrote the Arduino library to {library}/ ({sum(1 for p in library.rglob('*') if p.is_file())} files)")
figs = avr_figures(params, Path("avr_build"))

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
