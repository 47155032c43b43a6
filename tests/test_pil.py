"""The mission with the flight firmware in the loop (``pil``): FlyingHandFirmware built with the real avr-gcc
and Arduino core, run in simavr in lock-step with the compiled plant, fed over its emulated UART by the
ground station's ``link.codec``; against the simulation's own controllers."""

from __future__ import annotations

import dataclasses
from importlib import resources

import numpy as np
import pytest

from flyinghand_sym.codegen import avr
from flyinghand_sym.codegen.sketch_parts import GRIP_DIR_PIN, GRIP_PWM_PIN, JOINT_DIR_PINS, JOINT_PWM_PINS
from flyinghand_sym.link import codec
from flyinghand_sym.link.messages import Failsafe
from flyinghand_sym.pil.board import BOOT_S, Board, Faults, build_firmware, motor_torques
from flyinghand_sym.pil.compare import EVENT_BOUND_S, PATH_BOUND_M, compare, fly_both
from flyinghand_sym.pil.lockstep import LockStep
from flyinghand_sym.sim.mission import load_mission
from flyinghand_sym.sim.output import outcome
from flyinghand_sym.sim.run import simulate

pytestmark = pytest.mark.arduino


@pytest.fixture(scope="module")
def short():
    return load_mission(resources.files("flyinghand_sym").joinpath("data/mission_short.toml"))


@pytest.fixture(scope="module")
def both(params, short, arduino_core):
    """The short mission (dock, grasp, pull-off, 9 s) simulated and with the firmware in the loop."""
    return fly_both(params, short)


@pytest.mark.slow
def test_the_board_drives_the_torques_it_reports(params, tmp_path, arduino_core):
    """The interface's two sides agree: the torque the motor model reads off the pins (PWM duty and
    direction) is the torque the firmware reports in its telemetry, to the half count of rounding."""
    elf = build_firmware(params, tmp_path)
    pins = dict(pwm_pins=(*JOINT_PWM_PINS, GRIP_PWM_PIN), digital_pins=(*JOINT_DIR_PINS, GRIP_DIR_PIN))
    seq, dec, seen, challenge = 2, codec.Decoder(), 0, None
    with LockStep(elf, avr.build_harness(tmp_path / "h"), **pins) as ls:
        for k in range(160):               # 0.32 s at 2 ms
            wire = b""
            if k >= 30 and challenge is not None and seq == 2:      # the board's challenge heard: the session
                wire = codec.encode("session", 1, 0, 0x0707, challenge=challenge)
                wire += codec.encode("arm", 2, 0, 0x0707, armed=1)
                seq = 3
            if seq > 2 and k % 5 == 0:     # a setpoint off the pose: the laws push
                seq += 1
                wire += codec.encode("setpoint", seq, k * 2000, 0x0707, p_ref=[0.02, -0.01, 0.14], s_ref=0.004,
                                     state=1)
            step = ls.step(int((k + 1) * 0.002 * 16e6), [3100.0, 2400.0, 2000.0, 800.0], wire)
            tau, tau_m = motor_torques(params, step)
            for f in dec.feed(step.uart):
                if f.message.name == "telemetry" and challenge is None:
                    challenge = f.values["challenge"]
                # telemetry goes out a few bytes a tick after it was taken: the pins have not changed since
                # only while the inputs and the setpoint hold still, so compare the last ones only
                if f.message.name == "telemetry" and k > 120 and f.values["failsafe"] == 0:
                    lsb = params.manipulator.max_motor_torque / 255
                    assert np.max(np.abs(tau - f.values["tau"])) <= 0.5 * lsb + 1e-7
                    assert abs(tau_m - f.values["tau_m"]) <= 0.5 * params.gripper.max_motor_torque / 255 + 1e-7
                    assert np.max(np.abs(tau)) > 10 * lsb      # it does push
                    seen += 1
    assert seen >= 1


