# %% [markdown]
# # Divergence vs. library size: seeds, the single trajectory, limits, metric, integrator
#
# Paper, §4: *"When the state doesn't gravitate to one of the basins of attraction around the
# trajectories, numerical divergence can occur. This effect can be initiated by the user by
# quickly moving the target to a 'surprising' location. [...] When adding as few as 20
# additional trajectories, divergence is almost completely avoided."* And: *"By hard-limiting
# the torque to large but finite values, non-divergence can be guaranteed"* (footnote: *"We
# actually constrain angular velocities"*).
#
# Data: the divergence study, the pipeline's sweeps of `experiment=divergence_study`
# (`analysis.studies.divergence.sweep`, run by `analysis.all`): for each link count and
# library seed, nested libraries (a base trajectory - target 5 m straight
# ahead, aside or behind - plus seeded rest starts and, half of each size step's extras, refined
# trajectories started where the smaller library failed on training episodes, `rhddp.refine`; 150
# receding steps each), evaluated on the pipeline's divergence episodes (start at rest, first
# target 3-6 m away, two surprise jumps within 1 rad of straight behind; 256 episodes of 400
# steps) without limits, with the paper's angular-velocity limit (2 rad/s at the joints) and with
# a torque limit (10 N m); the controller in the study's metric (its first `metrics` entry:
# the pipeline's default, folded: relative joint angles modulo 2π with the policy's angle
# differences folded back to 0 at half a turn, docs/design.md §5), in the wrapped metric it
# replaced and, for the base-ahead libraries, in the paper's raw Euclidean metric.
#
# Two notions of divergence: **diverged** (the pipeline's): a bound of
# `DivergenceBounds` (100 N m, 30 rad/s, 1e3 J) crossed or a value non-finite; **blow-up**: the
# same episode simulated on with 1000× larger bounds became non-finite or crossed those.
# Integrator or controller: the diverged episodes without limits re-run with the plant in 5
# RK4 substeps.
#
# Intervals: 95 % Clopper-Pearson from the episodes pooled over seeds and bases; the spread
# over library seeds is shown too. Verdict rules, stated once: the paper's "almost completely
# avoided" is read as a diverged fraction <= 5 % with 21 trajectories and no more than with
# one; "non-divergence guaranteed" as no diverged episode under a limit.
#
#     python -m analysis.divergence [--data SWEEP_DIR] [--figures docs/figures]

# %%
import json

import matplotlib.pyplot as plt
import numpy as np

from analysis import common
from analysis import metrics as M
from analysis.studies.divergence import sweep
from rhddp.settings import grow_schedule
from rhddp.swimmer.divergence import Divergence

args = common.parse_args("divergence", "divergence vs. library size")
df = sweep.read(args.data)
params = sweep.params(args.data)
df["reached"] = df.reached.astype(bool)
main_metric = params.get("metrics", ["wrapped"])[0]  # what studies before the field ran
main = df[df.metric == main_metric]
wrapped = df[df.metric == "wrapped"]
links = sorted(df.n_links.unique())
sizes = sorted(df.library_size.unique())
seeds_of = {int(d): sorted(int(x) for x in g.seed.unique()) for d, g in df.groupby("n_links")}
n_seeds = min(len(v) for v in seeds_of.values())


def fractions(frame, by, column="diverged"):
    """Pooled fraction of ``column`` with 95 % CP and Wilson intervals per ``by`` group, the
    reached fraction, and the per-seed fractions' range."""
    t = M.divergence_fractions(frame.assign(diverged=frame[column]), by)
    extra = frame.groupby(by).agg(reached=("reached", "mean")).reset_index()
    per_seed = (frame.groupby([*by, "seed"])[column].mean().groupby(level=list(range(len(by))))
                .agg(seed_lo="min", seed_hi="max").reset_index())
    return t.merge(extra, on=by).merge(per_seed, on=by)


by = ["n_links", "limits", "library_size"]
table = fractions(main, by)
blow = fractions(main, by, "blow_up")
per_base = fractions(main[main.limits == "none"], ["n_links", "base", "library_size"])
# the study's metric against the wrapped one, on the same libraries and episodes
fold_cmp = (table.merge(fractions(wrapped, by), on=by, suffixes=("", "_wrapped"))
            if main_metric != "wrapped" else None)
