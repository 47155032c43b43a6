"""The flight firmware (``examples/FlyingHandFirmware``) as it ships in generated/arduino: built with the
real avr-gcc against the Debian Arduino core (-Wall -Wextra -Werror) and flown in simavr on its real
UART0, with the ground station's frames from the Python encoder and its telemetry decoded by the Python
decoder. The board's fail-safe code and hybrid state are read at every tick from GPIOR1 (the harness's
``--ticks``), so each transition is timed to the tick."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT

from flyinghand_sym.codegen import avr
from flyinghand_sym.codegen.firmware import SKETCH, firmware_constants
from flyinghand_sym.link import codec
from flyinghand_sym.link.messages import Failsafe, Reject
from flyinghand_sym.testing.link_frames import TEST_SESSION, corrupted_stream, session_start

F_CPU = 16e6
LIB = ROOT / "generated" / "arduino" / "FlyingHand"
# the default sensors: A0..A2 at mid-range (theta = 0.26 rad), the tendon's A3 near its start
MID = {0: 2500, 1: 2500, 2: 2500, 3: 100}


@pytest.fixture(scope="module")
def board(tmp_path_factory, arduino_core):
    d = tmp_path_factory.mktemp("firmware")
    return avr.build_sketch(LIB, d / "build", SKETCH), avr.build_harness(d / "harness")


class Ground:
    """The ground station's frames, numbered in order in its session: the board's first challenge answered
    at 15 ms (``boot_challenge``: a simulated board boots alike every time)."""

    def __init__(self, board, mv=MID):
        self.seq = 1
        self.frames: list[tuple[float, bytes]] = [(0.015, session_start(avr.boot_challenge(*board, mv)))]

    def send(self, t: float, name: str, **values) -> bytes:
        self.seq += 1
        f = codec.encode(name, self.seq, int(t * 1e6), TEST_SESSION, **values)
        self.frames.append((t, f))
        return f


def _timeline(run) -> list[tuple[float, int, int]]:
    """(time s, fail-safe code, hybrid state) at the first tick and at every tick either changes."""
    fl = run.tick_flags
    at = [0] + list(np.flatnonzero(np.diff(fl) != 0) + 1)
    return [(run.tick_start[k] / F_CPU, int(fl[k] & 15), int(fl[k] >> 4)) for k in at]


@pytest.mark.slow
def test_the_firmware_takes_its_setpoints_only_armed_and_falls_back_when_the_link_is_lost(board, params):
    """Disarmed: no torque. Armed: no torque until the first valid setpoint after arming (one before it does
    not count). Gains outside the verified range and a setpoint outside manipulator.setpoint_box are
    rejected for their range and change nothing. In the
    aerial grasp a setpoint does not open the gripper. The link lost: the last pose is held from the first
    tick past firmware.link_timeout (within one period), then the ramp home starts after firmware.link_hold
    (within one period); the gripper's torque never changes."""
    elf, harness = board
    c = firmware_constants(params)
    period = c.period_us * 1e-6
    g = Ground(board)
    g.send(0.020, "gains", K=[c.K_range[1] * 1.01] * 3, D=[c.D] * 3, K_h=c.K_h, D_h=c.D_h)
    g.send(0.050, "setpoint", p_ref=list(c.home), s_ref=0.0, state=0)       # taken, but before arming
    g.send(0.090, "arm", armed=1)           # a telemetry frame (every 40 ms) falls in each state before
    g.send(0.100, "setpoint", p_ref=[0.0, 0.0, 0.5], s_ref=0.0, state=0)        # out of the workspace
    for i in range(30):
        t = 0.15 + 0.01 * i
        g.send(t, "setpoint", p_ref=[0.02, 0.0, 0.12], s_ref=c.s_grasp, state=2)
        g.send(t + 0.002, "base_motion", g_m=list(c.g_hover), a_m=[0.0] * 3, omega_m=[0.0] * 3,
               domega_m=[0.0] * 3)
    last = 0.46
    g.send(last, "setpoint", p_ref=[0.02, 0.0, 0.12], s_ref=0.0, state=2)       # would open the gripper
    t_end = last + (c.link_timeout_us + c.link_hold_us) * 1e-6 + 0.05
    run = avr.run_firmware(elf, harness, t_end, MID, g.frames)
    line = _timeline(run)
    codes = [(code, st) for _, code, st in line]
    assert codes == [(Failsafe.DISARMED, 0), (Failsafe.NO_SETPOINT, 0), (Failsafe.NONE, 2),
                     (Failsafe.LINK_HOLD, 2), (Failsafe.LINK_HOME, 2)], line
    # the last frame's bytes end on the wire (115200 baud, 10 bits a byte); the tick after takes it (at
    # most one period later), and the hold starts at most one period after the timeout from there
    arrived = last + len(g.frames[-1][1]) * 10 / 115200
    t_hold, t_home = line[3][0], line[4][0]
    assert 0 < t_hold - (arrived + c.link_timeout_us * 1e-6) <= 2 * period, line
    assert abs(t_home - t_hold - c.link_hold_us * 1e-6) <= period, line
    tel = [f.values for f in codec.Decoder().feed(run.uart)]
    assert len(tel) >= 0.9 * t_end * params.firmware.telemetry_rate
    by_code = {code: [v for v in tel if v["failsafe"] == code] for code in Failsafe}
    for code in (Failsafe.DISARMED, Failsafe.NO_SETPOINT):
        assert by_code[code] and all(v["tau"] == [0.0] * 3 and v["tau_m"] == 0.0 for v in by_code[code])
    flying = by_code[Failsafe.NONE]
    assert flying and all(max(abs(x) for x in v["tau"]) > 1e-3 for v in flying)
    tau_m = {v["tau_m"] for v in flying + by_code[Failsafe.LINK_HOLD] + by_code[Failsafe.LINK_HOME]}
    assert len(tau_m) == 1 and tau_m.pop() > 0          # closing, unchanged by the opening setpoint and the loss
    assert tel[-1]["rejected"][Reject.RANGE - 1] == 2 and sum(tel[-1]["rejected"]) == 2
    assert tel[-1]["armed"] == 1 and tel[-1]["status"] == 0


