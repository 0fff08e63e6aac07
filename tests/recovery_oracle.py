"""Independent check of recovery after failure (spec §8), with no model checking.

Each instance's attempts succeed or fail independently; what matters is the index of its first
successful attempt (1, 2, ..., or never). Given those indices a plan runs deterministically,
written here straight from the spec:

- an instance can run once it is the next step of all its robots and each predecessor has
  ended or been dropped; if one of its robots has stopped, it is dropped (it fails, takes no
  time, and no one waits for it);
- it starts at S = max(arrivals, ends of predecessors that ran, its window's opening); each
  attempt takes each robot its duration and the attempt as a whole the longest of them;
- recovery: help if a robot has help (the largest delay), else retry with the least count
  (continue: 0); after a failed attempt the next starts when the slowest part ends (the others
  idle meanwhile), or all wait for the slowest part and then the help delay (idle), and then
  the instance has succeeded;
- an attempt or help wait that would end after the deadline (the time available, or the
  window's close if earlier) is not started: the instance fails; at the time available its
  robots stop (their later instances are dropped), at a window's close they go on (from their
  arrival if nothing was started, and at most from the time available: no robot is busy past
  it, so every robot is done by then);
- idle per robot: S - arrival if the first attempt started, plus the recovery waits.

`exact` sums over every combination of first-success indices, weighted by its probability;
`simulate` draws them at random.
"""

from __future__ import annotations

import itertools
import math
import random
from collections.abc import Mapping
from dataclasses import dataclass

from kanoa.schedule import Job

NEVER = 0  # an instance none of whose attempts succeeds


@dataclass(frozen=True)
class Run:
    succeeded: bool  # every instance succeeded
    idle: int
    busy: int  # time the robots spent in attempts
    end: int  # when the last robot was done


def _attempt_rule(job: Job, inst: str) -> tuple[str, int, float]:
    steps = [job.step_of[q, inst][1] for q in job.partners[inst]]
    helps = [s.recovery[1] for s in steps if s.recovery[0] == "help"]
    p = math.prod(s.success for s in steps)
    if helps:
        return "help", max(helps), p
    retries = min(s.recovery[1] if s.recovery[0] == "retry" else 0 for s in steps)
    return "retry", retries, p


def run(job: Job, first_success: Mapping[str, int]) -> Run:
    """The plan's run when instance i's first successful attempt is first_success[i]."""
    robots = [r.robot for r in job.robots]
    steps = {r.robot: r.steps for r in job.robots}
    at = dict.fromkeys(robots, 0)
    clock = dict.fromkeys(robots, 0)
    stopped = dict.fromkeys(robots, False)
    ended: dict[str, int | None] = {}  # None: dropped (no one waits)
    ok, idle, busy = True, 0, 0
    while any(at[r] < len(steps[r]) for r in robots):
        ready = [
            s.instance
            for r in robots
            if at[r] < len(steps[r])
            for s in [steps[r][at[r]]]
            if all(
                at[q] < len(steps[q]) and steps[q][at[q]].instance == s.instance
                for q in job.partners[s.instance]
            )
            and all(p in ended for p in job.predecessors[s.instance])
        ]
        if not ready:
            raise ValueError("the orders wait on each other")
        inst = ready[0]
        team = job.partners[inst]
        mine = {q: steps[q][at[q]] for q in team}
        for q in team:
            at[q] += 1
        if any(stopped[q] for q in team):
            ended[inst], ok = None, False
            continue
        arrive = {q: clock[q] + mine[q].travel for q in team}
        window = job.windows.get(inst)
        waits = [e for p in job.predecessors[inst] if (e := ended[p]) is not None]
        start = max([*arrive.values(), *waits, window[0] if window else 0])
        deadline = min(job.time_available, window[1]) if window else job.time_available
        at_time_available = deadline == job.time_available
        longest = max(s.duration for s in mine.values())
        kind, amount, _ = _attempt_rule(job, inst)
        attempts = 1 if kind == "help" else amount + 1
        made, success, helped = 0, False, False
        while made < attempts and start + (made + 1) * longest <= deadline:
            made += 1
            if first_success[inst] == made:
                success = True
                break
        if not success and made == 1 and kind == "help" and start + longest + amount <= deadline:
            success, helped = True, True
        busy += made * sum(s.duration for s in mine.values())
        if made == 0:  # nothing started
            ended[inst], ok = None, False
            for q in team:
                if at_time_available:
                    stopped[q] = True
                else:  # no robot works past the time available, even on its way
                    clock[q] = min(arrive[q], job.time_available)
            continue
        idle += sum(start - arrive[q] for q in team)
        # between two attempts every robot waits for the slowest part of the first
        idle += (made - 1) * sum(longest - s.duration for s in mine.values())
        last = start + (made - 1) * longest  # the start of the last attempt made
        if helped:
            idle += sum(longest - s.duration + amount for s in mine.values())
            for q in team:
                clock[q] = last + longest + amount
        else:
            for q in team:
                clock[q] = last + mine[q].duration
        ended[inst] = max(clock[q] for q in team)
        if not success:
            ok = False
            # the next attempt, or the help, did not fit: out of time at the time available
            cut = made < attempts or (kind == "help" and made == 1)
            if cut and at_time_available:
                for q in team:
                    stopped[q] = True
    return Run(ok, idle, busy, max(clock.values(), default=0))


def _indices(job: Job, inst: str) -> list[tuple[int, float]]:
    kind, amount, p = _attempt_rule(job, inst)
    attempts = 1 if kind == "help" else amount + 1
    out = [(j, (1 - p) ** (j - 1) * p) for j in range(1, attempts + 1)]
    return [*out, (NEVER, (1 - p) ** attempts)]


@dataclass(frozen=True)
class Expected:
    success: float
    idle: float
    busy: float
    end_cdf: dict[int, float]  # P(every robot done by t)


def exact(job: Job) -> Expected:
    """Expected values over every combination of first-success indices."""
    insts = list(job.instances)
    success = idle = busy = 0.0
    ends: dict[int, float] = {}
    for combo in itertools.product(*(_indices(job, i) for i in insts)):
        weight = math.prod(w for _, w in combo)
        if weight == 0:
            continue
        r = run(job, {i: k for i, (k, _) in zip(insts, combo, strict=True)})
        success += weight * r.succeeded
        idle += weight * r.idle
        busy += weight * r.busy
        ends[r.end] = ends.get(r.end, 0.0) + weight
    cdf, acc = {}, 0.0
    for t in sorted(ends):
        acc += ends[t]
        cdf[t] = acc
    return Expected(success, idle, busy, cdf)


def simulate(job: Job, runs: int, seed: int) -> list[Run]:
    """Monte Carlo: each attempt succeeds with its probability, drawn with a seeded generator."""
    rng = random.Random(seed)
    out = []
    for _ in range(runs):
        first = {}
        for i in job.instances:
            kind, amount, p = _attempt_rule(job, i)
            attempts = 1 if kind == "help" else amount + 1
            first[i] = next((j for j in range(1, attempts + 1) if rng.random() < p), NEVER)
        out.append(run(job, first))
    return out
