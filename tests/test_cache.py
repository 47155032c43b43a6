"""The pipeline's content-hash cache: a hit gives exactly what a cold run gives; any change of
parameters, code or tool versions misses; a broken entry is a miss; bad input is still refused."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest
from conftest import ROOT


def _cli(*args, cache, cwd=ROOT, pythonpath=None):
    env = dict(os.environ, FLYINGHAND_CACHE=str(cache))
    if pythonpath:
        env["PYTHONPATH"] = str(pythonpath)
    return subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", *args], capture_output=True, text=True,
                          cwd=cwd, env=env)


def _tree(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_a_cache_hit_writes_exactly_the_cold_tree(tmp_path):
    cache = tmp_path / "cache"
    cold = _cli("generate", "--out", str(tmp_path / "cold"), cache=cache)
    assert cold.returncode == 0, cold.stderr
    assert "from the cache" not in cold.stderr
    hit = _cli("generate", "--out", str(tmp_path / "hit"), cache=cache)
    assert hit.returncode == 0 and "inputs unchanged" in hit.stderr
    assert _tree(tmp_path / "cold") == _tree(tmp_path / "hit") == _tree(ROOT / "generated")
    d1 = _cli("derive", "--out", str(tmp_path / "d1"), cache=cache)
    d2 = _cli("derive", "--out", str(tmp_path / "d2"), cache=cache)
    assert "from the cache" not in d1.stderr and "from the cache" in d2.stderr
    assert _tree(tmp_path / "d1") == _tree(tmp_path / "d2") == _tree(ROOT / "derivations")
    # a broken entry is a miss, recomputed to the same tree
    for f in (cache / "generate").glob("*.json"):
        f.write_text("{not json")
    again = _cli("generate", "--out", str(tmp_path / "again"), cache=cache)
    assert again.returncode == 0 and "from the cache" not in again.stderr
    assert _tree(tmp_path / "again") == _tree(tmp_path / "cold")


@pytest.mark.slow
def test_parameters_code_and_tools_change_the_key(tmp_path, monkeypatch):
    from flyinghand_sym import cache
    from flyinghand_sym.params import load_params

    p0 = load_params()
    f = tmp_path / "w.toml"
    f.write_text("[gains.manipulator]\nnatural_frequency = 21.0\n")
    k0 = cache.key("generate", p0.digest(), cache.GENERATE_SOURCES)
    assert cache.key("generate", load_params(f).digest(), cache.GENERATE_SOURCES) != k0
    # code: a copy of the package with one comment more in a model file
    pkg = tmp_path / "src" / "flyinghand_sym"
    shutil.copytree(ROOT / "flyinghand_sym", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    code = ("from flyinghand_sym import cache; from flyinghand_sym.params import load_params; "
            "print(cache.key('generate', load_params().digest(), cache.GENERATE_SOURCES))")
    same = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                          env=dict(os.environ, PYTHONPATH=str(pkg.parent))).stdout.strip()
    assert same == k0
    with open(pkg / "models" / "delta.py", "a") as fh:
        fh.write("\n# a change\n")
    changed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                             env=dict(os.environ, PYTHONPATH=str(pkg.parent))).stdout.strip()
    assert changed and changed != k0
    # an assembly template of the Arduino library
    with open(pkg / "codegen" / "templates" / "fh_fadd.S", "a") as fh:
        fh.write("\n; a change\n")
    changed_s = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                               env=dict(os.environ, PYTHONPATH=str(pkg.parent))).stdout.strip()
    assert changed_s and changed_s not in (k0, changed)
    # a Jinja template of the generated sketches, and one of the derivations (their text is the output's)
    keys = {k0, changed, changed_s}
    for rel, sources in ((("codegen", "templates", "firmware", "FlyingHandFirmware.ino.j2"), "GENERATE_SOURCES"),
                         (("derive", "templates", "delta.md.j2"), "DERIVE_SOURCES")):
        with open(pkg.joinpath(*rel), "a") as fh:
            fh.write("\n// a change\n")
        code_t = code.replace("cache.GENERATE_SOURCES", f"cache.{sources}")
        k_t = subprocess.run([sys.executable, "-c", code_t], capture_output=True, text=True, cwd=tmp_path,
                             env=dict(os.environ, PYTHONPATH=str(pkg.parent))).stdout.strip()
        assert k_t and k_t not in keys, rel
        keys.add(k_t)
    # tools
    versions = dict(cache.tool_versions(), **{"avr-gcc": "99.0"})
    monkeypatch.setattr(cache, "tool_versions", lambda: versions)
    assert cache.key("generate", p0.digest(), cache.GENERATE_SOURCES) != k0


@pytest.mark.slow
def test_bad_geometry_is_refused_even_with_a_warm_cache(tmp_path):
    cache = tmp_path / "cache"
    assert _cli("derive", "--out", str(tmp_path / "d"), cache=cache).returncode == 0
    bad = tmp_path / "bad.toml"
    bad.write_text("[manipulator]\nforearm = 0.02\n")
    for cmd in ("derive", "generate"):
        r = _cli(cmd, "--out", str(tmp_path / f"x_{cmd}"), "--params", str(bad), cache=cache)
        assert r.returncode == 2 and "workspace" in r.stderr and "Traceback" not in r.stderr
        assert not (tmp_path / f"x_{cmd}").exists()
