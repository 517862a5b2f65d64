# %% [markdown]
# # Beyond the paper: time to target and final error vs. link count
#
# Paper, §4: controllers for swimmers of 3 to 10 links (state dimension 10 to 24) that
# *"perform quite well, turning, tracking and braking on approach to the target"*; no numbers.
#
# Data: the `links` runs (`experiment=links`, one per link count): the `receding` table of the
# base receding-horizon trajectory (straight swimmer at rest, target 5 m ahead, N = 40) and the
# `episodes` table of the single-trajectory library controller on the same task. Measured:
# time until the nose is first within 0.3 m of the target, the distance at the end
# (receding run: after `receding.steps`; episode: after `evaluate.steps`), and the fastest
# CoM speed along the receding-horizon trajectory.
#
#     python -m analysis.links [--data RUN_DIRS] [--figures docs/figures]

# %%
import matplotlib.pyplot as plt
import numpy as np

from analysis import common
from analysis import metrics as M

args = common.parse_args("links", "time to target and final error vs. link count")
rh = common.read(args.data, "receding")
ep = common.read(args.data, "episodes")
RADIUS = 0.3

# %%
rows = {}
for d, g in rh[rh.trajectory == 0].groupby("n_links"):
    g = g.sort_values("step")
    dist = np.hypot(g.nose_x - g.target_x, g.nose_y - g.target_y).to_numpy()
    dt = float(g.time.iloc[1] - g.time.iloc[0]) if len(g) > 1 else 0.05
    X = common.stack(g.state)
    v = np.linalg.norm(X[:, 2 + d : 4 + d], axis=1)
    e = ep[ep.n_links == d]
    rows[int(d)] = {
        "state_dim": 4 + 2 * int(d), "receding_steps": len(g),
        "rh_time_to_target_s": M.first_within(dist, RADIUS, dt),
        "rh_start_distance_m": float(dist[0]), "rh_final_distance_m": float(dist[-1]),
        "rh_peak_speed_m_s": float(v.max()),
        "lib_time_to_target_s": float(e.time_to_target.median()) if len(e) else None,
        "lib_final_distance_m": float(e.final_distance.median()) if len(e) else None,
        "lib_diverged": int(e.diverged.sum()) if len(e) else None,
        "episode_steps": int(e.steps.max()) if len(e) else None,
    }
rows  # noqa: B018 (the notebook cell's output)

# %%
d = np.array(sorted(rows))
get = lambda k: np.array([np.nan if rows[i][k] is None else rows[i][k] for i in d])  # noqa: E731
fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))


def plot(ax, key, style, label=None, floor=None):
    """One series, left out (no legend entry) when every value is n/a."""
    y = get(key)
    if not np.isfinite(y).any():
        return
    (ax.semilogy if floor else ax.plot)(d, y if floor is None else np.maximum(y, floor), style,
                                        label=label)


plot(axes[0], "rh_time_to_target_s", "o-", "receding-horizon DDP")
plot(axes[0], "lib_time_to_target_s", "s--", "single-trajectory library")
axes[0].set_ylabel(f"time to within {RADIUS} m (s)")
plot(axes[1], "rh_final_distance_m", "o-", "receding-horizon", floor=1e-4)
plot(axes[1], "lib_final_distance_m", "s--", "library", floor=1e-4)
axes[1].set_yscale("log")
axes[1].axhline(RADIUS, color="gray", ls=":", lw=0.8)
axes[1].set_ylabel("final nose-target distance (m, floor 1e-4)")
plot(axes[2], "rh_peak_speed_m_s", "o-")
axes[2].set_ylabel("peak CoM speed (m/s)")
for ax in axes:
    ax.set_xlabel("links")
    ax.set_xticks(d)
    ax.grid(alpha=0.3, which="both")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    if not ax.lines:
        ax.text(0.5, 0.5, "n/a for every link count", ha="center", transform=ax.transAxes)
# the task as the data has it (start distance, horizon), not as the preset is meant to be
start = float(np.median([r["rh_start_distance_m"] for r in rows.values()]))
horizons = ", ".join(str(int(h)) for h in sorted(rh.horizon.unique()))
fig.suptitle(f"Swimming to a target {start:.1f} m ahead from rest, by link count "
             f"(N = {horizons})", fontsize=11)
fig.tight_layout()
common.save(fig, args.figures, "links")

# %%
reached = [i for i in d if np.isfinite(rows[i]["rh_time_to_target_s"])]
md = ["| links | state dim | RH-DDP: time to target | RH-DDP: final distance | peak speed | "
      "library: time to target | library: final distance |", "|---:|---:|---:|---:|---:|---:|---:|"]
for i in d:
    r = rows[i]
    md.append(f"| {i} | {r['state_dim']} | {common.fmt(r['rh_time_to_target_s'], '.2f')} s | "
              f"{common.fmt(r['rh_final_distance_m'], '.3f')} m | "
              f"{common.fmt(r['rh_peak_speed_m_s'])} m/s | "
              f"{common.fmt(r['lib_time_to_target_s'], '.2f')} s | "
              f"{common.fmt(r['lib_final_distance_m'], '.3f')} m |")
common.update_numbers(args.figures, "links", {
    "radius_m": RADIUS, "per_links": rows, "links": [int(i) for i in d],
    "table_md": "\n".join(md), "receding_steps": max(r["receding_steps"] for r in rows.values()),
    "rh_reached": len(reached),
    "fastest_links": int(min(reached, key=lambda i: rows[i]["rh_time_to_target_s"]))
    if reached else None,
})
