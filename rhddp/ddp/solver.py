"""DDP solver: settings, ``solve``, result and status (DESIGN §4, paper §2.2).

Notation: ``B`` independent problems, horizon ``N``, state dim ``n``, action dim ``m``;
tensors are ``(B, [N or N+1], ...)``. The objective (sum of rewards plus final reward) is
**maximized**; ``V0, Vx, Vxx`` are the quadratic model of the reward-to-go.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import torch
from torch import Tensor

from rhddp.ddp.backward import Sweep, backward_sweep
from rhddp.ddp.cache import ModelCache
from rhddp.ddp.forward import line_search, rollout
from rhddp.ddp.problem import Problem, take_problems
from rhddp.ddp.qmodel import build_model, final_value, model_context
from rhddp.ddp.settings import DDPSettings, QModel  # noqa: F401


class DDPStatus(enum.Enum):
    """Why a problem stopped. The values are messages."""

    CONVERGED = "converged: the expected improvement and the policy update are negligible"
    MAX_ITERATIONS = "stopped at the maximum number of iterations"
    REGULARIZATION_LIMIT = "stopped: regularization mu exceeded mu_max without an improving step"
    NON_FINITE = "stopped: non-finite dynamics, reward or derivatives (last finite iterate kept)"


# Internal integer codes, 0 = still running.
_RUNNING = 0
_CODES = (None, *DDPStatus)
_CODE = {s: i for i, s in enumerate(_CODES) if s is not None}


@dataclass
class DDPHistory:
    """Per-iteration record, tensors of shape (I, B) for I iterations run.

    reward: J after the iteration; expected / actual: improvement predicted by the model for
    the chosen step (for alpha = 1 if none was accepted) and obtained; mu: regularization
    the sweep used; alpha: accepted step size (0 if none); accepted: a step was taken;
    running: the problem was still iterating.
    """

    reward: Tensor
    expected: Tensor
    actual: Tensor
    mu: Tensor
    alpha: Tensor
    accepted: Tensor
    running: Tensor


@dataclass
class DDPResult:
    """Solution of B problems.

    X: (B, N+1, n) states; U: (B, N, m) actions; k: (B, N, m) open-loop terms;
    K: (B, N, m, n) gains; V0: (B, N+1), Vx: (B, N+1, n), Vxx: (B, N+1, n, n) value model;
    total_reward: (B,) J; iterations: (B,) iterations run; status: one DDPStatus per
    problem; mu: (B,) final regularization; expected_improvement: (B,) of a full step
    under the final model; initial_reward: (B,) J of U0; history: per iteration.
    ``k, K, V*`` come from the last successful backward sweep, at the final (X, U) unless the
    problem stopped with NON_FINITE or REGULARIZATION_LIMIT during that sweep.
    """

    X: Tensor
    U: Tensor
    k: Tensor
    K: Tensor
    V0: Tensor
    Vx: Tensor
    Vxx: Tensor
    total_reward: Tensor
    iterations: Tensor
    status: list[DDPStatus]
    mu: Tensor
    expected_improvement: Tensor
    initial_reward: Tensor
    history: DDPHistory = field(repr=False)

    @property
    def converged(self) -> Tensor:
        """(B,) bool."""
        return torch.tensor([s is DDPStatus.CONVERGED for s in self.status])


def _increase(mu: Tensor, delta: Tensor, mask: Tensor, st: DDPSettings) -> tuple[Tensor, Tensor]:
    d = torch.clamp(delta * st.mu_growth, min=st.mu_growth)
    m = torch.clamp(mu * d, min=st.mu_min)
    return torch.where(mask, m, mu), torch.where(mask, d, delta)


def _decrease(mu: Tensor, delta: Tensor, mask: Tensor, st: DDPSettings) -> tuple[Tensor, Tensor]:
    d = torch.clamp(delta * st.mu_shrink, max=st.mu_shrink)
    m = mu * d
    m = torch.where(m > st.mu_min, m, torch.zeros_like(m))
    return torch.where(mask, m, mu), torch.where(mask, d, delta)


def _update_model(model, need: Tensor, problem: Problem, X: Tensor, U: Tensor,
                  st: DDPSettings, cloud):
    """The model at (X, U): built in full when there is none, rebuilt for the problems
    ``need`` only when the problem can be restricted to them (``take``), else in full."""
    if model is None:
        return build_model(problem, X, U, st, cloud)
    if not bool(need.any()):
        return model
    if not bool(need.all()):
        idx = need.nonzero().squeeze(1)
        sub = take_problems(problem, idx)
        if sub is not None:
            model.assign(idx, build_model(sub, X[idx], U[idx], st, cloud))
            return model
    return build_model(problem, X, U, st, cloud)


def solve(
    problem: Problem,
    x0: Tensor,
    U0: Tensor,
    settings: DDPSettings | None = None,
    *,
    cache: ModelCache | None = None,
) -> DDPResult:
    """Maximize ``sum_k r(x_k, u_k) + r_f(x_N)`` for B problems at once by DDP.

    x0: (B, n) initial states; U0: (B, N, m) initial actions. Every problem has its own
    ``mu``, line search and status; nothing loops over B. ``cache``: a :class:`ModelCache`
    shared by successive receding-horizon solves of the same problem (optional; the answer is
    the same up to ``cache.rtol`` effects, only cheaper). Each iteration applies, to every
    problem still running, these rules in this order:

    1. **Model.** Build the Q-model (derivatives or collocation) at the nominal (X, U): in
       full, or from the cache's shifted model on the first iteration, or not at all when no
       problem's nominal changed since the last iteration (the model is a function of the
       nominal only). A problem whose model (derivatives, cloud values) or initial rollout is
       non-finite stops with NON_FINITE, keeping its last finite iterate.
    2. **Backward sweep** with its current ``mu``. If ``mu I - Q_uu`` is not positive
       definite at some step (batched Cholesky) or the sweep is non-finite, ``mu`` grows and
       the sweep is repeated for those problems only; once ``mu > mu_max`` the problem stops
       with REGULARIZATION_LIMIT.
    3. **Convergence.** Let ``dV`` be the full step's expected improvement. The problem stops
       with CONVERGED when ``dV <= tol_expected (1 + |J|)`` AND
       ``max|k| <= tol_control (1 + max|U|)`` AND ``mu <= mu_min``. If the first two hold
       but ``mu > mu_min``, ``mu`` shrinks and the iteration ends without a step: a damped
       model in a shallow region predicts little and must not be taken for convergence.
    4. **Iteration limit.** A problem still running after ``max_iterations`` iterations
       stops with MAX_ITERATIONS (after the sweep of rule 2, so k, K, V match X, U).
    5. **Line search.** All ``alpha`` (log-spaced 1 .. alpha_min) are rolled out in one
       batch. A step is acceptable when its rollout is finite, its actual improvement is
       positive and at least ``accept_ratio`` times the expected ``dV(alpha)``. The
       acceptable step with the highest reward replaces the nominal and ``mu`` shrinks.
       If none is acceptable the nominal is kept; if then ``dV <= 100 eps (1 + |J|)``, below
       the floating-point resolution of the reward, the problem stops with CONVERGED
       (nothing measurable is left to gain); otherwise ``mu`` grows (past ``mu_max``:
       REGULARIZATION_LIMIT). Hence the reward never decreases.

    A stopped problem no longer changes.
    """
    st = DDPSettings() if settings is None else settings
    B, N, m = U0.shape
    n = x0.shape[-1]
    dtype, device = x0.dtype, x0.device
    eps = torch.finfo(dtype).eps
    alphas = torch.logspace(
        0.0, math.log10(st.alpha_min), st.line_search_steps, dtype=dtype, device=device
    )
    cloud = model_context(n, m, st, dtype, device)

    U = U0.clone()
    X, J, finite = rollout(problem, x0, U)
    if X.shape[0] != B or J.shape != (B,):
        raise ValueError(
            f"the problem maps a batch of {B} to {tuple(J.shape)} rewards: its per-problem "
            "parameters must have the batch size of x0 and U0"
        )
    J0 = J.clone()
    code = torch.zeros(B, dtype=torch.long, device=device)
    code[~finite] = _CODE[DDPStatus.NON_FINITE]
    mu = torch.full((B,), st.mu_init, dtype=dtype, device=device)
    delta = torch.ones(B, dtype=dtype, device=device)
    iterations = torch.zeros(B, dtype=torch.long, device=device)
    k = U.new_zeros(B, N, m)
    K = U.new_zeros(B, N, m, n)
    Vt = U.new_zeros(B, N + 1, 1 + n, 1 + n)
    dV_full = U.new_zeros(B)
    hist: dict[str, list[Tensor]] = {
        key: [] for key in ("reward", "expected", "actual", "mu", "alpha", "accepted", "running")
    }

    def stop(mask: Tensor, status: DDPStatus) -> None:
        code[mask & (code == _RUNNING)] = _CODE[status]

    model = None
    stale = torch.ones(B, dtype=torch.bool, device=device)  # nominal moved since the model
    for it in range(st.max_iterations + 1):
        running = code == _RUNNING
        if not bool(running.any()):
            break
        # Rule 1: model at the nominal, rebuilt only where a running problem's nominal moved.
        if model is None and cache is not None and it == 0:
            model = cache.shifted_model(problem, st, X, U, cloud)
            if model is not None:
                stale[:] = False
        model = _update_model(model, running & stale, problem, X, U, st, cloud)
        stale[:] = False
        stop(running & ~model.finite, DDPStatus.NON_FINITE)
        # Rule 2: regularized backward sweep, repeated where the factorization fails.
        Vt_N = final_value(problem, X[:, -1])
        stop(~torch.isfinite(Vt_N).flatten(1).all(1), DDPStatus.NON_FINITE)
        sweep: Sweep = backward_sweep(model, Vt_N, mu, n)
        fail = (code == _RUNNING) & ~sweep.ok
        while bool(fail.any()):
            mu, delta = _increase(mu, delta, fail, st)
            stop(fail & (mu > st.mu_max), DDPStatus.REGULARIZATION_LIMIT)
            fail &= code == _RUNNING
            if not bool(fail.any()):
                break
            idx = fail.nonzero().squeeze(1)
            sub = backward_sweep(model.take(idx), Vt_N[idx], mu[idx], n)
            sweep.assign(idx, sub)
            fail[idx] = ~sub.ok
        running = code == _RUNNING
        r3 = running[:, None, None]
        k = torch.where(r3, sweep.k, k)
        K = torch.where(r3[..., None], sweep.K, K)
        Vt = torch.where(r3[..., None], sweep.Vt, Vt)
        dV = sweep.dV1 + 0.5 * sweep.dV2
        dV_full = torch.where(running, dV, dV_full)
        # Rule 3: convergence, judged only on an undamped model.
        small = (dV <= st.tol_expected * (1.0 + J.abs())) & (
            k.abs().flatten(1).amax(1) <= st.tol_control * (1.0 + U.abs().flatten(1).amax(1))
        )
        stop(running & small & (mu <= st.mu_min), DDPStatus.CONVERGED)
        # Rule 4: iteration limit.
        if it == st.max_iterations:
            stop(code == _RUNNING, DDPStatus.MAX_ITERATIONS)
            break
        running = code == _RUNNING
        if not bool(running.any()):
            break
        soften = running & small
        search = running & ~soften
        mu_used = mu.clone()
        alpha = U.new_zeros(B)
        actual = U.new_zeros(B)
        expected = torch.where(search, dV, torch.zeros_like(dV))
        accepted = torch.zeros(B, dtype=torch.bool, device=device)
        # Rule 5: batched line search.
        if bool(search.any()):
            Xh, Uh, Jh, fin = line_search(problem, X, U, k, K, alphas)
            exp_a = sweep.expected(alphas)  # (B, A)
            dJ = Jh - J[:, None]
            ok = fin & (dJ > 0) & (dJ >= st.accept_ratio * exp_a) & search[:, None]
            best = torch.where(ok, Jh, torch.full_like(Jh, -math.inf)).argmax(1)
            accepted = ok.any(1)
            rows = torch.arange(B, device=device)
            acc3 = accepted[:, None, None]
            X = torch.where(acc3, Xh[rows, best], X)
            U = torch.where(acc3, Uh[rows, best], U)
            J_new = Jh[rows, best]
            actual = torch.where(accepted, J_new - J, actual)
            expected = torch.where(accepted, exp_a[rows, best], expected)
            alpha = torch.where(accepted, alphas[best], alpha)
            J = torch.where(accepted, J_new, J)
            mu, delta = _decrease(mu, delta, accepted, st)
            rejected = search & ~accepted
            # Below the reward's floating-point resolution no improvement is measurable.
            stop(rejected & (dV <= 100.0 * eps * (1.0 + J.abs())), DDPStatus.CONVERGED)
            rejected &= code == _RUNNING
            mu, delta = _increase(mu, delta, rejected, st)
            stop(rejected & (mu > st.mu_max), DDPStatus.REGULARIZATION_LIMIT)
        mu, delta = _decrease(mu, delta, soften, st)
        stale |= accepted
        iterations += running.long()
        for key, value in (
            ("reward", J),
            ("expected", expected),
            ("actual", actual),
            ("mu", mu_used),
            ("alpha", alpha),
            ("accepted", accepted),
            ("running", running),
        ):
            hist[key].append(value.clone())

    if cache is not None:
        if model is None or bool(stale.any()):  # a nominal moved after the last model
            cache.clear()
        else:
            cache.store(problem, st, X, U, model)

    def stacked(key: str, like: Tensor) -> Tensor:
        return torch.stack(hist[key]) if hist[key] else like.new_zeros(0, B)

    history = DDPHistory(
        reward=stacked("reward", J),
        expected=stacked("expected", J),
        actual=stacked("actual", J),
        mu=stacked("mu", J),
        alpha=stacked("alpha", J),
        accepted=stacked("accepted", code.bool()),
        running=stacked("running", code.bool()),
    )
    return DDPResult(
        X=X,
        U=U,
        k=k,
        K=K,
        V0=0.5 * Vt[..., 0, 0],
        Vx=Vt[..., 1:, 0],
        Vxx=Vt[..., 1:, 1:],
        total_reward=J,
        iterations=iterations,
        status=[_CODES[c] for c in code.tolist()],
        mu=mu,
        expected_improvement=dV_full,
        initial_reward=J0,
        history=history,
    )
