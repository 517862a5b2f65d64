# %% [markdown]
# # Library growth: reach, divergence, build and lookup time against the library's size
#
# The growth curves of docs/studies/library_growth.md: libraries grown along the default
# ladder (`rhddp.build_library`'s default, `sweep=library_growth`), on the divergence study's
# episodes and on a second schedule (`+evaluate/targets=wide`), without limits and under the
# angular-velocity limit (2 rad/s), against online receding-horizon DDP on the same episodes,
# and libraries refined on the second schedule itself (`sweep=library_growth_wide_trained`);
# and what a larger library costs (`benchmarks/bench_library_growth.py`).
#
# No experiment is run here: the hours of runs behind it are read back into JSON files by
# `python -m analysis.studies.library_growth` (and the benchmark), which this script draws:
#
#     python -m analysis.library_growth [--figures docs/figures]
#
# The verdict's rule: reach *grows monotonically* when no size step lowers it below the 95 %
# Clopper–Pearson interval of the smaller size's reach (a drop inside the interval is noise).

# %%
import json

import matplotlib.pyplot as plt
import numpy as np

from analysis import common
from analysis import metrics as M
from analysis.studies.library_growth import CAPPED, STUDY_HORIZON, online_key
from rhddp.library import GAIN_CAP
from rhddp.settings import LADDER_START, LADDER_STEP, RefineSettings
from rhddp.swimmer.params import SwimmerParams
from rhddp.swimmer.tasks import LIMITED_FROM_LINKS, LONG_HORIZON, LONG_HORIZON_FROM_LINKS

args = common.parse_args("library_growth", "Library growth curves", needs_data=False)
#: the JSON files drawn: the study module's and the benchmark's (docs/results/)
RESULTS = common.REPO / "docs" / "results"
#: the intervals' confidence (the verdict's rule, the error bars)
CONFIDENCE = 0.95
LIMITS = ("none", "angular velocity 2 rad/s")
SCHEDULES = {"study": "library_growth_d{}.json", "wide": "library_growth_wide_d{}.json",
             "wide_trained": "library_growth_wide_trained_d{}.json"}
#: The library kinds drawn (analysis.studies.library_growth's) and their keys' suffixes: the
#: grown libraries, the rest starts alone, the grown ones with the target offset weighted 3
#: in the controller's metric (``evaluate.target_weight=3``), those with half the refined
#: starts placed under the angular-velocity limit (``sweep=library_growth_mixed``) and those
#: swum and refined under it (``sweep=library_growth_limited``); the grown libraries and those
#: of the limited swimmer with a gain cap of 10 (``sweep=library_growth_capped``,
#: ``library_growth_limited_capped``; on the second schedule ``library_growth_wide_capped``,
#: ``library_growth_limited_wide_capped``); ``build_library``'s defaults with the default cap
#: of 5: from 4 links the limited swimmer's (``sweep=library_growth_limited_cap5``, on the
#: second schedule ``library_growth_limited_wide_cap5``), at 3 links the grown libraries
#: (``sweep=library_growth_cap5``); the default refined by the capped controller
#: (``library.refine_gain_cap=5``, ``sweep=library_growth_limited_cap5_refcap``).
TARGET_WEIGHT = 3
KINDS = {"plain": "", "rest": "rest", f"plain_w{TARGET_WEIGHT}": "w3",
         "plain_trained_mixed": "mixed", "swum_limited_trained_limited": "limited",
         "plain_capped": "capped", "swum_limited_trained_limited_capped": "limited_capped",
         "plain_cap5": "cap5", "swum_limited_trained_limited_cap5": "limited_cap5",
         "swum_limited_trained_limited_refcap5_cap5": "limited_refcap5",
         "swum_limited_trained_limited_h80_cap5": "limited_h80"}
#: the curves drawn (the others are in the results page's tables): the libraries swum without
#: limits, the default from 4 links on, swum under the limit with the gain cap of 5, and the
#: same solved at horizon 80
DRAWN = ("study", "wide", "study:capped", "study:limited_cap5", "wide:limited_cap5",
         "study:limited_h80", "wide:limited_h80")
#: the curves drawn under the limit too
LIMITED_DRAWN = ("study", "wide", "study:limited_cap5", "wide:limited_cap5",
                 "study:limited_h80", "wide:limited_h80")


