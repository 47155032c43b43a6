"""Other vehicles and hands from the same toolkit: the paper's '+' (the defaults), the X of examples/quad_x.toml,
the hexarotor of examples/hexarotor_x.toml and its fully actuated tilted version, and the four-finger gripper of
examples/four_finger_gripper.toml on the '+', measured in one run: the host C of the multirotor's functions
(their cost grows with the rotors) and of the gripper's dynamics (with the contacts), the board's functions on
the AVR (the Arduino library holds neither, so its cycles are the same for every one: generate measures them
in simavr for each), and the short and the default missions' real-time factor, warm.

``python benchmarks/run.py --vehicles`` re-measures this section only (about 5 minutes here).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VEHICLES = (("the paper's '+' (the defaults)", None), ("X, examples/quad_x.toml", "examples/quad_x.toml"),
            ("hexarotor, examples/hexarotor_x.toml", "examples/hexarotor_x.toml"),
            ("tilted hexarotor (fully actuated), examples/tilted_hexarotor.toml", "examples/tilted_hexarotor.toml"),
            ("four-finger gripper on the '+', examples/four_finger_gripper.toml", "examples/four_finger_gripper.toml"))
HOST_FUNCS = ("fh_quad_mixer", "fh_quad_allocate", "fh_quad_dynamics", "fh_gripper_dynamics")
BOARD_FUNCS = ("fh_manipulator_control", "fh_gripper_control")
WARM_RUNS = 3


def _load(path):
    from flyinghand_sym.params import load_params

    return load_params(ROOT / path) if path else load_params()


def _missions():
    from flyinghand_sym.sim.mission import load_mission

    return {"short": load_mission(ROOT / "flyinghand_sym" / "data" / "mission_short.toml"),
            "default": load_mission()}


def vehicles_bench(_params=None) -> dict:
    """Each vehicle's figures (see the module's text).

    Parameters
    ----------
    _params : Params, optional
        Not used: each vehicle has its own parameter set (the section runner passes the defaults).

    Returns
    -------
    dict
        Per vehicle: ``rotors``, ``rank``, ``halfspaces`` (of the wrench set, five or six rotors), ``contacts``
        (the hand's),
        ``host_ns`` (ns per call), ``avr`` (cycles_max, flash bytes per board function),
        ``missions`` (per mission: best-of wall s, real-time factor, events s, goal reached).
    """
    from run import host_c_bench  # benchmarks/run.py

    from flyinghand_sym.models import quadrotor as qm
    from flyinghand_sym.models.gripper import n_contacts
    from flyinghand_sym.sim import run
    from flyinghand_sym.sim.output import outcome

    out = {}
    missions = _missions()
    for name, path in VEHICLES:
        p = _load(path)
        q = p.quadrotor
        print(f"  {name}: host C", flush=True)
        with tempfile.TemporaryDirectory() as tmp:
            ns = host_c_bench(p, Path(tmp) / "host")
            print(f"  {name}: flyinghand generate (the board's functions in simavr)", flush=True)
            cmd = [sys.executable, "-m", "flyinghand_sym.cli", "generate", "--no-cache", "--out", str(Path(tmp) / "g")]
            if path:
                cmd += ["--params", str(ROOT / path)]
            subprocess.run(cmd, check=True, capture_output=True, text=True)
            fns = json.loads((Path(tmp) / "g" / "MANIFEST.json").read_text())["arduino"]["functions"]
        row = {"rotors": len(q.rotors), "rank": qm.allocation_rank(q), "contacts": n_contacts(p.gripper),
               "halfspaces": (len(qm.wrench_set(q)["support"]) if len(q.rotors) > 4 and not qm.fully_actuated(q)
                              else None),
               "host_ns": {f: ns[f] for f in HOST_FUNCS},
               "avr": {f: {"cycles_max": fns[f]["cycles_max"], "flash_bytes": fns[f]["flash_bytes"]}
                       for f in BOARD_FUNCS},
               "missions": {}}
        for mname, mission in missions.items():
            print(f"  {name}: the {mname} mission, warm", flush=True)
            res = run.simulate(p, mission)                         # builds and compiles the frame
            walls = [run.simulate(p, mission).wall_time_s for _ in range(WARM_RUNS)]
            row["missions"][mname] = {"wall_s": min(walls), "duration_s": mission.duration,
                                      "real_time_factor": mission.duration / min(walls),
                                      "events_s": [e["time_s"] for e in res.events if e["after"]],
                                      "goal_reached": bool(outcome(res)["goal"]["reached"])}
        out[name] = row
    return out


def vehicles_section(r: dict) -> str:
    """The section's Markdown.

    Parameters
    ----------
    r : dict
        ``vehicles_bench``'s result.

    Returns
    -------
    str
        The section.
    """
    names = [n for n, _ in VEHICLES if n in r]        # the file's order (results.json sorts its keys)
    base = r[names[0]]
    lines = ["## Vehicles and hands: the '+', the X, a hexarotor, a tilted one and a four-finger gripper", "",
             "Each vehicle is its rotor list and each hand its finger list (docs/VEHICLE.md); everything else is the "
             "defaults'. Host C: ns per "
             "call (the ratio against the '+'); the board's functions: cycles at worst in simavr, as "
             "`flyinghand generate` measured them for each vehicle; the missions: best of "
             f"{WARM_RUNS} warm runs.", "",
             "| vehicle | rotors | rank | hand contacts | " + " | ".join(f"`{f}` (ns)" for f in HOST_FUNCS)
             + " | " + " | ".join(f"`{f}` (cycles)" for f in BOARD_FUNCS)
             + " | short mission (9 s) | default mission (20 s) |",
             "|---|---|---|---|" + "---|" * (len(HOST_FUNCS) + len(BOARD_FUNCS) + 2)]
    for n in names:
        v = r[n]
        host = " | ".join(f"{v['host_ns'][f]:.0f} ({v['host_ns'][f] / base['host_ns'][f]:.2f}x)" for f in HOST_FUNCS)
        board = " | ".join(f"{v['avr'][f]['cycles_max']:,}" for f in BOARD_FUNCS)
        ms = " | ".join(f"{m['real_time_factor']:.1f}x real time ({m['wall_s']:.2f} s); events "
                        + ", ".join(f"{t:.2f}" for t in m["events_s"]) + " s"
                        + ("" if m["goal_reached"] else "; goal NOT reached")
                        for m in (v["missions"]["short"], v["missions"]["default"]))
        rank = f"{v['rank']}" + (f", {v['halfspaces']} half-spaces" if v["halfspaces"] else "")
        lines.append(f"| {n} | {v['rotors']} | {rank} | {v['contacts']} | {host} | {board} | {ms} |")
    hexa = r[names[2]]
    ratio = hexa["host_ns"]["fh_quad_allocate"] / base["host_ns"]["fh_quad_allocate"]
    us = hexa["host_ns"]["fh_quad_allocate"] / 1000
    lines += ["", f"Reading: the hexarotor's allocation costs {ratio:.1f}x the '+' layout's on the host (the priority "
              "over the wrench set's half-spaces, then the free thrusts by elimination): "
              f"{us:.2f} us a call, once per attitude tick. The board's functions are the same code for every "
              "vehicle, so their cycles are too."]
    if len(names) > 3:
        full = r[names[3]]
        lines[-1] += (f" The tilted hexarotor allocates the whole wrench (E^-1 w and two fractions) in "
                      f"{full['host_ns']['fh_quad_allocate']:.0f} ns, "
                      f"{full['host_ns']['fh_quad_allocate'] / hexa['host_ns']['fh_quad_allocate']:.2f}x the "
                      "cascade's hexarotor's.")
    x = r[names[1]]["host_ns"]["fh_quad_dynamics"] / base["host_ns"]["fh_quad_dynamics"]
    lines[-1] += (f" The X's dynamics cost {x:.2f}x the '+' layout's"
                  + (": every rotor has both an x and a y arm, so fewer of the mixer's entries are zero." if x > 1.2
                     else ", within the timing's spread (a few ns of tens)."))
    if len(names) > 4:
        hand, gd = r[names[4]], "fh_gripper_dynamics"
        rtf = [v["missions"]["default"]["real_time_factor"] for v in (hand, base)]
        # the four-finger row flies the '+' layout's own multirotor code: its ratios there are the run's spread
        spread = [hand["host_ns"][f] / base["host_ns"][f] for f in HOST_FUNCS if f != gd]
        lines[-1] += (f" The four-finger hand's {hand['contacts']} contacts make its gripper dynamics cost "
                      f"{hand['host_ns'][gd] / base['host_ns'][gd]:.2f}x the paper's hand's "
                      f"({base['contacts']} contacts), and its default mission runs at {rtf[0] / rtf[1]:.2f}x "
                      "the paper's real-time factor. That row runs the '+' layout's multirotor functions, the same "
                      f"code as the first row: their {min(spread):.2f}x to {max(spread):.2f}x there is how far this "
                      "machine's speed moved during the run, so read the host ratios within that spread.")
    lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    print(vehicles_section(vehicles_bench()))
