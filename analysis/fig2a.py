# %% [markdown]
# # Fig. 2a: a 5-link swimmer, its nose and a ring-shaped target; swimming, braking, stopping
#
# Paper, Fig. 2a: *"A 5-swimmer with the 'nose' point at its tip and a ring-shaped target."*
# §3.3: the reward *"translates into a steady swimming gait at large distances with a smooth
# braking and stopping at the goal"*.
#
# Data: the `steps` and `episodes` tables of the `fig2` run (`experiment=fig2`: 5 links, a
# library of receding-horizon trajectories, closed-loop episodes from a straight swimmer at
# rest with a target 5 m away in a random direction). Drawn: the swimmer at the start, then
# frames of the episode whose target lies most nearly ahead (among those that end stopped at
# the target; else among those that reached it; else among all),
# and its distance and speed over time with the phases marked: braking begins (the last
# moment at 95% of the peak speed before the target is reached),
# reached (nose within the reach radius), stopped (reached and CoM speed < 0.05 m/s).
# The title says what the drawn episode did (reached, stopped, its final distance and speed),
# computed from its rows. The swimmer's geometry comes from the run's `config.yaml`.
#
#     python -m analysis.fig2a [--data RUN_DIR] [--figures docs/figures]

# %%
import matplotlib.pyplot as plt
import numpy as np
import torch
from matplotlib.patches import Circle

from analysis import common
from analysis import metrics as M

args = common.parse_args("fig2a", "Fig. 2a: a 5-link swimmer swims to a ring target")
run = args.data[0]
steps = common.read([run], "steps")
episodes = common.read([run], "episodes").sort_values("episode")
d = int(episodes.n_links.iloc[0])
swimmer = common.swimmer_for(run, d)
reach = float(common.run_config(run).get("evaluate", {}).get("reach_radius", 0.3))
dt = swimmer.dt
STOP_SPEED = 0.05  # m/s: "stopped" is within the reach radius and slower than this

# %%
def target_angle(g):
    """Angle of the first target from straight ahead of the nose (internal frame), rad."""
    z = g.internal.iloc[0]
    return float(np.arctan2(z[1], -z[0]))


per_ep = {int(e): g.sort_values("step") for e, g in steps.groupby("episode")}
angles = {e: target_angle(g) for e, g in per_ep.items()}
# prefer an episode that ends stopped at the target, then one that reached it, then any
ok = ~episodes.diverged
reached = episodes[np.isfinite(episodes.time_to_target) & ok]
stopped = reached[(reached.final_distance <= reach) & (reached.final_speed < STOP_SPEED)]
pool = stopped.episode.tolist() or reached.episode.tolist() or list(per_ep)
shown = min(pool, key=lambda e: abs(angles[e]))
g = per_ep[shown]
alive = g.alive.to_numpy()
X = torch.tensor(common.stack(g.state))
joints = swimmer.joints(X, check=False).numpy()  # (T, d+1, 2), nose first
dist, speed = g.distance.to_numpy(), g.speed.to_numpy()
phases = M.swim_phases(dist, speed, radius=reach, stop_speed=STOP_SPEED)
target = g[["target_x", "target_y"]].to_numpy()[0]
phases  # noqa: B018 (the notebook cell's output)

# %%
end = min(len(g) - 1, (phases.stopped + 20) if phases.stopped >= 0 else len(g) - 1)
named = {0: "start"}
for p, name in ((phases.braking, "braking"), (phases.reached, "reached"),
                (phases.stopped, "stopped")):
    if p >= 0:
        named.setdefault(p, name)
extra = [int(i) for i in np.linspace(0, end, 8).round()[1:] if min(
    abs(int(i) - k) for k in named) > 0.08 * end]
frames = sorted(set(named) | set(extra[: max(0, 7 - len(named))] + [end]))
frames = [i for i in frames if alive[i]]

# the title states what the drawn episode did (a figure's title says what it draws)
last = np.flatnonzero(alive)[-1] if alive.any() else 0
ending = f"ends {dist[last]:.2f} m from the target at {speed[last]:.2f} m/s"
if phases.reached >= 0 and phases.stopped >= 0:
    outcome = (f"reaches it at {phases.reached * dt:.1f} s, brakes and stops at "
               f"{phases.stopped * dt:.1f} s, {ending}")
elif phases.reached >= 0:
    outcome = f"reaches it at {phases.reached * dt:.1f} s but does not stop; {ending}"
else:
    outcome = f"does not reach it; {ending}"
if not alive.all():
    outcome += f" (diverged at {last * dt:.1f} s)"
