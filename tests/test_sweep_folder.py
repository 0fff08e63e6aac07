"""Nothing recorded is ever lost (runner/files/sweep_folder.py): which folders a sweep records into,
what a re-run keeps, and the commands that refuse to write over files they did not write.

Each data-loss sequence checks every pre-existing file byte for byte (sha256 before and after).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from cli_run import kanoa as run_kanoa

from runner.files.sweep_folder import SWEEP_OUTPUT, earlier_recordings, supersede
from runner.record import read_run

ROOT = Path(__file__).resolve().parent.parent
HOSPITAL = ROOT / "sweeps" / "problems" / "hospital.mydsl"


def tiny_sweep(folder: Path, *, generations: int = 2, limits: str = "{time: 60}") -> Path:
    """One small variant (the two movers, a few seconds): `movers-s1`."""
    path = folder / "tiny.yaml"
    path.write_text(
        f"name: tiny\nproblem: {HOSPITAL}\n"
        f"search: {{strategy: direct, population: 6, generations: {generations}}}\n"
        f"limits: {limits}\n"
        "variants:\n  - name: movers\n    mission: [m1, m2]\n    robots: [r1, r2]\n"
    )
    return path


def kanoa(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return run_kanoa(*args, cwd=cwd, columns=400)  # long paths stay on one line


def checksums(folder: Path) -> dict[str, str]:
    """Every file under `folder` (relative path -> sha256)."""
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def one_line_error(done: subprocess.CompletedProcess[str], *parts: str) -> str:
    """The command failed as bad input: exit 2, exactly one line on stderr, no traceback."""
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr)
    assert "Traceback" not in done.stderr + done.stdout
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, done.stderr
    for part in parts:
        assert part in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A sweep output folder holding a finished `movers-s1.mcap` (copy before changing it)."""
    base = tmp_path_factory.mktemp("recorded")
    out = base / "run"
    # in this process, as the tests that resume it run: a process of its own could import
    # another copy of the code (mutmut's mutants/ against the installed one), whose other
    # code version a resume redoes
    done = kanoa("sweep", str(tiny_sweep(base)), "--out", str(out), cwd=base)
    assert done.returncode == 0, done.stderr
    return out


def copy_of(recorded: Path, tmp_path: Path) -> tuple[Path, Path]:
    """A copy of the recorded folder and a sweep file beside it."""
    out = tmp_path / "run"
    shutil.copytree(recorded, out)
    return out, tmp_path


def test_a_new_folder_is_marked_as_the_sweeps_own(recorded: Path) -> None:
    marker = json.loads((recorded / "sweep.json").read_text())
    assert marker["kanoa"] == "sweep" and marker["sweep"] == "tiny"
    assert sorted(p.name for p in recorded.iterdir()) == ["movers-s1.mcap", "sweep.json"]
    assert SWEEP_OUTPUT.is_result(recorded)


