"""The statistics of the deadline benchmark's tables (benchmarks/bench_deadline.py,
docs/performance.md, "The 50 ms deadline"), on hand-made step records whose answers are
known: the nearest-rank percentile, the time in and outside the Q-models, and the steps
grouped by their work (the floor no load can lower); and the re-render of the published
tables from their JSON file."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
from benchmark_modules import load

REPO = Path(__file__).resolve().parents[1]
bench = load("bench_deadline")
tables = load("_deadline_tables")  # the tables' statistics


def record(wall, models, sweeps, backward, model_cpu):
    """One episode's per-step record as deadline_episode returns it (CPU = wall)."""
    return {"wall": list(wall), "cpu": list(wall), "sweeps": list(sweeps),
            "backward_sweeps": list(backward), "full_models": list(models),
            "model_cpu": list(model_cpu), "gaps": [], "u_ref_max": []}


def test_percentile_is_nearest_rank():
    v = list(range(1, 221))  # 220 steps: p99 is the third largest
    assert tables.percentile(v, 99) == 218
    assert tables.percentile(v, 50) == 110
    assert tables.percentile([5.0], 99) == 5.0


def test_row_splits_time_into_models_and_the_rest():
    r = record(wall=[30.0, 60.0, 20.0], models=[1, 3, 1], sweeps=[1, 3, 1],
               backward=[2, 4, 2], model_cpu=[14.0, 45.0, 13.0])
    _, st = tables.deadline_row("x", [r], None)
    assert st["min"] == 20.0 and st["max"] == 60.0
    assert (st["model_p50"], st["model_max"], st["model_over_50"]) == (14.0, 45.0, 0)
    assert (st["rest_p50"], st["rest_max"]) == (15.0, 16.0)
    # a step's models alone bound its time from below, so their percentiles do too
    assert st["model_p99"] <= st["p99"]


def test_floor_groups_steps_by_models_and_regularization_repeats():
    # step 0: 1 model, plain (2 backward sweeps for 1 iteration); step 1: 1 model with two
    # regularization repeats (4 sweeps); step 2: 3 models, plain (4 sweeps for 3 iterations)
    reps = [record(wall=[22.0, 28.0, 57.0], models=[1, 1, 3], sweeps=[1, 1, 3],
                   backward=[2, 4, 4], model_cpu=[14.0, 15.0, 41.0]),
            record(wall=[26.0, 30.0, 63.0], models=[1, 1, 3], sweeps=[1, 1, 3],
                   backward=[2, 4, 4], model_cpu=[16.0, 17.0, 44.0])]
    lines = tables.floor_table({"v": reps})
    rows = [line for line in lines if line.startswith("| v |")]
    assert rows == [
        "| v | 1 | no | 1 | 22.0 | 24.0 | 26.0 | 22.0 / 26.0 | 1 / 0 | 14.0 / 16.0 |",
        "| v | 1 | yes | 1 | 28.0 | 29.0 | 30.0 | 28.0 / 30.0 | 2 / 0 | 15.0 / 17.0 |",
        "| v | 3 | no | 1 | 57.0 | 60.0 | 63.0 | 57.0 / 63.0 | 2 / 2 | 41.0 / 44.0 |",
    ]
    # each repeat's slowest steps, slowest first, with their models
    assert "- v: 2 (3); 1 (1); 0 (1) | 2 (3); 1 (1); 0 (1)" in lines


def test_floor_tolerates_a_group_missing_from_a_repeat():
    # the second repeat never repeated a sweep: its (1 model, repeats) group is empty
    reps = [record(wall=[22.0, 28.0], models=[1, 1], sweeps=[1, 1], backward=[2, 4],
                   model_cpu=[14.0, 15.0]),
            record(wall=[24.0, 26.0], models=[1, 1], sweeps=[1, 1], backward=[2, 2],
                   model_cpu=[14.0, 15.0])]
    rows = [line for line in tables.floor_table({"v": reps}) if line.startswith("| v |")]
    assert rows == [
        "| v | 1 | no | 1.5 | 22.0 | 24.0 | 26.0 | 22.0 / 25.0 | 1 / 0 | 14.0 / 15.0 |",
        "| v | 1 | yes | 0.5 | 28.0 | 28.0 | 28.0 | 28.0 / 28.0 | 1 / 0 | 15.0 / 15.0 |",
    ]


def test_floor_skips_records_without_the_work():
    old = {"wall": [1.0], "cpu": [1.0], "sweeps": [1]}  # a JSON file older than the columns
    assert [line for line in tables.floor_table({"old": [old]}) if line.startswith("| old")] == []


@pytest.mark.parametrize("with_baseline", [True, False])
def test_table_renders_every_row_and_the_floor(with_baseline):
    r = record(wall=[30.0, 60.0], models=[1, 3], sweeps=[1, 3], backward=[2, 4],
               model_cpu=[14.0, 45.0])
    runs = {"rhddp": [r]}
    if with_baseline:
        runs = {"baseline": [r], **runs}
    args = argparse.Namespace(links=10, steps=2, jump=1, baseline_rev="abc", threads=1)
    lines, out = tables.deadline_table(args, runs, 1)
    header = next(line for line in lines if line.startswith("| variant | p50"))
    body = [line for line in lines if line.startswith("| rhddp |")]
    assert header.count("|") == body[0].count("|")  # one cell per column
    assert any(line.startswith("Steps by their work") for line in lines)
    assert ("paired_ratio" in out["stats"]["rhddp"]) == with_baseline


