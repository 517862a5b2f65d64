"""Every number on a generated page comes from a file the repository regenerates.

The generated pages are templates filled from data files (:mod:`analysis.results`): the
results page and the README's results paragraph from ``docs/figures/numbers.json``, the study
pages also from the diagnostics' JSON files in ``docs/results/``
(:mod:`analysis.studies.divergence.quotes`). A measured number typed into a template by hand
is what no rerun updates, so this test fails on any literal number in a template, outside

- its placeholders (``{{divergence.per_links.3.single:.1%}}``) and code spans (a command's
  flags, a config key: ```--links 10```, ```swimmer.substeps=5```);
- references: section numbers (``§5``), equations (``eq. (8)``), the paper's figures
  (``Fig. 1a``), issue numbers (``issue 14``), dates (``2026-12-22``), the years of the works cited
  (``NIPS 2007``, ``RLPy 2013``), file names in links;
- a study page's history blocks (``<!-- history -->`` ... ``<!-- /history -->``): runs that
  wrote no file, quoted as the study's history and marked as such on the page;

unless it is one of :data:`ALLOWED`: settings, rules and constants (the paper's setting, a
bound, a verdict's threshold), never measurements. Each entry is the number with the words
around it that make it a setting, so the same digits elsewhere still fail.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from analysis import results

REPO = Path(__file__).resolve().parents[1]
NUMBERS = REPO / "docs" / "figures" / "numbers.json"
TEMPLATES = {
    "results": results.TEMPLATE,
    "readme": results.README_TEMPLATE,
    **{f"study:{name}": path for name, path in results.STUDY_PAGES.items()},
}

#: Non-measurement numbers, each with the words that make it one (matched in the template's
#: text after placeholders, code spans and references are removed, whitespace collapsed).
ALLOWED = (
    # the paper's setting (§4) and the project's presets
    "unit link lengths", "dt = 0.05 s", "`dt = 0.05 s`", "horizon N = 40", "N = 40",
    "cx = 2, cu = 0.04", "kn = 7.5, kt = 0.3 (kn/kt = 25)", "(RK4)",
    "3 links", "5 links", "10 links", "3 and 5", "3 / 5 / 10", "5-link", "10-link",
    "-link swimmer", "5-swimmer", "a target 5 m ahead", "target 5 m ahead",
    "a target 5 m away", "target 5 m away", "5 m from the nose", "5 m away",
    "(0.3 m)", "within 0.3 m", "< 0.05 m/s", "the cap of 10", "at 5 m", "at 0.5 m",
    "state dimensions 10-24", "targets 2-8 m away", "1 or 2 sweeps", "10-100 iterations",
    # bounds, limits and factors of the study (rhddp.swimmer.DivergenceBounds, its LIMITS)
    "100 N m", "2 rad/s", "5 rad/s", "10 rad/s", "10 N m", "5 RK4 substeps",
    "RK4 substeps", "π/2", "0.6π", "0.75π", "0.5π", "±0.5π", "2π", "6-rad error",
    "30-fold change", "weight 1", "1 %", "5 %", "2 %", "3 %", "75 %", "90 %",
    "≤ 5 %", "≤ 2 %", "≤ 3 %", "≥ 90 %", "≥ 75 %", "0 of the 21", "sizes 1, 6, 21",
    "(size 1)", "size 1", "21 trajectories", "20 more trajectories", "20 additional",
    "20 rest starts", "11 rest + 9", "1 trajectory", "with 21", "with 1", "3 library seeds",
    "256 episodes", "3 single trajectories", "x 3 single", "two surprise jumps", "3 leading",
    "< 5 %", "one step", "two after it", "a 5-link swimmer",
    "21 trajectories diverge ≤ 2 % at 3 and 5 links, ≤ 3 % at 10; reach ≥ 90 %, ≥ 90 %, ≥ 75 %",
    "21-trajectory", "reached, 21", "seeds 0 / 1 / 2", "seeds 0, 1, 2", "seeds 0 / 1",
    "seed 0", "seed 1", "seed 2", "at 5)", "at most 2 sweeps", "(1-2", "1-2,", "1–2",
    "take 2 sweeps", "over 100 steps", "2 shared cores", "back to 0", "linearly to 0",
    "+ 1)", "(→ 1", "limit 0 of the 21-trajectory episodes", "at most 2 DDP sweeps",
    "41 trajectories", "10 rest starts and 10 branches",
)

CODE = re.compile(r"`[^`]*`")
FIELD = results.FIELD
HISTORY = re.compile(r"<!-- history -->.*?<!-- /history -->", re.S)
COMMENT = re.compile(r"<!--.*?-->", re.S)
LINK_TARGET = re.compile(r"\]\([^)]*\)")
REFERENCE = re.compile(
    r"§\s?\d+(\.\d+)*|eq(s)?\.\s?\(\d+\)(\s?(and|,|-)\s?\(\d+\))*|Fig\.\s?\d+[ab]?"
    r"|issue\s?\d+(,\s?item\s?\d+)?|\b\d{4}-\d{2}-\d{2}\b|(NIPS|RLPy|GRL)\s?(19|20)\d{2}\b")
NUMBER = re.compile(r"(?<![\w.])\d+(?:\.\d+)?(?:e[+-]?\d+)?(?![\w])")


def literal_numbers(template: str) -> list[str]:
    """The numbers of ``template`` outside placeholders, code, references and history, each
    with ~30 characters of context, after the :data:`ALLOWED` phrases are removed."""
    text = HISTORY.sub(" ", template)
    text = COMMENT.sub(" ", text)
    text = FIELD.sub(" ", text)
    text = CODE.sub(" ", text)
    text = LINK_TARGET.sub("]", text)
    text = REFERENCE.sub(" ", text)
    text = " ".join(text.split())
    for phrase in sorted(ALLOWED, key=len, reverse=True):
        text = text.replace(phrase, " ")
    return [text[max(0, m.start() - 30): m.end() + 30] for m in NUMBER.finditer(text)]


@pytest.mark.parametrize("name", sorted(TEMPLATES))
def test_no_number_in_a_template_that_no_data_file_supplies(name):
    found = literal_numbers(TEMPLATES[name].read_text())
    assert not found, (
        f"{TEMPLATES[name].relative_to(REPO)} types numbers by hand (no data file supplies "
        f"them): {found}; put the number in the file its command writes and quote it with a "
        "{{placeholder}}, or, for a setting, add it to ALLOWED with its words")


def test_the_scan_catches_a_typed_number():
    """The rule bites: a measurement typed in fails, the same digits as a placeholder or a
    setting do not."""
    assert literal_numbers("diverged in 12.5 % of episodes")
    assert not literal_numbers("diverged in {{divergence.x:.1%}} of episodes at 100 N m")
    assert not literal_numbers("see §5 and eq. (8), `--links 10`, 2026-12-22, NIPS 2007")
    assert literal_numbers("reached in 1950 episodes")  # a count, not a year
    assert not literal_numbers("<!-- history -->reached 70.9 %<!-- /history -->")


@pytest.mark.parametrize("name", sorted(results.STUDY_PAGES))
def test_study_page_is_its_template_rendered_from_the_data_files(name):
    numbers = results.study_numbers(json.loads(NUMBERS.read_text()))
    expected = results.fill(results.STUDY_PAGES[name].read_text(), numbers, "../figures")
    assert (REPO / "docs" / "studies" / f"{name}.md").read_text() == expected, (
        f"docs/studies/{name}.md differs from its template rendered from numbers.json and "
        "docs/results/: run `python -m analysis.results` (or `make figures`)")
    assert "n/a" not in expected, f"docs/studies/{name}.md quotes a value no file supplies"
