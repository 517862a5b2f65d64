"""The library-horizon benchmark (benchmarks/bench_library_horizon.py): a tiny run writes both
horizons' times, their ratio and sweeps (its bad input: tests/test_bench_limited_build.py)."""

from __future__ import annotations

import json
import math

import pytest
from benchmark_modules import load

from rhddp.settings import RecedingSettings
from rhddp.swimmer.tasks import LONG_HORIZON

bench = load("bench_library_horizon")


def test_a_tiny_run_writes_both_horizons(tmp_path):
    out = tmp_path / "b.md"
    bench.main(["--links", "3", "--trajectories", "1", "--steps", "3", "--repeats", "1",
                "--write", str(out)])
    data = json.loads(out.with_suffix(".json").read_text())
    (row,) = data["rows"]
    short = str(RecedingSettings().horizon)
    assert row["links"] == 3 and set(row["per_trajectory_s"]) == {short, str(LONG_HORIZON)}
    assert all(v > 0 for v in row["per_trajectory_s"].values())
    assert row["ratio"] == pytest.approx(row["per_trajectory_s"][str(LONG_HORIZON)]
                                         / row["per_trajectory_s"][short], rel=0.05, abs=0.006)
    assert all(math.isfinite(v) for v in row["mean_warm_sweeps"].values())
    assert "| 3 |" in out.read_text()
