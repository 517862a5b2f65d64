"""Every analysis script on a tiny dataset made by the pipeline, end to end.

``python -m analysis.all --profile tiny`` (in process): tiny runs of every experiment (the
``tiny`` preset with overrides) into ``tmp_path``, then every figure script, then the results
page. Checks: each script wrote its PNG and PDF and its section of ``numbers.json``; the page
has every field filled; a second call reuses every run; a script runs on its own from the
command line; each script is a percent-format notebook for jupytext.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from analysis import all as analysis_all
from analysis import results

REPO = Path(__file__).resolve().parents[1]
FIGURES = ["fig1a", "fig1b", "fig2a", "fig2b", "divergence", "divergence_rlpy", "sweeps",
           "convergence", "links", "speed", "library_growth"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("analysis")
    out, figures, page = root / "outputs", root / "figures", root / "results.md"
    argv = ["--profile", "tiny", "--out", str(out), "--figures", str(figures),
            "--results", str(page)]
    analysis_all.main(argv)
    return out, figures, page, argv


def test_every_script_makes_its_figure_and_numbers(tiny):
    _, figures, _, _ = tiny
    assert list(analysis_all.SCRIPTS) == FIGURES
    numbers = json.loads((figures / "numbers.json").read_text())
    for name in FIGURES:
        for ext in ("png", "pdf"):
            f = figures / f"{name}.{ext}"
            assert f.is_file() and f.stat().st_size > 1000, f
        assert name in numbers, name
    assert numbers["run"]["profile"] == "tiny"
    # a few numbers from the tiny data, through the tested metrics
    assert numbers["divergence"]["per_links"]["3"]["single"] is not None
    # the variant study and its exact twin, side by side on the same episodes
    assert set(numbers["divergence_rlpy"]["verdicts"]) == {"exact", "rlpy", "rlpy_reward",
                                                          "rlpy_equations"}
    assert 0.0 <= numbers["fig1b"]["explained_3"] <= 1.0
    assert numbers["sweeps"]["overall"]["n"] > 0
    assert set(numbers["convergence"]["per_links"]["3"]) == {"derivatives", "collocation"}


def test_results_page_is_filled(tiny):
    _, figures, page, _ = tiny
    text = page.read_text()
    assert "{{" not in text and "}}" not in text
    for name in FIGURES:
        assert f"]({os.path.relpath(figures, page.parent)}/{name}.png)" in text
    assert "tiny" in text


def test_manifest_lists_finished_runs_and_a_second_call_reuses_them(tiny):
    out, figures, _, argv = tiny
    manifest = json.loads((out / "analysis" / "manifest-tiny.json").read_text())
    assert set(manifest) == set(FIGURES)
    dirs = {d for v in manifest.values() for d in v}
    assert dirs and all((Path(d) / "done.json").is_file() for d in dirs)
    # the divergence study: the finished runs of the tiny profile's four sweeps of
    # experiment=divergence_study, one directory each: 2 bases x 2 sizes x 3 limits x 2
    # metrics, the 8 runs with 2 substeps (2 bases x 2 sizes x 2 metrics), the 4 raw-metric
    # ones (2 sizes x 1 and 2 substeps), the 8 weight-check ones
    runs = manifest["divergence"]
    assert {Path(d).parent.name for d in runs} == {"divergence_study-tiny"}
    assert len(runs) == 24 + 8 + 4 + 8
    from experiments.readers import read_runs

    ep = read_runs(runs)
    assert ep.groupby("config_hash").episode.nunique().eq(8).all()
    assert set(ep.substeps) == {1, 2} and set(ep.metric) == {"folded", "wrapped", "raw"}
    # the RLPy/GRL variant: pipeline runs of experiment=divergence_rlpy, four names, each 2
    # bases x 2 sizes x 3 limits + 4 with substeps; the variant section in every run's config
    import yaml

    variant = manifest["divergence_rlpy"]
    configs = [yaml.safe_load((Path(d) / "config.yaml").read_text()) for d in variant]
    pairs = {(c["variant"]["equations"], c["variant"]["reward_form"]) for c in configs}
    assert pairs == {("rlpy", "rlpy"), ("exact", "paper"), ("exact", "rlpy"), ("rlpy", "paper")}
    assert {Path(d).parent.name for d in variant} == {
        f"divergence_rlpy-{k}-tiny" for k in ("exact", "rlpy", "rlpy_reward", "rlpy_equations")}
    assert len(variant) == 4 * (12 + 4)
    stamp = {d: (Path(d) / "done.json").stat().st_mtime_ns for d in dirs}
    analysis_all.main([*argv, "--only", "fig2b"])
    assert {d: (Path(d) / "done.json").stat().st_mtime_ns for d in dirs} == stamp


def test_a_complete_multirun_is_stamped_and_not_rerun(tiny, tmp_path):
    """Every multirun of the tiny profile finished and left its stamp; the stamp holds for the
    same command and sources, and not once a run it lists is gone or renamed by another
    config hash, nor for another command."""
    out, _, _, _ = tiny
    stamps = sorted((out / "analysis").glob("*.complete.json"))
    names = {s.name.removesuffix(".log.complete.json") for s in stamps}
    assert {f"{sw}-tiny" for sw in ("divergence_study", "divergence_study_substeps",
                                    "solver_convergence", "solver_speed",
                                    "receding_speed")} <= names
    assert {f"divergence_rlpy-{k}_divergence_rlpy-tiny" for k in ("exact", "rlpy")} <= names
    stamp = out / "analysis" / "solver_speed-tiny.log.complete.json"
    st = json.loads(stamp.read_text())
    sweep_dir = out / "solver_runs" / "solver_speed-tiny"
    assert len(st["runs"]) == 4  # links 3, 4 x both Q-models
    assert analysis_all._stamp_holds(stamp, st["key"], sweep_dir)
    other = {**st["key"], "command": [*st["key"]["command"], "measure.iterations=2"]}
    assert not analysis_all._stamp_holds(stamp, other, sweep_dir)
    assert not analysis_all._stamp_holds(stamp, {**st["key"], "sources": "x"}, sweep_dir)
    copy = tmp_path / "stamp.json"
    name = next(iter(st["runs"]))
    copy.write_text(json.dumps({**st, "runs": {**st["runs"], name: "00000000"}}))
    assert not analysis_all._stamp_holds(copy, st["key"], sweep_dir)
    copy.write_text(json.dumps({**st, "runs": {**st["runs"], "gone_1234abcd": "1234abcd"}}))
    assert not analysis_all._stamp_holds(copy, st["key"], sweep_dir)


def test_a_script_runs_on_its_own(tiny):
    out, _, _, _ = tiny
    manifest = json.loads((out / "analysis" / "manifest-tiny.json").read_text())
    figs = out / "alone"
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, "-m", "analysis.fig1a", "--figures", str(figs), "--data",
         *manifest["fig1a"]], cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert (figs / "fig1a.png").is_file()
    assert json.loads((figs / "numbers.json").read_text())["fig1a"]["horizon"] == 40


def test_online_ceiling_compares_online_and_library_on_the_same_episodes(tiny):
    """The online diagnostic (analysis.studies.divergence.online_ceiling) on the tiny study:
    an online pipeline run on episodes 2-4 of the tiny study's episodes, and the libraries'
    reach on those same episodes, against the study's episodes table read directly."""
    import numpy as np

    from analysis.jobs import run_job
    from analysis.studies.divergence import online_ceiling
    from analysis.studies.divergence.sweep import sweep_dir
    from experiments.readers import finished_runs, read_runs

    out = tiny[0]
    common = analysis_all.PROFILES["tiny"].divergence["common"]
    run = run_job("run", [*online_ceiling.online_overrides(3, 2, 3, out), *common,
                          "runtime.record=false"])
    study = sweep_dir(out, "-tiny")
    got = online_ceiling.compare([run], [study], 3)
    assert (got["first_episode"], got["episodes"]) == (2, 3)
    on = read_runs([run], "episodes")
    assert on.episode.tolist() == [2, 3, 4]
    assert got["online"]["reached"] == round(float(np.isfinite(on.time_to_target).mean()), 4)
    ep = read_runs(finished_runs([study]), "episodes")
    ep = ep[(ep.metric == "folded") & ep.torque_limit.isna() & ep.angular_velocity_limit.isna()
            & (ep.substeps == 1) & (ep.target_weight == 1.0) & ep.episode.isin([2, 3, 4])
            & (ep.n_links == 3)].drop_duplicates(["config_hash", "episode"])
    assert set(got["library"]) == {str(s) for s in ep.library_size.unique()}
    for size, g in ep.groupby("library_size"):
        row = got["library"][str(size)]
        assert row["episodes"] == len(g)
        assert row["reached"] == round(float(np.isfinite(g.time_to_target).mean()), 4)


@pytest.mark.parametrize("name", FIGURES)
def test_scripts_are_percent_notebooks(name):
    jupytext = pytest.importorskip("jupytext")
    nb = jupytext.read(REPO / "analysis" / f"{name}.py")
    kinds = [c.cell_type for c in nb.cells]
    assert kinds[0] == "markdown" and kinds.count("code") >= 2


def test_results_fill_formats_and_marks_missing_values():
    numbers = {"a": {"x": 0.25, "n": None, "l": [1, 2]}}
    text = results.fill("{{a.x:.1%}} {{a.n:.2f}} {{a.y}} {{a.l.1}} {{figures}}", numbers, "f")
    assert text == "25.0% n/a n/a 2 f"
