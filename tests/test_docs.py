"""The documentation is tested: every code block of README.md and docs/*.md runs, or says why not.

Blocks are found at collection time in README.md and every ``docs/*.md``, so a new page or a new
block is tested without touching this file. What runs, and how its output is checked:

* a ```` ```python ```` block runs in a fresh interpreter. A comment on a line whose statement
  prints is that statement's expected output (``print(x)  # 77.46 pc``; after the output, the
  comment may go on with an explanation starting with ``,`` ``;`` ``:`` ``(`` or `` -``). If the
  next code block is an untyped (or ``text``/``output``) block with only prose in between, it is
  the expected output of the whole block.
* a shell block (untyped, ``console``, ``shell``, ``sh`` or ``bash``) whose lines start with
  ``$ `` is a session: each ``$ `` command (continued by a trailing ``\\``) runs in bash, and the
  lines up to the next ``$ `` are its expected stdout and stderr together. A command shown with no
  output must exit with status 0.
* every other block (usage synopses, JSON excerpts, commands on files the reader has to bring)
  must carry a marker on the line before it, ``<!-- skip-test: why -->``; the run lists these.
  ``<!-- slow-test: why -->`` says that a block takes long (every block runs under the ``slow``
  mark, as each starts a fresh interpreter).

Expected output is compared doctest-style: whitespace runs are equal (and may be added around
``{ } [ ] , :``, so that JSON condensed in the docs matches JSON printed one key a line), ``...``
matches anything (also several lines), and numbers are compared as numbers: integers exactly, other numbers to
1e-3 relative or to half a unit of their last printed digit, whichever is looser.

The blocks of one page run in order in one working directory, in which ``fixtures`` is the
fixture directory (conftest ``fixtures_dir``): the docs use ``fixtures/...`` paths, which work
from the root of a checkout. ``snapcheck`` and ``python`` are this interpreter with this
checkout first on ``PYTHONPATH``.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import textwrap
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from snapcheck_testing import DOC_BLOCKS_NOT_RUN

REPOSITORY = Path(__file__).resolve().parents[1]
PAGES = [REPOSITORY / "README.md"] + sorted((REPOSITORY / "docs").glob("*.md"))
SHELL_LANGUAGES = {"", "console", "shell", "sh", "bash"}
OUTPUT_LANGUAGES = {"", "text", "output"}
PYTHON_LANGUAGES = {"python", "py"}
MARKER = re.compile(r"^\s*<!--\s*(skip-test|slow-test)\s*:\s*(.*?)\s*-->\s*$")
FENCE = re.compile(r"^(\s*)(`{3,}|~{3,})\s*([\w+-]*)\s*$")
TIMEOUT_S = 900


@dataclass
class Block:
    page: Path
    line: int                      # 1-based line of the opening fence
    language: str
    text: str
    marker: tuple[str, str] | None = None
    prose_before: str = ""
    output: Block | None = None    # the expected-output block of a python block
    is_output: bool = False
    problems: list[str] = field(default_factory=list)

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(REPOSITORY)}:{self.line}"

    @property
    def kind(self) -> str:
        if self.is_output:
            return "output"
        if self.marker and self.marker[0] == "skip-test":
            return "skipped"
        if self.language in PYTHON_LANGUAGES:
            return "python"
        if self.language in SHELL_LANGUAGES and any(l.startswith("$ ") for l in self.text.splitlines()):
            return "shell"
        return "unmarked"


def parse_page(page: Path) -> list[Block]:
    """The fenced code blocks of a Markdown page, with their markers and output blocks."""
    lines = page.read_text().splitlines()
    blocks: list[Block] = []
    i, prose_start = 0, 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, fence, language = m.group(1), m.group(2), m.group(3).lower()
        start = i
        body = []
        i += 1
        while i < len(lines) and not (lines[i].strip() == fence and lines[i].startswith(indent)):
            body.append(lines[i][len(indent):] if lines[i].startswith(indent) else lines[i].lstrip())
            i += 1
        block = Block(page, start + 1, language, "\n".join(body) + "\n", prose_before="\n".join(lines[prose_start:start]))
        j = start - 1
        while j >= 0 and not lines[j].strip():
            j -= 1
        if j >= 0 and (mm := MARKER.match(lines[j])):
            block.marker = (mm.group(1), mm.group(2))
            if not block.marker[1]:
                block.problems.append(f"{block.where}: {block.marker[0]} marker without a reason")
        blocks.append(block)
        i += 1
        prose_start = i
    for previous, block in zip(blocks, blocks[1:], strict=False):
        if (previous.kind == "python" and block.language in OUTPUT_LANGUAGES and block.marker is None
                and not any(l.startswith("$ ") for l in block.text.splitlines())
                and not re.search(r"^\s*#", block.prose_before, re.M)):
            previous.output = block
            block.is_output = True
    return blocks


BLOCKS = [block for page in PAGES for block in parse_page(page)]


# --- doctest-style comparison --------------------------------------------------------------------

NUMBER = r"[-+]?(?:\d{1,3}(?:,\d{3})+(?![\d])|\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?"
TOKENS = re.compile(rf"(?P<ellipsis>\.\.\.)|(?P<number>(?<![\w.]){NUMBER})|(?P<space>\s+)|(?P<text>.)", re.S)


def _value(text: str) -> float:
    return float(text.replace(",", ""))


def _tolerance(expected: str) -> float:
    mantissa, _, exponent = expected.replace(",", "").lower().partition("e")
    if "." not in mantissa and not exponent:
        return 0.5                                   # an integer: exact
    decimals = len(mantissa.partition(".")[2])
    half_unit = 0.5 * 10.0 ** (-decimals + (int(exponent) if exponent else 0))
    return max(1e-3 * abs(_value(expected)), half_unit)


def _segment_pattern(tokens) -> tuple[str, list]:
    """The regex of a run of expected tokens without ``...``, and the numbers it holds."""
    pattern, numbers = [], []
    for token in tokens:
        kind = token.lastgroup
        if kind == "number":
            pattern.append(f"({NUMBER})")
            numbers.append(token.group())
        elif kind == "space":
            if not (pattern and pattern[-1].endswith(r"\s*")):  # "\s*\s+" would backtrack without end
                pattern.append(r"\s+")
        elif token.group() in "{}[],:":
            if pattern and pattern[-1] == r"\s+":
                pattern.pop()
            pattern.append(rf"\s*{re.escape(token.group())}\s*")   # JSON condensed or one key a line
        else:
            pattern.append(re.escape(token.group()))
    return "".join(pattern), numbers


def _segments(expected: str) -> list:
    """``expected`` cut at each ``...``: a list of (regex, numbers) pieces."""
    pieces, current = [], []
    for token in TOKENS.finditer(expected.strip()):
        if token.lastgroup == "ellipsis":
            pieces.append(_segment_pattern(current))
            current = []
        else:
            current.append(token)
    pieces.append(_segment_pattern(current))
    return pieces


def _match_pieces(pieces, actual: str):
    """The numbers ``actual`` holds where the pieces expect them, or None when it does not match.

    As doctest's ELLIPSIS: the first piece must match at the start, the last at the end, and each
    piece in between at its leftmost place after the previous one. Matching piece by piece keeps the
    time linear in the number of pieces (one regex with a ``.*?`` per ``...`` backtracks
    exponentially when the output differs).
    """
    if len(pieces) == 1:
        match = re.fullmatch(pieces[0][0], actual, re.S)
        return None if match is None else list(match.groups())
    (first, _), (last, _) = pieces[0], pieces[-1]
    head = re.match(first, actual, re.S)
    if head is None:
        return None
    found, position = list(head.groups()), head.end()
    for regex, _ in pieces[1:-1]:
        match = re.compile(regex, re.S).search(actual, position)
        if match is None:
            return None
        found += match.groups()
        position = match.end()
    for start in range(position, len(actual) + 1):  # the last piece: the leftmost place that ends the text
        tail = re.compile(last, re.S).fullmatch(actual, start)
        if tail is not None:
            return found + list(tail.groups())
    return None


def output_mismatch(expected: str, actual: str) -> str | None:
    """None when ``actual`` matches ``expected`` doctest-style, else what differs."""
    pieces = _segments(expected)
    numbers = [n for _, piece_numbers in pieces for n in piece_numbers]
    got_numbers = _match_pieces(pieces, actual.strip())
    if got_numbers is None:
        return f"expected (doctest-style):\n{expected.strip()}\n--- got:\n{actual.strip()}"
    for want, got in zip(numbers, got_numbers, strict=True):
        if abs(_value(got) - _value(want)) > _tolerance(want):
            return f"number {got} where the docs show {want}\n--- got:\n{actual.strip()}"
    return None


def comment_mismatch(comment: str, actual: str) -> str | None:
    """A ``# comment`` is the output, optionally followed by an explanation after , ; : ( or -."""
    if output_mismatch(comment, actual) is None:
        return None
    for cut in re.finditer(r"[,;:]\s|\s\(|\s-+\s", comment):
        if output_mismatch(comment[:cut.start()], actual) is None:
            return None
    return f"the comment says {comment!r}, the statement printed {actual.strip()!r}"