raw = df[(df.metric == "raw") & (df.limits == "none")]
ahead = wrapped[(wrapped.limits == "none") & (wrapped.base == "ahead")]
metric_cmp = fractions(raw, ["n_links", "library_size"]).merge(
    fractions(ahead, ["n_links", "library_size"]), on=["n_links", "library_size"],
    suffixes=("_raw", "_wrapped"))
table  # noqa: B018 (the notebook cell's output)

# %%
fig, axes = plt.subplots(3, len(links), figsize=(4.2 * len(links), 9.0), squeeze=False,
                         sharex="col")
lim_style = {"none": dict(color="tab:red", marker="o"),
             "angular velocity 2 rad/s": dict(color="tab:blue", marker="s"),
             "torque 10 N m": dict(color="tab:green", marker="^")}
base_style = {"ahead": dict(color="tab:red", marker="o"), "aside": dict(color="tab:orange",
              marker="D"), "behind": dict(color="tab:purple", marker="v")}


band = common.band


for j, d in enumerate(links):
    ax_b, ax_l, ax_r = axes[:, j]
    for base, st in base_style.items():
        g = per_base[(per_base.n_links == d) & (per_base.base == base)].sort_values(
            "library_size")
        if len(g):
            band(ax_b, g, g.library_size, st, f"base {base}")
    g = metric_cmp[metric_cmp.n_links == d].sort_values("library_size")
    if len(g):
        raw_g = g.rename(columns=lambda c: c.removesuffix("_raw"))
        band(ax_b, raw_g, raw_g.library_size * 1.05, dict(color="0.4", marker="x"),
             "base ahead, raw metric (unwrapped angles)", ls="--")
    for lim, st in lim_style.items():
        g = table[(table.n_links == d) & (table.limits == lim)].sort_values("library_size")
        gb = blow[(blow.n_links == d) & (blow.limits == lim)].sort_values("library_size")
        if len(g):
            band(ax_l, g, g.library_size, st, f"diverged, limits: {lim}")
            ax_l.plot(gb.library_size, gb.fraction, ls=":", lw=1.5, color=st["color"],
                      label=f"blow-ups, limits: {lim}")
            ax_r.plot(g.library_size, g.reached, ls="-", lw=1, ms=5, label=f"limits: {lim}",
                      **st)
    for ax in (ax_b, ax_l, ax_r):
        ax.set_xscale("log")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
    # divergence with the wrapped metric is a few per cent at most: its own scale
    top = table[table.n_links == d].cp_hi.max()
    ax_l.set_ylim(-0.002, max(0.05, 1.15 * float(top)))
    ax_b.set_title(f"{d} links ({len(seeds_of[int(d)])} library seeds)", fontsize=10)
    ax_r.set_xlabel("library size (trajectories)")
    ax_r.set_xticks(sizes, [str(s) for s in sizes])
    ax_r.minorticks_off()
axes[0, 0].set_ylabel("diverged, no limits\n(by the single trajectory)")
axes[1, 0].set_ylabel("diverged (solid) / blown up (dotted)\nall bases, by limits")
axes[2, 0].set_ylabel("reached the last target (0.3 m)")
for i in range(3):
    axes[i, -1].legend(fontsize=7, loc="upper right")
n_ep = int(df.episode.max()) + 1
fig.suptitle(f"Divergence under surprise target jumps vs. library size: {n_ep} episodes per "
             f"library seed, base and size (95% CP intervals, {main_metric} metric unless "
             "marked)",
             fontsize=10)
fig.tight_layout()
common.save(fig, args.figures, "divergence")

# %% [markdown]
# ## Integrator or controller, and what the diverged episodes crossed

# %%
def attribution(frame):
    """Diverged episodes without limits: how many blew up, and how many of either were gone
    with the plant in substeps (the integrator's) rather than still there (the controller's)."""
    div = frame[(frame.limits == "none") & frame.diverged.astype(bool)]
    has = "diverged_substeps" in div and div.diverged_substeps.notna().all()
    return {
        "diverged": int(len(div)), "blow_ups": int(div.blow_up.astype(bool).sum()),
        "gone_with_substeps": int((~div.diverged_substeps.astype(bool)).sum()) if has else None,
        "blow_ups_gone_with_substeps": int((div.blow_up.astype(bool)
                                            & ~div.blow_up_substeps.astype(bool)).sum())
        if has else None,
    }


