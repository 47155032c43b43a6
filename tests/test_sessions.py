"""Link sessions on the real firmware (FlyingHandFirmware in simavr, its UART fed by the ground station's
``link.session.Station`` in lock-step with the plant): a ground station restarted mid-mission is followed,
replays of the old session's frames and a frame numbered far ahead are refused and lock nobody out, and
the mission flies to its goal. The C receiver and the Python decoder give the same verdict on every frame:
test_link (host C) and the corrupted-frame run here, whose rejections the board counts as the decoder does.
"""

from __future__ import annotations

from importlib import resources

import pytest

from flyinghand_sym.link.messages import Failsafe, Reject
from flyinghand_sym.pil.board import Faults
from flyinghand_sym.pil.compare import compare, fly_both
from flyinghand_sym.sim.mission import load_mission
from flyinghand_sym.sim.output import goal_line

pytestmark = pytest.mark.arduino


@pytest.fixture(scope="module")
def restarted(params, arduino_core):
    """The short mission in the loop with the ground station restarted in the dock (3.0 s), 20 frames of
    its first session played back at 4.0 s (its session start among them) and one frame of the new session
    numbered 30,000 ahead at 5.0 s."""
    short = load_mission(resources.files("flyinghand_sym").joinpath("data/mission_short.toml"))
    faults = Faults(station_restarts=(3.0,), replays=((4.0, 20),), seq_jumps=(5.0,), seed=11)
    ref, res, board = fly_both(params, short, faults=faults)
    return res, board, ref


@pytest.mark.slow
def test_a_restarted_station_is_followed_within_two_telemetry_periods(restarted, params):
    """The restarted station waits for the board's telemetry (its challenge), starts its session, and the
    board takes it: the telemetry shows the new session within 2 telemetry periods of the restart, its
    setpoints taken (last_seq moving on); no fail-safe on the way (the handshake is well within
    firmware.link_timeout) and the mission reaches its goal."""
    res, board, ref = restarted
    (t1, first), (t2, second) = board._sessions[:2]
    assert t1 < 0 and abs(t2 - 3.0) < 2 / params.firmware.telemetry_rate and first != second
    tel = board.run_log.telemetry
    took = next(t for t, v in tel if t >= 3.0 and v["session_id"] == second)
    assert took - 3.0 <= 2 / params.firmware.telemetry_rate, took
    after = [v["last_seq"] for t, v in tel if t > took]
    steps = [(b - a) & 0xFFFF for a, b in zip(after, after[1:])]
    # its frames taken on: 8 a telemetry period (a setpoint and a base motion every 10 ms), none while the
    # played-back frames hold the line at 4.0 s
    assert len(after) > 10 and all(0 <= d < 100 for d in steps) and sum(d > 0 for d in steps) > 0.9 * len(steps)
    assert goal_line(res) == ""
    s = res.extra["firmware"]
    assert s["failsafe_changes"] == [], s["failsafe_changes"]
    print(f"restart at 3.000 s: the board takes the new session at {took:.3f} s ({(took - 3.0) * 1e3:.0f} ms)")


@pytest.mark.slow
def test_replays_of_the_old_session_are_refused_and_a_frame_far_ahead_locks_nobody_out(restarted, params):
    """The 20 frames of the first session played back at 4.0 s are all refused as SESSION (its session
    start with a spent challenge too), the frame 30,000 ahead at 5.0 s as SEQUENCE; neither moves the
    board's session or window: the station's next frames are taken (last_seq keeps following the
    station's numbering) and nothing else is refused."""
    res, board, ref = restarted
    tel = board.run_log.telemetry
    before = next(v for t, v in reversed(tel) if t < 4.0)["rejected"]
    after_replay = next(v for t, v in tel if t > 4.3)["rejected"]
    end = tel[-1][1]
    assert after_replay[Reject.SESSION - 1] - before[Reject.SESSION - 1] == 20
    assert end["rejected"][Reject.SEQUENCE - 1] == 1
    assert sum(end["rejected"]) == end["rejected"][Reject.SESSION - 1] + 1
    second = board._sessions[1][1]
    late = [(t, v) for t, v in tel if t > 5.1]
    assert late and all(v["session_id"] == second for _, v in late)
    assert ((board._station.seq - late[-1][1]["last_seq"]) & 0xFFFF) < 10     # the window follows the station
    assert all(v["failsafe"] == Failsafe.NONE for _, v in late)
    # the restart, the replays and the jump moved nothing: the run in the loop meets every bound of the
    # processor-in-the-loop check against the simulation (events within 50 ms, paths within 1 mm RMS)
    checks = compare(ref, res)["checks"]
    assert all(c["met"] for c in checks.values()), checks
