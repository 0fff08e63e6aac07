"""Explicit cluster MDPs: the reachable states, choices and transitions of a job's model,
generated directly, for Storm's sparse engine (kanoa/mdp/check.py `check_explicit`).

The PRISM encodings (kanoa/mdp/prism.py `compact`, kanoa/mdp/prism_2022.py reduced) stay the record
of a model: its text is written, logged and replayed. Building the same MDP from that text costs
Storm about 10 ms of parsing and building per model, for models of a few dozen states; the
generator here knows every state already. It follows the PRISM text command by command, so
Storm's builder and this one give the same model: the same reachable states, choices and
transitions (Storm drops a branch of probability zero and merges branches to one state, and
gives a deadlock state a self-loop; so does this), the same labels and rewards. Tests compare
the two on random jobs.

A state is a tuple of the encoding's variables. A choice is labelled with the instance its step
does ("finish" once every order is done); `valuation` gives a state's variables that a plan is
read from, under the model's PRISM ids (`<robot id>_order`, `<robot id>_t`: kanoa/schedule/plan.py
`steps_from_path`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Hashable, Iterable
from dataclasses import dataclass

from kanoa.mdp.prism_recovery import Case, cases
from kanoa.schedule import Job

# A choice of a state: its action label (None: the self-loop of a deadlock), its transitions
# as (probability, successor state), and its idle and travel rewards.
Branches = tuple[tuple[float, Hashable], ...]
Move = tuple[str | None, Branches, float, float]


@dataclass(frozen=True)
class Choice:
    label: str | None
    transitions: tuple[tuple[int, float], ...]  # (state index, probability), sorted by state
    idle: float
    travel: float


@dataclass(frozen=True)
class ExplicitModel:
    """Every reachable state (0 is the initial one) with its choices and labels."""

    choices: tuple[tuple[Choice, ...], ...]
    done: tuple[bool, ...]
    failed: tuple[bool, ...]
    deadlock: tuple[bool, ...]
    timings: tuple[tuple[tuple[int, ...], tuple[int, ...]], ...]  # per state: orders, clocks

    def valuation(self, state: int, robot_ids: Iterable[str]) -> dict[str, int]:
        """The state's order indices and clocks under the robots' PRISM ids (in job order)."""
        orders, clocks = self.timings[state]
        out: dict[str, int] = {}
        for rid, k, t in zip(robot_ids, orders, clocks, strict=True):
            out[f"{rid}_order"] = k
            out[f"{rid}_t"] = t
        return out

    @property
    def states(self) -> int:
        return len(self.choices)

    @property
    def nr_choices(self) -> int:
        return sum(len(c) for c in self.choices)

    @property
    def transitions(self) -> int:
        return sum(len(c.transitions) for cs in self.choices for c in cs)


class ModelLimit(Exception):
    """The model has more states than allowed, or took longer to generate: one line."""


def explicit_model(
    job: Job, *, max_states: int | None = None, time_limit: float | None = None
) -> ExplicitModel:
    """The model Storm would build from `build_mdp(job)` (reduced, the default encoding).
    ModelLimit once it has more than `max_states` states or took more than `time_limit` s."""
    generator: _Compact | _Reduced2022 | _Recovery
    if job.semantics.name == "kanoa-2022":
        generator = _Reduced2022(job)
    elif job.recovers:
        generator = _Recovery(job)
    else:
        generator = _Compact(job)
    return generator.model(_Budget(max_states, time_limit))


class _Budget:
    def __init__(self, max_states: int | None, time_limit: float | None) -> None:
        self.max_states = max_states
        self.deadline = None if time_limit is None else time.perf_counter() + time_limit
        self.time_limit = time_limit

    def check(self, states: int) -> None:
        if self.max_states is not None and states > self.max_states:
            raise ModelLimit(f"more than {self.max_states} states")
        if self.deadline is not None and states % 1024 == 0 and time.perf_counter() > self.deadline:
            raise ModelLimit(f"time limit of {self.time_limit:g} s reached")


def explore(
    initial: Hashable,
    moves: Callable[[Hashable], list[Move]],
    is_done: Callable[[Hashable], bool],
    is_failed: Callable[[Hashable], bool],
    budget: _Budget | None = None,
) -> ExplicitModel:
    """Breadth-first over the reachable states (tuples that start with the order indices and
    the clocks); a state with no move gets a self-loop (as Storm does with deadlocks)."""
    index: dict[Hashable, int] = {initial: 0}
    order = [initial]
    choices: list[tuple[Choice, ...]] = []
    deadlock: list[bool] = []
    k = 0
    while k < len(order):
        state = order[k]
        found = moves(state)
        deadlock.append(not found)
        if not found:
            found = [(None, ((1.0, state),), 0.0, 0.0)]
        out = []
        for label, branches, idle, travel in found:
            merged: dict[int, float] = {}
            for p, succ in branches:
                if p == 0.0:
                    continue  # as Storm: a branch of probability zero is no transition
                j = index.get(succ)
                if j is None:
                    j = index[succ] = len(order)
                    order.append(succ)
                    if budget is not None:
                        budget.check(len(order))
                merged[j] = merged[j] + p if j in merged else p
            out.append(Choice(label, tuple(sorted(merged.items())), idle, travel))
        choices.append(tuple(out))
        k += 1
    return ExplicitModel(
        tuple(choices),
        tuple(is_done(s) for s in order),
        tuple(is_failed(s) for s in order),
        tuple(deadlock),
        tuple((s[0], s[1]) for s in order),  # type: ignore[index]
    )


def _outcome(p: float, ok: Hashable, failed: Hashable, already: bool) -> Branches:
    """The outcome module's branching: p to succeed, 1 - p to fail (sticky)."""
    if already:
        return ((p, failed), (1 - p, failed))
    return ((p, ok), (1 - p, failed))


