# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 04 The mission with the chosen gains
#
# Runs the paper's mission (approach, dock, grasp, pull the object off the wall, fly away) with the
# gains of `chosen_gains.toml`, which it reads from the folder it runs in (written by notebooks 01-03; the
# defaults when it is missing; it writes nothing there but the mission's outputs) and shows
# the UAV's tracking in F_i (the paper's Fig. 3), the end effector's in F_m (Fig. 4), the loops' storage
# functions against the energy supplied at their ports (and the contacts' friction, which only
# dissipates), and the contacts.

# %%
from pathlib import Path

from IPython.display import Image, Markdown, display

from flyinghand_sym import tuning
from flyinghand_sym.sim.mission import load_mission
from flyinghand_sym.sim.output import summary, write_outputs
from flyinghand_sym.sim.run import simulate

PARAMS_FILES = tuning.params_files()  # your plant's files, e.g. ["my_hand.toml"]; [] for the defaults
params = tuning.load_chosen("chosen_gains.toml", PARAMS_FILES)
display(Markdown(tuning.plant_markdown(params)))
mission = load_mission()          # or load_mission("my_mission.toml")
out = Path("mission_run")

# %%
res = simulate(params, mission)
paths = write_outputs(res, out)
s = summary(res)
ev = s["events_vs_paper"]
display(Markdown(
    f"| | simulated | paper |\n|---|---|---|\n"
    f"| contact (dock) | {ev['dock']['simulated_s']:.2f} s | 6.7 s |\n"
    f"| object detached | {ev['aerial_grasp']['simulated_s']:.2f} s | 11 s |\n"
    f"| object dropped | {s['object_dropped']['dropped']} | no |\n"
    f"| slip in the hand (largest) | {s['slip_in_hand']['max_mm']:.2f} mm | |\n"
    f"| friction dissipated | {s['passivity_along_trajectory']['fric']['dissipated_J'] * 1e3:.2f} mJ | |\n"
    f"| fastest mode (friction's) | {s['fastest_mode_rad_s']:.0f} ({s['friction_fastest_mode_rad_s']:.0f}) rad/s | |\n"
    f"| mission goal reached | {s['goal']['reached']} | |\n"
    f"| wall time | {s['wall_s']:.2f} s ({s['real_time_factor']:.1f}x real time) | |"))
for e in res.events:
    print(f"{e['time_s']:7.3f} s  {e['reason']}")

# %%
for name in ("fig3_uav_tracking.png", "fig4_manipulator_tracking.png", "storage.png", "contacts.png"):
    display(Image(filename=str(out / name)))
