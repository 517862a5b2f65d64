# %% [markdown]
# # Fig. 1b: receding-horizon trajectories converge to a limit cycle
#
# Paper, Fig. 1b: *"Projections of the same receding-horizon trajectories onto the largest
# three eigenvectors of the full state covariance matrix. [...] the linear regime of the
# reward, here applied to a 3-swimmer, compels the RH trajectories to a steady swimming gait
# - a limit cycle."* (§3.3: *"all the trajectories are quickly compelled to converge to a
# one-dimensional manifold in state-space which describes steady-state swimming"*.)
#
# Data: the `receding` table of the `fig1b` run (`experiment=fig1b`: 3 links, N = 40, the base
# trajectory to a target 5 m ahead and extra ones to far targets, 15-25 m away, from jittered
# starts at rest). The state is the **body state**: the internal state without the target
# offset (relative angles, CoM velocity in the nose-link frame, angular velocities). The
# absolute state's position and heading, and the target offset, drift while the swimmer
# swims, so they would turn any cycle into a helix. Relative angles enter as
# `(cos θ̂_j, sin θ̂_j)`: they are stored unwrapped (`rhddp.swimmer.coordinates`), and during the
# start a joint may turn by a full 2π, which leaves the same shape 2π away.
#
# Measured, on the trajectories that stay in the linear regime (target > 2 m away) after a
# transient (the first third of the run): the gait period (autocorrelation), how close
# successive cycles come (return distance after one period, relative to the orbit's RMS
# size), how close the different trajectories' final cycles are to each other, and the
# steady swimming speed. Verdict rule: "converge to one limit cycle" when every steady
# trajectory's last return distance and the distance between the trajectories' last cycles
# are below 5 % of the orbit's size.
#
#     python -m analysis.fig1b [--data RUN_DIR] [--figures docs/figures]

# %%
import matplotlib.pyplot as plt
import numpy as np

from analysis import common
from analysis import metrics as M

args = common.parse_args("fig1b", "Fig. 1b: RH trajectories on the 3 leading eigenvectors")
run = args.data[0]
rh = common.read([run], "receding").sort_values(["trajectory", "step"])
d = int(rh.n_links.iloc[0])
dt = float(rh.time[rh.step == 1].iloc[0]) if (rh.step == 1).any() else 0.05
trajs = {int(j): g for j, g in rh.groupby("trajectory")}
def body_state(z):
    """``[cos θ̂, sin θ̂, v_t, v_n, θ̇]``: the internal state without the target offset, with the
    relative angles on the circle (see above): ``(T, 2(d−1) + 2 + d)``."""
    rel = z[:, 2 : d + 1]
    return np.concatenate([np.cos(rel), np.sin(rel), z[:, d + 1 :]], 1)


body = {j: body_state(common.stack(g.internal)) for j, g in trajs.items()}
dist = {j: np.hypot(g.nose_x - g.target_x, g.nose_y - g.target_y).to_numpy()
        for j, g in trajs.items()}

# %%
pca = M.pca(np.concatenate(list(body.values())), 3)
proj = {j: pca.project(b) for j, b in body.items()}
pca.explained  # noqa: B018 (the notebook cell's output)

# %% [markdown]
# ## The limit cycle, measured

# %%
skip_steps = len(rh) // len(trajs) // 3
cycles, speeds, far = {}, {}, []
for j, b in body.items():
    window = slice(skip_steps, None)
    if len(dist[j][window]) < 8 or dist[j][window].min() <= 2.0:
        continue  # braking or stopped: not steady swimming
    far.append(j)
    cycles[j] = M.limit_cycle(b, dt, skip=skip_steps * dt)
    g = trajs[j]
    nose = g[["nose_x", "nose_y"]].to_numpy()[skip_steps:]
    speeds[j] = float(np.linalg.norm(nose[-1] - nose[0]) / (dt * max(len(nose) - 1, 1)))
