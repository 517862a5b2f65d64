# %% [markdown]
# # Fig. 2b: the reward's shape, linear far away and quadratic near the target
#
# Paper, Fig. 2b: *"The functional form of the planar reward component
# r(x_nose) = −||x_nose||² / sqrt(||x_nose||² + 1). This form translates into a steady
# swimming gait at large distances with a smooth braking and stopping at the goal."* §3.3:
# *"designed to be linear in ||x_nose|| when far from the target and quadratic when close
# to it."*
#
# No experiment is needed: the curve is the library's own reward term
# (`rhddp.swimmer.reward.target_reward`, cx = 1). Measured: where it is within 5 % of its two
# regimes (closed forms in `analysis.metrics.reward_regimes`), and its slope far away (the constant
# "pull" that makes the far-field solution independent of the distance).
#
#     python -m analysis.fig2b [--figures docs/figures]

# %%
import matplotlib.pyplot as plt
import numpy as np
import torch

from analysis import common
from analysis import metrics as M
from rhddp.swimmer.reward import target_reward

args = common.parse_args("fig2b", "Fig. 2b: the reward shape", needs_data=False)

# %%
TOL = 0.05
r = np.linspace(0.0, 6.0, 601)
R = target_reward(torch.tensor(np.stack([r, np.zeros_like(r)], 1)), cx=1.0).numpy()
r_quad, r_lin = M.reward_regimes(TOL)
slope = np.gradient(-R, r)  # d|r|/dr: -> 1 far away
far_slope_5m = float(np.interp(5.0, r, slope))
r_quad, r_lin, far_slope_5m  # noqa: B018 (the notebook cell's output)

# %%
fig = plt.figure(figsize=(11, 4.2))
ax = fig.add_subplot(1, 2, 1)
ax.plot(r, R, "k", lw=2.2, label=r"$-|p|^2/\sqrt{|p|^2+1}$")
ax.plot(r, -r**2, "--", color="tab:blue", label=r"quadratic $-|p|^2$")
ax.plot(r, -r, "--", color="tab:red", label=r"linear $-|p|$")
ax.axvspan(0, r_quad, color="tab:blue", alpha=0.12,
           label=f"within {100 * TOL:.0f}% of quadratic (|p| ≤ {r_quad:.2f})")
ax.axvspan(r_lin, r[-1], color="tab:red", alpha=0.08,
           label=f"within {100 * TOL:.0f}% of linear (|p| ≥ {r_lin:.2f})")
ax.set_ylim(R.min() * 1.1, 0.3)
ax.set_xlim(0, r[-1])
ax.set_xlabel("|p|: nose-to-target distance (m)")
ax.set_ylabel("reward (cx = 1)")
ax.legend(fontsize=8, loc="lower left")
ax.grid(alpha=0.3)
ax.set_title("profile", fontsize=9)

ax3 = fig.add_subplot(1, 2, 2, projection="3d")
g = np.linspace(-3, 3, 61)
PX, PY = np.meshgrid(g, g)
Z = target_reward(torch.tensor(np.stack([PX, PY], -1)), cx=1.0).numpy()
ax3.plot_surface(PX, PY, Z, cmap="viridis", linewidth=0, antialiased=True, alpha=0.95)
ax3.set_xlabel("$p_x$")
ax3.set_ylabel("$p_y$")
ax3.set_zlabel("reward")
ax3.set_title("over the plane (the target at the origin)", fontsize=9)
fig.suptitle("Fig. 2b: the planar reward component of eq. (8)", fontsize=11)
fig.tight_layout()
common.save(fig, args.figures, "fig2b")

# %%
common.update_numbers(args.figures, "fig2b", {
    "tolerance": TOL, "quadratic_below_m": r_quad, "linear_above_m": r_lin,
    "slope_at_5m": far_slope_5m, "slope_at_0_5m": float(np.interp(0.5, r, slope)),
})
