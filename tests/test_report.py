"""The passivity check report: self-contained HTML and Markdown from the verification results, the
verdict table, failing verdicts shown and --strict, numbers against independent evaluations."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest
from conftest import ROOT


def _report(out, *extra):
    return subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "report", "--out", str(out), *extra],
                          capture_output=True, text=True, cwd=ROOT)


@pytest.fixture(scope="module")
def default_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    r = _report(out)
    assert r.returncode == 0, r.stderr
    return out


@pytest.mark.slow
def test_html_is_self_contained_and_says_what_the_markdown_says(default_report):
    html = (default_report / "report.html").read_text()
    srcs = re.findall(r"src='([^']*)'", html)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)       # nothing outside the page
    assert "http://" not in html and "https://" not in html
    md = (default_report / "report.md").read_text()
    for png in re.findall(r"\]\(([^)]+\.png)\)", md):
        assert (default_report / png).read_bytes()[:4] == b"\x89PNG"
    for title in ("UAV position loop", "Attitude loop", "Manipulator", "Gripper", "Per hybrid state",
                  "sample-time sweep", "Lemma 6.7", "free flight", "dock", "aerial grasp"):
        assert title in md and title in html, title
    # the verdict table at the top: every criterion with a result, all passing on the defaults
    top = md.split("## Verdicts")[1].split("\n## ")[0]
    rows = [r for r in top.splitlines() if r.startswith("| ") and not r.startswith("| subsystem")]
    assert len(rows) > 40 and all(r.rstrip().endswith("| pass |") for r in rows)
    assert {r.split("|")[1].strip() for r in rows} == {"uav", "attitude", "manipulator", "gripper", "preflight"}


@pytest.mark.slow
def test_report_names_its_parameters_and_the_manifest(default_report):
    manifest = json.loads((ROOT / "generated" / "MANIFEST.json").read_text())
    h = manifest["input_hash"]
    md = (default_report / "report.md").read_text()
    assert f"`{h[:16]}`" in md and "Parameters: `default`" in md
    doc = json.loads((default_report / "report.json").read_text())
    assert doc["generated_manifest_input_hash"] == h and doc["verdict"] == "pass"
    assert set(doc["subsystems"]) == {"uav", "attitude", "manipulator", "gripper", "preflight"}


@pytest.mark.slow
def test_attitude_numbers_against_the_design_and_the_sampled_boundary(default_report, params):
    from flyinghand_sym.control import linear

    doc = json.loads((default_report / "report.json").read_text())["subsystems"]["attitude"]
    q, g = params.quadrotor, params.gains.attitude
    T_att = 1 / q.attitude_rate
    for J, (axis, a) in zip(q.inertia, doc["axes"].items()):
        K_w, K_R = 2 * g.damping_ratio * J * g.natural_frequency, J * g.natural_frequency ** 2
        assert a["ofp_index"] == pytest.approx(K_w, rel=1e-6), axis       # OFP of (13) is its damping
        t = a["discrete"]["max_stable_sample_time_s"]
        assert t > T_att
        rho = [linear.spectral_radius(linear.sampled_loop(J, [K_R], [K_w], f * t)) for f in (0.999, 1.001)]
        assert rho[0] < 1 < rho[1]                                      # just inside, just outside
    # without the moment feed-forward the pitch loop would hold M / K_R (aerial grasp carries the most)
    s = doc["states"]
    assert abs(s["aerial_grasp"]["static_moment_Nm"][1]) > abs(s["free_flight"]["static_moment_Nm"][1]) > 0
    err = s["free_flight"]["attitude_error_without_feedforward_rad"][1]
    assert err == pytest.approx(s["free_flight"]["static_moment_Nm"][1] / doc["stiffness"][1])


@pytest.mark.slow
def test_a_failing_verdict_is_shown_with_its_reason_and_exits_nonzero(tmp_path):
    """A failing verdict writes the whole report, then exits 1 naming the failing criteria, with or without
    --strict (a script reading the exit code must not take it for a pass)."""
    slow = tmp_path / "slow.toml"
    slow.write_text("[firmware]\nloop_rate = 20.0\n")
    r = _report(tmp_path / "lax", "--params", str(slow))
    assert r.returncode == 1 and "verification failed" in r.stderr.strip().splitlines()[-1]
    md = (tmp_path / "lax" / "report.md").read_text()
    assert "Overall verdict: **FAIL**" in md and "verdict **FAIL**" in md
    assert re.search(r"\| manipulator \| spectral radius at 20 Hz .*\| FAIL \|", md)
    assert "sampled loop unstable at T = 0.05 s" in md
    html = (tmp_path / "lax" / "report.html").read_text()
    assert "class='fail'" in html
    r = _report(tmp_path / "strict", "--params", str(slow), "--strict")
    assert r.returncode == 1 and "sampled loop unstable" in r.stderr.strip().splitlines()[-1]


@pytest.mark.slow
def test_bad_parameters_write_no_report(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[gains.attitude]\ndamping_ratio = -0.5\n")
    r = _report(tmp_path / "out", "--params", str(bad))
    assert r.returncode == 2 and "gains.attitude.damping_ratio" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_verify_writes_the_report_from_the_same_results(tmp_path):
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "verify", "--json", str(tmp_path / "v.json"),
                        "--report", str(tmp_path / "rep")], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "v.json").read_text()) == json.loads((tmp_path / "rep" / "report.json").read_text())
    assert (tmp_path / "rep" / "report.html").read_text().count("data:image/png;base64,") > 10


def test_the_attitude_loops_plots_speak_in_its_own_units():
    """An attitude loop's step and Bode plots in N*m/rad, N*m*s/rad, rad and N*m; the translational loops'
    in N/m and m."""
    from flyinghand_sym.verify.figures import plot_units

    a = plot_units("attitude_pitch")
    assert (a["K"], a["D"], a["d_unit"], a["q_unit"], a["Y"]) == ("N*m/rad", "N*m*s/rad", "N*m", "mrad", "rad/(N*m*s)")
    for name in ("uav", "manipulator", "gripper"):
        t = plot_units(name)
        assert (t["K"], t["D"], t["d_unit"], t["q_unit"]) == ("N/m", "N*s/m", "N", "mm")
    # the tendon's loop in its own coordinate s, not the effector's p
    assert (plot_units("gripper")["q"], plot_units("gripper")["rate"]) == ("s - s*", "s'")
    assert (plot_units("manipulator")["q"], plot_units("manipulator")["rate"]) == ("p - p*", "p'")


@pytest.mark.slow
def test_the_report_says_when_by_what_and_how_it_was_made(default_report):
    """The header: the date, the package's version and commit (this checkout's), the command line, the
    parameters' digest."""
    import subprocess

    from flyinghand_sym import __version__

    md = (default_report / "report.md").read_text()
    head = md.split("## ")[0]
    commit = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True,
                            cwd=ROOT).stdout.strip()
    assert re.search(r"Made \d{4}-\d\d-\d\d \d\d:\d\d UTC by flyinghand_sym " + re.escape(__version__), head)
    assert f"(commit `{commit}" in head and " with `" in head and "digest `" in head


