"""Every code block of README.md and docs/*.md runs as written, as a new user would run it.

Each file's fenced ``bash``, ``python`` and ``toml`` blocks run in order in a fresh temporary
folder:

* ``python`` blocks: one Python session per file (a fresh interpreter, JAX's configuration
  untouched), the blocks executed one after the other in one namespace, as a reader typing
  them into one session would;
* ``bash`` blocks: each a ``bash -e`` script, ``.venv/bin`` (this interpreter's environment,
  linked as ``.venv`` in the folder) first on ``PATH``.  The two set-up commands at the top of
  the README (``python3 -m venv .venv && .venv/bin/pip install ...``) are not re-run: their
  install step is checked against ``pyproject.toml`` and ``.ci/run`` instead
  (``test_setup_commands_match_the_project``), the rest of the line runs (``pdjax sen``),
  except the test suite itself (``.venv/bin/pytest``);
* ``toml`` blocks: decks.  One the text before it says to save (``save this deck as
  `NAME.toml` ``) is written to that file; every one must parse.

Illustrations are not run, and say so visibly: a ``console`` or ``text`` fence, or a block with
a comment line ``# not run: <reason>``.  A shell block with a comment line ``# slow: <reason>``
(minutes even when capped) runs alone, in a folder of its own, under ``pytest -m slow``.

Runs are short: ``PDJAX_T_END_MAX`` (s) caps the end time of every run (``simulate``,
``observe``, ``identify``, the command line).  The Python sessions keep JAX's compiled
programs in the command line's cache folder (``JAX_COMPILATION_CACHE_DIR``; ``PDJAX_CACHE=off``
turns it off), so a second run of this test skips XLA's compilation as ``pdjax`` does.  Each
block's wall time is printed.
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
RUN = ("bash", "python", "toml")
ILLUSTRATION = ("console", "text")
NOT_RUN = re.compile(r"^#\s*not run:\s*(\S.*)$", re.M)
SLOW = re.compile(r"^#\s*slow:\s*(\S.*)$", re.M)
#: The end-time cap of every run (s): one save of the README's 10 us runs.
T_END_MAX = "1e-5"
BLOCK_TIMEOUT = 600
SETUP = re.compile(r"^python3 -m venv \.venv && \.venv/bin/pip install (?P<target>.+?)(?: && (?P<rest>.+))?$")
SAVE_AS = re.compile(r"[Ss]ave (?:this|it|the deck)\b[^`]*?\bas `([\w./-]+\.toml)`")
CLAIMED = re.compile(r"\b([\w/-]+\.(?:h5|xdmf|png|json))((?:/\.\w+)*)")


@dataclass
class Block:
    doc: Path
    line: int        # line of the opening fence, 1-based
    lang: str
    code: str
    before: str      # the text between the previous block and this one

    @property
    def where(self) -> str:
        doc = self.doc.relative_to(ROOT) if self.doc.is_relative_to(ROOT) else self.doc.name
        return f"{doc}:{self.line}"

    @property
    def skip_reason(self) -> str | None:
        if self.lang in ILLUSTRATION:
            return f"```{self.lang} (an illustration)"
        m = NOT_RUN.search(self.code)
        return f"# not run: {m.group(1)}" if m else None

    @property
    def slow(self) -> str | None:
        m = SLOW.search(self.code)
        return f"# slow: {m.group(1)}" if m else None


def blocks(doc: Path) -> list[Block]:
    """The fenced blocks of a Markdown file, in order."""
    out, lines, i, prose = [], doc.read_text().splitlines(), 0, []
    while i < len(lines):
        m = re.match(r"^```(\S*)", lines[i])
        if not m:
            prose.append(lines[i])
            i += 1
            continue
        start, body = i, []
        i += 1
        while i < len(lines) and not lines[i].startswith("```"):
            body.append(lines[i])
            i += 1
        assert i < len(lines), f"{doc.name}:{start + 1}: unclosed code fence"
        out.append(Block(doc, start + 1, m.group(1).lower(), "\n".join(body) + "\n", "\n".join(prose)))
        prose = []
        i += 1
    return out


def commands(code: str) -> list[str]:
    """The command lines of a shell block (continuations joined, comment lines dropped)."""
    out, pending = [], ""
    for raw in code.splitlines():
        line = pending + raw
        if line.endswith("\\"):
            pending = line[:-1] + " "
            continue
        pending = ""
        if line.strip() and not line.lstrip().startswith("#"):
            out.append(line.strip())
    return out


def strip_comment(command: str) -> str:
    return re.sub(r"\s+#.*$", "", command)


def claimed_files(code: str) -> list[str]:
    """Files a shell block's comments say it writes (``writes a.h5, a.png``, ``k.h5/.xdmf``)."""
    files = []
    for comment in re.findall(r"#([^\n]*\bwrit\w*[^\n]*)", code):
        for name, more in CLAIMED.findall(comment):
            files.append(name)
            stem = name.rsplit(".", 1)[0]
            files += [stem + ext for ext in more.split("/")[1:]]
    return files


