"""The pipeline on top: `solve` (one for `kanoa solve` and every sweep variant), its settings,
the least relaxation when nothing is feasible, replanning after events, and figures."""

from kanoa import lazy_face

__getattr__, __all__ = lazy_face(
    __name__,
    {
        "figures": ("gantt_figure", "pareto_figure", "plan_figures"),
        "relaxation": ("CannotRelax", "Change", "drop_order", "FrontOf", "relax"),
        "replanning": (
            "check_plan",
            "Event",
            "EVENTS",
            "failed_attempts",
            "merged",
            "replan",
            "ReplanError",
            "replanned_steps",
            "underway",
        ),
        "settings": ("REFERENCE_KINDS", "RELAXATIONS", "SolveSettings"),
        "solving": ("front_finder", "Hooks", "SettingError", "Solution", "solve"),
    },
)
