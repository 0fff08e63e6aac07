"""A sweep variant's `events:` (runner/execute/replanning.py): the run records its front, the
events and the front planned after them (/replan), which the report tabulates and replay shows,
draws and re-runs."""

from __future__ import annotations

import dataclasses
import io
from pathlib import Path
from typing import Any

import pytest
from conftest import PROBLEMS, ROOT, replay, rewrite
from plan_rules import plan_violations

from kanoa.language import parse_file
from kanoa.model import ProblemError
from runner.cli import main
from runner.record import read_recording
from runner.sweep import expand, load_sweep

HOSPITAL = PROBLEMS / "hospital.mydsl"
EVENTS = ROOT / "sweeps" / "events" / "cleaner-breaks.yaml"


def sweep_text(events: str, **extra: str) -> str:
    more = "".join(f"{k}: {v}\n" for k, v in extra.items())
    return (
        f"name: e\nproblem: {HOSPITAL}\nseeds: [1]\nsearch: {{strategy: direct}}\n{more}"
        f"variants:\n  - name: v\n    events: {events}\n"
    )


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real run: r3 breaks at 15 of the hospital's first front plan (the events file of
    sweeps/replan.yaml); an event after every plan's end; and the plain hospital."""
    from rich.console import Console

    from runner.execute import run_sweep

    folder = tmp_path_factory.mktemp("replan")
    (folder / "s.yaml").write_text(
        f"name: s\nproblem: {HOSPITAL}\nseeds: [1]\nsearch: {{strategy: direct}}\n"
        "variants:\n"
        f"  - name: cleaner\n    events: {EVENTS}\n"
        "  - name: late\n    events: [{at: 500, robot: r3, event: broken}]\n"
        "  - name: plain\n"
    )
    variants = expand(load_sweep(folder / "s.yaml"))
    summary = run_sweep(variants, "s", folder / "run", console=Console(file=io.StringIO()))
    assert all(o.status == "ok" for o in summary.outcomes), summary.outcomes
    return folder / "run"


def test_the_run_records_the_front_the_events_and_the_replanned_front(recorded: Path) -> None:
    run = read_recording(recorded / "cleaner-s1.mcap")
    assert run["/run"][0]["params"]["events"] == {
        "point": 0,
        "events": [{"at": 15, "robot": "r3", "event": "broken"}],
    }
    (message,) = run["/replan"]
    assert (message["point"], message["time"], message["broken"]) == (0, 15, ["r3"])
    assert len(message["done"]) == 5 and len(message["left"]) == 9
    assert message["evaluations"] > 0 and message["plans"]
    # the README's worked example: what is still to come fails with 0.2526; idle 1, travel 72
    o = message["plans"][0]["objectives"]
    assert (round(o["failure_probability"], 4), o["idle"], o["travel"]) == (0.2526, 1, 72)
    original = run["/front"][0]["points"][0]["plan"]["robots"]
    problem = parse_file(HOSPITAL)
    judged = dataclasses.replace(
        problem,
        name="cleaner",  # a sweep names each variant's problem after the variant
        constraints=dataclasses.replace(
            problem.constraints,
            assignments=tuple(a for a in problem.constraints.assignments if a.robot != "r3"),
        ),
    )
    for plan in message["plans"]:
        violations = [v for v in plan_violations(judged, plan) if not v.startswith("objectives")]
        assert violations == [], violations
        for robot, steps in original.items():
            # every step that started before 15 stands as it was, but r3's floor under way
            started = [s for s in steps if s["start"] < 15 and (robot != "r3" or s["end"] <= 15)]
            assert plan["robots"][robot][: len(started)] == started
        assert all(s["end"] <= 15 for s in plan["robots"]["r3"])
    stages = [m["stage"] for m in run["/timing"]]
    assert stages[-2:] == ["replan", "total"]


def test_events_that_do_not_fit_the_plan_are_recorded_with_the_reason(recorded: Path) -> None:
    run = read_recording(recorded / "late-s1.mcap")
    (message,) = run["/replan"]
    assert "plans" not in message
    assert message["reason"].startswith("event 0: time 500 is outside the plan (0 to ")
    assert run["/front"][0]["points"]  # the front stays recorded
    plain = read_recording(recorded / "plain-s1.mcap")
    assert "/replan" not in plain.messages and "events" not in plain["/run"][0]["params"]


def test_the_report_shows_the_plan_the_events_and_the_replanned_front(
    recorded: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["report", str(recorded), "--out", str(tmp_path / "report")]) == 0
    md = (tmp_path / "report" / "efficiency.md").read_text()
    section = md[md.index("## Replanning after events") :]
    lines = [line for line in section.splitlines() if line.startswith("| ")]
    headings, rows = [h.strip() for h in lines[0].split("|")], lines[1:]
    assert [r.split("|")[1].strip() for r in rows] == ["cleaner-s1", "late-s1"]
    cleaner = dict(zip(headings, (c.strip() for c in rows[0].split("|")), strict=True))
    assert (cleaner["replanned_at"], cleaner["done"], cleaner["left"]) == ("15", "5", "9")
    assert "r3 broken at 15" in rows[0] and "(0.2526, 1, 72)" in rows[0]
    assert "(0.4184, 1, 57)" in rows[0]  # the plan the events happened to
    assert "not replanned: event 0: time 500 is outside the plan" in rows[1]
    html = (tmp_path / "report" / "report.html").read_text()
    assert 'id="replanning"' in html and "r3 broken at 15" in html


