"""No written report holds a placeholder where a number belongs: BENCHMARKS.md as committed and as
rendered from benchmarks/results.json, README.md, and the reports the commands write (the verification,
the passivity report), each checked by ``testing.reports.placeholders``."""

from __future__ import annotations

import json

import pytest
from conftest import ROOT

from flyinghand_sym.testing.reports import placeholders


def test_the_checker_finds_what_it_is_for():
    """Mutation of a report: each kind of placeholder is found; headings, code and LaTeX are not."""
    bad = "| a pull of # N |\nvalue None\nx = nan m\n{value:.3g} s\n"
    assert [p[1] for p in placeholders(bad)] == ["#", "None", "nan", "{value:.3g}"]
    good = "# Title\n## Section 2\n```\nflyinghand run  # a comment\n```\n`#define X`\n$\\dot{V} = M_{ext}$\n#2 run\n"
    assert placeholders(good) == []


@pytest.mark.parametrize("name", ["BENCHMARKS.md", "README.md", "benchmarks/FUZZ.md"])
def test_the_committed_documents_hold_no_placeholder(name):
    assert placeholders((ROOT / name).read_text()) == []


def test_benchmarks_md_is_its_results_rendered_with_no_placeholder(monkeypatch):
    """BENCHMARKS.md is benchmarks/results.json rendered (one measurement), and the rendering leaves none."""
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    import run as bench

    text = bench.render(json.loads((ROOT / "benchmarks" / "results.json").read_text()))
    assert placeholders(text) == []
    assert text == (ROOT / "BENCHMARKS.md").read_text()


@pytest.mark.slow
def test_the_verification_and_the_passivity_report_hold_no_placeholder(tmp_path):
    from flyinghand_sym.cli import main

    assert main(["verify", "--json", str(tmp_path / "v" / "v.json")]) == 0
    assert placeholders((tmp_path / "v" / "v.md").read_text()) == []
