"""PRISM MDPs of one cluster job under the `kanoa-2022` semantics (the original tool's quirks).

Two encodings with identical values (feasible, success, idle, travel):

``reduced=False``: the original tool's model shape (../shared/reference/kanoa/hospital/
pareto-models/), renamed; it reaches the very same states. Per robot: an order index, a clock,
a failure flag with a recovery action, an idle counter, and a done flag per own instance that
an ordered successor waits on. Index 0 is a travel action carrying the robot's whole travel
cost as a reward. A solo step is one command: clock + travel + task time, guarded by the
predecessors' done flags and, for a predecessor of another robot, by `own clock >= that robot's
current clock` (the original's ordered guard: it reads the clock when the step fires, so the
firing order matters). A joint step is a travel command carrying the success/failure branch,
then a synchronised command guarded by equal clocks. Idle moves one robot's clock on by one, at
most maxIdle times. Free interleaving.

``reduced=True`` (default): the same runs with three exact reductions.

1. Idle in one jump, only where needed. An idle unit of robot r can always be moved later, to
   just before r's next step: meanwhile r's lower clock only helps the one guard that reads it
   (another robot's `clock >= r's clock`). Idle beyond what that step's guards need can be moved
   past it, and idle after a robot's last step dropped; the travel action and a joint step's
   travel command only raise a clock and move to the step too. So some optimal run idles only
   just before a step, by exactly what it needs: a solo step departs at max(own clock, clocks of
   the robots it is ordered after); a joint step starts at max(every partner's arrival, those
   clocks). Each step is one command; the idle counter (= clock - work done) adds no states.
2. Safe steps first. Every step is monotone in the clocks (lower clocks: still enabled, lower or
   equal clocks after it), and total idle = sum of final clocks - total work. Robot r's next
   step is *safe* when no step that could fire before it reads r's clock: no pending step of
   another robot is ordered after a done instance of r with all its predecessors of r done. A
   safe enabled step can be moved to the front of any run: it departs no later, the steps it
   passes see the same clocks, and later ones see lower or equal clocks. So while some step is
   safe and enabled only the first such robot (job order) acts; otherwise every enabled step is
   a choice, as in the original.
3. One sticky `failed` flag (in module `outcome`) instead of per-robot flags and recovery: a
   failure changes no time and the robot goes on, so the flag only splits the runs into a
   success part and its failed twin. Done flags are functions of the order indices: formulas.

Beyond the original (which never generated one): a joint instance with predecessors waits for
their done flags and for the clocks of the predecessors' robots that are not its partners, on
the synchronised command (the partners' clocks are equal there). The robots of a joint
predecessor are all its partners.

Model convention (kanoa/mdp/check.py): labels "done", "failed" and "success" (= not failed: the
original's formula, for the paper's `Pmin=? [G "success"]`), rewards "idle" and "travel";
travel is the sum of the rounded-up hop distances, without the semantics' +1.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from kanoa.mdp.prism_names import Naming, PrismModel, ids_note, prism_ids
from kanoa.schedule import Job, Step

NAMING_2022 = Naming(
    frozenset({"TT", "maxIdle", "done", "failed", "outcome", "some_safe"}),
    (
        "{r}",
        "{r}_order",
        "{r}_t",
        "{r}_idled",
        "{r}_hops",
        "{r}_fail",
        "{r}_travel",
        "{r}_recover",
        "{r}_idle",
        "{r}_read",
        "{r}_go",
    ),
    ("{i}_joint", "{i}_done", "{i}_start", "{i}_en"),
    ("{r}_{i}_travel", "{r}_{i}_time", "{r}_{i}_p", "{r}_{i}", "{r}_{i}_go"),
)


def build_mdp_2022(job: Job, *, reduced: bool = True) -> PrismModel:
    """The cluster MDP of a `kanoa-2022` job: reduced (default) or in the original's shape.
    The state bound is the product of the robots' (index, clock) pairs reachable within the
    time and idle limits (times two for the failure flags); it is always given, but is loose
    for the reduced models (hospital: at most 227 states against bounds of up to 7e6)."""
    builder = _Builder(job)
    return builder.reduced() if reduced else builder.unreduced()


PAPER = '// the paper\'s: Pmin=? [G "success"]'


def _and(terms: Iterable[str]) -> str:
    terms = [t for t in terms if t and t != "true"]
    return " & ".join(terms) if terms else "true"


def _or(terms: Iterable[str]) -> str:
    terms = [t for t in terms if t and t != "false"]
    return " | ".join(f"({t})" for t in terms) if terms else "false"


def _max(terms: list[str]) -> str:
    return terms[0] if len(terms) == 1 else f"max({', '.join(terms)})"


def _int(x: float) -> int:
    if x != math.floor(x):
        raise ValueError(f"kanoa-2022 hop costs are whole numbers (rounded up), got {x}")
    return int(x)


class _Builder:
    def __init__(self, job: Job) -> None:
        self.job = job
        self.ids = prism_ids(job, NAMING_2022)
        self.rid = self.ids.robot
        self.iid = self.ids.instance
        self.steps = {r.robot: r.steps for r in job.robots}
        self.rank = {r.robot: k for k, r in enumerate(job.robots)}

    # ---- the job's structure
    def partners(self, inst: str) -> tuple[str, ...]:
        return self.job.partners[inst]

    def joint(self, inst: str) -> bool:
        return len(self.partners(inst)) > 1

    def lead(self, inst: str) -> str:
        return self.partners(inst)[0]

    def preds(self, inst: str) -> list[str]:
        return sorted(self.job.predecessors[inst])

    def watched(self, inst: str) -> list[str]:
        """Robots whose current clock the ordered guard of `inst` reads: the robots of its
        predecessors that are not its own robots."""
        out = {q for p in self.preds(inst) for q in self.partners(p)} - set(self.partners(inst))
        return sorted(out, key=self.rank.__getitem__)

    def index(self, r: str, inst: str) -> int:
        return self.job.step_of[r, inst][0]

    def step(self, r: str, inst: str) -> Step:
        return self.job.step_of[r, inst][1]

    # ---- names
    def order(self, r: str) -> str:
        return f"{self.rid[r]}_order"

    def clock(self, r: str) -> str:
        return f"{self.rid[r]}_t"

    def idled(self, r: str) -> str:
        return f"{self.rid[r]}_idled"

    def const(self, r: str, inst: str, what: str) -> str:
        return f"{self.rid[r]}_{self.iid[inst]}_{what}"

    def label(self, inst: str) -> str:
        """The action of a step: one per solo step, one synchronised action per joint one."""
        if self.joint(inst):
            return f"{self.iid[inst]}_joint"
        return f"{self.rid[self.lead(inst)]}_{self.iid[inst]}"

    def done(self, inst: str) -> str:
        """Done flag (variable, unreduced) or formula (reduced)."""
        return f"{self.iid[inst]}_done"

    # ---- text shared by both encodings
    def header(self, encoding: str) -> list[str]:
        job = self.job
        lines = [
            "mdp",
            "",
            f"// kanoa cluster model, semantics {job.semantics.name}, {encoding}",
            f"// robots: {', '.join(r.robot for r in job.robots)}",
            *ids_note(self.ids),
            "",
            f"const int TT = {job.time_available}; // time available",
        ]
        if job.max_idle is not None:
            lines.append(f"const int maxIdle = {job.max_idle}; // idle allowed per robot")
        lines.append("")
        for rs in job.robots:
            r = rs.robot
            hops = "->".join([rs.start, *(s.location for s in rs.steps)])
            lines.append(f"// {r}: {hops}")
            lines.append(
                f"const int {self.rid[r]}_hops = {_int(rs.travel_cost)}; "
                "// travel cost: the rounded-up hop distances"
            )
            for s in rs.steps:
                i = s.instance
                lines += [
                    f"const int {self.const(r, i, 'travel')} = {s.travel}; "
                    f"// {s.previous} -> {s.location}",
                    f"const int {self.const(r, i, 'time')} = {s.duration}; // {i} ({s.type})",
                    f"const double {self.const(r, i, 'p')} = {s.success!r};",
                ]
        lines.append("")
        return lines

    def describe(self, r: str, s: Step) -> str:
        notes = []
        if self.joint(s.instance):
            notes.append("joint with " + ", ".join(q for q in self.partners(s.instance) if q != r))
        if self.preds(s.instance):
            notes.append("after " + ", ".join(self.preds(s.instance)))
        extra = f" [{'; '.join(notes)}]" if notes else ""
        return f"{s.instance} ({s.type} at {s.location}){extra}"

    def module_head(self, r: str, positions: list[tuple[int, str]]) -> list[str]:
        out = [f"module {self.rid[r]}", f"  // order of {r}:"]
        out += [f"  //   {k}: {what}" for k, what in positions]
        return out

    def clock_values(self, work: list[int]) -> int:
        """(index, clock) pairs a robot can reach, `work` being the time spent at each index
        without idle: the clock is that work plus the idle so far (at most maxIdle)."""
        limit, most = self.job.time_available, self.job.max_idle
        total = 0
        for w in work:
            if w <= limit:
                total += (limit - w if most is None else min(most, limit - w)) + 1
        return total

    def rewards(self, name: str, entries: list[str]) -> list[str]:
        return [f'rewards "{name}"', *(entries or ["  true : 0;"]), "endrewards", ""]

    # ---- the original's shape
    def unreduced(self) -> PrismModel:
        job = self.job
        lines = self.header("encoding: the original tool's (unreduced)")
        done, bound = [], 1
        for rs in job.robots:
            module, final, work = self.unreduced_module(rs.robot)
            lines += module
            done.append(f"{self.order(rs.robot)}={final}")
            bound *= 2 * self.clock_values(work)  # x2: the fail flag; done flags follow the order
        failed = " | ".join(f"{self.rid[rs.robot]}_fail" for rs in job.robots)
        lines += [
            f"formula done = {_and(done)};",
            'label "done" = done;',
            f'label "failed" = {failed or "false"};',
            f'label "success" = !({failed or "false"}); {PAPER}',
            "",
            *self.rewards(
                "idle", [f"  [{self.rid[rs.robot]}_idle] true : 1;" for rs in job.robots]
            ),
            *self.rewards(
                "travel",
                [
                    f"  [{self.rid[rs.robot]}_travel] true : {self.rid[rs.robot]}_hops;"
                    for rs in job.robots
                ],
            ),
        ]
        return PrismModel("\n".join(lines), bound)

    def positions(self, r: str) -> list[tuple[int, Step, str]]:
        """(index, step, kind) after the travel action at index 0; kind is "solo", or "travel"
        and then "join" for a joint step."""
        out, k = [], 1
        for s in self.steps[r]:
            if self.joint(s.instance):
                out += [(k, s, "travel"), (k + 1, s, "join")]
                k += 2
            else:
                out.append((k, s, "solo"))
                k += 1
        return out

    def ordered_guard(self, r: str, inst: str) -> list[str]:
        """The original's: predecessors done, own clock >= every watched robot's clock."""
        guard = [self.done(p) for p in self.preds(inst)]
        return guard + [f"{self.clock(r)}>={self.clock(q)}" for q in self.watched(inst)]

    def unreduced_module(self, r: str) -> tuple[list[str], int, list[int]]:
        job = self.job
        rid, order, clock = self.rid[r], self.order(r), self.clock(r)
        positions = self.positions(r)
        final = len(positions) + 1
        kinds = {"solo": "task", "travel": "travel to join", "join": "join"}
        out = self.module_head(
            r,
            [(0, "travel (reward only)")]
            + [(k, f"{kinds[kind]} {self.describe(r, s)}") for k, s, kind in positions],
        )
        out.append(f"  {order} : [0..{final}] init 0; // execution order")
        out.append(f"  {clock} : [0..TT] init 0; // time used")
        out.append(f"  {rid}_fail : bool init false; // failure detected")
        if job.max_idle is not None:
            out.append(f"  {self.idled(r)} : [0..maxIdle] init 0; // idle so far")
        awaited = set(job.awaited)
        flags = [
            s.instance
            for s in self.steps[r]
            if s.instance in awaited and self.lead(s.instance) == r
        ]
        out += [f"  {self.done(i)} : bool init false; // {i} done (awaited)" for i in flags]
        out += ["", f"  [{rid}_travel] {order}=0 -> ({order}'=1);"]
        work, w = [0, 0], 0  # time spent before each index, without idle
        for k, s, kind in positions:
            inst = s.instance
            travel, time = self.const(r, inst, "travel"), self.const(r, inst, "time")
            upd = [f"({order}'={k + 1})"]
            guard = [f"{order}={k}", f"!{rid}_fail"]
            if kind == "travel":
                guard.append(f"{clock}+{travel}<=TT")
                upd.append(f"({clock}'={clock}+{travel})")
                out.append(self.branching(f"{rid}_{self.iid[inst]}_go", guard, upd, r, inst))
                w += s.travel
                work.append(w)
                continue
            guard += self.ordered_guard(r, inst)
            spent = time if kind == "join" else f"{travel}+{time}"
            guard.append(f"{clock}+{spent}<=TT")
            upd.append(f"({clock}'={clock}+{spent})")
            if inst in flags:
                upd.append(f"({self.done(inst)}'=true)")
            if kind == "join":
                guard += [f"{clock}={self.clock(q)}" for q in self.partners(inst) if q != r]
                out.append(f"  [{self.label(inst)}] {_and(guard)} -> {' & '.join(upd)};")
                w += s.duration
            else:
                out.append(self.branching(self.label(inst), guard, upd, r, inst))
                w += s.travel + s.duration
            work.append(w)
        idle_guard = [f"{order}<{final}", f"!{rid}_fail", f"{clock}+1<=TT"]
        idle_upd = f"({clock}'={clock}+1)"
        if job.max_idle is not None:
            idle_guard.append(f"{self.idled(r)}<maxIdle")
            idle_upd = f"({self.idled(r)}'={self.idled(r)}+1) & {idle_upd}"
        out += [
            "",
            "  // failure and recovery, idle",
            f"  [{rid}_recover] {rid}_fail -> ({rid}_fail'=false);",
            f"  [{rid}_idle] {_and(idle_guard)} -> {idle_upd};",
            "endmodule",
            "",
        ]
        return out, final, work

    def branching(self, label: str, guard: list[str], upd: list[str], r: str, inst: str) -> str:
        p = self.const(r, inst, "p")
        u = " & ".join(upd)
        return f"  [{label}] {_and(guard)} -> {p}: {u} + (1-{p}): {u} & ({self.rid[r]}_fail'=true);"

    # ---- the reduced encoding
    def start(self, inst: str) -> str:
        """When a step departs (solo) or starts its task (joint), idle included."""
        watched = [self.clock(q) for q in self.watched(inst)]
        if self.joint(inst):
            return _max([self.arrival(q, inst) for q in self.partners(inst)] + watched)
        return _max([self.clock(self.lead(inst)), *watched])

    def arrival(self, q: str, inst: str) -> str:
        """When q would arrive at a joint step (or depart for a solo one) without idling."""
        if self.joint(inst):
            return f"{self.clock(q)}+{self.const(q, inst, 'travel')}"
        return self.clock(q)

    def end(self, q: str, inst: str) -> str:
        start, time = f"{self.iid[inst]}_start", self.const(q, inst, "time")
        if self.joint(inst):
            return f"{start}+{time}"
        return f"{start}+{self.const(q, inst, 'travel')}+{time}"

    def wait(self, q: str, inst: str) -> str:
        return f"{self.iid[inst]}_start-({self.arrival(q, inst)})"

    def enabled(self, inst: str) -> str:
        guard = [f"{self.order(q)}={self.index(q, inst)}" for q in self.partners(inst)]
        guard += [self.done(p) for p in self.preds(inst)]
        for q in self.partners(inst):
            guard.append(f"{self.end(q, inst)}<=TT")
            if self.job.max_idle is not None:
                guard.append(f"{self.idled(q)}+({self.wait(q, inst)})<=maxIdle")
        return _and(guard)

    def read(self, r: str) -> str:
        """Some pending step of another robot is ordered after a done instance of r and
        could fire before r's next step: all its predecessors of r are done."""
        cases = []
        for inst in self.job.instances:
            of_r = [p for p in self.preds(inst) if r in self.partners(p)]
            if of_r and r not in self.partners(inst):
                cases.append(_and([f"!{self.done(inst)}", *map(self.done, of_r)]))
        return _or(cases)

    def reduced(self) -> PrismModel:
        job = self.job
        iid = self.iid
        lines = self.header(
            "encoding: reduced (idle in one jump, safe steps first, one sticky failure flag)"
        )
        lines.append("// instance done: the order index of its (first) robot is past it")
        for i in job.instances:
            lead = self.lead(i)
            lines.append(f"formula {self.done(i)} = {self.order(lead)}>{self.index(lead, i)};")
        lines += ["", "// departure (solo) or start (joint) of each step, idle included"]
        lines += [f"formula {iid[i]}_start = {self.start(i)};" for i in job.instances]
        lines += ["", "// the step can fire now"]
        lines += [f"formula {iid[i]}_en = {self.enabled(i)};" for i in job.instances]
        lines += ["", "// a step that could fire first reads the robot's clock: not safe"]
        lines += [
            f"formula {self.rid[rs.robot]}_read = {self.read(rs.robot)};" for rs in job.robots
        ]
        lines.append("// the robot's next step is enabled and safe")
        for rs in job.robots:
            r = rs.robot
            cases = [
                _and(
                    [
                        f"{self.order(r)}={k}",
                        f"{iid[s.instance]}_en",
                        *(f"!{self.rid[q]}_read" for q in self.partners(s.instance)),
                    ]
                )
                for k, s in enumerate(rs.steps)
            ]
            lines.append(f"formula {self.rid[r]}_go = {_or(cases)};")
        lines += [
            f"formula some_safe = {_or(f'{self.rid[rs.robot]}_go' for rs in job.robots)};",
            "",
        ]
        bound = 2  # the failed flag
        for rs in job.robots:
            module, work = self.reduced_module(rs.robot)
            lines += module
            bound *= self.clock_values(work)
        lines += self.outcome_module()
        done = _and(f"{self.order(rs.robot)}={len(rs.steps)}" for rs in job.robots)
        idle, travel = [], []
        for i in job.instances:
            waits = "+".join(f"({self.wait(q, i)})" for q in self.partners(i))
            idle.append(f"  [{self.label(i)}] true : {waits};")
            hops = _int(sum(self.step(q, i).distance for q in self.partners(i)))
            if hops:
                travel.append(f"  [{self.label(i)}] true : {hops};")
        lines += [
            f"formula done = {done};",
            'label "done" = done;',
            'label "failed" = failed;',
            f'label "success" = !failed; {PAPER}',
            "",
            *self.rewards("idle", idle),
            *self.rewards("travel", travel),
        ]
        return PrismModel("\n".join(lines), bound)

    def reduced_module(self, r: str) -> tuple[list[str], list[int]]:
        job = self.job
        order, clock = self.order(r), self.clock(r)
        steps = self.steps[r]
        out = self.module_head(r, [(k, self.describe(r, s)) for k, s in enumerate(steps)])
        out.append(f"  {order} : [0..{len(steps)}] init 0; // next step")
        out.append(f"  {clock} : [0..TT] init 0; // time used")
        if job.max_idle is not None:
            out.append(
                f"  {self.idled(r)} : [0..maxIdle] init 0; // idle so far (= clock - "
                "work done: adds no states)"
            )
        out.append("")
        lower = _or(
            f"{self.rid[q.robot]}_go" for q in job.robots if self.rank[q.robot] < self.rank[r]
        )
        work, w = [0], 0
        for k, s in enumerate(steps):
            inst = s.instance
            upd = [f"({order}'={k + 1})", f"({clock}'={self.end(r, inst)})"]
            if job.max_idle is not None:
                upd.append(f"({self.idled(r)}'={self.idled(r)}+({self.wait(r, inst)}))")
            if r == self.lead(inst):
                safe = _and(f"!{self.rid[q]}_read" for q in self.partners(inst))
                first = safe if lower == "false" else f"{safe} & !({lower})"
                guard = _and([f"{order}={k}", f"{self.iid[inst]}_en", f"({first} | !some_safe)"])
            else:
                guard = f"{order}={k}"  # the lead's command holds the guard of a joint step
            out.append(f"  [{self.label(inst)}] {guard} -> {' & '.join(upd)};")
            w += s.travel + s.duration
            work.append(w)
        out += ["endmodule", ""]
        return out, work

    def outcome_module(self) -> list[str]:
        out = [
            "// Success or failure of every step (a joint step: one factor per partner).",
            "// Failure costs no time and the robot goes on: one sticky flag is exact.",
            "module outcome",
            "  failed : bool init false;",
        ]
        for i in self.job.instances:
            p = "*".join(self.const(q, i, "p") for q in self.partners(i))
            p = f"({p})" if self.joint(i) else p
            out.append(f"  [{self.label(i)}] true -> {p}: true + (1-{p}): (failed'=true);")
        out += ["endmodule", ""]
        return out
