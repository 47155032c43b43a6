"""MuJoCo against our compiled plant: the full side-by-side check (``flyinghand_sym.mjcf.compare``) over the
default mission's first 2 s of free flight and random smooth inputs, at three arm link masses, with both
engines' speed on the same flight, measured in one run.

``python benchmarks/run.py --mujoco`` re-measures this section only (about 3 minutes here).
"""

from __future__ import annotations

from pathlib import Path

from flyinghand_sym.mjcf import compare, squeeze

ROOT = Path(__file__).resolve().parents[1]


def mujoco_bench(params) -> dict:
    """The side-by-side check at full size; its convergence plot written to benchmarks/mujoco_crosscheck.png.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    dict
        ``compare.cross_check``'s result without its time series, and MuJoCo's version.
    """
    import mujoco

    res = compare.cross_check(params, duration=2.0, progress=lambda m: print("  " + m, flush=True))
    res.pop("_series")
    print("  contacts: the closed grasp's squeeze and its frictionless pull-off", flush=True)
    res["contact"] = squeeze.squeeze_check(params)
    (ROOT / "benchmarks" / "mujoco_crosscheck.png").write_bytes(compare.convergence_plot(res))
    (ROOT / "benchmarks" / "mujoco_contact.png").write_bytes(squeeze.pull_plot(res["contact"]))
    res["mujoco_version"] = mujoco.__version__
    return res


def _contact(r: dict) -> str:
    return f"### Contacts\n\n{squeeze.markdown(r['contact'])}" if "contact" in r else ""


def mujoco_section(r: dict) -> str:
    """BENCHMARKS.md's section of the MuJoCo cross-check.

    Parameters
    ----------
    r : dict
        ``mujoco_bench``'s result.

    Returns
    -------
    str
        Markdown.
    """
    s = r["speed"]
    ratio = s["mujoco"]["real_time_factor"] / s["ours"]["real_time_factor"]
    return f"""
## The flying hand in MuJoCo {r['mujoco_version']}, side by side (`flyinghand export-mjcf --check`)

The MJCF model written from the parameters (`flyinghand_sym.mjcf.model`), contacts off, under the default
mission's first {r['inputs']['recorded']['seconds']:g} s of free flight as its controllers drove our plant
(the recorded rotor thrusts and joint torques), and under random smooth inputs about them
({r['inputs']['random smooth']['seconds']:g} s: without feedback they tip the UAV and drop the effector out of
its workspace within a second).

{compare.markdown(r)}
{_contact(r)}
MuJoCo's speed is of its lighter model (the UAV, the delta's arm links and the lumped effector) at the step the
check needs; ours is the whole flying hand (the gripper's fingers and tendon, the object, the friction states)
at the mission's step: MuJoCo's real-time factor is {ratio:.2g}x ours here. The plot
(`benchmarks/mujoco_crosscheck.png`) shows the errors against the arm link mass: the joint rates' error falls
in proportion to it (our arms are massless); at the lightest links the soft loop closure's error takes over
the angles'. The contacts' plot (`benchmarks/mujoco_contact.png`) shows the pull that holds the object at
each step out of the hand in both engines.
"""
