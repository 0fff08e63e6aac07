"""The cluster MDP of a job whose steps recover from failed attempts (spec §8).

With `retry` and `help` a step's end is random: it depends on how many attempts it takes. The
model is the compact encoding (kanoa/mdp/prism_kanoa.py) with each step's command split by how many
of its attempts fit before its deadline, and branching on the outcome of those attempts:

- `retry n` (the least count among a joint step's robots; `continue` counts as 0): success at
  attempt j with probability (1-p)^(j-1) p, for each j that fits; after the last attempt that
  fits, failure. Attempts of a joint step start together: each robot waits for the slowest
  part before the next one (idle).
- `help d` (any of the robots has it; the largest d): one attempt; after a failure every robot
  waits for the slowest part and then d more (idle), and the instance has succeeded.
- An attempt or a help wait that cannot end by the deadline is not started: the instance
  fails. When the deadline is the time available, the step's robots stop: each of their later
  steps is skipped (an action `<instance>_skip` of no time), and so is any joint step with a
  stopped robot. When it is a time window's close (spec §7), the robots go on.

The failure-free run is the compact model's path: while no attempt has failed (`status` 0),
each first attempt is guarded as there (every robot ends by its deadline, idles within max
idle), so `Pmax=? [F "done"]` is 1 exactly when that run meets spec §4, the plan's
feasibility. After a failure (`status` 1: recovered so far; 2: some instance failed) max idle
no longer applies (spec §8) and no step is ever blocked. One module holds every variable,
because a branch moves the clocks of all of a step's robots together.

Idle is a reward on the step's action: the wait before the first attempt, plus the expected
idle of its recoveries (the rewards of a step's branches, weighted by their probabilities:
the expected total is the same). Travel is the route's, whatever happens. The turn rule of
the compact encoding holds as before: a step's outcomes depend only on data that is final once
it is enabled, so the first robot that can act does, and states grow with the steps and their
branches, not with their interleavings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from kanoa.mdp.prism_kanoa import ModelBuilder, conjunction
from kanoa.mdp.prism_names import PrismModel
from kanoa.schedule import Job, Step


@dataclass(frozen=True)
class Branch:
    """One outcome of a step's attempts: its probability, where each robot's clock ends (an
    offset from the start, None: unchanged), the extra idle of each robot beyond the wait for
    the start, the instance's end (offset from the start; None: no one waits for it), and
    what happened."""

    probability: float
    clocks: tuple[int | None, ...]
    idle: tuple[int, ...]
    end: int | None
    status: int  # 0: first attempt succeeded, 1: a later attempt or help, 2: failed
    attempts: int  # attempts made
    stop: bool = False


@dataclass(frozen=True)
class Case:
    """One case of a step: how many of its attempts (and its help) fit before the deadline,
    as a condition on its start S (S + fits <= deadline < S + misses), and the outcomes then."""

    fits: int | None  # S + fits <= deadline (None: no condition)
    misses: int | None  # S + misses > deadline (None: no condition)
    branches: tuple[Branch, ...]
    started: bool  # the first attempt is started (its wait counts as idle)


def joint_recovery(steps: list[Step]) -> tuple[str, int]:
    """A joint step's recovery (spec §8): help if any robot has help (the largest delay), else
    retry with the least count among them (`continue` is retry 0)."""
    helps = [s.recovery[1] for s in steps if s.recovery[0] == "help"]
    if helps:
        return ("help", max(helps))
    return ("retry", min(s.recovery[1] if s.recovery[0] == "retry" else 0 for s in steps))


def cases(steps: list[Step], stop: bool) -> list[Case]:
    """The cases of one step, by what fits before its deadline (see the module's text)."""
    durations = [s.duration for s in steps]
    longest = max(durations)
    p = math.prod(s.success for s in steps)
    kind, amount = joint_recovery(steps)
    n = len(steps)

    def not_started() -> Branch:  # no attempt: no time, no one waits
        return Branch(1.0, (None,) * n, (0,) * n, None, 2, 0, stop)

    def cut(k: int, prob: float) -> Branch:  # the (k+1)th attempt or the help does not fit
        clocks = tuple((k - 1) * longest + d for d in durations)
        idle = tuple((k - 1) * (longest - d) for d in durations)
        return Branch(prob, clocks, idle, k * longest, 2, k, stop)

    out = [Case(None, longest, (not_started(),), False)]
    if kind == "help":
        fail = 1 - p
        first = Branch(p, tuple(durations), (0,) * n, longest, 0, 1)
        helped = Branch(
            fail,
            (longest + amount,) * n,
            tuple(longest - d + amount for d in durations),
            longest + amount,
            1,
            1,
        )
        out.append(Case(longest, longest + amount, (first, cut(1, fail)), True))
        out.append(Case(longest + amount, None, (first, helped), True))
        return out
    attempts = amount + 1
    for k in range(1, attempts + 1):  # k attempts fit
        branches = []
        for j in range(1, k + 1):
            branches.append(
                Branch(
                    (1 - p) ** (j - 1) * p,
                    tuple((j - 1) * longest + d for d in durations),
                    tuple((j - 1) * (longest - d) for d in durations),
                    j * longest,
                    0 if j == 1 else 1,
                    j,
                )
            )
        rest = (1 - p) ** k
        if k == attempts:  # every attempt made, every one failed: the robots go on
            last = cut(k, rest)
            branches.append(Branch(rest, last.clocks, last.idle, last.end, 2, k))
        else:
            branches.append(cut(k, rest))
        misses = None if k == attempts else (k + 1) * longest
        out.append(Case(k * longest, misses, tuple(branches), True))
    return out


def build_recovery_mdp(job: Job) -> PrismModel:
    return _RecoveryBuilder(job).build()


class _RecoveryBuilder(ModelBuilder):
    def __init__(self, job: Job) -> None:
        super().__init__(job, "compact")
        self.variant = "recovery"
        self.successors: dict[str, list[str]] = {}
        for i in job.instances:
            for p in job.predecessors[i]:
                self.successors.setdefault(p, []).append(i)

    def stop(self, r: str) -> str:
        return f"{self.rid[r]}_stop"

    def start_name(self, inst: str) -> str:
        return f"{self.iid[inst]}_start"

    def dead(self, inst: str) -> str:
        return " | ".join(self.stop(q) for q in self.job.partners[inst])

    def partner_steps(self, inst: str) -> list[Step]:
        return [self.job.step_of[q, inst][1] for q in self.job.partners[inst]]

    def stops_at_deadline(self, inst: str) -> bool:
        """The deadline is the time available (not an earlier window close): robots stop."""
        return self.job.deadline(inst) >= self.job.time_available

    def first_fits(self, inst: str) -> str:
        """The failure-free guard: every robot ends its first attempt in time, within max idle."""
        return conjunction(self.fits(inst, self.start_name(inst)))

    def enabled(self, inst: str) -> str:
        ready = conjunction([*self.preds_done(inst), f"(status>0 | {self.first_fits(inst)})"])
        return conjunction([*self.at_step(inst), f"(({self.dead(inst)}) | ({ready}))"])

    def build(self) -> PrismModel:
        job = self.job
        lines = self.constants()
        lines += [f"formula {self.start_name(i)} = {self.start(i)};" for i in job.instances]
        lines.append("")
        lines += self.turn_formulas()
        lines += self.cluster_module()
        lines += self.labels_and_rewards()
        return PrismModel("\n".join(lines) + "\n", self.state_bound())

    def state_bound(self) -> int:
        # A reachable state is fixed by the outcomes of the steps fired so far (the turn rule
        # makes the firing order a function of them): at most one per prefix of outcomes.
        branches = [max(len(c.branches) for c in self.step_cases(i)) for i in self.job.instances]
        return (len(branches) + 2) * math.prod(branches) + 1

    def step_cases(self, inst: str) -> list[Case]:
        return cases(self.partner_steps(inst), self.stops_at_deadline(inst))

    def case_guard(self, inst: str, case: Case) -> list[str]:
        s, deadline = self.start_name(inst), self.deadline(inst)
        out = []
        if case.fits is not None:
            out.append(f"{s} + {case.fits} <= {deadline}")
        if case.misses is not None:
            out.append(f"{s} + {case.misses} > {deadline}")
        return out

    def cluster_module(self) -> list[str]:
        job = self.job
        out = ["module cluster"]
        for rs in job.robots:
            r, n = rs.robot, len(rs.steps)
            out.append(f"  // {r}: " + ", ".join(s.instance for s in rs.steps))
            out.append(f"  {self.order(r)} : [0..{n}] init 0;")
            out.append(f"  {self.clock(r)} : [0..time_available] init {rs.available};")
            out.append(f"  {self.stop(r)} : bool init false; // out of time: it stops")
            if job.max_idle is not None:
                out.append(f"  {self.idle_var(r)} : [0..max_idle] init 0; // idle, failure-free")
        for i in job.awaited:
            out.append(f"  {self.end(i)} : [-1..time_available] init -1; // -1: not yet")
        out.append("  status : [0..2] init 0; // 0: no failure yet, 1: all recovered, 2: failed")
        out.append("")
        for rs in job.robots:
            for k, s in enumerate(rs.steps):
                if self.lead(s.instance) == rs.robot:
                    out += self.step_commands(rs.robot, k, s)
        out.append("  [finish] done -> true; // stay once every order is done")
        out += ["endmodule", ""]
        return out

    def turn(self, r: str) -> list[str]:
        return [
            f"!{self.rid[q.robot]}_can"
            for q in self.job.robots
            if self.rank[q.robot] < self.rank[r]
        ]

    def step_commands(self, r: str, k: int, s: Step) -> list[str]:
        job, inst = self.job, s.instance
        partners = job.partners[inst]
        at = self.at_step(inst)
        moves = [f"({self.order(q)}'={job.step_of[q, inst][0] + 1})" for q in partners]
        awaited = inst in self.awaited
        reset = self.reset_idle()
        moves += self.forget_ends(inst)
        skip = [*moves, "(status'=2)", *reset]
        if awaited:
            skip.append(f"({self.end(inst)}'=0)")
        lines = [
            f"  // {inst} ({s.type} at {s.location})",
            f"  [{self.iid[inst]}_skip] {conjunction([*at, f'({self.dead(inst)})', *self.turn(r)])}"
            f" -> {' & '.join(skip)};",
        ]
        label = self.action(r, s)
        for case in self.step_cases(inst):
            guard = [
                *at,
                f"!({self.dead(inst)})",
                *self.preds_done(inst),
                *self.case_guard(inst, case),
                *self.turn(r),
            ]
            if case.started:
                guard.append(f"(status>0 | {self.first_fits(inst)})")
            else:
                guard.append("status>0")
            updates = []
            for b in case.branches:
                upd = list(moves)
                for q, clock in zip(partners, b.clocks, strict=True):
                    if clock is not None:
                        upd.append(f"({self.clock(q)}'={self.start_name(inst)} + {clock})")
                    elif not b.stop:  # not started, the robot goes on from where it is
                        step = job.step_of[q, inst][1]
                        upd.append(
                            f"({self.clock(q)}'=min({self.arrival(q, step)}, time_available))"
                        )
                if awaited:
                    end = "0" if b.end is None else f"{self.start_name(inst)} + {b.end}"
                    upd.append(f"({self.end(inst)}'={end})")
                if b.stop:
                    upd += [f"({self.stop(q)}'=true)" for q in partners]
                if b.status:
                    upd.append(f"(status'=max(status, {b.status}))")
                    upd += reset
                elif job.max_idle is not None:
                    for q in partners:
                        step = job.step_of[q, inst][1]
                        wait = f"({self.start_name(inst)}) - ({self.arrival(q, step)})"
                        upd.append(
                            f"({self.idle_var(q)}'=status=0 ? {self.idle_var(q)} + {wait} : 0)"
                        )
                updates.append(f"{b.probability!r}: {' & '.join(upd)}")
            lines.append(f"  [{label}] {conjunction(guard)} -> {' + '.join(updates)};")
        return lines

    def forget_ends(self, inst: str) -> list[str]:
        """Once the last successor of a predecessor starts, no one reads its end again: it
        becomes 0 ("ended, no wait"), so that outcomes differing only there share a state."""
        out = []
        for p in sorted(self.job.predecessors[inst]):
            others = [s for s in self.successors[p] if s != inst]
            started = conjunction(
                f"{self.order(self.lead(s))}>{self.job.step_of[self.lead(s), s][0]}" for s in others
            )
            end = self.end(p)
            out.append(f"({end}'=0)" if started == "true" else f"({end}'={started} ? 0 : {end})")
        return out

    def reset_idle(self) -> list[str]:
        if self.job.max_idle is None:
            return []
        return [f"({self.idle_var(q.robot)}'=0)" for q in self.job.robots]

    def turn_formulas(self) -> list[str]:
        if len(self.job.robots) < 2:
            return []
        out = ["// whether each robot's next step could fire; only the first such robot acts"]
        for rs in self.job.robots[:-1]:
            cases = [f"({self.enabled(s.instance)})" for s in rs.steps]
            out.append(f"formula {self.rid[rs.robot]}_can = {' | '.join(cases) or 'false'};")
        out.append("")
        return out

    def labels_and_rewards(self) -> list[str]:
        job = self.job
        done = conjunction(f"{self.order(r.robot)}={len(r.steps)}" for r in job.robots)
        out = [
            f"formula done = {done};",
            'label "done" = done;',
            'label "failed" = status=2;',
            'label "success" = status<2; // the paper\'s: Pmin=? [G "success"]',
            "",
            'rewards "idle"',
        ]
        for label, s in self.actions():
            inst = s.instance
            partners = job.partners[inst]
            steps = self.partner_steps(inst)
            waits = " + ".join(
                f"({self.start_name(inst)} - ({self.arrival(q, st)}))"
                for q, st in zip(partners, steps, strict=True)
            )
            for case in self.step_cases(inst):
                if not case.started:
                    continue
                extra = sum(b.probability * sum(b.idle) for b in case.branches)
                guard = conjunction([*self.at_step(inst), *self.case_guard(inst, case)])
                out.append(f"  [{label}] {guard} : {waits} + {extra!r};")
        out += ["endrewards", "", 'rewards "busy" // time spent in attempts, expected']
        for label, s in self.actions():
            inst = s.instance
            durations = sum(st.duration for st in self.partner_steps(inst))
            for case in self.step_cases(inst):
                busy = sum(b.probability * b.attempts for b in case.branches) * durations
                if case.started:
                    guard = conjunction([*self.at_step(inst), *self.case_guard(inst, case)])
                    out.append(f"  [{label}] {guard} : {busy!r};")
        out += ["endrewards", "", 'rewards "travel"']
        for label, s in self.actions():
            hops = sum(job.step_of[q, s.instance][1].distance for q in job.partners[s.instance])
            out.append(f"  [{label}] true : {hops!r};")
            out.append(f"  [{self.iid[s.instance]}_skip] true : {hops!r};")
        out += ["endrewards", ""]
        return out
