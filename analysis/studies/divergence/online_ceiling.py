"""Online receding-horizon DDP on the divergence study's episodes: what a controller that
re-solves at every step reaches, the ceiling for a library's reach (docs/studies/divergence.md).

    python -m analysis.studies.divergence.online_ceiling [--links 3 5 10]
        [--first 0 32 ...] [--count 32] [--out outputs] [--no-run] [--results docs/results]

Both sides are pipeline runs, compared episode by episode. The online side is the runs of
``python -m experiments.run -m experiment=divergence_online swimmer.n_links=<links>
online.first=<first,...> online.count=<count>`` (run here on the joblib launcher, one process
per core, finished runs reused; ``MPCController`` with the study's receding settings on the
study's episodes ``first`` … ``first + count − 1`` of each chunk, no limits), every finished
online run of the link count pooled; the library side is the study's own
runs of that link count (``<out>/run/divergence_study``: folded metric, no limits, one RK4
substep, read through :mod:`.sweep`), on the same episodes. Prints (and with ``--results``
writes ``online_ceiling_d<links>.json``) one JSON object per link count: the fraction of
those episodes that reached the last target (0.3 m) and that diverged, online and per library
size (the library seeds and bases pooled), and the online runs' seconds.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def online_overrides(links: int, first: int, count: int, out: Path) -> list[str]:
    """The online run's command-line overrides."""
    return ["experiment=divergence_online", f"swimmer.n_links={links}", f"online.first={first}",
            f"online.count={count}", f"out_dir={out}", "runtime.threads=1"]


def compare(online_dirs: list[Path], study_dirs: list[Path], links: int) -> dict:
    """Reach and divergence of the online runs ``online_dirs`` (chunks of the episodes) and of
    the study's libraries of ``links`` links on the online runs' episodes."""
    import numpy as np

    from analysis.studies.divergence import sweep
    from experiments.readers import read_done, read_runs

    on = read_runs(online_dirs, "episodes").drop_duplicates("episode")
    ids = set(int(e) for e in on.episode)
    lib = sweep.read(study_dirs)
    lib = lib[(lib.n_links == links) & (lib.metric == "folded") & (lib.limits == "none")
              & lib.episode.isin(ids)]
    by_size = {}
    for size, g in lib.groupby("library_size"):
        by_size[str(int(size))] = {"reached": round(float(g.reached.mean()), 4),
                                   "diverged": round(float(g.diverged.mean()), 4),
                                   "episodes": int(len(g))}
    seconds = sum(read_done(d).get("wall_time_s", 0.0) for d in online_dirs)
    return {"links": links, "first_episode": min(ids), "episodes": len(ids),
            "online": {"reached": round(float(np.isfinite(on.time_to_target).mean()), 4),
                       "diverged": round(float(on.diverged.mean()), 4),
                       "seconds": round(seconds, 1)},
            "library": by_size}


def command(links: list[int], firsts: list[int], count: int, out: Path, jobs: int
            ) -> list[str]:
    """The online runs' multirun: every link count and chunk, ``jobs`` processes."""
    from analysis.studies.divergence.sweep import launcher

    return [sys.executable, "-m", "experiments.run", "-m", "experiment=divergence_online",
            "swimmer.n_links=" + ",".join(map(str, links)),
            "online.first=" + ",".join(map(str, firsts)), f"online.count={count}",
            f"out_dir={out}", "runtime.threads=1", *launcher(jobs)]


def online_runs(out: Path, links: int) -> list[Path]:
    """The finished online runs of ``links`` links in ``<out>/run/divergence_online``."""
    import yaml

    from experiments.readers import finished_runs

    return [r for r in finished_runs([Path(out) / "run" / "divergence_online"])
            if yaml.safe_load((r / "config.yaml").read_text())["swimmer"]["n_links"] == links]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence.online_ceiling",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, nargs="+", default=[10])
    ap.add_argument("--first", type=int, nargs="+", default=[0],
                    help="the chunks' first episodes")
    ap.add_argument("--count", type=int, default=32, help="episodes per chunk")
    ap.add_argument("--out", type=Path, default=Path("outputs"), help="the pipeline's out_dir")
    ap.add_argument("--no-run", action="store_true", help="read the finished runs only")
    ap.add_argument("--results", type=Path, default=None,
                    help="also write <results>/online_ceiling_d<links>.json")
    a = ap.parse_args(argv)
    from analysis.all import _multirun
    from analysis.studies.divergence import sweep

    out = a.out.resolve()
    study = [d for d in (sweep.sweep_dir(out, ""),) if d.is_dir()]
    if not study:
        raise SystemExit(f"no divergence-study runs in {out}/run: run the study first "
                         "(python -m analysis.studies.divergence)")
    if not a.no_run:
        _multirun(command(a.links, a.first, a.count, out, sweep.jobs()),
                  out / "analysis" / "divergence_online.log", "the online runs",
                  out / "run" / "divergence_online")
    for d in a.links:
        runs = online_runs(out, d)
        if not runs:
            raise SystemExit(f"no finished online runs of {d} links in {out}")
        text = json.dumps(compare(runs, study, d), indent=1)
        print(text)
        if a.results is not None:
            a.results.mkdir(parents=True, exist_ok=True)
            (a.results / f"online_ceiling_d{d}.json").write_text(text + "\n")


if __name__ == "__main__":
    main()
