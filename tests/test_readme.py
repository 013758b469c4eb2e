"""Every command and snippet of README.md and of the documentation runs as written.

The fenced blocks of the Markdown files are read, not copied: a block of ``bash`` or ``python``
is a command, and each command is run in a scratch copy of ``examples/`` (the folder a fresh
clone has), with the installed ``trainbridge`` and this interpreter first on ``PATH``. A
``text`` block marked ``<!-- output -->`` right after a command is its expected output: each of
its lines (a line ``...`` skips any number) must appear, in order, in what the command prints.

Nothing can be added untested by accident: a fence without a known language fails, a command
runs unless it is marked, and the only marks are ``slow`` (run where the slow tests run),
``quickstart`` and ``ci`` (the two Quick-start lines, checked against what CI runs, ``.ci/run``),
and, on a ``toml`` block, ``scenario`` (a whole scenario: it must load). Every ``toml`` block
must parse.
A README command that is the command list of an example (``cd examples/NAME && ...``) must be
that example's own, which ``tests/test_examples.py`` runs.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
COMMAND_LANGUAGES = {"bash", "python"}
OTHER_LANGUAGES = {"text", "toml", "json"}
MARKS = {"slow", "quickstart", "ci", "scenario"}  # <!-- snippet: MARK -->
QUICKSTART = "python -m pip install . && trainbridge study paper --quick --out results/quick"
CI_TEST = 'python -m pip install ".[test]" && python -m pytest -q'
TIMEOUT = 600  # s for one block


@dataclass(frozen=True)
class Block:
    """One fenced block of a Markdown file.

    Attributes
    ----------
    path : Path
        The Markdown file.
    line : int
        Line number of the opening fence (1-based).
    language : str
        The fence's language (``{directive}`` fences: the directive's name with its braces).
    text : str
        The block's content.
    mark : str
        ``<!-- snippet: MARK -->`` on the line before the fence, else ``""``.
    output : str | None
        The expected output: the ``<!-- output -->`` text block that follows it, if any.
    """

    path: Path
    line: int
    language: str
    text: str
    mark: str = ""
    output: str | None = None

    @property
    def name(self) -> str:
        """``file:line`` for messages and test ids."""
        path = self.path.relative_to(ROOT) if self.path.is_relative_to(ROOT) else self.path
        return f"{path}:{self.line}"


FENCE = re.compile(r"^(`{3,}|:{3,})(.*)$")
MARK = re.compile(r"^<!--\s*(snippet:\s*(\S+)|output)\s*-->\s*$")


def _language(info: str) -> str:
    """The language of a fence's info string (``{code-block} bash`` is ``bash``)."""
    words = info.split()
    if not words:
        return ""
    if words[0] in ("{code-block}", "{code}", "{sourcecode}") and len(words) > 1:
        return words[1]
    return words[0]


def _raw_blocks(path: Path) -> list[tuple[int, str, str, str | None]]:
    """``(line, language, text, marker)`` of every top-level fence of ``path``."""
    lines = path.read_text(encoding="utf-8").splitlines()
    out, i = [], 0
    while i < len(lines):
        match = FENCE.match(lines[i].strip()) if lines[i].startswith(("`", ":")) else None
        if not match:
            i += 1
            continue
        fence, info = match.group(1), match.group(2).strip()
        prev = next((lines[k].strip() for k in range(i - 1, -1, -1) if lines[k].strip()), "")
        marker = MARK.match(prev)
        j = i + 1
        while j < len(lines) and lines[j].rstrip() != fence:
            j += 1
        out.append((i + 1, _language(info), "\n".join(lines[i + 1:j]), marker.group(1) if marker else None))
        i = j + 1
    return out


def blocks(path: Path) -> list[Block]:
    """The fenced blocks of ``path``, each output block attached to the command before it."""
    found: list[Block] = []
    for line, language, text, marker in _raw_blocks(path):
        if marker == "output":
            assert language == "text", f"{path}:{line}: an output block must be a text block"
            assert found and found[-1].language in COMMAND_LANGUAGES and found[-1].output is None, \
                f"{path}:{line}: an output block must follow a command block"
            last = found.pop()
            found.append(Block(last.path, last.line, last.language, last.text, last.mark, text))
            continue
        mark = marker.split(":", 1)[1].strip() if marker else ""
        found.append(Block(path, line, language, text, mark))
    return found


