"""The documentation runs: README.md and every page of docs/ show only commands and files that
work as shown, and the site builds (`make docs`).

Conventions of the pages (docs/index.md, "How the examples are tested", says the same):

- A ```console block holds commands, each on a line starting with `$ `, each followed by the
  output it prints (standard output, then standard error). `kanoa ...` (or `.venv/bin/kanoa
  ...`) runs in this process (tests/cli_run.py) in a fresh copy of sweeps/, the block's
  commands one after the other in the same folder, with COLUMNS=200. Its exit status must be
  0, or N when the line ends with `# exit N`. Every shown output line must match the real
  output's lines in order and one to one, except that a line `...` stands for any number of
  lines and `...` inside a line for any text; run-dependent figures (seconds `1.2 s`,
  milliseconds, timestamps `20261215-164217`) are masked on both sides. `make TARGET ...`
  lines must name a target of the Makefile; `python -m MODULE` a module there is; other
  programs must be on PATH. Their output is not checked.
- A ```mydsl block is a problem file: it must parse and validate (kanoa.language.parser.parse),
  ```yaml a sweep (load_sweep, in sweeps/ so its relative paths resolve), an events file or an
  orders file, ```json must load. A block whose first line is a comment naming a project
  file (`# sweeps/orders/hospital-best.yaml`) must show that file's lines, in order.
- An HTML comment `<!-- test: WORDS -->` on the line before a block changes this: `fragment`
  (part of a file: not read), `invalid` (a file that must fail with a one-line error),
  `file=NAME` (written as NAME into the folder of every console block), `slow`
  (the block runs only with `-m slow`: make test-slow).
"""

from __future__ import annotations

import functools
import importlib.util
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from unittest import mock

import pytest
import yaml
from cli_run import kanoa

from kanoa.language.parser import parse
from kanoa.model.problem import ProblemError
from runner.files.events import read_events
from runner.sweep import load_sweep

ROOT = Path(__file__).resolve().parent.parent
# mutmut's copy of the project (mutants/) has tests/ and sweeps/ only: no page to test there
PAGES = [p for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))] if p.is_file()]
COLUMNS = 200  # wide enough that no line of theirs wraps (a sweep prints its absolute folder)
LANGUAGES = {"console", "mydsl", "yaml", "json", "text", "mermaid"}
FENCE = re.compile(r"^```(\S*)\s*$")
MARKER = re.compile(r"^<!--\s*test:\s*(.*?)\s*-->$")
# figures that differ from run to run, masked in both the shown and the real output
MASKS = [
    (re.compile(r"\b\d{8}-\d{6}\b"), "<timestamp>"),
    (re.compile(r"\b\d+(\.\d+)? ?(ms|s)\b"), "<time>"),
]


@dataclass
class Block:
    page: Path
    line: int  # of the opening fence, 1-based
    language: str
    text: str
    words: set[str] = field(default_factory=set)
    file: str | None = None  # file=NAME

    @property
    def id(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"

    @property
    def slow(self) -> bool:
        return "slow" in self.words


def blocks(page: Path) -> list[Block]:
    lines = page.read_text(encoding="utf-8").splitlines()
    found: list[Block] = []
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        start, language = i, m.group(1)
        j = i + 1
        while j < len(lines) and lines[j].strip() != "```":
            j += 1
        assert j < len(lines), f"{page.name}:{start + 1}: unclosed code block"
        block = Block(page, start + 1, language, "\n".join(lines[start + 1 : j]) + "\n")
        before = next((lines[k] for k in range(start - 1, -1, -1) if lines[k].strip()), "")
        if marker := MARKER.match(before.strip()):
            for word in marker.group(1).split():
                if word.startswith("file="):
                    block.file = word.removeprefix("file=")
                else:
                    block.words.add(word)
        found.append(block)
        i = j + 1
    return found


ALL = [b for page in PAGES for b in blocks(page)]


def cases(*languages: str) -> list:
    return [
        pytest.param(b, id=b.id, marks=[pytest.mark.slow] if b.slow else [])
        for b in ALL
        if b.language in languages
    ]


# ---- the site


def test_site_builds(tmp_path: Path) -> None:
    if not (ROOT / "mkdocs.yml").is_file():
        pytest.skip("no mkdocs.yml here (a copy of the project without its documentation)")
    if importlib.util.find_spec("mkdocs") is None:
        pytest.skip("mkdocs is not installed (pip install -e '.[dev]')")
    run = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "s")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "s" / "index.html").is_file()


