"""The efficiency table: one row per recorded variant, read from its MCAP file (the columns
are `COLUMNS`; runner/nightly/ reads them, keep their names stable)."""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from runner.files import OutputKind
from runner.files.sweep_folder import SUPERSEDED
from runner.record import RecordError, Run, read_recording
from runner.report.compare import (
    configuration_labels,
    problem_key,
    search_text,
)

DEFAULT_OUT = Path("results") / "report"
FILES = ("efficiency.csv", "efficiency.md", "report.html")
MARKER = "report.json"  # what was read and skipped; marks the folder as a report's own
REPORT_OUTPUT = OutputKind(
    command="kanoa report",
    marker=MARKER,
    entries="|".join(re.escape(n) for n in (*FILES, MARKER)),
    signature="report",
)
FRONT_CAP = 12  # variants drawn in the Pareto plot: more markers than this are unreadable

COLUMNS = (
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
    # against the variant's reference front (spec §9), when it names one
    "hv_ratio",
    "igd_plus",
    "epsilon",
    "exact_points",
    "reference_points",
    "beyond_reference",
    # proven gaps of the front's best values to the objectives' lower bounds (search.bound):
    # failure and travel relative, idle in time units
    "failure_gap",
    "idle_gap",
    "travel_gap",
    "file",
    # what compares (runner/report/compare.py): the results argument the file was found under, the
    # problem solved (a hash), the search settings, and the configuration's label
    "source",
    "problem",
    "search",
    "config",
)
# Counts that may be unknown (a run stopped before its problem or allocations were recorded).
_NULLABLE_INTS = (
    "seed",
    "instances",
    "robots",
    "states_max",
    "exact_points",
    "reference_points",
    "beyond_reference",
)
_COUNTS = ("allocations", "candidates", "feasible", "pareto_size")

# An aborted run's /error message when a variant hit its time or memory limit (runner/execute).
_LIMIT_MESSAGE = re.compile(r"\b(time|memory) limit\b|\bout of memory\b", re.IGNORECASE)
_SUFFIXES = (".partial", ".mcap", ".failed", ".recovered")
NAN = float("nan")


@dataclass(frozen=True, eq=False)  # eq would compare DataFrames, which has no truth value
class Efficiency:
    table: pd.DataFrame  # one row per variant file, columns COLUMNS
    skipped: tuple[tuple[str, str], ...]  # (path, one-line reason)
    runs: tuple[Run, ...]  # the runs read, in the order of the rows


# ---- reading


def status_label(recording_status: str | None, errors: Sequence[str]) -> str:
    """The report's status of a file: ok, limit, failed or interrupted."""
    if recording_status == "finished":
        return "ok"
    if recording_status == "recovered":
        return "interrupted"
    if recording_status == "aborted":
        return "limit" if any(_LIMIT_MESSAGE.search(m) for m in errors) else "failed"
    raise ValueError(f"unknown recording status {recording_status!r}")


def _no_plan(status: str, feasible: int) -> str:
    """A run that finished without one feasible candidate found no plan: not a plain ok."""
    return "no plan" if status == "ok" and feasible == 0 else status


def variant_from_name(path: Path) -> str:
    """The variant a recording is of, read from its file name (its suffixes dropped)."""
    name = path.name
    for suffix in _SUFFIXES:
        name = name.removesuffix(suffix)
    return name


def _mean(values: pd.Series) -> float:
    return float(values.mean()) if len(values) else NAN


