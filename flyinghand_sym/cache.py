"""The content-hash cache of the pipeline (light: no SymPy or CasADi import on a hit).

A result (the generated tree, the derivations, a compiled simulation) is stored under a key that is the
SHA-256 of everything that decides it: the package sources it depends on, the parameters' digest and the
versions of the tools (Python packages and the Debian AVR toolchain). Any change of parameters, code or
tool versions gives a new key, so a stale result is never served. The cache lives in
``$FLYINGHAND_CACHE`` (default ``~/.cache/flyinghand_sym``); deleting it only costs time.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
from functools import cache
from importlib import metadata, resources
from pathlib import Path

from .fileio import write_atomic

# what decides the generated C (and its AVR figures) and the derivations
GENERATE_SOURCES = ("params.py", "frames.py", "symbolic.py", "workspace.py", "data/default.toml", "models",
                    "control", "codegen")
DERIVE_SOURCES = ("params.py", "frames.py", "symbolic.py", "data/default.toml", "models", "control", "codegen",
                  "verify", "derive")  # derivations/delta.md prints the storage proof of verify/passivity.py


def cache_dir() -> Path:
    d = Path(os.environ.get("FLYINGHAND_CACHE", Path.home() / ".cache" / "flyinghand_sym"))
    d.mkdir(parents=True, exist_ok=True)
    return d


def source_digest(names: tuple = GENERATE_SOURCES) -> str:
    """SHA-256 over the package sources ``names`` (files or folders under flyinghand_sym/)."""
    root = Path(str(resources.files("flyinghand_sym")))
    h = hashlib.sha256()
    for name in names:
        p = root / name
        files = sorted(p.rglob("*")) if p.is_dir() else [p]
        for f in files:
            if f.is_file() and f.suffix in (".py", ".toml", ".c", ".S") and "__pycache__" not in f.parts:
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
    """Versions of the tools that decide the results (read from package metadata, nothing imported)."""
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
    text = json.dumps({"kind": kind, "params": params_digest, "sources": source_digest(sources),
                       "tools": tool_versions()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _path(kind: str, k: str) -> Path:
    return cache_dir() / kind / f"{k}.json"


def load(kind: str, k: str) -> dict | None:
    """The stored result for key ``k``, or None (missing or unreadable: treated as a miss)."""
    p = _path(kind, k)
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return None


def store(kind: str, k: str, files: dict) -> None:
    write_atomic(_path(kind, k), json.dumps(files, sort_keys=True))
