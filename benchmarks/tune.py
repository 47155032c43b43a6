"""How long a user waits for ``flyinghand tune``, beside one ``flyinghand verify`` on the same plant.

After `bash scripts/setup.sh`, run `python benchmarks/tune.py` (``--runs N`` for the repeats, default 3).

Four plants: the defaults, the heavier object with 10 % longer arms (home moved as the refusal says), a 4x
softer and a 2x stiffer contact; and the earlier failing gains on the defaults (where the search moves).
For each, in fresh processes from a temporary folder: ``flyinghand tune --out tuned.toml`` (the search and
the final verification, ``tuning.write_gains``'s gate), then ``flyinghand verify`` on the plant with the
tuned gains and ``flyinghand simulate`` (the default mission: exit 0 means it reached its goal), each
``--runs`` times, the median quoted; the tune/verify ratio is taken run by run. The results go to
``benchmarks/tune_results.json`` (atomically) and a Markdown section on stdout for BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from flyinghand_sym.fileio import write_atomic

ROOT = Path(__file__).resolve().parents[1]
PLANTS = {
    "defaults": "",
    "heavier object (0.075 kg), arms +10 %": "[payload]\nobject_mass = 0.075\n[manipulator]\nupper_arm = 0.11\n"
                                             "forearm = 0.165\nhome = [0.0, 0.0, 0.125]\n",
    "softer contact (5e4 N/m^1.5)": "[contact]\nstiffness = 5.0e4\n",
    "stiffer contact (4e5 N/m^1.5)": "[contact]\nstiffness = 4.0e5\n",
    "the earlier gains (20 / 0.7, 30 / 0.9)": "[gains.manipulator]\nnatural_frequency = 20.0\ndamping_ratio = 0.7\n"
                                              "[gains.gripper]\nnatural_frequency = 30.0\ndamping_ratio = 0.9\n",
}


def _run(args: list[str], cwd: Path) -> tuple[int, float, str]:
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", *args], cwd=cwd, capture_output=True, text=True,
                       check=False)
    return r.returncode, time.perf_counter() - t0, r.stdout + r.stderr


def bench_plant(text: str, runs: int) -> dict:
    """tune, verify and simulate on one plant, ``runs`` times each in fresh processes."""
    with tempfile.TemporaryDirectory(prefix="fh_tune_") as tmp:
        d = Path(tmp)
        (d / "plant.toml").write_text(text)
        rows = []
        for _ in range(runs):
            (d / "tuned.toml").unlink(missing_ok=True)
            code_t, t_tune, out = _run(["tune", "--params", "plant.toml", "--out", "tuned.toml", "--json",
                                        "tune.json", "--quiet"], d)
            res = json.loads((d / "tune.json").read_text())
            code_v, t_verify, _ = _run(["verify", "--params", "plant.toml", "--params", "tuned.toml", "--json",
                                        "v.json"], d)
            rows.append({"tune_exit": code_t, "tune_s": t_tune, "search_s": res["seconds"],
                         "iterations": res["iterations"], "evaluations": res["evaluations"],
                         "verify_exit": code_v, "verify_s": t_verify, "ratio": t_tune / t_verify})
        code_s, t_sim, sim_out = _run(["simulate", "--params", "plant.toml", "--params", "tuned.toml", "--out", "sim",
                                       "--quiet"], d)
        line = next((x for x in sim_out.splitlines() if "dock at" in x), sim_out.strip().splitlines()[-1])
        return {"runs": rows, "gains": res["gains"], "binding": res["binding"], "simulate_exit": code_s,
                "simulate_line": line.replace("[flyinghand] ", "")}


def section(results: dict, meta: dict) -> str:
    """BENCHMARKS.md's section on tune."""
    out = ["## Synthesis: `flyinghand tune` beside one `flyinghand verify`", "",
           f"Measured with `benchmarks/tune.py`'s plants (also run by `benchmarks/run.py`) on {meta['date']} "
           f"({meta['machine']}, {meta['cores']} cores, Python {meta['python']}), each command a fresh process, "
           f"{meta['runs']} runs, the median; raw rows in `benchmarks/results.json` (`benchmarks/tune_results.json` "
           "when run alone). `tune` is the search (SLSQP on the verification's own checks) and the "
           "final verification of the plant with the gains found (the whole of `verify` and the pre-flight "
           "checks), before the file is written; `verify` is then run on the plant with that file, and the "
           "mission flown with it.", "",
           "| plant | tune (s) | of which the search (s) | iterations | verify (s) | tune / verify | verify | "
           "mission | the binding requirement |", "|---|---|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        rows = r["runs"]
        med = {k: statistics.median(x[k] for x in rows) for k in ("tune_s", "search_s", "verify_s", "ratio")}
        b = r["binding"]
        ok_v = "passes" if all(x["verify_exit"] == 0 for x in rows) else "FAILS"
        ok_s = "goal reached" if r["simulate_exit"] == 0 else f"exit {r['simulate_exit']}"
        out.append(f"| {name} | {med['tune_s']:.1f} | {med['search_s']:.1f} | {rows[0]['iterations']} | "
                   f"{med['verify_s']:.1f} | {med['ratio']:.2f}x | {ok_v} | {ok_s} | {b['loop']} {b['name']} "
                   f"({b['margin']:+.1%}) |")
    out += ["", "The gains found, and the mission flown with them:", ""]
    for name, r in results.items():
        g = ", ".join(f"{k} {v['natural_frequency_rad_s']:g} rad/s z {v['damping_ratio']:g}"
                      for k, v in r["gains"].items())
        out.append(f"- {name}: {g}; {r['simulate_line']}")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="repeats of tune and verify per plant (default 3)")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error("--runs must be at least 1")
    results = {}
    for name, text in PLANTS.items():
        print(f"[tune benchmark] {name}", file=sys.stderr, flush=True)
        results[name] = bench_plant(text, args.runs)
    info = Path("/proc/cpuinfo").read_text().splitlines() if Path("/proc/cpuinfo").exists() else []
    cpu = next((ln.split(":", 1)[1].strip() for ln in info if ln.startswith("model name")), platform.machine())
    meta = {"date": datetime.date.today().isoformat(), "machine": cpu,
            "cores": __import__("os").cpu_count(), "python": platform.python_version(), "runs": args.runs}
    write_atomic(ROOT / "benchmarks" / "tune_results.json", json.dumps({"meta": meta, "plants": results}, indent=2)
                 + "\n")
    print(section(results, meta))
    return 0 if all(r["simulate_exit"] == 0 and all(x["tune_exit"] == 0 and x["verify_exit"] == 0 for x in r["runs"])
                    for r in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
