"""The recording format: topic names, their JSON schemas, and the validation of each message
(fastjsonschema for speed, jsonschema as the authority)."""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import fastjsonschema
import mcap
from jsonschema import Draft202012Validator

FORMAT = "kanoa-record/1"
PROFILE = "kanoa"
LIBRARY = f"{FORMAT} (mcap-python {mcap.__version__})"
RECORDING = "kanoa.recording"  # metadata record with the file's status (written at finish)
MAGIC = b"\x89MCAP0\r\n"
FOOTER_RECORD_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary start, summary offset start, crc
DIALECT = "https://json-schema.org/draft/2020-12/schema"

# ---- schemas

_STR: dict[str, Any] = {"type": "string"}
_NUM: dict[str, Any] = {"type": "number"}
_INT: dict[str, Any] = {"type": "integer"}
_BOOL: dict[str, Any] = {"type": "boolean"}
_COUNT: dict[str, Any] = {"type": "integer", "minimum": 0}
_SECONDS: dict[str, Any] = {"type": "number", "minimum": 0}
_NAMES: dict[str, Any] = {"type": "array", "items": _STR}


def _nullable(schema: dict[str, Any]) -> dict[str, Any]:
    """The schema or null, as a type list (kept flat: no anyOf, which viewers handle poorly)."""
    return {**schema, "type": [schema["type"], "null"]}


def _object(
    properties: dict[str, Any], optional: Sequence[str] = (), *, extra: bool = False
) -> dict[str, Any]:
    """An object whose properties are all required but `optional`; no others unless `extra`."""
    return {
        "type": "object",
        "properties": properties,
        "required": [k for k in properties if k not in optional],
        "additionalProperties": extra,
    }


def _map_of(values: dict[str, Any]) -> dict[str, Any]:
    return {"type": "object", "additionalProperties": values}


# Kept literal (not imported) so that recording does not pull in OMPL or pymoo; a test checks
# they equal kanoa.model.world.SOURCES and kanoa.model.problem.MISSION_FORMS.
DISTANCE_SOURCES = ("given", "reverse", "roadmap", "euclidean", "same")
MISSION_FORMS = (
    "atomic",
    "atomic_at",
    "compound",
    "compound_at",
    "compound_at_list",
    "compound_at_but",
    "compound_as_specified_but",
)
CHECK_STATUSES = ("ok", "limit", "error")

