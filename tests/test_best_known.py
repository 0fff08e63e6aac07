"""Best-known fronts (runner/files/best_known.py): merged after every run of a problem, read back as
the reference the next run is scored against, never written over when not ours."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
from rich.console import Console

from kanoa.model import ProblemError
from kanoa.pareto import dominates, non_dominated
from runner.execute import run_sweep
from runner.files.best_known import SIGNATURE, front_path, merge_front, read_best_known
from runner.record import read_run
from runner.sweep import expand, load_sweep

ROOT = Path(__file__).resolve().parent.parent
HOSPITAL = ROOT / "sweeps" / "problems" / "hospital.mydsl"


def movers_sweep(tmp_path: Path, seeds: str) -> list:
    sweep = tmp_path / "known.yaml"
    sweep.write_text(
        f"name: known\nproblem: {HOSPITAL}\n"
        "search: {strategy: direct, population: 6, generations: 3}\n"
        f"seeds: {seeds}\nreference: best-known\n"
        "variants:\n  - name: movers\n    mission: [m1, m2]\n    robots: [r1, r2]\n"
    )
    return expand(load_sweep(sweep))


def test_runs_of_a_problem_merge_into_its_best_known_front(tmp_path: Path) -> None:
    store = tmp_path / "best-known"
    quiet = Console(file=io.StringIO())
    first = movers_sweep(tmp_path, "[1]")
    run_sweep(first, "known", tmp_path / "a", console=quiet, best_known=store)
    (path,) = store.iterdir()
    assert path == front_path(first[0].problem, "kanoa", store)
    points, runs = read_best_known(path)
    assert runs == 1 and points
    assert path.read_text().splitlines()[0].startswith(f"{SIGNATURE} of problem ")
    q = read_run(tmp_path / "a" / "movers-s1.mcap")["/front"][0]["quality"]
    assert q["reference"] == "best-known" and q["hypervolume_ratio"] == pytest.approx(1.0)
    # two more seeds: scored against the front recorded so far, and merged
    run_sweep(
        movers_sweep(tmp_path, "[2, 3]"), "known", tmp_path / "b", console=quiet, best_known=store
    )
    merged, runs = read_best_known(path)
    assert runs == 3 and merged == non_dominated(merged)
    # every point found first is still there or beaten by one found later
    assert all(p in merged or any(dominates(q, p) for q in merged) for p in points)
    generations = read_run(tmp_path / "b" / "movers-s2.mcap")["/generation"]
    assert all("quality" in g for g in generations)  # a reference from the first generation on


def test_a_file_that_is_not_ours_is_never_written_over(tmp_path: Path) -> None:
    store = tmp_path / "best-known"
    variants = movers_sweep(tmp_path, "[1]")
    path = front_path(variants[0].problem, "kanoa", store)
    store.mkdir()
    path.write_text("failure_probability,idle,travel\n0.5,1,1\n")
    before = path.read_bytes()
    with pytest.raises(ProblemError, match="is not a kanoa best-known front"):
        run_sweep(
            variants, "known", tmp_path / "a", console=Console(file=io.StringIO()), best_known=store
        )
    assert path.read_bytes() == before and not (tmp_path / "a").exists()
    with pytest.raises(ProblemError):
        merge_front(path, [(0.1, 1.0, 1.0)], "movers", "kanoa")
    assert path.read_bytes() == before
