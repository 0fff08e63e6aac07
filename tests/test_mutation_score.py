"""`make mutants`' score (tests/mutation_score.py) from mutmut's result files."""

from __future__ import annotations

import json
from pathlib import Path

import mutation_score
import pytest


def test_the_score_counts_killed_and_justified_over_what_ran(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    mutants = tmp_path / "mutants"
    (mutants / "kanoa").mkdir(parents=True)
    (mutants / "runner" / "commands").mkdir(parents=True)
    codes = {  # killed, killed, timeout, survived (justified), survived, no tests, not run
        "kanoa.a.x_f__mutmut_1": 1,
        "kanoa.a.x_f__mutmut_2": 1,
        "kanoa.a.x_f__mutmut_3": 36,
        "kanoa.a.x_g__mutmut_1": 0,
        "kanoa.a.x_g__mutmut_2": 0,
        "kanoa.a.x_h__mutmut_1": 33,
        "kanoa.a.x_h__mutmut_2": None,
    }
    (mutants / "kanoa" / "a.py.meta").write_text(json.dumps({"exit_code_by_key": codes}))
    # outside every area: not counted
    (mutants / "runner" / "commands" / "b.py.meta").write_text(
        json.dumps({"exit_code_by_key": {"runner.commands.b.x_f__mutmut_1": 0}})
    )
    equivalent = tmp_path / "equivalent.txt"
    equivalent.write_text("# why\nkanoa.a.x_g__mutmut_1: no test can tell\n")
    monkeypatch.setattr(mutation_score, "MUTANTS", mutants)
    monkeypatch.setattr(mutation_score, "EQUIVALENT", equivalent)
    assert mutation_score.main([]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == (
        "kanoa: score 66.7% of 6 run (aim 90%): 3 killed, 1 equivalent, 2 left "
        "(1 survived, 1 no tests, 0 suspicious); 1 not run yet"
    )
    assert out[1:3] == ["     1 left in kanoa.a.x_g", "     1 left in kanoa.a.x_h"]
    assert out[3].startswith("runner: score 0.0% of 0 run")


def test_no_results_yet_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(mutation_score, "MUTANTS", tmp_path / "none")
    assert mutation_score.main([]) == 2
    assert capsys.readouterr().err.count("\n") == 1
