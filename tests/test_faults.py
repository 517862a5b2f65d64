"""The fault campaign's fast subset (benchmarks/faults.py; the full campaign's report is in
docs/pipeline.md, "Fault campaign"): a run SIGKILLed right after a parquet table's temporary
file is written, one SIGKILLed while its recording is being written, one while a trajectory
store entry is being written, all resumed; nothing finished is lost, no published file and no
finished store entry is corrupt. The campaign's bad-input part (a typo, a bad
seed, a sweep that does not compose and two bad library files rejected before any directory
exists) is marked slow: each case is a fresh process, and the default suite checks the same
rejections in tests/test_validation.py and tests/test_pipeline_cli.py."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("faults", REPO / "benchmarks" / "faults.py")
faults = importlib.util.module_from_spec(spec)
sys.modules["faults"] = faults  # dataclasses look their module up
spec.loader.exec_module(faults)

SMALL = ("receding.steps=5", "evaluate.steps=20", "evaluate.episodes=1")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    return faults.run_campaign(tmp_path_factory.mktemp("faults"), kills_n=3,
                               kinds=["table", "recording", "store"], extra=SMALL,
                               concurrent=False, bad=False)


@pytest.fixture(scope="module")
def bad_report(tmp_path_factory):
    return faults.run_campaign(tmp_path_factory.mktemp("faults-bad"), kills_n=0,
                               concurrent=False, bad_subset=True)


def test_killed_runs_resume_and_nothing_is_lost(report):
    assert sum(report.faults.values()) == 3 and "recording write" in report.faults, \
        report.faults
    assert any(k.startswith("store write") for k in report.faults), report.faults
    assert report.resume_failures == []
    assert report.resumed == 3
    assert report.finished and report.lost == []


def test_no_published_file_is_corrupt(report):
    assert report.corrupt == []
    # the store's entries: the killed run's finished ones and the resumed run's, all whole
    assert report.store_entries >= 2
    # the killed writes left their temporary files (moved to attempts/), never a final name
    assert report.tmp_left >= 1


@pytest.mark.slow
def test_bad_inputs_are_rejected_before_any_directory(bad_report):
    report = bad_report
    assert report.bad_tried == 5
    assert report.bad_failures == []
    assert report.bad_rejected == report.bad_before_dir == report.bad_one_line == 5
    assert report.multi_line == []
    assert report.corrupt == [] and report.lost == []


def test_the_report_table_names_every_count(report):
    table = report.table()
    for row in ("faults injected", "runs resumed", "finished results lost",
                "corrupt files found", "bad inputs tried", "before any directory"):
        assert row in table, row
