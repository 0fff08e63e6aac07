"""Model checking one cluster MDP with Storm (stormpy): feasibility, success, idle, travel.

Every model follows one convention: labels "done" (every robot finished its order), "failed"
(some task failed) and "success" (none failed), reward structures "idle" and "travel". The
four properties (the paper's `Pmin=? [G "success"]` gives the same success value on a feasible
model: every order is run to the end, so it is the product of every success factor):

    feasible  Pmax=? [F "done"]
    success   Pmax=? [!"failed" U ("done" & !"failed")]   (a failing last step is no success)
    idle      R{"idle"}min=? [F "done"]
    travel    R{"travel"}min=? [F "done"]

Two ways in: `check_cluster` takes PRISM text, which Storm parses and builds; `check_explicit`
takes a model kanoa/mdp/explicit.py generated and hands it to Storm's sparse engine directly (the
same model, without Storm's parser and builder: about 20-40 times cheaper on cluster models).

Limits of PRISM text: a model whose builder cannot bound its states under `max_states` is built
in a child process with a memory limit (one long-lived checker process, replaced when a model
kills it or hits a limit); every build runs under a time limit. A model over a limit gives a
result with status "limit", never a dead or hung process. (Explicit models are capped while
they are generated, kanoa/mdp/explicit.py.)
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import multiprocessing
import os
import resource
import signal
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import stormpy
from stormpy import developer
from stormpy.datastructures import SparseMatrixBuilder
from stormpy.models import (
    ChoiceLabeling,
    SparseMdp,
    SparseModelComponents,
    SparseRewardModel,
    StateLabeling,
)

from kanoa.mdp.explicit import ExplicitModel

developer.set_log_level(developer.LogLevel.OFF)

PROPERTIES = {
    "feasible": 'Pmax=? [F "done"]',
    "success": 'Pmax=? [!"failed" U ("done" & !"failed")]',
    "idle": 'R{"idle"}min=? [F "done"]',
    "travel": 'R{"travel"}min=? [F "done"]',
}
PROPERTIES_TEXT = "".join(f"// {k}\n{v};\n" for k, v in PROPERTIES.items()) + (
    '// the paper\'s success property: Pmin=? [G "success"]\n'
)

DEFAULT_MAX_STATES = 2_000_000
DEFAULT_TIME_LIMIT = 60.0
# Memory allowed per state when a model is built in a child process (Storm used ~450 bytes per
# state plus its transitions on these models), on top of a fixed allowance, both on top of the
# checker's own address space: that is the forking process's (about 0.5 GiB for a search, over
# 1 GiB inside a test runner with many threads), and the limit counts it.
_BYTES_PER_STATE = 2_000
_BASE_BYTES = 1 << 29


def address_space() -> int:
    """This process's virtual memory in bytes, as RLIMIT_AS counts it (0 where unknown)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


@dataclass(frozen=True)
class CheckResult:
    status: str  # "ok", "limit" (state cap or time limit hit) or "error"
    feasible: float = 0.0  # max probability of finishing every order in time
    success: float = 0.0  # max probability of finishing with no task failed
    idle: float | None = None  # min total idle time (None when not feasible)
    travel: float | None = None  # min total travel (None when not feasible)
    states: int = 0
    transitions: int = 0
    choices: int = 0
    build_time: float = 0.0
    check_time: float = 0.0
    message: str = ""
    path: tuple[tuple[str | None, dict[str, Any]], ...] = field(default=(), repr=False)

    @property
    def is_feasible(self) -> bool:
        return self.status == "ok" and math.isclose(self.feasible, 1.0, abs_tol=1e-9)


def check_cluster(
    model: str,
    *,
    state_bound: int | None = None,
    max_states: int = DEFAULT_MAX_STATES,
    time_limit: float = DEFAULT_TIME_LIMIT,
    scheduler: bool = False,
) -> CheckResult:
    """Check a PRISM model text. `state_bound` is the builder's upper bound on its states;
    without one (or above `max_states`) the model is built in a child process with a memory
    limit. `scheduler` also extracts the min-idle policy's path (for plans)."""
    if state_bound is not None and state_bound <= max_states:
        return _check_here(model, max_states, time_limit, scheduler)
    return _check_in_child(model, max_states, time_limit, scheduler)


