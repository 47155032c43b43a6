"""Verification results as JSON (machine-checked) and a Markdown report with plots (people read)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .. import __version__
from ..fileio import write_atomic
from ..params import Params
from .figures import loop_plots  # noqa: F401  (re-exported: tuning, the notebooks)


def jsonable(x):
    """NumPy / complex values to JSON: complex as [re, im], arrays as lists, floats as floats.

    Parameters
    ----------
    x : object
        A result (mappings, sequences, arrays, numbers).

    Returns
    -------
    object
        Plain JSON values (a non-finite float as its string).
    """
    if isinstance(x, Mapping):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [jsonable(v) for v in x.tolist()]
    if isinstance(x, (complex, np.complexfloating)):
        return [float(np.real(x)), float(np.imag(x))]
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if np.isfinite(v) else str(v)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def results_document(params: Params, subsystems: dict, manifest_hash: str | None) -> dict:
    """The verification JSON: generator, parameters and their digest, the manifest it belongs to, the overall
    verdict and every subsystem's results.

    Parameters
    ----------
    params : Params
        The parameter set.
    subsystems : dict
        ``verify_all``'s result.
    manifest_hash : str or None
        The input hash of ``generated/MANIFEST.json``.

    Returns
    -------
    dict
        The document (the documented ``verify --json`` keys).
    """
    return {
        "generator": f"flyinghand_sym {__version__} (flyinghand verify)",
        "params": params.source,
        "params_digest": params.digest(),
        "generated_manifest_input_hash": manifest_hash,
        "verdict": "pass" if all(s["verdict"] == "pass" for s in subsystems.values()) else "fail",
        "subsystems": jsonable(subsystems),
    }


def write_verification(params: Params, subsystems: dict, json_path: Path, manifest_hash: str | None,
                       figures_at: Path | None = None) -> list[Path]:
    """Write the JSON to ``json_path`` and ``<stem>.md`` + PNGs next to it. Returns the written paths.
    With ``figures_at`` (the passivity check report's folder, written first: ``write_report``) the Markdown
    shows the report's plots, which are the same, and no PNG is written twice.

    Parameters
    ----------
    params : Params
        The parameter set.
    subsystems : dict
        ``verify_all``'s result.
    json_path : Path
        The JSON file.
    manifest_hash : str or None
        The manifest's input hash.
    figures_at : Path, optional
        A folder that already holds these plots by the same names (the report's).

    Returns
    -------
    list of Path
        The files written.
    """
    import os

    doc = results_document(params, subsystems, manifest_hash)
    json_path = Path(json_path)
    stem = json_path.with_suffix("")
    from .document import build_document, to_markdown

    report = build_document(params, subsystems, manifest_hash, "verification report")
    prefix = stem.name + "_"
    plots = report.figures
    if figures_at is not None and all((Path(figures_at) / name).is_file() for name in plots):
        rel = Path(os.path.relpath(Path(figures_at).resolve(), json_path.parent.resolve())).as_posix()
        prefix, plots = f"{rel}/", {}
    text = to_markdown(report, prefix)
    written = []
    for name, data in plots.items():
        p = json_path.parent / f"{prefix}{name}"
        write_atomic(p, data)
        written.append(p)
    write_atomic(stem.with_suffix(".md"), text)
    write_atomic(json_path, json.dumps(doc, indent=2, sort_keys=True) + "\n")
    return written + [stem.with_suffix(".md"), json_path]


def write_report(params: Params, subsystems: dict, out: Path, manifest_hash: str | None,
                 trajectory: dict | None = None) -> list[Path]:
    """The passivity check report in ``out``: report.html (self-contained), report.md with its PNGs and
    report.json (the verification results it was made from). Returns the written paths.

    Parameters
    ----------
    params : Params
        The parameter set.
    subsystems : dict
        ``verify_all``'s result.
    out : Path
        The folder.
    manifest_hash : str or None
        The manifest's input hash.
    trajectory : dict, optional
        The mission's storage check along its trajectory (``document.build_document``).

    Returns
    -------
    list of Path
        The files written.
    """
    from .document import build_document, to_html, to_markdown

    out = Path(out)
    doc = results_document(params, subsystems, manifest_hash)
    report = build_document(params, subsystems, manifest_hash, trajectory=trajectory)
    files = {"report.html": to_html(report), "report.md": to_markdown(report),
             "report.json": json.dumps(doc, indent=2, sort_keys=True) + "\n", **report.figures}
    written = []
    for name, data in files.items():
        write_atomic(out / name, data)
        written.append(out / name)
    return written
