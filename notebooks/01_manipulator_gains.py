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
# # 01 Manipulator gains
#
# Choose the natural frequency w and damping ratio z of the manipulator's impedance loop (13),
# m p'' + D p' + K (p - p*) = d with K = m w^2, D = 2 z m w (m the design mass: the effector with what it
# carries over the hybrid states). The table shows K and D, the poles, the passivity indices, the loop
# sampled at the Arduino's rate (zero-order hold, one sample of delay) and its largest stable sample time,
# each requirement of `[requirements]` against its bound, and the AVR cycles of what the flight firmware
# runs for it (`fh_manipulator_impedance` every tick, `fh_manipulator_kinematics` in the background)
# against the loop period. The last cell writes the choice to
# `chosen_gains.toml` in the folder the notebook runs in (its `[gains.manipulator]` table; the other loops'
# tables already there are kept), which every `flyinghand` command takes with `--params` and notebooks 04
# and 05 read. Gains the verification fails are refused with the reason, and nothing is written.

# %% [markdown]
# The plant: the defaults, or your own flying hand's parameter files, merged in order (the list below, or the
# `FLYINGHAND_PARAMS` environment variable). Every design, check and file of this notebook is of that plant.

# %%
from IPython.display import Markdown, display

from flyinghand_sym import tuning

PARAMS_FILES = tuning.params_files()  # your plant's files, e.g. ["my_hand.toml"]; [] for the defaults
params = tuning.plant(PARAMS_FILES)
display(Markdown(tuning.plant_markdown(params)))
natural_frequency = params.gains.manipulator.natural_frequency  # rad/s: the plant's own, to start from
damping_ratio = params.gains.manipulator.damping_ratio  # -

# %%
res = tuning.show(params, "manipulator", natural_frequency, damping_ratio)

# %% [markdown]
# With ipywidgets the sliders redo the design when you let go of them (without it, change the variables above).

# %%
panel = tuning.sliders(lambda natural_frequency, damping_ratio: tuning.show(
    params, "manipulator", natural_frequency, damping_ratio), natural_frequency, damping_ratio, 80.0)
panel

# %%
w, z = tuning.chosen(panel, natural_frequency, damping_ratio)
p = tuning.write_gains("chosen_gains.toml", plant=params, choices={"manipulator": (w, z)})
print(f"wrote chosen_gains.toml: w = {p.gains.manipulator.natural_frequency:g} rad/s, "
      f"z = {p.gains.manipulator.damping_ratio:g}")
