"""The command line as a user meets it: --version, a help text on every option of every command."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from flyinghand_sym import __version__
from flyinghand_sym.cli import build_parser


def test_version_is_the_packages():
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "--version"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == f"flyinghand_sym {__version__}"


def test_every_command_and_option_says_what_it_is():
    """Each command has a help line, and each of its options a help text (argparse prints none otherwise);
    the top-level help speaks to users and names the exit codes."""
    ap = build_parser()
    assert "flying hand" in ap.description and "exit status" in ap.epilog
    subs = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    helps = {c.dest: c.help for c in subs._choices_actions}
    missing = []
    for name, p in subs.choices.items():
        if not helps.get(name):
            missing.append(name)
        for a in p._actions:
            if a.dest != "help" and not a.help:
                missing.append(f"{name} {'/'.join(a.option_strings) or a.dest}")
    assert not missing, missing


@pytest.mark.slow
def test_progress_off_a_terminal_is_whole_lines_not_carriage_returns(tmp_path):
    """simulate into a log: no carriage return, a line at the end naming the simulated time."""
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "simulate", "--out", str(tmp_path / "o"),
                        "--mission", str(_short_mission(tmp_path))], capture_output=True, text=True, timeout=600)
    assert r.returncode in (0, 5), r.stderr
    assert "\r" not in r.stderr
    assert "[flyinghand] simulate: 1.00 / 1.00 s simulated" in r.stderr


def test_the_progress_bar_is_drawn_in_place_on_a_terminal():
    import io

    from flyinghand_sym.sim.run import progress_bar

    class Tty(io.StringIO):
        def isatty(self):
            return True
    s = Tty()
    show = progress_bar(s)
    for t in (0.5, 1.0):
        show(t, 1.0, "free_flight")
    assert s.getvalue().startswith("\r  simulate [") and s.getvalue().endswith("\n")


def _short_mission(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text("duration = 1.0\n")
    return f


@pytest.mark.slow
def test_generate_check_outside_a_checkout_says_so(tmp_path):
    """Run where there is no generated/ tree: one line saying so, exit 1 (not the list of every file)."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-c", f"import sys; sys.path.insert(0, {str(root)!r}); "
                        "from flyinghand_sym.cli import main; sys.exit(main(['generate', '--check']))"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert r.returncode == 1
    last = r.stderr.strip().splitlines()[-1]
    assert "generated/: no such folder here" in last and "checkout" in last
