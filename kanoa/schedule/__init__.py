"""Allocations, robot orders, clusters of robots that share constraints, the scheduling
semantics (earliest schedules, lateness), candidacy, independent parts and plan files."""

from kanoa import lazy_face

__getattr__, __all__ = lazy_face(
    __name__,
    {
        "allocate": (
            "all_allocations",
            "Allocation",
            "allocation_rules",
            "allocations",
            "count_allocations",
            "global_rules_hold",
            "is_valid_allocation",
            "Rules",
        ),
        "candidacy": ("earliest_arrivals", "reachable_rules", "unmeetable"),
        "cluster": ("Cluster", "cluster_robots", "constrained_subtrees"),
        "orders": (
            "canonical_orders",
            "check_orders",
            "check_robot_orders",
            "order_rules",
            "OrderRules",
            "Orders",
            "orders_by_priority",
            "random_orders",
            "robot_sequences",
            "RouteCosts",
        ),
        "parts": ("independent_parts", "Part", "part_problem", "sub_problem"),
        "plan": ("Objectives", "objectives_of", "Plan", "PLAN_FORMAT", "PlanStep"),
        "semantics": (
            "check_supported",
            "earliest_schedule",
            "Job",
            "KANOA",
            "KANOA_2022",
            "lateness",
            "make_job",
            "missed_window",
            "robot_steps",
            "RobotSteps",
            "SEMANTICS",
            "Semantics",
            "semantics_named",
            "Step",
            "Timing",
        ),
    },
)
