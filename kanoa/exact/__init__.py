"""Exact and proven: the front by enumeration, the constraint model (CP-SAT) and the exact
strategy's certified front, lower bounds of each objective and a front's proven gaps."""

from kanoa import lazy_face

__getattr__, __all__ = lazy_face(
    __name__,
    {
        "bounds": (
            "Bound",
            "failure_bound",
            "front_gaps",
            "Gap",
            "ideal_point",
            "IdealPoint",
            "shortcuts",
            "travel_bound",
        ),
        "certified": (
            "certified_front",
            "CertifiedFront",
            "CertifiedPoint",
            "lexicographic_minimum",
        ),
        "constraint_model": (
            "ConstraintModel",
            "failure_of_cost",
            "NotModelled",
            "OBJECTIVES",
            "Outcome",
            "Solution",
            "success_cost",
        ),
        "exhaustive": (
            "CandidateBudget",
            "DEFAULT_MAX_CANDIDATES",
            "exact_front",
            "ExactFront",
            "PartEnumeration",
            "TooManyCandidates",
            "Unbounded",
        ),
        "route_bounds": (
            "relaxed_parts",
            "route_bound",
            "RouteBound",
            "routes_plan",
            "solve_relaxation",
        ),
    },
)
