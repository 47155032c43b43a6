"""Hybrid-state guards: a scripted approach, dock with chatter, pull and carry switch exactly once each."""

import numpy as np

from flyinghand_sym.models.environment import (
    AERIAL_GRASP,
    DOCK,
    FREE_FLIGHT,
    HybridState,
)


def test_scripted_mission_switches_exactly_once(params, rng):
    h = HybridState(params)
    on, off = params.states.dock_on_force, params.states.dock_off_force
    release = params.object.release_force
    t = np.arange(0, 14, 1e-3)
    for ti in t:
        if ti < 6.7:            # approach: no contact, tiny sensor noise
            fc, pull = abs(rng.normal(0, 0.01)), 0.0
        elif ti < 6.8:          # impact: chatter straddling dock_on but never below dock_off
            fc, pull = on + 0.7 * (on - off) * np.sin(2 * np.pi * 200 * ti), 0.0
        elif ti < 10.0:         # grasp closing and holding
            fc, pull = 3.0 + rng.normal(0, 0.05), 0.5 * rng.random()
        elif ti < 11.0:         # pull ramps past the release force
            fc, pull = 3.0, (ti - 10.0) * 1.2 * release
        else:                   # carried away
            fc, pull = 2.5, release * 1.5
        h.step(ti, max(fc, 0.0), pull)
    changes = [(e.before, e.after) for e in h.events]
    assert changes == [("free_flight", "dock"), ("dock", "aerial_grasp")]
    assert 6.7 <= h.events[0].time_s < 6.71
    assert 10.8 < h.events[1].time_s < 10.9  # 1.2 release * (t - 10) > release at t = 10.83
    assert h.state == AERIAL_GRASP


def test_lost_contact_and_dropped_object(params):
    """Contact is lost, and the object dropped, when the force stays below dock_off_force for
    states.lost_dwell (0.1 s by default)."""
    h = HybridState(params)
    on, off = params.states.dock_on_force, params.states.dock_off_force
    dwell = params.states.lost_dwell
    assert h.step(0.0, 2 * on, 0.0) == DOCK
    assert h.step(0.1, (on + off) / 2, 0.0) == DOCK      # inside the hysteresis band: stays
    assert h.step(0.2, off / 2, 0.0) == DOCK              # below off, not yet for lost_dwell
    assert h.step(0.2 + dwell, off / 2, 0.0) == FREE_FLIGHT   # lost before detaching
    assert "for 0.1 s (lost)" in h.events[-1].reason
    assert h.step(0.5, 2 * on, 0.0) == DOCK
    assert h.step(0.6, 2 * on, 2 * params.object.release_force) == AERIAL_GRASP
    assert h.step(0.7, off / 2, 0.0) == AERIAL_GRASP
    assert h.step(0.7 + dwell, off / 2, 0.0) == FREE_FLIGHT    # dropped
    assert h.step(0.9, 2 * on, 0.0) == FREE_FLIGHT        # the object is gone from the wall: no new dock
    assert [e.after for e in h.events] == ["dock", "free_flight", "dock", "aerial_grasp", "free_flight"]
    # a pull without a holding grasp does not detach
    h2 = HybridState(params)
    h2.step(0.0, 2 * on, 0.0)
    assert h2.step(0.1, (on + off) / 2, 10 * params.object.release_force) == DOCK


def test_impact_bounces_are_one_dock_and_counted(params):
    """The default mission's dock: the hand bounces off the object three times (26 to 68 ms apart)
    before it stays: one transition, three bounces. A dip just shorter than lost_dwell is a bounce, one
    just longer a loss."""
    on = params.states.dock_on_force
    dwell = params.states.lost_dwell
    h = HybridState(params)
    touches = [(6.858, 6.886), (6.954, 6.986), (7.028, 7.066), (7.092, 9.0)]
    for ti in np.arange(6.8, 9.0, 1e-3):
        fc = 2 * on if any(a <= ti < b for a, b in touches) else 0.0
        h.step(ti, fc, 0.0)
    assert [(e.before, e.after) for e in h.events] == [("free_flight", "dock")] and h.bounces == 3
    for gap, lost in ((dwell - 2e-3, False), (dwell + 2e-3, True)):
        h = HybridState(params)
        for ti in np.arange(0.0, 1.0, 1e-3):
            h.step(ti, 0.0 if 0.5 <= ti < 0.5 + gap else 2 * on, 0.0)
        after = [e.after for e in h.events]
        assert after == (["dock", "free_flight", "dock"] if lost else ["dock"]), (gap, after)
        assert h.bounces == (0 if lost else 1)


def test_the_clips_release_is_a_transition_at_the_measured_pull(params):
    """Once the plant's clip has let go, the supervisor is told so with the pull that opened it: the
    event names that number, not a stand-in."""
    h = HybridState(params)
    on = params.states.dock_on_force
    h.step(0.0, 2 * on, 0.0)
    assert h.step(0.1, 2 * on, 2.5013, released=True) == AERIAL_GRASP
    assert "2.501 N" in h.events[-1].reason and str(params.object.release_force * 2) not in h.events[-1].reason
