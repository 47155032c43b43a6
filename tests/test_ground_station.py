"""The ground station's start and end (``flyinghand link`` on a pseudo-terminal, a real serial port for
pyserial, with this test playing the board): the port opened first, the board's first telemetry waited
for before the gains and the arm, a silent or garbage-sending board an error of its own (exit 8), Ctrl-C
and a hang-up disarming where the line still works and keeping every telemetry frame received, every
option checked, the decoder's buffer bounded with the C receiver's verdict."""

from __future__ import annotations

import ctypes
import os
import select
import signal
import subprocess
import sys
import threading
import time

import pytest
from conftest import ROOT
from test_link import clink  # noqa: F401 - the generated C receiver, a fixture

from flyinghand_sym.link import codec
from flyinghand_sym.link.messages import BY_NAME, MAX_FRAME, Reject


def _pty():
    import pty
    import termios
    import tty

    master, slave = pty.openpty()
    tty.setraw(slave)
    termios.tcsetattr(slave, termios.TCSANOW, termios.tcgetattr(slave))
    return master, slave


def _link(tmp_path, port, *extra, duration=0.3):
    m = tmp_path / "m.toml"
    m.write_text(f"duration = {duration}\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen([sys.executable, "-m", "flyinghand_sym.cli", "link", "--mission", str(m), "--port", port,
                             "--telemetry", str(tmp_path / "tele.csv"), "--quiet", *extra], cwd=tmp_path, env=env,
                            stderr=subprocess.PIPE, text=True)


class Board(threading.Thread):
    """The board's end of the pty, its receiver the board's (sessions): a telemetry frame every 20 ms until
    the station speaks (its heartbeat, announcing the challenge), one when it takes a session, then one for
    each setpoint; ``mode`` "silent" sends nothing, "garbage" only bytes that are no frame, "refuse" takes no
    session (its challenge is not the one it announces); ``hang_up_after`` closes the line after that many
    setpoints."""

    def __init__(self, master: int, mode: str = "answer", hang_up_after: int | None = None):
        super().__init__(daemon=True)
        self.master, self.mode, self.hang_up_after = master, mode, hang_up_after
        self.got, self.armed, self.stop = [], [], False
        self.decoder = codec.Decoder(board=True, challenge=4321)
        self.tele = {f.name: ([0.0] * f.count if f.count > 1 else 0) for f in BY_NAME["telemetry"].fields}
        self.seq = 0

    def telemetry(self):
        self.seq += 1
        d = self.decoder
        announced = d.challenge if self.mode != "refuse" else d.challenge ^ 0x00F0
        self.tele.update(session_id=d.session, challenge=announced, last_seq=d.last_seq or 0)
        os.write(self.master, codec.encode("telemetry", self.seq, self.seq * 2000, d.session, **self.tele))

    def run(self):
        last = 0.0
        while not self.stop:
            if self.mode in ("answer", "refuse") and not self.got and time.monotonic() - last > 0.02:
                self.telemetry()
                last = time.monotonic()
            if self.mode == "garbage" and time.monotonic() - last > 0.02:
                os.write(self.master, b"\x07" * 40 + b"\x00\x01\x02\x03\x00")
                last = time.monotonic()
            ready, _, _ = select.select([self.master], [], [], 0.01)
            if not ready:
                continue
            try:
                data = os.read(self.master, 4096)
            except OSError:
                return
            for f in self.decoder.feed(data):
                if f.message.name == "session":
                    self.telemetry()              # the board's next telemetry shows the session taken
                    continue
                self.got.append(f.message.name)
                if f.message.name == "calibration":   # stored, read back: its CRC in the next telemetry
                    from flyinghand_sym.link.calibration import block_crc

                    self.tele["cal_crc"] = block_crc(f.values["offset"], f.values["gain"])
                    self.calibration = f.values
                    self.telemetry()
                if f.message.name == "arm":
                    self.armed.append(f.values["armed"])
                if f.message.name == "setpoint" and self.mode == "answer":
                    n = self.got.count("setpoint")
                    self.tele["theta"] = [0.1 * n, 0.2, 0.3]
                    self.telemetry()
                    if n == 3:
                        os.write(self.master, b"\x01\x02\x03\x00")       # garbage: rejected and counted
                    if self.hang_up_after is not None and self.got.count("setpoint") >= self.hang_up_after:
                        os.close(self.master)
                        return