def _read(name: str):
    path = RESULTS / name
    return json.loads(path.read_text()) if path.is_file() else None


def curves(links: int) -> dict:
    """Per schedule and limit setting: sizes, reached, diverged and episodes (the plain
    libraries, swum without limits), and online's reach on the schedule's episodes."""
    out = {}
    for sched, name in SCHEDULES.items():
        data = _read(name.format(links))
        if data is None:
            continue
        # online RH-DDP on the same episodes, per limit setting
        online = {LIMITS[0]: data.get("online"), LIMITS[1]: data.get("online_limited")}
        # and at other receding horizons, (horizon, result) (online_key's keys)
        horizons = sorted({on["horizon"] for on in data.values()
                           if isinstance(on, dict) and "horizon" in on})
        longer = {lim: [(h, data[online_key(lim, h)]) for h in horizons
                        if data.get(online_key(lim, h))] for lim in LIMITS}
        for kind, lim in [(k, li) for k in KINDS for li in LIMITS]:
            rows = sorted((r for r in data["rows"] if r["kind"] == kind and r["limits"] == lim),
                          key=lambda r: r["size"])
            if not rows:
                continue
            out[(sched if kind == "plain" else f"{sched}:{KINDS[kind]}", lim)] = {
                "sizes": [r["size"] for r in rows], "reached": [r["reached"] for r in rows],
                "diverged": [r["diverged"] for r in rows],
                "episodes": [r["episodes"] for r in rows], "online": online[lim],
                "online_longer": longer[lim], "seeds": len(rows[-1]["seeds"]),
                # reach on the episodes online was run on (where it was run on a part)
                "on_online": [r.get("on_online_episodes") for r in rows]}
    return out


def covers_all(on: dict, c: dict) -> bool:
    """Whether the online result ``on`` ran on every episode the curve ``c``'s libraries
    were swum on (each library seed swims the same episodes)."""
    return on["distinct_episodes"] * c["seeds"] == c["episodes"][-1]


def monotone(c: dict) -> tuple[bool, list]:
    """Whether no size step drops below the smaller size's 95 % CP interval, and the dips."""
    dips = []
    for i in range(1, len(c["sizes"])):
        lo, _ = M.clopper_pearson(c["reached"][i - 1], c["episodes"][i - 1], CONFIDENCE)
        if c["reached"][i] / c["episodes"][i] < lo:
            dips.append([c["sizes"][i - 1], c["sizes"][i]])
    return not dips, dips


# %%
#: 10 and 5 links drawn; 8 and 7 links (just below where build_library's long horizon
#: starts, rhddp.swimmer.tasks.LONG_HORIZON_FROM_LINKS), 4 and 3 links (the default's limited
#: libraries from 4 links on, docs/design.md §5 "A library of the limited swimmer") in the
#: numbers and tables only
C = {d: curves(d) for d in (10, 8, 7, 5, 4, 3)}
#: each curve's colour and marker; under the limit the marker is hollow
LOOK = {"study": ("tab:blue", "o"), "wide": ("tab:red", "o"), "wide_trained": ("tab:green", "o"),
        "study:rest": ("tab:gray", "^"), "wide:rest": ("tab:orange", "^"),
        "study:w3": ("tab:purple", "D"), "wide:w3": ("tab:brown", "D"),
        "study:mixed": ("tab:cyan", "v"), "study:limited": ("tab:olive", "P"),
        "study:capped": ("navy", "X"), "wide:capped": ("darkred", "X"),
        "study:limited_capped": ("olivedrab", "P"), "wide:limited_capped": ("orchid", "P"),
        "study:cap5": ("steelblue", "X"),
        "study:limited_cap5": ("darkgreen", "*"), "wide:limited_cap5": ("magenta", "*"),
        "study:limited_refcap5": ("black", "h"), "wide:limited_refcap5": ("gray", "h"),
        "study:limited_h80": ("darkorange", "d"), "wide:limited_h80": ("teal", "d")}
STYLE = {(k, lim): dict(color=c, marker=m if lim == "none" else ("s" if m == "o" else m),
                        **({} if lim == "none" else {"mfc": "white"}))
         for k, (c, m) in LOOK.items() for lim in LIMITS}
