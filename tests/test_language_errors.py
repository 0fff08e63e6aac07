"""Malformed problems: every syntax and validation error is one ProblemError at the right token.

Each case of the table is one targeted edit of the valid `BASE` problem. The edit is written with
the offending token between `«` and `»`; the expected line and column are computed from where that
token lands in the edited text, so the table stays right when `BASE` changes.
"""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from branches import reached
from conftest import PROBLEMS, REFERENCE, ROOT
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kanoa.language import parse, read_tree
from kanoa.model import Problem, ProblemError, expand_mission

FILE = "base.mydsl"

BASE = """\
// A small valid problem: every defect below is one edit of it.
ProblemSpecification {
WorldModel:
    dock : (x 0.0 y 0.0 description "start")
    room1 : (x 4.0 y 3.0)
    room2 : (x 8.0 y 0.0 description "ward")
    room3 : (x 8.0 y 6.0)
    dock to room1, distance 5.0
    room1 to room2, distance 6.0
    room2 to room3, distance 6.5

TasksModel:
    carry : 2 robots needed at location room1 (description: "carry jointly")
    wipe : 1 robots needed with criticality: true
    check : 1 robots needed at location room3
    inspect : 1 robots needed
    tidy : subtasks [wipe, check] ordered: true
    visit : subtasks [check, wipe] at room2 consecutive: true

RobotsModel:
  robots:
    r1: at initial location dock has velocity 1.0
        can do (carry - time required: 4.0, success probability: 0.9,
                wipe - time required: 2.0, success probability: 0.95)
    r2: at initial location dock has velocity 2.0
        can do (carry - time required: 5.0, success probability: 0.85,
                check - time required: 1.0, success probability: 0.99)
    r3: at initial location room2 has velocity 1.5
        can do (wipe - time required: 3.0, success probability: 0.9,
                check - time required: 2.0, success probability: 0.97)

Mission:
    m1: carry
    m2: atomic task wipe at room2
    m3: compound task tidy at [room1, room3]
    m4: compound task visit at room3 but [-, room1]
    m5: compound task tidy as specified but [room2, -]

    time available: 50
    robot r1 work in x greater than 1.0
    allocate task m1 to robot r2
    limit max number of tasks in robot r3 to 2
    minimum success probability: 0.5
}
"""

_MARK = re.compile(r"«(.*?)»", re.DOTALL)


@dataclass(frozen=True)
class Case:
    id: str
    old: str  # a text that occurs exactly once in BASE
    new: str  # its replacement, with the offending token written «like this»
    message: str  # a substring of the error message
    also: str = ""  # a second substring the message must contain

    @property
    def marked(self) -> str:
        assert BASE.count(self.old) == 1, f"{self.id}: {self.old!r} is not unique in BASE"
        assert len(_MARK.findall(self.new)) == 1, f"{self.id}: mark exactly one token"
        return BASE.replace(self.old, self.new)

    @property
    def text(self) -> str:
        return _MARK.sub(r"\1", self.marked)

    @property
    def token(self) -> str:
        return _MARK.search(self.marked).group(1)

    @property
    def position(self) -> tuple[int, int]:
        return line_column(self.marked, self.marked.index("«"))


def line_column(text: str, offset: int) -> tuple[int, int]:
    """1-based line and column of a character offset (offset == len(text) is end of file)."""
    line = text.count("\n", 0, offset) + 1
    column = offset - (text.rfind("\n", 0, offset) + 1) + 1
    return line, column


def _insert_after(line: str, extra: str) -> tuple[str, str]:
    """(old, new) that add a line after the unique line `line`, indented like it."""
    indent = line[: len(line) - len(line.lstrip())]
    return line, f"{line}\n{indent}{extra.lstrip()}"


