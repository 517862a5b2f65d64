"""Does a 10-link library keep getting better as it grows? The divergence study's libraries
(sizes 1-41, ``sweep=divergence_study``) grown on along the same ladder to 81, 161 and 321
trajectories (``sweep=library_growth``; half of each size step refined where the smaller
library failed), and, with ``library.limits.angular_velocity=2``, libraries swum under the
angular-velocity limit grown the same way; all of it pipeline runs, read back here
(docs/studies/library_growth.md).

    python -m experiments.run -m experiment=divergence_study sweep=library_growth
    python -m experiments.run -m experiment=divergence_study sweep=library_growth \\
        library.size=21,41,81 library.limits.angular_velocity=2.0
    python -m analysis.studies.library_growth [--out outputs] [--links 10]
        [--seeds 0 1] [--write docs/results/library_growth_d10.json [--keep]]

``--keep``: the rows of ``--write``'s earlier file whose library kind and limit setting the
runs in ``--out`` have none of are kept as they were (and named under ``kept``), for sweeps
whose runs are no longer on this machine; the runs' own kinds replace the file's. With
``--keep`` and online runs alone (no library runs), the file's rows all stay and the online
results are added or replaced.

Prints (and with ``--write`` writes, with a markdown table beside it, ``.md``) one JSON
object: per library kind (``plain``: grown, swum without limits; ``swum_limited``; ``rest``:
the base and rest starts alone, ``sweep=library_growth_rest``; ``_trained_mixed``: half of
each step's refined starts placed where the library fails under the angular-velocity limit
(``library.refine_limits``, ``sweep=library_growth_mixed``), ``_trained_limited``: all of them
(``sweep=library_growth_limited``); ``_capped``: the controller with a gain cap of 10,
``evaluate.gain_cap=10`` (``sweep=library_growth_capped``, ``library_growth_limited_capped``
and, on the second schedule, ``library_growth_wide_capped``,
``library_growth_limited_wide_capped``), ``_cap<κ>`` with another cap, ``_cap5`` the default
(``sweep=library_growth_limited_cap5``, ``library_growth_cap5``; on the second schedule
``library_growth_limited_wide_cap5``); ``_refcap5``: refinement's training episodes run with
the gain cap of 5 (``library.refine_gain_cap``, ``sweep=library_growth_limited_cap5_refcap``);
``_h80``: every trajectory solved at a receding horizon of 80 steps instead of 40
(``sweep=library_growth_limited_cap5_h80``); ``_k4``: the controller taking the
highest predicted value among the 4 nearest points, ``evaluate.k=4``; ``_w3``: the target
offset weighted 3 in the metric, ``evaluate.target_weight=3``), limit setting
of the episodes (``none``, ``angular velocity 2 rad/s``) and size, the fraction of the study's
256 episodes per seed that reached the last target and the diverged count, pooled over the
library seeds ``--seeds`` (default 0 1, those of the growth sweep), and the median final
distance of the episodes that missed without diverging (``missed_final_distance_m``). Only
the base-ahead
libraries in the folded metric are read. ``diverged_reasons``: the diverged episodes per
reason (the episodes table's ``reason``). Build and lookup times are
``benchmarks/bench_library_growth.py``'s. ``online`` and ``online_limited``: online
receding-horizon DDP on the same episodes without limits and under the angular-velocity
limit (:data:`ONLINE`; the study's episodes: ``experiment=divergence_online
sweep=divergence_online`` and ``sweep=online_limited``), None where not run; online at
another receding horizon ``N`` under ``online_h<N>`` and ``online_limited_h<N>`` where run
(the second schedule at 80: ``sweep=online_wide_h80``, and under the limit
``sweep=online_wide_limited_h80``). An online result under the limit where online without
limits ran at the same horizon carries ``without_limits`` (:func:`without_limits`): the two
on the episodes both ran on.

``--schedule wide``: the same libraries on the second schedule's episodes
(``+evaluate/targets=wide``, runs of ``sweep=library_growth_wide``), with online
receding-horizon DDP on the same episodes (``experiment=divergence_online
sweep=online_wide``) under ``online``; ``--schedule wide_trained``: libraries refined on
that schedule instead, on the same episodes (``sweep=library_growth_wide_trained``)::

    python -m experiments.run -m experiment=divergence_study sweep=library_growth_wide
    python -m experiments.run -m experiment=divergence_online sweep=online_wide
    python -m analysis.studies.library_growth --schedule wide \
        --write docs/results/library_growth_wide_d10.json
    python -m experiments.run -m experiment=divergence_study sweep=library_growth_wide_trained
    python -m analysis.studies.library_growth --schedule wide_trained \
        --write docs/results/library_growth_wide_trained_d10.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

GROWTH = "library_growth"
#: The gain cap the kind ``_capped`` names: the first capped sweeps' (``sweep=*_capped``), the
#: default before :data:`rhddp.library.GAIN_CAP` became 5 (docs/design.md §5, "Gain cap")
CAPPED = 10.0
LIMITS = ("none", "angular velocity 2 rad/s")
#: The divergence study's receding horizon (conf/experiment/divergence_study.yaml): a library
#: solved at another is of kind ``_h<N>`` (``sweep=library_growth_limited_cap5_h80``)
STUDY_HORIZON = 40
#: The episode schedules, with the sweeps whose runs hold them and whether those set
#: ``evaluate.targets``: the study's (``targets``), the second one (conf/evaluate/targets/
#: wide.yaml) on the study's libraries (``evaluate.targets``), and the second one with
#: libraries refined on it (``wide_trained``: it is their ``targets``; the same episodes), and
#: the study's episodes on libraries refined on the second schedule (``study_wide_trained``:
#: ``+evaluate/targets=study``, conf/evaluate/targets/study.yaml).
SCHEDULES = {"study": (("divergence_study", GROWTH, "library_growth_rest",
                        "library_growth_mixed", "library_growth_limited",
                        "library_growth_capped", "library_growth_limited_capped",
                        "library_growth_cap5", "library_growth_limited_cap5",
                        "library_growth_limited_cap5_refcap",
                        "library_growth_limited_cap5_h80"), False),
             "wide": (("library_growth_wide", "library_growth_rest",
                       "library_growth_wide_capped", "library_growth_limited_wide_capped",
                       "library_growth_limited_wide_cap5",
                       "library_growth_limited_wide_cap5_refcap",
                       "library_growth_limited_cap5_h80"),
                      True),
             "wide_trained": (("library_growth_wide_trained",
                               "library_growth_limited_wide_trained_cap5"), False),
             "study_wide_trained": (("library_growth_limited_wide_trained_cap5",), True)}
#: The sweeps of online receding-horizon DDP on each schedule's episodes (both limit settings:
#: ``sweep=online_limited`` runs the study's under the angular-velocity limit; at the study's
#: horizon and, ``sweep=online_wide_h80`` and ``sweep=online_wide_limited_h80``, at 80).
ONLINE = {"study": ("divergence_online", "online_limited"),
          "wide": ("online_wide", "online_wide_h80", "online_wide_limited_h80"),
          "wide_trained": ("online_wide", "online_wide_h80", "online_wide_limited_h80"),
          "study_wide_trained": ("divergence_online", "online_limited")}


def _kind(c) -> str:
    """The library's kind (module docstring), ``_k<k>`` appended for a controller that takes
    the highest predicted value among its ``k`` nearest points (``evaluate.k``), ``_w<w>`` for
    the target offset weighted ``w`` in its metric (``evaluate.target_weight``), ``_capped``
    for a controller with a gain cap of 10 (:data:`CAPPED`, the first capped sweeps'),
    ``_cap<κ>`` for another (``_cap5``: the default, :data:`rhddp.library.GAIN_CAP`);
    ``_h<N>`` for trajectories solved at a receding horizon ``N`` other than
    :data:`STUDY_HORIZON`, ``_refcap<κ>`` for refinement by a controller capped at ``κ``."""
    if c.library.limits.angular_velocity is not None:
        kind = "swum_limited"
    else:
        kind = "rest" if c.library.refine_fraction == 0 and c.library.size > 1 else "plain"
    trained = [lim.angular_velocity is not None or lim.torque is not None
               for lim in c.library.refine_limits]
    if any(trained):
        kind = f"{kind}_trained_{'limited' if all(trained) else 'mixed'}"
    refcap = getattr(c.library, "refine_gain_cap", None)
    if refcap is not None:
        kind = f"{kind}_refcap{float(refcap):g}"
    if c.receding.horizon != STUDY_HORIZON:
        kind = f"{kind}_h{c.receding.horizon}"
    if c.evaluate.k != 1:
        kind = f"{kind}_k{c.evaluate.k}"
    if c.evaluate.target_weight != 1.0:
        kind = f"{kind}_w{c.evaluate.target_weight:g}"
    cap = c.evaluate.gain_cap
    if cap is None:
        return kind
    return f"{kind}_capped" if float(cap) == CAPPED else f"{kind}_cap{float(cap):g}"


def _label(c) -> str:
    return LIMITS[0] if c.evaluate.limits.angular_velocity is None else LIMITS[1]


def runs(out: Path, links: int, seeds=(0, 1), schedule: str = "study"
         ) -> list[tuple[Path, object]]:
    """The finished base-ahead, folded-metric runs at ``links`` and library ``seeds`` of the
    ``schedule``'s sweeps (:data:`SCHEDULES`), with their configs."""
    from experiments.readers import finished_runs, run_config

    got = []
    sweeps, eval_targets = SCHEDULES[schedule]
    for r in finished_runs([Path(out) / "run" / name for name in sweeps]):
        c = run_config(r)
        if (c.evaluate.targets is not None) != eval_targets:
            continue
        if (c.swimmer.n_links == links and c.library.base == "ahead" and c.library.seed in seeds
                and c.evaluate.metric == "folded" and c.evaluate.limits.torque is None
                and c.evaluate.substeps in (None, 1)
                and (c.evaluate.limits.angular_velocity in (None, 2.0))):
            got.append((r, c))
    return got


def online_runs(out: Path, links: int, schedule: str) -> dict[tuple[str, int], list[Path]]:
    """The finished online runs (:data:`ONLINE`) on the ``schedule``'s episodes at ``links``,
    by limit setting (:data:`LIMITS`) and receding horizon."""
    from experiments.readers import finished_runs, run_config

    dirs: dict[tuple[str, int], list[Path]] = {}
    for r in finished_runs([Path(out) / "run" / name for name in ONLINE[schedule]]):
        c = run_config(r)
        if (c.swimmer.n_links == links and c.evaluate.limits.torque is None
                and c.evaluate.substeps in (None, 1)):
            dirs.setdefault((_label(c), c.receding.horizon), []).append(r)
    return dirs


def online_key(limits: str, horizon: int = STUDY_HORIZON) -> str:
    """The key of :func:`table`'s online result under ``limits`` at ``horizon``: ``online``,
    ``online_limited``, with ``_h<N>`` for a horizon other than :data:`STUDY_HORIZON`."""
    key = "online" if limits == LIMITS[0] else "online_limited"
    return key if horizon == STUDY_HORIZON else f"{key}_h{horizon}"


def online(dirs: list[Path]) -> dict | None:
    """Online receding-horizon DDP's runs ``dirs`` (:func:`online_runs`): reached and
    diverged counts over the finished chunks, how many distinct episodes they cover and the
    time to the target; None without runs."""
    import numpy as np

    from experiments.readers import read_runs, run_config

    if not dirs:
        return None
    ep = read_runs(dirs)
    reached = int(np.isfinite(ep.time_to_target.to_numpy()).sum())
    row = {"episodes": len(ep), "reached": reached, "diverged": int(ep.diverged.sum()),
           "reached_fraction": round(reached / len(ep), 4),
           "diverged_fraction": round(float(ep.diverged.mean()), 4),
           "distinct_episodes": int(ep.episode.nunique()),
           "_episodes": [int(e) for e in ep.episode],  # (table's, not written)
           "_times": dict(zip((int(e) for e in ep.episode),
                              (float(x) for x in ep.time_to_target), strict=True))}
    t = ep.time_to_target.to_numpy()
    if len(missed := missed_distances(ep)):
        row["missed_final_distance_m"] = round(float(np.median(missed)), 3)
    if np.isfinite(t).any():  # seconds from the last jump to within the reach radius
        row["time_to_target_s"] = {q: round(float(np.percentile(t[np.isfinite(t)], p)), 3)
                                   for q, p in (("median", 50), ("p90", 90), ("max", 100))}
    _add_groups(row, jump_groups(run_config(dirs[0])), ep)
    return _fractions(row)


def missed_distances(ep):
    """How far from the last target the episodes of the table ``ep`` that missed it without
    diverging ended (m)."""
    import numpy as np

    missed = ~np.isfinite(ep.time_to_target.to_numpy()) & ~ep.diverged.to_numpy()
    return ep.final_distance.to_numpy()[missed]


def without_limits(limited: dict, free: dict) -> dict:
    """Online RH-DDP under a limit (``limited``, :func:`online`'s row before its private keys
    are dropped) against online without limits at the same horizon (``free``) on the
    episodes both were run on: each one's reach there, how many episodes reached without
    limits were missed under the limit, and the median ratio of the two times to the target
    over the episodes both reached (under the limit / without)."""
    import numpy as np

    a, b = limited["_times"], free["_times"]  # episode -> seconds (inf or NaN: missed)
    both = sorted(set(a) & set(b))
    ta, tb = np.array([a[e] for e in both]), np.array([b[e] for e in both])
    hit_a, hit_b = np.isfinite(ta), np.isfinite(tb)
    out = {"episodes": len(both), "reached_limited": int(hit_a.sum()),
           "reached_free": int(hit_b.sum()), "lost_to_limit": int((hit_b & ~hit_a).sum()),
           "gained_under_limit": int((hit_a & ~hit_b).sum())}
    if (hit_a & hit_b).any():
        out["time_ratio_median"] = round(float(np.median(ta[hit_a & hit_b] / tb[hit_a & hit_b])), 3)
    return out


#: The groups of an episode by its last target jump (:func:`jump_groups`): its direction
#: from straight behind the nose (``behind`` within 60°, ``ahead`` beyond 120°, else
#: ``aside``), and ``far``: more than 4.5 m from the nose.
GROUPS = ("behind", "aside", "ahead", "far")


def jump_groups(c) -> dict[str, object] | None:
    """Per :data:`GROUPS` name, a boolean mask over the run ``c``'s drawn episodes (by
    episode number); None for a schedule without jumps."""
    import numpy as np

    from experiments import pipeline as pl
    from experiments.config import run_swimmer

    x0, first, sched = pl._draw(dataclasses.replace(c, online=None), run_swimmer(c))
    if not hasattr(sched, "offsets"):
        return None
    r, phi = sched.offsets[:, -1, 0].numpy(), np.abs(sched.offsets[:, -1, 1].numpy())
    return {"behind": phi < np.pi / 3, "aside": (phi >= np.pi / 3) & (phi <= 2 * np.pi / 3),
            "ahead": phi > 2 * np.pi / 3, "far": r > 4.5}


def _groups_of(c, cache: dict):
    from experiments import pipeline as pl

    sp = pl.episode_spec(c)
    key = json.dumps([dataclasses.asdict(sp.targets), c.evaluate.seed, c.evaluate.episodes,
                      c.swimmer.n_links], default=str)
    if key not in cache:
        cache[key] = jump_groups(c)
    return cache[key]


def _add_groups(row: dict, groups, ep) -> None:
    import numpy as np

    if groups is None:
        return
    hit = np.isfinite(ep.time_to_target.to_numpy())
    ids = ep.episode.to_numpy()
    for name, mask in groups.items():
        g = row.setdefault("by_last_jump", {}).setdefault(name, {"episodes": 0, "reached": 0})
        g["episodes"] += int(mask[ids].sum())
        g["reached"] += int((hit & mask[ids]).sum())


def _fractions(row: dict) -> dict:
    for g in row.get("by_last_jump", {}).values():
        g["reached_fraction"] = round(g["reached"] / max(g["episodes"], 1), 4)
    return row


def table(out: Path, links: int = 10, seeds=(0, 1), schedule: str = "study",
          online_only: bool = False) -> dict:
    """The JSON object the module docstring describes, from the finished runs in ``out``;
    ``online_only``: without library runs, online results alone (for ``--keep``)."""
    import numpy as np

    from experiments.readers import read_runs

    rows: dict = {}
    cache: dict = {}
    # online per limit setting, and the episodes it was run on: each row's reach on those
    # alone too (``on_online_episodes``), for online measured on a part of them; online at
    # other horizons under their own keys (:func:`online_key`)
    found = {(lim, h): online(dirs) for (lim, h), dirs in online_runs(out, links, schedule).items()}
    for (lim, h), on in found.items():
        if lim != LIMITS[0] and (LIMITS[0], h) in found:
            on["without_limits"] = without_limits(on, found[LIMITS[0], h])
    for on in found.values():
        on.pop("_times", None)
    on_rows = {lim: found.pop((lim, STUDY_HORIZON), None) for lim in LIMITS}
    ids = {lim: None if on is None else set(on.pop("_episodes"))
           for lim, on in on_rows.items()}
    longer = {}
    for (lim, h), on in sorted(found.items()):
        on.pop("_episodes")
        longer[online_key(lim, h)] = dict(on, horizon=h)
    for r, c in runs(out, links, tuple(seeds), schedule):
        ep = read_runs([r])
        key = (_kind(c), _label(c), c.library.size)
        row = rows.setdefault(key, {"seeds": {}, "episodes": 0, "reached": 0, "diverged": 0})
        reached = int(np.isfinite(ep.time_to_target.to_numpy()).sum())
        row["seeds"][str(c.library.seed)] = round(reached / len(ep), 4)
        row["episodes"] += len(ep)
        row["reached"] += reached
        row["diverged"] += int(ep.diverged.sum())
        for why in ep.reason[ep.diverged.to_numpy()]:
            row.setdefault("diverged_reasons", {}).setdefault(why, 0)
            row["diverged_reasons"][why] += 1
        row.setdefault("_missed_distance", []).extend(missed_distances(ep))
        _add_groups(row, _groups_of(c, cache), ep)
        if ids[_label(c)] is not None:
            on = row.setdefault("on_online_episodes", {"episodes": 0, "reached": 0})
            sub = ep[ep.episode.isin(ids[_label(c)])]
            on["episodes"] += len(sub)
            on["reached"] += int(np.isfinite(sub.time_to_target.to_numpy()).sum())
    for row in rows.values():
        # how far from the last target the missed (not diverged) episodes ended
        missed = row.pop("_missed_distance")
        row["missed_final_distance_m"] = (round(float(np.median(missed)), 3) if missed
                                          else None)
        if "on_online_episodes" in row:
            on = row["on_online_episodes"]
            on["reached_fraction"] = round(on["reached"] / max(on["episodes"], 1), 4)
    found_online = any(on is not None for on in on_rows.values()) or longer
    if not rows and not (online_only and found_online):
        raise SystemExit(f"no finished runs at {links} links in {out}: run the sweeps first")
    out_rows = [{"kind": k, "limits": lim, "size": size, **_fractions(row),
                 "reached_fraction": round(row["reached"] / row["episodes"], 4),
                 "diverged_fraction": round(row["diverged"] / row["episodes"], 4)}
                for (k, lim, size), row in sorted(rows.items())]
    return {"links": links, "base": "ahead", "metric": "folded", "schedule": schedule,
            "seeds": [int(s) for s in seeds], "rows": out_rows,
            "online": on_rows[LIMITS[0]], "online_limited": on_rows[LIMITS[1]], **longer}


def keep_rows(data: dict, old: dict) -> dict:
    """``data`` (:func:`table`) with the rows of ``old`` (an earlier file of the same links
    and schedule) whose kind and limit setting ``data`` has none of, and ``old``'s online
    results where ``data`` has none; ``kept`` names the kinds kept ("kind, limits")."""
    for key in ("links", "schedule", "seeds"):
        if key in old and old.get(key) != data[key]:
            raise SystemExit(f"--keep: the file's {key} is {old.get(key)!r}, these runs' "
                             f"{data[key]!r}")
    have = {(r["kind"], r["limits"]) for r in data["rows"]}
    kept = [r for r in old["rows"] if (r["kind"], r["limits"]) not in have]
    out = dict(data, rows=sorted(data["rows"] + kept,
                                 key=lambda r: (r["kind"], r["limits"], r["size"])))
    for key in [k for k in old if k.startswith("online")]:
        if out.get(key) is None and old.get(key) is not None:
            out[key] = old[key]
    # this file's kept kinds, and those the earlier file kept that these runs do not replace
    earlier = set(old.get("kept", ())) - {f"{k}, {lim}" for k, lim in have}
    out["kept"] = sorted({f"{r['kind']}, {r['limits']}" for r in kept} | earlier)
    return out


def _cell(g: dict) -> str:
    """A group's reach and episode count (empty for a group without episodes)."""
    return f"{100 * g['reached_fraction']:.1f} % ({g['episodes']})" if g["episodes"] else ""


def markdown(data: dict) -> str:
    """The reach table of ``data`` (:func:`table`): a row per size, a column per kind and
    limit setting (reached %, diverged of the episodes)."""
    cols = sorted({(r["kind"], r["limits"]) for r in data["rows"]})
    sizes = sorted({r["size"] for r in data["rows"]})
    get = {(r["kind"], r["limits"], r["size"]): r for r in data["rows"]}
    head = "| size | " + " | ".join(f"{k}, {lim}" for k, lim in cols) + " |"
    lines = [head, "|---:|" + "---:|" * len(cols)]
    for s in sizes:
        cells = []
        for k, lim in cols:
            r = get.get((k, lim, s))
            cells.append("" if r is None else
                         f"{100 * r['reached_fraction']:.1f} % ({r['diverged']} of "
                         f"{r['episodes']})")
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    grouped = [r for r in data["rows"] if r.get("by_last_jump") and r["limits"] == LIMITS[0]]
    if grouped:
        lines += ["", "Reached by the last jump (no limits; behind: within 60° of straight "
                  "behind the nose, ahead: beyond 120°, far: more than 4.5 m away):", "",
                  "| kind | size | " + " | ".join(GROUPS) + " |",
                  "|---|---:|" + "---:|" * len(GROUPS)]
        for r in grouped:
            g = r["by_last_jump"]
            lines.append(f"| {r['kind']} | {r['size']} | " + " | ".join(map(_cell, (
                g[n] for n in GROUPS))) + " |")
    on = data.get("online")
    if on and on.get("by_last_jump"):
        g = on["by_last_jump"]
        lines += ["", "| online RH-DDP | | " + " | ".join(map(_cell, (g[n] for n in GROUPS)))
                  + " |"]
    horizons = sorted({on["horizon"] for on in data.values()
                       if isinstance(on, dict) and "horizon" in on})
    for key, lim, words in (("online", LIMITS[0], "no limits"),
                            ("online_limited", LIMITS[1], LIMITS[1]),
                            *((online_key(lim, h), lim, f"{words}, horizon {h}")
                              for h in horizons
                              for lim, words in ((LIMITS[0], "no limits"),
                                                 (LIMITS[1], LIMITS[1])))):
        on = data.get(key)
        if not on:
            continue
        if key != "online" and on.get("by_last_jump"):
            g = on["by_last_jump"]
            lines += ["", f"| online RH-DDP, {words} | | "
                      + " | ".join(map(_cell, (g[n] for n in GROUPS))) + " |"]
        lines += ["", f"Online receding-horizon DDP on the same episodes ({words}): "
                  f"{100 * on['reached_fraction']:.1f} % reached, {on['diverged']} of "
                  f"{on['episodes']} diverged ({on['distinct_episodes']} distinct episodes)"
                  + ("." if "time_to_target_s" not in on else
                     "; seconds from the last jump to the target: median "
                     f"{on['time_to_target_s']['median']:g}, 90th percentile "
                     f"{on['time_to_target_s']['p90']:g}, longest "
                     f"{on['time_to_target_s']['max']:g}.")]
        if on.get("without_limits"):
            w = on["without_limits"]
            lines.append(
                f"On the {w['episodes']} episodes online was run on both with and without "
                f"limits: {w['reached_free']} reached without limits, {w['reached_limited']} "
                f"under the limit; {w['lost_to_limit']} reached without limits were missed "
                f"under it ({w['gained_under_limit']} the other way)"
                + (f"; time to the target under the limit over without, median "
                   f"{w['time_ratio_median']:g}." if "time_ratio_median" in w else "."))
        mine = [r for r in data["rows"] if r["kind"] == "plain" and r["limits"] == lim
                and "on_online_episodes" in r and key in ("online", "online_limited")]
        if mine:
            lines.append("On those episodes the grown libraries reached: " + ", ".join(
                f"{r['size']}: {100 * r['on_online_episodes']['reached_fraction']:.1f} %"
                for r in mine) + ".")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m analysis.studies.library_growth",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("outputs"), help="the pipeline's out_dir")
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--schedule", choices=sorted(SCHEDULES), default="study")
    ap.add_argument("--write", type=Path, default=None)
    ap.add_argument("--keep", action="store_true",
                    help="keep the rows of --write's file whose kind and limit setting these "
                         "runs do not have (and its online rows where these have none)")
    a = ap.parse_args(argv)
    if a.keep and a.write is None:
        ap.error("--keep keeps the rows of --write's file: name the file with --write")
    data = table(a.out.resolve(), a.links, a.seeds, a.schedule,
                 online_only=a.keep and a.write.is_file())
    if a.keep and a.write.is_file():
        data = keep_rows(data, json.loads(a.write.read_text()))
    text = json.dumps(data, indent=1)
    print(markdown(data))
    if a.write is not None:
        a.write.parent.mkdir(parents=True, exist_ok=True)
        a.write.write_text(text + "\n")
        a.write.with_suffix(".md").write_text(
            f"<!-- Written by `python -m analysis.studies.library_growth "
            f"{'' if a.out == Path('outputs') else f'--out {a.out} '}--links {a.links} "
            f"--schedule {a.schedule} --write {a.write}{' --keep' if a.keep else ''}` from "
            f"the runs of {', '.join('sweep=' + n for n in SCHEDULES[a.schedule][0])}"
            + (f"; rows kept from the file's earlier version (their runs not here): "
               f"{'; '.join(data['kept'])}" if data.get("kept") else "") + ". -->\n\n"
            + markdown(data))


if __name__ == "__main__":
    main()
