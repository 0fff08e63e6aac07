"""The report's replanning table: for each run whose variant names `events:` (its /replan
message), the plan the events happened to, the events, and the front planned after them."""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from kanoa.pipeline import Change
from runner.record import Run

REPLAN_COLUMNS = (
    "variant",
    "seed",
    "point",
    "plan",  # the objectives of the plan the events happened to
    "events",
    "replanned_at",
    "done",
    "left",
    "relaxed",
    "replanned",  # the replanned front's objectives, or why there is none
    "replan_s",
)


def _objectives(o: Mapping[str, Any] | None) -> str:
    if not o:
        return ""
    return f"({o['failure_probability']:.4f}, {o['idle']:g}, {o['travel']:g})"


def event_text(e: Mapping[str, Any]) -> str:
    """`r3 broken at 15`, `r1 m1 delayed 5 at 20`, `r4 m5/1/0 failed at 22`."""
    what = e["event"] if e["event"] != "delayed" else f"delayed {e.get('by', 0)}"
    step = f" {e['instance']}" if e.get("instance") else ""
    return f"{e['robot']}{step} {what} at {e['at']}"


def relaxed_text(change: Mapping[str, Any]) -> str:
    """A recorded relaxation change as `kanoa solve --relax` prints it."""
    return str(Change(change["constraint"], change["from"], change["to"]))


def replan_summary(message: Mapping[str, Any]) -> dict[str, Any]:
    """The columns of one /replan message (the plan's objectives aside)."""
    plans = message.get("plans")
    if plans is None:
        replanned = f"not replanned: {message.get('reason', '')}"
    elif not plans:
        replanned = "no plan for the rest"
    else:
        replanned = " ".join(_objectives(p["objectives"]) for p in plans)
    relaxed = "; ".join(relaxed_text(c) for c in message.get("relaxation", ()))
    return {
        "point": message["point"],
        "events": "; ".join(event_text(e) for e in message["events"]),
        "replanned_at": message.get("time"),
        "done": len(message["done"]) if "done" in message else None,
        "left": len(message["left"]) if "left" in message else None,
        "relaxed": relaxed,
        "replanned": replanned,
        "replan_s": message.get("seconds"),
    }


def replan_table(runs: Sequence[Run], variants: Sequence[str]) -> pd.DataFrame:
    """One row per run with a /replan message (`variants`: the runs' names, as the report
    shows them)."""
    rows = []
    for run, variant in zip(runs, variants, strict=True):
        if not run["/replan"]:
            continue
        message = run["/replan"][-1]
        head = run["/run"][-1] if run["/run"] else {}
        front = run["/front"][-1]["points"] if run["/front"] else []
        point = message["point"]
        plan = front[point]["objectives"] if point < len(front) else None
        rows.append(
            {
                "variant": variant,
                "seed": head.get("seed"),
                **replan_summary(message),
                "plan": _objectives(plan),
            }
        )
    return pd.DataFrame(rows, columns=list(REPLAN_COLUMNS))


def replan_html(table: pd.DataFrame) -> str:
    from runner.report.html import Cell, table_html

    rows = []
    for _, r in table.iterrows():
        row: list[Cell] = []
        for column in REPLAN_COLUMNS:
            value = r[column]
            if value is None or (not isinstance(value, str) and pd.isna(value)):
                row.append(("", None))
            elif isinstance(value, str):
                row.append((html.escape(value), value))
            elif column == "replan_s":
                row.append((f"{float(value):.2f}", float(value)))
            else:
                row.append((str(int(value)), float(value)))
        rows.append(row)
    return table_html("replanning", list(REPLAN_COLUMNS), rows)
