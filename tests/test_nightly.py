"""Nightly tracking: the comparison rule on synthetic histories, the history file, and the
command on real recordings (the `smoke_results` run)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from runner.nightly import (
    FIGURE_BY_NAME,
    FIGURES,
    HISTORY_COLUMNS,
    NightlyError,
    append_history,
    compare,
    history_rows,
    judge,
    main,
    one_per_variant,
    read_history,
    verdict,
)

ROOT = Path(__file__).resolve().parent.parent
VARIANTS = {"hospital-s1": 1.0, "v4-s1": 0.7, "wings-tasks4-robots4-s1": 2.5}  # size factors
TYPICAL = {  # one night's figures of a variant of size 1
    "wall_s": 20.0,
    "cpu_s": 9.0,
    "per_feasible_s": 0.03,
    "first_feasible_s": 0.05,
    "peak_memory_mb": 150.0,
    "states_mean": 12.0,
    "check_s": 0.004,
    "hypervolume": 0.6,
    "feasible": 500.0,
    "hv_ratio": 0.9,
    "igd_plus": 0.05,
    "travel_gap": 0.03,
    "idle_gap": 2.0,
}
NOISE = 0.025  # normal, so about +-5% (two standard deviations)


def night(rng: np.random.Generator, variant: str, figure: str) -> float:
    return TYPICAL[figure] * VARIANTS[variant] * (1 + rng.normal(0, NOISE))


def synthetic_history(runs: int = 8, seed: int = 7, host: str = "night") -> pd.DataFrame:
    """`runs` nights x 3 variants x every figure, with normal noise."""
    rng = np.random.default_rng(seed)
    start = pd.Timestamp("2026-11-01T02:00:00Z")
    rows = [
        (
            (start + pd.Timedelta(days=k)).isoformat(),
            f"commit{k}",
            host,
            "nightly",
            variant,
            figure.name,
            night(rng, variant, figure.name),
        )
        for k in range(runs)
        for variant in VARIANTS
        for figure in FIGURES
    ]
    return pd.DataFrame(rows, columns=list(HISTORY_COLUMNS))


def current_run(
    planted: dict[tuple[str, str], float] | None = None, seed: int = 99
) -> pd.DataFrame:
    """Tonight's efficiency table (the columns runner.nightly reads), each figure times its
    planted factor."""
    rng = np.random.default_rng(seed)
    planted = planted or {}
    rows = []
    for variant in VARIANTS:
        row: dict[str, object] = {"sweep": "nightly", "variant": variant, "status": "ok"}
        for figure in FIGURES:
            factor = planted.get((variant, figure.name), 1.0)
            row[figure.name] = night(rng, variant, figure.name) * factor
        rows.append(row)
    return pd.DataFrame(rows)


def flagged(findings: list) -> set[tuple[str, str, str]]:
    return {(f.variant, f.figure, f.kind) for f in findings}


# ---- the rule


def test_a_planted_slowdown_is_the_only_regression() -> None:
    history = synthetic_history()
    current = current_run({("v4-s1", "wall_s"): 1.5})
    findings = compare(history, current, window=5)
    assert flagged(findings) == {("v4-s1", "wall_s", "regression")}
    (f,) = findings
    last5 = history[(history.variant == "v4-s1") & (history.figure == "wall_s")].value.tail(5)
    assert f.baseline == pytest.approx(float(np.median(last5)))
    assert f.threshold >= 0.15 * f.baseline
    assert f.runs == 5
    assert f.change == pytest.approx(f.value / f.baseline - 1)


def test_a_normal_night_flags_nothing() -> None:
    findings = judge(synthetic_history(), current_run(), window=5)
    assert len(findings) == len(VARIANTS) * len(FIGURES)
    assert {f.kind for f in findings} == {"steady"}
    assert compare(synthetic_history(), current_run()) == []


@pytest.mark.parametrize(
    ("figure", "factor", "kind"),
    [
        ("per_feasible_s", 0.5, "improvement"),  # lower is better
        ("peak_memory_mb", 1.5, "regression"),
        ("hypervolume", 1.5, "improvement"),  # higher is better
        ("hypervolume", 0.5, "regression"),
        ("feasible", 0.5, "regression"),
    ],
)
def test_direction_of_each_figure(figure: str, factor: float, kind: str) -> None:
    current = current_run({("hospital-s1", figure): factor})
    assert flagged(compare(synthetic_history(), current)) == {("hospital-s1", figure, kind)}


def test_fewer_than_three_earlier_runs_gives_no_verdict() -> None:
    current = current_run({("v4-s1", "wall_s"): 3.0})
    young = synthetic_history(runs=2)
    assert compare(young, current) == []
    assert {f.kind for f in judge(young, current)} == {"building baseline"}
    assert all(math.isnan(f.baseline) for f in judge(young, current))
    # the third earlier run is enough
    assert flagged(compare(synthetic_history(runs=3), current)) == {
        ("v4-s1", "wall_s", "regression")
    }


def test_threshold_is_fifteen_percent_or_three_robust_deviations() -> None:
    wall = FIGURE_BY_NAME["wall_s"]
    # Steady runs: 15% of the baseline.
    steady = [10.0, 10.0, 10.0, 10.0, 10.0]
    assert verdict(wall, "v", 11.4, steady).kind == "steady"
    assert verdict(wall, "v", 11.6, steady).kind == "regression"
    assert verdict(wall, "v", 8.4, steady).kind == "improvement"
    assert verdict(wall, "v", 11.6, steady).threshold == pytest.approx(1.5)
    # Noisy runs: median 10, median absolute deviation 2, so 3 x 1.4826 x 2 = 8.8956.
    noisy = [10.0, 14.0, 6.0, 12.0, 8.0]
    assert verdict(wall, "v", 18.8, noisy).kind == "steady"
    assert verdict(wall, "v", 19.0, noisy).kind == "regression"
    assert verdict(wall, "v", 19.0, noisy).threshold == pytest.approx(3 * 1.4826 * 2, rel=1e-4)


def test_the_baseline_is_the_last_runs_of_the_window() -> None:
    # Five old slow nights (3x), then three normal ones: a normal night is steady against the
    # last 3, an improvement against all 8 (their median is the slow value).
    history = synthetic_history()
    dates = sorted(history.date.unique())
    old = history.date.isin(dates[:5]) & (history.figure == "wall_s")
    history.loc[old, "value"] *= 3
    shuffled = history.sample(frac=1, random_state=3)  # rows in any order: sorted by date
    assert compare(shuffled, current_run(), window=3) == []
    assert {f.figure for f in compare(shuffled, current_run(), window=8)} == {"wall_s"}
    assert {f.kind for f in compare(shuffled, current_run(), window=8)} == {"improvement"}


def test_the_baseline_comes_from_the_same_host() -> None:
    fast = synthetic_history(host="fast")
    slow = synthetic_history(host="slow", seed=8)
    slow["value"] = np.where(slow.figure == "wall_s", slow.value * 2, slow.value)
    history = pd.concat([fast, slow], ignore_index=True)
    current = current_run({(v, "wall_s"): 2.0 for v in VARIANTS})
    assert compare(history, current, host="slow") == []
    assert flagged(compare(history, current, host="fast")) == {
        (v, "wall_s", "regression") for v in VARIANTS
    }
    # a host with no runs of its own: the baseline is every host's (wall 1 on one, 2 on the
    # other), within whose spread the current 2.0 is steady; judged, not left to build one
    other = judge(history, current, host="new")
    assert len(other) == 3 * len(TYPICAL) and {f.kind for f in other} == {"steady"}
    assert {(f.variant, f.figure) for f in other} >= {(v, "wall_s") for v in VARIANTS}


def test_a_variant_that_did_not_finish_is_a_regression() -> None:
    current = current_run()
    current.loc[1, "status"] = "limit"
    current["error"] = ["", "time limit of 300 s reached", ""]
    findings = compare(synthetic_history(), current)
    assert flagged(findings) == {("v4-s1", "status", "regression")}
    assert findings[0].note == "limit: time limit of 300 s reached"
    rows = history_rows(current, date="2026-11-09T02:00:00+00:00", commit="c", host="h")
    assert set(rows.variant) == {"hospital-s1", "wings-tasks4-robots4-s1"}  # not recorded


def test_history_rows_are_tidy_and_skip_missing_figures() -> None:
    current = current_run()
    current.loc[0, "first_feasible_s"] = float("nan")
    rows = history_rows(current, date="2026-11-09T02:00:00+00:00", commit="c", host="h")
    assert list(rows.columns) == list(HISTORY_COLUMNS)
    assert len(rows) == len(VARIANTS) * len(FIGURES) - 1
    hospital = rows[rows.variant == "hospital-s1"]
    assert "first_feasible_s" not in set(hospital.figure)
    assert hospital.set_index("figure").value["wall_s"] == current.loc[0, "wall_s"]


def test_a_resumed_folder_counts_the_finished_file_of_a_variant() -> None:
    table = pd.DataFrame(
        {
            "sweep": ["nightly", "nightly", "nightly", "smoke"],
            "variant": ["v4-s1", "v4-s1", "v5-s1", "v4-s1"],
            "status": ["interrupted", "ok", "failed", "ok"],
            "file": ["v4-s1.recovered.mcap", "v4-s1.mcap", "v5-s1.failed.mcap", "x/v4-s1.mcap"],
        }
    )
    kept = one_per_variant(table)
    assert kept["file"].tolist() == ["v4-s1.mcap", "v5-s1.failed.mcap", "x/v4-s1.mcap"]


# ---- the history file


def test_history_round_trip_appends_without_rewriting(tmp_path: Path) -> None:
    path = tmp_path / "results" / "history.csv"
    assert read_history(path).empty
    history = synthetic_history(runs=4)
    first, second = history.iloc[:50], history.iloc[50:]
    append_history(path, first)
    before = path.read_bytes()
    append_history(path, second)
    assert path.read_bytes().startswith(before)
    assert path.read_text().count("date,commit,host") == 1
    back = read_history(path)
    assert back["value"].tolist() == pytest.approx(history["value"].tolist(), rel=1e-15)
    assert back["date"].tolist() == history["date"].tolist()


@pytest.mark.parametrize(
    ("text", "where"),
    [
        ("date,commit,host,sweep,variant,figure,value\n2026-11-01,c,h,n,v,wall_s,1\n", None),
        ("date,commit,host,sweep,variant,figure\n", ":1:"),
        (
            "date,commit,host,sweep,variant,figure,value\n"
            "2026-11-01,c,h,n,v,wall_s,1\n2026-11-02,c,h,n,v,wall_s,fast\n",
            ":3: value 'fast'",
        ),
        (
            "date,commit,host,sweep,variant,figure,value\n"
            "2026-11-01,c,h,n,v,wall_s,1\n\n2026-11-02,c,h,n,v,wall_s\n",
            ":4: expected 7 fields, found 6",
        ),
        (
            "date,commit,host,sweep,variant,figure,value\nyesterday,c,h,n,v,wall_s,1\n",
            ":2: date 'yesterday'",
        ),
    ],
)
def test_a_malformed_history_names_file_and_line(tmp_path: Path, text: str, where: str) -> None:
    path = tmp_path / "history.csv"
    path.write_text(text)
    if where is None:
        assert read_history(path)["value"].tolist() == [1.0]
        return
    with pytest.raises(NightlyError) as e:
        read_history(path)
    assert str(e.value).startswith(f"{path}{where.split(' ')[0]}")
    assert where in str(e.value)
    assert "\n" not in str(e.value)


# ---- the command on real recordings


def _run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.slow
def test_first_runs_append_rows_and_exit_0(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    monkeypatch.setenv("COLUMNS", "160")
    history, trends = tmp_path / "history.csv", tmp_path / "trends"
    args = ["--no-run", "--results", str(smoke_results), "--history", str(history)]
    args += ["--trends", str(trends)]
    code, out, err = _run(args, capsys)
    assert (code, err) == (0, "")
    assert "building baseline" in out
    first = read_history(history)
    assert set(first.variant) == {
        p.name.removesuffix(".mcap") for p in smoke_results.glob("*.mcap")
    }
    assert set(first.sweep) == {"smoke"}
    assert set(first.figure) <= {f.name for f in FIGURES}
    assert {"wall_s", "cpu_s", "hypervolume", "feasible"} <= set(first.figure)
    # The same recordings judged again: not appended twice, and not compared with themselves.
    before = history.read_bytes()
    code, out, err = _run(args, capsys)
    assert (code, err) == (0, "") and history.read_bytes() == before
    assert "not appended again" in out and "0 steady" in out
    # Three earlier nights equal to tonight: a baseline, and tonight is steady throughout.
    history.unlink()
    for k in range(3):
        append_history(history, first.assign(date=f"2026-11-0{k + 1}T02:00:00+00:00"))
    code, out, err = _run(args, capsys)
    assert (code, err) == (0, "")
    assert len(read_history(history)) == 4 * len(first)
    assert "0 regressions" in out and "0 building baseline" in out
    for figure in FIGURES:
        assert (trends / f"{figure.name}.png").read_bytes()[:4] == b"\x89PNG"


def test_a_planted_regression_in_the_history_exits_1(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    from runner.report import efficiency

    monkeypatch.setenv("COLUMNS", "160")
    table = efficiency([smoke_results]).table
    tonight = history_rows(table, date="", commit="", host="")
    # Three earlier nights on another host, equal to tonight except the movers' wall time,
    # which was half of tonight's: tonight is twice as slow.
    nights = []
    for k in range(3):
        rows = tonight.assign(date=f"2026-11-0{k + 1}T02:00:00+00:00", host="elsewhere")
        slower = (rows.variant == "movers-s1") & (rows.figure == "wall_s")
        nights.append(rows.assign(value=np.where(slower, rows.value / 2, rows.value)))
    history = tmp_path / "history.csv"
    append_history(history, pd.concat(nights, ignore_index=True))
    args = ["--no-run", "--results", str(smoke_results), "--history", str(history)]
    code, out, err = _run([*args, "--trends", str(tmp_path / "trends")], capsys)
    assert (code, err) == (1, "")
    assert "1 regressions, 0 improvements" in out
    line = next(line for line in out.splitlines() if "movers-s1" in line)
    assert "wall_s" in line and "regression" in line and "+100%" in line
    assert len(read_history(history)) == 4 * len(tonight)  # tonight was still appended


def test_a_malformed_history_exits_2_with_one_line(smoke_results: Path, tmp_path: Path) -> None:
    history = tmp_path / "history.csv"
    history.write_text("date,commit,host,sweep,variant,figure,value\n2026-11-01,c,h,n,v,wall_s,\n")
    before = history.read_bytes()
    trends = tmp_path / "trends"
    cmd = [sys.executable, "-m", "runner.nightly", "--no-run", "--results", str(smoke_results)]
    cmd += ["--history", str(history), "--trends", str(trends)]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert f"{history}:2: value ''" in done.stderr
    assert history.read_bytes() == before
    assert not trends.exists()


def test_bad_results_and_arguments_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    history = tmp_path / "history.csv"
    common = ["--no-run", "--history", str(history), "--trends", str(tmp_path / "trends")]
    code, _, err = _run([*common, "--results", str(tmp_path / "absent")], capsys)
    assert code == 2 and "absent" in err and err.count("\n") == 1
    foreign = tmp_path / "night"
    foreign.mkdir()
    (foreign / "movers-s1.mcap").write_text("not a recording\n")
    code, _, err = _run([*common, "--results", str(foreign)], capsys)
    assert code == 2 and "movers-s1.mcap" in err and err.count("\n") == 1
    bad_sweep = tmp_path / "bad.yaml"
    bad_sweep.write_text("name: bad\nproblem: problems/absent.mydsl\n")
    code, _, err = _run(["--sweep", str(bad_sweep), *common[1:]], capsys)
    assert code == 2 and "bad.yaml" in err and err.count("\n") == 1
    with pytest.raises(SystemExit) as e:
        main([*common, "--window", "2"])
    assert e.value.code == 2
    assert "--window" in capsys.readouterr().err
    assert not history.exists() and not (tmp_path / "trends").exists()


def test_nightly_never_writes_over_files_it_did_not_write(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "wall_s.png").write_bytes(b"my own plot")
    (mine / "trends.json").write_text("{}")  # a marker of the user's own, not nightly's
    text = tmp_path / "notes.txt"
    text.write_text("my notes")
    before = {p: p.read_bytes() for p in (*mine.iterdir(), text)}
    common = ["--no-run", "--results", str(smoke_results)]
    history = tmp_path / "history.csv"
    cases = [
        (["--history", str(history), "--trends", str(mine)], f"--trends {mine}"),
        (["--history", str(text / "history.csv")], "is a file, so no file can be made"),
        (["--history", str(mine)], "is a folder, not"),
        (["--history", str(text)], "not a history file"),
        (["--history", str(history), "--trends", str(text)], "is a file, not a folder"),
    ]
    for extra, expected in cases:
        code, out, err = _run([*common, *extra], capsys)
        assert code == 2 and err.count("\n") == 1 and expected in err, (extra, err)
        assert "Traceback" not in out + err
    assert {p: p.read_bytes() for p in (*mine.iterdir(), text)} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine", "notes.txt"]
    # its own trends folder is replaced whole, night after night
    trends = tmp_path / "trends"
    for _ in range(2):
        code, _, err = _run([*common, "--history", str(history), "--trends", str(trends)], capsys)
        assert (code, err) == (0, "")
    assert sorted(p.name for p in trends.iterdir()) == sorted(
        [*(f"{f.name}.png" for f in FIGURES), "trends.json"]
    )


def test_a_worse_front_is_flagged_as_a_quality_drop(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    """Three nights found the reference front (ratio 1, IGD+ 0); tonight's reference holds a
    point the search cannot find (failure 0.01), so tonight's front scores worse on both."""
    import io

    from rich.console import Console

    from runner.execute import run_sweep
    from runner.report import efficiency
    from runner.sweep import expand, load_sweep

    monkeypatch.setenv("COLUMNS", "200")
    better = tmp_path / "better.csv"
    better.write_text("failure_probability,idle,travel\n0.01,0,30\n")
    sweep = tmp_path / "night.yaml"
    sweep.write_text(
        f"name: night\nproblem: {ROOT / 'sweeps' / 'problems' / 'hospital.mydsl'}\n"
        "search: {strategy: direct, population: 8, generations: 4}\n"
        "variants:\n  - name: movers\n    reference: better.csv\n"
        "    mission: [m1, m2]\n    robots: [r1, r2]\n"
    )
    folder = tmp_path / "run"
    run_sweep(expand(load_sweep(sweep)), "night", folder, console=Console(file=io.StringIO()))
    table = efficiency([folder]).table
    assert table["hv_ratio"].iloc[0] < 0.8 and table["igd_plus"].iloc[0] > 0.2
    tonight = history_rows(table, date="", commit="", host="")
    assert {"hv_ratio", "igd_plus"} <= set(tonight.figure)
    nights = []
    for k in range(3):
        rows = tonight.assign(date=f"2026-11-0{k + 1}T02:00:00+00:00", host="elsewhere")
        perfect = rows.figure.map({"hv_ratio": 1.0, "igd_plus": 0.0})
        nights.append(rows.assign(value=perfect.fillna(rows.value)))
    history = tmp_path / "history.csv"
    append_history(history, pd.concat(nights, ignore_index=True))
    args = ["--no-run", "--results", str(folder), "--history", str(history)]
    code, out, err = _run([*args, "--trends", str(tmp_path / "trends")], capsys)
    assert (code, err) == (1, "")
    flagged = {
        figure
        for line in out.splitlines()
        if "regression" in line and "movers-s1" in line
        for figure in ("hv_ratio", "igd_plus")
        if figure in line
    }
    assert flagged == {"hv_ratio", "igd_plus"}, out


