"""README.md runs as written: every code block, in order, in one fresh folder, and prints what it shows.

The README's code blocks are its examples, so each one is run here the way a user pastes it:

- ```` ```bash ````: each command (a line, a ``\\``-continued line or a here-document) runs in bash from
  the folder the previous commands left (``cd`` carries over) and must exit 0. ``pip install ...`` and
  ``pytest`` are not run (the package is installed; this file is part of the test run); ``bbw view``
  must print the address it serves and stop on Ctrl-C. Commands that read ``../shared/data``, and
  ``bbw view`` without viser, are skipped with the reason when those are absent.
- ```` ```python ````: run by this interpreter as a script, in that folder, and must exit 0.
- ```` ```console ````: ``$ command`` lines followed by the output the README shows; the command must
  exit 0 and print that output (stdout and stderr as a terminal shows them). Text must match exactly
  (runs of spaces count as one); numbers within 2 % or one unit of their last printed digit, counts of
  at most 50 exactly, values below ``1e-9`` as round-off; durations (``seconds`` rows, numbers followed
  by ``s`` or ``ms``) are not compared.

A block in any other language fails the test: a sample the README shows is either run or compared.
The README's links, and those of the pages it links to, must name existing files, and it stays a
manual: at most ``MAX_LINES`` lines, no dates or commit hashes (measurements live in docs/).
"""
from __future__ import annotations

import importlib.util
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from tests.conftest import DATA

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAX_LINES = 255
COMMAND_TIMEOUT = 300  # seconds for one command
SERVE_TIMEOUT = 120    # seconds for bbw view to print its address

RUN_LANGUAGES = ("bash", "python", "console")
FENCE = re.compile(r"^```(\S*)\s*$")
HEREDOC = re.compile(r"<<-?\s*(['\"]?)(\w+)\1")
# A number as the CLI prints it: 2,496 / -0.0514 / 51.4% / 2.7e-13 (a sign only where no word precedes it).
NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d{1,3}(?:,\d{3})+|\d+)(?:\.\d+)?(?:[eE][-+]?\d+)?%?")
DURATION_AFTER = re.compile(r"^\s?m?s\b")
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


# ---------------------------------------------------------------- reading the README

@dataclass(frozen=True)
class Block:
    """One fenced code block of the README: its language, text and first line (1-based, the fence)."""

    language: str
    text: str
    line: int

    @property
    def name(self) -> str:
        return f"L{self.line}-{self.language or 'plain'}"


def readme_blocks(text: str) -> list[Block]:
    """The fenced code blocks of a Markdown text, in order."""
    blocks, language, start, body = [], None, 0, []
    for number, line in enumerate(text.splitlines(), 1):
        fence = FENCE.match(line)
        if language is None and fence:
            language, start, body = fence.group(1), number, []
        elif language is not None and line.strip() == "```":
            blocks.append(Block(language, "\n".join(body), start))
            language = None
        elif language is not None:
            body.append(line)
    if language is not None:
        raise AssertionError(f"README.md: the code block opened at line {start} is never closed")
    return blocks


def bash_commands(text: str) -> list[str]:
    """The commands of a bash block: comment and blank lines dropped, continuations and here-documents joined."""
    commands, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        line = lines[i]
        i += 1
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        command = [line]
        while command[-1].endswith("\\") and i < len(lines):
            command.append(lines[i])
            i += 1
        heredoc = HEREDOC.search(command[0])
        if heredoc:
            while i < len(lines) and lines[i].strip() != heredoc.group(2):
                command.append(lines[i])
                i += 1
            command.append(lines[i] if i < len(lines) else heredoc.group(2))
            i += 1
        commands.append("\n".join(command))
    return commands


def console_commands(text: str) -> list[tuple[str, str]]:
    """(command, output shown) pairs of a console block: ``$ command`` lines and the lines after each."""
    pairs = []
    for line in text.splitlines():
        if line.startswith("$ "):
            pairs.append((line[2:], []))
        elif pairs:
            pairs[-1][1].append(line)
        elif line.strip():
            raise AssertionError(f"console block: output before any '$ ' command: {line!r}")
    return [(command, "\n".join(out)) for command, out in pairs]