def commands(paths: list[Path]) -> list[Block]:
    """The command blocks of ``paths``."""
    return [b for p in paths for b in blocks(p) if b.language in COMMAND_LANGUAGES]


def _matches(got: str, want: str) -> bool:
    """``got`` is ``want``, where a ``...`` inside ``want`` stands for any text."""
    if "..." not in want:
        return got == want
    return re.fullmatch(".*".join(re.escape(part) for part in want.split("...")), got) is not None


def expect_lines(output: str, expected: str, name: str) -> None:
    """Each line of ``expected`` appears in ``output`` in that order (whitespace runs count as
    one space; a line ``...`` skips any number of lines, ``...`` inside a line any text)."""
    got = [" ".join(line.split()) for line in output.splitlines()]
    k = 0
    for want in (" ".join(line.split()) for line in expected.splitlines()):
        if not want or want == "...":
            continue
        while k < len(got) and not _matches(got[k], want):
            k += 1
        assert k < len(got), f"{name}: expected the line\n  {want}\nin order in the output:\n{output}"
        k += 1


def workspace(tmp: Path) -> Path:
    """A scratch copy of ``examples/`` as a fresh clone has it (no builds, no results)."""
    ignore = shutil.ignore_patterns("results", "build", "fmus", "__pycache__", "*.fmu")
    shutil.copytree(ROOT / "examples", tmp / "examples", ignore=ignore)
    return tmp


def run_block(block: Block, cwd: Path) -> str:
    """Run a command block in ``cwd``; its stdout. Fails with the block's name and output."""
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
               OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    if block.language == "bash":
        argv = ["bash", "-euo", "pipefail", "-c", block.text]
    else:
        script = cwd / f"snippet_{block.line}.py"
        script.write_text(block.text)
        argv = [sys.executable, str(script)]
    run = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=TIMEOUT,
                         stdin=subprocess.DEVNULL)
    assert run.returncode == 0, f"{block.name} exited {run.returncode}:\n{run.stdout}\n{run.stderr}"
    if block.output is not None:
        expect_lines(run.stdout, block.output, block.name)
    return run.stdout


def check_fences(path: Path) -> None:
    """Every fence of ``path`` has a known language and every mark is a known one."""
    for b in blocks(path):
        known = b.language in COMMAND_LANGUAGES | OTHER_LANGUAGES or b.language.startswith("{")
        assert known, f"{b.name}: fence language {b.language!r} is not one of " \
                      f"{sorted(COMMAND_LANGUAGES | OTHER_LANGUAGES)} or a MyST directive"
        assert not b.mark or b.mark in MARKS, f"{b.name}: unknown mark {b.mark!r}, expected one of {sorted(MARKS)}"
        if b.mark == "scenario":
            assert b.language == "toml", f"{b.name}: the mark scenario belongs to a toml block"
        else:
            assert not b.mark or b.language in COMMAND_LANGUAGES, f"{b.name}: a mark belongs to a command"


EXAMPLE_CD = re.compile(r"^cd (examples/[\w-]+) && (.+)$", re.S)


def example_command(block: Block) -> tuple[str, str] | None:
    """``(folder, commands)`` of a ``cd examples/NAME && ...`` block, else None."""
    match = EXAMPLE_CD.match(block.text.strip())
    return (match.group(1), match.group(2).strip()) if match else None


# ------------------------------------------------------------------------------------ tests
README = ROOT / "README.md"
GUIDE = sorted((ROOT / "docs" / "user_guide").glob("*.md"))
DOCS = sorted((ROOT / "docs").rglob("*.md"))
EXAMPLE_READMES = sorted((ROOT / "examples").glob("*/README.md"))


def test_readme_is_short():
    assert len(README.read_text().splitlines()) <= 250


@pytest.mark.parametrize("path", [README, *DOCS, *EXAMPLE_READMES], ids=lambda p: str(p.relative_to(ROOT)))
def test_every_fence_is_known(path):
    check_fences(path)


@pytest.mark.parametrize("path", [README, *DOCS, *EXAMPLE_READMES], ids=lambda p: str(p.relative_to(ROOT)))
def test_every_toml_block_parses(path):
    """A scenario fragment that is not TOML would fail in the user's file."""
    import tomllib

    for b in blocks(path):
        if b.language == "toml":
            try:
                tomllib.loads(b.text)
            except tomllib.TOMLDecodeError as error:
                pytest.fail(f"{b.name}: not TOML: {error}")