def python_environment() -> Path:
    """The environment of this interpreter (``.venv`` in the README's commands)."""
    return Path(sys.prefix)


def environment() -> dict:
    from pdjax.compilation_cache import cache_dir

    # as a user's shell: the command line's cache on (conftest turns it off for in-process tests)
    env = {k: v for k, v in os.environ.items()
           if not k.startswith("JAX_") and k not in ("PDJAX_T_END_MAX", "PDJAX_CACHE")}
    env["PATH"] = f"{python_environment() / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["PDJAX_T_END_MAX"] = T_END_MAX
    env["MPLBACKEND"] = "Agg"
    env["PYTHONUNBUFFERED"] = "1"
    env["JAX_COMPILATION_CACHE_DIR"] = cache_dir()
    env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    env["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"] = "0"
    return env


WORKER = r"""
import os, sys, traceback
namespace = {"__name__": "__main__"}
for line in sys.stdin:
    path, name = line.rstrip("\n").split("\t")
    try:
        with open(path) as f:
            exec(compile(f.read(), name, "exec"), namespace)
        status = "ok"
    except BaseException:
        status = traceback.format_exc()
    sys.stdout.flush()
    sys.stderr.flush()
    with open(path + ".tmp", "w") as f:
        f.write(status)
    os.replace(path + ".tmp", path + ".done")
"""


