import subprocess
import sys
import tomllib

import pytest

from flyinghand_sym.params import (
    ParameterError,
    default_toml_text,
    load_params,
    params_from_dict,
)


def _write(tmp_path, text, name="p.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_every_default_has_value_unit_and_source():
    data = tomllib.loads(default_toml_text())

    def walk(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict) and "value" in v:
                yield prefix + k, v
            elif isinstance(v, dict):
                yield from walk(v, prefix + k + ".")
    leaves = list(walk(data))
    assert len(leaves) >= 20
    for key, v in leaves:
        assert v.get("unit"), f"{key} has no unit"
        assert v.get("source"), f"{key} has no source"


def test_partial_override_and_plain_values(tmp_path):
    p = load_params(_write(tmp_path, "[manipulator]\nforearm = 0.16\nupper_arm = { value = 0.11, unit = \"m\" }\n"
                                     "[quadrotor]\ninertia = { value = [0.03, 0.03, 0.05], unit = \"kg * m^2\" }\n"))
    assert p.manipulator.forearm == 0.16 and p.manipulator.upper_arm == 0.11
    assert p.manipulator.base_radius == load_params().manipulator.base_radius
    assert p.digest() != load_params().digest()


@pytest.mark.parametrize("text, needle", [
    ("[manipulator]\nforearm = -0.15\n", "manipulator.forearm = -0.15: must be > 0 (m)"),
    ("[manipulator]\nmass = 0\n", "manipulator.mass = 0.0: must be > 0 (kg)"),
    ("[gains.manipulator]\ndamping_ratio = 0.0\n",
     "gains.manipulator.damping_ratio = 0.0: must be in [0.001, 1000] (-)"),
    ("[gains.manipulator]\ndamping_ratio = -0.3\n",
     "gains.manipulator.damping_ratio = -0.3: must be in [0.001, 1000] (-)"),
    # beyond these the verification's numerics broke down (a traceback, not a verdict)
    ("[gains.manipulator]\nnatural_frequency = 1e20\n",
     "gains.manipulator.natural_frequency = 1e+20: must be in [0.001, 100000] (rad/s)"),
    ("[gains.uav]\nnatural_frequency = 1e-20\n",
     "gains.uav.natural_frequency = 1e-20: must be in [0.001, 100000] (rad/s)"),
    ("[manipulator]\nforearm = \"long\"\n", "manipulator.forearm = \"long\": must be a number (m)"),
    ("[manipulator]\nforarm = 0.15\n", "manipulator.forarm: unknown key (did you mean 'manipulator.forearm'?)"),
    ("[manipulator]\nforearm = { unit = \"m\" }\n", "manipulator.forearm: missing key 'value'"),
    ("[manipulator]\nhome = [0, 0]\n", "manipulator.home = [0, 0]: must be a list of 3 numbers (m)"),
    ("[manipulator]\ntheta_min = 1.0\ntheta_max = 0.5\n",
     "manipulator.theta_min = 1.0: must be < manipulator.theta_max"),
    ("[verify]\npayload_steps = 1.5\n", "verify.payload_steps = 1.5: must be an integer (-)"),
    ("[verify]\npayload_steps = 100000\n", "verify.payload_steps = 100000: must be an integer in [2, 1001] (-)"),
    ("[verify]\nworkspace_samples = 1000000\n", "verify.workspace_samples = 1000000: must be an integer in [4, 20000]"),
    ("base = \"none\"\n[environment]\ngravity = 9.81\nfloor_height = 0.0\n", "quadrotor: missing key (table)"),
    ("[quadrotor]\ninertia = [0.03, 0.0, 0.05]\n",
     "quadrotor.inertia = [0.03, 0.0, 0.05]: every entry must be > 0 (kg*m^2)"),
    ("[quadrotor]\nmax_rotor_thrust = 0.2\n", "quadrotor.min_rotor_thrust = 0.3: must be < quadrotor.max_rotor_thrust"),
    ("[manipulator]\nmax_motor_torque = 1e39\n", "manipulator.max_motor_torque = 1e+39: must be 0 or of a size in"),
    ("[mount]\np_m_b = [0.12, 0.0, 1e-45]\n",
     "mount.p_m_b = [0.12, 0.0, 1e-45]: every entry must be 0 or of a size in [1e-30, 1e+30]"),
    ("[firmware]\ncpu_frequency = 1e5\n", "firmware.loop_rate = 250: must be <= firmware.cpu_frequency / 1000 = 100"),
    ("[firmware]\nloop_rate = 1e9\n", "firmware.loop_rate = 1e+09: must be in [1, 10000] (Hz)"),
    ("[firmware]\ncpu_frequency = 1e30\n", "firmware.cpu_frequency = 1e+30: must be in [100000, 1e+09] (Hz)"),
    ("[quadrotor]\ncontrol_rate = 1e-30\n", "quadrotor.control_rate = 1e-30: must be in [1, 10000] (Hz)"),
    # a table's unit must be the key's own (nothing is converted: 100 "mm" would be read as 100 m)
    ("[manipulator]\nupper_arm = { value = 100, unit = \"mm\" }\n",
     "manipulator.upper_arm: unit \"mm\" given, but this key is in m"),
    ("[manipulator]\ntheta_max = { value = 90, unit = \"deg\" }\n",
     "manipulator.theta_max: unit \"deg\" given, but this key is in rad"),
    ("[manipulator]\nforearm = { value = 0.15, unti = \"m\" }\n",
     "manipulator.forearm: unknown key 'unti' in its table"),
])
def test_bad_values_name_key_value_rule_and_unit(tmp_path, text, needle):
    with pytest.raises(ParameterError) as e:
        load_params(_write(tmp_path, text))
    msg = str(e.value)
    assert needle in msg
    assert "\n" not in msg


def test_a_file_that_is_not_text_is_one_line(tmp_path):
    from flyinghand_sym.sim.mission import MissionError, load_mission

    f = tmp_path / "bin.toml"
    f.write_bytes(b"\xff\xfe\x00 binary")
    with pytest.raises(ParameterError, match=r"^--params .*bin.toml: not UTF-8 text \(byte 0\), so not a TOML file$"):
        load_params(f)
    with pytest.raises(MissionError, match=r"^mission file .*bin.toml: not UTF-8 text \(byte 0\)"):
        load_mission(f)
    with pytest.raises(MissionError, match=r"^mission file .*: a folder, not a file$"):
        load_mission(tmp_path)


def test_missing_key_in_complete_dict():
    data = tomllib.loads(default_toml_text())
    del data["manipulator"]["forearm"]
    with pytest.raises(ParameterError, match=r"^manipulator.forearm: missing key \(m\)$"):
        params_from_dict(data)


def test_no_workspace_is_a_parameter_error(tmp_path):
    from flyinghand_sym.workspace import require_workspace

    p = load_params(_write(tmp_path, "[manipulator]\nforearm = 0.01\n"))
    with pytest.raises(ParameterError, match="has no reachable workspace"):
        require_workspace(p)
    p = load_params(_write(tmp_path, "[manipulator]\nhome = [0.0, 0.0, 0.5]\n", "h.toml"))
    with pytest.raises(ParameterError, match=r"manipulator.home = \[0, 0, 0.5\]: not reachable"):
        require_workspace(p)


@pytest.mark.slow
@pytest.mark.parametrize("cmd", ["generate", "derive", "verify --json OUT/v.json", "arduino --json OUT/a.json"])
@pytest.mark.parametrize("text", ["[manipulator]\nforearm = -1\n", "[manipulator]\nforearm = 0.01\n", "not toml ["])
def test_cli_bad_params_exit_2_one_line_nothing_written(tmp_path, cmd, text):
    bad = _write(tmp_path, text)
    out = tmp_path / "out"
    out.mkdir()
    keep = out / "previous.txt"
    keep.write_text("earlier result")
    args = [sys.executable, "-m", "flyinghand_sym.cli", *cmd.replace("OUT", str(out)).split(), "--params", str(bad)]
    if cmd.split()[0] in ("generate", "derive"):
        args += ["--out", str(out / "tree")]
    r = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("flyinghand: error: "), r.stderr
    assert "Traceback" not in r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["previous.txt"]
    assert keep.read_text() == "earlier result"


@pytest.mark.slow
def test_missing_avr_toolchain_is_one_line_naming_the_packages(tmp_path):
    """Without avr-gcc on PATH, generate stops before writing, naming the Debian packages to install."""
    import os

    env = dict(os.environ, PATH=str(tmp_path))  # nothing on PATH but an empty folder
    out = tmp_path / "gen"
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "generate", "--out", str(out)],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 3, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("flyinghand: error: AVR toolchain incomplete: apt-get install -y gcc-avr")
    assert not out.exists()