SCENARIOS = [b for p in [README, *DOCS] for b in blocks(p) if b.mark == "scenario"]


def test_the_scenario_reference_is_marked():
    assert {b.path.name for b in SCENARIOS} >= {"scenario.md", "bridges.md"}


@pytest.mark.parametrize("block", SCENARIOS, ids=lambda b: b.name)
def test_scenario_block_is_a_scenario(block, tmp_path):
    """A block marked as a whole scenario loads and its bridge stands (``trainbridge modes``)."""
    (tmp_path / "scenario.toml").write_text(block.text)
    run_block(Block(block.path, block.line, "bash", "trainbridge modes scenario.toml --count 1"), tmp_path)


def test_quickstart_is_what_ci_runs():
    """The two Quick-start lines: the README's are the study line and the test line CI runs,
    and wherever else they are marked they are those lines."""
    marked = {b.mark: b.text.strip() for b in blocks(README) if b.mark in ("quickstart", "ci")}
    assert marked == {"quickstart": QUICKSTART, "ci": CI_TEST}
    assert CI_TEST in (ROOT / ".ci" / "run").read_text().splitlines()
    for b in commands([*GUIDE, *DOCS]):
        assert b.mark != "quickstart" or b.text.strip() == QUICKSTART, b.name
        assert b.mark != "ci" or b.text.strip() == CI_TEST, b.name


def _own_blocks() -> list[Block]:
    """The commands this file runs itself: not the Quick-start lines, not an example's list."""
    out = []
    for b in commands([README, *GUIDE]):
        if b.mark in ("quickstart", "ci") or example_command(b):
            continue
        out.append(b)
    return out


def _param(b: Block):
    marks = [pytest.mark.slow] if b.mark == "slow" else []
    return pytest.param(b, id=b.name, marks=marks)


@pytest.mark.parametrize("block", [_param(b) for b in _own_blocks()])
def test_command_runs_as_written(block, tmp_path):
    run_block(block, workspace(tmp_path))


@pytest.mark.parametrize("block", [b for b in commands([README, *GUIDE]) if example_command(b)], ids=lambda b: b.name)
def test_readme_example_is_the_examples_own(block):
    """A README command list of an example is a block of that example's README, with the same
    expected output, so ``tests/test_examples.py`` runs it."""
    folder, text = example_command(block)
    theirs = {b.text.strip(): b.output for b in commands([ROOT / folder / "README.md"])}
    assert text in theirs, f"{block.name}: {folder}/README.md has no block\n{text}"
    if block.output is not None:
        assert theirs[text] is not None and block.output.strip() in theirs[text].strip(), \
            f"{block.name}: the expected output is not the one of {folder}/README.md"


@pytest.mark.slow
def test_quickstart_study_runs(tmp_path):
    """The Quick-start study after its install (the install is CI's own ``pip install``)."""
    command = QUICKSTART.split(" && ", 1)[1]
    run_block(Block(README, 0, "bash", command), workspace(tmp_path))
    assert (tmp_path / "results" / "quick" / "report.html").is_file()


def test_expect_lines_fails_on_a_missing_line():
    expect_lines("a\nb  c\nd 1.5 s e\n", "a\n...\nb c\nd ... e\n", "x")
    with pytest.raises(AssertionError):
        expect_lines("a\nb\n", "b\na\n", "x")  # out of order
    with pytest.raises(AssertionError):
        expect_lines("a\n", "a\nz\n", "x")
    with pytest.raises(AssertionError):
        expect_lines("d 1.5 s f\n", "d ... e\n", "x")


def test_an_untagged_bare_fence_is_refused(tmp_path):
    page = tmp_path / "p.md"
    page.write_text("text\n\n```\ntrainbridge run x\n```\n")
    with pytest.raises(AssertionError, match="fence language"):
        check_fences(page)


def test_an_output_block_is_attached_to_its_command(tmp_path):
    page = tmp_path / "p.md"
    page.write_text("```bash\necho hi\n```\n\n<!-- output -->\n```text\nhi\n```\n\n"
                    "<!-- snippet: slow -->\n```python\nprint(1)\n```\n")
    found = blocks(page)
    assert [(b.language, b.mark, b.output) for b in found] == [("bash", "", "hi"), ("python", "slow", None)]
    assert run_block(found[0], tmp_path) == "hi\n"
