"""``tuning.write_gains`` on a user's own files: every other table kept, a link written through, two writers
taking turns, and every bad file or choice one line with nothing written."""

from __future__ import annotations

import multiprocessing
import os
import tomllib

import pytest

from flyinghand_sym.params import load_params
from flyinghand_sym.tuning import GainsFileError, write_gains

PLANT = """# my flying hand: a heavier object, longer arms
[payload]
object_mass = 0.075  # kg, weighed

[manipulator]
upper_arm = 0.11
forearm = 0.22

[gains.uav]
natural_frequency = 3.0
"""


def test_the_other_tables_keys_and_comments_are_kept(tmp_path):
    f = tmp_path / "plant.toml"
    f.write_text(PLANT)
    p = write_gains(f, gate="quick", choices={"manipulator": (14.0, 0.9)})
    text = f.read_text()
    assert text.startswith("# my flying hand") and "object_mass = 0.075  # kg, weighed" in text
    data = tomllib.loads(text)
    assert data["manipulator"]["upper_arm"] == 0.11 and data["gains"]["uav"] == {"natural_frequency": 3.0}
    assert data["gains"]["manipulator"] == {"natural_frequency": 14.0, "damping_ratio": 0.9}
    assert p == load_params(f) and p.payload.object_mass == 0.075 and p.gains.manipulator.damping_ratio == 0.9
    # a loop's table without damping_ratio (hand-edited) and a file without [gains]
    write_gains(f, gate="quick", choices={"gripper": (40.0, 0.8)})
    assert load_params(f).gains.uav.damping_ratio == load_params().gains.uav.damping_ratio
    g = tmp_path / "nogains.toml"
    g.write_text("[payload]\nobject_mass = 0.06\n")
    assert write_gains(g, gate="quick", choices={"uav": (3.2, 0.75)}).payload.object_mass == 0.06
    # keep_existing=False drops the other loops' gains, not the other tables
    write_gains(f, gate="quick", choices={"attitude": (30.0, 0.7)}, keep_existing=False)
    data = tomllib.loads(f.read_text())
    assert set(data["gains"]) == {"attitude"} and data["payload"]["object_mass"] == 0.075


def test_a_link_is_written_through_and_nothing_else_is_touched(tmp_path):
    real = tmp_path / "real.toml"
    real.write_text(PLANT)
    link = tmp_path / "chosen_gains.toml"
    link.symlink_to(real)
    users = tmp_path / ".chosen_gains.toml.check.toml"   # the name the writer once used for its check
    users.write_text("mine\n")
    before = sorted(p.name for p in tmp_path.iterdir())
    write_gains(link, gate="quick", choices={"manipulator": (14.5, 0.8)})
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert tomllib.loads(real.read_text())["gains"]["manipulator"]["natural_frequency"] == 14.5
    assert users.read_text() == "mine\n" and sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.parametrize("text, choices, match", [
    ("[gains\n", {"uav": (3.0, 0.7)}, "not valid TOML"),
    ("gains = 5\n", {"uav": (3.0, 0.7)}, "must be a table of loops"),
    (PLANT, {"wrist": (3.0, 0.7)}, "no loop 'wrist'"),
    (PLANT, {"uav": (True, 0.7)}, r"gains.uav.natural_frequency = True: must be a positive finite number"),
    (PLANT, {"uav": ("3", 0.7)}, r"natural_frequency = '3'"),
    (PLANT, {"uav": (3.0, float("nan"))}, "damping_ratio = nan"),
    (PLANT, {"uav": (3.0,)}, "must be \\(natural_frequency"),
    (PLANT, [("uav", 3.0)], "not a dict"),
])
def test_a_bad_file_or_choice_is_one_line_and_nothing_is_written(tmp_path, text, choices, match):
    f = tmp_path / "g.toml"
    f.write_text(text)
    with pytest.raises(GainsFileError, match=match) as e:
        write_gains(f, choices, gate="quick")
    assert "\n" not in str(e.value) and e.value.exit_code == 2
    assert f.read_text() == text and [p.name for p in tmp_path.iterdir()] == ["g.toml"]


def _write(args):
    path, loop, values, start = args
    import time

    from flyinghand_sym.tuning import write_gains as wg

    time.sleep(max(0.0, start - time.time()))     # every writer starts at once
    for w in values:
        wg(path, {loop: (w, 0.7)}, gate="quick")
    return loop


@pytest.mark.slow
def test_two_writers_at_once_lose_nothing(tmp_path):
    """Four processes, one a loop, each writing its loop's gains eight times into one file, all at once: every
    write succeeds, and at the end every loop is in the file with the last value its writer wrote (a read of
    the file and its write by one writer are not split by another's), and no other file is left."""
    import time

    d = load_params().gains
    f = tmp_path / "chosen_gains.toml"
    start = time.time() + 8.0
    jobs = [(str(f), loop, [getattr(d, loop).natural_frequency * (1 + 0.001 * k) for k in range(8)], start)
            for loop in ("manipulator", "uav", "attitude", "gripper")]
    with multiprocessing.get_context("spawn").Pool(4) as pool:
        done = pool.map(_write, jobs)
    assert sorted(done) == sorted(j[1] for j in jobs)
    data = tomllib.loads(f.read_text())["gains"]
    assert {loop: t["natural_frequency"] for loop, t in data.items()} == {j[1]: j[2][-1] for j in jobs}
    assert [p.name for p in tmp_path.iterdir()] == ["chosen_gains.toml"]


@pytest.mark.slow
def test_the_gate_is_the_whole_verification_on_the_users_plant(tmp_path):
    """The full gate verifies the user's plant with the gains, not the defaults: gains that the quick checks
    pass are refused on a plant verify fails (an object too heavy for the UAV to hover with: the pre-flight
    criterion), naming it, with the file left as it was; on the defaults the same gains are written."""
    from flyinghand_sym.tuning import GainsRejected, gain_problems, plant, with_gains

    f = tmp_path / "chosen_gains.toml"
    assert write_gains(f, {"gripper": (16.0, 0.85)}).gains.gripper.natural_frequency == 16.0
    before = f.read_text()
    heavy = tmp_path / "heavy.toml"
    heavy.write_text("[payload]\nobject_mass = 3.0\n[verify]\nmax_payload = 3.2\n")
    mine = plant([heavy])
    assert gain_problems(with_gains(mine, {"gripper": (16.0, 0.9)})) == []
    with pytest.raises(GainsRejected, match="preflight: parameters: the UAV cannot hover level"):
        write_gains(f, {"gripper": (16.0, 0.9)}, plant=mine)
    assert f.read_text() == before
