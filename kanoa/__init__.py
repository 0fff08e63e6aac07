"""kanoa: formal task allocation and scheduling for heterogeneous multi-robot missions.

The front door: `kanoa.solve(problem, settings)` (kanoa/pipeline/solving.py) finds a problem's
Pareto-optimal plans, as `kanoa solve` and every sweep variant do; `kanoa.parse_file` reads a
problem. The parts, lowest first (a package imports only those before it): `model`,
`language`, `schedule`, `mdp`, `pareto`, `exact`, `search`, `pipeline`.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any

__version__ = "0.1.0"


def lazy_face(
    package: str, exports: Mapping[str, tuple[str, ...]]
) -> tuple[Callable[[str], Any], list[str]]:
    """A package face's `__getattr__` and `__all__` (PEP 562): `exports` maps each module of
    the package to its public names, each loaded from its module when first asked for, so that
    importing one part (the sweep reader, say) does not load another's libraries (pymoo,
    CP-SAT)."""
    where = {name: module for module, names in exports.items() for name in names}

    def __getattr__(name: str) -> Any:
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        setattr(sys.modules[package], name, value)  # found directly from now on
        return value

    return __getattr__, sorted(where)


__getattr__, __all__ = lazy_face(
    __name__,
    {
        "language": ("parse", "parse_file"),
        "model": ("Problem", "ProblemError"),
        "pipeline": ("Hooks", "SettingError", "Solution", "SolveSettings", "solve"),
        "search": ("Settings",),
    },
)
__all__ = [*__all__, "lazy_face"]