def _check_here(model: str, max_states: int, time_limit: float, scheduler: bool) -> CheckResult:
    """In this process, for models the builder bounds: small, so they need no alarm. Storm's
    own signal handler is kept out of this process, because it would take over Ctrl-C."""
    try:
        with _ctrl_c_held():
            return _check(model, max_states, scheduler)
    except RuntimeError as e:
        return CheckResult("error", message=str(e).splitlines()[0] if str(e) else "Storm error")


@contextlib.contextmanager
def _ctrl_c_held() -> Iterator[None]:
    """Z3, inside Storm's model builder, puts in its own SIGINT handler for a moment and would
    swallow a Ctrl-C that lands then. Hold SIGINT back during the check: it is delivered, and
    raises KeyboardInterrupt, as soon as the check is over."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


ALARM_SLACK = 0.05  # seconds: the alarm's clock and this process's may differ by this much


def _check_with_alarm(
    model: str, max_states: int, time_limit: float, scheduler: bool
) -> CheckResult:
    """In a child process: Storm's alarm aborts a build that runs over the time limit (reset
    at once after, or Storm kills the process)."""
    developer.install_signal_handler(1)
    alarm = max(1, math.ceil(time_limit))
    developer.set_timeout_alarm(alarm)
    start = time.perf_counter()

    def stopped() -> CheckResult:
        return CheckResult(
            "limit",
            message=f"time limit of {time_limit:g} s reached",
            build_time=time.perf_counter() - start,
        )

    try:
        result = _check(model, max_states, scheduler)
        # The alarm aborts a build with an exception, but a solver it interrupts stops early
        # and returns what it had (a success of 0 on a feasible model was seen): a check that
        # ran until the alarm went off has no values to trust.
        if time.perf_counter() - start >= alarm - ALARM_SLACK:
            return stopped()
        return result
    except RuntimeError as e:
        if "Abort" in str(e):
            return stopped()
        return CheckResult("error", message=str(e).splitlines()[0] if str(e) else "Storm error")
    finally:
        developer.reset_timeout_alarm()


def _parse_program(model: str) -> Any:
    """The PRISM text as a stormpy program (stormpy parses files only)."""
    with tempfile.NamedTemporaryFile("w", suffix=".prism", dir=_scratch(), delete=False) as f:
        f.write(model)
    try:
        return stormpy.parse_prism_program(f.name)
    finally:
        os.unlink(f.name)


def _check(model: str, max_states: int, scheduler: bool) -> CheckResult:
    start = time.perf_counter()
    program = _parse_program(model)
    props = stormpy.parse_properties(";".join(PROPERTIES.values()), program)
    options = stormpy.BuilderOptions(props)
    if scheduler:
        options.set_build_choice_labels(True)
        options.set_build_state_valuations(True)
    mdp = stormpy.build_model(program, options=options)
    built = time.perf_counter()
    size = {
        "states": mdp.nr_states,
        "transitions": mdp.nr_transitions,
        "choices": mdp.nr_choices,
        "build_time": built - start,
    }
    if mdp.nr_states > max_states:
        return CheckResult("limit", message=f"{mdp.nr_states} states > {max_states}", **size)
    init = mdp.initial_states[0]

    def value(prop: Any, extract: bool = False) -> tuple[float, Any]:
        try:
            res = stormpy.model_checking(mdp, prop, extract_scheduler=extract)
        except RuntimeError as e:
            # Storm drops a reward structure whose rewards are all zero (a robot that never
            # waits or moves) and then refuses the property: its minimum is 0.
            if "Reward model for formula is empty" in str(e):
                return 0.0, None
            raise
        return float(res.get_value(init)), res

    feasible, _ = value(props[0])
    success, _ = value(props[1])
    idle = travel = None
    path: tuple[tuple[str | None, dict[str, Any]], ...] = ()
    if feasible >= 1.0 - 1e-9:
        idle, res = value(props[2], extract=scheduler)
        travel, _ = value(props[3])
        if scheduler:
            if res is None:  # no idle rewards: any policy that finishes is optimal
                res = stormpy.model_checking(mdp, props[0], extract_scheduler=True)
            path = _follow(mdp, res.get_scheduler())
    return CheckResult(
        "ok",
        feasible,
        success,
        idle,
        travel,
        check_time=time.perf_counter() - built,
        path=path,
        **size,
    )


def _follow(mdp: Any, sched: Any) -> tuple[tuple[str | None, dict[str, Any]], ...]:
    """The path of the policy: (action label, state valuation) from the initial state to
    "done", preferring successors where no task failed (failure changes no time)."""
    import json

    dtmc = mdp.apply_scheduler(sched)
    sv = dtmc.state_valuations

    def val(s: int) -> dict[str, Any]:
        return json.loads(str(sv.to_json(s)))

    s = dtmc.initial_states[0]
    steps: list[tuple[str | None, dict[str, Any]]] = [(None, val(s))]
    for _ in range(dtmc.nr_states):
        if "done" in dtmc.labeling.get_labels_of_state(s):
            break
        labels = dtmc.choice_labeling.get_labels_of_choice(s)
        succ = list(dtmc.states[s].actions[0].transitions)
        best = max(
            succ,
            key=lambda e: ("failed" not in dtmc.labeling.get_labels_of_state(e.column), e.value),
        )
        s = best.column
        steps.append((next(iter(labels), None), val(s)))
    return tuple(steps)


def _scratch() -> str:
    return (
        "/dev/shm"
        if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK)
        else (tempfile.gettempdir())
    )


# Requests served by one checker process before it is replaced: its memory cannot drift far.
_REQUESTS_PER_CHECKER = 200


def _serve(conn: Any, noise: int) -> None:
    """The checker process: check each model sent, under its limits, and send the result back.
    Storm writes to fds 1 and 2 past its log level ("ERROR: The program received signal 14
    ...", "Explored N states ... before abort"): into the parent's file, not the terminal."""
    os.dup2(noise, 1)
    os.dup2(noise, 2)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it stops this one
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    own = address_space()  # as forked: what Storm's models may use comes on top
    while True:
        try:
            model, max_states, time_limit, scheduler = conn.recv()
        except EOFError:  # the parent is gone or done
            return
        limit = own + _BASE_BYTES + _BYTES_PER_STATE * max_states
        if hard != resource.RLIM_INFINITY:
            limit = min(limit, hard)
        try:
            resource.setrlimit(resource.RLIMIT_AS, (limit, hard))  # the soft limit, per model
            result = _check_with_alarm(model, max_states, time_limit, scheduler)
        except MemoryError:
            result = CheckResult("limit", message="memory limit reached")
        except Exception as e:  # report, do not die: the parent must learn what happened
            result = CheckResult("error", message=f"{type(e).__name__}: {e}".splitlines()[0])
        conn.send(result)
        if result.status != "ok":
            return  # after an abort Storm's state is suspect: the next model gets a new process


class _Checker:
    """A long-lived child process that checks models under a memory and a time limit. Forking
    one per model cost about 36 ms each (a 2-core machine, the hospital's kanoa-2022 models:
    59 ms against 22 ms in this process); one process serves many models instead, and a model
    that kills it or runs over its time only costs a new one."""

    def __init__(self) -> None:
        ctx = multiprocessing.get_context("fork")
        self.owner = os.getpid()
        # The child's stdout and stderr; open for the checker's life, closed by stop().
        self.noise = tempfile.TemporaryFile(dir=_scratch())  # noqa: SIM115
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child, self.noise.fileno()), daemon=True)
        # A sweep's variant runs in a daemonic process, and multiprocessing refuses children of
        # daemons; this one is stopped and reaped with its parent, so lift that guard to start.
        current = multiprocessing.current_process()
        was_daemon = current._config.get("daemon")  # type: ignore[attr-defined]
        current._config["daemon"] = False  # type: ignore[attr-defined]
        try:
            self.proc.start()
        finally:
            current._config["daemon"] = was_daemon  # type: ignore[attr-defined]
        child.close()
        self.served = 0

    def usable(self) -> bool:
        return (
            self.owner == os.getpid()
            and self.proc.is_alive()
            and self.served < _REQUESTS_PER_CHECKER
        )

    def check(
        self, model: str, max_states: int, time_limit: float, scheduler: bool
    ) -> tuple[CheckResult | None, str]:
        """Storm's result (None if the process died or hung) and its last line of output."""
        said_from = os.fstat(self.noise.fileno()).st_size
        self.served += 1
        result: CheckResult | None = None
        try:
            self.conn.send((model, max_states, time_limit, scheduler))
            if self.conn.poll(time_limit + 5):
                result = self.conn.recv()
        except (EOFError, OSError):
            result = None
        except BaseException:  # Ctrl-C: never leave a model checker behind
            self.stop()
            raise
        said_to = os.fstat(self.noise.fileno()).st_size
        said = _last_line(os.pread(self.noise.fileno(), said_to - said_from, said_from))
        if result is None or result.status != "ok":
            self.stop()
        return result, said

    def stop(self) -> None:
        if self.owner != os.getpid():
            return  # a forked copy of the process that started it: not ours to stop
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join()
        self.conn.close()
        self.noise.close()


