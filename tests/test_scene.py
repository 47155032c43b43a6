"""The mission from the side (``sim.scene``): what it draws is the run's geometry, the instants are the
run's events, and ``simulate --animate`` writes a GIF of the whole run, a frame every 0.1 s."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from flyinghand_sym.frames import rpy_matrix
from flyinghand_sym.sim import run, scene
from flyinghand_sym.sim.mission import load_mission


@pytest.fixture(scope="module")
def result(params):
    return run.simulate(params, load_mission())


@pytest.mark.slow
def test_the_side_view_draws_the_runs_geometry_at_its_events(result, params, tmp_path):
    """The effector drawn is the UAV's pose carried through the mount to the delta's p_e in F_m (1e-9 m);
    the rotors span 2 arm lengths through the c.g.; at the start the object sits on its mount with its back
    on the wall; the instants are the start, every transition, the grasp's closing and the end."""
    for k in (0, result.t.size // 2, result.t.size - 1):
        s = scene.scene_at(result, k)
        R = np.asarray(scene._R(result.x("q_b_i")[:, k]))
        p_e = result.out("p_e_m")[:, k]
        expect = s["uav"] + R @ (np.asarray(params.mount.p_m_b) + rpy_matrix(params.mount.rpy_m_b) @ p_e)
        np.testing.assert_allclose(s["effector"], expect, atol=1e-9)
        assert np.linalg.norm(s["rotors"][1] - s["rotors"][0]) == pytest.approx(2 * 0.21)  # the '+' arms
        np.testing.assert_allclose(s["rotors"].mean(axis=0), s["uav"], atol=1e-12)
    s0 = scene.scene_at(result, 0)
    assert abs(s0["object"][0] - params.object.position_i[0]) < 1e-9 and s0["state"] == "free_flight"
    times = [float(result.t[k]) for k in scene.instants(result)]
    dock = next(e["time_s"] for e in result.events if e["after"] == "dock")
    detach = next(e["time_s"] for e in result.events if e["after"] == "aerial_grasp")
    assert times[0] == pytest.approx(result.t[0]) and times[-1] == pytest.approx(result.t[-1])
    assert any(abs(t - dock) <= result.timing.tick for t in times)
    assert any(abs(t - detach) <= result.timing.tick for t in times)
    scene.plot_side_view(result, tmp_path / "side.png")
    assert (tmp_path / "side.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_simulate_animate_writes_a_gif_of_the_run(tmp_path):
    """simulate --animate on a 1.5 s mission: mission.gif with a frame every 0.1 s (16), a few hundred kB at
    most, and the side view beside the other plots; --animate with --firmware is one line, exit 2."""
    from PIL import Image

    m = tmp_path / "m.toml"
    m.write_text("duration = 1.5\n")
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "simulate", "--mission", str(m), "--out",
                        str(tmp_path / "o"), "--animate", "--quiet"], capture_output=True, text=True, timeout=600)
    assert r.returncode in (0, 5), r.stderr          # 5: 1.5 s does not reach the goal
    gif = tmp_path / "o" / "mission.gif"
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 16
    assert gif.stat().st_size < 2_000_000
    assert (tmp_path / "o" / "side_view.png").read_bytes()[:4] == b"\x89PNG"
    assert "animating the mission: 16 frames" in r.stderr
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "simulate", "--out", str(tmp_path / "f"),
                        "--animate", "--firmware"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and r.stderr.strip().splitlines()[-1].endswith("run it without --firmware")
    assert not (tmp_path / "f" / "mission.gif").exists()


def test_the_legends_and_labels_stay_off_the_data():
    """Fig. 4's legend sits above its plots (not over the detach's transient), and the side view lists its
    instants in time order, numbered where they are drawn (long labels at one place overlapped)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from flyinghand_sym.params import load_params
    from flyinghand_sym.sim.mission import load_mission
    from flyinghand_sym.sim.plots import tracking_figure, tracking_window
    from flyinghand_sym.sim.run import simulate

    res = simulate(load_params(), load_mission(), duration=2.0)
    fig = tracking_figure(res, "t", res.out("p_e_m"), res.hold("p_ref_m"), "F_m", 1e3, "mm",
                          window=tracking_window(res))
    fig.canvas.draw()
    top = fig.axes[0]
    legend = top.get_legend()
    assert legend.get_window_extent().y0 >= top.get_window_extent().y1 - 1
    plt.close(fig)
    fig = scene.side_view_figure(res)
    ax = fig.axes[0]
    listing = next(t.get_text() for t in ax.texts if "\n" in t.get_text())
    times = [float(line.split()[1]) for line in listing.splitlines()]
    numbers = sorted(int(t.get_text()) for t in ax.texts if t.get_text().isdigit())
    assert times == sorted(times) and numbers == list(range(1, len(times) + 1)) and len(times) >= 2
    plt.close(fig)
