"""The potentiometers' calibration (issue: a board a lab can bring up): the fit of each channel's offset and
gain from raw counts at two known poses, the board storing it in its EEPROM, reading it back and using it
(FlyingHandFirmware in simavr, its EEPROM kept in a file across runs as across a real board's resets), and
the mission in the loop with potentiometers that have offset and scale errors: the paths' error against the
simulation without calibration and with it; ``flyinghand calibrate`` end to end on a pseudo-terminal."""

from __future__ import annotations

import json
import struct
import time
from importlib import resources

import numpy as np
import pytest
from conftest import ROOT

from flyinghand_sym.link import calibration as cal
from flyinghand_sym.link import codec
from flyinghand_sym.params import ADC_LEVELS

# the potentiometers' errors: each reads offset + scale (ideal) mV, within the ADC's range at both poses
ERRORS = {"sensor_offset_mv": (60.0, 35.0, 25.0, 30.0), "sensor_scale": (0.95, 0.97, 0.96, 1.03)}


def test_the_fit_inverts_an_offset_and_a_scale_exactly_and_refuses_what_cannot_be_right(params):
    """Counts read through a known offset and scale at the two poses give back the gain and offset that map
    them onto the ideal counts, exactly; a channel that barely moves, or whose fit is outside the board's
    ranges, is refused naming it; the CRC is of the block's bytes as the board lays them out."""
    ps = cal.poses(params, 0.04)
    ideal = [p.ideal for p in ps]
    assert ideal[0][0] == -0.5 and ideal[1][0] == ADC_LEVELS - 0.5
    off, sc = np.array([12.0, 7.5, 3.0, 20.0]), np.array([0.95, 0.99, 0.98, 0.9])
    raw = [list(off + sc * np.array(i)) for i in ideal]
    o, g = cal.fit(raw, ideal)
    for k in range(4):
        for r, i in zip(raw, ideal):
            assert g[k] * (r[k] - o[k]) == pytest.approx(i[k], abs=1e-9)
    flat = [list(r) for r in raw]
    flat[1][2] = flat[0][2] + 5.0                       # joint 3 barely moves
    with pytest.raises(cal.CalibrationError, match="joint 3: its counts moved 5"):
        cal.fit(flat, ideal)
    far = [list(np.array(r) * 0.3 + 5) for r in raw]     # every channel a third of its span: gain above 2
    with pytest.raises(cal.CalibrationError, match="joint 1: the fit gives gain"):
        cal.fit(far, ideal)
    ends = [list(r) for r in raw]
    ends[0][1] = 0.0                                     # joint 2 saturated at its lower stop
    with pytest.raises(cal.CalibrationError, match="joint 2: it reads 0.0 counts at a pose, the end"):
        cal.fit(ends, ideal)
    with pytest.raises(cal.CalibrationError, match="--jig 0.2"):
        cal.poses(params, 0.2)
    block = struct.pack("<H4f4f", cal.MAGIC, *o, *g)
    assert cal.block_crc(o, g) == codec.crc16(block)


@pytest.fixture(scope="module")
def bench(params, tmp_path_factory, arduino_core):
    """The calibration on the simulated bench: the firmware in simavr, its potentiometers with ERRORS, the
    EEPROM kept in a file."""
    from flyinghand_sym.pil.board import Faults
    from flyinghand_sym.pil.calibration import SimulatedBench

    ee = tmp_path_factory.mktemp("eeprom") / "board.eeprom"
    faults = Faults(**ERRORS)
    b = SimulatedBench(params, faults, ee)
    try:
        r = cal.calibrate(b, params, 0.04, prompt=lambda pose: b.set_pose(pose, 0.04))
        after = b.telemetry(3, 0.5)
    finally:
        b.close()
    return r, after, ee, faults