def test_converged_cap_is_the_receding_default():
    from rhddp import RecedingSettings

    assert bench.CONVERGED == RecedingSettings().warm_iterations


@pytest.mark.parametrize(("name", "threads"), [
    ("bench_receding_deadline", 1), ("bench_receding_deadline_full_ddp", 1),
    ("bench_receding_deadline_T1", 1), ("bench_receding_deadline_T2", 2)])
def test_json_rerender_reproduces_the_published_tables(tmp_path, capsys, name, threads):
    # docs/performance.md cites docs/results/bench_receding_deadline.md as re-rendered from
    # its JSON file: the command's defaults must give it byte for byte (and the full DDP
    # run's file, whose rows the same code renders)
    src = REPO / "docs" / "results" / name
    out = tmp_path / "deadline.md"
    args = bench.parser().parse_args(["--from-json", str(src.with_suffix(".json")),
                                      "--threads", str(threads)])
    rows, _ = bench.deadline(args)
    bench.report([rows], args.threads, str(out))
    assert out.read_bytes() == src.with_suffix(".md").read_bytes()


def test_q_models_choose_the_rows_and_the_default_keeps_collocations():
    default = bench.rows_of(bench.parser().parse_args([]))
    assert [name for name, *_ in default] == [
        "baseline", "rhddp", "rhddp, ≤ 1 sweeps", "rhddp, ≤ 2 sweeps",
        "rhddp, ≤ 1 sweeps, warm regularization"]
    assert not any(full for *_, full in default)
    both = bench.rows_of(bench.parser().parse_args(["--q-models", "collocation", "full",
                                                    "--no-baseline"]))
    full = [(name, warm) for name, warm, _, is_full in both if is_full]
    assert full == [("rhddp, full DDP, converged", bench.CONVERGED),
                    ("rhddp, full DDP, ≤ 1 sweeps", 1)]
    assert [name for name, *_ in both][:1] == ["rhddp"]


def test_header_names_full_ddp_only_when_its_rows_are_there():
    r = record(wall=[30.0], models=[1], sweeps=[1], backward=[2], model_cpu=[14.0])
    args = argparse.Namespace(links=10, steps=1, jump=1, baseline_rev="abc", threads=1)
    head = tables.deadline_table(args, {"rhddp": [r]}, 1)[0][0]
    assert "10 links, collocation, one swimmer" in head
    head = tables.deadline_table(args, {"rhddp": [r], "rhddp, full DDP, converged": [r]}, 1)[0][0]
    assert "collocation and full DDP" in head


def test_goals_table_states_each_goal_measured_and_scaled():
    # a converged row's p99 against 50 ms and a capped row's worst step against 25 ms, scaled
    # by the run's kernel throughput over 1.0e6 steps/s; process CPU over wall, all steps
    conv = record(wall=[30.0, 60.0], models=[1, 3], sweeps=[1, 3], backward=[2, 4],
                  model_cpu=[14.0, 45.0])
    conv["process_cpu"] = [45.0, 90.0]
    capped = record(wall=[20.0, 30.0], models=[1, 1], sweeps=[1, 1], backward=[2, 2],
                    model_cpu=[13.0, 14.0])
    runs = {"rhddp": [conv], "rhddp, ≤ 1 sweeps": [capped]}
    throughput = {"links": 10, "coordinates": "absolute", "threads": 1, "samples": 8192,
                  "calls": 20, "before": 7.9e5, "after": 8.1e5, "steps_per_s": 8.0e5}
    args = argparse.Namespace(links=10, steps=2, jump=1, baseline_rev="abc", threads=2)
    lines, out = tables.deadline_table(args, runs, 1, throughput)
    assert out["throughput"] == throughput
    assert any(line.startswith("Kernel throughput") and "8e+05 steps/s" in line
               for line in lines)
    rows = [line for line in lines if "ms |" in line and line.startswith("| rhddp")]
    assert rows == ["| rhddp | p99 < 50 ms | 60.0 | 48.0 | no / yes | 1.50 |",
                    "| rhddp, ≤ 1 sweeps | max < 25 ms | 30.0 | 24.0 | no / yes | - |"]
    # without the throughput (an older file) neither the table nor the key
    lines, out = tables.deadline_table(args, runs, 1)
    assert "throughput" not in out and not any("Kernel throughput" in line for line in lines)


def test_json_with_the_throughput_rerenders_its_goals(tmp_path):
    r = record(wall=[30.0, 40.0], models=[1, 1], sweeps=[1, 1], backward=[2, 2],
               model_cpu=[14.0, 15.0])
    throughput = {"links": 10, "coordinates": "absolute", "threads": 1, "samples": 8192,
                  "calls": 20, "before": 1.2e6, "after": 1.2e6, "steps_per_s": 1.2e6}
    src = tmp_path / "run.json"
    src.write_text(bench.json.dumps({"command": "x", "runs": {"rhddp": [r]},
                                     "throughput": throughput}))
    rows, out = bench.deadline(bench.parser().parse_args(["--from-json", str(src)]))
    assert "| rhddp | p99 < 50 ms | 40.0 | 48.0 | yes / yes | - |" in rows
    assert out["throughput"] == throughput
