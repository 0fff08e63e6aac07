"""PRISM MDPs of one cluster job under the `kanoa` semantics (stage 4 of the paper).

Three encodings of the `kanoa` semantics, from the paper's shape to the compact default:

- ``full``: the paper's structure. Per robot an order index, a clock (the time it is free at
  its current location), a failure flag with a recovery action, and an idle action that moves
  the clock on by one; a step starts exactly at the robot's arrival, so waiting is idling first.
  Joint instances are synchronised actions whose partners must arrive at equal times; ordered
  successors are guarded on the end times of their predecessors. Free interleaving.
- ``blocked`` (reduction 1): as ``full``, but a robot may idle only while it is blocked (a
  predecessor has not ended by its arrival, or a joint partner has not arrived). Sound because
  the earliest schedule never idles otherwise and is optimal for every objective (spec §4).
- ``compact`` (reductions 1 and 2, the default): a step's start is computed in its update, as
  the latest of every partner's arrival and every predecessor's end, so idling is exactly the
  wait a block imposes, in one jump; and of the robots that could act, only the first in robot
  order does. Both are sound because a step's computed start depends only on data that is final
  once the step is enabled, so every firing order gives the same schedule. The model is one
  path and its failed twin: states grow with the number of steps, not with their product.
  Failure costs no time and the robot goes on, so one sticky flag "failed" is exact.

Model convention (kanoa/mdp/check.py): labels "done", "failed" and "success" (= not failed, for the
paper's `Pmin=? [G "success"]`), rewards "idle" and "travel". Identifiers come from
kanoa/mdp/prism_names.py: readable, or indexed where names would clash.

kanoa/mdp/prism.py chooses the encoding: these, the recovery encoding (kanoa/mdp/prism_recovery.py)
or kanoa-2022's (kanoa/mdp/prism_2022.py).
"""

from __future__ import annotations

from collections.abc import Iterable

from kanoa.mdp.prism_names import Naming, PrismModel, ids_note, prism_ids
from kanoa.schedule import Job, Step

VARIANTS = ("full", "blocked", "compact")


NAMING = Naming(
    frozenset(
        {"time_available", "max_idle", "done", "failed", "outcome", "finish", "status", "cluster"}
    ),
    (
        "{r}",
        "{r}_order",
        "{r}_t",
        "{r}_idle",
        "{r}_fail",
        "{r}_can",
        "{r}_blocked",
        "{r}_recover",
        "{r}_wait",
        "{r}_stop",
    ),
    ("end_{i}", "{i}_joint", "{i}_opens", "{i}_closes", "{i}_start", "{i}_skip"),
    ("{r}_{i}_travel", "{r}_{i}_time", "{r}_{i}_p", "{r}_{i}"),
)


def _max(terms: list[str]) -> str:
    return terms[0] if len(terms) == 1 else f"max({', '.join(terms)})"


def conjunction(terms: Iterable[str]) -> str:
    """The terms joined by PRISM's `&`, each once and in order, empty ones and `true` left
    out (none left: true)."""
    terms = list(dict.fromkeys(t for t in terms if t and t != "true"))
    return " & ".join(terms) if terms else "true"