# ---------------------------------------------------------------- comparing printed output

def _tolerance(token: str, value: float) -> float:
    """How far a printed number may move: 2 %, at least one unit of its last digit; counts up to 50 exactly."""
    mantissa, _, exponent = token.rstrip("%").replace(",", "").lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    if not decimals and not exponent and abs(value) <= 50:
        return 0.0
    unit = 10.0 ** (int(exponent or 0) - decimals)
    return max(0.02 * abs(value), unit)


def _number(token: str) -> float:
    return float(token.rstrip("%").replace(",", ""))


def output_differences(shown: str, printed: str) -> list[str]:
    """Where ``printed`` differs from the sample ``shown``, one message per line (empty: they agree)."""
    want = [line.rstrip() for line in shown.rstrip().splitlines()]
    got = [line.rstrip() for line in printed.rstrip().splitlines()]
    if len(want) != len(got):
        return [f"{len(got)} lines printed, the README shows {len(want)}:\n" + "\n".join(got)]
    problems = []
    for k, (w, g) in enumerate(zip(want, got), 1):
        w_skeleton = " ".join(NUMBER.sub("#", w).split())
        g_skeleton = " ".join(NUMBER.sub("#", g).split())
        if w_skeleton != g_skeleton:
            problems.append(f"line {k}: printed {g!r}, the README shows {w!r}")
            continue
        if w_skeleton.startswith("seconds"):
            continue
        for mw, mg in zip(NUMBER.finditer(w), NUMBER.finditer(g)):
            if DURATION_AFTER.match(w[mw.end():]):
                continue
            a, b = _number(mw.group()), _number(mg.group())
            if abs(a) <= 1e-9 and abs(b) <= 1e-9:
                continue
            if abs(a - b) > _tolerance(mw.group(), a):
                problems.append(f"line {k}: printed {mg.group()} where the README shows {mw.group()}: {g!r}")
    return problems


# ---------------------------------------------------------------- running the blocks

@dataclass
class Outcome:
    """What running one block gave: failures, and the commands not run with the reason."""

    failures: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)   # for want of something here: warned about
    left_out: list[str] = field(default_factory=list)  # never run by this test (pip install, pytest)
    ran: int = 0


def _report(command: str, proc) -> str:
    out = (proc.stdout or "") + (proc.stderr or "")
    return f"`{command}` exited {proc.returncode}:\n{out[-3000:]}"


def _text(out) -> str:
    return out.decode(errors="replace") if isinstance(out, bytes) else (out or "")


def _run_process(args: list[str], **kwargs) -> subprocess.CompletedProcess:
    """subprocess.run with the command timeout, a timeout turned into a failed run (exit status 124)."""
    try:
        return subprocess.run(args, text=True, timeout=COMMAND_TIMEOUT, **kwargs)
    except subprocess.TimeoutExpired as e:
        return subprocess.CompletedProcess(args, 124, _text(e.stdout),
                                           _text(e.stderr) + f"\n(stopped after {COMMAND_TIMEOUT} s)")


