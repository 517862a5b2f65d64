"""Numbers in README.md and docs/results.md come from files the repository regenerates.

- docs/results.md is exactly ``analysis/results_template.md`` rendered from
  docs/figures/numbers.json, and README.md's results paragraph is exactly
  ``analysis/readme_template.md`` rendered from the same file: the two cannot disagree, and a
  number typed into either by hand fails here.
- Every number of README.md's performance paragraph is found (to the digits it is quoted
  with) in the benchmark output files that paragraph links to.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from analysis import results

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
NUMBERS = REPO / "docs" / "figures" / "numbers.json"
NUMBER = re.compile(r"(?<![\w.])(\d+(?:\.\d+)?(?:e[+-]?\d+)?)(?!\w)")


def test_results_page_is_the_template_rendered_from_the_numbers():
    numbers = json.loads(NUMBERS.read_text())
    expected = results.fill(results.TEMPLATE.read_text(), numbers, "figures")
    assert (REPO / "docs" / "results.md").read_text() == expected, (
        "docs/results.md differs from its template rendered from numbers.json: run "
        "`python -m analysis.results` (or `make figures`)")


def test_readme_results_paragraph_is_rendered_from_the_same_numbers(tmp_path):
    copy = tmp_path / "README.md"
    copy.write_text(README.read_text())
    rendered = results.render_readme(NUMBERS, copy)
    assert rendered == README.read_text(), (
        "README.md's results paragraph differs from analysis/readme_template.md rendered "
        "from docs/figures/numbers.json: run `python -m analysis.results`")
    assert "n/a" not in rendered.split(results.README_BEGIN)[1].split(results.README_END)[0]


def _matches(quoted: str, values: list[float]) -> bool:
    """``quoted`` (as written, e.g. ``41.5`` or ``1.56e6``) equals some value rounded to the
    digits it shows."""
    x = float(quoted)
    if "e" in quoted:
        mantissa, exp = quoted.split("e")
        digits = len(mantissa.split(".")[1]) if "." in mantissa else 0
        return any(v != 0 and round(v / 10 ** int(exp), digits) == float(mantissa)
                   for v in values)
    digits = len(quoted.split(".")[1]) if "." in quoted else 0
    return any(round(v, digits) == x for v in values)


def test_readme_performance_numbers_are_in_the_files_it_cites():
    text = README.read_text()
    para = text[text.index("Performance ([docs/performance.md]"):]
    para = para[: para.index("\n\n")]
    files = re.findall(r"\]\((docs/results/[\w.\-]+\.md)\)", para)
    assert files, "the performance paragraph cites no benchmark output file"
    values = [float(v) for f in files for v in NUMBER.findall((REPO / f).read_text())]
    prose = re.sub(r"\([^()]*docs/results/[^()]*\)", "", para)  # the links' own digits
    prose = re.sub(r"\[[^\]]*\]", "", prose)
    quoted = [q for q in NUMBER.findall(prose) if q not in ("2", "1", "10", "50")]
    missing = [q for q in quoted if not _matches(q, values)]
    assert not missing, f"README performance numbers not found in {files}: {missing}"


@pytest.mark.parametrize("quoted, values, ok", [
    ("41.5", [41.52], True), ("41.5", [41.6], False), ("1.56e6", [1.56e6], True),
    ("25", [25.1], True), ("0.63", [0.634], True), ("3.78", [3.7], False)])
def test_number_matching(quoted, values, ok):
    assert _matches(quoted, values) is ok
