"""Logs as MCAP with ROS 2 schemas (issue 40, part 4), read back with mcap-ros2-support's own reader: every
schema parses and every message decodes; the counts are the run's ticks and the link's frames; the values
are the run's, the frames' bytes the wire's. For `simulate`, `simulate --firmware` and `flyinghand link`."""

from __future__ import annotations

import os
import subprocess
import sys
from collections import Counter

import numpy as np
import pytest

mcap_ros2 = pytest.importorskip("mcap_ros2", reason="mcap-ros2-support is not installed: pip install "
                                "'flyinghand_sym[logs]'")

from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402

from flyinghand_sym.link import codec  # noqa: E402
from flyinghand_sym.link.mcap_log import McapLog, message_schema, message_type, ros_field  # noqa: E402
from flyinghand_sym.link.messages import MESSAGES  # noqa: E402


def _read(path):
    """(topic, schema name, log time s, decoded message) of every message, by the reader's own decoder."""
    out = []
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            out.append((channel.topic, schema.name, message.log_time / 1e9, decoded))
    return out


def test_every_link_message_has_a_ros2_schema_with_its_fields(tmp_path):
    """Each message of ``MESSAGES`` gets ``flyinghand_msgs/msg/<Name>``: a header, seq, t_us, and each field
    with its ROS 2 type and count; a frame of each, logged and read back, has the frame's values."""
    f = tmp_path / "all.mcap"
    sent = {}
    with McapLog(f) as log:
        for k, m in enumerate(MESSAGES):
            def inside(fl, i):            # a value within the field's range, not the same for each entry
                lo, hi = (max(fl.lo, -10.0), min(fl.hi, 10.0)) if fl.type == "f32" else (max(fl.lo, 0), min(fl.hi, 200))
                x = lo + (hi - lo) * (0.3 + 0.1 * i)
                return x if fl.type == "f32" else int(x)
            values = {fl.name: ([inside(fl, i) for i in range(fl.count)] if fl.count > 1 else inside(fl, 0))
                      for fl in m.fields}
            data = codec.encode(m.name, k + 1, 1000 * k, 300 + k, **values)[:-1]
            frame = codec.decode(data)
            sent[m.name] = (data, frame)
            log.frame(0.01 * k, m.direction, data, frame)
        log.frame(0.5, "up", b"\x01\x02\x03", None, 1)                  # a rejected frame: its bytes and why
    rows = _read(f)
    typed = {r[0].rsplit("/", 1)[1]: r for r in rows if r[0] != "/link/raw"}
    raw = [r for r in rows if r[0] == "/link/raw"]
    assert len(typed) == len(MESSAGES) and len(raw) == len(MESSAGES) + 1
    for m in MESSAGES:
        topic, schema, t, msg = typed[m.name]
        assert topic == f"/link/{m.direction}/{m.name}" and schema == message_type(m.name)
        data, frame = sent[m.name]
        assert msg.seq == frame.seq and msg.t_us == frame.t_us
        assert msg.session == frame.session == 300 + MESSAGES.index(m)
        for fl in m.fields:
            got = getattr(msg, ros_field(fl.name))
            assert (list(got) if fl.count > 1 else got) == pytest.approx(frame.values[fl.name]), (m.name, fl.name)
        text = message_schema(m)
        for fl in m.fields:
            n = ros_field(fl.name)
            assert (f"[{fl.count}] {n}\n" if fl.count > 1 else f" {n}\n") in text
    raw_data = {bytes(r[3].data): r[3] for r in raw}
    for m in MESSAGES:
        assert raw_data[sent[m.name][0]].verdict == "accepted" and raw_data[sent[m.name][0]].message == m.name
    assert raw_data[b"\x01\x02\x03"].verdict == "FRAMING"


def _cli(*args, cwd, timeout=900):
    return subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


