"""Nothing of the user's is lost and nothing wrong is served: output folders holding the user's files, the
cache entries (broken, edited, hostile), the compiled library, inputs that are not regular files, outputs
where a folder stands, and the C API's edges (a huge contact normal, an unknown hybrid state)."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT


def _cli(*args, cache, cwd=ROOT):
    env = dict(os.environ, FLYINGHAND_CACHE=str(cache))
    return subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", *args], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=900)


def _tree(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.slow
@pytest.mark.parametrize("cmd", ["generate", "derive"])
def test_a_folder_with_the_users_files_is_refused_then_kept_with_force(tmp_path, cmd):
    u = tmp_path / "u"
    (u / "sub").mkdir(parents=True)
    (u / "notes.txt").write_text("mine")
    (u / "sub" / "thesis.tex").write_text("mine")
    cache = tmp_path / "cache"
    r = _cli(cmd, "--out", str(u), cache=cache)
    assert r.returncode == 2 and "did not write" in r.stderr and "notes.txt" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and sorted(_tree(u)) == ["notes.txt", "sub/thesis.tex"]
    r = _cli(cmd, "--out", str(u), "--force", cache=cache)
    assert r.returncode == 0, r.stderr
    assert (u / "notes.txt").read_text() == "mine" and (u / "sub" / "thesis.tex").read_text() == "mine"
    theirs = {"notes.txt", "sub/thesis.tex"}
    ref = ROOT / ("generated" if cmd == "generate" else "derivations")
    assert {k: v for k, v in _tree(u).items() if k not in theirs} == _tree(ref)
    # a file the command wrote earlier and no longer writes is removed; nothing else
    owned = json.loads((u / ".flyinghand-owned.json").read_text())
    owned["files"].append("old_output.c")
    (u / ".flyinghand-owned.json").write_text(json.dumps(owned))
    (u / "old_output.c").write_text("stale")
    r = _cli(cmd, "--out", str(u), "--force", cache=cache)
    assert r.returncode == 0 and not (u / "old_output.c").exists() and (u / "notes.txt").exists()


@pytest.mark.slow
def test_a_rerun_into_its_own_folder_needs_no_force(tmp_path):
    cache = tmp_path / "cache"
    assert _cli("derive", "--out", str(tmp_path / "d"), cache=cache).returncode == 0
    r = _cli("derive", "--out", str(tmp_path / "d"), cache=cache)
    assert r.returncode == 0, r.stderr


def _entry(cache):
    (f,) = (cache / "generate").glob("*.json")
    return f


@pytest.fixture(scope="module")
def warm(tmp_path_factory):
    """A generated tree and the cache that holds it (one cold run for the module)."""
    t = tmp_path_factory.mktemp("warm")
    assert _cli("generate", "--out", str(t / "cold"), cache=t / "cache").returncode == 0
    return t


@pytest.mark.slow
@pytest.mark.parametrize("bad", ["[]", '"hello"', '{"c/fh_api.c": 5}', "{}", "edited", "../x", "/abs",
                                 "truncated"])
def test_a_cache_entry_that_fails_its_checks_is_a_miss_never_served(tmp_path, bad, warm):
    import shutil

    cache = tmp_path / "cache"
    shutil.copytree(warm / "cache", cache)
    cold = tmp_path / "cold"
    shutil.copytree(warm / "cold", cold)
    f = _entry(cache)
    entry = json.loads(f.read_text())
    if bad == "edited":  # the output zeroing removed from the API, digest left as it was
        api = entry["files"]["c/fh_api.c"]
        assert "x[i] = 0;" in api
        entry["files"]["c/fh_api.c"] = api.replace("x[i] = 0;", ";")
        text = json.dumps(entry)
    elif bad in ("../x", "/abs"):  # a hostile path, with a digest that matches
        from flyinghand_sym.cache import _content_digest

        entry["files"][bad] = "outside"
        entry["sha256"] = _content_digest(entry["files"])
        text = json.dumps(entry)
    elif bad == "truncated":
        text = f.read_text()[:1000]
    else:
        text = bad
    f.write_text(text)
    out = tmp_path / "out"
    r = _cli("generate", "--out", str(out), cache=cache)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert "from the cache" not in r.stderr and "not used" in r.stderr
    assert _tree(out) == _tree(cold)
    assert not (tmp_path / "x").exists() and not os.path.exists("/abs")
    # --check against a folder after a bad entry compares with a recomputation
    f.write_text(text)
    r = _cli("generate", "--check", "--out", str(cold), cache=cache)
    assert r.returncode == 0 and "up to date" in r.stderr and "not used" in r.stderr


@pytest.mark.slow
def test_an_unusable_cache_folder_runs_uncached_with_a_warning(tmp_path):
    blocker = tmp_path / "cachefile"
    blocker.write_text("a file where the cache folder goes")
    r = _cli("derive", "--out", str(tmp_path / "d"), cache=blocker)
    assert r.returncode == 0 and "running uncached" in r.stderr
    assert _tree(tmp_path / "d") == _tree(ROOT / "derivations")


def test_a_truncated_compiled_library_is_rebuilt_not_loaded(tmp_path, monkeypatch, host_cc):
    import casadi as ca

    from flyinghand_sym.sim import compiled

    monkeypatch.setenv("FLYINGHAND_CACHE", str(tmp_path))
    x = ca.SX.sym("x", 2)
    f = ca.Function("fh_probe", [x], [ca.sin(x) * 3])
    so = compiled.shared_library(f)
    so.write_bytes(so.read_bytes()[:100])
    so2 = compiled.shared_library(f)
    assert so2 == so and hashlib.sha256(so.read_bytes()).hexdigest() == (so.with_name(so.name + ".sha256")
                                                                         .read_text().strip())
    assert float(compiled.native(f)(np.array([0.5, 1.0]))[0][0, 0]) == pytest.approx(3 * np.sin(0.5))


@pytest.mark.slow
@pytest.mark.parametrize("what", ["fifo", "dev", "folder", "big"])
def test_inputs_that_are_not_regular_files_are_one_line(tmp_path, what):
    p = tmp_path / "in.toml"
    if what == "fifo":
        os.mkfifo(p)
    elif what == "dev":
        p = "/dev/zero"
    elif what == "folder":
        p.mkdir()
    else:
        p.write_text('[quadrotor]\nmass = "' + "x" * 5_000_000 + '"\n')
    for args in (("derive", "--out", str(tmp_path / "d"), "--params", str(p)),
                 ("simulate", "--out", str(tmp_path / "s"), "--mission", str(p))):
        r = _cli(*args, cache=tmp_path / "cache")
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and len(r.stderr) < 400
        assert not (tmp_path / "d").exists() and not (tmp_path / "s").exists()


def test_a_long_value_is_quoted_cut(tmp_path):
    p = tmp_path / "long.toml"
    p.write_text('[quadrotor]\nmass = "' + "x" * 100_000 + '"\n')
    r = _cli("derive", "--out", str(tmp_path / "d"), "--params", str(p), cache=tmp_path / "cache")
    assert r.returncode == 2 and "100002 characters" in r.stderr and len(r.stderr) < 300


@pytest.mark.parametrize("args, folder", [(("verify", "--json", "{t}/v.json"), "v.md"),
                                          (("verify", "--json", "{t}/v.json"), "v_loops.png"),
                                          (("simulate", "--out", "{t}/run"), "run/summary.json")])
def test_a_folder_where_an_output_file_goes_is_refused_before_any_work(tmp_path, args, folder):
    (tmp_path / folder).mkdir(parents=True)
    before = _tree(tmp_path)
    r = _cli(*[a.format(t=tmp_path) for a in args], cache=tmp_path / "cache")
    assert r.returncode == 2 and str(tmp_path / folder) in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert "[flyinghand]" not in r.stderr          # refused before any work started
    assert _tree(tmp_path) == before and not [p for p in tmp_path.rglob(".*.*") if p.is_file()]


def test_grasp_matrix_of_a_huge_normal_and_uav_control_of_an_unknown_state(params, rng):
    from flyinghand_sym.control.uav import uav_control
    from flyinghand_sym.models import contact as cm
    from flyinghand_sym.numeric.bridge import evaluate

    sf = cm.grasp_matrix(7)
    P, N = rng.normal(size=21), rng.normal(size=21)
    ref = evaluate(sf, p_c=P, n_c=N)["G"]
    for scale in (1e200, 1.34e154 * 10, 1e-6):
        r = evaluate(sf, p_c=P, n_c=N * scale)
        assert r["status"][0] == 0 and np.max(np.abs(r["G"] - ref)) < 1e-12
    assert evaluate(sf, p_c=P, n_c=np.r_[N[:3] * 1e-12, N[3:]])["status"][0] == 1
    for state, status in ((-1, 3), (0.5, 3), (3, 3), (1e30, 3), (0, 0), (1, 0), (2, 0)):
        r = evaluate(uav_control(params), p_b_i=[0, 0, -1], v_b_i=[0, 0, 0], p_ref=[0, 0, -1], K=[1] * 3,
                     D=[1] * 3, yaw_ref=[0.0], state=[state])
        assert r["status"][0] == status


@pytest.mark.slow
def test_the_c_api_zeroes_the_outputs_of_an_unknown_state(params, tmp_path, host_cc):
    from flyinghand_sym.control.uav import uav_control
    from flyinghand_sym.testing.host import HostLibrary, build_host_library

    lib = HostLibrary(build_host_library(ROOT / "generated" / "c", tmp_path))
    sf = uav_control(params)
    st, out = lib.call(sf, p_b_i=[0, 0, -1], v_b_i=[0, 0, 0], p_ref=[0, 0, -1.5], K=[5] * 3, D=[1] * 3,
                       yaw_ref=[0.0], state=[3])
    assert st == 3 and all(np.all(np.asarray(v) == 0) for v in out.values())
    st, out = lib.call(sf, p_b_i=[0, 0, -1], v_b_i=[0, 0, 0], p_ref=[0, 0, -1.5], K=[5] * 3, D=[1] * 3,
                       yaw_ref=[0.0], state=[2])
    assert st == 0 and out["thrust"][0] > 0


def test_all_gives_each_job_every_option_its_command_has():
    """``flyinghand all`` runs each job with the namespace its own command would parse (every option at its
    default, then all's outputs): an option added to a command cannot be missing from all's run of it (it
    was: ``simulate --firmware`` broke ``all`` until the steps were built from the parser)."""
    import argparse

    from flyinghand_sym import cli

    args = cli.build_parser().parse_args(["all"])
    subs = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    steps = cli.all_steps(args)
    assert [name for name, _, _ in steps] == ["derive", "generate", "arduino", "verify", "simulate"]
    for name, fn, ns in steps:
        dests = {a.dest for a in subs[name]._actions if a.dest != "help"}
        assert dests <= set(vars(ns)), (name, dests - set(vars(ns)))
        assert fn is getattr(cli, "cmd_" + name)
    sim = dict(steps[-1][2].__dict__)
    assert sim["firmware"] is False and sim["link_loss"] is None and sim["out"].endswith("mission")


def test_files_are_written_with_the_users_umask(tmp_path):
    """An output file gets 0666 less the umask, as a plain open gives it (the atomic write's temporary file
    is 0600), under two umasks."""
    import os

    from flyinghand_sym.fileio import write_atomic

    old = os.umask(0o022)
    try:
        write_atomic(tmp_path / "a.txt", "x")
        assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o644
        os.umask(0o007)
        write_atomic(tmp_path / "b.txt", "x")
        assert (tmp_path / "b.txt").stat().st_mode & 0o777 == 0o660
    finally:
        os.umask(old)