def test_every_page_in_the_nav() -> None:
    if not (ROOT / "mkdocs.yml").is_file():
        pytest.skip("no mkdocs.yml here (a copy of the project without its documentation)")
    config = (ROOT / "mkdocs.yml").read_text()
    for page in PAGES:
        if page.name == "README.md":
            continue
        assert page.name in config, f"{page.name} is not in mkdocs.yml's nav"


def test_blocks_say_their_language() -> None:
    """Commands go in console blocks, where they are run: a sh block would go untested."""
    for b in ALL:
        assert b.language in LANGUAGES, f"{b.id}: code block of language {b.language!r}"


# ---- commands


def masked(line: str) -> str:
    for pattern, mask in MASKS:
        line = pattern.sub(mask, line)
    return line.strip()


def matches(shown: str, real: str) -> bool:
    pattern = ".*".join(re.escape(part) for part in masked(shown).split("..."))
    return re.fullmatch(pattern, masked(real)) is not None


def fits(shown: list[str], real: list[str], *, whole: bool = True) -> bool:
    """Whether the shown lines are the real ones (`...` lines skipping any number); with
    `whole` False, the start of them."""

    @functools.cache
    def fit(s: int, r: int) -> bool:
        if s == len(shown):
            return r == len(real) or not whole
        if shown[s].strip() == "...":
            return any(fit(s + 1, k) for k in range(r, len(real) + 1))
        return r < len(real) and matches(shown[s], real[r]) and fit(s + 1, r + 1)

    return fit(0, 0)


def follows(shown: list[str], real: list[str]) -> str | None:
    """None when the shown lines are the real ones, else the first shown line that is not."""
    while real and not real[-1].strip():
        real = real[:-1]
    while shown and not shown[-1].strip():
        shown = shown[:-1]
    if fits(shown, real):
        return None
    n = max(n for n in range(len(shown) + 1) if fits(shown[:n], real, whole=False))
    return shown[n] if n < len(shown) else "(the output goes on past the last line)"


def commands(block: Block) -> list[tuple[str, list[str]]]:
    """The block's commands, each with the output shown after it."""
    out: list[tuple[str, list[str]]] = []
    for line in block.text.splitlines():
        if line.startswith("$ "):
            out.append((line[2:], []))
        else:
            assert out, f"{block.id}: output before any command: {line!r}"
            out[-1][1].append(line)
    assert out, f"{block.id}: a console block without a command"
    return out


def make_targets() -> set[str]:
    text = (ROOT / "Makefile").read_text()
    return set(re.findall(r"^([a-z][\w-]*):", text, re.MULTILINE))


def other_command(block: Block, words: list[str]) -> None:
    program = words[0]
    if program == "make":
        target = next((w for w in words[1:] if "=" not in w and not w.startswith("-")), "")
        assert target in make_targets(), f"{block.id}: no make target {target!r}"
    elif program in ("python", "python3") and words[1:2] == ["-m"]:
        module = words[2]
        sys.path.insert(0, str(ROOT))
        try:
            assert importlib.util.find_spec(module), f"{block.id}: no module {module}"
        finally:
            sys.path.remove(str(ROOT))
    elif program in ("python", "python3"):
        assert (ROOT / words[1]).is_file(), f"{block.id}: no file {words[1]}"
    else:
        assert shutil.which(program), f"{block.id}: {program} is not a program on PATH"


FILES = [b for b in ALL if b.file]


