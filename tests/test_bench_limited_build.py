"""The limited-build benchmark (benchmarks/bench_limited_build.py): its bad input, and the
library-horizon benchmark's (benchmarks/bench_library_horizon.py, the same arguments:
``_common.trajectory_args``), is refused naming the value, and a tiny run writes both
settings' times, their ratio and sweeps."""

from __future__ import annotations

import json
import math

import pytest
from benchmark_modules import load

bench = load("bench_limited_build")


@pytest.mark.parametrize("module", ["bench_limited_build", "bench_library_horizon"])
@pytest.mark.parametrize("argv, word", [(["--trajectories", "0"], "--trajectories"),
                                        (["--links", "2"], "--links"),
                                        (["--links", "11"], "--links"),
                                        (["--repeats", "-1"], "--repeats"),
                                        (["--threads", "0"], "--threads"),
                                        (["--steps", "1"], "--steps"),
                                        (["--write", "b.json"], "--write")])
def test_bad_arguments_exit_naming_the_value(module, argv, word, capsys):
    with pytest.raises(SystemExit) as e:
        load(module).main(argv)
    assert e.value.code != 0
    err = capsys.readouterr().err
    assert word in err and f"got {argv[1]!r}".replace("'", "") in err.replace("'", "")


def test_a_tiny_run_writes_both_settings(tmp_path):
    out = tmp_path / "b.md"
    bench.main(["--links", "3", "--trajectories", "2", "--steps", "3", "--repeats", "1",
                "--write", str(out)])
    data = json.loads(out.with_suffix(".json").read_text())
    (row,) = data["rows"]
    assert row["links"] == 3
    assert set(row["per_trajectory_s"]) == {"none", "limited"}
    assert all(v > 0 for v in row["per_trajectory_s"].values())
    assert row["ratio"] == pytest.approx(row["per_trajectory_s"]["limited"]
                                         / row["per_trajectory_s"]["none"], rel=0.05, abs=0.006)
    # the warm re-solves' mean sweeps are numbers (steps 1 on exist with --steps >= 2)
    assert all(math.isfinite(v) for v in row["mean_warm_sweeps"].values())
    assert "| 3 |" in out.read_text()
