"""``flyinghand``: the command line face of the toolkit (no model code here).

Commands (each takes --params FILE, a full or partial TOML over the defaults; several --params merge in order):
  generate [--check]      write (or check) generated/: host C, the Arduino library, MANIFEST.json
  derive [--check]        write (or check) derivations/
  verify --json FILE      passivity, poles, sampled loop, sweeps -> FILE + FILE.md + plots
  report --out DIR        the passivity check report: report.html (self-contained), report.md + PNGs
  arduino --json FILE     build the Arduino library and example, run them in simavr -> figures
  simulate --out DIR      the mission (--mission FILE): time series, events, Fig. 3/4 style plots
                          (--firmware: with the flight firmware in simavr in the loop, beside the simulation)
  link --port PORT        stream the mission's setpoints to the board, its telemetry to CSV (--dry-run FILE:
                          the frames to a file)
  campaign SPEC --out DIR many missions with varied parameters on Dask (--replay DIR RUN_ID: one again)
  export-mjcf --out DIR   the flying hand as MJCF for MuJoCo (--check: both engines side by side)
  all                     derive, generate, arduino, verify (+ the report), simulate with the default outputs
Errors are one line on stderr and a non-zero exit (2: bad input, 3: toolchain, 1: check failed,
4: the mission diverged, 5: the mission did not reach its goal, 6: the firmware in the loop disagreed with
the simulation beyond the bounds, 7: no gains meet the requirements, 8: the board did not answer on the
link or the line was lost; in these what was computed or received is written).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from .fileio import OutputError, claim_tree, plain_mode, record_tree
from .params import FlyingHandError, ParameterError, Params, load_params


def _say(msg: str) -> None:
    print(f"[flyinghand] {msg}", file=sys.stderr, flush=True)


def _load(args) -> Params:
    """``--params`` (a file, or several merged in order: each key two of them set is named once)."""
    from .params import repeated_keys

    files = args.params or []
    if len(files) > 1:
        for key, first, later in repeated_keys(files):
            _say(f"--params: {key} is set in {first} and again in {later}: {later}'s value is taken")
    return load_params(files or None)


def _params(args, fit: bool = False) -> Params:
    """The parameters, refused before any work where the board cannot take them (``preflight``: the
    workspace, the setpoint box, the firmware's build and, with ``fit``, for the commands that build the
    firmware, its measured fit), the same line from every command."""
    from .preflight import require_board

    p = _load(args)
    require_board(p, fit)
    return p


def _with_preflight(params: Params, res: dict, mission_file) -> dict:
    """``verify_all``'s result with the commands' pre-flight checks as one more criterion (``preflight``:
    the board's and the mission's), so that verify passes only where every command accepts."""
    from .codegen.fit import firmware_fit
    from .codegen.toolchain import missing_tools
    from .preflight import checks
    from .sim.mission import load_mission
    from .verify.results import PreflightVerdict

    m = load_mission(mission_file)
    found = tuple(checks(params, m))
    fit = None
    if dict(found).get("firmware", "refused") is None and not missing_tools(sketch=True):
        fit = firmware_fit(params)      # measured by the checks: from the cache
    return {**res, "preflight": PreflightVerdict(found, m.source, fit)}


class CheckFailed(FlyingHandError):
    """A check failed (``--check``, ``--strict``): exit 1."""
    exit_code = 1


def _check_or_write(root: Path, files: dict, check: bool, what: str, regen: str) -> None:
    from .fileio import OWNED, ownership_text, stale_files, write_tree

    files = {**files, OWNED: ownership_text(what, files)}   # the tree names what it holds: --check covers it

    if check:
        if not root.is_dir():
            raise CheckFailed(f"{root}/: no such folder here, so nothing to check: run --check from the root of a "
                              f"flyinghand_sym checkout, or name the tree with --out DIR")
        stale = stale_files(root, files)
        if stale:
            listing = "; ".join(f"{rel} ({why})" for rel, why in stale[:12])
            more = f" and {len(stale) - 12} more" if len(stale) > 12 else ""
            raise CheckFailed(f"{root}/ is stale: {listing}{more}. Run `{regen}`")
        _say(f"{root}/ is up to date ({len(files)} files)")
        return
    changed = write_tree(root, files, prune=True, command=what)
    _say(f"{what}: {len(files)} files in {root}/, {len(changed)} changed")


def _cached(kind: str, params: Params, sources: tuple, compute, no_cache: bool) -> dict:
    """The result of ``compute()`` from the content-hash cache when its inputs (sources, parameters,
    tool versions) are unchanged; computed and stored otherwise."""
    from . import cache

    k = cache.key(kind, params.digest(), sources)
    files = None if no_cache else cache.load(kind, k)
    if files is not None:
        _say(f"{kind}: inputs unchanged (key {k[:12]}): from the cache")
        return files
    files = compute()
    cache.store(kind, k, files)
    return files


def cmd_generate(args) -> None:
    """``flyinghand generate [--check]``: write (or check) generated/, the host C, the Arduino library and
    MANIFEST.json (cached by the sources, the parameters and the tools).

    Parameters
    ----------
    args : argparse.Namespace
        The command line (``build_parser``).
    """
    from .cache import GENERATE_SOURCES

    t0 = time.perf_counter()
    params = _params(args, fit=True)

    def compute():
        from .codegen.generate import generated_tree

        _say("generating C (host double, Arduino float), building and measuring on the AVR in simavr")
        return generated_tree(params)

    files = _cached("generate", params, GENERATE_SOURCES, compute, args.no_cache)
    _check_or_write(Path(args.out), files, args.check, "generate", "flyinghand generate")
    _say(f"generate took {time.perf_counter() - t0:.1f} s")


def cmd_derive(args) -> None:
    """``flyinghand derive [--check]``: write (or check) derivations/ (cached like generate).

    Parameters
    ----------
    args : argparse.Namespace
        The command line (``build_parser``).
    """
    from .cache import DERIVE_SOURCES

    params = _load(args)

    def compute():
        from .derive.latex import derivation_files
        from .numeric.workspace import require_workspace

        require_workspace(params)
        return derivation_files(params)

    # keyed by the parameters too: a file never seen before is checked (workspace) before anything is served
    files = _cached("derive", params, DERIVE_SOURCES, compute, args.no_cache)
    _check_or_write(Path(args.out), files, args.check, "derive", "flyinghand derive")


def _manifest_hash(root: Path) -> str | None:
    m = root / "MANIFEST.json"
    try:
        return json.loads(m.read_text()).get("input_hash")
    except (OSError, ValueError):
        return None


def _conclude(res: dict, strict: bool, wrote: str) -> None:
    """Say the verdict, after every file is written; a failing one names its criteria and exits 1 (a script
    or CI reading the exit code must not take a failed verification for a pass: ``--strict``, which asked
    for that, is now what always happens)."""
    verdict = "pass" if all(r["verdict"] == "pass" for r in res.values()) else "fail"
    _say(f"verification verdict: {verdict}; {wrote}")
    if verdict != "pass":
        reasons = "; ".join(f"{k}: {', '.join(r['reasons'])}" for k, r in res.items() if r["verdict"] != "pass")
        raise CheckFailed(f"verification failed: {reasons}")


def cmd_verify(args) -> None:
    """``flyinghand verify --json FILE [--report DIR]``: every loop's verification to FILE, FILE.md and its
    plots (and the passivity check report); a failing verdict exits 1, after everything is written.

    Parameters
    ----------
    args : argparse.Namespace
        The command line (``build_parser``).
    """
    from .verify import verify_all
    from .verify.report import write_report, write_verification

    params = _params(args)
    res = _with_preflight(params, verify_all(params, progress=_say), args.mission)
    manifest = _manifest_hash(Path(args.generated))
    report = getattr(args, "report", None)
    if report:      # first: the verification's Markdown then shows the report's plots (written once)
        record_tree(Path(report), write_report(params, res, Path(report), manifest), "report")
    paths = write_verification(params, res, Path(args.json), manifest, figures_at=Path(report) if report else None)
    wrote = f"wrote {', '.join(str(p) for p in paths[-2:])}"
    wrote += f" and {len(paths) - 2} plots" if len(paths) > 2 else f", its plots those of {report}"
    if report:
        wrote += f"; the passivity check report in {report}/report.html"
    _conclude(res, args.strict, wrote)


def cmd_tune(args) -> None:
    """``flyinghand tune --out FILE``: gains for every loop of the plant that meet every requirement of
    ``[requirements]`` (``synthesis.tune``), verified as ``verify`` verifies, written as ``[gains.*]`` tables
    to FILE (a parameter file that merges with the user's; an existing FILE keeps its other tables). Exit 7
    when no gains meet the requirements (the binding one named, by how much), 1 when the tuned gains meet
    them but the whole verification fails (its criteria named); nothing is written then.

    Parameters
    ----------
    args : argparse.Namespace
        The command line (``build_parser``).
    """
    import json

    from .fileio import write_atomic
    from .synthesis import Infeasible, report_lines, tune
    from .tuning import GainsRejected, write_gains

    params = _params(args)
    loops = [x.strip() for x in args.loops.split(",")] if args.loops else None
    res = tune(params, loops=loops, progress=None if args.quiet else _say)
    for line in report_lines(res):
        print(line)
    b = res.binding
    if args.json:
        write_atomic(Path(args.json), json.dumps(res.as_dict(), indent=2, default=float) + "\n")
    if not res.feasible:
        raise Infeasible(f"no gains meet every requirement: {b.reason()} (at the gains nearest to meeting them "
                         f"all, {-b.margin:.1%} of its bound short); nothing written")
    _say(f"tuned in {res.seconds:.1f} s ({res.iterations} iterations, {res.evaluations} loop evaluations); "
         f"the binding requirement: {b.loop} {b.name} {b.value:.4g} {b.unit} against {b.bound:.4g} "
         f"({b.key}, {b.margin:+.1%}); verifying the plant with them")
    try:
        write_gains(args.out, res.choices(), plant=params, gate="full",
                    header=f"gains found by flyinghand tune (binding: {b.loop} {b.name}, {b.margin:+.1%})")
    except GainsRejected as e:
        raise CheckFailed(f"the tuned gains meet every requirement but the verification fails: {e}") from None
    files = " ".join(f"--params {f}" for f in (args.params or [])) + f" --params {args.out}"
    _say(f"wrote {args.out}: verify passes with it (flyinghand verify {files.strip()} --json ...)")


def cmd_report(args) -> None:
    """``flyinghand report --out DIR``: the passivity check report (HTML, Markdown with PNGs, JSON).

    Parameters
    ----------
    args : argparse.Namespace
        The command line (``build_parser``).
    """
    import tempfile

    from .sim.mission import load_mission
    from .sim.output import storage_check
    from .sim.plots import plot_storage
    from .sim.run import simulate
    from .verify import verify_all
    from .verify.report import write_report

    params = _params(args)
    res = _with_preflight(params, verify_all(params, progress=_say), args.mission)
    m = load_mission(args.mission)
    _say(f"the storage check along the mission's trajectory: simulate {m.source} ({m.duration:g} s)")
    try:
        run = simulate(params, m)
    except FlyingHandError as e:      # parameters the mission cannot be flown with: the report says so
        trajectory = {"mission": m.source, "error": str(e)}
    else:
        with tempfile.TemporaryDirectory() as tmp:
            plot_storage(run, Path(tmp) / "storage.png")
            trajectory = {"mission": m.source, "loops": storage_check(run), "diverged": run.diverged,
                          "storage_png": (Path(tmp) / "storage.png").read_bytes()}
    paths = write_report(params, res, Path(args.out), _manifest_hash(Path(args.generated)), trajectory)
    record_tree(Path(args.out), paths, "report")
    _conclude(res, args.strict, f"wrote {args.out}/report.html, report.md, report.json and {len(paths) - 3} plots")


def cmd_arduino(args) -> None:
    """``flyinghand arduino --json FILE``: build the Arduino library, its bench and the example sketches, run
    them in simavr, write the figures.

    Parameters
    ----------
    args : argparse.Namespace
        The command line (``build_parser``).
    """
    import tempfile

    from .codegen import avr
    from .codegen.firmware import SKETCH
    from .codegen.flash import firmware_hex, flash, flash_commands
    from .codegen.generate import arduino_figures
    from .fileio import write_atomic

    if args.port and "://" not in args.port and not args.port.startswith("net:") and not Path(args.port).exists():
        raise OptionError(f"--port {args.port}: no such port (the Mega's is /dev/ttyACM0 or /dev/ttyUSB0 on Linux)")
    avr.require_tools(sketch=True)
    params = _params(args, fit=True)
    hex_path = Path(args.hex) if args.hex else Path(args.json).with_name("FlyingHandFirmware.hex")
    from .fileio import foreign_files

    theirs = set(foreign_files(Path(args.build_dir))) if args.build_dir else set()
    with tempfile.TemporaryDirectory(prefix="fh_arduino_") as tmp:
        build = Path(args.build_dir) if args.build_dir else Path(tmp)
        figs = arduino_figures(params, build, _say)
        _say("building the flight firmware against the Arduino core: its .hex")
        elf = avr.build_sketch(build / "sketch" / "FlyingHand", build / "flight", SKETCH)
        tmp_hex = Path(tmp) / "FlyingHandFirmware.hex"
        figs["flight_firmware_hex"] = {**firmware_hex(elf, tmp_hex), "path": str(hex_path)}
        write_atomic(hex_path, tmp_hex.read_bytes())
        if args.build_dir:
            record_tree(build, [p for p in build.rglob("*") if p.is_file() and p.name != ".flyinghand-owned.json"
                                and p.relative_to(build).as_posix() not in theirs], "arduino")
    write_atomic(Path(args.json), json.dumps(figs, indent=2, sort_keys=True) + "\n")
    last = [ln for ln in figs["sketch"]["serial_output"] if ln.startswith("loops ")]
    if last:
        _say(f"sketch in simavr: {last[-1]}")
    f = figs["functions"]["fh_manipulator_control"]
    _say(f"fh_manipulator_control: {f['cycles_max']} cycles ({f['us_per_call_at_16MHz']} us), "
         f"library {figs['library_flash_bytes']} B flash / {figs['library_sram_bytes']} B SRAM; "
         f"sketch {figs['sketch']['flash_bytes']} B flash / {figs['sketch']['sram_bytes']} B SRAM; wrote {args.json}")
    h = figs["flight_firmware_hex"]
    cmds = flash_commands(hex_path, args.port or "/dev/ttyACM0")
    _say(f"flight firmware: {h['flash_bytes']:,} B flash / {h['sram_bytes']:,} B static SRAM; wrote {hex_path}. "
         f"Flash it with: {' '.join(cmds['avrdude'])}  (or: {' '.join(cmds['arduino-cli'])})")
    if args.port:
        _say(f"flashing {hex_path} onto {args.port} with avrdude")
        _say(f"avrdude: {flash(hex_path, args.port)}")


def _link_baud(args) -> int:
    """``link``'s --baud, checked (one line, exit 2): at least 300 bit/s."""
    from .link.messages import BAUD

    baud = BAUD if args.baud is None else args.baud
    if baud < 300:
        raise OptionError(f"--baud {baud}: must be at least 300 (bit/s; the protocol's is {BAUD})")
    return baud


def _link_rate(args, p: Params, baud: int) -> float:
    """``link``'s --rate, checked (one line, exit 2): finite, positive, and low enough that a setpoint and
    its base motion each tick fit the line."""
    from .link.messages import BY_NAME, CRC_SIZE, HEADER

    rate = p.quadrotor.control_rate if args.rate is None else args.rate
    # a setpoint and its base motion on the wire: header, payload, CRC, COBS's code byte and the delimiter
    per_tick = sum(HEADER.size + BY_NAME[n].size + CRC_SIZE + 2 for n in ("setpoint", "base_motion"))
    top = baud / 10 / per_tick         # 8N1: 10 bits a byte
    if not (math.isfinite(rate) and 0 < rate <= top):
        raise OptionError(f"--rate {rate:g}: must be above 0 and at most {top:.4g} Hz, what {baud} bit/s carries of "
                          f"a setpoint and its base motion each tick (up to {per_tick} bytes) (Hz)")
    return rate


def cmd_link(args) -> None:
    """``flyinghand link``: stream a mission's manipulator and gripper setpoints and base motion over the
    link (``--port``) at the ground station's rate, the board's telemetry to ``--telemetry`` (CSV, written as
    it arrives) with a live status line; ``--dry-run FILE`` writes the frames to FILE instead. The port is
    opened first and the board's first telemetry waited for before the gains and the arm go; Ctrl-C or a
    line that hangs up disarms where the line still takes it and keeps what was received.

    Parameters
    ----------
    args : argparse.Namespace
        The command line (``build_parser``).
    """
    import csv

    from .fileio import write_atomic
    from .link.codec import encode
    from .link.messages import Failsafe, markdown_table
    from .sim.mission import load_mission
    from .sim.run import simulate
    from .sim.stream import ground_station_messages

    if args.table:
        sys.stdout.write(markdown_table())
        return
    if not args.port and not args.dry_run:
        raise OutputError("link: give --port PORT to stream, or --dry-run FILE to write the frames")
    if args.boot_timeout is not None and not (math.isfinite(args.boot_timeout) and 0 < args.boot_timeout <= 600):
        raise OptionError(f"--boot-timeout {args.boot_timeout:g}: must be above 0 and at most 600 (s)")
    baud = _link_baud(args)
    link = None
    if args.port:
        from .extras import require

        require("serial", "the serial link")  # before anything else: one line naming the extra
        if args.mcap:
            require("mcap_ros2.writer", "--mcap")
        from .link.port import BOOT_TIMEOUT, TELEMETRY_COLUMNS, Link, stream, wait_for_board

        try:                                  # first: a wrong port fails at once, not after the simulation
            link = Link(args.port, baud)
        except Exception as e:  # serial.SerialException and OSError: the port cannot be opened
            raise OutputError(f"--port {args.port}: cannot open it ({e})") from None
    try:
        p = _params(args)
        rate = _link_rate(args, p, baud)
        m = load_mission(args.mission)
        _say(f"link: simulating {m.source} ({m.duration:g} s) for its setpoints")
        msgs = ground_station_messages(simulate(p, m), p, rate)
        if args.dry_run:
            frames = b"".join(encode(name, (i + 1) & 0xFFFF, int(round(t * 1e6)), **v)
                              for i, (t, name, v) in enumerate(msgs))
            write_atomic(Path(args.dry_run), frames)
            _say(f"link --dry-run: {len(msgs)} frames ({len(frames):,} bytes) over {msgs[-1][0]:g} s; "
                 f"wrote {args.dry_run}")
            return
        if args.mcap:                         # from the board's first frame on
            from .link.mcap_log import McapLog
            link.log = McapLog(args.mcap)
        boot = wait_for_board(link, args.port, BOOT_TIMEOUT if args.boot_timeout is None else args.boot_timeout)
        _say(f"link: the board answers (state {boot.values['state']}, failsafe "
             f"{Failsafe(boot.values['failsafe']).name.lower() if boot.values['failsafe'] in iter(Failsafe) else '?'})")
    except BaseException:
        if link is not None:
            link.close()
            if link.log is not None:          # nothing streamed: the log's temporary file goes
                link.log.abandon()
        raise

    def status(t, total, sent, telemetry, rejected, board):
        said = ""
        if board is not None:
            fs = Failsafe(board["failsafe"]).name if board["failsafe"] in iter(Failsafe) else str(board["failsafe"])
            said = (f"  board: {fs.lower()}, state {board['state']}, worst tick {board['worst_tick']:,} cycles, "
                    f"{sum(board['rejected'])} rejected")
        sys.stderr.write(f"\r  link {t:6.2f} / {total:.2f} s  sent {sent}  telemetry {telemetry}  "
                         f"rejected {rejected}{said}   ")
        sys.stderr.flush()

    # the telemetry as it arrives, beside the file it becomes (renamed over it at the end, however it ends)
    # under a name of its own (never a file of the user's beside it)
    import tempfile

    final = Path(args.telemetry)
    fd, part = tempfile.mkstemp(dir=final.parent, prefix=f".{final.name}.", suffix=".partial")
    os.fchmod(fd, plain_mode())                  # a plain open's permissions, not mkstemp's 0600
    rows = []
    with os.fdopen(fd, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TELEMETRY_COLUMNS)

        def sink(row):
            w.writerow(row)
            fh.flush()
            rows.append(row)
        try:
            stream(link, msgs, None if args.quiet else status, sink=sink)
        finally:
            link.close()
            fh.close()
            os.replace(part, final)
            if link.log is not None:                     # however the stream ended: what came is kept
                link.log.close()
                _say(f"link: {sum(link.log.counts.values())} messages logged; wrote {args.mcap}")
            if not args.quiet:
                sys.stderr.write("\n")
            _say(f"link: {len(rows)} telemetry frames received ({sum(link.decoder.rejected.values())} rejected); "
                 f"wrote {args.telemetry}")
    _say(f"link: {len(msgs)} frames sent")


def cmd_calibrate(args) -> None:
    """``flyinghand calibrate``: the potentiometers' calibration over the link (``link.calibration``): the port
    opened and the board's session started; at each pose (the joints at their lower stops and the tendon slack,
    then at their upper stops and the tendon at ``--jig``) the user sets the hand and presses Enter, the raw
    counts of ``--samples`` telemetry frames are averaged; each channel's offset and gain fitted, sent, stored
    by the board in its EEPROM and its read-back checked; the fit written to ``--json``.

    Parameters
    ----------
    args : argparse.Namespace
        The command line (``build_parser``).
    """
    from .fileio import write_atomic
    from .link.calibration import CHANNELS, calibrate
    from .link.port import BOOT_TIMEOUT, Link, wait_for_board

    if not (args.samples >= 1):
        raise OptionError(f"--samples {args.samples}: must be at least 1")
    if not (math.isfinite(args.jig) and args.jig > 0):
        raise OptionError(f"--jig {args.jig:g}: must be a positive length (m)")
    out = Path(args.json)
    if out.is_dir():
        raise OutputError(f"--json {out}: a folder, not a file")
    p = _params(args)
    baud = _link_baud(args)
    from .extras import require

    require("serial", "the serial link")
    try:
        link = Link(args.port, baud)
    except Exception as e:  # serial.SerialException and OSError: the port cannot be opened
        raise OutputError(f"--port {args.port}: cannot open it ({e})") from None

    class _Io:
        def send(self, name, **values):
            link.send(name, **values)

        def now(self):
            return time.monotonic()

        def telemetry(self, n, timeout):
            got, end = [], time.monotonic() + timeout
            while len(got) < n and time.monotonic() < end:
                got += [f.values for f in link.receive() if f.message.name == "telemetry"]
                time.sleep(0.005)
            return got[:n] if len(got) >= n else got

    def prompt(pose):
        sys.stderr.write(f"calibrate: {pose.name}: put {pose.instruction}, then press Enter ")
        sys.stderr.flush()
        sys.stdin.readline()
        link.receive()                       # what came while the hand was being set: not this pose's

    try:
        wait_for_board(link, args.port, BOOT_TIMEOUT if args.boot_timeout is None else args.boot_timeout)
        r = calibrate(_Io(), p, args.jig, args.samples, prompt)
    finally:
        link.close()
    for k, name in enumerate(CHANNELS):
        _say(f"calibrate: {name}: counts {r['raw'][0][k]:.1f} and {r['raw'][1][k]:.1f} (ideal "
             f"{r['ideal'][0][k]:.1f} and {r['ideal'][1][k]:.1f}): offset {r['offset'][k]:+.2f} counts, gain "
             f"{r['gain'][k]:.4f}")
    write_atomic(out, (json.dumps({**r, "channels": list(CHANNELS), "jig_m": args.jig}, indent=2) + "\n").encode())
    _say(f"calibrate: stored on the board (EEPROM, read back: CRC {r['crc']:#06x}); wrote {out}")


def cmd_simulate(args) -> None:
    """``flyinghand simulate``: fly the mission, write the time series, events, summary and plots; a diverged
    run exits 4 with what was computed kept.

    Parameters
    ----------
    args : argparse.Namespace
        The command line (``build_parser``).
    """
    from .sim.mission import load_mission
    from .sim.output import goal_line, summary, write_outputs
    from .sim.run import GoalNotReached, SimulationDiverged, progress_bar, simulate

    if args.mcap:
        from .extras import require
        require("mcap_ros2.writer", "--mcap")             # before any work: one line naming the extra
    p = _params(args)
    m = load_mission(args.mission)
    bar, said = (None if args.quiet else progress_bar()), []

    def progress(t, total, state):
        if not said:  # the mission passed its pre-flight checks: say what runs
            said.append(_say(f"simulate {m.source}: {m.duration:g} s"))
        if bar is not None:
            bar(t, total, state)

    if args.firmware and args.animate:
        raise OptionError("--animate draws the plain simulation: run it without --firmware")
    if args.firmware:
        return _simulate_firmware(args, p, m, progress)
    if args.link_loss or args.corrupt or args.adc_noise is not None:
        raise OptionError("--link-loss, --corrupt and --adc-noise are faults of the firmware in the loop: "
                          "add --firmware")
    res = simulate(p, m, progress=progress)
    written = write_outputs(res, Path(args.out))
    if args.animate and res.t.size:
        from .sim.scene import ANIMATION_EVERY_S, ANIMATION_FPS, animate

        n = int(res.t[-1] / ANIMATION_EVERY_S) + 1
        _say(f"animating the mission: {n} frames ({ANIMATION_EVERY_S:g} s each, {ANIMATION_FPS} frames/s)")
        written.append(animate(res, Path(args.out) / "mission.gif"))
    record_tree(Path(args.out), written, "simulate")
    if args.mcap:
        from .link.mcap_log import McapLog, log_result
        with McapLog(args.mcap) as log:
            log_result(log, res)
        _say(f"simulate: {sum(log.counts.values())} messages logged; wrote {args.mcap}")
    s = summary(res)
    ev = s["events_vs_paper"]
    fmt = lambda v: "none" if v is None else f"{v:.2f} s"  # noqa: E731
    _say(f"dock at {fmt(ev['dock']['simulated_s'])} (paper 6.7 s), detach at {fmt(ev['aerial_grasp']['simulated_s'])} "
         f"(paper 11 s); {s['simulated_s']:.2f} s simulated in {s['wall_s']:.2f} s ({s['real_time_factor']:.1f}x real "
         f"time, {s['integrator']} step {s['step_s'] * 1e6:.1f} us); wrote {args.out}")
    if res.diverged:
        raise SimulationDiverged(f"{res.diverged}; what was computed up to then is in {args.out}")
    missed = goal_line(res)
    if missed:
        raise GoalNotReached(f"{missed}; every result is in {args.out}")


class OptionError(ParameterError):
    """A command-line option's value is invalid: exit 2."""


class FirmwareDisagrees(FlyingHandError):
    """The mission with the firmware in the loop left the side-by-side bounds (``pil.compare``): exit 6,
    after every result is written."""
    exit_code = 6


def _pairs(values, flag: str, kinds) -> tuple:
    """``--flag A,B`` values as tuples of numbers of ``kinds``; one clear line when one is not."""
    out = []
    for v in values or ():
        parts = v.split(",")
        try:
            if len(parts) != len(kinds):
                raise ValueError
            nums = tuple(k(x) for k, x in zip(kinds, parts))
        except ValueError:
            raise OptionError(f"{flag} {v}: needs {len(kinds)} numbers separated by a comma") from None
        if not (nums[0] >= 0 and nums[1] > 0 and all(map(math.isfinite, nums))):
            raise OptionError(f"{flag} {v}: needs a time >= 0 s and a size > 0")
        out.append(nums)
    return tuple(out)


def _firmware_faults(args, p, m):
    """The faults of ``simulate --firmware`` (``pil.board.Faults``), each checked against what the board and
    the mission can hold: one line naming the option, the value and the bound."""
    from .link import codec
    from .link.messages import BAUD
    from .pil.board import Faults

    span_mv = p.firmware.adc_reference * 1e3
    if args.adc_noise is not None and not (0 <= args.adc_noise <= span_mv):
        raise OptionError(f"--adc-noise {args.adc_noise:g}: needs a standard deviation in [0, {span_mv:g}] mV (the "
                          f"ADC's range, firmware.adc_reference = {p.firmware.adc_reference:g} V)")
    link_loss = _pairs(args.link_loss, "--link-loss", (float, float))
    bursts = _pairs(args.corrupt, "--corrupt", (float, int))
    for flag, pairs in (("--link-loss", link_loss), ("--corrupt", bursts)):
        for t0, _ in pairs:
            if t0 >= m.duration:
                raise OptionError(f"{flag} {t0:g},...: starts at or after the mission's end ({m.duration:g} s)")
    # a corrupted frame is a setpoint's length on the wire: the burst must fit in what is left of the mission
    frame = len(codec.encode("setpoint", 1, 0, p_ref=[0.0, 0.0, 0.0], s_ref=0.0, state=0))
    for t0, n in bursts:
        line_s = n * frame * 10 / BAUD                # 8N1: ten bits a byte
        if line_s > m.duration - t0:
            most = int((m.duration - t0) * BAUD / (10 * frame))
            raise OptionError(f"--corrupt {t0:g},{n}: {n:,} frames of {frame} bytes take {line_s:.3g} s of the line at "
                              f"{BAUD} baud, more than the {m.duration - t0:.3g} s of the mission after {t0:g} s "
                              f"(at most {most:,})")
    return Faults(link_loss=link_loss, corrupt_bursts=bursts, noise_mv=args.adc_noise or 0.0)


def _simulate_firmware(args, p, m, progress) -> None:
    """``simulate --firmware``: the mission with the firmware in the loop and as simulated, side by side."""
    import io

    import numpy as np

    from .fileio import write_atomic
    from .pil.compare import EVENT_BOUND_S, PATH_BOUND_M, compare, fly_both, plot_side_by_side
    from .sim.output import goal_line, write_outputs
    from .sim.run import GoalNotReached

    faults = _firmware_faults(args, p, m)
    _say("building FlyingHandFirmware (the Arduino core, the library, the sketch) for simavr")
    ref, pil, board = fly_both(p, m, faults=faults, progress=progress)
    out = Path(args.out)
    paths = write_outputs(pil, out) + write_outputs(ref, out / "simulation")
    r = compare(ref, pil)
    write_atomic(out / "firmware.json", json.dumps(r, indent=2, default=float) + "\n")
    plot_side_by_side(ref, pil, board, out / "firmware.png")
    log = board.run_log
    rows = np.column_stack([log.tick_start / board.f_cpu, log.tick_cycles, log.tick_cycles / log.period_cycles,
                            log.tick_flags & 0x0F, log.tick_flags >> 4])
    buf = io.StringIO()
    np.savetxt(buf, rows, delimiter=",", header="t_s,cycles,load,failsafe,state", comments="", fmt="%.9g")
    write_atomic(out / "board_ticks.csv", buf.getvalue())
    paths += [out / "firmware.json", out / "firmware.png", out / "board_ticks.csv"]
    record_tree(out, paths, "simulate")
    if args.mcap:
        from .link.mcap_log import McapLog, decoded_frame, log_result
        from .pil.board import BOOT_S
        with McapLog(args.mcap, origin=-BOOT_S) as mlog:          # the log's zero: the board's power-on
            log_result(mlog, pil)
            for t, direction, data in board.run_log.frames:
                verdict, frame = decoded_frame(data)
                mlog.frame(t, direction, data, frame, verdict)
        _say(f"simulate: {sum(mlog.counts.values())} messages logged; wrote {args.mcap}")
    b, c = r["board"], r["checks"]
    paired = [e for e in r["events"] if e["difference_s"] is not None]
    ev = c["events_within_s"]
    if not paired:
        events = "no event of the simulation's and the firmware's to pair" + (
            f" ({', '.join(ev['unpaired'])} in one run only)" if ev["unpaired"] else "")
    else:
        events = (f"events within {ev['value'] * 1e3:.0f} ms of the simulation's (bound {EVENT_BOUND_S * 1e3:g} ms"
                  + (f"; {', '.join(ev['unpaired'])} in one run only" if ev["unpaired"] else "") + ")")
    _say(f"firmware in the loop: worst tick {b['worst_tick_cycles']:,} cycles ({100 * b['worst_load']:.0f} % of "
         f"{b['period_cycles']:,}), {c['overruns']['value']} overruns; {events}, paths "
         f"within {c['path_rms_m']['value'] * 1e3:.2f} mm RMS (bound {PATH_BOUND_M * 1e3:g} mm); "
         f"{pil.t[-1] if pil.t.size else 0:.2f} s in {pil.wall_time_s:.0f} s ({pil.real_time_factor:.2f}x real "
         f"time); wrote {out}")
    if pil.diverged:
        from .sim.run import SimulationDiverged
        raise SimulationDiverged(f"with the firmware in the loop: {pil.diverged}; what was computed is in {out}")
    if not r["met"]:
        bad = ", ".join(k for k, v in c.items() if not v["met"])
        raise FirmwareDisagrees(f"the firmware in the loop left the side-by-side bounds ({bad}); see "
                                f"{out / 'firmware.json'}")
    missed = goal_line(pil)
    if missed:
        raise GoalNotReached(f"with the firmware in the loop: {missed}; every result is in {out}")



def all_steps(args) -> list:
    """The jobs ``flyinghand all`` runs, in order, each with the command line its own command would parse:
    every option of that command at its default, then the outputs ``all`` gives it.

    Parameters
    ----------
    args : argparse.Namespace
        ``all``'s command line (``build_parser``).

    Returns
    -------
    list of (str, callable, argparse.Namespace)
        The command's name, its function and its arguments.
    """
    r = Path(args.reports)
    steps = (("derive", cmd_derive, {"out": "derivations", "check": False, "no_cache": False}),
             ("generate", cmd_generate, {"out": "generated", "check": False, "no_cache": False}),
             ("arduino", cmd_arduino, {"json": str(r / "arduino.json"), "build_dir": None, "hex": None,
                                       "port": None}),
             ("verify", cmd_verify, {"json": str(r / "verification.json"), "report": str(r / "passivity"),
                                     "generated": "generated", "strict": args.strict, "mission": None}),
             ("simulate", cmd_simulate, {"mission": None, "out": str(r / "mission"), "quiet": False}))
    subs = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    out = []
    for name, fn, extra in steps:
        defaults = {a.dest: a.default for a in subs[name]._actions if a.dest != "help"}
        out.append((name, fn, argparse.Namespace(**{**defaults, **extra, "params": args.params, "force": args.force,
                                                    "cmd": name})))
    return out


def cmd_campaign(args) -> None:
    """``flyinghand campaign SPEC --out DIR``: every run of a robustness campaign on Dask, written per batch,
    then its report; ``--replay DIR RUN_ID`` runs one recorded run again and compares its outcome.

    Parameters
    ----------
    args : argparse.Namespace
        The command line (``build_parser``).
    """
    from .campaign import engine
    from .campaign.report import write_report
    from .campaign.spec import load_campaign
    from .extras import require

    for module in ("distributed", "pyarrow"):
        require(module, "campaigns")  # before any work: one line naming the extra
    if args.replay:
        out, rid = Path(args.replay[0]), args.replay[1]
        if not rid.isdigit():
            raise OptionError(f"--replay {out} {rid}: the run id must be a whole number >= 0")
        row, old, res, diff = engine.replay(out, int(rid))
        folder = out / f"replay-{int(rid)}"
        if res is not None:
            from .sim.output import write_outputs
            claim_tree(out, "--replay", args.force)       # the campaign's folder, the replay's files in its list
            record_tree(out, write_outputs(res, folder), "campaign --replay")
        what = "goal reached" if row["goal_reached"] else f"goal not reached ({row['diverged'] or 'see its outputs'})"
        if row["status"] != "ok":
            what = f"failed: {row['failure']}"
        if old is None:
            _say(f"run {rid} replayed: {what}; not recorded in {out} yet" + (f"; wrote {folder}" if res else ""))
        elif diff:
            raise CheckFailed(f"run {rid} replayed with another outcome than recorded in {out}: {', '.join(diff)}")
        else:
            _say(f"run {rid} replayed: {what}, the outcome recorded in {out}" + (f"; wrote {folder}" if res else ""))
        return
    if not args.spec or not args.out:
        raise OptionError("campaign: give SPEC.toml and --out DIR (or --replay DIR RUN_ID)")
    c = load_campaign(args.spec)
    base = _params(args)
    out = Path(args.out)
    if args.workers is not None and args.workers < 1:
        raise OptionError(f"--workers {args.workers}: must be >= 1")
    s = engine.run_campaign(c, base, out, scheduler=args.scheduler, workers=args.workers, quiet=args.quiet,
                            params_files=args.params or [], restart=args.restart)
    rows = engine.read_rows(out)
    files = write_report(c, rows, out)
    record_tree(out, files, "campaign")
    ok = sum(1 for r in rows if r["status"] == "ok" and r["goal_reached"])
    over = (f", scheduling overhead {s['overhead_per_run_s']:.2f} s a run" if s["overhead_per_run_s"] is not None
            else "")
    _say(f"campaign {c.source}: {len(rows)} of {c.runs} runs recorded ({s['done_before']} before, {s['done_now']} "
         f"now on {s['workers']} workers in batches of {s['batch']}, {s['wall_s']:.1f} s{over}); {ok} reached "
         f"the goal; wrote {out}")


def cmd_export_mjcf(args) -> None:
    """``flyinghand export-mjcf --out DIR``: the flying hand as MJCF (``flying_hand.xml``) from the parameters;
    with ``--check`` MuJoCo and our compiled plant side by side on the mission's free flight
    (``crosscheck.md``, ``crosscheck.json``, ``crosscheck.png``).

    Parameters
    ----------
    args : argparse.Namespace
        The command line (``build_parser``).
    """
    import numpy as np

    from .extras import ExtraMissing
    from .fileio import write_tree
    from .mjcf.model import write_mjcf

    if args.check and not (math.isfinite(args.duration) and 0 < args.duration <= 20.0):
        raise ParameterError(f"--duration {args.duration:g}: the check flies 0 to 20 s (s)")
    params = _params(args)
    out = Path(args.out)
    ex = write_mjcf(params, contacts=True)
    files = {"flying_hand.xml": ex.xml}
    try:
        from .mjcf import compare, squeeze
        mujoco = compare.require_mujoco()
        m = compare.load_model(ex.xml, params)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        gap = max(float(np.linalg.norm(d.site(f"fore_end{k + 1}").xpos - d.site(f"attach{k + 1}").xpos))
                  for k in range(3))
        closure = f"MuJoCo loads it; loop closure at the pose written {gap:.1e} m"
    except ExtraMissing:
        if args.check:
            raise
        closure = "loop closure not checked (MuJoCo is not installed: pip install 'flyinghand_sym[mujoco]')"
    if args.check:
        res = compare.cross_check(params, duration=args.duration, progress=_say)
        res.pop("_series")
        _say("contacts: the closed grasp's squeeze and its frictionless pull-off")
        res["contact"] = squeeze.squeeze_check(params)
        files["crosscheck.md"] = ("# MuJoCo and our compiled plant side by side\n\n" + compare.markdown(res)
                                  + "\n## Contacts\n\n" + squeeze.markdown(res["contact"]))
        files["crosscheck.json"] = json.dumps(res, indent=2, sort_keys=True) + "\n"
        files["crosscheck.png"] = compare.convergence_plot(res)
        files["crosscheck_contact.png"] = squeeze.pull_plot(res["contact"])
    written = write_tree(out, files, command="export-mjcf")
    _say(f"wrote {out}/flying_hand.xml ({closure})" + (", crosscheck.md, .json, .png and crosscheck_contact.png"
                                                         if args.check else "")
         + ("" if written else "; unchanged"))


def cmd_all(args) -> None:
    """``flyinghand all``: derive, generate, arduino, verify (with the report) and simulate with the default
    outputs.

    Parameters
    ----------
    args : argparse.Namespace
        The command line (``build_parser``).
    """
    for name, fn, ns in all_steps(args):
        _say(f"== {name} ==")
        fn(ns)


class _OneLineParser(argparse.ArgumentParser):
    """argparse's parser whose refusal is one line (its usage stays in --help), exit 2 as documented."""

    def error(self, message: str):
        hint = ""
        if "expected one argument" in message:
            hint = " (a value that starts with '-' is written --OPTION=VALUE)"
        self.exit(2, f"{self.prog}: error: {message}{hint}; see '{self.prog} --help'\n")


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser: one subcommand per job, each with ``--params`` and its outputs.

    Returns
    -------
    argparse.ArgumentParser
        The parser.
    """
    from . import __version__

    ap = _OneLineParser(
        prog="flyinghand", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Model, verify, generate and fly a flying hand: a quadrotor with a delta manipulator and a "
                    "three-finger gripper\n(SymPy models, CasADi C for the host and the Arduino Mega, "
                    "python-control verification, the compiled mission).\nEvery command takes --params FILE, a "
                    "full or partial TOML over the defaults (flyinghand_sym/data/default.toml); several merge in "
                    "order.",
        epilog="exit status: 0 done; 1 a check failed (a stale tree, a failed verification); 2 bad input (one line\n"
               "names it; nothing half-written); 3 a tool missing or failing; 4 the mission diverged; 5 the mission\n"
               "did not reach its goal; 6 the firmware in the loop disagreed with the simulation; 7 no gains meet\n"
               "the requirements (tune).\n"
               "'flyinghand COMMAND --help' for a command's options.")
    ap.add_argument("--version", action="version", version=f"flyinghand_sym {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="COMMAND")

    def add(name, fn, help_):
        p = sub.add_parser(name, help=help_)
        p.add_argument("--params", metavar="FILE", action="append",
                       help="TOML overriding data/default.toml (full or partial); given more than once, the files "
                            "are merged in order, a later file's key over an earlier one's (each such key is named)")
        p.add_argument("--force", action="store_true",
                       help="write into an output folder that holds files flyinghand did not write (they are kept)")
        p.set_defaults(fn=fn)
        return p

    p = add("generate", cmd_generate, "write generated/: the host C, the Arduino library and MANIFEST.json (or "
                                       "--check it)")
    p.add_argument("--check", action="store_true", help="exit 1 naming the stale files instead of writing")
    p.add_argument("--out", default="generated", metavar="DIR", help="the folder (default: generated)")
    p.add_argument("--no-cache", action="store_true", help="recompute even when the inputs are unchanged")
    p = add("derive", cmd_derive, "write derivations/: the models' derivations in Markdown with LaTeX (or --check "
                                   "it)")
    p.add_argument("--check", action="store_true", help="exit 1 naming the stale files instead of writing")
    p.add_argument("--out", default="derivations", metavar="DIR", help="the folder (default: derivations)")
    p.add_argument("--no-cache", action="store_true", help="recompute even when the inputs are unchanged")
    p = add("verify", cmd_verify, "verify the closed loops; JSON + Markdown report with plots")
    p.add_argument("--json", required=True, metavar="FILE", help="the verdicts (JSON; FILE.md beside it, with plots)")
    p.add_argument("--generated", default="generated", help="generated/ whose manifest hash the report names")
    p.add_argument("--strict", action="store_true", help="exit 1 when a verdict fails (what every run "
                   "does now: kept for scripts that pass it)")
    p.add_argument("--report", metavar="DIR", help="also write the passivity check report (HTML, Markdown) there")
    p.add_argument("--mission", metavar="FILE", default=None,
                   help="the mission the simulation's pre-flight checks are made on (default: the shipped one)")
    p = add("tune", cmd_tune, "gains for every loop that meet [requirements], verified, written to a parameter "
                               "file that merges with yours")
    p.add_argument("--out", required=True, metavar="FILE",
                   help="the gains file ([gains.*] tables; an existing file keeps its other tables and comments)")
    p.add_argument("--loops", metavar="LIST", help="comma-separated loops to tune (default: manipulator, uav, "
                                                   "attitude, gripper); the others keep their gains")
    p.add_argument("--json", metavar="FILE", help="also the result: each requirement's value, bound and margin")
    p.add_argument("--quiet", action="store_true", help="no progress")
    p = add("report", cmd_report, "the passivity check report of the whole flying hand (HTML and Markdown)")
    p.add_argument("--out", required=True, metavar="DIR", help="the folder for report.html, report.md, report.json "
                                                               "and the plots")
    p.add_argument("--generated", default="generated", help="generated/ whose manifest hash the report names")
    p.add_argument("--strict", action="store_true", help="exit 1 when a verdict fails (what every run "
                   "does now: kept for scripts that pass it)")
    p.add_argument("--mission", metavar="FILE", default=None,
                   help="the mission the simulation's pre-flight checks are made on (default: the shipped one)")
    p = add("arduino", cmd_arduino, "build the Arduino library + example, run in simavr, write the figures")
    p.add_argument("--json", required=True, metavar="FILE", help="the figures: cycles, flash, SRAM, stack (JSON)")
    p.add_argument("--build-dir", default=None, help="keep the AVR build here (default: a temporary folder)")
    p.add_argument("--hex", default=None, metavar="FILE",
                   help="the flight firmware's Intel HEX (default: FlyingHandFirmware.hex beside --json)")
    p.add_argument("--port", default=None, help="flash the .hex onto the Mega 2560 on this port with avrdude")
    p = add("simulate", cmd_simulate, "simulate the mission; time series, events and plots in --out")
    p.add_argument("--mission", metavar="FILE", help="TOML overriding data/mission.toml (full or partial)")
    p.add_argument("--out", required=True, metavar="DIR", help="the folder for the time series, events, summary "
                                                               "and plots")
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.add_argument("--animate", action="store_true",
                   help="also write mission.gif: the mission from the side (x-z of F_i), a frame every 0.1 s "
                        "played at 10 frames/s")
    p.add_argument("--firmware", action="store_true",
                   help="the manipulator's and gripper's controllers as FlyingHandFirmware in simavr, in lock-step "
                        "with the plant, beside the plain simulation (firmware.json, firmware.png; exit 6 beyond "
                        "the bounds)")
    p.add_argument("--link-loss", action="append", metavar="START,DURATION",
                   help="with --firmware: no frame reaches the board over [START, START + DURATION) s (repeatable)")
    p.add_argument("--corrupt", action="append", metavar="TIME,FRAMES",
                   help="with --firmware: that many corrupted frames sent at TIME s (repeatable)")
    p.add_argument("--mcap", metavar="FILE", help="also the run's state (and with --firmware the link's frames both "
                   "ways) as MCAP with ROS 2 schemas, for Foxglove and ros2 bag")
    p.add_argument("--adc-noise", type=float, default=None, metavar="MV",
                   help="with --firmware: Gaussian noise on the ADC inputs, standard deviation in mV")
    p = add("link", cmd_link, "stream a mission's setpoints to the board over the serial link; telemetry to CSV")
    p.add_argument("--mission", metavar="FILE", help="TOML overriding data/mission.toml (full or partial)")
    p.add_argument("--port", help="serial port (/dev/ttyUSB0, a pty, or a pyserial URL such as socket://host:port)")
    from .link.messages import BAUD  # a table of constants: nothing heavy is imported

    p.add_argument("--baud", type=int, default=None, help=f"bit/s (default {BAUD}, the protocol's)")
    p.add_argument("--boot-timeout", type=float, default=None, metavar="S",
                   help="s to wait for the board's first telemetry after the port opens (default 5)")
    p.add_argument("--rate", type=float, default=None, help="Hz (default: quadrotor.control_rate)")
    p.add_argument("--telemetry", default="link_telemetry.csv", metavar="FILE", help="the board's telemetry (CSV)")
    p.add_argument("--mcap", metavar="FILE", help="also every frame both ways (the state fed and the telemetry) as "
                   "MCAP with ROS 2 schemas, for Foxglove and ros2 bag")
    p.add_argument("--dry-run", metavar="FILE", help="write the frames to FILE instead of a port")
    p.add_argument("--table", action="store_true", help="print the messages' table (Markdown) and exit")
    p.add_argument("--quiet", action="store_true", help="no status line")
    p = add("calibrate", cmd_calibrate, "calibrate the board's potentiometers at the joints' stops and a tendon "
                                         "jig; the fit stored in its EEPROM")
    p.add_argument("--port", required=True, help="serial port (/dev/ttyUSB0, a pty, or a pyserial URL)")
    p.add_argument("--jig", type=float, required=True, metavar="M",
                   help="the tendon's excursion the jig holds at the second pose (m, within one spool turn)")
    p.add_argument("--samples", type=int, default=10, help="telemetry frames averaged at each pose (default 10)")
    p.add_argument("--baud", type=int, default=None, help=f"bit/s (default {BAUD}, the protocol's)")
    p.add_argument("--boot-timeout", type=float, default=None, metavar="S",
                   help="s to wait for the board's first telemetry after the port opens (default 5)")
    p.add_argument("--json", default="calibration.json", metavar="FILE", help="the fit, the counts and the CRC")
    p = add("campaign", cmd_campaign, "a robustness campaign: many missions with varied parameters on Dask, "
                                       "results per batch (Parquet) and a report in --out")
    p.add_argument("spec", nargs="?", metavar="SPEC.toml", help="the campaign file (keys, distributions, runs, seed)")
    p.add_argument("--out", metavar="DIR", help="the results; a rerun into it skips the runs done")
    p.add_argument("--replay", nargs=2, metavar=("DIR", "RUN_ID"), help="run one recorded run again and compare")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (default: a local cluster)")
    p.add_argument("--workers", type=int, metavar="N", help="the local cluster's workers (default: the cores)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--restart", action="store_true",
                   help="discard the runs recorded in --out (the files the campaign wrote) and run every run again")
    p = add("export-mjcf", cmd_export_mjcf, "write the flying hand as an MJCF model for MuJoCo; with --check, MuJoCo "
                                             "and our compiled plant side by side")
    p.add_argument("--out", required=True, metavar="DIR", help="the folder for flying_hand.xml")
    p.add_argument("--check", action="store_true",
                   help="fly the mission's free flight in both engines tick by tick (crosscheck.md, .json, .png)")
    p.add_argument("--duration", type=float, default=2.0, metavar="S", help="with --check: seconds of flight")
    p = add("all", cmd_all, "the main job: derive, generate, arduino, verify with the passivity check report, and "
                             "simulate the mission, on the given parameters")
    p.add_argument("--reports", default="reports", metavar="DIR",
                   help="the folder for arduino.json, verification.json/.md, passivity/ and mission/ (default: "
                        "reports)")
    p.add_argument("--strict", action="store_true", help="exit 1 when a verdict fails (what every run "
                   "does now: kept for scripts that pass it)")
    return ap


# the output arguments of the commands: what each must be
_OUTPUTS = {"out": "folder", "report": "folder", "build_dir": "folder", "reports": "folder", "json": "file",
            "telemetry": "file", "dry_run": "file", "hex": "file", "mcap": "file"}


def _check_output(path: Path, kind: str, flag: str) -> None:
    """Refuse, before any work, an output that cannot be written: a file where a folder goes (or the
    reverse), a file on the way to it, a folder that is not writable."""
    if path.exists() and (kind == "folder") != path.is_dir():
        raise OutputError(f"{flag} {path}: exists and is {'not a folder' if kind == 'folder' else 'a folder'}")
    a = path if path.exists() and kind == "folder" else path.parent   # an existing file is overwritten
    while not a.exists() and a != a.parent:
        a = a.parent
    if not a.is_dir():
        raise OutputError(f"{flag} {path}: {a} is a file, not a folder")
    if not os.access(a, os.W_OK | os.X_OK):
        raise OutputError(f"{flag} {path}: {a} is not writable")


def _claim_outputs(args) -> None:
    """Before any work: every output tree holds only what flyinghand wrote there (or --force), and no
    folder stands where an output file goes."""
    from .fileio import refuse_folders_at

    force = getattr(args, "force", False)
    trees = []
    if args.cmd in ("generate", "derive") and not args.check:
        trees.append((Path(args.out), "--out"))
    if args.cmd in ("report", "simulate", "export-mjcf") or (args.cmd == "campaign" and args.out):
        trees.append((Path(args.out), "--out"))
    if getattr(args, "report", None):
        trees.append((Path(args.report), "--report"))
    if getattr(args, "build_dir", None):
        trees.append((Path(args.build_dir), "--build-dir"))
    if args.cmd == "all":
        r = Path(args.reports)
        trees += [(Path("derivations"), "derivations"), (Path("generated"), "generated"),
                  (r / "passivity", "--reports"), (r / "mission", "--reports")]
        refuse_folders_at("--reports", [r / "arduino.json", r / "FlyingHandFirmware.hex", r / "verification.json",
                                        r / "verification.md"],
                          r, "verification_")
    for root, flag in trees:
        claim_tree(root, flag, force)
        refuse_folders_at(flag, [], root)
    if getattr(args, "json", None):
        j = Path(args.json)
        refuse_folders_at("--json", [j, j.with_suffix(".md")], j.parent, j.with_suffix("").name + "_")


def main(argv: list[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (``sys.argv[1:]`` by default).

    Returns
    -------
    int
        The exit status: 0 done, 1 a check failed, 2 bad input, 3 a tool missing or failing, 4 the
        simulation diverged, 5 the mission did not reach its goal, 6 the firmware in the loop disagreed
        with the simulation, 7 no gains meet the requirements, 8 the board did not answer on the link or the
        line was lost (one line on stderr for each).
    """
    args = build_parser().parse_args(argv)
    try:
        for name, kind in _OUTPUTS.items():
            value = getattr(args, name, None)
            if value is not None and not (name == "out" and args.cmd in ("generate", "derive") and args.check):
                kind = "file" if (name == "out" and args.cmd == "tune") else kind    # tune writes a gains file
                _check_output(Path(value), kind, "--" + name.replace("_", "-"))
        _claim_outputs(args)
        args.fn(args)
    except FlyingHandError as e:
        print(f"flyinghand: error: {e}", file=sys.stderr)
        return e.exit_code
    except OSError as e:  # a write that fails anyway (a full disk): one line; write_atomic leaves no half file
        print(f"flyinghand: error: {e.strerror or e}: {e.filename}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("flyinghand: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
