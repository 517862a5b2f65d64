# %% [markdown]
# # Beyond the paper: solver speed vs. state dimension
#
# Paper, §2.2.1: one DDP iteration costs `O(N m^γ1)` for the backward sweep, but *"the greater
# part of the computational effort is devoted to the measurement of the dynamical quantities
# in (4) or in the propagation of collocation vectors"*; §2.2.2: collocation adds an
# `O(N p^γ2)` term, with `p` quadratic in `n + m`, *"increas[ing] the running time only by a
# small factor"*. The swimmers run in real time in the paper's interactive package.
#
# Data: `tables/solver_speed.parquet` and `tables/receding_speed.parquet` of the solver runs
# (`python -m experiments.solver_runs -m experiment=solver_speed sweep=solver_speed`, and the
# same with `receding_speed`; one run per link count and Q-model): seconds per DDP iteration
# from scratch (one problem, absolute coordinates, N = 40, one thread, each Q-model), and
# seconds per warm-started
# receding-horizon step of one swimmer (internal coordinates, collocation, as the pipeline
# builds its libraries). Measured: the power-law exponent of each in the state dimension, the
# collocation / derivatives ratio, and the receding-horizon step against the control period
# dt = 0.05 s (real time).
#
#     python -m analysis.speed [--data RUN_OR_SWEEP_DIRS] [--figures docs/figures]

# %%
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import LogLocator, ScalarFormatter

from analysis import common
from analysis import metrics as M

args = common.parse_args("speed", "solver speed vs. state dimension")
s = common.read(args.data, "solver_speed")
s = s[s.batch == s.batch.min()]
rs = common.read(args.data, "receding_speed").sort_values("n_links")
DT = 0.05


def horizons(frame):
    """The horizons the rows were timed at, as the title states them."""
    return ", ".join(str(int(h)) for h in sorted(frame.horizon.unique())) or "n/a"


# %%
fits = {}
for q, g in s.groupby("q_model"):
    g = g.sort_values("state_dim")
    p, c = M.power_law(g.state_dim, g.s_per_iteration) if len(g) > 1 else (np.nan, np.nan)
    fits[q] = {"exponent": p, "prefactor": c,
               "per_iteration_s": dict(zip(g.n_links.astype(int), g.s_per_iteration,
                                           strict=True)),
               "max_links": int(g.n_links.iloc[-1])}
p_rh, c_rh = M.power_law(rs.internal_dim, rs.s_per_step_mean) if len(rs) > 1 else (np.nan,) * 2
rh = {"exponent": p_rh, "prefactor": c_rh,
      "per_step_s": dict(zip(rs.n_links.astype(int), rs.s_per_step_mean, strict=True)),
      "mean_sweeps": dict(zip(rs.n_links.astype(int), rs.mean_sweeps, strict=True)),
      "real_time_links": [int(d) for d in rs.n_links[rs.s_per_step_mean <= DT]],
      "slowdown_at_max": float(rs.s_per_step_mean.iloc[-1] / DT) if len(rs) else None,
      "max_links": int(rs.n_links.iloc[-1]) if len(rs) else None}
piv = s.pivot_table(index="n_links", columns="q_model", values="s_per_iteration")
ratio = (piv["collocation"] / piv["derivatives"]).to_dict() if piv.shape[1] == 2 else {}
fits  # noqa: B018 (the notebook cell's output)

# %%
fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11.5, 4.2))
colors = {"derivatives": "tab:blue", "collocation": "tab:green"}


def fitted(ax, x, y, p, c, color, label):
    ax.loglog(x, y, "o", color=color, label=label)
    if np.isfinite(p):
        n = np.linspace(x.min(), x.max(), 50)
        ax.loglog(n, c * n**p, "-", color=color, lw=0.8)


for q, g in s.groupby("q_model"):
    g = g.sort_values("state_dim")
    fitted(ax, g.state_dim, g.s_per_iteration, fits[q]["exponent"], fits[q]["prefactor"],
           colors.get(q, "k"), f"{q}: ~ n^{common.fmt(fits[q]['exponent'])}")
ax.set_xlabel("state dimension n = 4 + 2d")
ax.set_ylabel("seconds per DDP iteration")
ax.set_title(f"one DDP iteration from scratch (N = {horizons(s)}, 1 thread)", fontsize=10)
if len(rs):
    fitted(ax2, rs.internal_dim, rs.s_per_step_mean, p_rh, c_rh, "tab:green",
           f"collocation: ~ nz^{common.fmt(p_rh)}")
ax2.axhline(DT, color="gray", ls=":", lw=1, label=f"real time: dt = {DT} s")
ax2.set_xlabel("internal state dimension nz = 2d + 3")
ax2.set_ylabel("seconds per receding-horizon step")
ax2.set_title(f"one warm-started receding-horizon step (N = {horizons(rs)})", fontsize=10)
for a, dims in ((ax, s.state_dim), (ax2, rs.internal_dim)):
    ticks = sorted(dims.unique())
    a.set_xticks(ticks, [str(x) for x in ticks])
    a.minorticks_off()
    a.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    a.yaxis.set_major_formatter(ScalarFormatter())
    a.grid(alpha=0.3, which="both")
    a.legend(fontsize=8)
fig.tight_layout()
common.save(fig, args.figures, "speed")

# %%
md = ["| links | n | derivatives: s / iteration | collocation: s / iteration | RH step (s) | "
      "sweeps / RH step | RH step / dt |", "|---:|---:|---:|---:|---:|---:|---:|"]
for d in sorted(set(s.n_links) | set(rs.n_links)):
    it = {q: fits[q]["per_iteration_s"].get(int(d)) for q in fits}
    st = rh["per_step_s"].get(int(d))
    md.append(f"| {d} | {4 + 2 * d} | {common.fmt(it.get('derivatives'), '.4f')} | "
              f"{common.fmt(it.get('collocation'), '.4f')} | {common.fmt(st, '.3f')} | "
              f"{common.fmt(rh['mean_sweeps'].get(int(d)), '.1f')} | "
              f"{common.fmt(None if st is None else st / DT, '.1f')} |")
common.update_numbers(args.figures, "speed", {
    "table_md": "\n".join(md),
    "fits": fits, "collocation_over_derivatives": {int(k): v for k, v in ratio.items()},
    "receding": rh, "dt_s": DT, "horizon": int(s.horizon.iloc[0]),
    "receding_steps": int(rs.steps.iloc[0]) if len(rs) else 0,
})
