"""Every code snippet of README.md and docs/*.md runs (issue 15, item 8).

The rule, which a documentation writer follows:

- A fenced ```` ```python ```` block is run, as a script, unless the line right before its
  fence (blank lines between are allowed) is ``<!-- snippet: skip (reason) -->``.
- A fenced ```` ```bash ```` block must carry one of two markers on that line:
  ``<!-- snippet: run -->`` (it is run with ``bash -e``, ``python`` being this venv's) or
  ``<!-- snippet: skip (reason) -->``. A bash block without a marker fails this test: most
  shell blocks are minutes-long jobs, installs or SLURM, so running one is a decision, and
  skipping one is said out loud, never silent.
- A skipped block is reported as a pytest skip with its reason (``-ra`` lists them); a
  skip marker without a reason fails.
- Blocks without a language (output, directory trees) and other languages are not code.

The runnable blocks of one document run in order in one fresh temporary directory (not the
repository root, so imports must come from the installed packages), so a block may read
what an earlier block of the same page wrote, e.g. docs/pipeline.md's tiny run and then its
reader. Each block has a time limit; snippets are meant to be cheap (a 3-link swimmer, a
few steps) while showing the real API.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
TIMEOUT_S = 180
MARKER = re.compile(r"^<!--\s*snippet:\s*(run|skip)\b\s*(?:\((.*)\))?\s*-->\s*$")
FENCE = re.compile(r"^```(\S*)\s*$")


@dataclass(frozen=True)
class Snippet:
    doc: Path
    line: int  # 1-based line of the opening fence
    lang: str
    code: str
    marker: str | None  # "run", "skip" or None
    reason: str | None

    @property
    def id(self) -> str:
        return f"{self.doc.relative_to(REPO)}:{self.line}"


def snippets(doc: Path) -> list[Snippet]:
    """The ``python`` and ``bash`` blocks of ``doc``, with the marker before each."""
    lines = doc.read_text().splitlines()
    out, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        j = i + 1
        while j < len(lines) and lines[j].rstrip() != "```":
            j += 1
        lang = m.group(1)
        if lang in ("python", "bash"):
            k = i - 1
            while k >= 0 and not lines[k].strip():
                k -= 1
            mk = MARKER.match(lines[k].strip()) if k >= 0 else None
            out.append(Snippet(doc, i + 1, lang, "\n".join(lines[i + 1 : j]) + "\n",
                               mk.group(1) if mk else None, mk.group(2) if mk else None))
        i = j + 1
    return out


ALL = [s for doc in DOCS for s in snippets(doc)]


def test_the_rule_finds_the_snippets():
    """The parser sees the documents' blocks (a broken regex would run nothing)."""
    langs = {s.lang for s in ALL}
    assert langs == {"python", "bash"}
    assert sum(s.lang == "python" for s in ALL) >= 5
    readme = [s for s in ALL if s.doc.name == "README.md"]
    assert any("Swimmer(" in s.code for s in readme)


@pytest.fixture(scope="module")
def workdirs(tmp_path_factory):
    """One fresh directory per document, shared by its blocks in order."""
    dirs: dict[Path, Path] = {}

    def get(doc: Path) -> Path:
        if doc not in dirs:
            dirs[doc] = tmp_path_factory.mktemp(doc.stem)
        return dirs[doc]

    return get


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.update(OMP_WAIT_POLICY="PASSIVE", TQDM_DISABLE="1", MPLBACKEND="Agg",
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}")
    env.pop("PYTHONPATH", None)  # the installed packages only, as a user outside the repo
    return env


@pytest.mark.parametrize("snippet", ALL, ids=[s.id for s in ALL])
def test_snippet_runs(snippet: Snippet, workdirs):
    if snippet.marker == "skip":
        assert snippet.reason and snippet.reason.strip(), (
            f"{snippet.id}: a skip marker needs a reason: <!-- snippet: skip (why) -->")
        pytest.skip(f"{snippet.id}: {snippet.reason}")
    if snippet.lang == "bash" and snippet.marker != "run":
        pytest.fail(f"{snippet.id}: a bash block needs <!-- snippet: run --> or "
                    "<!-- snippet: skip (reason) --> on the line before its fence")
    cwd = workdirs(snippet.doc)
    name = f"snippet_{snippet.line}"
    if snippet.lang == "python":
        (cwd / f"{name}.py").write_text(snippet.code)
        cmd = [sys.executable, f"{name}.py"]
    else:
        (cwd / f"{name}.sh").write_text(snippet.code)
        cmd = ["bash", "-e", "-o", "pipefail", f"{name}.sh"]
    try:
        p = subprocess.run(cmd, cwd=cwd, env=_env(), capture_output=True, text=True,
                           timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{snippet.id}: took more than {TIMEOUT_S} s; make it cheaper or mark "
                    "it <!-- snippet: skip (reason) -->")
    assert p.returncode == 0, (
        f"{snippet.id} failed (exit {p.returncode}):\n{snippet.code}\n--- stdout\n"
        f"{p.stdout[-3000:]}\n--- stderr\n{p.stderr[-3000:]}")