@pytest.mark.slow
def test_the_board_stores_the_calibration_reads_it_back_and_keeps_it_across_a_reset(bench, params, arduino_core):
    """The board reports the block's CRC once it is written and read back; the EEPROM file holds the block at
    its address (magic, the fit as float32, its CRC); a board booted again on that EEPROM reports it at once
    (loaded at boot), and its corrected counts at the poses are the ideal ones within a count."""
    from flyinghand_sym.pil.calibration import SimulatedBench

    r, after, ee, faults = bench
    assert all(v["cal_crc"] == r["crc"] for v in after)
    data = ee.read_bytes()
    assert len(data) == 4096
    a = cal.EEPROM_ADDRESS
    magic, *vals = cal.BLOCK.unpack_from(data, a)
    assert magic == cal.MAGIC and struct.unpack_from("<H", data, a + cal.BLOCK.size)[0] == r["crc"]
    np.testing.assert_allclose(vals[:4], r["offset"], rtol=1e-6)
    np.testing.assert_allclose(vals[4:], r["gain"], rtol=1e-6)
    for k in range(4):                                   # the fit maps the counts read onto the ideal ones
        for raw, ideal in zip(r["raw"], r["ideal"]):
            assert abs(r["gain"][k] * (raw[k] - r["offset"][k]) - ideal[k]) < 1.0
    again = SimulatedBench(params, faults, ee)
    try:
        assert all(v["cal_crc"] == r["crc"] for v in again.telemetry(3, 0.5))
    finally:
        again.close()


@pytest.mark.slow
def test_the_mission_with_miscalibrated_potentiometers_needs_the_calibration(bench, params, arduino_core):
    """The short mission in the loop with the potentiometers' offset and scale errors: uncalibrated, the
    effector's path leaves the in-the-loop bound (1 mm RMS) against the simulation; with the board's EEPROM
    from the bench (the calibration loaded at boot), every bound of the check is met."""
    from flyinghand_sym.pil.board import Board
    from flyinghand_sym.pil.compare import PATH_BOUND_M, compare, fly_both  # noqa: F401
    from flyinghand_sym.sim.mission import load_mission
    from flyinghand_sym.sim.run import simulate

    _, _, ee, faults = bench
    short = load_mission(resources.files("flyinghand_sym").joinpath("data/mission_short.toml"))
    ref = simulate(params, short)
    raw = simulate(params, short, firmware=Board(params, faults))
    fixed = simulate(params, short, firmware=Board(params, faults, eeprom=ee))
    worst = {name: max(v["rms_m"] for v in compare(ref, run)["paths"].values()) for name, run in
             (("uncalibrated", raw), ("calibrated", fixed))}
    print(f"paths' worst RMS against the simulation: {worst}")
    assert worst["uncalibrated"] > 3 * PATH_BOUND_M, worst
    checks = compare(ref, fixed)["checks"]
    assert all(c["met"] for c in checks.values()), checks


@pytest.mark.slow
def test_flyinghand_calibrate_prompts_for_each_pose_fits_and_checks_the_boards_read_back(tmp_path, params):
    """``flyinghand calibrate`` on a pseudo-terminal with this test playing the board (test_ground_station's):
    the session started, a prompt per pose answered with Enter once the board's counts are those of the pose,
    the fit sent and the board's CRC of it checked; the fit in --json, its numbers per channel on stderr."""
    import os
    import subprocess
    import sys

    from test_ground_station import Board, _close, _pty

    master, slave = _pty()
    board = Board(master, "answer")
    board.tele["adc"] = [500, 500, 500, 300]
    board.start()
    counts = {"lower stops": [12, 7, 5, 6], "upper stops": [985, 1000, 988, 677]}
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "flyinghand_sym.cli", "calibrate", "--port", os.ttyname(slave),
                             "--jig", "0.04", "--json", str(tmp_path / "cal.json")], cwd=tmp_path, env=env,
                            stdin=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err, seen = "", []
    while True:
        ch = proc.stderr.read(1)
        if not ch:
            break
        err += ch
        for name, adc in counts.items():
            if err.endswith("press Enter ") and f"calibrate: {name}:" in err.rsplit("\n", 1)[-1] and name not in seen:
                seen.append(name)
                board.tele["adc"] = adc
                time.sleep(0.1)
                proc.stdin.write("\n")
                proc.stdin.flush()
    proc.wait(60)
    _close(board, master, slave)
    assert proc.returncode == 0, err
    assert seen == ["lower stops", "upper stops"]
    r = json.loads((tmp_path / "cal.json").read_text())
    assert r["crc"] == cal.block_crc(r["offset"], r["gain"]) and board.got == ["calibration"]
    o, g = cal.fit([counts["lower stops"], counts["upper stops"]], [p.ideal for p in cal.poses(params, 0.04)])
    np.testing.assert_allclose(r["offset"], o)
    np.testing.assert_allclose(r["gain"], g)
    assert "calibrate: joint 1: counts 12.0 and 985.0" in err and "stored on the board" in err.splitlines()[-1]

