"""The JSON messages of a run, built from kanoa objects, and the JSON codec of problems."""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import fields, is_dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from kanoa.model import Problem


# ---- message builders from kanoa objects (duck-typed: importing them would pull in pymoo)


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else x


def _plain(value: Any) -> Any:
    """Frozen dataclasses to JSON values: no `pos` fields, tuples as lists, infinities null."""
    if is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in fields(value) if f.name != "pos"}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, float):
        return _finite(value)
    return value


def problem_to_json(problem: Any) -> dict[str, Any]:
    """A `kanoa.model.problem.Problem` as plain JSON (the /problem `problem` field)."""
    tasks = []
    for t in problem.tasks:
        kind = "compound" if hasattr(t, "subtasks") else "atomic"
        tasks.append({"kind": kind, **_plain(t)})
    return {
        "name": problem.name,
        "locations": _plain(problem.locations),
        "paths": _plain(problem.paths),
        "obstacles": _plain(problem.obstacles),
        "tasks": tasks,
        # a recovery only where there is one (spec §8): problems without keep their messages
        "robots": [
            {
                **{k: v for k, v in _plain(r).items() if k != "available" or v},
                "capabilities": [
                    {
                        k: v
                        for k, v in _plain(c).items()
                        if k != "recovery" or v["kind"] != "continue"
                    }
                    for c in r.capabilities
                ],
            }
            for r in problem.robots
        ],
        # a window only where there is one: problems without keep the messages they had
        "mission": [
            {k: v for k, v in _plain(m).items() if k != "window" or v is not None}
            for m in problem.mission
        ],
        "constraints": _plain(problem.constraints),
    }


def problem_from_json(data: Mapping[str, Any], file: str = "<recorded>") -> Problem:
    """The `kanoa.model.problem.Problem` of a /problem `problem` field: the inverse of
    `problem_to_json` (source positions are not recorded, so they stay empty)."""
    # Imported here: the problem model is light, but recording never needs it.
    import kanoa.model as kp

    def bound(value: float | None, unbounded: float) -> float:
        return unbounded if value is None else float(value)  # null stands for an infinity

    def task(t: Mapping[str, Any]) -> Any:
        if t["kind"] == "compound":
            return kp.CompoundTask(
                t["name"],
                tuple(t["subtasks"]),
                t["location"],
                t["critical"],
                t["ordered"],
                t["consecutive"],
                t["description"],
            )
        return kp.AtomicTask(
            t["name"], t["robots_needed"], t["location"], t["critical"], t["description"]
        )

    c = data["constraints"]
    constraints = kp.Constraints(
        time_available=c["time_available"],
        max_idle=c["max_idle"],
        all_deployed=c["all_deployed"],
        areas=tuple(
            kp.Area(
                a["robot"],
                a["axis"],
                bound(a["low"], -math.inf),
                bound(a["high"], math.inf),
                a["low_strict"],
                a["high_strict"],
            )
            for a in c["areas"]
        ),
        assignments=tuple(kp.Assignment(a["task"], a["robot"]) for a in c["assignments"]),
        task_limits=tuple(kp.TaskLimit(t["robot"], t["limit"]) for t in c["task_limits"]),
        min_success=c["min_success"],
        allocations=c["allocations"],
        population=c["population"],
        evaluations=c["evaluations"],
    )
    return kp.Problem(
        name=data["name"],
        locations=tuple(
            kp.Location(x["name"], float(x["x"]), float(x["y"]), x["description"])
            for x in data["locations"]
        ),
        paths=tuple(kp.Path(p["source"], p["target"], float(p["distance"])) for p in data["paths"]),
        obstacles=tuple(
            kp.Obstacle(o["name"], float(o["x0"]), float(o["y0"]), float(o["x1"]), float(o["y1"]))
            for o in data["obstacles"]
        ),
        tasks=tuple(task(t) for t in data["tasks"]),
        robots=tuple(
            kp.Robot(
                r["name"],
                r["start"],
                float(r["velocity"]),
                tuple(
                    kp.Capability(
                        k["task"],
                        float(k["time"]),
                        float(k["success"]),
                        recovery=kp.Recovery(k["recovery"]["kind"], k["recovery"]["amount"])
                        if "recovery" in k
                        else kp.CONTINUE,
                    )
                    for k in r["capabilities"]
                ),
            )
            for r in data["robots"]
        ),
        mission=tuple(
            kp.MissionTask(
                m["name"],
                m["task"],
                m["form"],
                m["location"],
                None if m["locations"] is None else tuple(m["locations"]),
                m["criticality"],
                m["description"],
                tuple(m["window"]) if "window" in m else None,
            )
            for m in data["mission"]
        ),
        constraints=constraints,
        file=file,
    )


def problem_message(problem: Any, text: bytes | None = None) -> dict[str, Any]:
    """The /problem message; `text`: the file's bytes, for its sha256."""
    out: dict[str, Any] = {
        "name": problem.name,
        "file": str(problem.file),
        "problem": problem_to_json(problem),
    }
    if text is not None:
        out["sha256"] = hashlib.sha256(text).hexdigest()
    return out


