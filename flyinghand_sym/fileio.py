"""Atomic file output, ownership of output trees and stale-tree checks shared by every writer.

A command that writes a tree (``generate``, ``derive``, ``report``, ``simulate``, ...) records the files it
wrote in ``OWNED`` at the tree's root. It removes only files listed there, and refuses a folder that holds
anything it did not write unless told (``force``): a user's notes beside the outputs are never lost.
"""

from __future__ import annotations

import difflib
import json
import os
import tempfile
from pathlib import Path

from .params import FlyingHandError

OWNED = ".flyinghand-owned.json"  # the list of files a command wrote in its output tree


class OutputError(FlyingHandError):
    """An output path that cannot be written, or a folder holding files the command did not write
    (bad input: exit 2)."""

    exit_code = 2


def owned_files(root: Path) -> set[str] | None:
    """The files recorded in ``root``'s ownership list, or None if it has none (or it is unreadable).

    Parameters
    ----------
    root : Path
        A folder.

    Returns
    -------
    set of str or None
        Relative POSIX paths.
    """
    try:
        data = json.loads((Path(root) / OWNED).read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None
    return {f for f in files if safe_relative(f)}


def ownership_text(command: str, files) -> str:
    """The content of ``OWNED`` for the files (relative paths) a command writes.

    Parameters
    ----------
    command : str
        The command that wrote them.
    files : iterable of str
        Relative paths.

    Returns
    -------
    str
        JSON.
    """
    return json.dumps({"written_by": f"flyinghand {command}",
                       "note": "the files flyinghand wrote in this folder; it removes only these. Do not edit.",
                       "files": sorted(set(files) - {OWNED})}, indent=1) + "\n"


def safe_relative(rel: str) -> bool:
    """True for a relative POSIX path that stays inside its tree (no '..', not absolute, no empty part).

    Parameters
    ----------
    rel : str
        A path.

    Returns
    -------
    bool
        Whether it may be written under a tree.
    """
    if not isinstance(rel, str) or not rel or rel.startswith("/") or "\\" in rel or "\0" in rel:
        return False
    parts = rel.split("/")
    return all(p not in ("", ".", "..") for p in parts)


def foreign_files(root: Path) -> list[str]:
    """Files under ``root`` that its ownership list does not name (all of them if it has none).

    Parameters
    ----------
    root : Path
        A folder.

    Returns
    -------
    list of str
        Relative POSIX paths, sorted.
    """
    root = Path(root)
    if not root.is_dir():
        return []
    mine = owned_files(root) or set()
    out = []
    for p in sorted(root.rglob("*")):
        if p.is_file() or p.is_symlink():
            rel = p.relative_to(root).as_posix()
            if rel != OWNED and rel not in mine:
                out.append(rel)
    return out


def claim_tree(root: Path, flag: str, force: bool = False) -> None:
    """Refuse, before any work, an existing folder ``root`` that holds files this toolkit did not write there,
    unless ``force`` (then they are kept, never removed).

    Parameters
    ----------
    root : Path
        The output folder.
    flag : str
        The option that named it, for the error line.
    force : bool, default False
        Write beside foreign files.
    """
    foreign = foreign_files(root)
    if foreign and not force:
        shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
        raise OutputError(f"{flag} {root}: holds files flyinghand did not write ({shown}); choose an empty or "
                          f"new folder, or pass --force to write beside them (they are kept)")


def _umask() -> int:
    """The process's file-creation mask (read by setting it and setting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def plain_mode() -> int:
    """The permissions a plain ``open`` gives a new file: 0666 less the process's umask.

    Returns
    -------
    int
        The mode bits.
    """
    return 0o666 & ~_umask()


def write_atomic(path: Path, text: str | bytes) -> None:
    """Write ``path`` through a temporary file and a rename: never a half-written file. The file gets the
    permissions a plain ``open`` would give it (0666 less the user's umask; the temporary file's own are
    0600).

    Parameters
    ----------
    path : Path
        The file.
    text : str or bytes
        Its content (str as UTF-8).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = text.encode() if isinstance(text, str) else text
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            os.fchmod(fh.fileno(), 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_tree(root: Path, files: dict[str, str | bytes], prune: bool = False, command: str = "") -> list[str]:
    """Write ``files`` (relative path -> content) under ``root``; returns the paths that changed.

    Content is fully computed before this is called, so a failure upstream writes nothing. The tree's
    ownership list (``OWNED``) is written last. With ``prune`` the files an earlier run recorded there that
    are not in ``files`` are removed (a renamed function leaves no stale file behind); nothing else is.

    Parameters
    ----------
    root : Path
        The folder.
    files : dict of str to str or bytes
        Relative path -> content.
    prune : bool, default False
        Remove the files an earlier run recorded that are not in ``files``.
    command : str
        The command recorded as the writer.

    Returns
    -------
    list of str
        The relative paths written (changed or new).
    """
    root = Path(root)
    for rel in files:
        if not safe_relative(rel):
            raise OutputError(f"{root}: refusing to write {rel!r} outside the tree")
    before = owned_files(root) or set()
    changed = []
    for rel, text in sorted(files.items()):
        p = root / rel
        data = text.encode() if isinstance(text, str) else text
        if not p.exists() or p.read_bytes() != data:
            write_atomic(p, data)
            changed.append(rel)
    if prune:
        for rel in sorted(before - set(files)):
            p = root / rel
            if p.is_file():
                p.unlink()
                changed.append(rel)
    own = ownership_text(command or "write", files)
    if OWNED not in files and (not (root / OWNED).exists() or (root / OWNED).read_text() != own):
        write_atomic(root / OWNED, own)
    return changed


def stale_files(root: Path, files: dict[str, str | bytes]) -> list[tuple[str, str]]:
    """(relative path, one-line reason) for every file under ``root`` that differs from ``files``.

    Parameters
    ----------
    root : Path
        The folder.
    files : dict of str to str or bytes
        What it should hold.

    Returns
    -------
    list of (str, str)
        Empty when the tree is current.
    """
    root = Path(root)
    out = []
    for rel, text in sorted(files.items()):
        p = root / rel
        data = text.encode() if isinstance(text, str) else text
        if not p.exists():
            out.append((rel, "missing"))
        elif p.read_bytes() != data:
            try:
                old = p.read_text().splitlines()
                new = data.decode().splitlines()
                n = sum(1 for ln in difflib.unified_diff(old, new, lineterm="", n=0)
                        if ln[:1] in "+-" and not ln.startswith(("+++", "---")))
                out.append((rel, f"{n} lines differ"))
            except UnicodeDecodeError:
                out.append((rel, "binary content differs"))
    for rel in sorted((owned_files(root) or set()) - set(files)):
        if (root / rel).is_file():
            out.append((rel, "not generated by the current code (stale extra file)"))
    for rel in foreign_files(root):
        if rel not in files:
            out.append((rel, "not written by flyinghand (an extra file; generate leaves it alone)"))
    return out


OUTPUT_SUFFIXES = (".png", ".gif", ".mp4", ".csv", ".npz", ".json", ".md", ".html", ".c", ".h", ".ino")


def refuse_folders_at(flag: str, paths, root: Path | None = None, prefix: str = "") -> None:
    """Refuse, before any work, a folder where an output file goes: each of ``paths``, and under ``root``
    every folder named like an output (``prefix`` + a name with an output suffix).

    Parameters
    ----------
    flag : str
        The option, for the error line.
    paths : iterable of Path
        Output files.
    root : Path, optional
        An output folder.
    prefix : str
        The outputs' name prefix there.
    """
    for p in paths:
        if Path(p).is_dir():
            raise OutputError(f"{flag}: {p} is a folder where an output file goes")
    if root is not None and Path(root).is_dir():
        for p in sorted(Path(root).iterdir()):
            if p.is_dir() and p.name.startswith(prefix) and p.suffix in OUTPUT_SUFFIXES:
                raise OutputError(f"{flag}: {p} is a folder where an output file goes")


def record_tree(root: Path, paths, command: str) -> None:
    """Add the files ``paths`` (under ``root``) to the tree's ownership list, written atomically.

    Parameters
    ----------
    root : Path
        The folder.
    paths : iterable of Path
        Files written under it.
    command : str
        The command that wrote them.
    """
    root = Path(root)
    mine = owned_files(root) or set()
    mine |= {Path(p).resolve().relative_to(root.resolve()).as_posix() for p in paths}
    write_atomic(root / OWNED, ownership_text(command, mine))