_checker: _Checker | None = None
_checker_lock = threading.Lock()


def stop_model_checker() -> None:
    """Stop the checker process, if any (so that its CPU time and memory count as this
    process's children); the next check that needs one starts a new one."""
    global _checker
    with _checker_lock:
        if _checker is not None:
            _checker.stop()
            _checker = None


def _forget_checker() -> None:
    # In a forked child the parent's checker is not ours: start our own when one is needed.
    global _checker
    _checker = None


os.register_at_fork(after_in_child=_forget_checker)


def _check_in_child(model: str, max_states: int, time_limit: float, scheduler: bool) -> CheckResult:
    global _checker
    start = time.perf_counter()
    with _checker_lock:
        if _checker is None or not _checker.usable():
            if _checker is not None:
                _checker.stop()
            _checker = _Checker()
        checker = _checker
        result, said = checker.check(model, max_states, time_limit, scheduler)
        if result is None or result.status != "ok":
            _checker = None  # stopped: the next model gets a new process
    if result is None:
        elapsed = time.perf_counter() - start
        if elapsed >= time_limit:
            return CheckResult(
                "limit", message=f"time limit of {time_limit:g} s reached", build_time=elapsed
            )
        # Storm aborts (std::bad_alloc) or is killed when it hits the memory limit.
        return CheckResult(
            "limit",
            message=f"the model checker stopped at the memory limit (exit {checker.proc.exitcode})"
            + (f": {said}" if said else ""),
            build_time=elapsed,
        )
    if result.status == "error" and said:
        return dataclasses.replace(result, message=f"{result.message} ({said})")
    return result


