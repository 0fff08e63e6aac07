"""How often a property test reaches the branch that makes it discriminate (issue 32).

A property whose generator mostly draws cases where nothing interesting happens (an empty
front on both sides, nothing pruned, no shorter route) passes whatever the code does there. So
each property says, once per example, whether it reached its branch:

    reached(bool(front), "a non-empty front")

which is also a hypothesis event (`--hypothesis-show-statistics` lists it), and after the test
the autouse fixture `branch_share` in conftest.py fails it when fewer than `SHARE` of its
examples reached the branch (over at least `LEAST_EXAMPLES` examples: a run of one example,
say a replayed failure, proves nothing either way).

That share is exact for the derandomized draws of the ci profile (`.ci/run`). Random draws
(the default profile, and any run under mutmut, whose copy of the code feeds other constants
to hypothesis's generators) reach the branch a random number of times: a property reaching it
in 57% of all cases falls below half of 40 examples about one run in seven. There a property
fails only when its share is below `SHARE` beyond doubt: fewer hits than a share of `SHARE`
gives once in `DOUBT` runs.

With `BRANCH_SHARES=FILE` in the environment each property's tally is appended to FILE (one
JSON line per test, from every xdist worker), and `python tests/branches.py FILE` prints the
shares: the figures the README gives.
"""

from __future__ import annotations

import json
import os
import sys
from collections import Counter
from pathlib import Path

from hypothesis import event, settings
from hypothesis.control import currently_in_test_context
from scipy.stats import binom

SHARE = 0.5
LEAST_EXAMPLES = 10
DOUBT = 1000

# test id -> [examples that reached the branch, examples]
counts: dict[str, list[int]] = {}
names: dict[str, str] = {}


def current_test() -> str:
    """The running test's id, as pytest sets it ("tests/x.py::test_y (call)")."""
    return os.environ.get("PYTEST_CURRENT_TEST", "").rsplit(" ", 1)[0]


def reached(hit: bool, branch: str) -> bool:
    """Count one example of the running property: whether it reached `branch`. Returns hit."""
    test = current_test()
    tally = counts.setdefault(test, [0, 0])
    tally[0] += bool(hit)
    tally[1] += 1
    names[test] = branch
    if currently_in_test_context():  # a statistic of hypothesis's too
        event(f"{branch}: {'reached' if hit else 'not reached'}")
    return hit


def shortfall(test: str) -> str | None:
    """Why `test` reached its branch too rarely, or None (also when it never said)."""
    hits, total = counts.get(test, (0, 0))
    if total < LEAST_EXAMPLES or hits >= SHARE * total:
        return None
    if not exact_draws() and binom.cdf(hits, total, SHARE) >= 1 / DOUBT:
        return None  # a random draw's bad luck, as far as can be told
    return (
        f"{test} reached its branch ({names[test]}) in {hits} of {total} examples "
        f"({100 * hits / total:.0f}%), below {100 * SHARE:.0f}%: the generator mostly draws "
        "cases where the property checks little"
    )


def exact_draws() -> bool:
    """Whether the examples are the same every run: derandomized, and of the code itself (not
    of mutmut's copy, which sets MUTANT_UNDER_TEST)."""
    return bool(settings.default.derandomize) and "MUTANT_UNDER_TEST" not in os.environ


def shares() -> Counter[str]:
    """Per test, the percentage of its examples that reached its branch."""
    return Counter({t: round(100 * h / n) for t, (h, n) in counts.items() if n})


def record(test: str, into: Path) -> None:
    """Append `test`'s tally, if it said any, to the JSON lines of `into`."""
    if test in counts:
        hits, total = counts[test]
        line = {"test": test, "branch": names[test], "hits": hits, "examples": total}
        with into.open("a") as out:  # one short write per line: workers do not interleave
            out.write(json.dumps(line) + "\n")


def table(lines: list[str]) -> str:
    """The shares recorded in `lines` (JSON), lowest first, and their range."""
    rows = sorted(
        (json.loads(x) for x in lines if x.strip()), key=lambda r: r["hits"] / r["examples"]
    )
    if not rows:
        return "no property said which branch it reached"
    out = [
        f"{100 * r['hits'] / r['examples']:4.0f}%  {r['hits']:4d}/{r['examples']:<4d} "
        f"{r['test']}: {r['branch']}"
        for r in rows
    ]
    low, high = (round(100 * r["hits"] / r["examples"]) for r in (rows[0], rows[-1]))
    return "\n".join(
        [*out, f"{len(rows)} properties, {low}-{high}% of their examples reach their branch"]
    )


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python tests/branches.py FILE (the BRANCH_SHARES file of a test run)")
    try:
        print(table(Path(sys.argv[1]).read_text().splitlines()))
    except OSError as e:
        sys.exit(f"{sys.argv[1]}: {e.strerror}")
    except (ValueError, KeyError, TypeError) as e:  # not the JSON lines record() writes
        sys.exit(f"{sys.argv[1]}: not a BRANCH_SHARES file ({type(e).__name__}: {e})")
