"""One MDP per cluster: its PRISM encodings, the explicit model for Storm's sparse engine, the
check by Storm, and the evaluation of robot orders into the three objectives."""

from kanoa import lazy_face

__getattr__, __all__ = lazy_face(
    __name__,
    {
        "check": (
            "address_space",
            "check_cluster",
            "check_explicit",
            "CheckResult",
            "done_by",
            "PROPERTIES",
            "PROPERTIES_TEXT",
            "stop_model_checker",
        ),
        "evaluation": (
            "BUILDERS",
            "DEFAULT_BUILDER",
            "Cache",
            "cache_key",
            "check_job",
            "cluster_jobs",
            "diagnosis",
            "end_time_distribution",
            "evaluate",
            "Evaluation",
            "EXPLICIT_RECOVERY_STATES",
            "job_key",
            "Key",
            "Limits",
            "model_hash",
            "run_check",
        ),
        "explicit": ("explicit_model", "ModelLimit"),
        "prism": ("build_mdp", "robot_ids", "steps_from_path"),
        "prism_2022": ("build_mdp_2022", "NAMING_2022"),
        "prism_kanoa": ("build_kanoa_mdp", "NAMING", "VARIANTS"),
        "prism_names": ("identifiers", "prism_ids"),
    },
)
