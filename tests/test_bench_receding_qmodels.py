"""The receding Q-model comparison's table (benchmarks/bench_receding_qmodels.py,
docs/performance.md, "Solver"), on hand-made episode records whose answers are known: pooled
percentiles, RK4-step equivalents, the per-repeat spread and the ratio to collocation."""

from __future__ import annotations

import torch
from benchmark_modules import load

bench = load("bench_receding_qmodels")

def record(cpu, model_cpu, sweeps, backward, not_converged=0):
    return {"cpu": list(cpu), "model_cpu": list(model_cpu), "sweeps": list(sweeps),
            "backward_sweeps": list(backward), "not_converged": not_converged,
            "U": torch.zeros(len(cpu), 2), "final_distance": 0.01, "total_reward": -80.0}


def test_summary_pools_repeats_and_counts_steps():
    runs = [record([10.0, 20.0, 30.0], [5.0, 6.0, 7.0], [2, 2, 3], [3, 3, 4]),
            record([12.0, 22.0, 40.0], [5.0, 6.0, 8.0], [2, 2, 3], [3, 3, 4])]
    s = bench.summary(runs, step_s=1e-6)  # 1 µs per kernel step
    assert s["p50"] == 21.0 and s["p95"] == 40.0  # six pooled steps, nearest rank
    assert (s["p50_lo"], s["p50_hi"]) == (20.0, 22.0)
    assert round(s["steps_p50"]) == 21_000  # 21 ms of 1 µs steps
    assert s["iterations"] == 7 / 3 and s["iterations_max"] == 3 and s["backward"] == 10 / 3


def test_row_has_one_cell_per_column_and_the_ratio_to_collocation():
    s = bench.summary([record([10.0, 20.0], [5.0, 6.0], [2, 2], [3, 3])], 1e-6)
    ref = dict(s, p50=10.0)
    line = bench.row(3, "full DDP", s, ref, 2.5e-4, 1e-6)
    assert line.count("|") == len(bench.COLUMNS) + 1  # one cell per column
    assert "| 1.50 |" in line and "2.5e-04" in line
