"""Every scalar parameter at extreme values through every command: no traceback, ever.

After `bash scripts/setup.sh`, run `python benchmarks/fuzz_params.py` (``--help`` for the options).

For each scalar key of ``data/default.toml`` and each factor (default 1e-6 and 1e6), a parameter file
with that one key scaled (an integer key rounded, at least 0) goes through the commands in a fresh
process each (``python -m flyinghand_sym.cli``): ``simulate`` (the default mission), ``verify`` (with
``--report``, the passivity check report's rendering too), ``generate``, ``derive`` and ``arduino``. A
run is *clean* when it exits 0, 1 (a check failed), 2 (bad input), 3 (toolchain), 4 (the mission
diverged) or 5 (the mission missed its goal) with no traceback on stderr; anything else (a traceback, a
signal, a hang past the time limit) is a *failure*, listed with its last stderr line. The results go to
``benchmarks/fuzz_results.json`` (written atomically) and a table on stdout; the exit status is 1 when
any run failed. The CI test ``tests/test_hostile_values.py`` runs the same sets through the pre-flight
checks of every command and a sample of them through the commands themselves.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from flyinghand_sym.fileio import write_atomic
from flyinghand_sym.params import scalar_keys, scaled_params_text

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = {
    "simulate": ["simulate", "--out", "sim", "--quiet"],
    "verify": ["verify", "--json", "v.json", "--report", "rep"],   # verify and the report's rendering
    "generate": ["generate", "--out", "gen", "--no-cache"],
    "derive": ["derive", "--out", "der", "--no-cache"],
    "arduino": ["arduino", "--json", "a.json"],
}
CLEAN_EXITS = (0, 1, 2, 3, 4, 5)  # 4: a mission that diverged, 5: one that missed its goal, said in one line


def run_one(key: str, factor: float, commands: list[str], timeout: float) -> list[dict]:
    """The commands on the default parameters with ``key`` scaled by ``factor``, each in a fresh process."""
    out = []
    with tempfile.TemporaryDirectory(prefix="fh_fuzz_") as tmp:
        params = Path(tmp) / "p.toml"
        params.write_text(scaled_params_text(key, factor))
        for name in commands:
            t0 = time.perf_counter()
            try:
                r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", *COMMANDS[name], "--params",
                                    str(params)],
                                   cwd=tmp, capture_output=True, text=True, timeout=timeout, check=False)
                code, err = r.returncode, r.stderr
            except subprocess.TimeoutExpired as e:
                raw = e.stderr or b""
                code, err = None, raw.decode(errors="replace") if isinstance(raw, bytes) else raw
            lines = [ln for ln in err.strip().splitlines() if ln.strip()]
            last = lines[-1] if lines else ""
            clean = code in CLEAN_EXITS and "Traceback (most recent call last)" not in err
            out.append({"key": key, "factor": factor, "command": name, "exit": code, "clean": clean,
                        "seconds": round(time.perf_counter() - t0, 1), "last_line": last[:300]})
    return out


def markdown(doc: dict) -> str:
    """BENCHMARKS.md's section on a sweep: what ran, the exits per command, every failure."""
    rows = doc["rows"]
    commands = sorted({r["command"] for r in rows})
    sets = {(r["key"], r["factor"]) for r in rows}
    keys = {r["key"] for r in rows}
    exits: dict = {}
    for r in rows:
        exits.setdefault(r["command"], {}).setdefault(r["exit"], 0)
        exits[r["command"]][r["exit"]] += 1
    names = {0: "0 (ran)", 1: "1 (a check failed)", 2: "2 (refused in one line)", 3: "3 (toolchain)",
             4: "4 (the mission diverged, said in one line)",
             5: "5 (the mission missed its goal, said in one line)"}
    lines = ["| command | sets | exits | failures (traceback, signal, hang) | median s |", "|---|---|---|---|---|"]
    for c in commands:
        rc = [r for r in rows if r["command"] == c]
        ex = ", ".join(f"{names.get(k, str(k))}: {n}" for k, n in sorted(exits[c].items(), key=lambda x: str(x[0])))
        secs = sorted(r["seconds"] for r in rc)
        lines.append(f"| `{c}` | {len(rc)} | {ex} | {sum(not r['clean'] for r in rc)} | {secs[len(secs) // 2]:.1f} |")
    bad = [r for r in rows if not r["clean"]]
    tail = "\n".join(f"- `{r['key']}` x{r['factor']:g} `{r['command']}`: exit {r['exit']}: {r['last_line']}"
                     for r in bad)
    return (f"Every scalar key of `default.toml` ({len(keys)} keys) at "
            f"{' and '.join(f'{f:g}x' for f in doc['factors'])} "
            f"its default ({len(sets)} parameter sets), each command in a fresh process (`python "
            f"benchmarks/fuzz_params.py`, {doc['date']}, {doc['machine']}; raw rows in "
            "`benchmarks/fuzz_results.json`). A run is clean when it exits 0-4 with no traceback.\n\n"
            + "\n".join(lines) + "\n\n" + (f"Failures:\n\n{tail}\n" if bad else "No failures.\n")
            + (f"\n{doc['note']}\n" if doc.get("note") else ""))