outcome  # noqa: B018 (the notebook cell's output)

fig = plt.figure(figsize=(10, 9))
gs = fig.add_gridspec(2, 1, height_ratios=[2.2, 1])


def draw(ax, J, color="k", lw=2.2):
    ax.plot(J[:, 0], J[:, 1], "-", color=color, lw=lw, solid_capstyle="round")
    ax.plot(J[1:-1, 0], J[1:-1, 1], "o", color=color, ms=2.5)
    ax.plot(J[0, 0], J[0, 1], "o", color="crimson", ms=5, zorder=5)


# a filmstrip: frame c drawn shifted down by c rows (the chosen swim runs roughly along x)
pts = np.concatenate([joints[: end + 1].reshape(-1, 2), target[None]])
lo, hi = pts.min(0) - 0.5, pts.max(0) + 0.5
H = hi[1] - lo[1] + 0.3
ax = fig.add_subplot(gs[0])
for c, i in enumerate(frames):
    off = np.array([0.0, -c * H])
    ax.plot(*(joints[: i + 1, 0] + off).T, "-", color="crimson", lw=0.7, alpha=0.6)
    ax.add_patch(Circle(target + off, max(reach, 0.25), fill=False, lw=2.5,
                        color="tab:orange"))
    draw(ax, joints[i] + off)
    label = named.get(i, "")
    ax.text(lo[0] - 0.2, off[1] + 0.5 * (lo[1] + hi[1]), f"t = {i * dt:.1f} s\n{label}",
            ha="right", va="center", fontsize=8)
    if c:
        ax.axhline(off[1] + hi[1] + 0.15, color="0.85", lw=0.8)
ax.annotate("nose", joints[0, 0], xytext=(-6, 10), textcoords="offset points",
            color="crimson", fontsize=8)
ax.annotate("target", target, xytext=(12, -4), textcoords="offset points",
            color="tab:orange", fontsize=8)
ax.set_xlim(lo[0] - 2.2, hi[0])
ax.set_ylim(lo[1] - (len(frames) - 1) * H, hi[1])
ax.set_aspect("equal")
ax.set_yticks([])
ax.set_xlabel("x (m)")
ax.set_ylabel("frames, top to bottom (each row: y in m, shifted down)", fontsize=8)
ax.yaxis.set_label_position("right")  # the left margin holds the frames' times

ax2 = fig.add_subplot(gs[1])
t = g.time.to_numpy()
ax2.plot(t, dist, label="nose-target distance (m)")
ax2.plot(t, speed, label="CoM speed (m/s)")
for p, name, ls in ((phases.braking, "braking begins", "--"),
                    (phases.reached, f"reached ({reach:g} m)", "-."),
                    (phases.stopped, "stopped", ":")):
    if p >= 0:
        ax2.axvline(p * dt, color="gray", ls=ls, label=f"{name}, {p * dt:.1f} s")
ax2.set_xlabel("time (s)")
ax2.set_ylabel("distance (m), speed (m/s)")
ax2.grid(alpha=0.3)
ax2.legend(fontsize=8, ncol=3)
fig.suptitle(f"Fig. 2a: a {d}-link swimmer (nose: red dot) and a ring target (episode {shown}; "
             f"red line: nose trail)\n{outcome}", fontsize=10)
fig.tight_layout()
common.save(fig, args.figures, "fig2a")

# %%
ok = ~episodes.diverged
common.update_numbers(args.figures, "fig2a", {
    "run": run.name, "n_links": d, "episodes": len(episodes),
    "reached": int(np.isfinite(episodes.time_to_target).sum()),
    "diverged": int(episodes.diverged.sum()),
    "median_time_to_target_s": float(np.nanmedian(episodes.time_to_target))
    if np.isfinite(episodes.time_to_target).any() else None,
    "median_final_distance_m": float(episodes.final_distance[ok].median()) if ok.any() else None,
    "max_final_distance_m": float(episodes.final_distance[ok].max()) if ok.any() else None,
    "median_final_speed_m_s": float(episodes.final_speed[ok].median()) if ok.any() else None,
    "shown_episode": shown, "shown_target_angle_deg": float(np.degrees(angles[shown])),
    "shown_peak_speed_m_s": float(np.nanmax(speed)),
    "shown_braking_s": phases.braking * dt if phases.braking >= 0 else None,
    "shown_reached_s": phases.reached * dt if phases.reached >= 0 else None,
    "shown_stopped_s": phases.stopped * dt if phases.stopped >= 0 else None,
    "shown_final_distance_m": float(dist[alive][-1]) if alive.any() else None,
})
