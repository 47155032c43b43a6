import subprocess
import sys

from flyinghand_sym.derive.latex import derivation_files

from conftest import ROOT


def test_derivations_are_current_and_check_detects_drift(tmp_path):
    files = derivation_files()
    for rel, text in files.items():
        assert (ROOT / "derivations" / rel).read_text() == text, f"derivations/{rel} stale: run flyinghand derive"
    out = tmp_path / "d"
    cmd = [sys.executable, "-m", "flyinghand_sym.cli", "derive", "--out", str(out)]
    subprocess.run(cmd, check=True, capture_output=True)
    assert subprocess.run(cmd + ["--check"], capture_output=True).returncode == 0
    (out / "delta.md").write_text((out / "delta.md").read_text() + "edit\n")
    r = subprocess.run(cmd + ["--check"], capture_output=True, text=True)
    assert r.returncode == 1 and "delta.md (1 lines differ)" in r.stderr


def test_delta_record_names_the_paper_typo_with_numbers():
    text = derivation_files()["delta.md"]
    assert "Paper difference (2)" in text
    assert "p \\times f = (0, 0.12, 0)" in text and "f \\times p = (0, -0.12, 0)" in text
    for tag in ("\\tag{2.ik}", "\\tag{2.fk}", "\\tag{7.J}", "\\tag{7}", "\\tag{10}", "\\tag{9, 13}"):
        assert tag in text, tag
    assert "SymPy: } true" in text and "residual\nzero: True" in text


def test_quadrotor_record_names_the_moment_typo_with_numbers():
    import numpy as np

    from flyinghand_sym.models import quadrotor as qm

    text = derivation_files()["quadrotor.md"]
    assert "Paper difference (1)" in text and "R_b^i (R_m^b f_{man}^m \\times p_m^b)" in text
    R_m_b = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    ours = qm.derived_moment_term(R_m_b, np.array([1.0, -2.0, 3.0]), np.array([0.12, 0.0, 0.04]))
    assert "derived $p_m^b \\times R_m^b f$ = (" + ", ".join(f"{y:.4g}" for y in ours) + ") N m" in text
    assert "\t" not in text and "\b" not in text
