"""The nearest-neighbour library controller per control step: ``LibraryController`` for
``--swimmers`` swimmers (default 1024) against a ``--points``-point library (default 10,000,
trajectory-like: seeded random walks in internal coordinates), 10 links, the KD-tree query
against brute force; median of ``--repeats`` calls after one untimed call.

    python benchmarks/bench_controller.py [--links 10] [--points 10000] [--swimmers 1024]
        [--methods kdtree brute] [--repeats 20] [--threads 1] [--out FILE]
"""

from __future__ import annotations

import argparse

from _common import median_time, report, set_threads, trajectory_library

from rhddp import LibraryController


def nn_time(points: int, queries: int, d: int, method: str, repeats: int = 20) -> float:
    """Median seconds of one ``LibraryController(lib, method=method)`` call on ``queries``
    states of a ``points``-point ``d``-link library."""
    lib, q = trajectory_library(points, queries, d)
    ctl = LibraryController(lib, method=method)
    return median_time(lambda: ctl(q), repeats)


def controller_table(args: argparse.Namespace) -> list[str]:
    """The table lines: one row per nearest-neighbour method."""
    lines = ["| controller | swimmers | library points | median per step (ms) |",
             "|---|---|---|---|"]
    for method in args.methods:
        t = nn_time(args.points, args.swimmers, args.links, method, args.repeats)
        lines.append(f"| nearest neighbour ({method}), {args.links} links | {args.swimmers} | "
                     f"{args.points:,} | {1e3 * t:.2f} |")
        print(lines[-1], flush=True)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--points", type=int, default=10_000, help="library points")
    ap.add_argument("--swimmers", type=int, default=1024, help="queries per control step")
    ap.add_argument("--methods", nargs="+", default=["kdtree", "brute"])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None, help="write the table here (markdown)")
    args = ap.parse_args()
    set_threads(args.threads)
    report([controller_table(args)], args.threads, args.out)


if __name__ == "__main__":
    main()