integrator = {"main": attribution(main), "wrapped": attribution(wrapped),
              "raw": attribution(df[df.metric == "raw"])}
reasons = (main[main.diverged.astype(bool)]
           .assign(reason=lambda f: [Divergence(int(r)).message for r in f.reason])
           .groupby(["n_links", "limits", "reason"]).size().rename("episodes").reset_index())
integrator  # noqa: B018


# %% [markdown]
# ## The numbers, and the paper's two claims

# %%
pct = common.pct


rows = ["| links | limits | library | diverged | fraction | 95% CP | seeds (min-max) | "
        "blow-ups | reached |", "|---:|---|---:|---:|---:|---|---|---:|---:|"]
merged = table.merge(blow[by + ["k"]].rename(columns={"k": "blown"}), on=by)
for _, r in merged.sort_values(by).iterrows():
    rows.append(f"| {r.n_links} | {r.limits} | {r.library_size} | {r.k}/{r.n} | "
                f"{pct(r.fraction)}% | [{pct(r.cp_lo)}, {pct(r.cp_hi)}]% | "
                f"{pct(r.seed_lo)}-{pct(r.seed_hi)}% | {r.blown} | {pct(r.reached)}% |")
base_rows = ["| links | single trajectory | library | diverged | 95% CP | reached |",
             "|---:|---|---:|---:|---|---:|"]
for _, r in per_base.sort_values(["n_links", "base", "library_size"]).iterrows():
    base_rows.append(f"| {r.n_links} | {r.base} | {r.library_size} | {pct(r.fraction)}% | "
                     f"[{pct(r.cp_lo)}, {pct(r.cp_hi)}]% | {pct(r.reached)}% |")
metric_rows = ["| links | library | diverged, raw metric | diverged, wrapped | "
               "reached, raw | reached, wrapped |", "|---:|---:|---:|---:|---:|---:|"]
for _, r in metric_cmp.sort_values(["n_links", "library_size"]).iterrows():
    metric_rows.append(f"| {int(r.n_links)} | {int(r.library_size)} | {pct(r.fraction_raw)}% | "
                       f"{pct(r.fraction_wrapped)}% | {pct(r.reached_raw)}% | "
                       f"{pct(r.reached_wrapped)}% |")

fold_rows = [f"| links | limits | library | diverged, {main_metric} | diverged, wrapped | "
             f"reached, {main_metric} | reached, wrapped |", "|---:|---|---:|---:|---:|---:|---:|"]
fold_summary = {}
SHORT = dict(zip((lim[0] for lim in sweep.LIMITS), ("none", "angvel", "torque"), strict=True))
if fold_cmp is not None:
    for _, r in fold_cmp.sort_values(by).iterrows():
        fold_rows.append(f"| {r.n_links} | {r.limits} | {r.library_size} | {r.k}/{r.n} | "
                         f"{r.k_wrapped}/{r.n_wrapped} | {pct(r.reached)}% | "
                         f"{pct(r.reached_wrapped)}% |")
    for (d, lim), g in fold_cmp.groupby(["n_links", "limits"]):
        g21 = g[g.library_size == 21]
        fold_summary.setdefault(int(d), {})[SHORT.get(lim, lim)] = {
            "diverged": int(g.k.sum()), "diverged_wrapped": int(g.k_wrapped.sum()),
            "episodes": int(g.n.sum()),
            "diverged_21": int(g21.k.sum()), "diverged_21_wrapped": int(g21.k_wrapped.sum()),
            "reached_21": float(g21.reached.mean()),
            "reached_21_wrapped": float(g21.reached_wrapped.mean())}
    for lim, g in fold_cmp.groupby("limits"):
        fold_summary.setdefault("all", {})[SHORT.get(lim, lim)] = {
            "diverged": int(g.k.sum()), "diverged_wrapped": int(g.k_wrapped.sum()),
            "episodes": int(g.n.sum())}