# --- running ---------------------------------------------------------------------------------------

RUNNER = r'''
import ast, contextlib, io, json, sys, tokenize
source = open(sys.argv[1]).read()
comments = {t.start[0]: t.string[1:].strip() for t in tokenize.generate_tokens(io.StringIO(source).readline)
            if t.type == tokenize.COMMENT}
namespace = {"__name__": "__main__"}
records = []
for statement in ast.parse(source).body:
    buffer = io.StringIO()
    code = compile(ast.Module([statement], []), "<doc block>", "exec")
    try:
        with contextlib.redirect_stdout(buffer):
            exec(code, namespace)
    finally:
        sys.stdout.write(buffer.getvalue())
        line = next((n for n in range(statement.end_lineno, statement.lineno - 1, -1) if n in comments), None)
        records.append({"line": statement.lineno, "output": buffer.getvalue(),
                        "comment": comments.get(line) if line else None})
        with open(sys.argv[2], "w") as fh:
            json.dump(records, fh)
'''


@pytest.fixture(scope="session")
def doc_environment(tmp_path_factory, fixtures_dir):
    """PATH with ``snapcheck`` and ``python`` shims for this interpreter and checkout."""
    bin_dir = tmp_path_factory.mktemp("doc_bin")
    shims = {"snapcheck": f'exec "{sys.executable}" -c "import sys; from snapcheck.cli import main; sys.exit(main())" "$@"',
             "python": f'exec "{sys.executable}" "$@"', "python3": f'exec "{sys.executable}" "$@"'}
    for name, line in shims.items():
        shim = bin_dir / name
        shim.write_text(f"#!/bin/sh\n{line}\n")
        shim.chmod(0o755)
    env = dict(os.environ)
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = os.pathsep.join([str(REPOSITORY)] + [p for p in [env.get("PYTHONPATH")] if p])
    env.update(PYTHONUNBUFFERED="1", MPLBACKEND="Agg", COLUMNS="100")
    return env


