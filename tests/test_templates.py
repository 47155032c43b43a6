"""Every generated artifact is a Jinja2 template rendered from a typed context: each template is used, each
reads only what its context holds, and the text comes out byte for byte (no escaping, the trailing newline
kept)."""

from __future__ import annotations

import ast
from pathlib import Path

import jinja2
import pytest

from flyinghand_sym.templating import context_dict, renderer

PKG = Path(__file__).resolve().parents[1] / "flyinghand_sym"
ROOMS = ("codegen", "derive")


def _templates(room):
    root = PKG / room / "templates"
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


@pytest.mark.parametrize("room", ROOMS)
def test_every_template_is_used_by_its_room(room):
    """Each file under a room's ``templates/`` is named by that room's code (a template nobody renders is
    dead text that drifts)."""
    code = "\n".join(p.read_text() for p in (PKG / room).rglob("*.py"))
    code += "\n".join((PKG / room / "templates").joinpath(t).read_text() for t in _templates(room)
                      if t.endswith(".j2"))  # an include names its part
    unused = [t for t in _templates(room) if t not in code and t.removesuffix(".j2") not in code
              and Path(t).name not in code]
    assert not unused, unused


def test_a_template_that_reads_a_name_its_context_lacks_fails():
    """StrictUndefined: a context without a name the template reads is an error, never an empty string in
    the generated C; a context must be a dataclass instance."""
    from flyinghand_sym.codegen.sketch_parts import AdcSweepContext, NoContext

    render = renderer("codegen")
    assert "ADC_CHANNELS = 3;" in render("sketch/adc_sweep.ino.j2", AdcSweepContext(channels=3))
    with pytest.raises(jinja2.UndefinedError, match="channels"):
        render("sketch/adc_sweep.ino.j2", NoContext())
    with pytest.raises(TypeError, match="dataclass instance"):
        context_dict({"channels": 3})


def test_the_text_comes_out_byte_for_byte():
    """The environment escapes nothing (C's < and > stay) and keeps the template's last newline; the
    filters format as C wants (the float literal, the link's keys, a 24-bit constant's bytes)."""
    from flyinghand_sym.codegen.render import bytes3, c_float, c_floats, float_keys, render
    from flyinghand_sym.codegen.sketch_parts import NoContext
    from flyinghand_sym.templating import template_source

    name = "sketch/wait_for_period.ino.j2"
    text = template_source("codegen", name)
    assert "<" in text and ">" in text and text.endswith("\n")
    assert render(name, NoContext()) == text
    assert (c_float(0.1), c_float(2), c_floats((1.0, 2.5e-7))) == ("0.1f", "2.0f", "{1.0f, 2.5e-07f}")
    assert float_keys((-1.0, 1.0)) == "{-1065353216L, 1065353216L}"
    assert bytes3(0x123456) == "0x56, 0x34, 0x12"


def test_simulate_and_build_frame_are_named_steps_under_80_lines():
    """``sim.run.simulate`` and ``sim.frame.build_frame`` are short, their work in named steps (each also
    under 80 lines), and the frame's constants are filled by name: every slot of ``layout.CONST`` once."""
    import numpy as np

    from flyinghand_sym.params import load_params
    from flyinghand_sym.sim.layout import CONST, N_CONST
    from flyinghand_sym.sim.mission import load_mission
    from flyinghand_sym.sim.run import frame_constants

    long = []
    for rel in ("sim/run.py", "sim/frame.py", "sim/mission.py"):
        for node in ast.walk(ast.parse((PKG / rel).read_text())):
            if isinstance(node, ast.FunctionDef) and node.name not in ("load_mission",):
                n = node.end_lineno - node.lineno + 1
                if n >= 80:
                    long.append(f"{rel}:{node.name} {n} lines")
    assert not long, long
    params, mission = load_params(), load_mission()
    const = frame_constants(params, mission)
    assert const.shape == (N_CONST,)
    assert np.allclose(const[CONST["home_m"]], params.manipulator.home)
    assert np.allclose(const[CONST["stroke"]], mission.stroke)
    assert const[CONST["link_slot"]].sum() == 1.0
    off = frame_constants(params, mission, controllers=False)
    assert not off[CONST["K_m"]].any() and off[CONST["K_u"]].all()
