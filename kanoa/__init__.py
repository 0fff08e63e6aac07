"""kanoa: formal task allocation and scheduling for heterogeneous multi-robot missions."""

__version__ = "0.1.0"
