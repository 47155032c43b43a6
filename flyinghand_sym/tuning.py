"""Gain tuning: what the notebooks call (they hold no model code).

``design(params, loop, w, z)`` gives, for a natural frequency w (rad/s) and damping ratio z of one of the
loops (13) (``manipulator``, ``uav``, ``attitude``, ``gripper``), the designed stiffness and damping, the
poles, the passivity indices, the sampled loop at its implementation rate and its largest stable sample
time, the plots of the verification report and, for the loops that run on the Arduino, the AVR cycle
budget of their controller. ``write_gains`` writes the chosen gains as a parameter file (validated by
loading it back) that every command takes with ``--params``.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import tomllib
from contextlib import contextmanager
from pathlib import Path

from .control import impedance
from .control.impedance import design_gains, loop_rate
from .control.linear import unstable_sampled_loops
from .extras import require
from .fileio import write_atomic
from .params import (
    FlyingHandError,
    LoopGains,
    ParameterError,
    Params,
    load_params,
    params_from_toml,
    read_input_text,
    shown,
)
from .verify.document import ifp_text
from .verify.figures import loop_plots
from .verify.loop import analyse_loop, requirements
from .verify.passivity import IFP_TOL
from .verify.requirements import SEPARATIONS, loop_checks, separations

LOOPS = tuple(lp.name for lp in impedance.LOOPS)  # the registry's (control.impedance.LOOPS)
CHECKOUT_MANIFEST = Path(__file__).resolve().parents[1] / "generated" / "MANIFEST.json"


def find_manifest() -> Path | None:
    """``generated/MANIFEST.json`` wherever this package runs from: the folder ``FLYINGHAND_GENERATED`` names,
    else ``generated/`` in the current folder (where ``flyinghand generate`` writes it), else the checkout's
    beside the package (an editable install). None when there is none: an installed package carries no
    generated tree of its own.

    Returns
    -------
    Path or None
        The manifest.
    """
    env = os.environ.get("FLYINGHAND_GENERATED")
    for folder in ([Path(env)] if env else []) + [Path.cwd() / "generated", CHECKOUT_MANIFEST.parent]:
        if (folder / "MANIFEST.json").is_file():
            return folder / "MANIFEST.json"
    return None


def _check_loop(loop: str) -> None:
    if loop not in LOOPS:
        raise ValueError(f"loop {loop!r}: must be one of {', '.join(LOOPS)}")


def loop_mass(params: Params, loop: str) -> tuple[float, str, float]:
    """The design mass (or inertia) of a loop (``control.impedance.loop_mass``), its unit and the rate its
    controller runs at.

    Parameters
    ----------
    params : Params
        The parameter set.
    loop : {"manipulator", "uav", "attitude", "gripper"}
        The loop; the attitude loop is its pitch axis (the one the manipulator loads).

    Returns
    -------
    (float, str, float)
        m (kg) or J (kg*m^2), the unit, the rate (Hz).
    """
    _check_loop(loop)
    lp = impedance.LOOP[loop]
    m = impedance.loop_mass(params, loop) if lp.translational else impedance.parameter_value(params, lp.mass_key)
    return m, lp.mass_unit, loop_rate(params, loop)


def avr_budget(params: Params, loop: str, manifest: Path | None = None) -> dict | None:
    """Cycles of what the flight firmware runs for the loop on the ATmega2560 (measured in simavr,
    generated/MANIFEST.json) against the period of the firmware's loop rate: its law every tick
    (``Loop.avr_function``) and, for the manipulator, the kinematic core in the background every
    ``firmware.core_ticks()`` ticks (``Loop.avr_background``); and the flight firmware's worst whole tick (the
    link's bytes, the ADC sweep, both laws) as ``flyinghand generate`` measured it under the ground station's
    traffic, against the share of the period it may take. The gains are run-time inputs of the generated
    functions, so their cycles do not depend on them. None for loops that do not run on the AVR.

    Parameters
    ----------
    params : Params
        The parameter set.
    loop : str
        The loop.
    manifest : Path, optional
        ``generated/MANIFEST.json`` (default: ``find_manifest``'s).

    Returns
    -------
    dict or None
        function, cycles (a tick's), background and background_cycles (None without), every (ticks),
        cycles_per_tick (the law and its share of the background), us_per_call, cycles_per_period, period_us,
        utilisation, fastest_rate_hz; ``tick`` (the firmware's measured ticks, ``codegen.generate.firmware_tick``,
        with ``budget_cycles``; None in a manifest without them).
    """
    lp = impedance.LOOP[loop]
    fn = lp.avr_function
    if fn is None:
        return None
    manifest = find_manifest() if manifest is None else manifest
    if manifest is None or not Path(manifest).is_file():
        return {"function": fn, "note": "no generated/MANIFEST.json here: run `flyinghand generate` (or set "
                                        "FLYINGHAND_GENERATED to the folder it wrote)"}
    arduino = json.loads(Path(manifest).read_text())["arduino"]
    figs = arduino["functions"]
    tick = arduino.get("flight_firmware_tick")
    if tick is not None:
        tick = {**tick, "budget_cycles": arduino["budget"]["flight_firmware_tick_cycles"]}
    cycles = figs[fn]["cycles_max"]
    bg = lp.avr_background
    every = params.firmware.core_ticks() if bg else 1
    bg_cycles = figs[bg]["cycles_max"] if bg else 0
    per_tick = cycles + bg_cycles / every
    f_cpu = params.firmware.cpu_frequency
    rate = loop_rate(params, loop)
    period = f_cpu / rate
    return {"function": fn, "cycles": cycles, "background": bg, "background_cycles": bg_cycles if bg else None,
            "every": every, "cycles_per_tick": per_tick, "us_per_call": 1e6 * cycles / f_cpu,
            "cycles_per_period": period, "period_us": 1e6 / rate, "utilisation": per_tick / period,
            "fastest_rate_hz": f_cpu / per_tick, "tick": tick}


def design(params: Params, loop: str, natural_frequency: float, damping_ratio: float) -> dict:
    """Everything a designer looks at for one choice of (w, z) of ``loop``; raises ParameterError for
    a non-positive w or z (the same checks as the parameter files).

    Parameters
    ----------
    params : Params
        The parameter set.
    loop : {"manipulator", "uav", "attitude", "gripper"}
        The loop.
    natural_frequency : float
        w (rad/s).
    damping_ratio : float
        z (-).

    Returns
    -------
    dict
        The loop's analysis (``verify.loop.analyse_loop``'s keys), the gains, the AVR budget and the
        figures (PNG bytes).

    References
    ----------
    Paper (13).
    """
    m, unit, rate = loop_mass(params, loop)
    gains = design_gains(m, _loop_gains(natural_frequency, damping_ratio))
    on_board = impedance.LOOP[loop].on_board     # sampled as the firmware runs them, with its rate filter
    res = analyse_loop(m, [gains.stiffness], [gains.damping], 1.0 / rate, rate,
                       rate_filter=params.firmware.rate_filter if on_board else None,
                       **requirements(params)).as_dict()
    res.update({"loop": loop, "mass_kg": m, "mass_unit": unit, "natural_frequency_rad_s": natural_frequency,
                "damping_ratio_design": damping_ratio, "stiffness": gains.stiffness, "damping": gains.damping,
                "avr": avr_budget(params, loop)})
    checks = loop_checks(params, loop, gains=LoopGains(float(natural_frequency), float(damping_ratio))).checks
    res["requirements"] = [c.as_dict() for c in checks]
    res["reasons"] = list(res["reasons"]) + [c.reason() for c in checks if not c.ok]
    res["figures"] = loop_plots(res, loop)
    return res


def _loop_gains(w: float, z: float) -> LoopGains:
    """The parameter files' own checks (type, finiteness, range) on a (w, z) choice."""
    import dataclasses

    from .params import check_field

    f = {x.name: x for x in dataclasses.fields(LoopGains)}
    return LoopGains(check_field("natural_frequency", f["natural_frequency"], w),
                     check_field("damping_ratio", f["damping_ratio"], z))


def summary(res: dict) -> str:
    """The design as a Markdown table (numbers with units).

    Parameters
    ----------
    res : dict
        ``design``'s result.

    Returns
    -------
    str
        Markdown.
    """
    d = res["discrete"]
    k_unit, d_unit = (("N*m/rad", "N*m*s/rad") if res["loop"] == "attitude" else ("N/m", "N*s/m"))
    rows = [("stiffness K", f"{res['stiffness']:.5g} {k_unit}"), ("damping D", f"{res['damping']:.5g} {d_unit}"),
            ("poles",
             ", ".join(f"{p.real:.4g} {'+' if p.imag >= 0 else '-'} {abs(p.imag):.4g}j" for p in res["poles"])),
            ("natural frequency / damping ratio", f"{res['natural_frequency']:.4g} rad/s / {res['damping_ratio']:.4g}"),
            ("bandwidth (setpoint to position, -3 dB)", f"{res['bandwidth_rad_s']:.4g} rad/s"),
            ("OFP index",
             "not output strictly passive" if res["ofp_index"] is None else f"{res['ofp_index']:.6g} {d_unit}"),
            ("IFP index", ifp_text(res["ifp_index"], IFP_TOL)),
            ("zero-state observable", str(res["zero_state_observable"])),
            (f"spectral radius at {d['loop_rate_hz']:g} Hz (ZOH, 1 delay)", f"{d['spectral_radius']:.5f}"),
            ("largest stable sample time", f"{1e3 * d['max_stable_sample_time_s']:.4g} ms "
             f"({d['sample_time_margin']:.3g} x the implementation's {1e3 * d['sample_time_s']:.4g} ms)")]
    a = res.get("avr")
    if a and "cycles" in a:
        bg = (f" + `{a['background']}` {a['background_cycles']} cycles every {a['every']} ticks in the background"
              if a.get("background") else "")
        rows.append(("AVR: what the flight firmware runs for it", f"`{a['function']}` {a['cycles']} cycles a tick"
                     f"{bg}: {a['cycles_per_tick']:.0f} cycles a tick, {100 * a['utilisation']:.0f} % of the "
                     f"{a['period_us']:.0f} us period (the whole tick, with the link and the ADC, is measured in "
                     f"the loop: `flyinghand simulate --firmware`); the law alone fits up to "
                     f"{a['fastest_rate_hz']:.0f} Hz"))
        t = a.get("tick")
        if t:
            rows.append(("AVR: the flight firmware's worst tick (simavr)",
                         f"{t['worst_cycles']:,} of the {t['period_cycles']:,.0f} cycles of a period "
                         f"({100 * t['load']:.0f} %; budget {t['budget_cycles']:,.0f}: "
                         f"{'within' if t['worst_cycles'] <= t['budget_cycles'] else 'OVER'}), over {t['ticks']} "
                         f"ticks of {t['traffic']}"))
    elif a:
        rows.append((f"AVR: {a['function']}", a["note"]))
    else:
        rows.append(("AVR", "this loop does not run on the Arduino"))
    for c in res.get("requirements", []):
        unit = "" if c["unit"] == "-" else f" {c['unit']}"
        rows.append((f"requirement: {c['name']} (`{c['key']}`)", f"{c['value']:.4g}{unit} ({c['sense']} "
                     f"{c['bound']:.4g}{unit}): {'met' if c['ok'] else 'FAILS'}, margin {c['margin']:+.1%}"))
    # the separations from the other loops (``show``'s) are the loop's criteria too: listed, then one verdict
    seps = res.get("separations", [])
    reasons = list(res["reasons"]) + [x for x in seps if "BELOW" in x]
    verdict = "passes" if not reasons else "FAILS: " + "; ".join(reasons)
    # units such as N*m*s/rad: the asterisks escaped, or Markdown renders them as emphasis
    table = "\n".join(f"| {a} | {b.replace('*', chr(92) + '*')} |" for a, b in rows)
    return ("| quantity | value |\n|---|---|\n" + table + "".join(f"\n\n{line}" for line in seps)
            + f"\n\nThe loop {verdict}.")


class GainsRejected(FlyingHandError):
    """Gains the verification would fail, refused by ``write_gains``: exit 2, one line naming the failures."""
    exit_code = 2


def separation_line(params: Params, faster: str, slower: str) -> str:
    """One line: the natural frequencies' ratio of two loops of ``params.gains`` against its requirement.

    Parameters
    ----------
    params : Params
        The parameter set (its gains and ``[requirements]``).
    faster, slower : str
        The loops (``attitude``, ``uav``, ``manipulator``, ``gripper``).

    Returns
    -------
    str
        E.g. "attitude / uav natural frequency: 2.78, below the required 5 (requirements.attitude_over_position)".
    """
    i = next(i for i, (f, sl, _) in enumerate(SEPARATIONS) if (f, sl) == (faster, slower))
    s = separations(params)[i]
    verdict = "at least" if s["ok"] else "BELOW"
    return (f"{faster} / {slower} natural frequency: {s['ratio']:.3g}, {verdict} the required {s['required']:g} "
            f"({s['parameter']})")


def gain_problems(params: Params) -> list[str]:
    """What the verification fails in the gains of ``params``: each time-scale separation below its
    requirement (``verify.loop.separation``), each loop unstable as it is sampled
    (``control.linear.unstable_sampled_loops``).

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    list of str
        One line per failure (empty: the gains pass these checks).
    """
    out = [separation_line(params, f, s) for f, s, _ in SEPARATIONS]
    return [x for x in out if "BELOW" in x] + [f"{x} is unstable" for x in unstable_sampled_loops(params)]


def verification_problems(params: Params) -> list[str]:
    """What the whole verification fails with these parameters: ``gain_problems`` (quick: the separations and
    the sampled loops), and when they pass, every failing criterion of ``verify.verify_all`` and of the
    commands' pre-flight checks (``preflight``), as ``flyinghand verify`` would name them.

    Parameters
    ----------
    params : Params
        The parameter set.

    Returns
    -------
    list of str
        One line per failure (empty: verify passes).
    """
    from .preflight import checks
    from .verify import verify_all

    quick = gain_problems(params)
    if quick:
        return quick
    found = checks(params)
    out = [f"preflight: {r}" for _, r in found if r]
    if any(r for c, r in found if c != "mission"):
        return out     # the board refuses: verify refuses it before its analysis, which needs the workspace
    return out + [f"{name}: {r}" for name, v in verify_all(params).items() for r in v["reasons"]]


def params_files(files=None) -> list[str]:
    """The user's plant as parameter files, merged in order: ``files`` when given, else the paths in the
    ``FLYINGHAND_PARAMS`` environment variable (separated by the system's path separator, ``:`` here), else
    none (the defaults). What each notebook's first cell reads.

    Parameters
    ----------
    files : sequence of str, optional
        The files.

    Returns
    -------
    list of str
        The files.
    """
    if files is not None:
        return [str(f) for f in files]
    env = os.environ.get(PARAMS_ENV, "")
    return [f for f in env.split(os.pathsep) if f]


PARAMS_ENV = "FLYINGHAND_PARAMS"


def plant(files=None) -> Params:
    """The user's plant: the defaults with ``params_files(files)`` merged in order, refused (one line) where
    no command would take it (``preflight.require_board``).

    Parameters
    ----------
    files : sequence of str, optional
        Parameter files (``params_files``'s default: ``FLYINGHAND_PARAMS``).

    Returns
    -------
    Params
        Validated.
    """
    from .preflight import require_board

    p = load_params(params_files(files) or None)
    require_board(p)
    return p


def plant_markdown(params: Params) -> str:
    """The plant a notebook works on, for its first cell: its files and every key it sets away from the
    defaults, with both values.

    Parameters
    ----------
    params : Params
        The plant (``plant``).

    Returns
    -------
    str
        Markdown.
    """
    import dataclasses

    from .params import default_params

    base = default_params()
    rows = []
    for table in dataclasses.fields(params):
        mine, theirs = getattr(params, table.name), getattr(base, table.name)
        if not dataclasses.is_dataclass(mine) or mine == theirs:
            continue
        for f in dataclasses.fields(mine):
            a, b = getattr(theirs, f.name), getattr(mine, f.name)
            if a != b:
                unit = f.metadata.get("unit", "") if f.metadata else ""
                rows.append(f"| `{table.name}.{f.name}` | {a} | {b} | {unit} |")
    head = (f"**The plant:** `{params.source}`" + (" (the defaults)" if params.source == "default" else "")
            + f"; set `{PARAMS_ENV}` (files separated by `{os.pathsep}`) or the list above to use yours.")
    if not rows:
        return head + " It sets nothing away from the defaults."
    return head + "\n\n| key | default | this plant | unit |\n|---|---|---|---|\n" + "\n".join(rows)


def gains_toml(choices: dict, header: str = "gains chosen in the flyinghand_sym tuning notebooks") -> str:
    """``choices``: loop -> (natural_frequency, damping_ratio). A partial parameter file.

    Parameters
    ----------
    choices : dict
        Loop -> (w in rad/s, z).
    header : str
        The file's first comment: where the gains came from.

    Returns
    -------
    str
        TOML of ``[gains.<loop>]`` tables.
    """
    out = [f"# {header}; use with --params"]
    for loop, (w, z) in choices.items():
        _check_loop(loop)
        out += ["", f"[gains.{loop}]", f"natural_frequency = {float(w)!r}  # rad/s",
                f"damping_ratio = {float(z)!r}  # -"]
    return "\n".join(out) + "\n"


class GainsFileError(ParameterError):
    """A gains file or choice ``write_gains`` cannot take (not TOML, a [gains] that is not a table, an unknown
    loop, a value that is not a positive number): exit 2, one line, nothing written."""


FAILS = "# FAILS THE VERIFICATION: "


def _check_choices(choices: dict) -> dict:
    if not isinstance(choices, dict):
        raise GainsFileError(f"write_gains: the choices are {type(choices).__name__}, not a dict of loop -> "
                             "(natural_frequency rad/s, damping_ratio)")
    out = {}
    for loop, v in choices.items():
        if loop not in LOOPS:
            raise GainsFileError(f"write_gains: no loop {loop!r}; the loops are {', '.join(LOOPS)}")
        if not isinstance(v, (tuple, list)) or len(v) != 2:
            raise GainsFileError(f"write_gains: {loop} = {v!r}: must be (natural_frequency rad/s, damping_ratio)")
        for name, unit, x in zip(("natural_frequency", "damping_ratio"), ("rad/s", "-"), v):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x <= 0:
                raise GainsFileError(f"write_gains: gains.{loop}.{name} = {x!r}: must be a positive finite number "
                                     f"({unit})")
        out[loop] = (float(v[0]), float(v[1]))
    return out


@contextmanager
def _folder_lock(folder: Path):
    """An exclusive lock on a folder (flock on its descriptor): two writers of one gains file take turns, and
    no lock file is left in the user's folder."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


def _updated_text(path: Path, text: str | None, choices: dict, keep_existing: bool, header: str | None) -> str:
    """The gains file's new text: ``choices`` set in its [gains] tables, every other table, key and comment of
    the file kept (tomlkit), the last verification failures' header dropped."""
    if text is None:
        return gains_toml(choices) if header is None else gains_toml(choices, header)
    tomlkit = require("tomlkit", "writing a gains file into an existing parameter file")
    body = "".join(ln for ln in text.splitlines(keepends=True) if not ln.startswith(FAILS))
    try:
        doc = tomlkit.parse(body)
    except tomlkit.exceptions.ParseError as e:
        raise GainsFileError(f"{path}: not valid TOML ({e}): nothing written; fix it or write to another file") \
            from None
    gains = doc.get("gains")
    if gains is not None and not isinstance(gains, dict):
        raise GainsFileError(f"{path}: gains = {shown(gains)}: must be a table of loops: nothing written")
    if gains is None or not keep_existing:
        doc["gains"] = gains = tomlkit.table(is_super_table=True)
    for loop, (w, z) in choices.items():
        table = gains.get(loop)
        if not isinstance(table, dict):
            gains[loop] = table = tomlkit.table()
        for key, value, unit in (("natural_frequency", w, "rad/s"), ("damping_ratio", z, "-")):
            item = tomlkit.item(value)
            item.comment(unit)
            item.trivia.comment_ws = "  "     # as gains_toml writes them
            table[key] = item
    return tomlkit.dumps(doc)


def write_gains(path: str | Path, choices: dict, keep_existing: bool = True, allow_failing: bool = False,
                plant: Params | None = None, gate: str = "full", header: str | None = None) -> Params:
    """Write (or update) the gains file at ``path``; returns the parameters of the plant with the file's gains
    (validated first, so an invalid choice writes nothing). Gains the verification fails on the plant are
    refused with ``GainsRejected``, or with ``allow_failing`` written with a header naming the failures and a
    warning printed: first ``gain_problems`` (a time-scale separation below its requirement, a sampled loop
    unstable), then, when those pass, the whole verification (``verify.verify_all``: the multi-rate loop, the
    gain range the board accepts, the sweeps) and the commands' pre-flight checks.

    An existing file keeps every other table, key and comment (a parameter file of the user's plant with
    its gains in it stays that); a symbolic link is written through (the file it names changes, the link
    stays); two writers at once take turns (an exclusive lock on the folder), and no file but the gains file
    itself is written or removed.

    Parameters
    ----------
    path : str or Path
        The gains file.
    choices : dict
        Loop -> (w in rad/s, z).
    keep_existing : bool, default True
        Keep the other loops' gains already in the file.
    allow_failing : bool, default False
        Write gains that fail the verification (saying so in the file and on the output).
    plant : Params, optional
        The user's plant the gains are for (``tuning.plant``); the file's own parameters (the defaults with
        what the file sets) when None.
    gate : {"full", "quick"}, default "full"
        ``full``: the whole verification (``verification_problems``, some seconds); ``quick``: only
        ``gain_problems`` (the separations and the sampled loops, milliseconds).
    header : str, optional
        A new file's first comment: where the gains came from (``gains_toml``'s default otherwise).

    Returns
    -------
    Params
        The plant with the file's gains.
    """
    choices = _check_choices(choices)
    if gate not in ("full", "quick"):
        raise GainsFileError(f"write_gains: gate = {gate!r}: must be 'full' or 'quick'")
    path = Path(path)
    target = path.resolve() if path.is_symlink() else path    # through a link to the file it names
    if target.exists() and not target.is_file():
        raise GainsFileError(f"{path}: not a regular file: nothing written")
    with _folder_lock(target.parent if str(target.parent) else Path(".")):
        text = read_input_text(target, "gains file", GainsFileError) if target.exists() else None
        new = _updated_text(path, text, choices, keep_existing, header)
        own = params_from_toml(new, str(path))          # the file itself is a valid parameter file
        gains = {lp: (getattr(own.gains, lp).natural_frequency, getattr(own.gains, lp).damping_ratio)
                 for lp in tomllib.loads(new).get("gains", {})}
        params = with_gains(plant, gains) if plant is not None else own
        problems = verification_problems(params) if gate == "full" else gain_problems(params)
        if problems and not allow_failing:
            raise GainsRejected(f"{path}: not written: these gains fail the verification: {'; '.join(problems)} "
                                "(write_gains(..., allow_failing=True) writes them anyway)")
        if problems:
            new = "".join(f"{FAILS}{x}\n" for x in problems) + new
            print(f"[flyinghand] warning: {path} holds gains that fail the verification: {'; '.join(problems)}")
        write_atomic(target, new)
    return params


def sliders(update, natural_frequency: float, damping_ratio: float, w_max: float):
    """ipywidgets sliders calling ``update(natural_frequency, damping_ratio)``; None without ipywidgets
    (the notebooks then use their plain variables).

    Parameters
    ----------
    update : callable
        update(natural_frequency, damping_ratio).
    natural_frequency : float
        The start (rad/s).
    damping_ratio : float
        The start (-).
    w_max : float
        The slider's top (rad/s).

    Returns
    -------
    ipywidgets.interactive or None
        The panel.
    """
    try:
        import ipywidgets as w
    except ModuleNotFoundError:
        return None
    # the design (some 0.3 to 1 s) reruns when a slider is let go, not at every step of a drag
    return w.interactive(update, natural_frequency=w.FloatSlider(value=natural_frequency, min=w_max / 100,
                                                                 max=w_max, step=w_max / 200, description="w (rad/s)",
                                                                 continuous_update=False),
                         damping_ratio=w.FloatSlider(value=damping_ratio, min=0.05, max=2.0, step=0.01,
                                                     description="zeta (-)", continuous_update=False))


def with_gains(params: Params, choices: dict) -> Params:
    """``params`` with the gains ``choices`` (loop -> (w in rad/s, z)).

    Parameters
    ----------
    params : Params
        The parameter set.
    choices : dict
        Loop -> (natural frequency in rad/s, damping ratio).

    Returns
    -------
    Params
        The same with those loops' gains.
    """
    import dataclasses

    for loop in choices:
        _check_loop(loop)
    g = dataclasses.replace(params.gains, **{k: _loop_gains(w, z) for k, (w, z) in choices.items()})
    return dataclasses.replace(params, gains=g)


def show(params: Params, loop: str, natural_frequency: float, damping_ratio: float, others: dict | None = None) -> dict:
    """Design and display (in a notebook: the table and the plots; elsewhere: the table as text); with
    ``others`` (loop -> (w, z)) also the time-scale separations between ``loop`` and them against the
    verification's requirements (``separation_line``), so that they follow the sliders.

    Parameters
    ----------
    params : Params
        The parameter set.
    loop : str
        The loop.
    natural_frequency : float
        w (rad/s).
    damping_ratio : float
        z (-).
    others : dict, optional
        The other loops' gains the separations are checked against.

    Returns
    -------
    dict
        ``design``'s result, with ``separations`` (lines) when ``others`` are given.
    """
    res = design(params, loop, natural_frequency, damping_ratio)
    if others:
        p = with_gains(params, {loop: (natural_frequency, damping_ratio), **others})
        res["separations"] = [separation_line(p, f, s) for f, s, _ in SEPARATIONS
                              if loop in (f, s) and ({f, s} - {loop}) <= set(others)]
    try:
        from IPython.display import Image, Markdown, display
    except ModuleNotFoundError:  # pragma: no cover - IPython comes with the notebook extras
        print(summary(res))
        return res
    display(Markdown(f"**{loop}**: w = {natural_frequency:g} rad/s, z = {damping_ratio:g}\n\n" + summary(res)))
    for png in res["figures"].values():
        display(Image(png))
    return res


def chosen(panel, natural_frequency: float, damping_ratio: float) -> tuple[float, float]:
    """The sliders' current (w, z) when there are sliders, else the plain variables.

    Parameters
    ----------
    panel : ipywidgets.interactive or None
        ``sliders``'s result.
    natural_frequency : float
        The plain variable (rad/s).
    damping_ratio : float
        The plain variable (-).

    Returns
    -------
    (float, float)
        (w in rad/s, z).
    """
    if panel is None:
        return natural_frequency, damping_ratio
    return float(panel.kwargs["natural_frequency"]), float(panel.kwargs["damping_ratio"])


def load_chosen(path: str | Path = "chosen_gains.toml", files=None) -> Params:
    """The plant (``params_files(files)``) with the gains written by the tuning notebooks over it, or the
    plant alone if there are none.

    Parameters
    ----------
    path : str or Path, default "chosen_gains.toml"
        The gains file.
    files : sequence of str, optional
        The plant's parameter files (``params_files``'s default: ``FLYINGHAND_PARAMS``).

    Returns
    -------
    Params
        Validated.
    """
    plant_files = params_files(files)
    return load_params([*plant_files, path] if Path(path).is_file() else (plant_files or None))
