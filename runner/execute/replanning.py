"""A variant's `events:` (spec §10): once its front is found, the events happen to the plan of
one front point and the rest of the mission is planned again (kanoa/pipeline/replanning.py); the
outcome is the variant's /replan message."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

from kanoa.model import Mission, Problem
from kanoa.schedule import Plan


def replan_message(
    spec: Mapping[str, Any],
    problem: Problem,
    mission: Mission,
    table: Any,
    plans: Sequence[Plan | None],
    settings: Any,
    relax: Any = None,
) -> dict[str, Any]:
    """/replan for the params' `events` ({point, events}) against the front's `plans`, searched
    with `settings` (and relaxed as the variant's `search.relax` says, should the rest have no
    plan); a `reason` instead when nothing could be replanned."""
    from kanoa.pipeline import CannotRelax, Event, ReplanError, replan

    point = int(spec["point"])
    events = [Event.from_json(e) for e in spec["events"]]
    out: dict[str, Any] = {"point": point, "events": [e.to_json() for e in events]}
    if not 0 <= point < len(plans) or plans[point] is None:
        have = f"points 0 to {len(plans) - 1}" if plans else "no points"
        return {**out, "reason": f"no plan to replan: front point {point} (the front has {have})"}
    start = time.perf_counter()
    how = "drop-critical" if relax == "drop-critical" else ("on" if relax else None)
    try:
        done = replan(problem, mission, table, plans[point], events, settings, relax=how)
    except ReplanError as e:
        which = "" if e.index is None else f"event {e.index}: "
        return {**out, "reason": f"{which}{e}"}
    except CannotRelax as e:
        return {**out, "reason": str(e)}
    state = done.underway
    message = {
        **out,
        "time": state.time,
        "broken": sorted(state.broken),
        "done": sorted(state.problem.done),
        "left": list(done.left),
        "plans": list(done.plans),
        "evaluations": done.evaluations,
        "seconds": time.perf_counter() - start,
    }
    if done.relaxation is not None:
        message["relaxation"] = [c.to_json() for c in done.relaxation.changes]
    return message
