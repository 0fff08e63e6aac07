"""Reference front files (runner/files/fronts.py): what they hold, and one-line errors."""

from __future__ import annotations

import pytest

from kanoa.model import ProblemError
from runner.files.fronts import read_front


def test_a_pareto_csv_is_a_reference_front(tmp_path) -> None:
    path = tmp_path / "pareto.csv"
    path.write_text(
        "point,failure_probability,idle,travel,allocation,orders,plan\n"
        '1,0.418442886,1,57,"m1: r1, r2",x,plans/plan-1.json\n'
        "\n"
        "2,0.418442886,2,56.5,y,z,\n"
    )
    assert read_front(path) == [(0.418442886, 1.0, 57.0), (0.418442886, 2.0, 56.5)]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "empty file"),
        ("failure_probability,idle\n0.1,2\n", ":1:1: missing column travel"),
        ("failure_probability,idle,travel\n", "no points"),
        ("failure_probability,idle,travel\n0.1,2,3\n0.2,-1,3\n", ":3:2: idle '-1' is not a number"),
        ("idle,travel,failure_probability\n1,2,nan\n", ":2:3: failure_probability 'nan' is not in"),
        ("failure_probability,idle,travel\n0.1,2\n", ":2:3: travel '' is not a number"),
    ],
)
def test_defects_are_one_line_errors_at_their_line(tmp_path, text: str, message: str) -> None:
    path = tmp_path / "front.csv"
    path.write_text(text)
    with pytest.raises(ProblemError) as e:
        read_front(path)
    assert message in str(e.value) and "\n" not in str(e.value)
    assert str(e.value).startswith(str(path))


def test_a_missing_file_is_named(tmp_path) -> None:
    with pytest.raises(ProblemError, match="cannot read the reference front"):
        read_front(tmp_path / "absent.csv")
