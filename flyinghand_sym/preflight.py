"""What every command checks before it works, in one place: so that ``verify`` passes only where every
command accepts the parameters, and every command refuses with the same line.

The checks, in the order the commands make them:

- ``workspace``: the delta has a reachable workspace and ``manipulator.home`` is in it
  (``numeric.workspace.require_workspace``);
- ``firmware``: the flight firmware can be built from the parameters (``codegen.firmware.firmware_constants``:
  the setpoint box about home within the workspace, with how to fix it in numbers; Timer 5's tick; the
  default grasp's closing and its feed-forward);
- ``mission``: the mission can be flown (``sim.timing.preflight``: the hover trim over the stroke box, the
  clearances, the stroke box within the setpoint box and the workspace, each segment within the rotors'
  thrust; the controllers' common tick; the log's size).

``generate`` and ``arduino`` make the first two, ``simulate`` all three on its mission, ``verify`` and
``report`` all three on the default mission (or the one given) and show each as a criterion.
"""

from __future__ import annotations

from .params import ParameterError, Params


def board_refusals(params: Params) -> list[tuple[str, str | None]]:
    """The workspace's and the firmware's checks: (check, refusal or None), the firmware's unchecked (None
    is not claimed) when the workspace already refuses.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    list of (str, str or None)
        ``workspace`` and ``firmware``.
    """
    from .codegen.firmware import firmware_constants
    from .numeric.workspace import require_workspace

    out = []
    for name, check in (("workspace", require_workspace), ("firmware", firmware_constants)):
        try:
            check(params)
            out.append((name, None))
        except ParameterError as e:
            out.append((name, str(e)))
            break
    return out


def mission_refusal(params: Params, mission=None) -> str | None:
    """The simulation's pre-flight checks of ``mission`` (the default mission when None).

    Parameters
    ----------
    params : Params
        The parameter set.
    mission : Mission, optional
        The mission.

    Returns
    -------
    str or None
        The refusal, None when it can be flown.
    """
    from .sim.mission import load_mission
    from .sim.timing import preflight

    try:
        preflight(params, load_mission() if mission is None else mission)
    except ParameterError as e:   # MissionError is one
        return str(e)
    return None


def checks(params: Params, mission=None) -> list[tuple[str, str | None]]:
    """Every check, in order: the board's, then (when they pass) the mission's.

    Parameters
    ----------
    params : Params
        The parameter set.
    mission : Mission, optional
        The mission (the default one when None).

    Returns
    -------
    list of (str, str or None)
        (check, refusal or None).
    """
    out = board_refusals(params)
    if all(r is None for _, r in out) and len(out) == 2:
        out.append(("mission", mission_refusal(params, mission)))
    return out


def require_board(params: Params) -> None:
    """Raise the board's first refusal (ParameterError, exit 2), as generate and arduino do before work.

    Parameters
    ----------
    params : Params
        The parameter set.
    """
    for _, refusal in board_refusals(params):
        if refusal:
            raise ParameterError(refusal)