def _seqs(rows):
    """The telemetry's sequence numbers in a CSV's rows (every frame received after the port opened: the
    heartbeats before it the port's opening flushed)."""
    return [int(r.split(",")[1]) for r in rows[1:]]


def _close(board, master, slave):
    """Stop the board's thread and close both ends of the pty."""
    board.stop = True
    board.join(5)
    for fd in (master, slave):
        try:
            os.close(fd)
        except OSError:
            pass


def _end(proc, board, master, slave, timeout=120):
    err = proc.communicate(timeout=timeout)[1]
    _close(board, master, slave)
    return err


@pytest.mark.slow
def test_the_station_waits_for_the_board_then_streams_and_writes_telemetry_as_it_comes(tmp_path):
    """The board's heartbeat first, then the gains and the arm, every setpoint answered; the file holds
    every telemetry frame received from the heartbeat on, none missing, and the stream ends with the
    disarm."""
    master, slave = _pty()
    board = Board(master)
    board.start()
    (tmp_path / "tele.csv.partial").write_text("a user's file\n")          # beside the output: never touched
    proc = _link(tmp_path, os.ttyname(slave))
    err = _end(proc, board, master, slave)
    assert proc.returncode == 0, err
    assert (tmp_path / "tele.csv.partial").read_text() == "a user's file\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.toml", "tele.csv", "tele.csv.partial"]
    assert "the board answers" in err and board.got[:2] == ["gains", "arm"] and board.armed[-1] == 0
    rows = (tmp_path / "tele.csv").read_text().splitlines()
    assert board.got.count("setpoint") == 30 and _seqs(rows) == list(range(_seqs(rows)[0], board.seq + 1))
    assert rows[0].startswith("t_s,seq,t_us,theta_0")
    answers = [r.split(",") for r in rows[1:] if abs(float(r.split(",")[4]) - 0.2) < 1e-6]   # theta_1 0.2: answers
    assert len(answers) == 30 and float(answers[1][3]) == pytest.approx(0.2)          # the second's theta_0
    assert sum(board.decoder.rejected.values()) == 0 and "(1 rejected)" in err


@pytest.mark.slow
@pytest.mark.parametrize("mode, says", [("silent", "0 bytes received, no frame rejected"),
                                        ("garbage", "rejected (framing)")])
def test_a_silent_or_garbage_sending_board_is_exit_8_naming_what_came(tmp_path, mode, says):
    """No telemetry within --boot-timeout: exit 8, one line naming what came instead, nothing sent to the
    board (no gains, no arm)."""
    master, slave = _pty()
    board = Board(master, mode)
    board.start()
    proc = _link(tmp_path, os.ttyname(slave), "--boot-timeout", "0.5")
    err = _end(proc, board, master, slave)
    lines = err.strip().splitlines()
    assert proc.returncode == 8, err
    assert lines[-1].startswith("flyinghand: error: --port") and "no telemetry from the board in 0.5 s" in lines[-1]
    assert says in lines[-1] and board.got == []


@pytest.mark.slow
def test_a_board_that_does_not_take_the_session_is_exit_8_naming_its_session_and_challenge(tmp_path):
    """A board that answers but refuses the session start (another station holds it, or its challenge is
    not what it announces): exit 8 in --boot-timeout, one line with the board's session and challenge,
    no gains or arm sent; the start was refused as SESSION."""
    master, slave = _pty()
    board = Board(master, "refuse")
    board.start()
    proc = _link(tmp_path, os.ttyname(slave), "--boot-timeout", "0.5")
    err = _end(proc, board, master, slave)
    lines = err.strip().splitlines()
    assert proc.returncode == 8, err
    assert "did not take this station's session in 0.5 s" in lines[-1] and "session 0, challenge" in lines[-1], err
    assert board.got == [] and board.decoder.rejected[Reject.SESSION] >= 1


@pytest.mark.slow
def test_ctrl_c_disarms_and_keeps_what_was_received(tmp_path):
    """SIGINT in the middle of a 3 s stream: exit 130, the board's last frame is the disarm, and every
    telemetry frame received before it is in the file."""
    master, slave = _pty()
    board = Board(master)
    board.start()
    proc = _link(tmp_path, os.ttyname(slave), duration=3.0)
    t0 = time.monotonic()
    while board.got.count("setpoint") < 20 and time.monotonic() - t0 < 120 and proc.poll() is None:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    err = _end(proc, board, master, slave)
    assert proc.returncode == 130, err
    assert board.armed[-1] == 0 and board.got[-1] == "arm"
    rows = (tmp_path / "tele.csv").read_text().splitlines()
    assert 20 <= board.got.count("setpoint") < 300 and 20 <= len(rows) - 1 <= board.seq