class _Steps:
    """The job's steps by robot and instance, as indices (shared by both generators)."""

    def __init__(self, job: Job) -> None:
        self.job = job
        self.robots = [r.robot for r in job.robots]
        self.rank = {r: k for k, r in enumerate(self.robots)}
        self.lengths = [len(r.steps) for r in job.robots]
        # per robot, per step: its instance
        self.instance = [[s.instance for s in r.steps] for r in job.robots]
        # per instance: its partners as (robot index, step index, step), in robot order
        self.partners = {
            i: [(self.rank[q], job.step_of[q, i][0], job.step_of[q, i][1]) for q in ps]
            for i, ps in job.partners.items()
        }
        self.preds = {i: sorted(job.predecessors[i]) for i in job.instances}
        self.success = {
            i: math.prod(s.success for _, _, s in self.partners[i]) for i in job.instances
        }
        self.hops = {i: sum(s.distance for _, _, s in self.partners[i]) for i in job.instances}
        self.awaited = {i: k for k, i in enumerate(job.awaited)}
        self.opens = {i: job.opens(i) for i in job.instances}
        self.deadline = {i: job.deadline(i) for i in job.instances}

    def is_done(self, state: tuple) -> bool:
        return all(k == n for k, n in zip(state[0], self.lengths, strict=True))

    def start(
        self, inst: str, partners: list, clocks: tuple, ends: tuple
    ) -> tuple[list[int], int] | None:
        """Each robot's arrival and the step's start (the latest of the arrivals, the
        predecessors' ends and the window's opening); None while a predecessor has not ended."""
        if any(ends[self.awaited[p]] < 0 for p in self.preds[inst]):
            return None
        arrivals = [clocks[q] + s.travel for q, _, s in partners]
        waits = [ends[self.awaited[p]] for p in self.preds[inst]]
        return arrivals, max([*arrivals, *waits, self.opens[inst]])

    def at_step(self, orders: tuple[int, ...]) -> Iterable[tuple[str, list]]:
        """In robot order, each robot's next instance whose robots all have it next, with its
        partners (robot index, step index, step)."""
        for r, k in enumerate(orders):
            if k == self.lengths[r]:
                continue
            inst = self.instance[r][k]
            partners = self.partners[inst]
            if all(orders[q] == kq for q, kq, _ in partners):
                yield inst, partners


