"""The problem model: what a mission says (frozen dataclasses), its task instances, the
distances of its world (given, or OMPL roadmaps around obstacles), and edits of problems for
scaling experiments."""

from kanoa import lazy_face

__getattr__, __all__ = lazy_face(
    __name__,
    {
        "copies": ("disjoint_copies",),
        "instances": ("expand_mission", "Instance", "Mission", "Node"),
        "problem": (
            "Area",
            "Assignment",
            "AtomicTask",
            "Capability",
            "CompoundTask",
            "Constraints",
            "CONTINUE",
            "first_error",
            "Location",
            "MISSION_FORMS",
            "MissionTask",
            "Obstacle",
            "Path",
            "Pos",
            "Problem",
            "ProblemError",
            "Recovery",
            "Robot",
            "TaskLimit",
        ),
        "transform": (
            "chain",
            "clone",
            "Edit",
            "Layout",
            "PlaceError",
            "replicate",
            "set_constraints",
            "set_retries",
            "set_robots_needed",
            "set_window_widths",
            "TransformError",
        ),
        "world": ("Distances", "distances", "needed_pairs", "SOURCES", "travel_time"),
    },
)
