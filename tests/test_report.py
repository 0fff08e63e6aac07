"""`kanoa report` (runner/report/) on real recordings: the figures against the MCAP messages
read independently, the written files, bad files skipped, statuses, and the command's exits."""

from __future__ import annotations

import base64
import csv
import dataclasses
import io
import json
import locale
import os
import re
import shutil
import subprocess
import sys
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib.image as mpimg
import pandas as pd
import pytest
from cli_run import kanoa
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mcap.reader import make_reader
from rich.console import Console

from runner.record import recover
from runner.report import efficiency, status_label, write_report
from runner.report.html import runs_html

ROOT = Path(__file__).resolve().parent.parent
HOSPITAL = ROOT / "sweeps" / "problems" / "hospital.mydsl"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

# The CSV header other modules (runner/nightly/) rely on, spelled out here on purpose.
EXPECTED_COLUMNS = [
    "sweep",
    "variant",
    "seed",
    "status",
    "instances",
    "robots",
    "clusters",
    "allocations",
    "candidates",
    "feasible",
    "pareto_size",
    "hypervolume",
    "first_feasible_s",
    "per_feasible_s",
    "wall_s",
    "cpu_s",
    "peak_memory_mb",
    "states_mean",
    "states_max",
    "build_s",
    "check_s",
    "cache_hit_rate",
    "hv_ratio",
    "igd_plus",
    "epsilon",
    "exact_points",
    "reference_points",
    "beyond_reference",
    "failure_gap",
    "idle_gap",
    "travel_gap",
    "file",
    "source",
    "problem",
    "search",
    "config",
]


def messages_of(path: Path) -> dict[str, list[dict[str, Any]]]:
    """Every message of a file by topic, decoded with mcap and json alone (not runner code)."""
    topics: dict[str, list[dict[str, Any]]] = defaultdict(list)
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
            topics[channel.topic].append(json.loads(message.data))
    return topics


def expected_figures(path: Path) -> dict[str, float]:
    m = messages_of(path)
    evaluations = sorted(m["/evaluation"], key=lambda e: e["index"])
    feasible = sum(e["feasible"] for e in evaluations)
    first, elapsed = None, 0.0
    for e in evaluations:
        elapsed += e["seconds"]
        if e["feasible"]:
            first = elapsed
            break
    timing = {t["stage"]: t["seconds"] for t in m["/timing"]}
    models = m["/model"]
    last = m["/generation"][-1]
    return {
        "candidates": len(evaluations),
        "feasible": feasible,
        "allocations": len(m["/allocation"]),
        "pareto_size": len(m["/front"][-1]["points"]),
        "instances": len({i for a in m["/allocation"] for i in a["allocation"]}),
        "states_max": max(model["states"] for model in m["/model"]),
        "wall_s": timing["total"],
        "first_feasible_s": first,
        "per_feasible_s": timing["search"] / feasible,
        "robots": len(m["/problem"][0]["problem"]["robots"]),
        "states_mean": sum(x["states"] for x in models) / len(models),
        "build_s": sum(x["build_time"] for x in models) / len(models),
        "check_s": sum(x["check_time"] for x in models) / len(models),
        "cache_hit_rate": last["cache_hits"] / last["cache_lookups"],
        "hypervolume": m["/front"][-1]["hypervolume"],
        "clusters": sum(len(a["clusters"]) for a in m["/allocation"]) / len(m["/allocation"]),
        "cpu_s": m["/usage"][-1]["cpu_seconds"],
        "peak_memory_mb": m["/usage"][-1]["peak_memory_mb"],
    }


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    # long variant names stay on one line
    return kanoa("report", *args, cwd=cwd or ROOT, columns=200)