@pytest.mark.slow
def test_the_mission_in_the_loop_agrees_with_the_simulation(both):
    """Side by side on the short mission: events within 50 ms, effector paths within 1 mm RMS in each
    state (outside the transitions' transients, TRANSIENT_S), the goal reached in both, no overrun, every
    tick inside its period; the board's worst tick and load are measured, its telemetry came back."""
    ref, pil, _ = both
    r = compare(ref, pil)
    assert r["met"], r["checks"]
    assert r["checks"]["events_within_s"]["value"] <= EVENT_BOUND_S
    names = [e["event"] for e in r["events"]]
    assert {"free_flight -> dock", "dock -> aerial_grasp", "object tracking enabled"} <= set(names), names
    assert not any("#" in n for n in names), names      # each event in its own words and numbers
    assert set(r["paths"]) == {"free flight", "dock", "aerial grasp"}
    assert all(v["rms_m"] <= PATH_BOUND_M and v["ticks"] > 200 for v in r["paths"].values()), r["paths"]
    assert outcome(pil)["goal"]["reached"] and not outcome(pil)["object_dropped"]["dropped"]
    b = r["board"]
    assert b["ticks"] >= 0.99 * pil.t[-1] * params_rate(pil)
    assert b["overruns"] == 0 and b["ticks_over_period"] == 0 and 0 < b["worst_load"] < 1
    assert b["telemetry_frames"] >= 0.9 * pil.t[-1] * pil.params.firmware.telemetry_rate
    assert sum(b["rejected"].values()) == 0 and b["failsafe_changes"] == []


def test_events_pair_by_identity_and_keep_their_numbers():
    """Two runs' events pair by their reason with the numbers taken out, and each row is named by the
    simulation's own reason, numbers and all, with the firmware's beside it where its numbers differ."""
    from flyinghand_sym.pil.compare import pair_events

    ref = [{"time_s": 8.0, "before": "", "after": "", "reason": "grasp closed (tension within 10 % of 28 N)"},
           {"time_s": 11.4, "before": "", "after": "", "reason": "the clip let go at a pull of 3.2 N"},
           {"time_s": 6.9, "before": "free_flight", "after": "dock", "reason": ""}]
    pil = [{"time_s": 8.04, "before": "", "after": "", "reason": "grasp closed (tension within 10 % of 28 N)"},
           {"time_s": 11.45, "before": "", "after": "", "reason": "the clip let go at a pull of 3.3 N"},
           {"time_s": 6.92, "before": "free_flight", "after": "dock", "reason": ""}]
    rows = pair_events(ref, pil)
    assert [r["event"] for r in rows] == ["free_flight -> dock", "grasp closed (tension within 10 % of 28 N)",
                                          "the clip let go at a pull of 3.2 N; in the loop: the clip let go at a "
                                          "pull of 3.3 N"]
    assert [r["difference_s"] for r in rows] == [0.02, 0.04, 0.05]


def params_rate(res) -> float:
    return res.params.firmware.loop_rate


@pytest.mark.slow
def test_a_board_that_drives_half_the_torque_is_caught(params, short, both, arduino_core):
    """The side-by-side bounds catch a disagreement: the same firmware with motors of half the torque
    constant (the motor model at 0.5) leaves them."""
    class Weak(Board):
        def torques(self, step):
            tau, tau_m = super().torques(step)
            return 0.5 * tau, 0.5 * tau_m

    ref = both[0]
    pil = simulate(params, short, duration=0.6, firmware=Weak(params))   # half the hold against gravity: mm at once
    r = compare(ref, pil)
    assert not r["met"] and not r["checks"]["path_rms_m"]["met"], r["paths"]