def fuzz_document(doc: dict) -> str:
    """``benchmarks/FUZZ.md``: the sweep on its own (it takes hours, so it is not part of ``benchmarks/run.py``).

    Parameters
    ----------
    doc : dict
        ``benchmarks/fuzz_results.json``.

    Returns
    -------
    str
        Markdown.
    """
    return ("# Extreme values: every scalar parameter at 1e-6x and 1e6x through the commands\n\n"
            f"*Measured on {doc['date']} on {doc['machine']}.*\n\n" + markdown(doc))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--factors", type=float, nargs="+", default=[1e-6, 1e6])
    ap.add_argument("--commands", nargs="+", default=list(COMMANDS), choices=list(COMMANDS))
    ap.add_argument("--keys", nargs="*", help="only these keys (default: every scalar key)")
    ap.add_argument("--jobs", type=int, default=max(1, (os.cpu_count() or 1)))
    ap.add_argument("--timeout", type=float, default=300.0, help="s per command")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "fuzz_results.json"))
    ap.add_argument("--resume", action="store_true",
                    help="keep the runs already in --out and make only the missing ones (a sweep takes hours)")
    a = ap.parse_args(argv)
    keys = a.keys or scalar_keys()
    sets = [(k, f) for k in keys for f in a.factors]
    out = Path(a.out)
    rows: list = []
    if a.resume and out.exists():
        rows = json.loads(out.read_text())["rows"]
    done = {(r["key"], r["factor"], r["command"]) for r in rows}
    todo = [(k, f, [c for c in a.commands if (k, f, c) not in done]) for k, f in sets]
    todo = [(k, f, cs) for k, f, cs in todo if cs]
    print(f"{len(sets)} parameter sets x {len(a.commands)} commands on {a.jobs} processes; {len(todo)} sets to run",
          flush=True)
    t0 = time.perf_counter()

    def save() -> dict:
        ordered = sorted(rows, key=lambda r: (r["key"], r["factor"], r["command"]))
        doc = {"date": datetime.date.today().isoformat(), "machine": f"{platform.processor() or platform.machine()}, "
               f"{os.cpu_count()} cores, Python {platform.python_version()}", "factors": a.factors,
               "commands": sorted({r["command"] for r in rows}), "sets": len({(r["key"], r["factor"]) for r in rows}),
               "runs": len(rows), "failures": sum(not r["clean"] for r in rows),
               "wall_s_this_run": round(time.perf_counter() - t0, 1), "rows": ordered}
        write_atomic(out, json.dumps(doc, indent=1) + "\n")    # after every set: a stopped sweep keeps its runs
        return doc

    with cf.ThreadPoolExecutor(a.jobs) as ex:
        futs = [ex.submit(run_one, k, f, cs, a.timeout) for k, f, cs in todo]
        for i, fu in enumerate(cf.as_completed(futs), 1):
            res = fu.result()
            rows += res
            save()
            bad = [r for r in res if not r["clean"]]
            tag = "FAIL " + ", ".join(f"{r['command']}: {r['last_line'][:120]}" for r in bad) if bad else "clean"
            print(f"[{i}/{len(todo)}] {res[0]['key']} x{res[0]['factor']:g}: {tag}", flush=True)
    doc = save()
    write_atomic(ROOT / "benchmarks" / "FUZZ.md", fuzz_document(doc))
    failures = [r for r in doc["rows"] if not r["clean"]]
    by_exit: dict = {}
    for r in rows:
        by_exit.setdefault((r["command"], r["exit"]), 0)
        by_exit[(r["command"], r["exit"])] += 1
    print("command  exit  runs")
    for (c, e), n in sorted(by_exit.items(), key=lambda x: (x[0][0], str(x[0][1]))):
        print(f"{c:9s} {e!s:5s} {n}")
    print(f"{len(failures)} failures of {len(rows)} runs ({doc['wall_s_this_run']} s this run); wrote {a.out}")
    for r in failures:
        print(f"  {r['key']} x{r['factor']:g} {r['command']}: exit {r['exit']}: {r['last_line']}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