def bad_files(folder: Path, real: Path) -> tuple[Path, Path]:
    """A copy of `real` cut to its first half, and a text file named like a recording."""
    data = real.read_bytes()
    truncated = folder / "truncated.mcap"
    truncated.write_bytes(data[: len(data) // 2])
    foreign = folder / "foreign.mcap"
    foreign.write_text("variant,seconds\nmovers,1.0\n")
    return truncated, foreign


@pytest.fixture(scope="module")
def smoke_report(smoke_results: Path, tmp_path_factory: pytest.TempPathFactory):
    eff = efficiency([smoke_results])
    out = tmp_path_factory.mktemp("report") / "out"
    return eff, out, write_report(eff, out)


def test_csv_figures_equal_the_recorded_messages(smoke_results: Path, smoke_report) -> None:
    _, out, _ = smoke_report
    with open(out / "efficiency.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    files = sorted(smoke_results.glob("*.mcap"))
    assert len(files) == 4
    assert sorted(Path(r["file"]).name for r in rows) == [p.name for p in files]
    for row in rows:
        expected = expected_figures(Path(row["file"]))
        for key in ("candidates", "feasible", "allocations", "pareto_size", "instances"):
            assert int(row[key]) == expected[key], (row["variant"], key)
        assert int(row["states_max"]) == expected["states_max"], row["variant"]
        assert int(row["robots"]) == expected["robots"], row["variant"]
        for key in (
            "wall_s",
            "first_feasible_s",
            "per_feasible_s",
            "states_mean",
            "build_s",
            "check_s",
            "cache_hit_rate",
            "hypervolume",
            "clusters",
            "cpu_s",
            "peak_memory_mb",
        ):
            assert float(row[key]) == pytest.approx(expected[key], rel=1e-12), (row["variant"], key)
        assert row["status"] == "ok"
        assert row["sweep"] == "smoke"


def test_table_columns_rows_and_runs(smoke_results: Path, smoke_report) -> None:
    eff, _, _ = smoke_report
    assert list(eff.table.columns) == EXPECTED_COLUMNS
    assert eff.skipped == ()
    assert [str(r.path) for r in eff.runs] == list(eff.table["file"])
    movers = eff.table.set_index("variant").loc["movers-s1"]
    assert (movers["robots"], movers["clusters"]) == (2, 1.0)  # r1, r2 share the joint moves
    assert 0 < movers["hypervolume"] <= 1  # the column itself: test_csv_figures_equal_...
    # a process that ran Storm used CPU and holds at least the interpreter and Storm's libraries
    assert movers["cpu_s"] > 0.05 and movers["peak_memory_mb"] > 50


def test_report_files_embed_the_plots(smoke_report) -> None:
    _, out, written = smoke_report
    assert [p.name for p in written] == ["efficiency.csv", "efficiency.md", "report.html"]
    assert all(p.is_file() and p.stat().st_size > 0 for p in written)
    page = (out / "report.html").read_text()
    images = page.split("data:image/png;base64,")[1:]
    assert len(images) == 4  # time per feasible, scaling, fronts, quality over time
    for image in images:
        assert base64.b64decode(image.split('"', 1)[0]).startswith(PNG_MAGIC)
    assert "<table" in page and "wings-tasks2-robots2-s1" in page
    markdown = (out / "efficiency.md").read_text()
    assert "| sweep " in markdown and "movers-s1" in markdown
    assert sorted(p.name for p in out.parent.iterdir()) == ["out"]  # no temporary folder left


def html_table(page: str, table_id: str) -> tuple[list[str], list[str]]:
    """A table of the page: its column headings, and its body's lines as written."""
    table = page[page.index(f'id="{table_id}"') :]
    table = table[: table.index("</table>")]
    heads = re.findall(r"<th data-column=\"\d+\">(.*?)</th>", table)
    body = table[table.index("<tbody>\n") + len("<tbody>\n") : table.index("\n</tbody>")]
    return heads, body.split("\n")


def test_the_pages_runs_table_shows_the_columns_some_run_has(smoke_report) -> None:
    """The runs' table in report.html: a column per figure some run has (the smoke sweep has
    no reference nor replanning, so no quality nor gap columns), "variant" always, even with
    no run; one row a line per run, a cell per column, in the table's order."""
    eff, out, _ = smoke_report
    heads, lines = html_table((out / "report.html").read_text(), "runs")
    assert heads == [
        *("variant", "configuration", "seed", "status", "inst", "rob", "cand", "feas"),
        *("front", "hv", "1st feas s", "s/feas", "wall s", "cpu s", "MiB", "states", "cache"),
    ]
    assert len(lines) == len(eff.table) == 4
    for line, variant in zip(lines, eff.table["variant"], strict=True):
        assert re.fullmatch(r"<tr>(<td[^>]*>[^<]*</td>)+</tr>", line), line
        assert line.count("<td") == len(heads)
        assert line.startswith(f'<tr><td class="text" data-value="{variant}">{variant}</td>')
    shown = [("variant", "variant", ""), ("wall_s", "wall s", "")]
    heads, lines = html_table(runs_html(eff.table.iloc[:0], shown), "runs")
    assert (heads, lines) == (["variant"], [""])


def markdown_table(markdown: str, heading: str) -> list[list[str]]:
    """The cells of the Markdown table below `## heading...` (headings first, no rule)."""
    section = markdown.split("\n## " + heading, 1)[1].split("\n## ", 1)[0]
    lines = [line for line in section.splitlines() if line.startswith("|")]
    return [[c.strip() for c in line.strip("|").split("|")] for line in [lines[0], *lines[2:]]]


def test_the_markdown_tables_have_no_index_and_numbers_in_g_style(
    smoke_results: Path, tmp_path: Path
) -> None:
    """efficiency.md's summary and comparison: the columns of the tables (no index column),
    numbers with 6 significant digits and a small one as 5e-05 (not 5E-05)."""
    from runner.report.compare import comparison, summary

    folders = [tmp_path / "first" / "run", tmp_path / "again" / "run"]
    for folder in folders:
        folder.mkdir(parents=True)
        for name in ("movers-s1.mcap", "cleaner-s1.mcap"):
            shutil.copy(smoke_results / name, folder / name)
    eff = efficiency(folders)
    table = eff.table.copy()
    first = table["config"] != "again/run"
    table.loc[~first, "per_feasible_s"] = 5e-05  # 50 microseconds per feasible solution
    eff = dataclasses.replace(eff, table=table)
    write_report(eff, tmp_path / "report")
    markdown = (tmp_path / "report" / "efficiency.md").read_text()
    summarised = summary(table)
    cells = markdown_table(markdown, "Summary per variant")
    assert cells[0] == list(summarised.columns)
    assert [row[:2] for row in cells[1:]] == summarised[["variant", "config"]].values.tolist()
    column = cells[0].index("per_feasible_s")
    assert [row[column] for row in cells[1:] if row[1] == "again/run"] == ["5e-05"] * 2
    compared = comparison(summarised)
    assert compared is not None
    cells = markdown_table(markdown, "Configurations compared")
    assert cells[0] == list(compared.columns)
    assert [row[0] for row in cells[1:]] == list(compared["variant"])
    value = cells[0].index("again/run: per_feasible_s")
    ratio = cells[0].index("again/run: per_feasible_s ratio")
    was = table[first].set_index("variant")["per_feasible_s"]
    for row in cells[1:]:
        assert row[value] == "5e-05"
        assert row[ratio] == f"{5e-05 / was[row[0] + '-s1']:.6g}"
        assert "E" not in row[ratio]


def test_the_page_is_written_in_utf8_whatever_the_locale(
    smoke_results: Path, tmp_path: Path
) -> None:
    """report.html says it is UTF-8, and is, under an ASCII locale too: a skipped file's
    name with an accent is shown as written."""
    shutil.copy(smoke_results / "movers-s1.mcap", tmp_path / "movers-s1.mcap")
    (tmp_path / "relevé.mcap").write_text("variant,seconds\n")
    eff = efficiency([tmp_path])
    assert [Path(p).name for p, _ in eff.skipped] == ["relevé.mcap"]
    was = locale.setlocale(locale.LC_CTYPE)
    locale.setlocale(locale.LC_CTYPE, "C")  # the locale's encoding is ASCII
    try:
        write_report(eff, tmp_path / "report")
    finally:
        locale.setlocale(locale.LC_CTYPE, was)
    page = (tmp_path / "report" / "report.html").read_text(encoding="utf-8")
    assert '<meta charset="utf-8">' in page
    assert f"<li><code>{tmp_path / 'relevé.mcap'}</code>: not an MCAP file" in page


def test_bad_files_are_skipped_beside_a_real_one(smoke_results: Path, tmp_path: Path) -> None:
    real = shutil.copy(smoke_results / "movers-s1.mcap", tmp_path / "movers-s1.mcap")
    truncated, foreign = bad_files(tmp_path, smoke_results / "cleaner-s1.mcap")
    eff = efficiency([tmp_path])
    assert list(eff.table["file"]) == [str(real)]
    reasons = dict(eff.skipped)
    assert set(reasons) == {str(truncated), str(foreign)}
    assert reasons[str(truncated)] == (
        "truncated MCAP file (no footer: the writer stopped before finish); "
        "kanoa recover keeps its complete chunks"
    )
    assert reasons[str(foreign)] == "not an MCAP file (starts with b'variant,')"
    assert all("\n" not in r for r in reasons.values())
    write_report(eff, tmp_path / "report")
    page = (tmp_path / "report" / "report.html").read_text()
    assert "foreign.mcap" in page and "truncated.mcap" in page
    marker = json.loads((tmp_path / "report" / "report.json").read_text())
    assert marker["runs"] == [str(real)]
    assert sorted(marker["skipped"], key=lambda s: s["path"]) == [
        {"path": str(foreign), "reason": reasons[str(foreign)]},
        {"path": str(truncated), "reason": reasons[str(truncated)]},
    ]


def test_missing_path_and_partial_files(smoke_results: Path, tmp_path: Path) -> None:
    shutil.copy(smoke_results / "movers-s1.mcap", tmp_path / "movers-s1.mcap.partial")
    eff = efficiency([tmp_path, tmp_path / "absent.mcap"])
    assert eff.runs == ()
    assert dict(eff.skipped) == {
        str(tmp_path): "no .mcap files in this folder",  # a .partial is still being written
        str(tmp_path / "absent.mcap"): "no such file or folder",
    }


def test_limit_and_interrupted_statuses(smoke_results: Path, tmp_path: Path) -> None:
    from runner.execute import run_sweep
    from runner.sweep import expand, load_sweep

    sweep = tmp_path / "limit.yaml"
    sweep.write_text(
        f"name: limit\nproblem: {HOSPITAL}\n"
        "search: {strategy: direct, population: 8, generations: 4, semantics: kanoa}\n"
        "seeds: [1]\nlimits: {time: 0.05}\n"
        "variants:\n  - name: movers\n    mission: [m1, m2]\n    robots: [r1, r2]\n"
    )
    folder = tmp_path / "runs"
    run_sweep(expand(load_sweep(sweep)), "limit", folder, console=Console(file=io.StringIO()))
    (failed,) = folder.glob("*.failed.mcap")
    data = (smoke_results / "wings-tasks2-robots2-s1.mcap").read_bytes()
    cut = tmp_path / "wings.mcap.partial"
    cut.write_bytes(data[: len(data) * 2 // 3])
    recovered = folder / "wings-s1.recovered.mcap"
    recover(cut, recovered)

    eff = efficiency([failed, recovered])
    assert list(eff.table["status"]) == ["limit", "interrupted"]
    limit = eff.table.iloc[0]
    assert limit["variant"] == "movers-s1" and limit["feasible"] == 0
    assert limit["per_feasible_s"] != limit["per_feasible_s"]  # NaN: nothing feasible
    assert eff.table.iloc[1]["candidates"] == len(messages_of(recovered)["/evaluation"])


def stopped_early(smoke_results: Path, folder: Path) -> Path:
    """The smoke's movers as a variant that hit its time limit before its first allocation:
    its /run and /problem, no allocation, evaluation, model nor front."""
    from conftest import rewrite

    from runner.record import read_run

    src = smoke_results / "movers-s1.mcap"
    first = min(read_run(src).log_times["/allocation"])
    return rewrite(src, folder / "movers-s1.mcap", until=first - 1, abort="time limit of 60 s")


def test_a_run_stopped_before_its_first_allocation_shows_dashes(
    smoke_results: Path, tmp_path: Path
) -> None:
    """A variant that hit its limit before any allocation: its counts are 0 and the figures it
    never reached (instances, states, the times) "-" in the terminal's efficiency table."""
    from runner.commands.report import efficiency_table

    eff = efficiency([stopped_early(smoke_results, tmp_path)])
    out = Console(file=io.StringIO(), width=200)
    out.print(efficiency_table(eff))
    lines = out.file.getvalue().splitlines()
    assert lines[1].split() == [
        *("variant", "status", "inst", "rob", "cand", "feas", "front", "hv", "s/feas"),
        *("wall", "s", "states", "hv/ref"),
    ]
    assert lines[2].split() == ["movers-s1", "limit", "-", "2", "0", "0", "0", *["-"] * 5]
    # on a terminal the headings are bold and underlined (SGR 1;4), the cells plain
    tty = Console(file=io.StringIO(), width=200, force_terminal=True, color_system="standard")
    tty.print(efficiency_table(eff))
    heading, row = tty.file.getvalue().splitlines()[1:3]
    assert heading.startswith("\x1b[1;4mvariant") and "\x1b[1;4mstatus" in heading
    assert "\x1b[1;4m" not in row


def test_status_label() -> None:
    assert status_label("finished", []) == "ok"
    assert status_label("recovered", []) == "interrupted"
    assert status_label("aborted", ["time limit of 60 s reached"]) == "limit"
    assert status_label("aborted", ["out of memory (memory limit reached)"]) == "limit"
    assert status_label("aborted", ["ZeroDivisionError: division by zero"]) == "failed"
    assert status_label("aborted", []) == "failed"


@pytest.mark.slow
def test_cli_on_a_folder_writes_into_its_report_folder(smoke_results: Path, tmp_path: Path) -> None:
    folder = tmp_path / "run"
    shutil.copytree(smoke_results, folder)
    done = cli(str(folder))
    assert done.returncode == 0, done.stderr
    assert "Efficiency" in done.stdout
    for name in ("movers-s1", "cleaner-s1", "wings-tasks2-robots2-s1", "warehouse-s1"):
        assert name in done.stdout
    assert done.stderr == ""
    written = sorted(p.name for p in (folder / "report").iterdir())
    assert written == ["efficiency.csv", "efficiency.md", "report.html", "report.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    # Again: the report replaces its own earlier report whole, and nothing else changes.
    before = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    assert cli(str(folder)).returncode == 0
    assert {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()} == before
    assert sorted(p.name for p in (folder / "report").iterdir()) == written


def test_cli_reports_skipped_files_on_stderr(smoke_results: Path, tmp_path: Path) -> None:
    truncated, _ = bad_files(tmp_path, smoke_results / "movers-s1.mcap")
    out = tmp_path / "out"
    done = cli(str(smoke_results / "cleaner-s1.mcap"), str(truncated), "--out", str(out))
    assert done.returncode == 0, done.stderr
    (line,) = done.stderr.splitlines()
    assert line.startswith(f"skipped {truncated}: truncated MCAP file")
    assert (out / "efficiency.csv").read_text().count("\n") == 2  # header and cleaner


def test_cli_on_only_bad_files_writes_nothing(smoke_results: Path, tmp_path: Path) -> None:
    truncated, foreign = bad_files(tmp_path, smoke_results / "movers-s1.mcap")
    out = tmp_path / "out"
    done = cli(str(truncated), str(foreign), "--out", str(out))
    assert done.returncode == 2
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert str(truncated) in lines[0] and str(foreign) in lines[0]
    assert "Traceback" not in done.stderr and done.stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["foreign.mcap", "truncated.mcap"]


def test_cli_bad_arguments(smoke_results: Path, tmp_path: Path) -> None:
    done = cli(str(tmp_path / "nowhere"), "--out", str(tmp_path / "out"))
    assert done.returncode == 2
    assert done.stderr.splitlines() == [f"error: {tmp_path / 'nowhere'}: no such file or folder"]
    not_a_folder = tmp_path / "file.txt"
    not_a_folder.write_text("x")
    done = cli(str(smoke_results), "--out", str(not_a_folder))
    assert done.returncode == 2
    assert done.stderr.splitlines() == [f"error: --out {not_a_folder}: is a file, not a folder"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


# the hospital's two movers and their two rooms: a front of 2 points in a second
MOVERS = "    mission: [m1, m2]\n    robots: [r1, r2]\n"


def _movers_sweep(tmp_path: Path, name: str, variants: str) -> Path:
    """A sweep file of the hospital's variants given, with a short search."""
    sweep = tmp_path / f"{name}.yaml"
    sweep.write_text(
        f"name: {name}\nproblem: {HOSPITAL}\n"
        "search: {strategy: direct, population: 8, generations: 6, semantics: kanoa}\n"
        f"variants:\n{variants}"
    )
    return sweep


def test_a_variants_quality_against_its_reference_is_recorded_and_reported(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`reference: exact` enumerates the movers' front (2 points) before the search, which finds
    both; against a file that plants a third, non-dominated point the same front holds 2/3."""
    from runner.execute import run_sweep
    from runner.record import validate_run
    from runner.sweep import expand, load_sweep

    planted = tmp_path / "planted.csv"
    planted.write_text("failure_probability,idle,travel\n0.3439,1,33\n0.3439,2,32\n0.2,9,90\n")
    sweep = _movers_sweep(
        tmp_path,
        "quality",
        f"  - name: exact\n    reference: exact\n{MOVERS}"
        f"  - name: planted\n    reference: planted.csv\n{MOVERS}"
        f"  - name: none\n{MOVERS}"
        f"  - name: either\n    reference: exact-or-best-known\n{MOVERS}"
        # four cleaners over the four rooms: 4^12 allocations, over the enumeration's limit
        "  - name: fallback\n    reference: exact-or-best-known\n"
        "    mission: [m3, m4, m5, m6]\n    robots: [r3, r4, r5]\n"
        "    axes: {robots: {clone: [r3], times: [2]}}\n",
    )
    folder = tmp_path / "runs"
    run_sweep(
        expand(load_sweep(sweep)),
        "quality",
        folder,
        console=Console(file=io.StringIO()),
        best_known=tmp_path / "best-known",
    )
    for path in folder.glob("*.mcap"):
        assert validate_run(path) == [], path
    table = efficiency([folder]).table.set_index("variant")
    exact, planted_row, none = table.loc["exact-s1"], table.loc["planted-s1"], table.loc["none-s1"]
    # the wall time is the pipeline's: the exact reference's enumeration is out of it
    stages = {t["stage"]: t["seconds"] for t in messages_of(folder / "exact-s1.mcap")["/timing"]}
    assert stages["reference"] > 0
    assert exact["wall_s"] == pytest.approx(stages["total"] - stages["reference"])
    assert exact["hv_ratio"] == pytest.approx(1.0) and exact["igd_plus"] == pytest.approx(0.0)
    assert (exact["exact_points"], exact["reference_points"]) == (2, 2)
    assert (planted_row["exact_points"], planted_row["reference_points"]) == (2, 3)
    # By hand, on the reference's scaling (ideal (0.2, 1, 32), nadir (0.3439, 9, 90)): the found
    # points are (1, 0, 1/58) and (1, 1/8, 0), the planted one (0, 1, 1); the boxes up to 1.1
    # by inclusion and exclusion give HV(found) and HV(reference); only the planted point is
    # missed, at distance 1 (IGD+ 1/3, epsilon 1).
    a, b = 0.1 * 1.1 * (1.1 - 1 / 58), 0.1 * 0.975 * 1.1
    ab = 0.1 * 0.975 * (1.1 - 1 / 58)
    found_hv, reference_hv = a + b - ab, a + b - ab + 0.011 - 0.001
    assert planted_row["hv_ratio"] == pytest.approx(found_hv / reference_hv, rel=1e-9)
    assert planted_row["igd_plus"] == pytest.approx(1 / 3, rel=1e-9)
    assert planted_row["epsilon"] == pytest.approx(1.0, rel=1e-9)
    assert pd.isna(none["hv_ratio"]) and pd.isna(none["exact_points"])
    # every generation of a scored run carries its front's quality: the anytime curve
    from runner.record import read_run

    run = read_run(folder / "planted-s1.mcap")
    ratios = [g["quality"]["hypervolume_ratio"] for g in run["/generation"]]
    assert ratios and ratios == sorted(ratios)  # a front only gets better
    assert ratios[-1] == pytest.approx(planted_row["hv_ratio"])
    assert not any("quality" in g for g in read_run(folder / "none-s1.mcap")["/generation"])
    # exact-or-best-known: exact where the enumeration is within its limit, else best-known
    (either,) = read_run(folder / "either-s1.mcap")["/front"]
    assert either["quality"]["reference"] == "exact"
    assert (either["quality"]["exact_points"], either["quality"]["reference_points"]) == (2, 2)
    (fallback,) = read_run(next(folder.glob("fallback-*.mcap")))["/front"]
    assert fallback["quality"]["reference"] == "best-known"
    assert len(list((tmp_path / "best-known").glob("*.csv"))) == 2  # both merged their fronts
    written = write_report(efficiency([folder]), tmp_path / "report")
    html = next(p for p in written if p.name == "report.html").read_text()
    assert "Front quality against search time" in html
    # the anytime curves: each scored run thin, the median of its variant's seeds bold
    from runner.report.figures import quality_figure

    runs = efficiency([folder]).runs
    fig, pixels = drawn(monkeypatch, lambda: quality_figure(runs))
    assert pixels.shape[:2] == (500, 1100)
    (ax,) = fig.axes
    scored = ["either", "exact", "planted"]  # not `none` nor the best-known fallback
    assert [t.get_text() for t in ax.get_legend().get_texts()] == scored
    lines = ax.get_lines()
    seeds, medians = lines[0::2], lines[1::2]
    assert [line.get_label() for line in medians] == scored
    assert {(line.get_linewidth(), line.get_alpha()) for line in seeds} == {(0.8, 0.3)}
    assert {line.get_linewidth() for line in medians} == {2}
    curve = [(g["seconds"], g["quality"]["hypervolume_ratio"]) for g in run["/generation"]]
    assert list(zip(seeds[2].get_xdata(), seeds[2].get_ydata(), strict=True)) == curve
    assert texts(ax) == []


@pytest.mark.slow
def test_a_run_that_finds_no_plan_says_so(tmp_path: Path) -> None:
    """Movers with 5 time units: nothing is feasible. The run finishes (the sweep does not
    fail), and the sweep's table and the report say `no plan`, not a plain ok. The whole
    hospital's recording names its two parts."""
    sweep = tmp_path / "none.yaml"
    sweep.write_text(
        f"name: none\nproblem: {HOSPITAL}\n"
        "search: {strategy: direct, population: 4, generations: 2, semantics: kanoa}\n"
        "variants:\n"
        "  - name: tight\n    mission: [m1, m2]\n    robots: [r1, r2]\n"
        "    constraints: {time_available: 5}\n"
        "  - name: movers\n    mission: [m1, m2]\n    robots: [r1, r2]\n"
        "  - name: hospital\n"
    )
    folder = tmp_path / "runs"
    done = subprocess.run(
        [sys.executable, "-m", "runner.cli", "sweep", str(sweep), "--out", str(folder)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "COLUMNS": "200"},
    )
    assert done.returncode == 0, done.stderr
    rows = {line.split("│")[1].strip(): line for line in done.stdout.splitlines() if "│" in line}
    assert "no plan" in rows["tight-s1"] and "no plan" not in rows["movers-s1"]
    assert "3 run, 0 skipped, 0 failed, 1 found no plan" in done.stdout
    # the recording says which independent parts the search had (one: none listed)
    from runner.record import read_run

    (front,) = read_run(folder / "hospital-s1.mcap")["/front"]
    assert front["parts"] == [{"robots": 2, "instances": 2}, {"robots": 3, "instances": 12}]
    assert read_run(folder / "movers-s1.mcap")["/front"][0]["parts"] == []
    table = efficiency([folder]).table.set_index("variant")
    assert table.loc["tight-s1", "status"] == "no plan"
    assert table.loc["movers-s1", "status"] == "ok"
    written = write_report(efficiency([folder]), tmp_path / "report")
    assert "no plan" in next(p for p in written if p.name == "efficiency.md").read_text()


def test_a_stale_reference_and_the_proven_gaps_are_recorded_and_reported(tmp_path: Path) -> None:
    """Against a file whose one point both found points dominate, the front is marked as
    beyond its reference (2 points: the file is not the exact front, whatever its ratio
    says); `search.bound` proves the gaps of the front's best values, recorded in /front and
    reported beside the ratio (a plain run has none)."""
    from runner.commands.report import efficiency_table
    from runner.execute import run_sweep
    from runner.record import read_run
    from runner.sweep import expand, load_sweep

    stale = tmp_path / "stale.csv"
    stale.write_text("failure_probability,idle,travel\n0.3439,2,33\n")
    sweep = _movers_sweep(
        tmp_path,
        "gaps",
        f"  - name: bounded\n    reference: stale.csv\n"
        "    search: {strategy: direct, population: 8, generations: 6, semantics: kanoa, "
        f"bound: 20}}\n{MOVERS}"
        f"  - name: plain\n{MOVERS}",
    )
    folder = tmp_path / "runs"
    run_sweep(expand(load_sweep(sweep)), "gaps", folder, console=Console(file=io.StringIO()))
    (front,) = read_run(folder / "bounded-s1.mcap")["/front"]
    assert front["quality"]["beyond_reference"] == 2 and front["quality"]["exact_points"] == 0
    gaps = front["gaps"]
    assert sorted(gaps) == ["failure", "idle", "travel"]
    assert gaps["travel"]["best"] == 32 and not any(g["below_bound"] for g in gaps.values())
    assert all(g["lower_bound"] <= g["best"] for g in gaps.values())
    (plain,) = read_run(folder / "plain-s1.mcap")["/front"]
    assert "gaps" not in plain
    eff = efficiency([folder])
    table = eff.table.set_index("variant")
    bounded, unbounded = table.loc["bounded-s1"], table.loc["plain-s1"]
    # and so is the proof of the gaps
    stages = {t["stage"]: t["seconds"] for t in messages_of(folder / "bounded-s1.mcap")["/timing"]}
    assert stages["bound"] > 0
    assert bounded["wall_s"] == pytest.approx(stages["total"] - stages["bound"])
    assert bounded["beyond_reference"] == 2
    assert bounded["travel_gap"] == pytest.approx(gaps["travel"]["relative"])
    assert bounded["idle_gap"] == pytest.approx(gaps["idle"]["absolute"])
    assert pd.isna(unbounded["travel_gap"]) and pd.isna(unbounded["beyond_reference"])
    out = Console(file=io.StringIO(), width=200)
    out.print(efficiency_table(eff))
    assert "trav gap" in out.file.getvalue() and "beyond ref" in out.file.getvalue()


# ---- the figures as drawn: the figure each function saves, and the saved PNG's size


def drawn(monkeypatch: pytest.MonkeyPatch, make: Callable[[], bytes]) -> tuple[Figure, Any]:
    """The figure `make` saved and the saved PNG's pixels (rows, columns, channels)."""
    from runner.report import figures

    saved: list[Figure] = []
    save = figures.png_bytes

    def keep(fig: Figure) -> bytes:
        saved.append(fig)
        return save(fig)

    monkeypatch.setattr(figures, "png_bytes", keep)
    png = make()
    (fig,) = saved
    return fig, mpimg.imread(io.BytesIO(png), format="png")


def texts(ax: Any) -> list[str]:
    return [t.get_text() for t in ax.texts]


def test_time_per_feasible_marks_a_variant_without_a_feasible_candidate(
    smoke_results: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from runner.report.figures import time_per_feasible_figure

    eff = efficiency([smoke_results / "cleaner-s1.mcap", stopped_early(smoke_results, tmp_path)])
    fig, pixels = drawn(monkeypatch, lambda: time_per_feasible_figure(eff.table))
    assert pixels.shape[:2] == (450, 600)  # 4.5 x 6 inches at 100 dpi (at least 6 wide)
    (ax,) = fig.axes
    (mark,) = ax.texts
    assert mark.get_text() == " no feasible" and mark.get_position() == (1, 0)
    assert (mark.get_ha(), mark.get_va(), mark.get_rotation()) == ("center", "bottom", 90)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["ok", "limit"]


def test_no_front_nor_scored_run_is_said_on_the_figures(
    smoke_results: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from runner.record import read_run
    from runner.report.figures import pareto_figure, quality_figure

    runs = [read_run(stopped_early(smoke_results, tmp_path))]
    fig, _ = drawn(monkeypatch, lambda: pareto_figure(["movers-s1"], runs))
    assert [texts(ax) for ax in fig.axes] == [["no Pareto front recorded"]] * 2
    runs.append(read_run(smoke_results / "movers-s1.mcap"))  # a front, but no reference
    fig, pixels = drawn(monkeypatch, lambda: quality_figure(runs))
    assert pixels.shape[:2] == (500, 1100)
    (ax,) = fig.axes
    assert texts(ax) == ["no run scored against a reference front"]


def test_scaling_draws_a_line_per_sweep_and_family_below_one_second_too(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from runner.report.figures import scaling_figure

    table = pd.DataFrame(
        {
            "sweep": ["a", "a", "b"],
            "variant": ["wings-tasks2-robots2-s1", "wings-tasks2-robots2-s2", "movers-s1"],
            "config": ["all runs"] * 3,
            "instances": [6, 6, 2],
            "robots": [2, 2, 2],
            "wall_s": [0.5, 0.25, 0.0],  # a zero has no place on the log axis
            "states_mean": [40.0, 60.0, 10.0],
        }
    )
    fig, _ = drawn(monkeypatch, lambda: scaling_figure(table))
    walls, states = fig.axes[0], fig.axes[2]  # against instances
    assert [line.get_label() for line in walls.get_lines()] == ["a/wings"]
    (line,) = walls.get_lines()
    assert list(line.get_xdata()) == [6] and list(line.get_ydata()) == [0.375]  # seeds' mean
    assert [t.get_text() for t in walls.texts] == ["tasks2 robots2"]
    assert [t.get_text() for t in walls.get_legend().get_texts()] == ["a/wings"]
    assert [line.get_label() for line in states.get_lines()] == ["a/wings", "b/movers"]
    assert walls.get_yscale() == "log"


def test_scaling_is_saved_eleven_by_eight_inches(monkeypatch: pytest.MonkeyPatch) -> None:
    from runner.report.figures import scaling_figure

    table = pd.DataFrame(
        {"sweep": ["a"], "variant": ["movers-s1"], "config": ["all runs"], "instances": [2]}
        | {"robots": [2], "wall_s": [0.5], "states_mean": [10.0]}
    )
    _, pixels = drawn(monkeypatch, lambda: scaling_figure(table))
    assert pixels.shape[:2] == (800, 1100)  # 8 x 11 inches at 100 dpi


def test_pareto_fronts_have_a_marker_each_and_the_legend_right_of_the_plots(
    smoke_results: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from runner.record import read_run
    from runner.report.figures import pareto_figure

    names = ["movers-s1", "cleaner-s1"]
    runs = [read_run(smoke_results / f"{n}.mcap") for n in names]
    fig, _ = drawn(monkeypatch, lambda: pareto_figure(names, runs))
    for ax in fig.axes:
        shapes = [c.get_paths()[0].vertices.tolist() for c in ax.collections]
        assert len(shapes) == 2 and shapes[0] != shapes[1]  # told apart without colour
    renderer = FigureCanvasAgg(fig).get_renderer()  # the saved one's, closed with it
    legend = fig.axes[1].get_legend()
    assert [t.get_text() for t in legend.get_texts()] == names
    box = legend.get_window_extent(renderer)
    plot = fig.axes[1].get_window_extent(renderer)
    assert box.x0 > plot.x1  # beside the plot, hiding no point
    assert box.y0 < (plot.y0 + plot.y1) / 2 < box.y1  # centred on its height


def test_time_per_feasible_keeps_long_variant_names_inside_the_picture(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from runner.report.figures import time_per_feasible_figure

    table = pd.DataFrame(
        {
            "sweep": ["a", "a"],
            "variant": ["wings-tasks12-robots8-deadline40-s1", "movers-tasks12-robots8-s2"],
            "config": ["all runs"] * 2,
            "status": ["ok", "ok"],
            "per_feasible_s": [0.5, 2.0],
        }
    )
    fig, _ = drawn(monkeypatch, lambda: time_per_feasible_figure(table))
    renderer = FigureCanvasAgg(fig).get_renderer()  # the saved one's, closed with it
    picture = fig.bbox
    (ax,) = fig.axes
    for label in [*ax.get_xticklabels(), ax.yaxis.label, ax.title]:
        box = label.get_window_extent(renderer)
        assert picture.x0 <= box.x0 and box.x1 <= picture.x1, label.get_text()
        assert picture.y0 <= box.y0 and box.y1 <= picture.y1, label.get_text()