CASES = [
    # ---- unknown names
    Case(
        "unknown-location-path",
        "room1 to room2, distance 6.0",
        "room1 to «room9», distance 6.0",
        "unknown location 'room9'",
    ),
    Case(
        "unknown-location-robot-start",
        "r2: at initial location dock",
        "r2: at initial location «hangar»",
        "unknown location 'hangar'",
    ),
    Case(
        "unknown-location-mission-at",
        "m2: atomic task wipe at room2",
        "m2: atomic task wipe at «room7»",
        "unknown location 'room7'",
    ),
    Case(
        "unknown-location-at-list",
        "at [room1, room3]",
        "at [room1, «room8»]",
        "unknown location 'room8'",
    ),
    Case(
        "unknown-location-but-list",
        "but [-, room1]",
        "but [-, «attic»]",
        "unknown location 'attic'",
    ),
    Case(
        "unknown-location-atomic-task",
        "at location room1",
        "at location «cellar»",
        "unknown location 'cellar'",
    ),
    Case(
        "unknown-task-subtask",
        "subtasks [wipe, check] ordered",
        "subtasks [wipe, «chek»] ordered",
        "unknown task 'chek'",
    ),
    Case(
        "unknown-task-capability",
        "can do (wipe - time required: 3.0",
        "can do («wash» - time required: 3.0",
        "unknown task 'wash'",
    ),
    Case("unknown-task-mission", "m1: carry", "m1: «cary»", "unknown task 'cary'"),
    Case(
        "unknown-robot-area",
        "robot r1 work in x",
        "robot «r9» work in x",
        "unknown robot 'r9'",
    ),
    Case(
        "unknown-robot-allocate",
        "allocate task m1 to robot r2",
        "allocate task m1 to robot «r7»",
        "unknown robot 'r7'",
    ),
    Case(
        "unknown-robot-limit",
        "tasks in robot r3 to 2",
        "tasks in robot «r8» to 2",
        "unknown robot 'r8'",
    ),
    Case(
        "unknown-task-allocate",
        "allocate task m1 to",
        "allocate task «m9» to",
        "unknown mission task or atomic task 'm9'",
    ),
    # ---- duplicate names: the error is at the second occurrence
    Case(
        "duplicate-location",
        *_insert_after("    room3 : (x 8.0 y 6.0)", "«room2» : (x 1.0 y 1.0)"),
        "duplicate location 'room2'",
    ),
    Case(
        "duplicate-task",
        *_insert_after("    check : 1 robots needed at location room3", "«wipe» : 1 robots needed"),
        "duplicate task 'wipe'",
    ),
    Case(
        "duplicate-robot",
        *_insert_after(
            "                check - time required: 2.0, success probability: 0.97)",
            "«r2»: at initial location room1 has velocity 1.0 "
            "can do (wipe - time required: 1.0, success probability: 0.9)",
        ),
        "duplicate robot 'r2'",
    ),
    Case(
        "duplicate-mission-task",
        *_insert_after(
            "    m5: compound task tidy as specified but [room2, -]",
            "«m2»: atomic task check at room1",
        ),
        "duplicate mission task 'm2'",
    ),
    Case(
        "path-given-again-with-another-distance",
        *_insert_after("    room1 to room2, distance 6.0", "room1 to room2, distance «7.0»"),
        "path 'room1 to room2' given again with distance 7 (line 9 says 6)",
    ),
    # ---- structure of compound tasks
    Case(
        "compound-cycle",
        *_insert_after(
            "    visit : subtasks [check, wipe] at room2 consecutive: true",
            "ct_a : subtasks [ct_b, wipe]\n    ct_b : subtasks [«ct_a», check]",
        ),
        "contains itself",
    ),
    Case(
        "capability-of-compound-task",
        "can do (wipe - time required: 3.0",
        "can do («tidy» - time required: 3.0",
        "robots can only do atomic tasks",
    ),
    # ---- values
    Case("velocity-zero", "has velocity 2.0", "has velocity «0»", "must be positive"),
    Case("velocity-negative", "has velocity 2.0", "has velocity «-1.5»", "must be positive"),
    Case(
        "success-above-one",
        "success probability: 0.95",
        "success probability: «1.5»",
        "success probability 1.5 of r1 doing wipe is outside [0, 1]",
    ),
    Case(
        "success-negative",
        "success probability: 0.97",
        "success probability: «-0.1»",
        "success probability -0.1 of r3 doing check is outside [0, 1]",
    ),
    Case(
        "time-required-negative",
        "check - time required: 1.0",
        "check - time required: «-1.0»",
        "negative time required -1",
    ),
    Case(
        "time-available-negative",
        "time available: 50",
        "time available: «-50»",
        "negative time available -50",
    ),
    Case(
        "time-available-fraction",
        "time available: 50",
        "time available: «50.5»",
        "expected an integer",
    ),
    Case(
        "negative-distance",
        "room2 to room3, distance 6.5",
        "room2 to room3, distance «-6.5»",
        "negative distance -6.5",
    ),
    Case(
        "obstacle-flat-in-x",
        "room2 to room3, distance 6.5",
        "room2 to room3, distance 6.5\n"
        "    obstacle «wall» : rectangle (x 1.0 y 9.0) to (x 1.0 y 12.0)",
        "obstacle 'wall' has no area",
    ),
    Case(
        "obstacle-flat-in-y",
        "room2 to room3, distance 6.5",
        "room2 to room3, distance 6.5\n"
        "    obstacle «wall» : rectangle (x 1.0 y 9.0) to (x 3.0 y 9.0)",
        "obstacle 'wall' has no area",
    ),
    Case(
        "location-inside-obstacle",
        "room3 : (x 8.0 y 6.0)",
        "«room3» : (x 8.0 y 6.0)\n    obstacle wall : rectangle (x 7.0 y 5.0) to (x 9.0 y 7.0)",
        "location 'room3' lies inside obstacle 'wall'",
    ),
    Case(
        "negative-retry-count",
        "wipe - time required: 2.0, success probability: 0.95)",
        "wipe - time required: 2.0, success probability: 0.95, on failure: retry «-1»)",
        "negative retry count -1 of r1 doing wipe",
    ),
    Case(
        "negative-help-delay",
        "wipe - time required: 2.0, success probability: 0.95)",
        "wipe - time required: 2.0, success probability: 0.95, on failure: help «-2»)",
        "negative help delay -2 of r1 doing wipe",
    ),
    Case(
        "mission-atomic-task-without-location",
        "m2: atomic task wipe at room2",
        "m2: «wipe»",
        "mission task 'm2' has no location for 'wipe': give one with 'at'",
    ),
    Case(
        "kept-subtask-without-location",
        "m5: compound task tidy as specified but [room2, -]",
        "m5: compound task «tidy» as specified but [-, room2]",
        "mission task 'm5' has no location for 'wipe': give one with 'at'",
    ),
    Case(
        "system-allocations-zero",
        "minimum success probability: 0.5",
        "minimum success probability: 0.5\n    system: get «0» number of allocations",
        "system allocations must be at least 1, not 0",
    ),
    Case(
        "system-population-zero",
        "minimum success probability: 0.5",
        "minimum success probability: 0.5\n    system: evochecker population «0»",
        "system population must be at least 1, not 0",
    ),
    Case(
        "system-evaluations-negative",
        "minimum success probability: 0.5",
        "minimum success probability: 0.5\n    system: evochecker evaluations «-3»",
        "system evaluations must be at least 1, not -3",
    ),
    Case(
        "robots-needed-more-than-capable",
        "carry : 2 robots needed",
        "carry : «3» robots needed",
        "'carry' needs 3 robots but only 2 can do it",
    ),
    Case(
        "robots-needed-fraction",
        "carry : 2 robots needed",
        "carry : «2.5» robots needed",
        "expected an integer",
    ),
    Case(
        "robots-needed-zero",
        "wipe : 1 robots needed",
        "wipe : «0» robots needed",
        "needs at least 1 robot",
    ),
    Case(
        "mission-type-no-robot",
        "m2: atomic task wipe at room2",
        "m2: atomic task «inspect» at room2",
        "no robot can do 'inspect'",
    ),
    Case(
        "min-success-above-one",
        "minimum success probability: 0.5",
        "minimum success probability: «1.2»",
        "minimum success probability 1.2 is outside [0, 1]",
    ),
    # ---- location lists and task forms of the mission
    Case(
        "but-list-too-long",
        "but [-, room1]",
        "but «[»-, room1, room2]",
        "'visit' has 2 subtasks but the location list of 'm4' has 3 entries",
    ),
    Case(
        "but-list-too-short",
        "but [room2, -]",
        "but «[»room2]",
        "'tidy' has 2 subtasks but the location list of 'm5' has 1 entries",
    ),
    Case(
        "at-list-too-long",
        "at [room1, room3]",
        "at «[»room1, room3, room2]",
        "'tidy' has 2 subtasks but the location list of 'm3' has 3 entries",
    ),
    Case(
        "at-list-too-short",
        "at [room1, room3]",
        "at «[»room1]",
        "'tidy' has 2 subtasks but the location list of 'm3' has 1 entries",
    ),
    Case(
        "compound-in-atomic-form",
        "m2: atomic task wipe at room2",
        "m2: atomic task «tidy» at room2",
        "'tidy' is a compound task",
    ),
    Case("compound-in-short-atomic-form", "m1: carry", "m1: «tidy»", "'tidy' is a compound task"),
    Case(
        "atomic-in-compound-form",
        "m3: compound task tidy",
        "m3: compound task «wipe»",
        "'wipe' is an atomic task",
    ),
    # ---- syntax
    Case(
        "missing-colon",
        "check : 1 robots needed",
        "check «1» robots needed",
        "unexpected '1'; expected ':'",
    ),
    Case("misspelled-keyword", "WorldModel:", "«WorldModle»:", "unexpected 'WorldModle'"),
    Case(
        "stray-ampersand",
        "room2 : (x 8.0 y 0.0",
        "room2 : (x 8.0 «&» y 0.0",
        "unexpected character '&'",
    ),
    Case(
        "stray-hash",
        "limit max number",
        "«#»limit max number",
        "unexpected character '#'",
    ),
    Case(
        "unterminated-string",
        'description "ward")',
        'description «"»ward)',
        "unterminated string",
    ),
    Case(
        "missing-closing-brace",
        "0.5\n}\n",
        "0.5\n\n«»",
        "unexpected end of file; expected",
        also="'}'",  # the closing brace is what is missing
    ),
    Case(
        "path-missing-distance",
        "dock to room1, distance 5.0",
        "dock to room1, «5.0»",
        "expected 'distance'",
    ),
    Case(
        "subtask-extra-comma",
        "subtasks [wipe, check] ordered",
        "subtasks [wipe,«,» check] ordered",
        "unexpected ','",
    ),
    Case(
        "empty-quoted-name",
        "room3 : (x 8.0 y 6.0)",
        'room3 : (x 8.0 y 6.0)\n    «""» : (x 1.0 y 1.0)',
        "empty name",
    ),
    Case(
        "mission-name-with-slash",
        "m2: atomic task wipe at room2",
        '«"m3/0"»: atomic task wipe at room2',
        "contains '/'",
    ),
]


