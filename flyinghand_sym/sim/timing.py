"""The controllers' common time base: the tick (the fastest common rate) and the frame (the slowest common
period), and the mission's pre-flight checks that rest on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..control.impedance import LOOPS, loop_rate
from ..params import ParameterError, Params
from .layout import NOISE_SAMPLES, check_log_size, link_delay_samples, log_layout
from .mission import Mission, MissionError, check_feasible


@dataclass(frozen=True)
class Timing:
    """The run's time base: tick (s), ticks per frame, samples per controller, integrator and its step (s), the
    plant's fastest mode and the friction's fastest (rad/s)."""
    tick: float  # s
    ticks_per_frame: int
    every: dict  # controller -> ticks between its samples
    substeps: int  # integrator steps per tick
    step: float  # s
    fastest_mode: float  # rad/s, |lambda| max of the plant at the closed grasp
    method: str = "rk4"  # "rk4" or "ros2"
    friction_mode: float = 0.0  # rad/s, the fastest mode mostly in the friction's bristle states


def _rate_int(name: str, r: float) -> int:
    k = round(r)
    if abs(r - k) > 1e-9 or k <= 0:
        raise ParameterError(f"{name} = {r:g}: the simulation needs whole-hertz controller rates, at least 1 (Hz)")
    return k


def controller_timing(params: Params) -> tuple[float, int, dict]:
    """The tick (the fastest common rate of the controllers), ticks per frame (the slowest common period) and
    each controller's ticks between samples.

    Parameters
    ----------
    params : Params
        The parameter set (the attitude, UAV and firmware rates, whole Hz).

    Returns
    -------
    (float, int, dict)
        tick (s), ticks per frame, {controller: ticks per sample}. Raises ParameterError for rates with no
        common tick of 50 us or more.
    """
    # one clock per rate the loops of the registry run at (control.impedance.LOOPS), fastest first
    loops = sorted(LOOPS, key=lambda lp: -loop_rate(params, lp.name))
    rates = {lp.clock: _rate_int(lp.rate_key, loop_rate(params, lp.name)) for lp in loops}
    lcm = math.lcm(*rates.values())
    gcd = math.gcd(*rates.values())
    if lcm > 20000:
        raise ParameterError(f"controller rates {rates} Hz share no tick of 50 us or more; choose rates with a "
                              "common multiple at or below 20 kHz")
    return 1.0 / lcm, lcm // gcd, {k: lcm // r for k, r in rates.items()}


def preflight(params: Params, mission: Mission, controllers: bool = True,
              duration: float | None = None) -> tuple[float, int, dict]:
    """Every check a mission passes before anything is built or written (MissionError / ParameterError,
    one line): it can be flown (``check_feasible``, with the controllers on), the controller rates share
    a tick, the duration holds at least one log frame and its time series fits. Returns
    ``controller_timing(params)``.

    Parameters
    ----------
    params : Params
        The parameter set.
    mission : Mission
        The mission.
    controllers : bool, default True
        The controllers fly it (else only the timing is checked).
    duration : float, optional
        Simulated time (s), the mission's by default.

    Returns
    -------
    (float, int, dict)
        ``controller_timing(params)``.
    """
    if controllers:
        check_feasible(mission, params)
    tick, n, every = controller_timing(params)
    total = mission.duration if duration is None else duration
    if round(total / (tick * n)) < 1:
        raise MissionError(f"mission duration = {total:g}: shorter than one frame of the controllers' common period "
                           f"({tick * n * 1e3:g} ms); give at least {tick * n:g} s (s)")
    check_log_size(total, tick, log_layout(params).n)
    link_delay_samples(params)
    if params.firmware.adc_noise > 0 and n // every["firmware"] > NOISE_SAMPLES:
        raise ParameterError(f"firmware.adc_noise = {params.firmware.adc_noise:g}: the readings' noise is "
                             f"simulated for at most {NOISE_SAMPLES} firmware samples a frame, and this frame of the "
                             f"controllers' common period has {n // every['firmware']} (choose rates with a shorter "
                             "common period) (LSB)")
    return tick, n, every


