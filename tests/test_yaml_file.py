"""YAML input files (sweeps, orders): aliases expanding without bound ("YAML bombs"), recursive
aliases and deep nesting are one-line errors, refused fast and in little memory; ordinary anchors
and merges keep working.

A file that could hang the reader is read in a child process, under an address-space limit and a
timeout, so that a regression fails the test instead of hanging it or taking the machine's memory.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import PROBLEMS, ROOT

from kanoa.model import ProblemError
from runner.files.yaml_file import MAX_ALIAS_VALUES, MAX_DEPTH, read_yaml
from runner.sweep import expand, load_sweep

HOSPITAL = PROBLEMS / "hospital.mydsl"
# The runner's modules take about 400 MiB of address space; a bomb's expansion takes GBs.
ADDRESS_SPACE = 1536 * 2**20
TIMEOUT = 30.0  # seconds: the child is killed after this (a hang on the code before the fix)
# CPU seconds a refusal may take, imports not counted: the work done, which a busy machine
# does not stretch as it does the wall clock (a bomb expanded takes minutes of it)
QUICK = 2.0
SMALL_MB = 100  # how far the child's peak resident memory may grow past its imports' peak

# Imports come before the count starts: what is measured is reading the file, not Python's
# startup.
CHILD = """
import json, resource, sys
limit = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
import runner.cli, runner.commands.evaluate, runner.commands.sweep
from kanoa.model.problem import ProblemError
from runner.sweep import load_sweep
report, mode, *args = sys.argv[2:]
def cpu():
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
start = cpu()
if mode == "load_sweep":
    try:
        load_sweep(args[0])
        code = 0
    except ProblemError as e:
        print(f"error: {e}", file=sys.stderr)
        code = 2
else:
    code = runner.cli.main(args)
seconds = cpu() - start
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
with open(report, "w") as f:
    json.dump({"cpu_seconds": seconds, "peak_mb": peak - base}, f)
sys.exit(code)
"""


def laughs(levels: int = 9, width: int = 9) -> str:
    """The "billion laughs" as top-level keys: l<k> is `width` aliases of l<k-1>, so l8 stands
    for 9**9 values."""
    lines = [f"l0: &l0 [{', '.join(['lol'] * width)}]"]
    lines += [f"l{k}: &l{k} [{', '.join([f'*l{k - 1}'] * width)}]" for k in range(1, levels)]
    return "\n".join(lines) + "\n"


def nested_laughs(leaf: str, levels: int = 9, width: int = 9) -> str:
    """The same bomb as one flow list: each level's first item defines the level below."""
    text = f"&l0 [{', '.join([leaf] * width)}]"
    for k in range(1, levels):
        text = f"&l{k} [{text}, {', '.join([f'*l{k - 1}'] * (width - 1))}]"
    return text


def first_alias(text: str) -> tuple[int, int]:
    before = text[: text.index("*")]
    return before.count("\n") + 1, len(before) - (before.rfind("\n") + 1) + 1


def run_child(tmp_path: Path, mode: str, *args: str) -> tuple[subprocess.CompletedProcess, dict]:
    report = tmp_path / "report.json"
    try:
        out = subprocess.run(
            [sys.executable, "-c", CHILD, str(ADDRESS_SPACE), str(report), mode, *args],
            capture_output=True,
            text=True,
            timeout=TIMEOUT,
            cwd=tmp_path,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"{mode} {' '.join(args)} did not finish in {TIMEOUT:g} s")
    measured = json.loads(report.read_text()) if report.exists() else {}
    return out, measured


def assert_refused(
    out: subprocess.CompletedProcess, measured: dict, file: Path, pos: tuple[int, int], message: str
) -> None:
    assert out.returncode == 2, out
    assert "Traceback" not in out.stderr, out.stderr
    lines = [x for x in out.stderr.splitlines() if x.strip()]
    assert len(lines) == 1, out.stderr
    assert f"{file}:{pos[0]}:{pos[1]}: " in lines[0], lines[0]
    assert message in lines[0], lines[0]
    assert measured["cpu_seconds"] < QUICK, measured
    assert measured["peak_mb"] < SMALL_MB, measured


BOMB = f"YAML aliases expand to more than {MAX_ALIAS_VALUES} values (a YAML bomb?)"


# ---- bombs: refused at the first alias, fast, in little memory


@pytest.mark.parametrize("mode", ["load_sweep", "cli"])
def test_billion_laughs_sweep_is_refused_at_the_first_alias(tmp_path: Path, mode: str) -> None:
    text = f"problem: {HOSPITAL}\n{laughs()}"
    path = tmp_path / "bomb.yaml"
    path.write_text(text)
    if mode == "cli":
        out, measured = run_child(tmp_path, mode, "sweep", str(path), "--out", str(tmp_path / "o"))
        assert not (tmp_path / "o").exists()
    else:
        out, measured = run_child(tmp_path, mode, str(path))
    assert_refused(out, measured, path, first_alias(text), BOMB)


def test_billion_laughs_orders_file_is_refused_at_the_first_alias(tmp_path: Path) -> None:
    text = f"r1: [{nested_laughs('m1')}]\nr2: [m1]\n"
    path = tmp_path / "bomb.yaml"
    path.write_text(text)
    out, measured = run_child(
        tmp_path, "cli", "evaluate", str(HOSPITAL), str(path), "--out", str(tmp_path / "o")
    )
    assert_refused(out, measured, path, first_alias(text), BOMB)
    assert not (tmp_path / "o").exists()


