"""``python -m analysis.studies.divergence``: run (or resume) the divergence study, the
pipeline's four sweeps of ``experiment=divergence_study`` (:mod:`.sweep`; finished runs are
reused), or with ``--rlpy`` the RLPy/GRL variant's study (:data:`.study.RLPY`, its own files
under ``--study-out``).

    python -m analysis.studies.divergence [--quick] [--out outputs] [--jobs 2]
    python -m analysis.studies.divergence --rlpy --study-out outputs/analysis/divergence-study-rlpy
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
from pathlib import Path


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("outputs"),
                    help="the pipeline's out_dir (runs under <out>/run/divergence_study*)")
    ap.add_argument("--quick", action="store_true", help="the quick profile's study (minutes)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                    help="processes side by side (the joblib launcher; 1: one process)")
    ap.add_argument("--rlpy", action="store_true",
                    help="the RLPy/GRL variant's study instead (torch backend; slow)")
    ap.add_argument("--study-out", type=Path,
                    default=Path("outputs/analysis/divergence-study-rlpy"),
                    help="--rlpy: the variant study's directory")
    ap.add_argument("--equations", choices=["exact", "rlpy"],
                    help="--rlpy: override the variant's equations")
    ap.add_argument("--reward-form", choices=["paper", "rlpy"],
                    help="--rlpy: override the variant's reward")
    ap.add_argument("--links", type=int, nargs="+", help="--rlpy: link counts")
    ap.add_argument("--seeds", type=int, nargs="+", help="--rlpy: library seeds")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[%(asctime)s][%(name)s] %(message)s",
                        datefmt="%H:%M:%S")
    if not a.rlpy:
        os.environ["RHDDP_STUDY_JOBS"] = str(a.jobs)
        from analysis.all import PROFILES, run_study

        run_study(PROFILES["quick" if a.quick else "default"], a.out.resolve())
        return
    from analysis.studies.divergence.cache import run
    from analysis.studies.divergence.study import RLPY

    study = RLPY
    for field, value in (("links", a.links), ("seeds", a.seeds)):
        if value:
            study = dataclasses.replace(study, **{field: tuple(value)})
    if a.equations:
        study = dataclasses.replace(study, equations=a.equations)
    if a.reward_form:
        study = dataclasses.replace(study, reward_form=a.reward_form)
    run(a.study_out, study)


if __name__ == "__main__":
    main()
