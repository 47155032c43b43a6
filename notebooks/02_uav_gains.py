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
# # 02 UAV gains
#
# Choose the natural frequency w and damping ratio z of the UAV's position impedance loop (13),
# m_uav p'' + D p' + K (p - p*) = d with K = m_uav w^2, D = 2 z m_uav w per axis. The table shows K and
# D, the poles, the passivity indices and the loop sampled at the position loop's rate (the ground
# station, `quadrotor.control_rate`). The attitude loop under it must stay at least 5x faster (the
# paper's reduced model (5) assumes it; `requirements.attitude_over_position`): the ratio is shown under the
# design and follows the sliders. Its own design follows. Neither runs on the Arduino.
# The last cell writes both choices to `chosen_gains.toml` (in the folder the notebook runs in).

# %% [markdown]
# The plant: the defaults, or your own flying hand's parameter files, merged in order (the list below, or the
# `FLYINGHAND_PARAMS` environment variable). Every design, check and file of this notebook is of that plant.

# %%
from IPython.display import Markdown, display

from flyinghand_sym import tuning

PARAMS_FILES = tuning.params_files()  # your plant's files, e.g. ["my_hand.toml"]; [] for the defaults
params = tuning.plant(PARAMS_FILES)
display(Markdown(tuning.plant_markdown(params)))
natural_frequency = params.gains.uav.natural_frequency  # rad/s: the plant's own, to start from
damping_ratio = params.gains.uav.damping_ratio  # -
attitude_frequency = 25.0  # rad/s, the attitude loop under it (designed below)
attitude_damping = 0.8     # -

# %%
res = tuning.show(params, "uav", natural_frequency, damping_ratio, {"attitude": (attitude_frequency, attitude_damping)})

# %% [markdown]
# With ipywidgets the sliders redo the design when a slider is let go (without it, change the variables
# above); under the design, the ratio of the attitude loop's natural frequency to the one chosen, against
# the verification's requirement (`requirements.attitude_over_position`).

# %%
others = {"attitude": (attitude_frequency, attitude_damping)}
panel = tuning.sliders(lambda natural_frequency, damping_ratio: tuning.show(
    params, "uav", natural_frequency, damping_ratio, others), natural_frequency, damping_ratio, 10.0)
panel

# %% [markdown]
# The attitude loop (per body axis J e'' + K_w e' + K_R e = M, shown for pitch, the axis the manipulator
# loads) and its time-scale separation from the position loop.

# %%
att = tuning.show(params, "attitude", attitude_frequency, attitude_damping)

# %% [markdown]
# The choice goes to `chosen_gains.toml` in the folder the notebook runs in (the `[gains.uav]` and
# `[gains.attitude]` tables; the other loops' tables already there are kept). Notebooks 04 and 05 read it
# (`tuning.load_chosen`), and any command takes it with `--params chosen_gains.toml`. Gains the
# verification fails (here: an attitude loop less than 5x the position loop) are refused with the reason,
# and nothing is written.

# %%
w, z = tuning.chosen(panel, natural_frequency, damping_ratio)
chosen = tuning.with_gains(params, {"uav": (w, z), "attitude": (attitude_frequency, attitude_damping)})
print(tuning.separation_line(chosen, "attitude", "uav"))
p = tuning.write_gains("chosen_gains.toml", plant=params,
                       choices={"uav": (w, z), "attitude": (attitude_frequency, attitude_damping)})
print(f"wrote chosen_gains.toml: w = {p.gains.uav.natural_frequency:g} rad/s, "
      f"z = {p.gains.uav.damping_ratio:g}")