RECURSIVE = "is inside the value it names (a recursive alias)"


@pytest.mark.parametrize(
    "value", ["&v [*v]", "&v [*v, *v]", "&v {a: *v, b: [*v]}", "[&w [1], &v [*w, [*v]]]"]
)
def test_recursive_alias_in_a_sweep_is_refused_at_the_alias(tmp_path: Path, value: str) -> None:
    text = f"problem: {HOSPITAL}\nvariants: {value}\n"
    path = tmp_path / "loop.yaml"
    path.write_text(text)
    out, measured = run_child(tmp_path, "load_sweep", str(path))
    alias = text.index("*v")
    line = text.count("\n", 0, alias) + 1
    column = alias - (text.rfind("\n", 0, alias) + 1) + 1
    assert_refused(out, measured, path, (line, column), f"YAML alias *v {RECURSIVE}")


def test_recursive_alias_in_an_orders_file_is_refused_at_the_alias(tmp_path: Path) -> None:
    text = "r1: &a [*a]\n"
    path = tmp_path / "loop.yaml"
    path.write_text(text)
    out, measured = run_child(
        tmp_path, "cli", "evaluate", str(HOSPITAL), str(path), "--out", str(tmp_path / "o")
    )
    assert_refused(out, measured, path, (1, 9), f"YAML alias *a {RECURSIVE}")


@pytest.mark.parametrize("mode", ["load_sweep", "cli"])
def test_deep_nesting_is_one_line_not_a_recursion_error(tmp_path: Path, mode: str) -> None:
    path = tmp_path / "deep.yaml"
    path.write_text(f"problem: {HOSPITAL}\naxes: {'[' * 100_000}\n")
    args = ("sweep", str(path), "--out", str(tmp_path / "o")) if mode == "cli" else (str(path),)
    out, _ = run_child(tmp_path, mode, *args)
    assert out.returncode == 2, out
    assert "Traceback" not in out.stderr and "RecursionError" not in out.stderr, out.stderr
    [line] = [x for x in out.stderr.splitlines() if x.strip()]
    # at the first list one level too deep: the top mapping is level 1, the list in column 7
    # level 2, the one in column 7 + k level 2 + k
    assert f"{path}:2:{7 + MAX_DEPTH - 1}: YAML is nested deeper than {MAX_DEPTH} levels" in line


# ---- the bound, in process (small files)


def test_aliases_up_to_the_bound_are_read_one_more_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    # a: 99 items and its list (100 values); each alias of it stands for those 100 values
    a = f"a: &a [{', '.join(['x'] * 99)}]\n"
    path.write_text(a + f"b: [{', '.join(['*a'] * (MAX_ALIAS_VALUES // 100))}]\n")
    data, root = read_yaml(path, "sweep file")
    assert len(data["b"]) == MAX_ALIAS_VALUES // 100 and root is not None
    text = a + f"b: [{', '.join(['*a'] * (MAX_ALIAS_VALUES // 100 + 1))}]\n"
    path.write_text(text)
    with pytest.raises(ProblemError) as caught:
        read_yaml(path, "sweep file")
    assert str(caught.value) == f"{path}:2:5: {BOMB}; write the values out"
    assert caught.value.pos is not None and caught.value.pos.token == "*a"


def test_nesting_up_to_the_bound_is_read(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("[" * MAX_DEPTH + "]" * MAX_DEPTH + "\n")
    data, _ = read_yaml(path, "sweep file")
    for _ in range(MAX_DEPTH - 1):
        [data] = data
    assert data == []
    path.write_text("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1) + "\n")
    with pytest.raises(ProblemError, match=rf"s\.yaml:1:{MAX_DEPTH + 1}: YAML is nested deeper"):
        read_yaml(path, "sweep file")


def test_undefined_alias_is_still_a_syntax_error(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("a: 1\nb: *nope\n")
    with pytest.raises(ProblemError, match=r"s\.yaml:2:4: YAML syntax error: found undefined"):
        read_yaml(path, "sweep file")


# ---- ordinary anchors and merges keep working


def test_merges_of_defaults_in_many_variants_load(tmp_path: Path) -> None:
    merged = "".join(
        f"  - <<: *defaults\n    name: v{k}\n    robots: [r{3 + k % 3}]\n" for k in range(60)
    )
    path = tmp_path / "merged.yaml"
    path.write_text(
        f"problem: {HOSPITAL}\n"
        "variants:\n"
        "  - &defaults\n"
        "    name: base\n"
        "    mission: [m3]\n"
        "    search: &search {population: 6, generations: 2}\n"
        "    limits: {time: 30}\n"
        "    axes: {time_available: [40, 100]}\n"
        f"{merged}"
        "  - {name: other, search: {<<: *search, generations: 3}}\n"
    )
    got = expand(load_sweep(path))
    assert len(got) == 2 + 2 * 60 + 1
    v7 = [v for v in got if v.name.startswith("v7-")]
    assert [v.name for v in v7] == ["v7-t40-s1", "v7-t100-s1"]
    assert [r.name for r in v7[0].problem.robots] == ["r4"]
    assert (v7[0].settings.population, v7[0].process_seconds) == (6, 30.0)
    [other] = [v for v in got if v.name.startswith("other")]
    assert (other.settings.population, other.settings.generations) == (6, 3)


def test_shipped_files_read_as_before() -> None:
    sweeps = ROOT / "sweeps"
    for path in [*sweeps.glob("*.yaml"), *(sweeps / "orders").glob("*.yaml")]:
        data, root = read_yaml(path, "file")
        assert data and root is not None