class ModelBuilder:
    """The PRISM model of one job in one of VARIANTS (kanoa/mdp/prism_recovery.py extends it)."""

    def __init__(self, job: Job, variant: str) -> None:
        self.job = job
        self.variant = variant
        self.compact = variant == "compact"
        self.ids = prism_ids(job, NAMING)
        self.rid = self.ids.robot
        self.iid = self.ids.instance
        self.steps = {r.robot: r.steps for r in job.robots}
        self.rank = {r.robot: k for k, r in enumerate(job.robots)}
        self.available = {r.robot: r.available for r in job.robots}
        self.awaited = set(job.awaited)

    # ---- names
    def order(self, r: str) -> str:
        return f"{self.rid[r]}_order"

    def clock(self, r: str) -> str:
        return f"{self.rid[r]}_t"

    def idle_var(self, r: str) -> str:
        return f"{self.rid[r]}_idle"

    def end(self, inst: str) -> str:
        return f"end_{self.iid[inst]}"

    def action(self, r: str, step: Step) -> str:
        if len(self.job.partners[step.instance]) > 1:
            return f"{self.iid[step.instance]}_joint"
        return f"{self.rid[r]}_{self.iid[step.instance]}"

    def const(self, r: str, step: Step, what: str) -> str:
        return f"{self.rid[r]}_{self.iid[step.instance]}_{what}"

    # ---- expressions
    def arrival(self, r: str, step: Step) -> str:
        return f"{self.clock(r)} + {self.const(r, step, 'travel')}"

    def at_step(self, inst: str) -> list[str]:
        """Every partner's order index points at `inst`."""
        return [f"{self.order(q)}={self.job.step_of[q, inst][0]}" for q in self.job.partners[inst]]

    def preds_done(self, inst: str) -> list[str]:
        return [f"{self.end(p)}>=0" for p in sorted(self.job.predecessors[inst])]

    def opens(self, inst: str) -> str:
        return f"{self.iid[inst]}_opens"

    def deadline(self, inst: str) -> str:
        """The time by which the instance must end: its window's close when that comes before
        the time available (spec §7)."""
        if self.job.deadline(inst) < self.job.time_available:
            return f"{self.iid[inst]}_closes"
        return "time_available"

    def start(self, inst: str) -> str:
        """Compact encoding: the start time computed from partners, predecessors and the
        window's opening."""
        terms = [self.arrival(q, self.job.step_of[q, inst][1]) for q in self.job.partners[inst]]
        terms += [self.end(p) for p in sorted(self.job.predecessors[inst])]
        if self.job.opens(inst) > 0:
            terms.append(self.opens(inst))
        return _max(terms)

    def step_start(self, r: str, inst: str) -> str:
        """When a step of r starts: computed (compact) or exactly at the arrival (others)."""
        return self.start(inst) if self.compact else self.arrival(r, self.job.step_of[r, inst][1])

    def fits(self, inst: str, start: str) -> list[str]:
        """Every partner ends within the time available and within its idle budget."""
        out = []
        for q in self.job.partners[inst]:
            step = self.job.step_of[q, inst][1]
            out.append(f"{start} + {self.const(q, step, 'time')} <= {self.deadline(inst)}")
            if self.job.max_idle is not None and self.compact:
                out.append(
                    f"{self.idle_var(q)} + ({start}) - ({self.arrival(q, step)}) <= max_idle"
                )
        return out

    def enabled(self, inst: str) -> str:
        """Compact encoding: the step of `inst` can fire now."""
        return conjunction(
            [*self.at_step(inst), *self.preds_done(inst), *self.fits(inst, self.start(inst))]
        )

    def lead(self, inst: str) -> str:
        return self.job.partners[inst][0]

    # ---- text
    def build(self) -> PrismModel:
        job = self.job
        lines = self.constants()
        if self.compact:
            lines += self.turn_formulas()
        else:
            lines += self.blocked_formulas()
        for rs in job.robots:
            lines += self.module(rs.robot)
        if self.compact:
            lines += self.outcome_module()
        lines += self.labels_and_rewards()
        return PrismModel("\n".join(lines) + "\n", self.state_bound())

    def constants(self) -> list[str]:
        """The model's header and constants: limits, windows, each step's times."""
        job = self.job
        lines = [
            "mdp",
            "",
            f"// kanoa cluster model, semantics {job.semantics.name}, encoding {self.variant}",
            f"// robots: {', '.join(r.robot for r in job.robots)}",
            *ids_note(self.ids),
            "",
            f"const int time_available = {job.time_available}; // time available",
        ]
        if job.max_idle is not None:
            lines.append(f"const int max_idle = {job.max_idle}; // per robot")
        for inst, (opens, closes) in job.windows.items():
            lines.append(f"// {inst}: window [{opens}, {closes}]")
            if opens > 0:
                lines.append(f"const int {self.opens(inst)} = {opens};")
            if job.deadline(inst) < job.time_available:
                lines.append(f"const int {self.iid[inst]}_closes = {closes};")
        lines.append("")
        for rs in job.robots:
            lines.append(f"// {rs.robot}: from {rs.start}")
            for step in rs.steps:
                lines += [
                    f"const int {self.const(rs.robot, step, 'travel')} = {step.travel}; "
                    f"// {step.previous} -> {step.location}",
                    f"const int {self.const(rs.robot, step, 'time')} = {step.duration}; "
                    f"// {step.instance} ({step.type})",
                    f"const double {self.const(rs.robot, step, 'p')} = {step.success!r};",
                ]
                if step.recovery != ("continue", 0):
                    kind, amount = step.recovery
                    lines[-1] += f" // on failure: {kind} {amount}"
        lines.append("")
        return lines

    def state_bound(self) -> int | None:
        if not self.compact:
            return None
        # One path (one enabled step per state) and its failed twin, plus the final loop.
        return 2 * (sum(len(s) for s in self.steps.values()) + 2)

    def turn_formulas(self) -> list[str]:
        """`<robot>_can`: the robot's next step could fire (for the turn rule)."""
        if len(self.job.robots) < 2:
            return []
        out = ["// whether each robot's next step could fire; only the first such robot acts"]
        for rs in self.job.robots[:-1]:  # the last robot's is never asked
            cases = [f"({self.enabled(s.instance)})" for s in rs.steps]
            out.append(f"formula {self.rid[rs.robot]}_can = {' | '.join(cases) or 'false'};")
        out.append("")
        return out

    def blocked_formulas(self) -> list[str]:
        """`<robot>_blocked`: its next step cannot start at its arrival for want of a partner or
        a predecessor (used by the `blocked` encoding)."""
        if self.variant != "blocked":
            return []
        out = ["// whether each robot waits for a joint partner or a predecessor"]
        for rs in self.job.robots:
            r = rs.robot
            cases = []
            for k, step in enumerate(rs.steps):
                inst = step.instance
                why = [
                    f"!({self.end(p)}>=0 & {self.end(p)} <= {self.arrival(r, step)})"
                    for p in sorted(self.job.predecessors[inst])
                ]
                if self.job.opens(inst) > 0:
                    why.append(f"{self.arrival(r, step)} < {self.opens(inst)}")
                for q in self.job.partners[inst]:
                    if q == r:
                        continue
                    kq, sq = self.job.step_of[q, inst]
                    why.append(f"{self.order(q)}<{kq}")
                    why.append(
                        f"({self.order(q)}={kq} & {self.arrival(q, sq)} > {self.arrival(r, step)})"
                    )
                if why:
                    cases.append(f"({self.order(r)}={k} & ({' | '.join(why)}))")
            out.append(f"formula {self.rid[r]}_blocked = {' | '.join(cases) or 'false'};")
        out.append("")
        return out

    def module(self, r: str) -> list[str]:
        job = self.job
        steps = self.steps[r]
        n = len(steps)
        rid = self.rid[r]
        out = [f"module {rid}"]
        out.append(f"  // order of {r}:")
        for k, s in enumerate(steps):
            flags = []
            if len(job.partners[s.instance]) > 1:
                flags.append(
                    "joint with " + ", ".join(q for q in job.partners[s.instance] if q != r)
                )
            if job.predecessors[s.instance]:
                flags.append("after " + ", ".join(sorted(job.predecessors[s.instance])))
            extra = f" [{'; '.join(flags)}]" if flags else ""
            out.append(f"  //   {k}: {s.instance} ({s.type} at {s.location}){extra}")
        out.append(f"  {self.order(r)} : [0..{n}] init 0; // next step")
        out.append(
            f"  {self.clock(r)} : [0..time_available] init {self.available[r]}; "
            "// free at its current location"
        )
        if not self.compact:
            out.append(f"  {rid}_fail : bool init false; // its last task failed")
        if job.max_idle is not None:
            out.append(f"  {self.idle_var(r)} : [0..max_idle] init 0; // idle so far")
        for s in steps:
            if s.instance in self.awaited and self.lead(s.instance) == r:
                out.append(
                    f"  {self.end(s.instance)} : [-1..time_available] init -1; "
                    f"// end of {s.instance} (-1: not yet)"
                )
        out.append("")
        for k, s in enumerate(steps):
            out.append(self.command(r, k, s))
        if not self.compact:
            if r == job.robots[0].robot:
                out.append("  [finish] done -> true; // stay once every order is done")
            out.append(f"  [{rid}_recover] {rid}_fail -> ({rid}_fail'=false);")
            idle_guard = [
                f"{self.order(r)}<{n}",
                f"!{rid}_fail",
                f"{self.clock(r)} < time_available",
            ]
            if job.max_idle is not None:
                idle_guard.append(f"{self.idle_var(r)} < max_idle")
            if self.variant == "blocked":
                idle_guard.append(f"{rid}_blocked")
            upd = f"({self.clock(r)}'={self.clock(r)}+1)"
            if job.max_idle is not None:
                upd += f" & ({self.idle_var(r)}'={self.idle_var(r)}+1)"
            out.append(f"  [{rid}_wait] {conjunction(idle_guard)} -> {upd};")
        out += ["endmodule", ""]
        return out

    def command(self, r: str, k: int, s: Step) -> str:
        job = self.job
        inst = s.instance
        joint = len(job.partners[inst]) > 1
        start = self.step_start(r, inst)
        guard = [f"{self.order(r)}={k}"]
        if self.compact:
            if r == self.lead(inst):
                guard += [*self.at_step(inst), *self.preds_done(inst), *self.fits(inst, start)]
                guard += [
                    f"!{self.rid[q.robot]}_can"
                    for q in job.robots
                    if self.rank[q.robot] < self.rank[r]
                ]
        else:
            guard.append(f"!{self.rid[r]}_fail")
            if r == self.lead(inst):
                guard += self.preds_done(inst)
                guard += [f"{self.end(p)} <= {start}" for p in sorted(job.predecessors[inst])]
            if joint and r == self.lead(inst):
                for q in job.partners[inst][1:]:
                    kq, sq = job.step_of[q, inst]
                    guard.append(f"{self.order(q)}={kq}")
                    guard.append(f"{self.arrival(q, sq)} = {start}")
            if job.opens(inst) > 0:
                guard.append(f"{start} >= {self.opens(inst)}")
            guard.append(f"{start} + {self.const(r, s, 'time')} <= {self.deadline(inst)}")
        end = f"{start} + {self.const(r, s, 'time')}"
        upd = [f"({self.order(r)}'={k + 1})", f"({self.clock(r)}'={end})"]
        if job.max_idle is not None and self.compact:
            upd.append(
                f"({self.idle_var(r)}'={self.idle_var(r)} + ({start}) - ({self.arrival(r, s)}))"
            )
        if inst in self.awaited and r == self.lead(inst):
            longest = _max(
                [f"{self.const(q, job.step_of[q, inst][1], 'time')}" for q in job.partners[inst]]
            )
            upd.append(f"({self.end(inst)}'={start} + {longest})")
        update = " & ".join(upd)
        label = self.action(r, s)
        if self.compact:
            return f"  [{label}] {conjunction(guard)} -> {update};"
        p = self.const(r, s, "p")
        return (
            f"  [{label}] {conjunction(guard)} -> {p}: {update} + (1-{p}): {update} & "
            f"({self.rid[r]}_fail'=true);"
        )

    def actions(self) -> list[tuple[str, Step]]:
        """Every step action once (a joint step is one action of all its partners)."""
        seen: dict[str, Step] = {}
        for rs in self.job.robots:
            for s in rs.steps:
                seen.setdefault(self.action(rs.robot, s), s)
        return list(seen.items())

    def outcome_module(self) -> list[str]:
        """Compact encoding: success or failure of every step in one place."""
        job = self.job
        out = [
            "// Success or failure of every step: a joint step fails unless all partners",
            "// succeed. Failure costs no time and the robot goes on, so one sticky flag is exact.",
            "module outcome",
            "  failed : bool init false;",
        ]
        for label, s in self.actions():
            p = " * ".join(
                self.const(q, job.step_of[q, s.instance][1], "p") for q in job.partners[s.instance]
            )
            out.append(f"  [{label}] true -> {p}: true + (1 - {p}): (failed'=true);")
        out.append("  [finish] done -> true; // stay once every order is done")
        out += ["endmodule", ""]
        return out

    def labels_and_rewards(self) -> list[str]:
        job = self.job
        done = conjunction(f"{self.order(r.robot)}={len(r.steps)}" for r in job.robots)
        failed = (
            "failed"
            if self.compact
            else " | ".join(f"{self.rid[r.robot]}_fail" for r in job.robots) or "false"
        )
        out = [
            f"formula done = {done};",
            'label "done" = done;',
            f'label "failed" = {failed};',
            f'label "success" = !{failed if self.compact else f"({failed})"}; '
            '// the paper\'s: Pmin=? [G "success"]',
            "",
            'rewards "idle"',
        ]
        if self.compact:
            for label, s in self.actions():
                start = self.start(s.instance)
                waits = " + ".join(
                    f"({start} - ({self.arrival(q, job.step_of[q, s.instance][1])}))"
                    for q in job.partners[s.instance]
                )
                out.append(f"  [{label}] true : {waits};")
        else:
            for rs in job.robots:
                out.append(f"  [{self.rid[rs.robot]}_wait] true : 1;")
        out += ["endrewards", "", 'rewards "travel"']
        for label, s in self.actions():
            hops = sum(job.step_of[q, s.instance][1].distance for q in job.partners[s.instance])
            out.append(f"  [{label}] true : {hops!r};")
        out += ["endrewards", ""]
        return out


def build_kanoa_mdp(job: Job, variant: str) -> PrismModel:
    """The cluster MDP in one of the encodings above."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown model variant {variant!r}; choose one of {VARIANTS}")
    return ModelBuilder(job, variant).build()
