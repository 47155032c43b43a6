"""The tuning notebooks: paired with their text form, stripped of outputs, executed headless in order
(01-03 write chosen_gains.toml, 04 and 05 use it); any error fails."""

from __future__ import annotations

import shutil
import tomllib
from pathlib import Path

import pytest
from conftest import ROOT, require

from flyinghand_sym.control.impedance import loop_mass

NOTEBOOKS = sorted((ROOT / "notebooks").glob("0*.ipynb"))


def test_every_notebook_is_paired_and_stripped():
    import jupytext
    import nbformat

    assert [p.stem for p in NOTEBOOKS] == ["01_manipulator_gains", "02_uav_gains", "03_gripper_gains", "04_mission",
                                           "05_arduino_export"]
    for nb_path in NOTEBOOKS:
        nb = nbformat.read(nb_path, as_version=4)
        text = jupytext.read(nb_path.with_suffix(".py"))
        assert [c.source for c in nb.cells] == [c.source for c in text.cells], f"{nb_path.name} differs from its .py"
        for c in nb.cells:
            if c.cell_type == "code":
                assert not c.outputs and c.execution_count is None, f"{nb_path.name}: outputs not stripped"
            assert "def " not in c.source and "sp.Symbol" not in c.source, f"{nb_path.name}: model code in a notebook"


def _execute(work: Path, plant_files=()):
    """Every notebook run in ``work``, in order, each in a fresh kernel; the plant from ``plant_files``
    through FLYINGHAND_PARAMS, as a user sets it."""
    import os

    import nbformat
    from jupyter_client import KernelManager
    from nbclient import NotebookClient

    from flyinghand_sym.codegen import avr

    require("the AVR toolchain (notebook 05)", not avr.missing_tools(),
            "apt-get install -y gcc-avr avr-libc binutils-avr simavr libsimavr-dev")
    out = {}
    before = os.environ.get("FLYINGHAND_PARAMS")
    os.environ["FLYINGHAND_PARAMS"] = os.pathsep.join(str(f) for f in plant_files)
    try:
        for nb_path in NOTEBOOKS:
            shutil.copy(nb_path, work / nb_path.name)
            nb = nbformat.read(work / nb_path.name, as_version=4)
            # a fresh kernel per notebook, over IPC sockets: with TCP ports a kernel now and then loses a
            # message here and the client waits out its whole timeout
            km = KernelManager(kernel_name="python3", transport="ipc", ip=str(work / f".{nb_path.stem}.kernel"))
            NotebookClient(nb, km=km, timeout=600, resources={"metadata": {"path": str(work)}}).execute()
            out[nb_path.stem] = nb
    finally:
        if before is None:
            del os.environ["FLYINGHAND_PARAMS"]
        else:
            os.environ["FLYINGHAND_PARAMS"] = before
    return out


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    work = tmp_path_factory.mktemp("notebooks")
    return work, _execute(work)


# another flying hand: a heavier UAV carrying a 50 % heavier object
PLANT = "[quadrotor]\nmass = 1.8\n[payload]\nobject_mass = 0.075\n"


@pytest.mark.slow
def test_every_notebook_runs_on_the_users_own_plant(tmp_path):
    """With FLYINGHAND_PARAMS naming a plant file, every notebook works on that plant: each shows it at its
    top (the file and the keys it changes with both values), the tuning notebooks check and write their
    gains on it (the file beside the plant's, not merged into it), and 04 and 05 fly and build that plant
    with those gains."""
    plant = tmp_path / "my_hand.toml"
    plant.write_text(PLANT)
    nbs = _execute(tmp_path, [plant])
    for name, nb in nbs.items():
        t = _text(nb)
        assert f"**The plant:** `{plant}" in t, name
        assert "| `payload.object_mass` | 0.05 | 0.075 | kg |" in t and "| `quadrotor.mass` | 1.65 | 1.8 | kg |" in t
    assert plant.read_text() == PLANT
    gains = tomllib.loads((tmp_path / "chosen_gains.toml").read_text())["gains"]
    assert set(gains) == {"manipulator", "uav", "attitude", "gripper"}
    assert f"`{plant} + chosen_gains.toml`" in _text(nbs["04_mission"])
    # the firmware's gains follow the heavier object (the manipulator's design mass carries it)
    assert "| `K` |" in _text(nbs["05_arduino_export"]) and "| `D` |" in _text(nbs["05_arduino_export"])


def _text(nb) -> str:
    parts = []
    for c in nb.cells:
        for o in c.get("outputs", []):
            parts.append(o.get("text", ""))
            parts += [str(v) for k, v in o.get("data", {}).items() if k.startswith("text/")]
    return "\n".join(parts)


@pytest.mark.slow
def test_tuning_notebooks_write_the_chosen_gains(executed, params):
    work, nbs = executed
    gains = tomllib.loads((work / "chosen_gains.toml").read_text())["gains"]
    assert gains["manipulator"] == {"natural_frequency": 15.0, "damping_ratio": 0.8}
    assert gains["uav"] == {"natural_frequency": 2.7, "damping_ratio": 0.8}
    assert gains["attitude"] == {"natural_frequency": 25.0, "damping_ratio": 0.8}
    assert gains["gripper"] == {"natural_frequency": 15.5, "damping_ratio": 0.85}
    t = _text(nbs["01_manipulator_gains"])
    m = loop_mass(params, "manipulator")      # the design mass: what the effector carries over the states
    # K = m w^2, D = 2 z m w (the unit's asterisk escaped for Markdown)
    assert f"{m * 15.0 ** 2:.5g} N/m" in t and f"{2 * 0.8 * m * 15.0:.5g} N\\*s/m" in t
    assert "fh_manipulator_impedance" in t and "fh_manipulator_kinematics" in t and "cycles" in t
    assert "The loop passes." in t and "requirements.min_phase_margin" in t
    assert "attitude / uav natural frequency: 9.26, at least the required 5" in _text(nbs["02_uav_gains"])
    for nb in nbs.values():
        assert sum(1 for c in nb.cells for o in c.get("outputs", []) if "image/png" in o.get("data", {})) >= (
            0 if nb is nbs["05_arduino_export"] else 3)


