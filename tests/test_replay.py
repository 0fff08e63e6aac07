"""`kanoa replay` (runner/replay/) on real recordings of sweeps/smoke.yaml.

Changed files are written the way the sweep writes them (runner.record.Recorder) from the
messages of a real file, with one value edited; aborted and truncated files are prefixes of a
real one, as a killed or timed-out variant leaves them.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import stormpy
from conftest import replay, rewrite
from mcap.reader import make_reader
from mcap.writer import Writer
from PIL import Image

from kanoa.language import parse, parse_file
from runner.record import problem_from_json, problem_to_json, read_run, recover
from runner.sweep import expand, load_sweep, settings_of

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "sweeps" / "problems"
SMOKE_FILES = ("movers-s1", "cleaner-s1", "wings-tasks2-robots2-s1", "warehouse-s1")


@pytest.fixture(autouse=True)
def wide_console(monkeypatch: pytest.MonkeyPatch) -> None:
    """rich sizes its tables to COLUMNS when not on a terminal: room for whole values."""
    monkeypatch.setenv("COLUMNS", "250")


def rewrite_raw(
    src: Path,
    dst: Path,
    run_data: Callable[[bytes], bytes | None] = lambda data: data,
    *,
    metadata: bool = True,
) -> Path:
    """Copy the messages (and, with `metadata`, the metadata) of `src` into `dst` with the plain
    mcap writer, which, unlike Recorder, writes any bytes: the /run message's go through
    `run_data` (None drops it)."""
    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        writer = Writer(out)
        writer.start(profile="kanoa", library="test")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            if channel.id not in channels:
                sid = schemas[schema.id] if schema is not None else 0
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, sid, dict(channel.metadata)
                )
            data: bytes | None = message.data
            if channel.topic == "/run":
                data = run_data(message.data)
                if data is None:
                    continue
            writer.add_message(channels[channel.id], message.log_time, data, message.log_time)
        for m in reader.iter_metadata() if metadata else ():
            writer.add_metadata(m.name, dict(m.metadata))
        writer.finish()
    return dst


def snapshot(folder: Path) -> dict[str, str]:
    """Every path under `folder`: the sha256 of a file's bytes, "folder" for a folder."""
    return {
        str(p.relative_to(folder)): "folder"
        if p.is_dir()
        else hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
    }


def assert_bad_input(code: int, out: str, err: str, named: Path | str) -> None:
    """Exit 2, nothing on stdout, one line on stderr: "error: NAMED: ...", no traceback."""
    assert code == 2, out + err
    assert out == "", out
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"error: {named}: "), err
    assert "Traceback" not in err


def summary_line(out: str) -> str:
    return out.strip().splitlines()[-1]


def cells_of(line: str) -> list[str]:
    """The cells of a row of a rich table."""
    return [c.strip() for c in line.strip().strip("│").split("│")]


# ---- re-check and re-run


