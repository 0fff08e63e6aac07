"""The branch share of tests/branches.py: a property whose examples rarely reach its branch
fails after it, one that reaches it often enough (or ran too few examples to say) passes."""

from __future__ import annotations

import branches
import pytest
from hypothesis import settings


@pytest.fixture
def tally():
    saved = dict(branches.counts), dict(branches.names)
    yield
    branches.counts.clear()
    branches.counts.update(saved[0])
    branches.names.clear()
    branches.names.update(saved[1])


def _run(test: str, hits: int, misses: int, monkeypatch: pytest.MonkeyPatch) -> str | None:
    monkeypatch.setenv("PYTEST_CURRENT_TEST", f"{test} (call)")
    for hit in [True] * hits + [False] * misses:
        branches.reached(hit, "a non-empty front")
    return branches.shortfall(test)


@pytest.fixture(params=[True, False], ids=["exact draws", "random draws"])
def exact(request, monkeypatch) -> bool:
    monkeypatch.setattr(branches, "exact_draws", lambda: request.param)
    return request.param


def test_rarely_reached_is_a_shortfall(tally, monkeypatch, exact) -> None:
    why = _run("tests/x.py::test_rare", 3, 27, monkeypatch)
    assert why is not None
    assert "a non-empty front" in why and "3 of 30 examples (10%)" in why


def test_a_little_below_half_is_a_shortfall_only_for_exact_draws(tally, monkeypatch, exact) -> None:
    # 18 of 40 (45%): one run in three of a property reaching its branch half the time
    why = _run("tests/x.py::test_near", 18, 22, monkeypatch)
    assert (why is not None) == exact
    # 9 of 40: about one run in 3,000 of such a property; a shortfall whatever the draws
    assert _run("tests/x.py::test_far", 9, 31, monkeypatch) is not None


def test_draws_are_exact_under_the_ci_profile_and_not_under_mutmut(monkeypatch) -> None:
    monkeypatch.delenv("MUTANT_UNDER_TEST", raising=False)
    before = settings.get_current_profile_name()
    try:
        for profile, exact in (("ci", True), ("explore", False)):
            settings.load_profile(profile)
            assert branches.exact_draws() == exact
            monkeypatch.setenv("MUTANT_UNDER_TEST", "")
            assert not branches.exact_draws()
            monkeypatch.delenv("MUTANT_UNDER_TEST")
    finally:
        settings.load_profile(before)


def test_half_is_enough(tally, monkeypatch, exact) -> None:
    assert _run("tests/x.py::test_half", 10, 10, monkeypatch) is None
    assert branches.shares()["tests/x.py::test_half"] == 50


def test_too_few_examples_say_nothing(tally, monkeypatch) -> None:
    assert _run("tests/x.py::test_few", 0, branches.LEAST_EXAMPLES - 1, monkeypatch) is None


def test_a_test_that_never_says_has_no_shortfall() -> None:
    assert branches.shortfall("tests/x.py::test_silent") is None


def test_shares_are_recorded_and_tabled(tally, monkeypatch, tmp_path) -> None:
    into = tmp_path / "shares.jsonl"
    _run("tests/x.py::test_most", 3, 1, monkeypatch)
    _run("tests/x.py::test_some", 1, 3, monkeypatch)
    branches.record("tests/x.py::test_most", into)
    branches.record("tests/x.py::test_some", into)
    branches.record("tests/x.py::test_silent", into)  # said nothing: no line
    lines = into.read_text().splitlines()
    assert len(lines) == 2
    text = branches.table(lines)
    assert text.index("test_some") < text.index("test_most")  # lowest first
    assert "  25%" in text and "  75%" in text
    assert text.endswith("2 properties, 25-75% of their examples reach their branch")
    assert branches.table([]) == "no property said which branch it reached"


def test_the_table_of_a_missing_or_foreign_file_is_a_one_line_error(tmp_path) -> None:
    import subprocess
    import sys
    from pathlib import Path

    script = Path(branches.__file__)
    foreign = tmp_path / "other.jsonl"
    foreign.write_text('{"x": 1}\n')
    for path, says in ((tmp_path / "none.jsonl", "No such file"), (foreign, "not a BRANCH_SHARES")):
        done = subprocess.run([sys.executable, script, path], capture_output=True, text=True)
        assert done.returncode == 1 and done.stdout == ""
        assert done.stderr.count("\n") == 1 and says in done.stderr and str(path) in done.stderr