@pytest.mark.slow
def test_a_changed_setting_keeps_the_earlier_recording_in_superseded(
    recorded: Path, tmp_path: Path
) -> None:
    out, base = copy_of(recorded, tmp_path)
    before = checksums(out)
    done = kanoa("sweep", str(tiny_sweep(base, generations=3)), "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "1 run, 0 skipped, 0 failed" in done.stdout
    after = checksums(out)
    # the earlier recording, byte for byte, under superseded/; the new one in its place
    assert after["superseded/movers-s1.mcap"] == before["movers-s1.mcap"]
    assert after["movers-s1.mcap"] != before["movers-s1.mcap"]
    assert after["sweep.json"] == before["sweep.json"]
    assert read_run(out / "movers-s1.mcap")["/run"][0]["params"]["search"]["generations"] == 3
    # the report reads the current recordings, and the superseded ones when pointed at them
    report = kanoa("report", str(out))
    assert report.returncode == 0, report.stderr
    assert "1 run, 0 skipped" in report.stdout
    old = kanoa("report", str(out / "superseded"), "--out", str(tmp_path / "old-report"))
    assert old.returncode == 0 and "1 run, 0 skipped" in old.stdout
    # a third setting: both earlier recordings are kept, numbered
    done = kanoa("sweep", str(tiny_sweep(base, generations=4)), "--out", str(out))
    assert done.returncode == 0, done.stderr
    third = checksums(out)
    assert third["superseded/movers-s1.mcap"] == before["movers-s1.mcap"]
    assert third["superseded/movers-s1-2.mcap"] == after["movers-s1.mcap"]


@pytest.mark.slow
def test_a_failing_rerun_never_removes_the_finished_recording(
    recorded: Path, tmp_path: Path
) -> None:
    out, base = copy_of(recorded, tmp_path)
    before = checksums(out)
    failing = tiny_sweep(base, limits="{time: 0.01}")
    done = kanoa("sweep", str(failing), "--out", str(out))
    assert done.returncode == 1, done.stderr  # a variant failed: the sweep says so
    assert "1 failed" in done.stdout and "time limit" in done.stdout
    after = checksums(out)
    for name, digest in before.items():
        assert after[name] == digest, name
    assert set(after) == {*before, "movers-s1.failed.mcap"}
    # failing again: the earlier failure moves aside, the finished recording stays
    failed = after["movers-s1.failed.mcap"]
    assert kanoa("sweep", str(failing), "--out", str(out)).returncode == 1
    again = checksums(out)
    assert again["movers-s1.mcap"] == before["movers-s1.mcap"]
    assert again["superseded/movers-s1.failed.mcap"] == failed
    assert set(again) == {*before, "movers-s1.failed.mcap", "superseded/movers-s1.failed.mcap"}


def test_force_redoes_a_variant_and_keeps_the_earlier_recording(
    recorded: Path, tmp_path: Path
) -> None:
    out, base = copy_of(recorded, tmp_path)
    before = checksums(out)
    done = kanoa("sweep", str(tiny_sweep(base)), "--out", str(out), "--force")
    assert done.returncode == 0 and "1 run, 0 skipped" in done.stdout
    after = checksums(out)
    assert after["superseded/movers-s1.mcap"] == before["movers-s1.mcap"]
    assert set(after) == {*before, "superseded/movers-s1.mcap"}


def test_a_folder_of_the_users_own_files_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "movers-s1.mcap").write_bytes(b"my own bytes")
    (out / "movers-s1.mcap.partial").write_bytes(b"\x89MCAP0\r\nhalf of something")
    (out / "notes.txt").write_text("keep me")
    before = checksums(out)
    done = kanoa("sweep", str(tiny_sweep(tmp_path)), "--out", str(out))
    one_line_error(done, f"--out {out}", "not an earlier kanoa sweep result", "notes.txt")
    assert checksums(out) == before
    # recordings alone, without the sweep's marker, are not a sweep's output either
    (out / "notes.txt").unlink()
    before = checksums(out)
    one_line_error(kanoa("sweep", str(tiny_sweep(tmp_path)), "--out", str(out)), "movers-s1")
    assert checksums(out) == before
    # nor is a marker of the user's own (not written by kanoa)
    (out / "sweep.json").write_text('{"mine": true}')
    before = checksums(out)
    one_line_error(kanoa("sweep", str(tiny_sweep(tmp_path)), "--out", str(out)), "sweep.json")
    assert checksums(out) == before


def test_another_sweeps_output_is_refused(recorded: Path, tmp_path: Path) -> None:
    out, base = copy_of(recorded, tmp_path)
    other = base / "other.yaml"
    other.write_text(tiny_sweep(base).read_text().replace("name: tiny", "name: other"))
    before = checksums(out)
    done = kanoa("sweep", str(other), "--out", str(out))
    one_line_error(done, "is an output of sweep 'tiny', not 'other'")
    assert checksums(out) == before