class ReadmeSession:
    """Runs the README's blocks in order in one folder, each once, and keeps what each gave."""

    def __init__(self, folder: Path, blocks: list[Block]):
        self.folder, self.cwd, self.blocks = folder, folder, blocks
        self.state = folder.parent / f"{folder.name}-cwd"
        self.outcomes: dict[int, Outcome] = {}
        bin_dir = str(Path(sys.executable).parent)
        self.env = dict(os.environ, PATH=bin_dir + os.pathsep + os.environ.get("PATH", ""), MPLBACKEND="Agg")
        if shutil.which("bbw", path=self.env["PATH"]) is None:
            raise AssertionError("no `bbw` command beside this Python: install the package (pip install -e .)")

    def outcome(self, index: int) -> Outcome:
        """The outcome of block ``index``, running it and every block before it first if need be."""
        for i in range(len(self.outcomes), index + 1):
            self.outcomes[i] = self._run(self.blocks[i])
        return self.outcomes[index]

    def _run(self, block: Block) -> Outcome:
        result = Outcome()
        if block.language == "bash":
            for command in bash_commands(block.text):
                self._bash(command, result)
        elif block.language == "python":
            script = self.folder.parent / f"{self.folder.name}-{block.name}.py"
            script.write_text(block.text + "\n")
            proc = _run_process([sys.executable, str(script)], cwd=self.cwd, env=self.env, capture_output=True)
            result.ran += 1
            if proc.returncode:
                result.failures.append(_report(f"python block at line {block.line}", proc))
        elif block.language == "console":
            for command, shown in console_commands(block.text):
                proc = self._shell(command, merge=True)
                result.ran += 1
                if proc.returncode:
                    result.failures.append(_report(command, proc))
                else:
                    result.failures += [f"`{command}`: {p}" for p in output_differences(shown, proc.stdout)]
        return result

    def _shell(self, command: str, merge: bool = False) -> subprocess.CompletedProcess:
        """Run one command in bash from the current folder, then follow any ``cd`` it made."""
        script = f"set -e -o pipefail\n{command}\npwd > '{self.state}'"
        proc = _run_process(["bash", "-c", script], cwd=self.cwd, env=self.env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT if merge else subprocess.PIPE)
        if proc.returncode == 0:
            self.cwd = Path(self.state.read_text().strip())
        return proc

    def _bash(self, command: str, result: Outcome) -> None:
        parts = [p.strip() for p in command.split("&&")]
        kept = [p for p in parts if not (p.startswith("pip install") or p.split()[:1] == ["pytest"])]
        for dropped in (p for p in parts if p not in kept):
            result.left_out.append(f"`{dropped}`: " + ("the test suite this test belongs to" if
                                   dropped.startswith("pytest") else "installs the package this test runs"))
        if not kept:
            return
        if len(kept) < len(parts):
            command = " && ".join(kept)
        if "../shared/data" in command and not DATA.exists():
            result.skipped.append(f"`{command}`: the shared data {DATA} is absent")
            return
        if command.startswith("bbw view"):
            self._serve(command, result)
            return
        proc = self._shell(command)
        result.ran += 1
        if proc.returncode:
            result.failures.append(_report(command, proc))

    def _serve(self, command: str, result: Outcome) -> None:
        """``bbw view``: it must print the address it serves, then stop on Ctrl-C (exit 130)."""
        if importlib.util.find_spec("viser") is None:
            result.skipped.append(f"`{command}`: viser is not installed (pip install -e '.[view]')")
            return
        proc = subprocess.Popen(["bash", "-c", f"exec {command}"], cwd=self.cwd, env=self.env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        lines: queue.Queue = queue.Queue()

        def read():
            for line in proc.stdout:
                lines.put(line)
            lines.put(None)

        threading.Thread(target=read, daemon=True).start()
        seen, address = [], None
        try:
            while address is None:
                line = lines.get(timeout=SERVE_TIMEOUT)
                if line is None:
                    break
                seen.append(line)
                address = re.search(r"http://\S+", line)
        except queue.Empty:
            pass
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            code = proc.wait()
        result.ran += 1
        if address is None:
            result.failures.append(f"`{command}` printed no address to serve on:\n{''.join(seen)[-3000:]}")
        elif code not in (0, 130, -signal.SIGINT):
            result.failures.append(f"`{command}` exited {code} on Ctrl-C:\n{''.join(seen)[-3000:]}")


BLOCKS = readme_blocks(README.read_text(encoding="utf-8"))
# The blocks build on each other in one folder: under pytest-xdist they all run in one process, in order.
pytestmark = pytest.mark.xdist_group("readme")


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> ReadmeSession:
    return ReadmeSession(tmp_path_factory.mktemp("readme"), BLOCKS)


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(BLOCKS)), ids=[b.name for b in BLOCKS])
def test_readme_block_runs_as_written(session, index):
    block = BLOCKS[index]
    if block.language not in RUN_LANGUAGES:
        pytest.fail(f"README.md line {block.line}: a {block.language or 'plain'!r} block is neither run nor "
                    f"compared; use one of {RUN_LANGUAGES} (a sample output goes in a console block)")
    outcome = session.outcome(index)
    earlier = [BLOCKS[i].name for i in range(index) if session.outcomes[i].failures]
    note = f"\n(earlier blocks failed: {', '.join(earlier)})" if earlier else ""
    assert not outcome.failures, f"README.md line {block.line}:\n" + "\n\n".join(outcome.failures) + note
    if not outcome.ran:
        pytest.skip("; ".join(outcome.left_out + outcome.skipped) or "nothing to run")
    for reason in outcome.skipped:
        warnings.warn(f"README.md line {block.line}: {reason}", UserWarning)