class _Compact(_Steps):
    """kanoa/mdp/prism.py, encoding `compact`. State: (orders, clocks, idles, ends, failed); idles
    only under a max idle, ends (-1: not yet) of the instances others wait for."""

    def __init__(self, job: Job) -> None:
        super().__init__(job)

    def model(self, budget: _Budget | None = None) -> ExplicitModel:
        n = len(self.robots)
        initial = (
            (0,) * n,
            tuple(r.available for r in self.job.robots),
            (0,) * n if self.job.max_idle is not None else (),
            (-1,) * len(self.awaited),
            False,
        )
        return explore(
            initial,
            self.moves,
            self.is_done,
            lambda s: s[4],
            budget,
        )

    def moves(self, state: tuple) -> list[Move]:
        orders, clocks, idles, ends, failed = state
        if self.is_done(state):
            return [("finish", ((1.0, state),), 0.0, 0.0)]
        job = self.job
        for inst, partners in self.at_step(orders):  # the first that can fire acts
            timed = self.start(inst, partners, clocks, ends)
            if timed is None:
                continue
            arrivals, start = timed
            deadline = self.deadline[inst]
            if any(start + s.duration > deadline for _, _, s in partners):
                continue
            if job.max_idle is not None and any(
                idles[q] + start - a > job.max_idle
                for (q, _, _), a in zip(partners, arrivals, strict=True)
            ):
                continue
            new_orders, new_clocks, new_idles = list(orders), list(clocks), list(idles)
            for (q, kq, s), a in zip(partners, arrivals, strict=True):
                new_orders[q] = kq + 1
                new_clocks[q] = start + s.duration
                if idles:
                    new_idles[q] = idles[q] + start - a
            new_ends = ends
            if inst in self.awaited:
                longest = max(s.duration for _, _, s in partners)
                new_ends = list(ends)
                new_ends[self.awaited[inst]] = start + longest
                new_ends = tuple(new_ends)
            after = (tuple(new_orders), tuple(new_clocks), tuple(new_idles), new_ends)
            branches = _outcome(self.success[inst], (*after, False), (*after, True), failed)
            idle = float(sum(start - a for a in arrivals))
            return [(inst, branches, idle, self.hops[inst])]
        return []