def test_bad_output_paths_are_one_line_errors_and_create_nothing(tmp_path: Path) -> None:
    sweep = tiny_sweep(tmp_path)
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    before = checksums(tmp_path)
    one_line_error(kanoa("sweep", str(sweep), "--out", str(a_file)), "is a file, not a folder")
    one_line_error(
        kanoa("sweep", str(sweep), "--out", str(a_file / "run")),
        "is a file, so no folder can be made under it",
    )
    one_line_error(kanoa("sweep", str(sweep), "--out", "/proc/kanoa-run"), "/proc/kanoa-run")
    assert checksums(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt", "tiny.yaml"]


def test_resume_and_scheduler_misuse_are_errors(tmp_path: Path) -> None:
    sweep = tiny_sweep(tmp_path)
    done = kanoa("sweep", str(sweep), "--resume", cwd=tmp_path)
    one_line_error(done, "no earlier run of sweep 'tiny'", "--resume")
    done = kanoa("sweep", str(sweep), "--out", str(tmp_path / "new"), "--resume")
    one_line_error(done, "is no earlier output to resume")
    for out in ((), ("--out", str(tmp_path / "new"))):  # a dry run says so too, not exit 0
        done = kanoa("sweep", str(sweep), "--resume", "--dry-run", *out, cwd=tmp_path)
        one_line_error(done, "resume")
        assert done.stdout == ""
    done = kanoa("sweep", str(sweep), "--scheduler", "tcp://127.0.0.1:8786")
    one_line_error(done, "--scheduler", "applies to --backend dask only")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.yaml"]


def test_resume_continues_the_latest_output_of_the_sweep(recorded: Path, tmp_path: Path) -> None:
    base = tmp_path / "results" / "tiny"
    base.mkdir(parents=True)
    shutil.copytree(recorded, base / "20260101-000000")
    (base / "20260102-000000").mkdir()  # empty: not an output of the sweep
    done = kanoa("sweep", str(tiny_sweep(tmp_path)), "--resume", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "0 run, 1 skipped" in done.stdout and "20260101-000000" in done.stdout


def test_report_refuses_a_folder_of_the_users_own_files(recorded: Path, tmp_path: Path) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "efficiency.csv").write_text("my,own\n1,2\n")
    (out / "report.html").write_text("<p>my report</p>")
    before = checksums(out)
    done = kanoa("report", str(recorded), "--out", str(out))
    one_line_error(done, f"--out {out}", "not an earlier kanoa report result")
    assert checksums(out) == before
    # a report.json of the user's own does not make the folder the report's
    (out / "report.json").write_text("{}")
    before = checksums(out)
    one_line_error(kanoa("report", str(recorded), "--out", str(out)), "report.json")
    assert checksums(out) == before


def test_supersede_moves_only_the_variants_own_recordings(tmp_path: Path) -> None:
    names = [
        "v-s1.mcap",
        "v-s1.failed.mcap",
        "v-s1-2.failed.mcap",
        "v-s1.recovered.mcap",
        "v-s1.mcap.partial.interrupted",
        "v-s1.mcap.partial",  # being written: never moved
        "v-s10.mcap",  # another variant
        "v-s1-x-s1.failed.mcap",  # another variant whose name starts alike
    ]
    for k, name in enumerate(names):
        (tmp_path / name).write_bytes(bytes([k]))
        os.utime(tmp_path / name, ns=(k * 10**9, k * 10**9))
    kept = earlier_recordings(tmp_path, "v-s1", keep_finished=True)
    assert [p.name for p in kept] == names[1:5]
    moved = supersede(tmp_path, "v-s1", keep_finished=False)
    assert sorted(p.name for p in moved) == sorted(names[:5])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*names[5:], "superseded"])
    for k, name in enumerate(names[:5]):
        assert (tmp_path / "superseded" / name).read_bytes() == bytes([k])
