"""The scheduling semantics (spec §2-§7) as a constraint model for OR-Tools CP-SAT.

Every plan of the problem is a solution of the model and every solution is a plan, with the
same three objectives up to the scaling below:

- allocation: a literal per (instance, robot) over the robots that can finish the instance in
  time (kanoa/schedule/candidacy.py), exactly `robots needed` of them, the `allocate` robots forced,
  the task limits and `all robot deployed` as sums;
- orders: per robot one circuit (CP-SAT's `add_circuit`) through its start (the depot) and the
  instances it does; an instance it does not do is a self-loop of the circuit, a robot left home
  is the depot's. A consecutive group is entered at most once per robot, which is "its instances
  in the robot's list stand next to each other" (spec §4);
- times: one start per instance (joint robots start together); an arc u -> v of a robot puts
  v's start after u's start plus the robot's duration and its travel time; ordered successors
  start after each predecessor robot's own end; windows, the time available and max idle bound
  them. A robot departs when its previous step ends (spec §4), so its idle is the end of its
  last step less its start time, durations and travel times. For fixed orders the earliest
  schedule makes every start least at once (spec §4), so a solution's idle is at least the
  earliest schedule's and equal where idle is minimised;
- objectives, as integers: failure as the sum over assignments of round(-ln p * 1e9) (the
  product of successes is then 1 - exp(-cost / 1e9), to about 1e-9 per assignment), idle in
  time units, travel in distance units times `travel_scale` (1 when distances are whole).

The model checker stays the judge: every solution is turned into an allocation and orders, and
kanoa/mdp/evaluation.py checks them with Storm (kanoa/exact/certified.py). Recovery after failure
(spec §8) makes the objectives depend on random outcomes, and `kanoa-2022`'s schedules on the firing
order: neither is modelled (`NotModelled`, one line).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from itertools import pairwise
from typing import Any

from ortools.sat.python import cp_model

from kanoa.mdp import cluster_jobs
from kanoa.model import Distances, Mission, Problem
from kanoa.schedule import (
    KANOA,
    Allocation,
    Orders,
    Rules,
    Semantics,
    earliest_schedule,
    reachable_rules,
)

SUCCESS_SCALE = 10**9  # units of -ln(success) per 1
OBJECTIVES = ("failure", "idle", "travel")


class NotModelled(Exception):
    """The constraint model has no meaning for this problem or semantics (one line)."""


@dataclass(frozen=True)
class Solution:
    """A plan the solver found, with its objectives as the model counts them."""

    allocation: Allocation
    orders: Orders
    values: tuple[int, int, int]  # failure cost, idle, scaled travel
    starts: Mapping[str, int] = field(default_factory=dict)  # per instance, when it starts


@dataclass(frozen=True)
class Outcome:
    """One solve: its status, the best solution if any, and the proven bound."""

    status: str  # "optimal", "feasible", "infeasible" or "unknown" (nothing found in time)
    solution: Solution | None
    bound: int | None  # proven lower bound of the objective (None: none known)
    seconds: float

    @property
    def proven(self) -> bool:
        """The solve finished: optimal, or infeasible."""
        return self.status in ("optimal", "infeasible")


def solve_interruptibly(
    solver: cp_model.CpSolver,
    model: cp_model.CpModel,
    stopped: Callable[[], bool] = lambda: False,
) -> Any:
    """`solver.solve(model)` that Ctrl-C stops: CP-SAT would otherwise take the signal itself
    and end its search quietly (the caller never hears of it), or, told not to, keep Python
    from seeing it until the solve ends. So the solve runs in a thread, the main thread waits,
    and on KeyboardInterrupt the search is stopped and the interrupt goes on. While `stopped()`
    holds the search is told to stop at every wait: a stop asked for just before the solve
    began (which CP-SAT forgets) still ends it."""
    solver.parameters.catch_sigint_signal = False
    done: list[Any] = []
    worker = threading.Thread(target=lambda: done.append(solver.solve(model)), daemon=True)
    worker.start()
    try:
        while worker.is_alive():
            worker.join(0.05)
            if stopped():
                solver.stop_search()
    except KeyboardInterrupt:
        solver.stop_search()
        worker.join()
        raise
    return done[0]


def modelled(problem: Problem, semantics: Semantics) -> None:
    """Raise NotModelled for what the constraint model cannot express."""
    if semantics != KANOA:
        raise NotModelled(
            f"the constraint model has the kanoa semantics only, not {semantics.name} "
            "(its schedules depend on the order in which steps fire)"
        )
    for r in problem.robots:
        for c in r.capabilities:
            if c.recovery.kind == "help" or (c.recovery.kind == "retry" and c.recovery.amount):
                raise NotModelled(
                    f"'on failure: {c.recovery.kind}' of {r.name} doing {c.task}: recovery after "
                    "failure (spec §8) makes the objectives expected values over random "
                    "outcomes, which the constraint model does not express"
                )


def success_cost(p: float) -> int:
    """One assignment's share of the failure objective."""
    return round(-math.log(p) * SUCCESS_SCALE) if p < 1.0 else 0