@pytest.mark.parametrize("name", SMOKE_FILES)
def test_replay_of_a_real_run_finds_no_differences(
    smoke_results: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    path = smoke_results / f"{name}.mcap"
    run = read_run(path)
    # recorded with the explicit builder; replay re-checks the logged PRISM text with Storm's
    # own builder, and the sizes and values agree
    assert run["/run"][0]["params"]["search"]["builder"] == "explicit"
    code, out, err = replay(capsys, path)
    assert (code, err) == (0, ""), out + err
    models, evaluations = len(run["/model"]), len(run["/evaluation"])
    assert models > 0 and evaluations > 0
    assert summary_line(out) == (
        f"{models} models re-checked, {evaluations} evaluations compared: no differences"
    )


def test_a_changed_evaluation_objective_is_the_one_difference(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = smoke_results / "movers-s1.mcap"
    index = next(e["index"] for e in read_run(src)["/evaluation"] if e["feasible"])
    idle = next(e["objectives"]["idle"] for e in read_run(src)["/evaluation"] if e["feasible"])

    def change(topic: str, k: int, message: dict[str, Any]) -> None:
        if topic == "/evaluation" and message["index"] == index:
            message["objectives"]["idle"] += 1.0

    path = rewrite(src, tmp_path / "movers-s1.mcap", change)
    code, out, err = replay(capsys, path)
    assert (code, err) == (1, ""), out + err
    assert summary_line(out).endswith(": 1 difference")
    row = next(line for line in out.splitlines() if f"/evaluation[{index}]" in line)
    assert cells_of(row) == [
        "evaluation",
        f"/evaluation[{index}].objectives.idle",
        repr(idle + 1.0),
        repr(idle),
    ]


@pytest.mark.parametrize(
    ("field", "edit", "what"),
    [
        ("states", lambda v: v + 1, "model value"),
        ("success", lambda v: v / 2, "model value"),
        ("hash", lambda v: "0" * 16, "model hash"),
    ],
)
def test_a_changed_model_value_is_the_one_difference_with_models_only(
    smoke_results: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    field: str,
    edit: Callable[[Any], Any],
    what: str,
) -> None:
    src = smoke_results / "warehouse-s1.mcap"
    models = read_run(src)["/model"]
    # A hash that starts with a letter, which rich would take for a markup tag in [...].
    chosen = next((k for k, m in enumerate(models) if m["hash"][0] in "abcdef"), 0)
    logged = models[chosen]

    def change(topic: str, k: int, message: dict[str, Any]) -> None:
        if topic == "/model" and k == chosen:
            message[field] = edit(message[field])

    path = rewrite(src, tmp_path / "warehouse-s1.mcap", change)
    code, out, err = replay(capsys, path, "--models-only")
    assert (code, err) == (1, ""), out + err
    assert summary_line(out) == (
        f"{len(models)} models re-checked, 0 evaluations compared (models only, no re-run): "
        "1 difference"
    )
    where = f"/model[{edit(logged['hash']) if field == 'hash' else logged['hash']}].{field}"
    row = next(line for line in out.splitlines() if where in line)
    assert cells_of(row)[0] == what


def test_a_truncated_file_recovered_replays_its_prefix_without_differences(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    full = smoke_results / "cleaner-s1.mcap"
    data = full.read_bytes()
    logged = len(read_run(full)["/evaluation"])
    # cut where some evaluations are kept and some lost (where depends on the chunks' sizes)
    for k, fraction in enumerate((2, 3, 4, 6, 8)):
        cut = tmp_path / f"{k}" / "cleaner-s1.mcap.partial"
        cut.parent.mkdir()
        cut.write_bytes(data[: len(data) // fraction])
        code, _, err = replay(capsys, cut)
        assert code == 2 and "truncated" in err
        recovered = recover(cut, cut.parent / "cleaner-s1.recovered.mcap").dst
        run = read_run(recovered)
        assert run.status == "recovered"
        kept = len(run["/evaluation"])
        if 0 < kept < logged:
            break
    assert 0 < kept < logged and not run["/front"]
    code, out, err = replay(capsys, recovered)
    assert (code, err) == (0, ""), out + err
    assert summary_line(out) == (
        f"{len(run['/model'])} models re-checked, {kept} evaluations compared "
        "(the logged prefix of the run): no differences"
    )


def test_an_aborted_run_agrees_on_its_logged_evaluations(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = smoke_results / "cleaner-s1.mcap"
    run = read_run(src)
    until = run.log_times["/evaluation"][9]  # as if killed after the tenth candidate
    path = rewrite(src, tmp_path / "cleaner-s1.mcap", until=until, abort="time limit reached")
    assert path.name == "cleaner-s1.failed.mcap"
    code, out, err = replay(capsys, path)
    assert (code, err) == (0, ""), out + err
    assert "10 evaluations compared (the logged prefix of the run): no differences" in out

    # The prefix is held to the re-run: an evaluation it disagrees with is reported.
    def change(topic: str, k: int, message: dict[str, Any]) -> None:
        if topic == "/evaluation" and message["index"] == 3:
            message["models"] = ["0" * 16]

    changed = rewrite(src, tmp_path / "changed.mcap", change, until=until, abort="killed")
    code, out, _ = replay(capsys, changed)
    assert code == 1 and summary_line(out).endswith(": 1 difference")
    assert "/evaluation[3].models" in out


def test_the_rerun_stops_once_it_made_the_logged_evaluations(smoke_results: Path) -> None:
    from runner.replay import rerun, variant_of

    made = rerun(variant_of(read_run(smoke_results / "cleaner-s1.mcap")), stop_at=5)
    assert made.error is None
    assert [m["index"] for t, m in made.messages if t == "/evaluation"] == [0, 1, 2, 3, 4]
    assert "/front" not in {t for t, _ in made.messages}


def test_a_search_time_limit_is_replayed_as_the_logged_generations(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A time limit stops the search at a moment: taken literally (here a microsecond, so one
    generation), the re-run would stop elsewhere than the logged run did."""
    src = smoke_results / "cleaner-s1.mcap"
    generations = len(read_run(src)["/generation"])
    assert generations > 1

    def change(topic: str, k: int, message: dict[str, Any]) -> None:
        if topic == "/run":
            message["params"]["search"]["time_limit"] = 1e-6

    path = rewrite(src, tmp_path / "cleaner-s1.mcap", change)
    code, out, err = replay(capsys, path)
    assert (code, err) == (0, ""), out + err
    assert f"note: search time limit of 1e-06 s: re-run for the {generations} logged" in out
    assert summary_line(out).endswith(": no differences")


# ---- --list, --extract, --plan


def test_list_shows_the_runs_events(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = smoke_results / "cleaner-s1.mcap"
    run = read_run(path)
    code, out, err = replay(capsys, path, "--list")
    assert (code, err) == (0, ""), err
    info = run["/run"][0]
    for text in ("smoke", "cleaner-s1", info["code_version"], info["git_commit"] or "-"):
        assert text in out
    rows = [cells_of(line) for line in out.splitlines()]
    for g in run["/generation"]:
        assert [
            str(g["generation"]),
            str(g["evaluations"]),
            str(g["feasible"]),
            str(g["front_size"]),
            f"{g['hypervolume']:.6f}",
        ] in [row[:5] for row in rows]
    for t in run["/timing"]:
        assert [t["stage"], f"{t['seconds']:.3f}"] in rows
    for topic, count in run.counts().items():
        assert [topic, str(count)] in rows
    assert "Errors" not in out

    failed = rewrite(path, tmp_path / "cleaner-s1.mcap", abort="time limit of 60 s reached")
    code, out, _ = replay(capsys, failed, "--list")
    assert code == 0 and "Errors" in out and "time limit of 60 s reached" in out
    assert "aborted" in out


def test_extract_writes_a_model_storm_reads(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = smoke_results / "warehouse-s1.mcap"
    model = read_run(path)["/model"][-1]
    folder = tmp_path / "models"
    code, out, err = replay(capsys, path, "--model", model["hash"][:8], "--extract", folder)
    assert (code, err) == (0, ""), err
    prism, props = folder / f"{model['hash']}.prism", folder / f"{model['hash']}.props"
    assert prism.read_text() == model["text"]
    assert sorted(p.name for p in folder.iterdir()) == [prism.name, props.name]
    assert f"storm --prism {prism} --prop {props}" in out
    program = stormpy.parse_prism_program(str(prism))
    properties = stormpy.parse_properties(props.read_text(), program)
    assert len(properties) == 4
    mdp = stormpy.build_model(program, properties)
    success = stormpy.model_checking(mdp, properties[1]).get_value(mdp.initial_states[0])
    assert success == pytest.approx(model["success"], abs=1e-9)  # as logged


def test_extract_refuses_unknown_ambiguous_and_half_given_hashes(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = smoke_results / "wings-tasks2-robots2-s1.mcap"
    hashes = [m["hash"] for m in read_run(path)["/model"]]
    assert len(hashes) > 16  # so two of them share a first digit
    shared = next(h[0] for h in hashes if sum(g[0] == h[0] for g in hashes) > 1)
    matching = sum(h.startswith(shared) for h in hashes)
    folder = tmp_path / "out"
    for args, message in (
        (("--model", "ffffzzzz", "--extract", folder), f"0 of the {len(hashes)} logged models"),
        (("--model", shared, "--extract", folder), f"{matching} of the {len(hashes)}"),
        (("--extract", folder), "--extract DIR needs --model HASH"),
        (("--model", hashes[0]), "--model HASH needs --extract DIR"),
    ):
        code, out, err = replay(capsys, path, *args)
        assert code == 2 and out == ""
        assert len(err.strip().splitlines()) == 1 and message in err and str(path) in err
    assert not folder.exists()


def test_extract_leaves_the_same_files_alone_and_refuses_others(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = smoke_results / "warehouse-s1.mcap"
    model = read_run(path)["/model"][-1]
    folder = tmp_path / "models"
    prism, props = folder / f"{model['hash']}.prism", folder / f"{model['hash']}.props"
    args = ("--model", model["hash"], "--extract", folder)
    code, out, err = replay(capsys, path, *args)
    assert (code, err) == (0, ""), err

    # Extracted again: the same files, left as they are (not even rewritten).
    stats = {p: (p.stat().st_ino, p.stat().st_mtime_ns) for p in (prism, props)}
    before = snapshot(tmp_path)
    code, out, err = replay(capsys, path, *args)
    assert (code, err) == (0, ""), err
    assert "already there" in out and f"storm --prism {prism} --prop {props}" in out
    assert snapshot(tmp_path) == before
    assert {p: (p.stat().st_ino, p.stat().st_mtime_ns) for p in (prism, props)} == stats

    # One of them with other content: refused, and the other one is not written either.
    for changed, removed in ((prism, props), (props, prism)):
        changed.write_text("// my own edit\n")
        removed.unlink(missing_ok=True)
        before = snapshot(tmp_path)
        code, out, err = replay(capsys, path, *args)
        assert_bad_input(code, out, err, changed)
        assert "other content" in err
        assert snapshot(tmp_path) == before
        changed.unlink()

    # Half there: the missing one is written, the other left as it is.
    replay(capsys, path, *args)
    props.unlink()
    stat = (prism.stat().st_ino, prism.stat().st_mtime_ns)
    code, out, err = replay(capsys, path, *args)
    assert (code, err) == (0, ""), err
    assert (prism.stat().st_ino, prism.stat().st_mtime_ns) == stat
    assert props.exists() and sorted(p.name for p in folder.iterdir()) == [prism.name, props.name]


EXTRACT_FOLDERS: dict[str, tuple[str, str]] = {
    "a file": ("notes.txt", "is a file, not a folder"),
    "a link to a file": ("link.png", "is a file, not a folder"),
    "under a file": ("notes.txt/models", "notes.txt is a file"),
    "a missing folder of /proc": ("/proc/kanoa-replay-test/models", "cannot"),
    "/proc": ("/proc", "cannot write"),
}


@pytest.mark.parametrize("case", EXTRACT_FOLDERS)
def test_extract_refuses_a_folder_it_cannot_write(
    smoke_results: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    case: str,
) -> None:
    path = smoke_results / "warehouse-s1.mcap"
    model = read_run(path)["/model"][-1]
    work = work_folder(tmp_path)
    monkeypatch.chdir(work)
    name, message = EXTRACT_FOLDERS[case]
    before = snapshot(tmp_path)
    code, out, err = replay(capsys, path, "--model", model["hash"], "--extract", name)
    assert_bad_input(code, out, err, name)
    assert message in err, err
    assert snapshot(tmp_path) == before
    assert not Path("/proc/kanoa-replay-test").exists()
    assert not list(Path("/proc").glob(f"*{model['hash']}*"))


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes whatever the permission bits say")
def test_extract_refuses_a_locked_folder(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = smoke_results / "warehouse-s1.mcap"
    model = read_run(path)["/model"][-1]
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        for folder in (locked, locked / "models"):
            code, out, err = replay(capsys, path, "--model", model["hash"], "--extract", folder)
            assert_bad_input(code, out, err, folder)
            assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o755)


def test_plan_draws_a_front_point(
    smoke_results: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    path = smoke_results / "cleaner-s1.mcap"
    plan = read_run(path)["/front"][0]["points"][0]["plan"]
    monkeypatch.chdir(tmp_path)
    code, out, err = replay(capsys, path, "--plan", "0")
    assert (code, err) == (0, ""), err
    png = tmp_path / "cleaner-s1-plan-0.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "cleaner-s1-plan-0.png" in out
    rows = [cells_of(line) for line in out.splitlines()]
    for robot, steps in plan["robots"].items():
        for s in steps:
            cells = [robot, s["instance"], s["type"], s["location"]]
            assert [*cells, *(str(s[k]) for k in ("depart", "arrive", "start", "end"))] in rows
    elsewhere = tmp_path / "figures" / "plan.png"
    code, out, _ = replay(capsys, path, "--plan", "0", "--out", elsewhere)
    assert code == 0 and elsewhere.read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in elsewhere.parent.iterdir()) == ["plan.png"]  # no temp left


def test_plan_out_of_range_is_bad_input(
    smoke_results: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    path = smoke_results / "movers-s1.mcap"
    points = len(read_run(path)["/front"][0]["points"])
    monkeypatch.chdir(tmp_path)
    code, out, err = replay(capsys, path, "--plan", str(points))
    assert code == 2 and out == ""
    assert err.strip() == (
        f"error: {path}: --plan {points}: the logged front has points 0 to {points - 1}"
    )
    assert list(tmp_path.iterdir()) == []


def drawn_by_replay(path: Path) -> bool:
    with Image.open(path) as image:
        return image.format == "PNG" and image.text.get("Software") == "kanoa replay --plan"


def test_plan_draws_again_over_its_own_chart(
    smoke_results: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    path = smoke_results / "cleaner-s1.mcap"
    monkeypatch.chdir(tmp_path)
    png = tmp_path / "cleaner-s1-plan-0.png"
    for args in ((), (), ("--out", png), ("--out", "cleaner-s1-plan-0.png")):
        code, out, err = replay(capsys, path, "--plan", "0", *args)
        assert (code, err) == (0, ""), out + err
        assert drawn_by_replay(png)
    assert sorted(p.name for p in tmp_path.iterdir()) == [png.name]


PLAN_OUTS: dict[str, tuple[str, str]] = {
    # case: (--out, relative to the work folder unless absolute; what the error says)
    "not a png": ("plan.jpg", "ending in .png"),
    "no suffix": ("plan", "ending in .png"),
    "a folder": ("figures", "is a folder"),
    "a folder named .png": ("figures.png", "is a folder"),
    "under a file": ("notes.txt/plan.png", "notes.txt is a file"),
    "deep under a file": ("notes.txt/a/b/plan.png", "notes.txt is a file"),
    "another png": ("keep.png", "exists and was not written by kanoa replay; give another --out"),
    "another file": ("notes.png", "exists and was not written by kanoa replay"),
    "a link to another png": ("link.png", "symbolic link"),
    "a missing folder of /proc": ("/proc/kanoa-replay-test/plan.png", "cannot"),
    "in /proc": ("/proc/kanoa-replay-test.png", "cannot write"),
}


def work_folder(tmp_path: Path) -> Path:
    """A folder of the user's own files and folders, for an output to stay away from."""
    work = tmp_path / "work"
    work.mkdir()
    (work / "notes.txt").write_text("my notes\n")
    (work / "notes.png").write_text("not an image\n")
    Image.new("RGB", (4, 3), "red").save(work / "keep.png")  # a PNG, not drawn by replay
    (work / "link.png").symlink_to("keep.png")
    (work / "figures").mkdir()
    (work / "figures.png").mkdir()
    (work / "figures" / "old.png").write_bytes((work / "keep.png").read_bytes())
    return work


@pytest.mark.parametrize("case", PLAN_OUTS)
def test_plan_refuses_an_out_it_cannot_or_must_not_write(
    smoke_results: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    case: str,
) -> None:
    path = smoke_results / "cleaner-s1.mcap"
    work = work_folder(tmp_path)
    monkeypatch.chdir(work)
    name, message = PLAN_OUTS[case]
    before = snapshot(tmp_path)
    code, out, err = replay(capsys, path, "--plan", "0", "--out", name)
    assert_bad_input(code, out, err, name)
    assert message in err, err
    assert snapshot(tmp_path) == before
    assert (work / "link.png").readlink() == Path("keep.png")
    assert not Path("/proc/kanoa-replay-test").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes whatever the permission bits say")
def test_plan_refuses_a_folder_it_cannot_write(
    smoke_results: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    monkeypatch.chdir(locked)
    try:
        for args in ((), ("--out", locked / "plan.png"), ("--out", locked / "new" / "plan.png")):
            code, out, err = replay(capsys, smoke_results / "cleaner-s1.mcap", "--plan", "0", *args)
            assert code == 2 and out == "" and len(err.splitlines()) == 1, err
            assert err.startswith("error: ") and "Traceback" not in err
            assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o755)


# ---- bad input


@pytest.mark.parametrize("kind", ["missing", "foreign", "truncated", "directory"])
def test_bad_files_are_one_line_and_exit_2(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    path = tmp_path / "run.mcap"
    if kind == "foreign":
        path.write_text("ProblemSpecification { }\n")
    elif kind == "truncated":
        data = (smoke_results / "movers-s1.mcap").read_bytes()
        path.write_bytes(data[: len(data) * 2 // 3])
    elif kind == "directory":
        path.mkdir()
    before = sorted(tmp_path.iterdir())
    for mode in ((), ("--list",), ("--models-only",), ("--plan", "0")):
        code, out, err = replay(capsys, path, *mode)
        assert code == 2 and out == ""
        assert len(err.strip().splitlines()) == 1, err
        assert err.startswith(f"error: {path}: ") and "Traceback" not in err
    assert sorted(tmp_path.iterdir()) == before


def other_mcap(path: Path) -> Path:
    """An MCAP file of somebody else's: JSON messages on a channel of theirs, no kanoa metadata."""
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile="", library="someone else's recorder")
        schema = json.dumps({"type": "object"}).encode()
        channel = writer.register_channel(
            "/chatter", "json", writer.register_schema("Chatter", "jsonschema", schema)
        )
        for k in range(3):
            writer.add_message(channel, k + 1, json.dumps({"text": f"hello {k}"}).encode(), k + 1)
        writer.finish()
    return path


def _edit_run(edit: Callable[[dict[str, Any]], Any]) -> Callable[[bytes], bytes]:
    def run_data(data: bytes) -> bytes:
        message = json.loads(data)
        edit(message)
        return json.dumps(message).encode()

    return run_data


BOGUS_RUNS: dict[str, Callable[[bytes], bytes | None]] = {
    "no /run": lambda data: None,
    "no variant": _edit_run(lambda m: m.pop("variant")),
    "no params": _edit_run(lambda m: m.pop("params")),
    "no seed": _edit_run(lambda m: m.pop("seed")),
    "a text seed": _edit_run(lambda m: m.update(seed="one")),
    "a boolean seed": _edit_run(lambda m: m.update(seed=True)),
    "text params": _edit_run(lambda m: m.update(params="fast")),
    "a number variant": _edit_run(lambda m: m.update(variant=3)),
    "/run a list": lambda data: b"[1, 2, 3]",
}


@pytest.mark.parametrize("kind", ["another recorder's", "no kanoa metadata", *BOGUS_RUNS])
def test_an_mcap_file_that_is_not_a_kanoa_recording_is_refused_in_every_mode(
    smoke_results: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    kind: str,
) -> None:
    src = smoke_results / "movers-s1.mcap"
    path = tmp_path / "run.mcap"
    if kind == "another recorder's":
        other_mcap(path)
    elif kind == "no kanoa metadata":
        rewrite_raw(src, path, metadata=False)
    else:
        rewrite_raw(src, path, BOGUS_RUNS[kind])
    assert read_run(path).messages  # a sound MCAP file: only its content is foreign
    model = read_run(src)["/model"][0]["hash"]
    monkeypatch.chdir(tmp_path)
    before = snapshot(tmp_path)
    for mode in (
        (),
        ("--models-only",),
        ("--list",),
        ("--plan", "0"),
        ("--model", model, "--extract", tmp_path / "models"),
    ):
        code, out, err = replay(capsys, path, *mode)
        assert_bad_input(code, out, err, path)
        assert "not a kanoa recording" in err, (mode, err)
    assert snapshot(tmp_path) == before


def test_a_raw_copy_of_a_recording_replays(
    smoke_results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The helper the tests above break files with keeps a file a recording by itself."""
    path = rewrite_raw(smoke_results / "movers-s1.mcap", tmp_path / "movers-s1.mcap")
    code, out, err = replay(capsys, path, "--models-only")
    assert (code, err) == (0, ""), out + err
    code, out, err = replay(capsys, path, "--list")
    assert (code, err) == (0, ""), out + err


def test_conflicting_options_are_bad_input(
    smoke_results: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = smoke_results / "movers-s1.mcap"
    for args in (("--list", "--models-only"), ("--out", "x.png"), ("--list", "--plan", "0")):
        code, out, err = replay(capsys, path, *args)
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err


# ---- rebuilding the variant


def test_problem_from_json_inverts_problem_to_json() -> None:
    problems = [parse_file(p) for p in sorted(PROBLEMS.glob("*.mydsl"))]
    assert len(problems) >= 3
    # Work areas with an unbounded side: infinities are recorded as null.
    text = (PROBLEMS / "hospital.mydsl").read_text()
    areas = "all robots work in y greater than 2.0\nrobot r1 work between x [0.0, 20.0]"
    problems.append(parse(text.replace("time available: 100", f"time available: 100\n{areas}")))
    assert problems[-1].constraints.areas
    for p in problems:
        doc = problem_to_json(p)
        back = problem_from_json(doc, p.file)
        assert back == p and back.file == p.file
        assert problem_to_json(back) == doc
        assert problem_to_json(problem_from_json(problem_to_json(back))) == doc


def test_the_logged_variant_is_the_swept_one(smoke_results: Path) -> None:
    from runner.replay import variant_of

    swept = {v.name: v for v in expand(load_sweep(ROOT / "sweeps" / "smoke.yaml"))}
    for name in SMOKE_FILES:
        v = variant_of(read_run(smoke_results / f"{name}.mcap"))
        original = swept[name]
        assert v.problem == original.problem and v.params == original.params
        assert v.settings == original.settings == settings_of(original.params["search"], v.seed)
        assert (v.semantics, v.seed, v.process_seconds, v.memory_limit_mb) == (
            original.semantics,
            original.seed,
            original.process_seconds,
            original.memory_limit_mb,
        )


def test_rewrite_keeps_a_file_intact(smoke_results: Path, tmp_path: Path) -> None:
    """The helper the tests edit files with changes nothing by itself."""
    src = smoke_results / "warehouse-s1.mcap"
    copy_ = rewrite(src, tmp_path / "warehouse-s1.mcap")
    assert read_run(copy_).messages == read_run(src).messages
