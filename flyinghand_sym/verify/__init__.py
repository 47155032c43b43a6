"""The verification of every loop: passivity, poles, sampled loops, sweeps, and the reports."""

from __future__ import annotations

from ..params import Params


def verify_all(params: Params, progress=None) -> dict:
    """Every subsystem's verification (the same results for ``verify`` and ``report``).

    Parameters
    ----------
    params : Params
        The parameter set.
    progress : callable, optional
        Called with one line per step.

    Returns
    -------
    dict
        ``uav``, ``attitude``, ``manipulator``, ``gripper``: each subsystem's typed verdict.
    """
    from .attitude import verify_attitude
    from .gripper import verify_gripper
    from .manipulator import verify_manipulator
    from .uav import verify_uav

    return {"uav": verify_uav(params, progress=progress), "attitude": verify_attitude(params, progress=progress),
            "manipulator": verify_manipulator(params, progress=progress),
            "gripper": verify_gripper(params, progress=progress)}
