"""Seeds summarised per variant, and configurations compared per variant: what `kanoa report`
shows above its per-run rows.

A *variant* here is a variant name without its seed (`floor36` for `floor36-s1` ... `-s3`).
Runs compare when they solved the same problem (its file's hash, the variant's edits and axis
values, as recorded in `/run`): the same variant run under another *configuration*. A
configuration is what else tells runs of the same problem apart: the results given to `kanoa
report` (each folder or file named on its command line is one source), and the recorded search
settings. So `kanoa report OLD NEW` compares two runs of a sweep, and one sweep that runs each
problem under `direct` and under `pool` (sweeps/compare.yaml) compares itself. As BenchExec's
table generator does, each configuration's figures stand side by side per variant, with their
ratio to the first configuration's.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

# The figures summarised and compared: column, heading, format ("ratio": 3 decimals, "count":
# an integer, "": 3 significant digits), and whether a higher value is better (None: neither).
FIGURES: tuple[tuple[str, str, str, bool | None], ...] = (
    ("pareto_size", "front", "count", None),
    ("hv_ratio", "hv/ref", "ratio", True),
    ("travel_gap", "travel gap", "ratio", False),  # proven, to the bound (search.bound)
    ("hypervolume", "hv", "ratio", True),
    ("feasible", "feasible", "count", True),
    ("candidates", "candidates", "count", False),
    ("wall_s", "wall s", "", False),
    ("per_feasible_s", "s/feasible", "", False),
    ("states_mean", "states", "", False),
)
# The figures compared side by side (the rest are in the summary): quality, then cost.
COMPARED = ("pareto_size", "hv_ratio", "wall_s", "per_feasible_s")

_SEED = re.compile(r"-s\d+$")


def variant_family(name: str) -> str:
    """The variant's name without its seed."""
    return _SEED.sub("", name)


# The tags a sweep's axes add to a variant's name (runner/sweep/expand.py: `t40`, `tasks4`, ...).
_AXIS_TAGS = re.compile(r"(?:-(?:tasks|robots|t|idle|need|depth)[0-9][0-9.]*)+$")


def axis_family(name: str) -> str:
    """The variant's name before its axis tags and seed: `wings` for `wings-tasks2-t40-s1`."""
    return _AXIS_TAGS.sub("", variant_family(name))


def axis_values(name: str) -> tuple[str, str]:
    """The variant's axis tags, as (those that size the mission: tasks, robots, chain depth;
    the constraints': time available, max idle, robots needed): (`tasks2`, `t40`) for
    `wings-tasks2-t40-s1`."""
    base = variant_family(name)
    tags = base[len(axis_family(name)) :].lstrip("-").split("-")
    size = [t for t in tags if re.match(r"(tasks|robots|depth)[0-9]", t)]
    return " ".join(size), " ".join(t for t in tags if t and t not in size)