@pytest.mark.parametrize("block", cases("console"))
def test_console(block: Block, tmp_path: Path) -> None:
    shutil.copytree(ROOT / "sweeps", tmp_path / "sweeps")
    for f in FILES:
        (tmp_path / f.file).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / f.file).write_text(f.text)
    for command, shown in commands(block):
        status = re.search(r"#\s*exit (\d+)\s*$", command)
        words = shlex.split(command, comments=True)
        if words[0] in ("kanoa", ".venv/bin/kanoa"):
            with mock.patch.dict(os.environ):
                os.environ.pop("MAKELEVEL", None)  # a sweep names make's command under make
                run = kanoa(*words[1:], cwd=tmp_path, columns=COLUMNS)
            output = (run.stdout + run.stderr).splitlines()
            expected = int(status.group(1)) if status else 0
            assert run.returncode == expected, (
                f"{block.id}: `{command}` exited {run.returncode}, not {expected}:\n"
                + "\n".join(output)
            )
            wrong = follows(shown, output)
            assert wrong is None, (
                f"{block.id}: `{command}`: the shown line {wrong!r} is not what it prints:\n"
                + "\n".join(output)
            )
        else:
            assert not shown, f"{block.id}: output shown for `{command}`, which is not run"
            other_command(block, words)


# ---- files


def shipped(block: Block) -> Path | None:
    """The project file a block's first line names (`# sweeps/...` or `// sweeps/...`)."""
    first = block.text.splitlines()[0] if block.text.strip() else ""
    m = re.fullmatch(r"(#|//)\s*(\S+\.(yaml|mydsl|csv|json))\s*", first)
    return ROOT / m.group(2) if m and (ROOT / m.group(2)).is_file() else None


def check_shipped(block: Block) -> None:
    path = shipped(block)
    if path is None:
        return
    lines = [x.rstrip() for x in path.read_text().splitlines()]
    at = 0
    for line in block.text.splitlines()[1:]:
        if not line.strip() or line.strip() == "...":
            continue
        assert line.rstrip() in lines[at:], f"{block.id}: {line!r} is not (there) in {path.name}"
        at = lines.index(line.rstrip(), at) + 1


@pytest.mark.parametrize("block", cases("mydsl"))
def test_problem(block: Block) -> None:
    check_shipped(block)
    if "fragment" in block.words:
        return
    name = block.file or "example.mydsl"
    if "invalid" in block.words:
        with pytest.raises(ProblemError) as e:
            parse(block.text, name)
        assert "\n" not in str(e.value)
    else:
        parse(block.text, name)


@pytest.mark.parametrize("block", cases("yaml"))
def test_yaml(block: Block, tmp_path: Path) -> None:
    check_shipped(block)
    if "fragment" in block.words:
        return
    shutil.copytree(ROOT / "sweeps", tmp_path / "sweeps")
    path = tmp_path / "sweeps" / Path(block.file or "example.yaml").name
    path.write_text(block.text)
    data = yaml.safe_load(block.text)
    if isinstance(data, list):  # an events file
        read_events(str(path))
    elif isinstance(data, dict) and ("problem" in data or "variants" in data):
        load_sweep(path)
    else:  # an orders file: robots and their instance ids
        assert isinstance(data, dict), f"{block.id}: neither a sweep, events nor orders"
        assert all(isinstance(v, list) for v in data.values()), block.id


@pytest.mark.parametrize("block", cases("json"))
def test_json(block: Block) -> None:
    check_shipped(block)
    if "fragment" not in block.words:
        json.loads(block.text)


def test_follows() -> None:
    """The comparison itself: `...` lines and `...` in a line, masks, the ends."""
    real = ["a", "b 1.2 s", "c", "d x y"]
    assert follows(["a", "...", "d ... y"], real) is None
    assert follows(["a", "b 9 s", "c", "d x y"], real) is None
    assert follows(["...", "c", "..."], real) is None
    assert follows(["a", "c", "..."], real) == "c"
    assert follows(["a", "b 1.2 s"], real) == "(the output goes on past the last line)"
    assert follows(["a", "...", "e"], real) == "e"
