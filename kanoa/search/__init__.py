"""The search over allocations and orders: NSGA-II (pymoo) with its encodings, operators and
the constraint model's anchors; the local searches are kanoa.search.local."""

from kanoa import lazy_face

__getattr__, __all__ = lazy_face(
    __name__,
    {
        "anchors": ("ANCHOR_ORDER", "anchor_seconds", "Beside", "box_solutions", "model_plans"),
        "encoding": ("DirectEncoding", "PlanSearch"),
        "nsga": ("exact_search", "GenerationStats", "search", "SearchResult"),
        "operators": ("AllocationRepair", "InstanceCrossover", "InstanceMutation", "repair_choice"),
        "settings": ("Settings", "sized_settings", "STRATEGIES"),
    },
)