@pytest.mark.slow
def test_a_real_nightly_run_of_part_of_the_nightly_sweep(tmp_path: Path) -> None:
    """`python -m runner.nightly` as make runs it, on sweeps/nightly.yaml cut to two of its
    quickest variants (the whole takes minutes): the variants run and are recorded, the
    history gets their rows, the first night builds baselines, and it exits 0. The file
    itself loads and expands into the 23 variants its header counts."""
    import yaml

    from runner.sweep import expand, load_sweep

    nightly_file = ROOT / "sweeps" / "nightly.yaml"
    assert len(expand(load_sweep(nightly_file))) == 23
    doc = yaml.safe_load(nightly_file.read_text())
    doc["problem"] = str((nightly_file.parent / doc["problem"]).resolve())
    doc["variants"] = [v for v in doc["variants"] if v["name"] in ("v1", "warehouse")]
    for v in doc["variants"]:  # one seed each; problem files where the sweep file is
        v["seeds"] = [1]
        if "problem" in v:
            v["problem"] = str((nightly_file.parent / v["problem"]).resolve())
    part = tmp_path / "nightly.yaml"
    part.write_text(yaml.safe_dump(doc))
    history, results = tmp_path / "history.csv", tmp_path / "run"
    args = ["--sweep", str(part), "--history", str(history), "--results", str(results)]
    done = subprocess.run(
        [sys.executable, "-m", "runner.nightly", *args, "--trends", str(tmp_path / "trends")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        env={**os.environ, "COLUMNS": "160"},
    )
    assert done.returncode == 0, done.stderr
    names = ["v1-s1", "warehouse-s1"]
    assert sorted(p.name for p in results.glob("*.mcap")) == [f"{n}.mcap" for n in names]
    rows = read_history(history)
    assert sorted(set(rows.variant)) == names and set(rows.sweep) == {"nightly"}
    assert "building baseline" in done.stdout and "0 regressions" in done.stdout