def test_an_ifp_index_zero_to_the_solvers_precision_is_shown_as_zero_with_its_reason():
    from flyinghand_sym.verify.document import ifp_text

    t = ifp_text(-7.5e-9, 1e-6)
    assert t.startswith("0 within 1e-06 (computed -7.5e-09)") and "no direct feedthrough" in t
    assert ifp_text(0.2, 1e-6) == "0.2" and ifp_text(None, 1e-6) == "infeasible"
    assert ifp_text(-3e-6, 1e-6) == "-3e-06"


@pytest.mark.slow
def test_the_report_has_the_missions_storage_check_with_each_excess_explained(default_report):
    """The report flies the default mission and shows each loop's largest storage excess along it, when,
    and what explains it; the storage plot is embedded."""
    md = (default_report / "report.md").read_text()
    assert "## Along the mission's trajectory" in md
    assert re.search(r"\| manipulator \| [0-9.e-]+ \| [0-9.]+ \| [0-9.e-]+ \| [^|]*the firmware law acts on its "
                     r"readings[^|]*\|", md)
    assert re.search(r"\| gripper \| [^|]*\| [^|]*\| [^|]*\| [^|]*after: gripper closes", md)
    assert "(report_trajectory_storage.png)" in md or "trajectory_storage.png" in md
    assert (default_report / "trajectory_storage.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_the_report_opens_with_a_one_screen_summary_and_explains_the_ifp_index_once(default_report):
    """The summary comes before the details: a row per loop (the attitude per axis) with passive, stable as
    sampled, the sampled margins each against its requirement and the requirement with least room; the IFP
    index's zero is explained once, not in every loop's table."""
    from flyinghand_sym.verify.document import IFP_ZERO_REASON

    md = (default_report / "report.md").read_text()
    assert md.index("## Summary") < md.index("## Verdicts")
    summary = md[md.index("## Summary"):md.index("## Verdicts")]
    rows = [r for r in summary.splitlines() if r.startswith("| ") and "---" not in r][1:]
    assert sorted(r.split("|")[1].strip() for r in rows) == sorted(["UAV position", "attitude pitch", "attitude roll",
                                                                    "attitude yaw", "manipulator", "gripper"])
    assert all("| yes | yes (radius" in r for r in rows)
    gripper = next(r for r in rows if r.startswith("| gripper"))
    # the tuned gripper's 46.0 deg against the 45 required (the trial's 24.3 deg failed it); its binding
    # requirement the spectral radius over the gains the board accepts (0.9908 below 1)
    assert "| 46 (>= 45) |" in gripper and "| 6.98 (>= 2) |" in gripper and "FAILS" not in summary
    assert "spectral radius over the gains the board accepts (+0.9% of < 1)" in gripper
    assert md.count(IFP_ZERO_REASON) == 1


@pytest.mark.slow
def test_verify_with_its_report_writes_each_plot_once(tmp_path):
    """verify --report: the verification's Markdown shows the report's plots (the same figures), so no PNG
    is written twice; every image it shows is there."""
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "verify", "--json", "out/v.json", "--report",
                        "out/passivity"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out"
    assert not list(out.glob("*.png")) and list((out / "passivity").glob("*.png"))
    links = re.findall(r"!\[[^]]*\]\(([^)]+)\)", (out / "v.md").read_text())
    assert links and all(x.startswith("passivity/") and (out / x).is_file() for x in links)
