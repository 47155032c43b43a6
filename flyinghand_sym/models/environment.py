"""The environment: the object on the wall and the three hybrid states of the paper (Sec. II-F).

States: free flight (no contact wrench), dock (contact wrench through G, the object held by the wall),
aerial grasp (the object detached, moving with the hand; its inertia joins the system).

Guards, with hysteresis in force and in time so that contact chatter and impact bounces cannot toggle
the state:
- free flight -> dock when the summed contact normal force exceeds ``states.dock_on_force``;
- dock -> free flight when it stays below ``states.dock_off_force`` for ``states.lost_dwell`` (contact
  lost before detaching; a shorter dip is a bounce, counted in ``bounces``);
- dock -> aerial grasp when the pull on the object away from the wall exceeds ``object.release_force``
  while the grasp holds (normal force above ``dock_on_force``): the holder lets go, once;
- aerial grasp -> free flight when the grasp force stays below ``dock_off_force`` for ``lost_dwell``
  (object dropped).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

from ..params import Params


class Mode(IntEnum):
    """The hybrid states (paper Sec. II-F), numbered as the controllers' ``state`` input takes them."""

    FREE_FLIGHT = 0
    DOCK = 1
    AERIAL_GRASP = 2

    @property
    def label(self) -> str:
        """The state's name in logs, reports and JSON (``free_flight``, ``dock``, ``aerial_grasp``)."""
        return self.name.lower()


FREE_FLIGHT, DOCK, AERIAL_GRASP = Mode.FREE_FLIGHT, Mode.DOCK, Mode.AERIAL_GRASP
NAMES = {int(m): m.label for m in Mode}
STATES = {m.label: int(m) for m in Mode}


@dataclass
class Event:
    """A change of the hybrid state: when (s), from, to, and why (with the force that crossed its guard)."""
    time_s: float
    before: str
    after: str
    reason: str


@dataclass
class HybridState:
    """Hybrid-state machine of the flying hand; ``step`` takes the measured contact and pull forces."""

    params: Params
    state: int = FREE_FLIGHT
    detached: bool = False
    events: list = field(default_factory=list)
    bounces: int = 0  # dips of the contact force below dock_off_force shorter than lost_dwell
    low_since: float | None = None  # when the contact force went below dock_off_force (s), None above it

    def step(self, t: float, contact_force: float, pull_force: float, released: bool = False) -> int:
        """Advance at time t (s) with the summed contact normal force (N), the measured pull on the object
        along the wall normal (N) and whether the wall's clip has let go (the plant's own release, at the
        measured ``pull_force``); returns the new state. Every change is appended to ``events``; a dip of
        the contact force below ``dock_off_force`` that recovers within ``lost_dwell`` adds to ``bounces``."""
        s, o = self.params.states, self.params.object
        new, why = self.state, ""
        holding = self.state in (DOCK, AERIAL_GRASP)
        if holding and contact_force < s.dock_off_force:
            self.low_since = t if self.low_since is None else self.low_since
        elif self.low_since is not None:
            self.bounces += holding and contact_force >= s.dock_off_force
            self.low_since = None
        lost = self.low_since is not None and t - self.low_since >= s.lost_dwell - 1e-12
        if self.state == FREE_FLIGHT and not self.detached and contact_force > s.dock_on_force:
            new, why = DOCK, f"contact force {contact_force:.3g} N > {s.dock_on_force:g} N"
        elif self.state == DOCK and lost:
            new, why = FREE_FLIGHT, (f"contact force {contact_force:.3g} N < {s.dock_off_force:g} N for "
                                     f"{t - self.low_since:.3g} s (lost)")
        elif self.state == DOCK and (released or pull_force > o.release_force) and contact_force > s.dock_on_force:
            new, why = AERIAL_GRASP, (f"the clip let go at a pull of {pull_force:.4g} N (release force "
                                      f"{o.release_force:g} N)" if released else
                                      f"pull {pull_force:.4g} N > release force {o.release_force:g} N")
            self.detached = True
        elif self.state == AERIAL_GRASP and lost:
            new, why = FREE_FLIGHT, (f"grasp force {contact_force:.3g} N < {s.dock_off_force:g} N for "
                                     f"{t - self.low_since:.3g} s (object dropped)")
        if new != self.state:
            self.events.append(Event(t, NAMES[self.state], NAMES[new], why))
            self.state = new
            self.low_since = None
        return self.state