_WORKDIRS: dict[Path, Path] = {}


@pytest.fixture
def workdir(block, tmp_path_factory, fixtures_dir):
    """One working directory per page (its blocks run in order), with ``fixtures`` in it."""
    if block.page not in _WORKDIRS:
        path = tmp_path_factory.mktemp(f"doc_{block.page.stem}")
        (path / "fixtures").symlink_to(fixtures_dir.resolve(), target_is_directory=True)
        _WORKDIRS[block.page] = path
    return _WORKDIRS[block.page]


def run_python(block: Block, cwd: Path, env: dict) -> None:
    source = cwd / f"_block_{block.line}.py"
    source.write_text(block.text)
    records_path = cwd / f"_block_{block.line}.json"
    records_path.unlink(missing_ok=True)
    done = subprocess.run([sys.executable, "-c", RUNNER, str(source), str(records_path)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT_S)
    assert done.returncode == 0, f"{block.where}: the block raised\n{done.stderr[-3000:]}"
    records = json.loads(records_path.read_text())
    problems = []
    for record in records:
        if record["comment"] and record["output"].strip():
            why = comment_mismatch(record["comment"], record["output"])
            if why:
                problems.append(f"{block.where} (block line {record['line']}): {why}")
    if block.output is not None:
        why = output_mismatch(block.output.text, done.stdout)
        if why:
            problems.append(f"{block.where}: output differs from the block at {block.output.where}:\n{why}")
    assert not problems, "\n\n".join(problems)


def shell_commands(text: str) -> list[tuple[str, str]]:
    """(command, expected output) pairs of a ``$ `` session."""
    sessions, lines = [], text.splitlines()
    i = 0
    while i < len(lines):
        if not lines[i].startswith("$ "):
            i += 1
            continue
        command = [lines[i][2:]]
        while command[-1].rstrip().endswith("\\") and i + 1 < len(lines):
            i += 1
            command.append(lines[i])
        i += 1
        output = []
        while i < len(lines) and not lines[i].startswith("$ "):
            output.append(lines[i])
            i += 1
        sessions.append(("\n".join(command), "\n".join(output)))
    return sessions


def run_shell(block: Block, cwd: Path, env: dict) -> None:
    problems = []
    for command, expected in shell_commands(block.text):
        done = subprocess.run(["bash", "-c", command], cwd=cwd, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True, timeout=TIMEOUT_S)
        if expected.strip():
            why = output_mismatch(expected, done.stdout)
            if why:
                problems.append(f"{block.where}: $ {command}\n{why}")
        elif done.returncode != 0:
            problems.append(f"{block.where}: $ {command}\nexit status {done.returncode}:\n{done.stdout[-3000:]}")
    assert not problems, "\n\n".join(problems)


def _param(block: Block):
    # every block starts a fresh interpreter (imports, numba start-up) and most run an audit: all
    # are slow; the harness's own tests below stay in the fast loop
    return pytest.param(block, id=f"{block.where}-{block.kind}", marks=[pytest.mark.slow])


RUNNABLE = [block for block in BLOCKS if block.kind in ("python", "shell")]


@pytest.mark.parametrize("block", [_param(b) for b in RUNNABLE])
def test_doc_block_runs_and_prints_what_the_docs_show(block, workdir, doc_environment):
    if block.kind == "python":
        run_python(block, workdir, doc_environment)
    else:
        run_shell(block, workdir, doc_environment)


def test_every_block_is_run_or_marked_with_a_reason(request):
    problems = [p for block in BLOCKS for p in block.problems]
    problems += [f"{b.where}: a ```{b.language} block that does not run: mark it <!-- skip-test: why --> "
                 "(or make it a $ session / a python block)" for b in BLOCKS if b.kind == "unmarked"]
    skipped = [f"{b.where}: {b.marker[1]}" for b in BLOCKS if b.kind == "skipped"]
    request.config.stash[DOC_BLOCKS_NOT_RUN] = skipped
    assert not problems, "\n".join(problems)
    assert RUNNABLE, "no documentation block runs"


def test_every_marker_belongs_to_a_block():
    stray = []
    for page in PAGES:
        lines = page.read_text().splitlines()
        for n, line in enumerate(lines):
            if MARKER.match(line):
                nxt = next((l for l in lines[n + 1:] if l.strip()), "")
                if not FENCE.match(nxt):
                    stray.append(f"{page.relative_to(REPOSITORY)}:{n + 1}")
    assert not stray, f"markers not followed by a code block: {stray}"


# --- the comparison itself ---------------------------------------------------------------------------

@pytest.mark.parametrize("expected, actual", [
    ("77.45965501578388 pc", "77.4596550157839 pc"),
    ("median 1.416, max 173.7", "median 1.416, max 173.7"),
    ("2.17e9 Msun", "2.1659e9 Msun"),               # half a unit of the last printed digit
    ("gas 32,768", "gas 32,768"),
    ("a ... z", "a b\nc z"),
    ("x  =   1.0", "x = 1.0004"),
    ('{"a": {"b": 1, ...}, "c": [...]}', '{\n  "a": {\n    "b": 1,\n    "d": {}\n  },\n  "c": [\n    2\n  ]\n}'),
])
def test_comparison_accepts(expected, actual):
    assert output_mismatch(expected, actual) is None


@pytest.mark.parametrize("expected, actual", [
    ("median 1.416", "median 1.420"),
    ("22871 particles", "22870 particles"),          # integers are exact
    ("2.17e9 Msun", "2.18e9 Msun"),
    ("h_min 77.46 pc", "h_min 77.46 kpc"),
    ("a ... z", "a b y"),
])
def test_comparison_refuses(expected, actual):
    assert output_mismatch(expected, actual) is not None


def test_comment_may_carry_an_explanation_after_the_output():
    assert comment_mismatch("77.45965501578388 pc, from SPH:h_min_ratio", "77.45965501578388 pc\n") is None
    assert comment_mismatch("12.1 cm**(-3): n_H,hmin (eq. 8)", "12.102784537494044 cm**(-3)\n") is None
    assert comment_mismatch("12.2 cm**(-3): n_H,hmin (eq. 8)", "12.102784537494044 cm**(-3)\n") is not None


def test_parser_finds_markers_sessions_and_output_blocks(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(textwrap.dedent("""\
        ```python
        print(1)
        ```

        Output:

        ```
        1
        ```

        <!-- skip-test: a synopsis -->
        ```
        snapcheck info SNAP
        ```

          ```console
          $ snapcheck info x \\
              --json -
          {}
          $ echo hi
          ```
        """))
    python, output, synopsis, shell = parse_page(page)
    assert python.kind == "python" and python.output is output and output.kind == "output"
    assert synopsis.kind == "skipped" and synopsis.marker == ("skip-test", "a synopsis")
    assert shell.kind == "shell"
    assert shell_commands(shell.text) == [("snapcheck info x \\\n    --json -", "{}"), ("echo hi", "")]
    assert math.isclose(_tolerance("2.17e9"), 0.005e9)


def test_ci_runs_exactly_the_readme_set_up_commands():
    """.ci/run is the README's set-up block, line for line (after its shell preamble)."""
    lines = (REPOSITORY / "README.md").read_text().splitlines()
    heading = lines.index("## Set up") + 1
    set_up = next(b for b in parse_page(REPOSITORY / "README.md") if b.line > heading)
    commands = [line for line in set_up.text.splitlines() if line.strip()]
    ci = [line for line in (REPOSITORY / ".ci" / "run").read_text().splitlines()
          if line.strip() and not line.startswith("#")]
    preamble = ["set -euo pipefail", 'cd "$(dirname "$0")/.."']
    assert ci == preamble + commands
    # two commands: one installs and runs the main job, one (with the browser it needs) runs every test
    assert len(commands) == 2
    assert commands[0].startswith('pip install -e ".[test]"') and "snapcheck demo" in commands[0]
    assert "chromium" in commands[1] and commands[1].endswith("&& python -m pytest --require-fixtures")
