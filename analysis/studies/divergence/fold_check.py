"""How should the library policy treat a relative angle far from the stored point's? A
diagnostic of the divergence study (docs/studies/divergence.md), behind the default
``"folded"`` metric and its :data:`rhddp.library.FOLD_FROM`.

    python -m analysis.studies.divergence.fold_check [--links 10] [--seed 0]
        [--variants wrapped folded:0.6 ...] [--cache outputs/analysis/divergence-study] [--out FILE]

On the study's libraries of one link count and seed (every base and size, the study's own
cache: pass its directory) and its episodes, without limits and under the paper's
angular-velocity limit (2 rad/s at the joints), the nearest point is the wrapped metric's
and the policy ``u_j + K_j g(dz)`` differs only in ``g``, applied to each wrapped
relative-angle difference ``w`` (the other coordinates are untouched):

- ``wrapped``: ``g(w) = w`` (jumps by ``2π`` at half a turn, largest there);
- ``folded:c``: :func:`rhddp.library.folded_difference` with ``fold_from = c``: ``w`` up to
  ``c·π``, then linearly back to 0 at ``π`` (continuous, at most ``c·π``);
- ``clipped:c``: ``w`` clipped to ``±c·π`` (bounded like ``folded:c`` but still jumping by
  ``2cπ`` at half a turn): tells the size of the correction from its jump.

Prints (and with ``--out`` writes) one JSON object: per variant and limit, the diverged
episodes in all, and per library size the diverged count and the fraction that reached the
last target.
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

KINDS = ("wrapped", "folded", "clipped")


def parse_variant(text: str) -> tuple[str, float | None]:
    """``"wrapped"``, ``"folded:c"`` or ``"clipped:c"`` with ``0 < c < 1`` -> (kind, c)."""
    kind, _, c = text.partition(":")
    if kind not in KINDS or (kind == "wrapped") != (c == ""):
        raise ValueError(f"a variant is 'wrapped', 'folded:C' or 'clipped:C', got {text!r}")
    if kind == "wrapped":
        return kind, None
    try:
        value = float(c)
    except ValueError:
        raise ValueError(f"the C of variant {text!r} is not a number") from None
    if not 0.0 < value < 1.0:
        raise ValueError(f"the C of variant {text!r} must lie in (0, 1)")
    return kind, value


def variant_library(lib, kind: str, c: float | None):
    """A copy of ``lib`` whose :meth:`~rhddp.library.TrajectoryLibrary.difference` (the
    policy's and value model's ``dz``) applies the variant's ``g``; the search is unchanged."""
    import torch

    from rhddp.library import TrajectoryLibrary, folded_difference, wrapped_difference

    if kind == "wrapped":
        return lib

    class Variant(TrajectoryLibrary):
        def difference(self, z, j, metric="wrapped"):
            zj = self.z[j]
            if kind == "folded":
                return folded_difference(z, zj, self.period, c)
            w = wrapped_difference(z, zj, self.period)
            half = self.period.to(w.dtype) / 2
            return torch.where(half > 0, torch.maximum(torch.minimum(w, c * half), -c * half),
                               w)

    out = copy.copy(lib)
    out.__class__ = Variant
    return out


def main(argv: list[str] | None = None) -> None:
    import torch

    from analysis.studies.divergence.episodes import run_episodes
    from analysis.studies.divergence.libraries import base_library, pooled
    from analysis.studies.divergence.study import LIMITS, MAIN, extras
    from rhddp.library import FOLD_FROM

    ap = argparse.ArgumentParser(prog="python -m analysis.studies.divergence.fold_check",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--variants", nargs="+",
                    default=["wrapped", "folded:0.5", "folded:0.6", "folded:0.75", "clipped:0.5"])
    ap.add_argument("--cache", type=Path, default=Path("outputs/analysis/divergence-study"))
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    try:
        variants = {v: parse_variant(v) for v in a.variants}
    except ValueError as e:
        ap.error(str(e))
    torch.set_num_threads(1)
    study = MAIN
    a.cache.mkdir(parents=True, exist_ok=True)
    pool = pooled(study, a.links, a.seed, a.cache)
    sw, spec = pool[:2]
    limits = [lim for lim in LIMITS if lim[0] == "none" or lim[0].startswith("angular")]
    res = {v: {lim[0]: {"diverged": 0, "episodes": 0, "by_size": {}} for lim in limits}
           for v in variants}
    for bi, _base in enumerate(study.bases):
        lib_all, _ = base_library(study, a.links, a.seed, bi, a.cache, pool)
        for size in study.sizes:
            lib = lib_all.subset([bi, *extras(study, size)])
            for v, (kind, c) in variants.items():
                for lim in limits:
                    ep = run_episodes(spec, sw, variant_library(lib, kind, c), lim, "wrapped")
                    r = res[v][lim[0]]
                    r["diverged"] += int(ep["diverged"].sum())
                    r["episodes"] += int(ep["diverged"].size)
                    s = r["by_size"].setdefault(str(size), {"diverged": 0, "reached": 0,
                                                            "episodes": 0})
                    s["diverged"] += int(ep["diverged"].sum())
                    s["reached"] += int(ep["reached"].sum())
                    s["episodes"] += int(ep["reached"].size)
    for v in res.values():
        for r in v.values():
            for s in r["by_size"].values():
                s["reached_fraction"] = round(s.pop("reached") / s["episodes"], 4)
    text = json.dumps({"links": a.links, "seed": a.seed, "fold_from_default": FOLD_FROM,
                       "limit": limits[1][0], "variants": res}, indent=1)
    print(text)
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