OBJECTIVES = _object(
    {
        "failure_probability": {"type": "number", "minimum": 0, "maximum": 1},
        "idle": _NUM,
        "travel": _NUM,
    }
)
ALLOCATION = _map_of(_NAMES)  # instance -> its robots
ORDERS = _map_of(_NAMES)  # robot -> its instances in execution order
_STEP = {
    "instance": _STR,
    "type": _STR,
    "location": _STR,
    "depart": _NUM,
    "arrive": _NUM,
    "start": _NUM,
    "end": _NUM,
}
PLAN = _object(
    {
        "format": {"const": "kanoa-plan/1"},
        "problem": _STR,
        "semantics": _STR,
        "recovery": {"const": True},  # spec §8: expected objectives, failure-free steps
        "feasible": _BOOL,
        "objectives": OBJECTIVES,
        "robots": _map_of({"type": "array", "items": _object(_STEP)}),
    },
    optional=("recovery",),
)
# a plan after events (kanoa/pipeline/replanning.py): the steps that stand (a failed attempt marked,
# a delay noted) and the new ones; the failure probability is of the steps still to come
REPLANNED_PLAN = _object(
    {
        "format": {"const": "kanoa-plan/1"},
        "problem": _STR,
        "semantics": _STR,
        "recovery": {"const": True},
        "feasible": _BOOL,
        "objectives": OBJECTIVES,
        "replanned_at": _COUNT,
        "broken": _NAMES,
        "robots": _map_of(
            {
                "type": "array",
                "items": _object(
                    {**_STEP, "failed": {"const": True}, "delayed": _COUNT},
                    optional=("failed", "delayed"),
                ),
            }
        ),
    },
    optional=("recovery",),
)
EVENT = _object(
    {
        "at": _COUNT,
        "robot": _STR,
        "event": {"enum": ["broken", "delayed", "failed"]},
        "instance": _STR,
        "by": _COUNT,
    },
    optional=("instance", "by"),
)
RELAXATION_CHANGES = {
    "type": "array",
    "items": _object(
        {
            "constraint": _STR,
            "from": {"type": ["number", "string", "null"]},
            "to": {"type": ["number", "string", "null"]},
        }
    ),
}
_ATOMIC = _object(
    {
        "kind": {"const": "atomic"},
        "name": _STR,
        "robots_needed": _COUNT,
        "location": _nullable(_STR),
        "critical": _nullable(_BOOL),
        "description": _nullable(_STR),
    }
)
_COMPOUND = _object(
    {
        "kind": {"const": "compound"},
        "name": _STR,
        "subtasks": _NAMES,
        "location": _nullable(_STR),
        "critical": _nullable(_BOOL),
        "ordered": _BOOL,
        "consecutive": _BOOL,
        "description": _nullable(_STR),
    }
)
PROBLEM = _object(
    {
        "name": _STR,
        "locations": {
            "type": "array",
            "items": _object({"name": _STR, "x": _NUM, "y": _NUM, "description": _nullable(_STR)}),
        },
        "paths": {
            "type": "array",
            "items": _object({"source": _STR, "target": _STR, "distance": _NUM}),
        },
        "obstacles": {
            "type": "array",
            "items": _object({"name": _STR, "x0": _NUM, "y0": _NUM, "x1": _NUM, "y1": _NUM}),
        },
        "tasks": {"type": "array", "items": {"oneOf": [_ATOMIC, _COMPOUND]}},
        "robots": {
            "type": "array",
            "items": _object(
                {
                    "name": _STR,
                    "start": _STR,
                    "velocity": _NUM,
                    "capabilities": {
                        "type": "array",
                        "items": _object(
                            {
                                "task": _STR,
                                "time": _NUM,
                                "success": {"type": "number", "minimum": 0, "maximum": 1},
                                "recovery": _object(  # spec §8; none: continue
                                    {
                                        "kind": {"enum": ["retry", "help", "continue"]},
                                        "amount": {"type": "integer", "minimum": 0},
                                    }
                                ),
                            },
                            optional=("recovery",),
                        ),
                    },
                }
            ),
        },
        "mission": {
            "type": "array",
            "items": _object(
                {
                    "name": _STR,
                    "task": _STR,
                    "form": {"enum": list(MISSION_FORMS)},
                    "location": _nullable(_STR),
                    "locations": {
                        "type": ["array", "null"],
                        "items": {"type": ["string", "null"]},
                    },
                    "criticality": _nullable(_STR),
                    "description": _nullable(_STR),
                    "window": {
                        "type": "array",
                        "items": _INT,
                        "minItems": 2,
                        "maxItems": 2,
                    },
                },
                optional=("window",),
            ),
        },
        "constraints": _object(
            {
                "time_available": _nullable(_INT),
                "max_idle": _nullable(_INT),
                "all_deployed": _BOOL,
                "areas": {
                    "type": "array",
                    "items": _object(
                        {
                            "robot": _nullable(_STR),
                            "axis": {"enum": ["x", "y"]},
                            "low": _nullable(_NUM),  # null: unbounded (-inf)
                            "high": _nullable(_NUM),  # null: unbounded (+inf)
                            "low_strict": _BOOL,
                            "high_strict": _BOOL,
                        }
                    ),
                },
                "assignments": {
                    "type": "array",
                    "items": _object({"task": _STR, "robot": _STR}),
                },
                "task_limits": {
                    "type": "array",
                    "items": _object({"robot": _nullable(_STR), "limit": _COUNT}),
                },
                "min_success": _nullable(_NUM),
                "allocations": _nullable(_INT),
                "population": _nullable(_INT),
                "evaluations": _nullable(_INT),
            }
        ),
    }
)

# A front scored against the variant's reference front (spec §9, kanoa/pareto/indicators.py).
QUALITY = _object(
    {
        "hypervolume_ratio": {"type": "number", "minimum": 0},
        "igd_plus": _nullable(_NUM),
        "epsilon": _nullable(_NUM),
        "exact_points": _COUNT,
        "reference_points": _COUNT,
        # found points no reference point dominates or equals: the reference is not exact
        "beyond_reference": _COUNT,
        "reference": _STR,
    },
    optional=("reference", "beyond_reference"),
)

# A front's best value in one objective against its proven lower bound (kanoa/exact/bounds.py Gap).
GAP = _object(
    {
        "best": _NUM,
        "lower_bound": _NUM,
        "absolute": {"type": "number", "minimum": 0},
        "relative": _nullable(_NUM),
        "bound_is_optimum": _BOOL,
        "below_bound": _BOOL,
    }
)

