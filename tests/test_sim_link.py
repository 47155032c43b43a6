"""The firmware model's readings' noise (``firmware.adc_noise``) and the link's delay (``firmware.link_delay``)
in the compiled mission: what the firmware reads and takes, tick by tick."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flyinghand_sym.params import ADC_LEVELS, ParameterError
from flyinghand_sym.sim import run
from flyinghand_sym.sim.mission import load_mission
from flyinghand_sym.sim.timing import controller_timing


def _fw(params, **kw):
    return dataclasses.replace(params, firmware=dataclasses.replace(params.firmware, **kw))


@pytest.fixture(scope="module")
def mission():
    return load_mission()


def _reading_error(res, every_fw):
    """The firmware's readings less the joints' true angles at the ticks they were read (rad)."""
    ks = np.arange(every_fw, res.t.size, every_fw)           # firmware samples after the first
    return res.hold("theta_s")[:, ks] - res.x("theta")[:, ks - 1]


@pytest.mark.slow
def test_the_readings_carry_the_noise_asked_for_and_the_seed_replays_it(params, mission):
    """adc_noise = 2 counts RMS: the readings' error is white noise of 2 counts of the potentiometers' range
    (within the statistics of 375 draws), the same seed gives the same flight to the bit, another seed
    another flight, and without noise the readings are the angles."""
    _, _, every = controller_timing(params)
    q = (params.manipulator.theta_max - params.manipulator.theta_min) / ADC_LEVELS
    quiet = run.simulate(params, mission, duration=0.5)
    assert np.max(np.abs(_reading_error(quiet, every["firmware"]))) < 1e-12
    noisy = run.simulate(_fw(params, adc_noise=2.0, noise_seed=3), mission, duration=0.5)
    e = _reading_error(noisy, every["firmware"]).ravel()
    assert e.size >= 300
    assert np.sqrt(np.mean(e ** 2)) == pytest.approx(2.0 * q, rel=0.15)
    assert abs(np.mean(e)) < 4 * 2.0 * q / np.sqrt(e.size)
    per = _reading_error(noisy, every["firmware"])
    lag1 = np.mean(per[:, 1:] * per[:, :-1]) / np.mean(per ** 2)     # white: each sample its own draw
    assert abs(lag1) < 0.2
    ks = np.arange(every["firmware"], noisy.t.size, every["firmware"])
    s_err = noisy.hold("s_s")[0, ks] - noisy.x("s")[0, ks - 1]
    q_s = 2 * np.pi * params.gripper.motor_pulley / ADC_LEVELS
    assert np.sqrt(np.mean(s_err ** 2)) == pytest.approx(2.0 * q_s, rel=0.3)
    again = run.simulate(_fw(params, adc_noise=2.0, noise_seed=3), mission, duration=0.5)
    np.testing.assert_array_equal(again.log, noisy.log)
    other = run.simulate(_fw(params, adc_noise=2.0, noise_seed=4), mission, duration=0.5)
    assert not np.array_equal(other.log, noisy.log)


@pytest.mark.slow
@pytest.mark.parametrize("samples", [1, 5])
def test_the_firmware_takes_the_ground_stations_frames_link_delay_late(params, mission, samples):
    """The base motion the ground station sends is first used by the firmware's law `samples` firmware
    samples later with link_delay = samples / loop_rate than without (without, the frame sent at the end of a
    UAV period is in the registers at once and used at the next firmware sample; with, it enters the delay
    line at that sample and is taken `samples` samples on); until it arrives both flights are the same."""
    _, _, every = controller_timing(params)
    e = every["firmware"]
    direct = run.simulate(params, mission, duration=0.3)
    late = run.simulate(_fw(params, link_delay=samples / params.firmware.loop_rate), mission, duration=0.3)

    def first_change(res):
        g = res.hold("g_m")
        return int(np.argmax(np.any(g != g[:, :1], axis=0)))
    i0, i1 = first_change(direct), first_change(late)
    assert i0 > 0 and i1 % e == 0
    used_direct = (i0 // e + 1) * e               # the firmware sample after the one it arrived in
    assert i1 - used_direct == samples * e
    np.testing.assert_array_equal(late.x("theta")[:, :used_direct], direct.x("theta")[:, :used_direct])
    np.testing.assert_array_equal(late.hold("g_m")[:, i1], direct.hold("g_m")[:, i0])


def test_a_link_delay_beyond_the_delay_line_is_one_line(params, mission):
    with pytest.raises(ParameterError, match=r"firmware.link_delay = 0.5: at most 32 samples"):
        run.simulate(_fw(params, link_delay=0.5), mission, duration=0.1)