@pytest.mark.slow
def test_link_loss_in_the_dock_and_a_corrupted_burst(params, short, both, arduino_core):
    """Docked, the link is silent for 0.5 s: the board holds the last pose (LINK_HOLD within one period of
    firmware.link_timeout), the grasp is not lost, and it takes the setpoints again after. A burst of 60
    corrupted frames is counted in the telemetry by reason as the Python decoder counts the same bytes (a
    frame truncated to nothing is no frame for either), and does not move the hand; ADC noise of 2 mV rides
    along."""
    ref, clean, _ = both
    dock = next(e["time_s"] for e in clean.events if e["after"] == "dock")
    # the burst's 2,400 bytes fill the line's spare capacity (2,220 B/s beside the 100 Hz setpoints and base
    # motion of 93 bytes) for some 1.1 s, the valid frames queued behind them: the silence comes after the
    # queue has drained, so its timeout runs from a frame sent on time
    t_burst, t_loss = dock + 0.3, dock + 1.6
    faults = Faults(link_loss=((t_loss, 0.5),), corrupt_bursts=((t_burst, 60),), noise_mv=2.0, seed=3)
    board = Board(params, faults)
    pil = simulate(params, short, duration=t_loss + 0.65, firmware=board)
    s = pil.extra["firmware"]
    assert not pil.diverged
    ch = s["failsafe_changes"]
    hold = [c for c in ch if c["failsafe"] == Failsafe.LINK_HOLD]
    period = 1 / params.firmware.loop_rate
    rate = 1 / params.quadrotor.control_rate
    # the last frame before the silence left at t_loss - rate at the latest: the timeout runs from it
    assert len(hold) == 1 and t_loss - rate + params.firmware.link_timeout - period <= hold[0]["time_s"] <= (
        t_loss + params.firmware.link_timeout + period + 0.005)
    back = [c for c in ch if c["failsafe"] == 0 and c["time_s"] > hold[0]["time_s"]]
    assert back and back[0]["time_s"] <= t_loss + 0.5 + 0.02        # the first setpoint after the silence
    assert not any(c["failsafe"] == Failsafe.LINK_HOME for c in ch)  # 0.5 s < link_timeout + link_hold
    states = np.asarray(pil.state)
    assert np.all(states[pil.t >= dock + 0.05] >= 1)                  # docked throughout: no grasp lost
    assert s["frames_corrupted"] == 60 and s["rejected"] == s["corrupted_rejected_by_the_decoder"], s
    assert sum(s["rejected"].values()) >= 55
    # the burst moves nothing: the hand's path over the burst's 0.1 s as without it (and the noise)
    k = (pil.t >= t_burst) & (pil.t < t_burst + 0.1)
    n = int(np.sum(k))
    j = np.flatnonzero(k)
    d = np.linalg.norm(pil.out("p_e_i")[:, j] - clean.out("p_e_i")[:, j], axis=0)
    assert n > 40 and d.max() < 1e-3


@pytest.mark.slow
def test_500_hz_fits_and_a_loop_rate_that_does_not_is_reported(params, short, arduino_core):
    """The firmware generated for 500 Hz (the multi-rate law) flies the mission with no tick over its 2 ms
    period and every kinematic core in time; generated for 1 kHz its ticks run longer than their 1 ms: the
    overruns are counted and reported, the side-by-side check names them."""
    p = dataclasses.replace(params, firmware=dataclasses.replace(params.firmware, loop_rate=500.0))
    pil = simulate(p, short, duration=0.6, firmware=Board(p))
    s = pil.extra["firmware"]
    assert s["period_cycles"] == 32000 and BOOT_S > 0
    assert s["ticks_over_period"] == 0 and s["overruns"] == 0 and s["worst_tick_cycles"] <= 25600, s
    ref = simulate(p, short, duration=0.6)
    assert compare(ref, pil)["checks"]["overruns"]["met"]
    p = dataclasses.replace(params, firmware=dataclasses.replace(params.firmware, loop_rate=1000.0))
    pil = simulate(p, short, duration=0.3, firmware=Board(p))
    s = pil.extra["firmware"]
    assert s["period_cycles"] == 16000
    assert s["ticks_over_period"] > 0 or s["overruns"] > 0, s
    ref = simulate(p, short, duration=0.3)
    assert not compare(ref, pil)["checks"]["overruns"]["met"]


