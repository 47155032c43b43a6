"""The flight firmware as a board takes it: ``flyinghand arduino`` writes its Intel HEX beside the figures,
byte for byte the ELF's flash image, with its flash and SRAM, and the avrdude and arduino-cli command lines
that flash it; ``--port`` runs the real avrdude, whose failure on a port with no board is one line, exit 3."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest
from conftest import require


@pytest.mark.slow
def test_arduino_writes_the_hex_of_the_elf_and_the_commands_that_flash_it(tmp_path, capsys, arduino_core):
    """The .hex holds exactly the ELF's loadable flash bytes (text and data, from address 0; avr-objcopy's
    binary image of the same ELF), as many as avr-size counts; the figures name it with its digest, and the
    lines printed are the avrdude and arduino-cli commands for it."""
    from intelhex import IntelHex

    from flyinghand_sym.cli import main
    from flyinghand_sym.codegen import avr
    from flyinghand_sym.codegen.firmware import SKETCH
    from flyinghand_sym.codegen.flash import flash_commands

    build = tmp_path / "build"
    assert main(["arduino", "--json", str(tmp_path / "a.json"), "--build-dir", str(build)]) == 0
    err = capsys.readouterr().err
    hex_path = tmp_path / "FlyingHandFirmware.hex"
    figs = json.loads((tmp_path / "a.json").read_text())["flight_firmware_hex"]
    elf = build / "flight" / f"{SKETCH}.elf"
    img = IntelHex(str(hex_path))
    assert img.minaddr() == 0 and len(img) == figs["flash_bytes"] == avr.firmware_size(elf)[0]
    binary = tmp_path / "fw.bin"
    subprocess.run(["avr-objcopy", "-O", "binary", "-R", ".eeprom", str(elf), str(binary)], check=True)
    assert img.tobinstr() == binary.read_bytes()
    assert figs["path"] == str(hex_path) and figs["sram_bytes"] == avr.firmware_size(elf)[1]
    cmds = flash_commands(hex_path)
    assert " ".join(cmds["avrdude"]) in err and " ".join(cmds["arduino-cli"]) in err
    assert cmds["avrdude"][:5] == ["avrdude", "-p", "atmega2560", "-c", "wiring"]
    assert f"flash:w:{hex_path}:i" in cmds["avrdude"]


def test_flashing_runs_avrdude_and_its_failure_is_one_line(tmp_path):
    """The real avrdude on a port with no board behind it: ToolchainError (exit 3) with avrdude's reason."""
    from flyinghand_sym.codegen.flash import flash
    from flyinghand_sym.codegen.toolchain import ToolchainError

    require("avrdude", shutil.which("avrdude") is not None, "apt-get install -y avrdude")
    f = tmp_path / "fw.hex"
    f.write_text(":00000001FF\n")
    with pytest.raises(ToolchainError, match=r"avrdude on .*no-such-port failed: "):
        flash(f, str(tmp_path / "no-such-port"), timeout=60)


def test_a_port_that_is_not_there_is_refused_before_the_build(tmp_path, capsys):
    from flyinghand_sym.cli import main

    rc = main(["arduino", "--json", str(tmp_path / "a.json"), "--port", str(tmp_path / "ttyACM9")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "ttyACM9: no such port" in err[0]
    assert list(tmp_path.iterdir()) == []