def test_replay_lists_and_draws_the_replanned_plan(
    recorded: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("COLUMNS", "200")
    path = recorded / "cleaner-s1.mcap"
    code, out, _ = replay(capsys, path, "--list")
    assert code == 0 and "Replanning after events" in out
    assert "front point 0: 0.418443, 1, 57" in out
    assert "r3 broken at 15" in out and "replanned 0" in out
    code, out, _ = replay(capsys, path, "--plan", "0", "--replanned", "--out", tmp_path / "r.png")
    assert code == 0 and (tmp_path / "r.png").stat().st_size > 0
    assert "r4" in out and "m4/1/1" in out
    for args, message in (
        (("--plan", "5", "--replanned"), "the replanned front has points 0 to"),
        (("--replanned",), "--replanned goes with --plan N"),
    ):
        code, out, err = replay(capsys, path, *args)
        assert code == 2 and err.count("\n") == 1 and message in err, err
    code, _, err = replay(capsys, recorded / "late-s1.mcap", "--plan", "0", "--replanned")
    assert code == 2 and "nothing was replanned (event 0: time 500" in err
    code, _, err = replay(capsys, recorded / "plain-s1.mcap", "--plan", "0", "--replanned")
    assert code == 2 and "no /replan message" in err


@pytest.mark.slow
def test_replay_reruns_the_replanning_and_finds_a_changed_plan(
    recorded: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = recorded / "cleaner-s1.mcap"
    code, out, _ = replay(capsys, src)
    assert code == 0 and out.strip().endswith("no differences"), out

    def change(topic: str, k: int, message: dict[str, Any]) -> None:
        if topic == "/replan":
            message["plans"][0]["objectives"]["travel"] += 1

    changed = rewrite(src, tmp_path / "cleaner-s1.mcap", change)
    code, out, _ = replay(capsys, changed)
    assert code == 1 and "/replan.plans[0].objectives.travel" in out, out
    assert out.strip().endswith(": 1 difference")


@pytest.mark.parametrize(
    ("events", "message", "line"),
    [
        ("[{at: 5, robot: r9, event: broken}]", "unknown robot 'r9' in an event of variant", 7),
        (
            "[{at: 5, robot: r3, instance: m9, event: failed}]",
            "unknown instance 'm9' in an event",
            7,
        ),
        ("[{at: 5, robot: r3, event: exploded}]", "unknown event 'exploded'", 7),
        ("[{at: 5, robot: r3, event: broken, colour: red}]", "unknown key 'colour'", 7),
        ("[{at: -1, robot: r3, event: broken}]", "'at' must be a time", 7),
        ("[{at: 5, robot: r3, event: delayed, instance: m1}]", "a delayed event needs 'by'", 7),
        (
            "[{at: 5, robot: r3, event: broken}, {at: 6, robot: r3, event: broken}]",
            "robot 'r3' breaks twice",
            7,
        ),
        ("missing.yaml", "events file 'missing.yaml' not found", 7),
        ("{point: -1, events: []}", "must be at least 0", 7),
        ("{events: [], colour: 1}", "unknown key 'colour'", 7),
        ("[]", "is an empty list", 7),
    ],
)
def test_bad_events_in_a_sweep_are_one_line_at_their_key(
    tmp_path: Path, events: str, message: str, line: int
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(sweep_text(events))
    with pytest.raises(ProblemError) as e:
        load_sweep(path)
    text = str(e.value)
    assert message in text and text.count("\n") == 0, text
    assert f"{path}:{line}:" in text, text


def test_an_events_files_defect_is_at_its_own_line(tmp_path: Path) -> None:
    (tmp_path / "ev.yaml").write_text(
        "- {at: 5, robot: r3, event: broken}\n- {at: x, robot: r3, event: broken}\n"
    )
    path = tmp_path / "s.yaml"
    path.write_text(sweep_text("ev.yaml"))
    with pytest.raises(ProblemError, match=r"ev\.yaml:2:.*'at' must be a time"):
        load_sweep(path)


def test_events_need_the_kanoa_semantics(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(
        sweep_text("[{at: 5, robot: r3, event: broken}]").replace(
            "{strategy: direct}", "{strategy: direct, semantics: kanoa-2022}"
        )
    )
    with pytest.raises(ProblemError, match="replanned under the kanoa semantics"):
        load_sweep(path)


def test_the_bundled_replan_sweep_reads_and_its_events_are_in_the_keys() -> None:
    variants = expand(load_sweep(ROOT / "sweeps" / "replan.yaml"))
    assert {v.name for v in variants} == {
        f"{n}-s{s}" for n in ("cleaner", "mover", "delays") for s in (1, 2)
    }
    keys = {v.key for v in variants}
    assert len(keys) == len(variants)
    delays = next(v for v in variants if v.name == "delays-s1")
    assert [e["event"] for e in delays.params["events"]["events"]] == [
        "delayed",
        "delayed",
        "failed",
    ]


def test_the_variants_pipeline_replans_in_this_process_as_in_a_worker(
    recorded: Path, tmp_path: Path
) -> None:
    """The pipeline called here rather than in a sweep's worker (where mutmut sees no test
    reach the replanning): the same /replan as the recorded run's, and an events point the
    front does not have is a reason, not a crash."""
    from runner.execute import pipeline

    (tmp_path / "s.yaml").write_text(
        sweep_text(str(EVENTS)).replace("  - name: v\n", "  - name: cleaner\n")
        + "  - name: beyond\n"
        + "    events: {point: 99, events: [{at: 15, robot: r3, event: broken}]}\n"
    )
    cleaner, beyond = expand(load_sweep(tmp_path / "s.yaml"))
    here: dict[str, list[dict[str, Any]]] = {}
    pipeline(cleaner, lambda topic, message: here.setdefault(topic, []).append(message))
    (message,) = here["/replan"]
    (logged,) = read_recording(recorded / "cleaner-s1.mcap")["/replan"]
    assert message["seconds"] > 0
    assert {k: v for k, v in message.items() if k != "seconds"} == {
        k: v for k, v in logged.items() if k != "seconds"
    }
    far: dict[str, list[dict[str, Any]]] = {}
    pipeline(beyond, lambda topic, message: far.setdefault(topic, []).append(message))
    points = len(far["/front"][0]["points"])
    assert far["/replan"] == [
        {
            "point": 99,
            "events": [{"at": 15, "robot": "r3", "event": "broken"}],
            "reason": f"no plan to replan: front point 99 (the front has points 0 to {points - 1})",
        }
    ]


def test_events_against_an_empty_front_are_a_reason_saying_so() -> None:
    """A front with no plan (every plan broke the constraints): nothing to replan, said so."""
    from kanoa.model import expand_mission
    from kanoa.search import Settings
    from runner.execute.replanning import replan_message

    problem = parse_file(HOSPITAL)
    mission = expand_mission(problem)
    event = {"at": 15, "robot": "r3", "event": "broken"}
    spec = {"point": 0, "events": [event]}
    assert replan_message(spec, problem, mission, None, [], Settings()) == {
        "point": 0,
        "events": [event],
        "reason": "no plan to replan: front point 0 (the front has no points)",
    }


def test_the_report_shows_a_replans_relaxation_as_kanoa_solve_prints_it() -> None:
    """The relaxed column: each recorded change (Change.to_json, as replan_message records it)
    with its old and new value, as `kanoa solve --relax` prints it."""
    from kanoa.pipeline import Change
    from runner.report.replanning import replan_summary

    changes = (Change("time available", 30, 37), Change("mission task", "m2", None))
    message = {
        "point": 0,
        "events": [{"at": 5, "robot": "r1", "event": "broken"}],
        "time": 5,
        "done": [],
        "left": ["m2"],
        "plans": [],
        "relaxation": [c.to_json() for c in changes],
    }
    summary = replan_summary(message)
    assert summary["relaxed"] == "time available 30 -> 37; mission task m2 dropped"
    assert summary["events"] == "r1 broken at 5" and summary["replanned"] == "no plan for the rest"


def test_replanning_a_recorded_front_point_says_why_not_and_what_was_relaxed(
    recorded: Path, tmp_path: Path
) -> None:
    """replan_message on a recorded front plan: an event defect of no one event is the bare
    reason (no "event N:"), and a broken mover relaxed (`search.relax`) records the dropped
    tasks under "relaxation"."""
    from kanoa.model import distances, expand_mission, needed_pairs
    from kanoa.schedule import Plan
    from runner.execute.replanning import replan_message

    (tmp_path / "s.yaml").write_text(sweep_text("[{at: 5, robot: r1, event: broken}]"))
    (variant,) = expand(load_sweep(tmp_path / "s.yaml"))
    problem = variant.problem
    mission = expand_mission(problem)
    table = distances(problem, needed_pairs(problem, mission.sites))
    points = read_recording(recorded / "cleaner-s1.mcap")["/front"][0]["points"]
    plans = [Plan.from_json(p["plan"]) for p in points]
    twice = [
        {"at": 5, "robot": "r3", "event": "broken"},
        {"at": 6, "robot": "r3", "event": "broken"},
    ]
    spec = {"point": 0, "events": twice}
    message = replan_message(spec, problem, mission, table, plans, variant.settings)
    assert message == {"point": 0, "events": twice, "reason": "robot 'r3' breaks twice"}
    spec = {"point": 0, "events": [{"at": 5, "robot": "r1", "event": "broken"}]}
    message = replan_message(spec, problem, mission, table, plans, variant.settings, True)
    assert message["broken"] == ["r1"] and message["plans"]
    assert message["relaxation"] == [
        {"constraint": "mission task", "from": "m2", "to": None},
        {"constraint": "mission task", "from": "m1", "to": None},
    ]
