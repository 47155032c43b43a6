"""The flight firmware in the loop: ``FlyingHandFirmware`` as a user flashes it (the Arduino core, the
generated library, the sketch) running in simavr, cycle-exact, in lock-step with the compiled plant.

Each plant tick the board runs up to the tick's end while the plant integrates it:

- its sensors read the plant at the tick's start: the potentiometers' wiper voltages (the sensor model:
  ``V = adc_reference (theta - theta_min) / (theta_max - theta_min)`` per joint, ``V = adc_reference s /
  (2 pi r_m)`` for the tendon over one spool turn, clipped to [0, adc_reference]) through simavr's 10-bit
  ADC, with optional noise;
- the ground station's frames (gains and arm at 0 s, then the setpoint and the base motion at the ground
  station's rate, encoded by ``link.codec``, the code that talks to real hardware) arrive on its UART at
  the baud rate;
- its motor commands come back as it drives its pins: each PWM channel's duty (its compare register, or the
  pin's level when ``analogWrite`` holds it at 0 or 255) and each direction pin (the motor model: ``tau =
  (+1 if the direction pin is high else -1) * duty / 255 * max_motor_torque``, the torque the sketch's
  ``writeMotors`` / ``writeGripper`` ask for), applied to the plant from the next tick on;
- its telemetry and the ticks it marks (GPIOR0; cycles per tick) are collected.

Before the mission's t = 0 the board boots and is armed over the link (``BOOT_S``, the plant held at its
initial state): the ground station sends the gains, ``arm`` and the first setpoint, and the mission starts
once the board's telemetry says it is armed with no fail-safe, as a flight starts after the arming check.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..codegen import avr
from ..codegen.arduino import arduino_files
from ..codegen.firmware import SKETCH, firmware_constants
from ..codegen.sketch_parts import GRIP_DIR_PIN, GRIP_PWM_PIN, JOINT_DIR_PINS, JOINT_PWM_PINS
from ..control.impedance import loop_gains
from ..fileio import write_tree
from ..link import codec
from ..link.faults import CORRUPTIONS, corrupt
from ..link.messages import Reject
from ..link.session import Station
from ..params import PWM_TOP, FlyingHandError, Params
from ..sim.layout import CMD, HOLD
from ..sim.plant import OUTPUT, STATE
from .lockstep import LockStep, Step

BOOT_S = 0.2  # s of the board's boot and arming before the mission's t = 0 (its telemetry says armed by then)


@dataclass(frozen=True)
class Faults:
    """What goes wrong in a run: the link silent over windows, bursts of corrupted frames, sensor noise.

    Attributes
    ----------
    link_loss : tuple of (float, float)
        (start s, duration s): no frame reaches the board in [start, start + duration).
    corrupt_bursts : tuple of (float, int)
        (time s, frames): that many corrupted frames (bit flips, truncations, insertions, random bytes, in
        turn) sent at that time, between the valid ones.
    noise_mv : float
        Standard deviation (mV) of Gaussian noise on every ADC input, each tick.
    seed : int
        The noise's, the corruptions' and the session ids' random seed.
    station_restarts : tuple of float
        Times (s) at which the ground station restarts: its session forgotten, it waits for the board's
        telemetry (its challenge) and starts a new session before it sends again.
    replays : tuple of (float, int)
        (time s, frames): that many frames the ground station sent before, of its first session, sent again
        at that time (a recording played back, or a bridge's stray buffer).
    seq_jumps : tuple of float
        Times (s) at which one valid frame of the current session, numbered 30,000 ahead, is sent.
    sensor_offset_mv, sensor_scale : tuple of 4
        The potentiometers' errors (joints 1..3, the tendon): each reads offset + scale (its ideal) mV.
    """
    link_loss: tuple = ()
    corrupt_bursts: tuple = ()
    noise_mv: float = 0.0
    seed: int = 0
    station_restarts: tuple = ()
    replays: tuple = ()
    seq_jumps: tuple = ()
    sensor_offset_mv: tuple = (0.0, 0.0, 0.0, 0.0)
    sensor_scale: tuple = (1.0, 1.0, 1.0, 1.0)

    def silent(self, t: float) -> bool:
        """True when the link is down at t (s).

        Parameters
        ----------
        t : float
            Time (s).

        Returns
        -------
        bool
            Within a ``link_loss`` window.
        """
        return any(t0 <= t < t0 + d for t0, d in self.link_loss)


@dataclass
class BoardRun:
    """What the board did over a run: its ticks (start cycle, cycles, GPIOR1: fail-safe | state << 4), its
    telemetry frames (time s, values), the frames sent to it and the corrupted ones among them."""
    period_cycles: float
    tick_start: np.ndarray
    tick_cycles: np.ndarray
    tick_flags: np.ndarray
    telemetry: list = field(default_factory=list)
    sent: int = 0
    corrupted: int = 0
    dropped: int = 0
    simavr_wall_s: float = 0.0   # wall time spent in simavr's steps
    expected_rejected: dict = field(default_factory=dict)   # the corrupted frames as the Python decoder rejects them
    # every frame on the line, as the board's UART had it: (time s, "up" from the ground station or "down"
    # from the board, its bytes without the 0x00 delimiter)
    frames: list = field(default_factory=list)

    def summary(self) -> dict:
        """The run's figures: ticks, worst and median cycles, the CPU load per tick, overruns, the last
        telemetry's counts of rejected frames by reason and the fail-safes the board went through.

        Returns
        -------
        dict
            JSON-ready.
        """
        c = self.tick_cycles
        tel = self.telemetry[-1][1] if self.telemetry else {}
        starts = self.tick_start
        late = int(np.sum(np.diff(starts) > 1.5 * self.period_cycles)) if starts.size > 1 else 0
        fs = self.tick_flags & 0x0F
        changes = [(int(i), int(fs[i])) for i in np.flatnonzero(np.diff(fs)) + 1] if fs.size else []
        return {
            "ticks": int(c.size), "period_cycles": int(self.period_cycles),
            "worst_tick_cycles": int(c.max()) if c.size else 0,
            "median_tick_cycles": int(np.median(c)) if c.size else 0,
            "worst_load": float(c.max() / self.period_cycles) if c.size else 0.0,
            "mean_load": float(c.mean() / self.period_cycles) if c.size else 0.0,
            "ticks_over_period": int(np.sum(c > self.period_cycles)),
            "late_ticks": late,
            "overruns": int(tel.get("overruns", 0)),
            "rejected": {r.name: int(n) for r, n in zip(Reject, tel.get("rejected", [0] * len(Reject)))},
            "frames_sent": self.sent, "frames_corrupted": self.corrupted, "frames_dropped": self.dropped,
            "corrupted_rejected_by_the_decoder": {r.name: int(self.expected_rejected.get(r.name, 0)) for r in Reject},
            "telemetry_frames": len(self.telemetry), "simavr_wall_s": self.simavr_wall_s,
            "failsafe_changes": [{"time_s": round(float(starts[i]) / 16e6, 4), "failsafe": f} for i, f in changes],
        }


def sensor_mv(params: Params, x: np.ndarray) -> np.ndarray:
    """The sensor model: the four ADC inputs (mV) for the plant state x, the joints' potentiometers on A0..A2
    (``adc_reference (theta - theta_min) / (theta_max - theta_min)``) and the tendon's on A3 over one spool
    turn (``adc_reference s / (2 pi r_m)``), each clipped to [0, adc_reference].

    Parameters
    ----------
    params : Params
        The parameter set (``manipulator`` stops, ``gripper.motor_pulley``, ``firmware.adc_reference``).
    x : numpy.ndarray
        The plant state (``sim.plant.STATE``).

    Returns
    -------
    numpy.ndarray
        mV, 4.
    """
    return pot_mv(params, x[STATE["theta"]], x[STATE["s"]][0])


def pot_mv(params: Params, theta, s: float, faults: Faults | None = None) -> np.ndarray:
    """The potentiometers' four ADC inputs (mV) at joint angles theta (rad, 3) and tendon s (m): each its share
    of its range times ``adc_reference``, then the faults' errors (``sensor_offset_mv + sensor_scale mV``),
    clipped to [0, adc_reference].

    Parameters
    ----------
    params : Params
        The parameter set.
    theta : sequence of 3
        Joint angles (rad).
    s : float
        The tendon at the motor (m).
    faults : Faults, optional
        The potentiometers' offset and scale errors; none by default.

    Returns
    -------
    numpy.ndarray
        mV, 4.
    """
    d, gp = params.manipulator, params.gripper
    v_ref = params.firmware.adc_reference * 1e3
    share = np.r_[(np.asarray(theta, float) - d.theta_min) / (d.theta_max - d.theta_min),
                  s / (2 * math.pi * gp.motor_pulley)]
    mv = v_ref * share
    if faults is not None:
        mv = np.asarray(faults.sensor_offset_mv, float) + np.asarray(faults.sensor_scale, float) * mv
    return np.clip(mv, 0.0, v_ref)


def motor_torques(params: Params, step: Step) -> tuple[np.ndarray, float]:
    """The motor model: the joints' and the gripper motor's torques (N*m) from the pins the board drives,
    ``tau = (+1 if the direction pin is high else -1) * duty / 255 * max_motor_torque``.

    Parameters
    ----------
    params : Params
        The parameter set (``max_motor_torque`` of the manipulator and the gripper).
    step : pil.lockstep.Step
        The pins' state after a lock-step.

    Returns
    -------
    (numpy.ndarray, float)
        tau (N*m, 3) and tau_m (N*m).
    """
    def drive(pwm, direction, tau_max):
        return (1.0 if step.level[direction] else -1.0) * step.duty[pwm] / PWM_TOP * tau_max
    tau = np.array([drive(p, q, params.manipulator.max_motor_torque) for p, q in zip(JOINT_PWM_PINS, JOINT_DIR_PINS)])
    return tau, drive(GRIP_PWM_PIN, GRIP_DIR_PIN, params.gripper.max_motor_torque)


def build_firmware(params: Params, out: Path) -> Path:
    """``FlyingHandFirmware`` as a user builds it: the library generated from ``params``, the real Arduino core
    and avr-gcc.

    Parameters
    ----------
    params : Params
        The parameter set.
    out : Path
        A folder for the library and the build.

    Returns
    -------
    Path
        The ELF.
    """
    write_tree(out / "FlyingHand", arduino_files(params))
    return avr.build_sketch(out / "FlyingHand", out / "build", SKETCH)


def board_lockstep(params: Params, tmp: Path, eeprom: Path | None = None) -> LockStep:
    """FlyingHandFirmware built in ``tmp`` and started in simavr's lock-step with the board's pins read.

    Parameters
    ----------
    params : Params
        The parameter set (the firmware is generated from it).
    tmp : Path
        A folder for the build and the harness.
    eeprom : Path, optional
        The board's EEPROM file (``LockStep``).

    Returns
    -------
    LockStep
        The running board.
    """
    return LockStep(build_firmware(params, tmp), avr.build_harness(tmp / "harness"),
                    pwm_pins=(*JOINT_PWM_PINS, GRIP_PWM_PIN), digital_pins=(*JOINT_DIR_PINS, GRIP_DIR_PIN),
                    vcc=params.firmware.adc_reference, eeprom=eeprom)


class Board:
    """``FlyingHandFirmware`` in simavr, stepped by ``sim.run.simulate(..., firmware=Board(...))``.

    Parameters
    ----------
    params : Params
        The parameter set (the firmware is generated and built from it).
    faults : Faults, optional
        What goes wrong.
    rate : float, optional
        The ground station's rate (Hz); ``quadrotor.control_rate`` by default.
    eeprom : Path, optional
        The board's EEPROM, kept in this file across runs (``pil.lockstep.LockStep``); erased without.
    """

    def __init__(self, params: Params, faults: Faults | None = None, rate: float | None = None,
                 eeprom: Path | None = None):
        avr.require_tools(sketch=True)
        self.params, self.faults = params, faults or Faults()
        self.rate = params.quadrotor.control_rate if rate is None else rate
        if not (self.rate > 0 and math.isfinite(self.rate)):
            raise FlyingHandError(f"ground station rate {self.rate!r}: needs a positive number (Hz)")
        self.f_cpu = params.firmware.cpu_frequency
        if self.f_cpu != 16e6:
            raise FlyingHandError(f"firmware.cpu_frequency = {self.f_cpu:g}: simavr's ATmega2560 runs the "
                                  "Arduino Mega's 16 MHz")
        self._tmp = tempfile.TemporaryDirectory()
        tmp = Path(self._tmp.name)
        self._ls = board_lockstep(params, tmp, eeprom)
        c = firmware_constants(params)
        self.period_cycles = c.period_us * 1e-6 * self.f_cpu
        self._rng = np.random.default_rng(self.faults.seed)
        self._ids = np.random.default_rng([self.faults.seed, 1])     # the session ids: the noise's draws kept
        # the readings' noise: the faults', else firmware.adc_noise (counts of the 10-bit ADC) in mV
        fw = params.firmware
        self._noise_mv = self.faults.noise_mv or fw.adc_noise * fw.adc_reference * 1e3 / 1024
        self._inflight: list = []      # (arrival s, bytes): frames on their way (firmware.link_delay)
        self._heard = b""              # the board's bytes after its last frame's delimiter
        self._bursts = sorted(self.faults.corrupt_bursts)
        self._taus = (np.zeros(3), 0.0)
        self._next = 0.0
        self._station = self._new_station()
        self._waiting = True             # the station has not started a session since its own start
        self._challenge = None           # the board's challenge, when a session start is due
        self._sessions: list = []        # (time s, session id): each session the station started
        self._recorded: list = []        # the first session's frames, for the replays
        self._restarts = sorted(self.faults.station_restarts)
        self._replays = sorted(self.faults.replays)
        self._jumps = sorted(self.faults.seq_jumps)
        self._decoder = codec.Decoder()
        self.run_log = BoardRun(self.period_cycles, np.zeros(0, np.int64), np.zeros(0, np.int64),
                                np.zeros(0, np.int64))
        self._ticks: list = []
        self._started = False
        self._booted = False

    def adc_mv(self, x: np.ndarray) -> np.ndarray:
        """The four ADC inputs (mV) for the plant state x (``sensor_mv``) with the faults' noise.

        Parameters
        ----------
        x : numpy.ndarray
            The plant state (``sim.plant.STATE``).

        Returns
        -------
        numpy.ndarray
            mV, 4.
        """
        mv = pot_mv(self.params, x[STATE["theta"]], x[STATE["s"]][0], self.faults)
        if self._noise_mv > 0:
            mv = np.clip(mv + self._rng.normal(0.0, self._noise_mv, 4), 0.0, self.params.firmware.adc_reference * 1e3)
        return mv

    def torques(self, step: Step) -> tuple[np.ndarray, float]:
        """The torques the board drives (``motor_torques``).

        Parameters
        ----------
        step : pil.lockstep.Step
            The pins' state after a lock-step.

        Returns
        -------
        (numpy.ndarray, float)
            tau (N*m, 3) and tau_m (N*m).
        """
        return motor_torques(self.params, step)

    # -- the ground station
    def _new_station(self) -> Station:
        return Station(lambda: int(self._ids.integers(1, 0x10000)))

    def _frame(self, name: str, t: float, **values) -> bytes:
        frame = self._station.frame(name, int(round(t * 1e6)) % 2 ** 32, **values)
        if len(self._sessions) == 1:
            self._recorded.append(frame)
        return frame

    def _session(self, t: float) -> bytes:
        """Before the station sends: a session start once the board's challenge is known (b"" before), at
        the start, after a restart, or when the board's telemetry shows another session."""
        if self._challenge is None:
            return b""
        frame = self._station.start(self._challenge, int(round(t * 1e6)) % 2 ** 32)
        self._sessions.append((t, self._station.id))
        self._challenge, self._waiting, self._started = None, False, False   # the gains and the arm again
        if len(self._sessions) == 1:
            self._recorded.append(frame)
        return frame

    def _messages(self, t: float, hold: np.ndarray, out, state: int, cmd: np.ndarray) -> bytes:
        """The frames the ground station sends at t: a session start when one is due, the gains and the arm
        once a session is taken, then at its rate the setpoint and the base motion."""
        wire = b""
        while self._restarts and self._restarts[0] <= t + 1e-12:
            self._restarts.pop(0)
            self._station, self._challenge, self._waiting = self._new_station(), None, True
        wire += self._session(t)
        if self._waiting:                   # no telemetry heard since its start: the station waits, as a real one
            while self._next <= t + 1e-12:
                self._next += 1.0 / self.rate
            return wire
        if not self._started:
            gm, gh = loop_gains(self.params, "manipulator"), loop_gains(self.params, "gripper")
            wire += self._frame("gains", t, K=[gm.stiffness] * 3, D=[gm.damping] * 3, K_h=gh.stiffness,
                                D_h=gh.damping)
            wire += self._frame("arm", t, armed=1)
            self._started = True
        while self._replays and self._replays[0][0] <= t + 1e-12:
            _, n = self._replays.pop(0)
            wire += b"".join(self._recorded[:int(n)])
        while self._jumps and self._jumps[0] <= t + 1e-12:
            self._jumps.pop(0)
            st = self._station
            ahead = codec.encode("setpoint", (st.seq + 30000) & 0xFFFF, int(round(t * 1e6)) % 2 ** 32, st.id,
                                 p_ref=hold[HOLD["p_ref_m"]].tolist(), s_ref=float(cmd[CMD["s_ref"]][0]),
                                 state=int(state))
            wire += ahead
        while self._next <= t + 1e-12:
            ts = self._next
            self._next += 1.0 / self.rate
            wire += self._frame("setpoint", ts, p_ref=hold[HOLD["p_ref_m"]].tolist(),
                                s_ref=float(cmd[CMD["s_ref"]][0]), state=int(state))
            if out is not None:
                wire += self._frame("base_motion", ts, g_m=out[OUTPUT["g_m"]].tolist(),
                                    a_m=out[OUTPUT["a_m"]].tolist(), omega_m=out[OUTPUT["omega_m"]].tolist(),
                                    domega_m=out[OUTPUT["domega_m"]].tolist())
        while self._bursts and self._bursts[0][0] <= t + 1e-12:
            _, n = self._bursts.pop(0)
            for k in range(int(n)):
                frame = self._frame("setpoint", t, p_ref=hold[HOLD["p_ref_m"]].tolist(),
                                    s_ref=float(cmd[CMD["s_ref"]][0]), state=int(state))
                self._station.seq -= 1  # the valid frame after it reuses the number a corrupted one carried
                bad = corrupt(frame, self._rng, CORRUPTIONS[k % len(CORRUPTIONS)]) + b"\x00"
                wire += bad
                self.run_log.corrupted += 1
                dec = codec.Decoder()              # what the ground station's own decoder makes of it
                dec.feed(bad)
                for r, n in dec.rejected.items():
                    self.run_log.expected_rejected[r.name] = self.run_log.expected_rejected.get(r.name, 0) + n
        return wire

    def run(self, t0: float, t1: float, x: np.ndarray, hold: np.ndarray, out, state: int, cmd: np.ndarray):
        """Run the board from t0 to t1 (s): its sensors read x (the plant at t0), the ground station's frames
        due by t0 go out. Returns the torques it drives at t0 (what it wrote by then).

        Parameters
        ----------
        t0, t1 : float
            The tick (s).
        x : numpy.ndarray
            The plant state at t0.
        hold : numpy.ndarray
            The frame's registers at t0 (``sim.layout.HOLD``: the ground station's setpoint).
        out : numpy.ndarray or None
            The plant's outputs at t0 (``sim.plant.OUTPUT``: the base motion), None before the first tick.
        state : int
            The hybrid state the ground station commands.
        cmd : numpy.ndarray
            The frame's command (``sim.layout.CMD``: the gripper's setpoint).

        Returns
        -------
        (numpy.ndarray, float)
            tau (N*m, 3) and tau_m (N*m) at t0.
        """
        if not self._booted:
            self._boot(x, hold, state, cmd)
        now = self._taus
        wire = self._messages(t0, hold, out, state, cmd)
        if wire and self.faults.silent(t0):
            self.run_log.dropped += wire.count(b"\x00")
            wire = b""
        self.run_log.sent += wire.count(b"\x00")
        if self.params.firmware.link_delay > 0:     # the frames arrive link_delay after they are sent
            if wire:
                self._inflight.append((t0 + self.params.firmware.link_delay, wire))
            wire = b"".join(w for t, w in self._inflight if t <= t0 + 1e-9)
            self._inflight = [(t, w) for t, w in self._inflight if t > t0 + 1e-9]
        w0 = time.perf_counter()
        step = self._ls.step(int(round((t1 + BOOT_S) * self.f_cpu)), self.adc_mv(x), wire)
        self.run_log.simavr_wall_s += time.perf_counter() - w0
        self._keep(t0, wire, step.cycle / self.f_cpu - BOOT_S, step.uart)
        for f in self._decoder.feed(step.uart):
            if f.message.name == "telemetry":
                self.run_log.telemetry.append((step.cycle / self.f_cpu - BOOT_S, f.values))
                self._heard_telemetry(f.values)
        self._ticks.extend(step.ticks)
        self._taus = self.torques(step)
        return now

    def _keep(self, t_sent: float, sent: bytes, t_heard: float, heard: bytes) -> None:
        """The frames of one step into ``run_log.frames``: those the board was sent, those it sent (a frame
        split over two steps is kept whole, at the step that ends it)."""
        for part in sent.split(b"\x00")[:-1]:
            self.run_log.frames.append((t_sent, "up", part))
        buf = self._heard + heard
        *done, self._heard = buf.split(b"\x00")
        for part in done:
            if part:
                self.run_log.frames.append((t_heard, "down", part))

    def _boot(self, x: np.ndarray, hold: np.ndarray, state: int, cmd: np.ndarray) -> None:
        """Boot the board, arm it and give it its setpoints, the plant held at x, over ``BOOT_S``: the ground
        station talks from a quarter of it on (the board's setup has opened its port by then)."""
        self._booted = True
        talk = -0.75 * BOOT_S
        self._next, tel = talk, None
        for k in range(int(round(BOOT_S * 1e3))):      # 1 ms steps
            t = -BOOT_S + (k + 1) * 1e-3
            wire = self._messages(t, hold, None, state, cmd) if t >= talk - 1e-12 else b""
            self.run_log.sent += wire.count(b"\x00")
            step = self._ls.step(int(round((t + BOOT_S) * self.f_cpu)), self.adc_mv(x), wire)
            self._keep(t - 1e-3, wire, t, step.uart)
            for f in self._decoder.feed(step.uart):
                if f.message.name == "telemetry":
                    tel = f.values
                    self._heard_telemetry(tel)
            self._taus = self.torques(step)
        if tel is None or not tel["armed"] or tel["failsafe"] != 0:
            raise FlyingHandError(f"the firmware in simavr did not arm in its {BOOT_S:g} s boot (its last "
                                  f"telemetry: {tel})")
        self._next = 0.0

    def _heard_telemetry(self, values: dict) -> None:
        """The station reads the board's telemetry: its challenge, and whether a new session is due."""
        if self._station.must_start(values):
            self._challenge = values["challenge"]

    def finish(self) -> dict:
        """End the board's run and return its summary (``BoardRun.summary``); the run stays in ``run_log``.

        Returns
        -------
        dict
            JSON-ready.
        """
        self._ls.close()
        self._tmp.cleanup()
        t = np.asarray(self._ticks, dtype=np.int64).reshape(-1, 3)
        t = t[t[:, 0] >= BOOT_S * self.f_cpu]              # the mission's ticks
        t[:, 0] -= int(round(BOOT_S * self.f_cpu))
        self.run_log.tick_start, self.run_log.tick_cycles, self.run_log.tick_flags = t[:, 0], t[:, 1], t[:, 2]
        return self.run_log.summary()

