"""Seeds summarised and configurations compared (runner/report/compare.py) by `kanoa report`, on
real recordings: the medians and ratios against the per-run figures, the configuration labels, and
the HTML page sorted and filtered in a real headless browser where one is installed."""

from __future__ import annotations

import io
import math
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT
from matplotlib import image
from rich.console import Console

from runner.execute import run_sweep
from runner.report import efficiency, write_report
from runner.report.compare import axis_family, axis_values, spread, variant_family
from runner.sweep import expand, load_sweep

COMPARED = ("pareto_size", "hv_ratio", "wall_s", "per_feasible_s")

# One problem (the hospital's cleaner over rooms 2-3) under two strategies, two seeds each: a
# sweep that compares itself, as sweeps/compare.yaml does on the paper's variants.
TWO_STRATEGIES = f"""name: two
problem: {ROOT / "sweeps" / "problems" / "hospital.mydsl"}
search: {{strategy: direct, population: 8, generations: 3, semantics: kanoa}}
seeds: [1, 2]
reference: exact
variants:
  - name: cleaner-direct
    mission: [m3, m4]
    robots: [r3, r4]
  - name: cleaner-pool
    mission: [m3, m4]
    robots: [r3, r4]
    search: {{strategy: pool, allocations: 4, orders: 2}}
  - name: movers
    mission: [m1, m2]
    robots: [r1, r2]
"""


@pytest.fixture(scope="module")
def two_strategies(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("two")
    sweep = folder / "two.yaml"
    sweep.write_text(TWO_STRATEGIES)
    summary = run_sweep(
        expand(load_sweep(sweep)), "two", folder / "run", console=Console(file=io.StringIO())
    )
    assert all(o.status == "ok" for o in summary.outcomes), summary.outcomes
    return folder / "run"


def test_names_split_into_family_axis_values_and_seed() -> None:
    assert variant_family("floor36-s2") == "floor36"
    assert axis_family("wings-tasks2-robots2-t40-s1") == "wings"
    assert axis_values("wings-tasks2-robots2-t40-s1") == ("tasks2 robots2", "t40")
    assert axis_values("chains-depth8-t120-s3") == ("depth8", "t120")
    assert axis_family("v1-s1") == "v1" and axis_values("v1-s1") == ("", "")
    assert axis_family("cleaner-direct-s2") == "cleaner-direct"
    assert spread(0.995, 0.989, 0.999, "ratio") == "0.995 [0.989-0.999]"
    assert spread(19.0, 19.0, 19.0, "count") == "19"
    assert spread(math.nan, math.nan, math.nan, "") == ""


def test_one_sweep_with_two_strategies_compares_them(two_strategies: Path) -> None:
    """Runs of one problem under `direct` and `pool` are one variant in two configurations,
    labelled by the setting that differs; a problem run once is a variant alone. Medians and
    ratios are those of the per-run figures."""
    eff = efficiency([two_strategies])
    table = eff.table
    labels = dict(zip(table["variant"], table["config"], strict=True))
    assert labels["cleaner-direct-s1"] == labels["cleaner-direct-s2"] == "strategy=direct"
    pool = "allocations=4 orders=2 strategy=pool"  # what pool reads, and direct does not
    assert labels["cleaner-pool-s1"] == pool and labels["movers-s2"] == "strategy=direct"
    # the same problem: the cleaners' rows share it, the movers' do not
    problems = dict(zip(table["variant"], table["problem"], strict=True))
    assert problems["cleaner-direct-s1"] == problems["cleaner-pool-s2"] != problems["movers-s1"]

    from runner.report.compare import comparison, summary

    summarised = summary(table)
    rows = zip(summarised["variant"], summarised["config"], summarised["runs"], strict=True)
    assert sorted(rows) == [
        ("cleaner-direct", "strategy=direct", 2),
        ("cleaner-pool", pool, 2),
        ("movers", "strategy=direct", 2),
    ]
    compared = comparison(summarised)
    assert compared is not None and list(compared["variant"]) == ["cleaner-direct", "movers"]
    row = compared.set_index("variant").loc["cleaner-direct"]
    for column in COMPARED:
        by = table["variant"].str.startswith
        direct = float(np.median(table[by("cleaner-direct")][column].astype(float)))
        pooled = float(np.median(table[by("cleaner-pool")][column].astype(float)))
        assert row[f"strategy=direct: {column}"] == pytest.approx(direct)
        assert row[f"{pool}: {column}"] == pytest.approx(pooled)
        assert row[f"{pool}: {column} ratio"] == pytest.approx(pooled / direct)
    # the exact front is the reference: direct finds it; the pool of 4 allocations of 2
    # orders each does not (only points the exact front dominates)
    assert row["strategy=direct: hv_ratio"] == pytest.approx(1.0)
    assert row[f"{pool}: hv_ratio"] < 1.0
    moved = compared.set_index("variant").loc["movers"]
    assert math.isnan(moved[f"{pool}: pareto_size"])  # never run under pool


def test_two_results_compare_side_by_side(smoke_results: Path, tmp_path: Path) -> None:
    """`kanoa report A B`: each results folder is a configuration, named by the shortest
    distinct tails of its path; the same recordings twice compare with ratios of 1."""
    again = tmp_path / "again" / "run"
    shutil.copytree(smoke_results, again)
    eff = efficiency([smoke_results, again])
    assert len(eff.table) == 8
    configs = list(dict.fromkeys(eff.table["config"]))
    assert configs[1] == "again/run" and configs[0].endswith("/run") and len(configs) == 2
    out = tmp_path / "report"
    write_report(eff, out)
    markdown = (out / "efficiency.md").read_text()
    assert "## Configurations compared" in markdown
    from runner.report.compare import comparison, summary

    compared = comparison(summary(eff.table))
    assert compared is not None and len(compared) == 4
    for column in ("pareto_size", "wall_s"):
        assert (compared[f"again/run: {column} ratio"] == 1.0).all()


def _browser() -> str | None:
    return next(
        (b for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)), None
    )


