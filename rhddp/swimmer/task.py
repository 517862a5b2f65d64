"""The swimmer task: swim the nose to a target (paper eq. 8) as a DDP problem (docs/design.md
§3, §4).

:class:`SwimmerTask` implements :class:`rhddp.ddp.problem.Problem` and its optional
capabilities :class:`~rhddp.ddp.problem.StepJacobians`,
:class:`~rhddp.ddp.problem.RewardDerivatives`, :class:`~rhddp.ddp.problem.FinalRewardDerivatives`,
:class:`~rhddp.ddp.problem.Restrictable`, :class:`~rhddp.ddp.problem.OpenLoopRollout`,
:class:`~rhddp.ddp.problem.PolicyRollout` and :class:`~rhddp.ddp.problem.CloudSamples` (the
last three by the compiled kernels,
:mod:`rhddp.swimmer.hooks`). Shapes as in :mod:`rhddp.ddp.problem`: ``x: (B, ..., n)``,
``u: (B, ..., m)``, rewards ``(B, ...)``, maximized.
"""

from __future__ import annotations

import copy
from typing import Literal

import torch
from torch import Tensor

from rhddp.swimmer import hooks
from rhddp.swimmer.coordinates import internal_dim, to_internal
from rhddp.swimmer.model import Swimmer
from rhddp.swimmer.params import CU, CX
from rhddp.swimmer.reward import (
    REWARD_FORMS,
    action_cost,
    reward_from_offset,
    target_reward_derivatives,
)


def _align(t: Tensor, x: Tensor) -> Tensor:
    """Align a per-problem tensor t: (B, k) or (k,) with x: (B, ..., n) -> (B, 1.., k)."""
    if t.dim() == 1:
        return t
    return t.reshape(t.shape[0], *([1] * (x.dim() - 2)), t.shape[-1])


