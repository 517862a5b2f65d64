"""DDP solver: ``solve`` as named stages over one iteration state (docs/design.md §4, paper
§2.2).

Notation: ``B`` independent problems, horizon ``N``, state dim ``n``, action dim ``m``;
tensors are ``(B, [N or N+1], ...)``. The objective (sum of rewards plus final reward) is
**maximized**; ``V0, Vx, Vxx`` are the quadratic model of the reward-to-go.

One iteration is five stages, each a function named for its rule in :func:`solve`'s
docstring: :func:`build_or_reuse_model` (rule 1), :func:`regularized_sweep` (rule 2),
:func:`converged` (rule 3), the iteration limit (rule 4, in :func:`solve`),
:func:`try_steps` and :func:`accept_or_reject` (rule 5). Every stage acts on all problems at
once through masks; a stopped problem no longer changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from torch import Tensor

from rhddp.ddp.backward import Sweep, _finish, backward_sweep
from rhddp.ddp.cache import ModelCache
from rhddp.ddp.forward import line_search, rollout
from rhddp.ddp.problem import Problem, take_problems
from rhddp.ddp.qmodel import build_model, final_value, model_context
from rhddp.ddp.result import DDPHistory, DDPResult, DDPStatus
from rhddp.ddp.settings import DDPSettings
from rhddp.ddp.step_kernels import StepKernels, step_kernels

__all__ = ["DDPHistory", "DDPResult", "DDPSettings", "DDPStatus", "ModelCache", "solve"]

# Status codes of the iteration state; 0 = still running.
_RUNNING = 0
_CODES = (None, *DDPStatus)
_CODE = {s: i for i, s in enumerate(_CODES) if s is not None}
_HISTORY = ("reward", "expected", "actual", "mu", "alpha", "accepted", "running")


@dataclass
class Iterate:
    """The state of one solve of B problems, updated in place by the stages.

    X: (B, N+1, n), U: (B, N, m) nominal; J: (B,) its objective; code: (B,) status code
    (0 running); mu, delta: (B,) Levenberg-Marquardt regularization and its growth factor;
    iterations: (B,) iterations run; k, K, Vt: the last successful sweep's policy and
    homogeneous value model of each problem; dV_full: (B,) that sweep's full-step expected
    improvement; model: the Q-model at the nominal (None before the first); stale: (B,) the
    nominal moved since the model was built; mu_fallback: (B,) or None, the least ``mu`` an
    increase of the regularization goes to (:func:`increase_regularization`); kernels: the
    solver's compiled loops over the problem's step, or None (:mod:`rhddp.ddp.step_kernels`);
    Vt_N: (B, 1+n, 1+n) the final value model at ``X[:, -1]``, recomputed when a step was
    accepted (``final_moved``).
    """

    X: Tensor
    U: Tensor
    J: Tensor
    code: Tensor
    mu: Tensor
    delta: Tensor
    k: Tensor
    K: Tensor
    Vt: Tensor
    iterations: Tensor
    dV_full: Tensor
    stale: Tensor
    model: object = None
    kernels: StepKernels | None = None
    Vt_N: Tensor | None = None
    final_moved: bool = True
    mu_fallback: Tensor | None = None
    history: dict[str, list[Tensor]] = field(default_factory=lambda: {k: [] for k in _HISTORY})

    @property
    def running(self) -> Tensor:
        """(B,) bool: still iterating."""
        return self.code == _RUNNING

    def stop(self, mask: Tensor, status: DDPStatus) -> None:
        """Give the running problems in ``mask`` their final status."""
        self.code = torch.where(mask & (self.code == _RUNNING), _CODE[status], self.code)


def initial_iterate(problem: Problem, x0: Tensor, U0: Tensor, st: DDPSettings,
                    mu_fallback: Tensor | None = None,
                    kernels: StepKernels | None = None) -> Iterate:
    """Roll out U0 from x0; a problem whose rollout is non-finite starts stopped. ``kernels``:
    the compiled loops over the problem's step the solve uses (:mod:`rhddp.ddp.step_kernels`),
    kept on the iterate."""
    B, N, m = U0.shape
    n = x0.shape[-1]
    U = U0.clone()
    X, J, finite = rollout(problem, x0, U, kernels)
    if X.shape[0] != B or J.shape != (B,):
        raise ValueError(
            f"the problem maps a batch of {B} to {tuple(J.shape)} rewards: its per-problem "
            "parameters must have the batch size of x0 and U0"
        )
    dtype, device = x0.dtype, x0.device
    code = torch.zeros(B, dtype=torch.long, device=device)
    code[~finite] = _CODE[DDPStatus.NON_FINITE]
    return Iterate(
        X=X, U=U, J=J, code=code,
        mu=torch.full((B,), st.mu_init, dtype=dtype, device=device),
        delta=torch.ones(B, dtype=dtype, device=device),
        k=U.new_zeros(B, N, m), K=U.new_zeros(B, N, m, n),
        Vt=U.new_zeros(B, N + 1, 1 + n, 1 + n),
        iterations=torch.zeros(B, dtype=torch.long, device=device),
        dV_full=U.new_zeros(B),
        stale=torch.ones(B, dtype=torch.bool, device=device),
        kernels=kernels,
        mu_fallback=(None if mu_fallback is None else
                     _checked_mu_fallback(mu_fallback, B).to(dtype=dtype, device=device)),
    )


def _checked_mu_fallback(mu, B: int) -> Tensor:
    if not isinstance(mu, Tensor) or mu.shape != (B,):
        raise ValueError(f"mu_fallback must be a ({B},) tensor (one mu per problem), got "
                         f"{getattr(mu, 'shape', type(mu).__name__)}")
    if not bool((torch.isfinite(mu) & (mu >= 0)).all()):
        raise ValueError(f"mu_fallback must be finite and >= 0, got {mu.tolist()}")
    return mu


def increase_regularization(s: Iterate, mask: Tensor, st: DDPSettings) -> None:
    """``delta = max(growth, delta*growth)``, ``mu = max(mu_min, mu*delta)`` where ``mask``, and
    at least ``s.mu_fallback`` when given; a problem pushed past ``mu_max`` stops with
    REGULARIZATION_LIMIT."""
    d = torch.clamp(s.delta * st.mu_growth, min=st.mu_growth)
    m = torch.clamp(s.mu * d, min=st.mu_min)
    if s.mu_fallback is not None:
        m = torch.maximum(m, s.mu_fallback)
    s.mu, s.delta = torch.where(mask, m, s.mu), torch.where(mask, d, s.delta)
    s.stop(mask & (s.mu > st.mu_max), DDPStatus.REGULARIZATION_LIMIT)


def decrease_regularization(s: Iterate, mask: Tensor, st: DDPSettings) -> None:
    """``delta = min(shrink, delta*shrink)``, ``mu = mu*delta`` (0 below ``mu_min``) where
    ``mask``."""
    d = torch.clamp(s.delta * st.mu_shrink, max=st.mu_shrink)
    m = s.mu * d
    m = torch.where(m > st.mu_min, m, torch.zeros_like(m))
    s.mu, s.delta = torch.where(mask, m, s.mu), torch.where(mask, d, s.delta)


def build_or_reuse_model(s: Iterate, problem: Problem, st: DDPSettings, context,
                         cache: ModelCache | None) -> None:
    """Rule 1: the Q-model at the nominal. On the first iteration the cache's shifted model
    may serve (the problems it flags stale are built); afterwards only the running problems
    whose nominal moved are rebuilt (when the problem is not
    :class:`~rhddp.ddp.problem.Restrictable`, all of them are built and the others' rows
    kept). A problem whose model data are non-finite stops with NON_FINITE."""
    running = s.running
    if s.model is None and cache is not None:
        s.model = cache.shifted_model(problem, st, s.X, s.U, context)
        if s.model is not None:  # the problems whose nominal did not repeat are built below
            s.stale.copy_(cache.stale)
    need = running & s.stale
    if s.model is None:
        s.model = build_model(problem, s.X, s.U, st, context, s.kernels)
        s.stale[:] = False
    elif bool(need.any()):
        sub = None
        if not bool(need.all()):
            idx = need.nonzero().squeeze(1)
            sub = take_problems(problem, idx)
        if sub is not None:
            # a restriction keeps the step (the kernels were recorded on one row)
            s.model.assign(idx, build_model(sub, s.X[idx], s.U[idx], st, context, s.kernels))
            s.stale[need] = False  # (a stopped problem's rows stay stale: never carried over)
        else:  # built in full; the problems that needed no rebuild keep their rows (a cache's
            # shifted ones), so that what a problem gets does not depend on the others
            full = build_model(problem, s.X, s.U, st, context, s.kernels)
            keep = (~need).nonzero().squeeze(1)
            if len(keep):
                full.assign(keep, s.model.take(keep))
            s.model = full
            s.stale[:] = False
    s.stop(running & ~s.model.finite, DDPStatus.NON_FINITE)


def regularized_sweep(s: Iterate, problem: Problem, st: DDPSettings) -> Sweep:
    """Rule 2: the backward sweep with each problem's ``mu``, repeated with a larger ``mu``
    for the problems whose factorization failed (until it succeeds or ``mu > mu_max``).
    The running problems keep the sweep's policy and value model."""
    n = s.X.shape[-1]
    if s.Vt_N is None or s.final_moved:  # else the last sweep's (the same X_N, no step taken)
        s.Vt_N, s.final_moved = final_value(problem, s.X[:, -1], s.kernels), False
    Vt_N = s.Vt_N
    s.stop(~torch.isfinite(Vt_N).flatten(1).all(1), DDPStatus.NON_FINITE)
    data = s.model.sweep_data() if getattr(s.model, "compiled", False) else None
    if data is not None:  # the generic compiled path: the whole rule in one numba loop
        sweep = _compiled_sweep(s, st, Vt_N, data)
    else:
        sweep = backward_sweep(s.model, Vt_N, s.mu, n)
        fail = s.running & ~sweep.ok
        while bool(fail.any()):
            increase_regularization(s, fail, st)
            fail &= s.running
            if not bool(fail.any()):
                break
            idx = fail.nonzero().squeeze(1)
            sub = backward_sweep(s.model.take(idx), Vt_N[idx], s.mu[idx], n)
            sweep.assign(idx, sub)
            fail[idx] = ~sub.ok
    r3 = s.running[:, None, None]
    s.k = torch.where(r3, sweep.k, s.k)
    s.K = torch.where(r3[..., None], sweep.K, s.K)
    s.Vt = torch.where(r3[..., None], sweep.Vt, s.Vt)
    s.dV_full = torch.where(s.running, sweep.dV1 + 0.5 * sweep.dV2, s.dV_full)
    return sweep


