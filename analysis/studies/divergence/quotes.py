"""The numbers the study page (docs/studies/divergence.md) quotes from the diagnostics' files.

Each diagnostic of :mod:`analysis.studies.divergence` writes a JSON file into docs/results/
(its command is on the page beside each quote); :func:`numbers` reads them and gives every
value the page's template (``analysis/studies/divergence/page_template.md``) names, under
``files.<group>.<key>``. A value quoted per seed is one string, the seeds' values joined by
`` / `` (seeds 0 / 1 / 2), formatted as the page shows them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

SEEDS = (0, 1, 2)


def _load(results: Path, name: str) -> dict:
    return json.loads((results / f"{name}.json").read_text())


def _slash(values) -> str:
    return " / ".join(str(v) for v in values)


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def _se(p: float, n: int) -> str:
    """The standard error of a fraction ``p`` of ``n`` episodes, in points."""
    return f"{100 * (p * (1 - p) / n) ** 0.5:.1f}"


def crossings(results: Path) -> dict[str, Any]:
    """``angvel_crossings_*.json`` (:mod:`.jump_crossings`): 10 links, seeds 0-2, at 2 and
    5 rad/s (seed 2 also at 10), and 5 links seed 2."""
    two = [_load(results, f"angvel_crossings_d10_s{s}") for s in SEEDS]
    five = [_load(results, f"angvel_crossings_d10_s{s}_w5") for s in SEEDS]
    d5 = _load(results, "angvel_crossings_d5_s2")
    w10 = _load(results, "angvel_crossings_d10_s2_w10")
    first = [r["first_crossing_step"] for r in two]
    torque = [r["reasons"].get("TORQUE", 0) for r in two]
    return {
        "episodes": two[0]["episodes"],
        "torque": _slash(torque), "total": sum(torque),
        "angvel": _slash(r["reasons"].get("ANGULAR_VELOCITY", 0) for r in two),
        "max_torque_lifted": max(r["torque_bound_lifted"]["max_torque"] for r in two),
        "longest": max(r["torque_bound_lifted"]["longest_crossing_steps"] for r in [*two, d5]),
        "over_half_pi": sum(f["shape_rad_over_pi_half"] for f in first),
        "crossed_then_diverged": sum(r["torque_bound_lifted"]["crossed_then_diverged"]
                                     for r in [*two, d5]),
        "d5": d5["reasons"].get("TORQUE", 0),
        "rel_ang": sum(f["largest_part"].get("REL_ANG", 0) for f in first),
        "shape_median": _slash(f["shape_rad_median"] for f in first),
        "after_jump": _slash(f["after_a_jump"] for f in first),
        "after_jump_total": sum(f["after_a_jump"] for f in first),
        "switched_total": sum(f["switched_trajectory"] for f in first),
        "over_2": _slash(_pct(r["library_points_over_limit"]) for r in two),
        "d5_over_2": _pct(d5["library_points_over_limit"]),
        "diverged_5": _slash(r["diverged"] for r in five),
        "diverged_2": _slash(r["diverged"] for r in two),
        "reached_5": _slash(r["reached"] for r in five),
        "reached_2": _slash(r["reached"] for r in two),
        "over_5": _slash(_pct(r["library_points_over_limit"]) for r in five[:2]),
        "w10_diverged": w10["diverged"], "w10_reached": w10["reached"],
        "blow_ups": _slash(r["blow_ups"] for r in two),
        "blow_ups_with_substeps": _slash(r["blow_ups_with_substeps"] for r in two),
        "substeps": two[0]["substeps"],
    }


def limited(results: Path) -> dict[str, Any]:
    """``limited_library.json`` (:mod:`.limited_library`): per seed, the study's libraries
    (``plain``) and those swum under the limit (``limited``), with the wrapped policy (keys
    ``<library>_<limit>_<count>``) and the folded one (``folded_<library>_<limit>_<count>``)."""
    rows = json.loads((results / "limited_library.json").read_text())["rows"]

    def get(lib: str, metric: str, lim: str, key: str) -> str:
        return _slash(r[lib][metric][lim][key] for r in rows)

    out = {"episodes": rows[0]["plain"]["wrapped"]["none"]["episodes"],
           "limited_over_limit": _slash(_pct(r["limited"]["points_over_limit"]) for r in rows),
           "plain_over_limit": _slash(_pct(r["plain"]["points_over_limit"]) for r in rows)}
    for metric, prefix in (("wrapped", ""), ("folded", "folded_")):
        out.update({f"{prefix}{lib}_{lim}_{key}": get(lib, metric, lim, key)
                    for lib in ("plain", "limited") for lim in ("none", "limit")
                    for key in ("diverged", "reached")})
    return out


#: The fold check's rows as the page's table lists them: (variant key, file).
FOLD_ROWS = tuple((v, "fold_check_d10_s0") for v in (
    "wrapped", "folded:0.75", "folded:0.6", "folded:0.5", "clipped:0.75", "clipped:0.5"))


def fold(results: Path) -> dict[str, Any]:
    """``fold_check_d10_s0*.json`` (:mod:`.fold_check`): each policy variant's divergences
    without limits and under the angular-velocity limit, and its reach with 21 trajectories
    (no limits), keyed by the variant with ``:`` and ``.`` as ``_``."""
    out: dict[str, Any] = {}
    for key, name in FOLD_ROWS:
        data = _load(results, name)
        v = data["variants"][key]
        out[key.replace(":", "_").replace(".", "_")] = {
            "none": v["none"]["diverged"], "limit": v[data["limit"]]["diverged"],
            "reached_21": _pct(v["none"]["by_size"]["21"]["reached_fraction"]),
            "reached_21_limit": _pct(v[data["limit"]]["by_size"]["21"]["reached_fraction"]),
            "episodes_21": v["none"]["by_size"]["21"]["episodes"],
            "episodes": v["none"]["episodes"]}
    # the standard error (points) of the default's reach with 21 trajectories
    d = _load(results, "fold_check_d10_s0")["variants"]["folded:0.6"]["none"]["by_size"]["21"]
    out["se_21"], out["episodes_21"] = _se(d["reached_fraction"], d["episodes"]), d["episodes"]
    return out


def limit_rules(results: Path) -> dict[str, Any]:
    """``limit_rules_d10.json`` (:mod:`.limit_rules`): each rule's reach over the library
    sizes (min-max, %) and diverged episodes in all, and the torque-limited single
    trajectories' divergences with 1 and with 5 RK4 substeps, all bases."""
    data = _load(results, "limit_rules_d10")

    def span(rule: str) -> str:
        r = [100 * v["reached"] for v in data["rules"][rule].values()]
        return f"{min(r):.0f}-{max(r):.0f}"

    t = data["torque_limit_single_trajectory"]
    bases = t["bases"].values()
    fine = max(int(k.split("_")[1]) for b in bases for k in b)  # diverged_<substeps>_substeps
    return {**{rule: span(rule) for rule in data["rules"]},
            **{f"{rule}_diverged": sum(v["diverged"] for v in data["rules"][rule].values())
               for rule in data["rules"]},
            "sizes": ", ".join(data["rules"]["zero"]), "torque_seed": t["seed"],
            "torque_bases": len(t["bases"]),
            "torque_diverged": sum(len(b["diverged_1_substeps"]) for b in bases),
            "torque_substeps": fine,
            "torque_diverged_substeps": sum(len(b[f"diverged_{fine}_substeps"]) for b in bases)}


