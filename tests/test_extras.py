"""Extras by concern: the toolkit's core imports and runs without Dask, pyarrow, SALib, pyserial or MuJoCo,
and a command that needs one says, in one line with exit 2, which extra installs it. Each check runs in a
fresh interpreter where those modules cannot be imported (a meta-path finder refuses them, as on a machine
with ``pip install flyinghand_sym`` alone)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

BLOCK = textwrap.dedent("""
    import sys
    BLOCKED = {"dask", "distributed", "pyarrow", "SALib", "serial", "mujoco"}
    class _Refuse:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)
            return None
    sys.meta_path.insert(0, _Refuse())
""")


def _python(code: str, *, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}
    return subprocess.run([sys.executable, "-c", BLOCK + textwrap.dedent(code)], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=300)


def test_the_core_imports_without_the_extras(tmp_path):
    """Every module of the core rooms (models, control, numeric, codegen, verify, derive, sim, pil, mjcf's
    writer, the CLI) imports with the extras refused, and none of the refused modules got loaded."""
    r = _python("""
        import importlib, pkgutil
        import flyinghand_sym
        skip = ("flyinghand_sym.testing",)
        names = [m.name for m in pkgutil.walk_packages(flyinghand_sym.__path__, "flyinghand_sym.")
                 if not m.name.startswith(skip)]
        for name in names:
            importlib.import_module(name)
        loaded = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)
        print(len(names), "modules;", "loaded:", loaded)
    """, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    n = int(r.stdout.split()[0])
    assert n > 60 and r.stdout.strip().endswith("loaded: []"), r.stdout


@pytest.mark.parametrize("argv, extra, package", [
    (["campaign", "nope.toml", "--out", "c"], "campaign", "distributed"),
    (["link", "--port", "loop://"], "link", "pyserial"),
])
def test_a_command_names_the_extra_it_needs(tmp_path, argv, extra, package):
    """``campaign`` without Dask and ``link`` without pyserial: one line naming the extra and the package,
    exit 2, no traceback, and nothing written in the folder."""
    r = _python(f"""
        from flyinghand_sym.cli import main
        raise SystemExit(main({argv!r}))
    """, cwd=tmp_path)
    err = r.stderr.strip()
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert f"flyinghand_sym[{extra}]" in err and package in err, err
    assert list(tmp_path.iterdir()) == []


def test_require_names_the_extra_and_passes_a_present_module(tmp_path, monkeypatch):
    """``extras.require`` returns a module that is there, and refuses one that is not with the extra's name;
    a present module whose own import is broken is not mistaken for a missing extra."""
    from flyinghand_sym import extras

    assert extras.require("json", "a test").dumps([1]) == "[1]"
    monkeypatch.setitem(extras.EXTRAS, "fh_absent_mod", ("campaign", "fh-absent"))
    with pytest.raises(extras.ExtraMissing, match=r"campaigns need fh-absent.*flyinghand_sym\[campaign\]"):
        extras.require("fh_absent_mod.sub", "campaigns")
    (tmp_path / "fh_broken_mod.py").write_text("import fh_absent_inner\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ModuleNotFoundError, match="fh_absent_inner"):
        extras.require("fh_broken_mod", "a test")


def test_tuning_finds_generated_from_an_installed_package(tmp_path, monkeypatch):
    """The notebooks' AVR budget reads ``generated/MANIFEST.json`` from the current folder or from
    ``FLYINGHAND_GENERATED``, not only from beside the package's source (which an installed package has not)."""
    import json

    from flyinghand_sym import tuning
    from flyinghand_sym.params import load_params

    params = load_params()
    monkeypatch.setattr(tuning, "CHECKOUT_MANIFEST", tmp_path / "none" / "MANIFEST.json")
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("FLYINGHAND_GENERATED", raising=False)
    assert tuning.find_manifest() is None
    assert "flyinghand generate" in tuning.avr_budget(params, "manipulator")["note"]
    manifest = {"arduino": {"functions": {"fh_manipulator_impedance": {"cycles_max": 16000},
                                          "fh_manipulator_kinematics": {"cycles_max": 24000}}}}
    (tmp_path / "generated").mkdir()
    (tmp_path / "generated" / "MANIFEST.json").write_text(json.dumps(manifest))
    assert tuning.find_manifest() == tmp_path / "generated" / "MANIFEST.json"
    assert tuning.avr_budget(params, "manipulator")["cycles"] == 16000
    other = tmp_path / "elsewhere"
    other.mkdir()
    (other / "MANIFEST.json").write_text(json.dumps({"arduino": {"functions": {
        "fh_manipulator_impedance": {"cycles_max": 8000}, "fh_manipulator_kinematics": {"cycles_max": 24000}}}}))
    monkeypatch.setenv("FLYINGHAND_GENERATED", str(other))
    assert tuning.avr_budget(params, "manipulator")["cycles"] == 8000