#: the issue's targets for 21 trajectories (diverged at most, reached at least)
TARGETS = {3: (0.02, 0.90), 5: (0.02, 0.90), 10: (0.03, 0.75)}
per_links = {}
for d in links:
    t = table[(table.n_links == d) & (table.limits == "none")].set_index("library_size")
    pb = per_base[per_base.n_links == d]
    single = float(t.fraction.get(1, np.nan))
    with21 = float(t.fraction.get(21, np.nan))
    reached21 = float(t.reached.get(21, np.nan))
    if np.isfinite(with21):
        verdict = "agrees" if with21 <= 0.05 and with21 <= single else "differs"
        cap, floor = TARGETS.get(int(d), (None, None))
        target = (None if cap is None else
                  "met" if with21 <= cap and reached21 >= floor else "not met")
    else:
        verdict, target = "not measured (no 21-trajectory library in this profile)", None
    one, big = t.loc[t.index.min()], t.loc[t.index.max()]
    trend = ("more divergence with more trajectories" if big.cp_lo > one.cp_hi else
             "less divergence with more trajectories" if big.cp_hi < one.cp_lo else
             "no significant change")
    lim = table[(table.n_links == d) & (table.limits != "none")]
    av21 = table[(table.n_links == d) & (table.limits == "angular velocity 2 rad/s")
                 & (table.library_size == 21)]
    per_links[int(d)] = {
        "trend": trend, "single": single, "with_21": with21 if np.isfinite(with21) else None,
        "reached_21": reached21 if np.isfinite(reached21) else None,
        "largest_size": int(t.index.max()), "at_largest": float(t.fraction.iloc[-1]),
        "single_by_base": {b: float(g.fraction.iloc[0]) for b, g in
                           pb[pb.library_size == pb.library_size.min()].groupby("base")},
        "limited_diverged": int(lim.k.sum()), "limited_episodes": int(lim.n.sum()),
        "angvel_diverged_21": int(av21.k.sum()) if len(av21) else None,
        "angvel_episodes_21": int(av21.n.sum()) if len(av21) else None,
        "verdict_20_more": verdict, "issue_target_21": target,
    }
by_limit = {}
for lim, g in table[table.limits != "none"].groupby("limits"):
    by_limit[lim] = {"diverged": int(g.k.sum()), "episodes": int(g.n.sum()),
                     "verdict": "agrees" if int(g.k.sum()) == 0 else "differs"}
has21 = [v for v in per_links.values() if v["angvel_diverged_21"] is not None]
angvel_21 = ({"diverged": sum(v["angvel_diverged_21"] for v in has21),
              "episodes": sum(v["angvel_episodes_21"] for v in has21)} if has21 else {})
if angvel_21:
    angvel_21["target"] = "met" if angvel_21["diverged"] == 0 else "not met"
raw_vs = {int(d): {"raw": float(g.fraction_raw.max()), "wrapped": float(g.fraction_wrapped.max())}
          for d, g in metric_cmp.groupby("n_links")}
weights = sweep.read_weights(args.data)
weight_rows, weight_summary = ["| links | library | target weight | diverged, raw metric | "
                               "diverged, wrapped |", "|---:|---:|---:|---:|---:|"], {}
if weights is not None:
    wt = weights.groupby(["n_links", "library_size", "target_weight", "metric"]).diverged.mean()
    wt = wt.unstack("metric").reset_index()
    for _, r in wt.sort_values(["n_links", "target_weight"]).iterrows():
        weight_rows.append(f"| {int(r.n_links)} | {int(r.library_size)} | {r.target_weight:g} | "
                           f"{pct(r.raw)}% | {pct(r.wrapped)}% |")
    for d, g in wt.groupby("n_links"):
        g = g.set_index("target_weight")
        weight_summary[int(d)] = {"raw_min": float(g.raw.min()), "raw_max": float(g.raw.max()),
                                  "raw_at_weight_1": float(g.raw.get(1.0, np.nan)),
                                  "wrapped_at_weight_1": float(g.wrapped.get(1.0, np.nan)),
                                  "wrapped_max": float(g.wrapped.max())}