def test_the_boards_guard_sees_the_grasp_lost_from_the_tendons_load(board, params):
    """In the aerial grasp with the tendon run 25 mm past its setpoint (the fingers closing on nothing),
    the tendon's load is more than states.grasp_lost_load below its feed-forward: after states.lost_dwell
    (to the tick) the board drops to free flight with the fail-safe GRASP_LOST, and the gripper keeps
    pulling (it never opens)."""
    elf, harness = board
    c = firmware_constants(params)
    g = Ground(board, {**MID, 3: 2500})
    g.send(0.02, "arm", armed=1)
    for i in range(40):
        g.send(0.03 + 0.01 * i, "setpoint", p_ref=list(c.home), s_ref=c.s_grasp, state=2)
    s = 0.031   # m: A3 at 2.5 V reads 0.5 of a spool turn, 2 pi r_m / 2
    run = avr.run_firmware(elf, harness, 0.35, {**MID, 3: 2500}, g.frames)
    line = _timeline(run)
    assert [(code, st) for _, code, st in line] == [(Failsafe.DISARMED, 0), (Failsafe.NO_SETPOINT, 0),
                                                     (Failsafe.NONE, 2), (Failsafe.GRASP_LOST, 0)], line
    assert s - c.s_grasp > params.states.grasp_lost_load / c.K_h
    dwell = line[3][0] - line[2][0]
    assert abs(dwell - params.states.lost_dwell) <= c.period_us * 1e-6 + 1e-6, line
    tel = [f.values for f in codec.Decoder().feed(run.uart)]
    assert tel[-1]["failsafe"] == Failsafe.GRASP_LOST and tel[-1]["tau_m"] > 0


@pytest.mark.slow
def test_corrupted_frames_on_the_real_uart_are_all_rejected_and_every_valid_one_taken(board, params, rng):
    """1,200 corrupted frames (bit flips, truncations, insertions, random bytes, replays, out-of-range
    values; 200 of each) between valid frames of every message the board takes, at the link's full rate
    into the firmware's UART0: the board's telemetry counts exactly the rejections the Python decoder
    finds in the same bytes, reason by reason, and none for a valid frame (a valid frame lost or refused
    would add one). The 10,000-frame run is in benchmarks/firmware.py."""
    elf, harness = board
    c = firmware_constants(params)
    challenge = avr.boot_challenge(elf, harness, MID)
    wire = corrupted_stream(1200, c, rng, challenge)
    # bytes queued back to back from 20 ms on; simavr hands them over some 8 % slower than 10 bit times
    # each at 115200 baud: a margin
    seconds = 0.02 + len(wire) * 10 / 115200 * 1.3 + 0.1
    run = avr.run_firmware(elf, harness, seconds, MID, [(0.02, wire)])
    expect = codec.Decoder(board=True, challenge=challenge)
    expect.feed(wire)
    tel = [f.values for f in codec.Decoder().feed(run.uart)]
    got = tel[-1]["rejected"]
    assert got == [expect.rejected[r] for r in Reject], (got, dict(expect.rejected))
    assert sum(got) >= 1190
    print(f"firmware under full-rate traffic: worst tick {int(run.tick_cycles.max()):,} cycles, "
          f"median {int(np.median(run.tick_cycles)):,}, {len(run.tick_cycles)} ticks")


def test_the_library_is_one_a_user_drops_into_the_ide():
    """library.properties names the project (url, maintainer), keywords.txt colours every type, function
    and constant of the headers, the LICENSE and a README (install, upload, what to adapt, the Debian core's
    -DDECIMAL_DIG=9) ship inside; the library's C builds at the IDE's "All" warning level as errors
    (``avr.WARN``, used by every build of it here)."""
    import re

    from flyinghand_sym import __maintainer__, __url__

    props = dict(ln.split("=", 1) for ln in (LIB / "library.properties").read_text().splitlines()
                 if "=" in ln and not ln.startswith("#"))
    assert props["url"] == __url__ and props["url"].startswith("https://")
    assert "flyinghand_sym" in props["maintainer"] and props["maintainer"] == __maintainer__
    assert props["architectures"] == "avr" and props["name"] == "FlyingHand"
    kw = dict(ln.split("\t") for ln in (LIB / "keywords.txt").read_text().splitlines() if "\t" in ln)
    headers = "".join((LIB / "src" / h).read_text() for h in ("FlyingHand.h", "fh_link.h"))
    for fn in set(re.findall(r"\b(fh_\w+)\(", headers)):
        assert kw.get(fn) == "KEYWORD2", fn
    assert kw["fh_real"] == "KEYWORD1" and kw["fh_link_rx"] == "KEYWORD1" and kw["FH_OK"] == "LITERAL1"
    assert "BSD 3-Clause" in (LIB / "LICENSE").read_text()
    readme = (LIB / "README.md").read_text()
    for must in ("libraries", "Add .ZIP", "Upload", "readJoints", "writeGripper", "-DDECIMAL_DIG=9",
                 "Arduino Mega or Mega 2560"):
        assert must in readme, must
    assert {"-Wall", "-Wextra", "-Werror"} <= set(avr.WARN) and not any(f.startswith("-Wno-") for f in avr.WARN)
