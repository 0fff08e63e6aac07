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
    sources(tmp_path, "kanoa/a.py", "runner/commands/b.py")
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


def sources(root: Path, *paths: str) -> None:
    """The project's modules that mutmut's result files are of (a file's results count only
    while its module exists)."""
    for path in paths:
        (root / path).parent.mkdir(parents=True, exist_ok=True)
        (root / path).write_text("x = 1\n")


def meta_files(mutants: Path, codes: dict[str, int | None]) -> None:
    """mutmut's result file of one kanoa module and one runner module."""
    sources(mutants.parent, "kanoa/a.py", "runner/record/b.py")
    for area, path in (("kanoa", "kanoa/a.py.meta"), ("runner", "runner/record/b.py.meta")):
        (mutants / path).parent.mkdir(parents=True, exist_ok=True)
        mine = {n: c for n, c in codes.items() if n.startswith(area)}
        (mutants / path).write_text(json.dumps({"exit_code_by_key": mine}))


def test_a_sample_is_drawn_per_area_the_same_whatever_the_results(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    mutants = tmp_path / "mutants"
    names = [f"kanoa.a.x_f__mutmut_{i}" for i in range(50)]
    names += [f"runner.record.b.x_g__mutmut_{i}" for i in range(3)]
    monkeypatch.setattr(mutation_score, "MUTANTS", mutants)
    drawn = []
    for code in (None, 1):  # before any run, and after all were killed
        meta_files(mutants, dict.fromkeys(names, code))
        assert mutation_score.main(["--draw", "10"]) == 0
        drawn.append(capsys.readouterr().out.split())
    assert drawn[0] == drawn[1]
    assert len([n for n in drawn[0] if n.startswith("kanoa")]) == 10
    assert len({n for n in drawn[0] if n.startswith("runner")}) == 3  # all there are
    # another size draws another sample, not a prefix of an ordering by name
    assert mutation_score.main(["--draw", "20"]) == 0
    assert capsys.readouterr().out.split() != sorted(names)[:20]
    # a code change that adds mutants to a function moves only the sample's edge
    meta_files(mutants, dict.fromkeys([*names, *(f"kanoa.a.x_h__mutmut_{i}" for i in range(5))]))
    assert mutation_score.main(["--draw", "10"]) == 0
    again = capsys.readouterr().out.split()
    kept = {n for n in drawn[0] if n.startswith("kanoa")} & set(again)
    assert len(kept) >= 10 - 5


def test_a_sample_is_scored_alone_with_its_interval(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    mutants = tmp_path / "mutants"
    names = [f"kanoa.a.x_f__mutmut_{i}" for i in range(40)]
    monkeypatch.setattr(mutation_score, "MUTANTS", mutants)
    meta_files(mutants, dict.fromkeys(names))
    assert mutation_score.main(["--draw", "10"]) == 0
    drawn = capsys.readouterr().out.split()
    # the drawn ones ran: 9 killed, 1 survived; the others survived too but are not counted
    codes = {n: (1 if n in drawn else 0) for n in names}
    codes[drawn[0]] = 0
    meta_files(mutants, codes)
    monkeypatch.setattr(mutation_score, "EQUIVALENT", tmp_path / "none.txt")
    assert mutation_score.main(["--sample", "10"]) == 0
    out = capsys.readouterr().out.splitlines()
    low, high = mutation_score.interval(9, 10)
    assert out[0] == (
        "kanoa: score 90.0% of 10 run (aim 90%): 9 killed, 0 equivalent, 1 left "
        f"(1 survived, 0 no tests, 0 suspicious); 0 not run yet (95% interval "
        f"{low:.1%}-{high:.1%})"
    )
    assert out[1] == f"  left: {drawn[0]} (survived)"
    assert 0.59 < low < 0.6 and 0.98 < high < 0.99  # Wilson's, not the normal approximation's


def test_a_sample_of_no_mutants_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    meta_files(tmp_path / "mutants", {"kanoa.a.x_f__mutmut_1": None})
    monkeypatch.setattr(mutation_score, "MUTANTS", tmp_path / "mutants")
    assert mutation_score.main(["--sample", "0"]) == 2
    assert "at least one mutant" in capsys.readouterr().err


def test_the_results_of_a_module_moved_away_do_not_count(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """After a module moves (kanoa/a.py to kanoa/part/a.py), mutmut keeps the old file's
    results beside the new one's: only those of modules that exist are the code's."""
    mutants = tmp_path / "mutants"
    meta_files(mutants, {"kanoa.a.x_f__mutmut_1": 0, "runner.record.b.x_g__mutmut_1": 1})
    monkeypatch.setattr(mutation_score, "MUTANTS", mutants)
    assert mutation_score.results()["kanoa"] == [("kanoa.a.x_f__mutmut_1", "survived")]
    (tmp_path / "kanoa" / "a.py").unlink()
    assert mutation_score.results() == {
        "kanoa": [],
        "runner": [("runner.record.b.x_g__mutmut_1", "killed")],
    }
