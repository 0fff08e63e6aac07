"""Reading a problem file for a command: the notes of an earlier dialect of the language
(kanoa/language/dialects.py) go to stderr, before any error the file has."""

from __future__ import annotations

from rich.console import Console

from kanoa.language import parse_file
from kanoa.model import Problem


def read_problem(path: str, errors: Console) -> Problem:
    notes: list[str] = []
    try:
        return parse_file(path, notes=notes)
    finally:
        for note in notes:
            errors.print(f"note: {path}: {note}", markup=False)