@pytest.mark.slow
def test_mission_and_arduino_notebooks_report_their_results(executed):
    work, nbs = executed
    t = _text(nbs["04_mission"])
    assert "| contact (dock) |" in t and "| object dropped | False | no |" in t
    assert "| mission goal reached | True | |" in t
    assert (work / "mission_run" / "fig3_uav_tracking.png").is_file()
    t = _text(nbs["05_arduino_export"])
    assert "`fh_manipulator_control`" in t and "Library:" in t and "static SRAM" in t
    assert (work / "FlyingHand_chosen" / "library.properties").is_file()
    # what will be flashed, built and run: the example sketches, the flight firmware in the loop
    assert "ManipulatorImpedance:" in t and "GripperImpedance:" in t and "serial:" in t
    assert "No constant of the firmware differs from the defaults'." in t     # 01-03 chose the defaults
    assert "In the loop: " in t and " 0 overruns" in t and "run-time inputs" in nbs["05_arduino_export"].cells[0].source


@pytest.mark.slow
def test_the_design_tables_units_are_not_markdown_emphasis(params):
    """N*m*s/rad in a Markdown table: the asterisks escaped, so that the unit renders as written."""
    from flyinghand_sym import tuning

    t = tuning.summary(tuning.design(params, "attitude", 25.0, 0.8))
    assert r"N\*m\*s/rad" in t and "N*m*s/rad" not in t.replace(r"\*", "")


@pytest.mark.slow
def test_gains_the_verification_fails_are_not_written_without_saying_so(params, tmp_path, capsys):
    """Notebook 02's guard: w = 9 rad/s for the UAV under the attitude loop's 25 (ratio 2.78, 5 required: the
    mission then diverges at 8.46 s) is refused in one line naming the ratio and the requirement, and the
    file is left as it was; 5 rad/s (ratio 5) is written; with allow_failing the failing gains are written
    with the failure in the file's header and a warning on the output. The ratio follows the gains shown."""
    from flyinghand_sym import tuning

    f = tmp_path / "chosen_gains.toml"
    tuning.write_gains(f, {"manipulator": (15.0, 0.8)})
    before = f.read_text()
    with pytest.raises(tuning.GainsRejected, match=r"attitude / uav natural frequency: 2\.78, BELOW the required 5 "
                                                   r"\(requirements\.attitude_over_position\)") as e:
        tuning.write_gains(f, {"uav": (9.0, 0.8), "attitude": (25.0, 0.8)})
    assert e.value.exit_code == 2 and "\n" not in str(e.value)
    assert f.read_text() == before
    p = tuning.write_gains(f, {"uav": (5.0, 0.8), "attitude": (25.0, 0.8)})
    assert p.gains.uav.natural_frequency == 5.0 and p.gains.manipulator.natural_frequency == 15.0
    tuning.write_gains(f, {"uav": (9.0, 0.8)}, allow_failing=True)
    assert f.read_text().startswith("# FAILS THE VERIFICATION: attitude / uav natural frequency: 2.78")
    assert "warning" in capsys.readouterr().out
    shown = tuning.show(params, "uav", 9.0, 0.8, {"attitude": (25.0, 0.8)})
    assert shown["separations"] == ["attitude / uav natural frequency: 2.78, BELOW the required 5 "
                                    "(requirements.attitude_over_position)"]
    # a tendon loop slower than the manipulator's, and a sampled loop the gains make unstable
    assert any("gripper / manipulator" in x for x in tuning.gain_problems(
        tuning.with_gains(params, {"gripper": (10.0, 0.9)})))
    assert any("unstable" in x for x in tuning.gain_problems(tuning.with_gains(params, {"uav": (300.0, 0.8)})))


def test_the_sliders_redo_the_design_on_release_and_each_notebook_says_where_its_gains_file_is():
    """The design (some 0.3 s) reruns when a slider is let go, not at every step of a drag; each notebook's
    text names chosen_gains.toml and says whether it writes it (01-03, in the folder it runs in) or reads it
    (04, 05)."""
    import jupytext

    from flyinghand_sym import tuning

    calls = []
    panel = tuning.sliders(lambda natural_frequency, damping_ratio: calls.append(natural_frequency), 3.0, 0.8, 10.0)
    sliders = [c for c in panel.children if hasattr(c, "continuous_update")]
    assert len(sliders) == 2 and not any(c.continuous_update for c in sliders)
    for nb_path in NOTEBOOKS:
        text = "\n".join(c.source for c in jupytext.read(nb_path.with_suffix(".py")).cells
                         if c.cell_type == "markdown")
        assert "chosen_gains.toml" in text, nb_path.name
        if nb_path.stem[:2] in ("01", "02", "03"):
            assert "writes" in text and "in the folder the notebook runs in" in text, nb_path.name
        else:
            assert "which it reads from the folder" in text, nb_path.name
