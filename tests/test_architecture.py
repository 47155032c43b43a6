"""The package's one-way flow: ground -> models -> control -> numeric -> codegen / verify / derive / sim
(siblings) -> the faces (tuning, then cli over it). A room imports only rooms below it; siblings never import each
other. Every import counts, also those inside functions."""

from __future__ import annotations

import ast

from flyinghand_sym.cache import PACKAGE, _room, package_imports, sources_of

PKG = PACKAGE

# link/ is the ground station's protocol (the messages, their frames, the serial port): the vocabulary the
# C side (codegen) and the command line share, below both
# templating.py renders every room's templates; extras.py names the optional dependencies' extras
GROUND = {"params", "frames", "symbolic", "fileio", "cache", "status", "link", "templating", "extras", "__init__"}
# synthesis.py finds gains on the verification's checks (above verify, beside pil and campaign)
# the faces: the command line, the tuning helpers of the notebooks, and workspace.py (the README's
# ``from flyinghand_sym.workspace import Delta``, a re-export of numeric.workspace)
# and on top the harnesses of the tests and benchmarks (testing/), which nothing in the toolkit imports
LAYERS = [GROUND, {"models"}, {"control"}, {"numeric"}, {"codegen", "verify", "derive", "sim"},
          {"pil", "campaign", "mjcf", "preflight", "synthesis"}, {"tuning", "workspace"}, {"cli"}, {"testing"}]


def _layer(room: str) -> int:
    for i, rooms in enumerate(LAYERS):
        if room in rooms:
            return i
    raise AssertionError(f"flyinghand_sym/{room}: not in any layer of tests/test_architecture.py")


def test_every_module_belongs_to_a_layer():
    for f in PKG.rglob("*.py"):
        _layer(_room(f.relative_to(PKG)))


def test_no_room_imports_a_sibling_or_a_room_above_it():
    bad = []
    for src, room, target, line in package_imports():
        if target == room or (room in GROUND and target in GROUND):
            continue
        if _layer(target) >= _layer(room):
            bad.append(f"flyinghand_sym/{src}:{line} ({room}) imports {target}")
    assert not bad, "imports against the flow:\n" + "\n".join(bad)


def test_no_import_circle_inside_a_room():
    """Within a room, modules import each other one way (no a -> b -> a)."""
    graph: dict[str, set[str]] = {}
    for f in PKG.rglob("*.py"):
        rel = f.relative_to(PKG)
        if len(rel.parts) < 2:
            continue
        me = ".".join(rel.with_suffix("").parts)
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module:
                graph.setdefault(me, set()).add(".".join([*rel.parts[:-1], *node.module.split(".")]))
            elif isinstance(node, ast.ImportFrom) and node.level == 1:
                for a in node.names:
                    graph.setdefault(me, set()).add(".".join([*rel.parts[:-1], a.name]))
    circles = [(a, b) for a, bs in graph.items() for b in bs if a in graph.get(b, set()) and a < b]
    assert not circles, f"import circles: {circles}"


def test_the_cache_keys_cover_what_each_command_imports():
    """generate's and derive's cache keys hash the rooms their code imports, transitively: a source the
    result depends on cannot be left out (derive once missed verify/, whose storage proof it printed)."""
    from flyinghand_sym import cache

    assert cache.GENERATE_SOURCES == sources_of("codegen")
    assert {"codegen", "numeric", "control", "models", "params.py", "symbolic.py"} <= set(cache.GENERATE_SOURCES)
    assert "sim" not in cache.GENERATE_SOURCES and "verify" not in cache.GENERATE_SOURCES
    assert {"derive", "control", "models"} <= set(cache.DERIVE_SOURCES) and "codegen" not in cache.DERIVE_SOURCES
