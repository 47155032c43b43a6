"""``flyinghand tune`` (``synthesis.tune``): gains from the requirements by the verification's own checks,
the nearest to the user's, verified before they are written; the least violation named when none meet."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import tomllib

import pytest

from flyinghand_sym.params import LoopGains, load_params
from flyinghand_sym.synthesis import BACKOFF, tune, tuned_params
from flyinghand_sym.verify.requirements import loop_checks


def _cli(args, cwd):
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    return subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", *args], cwd=cwd, capture_output=True,
                          text=True, env=env, timeout=900)


def test_gains_that_meet_every_requirement_are_kept(params):
    r = tune(params)
    assert r.feasible and r.iterations == 0
    assert r.gains == {lp: getattr(params.gains, lp) for lp in r.gains}
    assert r.binding == min(r.checks, key=lambda c: c.margin)


@pytest.mark.slow
def test_failing_gains_move_least_to_meet_every_requirement(params):
    """The earlier defaults (manipulator 20 rad/s, z 0.7: a sampled phase margin of 37.8 deg; gripper 30 rad/s,
    0.9: 24.3 deg and 1.9 samples): tune moves them to the nearest gains (in ln w, ln z) that meet every
    requirement, with the phase margins binding just inside (BACKOFF) and the uav and attitude loops, which
    met theirs, untouched. The checks at the result are the verification's own, made again."""
    old = dataclasses.replace(params, gains=dataclasses.replace(
        params.gains, manipulator=LoopGains(20.0, 0.7), gripper=LoopGains(30.0, 0.9)))
    r = tune(old)
    assert r.feasible, r.binding.reason()
    assert r.gains["uav"] == params.gains.uav and r.gains["attitude"] == params.gains.attitude
    for loop in ("manipulator", "gripper"):
        assert r.gains[loop].natural_frequency < getattr(old.gains, loop).natural_frequency
        again = loop_checks(tuned_params(old, r), loop)
        assert again.failing == [] and [c.value for c in again.checks] == [c.value for c in r.loops[loop].checks]
        pm = next(c for c in again.checks if c.key == "requirements.min_phase_margin")
        assert 0 <= pm.margin < 3 * BACKOFF           # the nearest: the phase margin binds
    assert r.gains["gripper"].natural_frequency >= r.gains["manipulator"].natural_frequency


def test_a_requirement_no_gain_moves_is_named_at_once(params):
    """An object of 0.4 kg spreads the manipulator's mass beyond one design's 10 %: tune says so without
    searching, with the numbers."""
    p = dataclasses.replace(params, payload=dataclasses.replace(params.payload, object_mass=0.4),
                            verify=dataclasses.replace(params.verify, max_payload=0.6))
    r = tune(p)
    assert not r.feasible and r.iterations == 0
    assert r.binding.key == "requirements.pole_tolerance" and "+-21.0% at best" in r.binding.reason()


@pytest.mark.slow
def test_tune_refuses_in_one_line_and_writes_nothing(tmp_path):
    """Bad input exits 2 in one line (an unknown loop, an unknown or impossible requirement, a folder for the
    file); requirements no gain can meet exit 7 naming the binding one; nothing is written."""
    (tmp_path / "heavy.toml").write_text("[payload]\nobject_mass = 0.4\n[verify]\nmax_payload = 0.6\n")
    (tmp_path / "typo.toml").write_text("[requirements]\nmin_phase_margn = 45.0\n")
    (tmp_path / "folder").mkdir()
    cases = [(["--loops", "manipulator,wrist"], 2, "tune: no loop 'wrist'"),
             (["--params", "typo.toml"], 2, "did you mean 'requirements.min_phase_margin'"),
             (["--params", "heavy.toml"], 7, "requirements.pole_tolerance"),
             (["--out", "folder"], 2, "is a folder")]
    for extra, code, text in cases:
        args = ["tune", "--quiet"] + (extra if "--out" in extra else ["--out", "g.toml", *extra])
        r = _cli(args, tmp_path)
        assert r.returncode == code, (extra, r.stderr)
        assert text in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert "Traceback" not in r.stderr and not (tmp_path / "g.toml").exists()


@pytest.mark.slow
@pytest.mark.parametrize("case, text", [
    ("heavier object, longer arms", "[payload]\nobject_mass = 0.075\n[manipulator]\nupper_arm = 0.11\n"
                                    "forearm = 0.165\nhome = [0.0, 0.0, 0.125]\n"),
    ("softer contact", "[contact]\nstiffness = 5.0e4\n"),
    ("stiffer contact", "[contact]\nstiffness = 4.0e5\n"),
    ("the earlier gains", "[gains.manipulator]\nnatural_frequency = 20.0\ndamping_ratio = 0.7\n"
                          "[gains.gripper]\nnatural_frequency = 30.0\ndamping_ratio = 0.9\n"),
])
def test_tuned_gains_verify_and_fly_the_mission(tmp_path, case, text):
    """On the user's plant (the issue's heavier object with 10 % longer arms, home moved as the refusal
    says; a 4x softer and a 2x stiffer contact; the earlier failing gains): tune writes a gains file that
    merges with the plant's, verify passes with both, and the mission reaches its goal; an existing gains
    file keeps its other tables."""
    (tmp_path / "plant.toml").write_text(text)
    (tmp_path / "tuned.toml").write_text("# my notes\n[firmware]\nadc_noise = 0.0\n")
    r = _cli(["tune", "--params", "plant.toml", "--out", "tuned.toml", "--json", "tune.json", "--quiet"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "binds" in r.stdout and "verify passes with it" in r.stderr
    data = tomllib.loads((tmp_path / "tuned.toml").read_text())
    assert set(data["gains"]) == {"manipulator", "uav", "attitude", "gripper"} and data["firmware"]["adc_noise"] == 0
    assert (tmp_path / "tuned.toml").read_text().startswith("# my notes")
    p = load_params([tmp_path / "plant.toml", tmp_path / "tuned.toml"])
    v = _cli(["verify", "--params", "plant.toml", "--params", "tuned.toml", "--json", "v.json"], tmp_path)
    assert v.returncode == 0, v.stderr[-2000:]
    s = _cli(["simulate", "--params", "plant.toml", "--params", "tuned.toml", "--out", "sim", "--quiet"], tmp_path)
    assert s.returncode == 0, s.stderr[-2000:]
    assert p.gains.gripper.natural_frequency >= p.gains.manipulator.natural_frequency


@pytest.mark.slow
def test_requirements_no_gain_can_meet_name_the_least_violation(tmp_path):
    """A phase margin of 75 deg with the delay margin's 2 samples and the gain range at 250 Hz: the search
    finds no gains for the board's loops; the least violation is named with its shortfall, exit 7."""
    (tmp_path / "hard.toml").write_text("[requirements]\nmin_phase_margin = 80.0\n")
    r = _cli(["tune", "--params", "hard.toml", "--out", "g.toml", "--loops", "gripper", "--quiet"], tmp_path)
    assert r.returncode == 7, r.stderr
    assert "no gains meet every requirement" in r.stderr and "short" in r.stderr
    assert not (tmp_path / "g.toml").exists()
