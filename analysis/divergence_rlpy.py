# %% [markdown]
# # The RLPy/GRL equations: does the paper's divergence follow from them?
#
# The public ports of the authors' code (RLPy 2013, GRL 2016) integrate angular equations with
# an extra term `+ Σ_k G_ik sin(θ_i − θ_k) θ̇_i θ̇_k` (they do not conserve energy), and RLPy's
# rewards `|p|²/(|p| + 1)` in place of eq. (8) (GRL's rewards the centre of mass's distance;
# docs/design.md, "A studied variant"). If the authors'
# swimmer carried the same term, the divergence the paper reports for single-trajectory
# controllers might come from it rather than from the library. This script sets the divergence
# study run with the variant (the pipeline's `python -m experiments.run -m
# experiment=divergence_rlpy sweep=divergence_rlpy` and its `_substeps` check: libraries built
# and evaluated with the variant's equations and reward) beside the same sweeps with the exact
# equations and eq. (8) (`variant.equations=exact variant.reward_form=paper`) and with each
# change alone (`variant.equations=exact`: the variant's reward only;
# `variant.reward_form=paper`: its equations only): same link counts, library seed, base
# trajectories, extra trajectories' tasks, library sizes, episodes, limits and metric.
# `analysis.all` runs all four (`analysis.all.VARIANTS`), each under its own name.
#
# The paper's pattern, stated once: single-trajectory libraries diverge noticeably (95 %
# Clopper-Pearson lower bound above 1 %) and 21 trajectories diverge at most 5 % and
# significantly less (their intervals do not overlap).
#
#     python -m analysis.divergence_rlpy [--data RUN_OR_SWEEP_DIRS] [--figures docs/figures]

# %%
import matplotlib.pyplot as plt
import pandas as pd

from analysis import common
from analysis import metrics as M
from analysis.studies.divergence import sweep
from experiments.readers import finished_runs, read_done

args = common.parse_args("divergence_rlpy", "the RLPy/GRL variant beside the exact equations")


#: the variants by (equations, reward): a short key and a label
VARIANTS = {("exact", "paper"): ("exact", "exact equations, eq. (8)"),
            ("rlpy", "rlpy"): ("rlpy", "RLPy/GRL equations and reward"),
            ("exact", "rlpy"): ("rlpy_reward", "exact equations, RLPy/GRL reward"),
            ("rlpy", "paper"): ("rlpy_equations", "RLPy/GRL equations, eq. (8)")}


# each run's (equations, reward form) from its config's variant section (null: exact, eq. 8)
runs: dict[tuple[str, str], list] = {}
substeps = 1
for run in finished_runs(args.data):
    cfg = common.run_config(run)
    v = cfg.get("variant") or {}
    runs.setdefault((v.get("equations", "exact"), v.get("reward_form", "paper")), []).append(run)
    substeps = max(substeps, int(cfg["evaluate"].get("substeps") or 1))
frames, wall = [], {}
for v, rs in runs.items():
    key, name = VARIANTS[v]
    df = sweep.read(rs)
    frames.append(df[df.metric == "wrapped"].assign(variant=name, key=key))
    wall[key] = sum(read_done(r).get("wall_time_s", 0.0) for r in rs)
if not frames:
    raise SystemExit("no finished variant runs to draw (python -m experiments.run -m "
                     "experiment=divergence_rlpy sweep=divergence_rlpy, or python -m analysis.all)")
df = pd.concat(frames, ignore_index=True)
df["reached"] = df.reached.astype(bool)
df["blow_up"] = df.blow_up.astype(bool)
by = ["key", "variant", "n_links", "limits", "library_size"]
table = M.divergence_fractions(df, by).merge(
    df.groupby(by).agg(reached=("reached", "mean"), blow_ups=("blow_up", "sum")).reset_index(),
    on=by)
per_base = M.divergence_fractions(df[df.limits == "none"],
                                  ["key", "variant", "n_links", "base", "library_size"])
table  # noqa: B018

# %%
variants = list(dict.fromkeys(table.sort_values("key").variant))
fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), squeeze=False)
style = {"exact equations, eq. (8)": dict(color="tab:blue", marker="o"),
         "RLPy/GRL equations and reward": dict(color="tab:red", marker="s"),
         "exact equations, RLPy/GRL reward": dict(color="tab:green", marker="^"),
         "RLPy/GRL equations, eq. (8)": dict(color="tab:orange", marker="v")}
links = sorted(table.n_links.unique())
dashes = {d: ls for d, ls in zip(links, ("-", "--", ":", "-."), strict=False)}
for v in variants:
    for ax, lim in zip(axes[0], ("none", "angular velocity 2 rad/s"), strict=True):
        for d in links:
            g = table[(table.variant == v) & (table.limits == lim)
                      & (table.n_links == d)].sort_values("library_size")
            if not len(g):
                continue
            common.band(ax, g, g.library_size, style.get(v, {}), f"{v}, {d} links",
                        ls=dashes.get(d, "-"))
        ax.set_title(f"limits: {lim}", fontsize=10)
