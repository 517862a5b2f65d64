"""``python -m analysis.studies.divergence``: run (or resume) the divergence study, the
pipeline's four sweeps of ``experiment=divergence_study`` (:mod:`.sweep`; finished runs are
reused), or with ``--rlpy`` the RLPy/GRL variant's: the sweeps of
``experiment=divergence_rlpy`` once for each of the four equations-and-reward pairs
(:data:`analysis.all.VARIANTS`).

    python -m analysis.studies.divergence [--quick] [--out outputs] [--jobs 2] [--rlpy]
"""

from __future__ import annotations

import argparse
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
                    help="the RLPy/GRL variant's sweeps instead")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[%(asctime)s][%(name)s] %(message)s",
                        datefmt="%H:%M:%S")
    os.environ["RHDDP_STUDY_JOBS"] = str(a.jobs)
    from analysis.all import PROFILES, run_study, run_variant

    (run_variant if a.rlpy else run_study)(PROFILES["quick" if a.quick else "default"],
                                           a.out.resolve())


if __name__ == "__main__":
    main()