@pytest.mark.slow
def test_a_line_that_hangs_up_is_exit_8_with_the_telemetry_kept(tmp_path):
    """The board's end closes after 10 setpoints: exit 8 naming the hang-up (not "Input/output error:
    None"), the telemetry received up to it in the file, none missing."""
    master, slave = _pty()
    board = Board(master, hang_up_after=10)
    board.start()
    proc = _link(tmp_path, os.ttyname(slave), duration=3.0)
    err = _end(proc, board, master, slave)
    assert proc.returncode == 8, err
    assert "hung up" in err.strip().splitlines()[-1] or "port failed" in err.strip().splitlines()[-1], err
    # none missing up to the hang-up (the pty drops what was in flight when its master end closed)
    rows = (tmp_path / "tele.csv").read_text().splitlines()
    assert _seqs(rows) == list(range(_seqs(rows)[0], _seqs(rows)[-1] + 1)) and _seqs(rows)[-1] >= board.seq - 3
    assert board.got.count("setpoint") == 10


def test_a_port_that_cannot_be_opened_fails_before_the_simulation(tmp_path):
    """A wrong port is one line, exit 2, before any work (nothing simulated, nothing written)."""
    proc = _link(tmp_path, str(tmp_path / "no-such-port"))
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 2 and err.strip().splitlines() == [
        f"flyinghand: error: --port {tmp_path / 'no-such-port'}: cannot open it "
        + err.split("cannot open it ", 1)[1].strip()]
    assert "simulating" not in err and not (tmp_path / "tele.csv").exists()


@pytest.mark.parametrize("args, says", [
    (["--rate", "0"], "--rate 0: must be above 0"), (["--rate", "nan"], "--rate nan: must be above 0"),
    (["--rate", "inf"], "--rate inf: must be above 0"), (["--rate", "-5"], "--rate -5: must be above 0"),
    (["--rate", "1e7"], "--rate 1e+07: must be above 0 and at most"), (["--baud", "0"], "--baud 0: must be at least"),
    (["--boot-timeout", "nan"], "--boot-timeout nan: must be above 0")])
def test_every_option_is_checked_in_one_line(tmp_path, capsys, args, says):
    from flyinghand_sym.cli import main

    rc = main(["link", "--dry-run", str(tmp_path / "f.bin"), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and says in err[0], err
    assert not (tmp_path / "f.bin").exists()


def test_the_help_shows_the_baud_rate():
    from flyinghand_sym.cli import build_parser
    from flyinghand_sym.link.messages import BAUD

    sub = next(a for a in build_parser()._actions if a.dest == "cmd")
    assert f"default {BAUD}" in sub.choices["link"].format_help()


def test_the_decoders_buffer_is_bounded_and_its_verdict_the_c_receivers(clink):  # noqa: F811
    """50 MiB with no delimiter: the buffer never holds more than the longest frame, and at the delimiter
    the frame is one LENGTH rejection on both sides (the C receiver pushed byte by byte); a valid frame after
    it is accepted by both."""
    d = codec.Decoder()
    chunk = b"\x05" * (1 << 20)
    for _ in range(50):
        assert d.feed(chunk) == []
        assert len(d._buf) <= MAX_FRAME - 1
    frame = codec.encode("setpoint", 2, 0, 0x0404, p_ref=[0.0, 0.0, 0.1], s_ref=0.0, state=0)
    got = d.feed(b"\x00" + frame)
    assert d.rejected[Reject.LENGTH] == 1 and sum(d.rejected.values()) == 1
    assert [f.message.name for f in got] == ["setpoint"]
    rx = ctypes.create_string_buffer(4096)
    clink.fh_link_rx_init(rx, 3)
    start = codec.encode("session", 1, 0, 0x0404, challenge=3)
    assert [v for v in (clink.fh_link_push(rx, b) for b in start) if v] == [1]
    verdicts = [clink.fh_link_push(rx, b) for b in b"\x05" * (4 * MAX_FRAME) + b"\x00"]
    assert [v for v in verdicts if v] == [2] and clink.fh_test_rejected(rx, int(Reject.LENGTH)) == 1
    assert [v for v in (clink.fh_link_push(rx, b) for b in frame) if v] == [1]