def _compiled_sweep(s: Iterate, st: DDPSettings, Vt_N: Tensor, data: tuple) -> Sweep:
    """Rule 2 for a model built with the step kernels: the sweeps and their regularization
    increases (:func:`increase_regularization`'s formula, row by row) in one compiled loop
    (:func:`rhddp.ddp.backward_kernel.regularized_sweep`); the same numbers for every problem
    still running afterwards."""
    from rhddp.ddp.backward_kernel import regularized_sweep as compiled

    kind, arrays, m = data
    np_ = lambda t: None if t is None else t.detach().contiguous().numpy()  # noqa: E731
    W, Vt_all, y0, info, mu, delta, limit = (torch.from_numpy(a) for a in compiled(
        kind, arrays, m, np_(Vt_N), np_(s.mu), np_(s.delta), np_(s.running),
        np_(s.mu_fallback), st.mu_growth, st.mu_min, st.mu_max))
    s.mu, s.delta = mu, delta
    s.stop(limit, DDPStatus.REGULARIZATION_LIMIT)
    return _finish(W, Vt_all, y0, info == 0, mu)


def converged(s: Iterate, sweep: Sweep, st: DDPSettings) -> Tensor:
    """Rule 3: (B,) the full step is negligible (expected improvement and policy update);
    such a problem stops with CONVERGED if its model is undamped (``mu <= mu_min``)."""
    dV = sweep.dV1 + 0.5 * sweep.dV2
    small = (dV <= st.tol_expected * (1.0 + s.J.abs())) & (
        s.k.abs().flatten(1).amax(1) <= st.tol_control * (1.0 + s.U.abs().flatten(1).amax(1))
    )
    s.stop(s.running & small & (s.mu <= st.mu_min), DDPStatus.CONVERGED)
    return small