class Session:
    """One Python session of a file's python blocks, started at the first one."""

    def __init__(self, folder: Path, env: dict):
        self.folder, self.env, self.proc, self.n = folder, env, None, 0
        self.log_path = folder.parent / f"{folder.name}-python.log"

    def run(self, block: Block) -> None:
        if self.proc is None:
            self.log = open(self.log_path, "w")
            self.proc = subprocess.Popen([sys.executable, "-c", WORKER], stdin=subprocess.PIPE,
                                         stdout=self.log, stderr=subprocess.STDOUT, cwd=self.folder,
                                         env=self.env, text=True)
        self.n += 1
        path = self.folder.parent / f"{self.folder.name}-block{self.n}.py"
        # blank lines keep the traceback's line numbers those of the Markdown file
        path.write_text("\n" * block.line + block.code)
        self.proc.stdin.write(f"{path}\t{block.doc.name}\n")
        self.proc.stdin.flush()
        done, deadline = Path(str(path) + ".done"), time.monotonic() + BLOCK_TIMEOUT
        while not done.exists():
            if self.proc.poll() is not None:
                pytest.fail(f"{block.where}: the Python session ended (rc {self.proc.returncode})\n{self.tail()}")
            if time.monotonic() > deadline:
                pytest.fail(f"{block.where}: still running after {BLOCK_TIMEOUT} s\n{self.tail()}")
            time.sleep(0.05)
        status = done.read_text()
        if status != "ok":
            pytest.fail(f"{block.where}: the python block fails as written:\n{status}\n{self.tail()}")

    def tail(self, n: int = 4000) -> str:
        self.log.flush()
        return self.log_path.read_text()[-n:]

    def close(self) -> None:
        if self.proc is not None:
            self.proc.stdin.close()
            try:
                self.proc.wait(60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
            self.log.close()


def shell_script(block: Block) -> str:
    lines = []
    for command in commands(block.code):
        m = SETUP.match(strip_comment(command))
        if m:  # a set-up command: checked against pyproject and .ci/run, its remainder runs
            rest = [part for part in (m.group("rest") or "").split(" && ") if part]
            lines += [part for part in rest if part.split()[0] != ".venv/bin/pytest"]
        else:
            lines.append(command)
    return "set -eo pipefail\n" + "\n".join(lines) + "\n"


def run_shell(block: Block, folder: Path, env: dict) -> None:
    script = shell_script(block)
    try:
        p = subprocess.run(["bash", "-c", script], cwd=folder, env=env, capture_output=True, text=True,
                           timeout=BLOCK_TIMEOUT)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{block.where}: still running after {BLOCK_TIMEOUT} s:\n{script}")
    if p.returncode:
        pytest.fail(f"{block.where}: the shell block fails as written (rc {p.returncode}):\n{script}\n"
                    f"stdout:\n{p.stdout[-3000:]}\nstderr:\n{p.stderr[-3000:]}")
    missing = [f for f in claimed_files(block.code) if not (folder / f).exists()]
    assert not missing, f"{block.where}: its comments say it writes {missing}, which are not there"


def run_toml(block: Block, folder: Path) -> None:
    from pdjax.scenes.deck import parse_deck

    names = SAVE_AS.findall(block.before)
    name = names[-1] if names else None
    parse_deck(block.code, f"{block.where}")  # a valid deck (DeckError naming the key if not)
    if name:
        (folder / name).write_text(block.code)


RUNNABLE = [doc for doc in DOCS if any(b.lang in RUN and b.skip_reason is None for b in blocks(doc))]


@pytest.mark.readme
@pytest.mark.parametrize("doc", RUNNABLE, ids=[str(d.relative_to(ROOT)) for d in RUNNABLE])
def test_code_blocks_run_as_written(doc, tmp_path, capsys):
    folder = tmp_path / "user"
    folder.mkdir()
    (folder / ".venv").symlink_to(python_environment(), target_is_directory=True)
    env = environment()
    session = Session(folder, env)
    times = []
    try:
        for block in blocks(doc):
            reason = block.skip_reason or (block.slow and f"{block.slow} (pytest -m slow)")
            if block.lang not in RUN or reason:
                times.append((block, None, reason or f"```{block.lang}: not a language that runs"))
                continue
            t0 = time.perf_counter()
            if block.lang == "python":
                session.run(block)
            elif block.lang == "bash":
                run_shell(block, folder, env)
            else:
                run_toml(block, folder)
            times.append((block, time.perf_counter() - t0, ""))
    finally:
        session.close()
        report(capsys, doc.relative_to(ROOT), times)


SLOW_BLOCKS = [b for doc in DOCS for b in blocks(doc) if b.slow and not b.skip_reason]


@pytest.mark.slow
@pytest.mark.parametrize("block", SLOW_BLOCKS, ids=[b.where for b in SLOW_BLOCKS])
def test_slow_code_blocks_run_as_written(block, tmp_path, capsys):
    """The blocks marked ``# slow:``, each alone in a fresh folder (shell blocks only: they
    need nothing an earlier block made)."""
    assert block.lang == "bash", f"{block.where}: only shell blocks may be marked slow"
    folder = tmp_path / "user"
    folder.mkdir()
    (folder / ".venv").symlink_to(python_environment(), target_is_directory=True)
    t0 = time.perf_counter()
    run_shell(block, folder, environment())
    report(capsys, block.where, [(block, time.perf_counter() - t0, "")])


def report(capsys, title, times) -> None:
    """Each block's wall time, printed past pytest's capture."""
    with capsys.disabled():
        print(f"\n{title} (PDJAX_T_END_MAX = {T_END_MAX} s):")
        for block, seconds, note in times:
            first = next((c for c in block.code.splitlines() if c.strip() and not c.startswith("#")), "")
            took = f"{seconds:7.1f} s" if seconds is not None else "    not run"
            print(f"  {block.where:22s} {block.lang:7s} {took}  {note or first[:60]}")


def test_every_block_is_run_or_visibly_marked():
    """A fence's language is one that runs, or an illustration's (``console``, ``text``);
    the blocks the fast run skips (illustrations, slow blocks) are few."""
    shown = []
    for doc in DOCS:
        for b in blocks(doc):
            assert b.lang in RUN + ILLUSTRATION, f"{b.where}: fence ```{b.lang} neither runs nor says it is an illustration"
            if b.skip_reason or b.slow:
                shown.append(b.where)
    assert len(shown) <= 3, f"blocks the fast run skips: {shown}"


def test_setup_commands_match_the_project():
    """The README's two commands: the install targets exist in pyproject.toml, the test
    command is the one ``.ci/run`` runs, and every package the code imports is declared."""
    readme = blocks(ROOT / "README.md")
    setup = [strip_comment(c) for b in readme if b.lang == "bash" for c in commands(b.code)
             if SETUP.match(strip_comment(c))]
    assert len(setup) == 2, setup
    main_job, tests = (SETUP.match(c) for c in setup)
    assert main_job.group("target") == "-e ." and main_job.group("rest") == ".venv/bin/pdjax sen"
    assert tests.group("target") == "-e '.[test]'" and tests.group("rest") == ".venv/bin/pytest"
    with open(ROOT / "pyproject.toml", "rb") as f:
        project = tomllib.load(f)["project"]
    assert "pdjax" in project["scripts"]
    test_extra = [re.split(r"[<>=!~ \[;]", r)[0].lower() for r in project["optional-dependencies"]["test"]]
    assert "pytest" in test_extra
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert setup[1] in ci, ".ci/run must run the README's test command"
    after = [line for line in ci[ci.index(setup[1]) + 1:] if line and not line.startswith("#")]
    # then the tests the default run leaves out as long (every one of them runs in CI), then these blocks
    assert after == [".venv/bin/pytest -m long", ".venv/bin/pytest -m readme"], after
    assert "not long" in tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]["addopts"]
    assert "`.venv/bin/pytest -m long`" in (ROOT / "README.md").read_text()
    assert "Python 3.11" in (ROOT / "README.md").read_text()
    assert admits(project["requires-python"], (3, 11)), project["requires-python"]
    declared = {re.split(r"[<>=!~ \[;]", r)[0].lower() for r in project["dependencies"]}
    imports = {"pdjax": third_party_imports(ROOT / "pdjax"), "tests": third_party_imports(ROOT / "tests")}
    distribution = {"sklearn": "scikit-learn"}
    missing = {m for m in imports["pdjax"] if distribution.get(m, m) not in declared}
    assert not missing, f"pdjax imports {sorted(missing)}, which pyproject.toml does not declare"
    missing = {m for m in imports["tests"] if distribution.get(m, m) not in declared | set(test_extra)}
    assert not missing, f"the tests import {sorted(missing)}, which neither the dependencies nor the test extra declare"


def admits(requires: str, version: tuple) -> bool:
    """Whether a ``requires-python`` of comparisons (``>=3.11,<4``) admits ``version``."""
    ops = {">=": lambda a, b: a >= b, ">": lambda a, b: a > b, "<=": lambda a, b: a <= b,
           "<": lambda a, b: a < b, "==": lambda a, b: a == b, "!=": lambda a, b: a != b}
    for clause in requires.split(","):
        op, number = re.fullmatch(r"\s*(>=|>|<=|<|==|!=)\s*([\d.]+)\s*", clause).groups()
        bound = tuple(int(x) for x in number.split("."))
        if not ops[op](version[:len(bound)], bound):
            return False
    return True


def third_party_imports(folder: Path) -> set:
    local = {p.stem for p in folder.glob("*.py")} | {"pdjax", "benchmarks"}
    found = set()
    for path in folder.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return {m for m in found if m not in sys.stdlib_module_names and m not in local and m != "__future__"}