def _last_line(noise: bytes) -> str:
    """The last line the child printed, for a failure's message (the rest is Storm chatter)."""
    lines = [x.strip() for x in noise.decode(errors="replace").splitlines() if x.strip()]
    return lines[-1][:200] if lines else ""


# ---- explicit models (kanoa/mdp/explicit.py): built in this process, through Storm's sparse API


@functools.lru_cache(maxsize=1)
def _properties() -> list[Any]:
    return stormpy.parse_properties(";".join(PROPERTIES.values()))


def sparse_mdp(model: ExplicitModel, *, choice_labels: bool = False) -> Any:
    """The explicit model as a Storm sparse MDP: one row group per state, one row per choice;
    labels "init", "done", "failed", "success", "deadlock"; state-action rewards "idle" and
    "travel" (as Storm gives PRISM transition rewards)."""
    rows: list[int] = []
    columns: list[int] = []
    values: list[float] = []
    groups: list[int] = []
    idle: list[float] = []
    travel: list[float] = []
    for choices in model.choices:
        groups.append(len(idle))
        for c in choices:
            row = len(idle)
            for target, p in c.transitions:
                rows.append(row)
                columns.append(target)
                values.append(p)
            idle.append(c.idle)
            travel.append(c.travel)
    n = model.states
    builder = SparseMatrixBuilder[float](
        rows=len(idle),
        columns=n,
        entries=len(values),
        force_dimensions=True,
        has_custom_row_grouping=True,
        row_groups=n,
    )
    builder.add_next_values(rows, columns, values, groups)
    labeling = StateLabeling(n)
    for name in ("init", "done", "failed", "success", "deadlock"):
        labeling.add_label(name)
    labeling.add_label_to_state("init", 0)
    for s in range(n):
        if model.done[s]:
            labeling.add_label_to_state("done", s)
        labeling.add_label_to_state("failed" if model.failed[s] else "success", s)
        if model.deadlock[s]:
            labeling.add_label_to_state("deadlock", s)
    components = SparseModelComponents[float](
        transition_matrix=builder.build(),
        state_labeling=labeling,
        reward_models={
            "idle": SparseRewardModel[float](optional_state_action_reward_vector=idle),
            "travel": SparseRewardModel[float](optional_state_action_reward_vector=travel),
        },
    )
    if choice_labels:
        labels = ChoiceLabeling(len(idle))
        row = 0
        for choices in model.choices:
            for c in choices:
                if c.label is not None:
                    if not labels.contains_label(c.label):
                        labels.add_label(c.label)
                    labels.add_label_to_choice(c.label, row)
                row += 1
        components.choice_labeling = labels
    return SparseMdp[float](components)


