"""House habits: ruff's rules (pyproject.toml) hold over the package, tests, benchmarks and notebooks."""

import subprocess
import sys

from conftest import ROOT


def test_ruff_finds_nothing():
    r = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "flyinghand_sym", "tests", "benchmarks",
                        "scripts", "notebooks"], cwd=ROOT, capture_output=True, text=True)
    assert "No module named ruff" not in r.stderr, "ruff is missing: pip install -e .[test]"
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