class SwimmerTask:
    """Swim the nose of a d-link swimmer to a target (paper eq. 8), as a :class:`Problem`.

    ``coordinates="absolute"``: state ``x`` of dimension ``4 + 2d`` (docs/design.md §2), the target
    ``(2,)`` or per problem ``(B, 2)`` is held by the task.
    ``coordinates="internal"``: state ``z`` of dimension ``2d + 3`` (docs/design.md §3) that already
    encodes the target; ``step(z, u)`` maps to a pose, steps, and maps back (well defined by
    the rigid-motion equivariance of the dynamics) and the reward reads ``z[..., :2]`` (the
    target offset in the nose frame) and ``u`` only. Use :meth:`initial_state` to turn an
    absolute state (and target) into the task's state.

    Reward ``-cx |p|^2 / sqrt(|p|^2 + 1) - cu |u|^2`` per step (``reward="paper"``, eq. 8;
    ``reward="rlpy"``: the RLPy port's ``-cx |p|^2 / (|p| + 1) - cu |u|^2``, a studied
    non-default variant, docs/design.md §3); final reward ``final_weight`` times its state
    part. ``step_jacobians`` uses the swimmer's compiled
    complex-step Jacobians (chained with the coordinate maps' for internal coordinates).
    """

    def __init__(
        self,
        swimmer: Swimmer,
        target: Tensor | None = None,
        *,
        cx: float = CX,
        cu: float = CU,
        coordinates: Literal["absolute", "internal"] = "absolute",
        final_weight: float = 1.0,
        reward: Literal["paper", "rlpy"] = "paper",
    ) -> None:
        if reward not in REWARD_FORMS:
            raise ValueError(f"reward must be one of {REWARD_FORMS}, got {reward!r}")
        self.reward_form = reward
        if coordinates not in ("absolute", "internal"):
            raise ValueError(f"coordinates must be 'absolute' or 'internal', got {coordinates!r}")
        if coordinates == "absolute" and target is None:
            raise ValueError("the absolute-coordinate task needs a target")
        d = swimmer.n_links
        self.swimmer = swimmer
        self.target = None if target is None else torch.as_tensor(target, dtype=swimmer.dtype)
        self.cx, self.cu, self.final_weight = cx, cu, final_weight
        self.coordinates = coordinates
        self.state_dim = swimmer.state_dim if coordinates == "absolute" else internal_dim(d)
        self.action_dim = d - 1

    def take(self, idx: Tensor) -> SwimmerTask:
        """The task of the batch rows ``idx`` (a per-problem target ``(B, 2)`` is indexed; a
        shared one, ``(2,)`` or ``(1, 2)``, is kept)."""
        if self.target is None or self.target.dim() == 1 or self.target.shape[0] == 1:
            return self
        out = copy.copy(self)
        out.target = self.target[idx]
        return out

    def initial_state(self, x: Tensor, target: Tensor | None = None) -> Tensor:
        """Absolute state x: (B, 4+2d) (and target (2,) or (B, 2)) -> task state (B, n)."""
        if self.coordinates == "absolute":
            return x
        target = self.target if target is None else torch.as_tensor(target, dtype=x.dtype)
        return to_internal(self.swimmer, x, _align(target, x).expand(*x.shape[:-1], 2))

    def offset(self, x: Tensor) -> Tensor:
        """Target offset p: (B, ..., 2) (world frame if absolute, nose frame if internal)."""
        if self.coordinates == "internal":
            return x[..., :2]
        return _align(self.target, x) - self.swimmer.nose(x)

    def step(self, x: Tensor, u: Tensor) -> Tensor:
        sw = self.swimmer
        if self.coordinates == "absolute":
            return sw.step(x, u, check=False)
        return sw.step_internal(x, u, check=False)

    def cloud_samples(self, X: Tensor, U: Tensor, offsets: Tensor):
        """The collocation cloud's samples in compiled code
        (:class:`~rhddp.ddp.problem.CloudSamples`): ``dY (B, N, p, 1+n)`` and the rewards
        ``(B, N, p)``, or None."""
        out = hooks.cloud_residuals(self.swimmer, X, U, offsets,
                                    internal=self.coordinates == "internal")
        if out is None:
            return None
        dY, rot = out
        if rot is not None:  # internal: the target entries z[:2] are affine (CloudSamples)
            return dY, self.cloud_rewards(X, U, offsets), rot
        return dY, self.cloud_rewards(X, U, offsets)

    #: The internal state's target entries ``z[:2]`` (:class:`~rhddp.ddp.problem.
    #: MovableTarget`; only the internal task's cloud returns the rotations it needs).
    target_slice = slice(0, 2)

    def moved_target(self, rot: Tensor, delta: Tensor) -> Tensor:
        """A point's next target entries move by ``R δ`` when its own move by ``δ``, with
        ``R = [[c, −s], [s, c]]`` its rotation to the next nose frame: ``rot (B, s, p, 2)``
        the points' ``(c, s)``, ``delta (B, s, 2)`` -> ``(B, s, p, 2)``
        (:class:`~rhddp.ddp.problem.MovableTarget`)."""
        c, s = rot[..., 0], rot[..., 1]
        return torch.stack((c * delta[..., None, 0] - s * delta[..., None, 1],
                            s * delta[..., None, 0] + c * delta[..., None, 1]), -1)

    def cloud_rewards(self, X: Tensor, U: Tensor, offsets: Tensor) -> Tensor:
        """The rewards ``(B, N, p)`` at the cloud points ``(x_k, u_k) + offsets`` (``X (B, N+1,
        n)``, ``U (B, N, m)``, ``offsets (p, n+m)``), as ``reward`` computes them."""
        n = X.shape[-1]
        if self.coordinates == "internal":  # the reward needs only p = z[:2] and u
            # evaluated once per distinct (p, u) offset of the cloud (78 of the 10-link minimal
            # cloud's 561 points), each exactly as at its points
            rows, inverse = hooks.distinct_rows(offsets, (0, 1, *range(n, offsets.shape[1])))
            p = X[:, :-1, None, :2] + rows[:, :2]
            r = reward_from_offset(p, U.unsqueeze(2) + rows[:, 2:], cx=self.cx, cu=self.cu,
                                   form=self.reward_form)
            return r[:, :, inverse]
        Uc = U.unsqueeze(2) + offsets[:, n:]
        return self.reward(X[:, :-1].unsqueeze(2) + offsets[:, :n], Uc)

    def open_loop_rollout(self, x0: Tensor, U: Tensor):
        """The solver's initial rollout in compiled code
        (:class:`~rhddp.ddp.problem.OpenLoopRollout`), or None."""
        return hooks.open_loop_rollout(self.swimmer, x0, U,
                                       internal=self.coordinates == "internal")

    def policy_rollout(self, X: Tensor, U_ff: Tensor, K: Tensor):
        """The line search's closed-loop rollouts in compiled code
        (:class:`~rhddp.ddp.problem.PolicyRollout`), or None."""
        return hooks.policy_rollout(self.swimmer, X[:, 0], X, U_ff, K,
                                    internal=self.coordinates == "internal")

    def reward(self, x: Tensor, u: Tensor) -> Tensor:
        return reward_from_offset(self.offset(x), u, cx=self.cx, cu=self.cu,
                                  form=self.reward_form)

    def final_reward(self, x: Tensor) -> Tensor:
        p = self.offset(x)
        return self.final_weight * reward_from_offset(p, p[..., :0], cx=self.cx, cu=0.0,
                                                      form=self.reward_form)

    def _state_reward_derivatives(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The target term of the reward and its gradient (..., n) and Hessian (..., n, n) in
        the task's state, analytically (the chain rule through the nose in absolute
        coordinates, where ``nose = pos + Σ_j a_j (cos θ_j, sin θ_j)``)."""
        p = self.offset(x)
        T, gp, Hp = target_reward_derivatives(p, self.cx, form=self.reward_form)
        n = x.shape[-1]
        grad = x.new_zeros(*x.shape)
        hess = x.new_zeros(*x.shape, n)
        if self.coordinates == "internal":  # p = z[:2]
            grad[..., :2] = gp
            hess[..., :2, :2] = Hp
            return T, grad, hess
        sw = self.swimmer
        th = x[..., sw.ANG]
        a = sw.constants.nose_row.to(x.dtype)
        d = sw.n_links
        # J = d nose / d [pos, θ] (..., 2, 2+d); p = target − nose, so dp/dx = −J
        J = x.new_zeros(*x.shape[:-1], 2, 2 + d)
        J[..., 0, 0] = 1.0
        J[..., 1, 1] = 1.0
        J[..., 0, 2:] = -a * torch.sin(th)
        J[..., 1, 2:] = a * torch.cos(th)
        grad[..., : 2 + d] = -(J.transpose(-1, -2) @ gp[..., None])[..., 0]
        # ∂²nose/∂θ_j² = −a_j (cos θ_j, sin θ_j); the p-curvature term: −Σ_c gp_c ∂²nose_c
        curv = a * (gp[..., 0:1] * torch.cos(th) + gp[..., 1:2] * torch.sin(th))
        H = J.transpose(-1, -2) @ Hp @ J
        H[..., 2:, 2:] += torch.diag_embed(curv)
        hess[..., : 2 + d, : 2 + d] = H
        return T, grad, hess

    def reward_derivatives(self, x: Tensor, u: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The reward (...,), its gradient (..., n+m) and Hessian (..., n+m, n+m) in
        ``[x, u]``, analytically (the derivative Q-model uses them instead of autograd)."""
        T, gx, Hx = self._state_reward_derivatives(x)
        n, m = x.shape[-1], u.shape[-1]
        value = T - action_cost(u, self.cu)
        grad = torch.cat((gx, -2.0 * self.cu * u), -1)
        hess = x.new_zeros(*x.shape[:-1], n + m, n + m)
        hess[..., :n, :n] = Hx
        idx = torch.arange(n, n + m, device=x.device)
        hess[..., idx, idx] = -2.0 * self.cu
        return value, grad, hess

    def final_reward_derivatives(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """:meth:`final_reward` with its gradient (..., n) and Hessian (..., n, n)."""
        T, g, H = self._state_reward_derivatives(x)
        w = self.final_weight
        return w * T, w * g, w * H

    def step_jacobians(self, x: Tensor, u: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """F (..., n), F_x (..., n, n), F_u (..., n, m); NaN rows where x or u is not finite."""
        sw = self.swimmer
        good = torch.isfinite(x).all(-1) & torch.isfinite(u).all(-1)
        x = torch.where(good[..., None], x, torch.zeros_like(x))
        u = torch.where(good[..., None], u, torch.zeros_like(u))
        if self.coordinates == "absolute":
            F, F_x, F_u = sw.step_jacobians(x, u)
        else:
            F, F_x, F_u = (t.to(x.dtype) for t in sw.step_internal_jacobians(x, u))
        nan = torch.tensor(float("nan"), dtype=F.dtype)
        bad = ~good
        F = torch.where(bad[..., None], nan, F)
        F_x = torch.where(bad[..., None, None], nan, F_x)
        F_u = torch.where(bad[..., None, None], nan, F_u)
        return F, F_x, F_u

    def step_second_order(self, x: Tensor, u: Tensor, lam: Tensor):
        """F, F_x, F_u and ``λᵀ F_zz (..., n+m, n+m)`` for full DDP
        (:class:`~rhddp.ddp.problem.SecondOrderTerms`; :mod:`rhddp.swimmer.hooks_second_order`)."""
        from rhddp.swimmer import hooks_second_order

        return hooks_second_order.step_second_order(self, x, u, lam)

    def second_order_sweep(self, X: Tensor, U: Tensor, r_tilde: Tensor, Vt_N: Tensor,
                           mu: Tensor):
        """Full DDP's backward sweep in compiled code
        (:class:`~rhddp.ddp.problem.SecondOrderSweep`), or None."""
        from rhddp.swimmer import hooks_second_order

        return hooks_second_order.second_order_sweep(self, X, U, r_tilde, Vt_N, mu)
