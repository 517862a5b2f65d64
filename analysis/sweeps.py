# %% [markdown]
# # Beyond the paper: DDP sweeps per receding-horizon step
#
# Paper, §2.3: warm-started with the shifted policy, *"the second-order convergence of DDP is
# in full effect and the algorithm converges in 1 or 2 sweeps."*
#
# Data: the `receding` tables (column `sweeps`: DDP iterations of each solve, `status`) of
# every run that built receding-horizon trajectories: fig1, fig1b, fig2, the divergence
# study's libraries and the link-count runs. Step 0 is the cold solve from scratch and is
# counted apart. A re-solve with 0 sweeps was already converged (typically a swimmer at rest
# on its target); re-solves are capped by `receding.warm_iterations` (10).
#
#     python -m analysis.sweeps [--data RUN_DIRS] [--figures docs/figures]

# %%
import matplotlib.pyplot as plt
import numpy as np

from analysis import common
from analysis import metrics as M

args = common.parse_args("sweeps", "DDP sweeps per receding step")
rh = common.read(args.data, "receding")
rh = rh.drop_duplicates(["run_id", "trajectory", "step"])
warm, cold = rh[rh.step > 0], rh[rh.step == 0]

# %%
per_links = {}
for d, g in warm.groupby("n_links"):
    h = M.sweep_histogram(g.sweeps.to_numpy(), skip_first=False)
    h["one_or_two"] = float(g.sweeps.between(1, 2).mean())
    h["max_iterations"] = float((g.status == "MAX_ITERATIONS").mean())
    c = cold[cold.n_links == d].sweeps
    h["cold_median"] = float(c.median()) if len(c) else None
    h["cold_max"] = int(c.max()) if len(c) else None
    h["trajectories"] = int(len(c))
    per_links[int(d)] = h
overall = M.sweep_histogram(warm.sweeps.to_numpy(), skip_first=False)
overall["one_or_two"] = float(warm.sweeps.between(1, 2).mean())
overall["max_iterations"] = float((warm.status == "MAX_ITERATIONS").mean())
overall["runs"] = int(rh.run_id.nunique())
overall["cold_median"] = float(cold.sweeps.median()) if len(cold) else None
per_links  # noqa: B018 (the notebook cell's output)

# %%
fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [2, 1]})
links = sorted(per_links)
top = int(warm.sweeps.max()) if len(warm) else 0
bins = np.arange(top + 1)
width = 0.8 / max(len(links), 1)
for i, d in enumerate(links):
    s = warm[warm.n_links == d].sweeps.to_numpy()
    frac = np.bincount(s, minlength=top + 1) / max(len(s), 1)
    ax.bar(bins + (i - (len(links) - 1) / 2) * width, frac, width=width,
           label=f"{d} links ({len(s)} re-solves)")
ax.set_xticks(bins)
ax.set_xlabel("DDP sweeps of a warm-started re-solve")
ax.set_ylabel("fraction of receding steps")
ax.set_title(f"warm re-solves: {100 * overall['at_most_2']:.0f}% take at most 2 sweeps "
             f"({100 * overall['one_or_two']:.0f}% 1-2, {100 * overall['zero']:.0f}% 0)",
             fontsize=9)
ax.legend(fontsize=8)
ax.grid(alpha=0.3, axis="y")
if len(cold):
    for d in links:
        c = cold[cold.n_links == d].sweeps.to_numpy()
        ax2.plot(np.full(len(c), d) + np.random.default_rng(0).uniform(-0.15, 0.15, len(c)), c,
                 "o", ms=4, alpha=0.7)
ax2.set_xticks(links)
ax2.set_xlabel("links")
ax2.set_ylabel("DDP iterations")
ax2.set_title("cold solves from scratch (step 0)", fontsize=9)
ax2.grid(alpha=0.3)
fig.tight_layout()
common.save(fig, args.figures, "sweeps")

# %%
rows = ["| links | re-solves | mean sweeps | 0 sweeps | 1-2 sweeps | > 2 sweeps | cold solve "
        "(median iterations) |", "|---:|---:|---:|---:|---:|---:|---:|"]
for d, h in per_links.items():
    rows.append(f"| {d} | {h['n']} | {h['mean']:.2f} | {100 * h['zero']:.1f}% | "
                f"{100 * h['one_or_two']:.1f}% | {100 * (1 - h['at_most_2']):.1f}% | "
                f"{common.fmt(h['cold_median'], '.0f')} |")
common.update_numbers(args.figures, "sweeps", {"overall": overall, "per_links": per_links,
                                               "table_md": "\n".join(rows)})