def problem_key(params: dict[str, Any] | None, variant: str) -> str:
    """What makes runs of the same problem: the recorded problem hash, edits and axis values
    (the variant's name when a run recorded none)."""
    if not params or "problem_sha256" not in params:
        return "name:" + variant_family(variant)
    same = {k: params.get(k) for k in ("problem_sha256", "edits", "axes")}
    text = json.dumps(same, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def search_text(params: dict[str, Any] | None) -> str:
    """The recorded search settings as one canonical JSON text."""
    return json.dumps((params or {}).get("search") or {}, sort_keys=True, separators=(",", ":"))


def configuration_labels(table: pd.DataFrame, sources: Sequence[Path]) -> pd.Series:
    """A short label per row naming its configuration: its source (when several were given)
    and the search settings that differ between configurations (`strategy=pool`)."""
    if table.empty:
        return pd.Series([], dtype=str, index=table.index)
    searches = {text: _meant(json.loads(text)) for text in table["search"].unique()}
    # the settings that differ between runs of one problem (a population sized from the
    # problem differs between problems, and tells no configurations apart)
    differing: set[str] = set()
    for _, runs in table.groupby("problem"):
        mine = [searches[t] for t in runs["search"].unique()]
        keys = {k for s in mine for k in s}
        differing |= {k for k in keys if len({json.dumps(s.get(k)) for s in mine}) > 1}
    names = _source_names(sources)

    def label(row: pd.Series) -> str:
        parts = [names[int(row["source"])]] if len(sources) > 1 else []
        search = searches[row["search"]]
        parts += [f"{k}={search[k]}" for k in sorted(differing) if search.get(k) is not None]
        return " ".join(parts) or "all runs"

    return table.apply(label, axis=1).astype(str)


# Settings that only the paper's `pool` strategy reads (recorded for every run).
_POOL_ONLY = ("allocations", "orders")


def _meant(search: dict[str, Any]) -> dict[str, Any]:
    """The settings the run's strategy uses."""
    if search.get("strategy", "pool") == "pool":
        return search
    return {k: v for k, v in search.items() if k not in _POOL_ONLY}


def _source_names(sources: Sequence[Path]) -> list[str]:
    """The shortest distinct tails of the source paths (`paper/20261215-101500`)."""
    parts = [Path(p).resolve().parts for p in sources]
    for depth in range(1, max((len(p) for p in parts), default=1) + 1):
        names = ["/".join(p[-depth:]) for p in parts]
        if len(set(names)) == len(names):
            return names
    return [str(p) for p in sources]


def summary(table: pd.DataFrame) -> pd.DataFrame:
    """One row per variant and configuration: the number of seeds, and per figure its median,
    min and max over them (columns FIGURE, FIGURE_min, FIGURE_max)."""
    columns = ["variant", "config", "problem", "runs"]
    columns += [f"{c}{s}" for c, *_ in FIGURES for s in ("", "_min", "_max")]
    if table.empty:
        return pd.DataFrame(columns=columns)
    rows = []
    for (problem, config), runs in table.groupby(["problem", "config"], sort=False):
        row: dict[str, Any] = {
            "variant": variant_family(str(runs["variant"].iloc[0])),
            "config": config,
            "problem": problem,
            "runs": len(runs),
        }
        for column, *_ in FIGURES:
            values = pd.to_numeric(runs[column], errors="coerce").dropna()
            row[column] = float(values.median()) if len(values) else math.nan
            row[f"{column}_min"] = float(values.min()) if len(values) else math.nan
            row[f"{column}_max"] = float(values.max()) if len(values) else math.nan
        rows.append(row)
    return pd.DataFrame(rows, columns=columns)


def comparison(summarised: pd.DataFrame) -> pd.DataFrame | None:
    """The configurations side by side per variant (problem): per configuration and compared
    figure its median over seeds and the ratio of that median to the first configuration's
    (columns `CONFIG: FIGURE` and `CONFIG: FIGURE ratio`). None with one configuration."""
    configs = list(dict.fromkeys(summarised["config"]))
    if len(configs) < 2:
        return None
    first = configs[0]
    rows = []
    for _, group in summarised.groupby("problem", sort=False):
        by_config = {str(r["config"]): r for _, r in group.iterrows()}
        base = by_config.get(first)
        row: dict[str, Any] = {"variant": str(group["variant"].iloc[0])}
        for config in configs:
            here = by_config.get(config)
            for column in COMPARED:
                value = math.nan if here is None else float(here[column])
                row[f"{config}: {column}"] = value
                if config != first:
                    was = math.nan if base is None else float(base[column])
                    row[f"{config}: {column} ratio"] = (
                        value / was if was and not math.isnan(was) else math.nan
                    )
        rows.append(row)
    return pd.DataFrame(rows)


def spread(value: float, low: float, high: float, kind: str) -> str:
    """A median with its range over seeds: `0.995 [0.989-0.999]`, or the value alone when the
    seeds agree (or there is one)."""
    if math.isnan(value):
        return ""
    shown = fmt(value, kind)
    if math.isnan(low) or fmt(low, kind) == fmt(high, kind):
        return shown
    return f"{shown} [{fmt(low, kind)}-{fmt(high, kind)}]"


def fmt(value: float, kind: str) -> str:
    if math.isnan(value):
        return ""
    if kind == "ratio":
        return f"{value:.3f}"
    if kind == "count":
        return f"{value:.0f}" if value == int(value) else f"{value:.1f}"
    return f"{value:.3g}"