def refine(results: Path) -> dict[str, Any]:
    """``refine_check_d{5,10}.json`` (:mod:`.refine_check`): rest starts, refined and randomly
    placed closed-loop starts, 21 trajectories, base ahead."""
    out: dict[str, Any] = {}
    for d in (5, 10):
        data = _load(results, f"refine_check_d{d}")
        s = data["summary"][str(d)]
        out[f"d{d}"] = {
            **{f"{k}_{m}": _pct(s[k][m]) for k in ("rest", "refined", "random")
               for m in ("reached", "diverged")},
            **{f"{k}_seeds": _slash(_pct(r[k]["reached"]) for r in data["rows"])
               for k in ("rest", "refined", "random")},
            "episodes": data["episodes_per_configuration"],
            "beats_rest": s["refined_beats_rest"], "beats_random": s["refined_beats_random"],
            "configurations": s["configurations"], "se": _se(
                s["refined"]["reached"], data["episodes_per_configuration"])}
    return out


def branch(results: Path) -> dict[str, Any]:
    """``branch_check_d{5,10}.json`` (:mod:`.branch_check`): branch against rest-start
    extras and the study's refined libraries, pooled over the seeds, reached and diverged (%),
    no limits."""
    out: dict[str, Any] = {}
    for d in (5, 10):
        p = _load(results, f"branch_check_d{d}")["pooled"]
        out[f"d{d}"] = {f"{kind}_{m}": p[f"{kind}, none"][f"{m}_pct"]
                        for kind in ("branch", "rest", "refined")
                        for m in ("reached", "diverged")}
    return out


def online(results: Path) -> dict[str, Any]:
    """``online_ceiling_d{3,5,10}.json`` (:mod:`.online_ceiling`): online receding-horizon
    DDP's reach and divergence on the study's episodes, and the libraries' on the same ones
    (21 and 41 trajectories, seeds and bases pooled), in %."""
    out: dict[str, Any] = {}
    for d in (3, 5, 10):
        data = _load(results, f"online_ceiling_d{d}")
        lib = data["library"]
        out[f"d{d}"] = {"links": data["links"], "episodes": data["episodes"],
                        "reached": _pct(data["online"]["reached"]),
                        "diverged": _pct(data["online"]["diverged"]),
                        "minutes": round(data["online"]["seconds"] / 60),
                        **{f"reached_{k}": _pct(lib[k]["reached"]) for k in ("1", "21", "41")},
                        **{f"diverged_{k}": _pct(lib[k]["diverged"]) for k in ("1", "21", "41")}}
    return out


def numbers(results: Path) -> dict[str, Any]:
    """Every quoted value, under ``files``: ``{"files": {"crossings": {...}, ...}}``."""
    results = Path(results)
    return {"files": {"crossings": crossings(results), "limited": limited(results),
                      "fold": fold(results), "limit_rules": limit_rules(results),
                      "refine": refine(results), "branch": branch(results),
                      "online": online(results)}}