def test_base_is_valid() -> None:
    problem = parse(BASE, FILE)
    assert isinstance(problem, Problem)
    assert [m.form for m in problem.mission] == [
        "atomic",
        "atomic_at",
        "compound_at_list",
        "compound_at_but",
        "compound_as_specified_but",
    ]


def test_a_kept_entry_of_a_but_list_takes_the_at_location() -> None:
    """`at room2 but [-, room1]`: the kept subtask (wipe, which has no location of its own) is
    done at room2, the other where the list says: valid, though neither the task nor wipe
    names a location."""
    problem = parse(
        BASE.replace(
            "m5: compound task tidy as specified but [room2, -]",
            "m5: compound task tidy at room2 but [-, room1]",
        ),
        FILE,
    )
    sites = {i.id: i.location for i in expand_mission(problem).instances}
    assert (sites["m5/0"], sites["m5/1"]) == ("room2", "room1")


def test_zero_and_fractional_distances_are_valid() -> None:
    for distance in ("0.0", "0.5"):
        text = BASE.replace("room2 to room3, distance 6.5", f"room2 to room3, distance {distance}")
        assert parse(text, FILE).paths[-1].distance == float(distance)


def test_limits_at_their_bounds_are_valid() -> None:
    """Minimum success 0 and 1, and system settings of 1, are within their bounds."""
    for line in (
        "minimum success probability: 0",
        "minimum success probability: 1",
        "minimum success probability: 0.5\n    system: get 1 number of allocations\n"
        "    system: evochecker population 1\n    system: evochecker evaluations 1",
    ):
        c = parse(BASE.replace("minimum success probability: 0.5", line), FILE).constraints
        assert c.min_success == float(line.split(": ")[1].split("\n")[0])
        assert {c.allocations, c.population, c.evaluations} <= {None, 1}