@dataclass
class Steps:
    """Rule 5's candidate steps: rollouts Xh (B, A, N+1, n), Uh (B, A, N, m), their objective
    Jh (B, A), finiteness (B, A) and expected improvement (B, A) for each step size."""

    Xh: Tensor
    Uh: Tensor
    Jh: Tensor
    finite: Tensor
    expected: Tensor


def try_steps(s: Iterate, problem: Problem, sweep: Sweep, alphas: Tensor) -> Steps:
    """Rule 5, first half: every step size ``alpha`` rolled out in one batch."""
    Xh, Uh, Jh, finite = line_search(problem, s.X, s.U, s.k, s.K, alphas, s.kernels)
    return Steps(Xh, Uh, Jh, finite, sweep.expected(alphas))


def accept_or_reject(s: Iterate, steps: Steps, search: Tensor, dV: Tensor, alphas: Tensor,
                     st: DDPSettings) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Rule 5, second half, for the problems ``search``: a step is acceptable when finite and
    its actual improvement is positive and at least ``accept_ratio`` times expected; the
    acceptable step of highest objective becomes the nominal and ``mu`` shrinks. Without
    one, a problem whose expected improvement is below the objective's rounding stops with
    CONVERGED, the others' ``mu`` grows. Returns (accepted, alpha, actual, expected), (B,)."""
    B = s.J.shape[0]
    eps = torch.finfo(s.J.dtype).eps
    dJ = steps.Jh - s.J[:, None]
    ok = (steps.finite & (dJ > 0) & (dJ >= st.accept_ratio * steps.expected)
          & search[:, None])
    best = torch.where(ok, steps.Jh, torch.full_like(steps.Jh, -math.inf)).argmax(1)
    accepted = ok.any(1)
    # each problem's chosen step: row b * A + best[b] of the (B*A, ...) candidates
    flat = torch.arange(B, device=s.J.device) * steps.Jh.shape[1] + best
    pick = lambda T: T.flatten(0, 1).index_select(0, flat)  # noqa: E731 - T[rows, best]
    acc3 = accepted[:, None, None]
    s.X = torch.where(acc3, pick(steps.Xh), s.X)
    s.U = torch.where(acc3, pick(steps.Uh), s.U)
    J_new = pick(steps.Jh)
    zero = torch.zeros_like(s.J)
    actual = torch.where(accepted, J_new - s.J, zero)
    expected = torch.where(accepted, pick(steps.expected),
                           torch.where(search, dV, zero))
    alpha = torch.where(accepted, alphas[best], zero)
    s.J = torch.where(accepted, J_new, s.J)
    decrease_regularization(s, accepted, st)
    rejected = search & ~accepted
    # Below the objective's floating-point resolution no improvement is measurable.
    s.stop(rejected & (dV <= 100.0 * eps * (1.0 + s.J.abs())), DDPStatus.CONVERGED)
    increase_regularization(s, rejected & s.running, st)
    s.stale |= accepted
    s.final_moved = s.final_moved or bool(accepted.any())
    return accepted, alpha, actual, expected


