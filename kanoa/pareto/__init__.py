"""Pareto fronts: candidates and their non-dominated set, hypervolume, fronts of independent
parts combined, quality indicators against a reference (spec §9), search regions."""

from kanoa import lazy_face

__getattr__, __all__ = lazy_face(
    __name__,
    {
        "combination": ("combine", "key", "part_front", "PartPoint"),
        "front": (
            "Candidate",
            "evaluated_reference",
            "hypervolume",
            "non_dominated_indices",
            "pareto_front",
            "reference_point",
            "rounded",
            "Vector",
        ),
        "indicators": (
            "dominates",
            "non_dominated",
            "Point",
            "Quality",
            "quality",
            "same_point",
            "scaling",
        ),
        "region": ("add_point", "add_points", "Box", "mark_empty", "Region", "whole_region"),
    },
)
