# %% [markdown]
# # Divergence vs. library size, with and without angular-velocity limits
#
# Paper, §4: *"When the state doesn't gravitate to one of the basins of attraction around the
# trajectories, numerical divergence can occur. This effect can be initiated by the user by
# quickly moving the target to a 'surprising' location. [...] When adding as few as 20
# additional trajectories, divergence is almost completely avoided."* And: *"By hard-limiting
# the torque to large but finite values, non-divergence can be guaranteed"* (footnote: *"We
# actually constrain angular velocities"*).
#
# Data: the `episodes` tables of the `experiments.evaluate` runs of the divergence study
# (`experiment=divergence_paper`): for each link count and library size one library
# (`experiments.build_library`), evaluated in closed loop on the same episodes (start at rest,
# a first target 3-6 m away, then two surprise jumps to 2-5 m from the nose within 1 rad of
# straight behind), without limits, with the paper's angular-velocity limits
# (`evaluate.limits.angular_velocity=2.0`) and with a torque limit
# (`evaluate.limits.torque=10.0`, the bound the paper's non-divergence argument needs).
# An episode has diverged when a torque, an angular velocity or the kinetic energy crossed the
# pipeline's divergence bounds, or a value became non-finite (`rhddp.simulate`).
#
# Intervals: 95 % Clopper-Pearson (exact; drawn) and Wilson (in the table) from the episode
# counts. Verdict rules, stated once: the paper's "almost completely avoided" is read as a
# diverged fraction <= 5 % with 21 trajectories (the base one + 20) and no more than with one;
# "non-divergence guaranteed" as no diverged episode under a limit (judged per kind of limit).
#
#     python -m analysis.divergence [--data SWEEP_OR_RUN_DIRS] [--figures docs/figures]

# %%
import matplotlib.pyplot as plt
import numpy as np

from analysis import common
from analysis import metrics as M

args = common.parse_args("divergence", "divergence vs. library size")
ep = common.read(args.data, "episodes")
def limits_label(w, tau):
    parts = ([] if np.isnan(w) else [f"joint ang. vel. <= {w:g} rad/s"]) + (
        [] if np.isnan(tau) else [f"torque <= {tau:g} N m"])
    return ", ".join(parts) or "none"


ep["limits"] = [limits_label(w, t) for w, t in zip(ep.angular_velocity_limit, ep.torque_limit,
                                                    strict=True)]
ep["reached"] = np.isfinite(ep.time_to_target)
table = M.divergence_fractions(ep, ["n_links", "limits", "library_size"])
reached = ep.groupby(["n_links", "limits", "library_size"]).agg(
    reached=("reached", "mean"), median_final_distance=("final_distance", "median"),
    episode_steps=("steps", "max")).reset_index()
table = table.merge(reached, on=["n_links", "limits", "library_size"])
reasons = (ep[ep.diverged].groupby(["n_links", "limits", "reason"]).size()
           .rename("episodes").reset_index())
table  # noqa: B018 (the notebook cell's output)

# %%
links = sorted(table.n_links.unique())
fig, axes = plt.subplots(2, len(links), figsize=(4.2 * len(links), 6.5), squeeze=False,
                         sharex="col")
styles = {"none": dict(color="tab:red", marker="o", label="no limits")}
more = iter([dict(color="tab:blue", marker="s"), dict(color="tab:green", marker="^"),
             dict(color="tab:purple", marker="v")])
for lim in sorted(set(table.limits) - {"none"}):
    styles[lim] = {**next(more), "label": f"limits: {lim}"}
shift = {lim: 1.04 ** (i - (len(styles) - 1) / 2) for i, lim in enumerate(styles)}
for j, d in enumerate(links):
    ax, axr = axes[0, j], axes[1, j]
    sub = table[table.n_links == d]
    for lim in [k for k in styles if k in set(sub.limits)]:
        g, st = sub[sub.limits == lim], styles[lim]
        g = g.sort_values("library_size")
        x = g.library_size.to_numpy() * shift[lim]
        yerr = np.stack([g.fraction - g.cp_lo, g.cp_hi - g.fraction])
        ax.errorbar(x, g.fraction, yerr=yerr, capsize=3, ls="-", lw=1, ms=5, **st)
        axr.plot(x, g.reached, ls="-", lw=1, ms=5, **{k: v for k, v in st.items()})
    ax.set_xscale("log")
    ax.set_ylim(-0.03, 1.03)
    ax.set_title(f"{d} links", fontsize=10)
    axr.set_ylim(-0.03, 1.03)
    axr.set_xlabel("library size (trajectories)")
    sizes = sorted(table[table.n_links == d].library_size.unique())
    axr.set_xticks(sizes, [str(s) for s in sizes])
    axr.minorticks_off()
    ax.grid(alpha=0.3)
    axr.grid(alpha=0.3)
axes[0, 0].set_ylabel("diverged fraction (95% CP interval)")
axes[1, 0].set_ylabel("reached the last target (0.3 m)")
axes[0, 0].legend(fontsize=8)
n_ep = int(table.n.max())
fig.suptitle(f"Divergence under surprise target jumps vs. library size ({n_ep} episodes "
             "per point)", fontsize=11)
fig.tight_layout()
common.save(fig, args.figures, "divergence")

# %% [markdown]
# ## What precedes a divergence: switching between library trajectories
# From the `steps` tables (only the columns needed): the rate at which the nearest library
# point jumps to another trajectory (`nn_trajectory` changes), in the last second before a
# divergence, against the rate over the whole of the episodes that did not diverge, for the
# runs without limits and with more than one trajectory.

