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
# # 03 Gripper gains
#
# Choose the natural frequency w and damping ratio z of the gripper's impedance loop on the tendon
# coordinate (13), m_h s'' + D_h s' + K_h (s - s*) = d with K_h = m_h w^2, D_h = 2 z m_h w (m_h the
# motor and spool reflected to the tendon). The table shows K_h and D_h, the poles, the passivity
# indices, the loop sampled at the Arduino's rate and its largest stable sample time, and the AVR cycles
# of `fh_gripper_control` against the loop period. The last cell writes the choice to
# `chosen_gains.toml` in the folder the notebook runs in (its `[gains.gripper]` table; the other loops'
# tables already there are kept), which notebooks 04 and 05 read. Gains the verification fails (a tendon
# loop slower than the manipulator's, `requirements.gripper_over_manipulator`) are refused with the reason.

# %% [markdown]
# The plant: the defaults, or your own flying hand's parameter files, merged in order (the list below, or the
# `FLYINGHAND_PARAMS` environment variable). Every design, check and file of this notebook is of that plant.

# %%
from IPython.display import Markdown, display

from flyinghand_sym import tuning

PARAMS_FILES = tuning.params_files()  # your plant's files, e.g. ["my_hand.toml"]; [] for the defaults
params = tuning.plant(PARAMS_FILES)
display(Markdown(tuning.plant_markdown(params)))
natural_frequency = params.gains.gripper.natural_frequency  # rad/s: the plant's own, to start from
damping_ratio = params.gains.gripper.damping_ratio  # -

# %%
res = tuning.show(params, "gripper", natural_frequency, damping_ratio)

# %% [markdown]
# With ipywidgets the sliders redo the design when you let go of them (without it, change the variables above).

# %%
panel = tuning.sliders(lambda natural_frequency, damping_ratio: tuning.show(
    params, "gripper", natural_frequency, damping_ratio), natural_frequency, damping_ratio, 120.0)
panel

# %%
w, z = tuning.chosen(panel, natural_frequency, damping_ratio)
p = tuning.write_gains("chosen_gains.toml", plant=params, choices={"gripper": (w, z)})
print(f"wrote chosen_gains.toml: w = {p.gains.gripper.natural_frequency:g} rad/s, "
      f"z = {p.gains.gripper.damping_ratio:g}")