def test_simulate_writes_the_runs_state_as_mcap(tmp_path):
    """`simulate --mcap`: one odometry, two joint states and one setpoint per tick, their values the time
    series' (timeseries.npz), the file complete under its name and nothing else beside it."""
    m = tmp_path / "m.toml"
    m.write_text("duration = 0.4\n")
    r = _cli("simulate", "--mission", str(m), "--out", str(tmp_path / "s"), "--mcap", str(tmp_path / "run.mcap"),
             "--quiet", cwd=tmp_path)
    assert r.returncode in (0, 5), r.stderr                         # 0.4 s: the goal is not reached
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.toml", "run.mcap", "s"]
    rows = _read(tmp_path / "run.mcap")
    z = np.load(tmp_path / "s" / "timeseries.npz")
    n = z["t_s"].size
    counts = Counter(r[0] for r in rows)
    assert counts == {"/uav/odometry": n, "/manipulator/joint_states": n, "/gripper/joint_states": n,
                      "/effector/setpoint": n}
    odo = [r for r in rows if r[0] == "/uav/odometry"]
    joints = [r for r in rows if r[0] == "/manipulator/joint_states"]
    assert [r[2] for r in odo] == pytest.approx(list(z["t_s"]), abs=1e-9)
    assert odo[3][3].header.stamp.nanosec == int(round(z["t_s"][3] * 1e9))
    for k in (0, n // 2, n - 1):
        pos = odo[k][3].pose.pose.position
        assert [pos.x, pos.y, pos.z] == pytest.approx([z["p_b_i_m_x"][k], z["p_b_i_m_y"][k], z["p_b_i_m_z"][k]])
        assert list(joints[k][3].position) == pytest.approx([z[f"theta_rad_{j}"][k] for j in (1, 2, 3)])
        assert odo[k][1] == "nav_msgs/msg/Odometry" and joints[k][1] == "sensor_msgs/msg/JointState"


@pytest.mark.slow
def test_simulate_firmware_logs_the_links_frames_both_ways(tmp_path, arduino_core):
    """`simulate --firmware --mcap` on 0.6 s: every frame the ground station sent (the board's run counts
    them) and every telemetry frame it sent back, as the wire had them, each decoding to its typed message;
    the state fed beside them."""
    import json

    m = tmp_path / "m.toml"
    m.write_text("duration = 0.6\n")
    r = _cli("simulate", "--firmware", "--quiet", "--mission", str(m), "--out", str(tmp_path / "fw"), "--mcap",
             str(tmp_path / "fw.mcap"), cwd=tmp_path)
    assert r.returncode == 5, r.stderr                              # 0.6 s: no goal, every result written
    rows = _read(tmp_path / "fw.mcap")
    counts = Counter(r[0] for r in rows)
    board = json.loads((tmp_path / "fw" / "firmware.json").read_text())["board"]
    up = [r for r in rows if r[0] == "/link/raw" and r[3].direction == "up"]
    down = [r for r in rows if r[0] == "/link/raw" and r[3].direction == "down"]
    assert len(up) == board["frames_sent"] and board["frames_dropped"] == 0     # every frame the board was sent
    assert counts["/link/up/setpoint"] >= 50 and counts["/link/up/gains"] == 1 and counts["/link/up/arm"] == 1
    assert counts["/link/down/telemetry"] == len(down) >= board["telemetry_frames"]
    assert all(r[3].verdict == "accepted" for r in up + down)
    for r in down[:5]:
        assert codec.decode(bytes(r[3].data)).message.name == "telemetry"
    assert counts["/uav/odometry"] == counts["/manipulator/joint_states"] > 200


def test_link_logs_every_frame_both_ways(tmp_path):
    """`flyinghand link --mcap` against the pty board of the ground-station tests: the gains, the arm, every
    setpoint and base motion up, every telemetry frame down from the board's heartbeat on (every one the
    CSV has, in its order), each as the board got or sent it."""
    from test_ground_station import Board, _end, _link, _pty

    master, slave = _pty()
    board = Board(master)
    board.start()
    proc = _link(tmp_path, os.ttyname(slave), "--mcap", str(tmp_path / "link.mcap"))
    err = _end(proc, board, master, slave)
    assert proc.returncode == 0, err
    rows = _read(tmp_path / "link.mcap")
    counts = Counter(r[0] for r in rows)
    sent = Counter(board.got)
    for name, n in sent.items():
        assert counts[f"/link/up/{name}"] == n, (name, counts)
    tele = (tmp_path / "tele.csv").read_text().splitlines()[1:]
    seqs = [r[3].seq for r in rows if r[0] == "/link/down/telemetry"]
    assert [int(x.split(",")[1]) for x in tele] == seqs and len(seqs) > 0
    assert "messages logged; wrote" in err
