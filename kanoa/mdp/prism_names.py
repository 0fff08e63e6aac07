"""PRISM identifiers of cluster models, shared by every encoding (kanoa/mdp/prism.py,
kanoa/mdp/prism_2022.py): readable ones made from robot and instance names, or indexed ones where
readable ones would clash with each other, with a keyword of PRISM or Storm, or with Storm's
reserved prefix."""

from __future__ import annotations

import re
from dataclasses import dataclass

from kanoa.schedule import Job


@dataclass(frozen=True)
class PrismModel:
    """PRISM text of one cluster, and an upper bound on its reachable states (None: unknown)."""

    text: str
    state_bound: int | None


def ident(name: str) -> str:
    """The readable PRISM identifier of an instance or robot name (`m3/1/0` -> `m3_1_0`); it
    may clash with another's or be a keyword: models take theirs from `prism_ids`."""
    out = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return out if re.match(r"[A-Za-z_]", out) else f"_{out}"


# Reserved words of PRISM (its manual) and of Storm's PRISM parser (found by parsing each as a
# module, variable and action name with stormpy 2.0): no identifier may be one of them.
PRISM_KEYWORDS = frozenset(
    {
        "A",
        "C",
        "E",
        "F",
        "G",
        "I",
        "P",
        "R",
        "S",
        "U",
        "W",
        "X",
        "bool",
        "ceil",
        "clock",
        "const",
        "ctmc",
        "ctmdp",
        "double",
        "dtmc",
        "endinit",
        "endinvariant",
        "endmodule",
        "endobservables",
        "endrewards",
        "endsystem",
        "false",
        "filter",
        "floor",
        "formula",
        "func",
        "global",
        "init",
        "invariant",
        "int",
        "label",
        "ma",
        "max",
        "mdp",
        "min",
        "module",
        "nondeterministic",
        "observable",
        "observables",
        "of",
        "Pmax",
        "Pmin",
        "pomdp",
        "popta",
        "probabilistic",
        "prob",
        "pta",
        "rate",
        "rewards",
        "Rmax",
        "Rmin",
        "smg",
        "stochastic",
        "system",
        "true",
    }
)


@dataclass(frozen=True)
class Naming:
    """Every identifier an encoding makes: fixed ones, and patterns over a robot's id `{r}`
    and an instance's id `{i}` (all encodings of one semantics together, so that a job gets
    the same ids whichever encoding is built)."""

    fixed: frozenset[str]
    robot: tuple[str, ...]
    instance: tuple[str, ...]
    pair: tuple[str, ...]


@dataclass(frozen=True)
class PrismIds:
    robot: dict[str, str]
    instance: dict[str, str]
    indexed: bool  # readable ids clashed: each carries its index


def prism_ids(job: Job, naming: Naming) -> PrismIds:
    """PRISM ids of the job's robots and instances: the readable `ident`s when every
    identifier `naming` makes from them is distinct, no keyword and legal in Storm (modules,
    variables, formulas and actions taken as one namespace, the strictest reading).
    Otherwise every id gets its index in front (`R0_min`, `I2_m3_0`), which cannot clash:
    an identifier then reads as a fixed name, or `R<k>_` + robot k's id, or `I<k>_` /
    `end_I<k>_` + instance k's id, then a pattern's suffix, and no suffix or fixed name
    starts like an id; none starts with `__`, which Storm reserves."""
    robots = [r.robot for r in job.robots]
    readable = PrismIds(
        {r: ident(r) for r in robots}, {i: ident(i) for i in job.instances}, indexed=False
    )
    if not _clashes(readable, naming):
        return readable
    indexed = PrismIds(
        {r: f"R{k}_{ident(r)}" for k, r in enumerate(robots)},
        {i: f"I{k}_{ident(i)}" for k, i in enumerate(job.instances)},
        indexed=True,
    )
    if _clashes(indexed, naming):  # impossible by the argument above: a bug in `naming`
        raise AssertionError(f"indexed PRISM ids clash: {indexed}")
    return indexed


def _clashes(ids: PrismIds, naming: Naming) -> bool:
    names = identifiers(ids, naming)
    return (
        len(set(names)) < len(names)
        or not PRISM_KEYWORDS.isdisjoint(names)
        or any(n.startswith("__") for n in names)  # Storm reserves these ("illegal identifier")
    )


def identifiers(ids: PrismIds, naming: Naming) -> list[str]:
    """Every identifier `naming` can make from the ids (every robot with every instance)."""
    names = list(naming.fixed)
    names += [p.format(r=r) for r in ids.robot.values() for p in naming.robot]
    names += [p.format(i=i) for i in ids.instance.values() for p in naming.instance]
    names += [
        p.format(r=r, i=i)
        for r in ids.robot.values()
        for i in ids.instance.values()
        for p in naming.pair
    ]
    return names


def ids_note(ids: PrismIds) -> list[str]:
    """The header comment of a model whose ids are indexed."""
    if not ids.indexed:
        return []
    return ["// ids carry indices: the names clash as PRISM identifiers or are keywords"]