periods = [c.period for c in cycles.values() if np.isfinite(c.period)]
P = float(np.median(periods)) if periods else float("nan")

# distance between the trajectories' last two cycles (relative to the orbit size)
between = []
if np.isfinite(P) and len(far) > 1:
    n_last = int(round(2 * P / dt))
    last = {j: body[j][-n_last:] for j in far}
    size = np.mean([M.orbit_size(v) for v in last.values()])
    between = [M.orbit_distance(last[a], last[b]) / size for a in far for b in far if a != b]
summary = {
    "explained_variance": pca.explained, "explained_3": float(pca.explained.sum()),
    "trajectories": len(trajs), "steady_trajectories": far, "skip_s": skip_steps * dt,
    "period_s": P, "periods_s": {j: c.period for j, c in cycles.items()},
    "autocorrelation_at_period": {j: c.correlation for j, c in cycles.items()},
    "cycles_measured": {j: len(c.returns) for j, c in cycles.items()},
    "final_return": {j: c.final_return for j, c in cycles.items()},
    "max_final_return": max((c.final_return for c in cycles.values()
                             if np.isfinite(c.final_return)), default=None),
    "first_return": {j: (float(c.returns[0]) if len(c.returns) else None)
                     for j, c in cycles.items()},
    "median_first_return": float(np.median([c.returns[0] for c in cycles.values()
                                            if len(c.returns)]))
    if any(len(c.returns) for c in cycles.values()) else None,
    "median_cycles": float(np.median([len(c.returns) for c in cycles.values()]))
    if cycles else None,
    "n_steady": len(far),
    "between_trajectories": float(np.max(between)) if between else None,
    "steady_speed_m_s": float(np.median(list(speeds.values()))) if speeds else None,
    "n_links": d, "run": run.name,
}
summary["verdict"] = (
    "agrees" if summary["max_final_return"] is not None and summary["max_final_return"] < 0.05
    and (summary["between_trajectories"] or 0.0) < 0.05 else "differs (or too short a run)")
summary  # noqa: B018 (the notebook cell's output)

# %%
fig = plt.figure(figsize=(11, 4.8))
ax = fig.add_subplot(1, 2, 1, projection="3d")
colors = plt.cm.tab10(np.arange(len(proj)) % 10)
for c, (j, y) in zip(colors, proj.items(), strict=True):
    steady = "" if j in far else " (within 2 m of its target: not steady)"
    ax.plot(*y.T, lw=0.9, color=c, label=f"trajectory {j}{steady}")
    ax.scatter(*y[0], color=c, marker="o", s=18)
for k, setter in enumerate((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel)):
    setter(f"PC {k + 1} ({100 * pca.explained[k]:.1f}%)", fontsize=8)
ax.view_init(elev=28, azim=-55)
ax.set_title(f"{d}-link RH trajectories, 3 leading eigenvectors\n"
             f"({100 * pca.explained.sum():.1f}% of the variance; o: start)", fontsize=9)
ax.legend(fontsize=7, loc="upper left")
ax2 = fig.add_subplot(1, 2, 2)
for j, lc in cycles.items():
    if len(lc.returns):
        k = np.arange(len(lc.returns))
        ax2.semilogy(skip_steps * dt + k * lc.period, np.maximum(lc.returns, 1e-6), "o-",
                     color=colors[list(proj).index(j)], ms=3, label=f"trajectory {j}")
ax2.set_xlabel("time of the cycle's start (s)")
ax2.set_ylabel("return distance after one period / orbit size")
ax2.set_title(f"successive cycles (period {common.fmt(P)} s)", fontsize=9)
ax2.grid(alpha=0.3, which="both")
if any(len(lc.returns) for lc in cycles.values()):
    ax2.legend(fontsize=7)
fig.tight_layout()
common.save(fig, args.figures, "fig1b")

# %%
common.update_numbers(args.figures, "fig1b", summary)
