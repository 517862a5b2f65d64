"""Quadratic models of Q around a nominal trajectory (docs/design.md §4, paper eqs. 3-4).

Both models return, at time step ``k`` and given the value model at ``k+1``, the
*homogeneous* quadratic

    Qt = [[2 Q_0, Q_z^T],
          [Q_z,   Q_zz ]]          (B, 1+n+m, 1+n+m),  z = [x, u],

so that ``Q(z + dz) = 1/2 [1, dz]^T Qt [1, dz]``. The value model is carried the same way,
``Vt = [[2 V_0, V_x^T], [V_x, V_xx]]`` of shape ``(B, 1+n, 1+n)``. Packing the constant, linear
and quadratic terms into one matrix keeps the backward sweep to a few batched matmuls per step.

* :class:`DerivativeModel` - eq. (4): ``Q_z = r_z + F_z^T V'_x``,
  ``Q_zz = r_zz + F_z^T V'_xx F_z (+ V'_x . F_zz)``, batched over problems and time.
  ``F_z`` for all ``B*N`` points comes from ONE forward-mode ``torch.func.jvp`` call over an
  extra leading dimension of ``n+m`` unit tangents, unless the problem supplies
  ``step_jacobians(x, u) -> (F, F_x, F_u)`` (the swimmer's compiled complex-step kernel).
  The reward's gradient and Hessian come from one reverse-over-reverse autograd call with
  the ``n+m`` unit vectors batched. The optional second-order term (full DDP) needs ``F_zz``
  for all points: one nested ``jvp`` over ``(n+m)^2`` directions. No ``vmap`` over points
  is used on purpose: the problem keeps its first leading dimension as the problem index,
  so per-problem parameters (a target of shape ``(B, 2)``) broadcast correctly.
* :class:`CollocationModel` - paper §2.2.2: the values ``q_i = r(z_i) + V'(F(z_i))`` at a cloud
  of points ``z_i = z_k + s * zeta_i`` are fitted by least squares. The offsets ``zeta_i`` are
  a FIXED pattern, so the design matrix is the same at every step and for every problem;
  its pseudo-inverse is computed once (and cached) and the fit of one step is one matmul.
  All ``N*p`` dynamics and reward evaluations of a sweep are one batched call.

Cloud patterns (``e_i`` the unit vectors of the ``n+m`` scaled coordinates):

* ``"minimal"`` (default): the centre, ``+-e_i`` and ``e_i + e_j`` (``i < j``):
  ``p = 1 + 2(n+m) + (n+m)(n+m-1)/2``, exactly the number of unknowns. The design matrix is
  square and invertible, the fit interpolates (exact for a quadratic), and its inverse is
  sparse (at most 4 samples per coefficient: central differences for ``Q_z`` and the
  diagonal, a 4-point stencil for the cross terms), the sparse choice the paper advocates.
  ``Q_z`` and the diagonal of ``Q_zz`` are O(s^2) accurate, the cross terms O(s).
* ``"symmetric"``: the centre, ``+-e_i`` and ``+-(e_i + e_j)``:
  ``p = 1 + 2(n+m) + (n+m)(n+m-1)``, an over-determined least-squares fit, O(s^2) accurate
  in every term, at twice the dynamics evaluations.
* a tensor ``(p, n+m)`` of offsets in scaled units (any cloud in general position).
"""

from __future__ import annotations

import copy
import functools
from typing import TYPE_CHECKING

import torch
from torch import Tensor

from rhddp.ddp.problem import (
    CloudSamples,
    FinalRewardDerivatives,
    RewardDerivatives,
    SecondOrderSweep,
    SecondOrderTerms,
    StepJacobians,
    capability,
    take_problems,
)
from rhddp.ddp.rows import rows, set_rows
from rhddp.ddp.settings import DDPSettings, QModel

if TYPE_CHECKING:  # pragma: no cover - typing only
    from rhddp.ddp.problem import Problem
    from rhddp.ddp.step_kernels import StepKernels


