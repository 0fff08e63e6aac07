"""The `kanoa` command: one subcommand per job, errors as one line and an exit code.

Exit codes: 0 success, 2 bad input (problem file, arguments), 3 no feasible plan (later stages).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence

from rich.console import Console

from kanoa.model import ProblemError
from runner.arguments import EXIT_BAD_INPUT, OneLineArgumentParser

POOL_ORDERS = 10  # --orders when not given


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineArgumentParser(
        prog="kanoa",
        description="Formal task allocation and scheduling for heterogeneous multi-robot missions.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineArgumentParser)
    check = sub.add_parser(
        "check",
        help="parse and validate a problem file and print its summary",
        description="Parse and validate a problem file; print locations, robots, task types, "
        "instances, constraints and distances.",
    )
    check.add_argument("problem", help="problem file (.mydsl)")
    _roadmap_seed_option(check)
    ev = sub.add_parser(
        "evaluate",
        help="evaluate robot orders you wrote: feasibility, objectives, plan and models",
        description="Evaluate one plan: ORDERS.yaml maps each deployed robot to its ordered "
        "list of instance ids (e.g. 'r3: [m3/0, m3/1/0, m3/1/1]'). Prints feasibility and the "
        "three objectives; writes plan.json and cluster-K.prism/.props into DIR.",
    )
    ev.add_argument("problem", help="problem file (.mydsl)")
    ev.add_argument("orders", help="orders file (.yaml)")
    ev.add_argument("--semantics", default="kanoa", choices=["kanoa", "kanoa-2022"])
    ev.add_argument("--out", metavar="DIR", help="output folder (default results/evaluate/...)")
    ev.add_argument(
        "--unreduced", action="store_true", help="use the unreduced, paper-style models"
    )
    _builder_option(ev)
    _roadmap_seed_option(ev)
    rp = sub.add_parser(
        "replan",
        help="plan the rest of a mission after events (a robot broken, a step delayed, an "
        "instance failed), keeping what was done",
        description="Read a plan and the events that happened while it ran (spec §10); plan "
        "the rest of the mission with the same search; write plans that keep the done steps.",
    )
    rp.add_argument("problem", help="problem file (.mydsl)")
    rp.add_argument("plan", help="the plan that ran (a plan-K.json of kanoa solve)")
    rp.add_argument("events", help="events file (.yaml)")
    rp.add_argument(
        "--seed", type=_search_seed, default=1, help="random seed, 0..2**32-1 (default 1)"
    )
    rp.add_argument(
        "--relax",
        nargs="?",
        const="constraints",
        choices=("constraints", "drop-critical"),
        help="when the rest of the mission has no plan, relax it as kanoa solve --relax does",
    )
    rp.add_argument("--out", metavar="DIR", help="output folder (default results/replan/NAME)")
    _roadmap_seed_option(rp)
    sv = sub.add_parser(
        "solve",
        help="search the Pareto front of a problem (NSGA-II over allocations and orders)",
        description="Search Pareto-optimal plans; write pareto.csv, plans/*.json, pareto.png, "
        "gantt.png and summary.json into DIR.",
    )
    sv.add_argument("problem", help="problem file (.mydsl)")
    sv.add_argument(
        "--copies",
        type=_positive,
        default=1,
        metavar="N",
        help="solve N disjoint copies of the problem, 300 apart in x (kanoa/model/copies.py): "
        "their exact front follows from the problem's",
    )
    sv.add_argument(
        "--strategy",
        default="direct",
        choices=["direct", "pool", "exhaustive", "exact"],
        help="direct (default) or pool: NSGA-II; exhaustive: the exact front by enumeration; "
        "exact: the exact front by constraint programming (CP-SAT), anytime: each point "
        "printed as found, said proven or not, and whether the front is proven complete",
    )
    sv.add_argument(
        "--max-candidates",
        type=_positive,
        help="exhaustive: most allocations plus order sets to enumerate (default 5,000,000)",
    )
    sv.add_argument(
        "--population",
        type=_positive,
        help="population size (default from the size of the largest independent part: 32 up "
        "to 32 instances, 80 at 128, at most 96)",
    )
    sv.add_argument(
        "--generations",
        type=_positive,
        help="most generations (default 100, or one per instance of the largest part); the "
        "search stops earlier once it stops making progress",
    )
    sv.add_argument(
        "--stall",
        type=_count,
        default=8,
        help="stop after this many generations in which neither the front changed nor the "
        "population's feasible share rose (0: never; default 8)",
    )
    sv.add_argument(
        "--no-local-search",
        action="store_true",
        help="direct: no local search (the memetic step and the Pareto local search after each "
        "generation, the polishes of the front early and before the search stops)",
    )
    sv.add_argument(
        "--seed", type=_search_seed, default=1, help="random seed, 0..2**32-1 (default 1)"
    )
    sv.add_argument(
        "--time-limit", type=_seconds, metavar="SECONDS", help="stop after this long (> 0)"
    )
    sv.add_argument("--semantics", default="kanoa", choices=["kanoa", "kanoa-2022"])
    sv.add_argument("--allocations", type=_positive, help="pool: allocations drawn (default 30)")
    sv.add_argument(
        "--orders", type=_positive, help=f"pool: orders per allocation (default {POOL_ORDERS})"
    )
    sv.add_argument("--jobs", type=_positive, default=1, help="processes checking models")
    _builder_option(sv)
    sv.add_argument(
        "--reference",
        metavar="FRONT.csv|exact|certified",
        help="a reference front (failure_probability, idle, travel columns; a pareto.csv is "
        "one), or exact (enumerated first) or certified (the exact strategy first), as a "
        "sweep's reference: print and write the front's quality against it",
    )
    sv.add_argument(
        "--relax",
        nargs="?",
        const="constraints",
        choices=("constraints", "drop-critical"),
        help="when no plan is feasible, relax the constraints as little as needed (time "
        "available, then max idle, minimum success, task limits, then drop the least critical "
        "mission tasks; 'drop-critical' may drop critical ones too) and solve that",
    )
    sv.add_argument(
        "--bound",
        type=_seconds,
        metavar="SECONDS",
        help="after the search, prove a lower bound of each objective (as kanoa bound, within "
        "SECONDS) and print the front's proven gap to it; summary.json gets it too",
    )
    sv.add_argument("--out", metavar="DIR", help="output folder (default results/solve/NAME)")
    _roadmap_seed_option(sv)
    bd = sub.add_parser(
        "bound",
        help="proven lower bounds of the objectives, and a front's proven gap to them",
        description="Prove a lower bound of each objective (the ideal point): combinatorial "
        "bounds and the constraint model's (CP-SAT), each objective minimised alone. With "
        "--front, the proven gap of the front's best value in each objective. Writes JSON.",
    )
    bd.add_argument("problem", help="problem file (.mydsl)")
    bd.add_argument(
        "--front",
        metavar="FRONT.csv",
        help="a front (failure_probability, idle, travel columns); a pareto.csv of kanoa "
        "solve also gives its plans as the solver's first guesses",
    )
    bd.add_argument(
        "--time-limit",
        type=_seconds,
        default=60.0,
        metavar="SECONDS",
        help="the constraint solver's time, shared by the three objectives (default 60)",
    )
    bd.add_argument("--semantics", default="kanoa", choices=["kanoa", "kanoa-2022"])
    bd.add_argument(
        "--out", metavar="FILE.json", help="where to write (default results/bound/NAME.json)"
    )
    _roadmap_seed_option(bd)
    sw = sub.add_parser(
        "sweep",
        help="run a sweep of scenario variants, recording each into an MCAP file",
        description="Expand a sweep file into variants and run the full pipeline of each on "
        "worker processes; one MCAP file per variant under results/<sweep>/<timestamp>/.",
    )
    sw.add_argument("sweep", help="sweep file (.yaml)")
    sw.add_argument("--dry-run", action="store_true", help="list the variants, run nothing")
    sw.add_argument(
        "--only",
        action="append",
        metavar="PATTERN",
        help="run only the variants whose name matches this glob, with its seed or without "
        "(floor36, 'chains-*', hospital-s2); repeatable",
    )
    sw.add_argument("--jobs", type=_positive, default=2, help="worker processes (default 2)")
    sw.add_argument("--out", metavar="DIR", help="output folder; an existing one is resumed")
    sw.add_argument(
        "--resume", action="store_true", help="continue the sweep's latest output folder"
    )
    sw.add_argument("--force", action="store_true", help="redo variants recorded before")
    sw.add_argument("--backend", default="loky", choices=["loky", "dask"])
    sw.add_argument("--scheduler", metavar="ADDRESS", help="dask scheduler address")
    sw.add_argument(
        "--no-record",
        action="store_true",
        help="run without writing MCAP files (to measure recording's cost)",
    )
    rc = sub.add_parser(
        "recover",
        help="rewrite a truncated MCAP file keeping every complete chunk",
        description="Rewrite a truncated or interrupted MCAP file, keeping every complete "
        "chunk; writes NAME.recovered.mcap unless DST is given.",
    )
    rc.add_argument("src", help="the damaged .mcap (or .mcap.partial) file")
    rc.add_argument("dst", nargs="?", help="where to write the recovered file")
    rp = sub.add_parser(
        "report",
        help="aggregate MCAP recordings into an efficiency table (CSV, Markdown, HTML)",
        description="Read MCAP files (or folders of them) and write an efficiency table per "
        "variant as efficiency.csv, efficiency.md and report.html (with plots). Truncated or "
        "foreign files are reported and skipped.",
    )
    rp.add_argument("results", nargs="+", help="MCAP files or folders holding them")
    rp.add_argument(
        "--out",
        metavar="DIR",
        help="where to write (default: the folder given, when one is; else results/report)",
    )
    ry = sub.add_parser(
        "replay",
        help="re-check a logged run's models and re-run it; print every difference",
        description="Re-check every logged PRISM model with Storm and re-run the variant from "
        "its logged problem, parameters and seed; print the differences and exit 1 on any.",
    )
    ry.add_argument("file", help="a run's .mcap file")
    ry.add_argument("--list", action="store_true", help="list the run's events as a table")
    ry.add_argument("--model", metavar="HASH", help="a logged model (with --extract)")
    ry.add_argument(
        "--extract", metavar="DIR", help="write the model and its properties file into DIR"
    )
    ry.add_argument(
        "--plan", type=_count, metavar="N", help="draw plan N of the logged front as a Gantt chart"
    )
    ry.add_argument(
        "--replanned",
        action="store_true",
        help="with --plan N: plan N of the front replanned after the variant's events",
    )
    ry.add_argument("--out", metavar="PATH", help="where --plan writes its PNG")
    ry.add_argument(
        "--models-only", action="store_true", help="re-check the models, do not re-run the search"
    )
    return parser


def _builder_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--builder",
        # kanoa.mdp's DEFAULT_BUILDER and BUILDERS, spelled out: the command line starts
        # without loading Storm (tests/test_cli.py holds them equal)
        default="explicit",
        choices=["explicit", "prism"],
        help="how cluster models reach Storm: generated directly (explicit, default) or built "
        "by Storm from their PRISM text (prism); same models and values",
    )


def _roadmap_seed_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--roadmap-seed",
        type=_roadmap_seed,
        default=1,
        metavar="SEED",
        help="OMPL's roadmap seed, 1..2**32-1, for worlds with obstacles (default 1; a sweep's "
        "search: roadmap_seed)",
    )


def _line_to(line: str, out: Console, errors: Console) -> None:
    """recover reports errors and results through one callback: errors go to stderr."""
    (errors if line.startswith("error") else out).print(line, markup=False, highlight=False)


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _roadmap_seed(text: str) -> int:
    # OMPL ignores seed 0 and keeps 32 bits, so other values would not be the seed asked for.
    value = _positive(text)
    if value >= 2**32:
        raise argparse.ArgumentTypeError(f"expected a seed in 1..4294967295, got {text!r}")
    return value


def _search_seed(text: str) -> int:
    # numpy's generators (pymoo) take seeds in 0..2**32-1 only.
    value = _count(text)
    if value >= 2**32:
        raise argparse.ArgumentTypeError(f"expected a seed in 0..4294967295, got {text!r}")
    return value


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "solve":
        for strategy, options in (
            ("pool", ("allocations", "orders")),
            ("exhaustive", ("max_candidates",)),
        ):
            given = [o for o in options if getattr(args, o) is not None]
            if given and args.strategy != strategy:
                named = " and ".join(f"--{o.replace('_', '-')}" for o in given)
                verb = "apply" if len(given) > 1 else "applies"
                sys.stderr.write(
                    f"kanoa solve: error: {named} {verb} to --strategy {strategy} only "
                    f"(the strategy is {args.strategy})\n"
                )
                return EXIT_BAD_INPUT
    # ":x:" in a path or message is text, not an emoji; piped into a log, tables are not cut
    # at rich's 80 columns (COLUMNS still wins).
    width = None if sys.stdout.isatty() or "COLUMNS" in os.environ else 132
    console = Console(emoji=False, width=width)
    errors = Console(stderr=True, highlight=False, soft_wrap=True, emoji=False)
    try:
        if args.command == "check":
            from runner.commands.check import check_summary

            check_summary(args.problem, console, roadmap_seed=args.roadmap_seed, errors=errors)
        elif args.command == "replan":
            from runner.commands.replan import replan_command

            return replan_command(
                args.problem,
                args.plan,
                args.events,
                out=args.out,
                seed=args.seed,
                relax=args.relax,
                roadmap_seed=args.roadmap_seed,
                console=console,
                errors=errors,
            )
        elif args.command == "evaluate":
            from runner.commands.evaluate import evaluate_command

            return evaluate_command(
                args.problem,
                args.orders,
                semantics=args.semantics,
                out=args.out,
                reduced=not args.unreduced,
                builder=args.builder,
                roadmap_seed=args.roadmap_seed,
                console=console,
                errors=errors,
            )
        elif args.command == "solve":
            from runner.commands.solve import solve_command

            return solve_command(
                args.problem,
                strategy=args.strategy,
                population=args.population,
                generations=args.generations,
                stall=args.stall,
                local_search=not args.no_local_search,
                seed=args.seed,
                time_limit=args.time_limit,
                semantics=args.semantics,
                out=args.out,
                allocations=args.allocations,
                orders=args.orders or POOL_ORDERS,
                jobs=args.jobs,
                builder=args.builder,
                reference=args.reference,
                max_candidates=args.max_candidates,
                copies=args.copies,
                relax=args.relax,
                bound=args.bound,
                roadmap_seed=args.roadmap_seed,
                console=console,
                errors=errors,
            )
        elif args.command == "bound":
            from runner.commands.bound import bound_command

            return bound_command(
                args.problem,
                front=args.front,
                time_limit=args.time_limit,
                semantics=args.semantics,
                out=args.out,
                roadmap_seed=args.roadmap_seed,
                console=console,
                errors=errors,
            )
        elif args.command == "sweep":
            from runner.commands.sweep import sweep_command

            return sweep_command(args, console, errors)
        elif args.command == "report":
            from runner.commands.report import report_command

            return report_command(args, console, errors)
        elif args.command == "replay":
            from runner.commands.replay import replay_command

            return replay_command(args, console, errors)
        elif args.command == "recover":
            from runner.commands.recover import recover_command

            return recover_command(
                args.src, args.dst, print_line=lambda line: _line_to(line, console, errors)
            )
    except ProblemError as e:
        errors.print(f"error: {e}", markup=False)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("kanoa: interrupted\n")
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
