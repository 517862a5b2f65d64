"""Render the results page from the figure scripts' numbers.

    python -m analysis.results [--numbers docs/figures/numbers.json] [--out docs/results.md]

The page is ``analysis/results_template.md`` with every ``{{section.key:format}}`` replaced by
the value at that path in ``numbers.json`` (written by the figure scripts), formatted with
Python's format spec (``{{fig1b.period_s:.2f}}``); a missing or null value renders as
``n/a``. ``{{figures}}`` is the figures directory relative to the page. Nothing on the page
is typed in by hand that no command reproduces: the prose quotes the paper and states rules,
the numbers come from the data. The README's results paragraph is rendered the same way
(``analysis/readme_template.md``, between marker lines), so the two cannot disagree.

Study pages are rendered the same way (:data:`STUDY_PAGES`): the divergence study's
(``docs/studies/divergence.md``, template ``analysis/studies/divergence/page_template.md``)
also reads its diagnostics' JSON files in ``docs/results/``, as ``{{files.<group>.<key>}}``
(:func:`analysis.studies.divergence.quotes.numbers`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
from pathlib import Path
from typing import Any

from analysis.common import FIGURES, NUMBERS, REPO
from experiments.rundir import write_text

TEMPLATE = Path(__file__).with_name("results_template.md")
#: The README's measured-results paragraph: rendered from the same numbers as the results
#: page, between these two marker lines of README.md.
README_TEMPLATE = Path(__file__).with_name("readme_template.md")
README_BEGIN = "<!-- results: rendered by analysis.results from docs/figures/numbers.json -->"
README_END = "<!-- /results -->"
#: Study pages: name -> template; each renders to ``docs/studies/<name>.md`` (the default
#: profile) from the figures' numbers and :func:`study_numbers`.
STUDY_PAGES = {"divergence": REPO / "analysis" / "studies" / "divergence" / "page_template.md"}
#: The diagnostics' files the study pages quote.
RESULTS_DIR = REPO / "docs" / "results"
FIELD = re.compile(r"\{\{\s*([A-Za-z0-9_.\-]+)\s*(?::([^}]*))?\}\}")
MISSING = "n/a"


def lookup(numbers: dict[str, Any], path: str) -> Any:
    """``numbers["a"]["b"]...`` for ``"a.b..."``; None where a key is missing."""
    node: Any = numbers
    for part in path.split("."):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.lstrip("-").isdigit() and -len(node) <= int(
                part) < len(node):
            node = node[int(part)]
        else:
            return None
    return node


def _format(value: Any, spec: str | None) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return MISSING
    if not spec:
        return str(value)
    try:
        return format(value, spec)
    except (TypeError, ValueError):
        return str(value)


def fill(template: str, numbers: dict[str, Any], figures: str) -> str:
    """The template with its fields replaced (see the module docstring)."""

    def sub(m: re.Match) -> str:
        if m.group(1) == "figures":
            return figures
        return _format(lookup(numbers, m.group(1)), m.group(2))

    return FIELD.sub(sub, template)


def render(numbers_path: Path, out: Path, *, figures: Path | None = None,
           template: Path = TEMPLATE) -> Path:
    numbers = json.loads(Path(numbers_path).read_text())
    figures = Path(figures or Path(numbers_path).parent)
    rel = os.path.relpath(figures.resolve(), Path(out).resolve().parent)
    text = fill(Path(template).read_text(), numbers, rel)
    return write_text(out, text)


def study_numbers(numbers: dict[str, Any], results_dir: Path = RESULTS_DIR) -> dict[str, Any]:
    """The numbers a study page reads: the figures' ``numbers`` and the diagnostics' quoted
    values under ``files`` (:func:`analysis.studies.divergence.quotes.numbers`)."""
    from analysis.studies.divergence import quotes

    return {**numbers, **quotes.numbers(results_dir)}


def render_study(name: str, numbers_path: Path, out: Path, *,
                 results_dir: Path = RESULTS_DIR) -> Path:
    """The study page ``name`` (:data:`STUDY_PAGES`) rendered from ``numbers_path`` and the
    files in ``results_dir`` into ``out``."""
    numbers = study_numbers(json.loads(Path(numbers_path).read_text()), results_dir)
    text = fill(STUDY_PAGES[name].read_text(), numbers, "../figures")
    return write_text(out, text)


def render_readme(numbers_path: Path, readme: Path, *,
                  template: Path = README_TEMPLATE) -> str:
    """README.md's text with the block between :data:`README_BEGIN` and :data:`README_END`
    rendered from ``numbers_path`` (``readme_template.md``); written back when it changed."""
    numbers = json.loads(Path(numbers_path).read_text())
    text = Path(readme).read_text()
    if README_BEGIN not in text or README_END not in text:
        raise ValueError(f"{readme} lacks the results markers {README_BEGIN!r} ... "
                         f"{README_END!r}")
    head, rest = text.split(README_BEGIN, 1)
    _, tail = rest.split(README_END, 1)
    block = fill(Path(template).read_text(), numbers, "docs/figures").strip()
    new = f"{head}{README_BEGIN}\n{block}\n{README_END}{tail}"
    if new != text:
        write_text(readme, new)
    return new


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--numbers", type=Path, default=FIGURES / NUMBERS)
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "results.md")
    ap.add_argument("--readme", type=Path, default=REPO / "README.md",
                    help="also render this README's results block ('-': none)")
    a = ap.parse_args(argv)
    print(render(a.numbers, a.out))
    for name in STUDY_PAGES:
        print(render_study(name, a.numbers, Path(a.out).parent / "studies" / f"{name}.md"))
    if str(a.readme) != "-":
        render_readme(a.numbers, a.readme)


if __name__ == "__main__":
    main()