# ---------------------------------------------------------------- the README as a document

def _local_links(page: Path) -> list[Path]:
    """The files a Markdown page links to (web addresses and in-page anchors left out), resolved."""
    targets = [m.group(1) for m in LINK.finditer(page.read_text(encoding="utf-8"))]
    return [(page.parent / t.partition("#")[0]).resolve() for t in targets if not re.match(r"[a-z]+:|#", t)]


def test_readme_links_point_at_files():
    """The README's links and images, and the links of the pages it sends readers to, name existing files."""
    links = _local_links(README)
    assert any(p.parent.name == "docs" for p in links)
    pages = sorted({p for p in links if p.suffix == ".md" and p.exists()})
    missing = {os.path.relpath(page, ROOT): [os.path.relpath(p, ROOT) for p in _local_links(page) if not p.exists()]
               for page in [README, *pages]}
    missing = {page: files for page, files in missing.items() if files}
    assert not missing, f"links to files that do not exist: {missing}"


def test_readme_is_a_manual():
    text = README.read_text(encoding="utf-8")
    lines = text.splitlines()
    assert len(lines) <= MAX_LINES, f"README.md has {len(lines)} lines; measurements and design go to docs/"
    dates = re.findall(r"\b20\d\d-\d\d-\d\d\b", text)
    hashes = [h for h in re.findall(r"\b[0-9a-f]{7,40}\b", text) if re.search(r"\d", h) and re.search("[a-f]", h)]
    assert not dates and not hashes, f"README.md holds a logbook's dates or commits: {dates + hashes}"
    assert lines[BLOCKS[0].line] == "pip install -e . && bbw demo"
    assert BLOCKS[1].text == "pip install -e '.[test]' && pytest"


# ---------------------------------------------------------------- the comparison itself

def test_output_comparison_tolerates_noise_and_not_changes():
    shown = "energy      125   0.20  51.4%  2.2e-16  2,479\nseconds     0.226 1.06\nspurious    8  2\nin 0.3 s"
    same = "energy   126   0.21  51.0%  3.3e-16  2,500\nseconds   9.9   0.1\nspurious 8 2\nin 7.5 s"
    assert output_differences(shown, same) == []
    assert output_differences(shown, same.replace("spurious 8", "spurious 9"))        # counts are exact
    assert output_differences(shown, same.replace("126", "130"))                      # beyond 2 %
    assert output_differences(shown, same.replace("0.21", "0.22"))                    # beyond the last digit
    assert output_differences(shown, same.replace("energy", "energies"))              # text is exact
    assert output_differences(shown, same + "\nextra")                                # so is the line count


def test_commands_are_split_as_a_shell_reads_them():
    text = "# a comment\nbbw a \\\n  --b c\n\ncat > f.json <<'EOF'\n{\"x\": 1}\nEOF\nbbw d  # trailing\n"
    assert bash_commands(text) == ["bbw a \\\n  --b c", "cat > f.json <<'EOF'\n{\"x\": 1}\nEOF",
                                   "bbw d  # trailing"]
    assert console_commands("$ bbw x\nout 1\nout 2\n$ bbw y") == [("bbw x", "out 1\nout 2"), ("bbw y", "")]
