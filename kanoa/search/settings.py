"""What a search is asked to do: its strategy, sizes, seeds and limits (kanoa.search.nsga runs
it).

Kept apart from the search itself so that what only reads or checks settings (the sweep
reader, the command line's validation) does not load NSGA-II, CP-SAT and their libraries.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from kanoa.mdp import DEFAULT_BUILDER, Limits
from kanoa.model import Mission, Problem
from kanoa.schedule import allocation_rules, independent_parts

# direct and pool: NSGA-II; exhaustive: the exact front by enumeration; exact: by CP-SAT
STRATEGIES = ("direct", "pool", "exhaustive", "exact")


@dataclass(frozen=True)
class Settings:
    strategy: str = "direct"  # one of STRATEGIES (kanoa.pipeline.solving.solve runs every one)
    population: int = 32
    generations: int = 100
    seed: int = 1
    search_seconds: float | None = None  # of search, then stop with the best found (--time-limit)
    allocations: int = 30  # pool: allocations drawn
    orders: int = 10  # pool: orders per allocation
    limits: Limits = field(default_factory=Limits)
    # Processes checking cluster models in parallel (1: in this process). With explicit models
    # (under a millisecond each) most of a search is Python outside the checks: eight hospital
    # copies took 11.4 s with 2 processes against 7.5-8.1 s with 1, so 1 is the default.
    jobs: int = 1
    stall: int = 8  # stop after this many generations without progress (see _Progress)
    # direct: local search after each generation (kanoa/search/local/improve.py,
    # kanoa/search/local/reassign.py)
    local_search: bool = True
    # direct: most polishes of the front (polish_front) when the search would stop; after
    # one that moved the front the generations go on (besides the early polish, see _run)
    polishes: int = 1
    builder: str = DEFAULT_BUILDER  # how cluster models reach Storm (kanoa.mdp.evaluation.BUILDERS)
    # direct: the greedy constructions and the routes seed (kanoa/search/anchors.py) in the first
    # population (off: all of it random, to see what the search does on its own)
    greedy_seeds: bool = True
    # direct: CP-SAT's deterministic time for the anchor and again for the boxes
    # (kanoa/search/anchors.py): None sizes it from the mission (`anchor_seconds`), 0 turns them off
    anchors: float | None = None


def sized_settings(problem: Problem, mission: Mission) -> tuple[int, int]:
    """The default population and most generations for a problem: from the size of its
    largest independent part (kanoa/schedule/parts.py; parts are searched side by side, and
    combined), 32 and 100 up to 32 instances, then growing with the part: 48 at 64 instances, 80 at
    128, at most 96; generations one per instance from 100 on. The stall rule (_Progress) usually
    ends a search well before."""
    rules = allocation_rules(problem, mission)
    n = max((len(p.instances) for p in independent_parts(problem, mission, rules)), default=0)
    population = 32 if n <= 32 else min(96, 32 + 4 * ((n - 32) // 8))
    return population, max(100, n)