for ax in axes[0]:
    ax.set_xscale("log")
    ax.set_xlabel("library size (trajectories)")
    ax.grid(alpha=0.3)
    sizes = sorted(table.library_size.unique())
    ax.set_xticks(sizes, [str(s) for s in sizes])
    ax.minorticks_off()
axes[0, 0].set_ylabel("diverged (95% CP)")
axes[0, 0].legend(fontsize=7)
fig.suptitle(f"Divergence vs. library size, {', '.join(map(str, links))} links: the RLPy/GRL "
             "variant beside the exact equations (same libraries' tasks, same episodes)",
             fontsize=10)
fig.tight_layout()
common.save(fig, args.figures, "divergence_rlpy")


# %%
pct = common.pct


rows = ["| links | equations and reward | limits | library | diverged | 95% CP | blow-ups | "
        "reached |", "|---:|---|---|---:|---:|---|---:|---:|"]
for _, r in table.sort_values(["n_links", "key", "limits", "library_size"]).iterrows():
    rows.append(f"| {r.n_links} | {r.variant} | {r.limits} | {r.library_size} | {r.k}/{r.n} "
                f"({pct(r.fraction)}%) | [{pct(r.cp_lo)}, {pct(r.cp_hi)}]% | {r.blow_ups} | "
                f"{pct(r.reached)}% |")
base_rows = ["| links | equations and reward | single trajectory | library | diverged | 95% CP |",
             "|---:|---|---|---:|---:|---|"]
for _, r in per_base.sort_values(["n_links", "key", "base", "library_size"]).iterrows():
    base_rows.append(f"| {r.n_links} | {r.variant} | {r.base} | {r.library_size} | "
                     f"{pct(r.fraction)}% | [{pct(r.cp_lo)}, {pct(r.cp_hi)}]% |")


def pattern(g) -> dict:
    """The paper's pattern (module docstring) for one variant's rows without limits."""
    g = g.set_index("library_size")
    one, big = g.loc[g.index.min()], g.loc[21 if 21 in g.index else g.index.max()]
    shows = bool(one.cp_lo > 0.01 and big.fraction <= 0.05 and big.cp_hi < one.cp_lo)
    return {"single": float(one.fraction), "single_cp_lo": float(one.cp_lo),
            "with_21": float(big.fraction), "largest": int(big.name),
            "reached_21": float(big.reached), "blow_ups_single": int(one.blow_ups),
            "pattern": "shows the paper's pattern" if shows else "does not show it"}


verdicts = {}
for (eq, d), g in table[table.limits == "none"].groupby(["key", "n_links"]):
    verdicts.setdefault(eq, {})[int(d)] = pattern(g)
names = {key: name for key, name in VARIANTS.values()}
verdict_lines = [
    f"- {d} links, {names[eq]}: one trajectory {pct(v['single'])}% "
    f"({v['blow_ups_single']} blow-ups), {v['largest']} trajectories {pct(v['with_21'])}% "
    f"(reached {pct(v['reached_21'])}%): {v['pattern']}"
    for eq, per in sorted(verdicts.items()) for d, v in sorted(per.items())]
#: per variant and limit, over link counts and sizes: diverged of episodes
limited = {}
for (eq, lim), g in table[table.limits != "none"].groupby(["key", "limits"]):
    limited.setdefault(eq, {})["torque" if lim.startswith("torque") else "angvel"] = {
        "diverged": int(g.k.sum()), "episodes": int(g.n.sum()), "blow_ups": int(g.blow_ups.sum())}
#: integrator or controller: the variant's diverged episodes without limits re-run with the
#: plant in substeps (the study's ``substeps``)
integrator = {}
for eq, g in df[(df.limits == "none") & df.diverged.astype(bool)].groupby("key"):
    integrator[eq] = {"diverged": int(len(g)), "blow_ups": int(g.blow_up.sum()),
                      "blow_ups_with_substeps": int(g.blow_up_substeps.astype(bool).sum()),
                      "diverged_with_substeps": int(g.diverged_substeps.astype(bool).sum())}
for eq in df.key.unique():  # variants without a divergence
    integrator.setdefault(eq, {"diverged": 0, "blow_ups": 0, "blow_ups_with_substeps": 0,
                               "diverged_with_substeps": 0})
summary = {"table_md": "\n".join(rows), "base_md": "\n".join(base_rows),
           "verdict_md": "\n".join(verdict_lines),
           "verdicts": verdicts, "limited": limited, "integrator": integrator, "wall_s": wall,
           "substeps": substeps,
           "links": [int(x) for x in links],
           "episodes_per_point": int(df.episode.max()) + 1,
           "seeds": sorted(int(s) for s in df.seed.unique()),
           "bases": sorted(df.base.unique())}
summary.update({f"{k}_text": ", ".join(map(str, summary[k])) for k in ("links", "seeds", "bases")})
summary["verdicts"]  # noqa: B018

# %%
common.update_numbers(args.figures, "divergence_rlpy", summary)