def record(s: Iterate, **values: Tensor) -> None:
    """Append one iteration's per-problem values to the history."""
    for key in _HISTORY:
        s.history[key].append(values[key].clone())


def solve(
    problem: Problem,
    x0: Tensor,
    U0: Tensor,
    settings: DDPSettings | None = None,
    *,
    cache: ModelCache | None = None,
    mu_fallback: Tensor | None = None,
) -> DDPResult:
    """Maximize ``sum_k r(x_k, u_k) + r_f(x_N)`` for B problems at once by DDP.

    x0: (B, n) initial states; U0: (B, N, m) initial actions. Every problem has its own
    ``mu``, line search and status; nothing loops over B. ``cache``: a :class:`ModelCache`
    shared by successive receding-horizon solves of the same problem (optional; the answer is
    the same up to ``cache.rtol`` effects, only cheaper). ``mu_fallback``: (B,) the least ``mu``
    each increase of a problem's regularization goes to (rules 2 and 5), e.g. the ``mu`` a
    previous, similar solve needed (:attr:`rhddp.receding.RecedingSettings.warm_regularization`);
    every problem still starts at ``settings.mu_init``. Each iteration applies, to every
    problem still running, these rules in this order:

    1. **Model** (:func:`build_or_reuse_model`). Build the Q-model (derivatives or
       collocation) at the nominal (X, U): in full, or from the cache's shifted model on the
       first iteration, or not at all when no problem's nominal changed since the last
       iteration (the model is a function of the nominal only). A problem whose model
       (derivatives, cloud values) or initial rollout is non-finite stops with NON_FINITE,
       keeping its last finite iterate.
    2. **Backward sweep** (:func:`regularized_sweep`) with its current ``mu``. If
       ``mu I - Q_uu`` is not positive definite at some step (batched Cholesky) or the sweep
       is non-finite, ``mu`` grows and the sweep is repeated for those problems only; once
       ``mu > mu_max`` the problem stops with REGULARIZATION_LIMIT.
    3. **Convergence** (:func:`converged`). Let ``dV`` be the full step's expected
       improvement. The problem stops with CONVERGED when ``dV <= tol_expected (1 + |J|)``
       AND ``max|k| <= tol_control (1 + max|U|)`` AND ``mu <= mu_min``. If the first two
       hold but ``mu > mu_min``, ``mu`` shrinks and the iteration ends without a step: a
       damped model in a shallow region predicts little and must not be taken for
       convergence.
    4. **Iteration limit.** A problem still running after ``max_iterations`` iterations
       stops with MAX_ITERATIONS (after the sweep of rule 2, so k, K, V match X, U).
    5. **Line search** (:func:`try_steps`, :func:`accept_or_reject`). All ``alpha``
       (log-spaced 1 .. alpha_min) are rolled out in one batch. A step is acceptable when
       its rollout is finite, its actual improvement is positive and at least
       ``accept_ratio`` times the expected ``dV(alpha)``. The acceptable step with the
       highest reward replaces the nominal and ``mu`` shrinks. If none is acceptable the
       nominal is kept; if then ``dV <= 100 eps (1 + |J|)``, below the floating-point
       resolution of the reward, the problem stops with CONVERGED (nothing measurable is
       left to gain); otherwise ``mu`` grows (past ``mu_max``: REGULARIZATION_LIMIT).
       Hence the reward never decreases.

    A stopped problem no longer changes.
    """
    st = DDPSettings() if settings is None else settings
    B, N, m = U0.shape
    n = x0.shape[-1]
    dtype, device = x0.dtype, x0.device
    alphas = torch.logspace(
        0.0, math.log10(st.alpha_min), st.line_search_steps, dtype=dtype, device=device
    )
    context = model_context(n, m, st, dtype, device)
    s = initial_iterate(problem, x0, U0, st, mu_fallback, step_kernels(problem, x0, U0))
    J0 = s.J.clone()
    for it in range(st.max_iterations + 1):
        if not bool(s.running.any()):
            break
        build_or_reuse_model(s, problem, st, context, cache if it == 0 else None)
        sweep = regularized_sweep(s, problem, st)
        small = converged(s, sweep, st)
        if it == st.max_iterations:  # rule 4
            s.stop(s.running, DDPStatus.MAX_ITERATIONS)
            break
        running = s.running
        if not bool(running.any()):
            break
        soften = running & small
        search = running & ~soften
        mu_used = s.mu.clone()
        dV = sweep.dV1 + 0.5 * sweep.dV2
        zero = torch.zeros_like(s.J)
        accepted = torch.zeros(B, dtype=torch.bool, device=device)
        alpha, actual, expected = zero, zero, torch.where(search, dV, zero)
        if bool(search.any()):
            steps = try_steps(s, problem, sweep, alphas)
            accepted, alpha, actual, expected = accept_or_reject(s, steps, search, dV, alphas,
                                                                 st)
        decrease_regularization(s, soften, st)
        s.iterations += running.long()
        record(s, reward=s.J, expected=expected, actual=actual, mu=mu_used, alpha=alpha,
               accepted=accepted, running=running)

    if cache is not None:
        if s.model is None:
            cache.clear()
        else:  # a problem whose nominal moved after the last model is not carried over
            cache.store(problem, st, s.X, s.U, s.model, valid=~s.stale)
    return _result(s, J0)


def _result(s: Iterate, J0: Tensor) -> DDPResult:
    B = s.J.shape[0]

    def stacked(key: str, like: Tensor) -> Tensor:
        return torch.stack(s.history[key]) if s.history[key] else like.new_zeros(0, B)

    flags = s.code.bool()
    history = DDPHistory(**{key: stacked(key, flags if key in ("accepted", "running") else s.J)
                            for key in _HISTORY})
    return DDPResult(
        X=s.X,
        U=s.U,
        k=s.k,
        K=s.K,
        V0=0.5 * s.Vt[..., 0, 0],
        Vx=s.Vt[..., 1:, 0],
        Vxx=s.Vt[..., 1:, 1:],
        total_reward=s.J,
        iterations=s.iterations,
        status=[_CODES[c] for c in s.code.tolist()],
        mu=s.mu,
        expected_improvement=s.dV_full,
        initial_reward=J0,
        history=history,
    )