@pytest.mark.parametrize("w, z, needle", [(float("inf"), 0.7,
                                           "natural_frequency = inf: must be a finite number (rad/s)"),
                                          (1e20, 0.7, "natural_frequency = 1e+20: must be in [0.001, 100000] (rad/s)"),
                                          (20.0, 0.0, "damping_ratio = 0.0: must be in [0.001, 1000] (-)"),
                                          ("20", 0.7, "natural_frequency = \"20\": must be a number (rad/s)")])
def test_tuning_design_applies_the_parameter_files_checks(params, w, z, needle):
    from flyinghand_sym import tuning

    with pytest.raises(ParameterError) as e:
        tuning.design(params, "manipulator", w, z)
    assert str(e.value) == needle
    assert tuning._loop_gains(20, 0.7).natural_frequency == 20.0


def test_several_params_files_merge_in_order_and_a_key_given_twice_is_named(tmp_path, capsys):
    """``--params a --params b``: b's keys over a's over the defaults; a key both set is named once, with the
    file whose value is taken; base = "none" in a later file drops what came before it; a bad second file is
    one line naming that file."""
    import argparse

    from flyinghand_sym.cli import _load, build_parser
    from flyinghand_sym.params import ParameterError, load_params, repeated_keys

    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text("[gains.uav]\nnatural_frequency = 3.0\ndamping_ratio = 0.8\n")
    b.write_text("[gains.uav]\nnatural_frequency = 3.5\n[payload]\nobject_mass = 0.075\n")
    p = load_params([a, b])
    assert (p.gains.uav.natural_frequency, p.gains.uav.damping_ratio, p.payload.object_mass) == (3.5, 0.8, 0.075)
    assert p.source == f"{a} + {b}" and load_params([b, a]).gains.uav.natural_frequency == 3.0
    assert repeated_keys([a, b]) == [("gains.uav.natural_frequency", str(a), str(b))]
    args = build_parser().parse_args(["derive", "--params", str(a), "--params", str(b)])
    assert args.params == [str(a), str(b)]
    assert _load(args) == p
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"[flyinghand] --params: gains.uav.natural_frequency is set in {a} and again in {b}: {b}'s "
                   "value is taken"]
    assert _load(argparse.Namespace(params=None)) == load_params()
    from flyinghand_sym.params import default_toml_text

    whole = tmp_path / "whole.toml"
    whole.write_text('base = "none"\n' + default_toml_text())
    assert load_params([a, whole]).gains.uav == load_params().gains.uav   # a's gains dropped by a whole set
    bad = tmp_path / "bad.toml"
    bad.write_text("[gains.uav\n")
    with pytest.raises(ParameterError, match=f"--params {bad}: not valid TOML"):
        load_params([a, bad])