def check_explicit(
    model: ExplicitModel,
    *,
    scheduler: Sequence[str] | None = None,
    build_time: float = 0.0,
) -> CheckResult:
    """The four properties on an explicit model (`build_time`: what generating it took). With
    `scheduler` (the robots' PRISM ids, in job order) also the min-idle policy's path, for
    plans, in the variables the PRISM model would have."""
    start = time.perf_counter()
    try:
        with _ctrl_c_held():
            mdp = sparse_mdp(model)
            built = time.perf_counter()
            props = _properties()
            init = 0
            feasible = float(stormpy.model_checking(mdp, props[0]).get_value(init))
            success = float(stormpy.model_checking(mdp, props[1]).get_value(init))
            idle = travel = None
            path: tuple[tuple[str | None, dict[str, Any]], ...] = ()
            if feasible >= 1.0 - 1e-9:
                plan = scheduler is not None
                res = stormpy.model_checking(mdp, props[2], extract_scheduler=plan)
                idle = float(res.get_value(init))
                travel = float(stormpy.model_checking(mdp, props[3]).get_value(init))
                if scheduler is not None:
                    path = _follow_explicit(model, res.get_scheduler(), scheduler)
    except RuntimeError as e:
        return CheckResult("error", message=str(e).splitlines()[0] if str(e) else "Storm error")
    return CheckResult(
        "ok",
        feasible,
        success,
        idle,
        travel,
        states=model.states,
        transitions=model.transitions,
        choices=model.nr_choices,
        build_time=build_time + built - start,
        check_time=time.perf_counter() - built,
        path=path,
    )


def _follow_explicit(
    model: ExplicitModel, sched: Any, ids: Sequence[str]
) -> tuple[tuple[str | None, dict[str, Any]], ...]:
    """As `_follow`, on the explicit model: the policy's choice in each state, preferring
    successors where no task failed."""
    s = 0
    steps: list[tuple[str | None, dict[str, Any]]] = [(None, model.valuation(s, ids))]
    for _ in range(model.states):
        if model.done[s]:
            break
        choice = model.choices[s][sched.get_choice(s).get_deterministic_choice()]
        s = max(choice.transitions, key=lambda t: (not model.failed[t[0]], t[1]))[0]
        steps.append((choice.label, model.valuation(s, ids)))
    return tuple(steps)


def done_by(model: str, clocks: Sequence[str], times: Sequence[int]) -> list[float]:
    """For each t of `times`: the probability that the model reaches "done" with every clock
    at most t, i.e. that the cluster's robots are all done by t (the distribution of its end
    time when steps take random time, spec §8). One build, one check per t."""
    program = _parse_program(model)
    formulas = ['Pmax=? [F ("done"' + "".join(f" & {c}<={t}" for c in clocks) + ")]" for t in times]
    props = stormpy.parse_properties(";".join(formulas), program)
    with _ctrl_c_held():
        mdp = stormpy.build_model(program, props)
        init = mdp.initial_states[0]
        return [float(stormpy.model_checking(mdp, p).get_value(init)) for p in props]