def test_the_models_resolution_is_the_firmwares(params):
    """``quantised``: the simulation's model of the firmware reads a count's centre (an angle 0.3 counts
    above a count's edge reads that count's centre) and drives the nearest of 255 PWM counts, the
    sign kept, at most max_motor_torque."""
    import casadi as ca

    from flyinghand_sym.params import ADC_LEVELS, PWM_TOP
    from flyinghand_sym.sim.frame import quantise_reading, quantise_torque

    d, gp = params.manipulator, params.gripper
    q = (d.theta_max - d.theta_min) / ADC_LEVELS
    th = d.theta_min + np.array([512.3, 0.2, 1023.9]) * q
    s_turn = 2 * np.pi * gp.motor_pulley
    got_th, got_s = (np.asarray(ca.DM(v)).ravel() for v in quantise_reading(params, ca.DM(th), ca.DM(0.25 * s_turn)))
    np.testing.assert_allclose(got_th, d.theta_min + np.array([512.5, 0.5, 1023.5]) * q, rtol=1e-12)
    assert got_s[0] == pytest.approx((256 + 0.5) * s_turn / ADC_LEVELS, rel=1e-12)
    lsb = d.max_motor_torque / PWM_TOP
    lsb_m = gp.max_motor_torque / PWM_TOP
    tau, tau_m = quantise_torque(params, ca.DM([2.4 * lsb, -2.6 * lsb, 2 * d.max_motor_torque]), ca.DM(-0.4 * lsb_m))
    np.testing.assert_allclose(np.asarray(tau).ravel(), [2 * lsb, -3 * lsb, d.max_motor_torque], rtol=1e-12)
    assert float(tau_m) == 0.0


@pytest.mark.slow
def test_simulate_firmware_on_the_command_line(tmp_path, arduino_core):
    """``flyinghand simulate --firmware``: the run in the loop and the plain one written side by side, the
    board's ticks and the comparison within the bounds; a 0.6 s mission misses its goal, so exit 5 after every
    result is written, as plain simulate; no event to pair is said so (not "within 0 ms"); a malformed fault
    is one line, exit 2, before anything is built."""
    import json
    import subprocess
    import sys

    mission = tmp_path / "m.toml"
    mission.write_text("duration = 0.6\n")
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "simulate", "--firmware", "--quiet",
                        "--mission", str(mission), "--out", str(out)], capture_output=True, text=True, timeout=900)
    assert r.returncode == 5, r.stderr
    last = r.stderr.strip().splitlines()
    assert "with the firmware in the loop: " in last[-1] and "goal" in last[-1], r.stderr
    assert "firmware in the loop: worst tick" in last[-2]
    assert "no event of the simulation's and the firmware's to pair" in last[-2] and "within 0 ms" not in last[-2]
    res = json.loads((out / "firmware.json").read_text())
    assert res["met"] and res["board"]["ticks"] >= 140
    rows = np.loadtxt(out / "board_ticks.csv", delimiter=",", skiprows=1)
    assert rows.shape[1] == 5 and np.all(rows[:, 1] > 0) and np.all(rows[:, 2] < 1)
    assert (out / "firmware.png").stat().st_size > 10_000 and (out / "simulation" / "summary.json").exists()
    bad = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "simulate", "--firmware", "--link-loss", "7",
                          "--out", str(tmp_path / "bad")], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0 and "--link-loss 7" in bad.stderr
    assert not (tmp_path / "bad").exists() or not any((tmp_path / "bad").iterdir())


@pytest.mark.parametrize("args, says", [
    (["--corrupt", "0.1,1000000000"], "1,000,000,000 frames of 31 bytes take 2.69e+06 s of the line"),
    (["--corrupt", "25,3"], "--corrupt 25,...: starts at or after the mission's end (20 s)"),
    (["--adc-noise", "inf"], "--adc-noise inf: needs a standard deviation in [0, 5000] mV"),
    (["--adc-noise", "1e308"], "--adc-noise 1e+308: needs a standard deviation in [0, 5000] mV"),
    (["--link-loss", "-1,0.1"], "argument --link-loss: expected one argument (a value that starts with '-' is "
                                "written --OPTION=VALUE)"),
    (["--link-loss=-1,0.1"], "--link-loss -1,0.1: needs a time >= 0 s and a size > 0"),
])
def test_a_fault_the_board_or_the_mission_cannot_hold_is_one_line_and_exit_2(tmp_path, args, says):
    """Faults of the firmware in the loop beyond what the line carries in the mission, noise beyond the ADC's
    range, a negative start: one line naming the value and the bound, exit 2, before anything is built."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "simulate", "--firmware", *args, "--out",
                        str(tmp_path / "out")], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], r.stderr
    assert not (tmp_path / "out").exists()