def relaxation_message(relaxation: Any) -> dict[str, Any]:
    """A `kanoa.pipeline.relaxation.Relaxation` as /relaxation."""
    return {
        "changes": [c.to_json() for c in relaxation.changes],
        "problem": problem_to_json(relaxation.problem),
    }


def distances_message(distances: Any) -> dict[str, Any]:
    """A `kanoa.model.world.Distances` table as the /distances message."""
    return {
        "distances": [
            {"from": a, "to": b, "distance": d, "source": distances.source.get((a, b), "given")}
            for (a, b), d in sorted(distances.table.items())
        ]
    }


def _lists(pairs: Any) -> dict[str, list[str]]:
    """Allocation (.robots), Orders (.sequences) or a mapping, as {name: [names]}."""
    if hasattr(pairs, "sequences"):
        pairs = pairs.sequences
    elif hasattr(pairs, "robots") and not isinstance(pairs, Mapping):
        pairs = pairs.robots
    items = pairs.items() if isinstance(pairs, Mapping) else pairs
    return {str(k): list(v) for k, v in items}


def _objectives(o: Any) -> dict[str, float] | None:
    if o is None:
        return None
    if isinstance(o, Sequence):
        o = dict(zip(("failure_probability", "idle", "travel"), o, strict=True))
    if isinstance(o, Mapping):
        return {k: float(o[k]) for k in ("failure_probability", "idle", "travel")}
    return {
        "failure_probability": float(o.failure_probability),
        "idle": float(o.idle),
        "travel": float(o.travel),
    }


def allocation_message(index: int, allocation: Any, clusters: Iterable[Any]) -> dict[str, Any]:
    """`clusters`: kanoa.schedule.cluster.Cluster objects (or robot-name sequences)."""
    return {
        "index": index,
        "allocation": _lists(allocation),
        "clusters": [list(getattr(c, "robots", c)) for c in clusters],
    }


def model_message(cluster_result: Any) -> dict[str, Any]:
    """A `kanoa.mdp.evaluation.ClusterResult` (a model that was built and checked) as /model."""
    r = cluster_result.result
    return {
        "hash": cluster_result.model_hash,
        "cluster": list(cluster_result.cluster.robots),
        "instances": list(cluster_result.cluster.instances),
        "text": cluster_result.model.text,
        "state_bound": cluster_result.model.state_bound,
        "states": r.states,
        "transitions": r.transitions,
        "choices": r.choices,
        "build_time": r.build_time,
        "check_time": r.check_time,
        "status": r.status,
        "message": r.message,
        "feasible": min(max(r.feasible, 0.0), 1.0),  # Storm's values may overshoot by 1 ulp
        "success": min(max(r.success, 0.0), 1.0),
        "idle": _finite(r.idle),
        "travel": _finite(r.travel),
    }


def evaluation_message(candidate: Any) -> dict[str, Any]:
    """A `kanoa.pareto.front.Candidate` as /evaluation."""
    ev = candidate.evaluation
    return {
        "index": candidate.index,
        "generation": candidate.generation,
        "genes": [float(g) for g in candidate.genes],
        "feasible": bool(candidate.feasible),
        "objectives": _objectives(candidate.objectives),
        "reason": candidate.reason,
        "cache_hits": candidate.cached_clusters,
        "clusters": candidate.clusters,
        "seconds": candidate.seconds,
        "models": [] if ev is None else [c.model_hash for c in ev.clusters],
        "orders": _lists(candidate.orders),
    }


def generation_message(stats: Any, quality: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """A `kanoa.search.nsga.GenerationStats` as /generation (with its front's quality, if known)."""
    extra = {} if quality is None else {"quality": dict(quality)}
    return {
        **extra,
        "generation": stats.generation,
        "evaluations": stats.evaluations,
        "feasible": stats.feasible,
        "front_size": stats.front_size,
        "hypervolume": stats.hypervolume,
        "best": _objectives(stats.best),
        "cache_hits": stats.cache_hits,
        "cache_lookups": stats.cache_lookups,
        "seconds": stats.seconds,
    }


def front_message(
    front: Sequence[Any],
    plans: Sequence[Any],
    hypervolume: float,
    reference_point: Sequence[float],
    **extra: Any,
) -> dict[str, Any]:
    """The front's candidates with their plans (`kanoa.schedule.plan.Plan` or plan dicts or
    None)."""
    points = []
    for cand, plan in zip(front, plans, strict=True):
        points.append(
            {
                "objectives": _objectives(cand.objectives),
                "allocation": _lists(cand.allocation),
                "orders": _lists(cand.orders),
                "plan": plan.to_json() if hasattr(plan, "to_json") else plan,
            }
        )
    return {
        "points": points,
        "hypervolume": hypervolume,
        "reference_point": [float(x) for x in reference_point],
        **extra,
    }