def test_case_ids_are_unique() -> None:
    ids = [c.id for c in CASES]
    assert len(ids) == len(set(ids))
    assert len(CASES) >= 30


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_one_defect_one_error(case: Case) -> None:
    text = case.text
    assert text != BASE
    line, column = case.position
    with pytest.raises(ProblemError) as info:
        parse(text, FILE)
    e = info.value
    assert type(e) is ProblemError
    got = (e.line, e.column, e.pos.token if e.pos else None)
    assert got == (line, column, case.token), f"{e}"
    assert case.message in e.message, f"{e}"
    assert case.also in e.message, f"{e}"
    rendered = str(e)
    assert "\n" not in rendered
    assert rendered.startswith(f"{FILE}:{line}:{column}: ")
    assert rendered == f"{FILE}:{line}:{column}: {e.message}"


# ---- random mutations: a ProblemError with a position in the text, or a Problem; nothing else

_HOSPITAL = PROBLEMS / "hospital.mydsl"
_REFERENCE_HOSPITAL = REFERENCE / "hospital" / "hospital.mydsl"
SOURCES = [BASE, _HOSPITAL.read_text(encoding="utf-8")]

KEYWORDS = set(
    re.findall(r'"([^"\s]+)"', (ROOT / "kanoa" / "language" / "problem.lark").read_text())
)
WORDS = sorted(
    {
        *KEYWORDS,
        "time required",
        "greater than",
        "lower than",
        "time available:",
        "all robots work in",
        "room1",
        "r1",
        "m1",
        "tidy",
        "carry",
    }
)
NUMBERS = ["0", "-1", "-0.5", "1.5", "2.5", "1e999", "-1e999", "1e-400", "9" * 40, ".5", "1e5"]
ODD = ["abc", "-", "nan", "inf", "--1", "1..2", "0x10", '"', "'", "«", "\t", "\r\n", "\x00"]
_TOKEN = re.compile(r"\S+")
_NUMBER = re.compile(r"-?\d+(\.\d*)?")
_NAME = re.compile(r"\b[A-Za-z_]\w*")
# per source, the names it declares (places, tasks, robots, mission tasks) wherever they occur
_DECLARED = [
    re.compile(
        r"\b({})\b".format(
            "|".join(sorted(set(re.findall(r"^\s+([A-Za-z_]\w*)\s*:", text, re.M)) - KEYWORDS))
        )
    )
    for text in SOURCES
]
# Mutations that keep the grammar (a number for another, a declared name put where another is
# used or one nothing declares) take the text past it, to the builder and the validator, which
# meet the odd values there; the others mostly stop at a syntax error.
_KEEPING = ["value", "reference"]
_ANY = ["delete", "duplicate", "insert", "swap", "number", "name", "truncate", *_KEEPING]