# %%
cols = ["run_id", "episode", "step", "alive", "nn_trajectory", "library_size",
        "angular_velocity_limit", "torque_limit"]
st = common.read(args.data, "steps", columns=cols)
st = st[(st.library_size > 1) & st.angular_velocity_limit.isna() & st.torque_limit.isna()
        & st.alive]
st = st.sort_values(["run_id", "episode", "step"])
st["switch"] = (st.groupby(["run_id", "episode"]).nn_trajectory.diff().fillna(0) != 0)
div = ep[ep.diverged & ep.angular_velocity_limit.isna() & ep.torque_limit.isna()
         & (ep.library_size > 1)][["run_id", "episode", "diverged_step"]]
st = st.merge(div, on=["run_id", "episode"], how="left")
dt = 0.05
last = st[st.diverged_step.notna() & (st.step >= st.diverged_step - 20)]
calm = st[st.diverged_step.isna()]
switching = {
    "before_divergence_per_s": float(last.switch.mean() / dt) if len(last) else None,
    "non_diverged_per_s": float(calm.switch.mean() / dt) if len(calm) else None,
    "diverged_episodes": int(len(div)),
    "with_a_switch_in_last_s": float(last.groupby(["run_id", "episode"]).switch.any().mean())
    if len(last) else None,
}
switching  # noqa: B018 (the notebook cell's output)

# %% [markdown]
# ## The numbers, and the paper's two claims

# %%
def pct(x):
    return common.fmt(None if x is None else 100 * x, ".1f")


rows = ["| links | limits | library | diverged | fraction | 95% CP | 95% Wilson | reached |",
        "|---:|---|---:|---:|---:|---|---|---:|"]
for _, r in table.sort_values(["n_links", "limits", "library_size"]).iterrows():
    rows.append(f"| {r.n_links} | {r.limits} | {r.library_size} | {r.k}/{r.n} | "
                f"{pct(r.fraction)}% | [{pct(r.cp_lo)}, {pct(r.cp_hi)}]% | "
                f"[{pct(r.wilson_lo)}, {pct(r.wilson_hi)}]% | {pct(r.reached)}% |")

per_links = {}
for d in links:
    t = table[(table.n_links == d) & (table.limits == "none")].set_index("library_size")
    lim = table[(table.n_links == d) & (table.limits != "none")]
    av, tq = lim[lim.limits.str.startswith("joint")], lim[lim.limits.str.startswith("torque")]
    single = float(t.fraction.get(1, np.nan))
    with21 = float(t.fraction.get(21, np.nan))
    if np.isfinite(with21):
        verdict = ("agrees" if with21 <= 0.05 and with21 <= single else "differs")
    else:
        verdict = "not measured (no 21-trajectory library in this profile)"
    # trend from 1 trajectory to the largest library: CP intervals disjoint or not
    one, big = t.loc[t.index.min()], t.loc[t.index.max()]
    trend = ("more divergence with more trajectories" if big.cp_lo > one.cp_hi else
             "less divergence with more trajectories" if big.cp_hi < one.cp_lo else
             "no significant change")
    per_links[int(d)] = {
        "trend": trend, "single": single, "with_21": with21 if np.isfinite(with21) else None,
        "largest_size": int(t.index.max()), "at_largest": float(t.fraction.iloc[-1]),
        "min_fraction": float(t.fraction.min()),
        "size_of_min": int(t.fraction.idxmin()),
        "angvel_diverged": int(av.k.sum()), "angvel_episodes": int(av.n.sum()),
        "angvel_max_fraction": float(av.fraction.max()) if len(av) else None,
        "torque_diverged": int(tq.k.sum()), "torque_episodes": int(tq.n.sum()),
        "verdict_20_more": verdict,
    }
lim_all = table[table.limits != "none"]
by_limit = {}
for lim, g in lim_all.groupby("limits"):
    by_limit[lim] = {"diverged": int(g.k.sum()), "episodes": int(g.n.sum()),
                     "max_fraction": float(g.fraction.max()),
                     "verdict": "agrees" if int(g.k.sum()) == 0 else "differs"}
angvel = {k: v for k, v in by_limit.items() if k.startswith("joint")}
torque = {k: v for k, v in by_limit.items() if k.startswith("torque")}
pick = lambda d, key: next(iter(d.values()))[key] if d else None  # noqa: E731
reason_lines = [f"{r.n_links} links, limits {r.limits}: {r.episodes} x {r.reason}"
                for _, r in reasons.iterrows()]
summary = {
    "episodes_per_point": n_ep, "links": [int(d) for d in links],
    "sizes": {int(d): [int(s) for s in sorted(table[table.n_links == d].library_size.unique())]
              for d in links},
    "per_links": per_links, "table_md": "\n".join(rows),
    "by_limit": by_limit, "switching": switching,
    "sizes_text": "; ".join(f"{int(d)} links: " + ", ".join(
        str(int(x)) for x in sorted(table[table.n_links == d].library_size.unique()))
        for d in links),
    "angvel": {"diverged": pick(angvel, "diverged"), "episodes": pick(angvel, "episodes"),
               "verdict": pick(angvel, "verdict")},
    "torque": {"diverged": pick(torque, "diverged"), "episodes": pick(torque, "episodes"),
               "verdict": pick(torque, "verdict")},
    "reasons": reason_lines,
    "reasons_md": "\n".join(f"- {r}" for r in reason_lines) or "- none",
    "episode_steps": int(table.episode_steps.max()),
}
summary["per_links"]

# %%
common.update_numbers(args.figures, "divergence", summary)