LABEL = {"study": "study's episodes", "wide": "second schedule",
         "wide_trained": "second schedule, refined on it",
         "study:rest": "study's episodes, rest starts only",
         "wide:rest": "second schedule, rest starts only",
         "study:w3": "study's episodes, target weight 3",
         "wide:w3": "second schedule, target weight 3",
         "study:mixed": "study's episodes, half refined under the limit",
         "study:limited": "study's episodes, swum and refined under the limit",
         "study:capped": "study's episodes, gain cap 10",
         "wide:capped": "second schedule, gain cap 10",
         "study:limited_capped": "study's episodes, swum under the limit, gain cap 10",
         "wide:limited_capped": "second schedule, swum under the limit, gain cap 10",
         "study:cap5": "study's episodes, gain cap 5 (the default at 3 links)",
         "study:limited_cap5": ("study's episodes, swum under the limit, gain cap 5, horizon 40 "
                          f"(the default below {LONG_HORIZON_FROM_LINKS} links)"),
         "wide:limited_cap5": ("second schedule, swum under the limit, gain cap 5, horizon 40 "
                         f"(the default below {LONG_HORIZON_FROM_LINKS} links)"),
         "study:limited_refcap5": "study's episodes, the default refined by the capped controller",
         "wide:limited_refcap5": "second schedule, the default refined by the capped controller",
         "study:limited_h80": ("study's episodes, swum under the limit, gain cap 5, horizon 80 "
                          f"(the default from {LONG_HORIZON_FROM_LINKS} links on)"),
         "wide:limited_h80": ("second schedule, swum under the limit, gain cap 5, horizon 80 "
                         f"(the default from {LONG_HORIZON_FROM_LINKS} links on)"),
         "wide_trained:limited_cap5": "second schedule, horizon 40, refined on it"}
ORDER = list(LABEL)

def _short(key: str) -> str:
    """A curve's label without the schedule its panel names."""
    text = LABEL[key]
    for sched in ("study's episodes", "second schedule"):
        if text.startswith(sched):
            text = text[len(sched):].lstrip(", ")
    return text or "swum without limits, no gain cap (the default before)"


#: the reach panels: (links, schedules, title)
PANELS = ((10, ("study",), "10 links, the study's episodes"),
          (10, ("wide", "wide_trained"), "10 links, the second schedule"),
          (5, ("study", "wide"), "5 links, both schedules"))


def _drawn(key) -> bool:
    return key[0] in DRAWN and (key[1] == "none" or key[0] in LIMITED_DRAWN)