def failure_of_cost(cost: int) -> float:
    return 1.0 - math.exp(-cost / SUCCESS_SCALE)


def _travel_scale(values: Sequence[float]) -> int:
    """The least power of ten (up to 10**6) that makes every distance whole."""
    for scale in (1, 10, 100, 1000, 10**4, 10**5, 10**6):
        if all(abs(v * scale - round(v * scale)) < 1e-9 * max(1.0, v * scale) for v in values):
            return scale
    return 10**6


class ConstraintModel:
    """The CP-SAT model of one problem; `solve` minimises one objective under bounds on the
    others and away from given points."""

    def __init__(
        self,
        problem: Problem,
        mission: Mission,
        distances: Distances,
        semantics: Semantics = KANOA,
        rules: Rules | None = None,
    ) -> None:
        modelled(problem, semantics)
        self.problem, self.mission, self.semantics = problem, mission, semantics
        self.distances = distances
        rules = reachable_rules(problem, mission, distances, semantics, rules)
        self.rules = rules
        self.instances = rules.instances
        self.robots = rules.robots
        inst = [mission.instance[i] for i in self.instances]
        sem = semantics
        c = problem.constraints
        m = cp_model.CpModel()
        self.model = m
        n = len(inst)
        robot = problem.robot
        # durations and costs per (instance index, robot)
        dur: dict[tuple[int, str], int] = {}
        cost: dict[tuple[int, str], int] = {}
        for k, i in enumerate(inst):
            for r in rules.eligible[k]:
                cap = robot[r].skills[i.type]
                dur[k, r] = sem.duration(cap.time)
                cost[k, r] = success_cost(cap.success)
        self.durations = dur
        hops = [
            distances(a, b)
            for a in {*(robot[r].start for r in self.robots), *(i.location for i in inst)}
            for b in {i.location for i in inst}
        ]
        self.travel_scale = _travel_scale(hops)
        scale = self.travel_scale
        # every distance whole in the model's units: its travel is exact, not rounded per hop
        self.travel_exact = all(
            abs(h * scale - round(h * scale)) < 1e-9 * max(1.0, h * scale) for h in hops
        )

        def deadline(k: int) -> int | None:
            w = inst[k].window
            known = [x for x in (c.time_available, w[1] if w else None) if x is not None]
            return min(known) if known else None

        opens = [inst[k].window[0] if inst[k].window else 0 for k in range(n)]
        horizon = c.time_available
        if horizon is None:
            # every schedule that does not deadlock ends by the serial sum of all work after
            # the last window opens (as kanoa/schedule/semantics.py's make_job)
            horizon = max([*opens, *(robot[r].available for r in self.robots)], default=0)
            sites = [robot[r].start for r in self.robots] + [i.location for i in inst]
            for k, i in enumerate(inst):
                for r in rules.eligible[k]:
                    far = max(distances(a, i.location) for a in sites)
                    horizon += dur[k, r] + sem.travel_time(far, robot[r].velocity)
        ends = [deadline(k) if deadline(k) is not None else horizon for k in range(n)]
        self.start = [
            m.new_int_var(opens[k], max(opens[k], ends[k]), f"start_{self.instances[k]}")
            for k in range(n)
        ]
        x: dict[tuple[int, str], Any] = {}
        for k in range(n):
            for r in rules.eligible[k]:
                x[k, r] = m.new_bool_var(f"x_{self.instances[k]}_{r}")
        self.x = x
        for k in range(n):
            lits = [x[k, r] for r in rules.eligible[k]]
            m.add(sum(lits) == rules.needed[k])
            for r in rules.required[k]:
                if (k, r) in x:
                    m.add(x[k, r] == 1)
                else:
                    m.add_bool_or([])  # a forced robot that cannot do it in time: no plan
            for r in rules.eligible[k]:
                m.add(self.start[k] + dur[k, r] <= ends[k]).only_enforce_if(x[k, r])
        of_robot: dict[str, list[int]] = {r: [] for r in self.robots}
        for k in range(n):
            for r in rules.eligible[k]:
                of_robot[r].append(k)
        self.used = {r: m.new_bool_var(f"used_{r}") for r in self.robots}
        self.arcs: dict[str, dict[tuple[int, int], Any]] = {}
        ancestors = mission.ancestors
        index = {i: k for k, i in enumerate(self.instances)}
        # zero durations allow cycles of equal starts, which the earliest schedule reads as a
        # deadlock: a rank along every arc and precedence forbids them
        rank = (
            [m.new_int_var(0, n, f"rank_{i}") for i in self.instances]
            if any(d == 0 for d in dur.values())
            else None
        )
        idle_terms = []
        travel_terms = []
        self.idle_of: dict[str, Any] = {}
        for r in self.robots:
            rb = robot[r]
            mine = of_robot[r]
            used = self.used[r]
            if c.all_deployed:
                m.add(used == 1)
            if not mine:
                m.add(used == 0)
                continue
            for k in mine:
                m.add_implication(x[k, r], used)
            m.add_bool_or([x[k, r] for k in mine]).only_enforce_if(used)
            limit = rules.limits.get(r)
            if limit is not None:
                m.add(sum(x[k, r] for k in mine) <= limit)
            # node 0 is the depot (the robot's start), node j + 1 its j-th instance
            arcs: list[tuple[int, int, Any]] = [(0, 0, used.Not())]
            lit: dict[tuple[int, int], Any] = {}
            tt = {}
            for j, k in enumerate(mine):
                arcs.append((j + 1, j + 1, x[k, r].Not()))
                here = inst[k].location
                go = m.new_bool_var(f"go_{r}_start_{self.instances[k]}")
                back = m.new_bool_var(f"back_{r}_{self.instances[k]}")
                arcs += [(0, j + 1, go), (j + 1, 0, back)]
                lit[-1, k], lit[k, -1] = go, back
                t0 = sem.travel_time(distances(rb.start, here), rb.velocity)
                tt[-1, k] = t0
                m.add(self.start[k] >= rb.available + t0).only_enforce_if(go)
                travel_terms.append(round(distances(rb.start, here) * scale) * go)
            for j1, k1 in enumerate(mine):
                for j2, k2 in enumerate(mine):
                    if k1 == k2 or self.instances[k2] in ancestors[self.instances[k1]]:
                        continue  # k2 must end before k1 starts
                    a, b = inst[k1].location, inst[k2].location
                    t = sem.travel_time(distances(a, b), rb.velocity)
                    if opens[k1] + dur[k1, r] + t + dur[k2, r] > ends[k2]:
                        continue  # cannot be done after it in time
                    arc = m.new_bool_var(f"arc_{r}_{self.instances[k1]}_{self.instances[k2]}")
                    arcs.append((j1 + 1, j2 + 1, arc))
                    lit[k1, k2] = arc
                    tt[k1, k2] = t
                    m.add(self.start[k2] >= self.start[k1] + dur[k1, r] + t).only_enforce_if(arc)
                    if rank is not None:
                        m.add(rank[k2] >= rank[k1] + 1).only_enforce_if(arc)
                    travel_terms.append(round(distances(a, b) * scale) * arc)
            m.add_circuit(arcs)
            # redundant: a robot's steps do not overlap (strong scheduling propagation)
            m.add_no_overlap(
                [
                    m.new_optional_fixed_size_interval_var(
                        self.start[k], dur[k, r], x[k, r], f"step_{r}_{self.instances[k]}"
                    )
                    for k in mine
                ]
            )
            self.arcs[r] = lit
            # the end of the robot's last step
            last = m.new_int_var(rb.available, max(rb.available, horizon), f"last_{r}")
            m.add(last == rb.available).only_enforce_if(used.Not())
            for k in mine:
                m.add(last >= self.start[k] + dur[k, r]).only_enforce_if(x[k, r])
                m.add(last <= self.start[k] + dur[k, r]).only_enforce_if(lit[k, -1])
            work = sum(dur[k, r] * x[k, r] for k in mine) + sum(
                t * lit[key] for key, t in tt.items()
            )
            idle = m.new_int_var(0, max(0, horizon), f"idle_{r}")
            m.add(idle == last - rb.available - work).only_enforce_if(used)
            m.add(idle == 0).only_enforce_if(used.Not())
            limit_idle = semantics.max_idle(problem)
            if limit_idle is not None:
                m.add(idle <= limit_idle)
            self.idle_of[r] = idle
            idle_terms.append(idle)
            # a consecutive group of this robot's instances is entered once at most
            mine_set = set(mine)
            for group in mission.consecutive_groups:
                g = {index[i] for i in group if i in index} & mine_set
                if len(g) < 2:
                    continue
                entering = [
                    v for (k1, k2), v in lit.items() if k2 in g and k1 not in g and k2 != -1
                ]
                m.add(sum(entering) <= 1)
        # ordered tasks: a successor starts after each robot's own end of a predecessor
        for k in range(n):
            for p in mission.predecessors[self.instances[k]]:
                if p not in index:
                    continue
                q = index[p]
                least = min((dur[q, r] for r in rules.eligible[q]), default=0)
                m.add(self.start[k] >= self.start[q] + least)
                for r in rules.eligible[q]:
                    if dur[q, r] > least:
                        m.add(self.start[k] >= self.start[q] + dur[q, r]).only_enforce_if(x[q, r])
                if rank is not None:
                    m.add(rank[k] >= rank[q] + 1)
        self.failure = sum(cost[key] * v for key, v in x.items())
        self.idle = sum(idle_terms)
        self.travel = sum(travel_terms)
        self.assignments = sum(rules.needed)
        if c.min_success is not None:
            # never excludes a plan that meets it (each term is rounded by at most 1/2)
            allowed = -math.log(max(c.min_success - 1e-12, 1e-300)) * SUCCESS_SCALE
            m.add(self.failure <= math.floor(allowed + self.assignments / 2))
        # CP-SAT parameters of every solve
        self.parameters: dict[str, Any] = {}
        # stop(): from another thread, the solve under way ends and no other starts
        self.stopped = False
        self.solver: cp_model.CpSolver | None = None

    def objective(self, name: str) -> Any:
        return {"failure": self.failure, "idle": self.idle, "travel": self.travel}[name]

    def at_least(self, name: str, bound: int) -> None:
        """A proven lower bound of an objective, as a constraint: it costs the solver nothing
        to know and prunes the exclusions that ask for less."""
        self.model.add(self.objective(name) >= bound)

    def solve(
        self,
        objective: str,
        *,
        at_most: Mapping[str, int] | None = None,
        time_limit: float | None = None,
        work_limit: float | None = None,
        workers: int = 2,
        hint: Solution | None = None,
        then: str | None = None,
    ) -> Outcome:
        """Minimise one objective with the others at most the given values; with `then` (an
        objective bounded in `at_most`), the least of it among the plans least in the first,
        in one solve (the first weighted by the second's range). `work_limit`: CP-SAT's
        deterministic time instead of the clock, on one worker, so that the outcome repeats
        exactly (a search's replay). The bound is the first objective's."""
        bounds = dict(at_most or {})
        model = self.model.clone()
        for name, v in bounds.items():
            model.add(self.objective(name) <= v)
        weight = 1
        if then is None:
            model.minimize(self.objective(objective))
        else:
            weight = bounds[then] + 1  # `then` lies in 0..bounds[then]: lexicographic
            model.minimize(self.objective(objective) * weight + self.objective(then))
        if hint is not None:
            self._hint(model, hint)

        def run(extra: Mapping[str, Any]) -> Outcome:
            outcome = self._run(model, time_limit, work_limit, workers, extra)
            if weight == 1 or outcome.bound is None:
                return outcome
            # weight * first + then >= bound, with then <= weight - 1
            return replace(outcome, bound=-((weight - 1 - outcome.bound) // weight))

        outcome = run({})
        if outcome.status != "infeasible":
            return outcome
        # OR-Tools 9.15.6755's presolve (ProcessSetPPC) declared a satisfiable exclusion
        # infeasible on a three-job problem (tests/test_certified.py): an infeasibility is
        # confirmed without that step (which, on every solve, made floor6's proof slower)
        again = run({"presolve_inclusion_work_limit": 0})
        return replace(again, seconds=outcome.seconds + again.seconds)

    def _run(
        self,
        model: cp_model.CpModel,
        time_limit: float | None,
        work_limit: float | None,
        workers: int,
        extra: Mapping[str, Any],
    ) -> Outcome:
        if self.stopped:
            return Outcome("unknown", None, None, 0.0)
        solver = cp_model.CpSolver()
        self.solver = solver
        solver.parameters.num_workers = max(1, workers)
        if time_limit is not None:
            solver.parameters.max_time_in_seconds = max(0.01, time_limit)
        if work_limit is not None:
            solver.parameters.num_workers = 1
            solver.parameters.max_deterministic_time = max(0.01, work_limit)
        if len(self.instances) >= 64:
            solver.parameters.cp_model_probing_level = 0  # presolve 30 s -> 3 s on floors
        for key, value in {**self.parameters, **extra}.items():
            setattr(solver.parameters, key, value)
        if self.stopped:  # stopped while this solve was being set up
            return Outcome("unknown", None, None, 0.0)
        status = solve_interruptibly(solver, model, lambda: self.stopped)
        name = solver.status_name(status)
        seconds = solver.wall_time
        if name in ("OPTIMAL", "FEASIBLE"):
            bound = math.ceil(solver.best_objective_bound - 1e-6)
            return Outcome(name.lower(), self._solution(solver), bound, seconds)
        if name == "INFEASIBLE":
            return Outcome("infeasible", None, None, seconds)
        if name == "UNKNOWN" and math.isfinite(solver.best_objective_bound):
            # nothing found in time, but the search may have proven a bound
            return Outcome("unknown", None, math.ceil(solver.best_objective_bound - 1e-6), seconds)
        if name == "MODEL_INVALID":
            raise AssertionError(f"invalid constraint model: {model.validate()}")
        return Outcome("unknown", None, None, seconds)

    def stop(self) -> None:
        """End the solve under way (one in another thread, say) and refuse new ones: each
        then returns status "unknown" with nothing found."""
        self.stopped = True
        solver = self.solver
        if solver is not None:
            solver.stop_search()

    def _solution(self, solver: cp_model.CpSolver) -> Solution:
        alloc = []
        for k, i in enumerate(self.instances):
            robots = tuple(r for r in self.rules.eligible[k] if solver.value(self.x[k, r]))
            alloc.append((i, robots))
        orders = []
        for r, lit in self.arcs.items():
            nxt = {a: b for (a, b), v in lit.items() if solver.value(v)}
            seq = []
            here = nxt.get(-1)
            while here is not None and here != -1:
                seq.append(self.instances[here])
                here = nxt.get(here)
            if seq:
                orders.append((r, tuple(seq)))
        values = (
            int(solver.value(self.failure)),
            int(solver.value(self.idle)),
            int(solver.value(self.travel)),
        )
        starts = {i: int(solver.value(v)) for i, v in zip(self.instances, self.start, strict=True)}
        allocation = Allocation(tuple(alloc))
        # robots in allocation order, as the search's decoder and kanoa.schedule.orders write them
        of = dict(orders)
        orders = [(r, of[r]) for r in allocation.deployed]
        return Solution(allocation, Orders(tuple(orders)), values, starts)

    def hint_of(self, allocation: Allocation, orders: Orders) -> Solution:
        """A known plan as a hint, with its objectives in the model's units (its idle by the
        earliest schedule; values of a plan the model would reject are only a guide)."""
        starts: dict[str, int] = {}
        idle = 0
        for job in cluster_jobs(
            self.problem, self.mission, self.distances, allocation, orders, self.semantics
        ):
            schedule = earliest_schedule(job)
            if schedule is None:
                continue
            for r in job.robots:
                for step, t in zip(r.steps, schedule[r.robot], strict=True):
                    starts[step.instance] = t.start
                    idle += t.start - t.arrive
        travel = sum(
            round(self.distances(a, b) * self.travel_scale)
            for r, seq in orders.sequences
            for a, b in pairwise(
                [self.problem.robot[r].start, *(self.mission.instance[i].location for i in seq)]
            )
        )
        return Solution(allocation, orders, (self.failure_cost(allocation), idle, travel), starts)

    def _hint(self, model: cp_model.CpModel, hint: Solution) -> None:
        """Hint a known plan: its assignments, arcs and starts."""
        index = {i: k for k, i in enumerate(self.instances)}
        given = {(index[i], r) for i, rs in hint.allocation.robots for r in rs if i in index}
        for key, v in self.x.items():
            model.add_hint(v, key in given)
        for r, lit in self.arcs.items():
            seq = [index[i] for i in hint.orders.of.get(r, ())]
            on = set(zip([-1, *seq], [*seq, -1], strict=True))
            for key, v in lit.items():
                model.add_hint(v, key in on)
        for r, v in self.used.items():
            model.add_hint(v, bool(hint.orders.of.get(r)))
        for k, i in enumerate(self.instances):
            if i in hint.starts:
                model.add_hint(self.start[k], hint.starts[i])

    def values_of(self, failure: float, idle: float, travel: float) -> tuple[int, int, int]:
        """Objective values of an evaluated plan in the model's units (failure from its
        allocation's costs is exact; this inverts the product for points from elsewhere)."""
        success = max(1.0 - failure, 1e-300)
        return (
            round(-math.log(success) * SUCCESS_SCALE),
            round(idle),
            round(travel * self.travel_scale),
        )

    def travel_of(self, orders: Orders) -> float:
        """The travel of orders (spec §5), unrounded."""
        return sum(
            self.distances(a, b)
            for r, seq in orders.sequences
            for a, b in pairwise(
                [self.problem.robot[r].start, *(self.mission.instance[i].location for i in seq)]
            )
        )

    def below_minimum_success(self, allocation: Allocation) -> bool:
        """Whether the allocation succeeds less often than `minimum success probability`."""
        least = self.problem.constraints.min_success
        return least is not None and 1.0 - self.failure_probability(allocation) < least - 1e-12

    def exclude_allocation(self, allocation: Allocation) -> None:
        """From now on no plan with exactly this allocation."""
        index = {i: k for k, i in enumerate(self.instances)}
        chosen = [self.x[index[i], r] for i, rs in allocation.robots for r in rs]
        self.model.add(sum(chosen) <= len(chosen) - 1)

    def failure_probability(self, allocation: Allocation) -> float:
        """1 - the product of the allocation's successes (spec §5), unrounded."""
        return 1.0 - math.prod(
            self.problem.robot[r].skills[self.mission.instance[i].type].success
            for i, rs in allocation.robots
            for r in rs
        )

    def failure_cost(self, allocation: Allocation) -> int:
        index = {i: k for k, i in enumerate(self.instances)}
        return sum(
            success_cost(self.problem.robot[r].skills[self.mission.instance[i].type].success)
            for i, rs in allocation.robots
            if i in index
            for r in rs
        )
