"""What every command checks before it works, in one place: so that ``verify`` passes only where every
command accepts the parameters, and every command refuses with the same line.

The checks, in the order the commands make them:

- ``workspace``: the delta has a reachable workspace and ``manipulator.home`` is in it
  (``numeric.workspace.require_workspace``);
- ``firmware``: the flight firmware can be built from the parameters (``codegen.firmware.firmware_constants``:
  the setpoint box about home within the workspace, with how to fix it in numbers; Timer 5's tick; the
  default grasp's closing and its feed-forward);
- ``fit``: the flight firmware, built with avr-gcc and run in simavr under the ground station's traffic, fits
  the board: its flash and static SRAM, and its worst tick within ``requirements.max_tick_share`` of the
  period (``codegen.fit``; cached), a refusal naming a loop rate at which it was measured to fit;
- ``mission``: the mission can be flown (``sim.timing.preflight``: the hover trim over the stroke box, the
  clearances, the stroke box within the setpoint box and the workspace, each segment within the rotors'
  thrust; the controllers' common tick; the log's size).

``generate`` and ``arduino`` make the first three, ``simulate``, ``tune``, ``link`` and the others the first two
and (``simulate``) the mission's on its mission; ``verify`` and ``report`` all four on the default mission (or
the one given) and show each as a criterion.
"""

from __future__ import annotations

from .params import FlyingHandError, ParameterError, Params


def _board(params: Params, fit: bool) -> list[tuple[str, Exception | None]]:
    """The board's checks in order, each with the error it raises (None when it passes), stopping at the
    first that fails: a later check needs what an earlier one accepts."""
    from .codegen.firmware import firmware_constants
    from .codegen.fit import fit_refusal
    from .numeric.workspace import require_workspace

    def measured(p):
        why = fit_refusal(p)
        if why:
            raise ParameterError(why)

    out = []
    for name, check in (("workspace", require_workspace), ("firmware", firmware_constants),
                        ("fit", measured))[: 3 if fit else 2]:
        try:
            check(params)
            out.append((name, None))
        except FlyingHandError as e:   # ParameterError; ToolchainError (exit 3) when the fit cannot be measured
            out.append((name, e))
            break
    return out


def board_refusals(params: Params, fit: bool = True) -> list[tuple[str, str | None]]:
    """The board's checks: (check, refusal or None), a later one unchecked (not listed) when an earlier one
    refuses.

    Parameters
    ----------
    params : Params
        The parameter set.
    fit : bool, default True
        Also the flight firmware's measured fit (``codegen.fit``: built with avr-gcc, run in simavr).

    Returns
    -------
    list of (str, str or None)
        ``workspace``, ``firmware`` and ``fit``.
    """
    return [(name, None if e is None else str(e)) for name, e in _board(params, fit)]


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
    if all(r is None for _, r in out) and len(out) == 3:
        out.append(("mission", mission_refusal(params, mission)))
    return out


def require_board(params: Params, fit: bool = False) -> None:
    """Raise the board's first refusal (ParameterError, exit 2; ToolchainError, exit 3, when the fit cannot be
    measured), as every command does before work.

    Parameters
    ----------
    params : Params
        The parameter set.
    fit : bool, default False
        Also the flight firmware's measured fit, as generate and arduino check it (they build the firmware).
    """
    for _, e in _board(params, fit):
        if e is not None:
            raise e
