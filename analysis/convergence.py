# %% [markdown]
# # Beyond the paper: DDP from scratch, both Q-models
#
# Paper, §2.2.1: *"In practice, convergence can be expected after 10-100 iterations, with the
# stopping criterion easily determined as the size of the policy update plummets near the
# minimum."* §2.2.2 introduces the collocation-vector Q-model as an alternative to the
# derivatives of eq. (4), at the cost of more dynamics evaluations.
#
# Data: `tables/ddp_convergence.parquet` of the solver runs (`python -m experiments.solver_runs
# -m experiment=solver_convergence sweep=solver_convergence`, one run per link count and
# Q-model): the swimmer benchmark task (straight swimmer
# at rest, target 5 m away at an angle, N = 40, zero initial controls), solved by
# `rhddp.ddp.solve` with each Q-model (derivatives: Gauss-Newton, i.e. iLQR; collocation:
# the least-squares fit of §2.2.2), the pipeline's default solver settings.
#
# Measured: iterations until the reward is within 1e-3 (relative) of the best reward either
# model reached on that problem, the final statuses, and the seconds per iteration.
#
#     python -m analysis.convergence [--data RUN_OR_SWEEP_DIRS] [--figures docs/figures]

# %%
import matplotlib.pyplot as plt
import numpy as np

from analysis import common
from analysis import metrics as M

args = common.parse_args("convergence", "DDP convergence from scratch")
c = common.read(args.data, "ddp_convergence")
best = c.groupby(["n_links", "problem"]).reward.max().rename("best")
c = c.join(best, on=["n_links", "problem"])
TOL = 1e-3

# %%
stats = {}
for (d, q), g in c.groupby(["n_links", "q_model"]):
    its, finals, status = [], [], []
    for _, p in g.groupby("problem"):
        p = p.sort_values("iteration")
        J, Jbest = p.reward.to_numpy(), float(p.best.iloc[0])
        ok = np.flatnonzero(np.abs(J - Jbest) <= TOL * (1 + abs(Jbest)))
        its.append(int(p.iteration.iloc[ok[0]]) if len(ok) else None)
        finals.append((Jbest - J[-1]) / (1 + abs(Jbest)))
        status.append(str(p.status.iloc[0]))
    runs = g.drop_duplicates("problem")
    done = [i for i in its if i is not None]
    stats.setdefault(int(d), {})[q] = {
        "problems": len(its), "iterations_to_1e-3": its,
        "median_iterations_to_1e-3": float(np.median(done)) if done else None,
        "reached_1e-3": len(done), "final_gap_rel": finals, "status": status,
        "iterations_run": [int(i) for i in runs.iterations],
        "s_per_iteration": float(runs.wall_s.iloc[0] / max(runs.iterations.max(), 1)),
        "iterations_to_own_final_1e-3": [
            M.iterations_to_within(p.sort_values("iteration").reward.to_numpy()[1:], TOL)
            for _, p in g.groupby("problem")],
    }
stats  # noqa: B018 (the notebook cell's output)

# %%
links = sorted(stats)
fig, axes = plt.subplots(2, len(links), figsize=(4.4 * len(links), 6.5), squeeze=False)
colors = {"derivatives": "tab:blue", "collocation": "tab:green"}
for j, d in enumerate(links):
    ax, axg = axes[0, j], axes[1, j]
    for (q, b), p in c[c.n_links == d].groupby(["q_model", "problem"]):
        p = p.sort_values("iteration")
        ls = ["-", "--", ":", "-."][b % 4]
        ax.plot(p.iteration, p.reward, ls, color=colors.get(q, "k"), lw=1.3,
                label=f"{q}, problem {b}")
        gap = (p.best - p.reward) / (1 + p.best.abs())
        axg.semilogy(p.iteration, np.maximum(gap, 1e-12), ls, color=colors.get(q, "k"), lw=1.3)
    axg.axhline(TOL, color="gray", lw=0.8, ls=":")
    ax.set_title(f"{d} links (state dim {4 + 2 * d})", fontsize=10)
    ax.set_ylabel("total reward J")
    axg.set_ylabel("(J* − J) / (1 + |J*|)")
    axg.set_xlabel("DDP iteration")
    ax.grid(alpha=0.3)
    axg.grid(alpha=0.3, which="both")
axes[0, 0].legend(fontsize=7)
fig.suptitle("DDP from scratch (N = 40): reward per iteration, derivative vs collocation "
             "Q-model", fontsize=11)
fig.tight_layout()
common.save(fig, args.figures, "convergence")

# %%
rows = ["| links | Q-model | iterations to 1e-3 of the best (per problem) | final status | "
        "s / iteration |", "|---:|---|---|---|---:|"]
for d, by_q in stats.items():
    for q, v in by_q.items():
        its = ", ".join("not reached" if i is None else str(i) for i in v["iterations_to_1e-3"])
        rows.append(f"| {d} | {q} | {its} | {', '.join(sorted(set(v['status'])))} | "
                    f"{v['s_per_iteration']:.3f} |")
common.update_numbers(args.figures, "convergence", {"tolerance": TOL, "per_links": stats,
                                                    "table_md": "\n".join(rows)})
