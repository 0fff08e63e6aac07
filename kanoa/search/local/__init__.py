"""The search's local steps: better orders for a fixed allocation, moves of work between
robots, aligned meetings, shorter routes, and the Pareto local search of a front."""

from kanoa import lazy_face

__getattr__, __all__ = lazy_face(
    __name__,
    {
        "improve": ("order_priorities", "OrderImprover", "score"),
        "pareto_local": ("FrontImprover", "pareto_local_search"),
        "reassign": ("PlanImprover",),
        "routing": ("Fleet", "shorter_routes"),
    },
)