@pytest.mark.skipif(_browser() is None, reason="no headless Chromium (apt-get install chromium)")
def test_the_page_sorts_and_filters_in_a_real_browser(two_strategies: Path, tmp_path: Path) -> None:
    """The page as a browser runs it: a view linked by its address (#sort=...&filter=...)
    goes through the same code as a click on a heading and typing in the filter box; the
    rows come out sorted by wall time, those without "pool" hidden; no table is wider than
    the page (the page marks those that are). A screenshot at 1280 pixels is not blank and
    nothing reaches its right edge."""
    out = tmp_path / "report"
    write_report(efficiency([two_strategies]), out)
    page = (out / "report.html").as_uri() + "#sort=runs:wall s:desc&filter=runs:pool"
    browser = _browser()
    assert browser is not None
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars"]
    flags.append("--window-size=1280,2000")
    dom = subprocess.run(
        [browser, *flags, "--dump-dom", page], capture_output=True, text=True, timeout=120
    ).stdout
    runs = dom[dom.index('id="runs"') :]
    runs = runs[: runs.index("</table>")]
    rows = re.findall(r"<tr([^>]*)>(.*?)</tr>", runs, re.S)[1:]  # below the headings
    heads = re.findall(r"<th[^>]*>(.*?)</th>", runs)
    wall = heads.index("wall s")
    shown, walls = [], []
    for attributes, cells in rows:
        values = re.findall(r'<td[^>]*data-value="([^"]*)"', cells)
        if "hidden" not in attributes:
            shown.append(values[0])
            walls.append(float(values[wall]))
    assert sorted(shown) == ["cleaner-pool-s1", "cleaner-pool-s2"]
    assert walls == sorted(walls, reverse=True)
    assert len(rows) == 6
    assert 'class="scroll"' in dom
    assert not re.search(r'<div class="scroll wide"', dom)  # every table fits 1280 pixels
    shot = tmp_path / "page.png"
    subprocess.run(
        [browser, *flags, f"--screenshot={shot}", (out / "report.html").as_uri()],
        capture_output=True,
        timeout=120,
        check=True,
    )
    pixels = image.imread(str(shot))[..., :3]
    assert pixels.shape[1] == 1280
    assert (pixels < 0.9).any()  # text and figures drawn
    assert (pixels[:, -16:] > 0.97).all()  # nothing at the right edge


def test_the_comparison_table_shows_each_configuration_with_ratios_to_the_first(
    two_strategies: Path,
) -> None:
    """What `kanoa report` prints: per variant its configurations one under another, the
    first's medians bare, the others' with their ratios; a configuration never run is '-'."""
    from rich.console import Console

    from runner.commands.report import comparison_table
    from runner.report.compare import comparison, summary

    summarised = summary(efficiency([two_strategies]).table)
    compared = comparison(summarised)
    assert compared is not None
    configs = list(dict.fromkeys(summarised["config"]))
    pool = "allocations=4 orders=2 strategy=pool"
    assert configs == ["strategy=direct", pool]
    console = Console(file=io.StringIO(), width=250, record=True)
    console.print(comparison_table(compared, configs))
    text = console.export_text()
    assert "ratios to strategy=direct" in text
    lines = [x.rstrip() for x in text.splitlines()[1:] if x.strip()]
    assert lines[0].split() == ["variant", "config", "front", "hv/ref", "wall", "s", "s/feasible"]
    rows = lines[1:]
    assert [r.split()[0] for r in rows[::2]] == ["cleaner-direct", "movers"]
    assert all(r.startswith(" ") and pool in r for r in rows[1::2])  # the variant named once
    assert all("strategy=direct" in r and "x)" not in r for r in rows[::2])  # bare medians
    row = compared.set_index("variant").loc["cleaner-direct"]
    size = f"{pool}: pareto_size"
    ratios = re.findall(r"\((\d+\.\d\d)x\)", rows[1])
    assert len(ratios) == len(COMPARED) and ratios[0] == f"{row[size + ' ratio']:.2f}"
    assert rows[3].split()[-len(COMPARED) :] == ["-"] * len(COMPARED)  # movers never pooled