def _directions(X: Tensor, U: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Replicate X: (..., n), U: (..., m) along a new dim of n+m unit tangents.

    Returns Xe: (..., n+m, n), Ue: (..., n+m, m) and their tangents (rows of the identity).
    """
    n, m = X.shape[-1], U.shape[-1]
    eye = torch.eye(n + m, dtype=X.dtype, device=X.device)
    Xe = X.unsqueeze(-2).expand(*X.shape[:-1], n + m, n).contiguous()
    Ue = U.unsqueeze(-2).expand(*U.shape[:-1], n + m, m).contiguous()
    TX = eye[:, :n].expand_as(Xe).contiguous()
    TU = eye[:, n:].expand_as(Ue).contiguous()
    return Xe, Ue, TX, TU


def value_grad_hessian(fn, *args: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Value (...,), gradient (..., D) and Hessian (..., D, D) of a row-wise scalar fn(*args).

    ``args`` share their leading dims; ``D`` is the sum of their last dims (concatenated in
    order). Rows are independent, so the gradient of the sum is the per-row gradient, and
    the Hessian is reverse-over-reverse with the D unit vectors batched into one backward
    pass (``is_grads_batched``): much cheaper here than forward-over-reverse, whose
    decompositions dominate for small tensors.
    """
    with torch.enable_grad():
        args = tuple(a.detach().requires_grad_() for a in args)
        r = fn(*args)
        gs = torch.autograd.grad(r.sum(), args, create_graph=True, materialize_grads=True)
        g = torch.cat(gs, -1)
        D = g.shape[-1]
        if g.requires_grad:
            eye = torch.eye(D, dtype=g.dtype, device=g.device)
            eye = eye.view(D, *([1] * (g.dim() - 1)), D).expand(D, *g.shape)
            Hs = torch.autograd.grad(g, args, eye, is_grads_batched=True, materialize_grads=True)
            H = torch.cat(Hs, -1).movedim(0, -2)
        else:  # linear in its inputs
            H = g.new_zeros(*g.shape, D)
    return r.detach(), g.detach(), 0.5 * (H + H.transpose(-1, -2)).detach()


def _jacobian(fn, X: Tensor, U: Tensor) -> tuple[Tensor, Tensor]:
    """fn(X, U) -> (..., o) row-wise; returns value (..., o) and d/dz (..., o, n+m)."""
    Xe, Ue, TX, TU = _directions(X, U)
    val, dval = torch.func.jvp(fn, (Xe, Ue), (TX, TU))
    return val[..., 0, :], dval.transpose(-1, -2)


def final_value(problem: Problem, X_N: Tensor, kernels: StepKernels | None = None) -> Tensor:
    """Homogeneous quadratic model of the final reward at X_N: (B, n) -> Vt (B, 1+n, 1+n).

    From the problem's optional ``final_reward_derivatives(x) -> (r, r_x, r_xx)``, else from
    the solver's compiled final reward (``kernels``, :mod:`rhddp.ddp.step_kernels`), else by
    autograd."""
    hook = capability(problem, FinalRewardDerivatives)
    if hook is None and kernels is not None and kernels.final_derivatives:
        hook = kernels
    if hook is not None:
        return _homogeneous(*hook.final_reward_derivatives(X_N))
    return _homogeneous(*value_grad_hessian(problem.final_reward, X_N))


def _finite_steps(a: Tensor) -> Tensor:
    """(B, N) bool: every entry of ``a (B, N, ...)`` at that problem and step is finite.

    Tested on the sum (NaN and ±inf propagate; ``inf - inf`` is NaN), cheaper than an
    element-wise test of the large cloud tensors. A sum can also overflow from finite entries
    of ~1e308, which is a blow-up just the same.
    """
    return torch.isfinite(a.flatten(2).sum(2))


def _homogeneous(c: Tensor, g: Tensor, H: Tensor) -> Tensor:
    """[[2c, g^T], [g, H]] from c: (...,), g: (..., d), H: (..., d, d)."""
    top = torch.cat([2.0 * c.unsqueeze(-1), g], -1).unsqueeze(-2)
    return torch.cat([top, torch.cat([g.unsqueeze(-1), H], -1)], -2)


class _Batched:
    """Q-models hold per-problem tensors (first dim B) named in ``_batched``; those of them
    named in ``_timed`` are per time step too (second dim N), and ``finite_t (B, N)`` says
    which steps' raw data are finite."""

    _batched: tuple[str, ...] = ()
    _timed: tuple[str, ...] = ()
    finite_t: Tensor

    @property
    def finite(self) -> Tensor:
        """(B,) bool: all of the problem's model data are finite."""
        return self.finite_t.all(1)

    def assign(self, idx: Tensor, other) -> None:
        """Overwrite the problems ``idx (b,)`` with ``other`` (a model of those b problems)."""
        for name in self._batched:
            value, new = getattr(self, name), getattr(other, name)
            if value is not None and new is None:  # optional data the rebuild lacks
                setattr(self, name, None)
            elif value is not None:
                set_rows(value, idx, new)

    def shifted(self, tail):
        """The model of the nominal shifted by one step: this model's steps ``1..N-1`` followed
        by ``tail``'s (a model of the same kind built for the new last step only).

        Valid because the raw data of a step (cloud values, derivatives) depend only on
        ``(x_k, u_k, x_{k+1})``, not on the value function.
        """
        out = copy.copy(self)
        for name in self._timed:
            value, end = getattr(self, name), getattr(tail, name)
            if value is not None:  # optional data the tail lacks are dropped
                setattr(out, name, None if end is None else torch.cat((value[:, 1:], end), 1))
        return out

    def take(self, idx: Tensor):
        """The model restricted to the problems idx: (b,)."""
        out = copy.copy(self)
        for name in self._batched:
            value = getattr(self, name)
            if value is not None:
                setattr(out, name, rows(value, idx))
        return out


class DerivativeModel(_Batched):
    """Eq. (4) from derivatives of F and r at the nominal (X, U).

    X: (B, N+1, n) nominal states, U: (B, N, m) nominal actions. ``second_order`` adds the
    ``V'_x . F_zz`` contraction (full DDP); otherwise Gauss-Newton (iLQR). A problem with
    :class:`~rhddp.ddp.problem.SecondOrderTerms` gives ``F_z`` and the contraction at each
    sweep's ``V'_x`` (:meth:`q_tilde`), the model keeping only the nominal ``Xk, Uk``.
    """

    _batched = ("r", "r_tilde", "F_tilde", "F_tilde_T", "F_zz", "Xk", "Uk", "finite_t")
    _timed = _batched
    Xk: Tensor | None = None
    Uk: Tensor | None = None
    second: SecondOrderTerms | None = None
    compiled: bool = False  # built with the step kernels: the sweep is compiled too

    @classmethod
    def context(cls, n: int, m: int, settings: DDPSettings, dtype, device) -> None:
        """What every model of one solve shares: nothing."""
        return None

    @classmethod
    def build(cls, problem: Problem, X: Tensor, U: Tensor, settings: DDPSettings,
              context: None, kernels: StepKernels | None = None) -> DerivativeModel:
        return cls(problem, X, U, second_order=settings.second_order, kernels=kernels)

    def __init__(self, problem: Problem, X: Tensor, U: Tensor, *, second_order: bool = False,
                 kernels: StepKernels | None = None):
        Xk = X[:, :-1]
        n = X.shape[-1]
        analytic = capability(problem, RewardDerivatives)
        if analytic is not None:
            r, g, H = analytic.reward_derivatives(Xk, U)
        else:
            r, g, H = value_grad_hessian(problem.reward, Xk, U)
        self.second = capability(problem, SecondOrderTerms) if second_order else None
        if self.second is not None:  # F_z and V'_x . F_zz come at each sweep's V'_x (q_tilde)
            self.r, self.r_tilde, self.Xk, self.Uk = r, _homogeneous(r, g, H), Xk, U
            self.F_tilde = self.F_tilde_T = self.F_zz = None
            # finite (x, u) <=> finite F_z, as step_jacobians' NaN rows
            self.finite_t = (_finite_steps(self.r_tilde) & _finite_steps(Xk)
                             & _finite_steps(U))
            return
        jacobians = capability(problem, StepJacobians)
        if jacobians is not None:  # e.g. a compiled kernel
            _, F_x, F_u = jacobians.step_jacobians(Xk, U)
            F_z = torch.cat([F_x, F_u], -1).to(X.dtype)
        elif kernels is not None and not second_order:  # the solver's compiled step
            _, F_x, F_u = kernels.jacobians(Xk, U)
            F_z = torch.cat([F_x, F_u], -1)
        else:
            F_z = _jacobian(problem.step, Xk, U)[1]  # (B, N, n, n+m)
        self.r = r  # (B, N)
        # r_tilde: (B, N, 1+n+m, 1+n+m); F_tilde = [[1, 0], [0, F_z]]: (B, N, 1+n, 1+n+m)
        self.r_tilde = _homogeneous(r, g, H)
        F_tilde = F_z.new_zeros(*F_z.shape[:-2], 1 + n, 1 + F_z.shape[-1])
        F_tilde[..., 0, 0] = 1.0
        F_tilde[..., 1:, 1:] = F_z
        self.F_tilde = F_tilde
        self.F_tilde_T = F_tilde.transpose(-1, -2)
        self.F_zz = None
        # the compiled sweep goes with the compiled step: a problem with its own hooks, or
        # none that the step kernels serve, keeps the torch sweep and its numbers
        self.compiled = kernels is not None and jacobians is None and not second_order
        if second_order:
            # F_zz: (B, N, n, n+m, n+m) by forward-over-forward on (n+m)^2 directions.
            _, dJ = _jacobian(lambda x, u: _jacobian(problem.step, x, u)[1].flatten(-2), Xk, U)
            self.F_zz = dJ.unflatten(-2, (n, -1))
        self.finite_t = _finite_steps(self.r_tilde) & _finite_steps(F_tilde)
        if self.F_zz is not None:
            self.finite_t &= _finite_steps(self.F_zz)

    def sweep_data(self) -> tuple | None:
        """For the solver's compiled rule 2 (:func:`rhddp.ddp.backward_kernel.
        regularized_sweep`): ("derivatives", (r_tilde, F_tilde), m) as numpy, or None."""
        if not self.compiled or self.F_zz is not None:
            return None
        np_ = lambda t: t.detach().contiguous().numpy()  # noqa: E731
        m = self.r_tilde.shape[-1] - self.F_tilde.shape[-2]
        return "derivatives", (np_(self.r_tilde), np_(self.F_tilde)), m

    def fused_sweep(self, Vt_N: Tensor, mu: Tensor):
        """The Gauss-Newton backward sweep in one compiled loop
        (:func:`rhddp.ddp.backward_kernel.derivative_sweep`) for a model built with the step
        kernels (CPU float64), else None. Returns tensors (W, Vt_all, y0, info). Full DDP
        whose problem runs its own sweep (:class:`~rhddp.ddp.problem.SecondOrderSweep`): that
        sweep, or None where it declines."""
        if self.second is not None:
            hook = capability(self.second, SecondOrderSweep)
            if hook is None or Vt_N.requires_grad:
                return None
            return hook.second_order_sweep(self.Xk, self.Uk, self.r_tilde, Vt_N, mu)
        if not self.compiled or Vt_N.requires_grad or self.F_zz is not None:
            return None
        from rhddp.ddp.backward_kernel import derivative_sweep

        np_ = lambda t: t.detach().contiguous().numpy()  # noqa: E731
        out = derivative_sweep(np_(self.r_tilde), np_(self.F_tilde), np_(Vt_N), np_(mu))
        return tuple(torch.from_numpy(a) for a in out)

    def q_tilde(self, k: int, Vt: Tensor) -> Tensor:
        """Qt (B, 1+n+m, 1+n+m) at step k from the value model Vt (B, 1+n, 1+n) at k+1."""
        if self.second is not None:
            return self._q_tilde_second_order(k, Vt)
        Qt = torch.baddbmm(self.r_tilde[:, k], self.F_tilde_T[:, k], Vt @ self.F_tilde[:, k])
        if self.F_zz is not None:
            Qt[:, 1:, 1:] += torch.einsum("bi,bijk->bjk", Vt[:, 1:, 0], self.F_zz[:, k])
        return Qt

    def _q_tilde_second_order(self, k: int, Vt: Tensor) -> Tensor:
        """Eq. (4) at step k with the problem's ``F_z`` and ``V'_x . F_zz``, ``V'_x = Vt[:, 1:,
        0]`` (:class:`~rhddp.ddp.problem.SecondOrderTerms`)."""
        _, F_x, F_u, VF_zz = self.second.step_second_order(self.Xk[:, k], self.Uk[:, k],
                                                           Vt[:, 1:, 0])
        n = F_x.shape[-1]
        F_t = F_x.new_zeros(F_x.shape[0], 1 + n, 1 + n + F_u.shape[-1])
        F_t[:, 0, 0] = 1.0
        F_t[:, 1:, 1:1 + n] = F_x
        F_t[:, 1:, 1 + n:] = F_u
        Qt = torch.baddbmm(self.r_tilde[:, k], F_t.transpose(-1, -2), Vt @ F_t)
        Qt[:, 1:, 1:] += VF_zz
        return Qt

    def take(self, idx: Tensor) -> DerivativeModel:
        """The model restricted to the problems idx: (b,), and its problem's hook too."""
        out = super().take(idx)
        if self.second is not None:
            out.second = capability(take_problems(self.second, idx), SecondOrderTerms) \
                or self.second
        return out


def cloud_pattern(pattern: str | Tensor, nz: int, dtype: torch.dtype) -> Tensor:
    """Offsets zeta: (p, nz) in scaled units for a named pattern (see module docstring)."""
    if isinstance(pattern, Tensor):
        return pattern.to(dtype)
    eye = torch.eye(nz, dtype=torch.float64)
    i, j = torch.triu_indices(nz, nz, 1)
    pairs = eye[i] + eye[j]
    zero = eye.new_zeros(1, nz)
    if pattern == "minimal":
        pts = [zero, eye, -eye, pairs]
    elif pattern == "symmetric":
        pts = [zero, eye, -eye, pairs, -pairs]
    else:
        raise ValueError(f"unknown collocation pattern {pattern!r}")
    return torch.cat(pts).to(dtype)


def n_unknowns(nz: int) -> int:
    """1 + nz + nz(nz+1)/2 coefficients of a quadratic in nz variables."""
    return 1 + nz + nz * (nz + 1) // 2


@functools.lru_cache(maxsize=32)
def _fit_operator(pattern_key: str, nz: int, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
    """Pseudo-inverse of the design matrix of a named pattern, cached (computed once)."""
    return _fit_operator_for(cloud_pattern(pattern_key, nz, torch.float64), dtype)


def _fit_operator_for(zeta: Tensor, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
    """Fit operator for offsets zeta: (p, nz) in scaled units.

    The basis is [1, zeta_i, zeta_i zeta_j (i<j), zeta_i^2 / 2], so the coefficients are
    Q_0, Q_z and the entries of Q_zz directly. Returns P: (p, (1+nz)^2) mapping sample values
    to the flattened homogeneous matrix Qt (with Qt[0,0] = 2 Q_0) in scaled units, and the
    matrix's index layout is fixed. Also returns the design matrix (p, n_unknowns).
    """
    zeta = zeta.to(torch.float64)
    p, nz = zeta.shape
    iu, ju = torch.triu_indices(nz, nz, 1)
    Phi = torch.cat(
        [zeta.new_ones(p, 1), zeta, zeta[:, iu] * zeta[:, ju], 0.5 * zeta**2], dim=1
    )  # (p, n_unknowns)
    if p < Phi.shape[1] or torch.linalg.matrix_rank(Phi) < Phi.shape[1]:
        raise ValueError(
            f"collocation cloud of {p} points does not determine the {Phi.shape[1]} "
            "coefficients of a quadratic in general position"
        )
    theta_of_q = torch.linalg.pinv(Phi)  # (n_unknowns, p)
    # Map coefficients to the flattened (1+nz, 1+nz) homogeneous matrix.
    size = 1 + nz
    G = torch.zeros(Phi.shape[1], size * size, dtype=torch.float64)
    flat = lambda a, b: a * size + b  # noqa: E731
    G[0, flat(0, 0)] = 2.0
    for a in range(nz):
        G[1 + a, flat(0, 1 + a)] = 1.0
        G[1 + a, flat(1 + a, 0)] = 1.0
        G[1 + nz + len(iu) + a, flat(1 + a, 1 + a)] = 1.0
    for c, (a, b) in enumerate(zip(iu.tolist(), ju.tolist(), strict=True)):
        G[1 + nz + c, flat(1 + a, 1 + b)] = 1.0
        G[1 + nz + c, flat(1 + b, 1 + a)] = 1.0
    P = theta_of_q.T @ G  # (p, size^2)
    P[P.abs() < 1e-13 * P.abs().max()] = 0.0  # exact zeros of the sparse stencils
    return P.to(dtype), Phi.to(dtype)


_CLOUDS: dict[tuple, CollocationCloud] = {}


class CollocationCloud:
    """The fixed cloud of a solve: offsets (p, n+m) in true units and the fit operator.

    ``scale``: float or (n+m,) per-dimension cloud radius ``s`` (state dims first);
    ``pattern``: a name or a (p, n+m) tensor of offsets in scaled units (module docstring).
    The pseudo-inverse is computed here, once per solve (and cached for named patterns).
    """

    def __init__(
        self,
        n: int,
        m: int,
        *,
        scale: float | Tensor = 1e-3,
        pattern: str | Tensor = "minimal",
        dtype: torch.dtype = torch.float64,
        device: torch.device | str | None = None,
    ):
        nz = n + m
        if isinstance(pattern, Tensor):
            P, _ = _fit_operator_for(pattern, dtype)
            zeta = pattern.to(dtype)
        else:
            P, _ = _fit_operator(pattern, nz, dtype)
            zeta = cloud_pattern(pattern, nz, dtype)
        s = torch.as_tensor(scale, dtype=dtype).expand(nz)
        # Undo the scaling on the fitted matrix: Qt_ab in true units = Qt_ab / (s_a s_b).
        s_h = torch.cat([s.new_ones(1), s])
        P = P / (s_h[:, None] * s_h[None, :]).flatten()
        self.P = P.contiguous().to(device)
        self.offsets = (zeta * s).to(device)  # (p, n+m)
        self.n, self.m = n, m
        # A sparse fit operator (the minimal pattern: <= 4 samples per entry) is applied as a
        # gather of its few samples per entry, (B, p) -> (B, size^2, nnz), instead of a matmul.
        nnz = (P != 0).sum(0)
        self.gather = None
        if int(nnz.max()) * 8 <= P.shape[0]:
            width = int(nnz.max())
            rows = torch.argsort((P == 0).to(torch.int8), dim=0, stable=True)[:width].T
            self.gather = (
                rows.contiguous().to(device),
                P.gather(0, rows.T).T.contiguous().to(device),
            )

    @classmethod
    def cached(cls, n: int, m: int, *, scale, pattern, dtype, device=None) -> CollocationCloud:
        """The same cloud as the constructor's, reused across solves for named patterns.

        Receding-horizon DDP calls ``solve`` every control step with the same cloud, so its
        fit operator and gather tables are built once (docs/performance.md).
        """
        if isinstance(pattern, Tensor):
            return cls(n, m, scale=scale, pattern=pattern, dtype=dtype, device=device)
        s = torch.as_tensor(scale, dtype=torch.float64).expand(n + m)
        key = (n, m, tuple(s.tolist()), pattern, dtype, str(device))
        cloud = _CLOUDS.get(key)
        if cloud is None:
            if len(_CLOUDS) >= 64:
                _CLOUDS.clear()
            cloud = _CLOUDS[key] = cls(n, m, scale=scale, pattern=pattern, dtype=dtype,
                                       device=device)
        return cloud

    def fit(self, q: Tensor) -> Tensor:
        """Sample values q: (B, p) -> the flattened homogeneous Qt: (B, size^2)."""
        if self.gather is None:
            return q @ self.P
        rows, weights = self.gather
        return (q[:, rows] * weights).sum(-1)

    @property
    def size(self) -> int:
        return 1 + self.n + self.m


class CollocationModel(_Batched):
    """Paper §2.2.2: least-squares fit of q = r + V'(F) on a fixed cloud around (X, U).

    X: (B, N+1, n), U: (B, N, m). All N*p cloud points go through ``problem.step`` and
    ``problem.reward`` in one call each, or through the problem's optional ``cloud_samples``
    hook (the same numbers, computed by the problem; see :mod:`rhddp.ddp.problem`).
    """

    _batched = ("r", "dr", "dY", "rot", "finite_t")
    _timed = _batched
    rot: Tensor | None = None
    compiled: bool = False  # built with the step kernels: rule 2 is compiled too

    @classmethod
    def context(cls, n: int, m: int, settings: DDPSettings, dtype, device) -> CollocationCloud:
        """What every model of one solve shares: the cloud and its fit operator."""
        return CollocationCloud.cached(
            n, m, scale=torch.as_tensor(settings.collocation_scale, dtype=dtype),
            pattern=settings.collocation_pattern, dtype=dtype, device=device)

    @classmethod
    def build(cls, problem: Problem, X: Tensor, U: Tensor, settings: DDPSettings,
              context: CollocationCloud, kernels: StepKernels | None = None
              ) -> CollocationModel:
        return cls(problem, X, U, context, kernels)

    def __init__(self, problem: Problem, X: Tensor, U: Tensor, cloud: CollocationCloud,
                 kernels: StepKernels | None = None):
        n = cloud.n
        Xk = X[:, :-1]
        hook = capability(problem, CloudSamples)
        samples = None if hook is None else hook.cloud_samples(X, U, cloud.offsets)
        if samples is not None:  # the problem's own (compiled) cloud, the same numbers
            self.dY, rc = samples[:2]
            self.rot = samples[2] if len(samples) > 2 else None  # a target-affine problem
        else:
            Xc = Xk.unsqueeze(2) + cloud.offsets[:, :n]  # (B, N, p, n)
            Uc = U.unsqueeze(2) + cloud.offsets[:, n:]  # (B, N, p, m)
            Fc = problem.step(Xc, Uc) if kernels is None else kernels.step(Xc, Uc)
            reward = kernels.reward if kernels is not None and kernels.rewards else None
            rc = problem.reward(Xc, Uc) if reward is None else reward(Xc, Uc)
            # [1, F(z_i) - x_{k+1}]: (B, N, p, 1+n); V' is evaluated through this homogeneous
            # form.
            self.dY = torch.cat([torch.ones_like(rc).unsqueeze(-1),
                                 Fc - X[:, 1:].unsqueeze(2)], -1)
        self.compiled = kernels is not None  # built on the generic compiled path
        compiled = kernels is not None and kernels.rewards  # the same reward as the cloud's
        self.r = (kernels.reward if compiled else problem.reward)(Xk, U)  # (B, N), for Q_0
        self.dr = rc - self.r.unsqueeze(-1)
        self.cloud = cloud
        self.finite_t = _finite_steps(self.dY) & _finite_steps(self.dr)

    def target_moved(self, problem: Problem, X: Tensor, U: Tensor, built_at: Tensor,
                     steps: int) -> CollocationModel:
        """This model with the target entries of its first ``steps`` steps moved to the nominal
        ``(X, U)`` (docs/design.md §5, "A moved target"): those steps' data were built at the
        states ``built_at (B, steps+1, n)``, which differ from ``X[:, :steps+1]`` only in the
        target entries (``problem.target_slice``), with the same controls. Exact up to rounding
        for a :class:`~rhddp.ddp.problem.MovableTarget` problem: a point's next target entries
        move by ``problem.moved_target(rot, δ)`` when its own move by ``δ``. Needs
        ``self.rot``, the points' data of that move (:class:`~rhddp.ddp.problem.CloudSamples`'
        third element)."""
        t = problem.target_slice
        d = X[:, :steps, t] - built_at[:, :steps, t]  # δ_k: (B, steps, k)
        back = built_at[:, 1:steps + 1, t] - X[:, 1:steps + 1, t]  # the old x_{k+1} - new
        out = copy.copy(self)
        dY = self.dY.clone()  # column 1 + i holds state entry i
        dY[:, :steps, :, 1 + t.start:1 + t.stop] += (
            back[..., None, :] + problem.moved_target(self.rot[:, :steps], d))
        out.dY = dY
        out.r = problem.reward(X[:, :-1], U)
        out.dr = problem.cloud_rewards(X, U, self.cloud.offsets) - out.r.unsqueeze(-1)
        out.finite_t = _finite_steps(out.dY) & _finite_steps(out.dr)
        return out

    def sweep_data(self) -> tuple | None:
        """For the solver's compiled rule 2 (:func:`rhddp.ddp.backward_kernel.
        regularized_sweep`): ("collocation", (dY, dr, r, gather, P), m) as numpy, or None."""
        if not self.compiled or self.dY.dtype != torch.float64:
            return None
        np_ = lambda t: t.detach().contiguous().numpy()  # noqa: E731
        cloud = self.cloud
        gather = None if cloud.gather is None else (np_(cloud.gather[0]), np_(cloud.gather[1]))
        P = None if cloud.gather is not None else np_(cloud.P)
        m = cloud.size - self.dY.shape[-1]
        return "collocation", (np_(self.dY), np_(self.dr), np_(self.r), gather, P), m

    def fused_sweep(self, Vt_N: Tensor, mu: Tensor):
        """The backward sweep in one compiled loop (:mod:`rhddp.ddp.backward_kernel`) for CPU
        float tensors, else None. Returns numpy-backed tensors (W, Vt_all, y0, info)."""
        if (self.dY.device.type != "cpu" or self.dY.dtype not in (torch.float32, torch.float64)
                or self.dY.requires_grad or Vt_N.requires_grad):
            return None
        from rhddp.ddp.backward_kernel import collocation_sweep

        np_ = lambda t: t.detach().contiguous().numpy()  # noqa: E731
        cloud = self.cloud
        gather = None if cloud.gather is None else (np_(cloud.gather[0]), np_(cloud.gather[1]))
        P = None if cloud.gather is not None else np_(cloud.P)
        m = cloud.size - self.dY.shape[-1]
        out = collocation_sweep(np_(self.dY), np_(self.dr), np_(self.r), gather, P,
                                np_(Vt_N), np_(mu), m)
        return tuple(torch.from_numpy(a) for a in out)

    def q_tilde(self, k: int, Vt: Tensor) -> Tensor:
        """Qt (B, 1+n+m, 1+n+m) at step k from the value model Vt (B, 1+n, 1+n) at k+1."""
        V0 = 0.5 * Vt[:, 0, 0]
        dY = self.dY[:, k]  # (B, p, 1+n)
        # q_i - r(z_k) - V'_0 = (r_i - r(z_k)) + V'(F(z_i)) - V'_0: constants do not change the
        # fitted Q_z, Q_zz, and leaving them out keeps the differences free of cancellation.
        Vt = Vt.clone()
        Vt[:, 0, 0] = 0.0
        q = self.dr[:, k] + 0.5 * ((dY @ Vt) * dY).sum(-1)  # (B, p)
        size = self.cloud.size
        Qt = self.cloud.fit(q).view(-1, size, size)
        # Q_0 = r + V'_0 exactly at the centre (the fit's constant only matters off-centre).
        Qt[:, 0, 0] = 2.0 * (self.r[:, k] + V0)
        return Qt


#: The class that builds each kind of Q-model. A model class offers ``context(n, m, settings,
#: dtype, device)`` (what one solve's models share), ``build(problem, X, U, settings,
#: context)``, ``q_tilde(k, Vt)``, ``r``, ``finite`` / ``finite_t`` and the batch operations
#: of :class:`_Batched`; optionally ``fused_sweep`` (:class:`rhddp.ddp.backward.FusedSweep`).
Q_MODELS: dict[QModel, type[DerivativeModel] | type[CollocationModel]] = {
    QModel.derivatives: DerivativeModel,
    QModel.collocation: CollocationModel,
}


def model_context(n: int, m: int, settings: DDPSettings, dtype, device):
    """The per-solve context of ``settings.q_model`` (the collocation cloud, or None)."""
    return Q_MODELS[QModel(settings.q_model)].context(n, m, settings, dtype, device)


def build_model(problem: Problem, X: Tensor, U: Tensor, settings: DDPSettings, context,
                kernels: StepKernels | None = None):
    """The Q-model of kind ``settings.q_model`` at the nominal X: (B, N+1, n), U: (B, N, m);
    ``kernels``: the solver's compiled loops over the problem's step, for a problem without
    compiled hooks (:mod:`rhddp.ddp.step_kernels`)."""
    return Q_MODELS[QModel(settings.q_model)].build(problem, X, U, settings, context, kernels)
