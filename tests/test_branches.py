"""The branch share of tests/branches.py: a property whose examples rarely reach its branch
fails after it, one that reaches it often enough (or ran too few examples to say) passes."""

from __future__ import annotations

import branches
import pytest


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


def test_rarely_reached_is_a_shortfall(tally, monkeypatch) -> None:
    why = _run("tests/x.py::test_rare", 3, 17, monkeypatch)
    assert why is not None
    assert "a non-empty front" in why and "3 of 20 examples (15%)" in why


def test_half_is_enough(tally, monkeypatch) -> None:
    assert _run("tests/x.py::test_half", 10, 10, monkeypatch) is None
    assert branches.shares()["tests/x.py::test_half"] == 50


def test_too_few_examples_say_nothing(tally, monkeypatch) -> None:
    assert _run("tests/x.py::test_few", 0, branches.LEAST_EXAMPLES - 1, monkeypatch) is None


def test_a_test_that_never_says_has_no_shortfall() -> None:
    assert branches.shortfall("tests/x.py::test_silent") is None
