"""kanoa.pipeline.solving: one solve for `kanoa solve` and the sweeps' variants, so a setting means
the same from the command line and from a sweep file."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from cli_run import kanoa

from kanoa.language import parse
from kanoa.model import ProblemError
from kanoa.pipeline import SettingError, SolveSettings, solve
from kanoa.search import Settings
from runner.record import read_recording
from runner.sweep import expand, load_sweep

PROBLEMS = Path(__file__).resolve().parent.parent / "sweeps" / "problems"


def two_patients(time_available: int = 100) -> str:
    """The hospital's cleaners and two of its patients: small enough to enumerate."""
    text = (PROBLEMS / "hospital.mydsl").read_text()
    for line in (
        '    m1: atomic task move at room1     ("move the bed in storage")\n',
        '    m2: atomic task move at room6     ("move the trolley in the supply room")\n',
        "    m5: compound task patient at room4\n",
        "    m6: compound task patient at room5\n",
    ):
        assert line in text
        text = text.replace(line, "")
    return text.replace("time available: 100", f"time available: {time_available}")


def command_front(folder: Path) -> list[tuple[float, float, float]]:
    rows = csv.DictReader((folder / "pareto.csv").open())
    return [(float(r["failure_probability"]), float(r["idle"]), float(r["travel"])) for r in rows]


def recorded_front(path: Path) -> list[tuple[float, float, float]]:
    points = read_recording(path)["/front"][0]["points"]
    return [
        (p["objectives"]["failure_probability"], p["objectives"]["idle"], p["objectives"]["travel"])
        for p in points
    ]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("options", "search", "time_available"),
    [
        (["--strategy", "exhaustive"], "{strategy: exhaustive}", 100),
        (
            ["--population", "8", "--generations", "3", "--relax"],
            "{population: 8, generations: 3, relax: true}",
            8,
        ),
        (
            ["--population", "8", "--generations", "3", "--relax", "drop-critical"],
            "{population: 8, generations: 3, relax: drop-critical}",
            8,
        ),
    ],
    ids=["exhaustive", "relax", "relax-drop-critical"],
)
def test_a_sweep_variant_solves_as_the_command_does(
    tmp_path: Path, options: list[str], search: str, time_available: int
) -> None:
    problem = tmp_path / "patients.mydsl"
    problem.write_text(two_patients(time_available))
    done = kanoa("solve", str(problem), *options, "--out", str(tmp_path / "solved"))
    assert done.returncode == 0, done.stderr
    (tmp_path / "s.yaml").write_text(
        f"name: s\nproblem: {problem}\nseeds: [1]\nsearch: {search}\n"
        "variants:\n  - name: patients\n"
    )
    swept = kanoa("sweep", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "swept"))
    assert swept.returncode == 0, swept.stderr
    found = command_front(tmp_path / "solved")
    assert found and recorded_front(tmp_path / "swept" / "patients-s1.mcap") == found
    if "--relax" in options:
        assert "relaxed: time available 8 -> " in done.stdout
        run = read_recording(tmp_path / "swept" / "patients-s1.mcap")
        (relaxation,) = run["/relaxation"]
        assert relaxation["changes"][0]["from"] == 8


def test_the_roadmap_seed_is_one_setting_of_the_command_the_sweep_and_the_solve(
    tmp_path: Path,
) -> None:
    """`search: roadmap_seed` in a sweep, --roadmap-seed on the command line: OMPL's seed,
    refused out of its range by both, and what kanoa.pipeline.solving.solve hands the roadmap."""
    problem = parse(two_patients(), "patients")
    with pytest.raises(ValueError, match=r"seed must be in 1\.\.2\*\*32-1, got 0"):
        solve(problem, SolveSettings(roadmap_seed=0))
    (tmp_path / "p.mydsl").write_text(two_patients())
    for seed, ok in ((7, True), (0, False), (2**32, False)):
        (tmp_path / "s.yaml").write_text(
            f"name: s\nproblem: p.mydsl\nsearch: {{roadmap_seed: {seed}}}\n"
        )
        if ok:
            (variant,) = expand(load_sweep(tmp_path / "s.yaml"))
            assert variant.solve_settings.roadmap_seed == seed
            assert variant.params["search"]["roadmap_seed"] == seed  # part of the resume key
        else:
            with pytest.raises(
                ProblemError,
                match=r"s.yaml:3:24: 'roadmap_seed' in search must be in 1\.\.4294967295",
            ):
                load_sweep(tmp_path / "s.yaml")
        done = kanoa("check", str(tmp_path / "p.mydsl"), "--roadmap-seed", str(seed))
        assert (done.returncode == 0) == ok, done.stderr
        if not ok:
            assert done.stderr.count("\n") == 1 and "--roadmap-seed" in done.stderr


def test_a_setting_error_names_the_setting_as_its_reader_spells_it() -> None:
    problem = parse(two_patients(), "patients")
    settings = SolveSettings(Settings(strategy="exhaustive"), max_candidates=10)
    with pytest.raises(SettingError) as caught:
        solve(problem, settings)
    e = caught.value
    assert (e.setting, e.value, e.remedy) == ("strategy", "exhaustive", "max_candidates")
    assert str(e).startswith("strategy exhaustive: ")
    assert str(e).endswith(
        "more than the limit of 10 candidates; raise max_candidates or use another strategy"
    )
    message, token = e.worded(lambda name: "--" + name.replace("_", "-"))
    assert token == "--strategy exhaustive"
    assert message.endswith("; raise --max-candidates or use another strategy")


@pytest.mark.slow
def test_a_computed_reference_scores_the_command_and_the_sweep_alike(tmp_path: Path) -> None:
    """`--reference exact` and a sweep's `reference: exact`: the front enumerated first, the
    search's front scored against it, the same indicators in summary.json and in /front."""
    problem = tmp_path / "patients.mydsl"
    problem.write_text(two_patients())
    small = ["--population", "8", "--generations", "3"]
    done = kanoa(
        "solve", str(problem), *small, "--reference", "exact", "--out", str(tmp_path / "o")
    )
    assert done.returncode == 0, done.stderr
    assert "quality against exact: " in done.stdout
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    (tmp_path / "s.yaml").write_text(
        f"name: s\nproblem: {problem}\nseeds: [1]\nreference: exact\n"
        "search: {population: 8, generations: 3}\nvariants:\n  - name: patients\n"
    )
    swept = kanoa("sweep", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "swept"))
    assert swept.returncode == 0, swept.stderr
    recorded = read_recording(tmp_path / "swept" / "patients-s1.mcap")["/front"][0]["quality"]
    assert summary["quality"]["reference"] == recorded["reference"] == "exact"
    assert summary["quality"] == recorded
    assert summary["quality"]["reference_points"] >= 1
