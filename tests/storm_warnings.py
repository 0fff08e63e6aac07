"""Checking PRISM files in a fresh process with Storm's warnings on (for the model tests)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

# kanoa.mdp.check turns Storm's log off when imported: import it first, then turn warnings on.
_SCRIPT = (
    "import sys, stormpy\n"
    "from kanoa.mdp.check import PROPERTIES\n"
    "from stormpy import developer\n"
    "developer.set_log_level(developer.LogLevel.WARN)\n"
    "for path in sys.argv[1:]:\n"
    "    prog = stormpy.parse_prism_program(path)\n"
    "    props = stormpy.parse_properties(';'.join(PROPERTIES.values()), prog)\n"
    "    m = stormpy.build_model(prog, options=stormpy.BuilderOptions(props))\n"
    "    for p in props: stormpy.model_checking(m, p)\n"
    "    print(path, m.nr_states)\n"
)


def assert_storm_reads_cleanly(folder: Path, texts: list[str]) -> None:
    """Write the models, parse, build and check each in Storm: no warning, no error."""
    paths = []
    for k, text in enumerate(texts):
        path = folder / f"model-{k}.prism"
        path.write_text(text)
        paths.append(str(path))
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT, *paths], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert "WARN" not in out.stdout + out.stderr and "ERROR" not in out.stdout + out.stderr
    assert len(out.stdout.splitlines()) == len(paths)