_TOPIC_SCHEMAS: dict[str, tuple[str, dict[str, Any]]] = {
    "/run": (
        "kanoa.Run",
        _object(
            {
                "sweep": _STR,
                "variant": _STR,
                "params": {"type": "object"},  # the variant's parameters, any JSON values
                "seed": _INT,
                "versions": _map_of(_STR),  # package -> version
                "git_commit": _nullable(_STR),
                "git_dirty": _nullable(_BOOL),
                "code_version": _STR,  # a digest of commit and versions, for resume
                "host": _STR,
                "started": {"type": "string", "format": "date-time"},
            },
            optional=("git_dirty", "code_version"),
        ),
    ),
    "/problem": (
        "kanoa.Problem",
        _object(
            {
                "name": _STR,
                "file": _STR,
                "sha256": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
                "problem": PROBLEM,
            },
            optional=("sha256",),
        ),
    ),
    "/distances": (
        "kanoa.Distances",
        _object(
            {
                "distances": {
                    "type": "array",
                    "items": _object(
                        {
                            "from": _STR,
                            "to": _STR,
                            "distance": {"type": "number", "minimum": 0},
                            "source": {"enum": list(DISTANCE_SOURCES)},
                        }
                    ),
                }
            }
        ),
    ),
    "/allocation": (
        "kanoa.Allocation",
        _object(
            {
                "index": _COUNT,
                "allocation": ALLOCATION,
                "clusters": {"type": "array", "items": _NAMES},  # robots of each cluster
            }
        ),
    ),
    "/model": (
        "kanoa.Model",
        _object(
            {
                "hash": {"type": "string", "pattern": "^[0-9a-f]{16,64}$"},
                "cluster": _NAMES,
                "instances": _NAMES,
                "text": _STR,
                "state_bound": _nullable(_COUNT),
                "states": _COUNT,
                "transitions": _COUNT,
                "choices": _COUNT,
                "build_time": _SECONDS,
                "check_time": _SECONDS,
                "status": {"enum": list(CHECK_STATUSES)},
                "message": _STR,
                "feasible": {"type": "number", "minimum": 0, "maximum": 1},
                "success": {"type": "number", "minimum": 0, "maximum": 1},
                "idle": _nullable(_NUM),
                "travel": _nullable(_NUM),
            },
            optional=("instances", "state_bound", "feasible", "success", "idle", "travel"),
        ),
    ),
    "/evaluation": (
        "kanoa.Evaluation",
        _object(
            {
                "index": _COUNT,
                "generation": _COUNT,
                "genes": {"type": "array", "items": _NUM},
                "feasible": _BOOL,
                "objectives": _nullable(OBJECTIVES),
                "reason": _nullable(_STR),
                "cache_hits": _COUNT,
                "clusters": _COUNT,
                "seconds": _SECONDS,
                "models": _NAMES,  # /model hashes of its clusters
                "orders": ORDERS,
            },
            optional=("orders",),
        ),
    ),
    "/generation": (
        "kanoa.Generation",
        _object(
            {
                "generation": _COUNT,
                "evaluations": _COUNT,
                "feasible": _COUNT,
                "front_size": _COUNT,
                "hypervolume": {"type": "number", "minimum": 0},
                "best": _nullable(OBJECTIVES),
                "cache_hits": _COUNT,
                "cache_lookups": _COUNT,
                "seconds": _SECONDS,
                "quality": QUALITY,  # of this generation's front, when a reference is known
            },
            optional=("quality",),
        ),
    ),
    "/front": (
        "kanoa.Front",
        _object(
            {
                "points": {
                    "type": "array",
                    "items": _object(
                        {
                            "objectives": OBJECTIVES,
                            "allocation": ALLOCATION,
                            "orders": ORDERS,
                            "plan": _nullable(PLAN),
                        }
                    ),
                },
                "hypervolume": {"type": "number", "minimum": 0},
                "reference_point": {
                    "type": "array",
                    "items": _NUM,
                    "minItems": 3,
                    "maxItems": 3,
                },
                "evaluations": _COUNT,
                "interrupted": _BOOL,
                "quality": _nullable(QUALITY),
                # the independent parts searched together (kanoa.schedule.parts), when several
                "parts": {
                    "type": "array",
                    "items": _object({"robots": _COUNT, "instances": _COUNT}),
                },
                "recombined": _COUNT,
                # the exact strategy's (kanoa.search.nsga.exact_search): what it proved
                "certificate": _object(
                    {
                        "complete": _BOOL,
                        "proven": _COUNT,
                        "points": _COUNT,
                        "solves": _COUNT,
                        "stopped": _STR,
                    },
                    optional=("stopped",),
                ),
                # search.bound: the proven gaps of the front's best values
                "gaps": _object({"failure": GAP, "idle": GAP, "travel": GAP}),
            },
            optional=(
                "evaluations",
                "interrupted",
                "quality",
                "parts",
                "recombined",
                "certificate",
                "gaps",
            ),
        ),
    ),
    # search.relax: no plan met the constraints; what was relaxed (kanoa/pipeline/relaxation.py) and
    # the relaxed problem, which the candidates after it and the front are of
    "/relaxation": (
        "kanoa.Relaxation",
        _object(
            {
                "changes": RELAXATION_CHANGES,
                "problem": PROBLEM,
            }
        ),
    ),
    # a variant's `events:` (spec §10): what happened to the plan of front point `point`, and
    # the front of plans for the rest of the mission (kanoa/pipeline/replanning.py); `reason`
    # instead of the replanning when there was none (no such point, or events that do not fit its
    # plan)
    "/replan": (
        "kanoa.Replan",
        _object(
            {
                "point": _COUNT,
                "events": {"type": "array", "items": EVENT},
                "time": _COUNT,
                "broken": _NAMES,
                "done": _NAMES,
                "left": _NAMES,
                "plans": {"type": "array", "items": REPLANNED_PLAN},
                "relaxation": RELAXATION_CHANGES,
                "evaluations": _COUNT,
                "seconds": _SECONDS,
                "reason": _STR,
            },
            optional=(
                "time",
                "broken",
                "done",
                "left",
                "plans",
                "relaxation",
                "evaluations",
                "seconds",
                "reason",
            ),
        ),
    ),
    "/timing": ("kanoa.Timing", _object({"stage": _STR, "seconds": _SECONDS})),
    "/usage": (
        "kanoa.Usage",
        _object({"cpu_seconds": _SECONDS, "peak_memory_mb": {"type": "number", "minimum": 0}}),
    ),
    "/error": (
        "kanoa.Error",
        _object(
            {"stage": _STR, "message": _STR, "kind": _STR, "detail": _STR},
            optional=("detail",),
        ),
    ),
}

