"""Checking models with Storm: Ctrl-C always reaches Python; limits stop a check quietly."""

from __future__ import annotations

import mmap
import multiprocessing
import signal
import subprocess
import sys
import time

import pytest

from kanoa.mdp import check as check
from kanoa.mdp import check_cluster

# A process like the kanoa command's (runner imported first: one thread), checking models in a
# loop until interrupted.
LOOP = """
import runner
import sys, time
from kanoa.mdp.check import check_cluster
from kanoa.mdp.prism import build_mdp
from runner.bench import synthetic_cluster
model = build_mdp(synthetic_cluster(4, 16))
check_cluster(model.text, state_bound=model.state_bound)
print("ready", flush=True)
end = time.monotonic() + 20
while time.monotonic() < end:
    check_cluster(model.text, state_bound=model.state_bound)
"""


@pytest.mark.parametrize("delay", [0.0, 0.007, 0.013, 0.021, 0.029, 0.034, 0.041, 0.05])
def test_ctrl_c_during_checks_is_never_swallowed(delay: float) -> None:
    # Z3, inside Storm's builder, installs its own SIGINT handler for a moment; a Ctrl-C landing
    # then used to be eaten, and the process ran on.
    proc = subprocess.Popen(
        [sys.executable, "-c", LOOP],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "ready\n"
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        # the loop runs 20 s: ending within the 10 s is the interrupt taken
        _, err = proc.communicate(timeout=10)
        assert "KeyboardInterrupt" in err
    finally:
        proc.kill()
        proc.wait()


# ---- limits: the time limit and the state cap really stop a check, quietly and quickly


def _grid(n: int) -> str:
    """A model of (n+1)^3 states that follows the model convention (no builder bound)."""
    return f"""mdp
module grid
  x : [0..{n}] init 0;
  y : [0..{n}] init 0;
  z : [0..{n}] init 0;
  [] x<{n} -> 0.5: (x'=x+1) + 0.5: (y'=min(y+1, {n}));
  [] y<{n} -> (y'=y+1);
  [] z<{n} -> (z'=z+1);
endmodule
label "done" = x={n};
label "failed" = false;
rewards "idle"
  true : 1;
endrewards
rewards "travel"
  true : 1;
endrewards
"""


def test_time_limit_stops_a_long_build_and_storm_stays_off_the_terminal(capfd) -> None:
    # 8e6 states take Storm well over 10 s to build; the alarm stops it after 1 s
    start = time.perf_counter()
    timed = check_cluster(_grid(200), max_states=10**8, time_limit=1)
    elapsed = time.perf_counter() - start
    assert timed.status == "limit" and timed.message == "time limit of 1 s reached"
    assert 0.9 < timed.build_time <= elapsed  # stopped by the limit: "limit", not "ok"
    # Storm's "ERROR: The program received signal 14 ..." and "Explored N states ... before
    # abort" went to the child's fds 1 and 2, i.e. the user's terminal
    out, err = capfd.readouterr()
    assert (out, err) == ("", "")


def test_state_cap_stops_a_model_and_sizes_and_times_are_reported(capfd) -> None:
    text = _grid(30)  # 29791 states
    capped = check_cluster(text, max_states=1000)
    assert capped.status == "limit" and capped.message == "29791 states > 1000"
    assert capped.transitions > capped.choices > capped.states == 29791
    assert capped.build_time > 0 and capped.check_time == 0
    # the same model under the cap, in this process (bounded) and in a child (unbounded)
    here = check_cluster(text, state_bound=29791, max_states=10**5)
    child = check_cluster(text, max_states=10**5)
    for r in (here, child):
        assert r.status == "ok" and r.feasible == 1.0
        sizes = (r.states, r.transitions, r.choices)
        assert sizes == (capped.states, capped.transitions, capped.choices)
        assert r.build_time > 0 and r.check_time > 0
    assert capfd.readouterr() == ("", "")


def _checker_pid() -> int | None:
    return check._checker.proc.pid if check._checker is not None else None


def test_one_checker_process_serves_many_models_and_a_limit_costs_only_a_new_one() -> None:
    check.stop_model_checker()
    models = [_grid(n) for n in (3, 4, 5, 6)]
    here = [check_cluster(m, state_bound=10**4) for m in models]
    child = [check_cluster(m) for m in models]  # no bound: in the checker process
    assert [(r.states, r.feasible, r.idle) for r in child] == [
        (r.states, r.feasible, r.idle) for r in here
    ]
    first = _checker_pid()
    assert first is not None
    assert check_cluster(models[0]).states == here[0].states and _checker_pid() == first
    # a model over its time limit: that process is stopped, the next model gets a new one
    assert check_cluster(_grid(200), max_states=10**8, time_limit=1).status == "limit"
    assert _checker_pid() is None
    assert check_cluster(models[1]).states == here[1].states
    assert _checker_pid() not in (None, first)
    check.stop_model_checker()
    assert _checker_pid() is None


def test_a_parent_holding_much_address_space_still_gets_its_models_checked() -> None:
    """The checker's memory limit comes on top of what it inherits: a parent holding more
    address space than the allowance (a test runner with many threads, under mutmut: over 1 GiB)
    once had every model fail at once with "memory limit reached"."""
    check.stop_model_checker()
    before = check.address_space()
    reserved = mmap.mmap(-1, 4 << 30)  # 4 GiB of address space, never touched
    try:
        assert check.address_space() >= before + (4 << 30)
        # 226,981 states: Storm needs new memory (a small model fits in the heap's free space)
        child = check_cluster(_grid(60), max_states=300_000)
        here = check_cluster(_grid(60), state_bound=300_000, max_states=300_000)
        assert (child.status, child.states, child.feasible) == ("ok", here.states, 1.0)
    finally:
        check.stop_model_checker()
        reserved.close()


def test_a_forked_process_starts_its_own_checker() -> None:
    check_cluster(_grid(3))
    parent = _checker_pid()
    ctx = multiprocessing.get_context("fork")
    reader, writer = ctx.Pipe(duplex=False)

    def child() -> None:
        inherited = check._checker
        result = check_cluster(_grid(4))
        writer.send((inherited is None, result.states, _checker_pid()))

    proc = ctx.Process(target=child)
    proc.start()
    fresh, states, pid = reader.recv()
    proc.join()
    assert fresh and states == check_cluster(_grid(4), state_bound=10**4).states
    assert pid not in (None, parent)
    assert _checker_pid() == parent and check._checker.proc.is_alive()  # ours is untouched
    check.stop_model_checker()
