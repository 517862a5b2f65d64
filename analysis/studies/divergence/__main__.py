"""``python -m analysis.studies.divergence``: run (or resume) the divergence study
(:mod:`.study`) into ``--out``.

    python -m analysis.studies.divergence --out outputs/analysis/divergence-study [--quick]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
from pathlib import Path

from analysis.studies.divergence.cache import run
from analysis.studies.divergence.study import MAIN, QUICK, RLPY
from analysis.studies.divergence.study import __doc__ as study_doc


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence",
                                 description=study_doc.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("outputs/analysis/divergence-study"))
    ap.add_argument("--quick", action="store_true", help="a small study (minutes)")
    ap.add_argument("--rlpy", action="store_true",
                    help="the RLPy/GRL equations and reward (torch backend; slow)")
    ap.add_argument("--equations", choices=["exact", "rlpy"],
                    help="override the study's equations (e.g. --rlpy --equations exact: "
                         "the variant's reward alone)")
    ap.add_argument("--reward-form", choices=["paper", "rlpy"],
                    help="override the study's reward")
    ap.add_argument("--branches", action=argparse.BooleanOptionalAction, default=None,
                    help="every second extra trajectory a branch (rhddp.receding."
                         "branch_starts); default: all extras start at rest")
    ap.add_argument("--refine", action=argparse.BooleanOptionalAction, default=None,
                    help="half of each size step's extras refined (rhddp.refine); default: "
                         "on for the main study, off for --rlpy")
    ap.add_argument("--links", type=int, nargs="+")
    ap.add_argument("--seeds", type=int, nargs="+")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[%(asctime)s][%(name)s] %(message)s",
                        datefmt="%H:%M:%S")
    study = QUICK if a.quick else RLPY if a.rlpy else MAIN
    if a.links:
        study = dataclasses.replace(study, links=tuple(a.links))
    if a.seeds:
        study = dataclasses.replace(study, seeds=tuple(a.seeds))
    if a.equations:
        study = dataclasses.replace(study, equations=a.equations)
    if a.reward_form:
        study = dataclasses.replace(study, reward_form=a.reward_form)
    if a.branches is not None:
        study = dataclasses.replace(study, branches=a.branches,
                                    refine=study.refine and not a.branches)
    if a.refine is not None:
        study = dataclasses.replace(study, refine=a.refine)
    run(a.out, study)


if __name__ == "__main__":
    main()
