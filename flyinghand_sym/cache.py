"""The content-hash cache of the pipeline (light: no SymPy or CasADi import on a hit).

A result (the generated tree, the derivations, a compiled simulation) is stored under a key that is the
SHA-256 of everything that decides it: the package sources it depends on, the parameters' digest and the
versions of the tools (Python packages and the Debian AVR toolchain). Any change of parameters, code or
tool versions gives a new key, so a stale result is never served. The cache lives in
``$FLYINGHAND_CACHE`` (default ``~/.cache/flyinghand_sym``); deleting it only costs time.

An entry is never trusted for being there: it carries its schema, its key and the SHA-256 of its own
content, and paths only inside the output tree; an entry failing any check is a miss (recomputed, one
warning line). A cache folder that cannot be created or written makes every command run uncached.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tempfile
from functools import cache
from importlib import metadata, resources
from pathlib import Path

from .fileio import safe_relative, write_atomic

PACKAGE = Path(__file__).resolve().parent


def _room(rel: Path) -> str:
    """The room of a module: its folder under the package (``codegen``), or the module (``params``)."""
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _room_path(room: str) -> str:
    return room if (PACKAGE / room).is_dir() else f"{room}.py"


@cache
def package_imports() -> tuple[tuple[str, str, str, int], ...]:
    """(importing file, its room, the imported room, line) for every import of the package by itself,
    also those inside functions (read from the sources with ``ast``; nothing is imported).

    Returns
    -------
    tuple of (str, str, str, int)
        One per import (read once per process).
    """
    import ast

    out = []
    for f in sorted(PACKAGE.rglob("*.py")):
        rel = f.relative_to(PACKAGE)
        pkg = list(rel.parts[:-1])
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            if isinstance(node, ast.ImportFrom) and node.level > 0:
                parts = pkg[: len(pkg) - (node.level - 1)] + (node.module.split(".") if node.module else [])
                targets = [parts[0]] if parts else [
                    a.name if (PACKAGE / a.name).is_dir() or (PACKAGE / f"{a.name}.py").exists() else "__init__"
                    for a in node.names]
            elif isinstance(node, ast.ImportFrom | ast.Import):
                names = [node.module or ""] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
                targets = [n.split(".")[1] if "." in n else "__init__" for n in names
                           if n.split(".")[0] == "flyinghand_sym"]
            else:
                continue
            out += [(rel.as_posix(), _room(rel), t, node.lineno) for t in targets]
    return tuple(out)


def sources_of(*rooms: str) -> tuple[str, ...]:
    """The sources that decide what ``rooms`` compute: the rooms, every room they import, transitively,
    and the default parameters (paths under flyinghand_sym/, for ``source_digest``). Derived from the
    imports themselves, so a new dependency is in the key the moment it is imported.

    Parameters
    ----------
    *rooms : str
        Rooms of the package (``codegen``, ``derive``).

    Returns
    -------
    tuple of str
        The paths.
    """
    graph: dict[str, set] = {}
    for _, room, target, _ in package_imports():
        graph.setdefault(room, set()).add(target)
    seen, todo = set(), list(rooms)
    while todo:
        r = todo.pop()
        if r not in seen:
            seen.add(r)
            todo += sorted(graph.get(r, ()))
    return tuple(sorted(_room_path(r) for r in seen)) + ("data/default.toml",)


# what decides the generated C (and its AVR figures) and the derivations: module attributes computed on
# first use (reading the package's sources took 1.3 s of every process that imports the simulation)
_LAZY = {"GENERATE_SOURCES": "codegen", "DERIVE_SOURCES": "derive"}


def __getattr__(name: str):
    if name in _LAZY:
        value = sources_of(_LAZY[name])
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _warn(msg: str) -> None:
    print(f"[flyinghand] warning: {msg}", file=sys.stderr, flush=True)


_WARNED: set = set()


def cache_dir() -> Path | None:
    """The cache folder (``$FLYINGHAND_CACHE`` or ``~/.cache/flyinghand_sym``), or None when it cannot be
    used (a file there, no permission to create or write it): then every command runs uncached, with
    one warning.

    Returns
    -------
    Path or None
        The folder.
    """
    d = Path(os.environ.get("FLYINGHAND_CACHE", Path.home() / ".cache" / "flyinghand_sym"))
    try:
        d.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=d, prefix=".probe.", delete=True)
        probe.close()
    except OSError as e:
        if str(d) not in _WARNED:
            _WARNED.add(str(d))
            _warn(f"cache folder {d} cannot be used ({e.strerror or e}): running uncached")
        return None
    return d


def source_digest(names: tuple | None = None) -> str:
    """SHA-256 over the package sources ``names`` (files or folders under flyinghand_sym/).

    Parameters
    ----------
    names : tuple of str, optional
        Paths under flyinghand_sym/ (``sources_of``); ``GENERATE_SOURCES`` by default.

    Returns
    -------
    str
        The hex digest.
    """
    names = __getattr__("GENERATE_SOURCES") if names is None else names
    root = Path(str(resources.files("flyinghand_sym")))
    h = hashlib.sha256()
    for name in names:
        p = root / name
        files = sorted(p.rglob("*")) if p.is_dir() else [p]
        for f in files:
            # every file of the room: its code, its data and its templates (.j2, .S, .inc, .in), not bytecode
            if f.is_file() and f.suffix != ".pyc" and "__pycache__" not in f.parts:
                h.update(f.relative_to(root).as_posix().encode())
                h.update(f.read_bytes())
    return h.hexdigest()


def _cmd_version(cmd: list[str]) -> str:
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return "not installed"
    out = (r.stdout or r.stderr).strip().splitlines()
    return out[0].strip() if r.returncode == 0 and out else "not installed"


@cache
def tool_versions() -> dict[str, str]:
    """Versions of the tools that decide the results (read from package metadata, nothing imported).

    Returns
    -------
    dict of str to str
        flyinghand_sym, casadi, sympy (and the others that decide results) -> version.
    """
    out = {}
    for name in ("flyinghand_sym", "casadi", "sympy"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    out["avr-gcc"] = _cmd_version(["avr-gcc", "-dumpversion"])
    out["avr-libc"] = _cmd_version(["dpkg-query", "-W", "-f", "${Version}", "avr-libc"])
    out["simavr"] = _cmd_version(["dpkg-query", "-W", "-f", "${Version}", "simavr"])
    return out


def key(kind: str, params_digest: str, sources: tuple) -> str:
    """The cache key of a command's result: its kind, the parameters' digest, the sources' digest and the tools.

    Parameters
    ----------
    kind : str
        The command (``generate``, ``derive``).
    params_digest : str
        ``Params.digest()``.
    sources : tuple of str
        The sources that decide the result (``sources_of``).

    Returns
    -------
    str
        The SHA-256 hex key.
    """
    text = json.dumps({"kind": kind, "params": params_digest, "sources": source_digest(sources),
                       "tools": tool_versions()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


SCHEMA = 2  # the layout of an entry: {"schema", "kind", "key", "files": {path: text}, "sha256"}


def _path(kind: str, k: str) -> Path | None:
    d = cache_dir()
    return None if d is None else d / kind / f"{k}.json"


def _content_digest(files: dict) -> str:
    return hashlib.sha256(json.dumps(files, sort_keys=True, ensure_ascii=False).encode()).hexdigest()


def _problem(entry, kind: str, k: str) -> str:
    """Why ``entry`` cannot be served ('' when it can): schema, key, paths inside the tree, content digest."""
    if not isinstance(entry, dict) or entry.get("schema") != SCHEMA:
        return "not an entry of this version"
    if entry.get("kind") != kind or entry.get("key") != k:
        return "stored under another key"
    files = entry.get("files")
    if not isinstance(files, dict) or not files:
        return "no files"
    for rel, text in files.items():
        if not safe_relative(rel):
            return f"a path outside the tree ({rel[:60]!r})"
        if not isinstance(text, str):
            return f"{rel[:60]}: not text"
    if entry.get("sha256") != _content_digest(files):
        return "content does not match its digest"
    return ""


def load(kind: str, k: str) -> dict | None:
    """The stored files for key ``k``, or None: missing, unreadable, or failing its checks (schema, key,
    relative paths inside the tree, the digest of its content), which is said in one warning line.

    Parameters
    ----------
    kind : str
        The command.
    k : str
        The key (``key``).

    Returns
    -------
    dict or None
        Relative path -> content.
    """
    p = _path(kind, k)
    if p is None or not p.exists():
        return None
    try:
        entry = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        entry = None
    why = "unreadable" if entry is None else _problem(entry, kind, k)
    if why:
        _warn(f"cache entry {p} is not used ({why}): recomputing")
        return None
    return entry["files"]


def store(kind: str, k: str, files: dict) -> None:
    """Store ``files`` under key ``k`` with its digest; a cache that cannot be written is a warning.

    Parameters
    ----------
    kind : str
        The command.
    k : str
        The key.
    files : dict
        Relative path -> content.
    """
    p = _path(kind, k)
    if p is None:
        return
    entry = {"schema": SCHEMA, "kind": kind, "key": k, "files": files, "sha256": _content_digest(files)}
    try:
        write_atomic(p, json.dumps(entry, sort_keys=True))
    except OSError as e:
        _warn(f"cache entry {p} not stored ({e.strerror or e})")
