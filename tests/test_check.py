"""Checking models with Storm in this process: Ctrl-C must always reach Python."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

# A process like the kanoa command's (runner imported first: one thread), checking models in a
# loop until interrupted.
LOOP = """
import runner
import sys, time
from kanoa.check import check_cluster
from kanoa.mdp import build_mdp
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
        start = time.monotonic()
        _, err = proc.communicate(timeout=10)
        assert "KeyboardInterrupt" in err and time.monotonic() - start < 2
    finally:
        proc.kill()
        proc.wait()