fig, axes = plt.subplots(2, 3, figsize=(19, 11))
for ax, (d, scheds, title) in zip(axes[0], PANELS, strict=True):
    for key, c in C[d].items():
        if not _drawn(key) or key[0].split(":")[0] not in scheds:
            continue  # (in the tables)
        n = np.asarray(c["episodes"])
        k = np.asarray(c["reached"])
        frac = k / n
        ci = np.array([M.clopper_pearson(int(a), int(b), CONFIDENCE)
                       for a, b in zip(k, n, strict=True)])
        yerr = np.stack([frac - ci[:, 0], ci[:, 1] - frac])
        lim = "no limit" if key[1] == "none" else "limit"
        label = _short(key[0]) if d == 10 else LABEL[key[0]]
        ax.errorbar(c["sizes"], 100 * frac, yerr=100 * yerr, capsize=3, lw=1.2, ms=5,
                    ls="-" if key[1] == "none" else "--", label=f"{label}; {lim}",
                    **STYLE[key])
        if key[0] not in ("study", "wide"):  # (the other kinds': the same episodes)
            continue
        where = "" if d == 10 else f", {LABEL[key[0]]}"
        on = c["online"]
        if on:
            ax.axhline(100 * on["reached_fraction"], color=STYLE[key]["color"], lw=0.8,
                       ls=":" if key[1] == "none" else "-.",
                       label=f"online RH-DDP (horizon {STUDY_HORIZON}){where}; {lim}")
        for h, on_h in c["online_longer"]:
            # (of the schedule's episodes, where run on a part of them)
            part = ("" if covers_all(on_h, c) else
                    f", {on_h['distinct_episodes']} of {c['episodes'][-1] // c['seeds']} episodes")
            ax.axhline(100 * on_h["reached_fraction"], color=LOOK[f"{key[0]}:limited_h80"][0],
                       lw=1.0, ls=":" if key[1] == "none" else "-.",
                       label=f"online RH-DDP (horizon {h}{part}){where}; {lim}")
    ax.set_xscale("log")
    ax.set_xlabel("library size (trajectories)")
    ax.set_ylabel("reached the last target (%)")
    ax.set_title(f"{title}: reach (95 % CP intervals)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6.5, loc="upper center", bbox_to_anchor=(0.5, -0.21), ncol=1)

for ax, d in zip(axes[1][:2], (10, 5), strict=True):
    for key, c in C[d].items():
        if not _drawn(key):
            continue
        frac = np.asarray(c["diverged"]) / np.asarray(c["episodes"])
        ax.plot(c["sizes"], 100 * frac, ls="-" if key[1] == "none" else "--", lw=1.2, ms=4,
                label=f"{LABEL[key[0]]}; {'no limit' if key[1] == 'none' else 'limit'}",
                **STYLE[key])
    ax.axhline(1.0, color="k", lw=0.8, ls=":", label="1 %")
    ax.set_xscale("log")
    ax.set_xlabel("library size (trajectories)")
    ax.set_ylabel("diverged (%)")
    ax.set_title(f"{d} links: diverged", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=1, loc="upper center", bbox_to_anchor=(0.5, -0.21))

bench = _read("bench_library_growth.json")
ax = axes[1][2]
build = {}
if bench is not None:
    rows = bench["rows"]
    sizes = np.array([r["size"] for r in rows], dtype=float)
    eps = np.array([r["episodes_s"] for r in rows])
    look = np.array([r["lookup_ms"] for r in rows])
    per = bench["per_trajectory_s"]
    share = RefineSettings().episodes / bench["episodes"]  # a step's training episodes
    for s in [r["size"] for r in rows]:
        # each step's refinement runs its training episodes on the library it refines: the
        # base, the step's rest starts and the refined runs before it (rhddp.refine.grow_library)
        steps = RefineSettings().schedule(s)
        build[s] = s * per + sum(share * float(np.interp(1 + rest + before[2], sizes, eps))
                                 for (_, rest, ref), before in
                                 zip(steps, [(1, 0, 0), *steps[:-1]], strict=True)
                                 if ref > before[2])
    ax.plot(list(build), np.array(list(build.values())) / 60, "k-o", ms=4,
            label=f"build (min): {per:.1f} s per trajectory + refinement episodes")
    limited = _read("bench_limited_build.json")
    ratio = None if limited is None else next(
        (r["ratio"] for r in limited["rows"] if r["links"] == bench["links"]), None)
    if ratio is not None:
        # the default from 4 links on swims its trajectories under the limit: the same
        # build with each trajectory's time times the limited / unlimited ratio measured by
        # benchmarks/bench_limited_build.py (the refinement episodes' time unchanged)
        build_limited = {s: b + s * per * (ratio - 1) for s, b in build.items()}
        ax.plot(list(build_limited), np.array(list(build_limited.values())) / 60, "k--^",
                ms=4, label=(f"swum under the limit, horizon {STUDY_HORIZON} (the default below "
                             f"{LONG_HORIZON_FROM_LINKS} links): {ratio:.2f}× per trajectory"))
    horizon = _read("bench_library_horizon.json")
    h_ratio = None if horizon is None or ratio is None else next(
        (r["ratio"] for r in horizon["rows"] if r["links"] == bench["links"]), None)
    if h_ratio is not None:
        # and from LONG_HORIZON_FROM_LINKS links on at LONG_HORIZON: each trajectory's time
        # under the limit times the long / short ratio of benchmarks/bench_library_horizon.py
        build_long = {s: b + s * per * (ratio * h_ratio - 1) for s, b in build.items()}
        ax.plot(list(build_long), np.array(list(build_long.values())) / 60, "k:d", ms=4,
                label=(f"under the limit, horizon {LONG_HORIZON} (the default from "
                       f"{LONG_HORIZON_FROM_LINKS} links on): {h_ratio:.2f}× more"))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("library size (trajectories)")
    ax.set_ylabel("build time (min, one thread)")
    ax2 = ax.twinx()
    ax2.plot(sizes, look, "-s", color="tab:green", ms=4, label="lookup of 256 states (ms)")
    ax2.set_yscale("log")
    ax2.set_ylabel("lookup of 256 states (ms)", color="tab:green")
    ax.set_title(f"cost (kernel {bench['kernel_steps_s']:.3g} RK4 steps/s in the benchmark's run)",
                 fontsize=10)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
else:
    ax.text(0.5, 0.5, "no benchmark file: python benchmarks/bench_library_growth.py --write "
            "docs/results/bench_library_growth.md", ha="center", va="center", wrap=True,
            fontsize=8)
    ax.set_axis_off()
fig.suptitle("Libraries grown along the default ladder (half of each step refined)")
fig.tight_layout()
paths = common.save(fig, args.figures, "library_growth")

# %%
def _schedule_text() -> str:
    """The second schedule in words, from its config (conf/evaluate/targets/wide.yaml)."""
    import yaml

    w = yaml.safe_load((common.REPO / "conf" / "evaluate" / "targets" / "wide.yaml").read_text())
    anywhere = lambda a: "anywhere" if a >= np.pi - 1e-9 else f"within {a:.2f} rad"  # noqa: E731
    return (f"first target {w['distance'][0]:g}-{w['distance'][1]:g} m away "
            f"{anywhere(w['angle'])}, jumps at steps {' and '.join(map(str, w['jump_steps']))} "
            f"to {w['jump_radius'][0]:g}-{w['jump_radius'][1]:g} m from the nose "
            f"{anywhere(w['jump_angle'])}")


def _long_horizon() -> int:
    """The receding horizon of the long-horizon sweep
    (conf/sweep/library_growth_limited_cap5_h80.yaml)."""
    import yaml

    conf = common.REPO / "conf" / "sweep" / "library_growth_limited_cap5_h80.yaml"
    return int(yaml.safe_load(conf.read_text())["receding"]["horizon"])


seeds = (_read(SCHEDULES["study"].format(10)) or {}).get("seeds", [])
#: the link counts measured between 5 and the long horizon's, ascending
BELOW_LONG = [d for d in sorted(C) if C[d] and 5 < d < LONG_HORIZON_FROM_LINKS]
numbers: dict = {
    "links": {}, "confidence": CONFIDENCE, "schedule_text": _schedule_text(),
    "ladder_text": f"{', '.join(map(str, LADDER_START))}, then every {LADDER_STEP}",
    "seeds_text": " and ".join(map(str, seeds)),
    "refined_share": RefineSettings().fraction, "target_weight": TARGET_WEIGHT,
    # build_library's defaults the results page names: limits from this many links on, the
    # controller's gain cap
    "limited_from_links": LIMITED_FROM_LINKS, "gain_cap": GAIN_CAP,
    # the cap of the first capped sweeps (analysis.studies.library_growth's kind _capped)
    "capped_gain_cap": CAPPED,
    # the study's receding horizon (steps and seconds) and the long-horizon sweep's
    "study_horizon": STUDY_HORIZON, "study_horizon_s": STUDY_HORIZON * SwimmerParams().dt,
    "long_horizon": _long_horizon(),
    # build_library's horizon from LONG_HORIZON_FROM_LINKS links on (rhddp.swimmer.tasks)
    "library_long_horizon": LONG_HORIZON, "long_horizon_from_links": LONG_HORIZON_FROM_LINKS,
    # the two measured link counts just below it (past 5 links, which has its own sentence)
    "links_below_long": BELOW_LONG[-1] if BELOW_LONG else None,
    "links_below_long_next": BELOW_LONG[-2] if len(BELOW_LONG) > 1 else None,
    # and the unmeasured ones from it to 10
    "unmeasured_long_links_text": " and ".join(
        str(d) for d in range(LONG_HORIZON_FROM_LINKS, 10) if not C.get(d)) or "none"}
for d, cs in C.items():
    per = {}
    for (sched, lim), c in cs.items():
        ok, dips = monotone(c)
        frac = [k / n for k, n in zip(c["reached"], c["episodes"], strict=True)]
        on = c["online"]
        last = c["on_online"][-1]
        same = last["reached_fraction"] if last else frac[-1]
        per[f"{sched.replace(':', '_')}_{'none' if lim == 'none' else 'limit'}"] = {
            "sizes": c["sizes"], "reached": frac,
            "diverged": [k / n for k, n in zip(c["diverged"], c["episodes"], strict=True)],
            "largest": c["sizes"][-1], "reached_largest": frac[-1],
            "diverged_largest": c["diverged"][-1] / c["episodes"][-1],
            "diverged_max": max(k / n for k, n in zip(c["diverged"], c["episodes"], strict=True)),
            "episodes_largest": c["episodes"][-1],
            "monotone": "yes" if ok else "no", "dips": dips,
            "online_reached": None if on is None else on["reached_fraction"],
            "online_episodes": None if on is None else on["episodes"],
            # on the episodes online was run on, where known
            "reached_largest_on_online": same,
            "beats_online": None if on is None else
            ("yes" if same > on["reached_fraction"] else "no"),
            # online at other receding horizons on the same episodes (all of them)
            **{f"online_h{h}_reached": o["reached_fraction"] for h, o in c["online_longer"]},
            **{f"online_h{h}_episodes": o["distinct_episodes"] for h, o in c["online_longer"]},
            # under a limit: against online without limits at the same horizon, same episodes
            **{f"online_h{h}_{k}": o["without_limits"][k] for h, o in c["online_longer"]
               if "without_limits" in o for k in ("lost_to_limit", "time_ratio_median")},
            **{f"beats_online_h{h}": "yes" if frac[-1] > o["reached_fraction"] else "no"
               for h, o in c["online_longer"] if covers_all(o, c)},
        }
    numbers["links"][str(d)] = per



def table_md(cs: dict) -> str:
    """Reach (diverged) per size, a column per schedule and limit setting (the rest starts'
    without limits only); online last."""
    keys = sorted((k for k in cs if not (k[0].endswith(":rest") and k[1] != "none")),
                  key=lambda k: (ORDER.index(k[0]), k[1] != "none"))
    sizes = sorted({s for c in cs.values() for s in c["sizes"]})
    head = "| size | " + " | ".join(
        f"{LABEL[k[0]]}, {'no limit' if k[1] == 'none' else 'limit'}" for k in keys) + " |"
    lines = [head, "|---:|" + "---:|" * len(keys)]
    for size in sizes:
        cells = []
        for k in keys:
            c = cs[k]
            if size in c["sizes"]:
                i = c["sizes"].index(size)
                cells.append(f"{100 * round(c['reached'][i] / c['episodes'][i], 4):.1f} % "
                             f"({c['diverged'][i]} of {c['episodes'][i]})")
            else:
                cells.append("")
        lines.append(f"| {size} | " + " | ".join(cells) + " |")
    on = [f"{100 * cs[k]['online']['reached_fraction']:.1f} % ({cs[k]['online']['diverged']} "
          f"of {cs[k]['online']['episodes']})" if cs[k]["online"] else "" for k in keys]
    lines.append("| online RH-DDP (the column's limit setting) | " + " | ".join(on) + " |")
    return "\n".join(lines) + "\n"


for d, cs in C.items():
    if cs:
        numbers["links"][str(d)]["table_md"] = table_md(cs)
if bench is not None:
    numbers["bench"] = {"per_trajectory_s": bench["per_trajectory_s"],
                        "limited_ratio": ratio,
                        "build_limited_min": None if ratio is None else
                        {str(k): v / 60 for k, v in build_limited.items()},
                        "horizon_ratio": h_ratio,
                        # at the largest size of the 10-link horizon-80 ladder
                        "build_long_min_largest": None if h_ratio is None else build_long.get(
                            numbers["links"]["10"].get("wide_limited_h80_none", {}).get(
                                "largest"), float("nan")) / 60,
                        "build_long_min": None if h_ratio is None else
                        {str(k): v / 60 for k, v in build_long.items()},
                        "kernel_steps_s": bench["kernel_steps_s"],
                        "build_min": {str(k): v / 60 for k, v in build.items()},
                        "lookup_ms": {str(r["size"]): r["lookup_ms"] for r in bench["rows"]}}
common.update_numbers(args.figures, "library_growth", numbers)
print(json.dumps(common.clean(numbers), indent=1)[:3000])
print("wrote", *paths)