def efficiency_row(run: Run) -> dict[str, Any]:
    """The figures of one run (RecordError when the file is not a kanoa recording)."""
    if run.status is None:
        raise RecordError(run.path, "not a kanoa recording (no kanoa.recording metadata)")
    head = run["/run"][-1] if run["/run"] else {}
    problem = run["/problem"][-1]["problem"] if run["/problem"] else None
    allocations = run["/allocation"]
    instance_ids = {i for a in allocations for i in a["allocation"]}  # each covers every one
    evaluations = pd.DataFrame(run["/evaluation"], columns=["index", "feasible", "seconds"])
    evaluations = evaluations.sort_values("index", kind="stable")
    feasible = evaluations["feasible"].astype(bool)
    models = pd.DataFrame(run["/model"], columns=["states", "build_time", "check_time"])
    generations = run["/generation"]
    last_generation = generations[-1] if generations else None
    front = run["/front"][-1] if run["/front"] else None
    timing = {m["stage"]: float(m["seconds"]) for m in run["/timing"]}  # the last per stage
    usage = run["/usage"][-1] if run["/usage"] else {}

    # Time to the first feasible candidate: the evaluation times of every candidate before it.
    elapsed = evaluations["seconds"].astype(float).cumsum()[feasible]
    search_s = timing.get("search", last_generation["seconds"] if last_generation else NAN)
    n_feasible = int(feasible.sum())
    if front is not None:
        hypervolume = float(front["hypervolume"])
    else:
        hypervolume = float(last_generation["hypervolume"]) if last_generation else NAN
    lookups = last_generation["cache_lookups"] if last_generation else 0
    return {
        "sweep": head.get("sweep"),
        "variant": head.get("variant") or variant_from_name(run.path),
        "seed": head.get("seed"),
        "status": _no_plan(
            status_label(run.status, [m["message"] for m in run["/error"]]), n_feasible
        ),
        "instances": len(instance_ids) if allocations else None,
        "robots": len(problem["robots"]) if problem is not None else None,
        "clusters": _mean(pd.Series([len(a["clusters"]) for a in allocations], dtype=float)),
        "allocations": len(allocations),
        "candidates": len(evaluations),
        "feasible": n_feasible,
        "pareto_size": len(front["points"]) if front is not None else 0,
        "hypervolume": hypervolume,
        "first_feasible_s": float(elapsed.iloc[0]) if len(elapsed) else NAN,
        "per_feasible_s": float(search_s) / n_feasible if n_feasible else NAN,
        # the pipeline without enumerating an exact reference front first, proving bounds
        # (search.bound) nor replanning after events (their own stages)
        "wall_s": timing.get("total", NAN)
        - timing.get("reference", 0.0)
        - timing.get("bound", 0.0)
        - timing.get("replan", 0.0),
        "cpu_s": float(usage.get("cpu_seconds", NAN)),
        "peak_memory_mb": float(usage.get("peak_memory_mb", NAN)),
        "states_mean": _mean(models["states"]),
        "states_max": int(models["states"].max()) if len(models) else None,
        "build_s": _mean(models["build_time"]),
        "check_s": _mean(models["check_time"]),
        "cache_hit_rate": last_generation["cache_hits"] / lookups if lookups else NAN,
        **_quality(front),
        "file": str(run.path),
        "problem": problem_key(head.get("params"), str(head.get("variant") or run.path.stem)),
        "search": search_text(head.get("params")),
    }


def _quality(front: dict[str, Any] | None) -> dict[str, Any]:
    q = (front or {}).get("quality") or {}

    def number(key: str) -> float:
        value = q.get(key)
        return NAN if value is None else float(value)

    return {
        "hv_ratio": number("hypervolume_ratio"),
        "igd_plus": number("igd_plus"),
        "epsilon": number("epsilon"),
        "exact_points": q.get("exact_points"),
        "reference_points": q.get("reference_points"),
        "beyond_reference": q.get("beyond_reference"),
        **_gaps(front),
    }


def _gaps(front: dict[str, Any] | None) -> dict[str, float]:
    """The front's proven gaps (search.bound): relative for failure and travel, absolute
    for idle (its bound is often 0); NaN where none was proven."""
    gaps = (front or {}).get("gaps") or {}

    def gap(name: str, key: str) -> float:
        value = (gaps.get(name) or {}).get(key)
        return NAN if value is None else float(value)

    return {
        "failure_gap": gap("failure", "relative"),
        "idle_gap": gap("idle", "absolute"),
        "travel_gap": gap("travel", "relative"),
    }


def _mcap_files(paths: Iterable[Path | str]) -> Iterator[tuple[int, Path, str | None]]:
    """Each file to read with None, or a path that gives none with the reason; each with the
    index of the path given it came from. Folders are searched recursively for *.mcap
    (finished, failed and recovered; never *.mcap.partial), except in the superseded/ folders
    below them: a folder given is read whole."""
    seen: set[Path] = set()
    for source, given in enumerate(map(Path, paths)):
        if given.is_dir():
            found = sorted(
                p
                for p in given.rglob("*.mcap")
                if p.is_file() and SUPERSEDED not in p.relative_to(given).parts[:-1]
            )
            if not found:
                yield source, given, "no .mcap files in this folder"
        elif given.exists():
            found = [given]
        else:
            yield source, given, "no such file or folder"
            continue
        for path in found:
            key = path.resolve()
            if key not in seen:
                seen.add(key)
                yield source, path, None


def efficiency(paths: Iterable[Path | str]) -> Efficiency:
    """Read every recording under `paths`; unreadable files are skipped with their reason."""
    rows: list[dict[str, Any]] = []
    runs: list[Run] = []
    skipped: list[tuple[str, str]] = []
    paths = [Path(p) for p in paths]
    for source, path, unusable in _mcap_files(paths):
        if unusable is not None:
            skipped.append((str(path), unusable))
            continue
        try:
            run = read_recording(path)
            row = efficiency_row(run)
        except RecordError as e:
            skipped.append((str(path), e.message))
            continue
        except (KeyError, TypeError, ValueError, IndexError) as e:  # a valid MCAP, odd content
            skipped.append((str(path), f"unexpected content ({type(e).__name__}: {e})"))
            continue
        rows.append(row | {"source": source})
        runs.append(run)
    table = pd.DataFrame(rows, columns=list(COLUMNS))
    table = table.astype({c: "Int64" for c in _NULLABLE_INTS} | {c: "int64" for c in _COUNTS})
    table["config"] = configuration_labels(table, paths)
    return Efficiency(table, tuple(skipped), tuple(runs))