def _refined_text(params: dict) -> str:
    """How the study's extras were drawn, for the results page."""
    if params.get("refine"):
        steps = grow_schedule(max(params["sizes"]), params["grow"], params["refine_fraction"])
        held = ", ".join(f"{size}: {ref}" for size, _, ref in steps
                         if size > 1 and size in params["sizes"])
        return ("each step up in size adding half its extras (rounded down) as *refined* "
                "trajectories, started where the smaller library failed on training episodes "
                "of their own (`rhddp.refine`, docs/design.md §5; refined trajectories per "
                f"library size: {held}), the others at rest")
    if params.get("branches"):
        return "every second extra a branch trajectory, the others at rest"
    return "every extra started at rest"


reason_lines = [f"{r.n_links} links, limits {r.limits}: {r.episodes} x {r.reason}"
                for _, r in reasons.iterrows()]


# %% [markdown]
# Before and after per-task seeds (issue 29): the published numbers of the study before every
# library task had its own seeds (`docs/results/divergence_before_task_seeds.json`, the
# results page at 69829dc) beside this study's, row by row; only for the study of the
# results page (the same episodes, sizes and library trajectories), else not compared.

# %%
def before_after(table, per_links):
    path = common.REPO / "docs" / "results" / "divergence_before_task_seeds.json"
    same_study = (n_ep == 256 and params["episode_steps"] == 400
                  and params["receding_steps"] == 150 and sizes == [1, 6, 11, 21, 41])
    if not path.is_file() or not same_study:
        return "(compared for the study of the results page only)", {}
    old = json.loads(path.read_text())
    before = {(r["n_links"], r["limits"], r["library_size"]): r for r in old["rows"]}
    lines = ["| links | limits | library | diverged, before | diverged, after | "
             "reached, before | reached, after |", "|---:|---|---:|---:|---:|---:|---:|"]
    for _, r in table.sort_values(by).iterrows():
        b = before.get((int(r.n_links), r.limits, int(r.library_size)))
        if b is None:
            continue
        lines.append(f"| {r.n_links} | {r.limits} | {r.library_size} | "
                     f"{b['diverged']}/{b['episodes']} | {r.k}/{r.n} | "
                     f"{pct(b['reached'])}% | {pct(r.reached)}% |")
    targets = {d: {"before": old["per_links"].get(str(d), {}).get("issue_target_21"),
                   "after": v.get("issue_target_21"),
                   "reached_21_before": old["per_links"].get(str(d), {}).get("reached_21"),
                   "reached_21_after": v.get("reached_21")}
               for d, v in per_links.items()}
    return "\n".join(lines), {"revision": old["revision"], "targets": targets}


before_after_md, before_after_summary = before_after(table, per_links)
summary = {
    "episodes_per_point": n_ep, "seeds": int(n_seeds), "links": [int(d) for d in links],
    "seeds_per_links": {d: len(v) for d, v in seeds_of.items()},
    "seeds_text": "; ".join(f"{d} links: {len(v)}" for d, v in seeds_of.items()),
    "sizes_text": ", ".join(str(int(s)) for s in sizes),
    "per_links": per_links, "table_md": "\n".join(rows), "base_md": "\n".join(base_rows),
    "metric_md": "\n".join(metric_rows), "raw_vs_wrapped_max": raw_vs,
    "main_metric": main_metric, "fold_md": "\n".join(fold_rows), "fold": fold_summary,
    "weights_md": "\n".join(weight_rows), "weights": weight_summary,
    "angvel": by_limit.get("angular velocity 2 rad/s", {}), "angvel_21": angvel_21,
    "torque": by_limit.get("torque 10 N m", {}),
    "integrator": integrator,
    "reasons_md": "\n".join(f"- {r}" for r in reason_lines) or "- none",
    "episode_steps": params["episode_steps"], "receding_steps": params["receding_steps"],
    "jump_steps": params["jump_steps"],
    "refined_text": _refined_text(params),
    "before_after_md": before_after_md, "before_after": before_after_summary,
}
summary["per_links"]  # noqa: B018

# %%
common.update_numbers(args.figures, "divergence", summary)
