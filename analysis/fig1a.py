# %% [markdown]
# # Fig. 1a: the receding-horizon trajectory and its finite-horizon plans
#
# Paper, Fig. 1a: *"three snapshots of the receding horizon trajectory (dotted) with the
# current finite-horizon optimal trajectory (solid) appended, for two state dimensions."*
#
# Data: the `receding` and `plans` tables of the `fig1` run (`experiment=fig1`: a 3-link
# swimmer, N = 40, target 5 m ahead, plans kept at three receding steps). Shown: the angular
# velocities of links 1 and 2. Measured: how far each plan departs from what the receding
# horizon then really did, over the first and the second half of its horizon.
#
#     python -m analysis.fig1a [--data RUN_DIR] [--figures docs/figures]

# %%
import matplotlib.pyplot as plt
import numpy as np

from analysis import common

args = common.parse_args("fig1a", "Fig. 1a: two angular velocities, RH trajectory + plans")
run = args.data[0]
rh = common.read([run], "receding")
plans = common.read([run], "plans")
rh = rh[rh.trajectory == 0].sort_values("step")
plans = plans[plans.trajectory == 0]
t = rh.time.to_numpy()
w = common.stack(rh.angular_velocity)
dt = float(np.diff(t[:2])[0]) if len(t) > 1 else 0.05
moments = sorted(plans.plan_step.unique())
N = int(plans.k.max()) if len(plans) else 0

# %% [markdown]
# ## How far the plans depart from the executed trajectory
# For the plan made at step `t0` (states `k = 0 … N`), the RMS difference from the receding-
# horizon trajectory at steps `t0 + k`, over all `d` angular velocities, for `k < N/2` and
# `k >= N/2`, in rad/s; and the RMS angular velocity of the whole run as the scale.

# %%
scale = float(np.sqrt(np.mean(w**2))) if len(w) else float("nan")
departures = {}
for t0 in moments:
    p = plans[plans.plan_step == t0].sort_values("k")
    wp = common.stack(p.angular_velocity)
    k = p.k.to_numpy()
    ok = t0 + k < len(w)
    diff = wp[ok] - w[t0 + k[ok]]
    half = k[ok] < N / 2
    rms = lambda a: float(np.sqrt(np.mean(a**2))) if a.size else float("nan")  # noqa: E731
    departures[int(t0)] = {"time_s": float(t0 * dt), "rms_first_half": rms(diff[half]),
                           "rms_second_half": rms(diff[~half]), "compared_steps": int(ok.sum())}
departures  # noqa: B018 (the notebook cell's output)

# %%
fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
colors = plt.cm.viridis(np.linspace(0.1, 0.8, max(len(moments), 1)))
for j, ax in enumerate(axes):
    if w.shape[1] > j:
        ax.plot(t, w[:, j], ":", color="k", lw=1.2, label="receding-horizon trajectory")
    for c, t0 in zip(colors, moments, strict=False):
        p = plans[plans.plan_step == t0].sort_values("k")
        wp = common.stack(p.angular_velocity)
        ax.plot(p.time, wp[:, j], "-", color=c, lw=2, label=f"plan at t = {t0 * dt:.1f} s")
        ax.plot(p.time.iloc[0], wp[0, j], "o", color=c, ms=4)
    ax.set_ylabel(rf"$\dot\theta_{j + 1}$ (rad/s)")
    ax.grid(alpha=0.3)
axes[0].legend(loc="upper right", fontsize=8, ncol=2)
axes[-1].set_xlabel("time (s)")
fig.suptitle(f"Fig. 1a: {int(rh.n_links.iloc[0])}-link swimmer, N = {N}: receding-horizon "
             "trajectory (dotted) and finite-horizon plans (solid)", fontsize=10)
fig.tight_layout()
common.save(fig, args.figures, "fig1a")

# %%
rows = ["| plan made at | RMS departure, k < N/2 | RMS departure, k >= N/2 |", "|---:|---:|---:|"]
rows += [f"| {v['time_s']:.1f} s | {common.fmt(v['rms_first_half'])} rad/s | "
         f"{common.fmt(v['rms_second_half'])} rad/s |" for v in departures.values()]
common.update_numbers(args.figures, "fig1a", {
    "table_md": "\n".join(rows),
    "run": run.name, "n_links": int(rh.n_links.iloc[0]), "horizon": N,
    "receding_steps": len(rh), "plan_steps": [int(m) for m in moments],
    "scale_rms": scale, "departures": departures,
    "max_rms_first_half": max((d["rms_first_half"] for d in departures.values()), default=None),
    "max_rms_second_half": max((d["rms_second_half"] for d in departures.values()),
                               default=None),
})