class _Recovery(_Steps):
    """kanoa/mdp/prism_recovery.py. State: (orders, clocks, stops, idles, ends, status); idles only
    under a max idle (the failure-free run's), ends (-1: not yet) of the awaited instances."""

    def __init__(self, job: Job) -> None:
        super().__init__(job)
        self.cases = {
            i: cases([s for _, _, s in self.partners[i]], job.deadline(i) >= job.time_available)
            for i in job.instances
        }
        successors: dict[str, list[str]] = {}
        for i in job.instances:
            for p in job.predecessors[i]:
                successors.setdefault(p, []).append(i)
        lead = {i: self.partners[i][0] for i in job.instances}
        # per instance, per predecessor: the other successors' (lead robot, step index)
        self.others = {
            i: [
                (p, [(lead[s][0], lead[s][1]) for s in successors[p] if s != i])
                for p in self.preds[i]
            ]
            for i in job.instances
        }

    def model(self, budget: _Budget | None = None) -> ExplicitModel:
        n = len(self.robots)
        idles = (0,) * n if self.job.max_idle is not None else ()
        clocks = tuple(r.available for r in self.job.robots)
        initial = ((0,) * n, clocks, (False,) * n, idles, (-1,) * len(self.awaited), 0)
        return explore(initial, self.moves, self.is_done, lambda s: s[5] == 2, budget)

    def forget(self, orders: tuple, ends: list[int], inst: str) -> None:
        """A predecessor's end, once its last successor starts, is no longer read: 0."""
        for p, others in self.others[inst]:
            if p in self.awaited and all(orders[q] > k for q, k in others):
                ends[self.awaited[p]] = 0

    def first_fits(
        self, case: Case, idles: tuple, start: int, arrivals: list[int], partners: list
    ) -> bool:
        """Before any failure: the first attempt ends in time and within max idle."""
        if not case.started:
            return False
        most = self.job.max_idle
        return most is None or all(
            idles[q] + start - a <= most for (q, _, _), a in zip(partners, arrivals, strict=True)
        )

    def moves(self, state: tuple) -> list[Move]:
        orders, clocks, stops, idles, ends, status = state
        if self.is_done(state):
            return [("finish", ((1.0, state),), 0.0, 0.0)]
        job = self.job
        for inst, partners in self.at_step(orders):  # the first that can fire acts
            new_orders = list(orders)
            for q, kq, _ in partners:
                new_orders[q] = kq + 1
            new_ends = list(ends)
            self.forget(orders, new_ends, inst)
            awaited = self.awaited.get(inst)
            if any(stops[q] for q, _, _ in partners):  # dropped: no time, no one waits
                if awaited is not None:
                    new_ends[awaited] = 0
                after = (tuple(new_orders), clocks, stops, (0,) * len(idles), tuple(new_ends), 2)
                return [(f"{inst}_skip", ((1.0, after),), 0.0, self.hops[inst])]
            timed = self.start(inst, partners, clocks, ends)
            if timed is None:
                continue
            arrivals, start = timed
            deadline = self.deadline[inst]
            case = next(
                c
                for c in self.cases[inst]
                if (c.fits is None or start + c.fits <= deadline)
                and (c.misses is None or start + c.misses > deadline)
            )
            if status == 0 and not self.first_fits(case, idles, start, arrivals, partners):
                continue
            branches = []
            for b in case.branches:
                new_clocks, new_stops = list(clocks), list(stops)
                for (q, _, _), clock, a in zip(partners, b.clocks, arrivals, strict=True):
                    if clock is not None:
                        new_clocks[q] = start + clock
                    elif not b.stop:
                        new_clocks[q] = min(a, job.time_available)
                    if b.stop:
                        new_stops[q] = True
                ends_after = list(new_ends)
                if awaited is not None:
                    ends_after[awaited] = 0 if b.end is None else start + b.end
                if b.status or not idles:
                    new_idles = (0,) * len(idles)
                else:
                    changed = list(idles)
                    for (q, _, _), a in zip(partners, arrivals, strict=True):
                        changed[q] = idles[q] + start - a if status == 0 else 0
                    new_idles = tuple(changed)
                after = (
                    tuple(new_orders),
                    tuple(new_clocks),
                    tuple(new_stops),
                    new_idles,
                    tuple(ends_after),
                    max(status, b.status),
                )
                branches.append((b.probability, after))
            idle = 0.0
            if case.started:
                idle = float(sum(start - a for a in arrivals)) + sum(
                    b.probability * sum(b.idle) for b in case.branches
                )
            return [(inst, tuple(branches), idle, self.hops[inst])]
        return []