@st.composite
def mutated(draw: st.DrawFn) -> str:
    source = draw(st.integers(0, len(SOURCES) - 1))
    text = SOURCES[source]
    # two texts in three with mutations that keep the grammar only
    kinds = _KEEPING if draw(st.integers(0, 2)) else _ANY
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(kinds))
        n = len(text)
        i = draw(st.integers(0, n))
        if kind == "delete":
            j = draw(st.integers(i, min(n, i + 40)))
            text = text[:i] + text[j:]
        elif kind == "duplicate":
            j = draw(st.integers(i, min(n, i + 60)))
            text = text[:j] + text[i:j] + text[j:]
        elif kind == "insert":
            piece = draw(
                st.one_of(
                    st.sampled_from(WORDS),
                    st.sampled_from(NUMBERS + ODD),
                    st.sampled_from(list("{}[](),:-&#@$!?;=.\"'")),
                    st.text(max_size=6),
                )
            )
            sep = draw(st.sampled_from(["", " ", "\n"]))
            text = text[:i] + sep + piece + sep + text[i:]
        elif kind == "swap":
            tokens = list(_TOKEN.finditer(text))
            if len(tokens) >= 2:
                a, b = sorted(
                    draw(
                        st.lists(
                            st.sampled_from(tokens),
                            min_size=2,
                            max_size=2,
                            unique_by=lambda m: m.start(),
                        )
                    ),
                    key=lambda m: m.start(),
                )
                text = (
                    text[: a.start()]
                    + b.group()
                    + text[a.end() : b.start()]
                    + a.group()
                    + text[b.end() :]
                )
        elif kind == "number":
            numbers = list(_NUMBER.finditer(text))
            if numbers:
                m = draw(st.sampled_from(numbers))
                value = draw(st.sampled_from(NUMBERS + ODD))
                text = text[: m.start()] + value + text[m.end() :]
        elif kind == "value":
            numbers = list(_NUMBER.finditer(text))
            if numbers:
                m = draw(st.sampled_from(numbers))
                text = text[: m.start()] + draw(st.sampled_from(NUMBERS)) + text[m.end() :]
        elif kind == "name":
            names = list(_NAME.finditer(text))
            if names:
                m = draw(st.sampled_from(names))
                other = draw(st.sampled_from(names)).group()
                text = text[: m.start()] + other + text[m.end() :]
        elif kind == "reference":
            uses = list(_DECLARED[source].finditer(text))
            if uses:
                m = draw(st.sampled_from(uses))
                other = draw(st.sampled_from(uses)).group() if draw(st.booleans()) else "nowhere"
                text = text[: m.start()] + other + text[m.end() :]
        else:
            text = text[:i]
    return text


