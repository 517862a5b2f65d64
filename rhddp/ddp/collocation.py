"""The collocation Q-model, paper §2.2.2 (docs/design.md §4; the cloud patterns are described
in the module docstring of :mod:`rhddp.ddp.qmodel`)."""

from __future__ import annotations

import copy
import functools
from typing import TYPE_CHECKING

import torch
from torch import Tensor

from rhddp.ddp.model_base import (
    _Batched,
    _finite_steps,
)
from rhddp.ddp.problem import (
    CloudSamples,
    capability,
)
from rhddp.ddp.settings import DDPSettings

if TYPE_CHECKING:  # pragma: no cover - typing only
    from rhddp.ddp.problem import Problem
    from rhddp.ddp.step_kernels import StepKernels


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

    def _sweep_arrays(self) -> tuple[tuple, int]:
        """The compiled sweeps' inputs as numpy: ``(dY, dr, r, gather, P)`` and ``m``."""
        np_ = lambda t: t.detach().contiguous().numpy()  # noqa: E731
        cloud = self.cloud
        gather = None if cloud.gather is None else (np_(cloud.gather[0]), np_(cloud.gather[1]))
        P = None if cloud.gather is not None else np_(cloud.P)
        m = cloud.size - self.dY.shape[-1]
        return (np_(self.dY), np_(self.dr), np_(self.r), gather, P), m

    def sweep_data(self) -> tuple | None:
        """For the solver's compiled rule 2 (:func:`rhddp.ddp.backward_kernel.
        regularized_sweep`): ("collocation", (dY, dr, r, gather, P), m) as numpy, or None."""
        if not self.compiled or self.dY.dtype != torch.float64:
            return None
        arrays, m = self._sweep_arrays()
        return "collocation", arrays, m

    def fused_sweep(self, Vt_N: Tensor, mu: Tensor):
        """The backward sweep in one compiled loop (:mod:`rhddp.ddp.backward_kernel`) for CPU
        float tensors, else None. Returns numpy-backed tensors (W, Vt_all, y0, info)."""
        if (self.dY.device.type != "cpu" or self.dY.dtype not in (torch.float32, torch.float64)
                or self.dY.requires_grad or Vt_N.requires_grad):
            return None
        from rhddp.ddp.backward_kernel import collocation_sweep

        arrays, m = self._sweep_arrays()
        out = collocation_sweep(*arrays, Vt_N.detach().contiguous().numpy(),
                                mu.detach().contiguous().numpy(), m)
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