class _Reduced2022(_Steps):
    """kanoa/mdp/prism_2022.py, the reduced encoding. State: (orders, clocks, idled, failed)."""

    def __init__(self, job: Job) -> None:
        super().__init__(job)
        self.joint = {i: len(job.partners[i]) > 1 for i in job.instances}
        lead = {i: self.partners[i][0] for i in job.instances}
        self.lead = {i: (q, k) for i, (q, k, _) in lead.items()}
        # the robots whose clock the ordered guard of an instance reads (not its own robots)
        self.watched = {}
        for i in job.instances:
            own = {q for q, _, _ in self.partners[i]}
            seen = {q for p in self.preds[i] for q, _, _ in self.partners[p]} - own
            self.watched[i] = sorted(seen)
        # per robot: (instance, its predecessors done by this robot) for the `read` formula
        self.reads: list[list[tuple[str, list[str]]]] = []
        for r in range(len(self.robots)):
            cases = []
            for i in job.instances:
                of_r = [p for p in self.preds[i] if any(q == r for q, _, _ in self.partners[p])]
                if of_r and all(q != r for q, _, _ in self.partners[i]):
                    cases.append((i, of_r))
            self.reads.append(cases)

    def model(self, budget: _Budget | None = None) -> ExplicitModel:
        n = len(self.robots)
        idled = (0,) * n if self.job.max_idle is not None else ()
        return explore(
            ((0,) * n, (0,) * n, idled, False),
            self.moves,
            lambda s: all(k == m for k, m in zip(s[0], self.lengths, strict=True)),
            lambda s: s[3],
            budget,
        )

    def done(self, orders: tuple[int, ...], inst: str) -> bool:
        q, k = self.lead[inst]
        return orders[q] > k

    def read(self, orders: tuple[int, ...], r: int) -> bool:
        return any(
            not self.done(orders, i) and all(self.done(orders, p) for p in of_r)
            for i, of_r in self.reads[r]
        )

    def step(self, state: tuple, inst: str) -> tuple[int, list[int]] | None:
        """(start, waits per partner) when the step of `inst` is enabled, else None."""
        orders, clocks, idled, _ = state
        job = self.job
        partners = self.partners[inst]
        if any(orders[q] != k for q, k, _ in partners):
            return None
        if not all(self.done(orders, p) for p in self.preds[inst]):
            return None
        watched = [clocks[w] for w in self.watched[inst]]
        joint = self.joint[inst]
        arrivals = [clocks[q] + s.travel if joint else clocks[q] for q, _, s in partners]
        start = max(arrivals + watched)  # a solo step's arrival is its departure
        for (q, _, s), a in zip(partners, arrivals, strict=True):
            end = start + s.duration if joint else start + s.travel + s.duration
            if end > job.time_available:
                return None
            if job.max_idle is not None and idled[q] + start - a > job.max_idle:
                return None
        return start, [start - a for a in arrivals]

    def fire(self, state: tuple, inst: str, start: int, waits: list[int]) -> Move:
        orders, clocks, idled, failed = state
        new_orders, new_clocks, new_idled = list(orders), list(clocks), list(idled)
        joint = self.joint[inst]
        for (q, k, s), w in zip(self.partners[inst], waits, strict=True):
            new_orders[q] = k + 1
            new_clocks[q] = start + s.duration if joint else start + s.travel + s.duration
            if idled:
                new_idled[q] = idled[q] + w
        after = (tuple(new_orders), tuple(new_clocks), tuple(new_idled))
        branches = _outcome(self.success[inst], (*after, False), (*after, True), failed)
        travel = float(int(self.hops[inst]))
        return (inst, branches, float(sum(waits)), travel)

    def moves(self, state: tuple) -> list[Move]:
        orders = state[0]
        enabled: list[tuple[str, int, list[int]]] = []  # the enabled steps, by their leads
        for r, k in enumerate(orders):
            if k == self.lengths[r]:
                continue
            inst = self.instance[r][k]
            if self.lead[inst][0] != r:
                continue
            found = self.step(state, inst)
            if found is None:
                continue
            # a safe step (no partner's clock is read by a step that could fire first): the
            # first robot with one acts alone
            if not any(self.read(orders, q) for q, _, _ in self.partners[inst]):
                return [self.fire(state, inst, *found)]
            enabled.append((inst, *found))
        return [self.fire(state, inst, start, waits) for inst, start, waits in enabled]
