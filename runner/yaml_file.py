"""Reading a YAML input file (sweeps, orders) with positions, errors as one-line ProblemErrors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from kanoa.problem import Pos, ProblemError


def read_yaml(path: str | Path, what: str) -> tuple[Any, yaml.Node | None]:
    """The data (yaml.safe_load) and its node tree (for line and column of every key) of a
    file; `what` names the file's kind in errors ("sweep file")."""
    file = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        reason = e.strerror if isinstance(e, OSError) and e.strerror else str(e)
        raise ProblemError(f"cannot read {what}: {reason}", file) from None
    try:
        return yaml.safe_load(text), yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        pos = Pos(mark.line + 1, mark.column + 1, "") if mark else None
        raise ProblemError(f"YAML syntax error: {e.problem or e.context}", file, pos) from None
    except yaml.YAMLError as e:
        raise ProblemError(f"YAML error: {e}", file) from None
