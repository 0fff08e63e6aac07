"""The mutation score of `make mutants`, per area, from mutmut's results.

    python tests/mutation_score.py [--survivors N]
    python tests/mutation_score.py --draw N      # names of a seeded sample of N per area
    python tests/mutation_score.py --sample N    # the score of that sample, with its interval

mutmut (`mutmut run`, configured in pyproject.toml) keeps each source file's results in
`mutants/<path>.meta`; reruns only test the mutants whose function or tests changed. This reads
those files and prints, per area (kanoa/, and the runner's recording, sweeps, execution and
report), the mutants killed (a test failed, timed out or crashed), survived, with no test
reaching them, and not run yet; the score is killed plus justified over all that were run.
Survivors judged equivalent (no test can tell them from the code) are listed in
tests/mutants-equivalent.txt, one per line: the mutant's name, a colon and why.

A whole run is about 30,000 mutants (hours on two cores), so `make mutants SAMPLE=N` tests a
uniform random sample of N mutants per area, drawn with a fixed seed from the names mutmut
generated, and reports the sample's score with its 95% Wilson interval: an estimate of the
whole score that a rerun on the same code reproduces.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from collections import Counter
from pathlib import Path

from mutmut.stats import status_by_exit_code
from scipy.stats import binomtest

ROOT = Path(__file__).resolve().parent.parent
MUTANTS = ROOT / "mutants"
EQUIVALENT = ROOT / "tests" / "mutants-equivalent.txt"
AREAS = {  # area -> path prefixes, as in pyproject.toml's only_mutate
    "kanoa": ("kanoa/",),
    "runner": ("runner/record/", "runner/sweep/", "runner/execute/", "runner/report/"),
}
KILLED = {"killed", "timeout", "segfault"}
AIMS = {"kanoa": 0.90, "runner": 0.80}
SEED = 32  # of the sample: the issue that asked for it


def equivalent() -> dict[str, str]:
    """Mutant name -> why it is equivalent."""
    if not EQUIVALENT.exists():
        return {}
    out = {}
    for line in EQUIVALENT.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, _, why = line.partition(":")
            out[name.strip()] = why.strip()
    return out


def results() -> dict[str, list[tuple[str, str]]]:
    """Area -> (mutant, status) of every mutant generated, 'not run' for those not yet run."""
    out: dict[str, list[tuple[str, str]]] = {a: [] for a in AREAS}
    for meta in sorted(MUTANTS.rglob("*.py.meta")):
        source = meta.relative_to(MUTANTS).as_posix().removesuffix(".meta")
        area = next((a for a, ps in AREAS.items() if source.startswith(ps)), None)
        if area is None or not (MUTANTS.parent / source).exists():
            continue  # a module moved or removed since: its mutants are no longer the code's
        codes = json.loads(meta.read_text())["exit_code_by_key"]
        for name, code in codes.items():
            out[area].append((name, "not run" if code is None else status_by_exit_code[code]))
    return out


def draw(found: dict[str, list[tuple[str, str]]], size: int) -> dict[str, set[str]]:
    """Per area, a uniform sample of `size` mutant names (all of them if fewer): the `size`
    names of least seeded hash. The same whatever the results, and nearly the same after a
    code change: a function's new or vanished mutants move only the sample's edge (a draw
    over the list of names would reshuffle the whole sample)."""

    def rank(name: str) -> bytes:
        return hashlib.sha256(f"{SEED}:{name}".encode()).digest()

    return {
        area: set(sorted((n for n, _ in mutants), key=rank)[:size])
        for area, mutants in found.items()
    }


def interval(hits: int, total: int) -> tuple[float, float]:
    """The 95% Wilson interval of a share of hits in total."""
    ci = binomtest(hits, total).proportion_ci(confidence_level=0.95, method="wilson")
    return float(ci.low), float(ci.high)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--survivors", type=int, default=40, help="survivors to list per area")
    parser.add_argument("--draw", type=int, metavar="N", help="print a sample's mutant names")
    parser.add_argument("--sample", type=int, metavar="N", help="score the sample of --draw N")
    args = parser.parse_args(argv)
    found_by_area = results() if MUTANTS.is_dir() else {}
    if not any(found_by_area.values()):
        print(f"{MUTANTS}: no mutmut results yet (run make mutants)", file=sys.stderr)
        return 2
    size = args.draw or args.sample
    if size is not None and size < 1:
        print(f"--draw/--sample {size}: the sample needs at least one mutant", file=sys.stderr)
        return 2
    if args.draw:
        print("\n".join(sorted(set().union(*draw(found_by_area, args.draw).values()))))
        return 0
    if args.sample:
        drawn = draw(found_by_area, args.sample)
        found_by_area = {a: [m for m in f if m[0] in drawn[a]] for a, f in found_by_area.items()}
    justified = equivalent()
    for area, found in found_by_area.items():
        counts = Counter(status for _, status in found)
        run = [(n, s) for n, s in found if s not in ("not run", "skipped")]
        killed = sum(1 for _, s in run if s in KILLED)
        why = sum(1 for n, s in run if s not in KILLED and n in justified)
        score = (killed + why) / len(run) if run else 0.0
        left = [n for n, s in run if s not in KILLED and n not in justified]
        print(
            f"{area}: score {score:.1%} of {len(run)} run (aim {AIMS[area]:.0%}): "
            f"{killed} killed, {why} equivalent, {len(left)} left ("
            + ", ".join(
                f"{sum(1 for n, s in run if s == k and n not in justified)} {k}"
                for k in ("survived", "no tests", "suspicious")
            )
            + f"); {counts['not run']} not run yet"
            + (
                " (95% interval {:.1%}-{:.1%})".format(*interval(killed + why, len(run)))
                if args.sample and run
                else ""
            )
        )
        if args.sample:  # a sample's survivors are few: by name, to look at one by one
            for name in sorted(left)[: args.survivors]:
                print(f"  left: {name} ({dict(run)[name]})")
            continue
        per_function = Counter(n.rsplit("__mutmut_", 1)[0] for n in left)
        for function, n in per_function.most_common(args.survivors):
            print(f"  {n:4d} left in {function}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
