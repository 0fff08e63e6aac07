"""The `kanoa` command: one subcommand per job, errors as one line and an exit code.

Exit codes: 0 success, 2 bad input (problem file, arguments), 3 no feasible plan (later stages).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from rich.console import Console

from kanoa.problem import ProblemError

EXIT_BAD_INPUT = 2


class _ArgumentParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (no usage dump) with exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def build_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(
        prog="kanoa",
        description="Formal task allocation and scheduling for heterogeneous multi-robot missions.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_ArgumentParser)
    check = sub.add_parser(
        "check",
        help="parse and validate a problem file and print its summary",
        description="Parse and validate a problem file; print locations, robots, task types, "
        "instances, constraints and distances.",
    )
    check.add_argument("problem", help="problem file (.mydsl)")
    check.add_argument("--seed", type=int, default=1, help="roadmap seed (worlds with obstacles)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    console = Console()
    try:
        if args.command == "check":
            from runner.summary import check_summary

            check_summary(args.problem, console, seed=args.seed)
    except ProblemError as e:
        Console(stderr=True, highlight=False, soft_wrap=True).print(f"error: {e}", markup=False)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("kanoa: interrupted\n")
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