def _check_outcome(text: str) -> bool:
    """The parse's outcome is a problem or an error at a place of the text; whether the text
    got past the grammar."""
    try:
        result = parse(text, FILE)
    except ProblemError as e:
        assert e.pos is not None, f"error without a position: {e}"
        lines = text.split("\n")
        assert 1 <= e.line <= len(lines) + 1, f"{e}"
        assert e.column >= 1, f"{e}"
        if e.line <= len(lines):
            assert e.column <= len(lines[e.line - 1]) + 1, f"{e}"
        rendered = str(e)
        assert "\n" not in rendered and "\r" not in rendered, repr(rendered)
        assert rendered.startswith(f"{FILE}:{e.line}:{e.column}: "), rendered
        try:
            read_tree(text, FILE)  # today's grammar or an earlier dialect's
        except ProblemError:
            return False
        return True
    assert isinstance(result, Problem)
    return True


@pytest.mark.parametrize("source", ["base", "hospital", "reference-hospital"])
def test_sources_parse(source: str) -> None:
    if source == "reference-hospital":
        if not _REFERENCE_HOSPITAL.exists():
            pytest.skip(f"reference data {_REFERENCE_HOSPITAL} is absent")
        text = _REFERENCE_HOSPITAL.read_text(encoding="utf-8")
    else:
        text = SOURCES[["base", "hospital"].index(source)]
    assert isinstance(parse(text, FILE), Problem)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_mutations_give_problem_or_problem_error(text: str) -> None:
    # a syntax error is one code path; past the grammar the builder and the validator run on
    # the mutated values (a crash there is what the property is after)
    reached(_check_outcome(text), "a text past the grammar")


# ---- the command line: one line on stderr, exit code 2, no traceback


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "runner.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


def _one_line(stderr: str) -> str:
    assert "Traceback" not in stderr, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    return lines[0]


def test_cli_problem_error_is_one_line(tmp_path: Path) -> None:
    case = next(c for c in CASES if c.id == "unknown-location-path")
    path = tmp_path / "broken.mydsl"
    path.write_text(case.text, encoding="utf-8")
    line, column = case.position
    result = _run("check", str(path))
    assert result.returncode == 2, result.stderr
    assert result.stdout == ""
    err = _one_line(result.stderr)
    assert f"{path}:{line}:{column}:" in err
    assert case.message in err


def test_cli_syntax_error_is_one_line(tmp_path: Path) -> None:
    case = next(c for c in CASES if c.id == "missing-closing-brace")
    path = tmp_path / "unclosed.mydsl"
    path.write_text(case.text, encoding="utf-8")
    line, column = case.position
    result = _run("check", str(path))
    assert result.returncode == 2, result.stderr
    assert result.stdout == ""
    assert f"{path}:{line}:{column}:" in _one_line(result.stderr)


def test_cli_missing_file_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "absent.mydsl"
    result = _run("check", str(path))
    assert result.returncode == 2, result.stderr
    assert result.stdout == ""
    assert str(path) in _one_line(result.stderr)


@pytest.mark.parametrize(
    "args", [("check",), ("check", "--bogus", "x.mydsl"), ("frobnicate",), ()], ids=repr
)
def test_cli_bad_arguments_are_one_line(args: tuple[str, ...]) -> None:
    result = _run(*args)
    assert result.returncode == 2, result.stderr
    assert result.stdout == ""
    _one_line(result.stderr)
