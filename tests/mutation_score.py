"""The mutation score of `make mutants`, per area, from mutmut's results.

    python tests/mutation_score.py [--survivors N]

mutmut (`mutmut run`, configured in pyproject.toml) keeps each source file's results in
`mutants/<path>.meta`; reruns only test the mutants whose function or tests changed. This reads
those files and prints, per area (kanoa/, and the runner's recording, sweeps, execution and
report), the mutants killed (a test failed, timed out or crashed), survived, with no test
reaching them, and not run yet; the score is killed plus justified over all that were run.
Survivors judged equivalent (no test can tell them from the code) are listed in
tests/mutants-equivalent.txt, one per line: the mutant's name, a colon and why.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

from mutmut.stats import status_by_exit_code

ROOT = Path(__file__).resolve().parent.parent
MUTANTS = ROOT / "mutants"
EQUIVALENT = ROOT / "tests" / "mutants-equivalent.txt"
AREAS = {  # area -> path prefixes, as in pyproject.toml's only_mutate
    "kanoa": ("kanoa/",),
    "runner": ("runner/record/", "runner/sweep/", "runner/execute/", "runner/report/"),
}
KILLED = {"killed", "timeout", "segfault"}
AIMS = {"kanoa": 0.90, "runner": 0.80}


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
        if area is None:
            continue
        codes = json.loads(meta.read_text())["exit_code_by_key"]
        for name, code in codes.items():
            out[area].append((name, "not run" if code is None else status_by_exit_code[code]))
    return out


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--survivors", type=int, default=40, help="survivors to list per area")
    args = parser.parse_args(argv)
    if not MUTANTS.is_dir():
        print(f"{MUTANTS}: no mutmut results yet (run make mutants)", file=sys.stderr)
        return 2
    justified = equivalent()
    for area, found in results().items():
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
        )
        per_function = Counter(n.rsplit("__mutmut_", 1)[0] for n in left)
        for function, n in per_function.most_common(args.survivors):
            print(f"  {n:4d} left in {function}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