TOPICS: dict[str, dict[str, Any]] = {
    topic: {"$schema": DIALECT, "title": name, **schema}
    for topic, (name, schema) in _TOPIC_SCHEMAS.items()
}
SCHEMA_NAMES: dict[str, str] = {topic: name for topic, (name, _) in _TOPIC_SCHEMAS.items()}

# Rare messages that close a stage: flushed at once so a crash never loses them.
FLUSH_TOPICS = frozenset(
    {
        "/run",
        "/problem",
        "/distances",
        "/generation",
        "/relaxation",
        "/front",
        "/replan",
        "/usage",
        "/error",
    }
)


# ---- fast validation
#
# jsonschema takes ~0.4 ms for one /evaluation message, which would make recording the
# bottleneck of a fast search; fastjsonschema compiles the same schemas into Python code that
# takes ~0.01 ms. jsonschema stays the authority: it explains every refusal (and overrules the
# compiled code should they ever disagree), and validate_run uses it alone. `format` is an
# annotation in draft 2020-12 (jsonschema does not assert it by default), so the compiled
# validators do not assert it either.

_ANNOTATED_FORMATS = {"date-time": lambda value: True}
SCHEMA_VALIDATORS = {topic: Draft202012Validator(schema) for topic, schema in TOPICS.items()}


# Compiled on first use: compiling the 13 schemas takes about 0.3 s, which every command that
# merely imports the recording code (`kanoa sweep --dry-run`, a bad sweep file) would pay.
@functools.cache
def _compiled(topic: str) -> Callable[[Any], Any]:
    return fastjsonschema.compile(TOPICS[topic], formats=_ANNOTATED_FORMATS)


def fast_valid(topic: str, message: Any) -> bool:
    """Whether the compiled validator of `topic` accepts `message`."""
    try:
        _compiled(topic)(message)
    except fastjsonschema.JsonSchemaException:
        return False
    return True
